/* The Teach page: the recipe's regions on the newest part. */
"use strict";
document.addEventListener("DOMContentLoaded", function () {
  LF.api("GET", "/api/station").then(function (s) {
    if (s.last) { LFPictures.show("pic-height", s.last, "height"); }
  }).catch(function (err) { LF.toast(err.message, true); });
});
