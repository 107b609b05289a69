// What the dashboard pages (/teach, /training) share: element lookup, SVG elements, the
// JSON API with its error bodies turned into one line, and the page's message line.
// Loaded before each page's own script; app.js (the scene page) keeps its own.
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);

function svg(tag, attrs, parent) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, String(v));
  if (parent) parent.appendChild(el);
  return el;
}

async function api(path, options) {
  return (await apiWithHeaders(path, options)).body;
}

async function apiWithHeaders(path, options) {
  const response = await fetch(path, options);
  const body = await response.json().catch(() => null);
  if (!response.ok) {
    const error = new Error(errorText(response.status, body));
    error.status = response.status;
    throw error;
  }
  return { body, headers: response.headers };
}

function errorText(status, body) {
  // The app flattens validation errors into one string; a list (FastAPI's own shape) is
  // read too.
  const detail = body?.detail;
  if (Array.isArray(detail)) {
    return `${status}: ${detail.map((d) => `${(d.loc ?? []).slice(1).join(".")} ${d.msg}`).join("; ")}`;
  }
  return `${status}: ${detail ?? "request failed"}`;
}

function send(method, path, body) {
  return api(path, {
    method,
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body ?? {}),
  });
}

function post(path, body) {
  return send("POST", path, body);
}

function say(text, bad) {
  const el = $("message");
  el.textContent = text;
  el.className = bad ? "message bad" : "message";
}
