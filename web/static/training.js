// The training dashboard: every detector-training run, newest first; the chosen run's
// accuracy and loss by epoch, its model's validation confusion matrix, Cancel and Promote.
// Starts runs with POST /api/jobs; polls GET /api/jobs and GET /api/models (and, every
// few seconds, GET /api/jobs/examples: what each kind would train on); reads a
// finished run once (GET /api/jobs/{id}) and follows a queued or running one through its
// server-sent events (GET /api/jobs/{id}/events), so a long run is not re-read whole every
// second. Helpers are in common.js.
"use strict";

const POLL_MS = 1000;
const FINISHED = new Set(["completed", "failed", "cancelled"]);

const state = { runs: [], models: [], picked: null, detail: null, detailKey: "" };

const pct = (v) => (Number.isFinite(v) ? `${(100 * v).toFixed(1)}%` : "–");

// ------------------------------------------------------------------ the runs

function modelOf(run) {
  return state.models.find((m) => m.run_id === run.id) ?? null;
}

function renderRuns(page) {
  state.runs = page.items;
  const rows = page.items.map((run) => {
    const tr = document.createElement("tr");
    tr.dataset.run = run.id;
    tr.className = `run ${run.status}${run.id === state.picked ? " picked" : ""}`;
    const model = modelOf(run);
    const modelText = model ? `#${model.id}${model.live ? " (live)" : model.promoted ? " (promoted)" : ""}` : "–";
    for (const text of [run.id, run.kind, run.status, run.n_examples, run.epochs_run,
      pct(run.best_val_accuracy), modelText]) {
      const td = document.createElement("td");
      td.textContent = String(text);
      tr.appendChild(td);
    }
    tr.addEventListener("click", () => pick(run.id));
    return tr;
  });
  if (!rows.length) {
    const tr = document.createElement("tr");
    const td = document.createElement("td");
    td.colSpan = 7;
    td.className = "empty";
    td.textContent = "No run yet: start one above. Its curves and confusion matrix show here.";
    tr.appendChild(td);
    rows.push(tr);
  }
  $("runs").replaceChildren(...rows);
  $("runs-hint").textContent = page.total > page.items.length
    ? `the newest ${page.items.length} of ${page.total}; click one` : `${page.total} in all; click one`;
  if (state.picked === null && page.items.length) pick(page.items[0].id);
}

function pick(id) {
  state.picked = id;
  state.detailKey = "";
  for (const tr of $("runs").children) tr.classList.toggle("picked", Number(tr.dataset.run) === id);
  refreshDetail();
}

// ------------------------------------------------------------------ the chosen run

async function refreshDetail() {
  const summary = state.runs.find((r) => r.id === state.picked);
  if (!summary) return;
  const key = `${summary.id}:${summary.status}:${summary.model_id}`;
  if (key === state.detailKey) return renderModel(summary);
  const run = await api(`/api/jobs/${summary.id}`);
  if (run.id !== state.picked) return; // another run was clicked meanwhile
  state.detailKey = key;
  state.detail = run;
  $("run-card").hidden = false;
  $("run-title").textContent = `#${run.id} · ${run.kind}`;
  const c = run.config ?? {};
  $("run-config").textContent = ["model", "optimizer", "lr", "hidden", "epochs", "patience", "seed"]
    .filter((k) => c[k] !== undefined && c[k] !== null)
    .map((k) => `${k} ${c[k]}`).join(" · ") + ` · ${run.n_examples} examples`;
  $("cancel").disabled = FINISHED.has(run.status);
  if (FINISHED.has(run.status)) {
    stopFollowing();
    showStatus(run.status, run.error ?? (run.stop_reason !== run.status ? run.stop_reason : null),
      run.epochs_run);
    drawCurves(run.epochs);
  } else {
    follow(run);
  }
  renderModel(run);
}

function showStatus(status, why, epochs) {
  $("run-status").textContent = `${status}${why ? ` (${why})` : ""} · ${epochs} epoch(s)`;
}

// ------------------------------------------------------------------ following a run

let source = null; // the EventSource of the run being followed
let drawPending = false;

function follow(run) {
  if (source?.runId === run.id) return;
  stopFollowing();
  const epochs = [];
  const es = new EventSource(`/api/jobs/${run.id}/events`);
  es.runId = run.id;
  es.onmessage = (message) => {
    const event = JSON.parse(message.data);
    if (event.type === "epoch") {
      epochs.push(event);
      if (!drawPending) { // at most one redraw a frame, however fast the epochs come
        drawPending = true;
        requestAnimationFrame(() => {
          drawPending = false;
          if (source === es) {
            drawCurves(epochs);
            showStatus(run.status === "queued" ? "running" : run.status, null, epochs.length);
          }
        });
      }
    } else if (event.type === "status" && FINISHED.has(event.status)) {
      stopFollowing();
      state.detailKey = ""; // read the finished run (and its model) once
      poll();
    }
  };
  // On a dropped connection the browser reconnects, and the stream starts again from the
  // stored epochs.
  es.onerror = () => {
    epochs.length = 0;
  };
  source = es;
  showStatus(run.status, null, run.epochs_run);
}

function stopFollowing() {
  if (source) source.close();
  source = null;
}

function line(chart, points, cls) {
  if (points.length) svg("polyline", { points: points.join(" "), class: cls }, chart);
}

function drawCurves(epochs) {
  const n = Math.max(epochs.length - 1, 1);
  const x = (i) => (100 * i) / n;
  const acc = $("accuracy");
  acc.replaceChildren();
  for (const g of [0.25, 0.5, 0.75]) svg("line", { x1: 0, x2: 100, y1: 50 * (1 - g), y2: 50 * (1 - g), class: "grid" }, acc);
  const ya = (v) => 50 * (1 - v);
  line(acc, epochs.map((e, i) => `${x(i)},${ya(e.train_accuracy)}`), "train");
  line(acc, epochs.filter((e) => e.val_accuracy !== null)
    .map((e) => `${x(epochs.indexOf(e))},${ya(e.val_accuracy)}`), "val");
  const loss = $("loss");
  loss.replaceChildren();
  const values = epochs.flatMap((e) => [e.train_loss, e.val_loss]).filter(Number.isFinite);
  const top = Math.max(...values, 1e-9);
  const yl = (v) => 50 * (1 - v / top);
  line(loss, epochs.map((e, i) => `${x(i)},${yl(e.train_loss)}`), "train");
  line(loss, epochs.filter((e) => e.val_loss !== null)
    .map((e) => `${x(epochs.indexOf(e))},${yl(e.val_loss)}`), "val");
  $("loss-range").textContent = values.length ? `0 to ${top.toPrecision(3)} nats per output` : "";
  $("accuracy").dataset.epochs = String(epochs.length);
}

function renderModel(run) {
  const model = modelOf(run);
  const box = $("model");
  $("promote").disabled = !model || model.live;
  $("promote").textContent = model?.live ? "Its model is live" : "Promote its model";
  const key = model ? `${model.id}:${model.live}` : "";
  if (box.dataset.key === key) return;
  box.dataset.key = key;
  box.replaceChildren();
  if (!model) return;
  const head = document.createElement("h3");
  head.className = "chart-title";
  head.textContent = `Model #${model.id}: validation accuracy ${pct(model.val_accuracy)}` +
    (model.live ? " · live" : model.promoted ? " · promoted" : "");
  box.appendChild(head);
  const confusion = model.confusion ?? [];
  const order = model.confusion_order ?? [];
  if (confusion.length && Array.isArray(confusion[0]?.[0])) {
    // trash can: one 2 x 2 [predicted][true] per output
    confusion.forEach((m, i) => box.appendChild(matrix(m, ["no", "yes"], order[i] ?? `output ${i}`)));
  } else if (confusion.length) {
    box.appendChild(matrix(confusion, order, "rows: percept · columns: true"));
  }
}

function matrix(m, labels, caption) {
  const table = document.createElement("table");
  table.className = "confusion";
  const cap = table.createCaption();
  cap.textContent = caption;
  const total = m.flat().reduce((s, v) => s + v, 0) || 1;
  const head = table.createTHead().insertRow();
  head.appendChild(document.createElement("th"));
  for (const l of labels) head.appendChild(Object.assign(document.createElement("th"), { textContent: l }));
  const body = table.createTBody();
  m.forEach((row, i) => {
    const tr = body.insertRow();
    tr.appendChild(Object.assign(document.createElement("th"), { textContent: labels[i] ?? i }));
    row.forEach((v, j) => {
      const td = tr.insertCell();
      td.textContent = String(v);
      td.className = v ? (i === j ? "hit" : "miss") : "";
      td.style.setProperty("--w", String(v / total));
    });
  });
  return table;
}

// ------------------------------------------------------------------ actions

async function startRun() {
  const epochs = $("epochs").value.trim();
  const body = { kind: $("kind").value, config: epochs ? { epochs: Number(epochs) } : null };
  try {
    const run = await post("/api/jobs", body);
    say(`Started run #${run.id} (${run.kind}, ${run.n_examples} examples).`);
    state.picked = run.id;
  } catch (error) {
    say(error.message, true);
  }
  await poll();
}

async function cancelRun() {
  try {
    const run = await post(`/api/jobs/${state.picked}/cancel`);
    say(`Asked run #${run.id} to stop.`);
  } catch (error) {
    say(error.message, true);
  }
  await poll();
}

async function promote() {
  const model = state.detail && modelOf(state.detail);
  if (!model) return;
  try {
    const out = await post(`/api/models/${model.id}/promote`);
    say(`Model #${out.id} is now the live ${out.kind} detector.`);
  } catch (error) {
    say(error.message, true);
  }
  await poll();
}

// ------------------------------------------------------------------ what there is to train on

const EXAMPLES_EVERY = 5; // polls between reads of the labelled-example counts
const EXAMPLE_NAMES = { features: "labelled sonar grids", trashcan: "labelled camera examples" };

function renderTrainable() {
  const items = state.trainable ?? [];
  const chosen = items.find((t) => t.kind === $("kind").value);
  const counts = items.map((t) => `${t.labelled} ${EXAMPLE_NAMES[t.kind] ?? t.kind}`).join(" · ");
  const short = chosen && chosen.labelled < chosen.needed
    ? ` A ${chosen.kind} run needs at least ${chosen.needed}: ${chosen.how_to_label}.` : "";
  $("trainable").textContent = items.length ? `To train on: ${counts}.${short}` : "";
}

async function refreshTrainable(force) {
  state.polls = (state.polls ?? 0) + 1;
  if (!force && state.trainable && state.polls % EXAMPLES_EVERY) return;
  state.trainable = await api("/api/jobs/examples");
  renderTrainable();
}

// ------------------------------------------------------------------ polling

let polling = false;

async function poll() {
  if (polling) return;
  polling = true;
  try {
    const [runs, models] = await Promise.all([api("/api/jobs?limit=50"), api("/api/models?limit=50")]);
    state.models = models.items;
    renderRuns(runs);
    await refreshTrainable(false);
    await refreshDetail();
    document.body.dataset.ready = "true";
  } catch (error) {
    say(`Cannot reach the server: ${error.message}`, true);
  } finally {
    polling = false;
  }
}

$("start").addEventListener("click", startRun);
$("kind").addEventListener("change", renderTrainable);
$("cancel").addEventListener("click", cancelRun);
$("promote").addEventListener("click", promote);
poll();
setInterval(poll, POLL_MS);
