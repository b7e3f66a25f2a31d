/* lumiform station: what every page shares (API calls with the CSRF token, events, DOM). */
"use strict";
window.LF = (function () {
  function csrf() {
    const meta = document.querySelector('meta[name="csrf-token"]');
    return meta ? meta.content : "";
  }

  async function api(method, url, body, options) {
    const opts = {
      method: method,
      credentials: "same-origin",
      headers: { "X-CSRF-Token": csrf(), Accept: "application/json" },
    };
    if (options && options.form) {
      opts.body = options.form;
    } else if (body !== undefined) {
      opts.body = JSON.stringify(body);
      opts.headers["Content-Type"] = "application/json";
    } else if (method !== "GET") {
      opts.body = "{}";
      opts.headers["Content-Type"] = "application/json";
    }
    const response = await fetch(url, opts);
    const type = response.headers.get("content-type") || "";
    const data = type.indexOf("json") >= 0 ? await response.json() : await response.text();
    if (!response.ok) {
      let message = String(response.status);
      if (data && data.detail) {
        message = typeof data.detail === "string" ? data.detail
          : data.detail.map(function (d) { return (d.loc || []).join(".") + ": " + d.msg; }).join("; ");
      }
      const err = new Error(message);
      err.status = response.status;
      throw err;
    }
    return data;
  }

  let toastTimer = null;
  function toast(text, bad) {
    const box = document.getElementById("toast");
    if (!box) { return; }
    box.textContent = text;
    box.className = "show" + (bad ? " bad" : "");
    clearTimeout(toastTimer);
    toastTimer = setTimeout(function () { box.className = ""; }, bad ? 7000 : 3000);
  }

  function events(handlers) {
    const source = new EventSource("/api/events");
    const dot = document.getElementById("connection");
    if (dot) { dot.hidden = false; }
    source.onopen = function () { if (dot) { dot.className = "conn live"; } };
    source.onerror = function () { if (dot) { dot.className = "conn"; } };
    Object.keys(handlers).forEach(function (kind) {
      source.addEventListener(kind, function (e) { handlers[kind](JSON.parse(e.data)); });
    });
    return source;
  }

  /* el("td", {className: "num"}, "text", child) — text goes in as text, never as HTML */
  function el(tag, attrs) {
    const node = document.createElement(tag);
    Object.keys(attrs || {}).forEach(function (key) {
      if (key === "dataset") { Object.assign(node.dataset, attrs[key]); }
      else if (key in node) { node[key] = attrs[key]; }
      else { node.setAttribute(key, attrs[key]); }
    });
    for (let i = 2; i < arguments.length; i++) {
      const child = arguments[i];
      if (child === null || child === undefined) { continue; }
      node.appendChild(typeof child === "string" || typeof child === "number"
        ? document.createTextNode(String(child)) : child);
    }
    return node;
  }

  function fmt(value, digits) {
    if (value === null || value === undefined || Number.isNaN(value)) { return "—"; }
    return Number(value).toPrecision(digits || 5).replace(/\.?0+(e|$)/, "$1");
  }

  function verdictWord(verdict) { return verdict === "PASS" ? "OK" : "NG"; }

  document.addEventListener("DOMContentLoaded", function () {
    const out = document.getElementById("logout");
    if (out) {
      out.addEventListener("click", function () {
        api("POST", "/logout").catch(function () { return null; })
          .then(function () { window.location.href = "/login"; });
      });
    }
  });

  return { api: api, toast: toast, events: events, el: el, fmt: fmt, verdictWord: verdictWord };
})();
