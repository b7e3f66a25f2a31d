/* The Teach page: draw regions on the reference with the mouse, edit limits, preview, save. */
"use strict";
(function () {
  const $ = function (id) { return document.getElementById(id); };
  const TOOLS = {  /* what each drawn shape can measure (the recipe's region and line tools) */
    rectangle: ["flatness", "Sa", "Sq", "Sp", "Sv", "Sz", "Ssk", "Sku"],
    polygon: ["flatness", "Sa", "Sq", "Sp", "Sv", "Sz", "Ssk", "Sku"],
    line: ["profile_height"],
  };
  const HINTS = {
    rectangle: "drag a rectangle on the map",
    polygon: "click the corners; double-click (or click the first corner) to close",
    line: "drag the line of the profile",
  };
  const draft = { measurements: [], defect_rules: [], limits: [], remove: [] };
  let tool = "rectangle", svg = null, drawing = null, pending = null, recipe = null;

  function toMm(event) {
    const pt = svg.createSVGPoint();
    pt.x = event.clientX;
    pt.y = event.clientY;
    const p = pt.matrixTransform(svg.getScreenCTM().inverse());
    return [Math.round(p.x * 100) / 100, Math.round(-p.y * 100) / 100];
  }

  function clearDrawing() {
    if (drawing && drawing.node) { drawing.node.remove(); }
    drawing = null;
  }

  function redraw(node, shape) {
    const pts = shape.points;
    if (shape.kind === "rectangle") {
      const a = pts[0], b = pts[1] || pts[0];
      node.setAttribute("x", Math.min(a[0], b[0]));
      node.setAttribute("y", -Math.max(a[1], b[1]));
      node.setAttribute("width", Math.abs(b[0] - a[0]));
      node.setAttribute("height", Math.abs(b[1] - a[1]));
    } else if (shape.kind === "line") {
      const a = pts[0], b = pts[1] || pts[0];
      node.setAttribute("x1", a[0]); node.setAttribute("y1", -a[1]);
      node.setAttribute("x2", b[0]); node.setAttribute("y2", -b[1]);
    } else {
      node.setAttribute("points", pts.map(function (p) { return p[0] + "," + (-p[1]); }).join(" "));
    }
  }

  function startShape(kind, at) {
    const tag = kind === "rectangle" ? "rect" : kind === "line" ? "line" : "polyline";
    drawing = { kind: kind, points: [at, at], node: LFPictures.svgEl(tag, { class: "draft" }) };
    svg.appendChild(drawing.node);
    redraw(drawing.node, drawing);
  }

  function finishShape() {
    const shape = { kind: drawing.kind, points_mm: drawing.points.slice() };
    if (shape.kind === "polygon") { shape.points_mm.pop(); }  /* the point under the cursor */
    const p = shape.points_mm;
    const tiny = shape.kind === "polygon" ? p.length < 3
      : Math.hypot(p[1][0] - p[0][0], p[1][1] - p[0][1]) < 0.5;
    if (tiny) { clearDrawing(); return; }
    if (shape.kind === "polygon") {
      const poly = LFPictures.svgEl("polygon", { class: "draft" });
      redraw(poly, { kind: "polygon", points: p });
      drawing.node.replaceWith(poly);
      drawing.node = poly;
    }
    pending = { shape: shape, node: drawing.node };
    drawing = null;
    openForm(shape);
  }

  function openForm(shape) {
    $("new-region").hidden = false;
    $("new-kind-label").textContent = shape.kind === "line" ? "line profile" : shape.kind;
    $("new-name").value = shape.kind + " " + (draft.measurements.length + draft.defect_rules.length + 1);
    ["new-nominal", "new-tol", "new-max"].forEach(function (id) { $(id).value = ""; });
    const select = $("new-tool");
    select.textContent = "";
    TOOLS[shape.kind].forEach(function (t) { select.appendChild(LF.el("option", { value: t }, t)); });
    $("new-what").disabled = shape.kind === "line";
    if (shape.kind === "line") { $("new-what").value = "measurement"; }
    switchWhat();
    $("new-shape").textContent = shape.kind + ": " + shape.points_mm.map(function (q) {
      return "(" + q[0].toFixed(2) + ", " + q[1].toFixed(2) + ")";
    }).join(" ") + " mm";
    $("new-name").focus({ preventScroll: true });
  }

  function switchWhat() {
    const rule = $("new-what").value === "defect_rule";
    $("measurement-fields").hidden = rule;
    $("rule-fields").hidden = !rule;
  }

  function number(id) {
    const v = $(id).value;
    return v === "" ? null : Number(v);
  }

  function addPending() {
    if (!pending) { return; }
    const name = $("new-name").value.trim();
    if (!name) { LF.toast("give the new region a name", true); return; }
    if ($("new-what").value === "defect_rule") {
      draft.defect_rules.push({ name: name, shape: pending.shape, threshold_mm: number("new-threshold"),
        min_area_mm2: number("new-area"), max_count: number("new-count") || 0 });
    } else {
      const m = { name: name, tool: $("new-tool").value, shape: pending.shape };
      if (number("new-max") !== null) { m.max = number("new-max"); }
      if (number("new-nominal") !== null) { m.nominal = number("new-nominal"); m.tol = number("new-tol"); }
      draft.measurements.push(m);
    }
    pending.node.setAttribute("class", "region measurement");
    pending = null;
    $("new-region").hidden = true;
    showDraft();
  }

  function showDraft() {
    const list = $("draft-list");
    list.textContent = "";
    const items = [];
    draft.measurements.forEach(function (m, i) {
      items.push(["measurement " + m.name + " (" + m.tool + ", " + m.shape.kind + ")", function () { draft.measurements.splice(i, 1); }]);
    });
    draft.defect_rules.forEach(function (r, i) {
      items.push(["defect rule " + r.name + " (" + r.shape.kind + ")", function () { draft.defect_rules.splice(i, 1); }]);
    });
    draft.limits.forEach(function (l, i) {
      items.push(["limits of " + l.name + ": " + JSON.stringify(l), function () { draft.limits.splice(i, 1); }]);
    });
    draft.remove.forEach(function (n, i) {
      items.push(["remove " + n, function () { draft.remove.splice(i, 1); }]);
    });
    if (!items.length) { list.appendChild(LF.el("li", { className: "meta" }, "No changes yet.")); }
    items.forEach(function (item) {
      const drop = LF.el("button", { type: "button", className: "small" }, "drop");
      drop.addEventListener("click", function () { item[1](); showDraft(); });
      list.appendChild(LF.el("li", {}, item[0], drop));
    });
  }

  function limitInput(value) {
    return LF.el("input", { type: "number", step: "any", value: value === null || value === undefined ? "" : String(value) });
  }

  function showRecipe(info) {
    recipe = info;
    $("recipe-name").textContent = info.name;
    $("recipe-hash").textContent = info.hash;
    const body = $("recipe-measurements").querySelector("tbody");
    body.textContent = "";
    info.measurements.forEach(function (m) {
      const tol = m.nominal !== null && m.lower !== null && m.upper !== null
        ? Math.round((m.upper - m.nominal) * 1e6) / 1e6 : null;
      const nominal = limitInput(m.nominal), plus = limitInput(tol);
      const low = limitInput(m.nominal === null ? m.lower : null), high = limitInput(m.nominal === null ? m.upper : null);
      const apply = LF.el("button", { type: "button", className: "small" }, "change");
      apply.addEventListener("click", function () {
        const edit = { name: m.name };
        [["nominal", nominal], ["tol", plus], ["min", low], ["max", high]].forEach(function (pair) {
          if (pair[1].value !== "") { edit[pair[0]] = Number(pair[1].value); }
        });
        draft.limits = draft.limits.filter(function (l) { return l.name !== m.name; });
        draft.limits.push(edit);
        showDraft();
      });
      const remove = LF.el("button", { type: "button", className: "small" }, "remove");
      remove.addEventListener("click", function () {
        if (draft.remove.indexOf(m.name) < 0) { draft.remove.push(m.name); showDraft(); }
      });
      body.appendChild(LF.el("tr", { dataset: { measurement: m.name } },
        LF.el("td", {}, m.name), LF.el("td", {}, m.tool), LF.el("td", {}, nominal),
        LF.el("td", {}, plus), LF.el("td", {}, low), LF.el("td", {}, high),
        LF.el("td", {}, apply, remove)));
    });
  }

  function bindDrawing() {
    svg.addEventListener("mousedown", function (e) {
      if (e.button !== 0 || pending) { return; }
      const at = toMm(e);
      if (tool === "polygon") {
        if (!drawing) { startShape("polygon", at); return; }
        const first = drawing.points[0];
        const size = svg.viewBox.baseVal.width / 60;
        if (drawing.points.length > 3 && Math.hypot(at[0] - first[0], at[1] - first[1]) < size) {
          finishShape();
          return;
        }
        drawing.points[drawing.points.length - 1] = at;
        drawing.points.push(at);
        redraw(drawing.node, drawing);
        return;
      }
      startShape(tool, at);
    });
    svg.addEventListener("mousemove", function (e) {
      const at = toMm(e);
      $("cursor-mm").textContent = "cursor (" + at[0].toFixed(2) + ", " + at[1].toFixed(2) + ") mm";
      if (!drawing) { return; }
      drawing.points[drawing.points.length - 1] = at;
      redraw(drawing.node, drawing);
    });
    svg.addEventListener("mouseup", function (e) {
      if (drawing && tool !== "polygon") {
        drawing.points[1] = toMm(e);
        finishShape();
      }
    });
    svg.addEventListener("dblclick", function () {
      if (drawing && tool === "polygon") {
        drawing.points.pop();  /* the double-click's second corner */
        finishShape();
      }
    });
  }

  function report(err) { LF.toast(err.message, true); }

  function showVersions() {
    return LF.api("GET", "/api/recipes").then(function (r) {
      const box = $("recipe-versions");
      box.textContent = "";
      $("recipe-file").textContent = r.file;
      r.archived.forEach(function (v, k) {
        if (k) { box.appendChild(document.createTextNode(", ")); }
        box.appendChild(LF.el("code", { className: v.current ? "current" : "", title: v.saved_utc }, v.hash.slice(7, 19) + (v.current ? " (in use)" : "")));
      });
    });
  }

  function showPicks(parts) {
    const box = $("pick-parts");
    box.textContent = "";
    parts.forEach(function (p) {
      const input = LF.el("input", { type: "checkbox", value: String(p.id), checked: p.verdict === "PASS" });
      box.appendChild(LF.el("label", { className: "pick v-" + p.verdict }, input, " " + p.part_id + " (" + LF.verdictWord(p.verdict) + ")"));
    });
  }

  function buildModel() {
    const ids = Array.from(document.querySelectorAll("#pick-parts input:checked")).map(function (i) { return Number(i.value); });
    const button = $("build-model");
    button.disabled = true;
    $("taught").textContent = "building the model from " + ids.length + " parts …";
    LF.api("POST", "/api/teach/model", { ids: ids }).then(function (r) {
      $("taught").textContent = "taught " + r.recipe + ": " + r.recipe_hash + " (model " + r.model + ")";
      $("taught").dataset.hash = r.recipe_hash;
      const table = $("proposals");
      table.hidden = false;
      const body = table.querySelector("tbody");
      body.textContent = "";
      r.proposals.forEach(function (p) {
        body.appendChild(LF.el("tr", {}, LF.el("td", {}, p.name), LF.el("td", {}, LF.fmt(p.mean) + " " + p.unit),
          LF.el("td", {}, LF.fmt(p.sigma)), LF.el("td", {}, LF.fmt(p.tolerance)), LF.el("td", {}, p.basis)));
      });
      LF.toast("new recipe version " + r.recipe_hash.slice(0, 19));
      return LF.api("GET", "/api/teach/recipe").then(showRecipe).then(showVersions);
    }).catch(function (err) { $("taught").textContent = ""; report(err); }).then(function () { button.disabled = false; });
  }

  async function loadReference() {
    const parts = await LF.api("GET", "/api/teach/parts?limit=30");
    showPicks(parts);
    const good = parts.filter(function (p) { return p.verdict === "PASS"; });
    const part = good[0] || parts[0];
    if (!part) {
      $("pic-height").textContent = "No stored part yet: inspect a part on the Run page first.";
      return;
    }
    $("reference-part").textContent = "part " + part.part_id + " (" + LF.verdictWord(part.verdict) + ")";
    const shown = await LFPictures.show("pic-height", part, "height");
    if (shown) {
      svg = shown.svg;
      bindDrawing();
      document.body.dataset.teachReady = "yes";
    }
  }

  document.addEventListener("DOMContentLoaded", function () {
    LF.api("GET", "/api/teach/recipe").then(showRecipe).catch(report);
    showVersions().catch(report);
    loadReference().catch(report);
    $("build-model").addEventListener("click", buildModel);
    document.querySelectorAll("[data-tool]").forEach(function (b) {
      b.addEventListener("click", function () {
        clearDrawing();
        tool = b.dataset.tool;
        document.querySelectorAll("[data-tool]").forEach(function (o) { o.classList.toggle("active", o === b); });
        $("tool-hint").textContent = HINTS[tool];
      });
    });
    $("new-what").addEventListener("change", switchWhat);
    $("add-region").addEventListener("click", addPending);
    $("cancel-region").addEventListener("click", function () {
      if (pending) { pending.node.remove(); pending = null; }
      $("new-region").hidden = true;
    });
    $("preview").addEventListener("click", function () {
      const button = $("preview");
      button.disabled = true;
      LF.api("POST", "/api/teach/preview", { draft: draft, limit: 6 }).then(function (r) {
        const table = $("preview-table");
        table.hidden = false;
        const body = table.querySelector("tbody");
        body.textContent = "";
        r.parts.forEach(function (p) {
          body.appendChild(LF.el("tr", { className: p.verdict === "PASS" ? "pass" : "fail", dataset: { id: String(p.id) } },
            LF.el("td", {}, p.part_id), LF.el("td", { className: "v-" + p.stored }, LF.verdictWord(p.stored)),
            LF.el("td", { className: "v-" + p.verdict }, p.verdict ? LF.verdictWord(p.verdict) : "—"),
            LF.el("td", {}, p.error || p.reasons.join("; "))));
        });
        $("saved").textContent = "draft " + r.recipe_hash.slice(0, 19) + " (not saved)";
      }).catch(report).then(function () { button.disabled = false; });
    });
    $("save").addEventListener("click", function () {
      LF.api("POST", "/api/recipes", draft).then(function (r) {
        $("saved").textContent = "saved " + r.file + ": " + r.hash + " (was " + r.previous_hash.slice(0, 19) + ")";
        $("saved").dataset.hash = r.hash;
        draft.measurements = []; draft.defect_rules = []; draft.limits = []; draft.remove = [];
        showDraft();
        LF.toast("new recipe version " + r.hash.slice(0, 19));
        return LF.api("GET", "/api/teach/recipe").then(showRecipe).then(showVersions);
      }).catch(report);
    });
    showDraft();
  });
})();
