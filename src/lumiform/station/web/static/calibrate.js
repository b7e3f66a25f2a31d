/* The Calibrate page: chessboard photos uploaded, per-view residuals shown. */
"use strict";
(function () {
  const $ = function (id) { return document.getElementById(id); };

  function show(r) {
    $("calibration-result").hidden = false;
    $("cal-rms").textContent = r.rms_px.toFixed(4);
    const used = r.views.filter(function (v) { return v.used; }).length;
    $("cal-used").textContent = used + " of " + r.views.length + " views used";
    $("cal-file").textContent = r.file;
    const i = r.intrinsics, d = r.distortion;
    const intr = $("cal-intrinsics").querySelector("tbody");
    intr.textContent = "";
    intr.appendChild(LF.el("tr", {}, ...[i.fx, i.fy, i.cx, i.cy, d.k1, d.k2, d.p1, d.p2, d.k3]
      .map(function (v) { return LF.el("td", { className: "num" }, LF.fmt(v, 6)); })));
    const views = $("cal-views").querySelector("tbody");
    views.textContent = "";
    r.views.forEach(function (v) {
      views.appendChild(LF.el("tr", { className: v.used ? "pass" : "fail" },
        LF.el("td", {}, v.name), LF.el("td", {}, v.used ? "yes" : "no"),
        LF.el("td", { className: "num" }, v.rms_px === null ? "—" : v.rms_px.toFixed(3)),
        LF.el("td", {}, v.reason)));
    });
    $("cal-plot").src = r.residual_plot;
  }

  document.addEventListener("DOMContentLoaded", function () {
    $("camera-form").addEventListener("submit", function (e) {
      e.preventDefault();
      const button = $("calibrate");
      button.disabled = true;
      button.textContent = "Calibrating…";
      LF.api("POST", "/api/calibrate/camera", undefined, { form: new FormData($("camera-form")) })
        .then(show).catch(function (err) { LF.toast(err.message, true); })
        .then(function () { button.disabled = false; button.textContent = "Calibrate"; });
    });
  });
})();
