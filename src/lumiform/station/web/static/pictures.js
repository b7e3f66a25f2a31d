/* A part's height or deviation picture with its outlines: defects, measurement and rule regions. */
"use strict";
window.LFPictures = (function () {
  const SVG = "http://www.w3.org/2000/svg";

  function svgEl(tag, attrs) {
    const node = document.createElementNS(SVG, tag);
    Object.keys(attrs).forEach(function (k) { node.setAttribute(k, attrs[k]); });
    return node;
  }

  /* extent_mm = [x_left, x_right, y_bottom, y_top]; the SVG runs in mm with y flipped */
  function frame(extent) {
    const svg = svgEl("svg", {
      viewBox: [extent[0], -extent[3], extent[1] - extent[0], extent[3] - extent[2]].join(" "),
      preserveAspectRatio: "none",
    });
    return svg;
  }

  function box(svg, region, cls, text) {
    const x0 = Math.min(region[0], region[2]), x1 = Math.max(region[0], region[2]);
    const y0 = Math.min(region[1], region[3]), y1 = Math.max(region[1], region[3]);
    const rect = svgEl("rect", { x: x0, y: -y1, width: x1 - x0, height: y1 - y0, class: cls });
    svg.appendChild(rect);
    if (text) { label(svg, x0, y1, text); }
    return rect;
  }

  function label(svg, x, y, text) {
    const size = svg.viewBox.baseVal.width / 45;  /* about 12 px on a 540 px picture */
    /* labels at one corner (a measurement and a rule on one region) stack upwards */
    const key = x.toFixed(2) + "," + y.toFixed(2);
    svg.lfLabels = svg.lfLabels || {};
    const n = svg.lfLabels[key] || 0;
    svg.lfLabels[key] = n + 1;
    const t = svgEl("text", { x: x + size / 4, y: -y - size / 4 - n * size * 1.1, "font-size": size,
      "stroke-width": size / 6 });
    t.textContent = text;
    svg.appendChild(t);
  }

  function polygon(svg, corners, cls, text) {
    const node = svgEl("polygon", { class: cls,
      points: corners.map(function (p) { return p[0] + "," + (-p[1]); }).join(" ") });
    svg.appendChild(node);
    if (text) {
      const top = corners.reduce(function (a, b) { return b[1] > a[1] ? b : a; });
      label(svg, top[0], top[1], text);
    }
    return node;
  }

  function line(svg, ends, cls, text) {
    const node = svgEl("line", { class: cls, x1: ends[0], y1: -ends[1], x2: ends[2], y2: -ends[3] });
    svg.appendChild(node);
    if (text) { label(svg, ends[0], ends[1], text); }
    return node;
  }

  function shape(svg, r, cls) {
    if (r.polygon_mm) { return polygon(svg, r.polygon_mm, cls, r.name); }
    if (r.line_mm) { return line(svg, r.line_mm, cls + " line", r.name); }
    return box(svg, r.region_mm, cls, r.name);
  }

  function outline(svg, overlay) {
    (overlay.regions || []).forEach(function (r) { shape(svg, r, "region " + r.kind); });
    (overlay.defects || []).forEach(function (d) {
      box(svg, d.bbox_mm, "defect" + (d.counted ? "" : " uncounted"), String(d.number));
    });
  }

  /* Show picture `kind` ("height" / "deviation") of part summary `part` in element `id`. */
  async function show(id, part, kind) {
    const holder = document.getElementById(id);
    if (!holder) { return null; }
    holder.textContent = "";
    if (!part || !part.pictures || !part.pictures[kind]) {
      holder.appendChild(document.createTextNode(kind === "deviation"
        ? "no deviation (the recipe has no reference)" : "no picture"));
      return null;
    }
    const img = new Image();
    img.alt = kind + " map of part " + part.part_id;
    img.src = part.pictures[kind];
    holder.appendChild(img);
    const overlay = await fetch(part.pictures.overlay, { credentials: "same-origin" })
      .then(function (r) { return r.ok ? r.json() : null; });
    if (overlay) {
      const svg = frame(overlay.extent_mm);
      outline(svg, overlay);
      holder.appendChild(svg);
      holder.dataset.partId = String(part.id);
      return { svg: svg, overlay: overlay, img: img };
    }
    return null;
  }

  return { show: show, box: box, polygon: polygon, line: line, shape: shape, frame: frame,
    outline: outline, svgEl: svgEl };
})();
