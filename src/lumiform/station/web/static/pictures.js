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

  function box(svg, region, cls, label) {
    const x0 = Math.min(region[0], region[2]), x1 = Math.max(region[0], region[2]);
    const y0 = Math.min(region[1], region[3]), y1 = Math.max(region[1], region[3]);
    const rect = svgEl("rect", { x: x0, y: -y1, width: x1 - x0, height: y1 - y0, class: cls });
    svg.appendChild(rect);
    if (label) {
      const size = svg.viewBox.baseVal.width / 45;  /* about 12 px on a 540 px picture */
      const t = svgEl("text", { x: x0 + size / 4, y: -y1 - size / 4, "font-size": size,
        "stroke-width": size / 6 });
      t.textContent = label;
      svg.appendChild(t);
    }
    return rect;
  }

  function outline(svg, overlay) {
    (overlay.regions || []).forEach(function (r) {
      box(svg, r.region_mm, "region " + r.kind, r.name);
    });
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

  return { show: show, box: box, frame: frame, outline: outline, svgEl: svgEl };
})();
