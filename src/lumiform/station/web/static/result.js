/* One part's page: its pictures with outlines. */
"use strict";
document.addEventListener("DOMContentLoaded", function () {
  const part = JSON.parse(document.getElementById("part-data").textContent);
  LFPictures.show("pic-height", part, "height");
  LFPictures.show("pic-deviation", part, "deviation");
});
