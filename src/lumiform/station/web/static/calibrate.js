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

  function showRig() {
    return LF.api("GET", "/api/rig").then(function (rig) {
      $("rig-file").textContent = rig.source;
      const body = $("rig-calibrations").querySelector("tbody");
      body.textContent = "";
      rig.calibrations.calibrations.forEach(function (c) {
        const state = !c.present ? "missing" : (c.stale ? "stale" : "present");
        body.appendChild(LF.el("tr", { className: state === "present" ? "pass" : (c.required ? "fail" : ""), dataset: { kind: c.kind } },
          LF.el("td", {}, c.kind + (c.required ? "" : " (optional)")), LF.el("td", {}, state),
          LF.el("td", {}, c.date || "—"), LF.el("td", {}, c.summary || ""), LF.el("td", {}, c.present && !c.stale ? "" : (c.command || ""))));
      });
    });
  }

  function calibrateLights() {
    const button = $("calibrate-lights");
    button.disabled = true;
    LF.api("POST", "/api/calibrate/lights", {}).then(function (r) {
      $("lights-result").hidden = false;
      $("lights-rms").textContent = r.circle_rms_px.toFixed(3);
      $("lights-hash").textContent = r.sha256.slice(0, 16);
      const body = $("lights-table").querySelector("tbody");
      body.textContent = "";
      r.elevation_deg.forEach(function (el, k) {
        body.appendChild(LF.el("tr", {}, LF.el("td", {}, String(k + 1)),
          LF.el("td", { className: "num" }, el.toFixed(2)), LF.el("td", { className: "num" }, r.azimuth_deg[k].toFixed(2))));
      });
      LF.toast("light directions written into " + r.rig_file);
      return showRig();
    }).catch(function (err) { LF.toast(err.message, true); }).then(function () { button.disabled = false; });
  }

  document.addEventListener("DOMContentLoaded", function () {
    showRig().catch(function (err) { LF.toast(err.message, true); });
    $("calibrate-lights").addEventListener("click", calibrateLights);
    $("camera-form").addEventListener("submit", function (e) {
      e.preventDefault();
      const button = $("calibrate");
      button.disabled = true;
      button.textContent = "Calibrating…";
      LF.api("POST", "/api/calibrate/camera", undefined, { form: new FormData($("camera-form")) })
        .then(show).then(showRig).catch(function (err) { LF.toast(err.message, true); })
        .then(function () { button.disabled = false; button.textContent = "Calibrate"; });
    });
  });
})();
