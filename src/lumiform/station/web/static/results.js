/* The Results page: history with filters, trend, histogram and Cp/Cpk per measurement. */
"use strict";
(function () {
  const $ = function (id) { return document.getElementById(id); };
  const PAGE = 50;
  let offset = 0;
  const PLOT = { displaylogo: false, responsive: true };

  function filters() {
    const q = new URLSearchParams();
    const verdict = $("f-verdict").value, recipe = $("f-recipe").value, part = $("f-part").value.trim();
    if (verdict) { q.set("verdict", verdict); }
    if (recipe) { q.set("recipe_hash", recipe); }
    if (part) { q.set("part_id", part); }
    [["since", "f-since"], ["until", "f-until"]].forEach(function (pair) {
      const value = $(pair[1]).value;
      if (value) { q.set(pair[0], new Date(value).toISOString()); }
    });
    return q;
  }

  function row(item) {
    return LF.el("tr", { className: item.ok ? "pass" : "fail", dataset: { id: String(item.id) } },
      LF.el("td", { className: "num" }, LF.el("a", { href: "/results/" + item.id }, String(item.id))),
      LF.el("td", {}, item.time.replace("T", " ").slice(0, 19)),
      LF.el("td", {}, item.part_id),
      LF.el("td", { className: "v-" + item.verdict }, LF.verdictWord(item.verdict)),
      LF.el("td", {}, item.reasons.join("; ")),
      LF.el("td", {}, LF.el("code", { title: item.recipe_hash }, item.recipe_hash.slice(7, 19))),
      LF.el("td", {}, item.report ? LF.el("a", { href: item.report }, "report") : "—"));
  }

  async function loadTable() {
    const q = filters();
    q.set("limit", String(PAGE));
    q.set("offset", String(offset));
    const page = await LF.api("GET", "/api/results?" + q.toString());
    const body = $("results-table").querySelector("tbody");
    body.textContent = "";
    page.items.forEach(function (item) { body.appendChild(row(item)); });
    $("results-count").textContent = page.total + " part(s) match";
    $("results-count").dataset.total = String(page.total);
    $("page").textContent = page.total ? (offset + 1) + "–" + (offset + page.items.length) : "";
    $("prev").disabled = offset === 0;
    $("next").disabled = offset + page.items.length >= page.total;
    const csv = filters();
    $("export-csv").href = "/api/results/export.csv" + (csv.toString() ? "?" + csv.toString() : "");
  }

  function limitShapes(lower, upper, axis) {
    const shapes = [];
    [lower, upper].forEach(function (v) {
      if (v === null || v === undefined) { return; }
      const line = { type: "line", line: { color: "#c8161d", dash: "dash", width: 1.5 } };
      if (axis === "y") { Object.assign(line, { xref: "paper", x0: 0, x1: 1, y0: v, y1: v }); }
      else { Object.assign(line, { yref: "paper", y0: 0, y1: 1, x0: v, x1: v }); }
      shapes.push(line);
    });
    return shapes;
  }

  async function loadCharts() {
    const name = $("measurement").value;
    if (!name || !window.Plotly) { return; }
    const q = filters();
    const trend = await LF.api("GET", "/api/results/trend?measurement=" + encodeURIComponent(name)
      + "&" + q.toString());
    const unit = trend.unit || "";
    Plotly.react("trend", [{
      x: trend.times, y: trend.values, text: trend.part_ids, mode: "lines+markers", type: "scatter",
      marker: { color: trend.verdicts.map(function (v) { return v === "PASS" ? "#12833a" : "#c8161d"; }) },
      line: { color: "#8a929e", width: 1 }, hovertemplate: "%{text}<br>%{y}<extra></extra>",
    }], {
      title: { text: name + " over time" }, margin: { l: 60, r: 20, t: 40, b: 50 },
      yaxis: { title: { text: name + (unit ? " (" + unit + ")" : "") } },
      shapes: limitShapes(trend.lower, trend.upper, "y"), template: "none",
    }, PLOT);
    const summary = await LF.api("GET", "/api/results/summary?" + q.toString());
    const body = $("capability").querySelector("tbody");
    body.textContent = "";
    let hist = null;
    summary.forEach(function (group) {
      group.measurements.forEach(function (m) {
        body.appendChild(LF.el("tr", { dataset: { measurement: m.name } },
          LF.el("td", {}, LF.el("code", {}, group.recipe_hash.slice(7, 19))),
          LF.el("td", {}, m.name), LF.el("td", { className: "num" }, String(m.n)),
          LF.el("td", { className: "num" }, LF.fmt(m.mean, 6)), LF.el("td", { className: "num" }, LF.fmt(m.std, 3)),
          LF.el("td", { className: "num" }, LF.fmt(m.lower, 6)), LF.el("td", { className: "num" }, LF.fmt(m.upper, 6)),
          LF.el("td", { className: "num" }, m.yield_pct.toFixed(1)),
          LF.el("td", { className: "num cp" }, LF.fmt(m.cp, 3)), LF.el("td", { className: "num cpk" }, LF.fmt(m.cpk, 3))));
        if (m.name === name && m.histogram && hist === null) { hist = m; }
      });
    });
    if (hist) {
      const edges = hist.histogram.edges, counts = hist.histogram.counts;
      const xs = [], ys = [];
      counts.forEach(function (c, i) { xs.push(edges[i], edges[i + 1]); ys.push(c, c); });
      Plotly.react("histogram", [{ x: xs, y: ys, type: "scatter", mode: "lines", fill: "tozeroy",
        line: { color: "#1f5fbf", shape: "hv" } }], {
        title: { text: name + ": Cp " + LF.fmt(hist.cp, 3) + ", Cpk " + LF.fmt(hist.cpk, 3) },
        margin: { l: 50, r: 20, t: 40, b: 50 }, xaxis: { title: { text: name + (unit ? " (" + unit + ")" : "") } },
        yaxis: { title: { text: "parts" } }, shapes: limitShapes(hist.lower, hist.upper, "x"), template: "none",
      }, PLOT);
    } else if (window.Plotly) { Plotly.purge("histogram"); }
  }

  function report(err) { LF.toast(err.message, true); }

  document.addEventListener("DOMContentLoaded", function () {
    LF.api("GET", "/api/recipes").then(function (info) {
      info.versions.forEach(function (v) {
        $("f-recipe").appendChild(LF.el("option", { value: v.hash },
          v.name + " " + v.hash.slice(7, 19) + " (" + v.parts + ")" + (v.current ? " — in use" : "")));
      });
      info.measurements.forEach(function (m) {
        $("measurement").appendChild(LF.el("option", { value: m.name }, m.name));
      });
      loadCharts().catch(report);
    }).catch(report);
    loadTable().catch(report);
    $("filters").addEventListener("submit", function (e) {
      e.preventDefault();
      offset = 0;
      loadTable().then(loadCharts).catch(report);
    });
    $("prev").addEventListener("click", function () { offset = Math.max(0, offset - PAGE); loadTable().catch(report); });
    $("next").addEventListener("click", function () { offset += PAGE; loadTable().catch(report); });
    $("measurement").addEventListener("change", function () { loadCharts().catch(report); });
  });
})();
