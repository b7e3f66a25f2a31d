/* The Run page: the last part's verdict, Start/Stop, part ids, counters, the last 20 parts. */
"use strict";
(function () {
  const $ = function (id) { return document.getElementById(id); };
  window.lumiformShown = [];

  function showPart(part) {
    const verdict = $("verdict");
    verdict.textContent = LF.verdictWord(part.verdict);
    verdict.className = "verdict " + (part.ok ? "ok" : "ng");
    verdict.dataset.id = String(part.id);
    $("verdict-part").textContent = "part " + part.part_id;
    $("verdict-time").textContent = part.time.replace("T", " ").slice(0, 19) + " UTC";
    const reasons = $("reasons");
    reasons.textContent = "";
    part.reasons.forEach(function (r) { reasons.appendChild(LF.el("li", {}, r)); });
    const t = part.timings || {};
    $("cycle").textContent = t.cycle_s ? "cycle " + t.cycle_s.toFixed(2) + " s (capture "
      + t.capture_s.toFixed(2) + " s, reconstruct " + t.reconstruct_s.toFixed(2) + " s, inspect "
      + t.inspect_s.toFixed(2) + " s)" : "";
    if (part.serial && part.serial !== part.part_id) { $("verdict-part").textContent += " (serial " + part.serial + ")"; }
    LFPictures.show("pic-height", part, "height");
    LFPictures.show("pic-deviation", part, "deviation");
  }

  function stripItem(part) {
    return LF.el("li", { className: part.ok ? "ok" : "ng", dataset: { id: String(part.id) } },
      LF.el("a", { href: "/results/" + part.id, title: part.reasons.join("; ") || "OK" },
        LF.el("b", {}, LF.verdictWord(part.verdict)), part.part_id));
  }

  function addStrip(part) {
    const strip = $("strip");
    strip.insertBefore(stripItem(part), strip.firstChild);
    while (strip.children.length > 20) { strip.removeChild(strip.lastChild); }
  }

  function setRun(run) {
    $("run-state").textContent = run.state;
    $("run-progress").textContent = run.state === "idle" ? ""
      : run.done + (run.target ? " of " + run.target : "") + " parts";
    $("run-error").textContent = run.error || "";
    $("start").disabled = run.state !== "idle";
    $("inspect-one").disabled = run.state !== "idle";
    $("stop").disabled = run.state !== "running";
  }

  function setCounters(c) {
    $("counters-since").textContent = c.since.replace("T", " ").slice(0, 16) + " UTC";
    $("count-total").textContent = c.total;
    $("count-ok").textContent = c.ok;
    $("count-ng").textContent = c.ng;
    $("count-yield").textContent = c.yield_pct === null ? "—" : c.yield_pct.toFixed(1) + " %";
  }

  function refreshCounters() {
    LF.api("GET", "/api/station").then(function (s) { setCounters(s.counters); });
  }

  function report(err) { LF.toast(err.message, true); }

  document.addEventListener("DOMContentLoaded", function () {
    LF.api("GET", "/api/station").then(function (s) {
      setRun(s.run);
      setCounters(s.counters);
      if (s.last) { showPart(s.last); }
      s.recent.slice().reverse().forEach(addStrip);
      if (s.next_part_id) { $("part-id").value = s.next_part_id; }
    }).catch(report);
    LF.events({
      verdict: function (part) {
        showPart(part);
        addStrip(part);
        if ($("part-id").value.trim() === part.part_id) { $("part-id").value = ""; }  /* used */
        const now = Date.now() / 1000;
        const shown = { id: part.id, latency_ms: (now - part.published) * 1000,
          since_verdict_ms: part.verdict_at ? (now - part.verdict_at) * 1000 : null };
        window.lumiformShown.push(shown);
        document.body.dataset.lastShown = String(part.id);
        refreshCounters();
      },
      run: setRun,
    });
    $("start").addEventListener("click", function () {
      const count = $("count").value ? Number($("count").value) : null;
      LF.api("POST", "/api/run/start", { count: count }).then(setRun).catch(report);
    });
    $("stop").addEventListener("click", function () {
      LF.api("POST", "/api/run/stop").then(setRun).catch(report);
    });
    $("inspect-one").addEventListener("click", function () {
      const button = $("inspect-one");
      button.disabled = true;
      LF.api("POST", "/api/inspect", {}).catch(report)
        .then(function () { button.disabled = false; });
    });
    $("set-part-id").addEventListener("click", function () {
      const value = $("part-id").value.trim();
      LF.api("POST", "/api/run/next-part-id", { part_id: value || null }).then(function (r) {
        LF.toast(r.part_id ? "next part: " + r.part_id : "next part: the counter");
      }).catch(report);
    });
    $("part-id").addEventListener("keydown", function (e) {
      if (e.key === "Enter") { $("set-part-id").click(); }
    });
    $("reset-counters").addEventListener("click", function () {
      LF.api("POST", "/api/counters/reset").then(setCounters).catch(report);
    });
  });
})();
