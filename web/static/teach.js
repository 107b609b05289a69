// The teaching dashboard: the stored views on the floor plan coloured by the chosen task's
// values (the paper's Figure 4), the views that task values most, and its teacher signals.
// Reads GET /api/map once, then polls /api/views, /api/robot and /api/tasks; teaches with
// POST /api/teach/{task}/reward|punish|undo|start|stop; creates tasks with POST /api/tasks,
// renames them with PATCH and deletes one never taught with DELETE /api/tasks/{task}.
// Helpers ($, svg, api, send, post, say) are in common.js.
"use strict";

const POLL_MS = 1000;
const VIEW_M = 0.6; // side of a view's square on the plan, metres
const SHOWN_EVENTS = 50; // signals listed, the newest
const GREY = [205, 205, 205];
const GREEN = [20, 150, 60];
const RED = [200, 40, 40];
const COLOR_SCALE_MIN = 1.0; // values within +-1 are drawn on a scale of 1, as in the scene

const two = (v) => (Math.abs(v) < 0.005 ? 0 : v).toFixed(2); // no "-0.00" for the 1e-7 starts
const state = {
  task: null, tasks: [], views: null, eventsKey: "", goalsFresh: false, picked: null,
  waiting: false, // the message says we wait for the server: clear it once it answers
};
const LOADING = "Loading the stored views (a new database lays them out first, about 10 s)…";

// ------------------------------------------------------------------ colours

function valueColor(value, scale) {
  const t = Math.max(-1, Math.min(1, (Number.isFinite(value) ? value : 0) / scale));
  const far = t >= 0 ? GREEN : RED;
  const a = Math.abs(t);
  const rgb = GREY.map((g, i) => Math.round(g + a * (far[i] - g)));
  return `rgb(${rgb.join(",")})`;
}

// ------------------------------------------------------------------ the plan

function drawMap(doc) {
  const plan = $("plan");
  const xs = [], ys = [];
  for (const w of doc.walls) xs.push(w.a[0], w.b[0]), ys.push(w.a[1], w.b[1]);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  plan.setAttribute("viewBox", `${x0 - 1} ${-(y1 + 1)} ${x1 - x0 + 2} ${y1 - y0 + 2}`);
  const rooms = svg("g", { class: "rooms" }, plan);
  for (const room of doc.rooms ?? []) {
    const points = room.polygon.map(([x, y]) => `${x},${-y}`).join(" ");
    svg("polygon", { points, class: room.kind === "corridor" ? "corridor" : "room" }, rooms);
    const cx = room.polygon.reduce((s, p) => s + p[0], 0) / room.polygon.length;
    const cy = room.polygon.reduce((s, p) => s + p[1], 0) / room.polygon.length;
    if (room.kind !== "corridor") {
      const label = svg("text", { x: cx, y: -cy, class: "room-name" }, plan);
      label.textContent = room.name;
    }
  }
  const walls = svg("g", { class: "walls" }, plan);
  const byId = {};
  for (const w of doc.walls) {
    byId[w.id] = w;
    svg("line", { x1: w.a[0], y1: -w.a[1], x2: w.b[0], y2: -w.b[1], class: w.material ?? "smooth" }, walls);
  }
  const doors = svg("g", { class: "doors" }, plan);
  for (const d of doc.doors ?? []) {
    const w = byId[d.wall];
    if (!w) continue;
    const len = Math.hypot(w.b[0] - w.a[0], w.b[1] - w.a[1]) || 1;
    const [ux, uy] = [(w.b[0] - w.a[0]) / len, (w.b[1] - w.a[1]) / len];
    const h = (d.width ?? 0.9) / 2;
    svg("line", {
      x1: d.center[0] - ux * h, y1: -(d.center[1] - uy * h),
      x2: d.center[0] + ux * h, y2: -(d.center[1] + uy * h),
      class: d.open === false ? "closed" : "open",
    }, doors);
  }
}

function addLayers() {
  // The views and the robot, above the map (drawn first, if there is one).
  const plan = $("plan");
  svg("g", { id: "plan-views" }, plan);
  const robot = svg("g", { id: "plan-robot", visibility: "hidden" }, plan);
  svg("circle", { r: 0.3, cx: 0, cy: 0 }, robot);
  svg("line", { x1: 0, y1: 0, x2: 0.5, y2: 0 }, robot);
}

function fitToViews(items) {
  // Without a map the plan is framed by the views themselves.
  if ($("plan").hasAttribute("viewBox") || !items.length) return;
  const xs = items.map((v) => v.pose.x), ys = items.map((v) => v.pose.y);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  $("plan").setAttribute("viewBox", `${x0 - 2} ${-(y1 + 2)} ${x1 - x0 + 4} ${y1 - y0 + 4}`);
}

function drawViews(views) {
  const group = $("plan-views");
  const task = state.task;
  const values = views.items.map((v) => (task ? v.values[task] : undefined));
  const finite = values.filter(Number.isFinite);
  const scale = Math.max(COLOR_SCALE_MIN, ...finite.map(Math.abs));
  const feasible = new Set(views.feasible);
  if (group.childElementCount !== views.items.length) {
    fitToViews(views.items);
    group.replaceChildren();
    for (const v of views.items) {
      const rect = svg("rect", {
        x: v.pose.x - VIEW_M / 2, y: -v.pose.y - VIEW_M / 2, width: VIEW_M, height: VIEW_M,
        rx: 0.08, "data-view": v.id, class: "view",
      }, group);
      svg("title", {}, rect);
      rect.addEventListener("click", () => {
        state.picked = v.id;
        renderPicked();
      });
    }
  }
  views.items.forEach((v, k) => {
    const rect = group.children[k];
    const value = values[k];
    rect.setAttribute("fill", valueColor(value, scale));
    rect.setAttribute("data-value", Number.isFinite(value) ? String(value) : "");
    const ring = v.id === views.target ? "view target" : feasible.has(v.id) ? "view feasible" : "view";
    rect.setAttribute("class", ring);
    const shown = Number.isFinite(value) ? value.toFixed(3) : "–";
    rect.firstChild.textContent =
      `view ${v.id} at (${v.pose.x.toFixed(1)}, ${v.pose.y.toFixed(1)}) m: ${task ?? "no task"} ${shown}`;
  });
  $("map-hint").textContent = task
    ? `${views.items.length} stored views, coloured by ${task} (scale ±${scale.toPrecision(3)})`
    : `${views.items.length} stored views; create a task to teach`;
}

function drawRobot(robot) {
  const p = Array.isArray(robot.true_pose)
    ? { x: robot.true_pose[0], y: robot.true_pose[1], theta: robot.true_pose[2] }
    : robot.true_pose;
  const el = $("plan-robot");
  if (!p || !Number.isFinite(p.x)) return;
  const deg = (-p.theta * 180) / Math.PI;
  el.setAttribute("transform", `translate(${p.x} ${-p.y}) rotate(${deg})`);
  el.setAttribute("visibility", "visible");
}

function renderPicked() {
  const view = state.views?.items.find((v) => v.id === state.picked);
  $("picked-card").hidden = !view;
  if (!view) return;
  $("picked-title").textContent = `${view.id}`;
  const img = $("picked-img");
  if (img.getAttribute("src") !== view.png) {
    img.src = view.png;
    img.alt = `panorama of stored view ${view.id}`;
  }
  const deg = ((view.pose.theta * 180) / Math.PI).toFixed(0);
  const values = Object.entries(view.values).map(([task, v]) => `${task} ${v.toFixed(3)}`);
  $("picked-values").textContent =
    `taken at (${view.pose.x.toFixed(1)}, ${view.pose.y.toFixed(1)}) m, ${deg}° (for people: the learner never reads a pose) · ` +
    (values.length ? values.join(" · ") : "no task yet");
}

// ------------------------------------------------------------------ tasks, goals, signals

function renderTasks(tasks) {
  state.tasks = tasks;
  const select = $("task");
  const names = tasks.map((t) => t.name);
  if (state.task === null || !names.includes(state.task)) state.task = names[0] ?? null;
  const key = names.join("\u0000");
  if (select.dataset.key !== key) {
    select.replaceChildren(...names.map((n) => new Option(n, n)));
    if (!names.length) select.appendChild(new Option("(no task yet)", ""));
    select.dataset.key = key;
  }
  if (state.task) select.value = state.task;
  const running = tasks.find((t) => t.running);
  $("running").textContent = running
    ? `the robot is learning ${running.name}` +
      (running.epsilon != null ? ` (explore ${running.epsilon.toFixed(2)})` : "")
    : "not running";
  for (const id of ["start", "stop", "delete", "rename", "reward", "punish", "undo"]) {
    $(id).disabled = !state.task;
  }
}

async function refreshEvents() {
  if (!state.task) {
    $("events").replaceChildren();
    return;
  }
  const { body: events, headers } = await apiWithHeaders(
    `/api/tasks/${encodeURIComponent(state.task)}/events?limit=${SHOWN_EVENTS}`);
  const total = Number(headers.get("X-Total-Count") ?? events.length);
  const key = `${state.task}:${total}:${events.at(-1)?.id ?? ""}`;
  if (key === state.eventsKey) return;
  state.eventsKey = key;
  const rows = events.slice().reverse().map((e) => {
    const tr = document.createElement("tr");
    tr.dataset.event = e.id;
    tr.className = e.kind;
    const changes = e.view_ids.slice(0, 3).map((v, i) =>
      `${v}: ${two(e.values_before[i])} → ${two(e.values_after[i])}`);
    if (e.view_ids.length > 3) changes.push(`+${e.view_ids.length - 3} more`);
    const what = e.kind === "undo" ? `undo #${e.reverts_event_id}` : `${e.kind} ${e.signal > 0 ? "+" : ""}${e.signal}`;
    for (const text of [e.id, new Date(e.created_at).toLocaleTimeString([], { hour12: false }), e.step, what,
      changes.join(", ") || "no active view"]) {
      const td = document.createElement("td");
      td.textContent = String(text);
      tr.appendChild(td);
    }
    return tr;
  });
  $("events").replaceChildren(...rows);
  $("signals-hint").textContent = total > events.length
    ? `the newest ${events.length} of ${total}` : `${total} in all, newest first`;
  state.goalsFresh = false; // a new signal: the values, and so the goal views, may have changed
}

async function refreshGoals() {
  const box = $("goals");
  if (!state.task) {
    box.replaceChildren();
    return;
  }
  if (state.goalsFresh) return; // values change only by a signal, which refreshEvents sees
  const goals = await api(`/api/tasks/${encodeURIComponent(state.task)}/goal-views?limit=3`);
  state.goalsFresh = true;
  box.replaceChildren(...goals.items.map((g, rank) => {
    const figure = document.createElement("figure");
    figure.dataset.view = g.id;
    const img = new Image();
    img.src = g.png;
    img.alt = `panorama of stored view ${g.id}`;
    const caption = document.createElement("figcaption");
    caption.textContent = `${rank + 1}. view ${g.id} · value ${g.value.toFixed(3)}`;
    figure.append(img, caption);
    return figure;
  }));
}

// ------------------------------------------------------------------ actions

function forgetShown() {
  // Another task, or this one renamed or deleted: its signals and goal views are read anew.
  state.eventsKey = "";
  state.goalsFresh = false;
}

function size() {
  return Number($("size").value);
}

function explore() {
  // An empty (or unreadable) Explore field leaves the server's default, the paper's 0.99.
  const text = $("explore").value.trim();
  return text === "" ? {} : { epsilon: Number(text) };
}

async function act(kind) {
  if (!state.task) return say("Create a task first.", true);
  const path = `/api/teach/${encodeURIComponent(state.task)}/${kind}`;
  try {
    const body = kind === "reward" || kind === "punish" ? { value: size() }
      : kind === "start" ? explore() : undefined;
    const result = await post(path, body);
    if (kind === "start") {
      say(`Started ${result.task} (explore ${result.epsilon}): the robot is in ${result.mode} mode.`);
    } else if (kind === "stop") {
      say(`Stopped ${result.task}: the robot is in ${result.mode} mode.`);
    } else if (kind === "undo") {
      say(`Undid event #${result.reverts_event_id} (event #${result.id}).`);
    } else {
      const n = result.view_ids.length;
      say(`${kind === "reward" ? "Rewarded" : "Punished"} ${state.task} by ${Math.abs(result.signal)}: ` +
        `${n} view(s) updated (event #${result.id}).` +
        (n ? "" : " No view is feasible here: nothing learned."));
    }
  } catch (error) {
    say(error.message, true);
  }
  await poll();
}

async function createTask() {
  const name = $("new-task").value.trim();
  try {
    const task = await post("/api/tasks", { name });
    state.task = task.name;
    $("new-task").value = "";
    say(`Created task ${task.name}.`);
  } catch (error) {
    say(error.message, true);
  }
  await poll();
}

async function renameTask() {
  if (!state.task) return say("Create a task first.", true);
  const name = $("new-task").value.trim();
  if (!name) return say("Type the task's new name in the name field first.", true);
  const old = state.task; // a poll while the PATCH is under way may already pick the new name
  try {
    const task = await send("PATCH", `/api/tasks/${encodeURIComponent(old)}`, { name });
    say(`Renamed ${old} to ${task.name}; its values and signals stay.`);
    state.task = task.name;
    forgetShown();
    $("new-task").value = "";
  } catch (error) {
    say(error.message, true);
  }
  await poll();
}

async function deleteTask() {
  // No confirmation: only a task never taught can be deleted, so no signal is ever lost.
  if (!state.task) return say("Create a task first.", true);
  const name = state.task;
  try {
    await api(`/api/tasks/${encodeURIComponent(name)}`, { method: "DELETE" });
    say(`Deleted task ${name}.`);
    state.task = null;
    forgetShown();
  } catch (error) {
    say(error.message, true);
  }
  await poll();
}

function wire() {
  for (const kind of ["reward", "punish", "undo", "start", "stop"]) {
    $(kind).addEventListener("click", () => act(kind));
  }
  $("create").addEventListener("click", createTask);
  $("rename").addEventListener("click", renameTask);
  $("delete").addEventListener("click", deleteTask);
  $("new-task").addEventListener("keydown", (e) => {
    if (e.key === "Enter") createTask();
  });
  $("task").addEventListener("change", () => {
    state.task = $("task").value || null;
    forgetShown();
    poll();
  });
  document.addEventListener("keydown", (e) => {
    // Letters mean nothing in the size field, so the keys work there too; not in a text field.
    const el = document.activeElement;
    const typing = el?.tagName === "SELECT" || (el?.tagName === "INPUT" && el.type !== "number");
    if (e.ctrlKey || e.metaKey || e.altKey || typing) return;
    const kind = { r: "reward", p: "punish", u: "undo" }[e.key.toLowerCase()];
    if (kind) {
      e.preventDefault();
      act(kind);
    }
  });
}

// ------------------------------------------------------------------ polling

let polling = false;

async function poll() {
  if (polling) return;
  polling = true;
  try {
    const [tasks, views, robot] = await Promise.all([
      api("/api/tasks"), api("/api/views"), api("/api/robot"),
    ]);
    renderTasks(tasks);
    state.views = views;
    drawViews(views);
    renderPicked();
    drawRobot(robot);
    if (state.waiting) say(""); // the first load, or the server is back
    state.waiting = false;
    await refreshEvents();
    await refreshGoals();
    document.body.dataset.ready = "true";
  } catch (error) {
    if (error.status === 404) {
      // The chosen task was renamed or deleted meanwhile (here, while this poll was under
      // way, or in another tab): not a fault; the next poll lists the tasks as they are.
      forgetShown();
    } else {
      say(`Cannot reach the server: ${error.message}`, true);
      state.waiting = true;
    }
  } finally {
    polling = false;
  }
}

async function main() {
  wire();
  try {
    drawMap(await api("/api/map"));
  } catch (error) {
    say(`No floor plan: ${error.message}`, true);
  }
  addLayers();
  if (!$("message").textContent) {
    say(LOADING);
    state.waiting = true;
  }
  await poll();
  setInterval(poll, POLL_MS);
}

main();
