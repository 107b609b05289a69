// The status sidebar: polls GET /api/robot and GET /api/health once a second.
// The 3D scene and the control panel live in the viser iframe (served under /viser/).
"use strict";

const POLL_MS = 1000;
const SONAR_MAX_M = 6.5;
const SONAR_CONE_DEG = 25;
const SONAR_PX = 60; // radius of the sonar picture at the maximum range
const DIRECTIONS = ["front", "left", "back", "right"];
const FEATURES = ["wall", "opening", "door", "undefined"];

const $ = (id) => document.getElementById(id);
const fmt = (value, digits) => (Number.isFinite(value) ? value.toFixed(digits) : "–");
const degrees = (rad) => (rad * 180) / Math.PI;

function setText(id, text) {
  const el = $(id);
  if (el && el.textContent !== text) el.textContent = text;
}

function featureName(value) {
  return typeof value === "number" ? FEATURES[value] ?? "undefined" : String(value ?? "–");
}

function oracleByDirection(oracle) {
  // The API gives {front: "wall", ...}; accept a list in DIRECTIONS order too.
  if (Array.isArray(oracle)) return Object.fromEntries(DIRECTIONS.map((d, i) => [d, oracle[i]]));
  return oracle ?? {};
}

function pose(p) {
  if (Array.isArray(p)) return { x: p[0], y: p[1], theta: p[2] };
  return p ?? { x: NaN, y: NaN, theta: NaN };
}

function renderRobot(robot) {
  setText("step", String(robot.step));
  const mode = robot.paused ? "paused" : robot.mode;
  const badge = $("mode");
  badge.className = `stat-value badge ${mode}`;
  setText("mode", mode);
  setText("rate", robot.paused ? "–" : `${fmt(robot.achieved_hz, 0)} / ${robot.rate_hz} Hz`);
  setText("seed", String(robot.seed));

  const t = pose(robot.true_pose);
  const o = pose(robot.odometric_pose);
  setText("tx", fmt(t.x, 2));
  setText("ty", fmt(t.y, 2));
  setText("tt", fmt(degrees(t.theta), 0));
  setText("ox", fmt(o.x, 2));
  setText("oy", fmt(o.y, 2));
  setText("ot", fmt(degrees(o.theta), 0));
  setText("drift", `${fmt(Math.hypot(t.x - o.x, t.y - o.y), 2)} m`);

  const oracle = oracleByDirection(robot.oracle);
  for (const direction of DIRECTIONS) {
    const name = featureName(oracle[direction]);
    const el = $(`f-${direction}`);
    el.className = `feature ${name}`;
    setText(`f-${direction}`, name);
  }
  renderSonar(robot.sonar ?? [], robot.specular ?? []);
}

function renderSonar(ranges, specular) {
  // Robot frame: sonar k points at k * 2pi/16 counter-clockwise from forward;
  // drawn with forward up and left to the left.
  const svg = $("sonar");
  const n = ranges.length || 16;
  const half = ((SONAR_CONE_DEG / 2) * Math.PI) / 180;
  const point = (angle, r) => [(-Math.sin(angle) * r).toFixed(1), (-Math.cos(angle) * r).toFixed(1)];
  let wedges = "";
  for (let k = 0; k < n; k++) {
    const reading = ranges[k];
    const noEcho = reading === null || !Number.isFinite(reading) || reading >= SONAR_MAX_M - 1e-6;
    const r = (Math.min(noEcho ? SONAR_MAX_M : reading, SONAR_MAX_M) / SONAR_MAX_M) * SONAR_PX;
    const angle = (k * 2 * Math.PI) / n;
    const colour = specular[k] ? "#e74c3c" : noEcho ? "#b4b4b4" : "#27ae60";
    const [x1, y1] = point(angle - half, r);
    const [x2, y2] = point(angle + half, r);
    wedges += `<path d="M0 0 L${x1} ${y1} A${r.toFixed(1)} ${r.toFixed(1)} 0 0 0 ${x2} ${y2} Z" fill="${colour}" fill-opacity="0.35" stroke="${colour}" stroke-width="0.8"/>`;
  }
  svg.innerHTML =
    `<circle r="${SONAR_PX}" fill="none" stroke="#e3e6ea" stroke-dasharray="2 3"/>` +
    `<circle r="${SONAR_PX / 2}" fill="none" stroke="#eef0f2"/>` +
    wedges +
    `<circle r="6" fill="#34495e"/><path d="M0 -9 L3 -3 L-3 -3 Z" fill="#f2c40f"/>`;
}

function setHealth(state, text) {
  const el = $("health");
  el.className = `pill pill-${state}`;
  setText("health", text);
}

async function getJson(url) {
  const response = await fetch(url, { cache: "no-store" });
  if (!response.ok) {
    let detail = `${response.status}`;
    try {
      detail = (await response.json()).detail ?? detail;
    } catch (_) {
      /* not JSON */
    }
    throw new Error(detail);
  }
  return response.json();
}

async function poll() {
  const [robot, health] = await Promise.allSettled([getJson("/api/robot"), getJson("/api/health")]);
  if (robot.status === "fulfilled") renderRobot(robot.value);
  if (health.status === "fulfilled") {
    const h = health.value;
    setHealth(h.sim_running ? "ok" : "wait", h.sim_running ? "live" : "sim stopped");
  } else {
    setHealth("bad", `offline: ${health.reason.message}`);
  }
}

async function loop() {
  try {
    await poll();
  } finally {
    setTimeout(loop, POLL_MS);
  }
}

loop();
