/* The Live page: camera frames under each light segment, saturation in red, histogram, exposure. */
"use strict";
(function () {
  const $ = function (id) { return document.getElementById(id); };
  let busy = false, timer = null, first = true;

  async function grab() {
    if (busy) { return; }
    busy = true;
    try {
      const frame = await LF.api("GET", "/api/live/frame?segment=" + $("segment").value);
      $("live-image").src = frame.image;
      $("live-image").dataset.segment = frame.segment;
      $("feedback").textContent = frame.feedback.text;
      $("feedback").dataset.status = frame.feedback.status;
      $("sim-note").hidden = !frame.simulated;
      if (first) {
        $("exposure").value = frame.camera.exposure_us;
        $("gain").value = frame.camera.gain_db;
        first = false;
      }
      if (window.Plotly) {
        const e = frame.histogram.edges, c = frame.histogram.counts, xs = [], ys = [];
        c.forEach(function (n, i) { xs.push(e[i], e[i + 1]); ys.push(n, n); });
        Plotly.react("live-histogram", [{ x: xs, y: ys, type: "scatter", mode: "lines", fill: "tozeroy",
          line: { shape: "hv", color: "#1f5fbf" } }], {
          margin: { l: 50, r: 10, t: 10, b: 40 }, template: "none",
          xaxis: { title: { text: "gray level" }, range: [0, frame.feedback.full_scale + 1] },
          yaxis: { title: { text: "pixels" }, type: "log" },
        }, { displaylogo: false, responsive: true });
      }
    } catch (err) {
      LF.toast(err.message, true);
      if (err.status === 409) { $("running").checked = false; schedule(); }
    } finally {
      busy = false;
    }
  }

  function schedule() {
    clearInterval(timer);
    timer = $("running").checked ? setInterval(grab, 1000) : null;
  }

  document.addEventListener("DOMContentLoaded", function () {
    grab();
    schedule();
    $("running").addEventListener("change", schedule);
    $("grab").addEventListener("click", grab);
    $("segment").addEventListener("change", grab);
    $("apply-camera").addEventListener("click", function () {
      const body = { exposure_us: Number($("exposure").value), gain_db: Number($("gain").value) };
      LF.api("POST", "/api/live/settings", body).then(function (s) {
        LF.toast("exposure " + s.exposure_us + " µs, gain " + s.gain_db + " dB");
        grab();
      }).catch(function (err) { LF.toast(err.message, true); });
    });
  });
})();
