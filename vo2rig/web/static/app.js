// vo2rig live view: server-sent ticks into uPlot charts, status, commands, run records.
"use strict";

const $ = (id) => document.getElementById(id);
const fmt = (x, d = 2) => (x === null || x === undefined || !isFinite(x)) ? "–" : x.toFixed(d);
const hms = (s) => {
  if (s === null || s === undefined || !isFinite(s)) return "–";
  s = Math.max(0, Math.round(s));
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  return (h ? h + ":" + String(m).padStart(2, "0") : m) + ":" + String(r).padStart(2, "0");
};

// ---- live buffers ---------------------------------------------------------------------------
// one column per plotted quantity; the reference goes to the chart of its mode's unit
const COLS = ["t", "ref_um", "self_um", "psd_um", "ctrl_mA", "cmd_mA", "meas_mA", "ref_mA",
              "temp_C", "ref_C", "res_ohm"];
const mA = (x) => (x === null || x === undefined) ? null : x * 1e3;
const buf = Object.fromEntries(COLS.map((c) => [c, []]));
const state = { ticks: 0, last: null, t0: 0, mode: null, keep_s: 600, follow: true, dirty: false,
                status: null, canAct: false, experiments: [] };
window.vo2rig = state;  // read by the browser tests

function push(tick) {
  const mode = tick.mode || state.mode || "deflection";
  const ref = tick.reference;
  // x axis: the run's own time (run_t_s); between runs it goes on from the last run's start
  if (tick.run_t_s !== null && tick.run_t_s !== undefined) state.t0 = tick.t_s - tick.run_t_s;
  const row = {
    t: tick.t_s - state.t0,
    ref_um: mode === "deflection" ? ref : null,
    self_um: tick.deflection_self_um, psd_um: tick.deflection_actual_um,
    ctrl_mA: tick.controller_A === null || tick.controller_A === undefined ? null
      : tick.controller_A * 1e3,
    // commanded and measured (null: the driver cannot measure it); current_A: an older daemon
    cmd_mA: mA(tick.current_cmd_A === undefined ? tick.current_A : tick.current_cmd_A),
    meas_mA: mA(tick.current_meas_A),
    ref_mA: mode === "current" && ref !== null ? ref * 1e3 : null,
    temp_C: tick.temperature_C,
    ref_C: mode === "temperature" ? ref : null,
    res_ohm: tick.resistance_ohm === undefined ? null : tick.resistance_ohm,
  };
  const n = buf.t.length;
  if (n && row.t < buf.t[n - 1]) for (const c of COLS) buf[c].length = 0;  // daemon restarted
  for (const c of COLS) buf[c].push(row[c]);
  const cut = buf.t.length ? buf.t[buf.t.length - 1] - state.keep_s : 0;
  let drop = 0;
  while (drop < buf.t.length && buf.t[drop] < cut) drop++;
  if (drop) for (const c of COLS) buf[c].splice(0, drop);
  state.ticks++;
  state.last = tick;
  if (tick.mode) state.mode = tick.mode;
  state.dirty = true;
}

// ---- charts ---------------------------------------------------------------------------------
const sync = uPlot.sync("live");
const charts = {};
state.charts = charts;

function makeChart(el, title, unit, series) {
  const opts = {
    title, width: el.clientWidth || 600, height: 210,
    scales: { x: { time: false } },
    cursor: { sync: { key: sync.key }, drag: { x: true, y: false } },
    axes: [{ label: "daemon clock t (s)" }, { label: unit, size: 60 }],
    series: [{ label: "t (s)", value: (u, v) => fmt(v, 2) },
             ...series.map(([label, stroke, dash]) => ({ label, stroke, width: 1.5,
               dash, spanGaps: false, value: (u, v) => fmt(v, 3) }))],
    hooks: {
      setSelect: [(u) => { if (u.select.width > 0) setFollow(false); }],
    },
  };
  const u = new uPlot(opts, [[], ...series.map(() => [])], el);
  el.addEventListener("dblclick", () => setFollow(true));
  return u;
}

function setFollow(on) {
  state.follow = on;
  $("follow").checked = on;
  state.dirty = true;
}

function buildCharts() {
  charts.deflection = makeChart($("chart-deflection"), "Deflection", "µm",
    [["reference (µm)", "#222", [6, 4]], ["self-sensed", "#d62728"], ["PSD", "#1f77b4"]]);
  charts.current = makeChart($("chart-current"), "Peltier current", "mA",
    [["commanded", "#2ca02c"], ["measured", "#17becf", [2, 2]], ["controller", "#9467bd", [3, 3]],
     ["reference (mA)", "#222", [6, 4]]]);
  charts.temperature = makeChart($("chart-temperature"), "Temperature", "°C",
    [["RTD", "#ff7f0e"], ["reference (°C)", "#222", [6, 4]]]);
  charts.resistance = makeChart($("chart-resistance"), "Film resistance", "Ω",
    [["film", "#8c564b"]]);
}

function redraw() {
  if (state.dirty) {
    state.dirty = false;
    const data = {
      deflection: [buf.t, buf.ref_um, buf.self_um, buf.psd_um],
      current: [buf.t, buf.cmd_mA, buf.meas_mA, buf.ctrl_mA, buf.ref_mA],
      temperature: [buf.t, buf.temp_C, buf.ref_C],
      resistance: [buf.t, buf.res_ohm],
    };
    for (const [k, u] of Object.entries(charts)) {
      if (state.follow) u.setData(data[k], true);
      else {  // keep the zoomed window: new data, same x range
        const { min, max } = u.scales.x;
        u.setData(data[k], false);
        u.setScale("x", { min, max });
      }
    }
  }
  requestAnimationFrame(redraw);
}

window.addEventListener("resize", () => {
  for (const u of Object.values(charts)) u.setSize({ width: u.root.parentElement.clientWidth,
                                                     height: 210 });
});

// ---- status ---------------------------------------------------------------------------------
let lastRunDir = null, lastState = null;

function showStatus(body) {
  state.canAct = body.can_act;
  $("access").textContent = body.can_act ? "control: token held"
    : "read-only: open the URL with ?token= to control";
  $("access").className = "access " + (body.can_act ? "ok" : "ro");
  const down = $("down");
  if (body.daemon !== "up") {
    $("state").textContent = "daemon down";
    $("state").className = "pill down";
    down.hidden = false;
    down.textContent = "No daemon: " + (body.down_reason || "not answering");
    $("fault").hidden = true;
    return;
  }
  down.hidden = true;
  const s = body.status;
  state.status = s;
  $("state").textContent = s.state;
  $("state").className = "pill " + s.state;
  $("run").textContent = s.experiment ? `${s.experiment} with ${s.controller}` : "";
  if (s.experiment) {
    $("times").textContent = `elapsed ${hms(s.elapsed_s)} · remaining ${hms(body.remaining_s)}`;
    $("progress").hidden = false;
    $("progress").value = s.progress || 0;
  } else {
    $("times").textContent = "";
    $("progress").hidden = true;
  }
  const f = $("fault");
  if (s.fault) {
    f.hidden = false;
    f.textContent = `FAULT ${s.fault.code}: ${s.fault.message} — Reset clears it`;
  } else f.hidden = true;
  if (s.run_dir !== lastRunDir || s.state !== lastState) {
    lastRunDir = s.run_dir;
    lastState = s.state;
    loadRuns();
  }
}

// ---- stream ---------------------------------------------------------------------------------
function connect() {
  const es = new EventSource("/api/stream");
  es.addEventListener("tick", (ev) => push(JSON.parse(ev.data)));
  es.addEventListener("status", (ev) => showStatus(JSON.parse(ev.data)));
  es.onerror = () => { $("state").textContent = "reconnecting…"; };
  setInterval(() => { $("ticks").textContent = String(state.ticks); }, 250);
}

// ---- commands -------------------------------------------------------------------------------
async function api(path, init) {
  const r = await fetch(path, { credentials: "same-origin", ...init });
  let body = null;
  try { body = await r.json(); } catch (e) { body = { error: { message: r.statusText } }; }
  return { ok: r.ok, status: r.status, body };
}

function say(text, bad) {
  const m = $("message");
  m.textContent = text;
  m.className = "message " + (bad ? "bad" : "good");
}

async function command(cmd, payload) {
  const init = { method: "POST" };
  if (payload) {
    init.headers = { "Content-Type": "application/json" };
    init.body = JSON.stringify(payload);
  }
  const r = await api("/api/" + cmd, init);
  if (r.ok) say(`${cmd}: ${r.body.state}${r.body.run_dir ? " — " + r.body.run_dir : ""}`, false);
  else say(`${cmd} refused (${r.status} ${r.body.error.code}): ${r.body.error.message}`, true);
  return r;
}

function currentExperiment() {
  return state.experiments.find((e) => e.name === $("experiment").value);
}

function showExperiment() {
  const e = currentExperiment();
  const params = $("params");
  params.textContent = "";
  $("controller").textContent = "";
  if (!e) return;
  $("description").textContent = e.error ? e.error : e.description;
  for (const c of e.controllers || []) {
    const o = document.createElement("option");
    o.value = o.textContent = c;
    if (c === e.default_controller) o.selected = true;
    $("controller").appendChild(o);
  }
  for (const [k, v] of Object.entries(e.params || {})) {
    const label = document.createElement("label");
    label.textContent = k + " ";
    const input = document.createElement("input");
    input.dataset.param = k;
    input.dataset.initial = JSON.stringify(v);
    input.value = JSON.stringify(v);
    label.appendChild(input);
    params.appendChild(label);
  }
}

async function loadExperiments() {
  const r = await api("/api/experiments");
  if (!r.ok) { say("experiments: " + r.body.error.message, true); return; }
  state.experiments = r.body.experiments;
  const sel = $("experiment");
  sel.textContent = "";
  for (const e of state.experiments) {
    const o = document.createElement("option");
    o.value = o.textContent = e.name;
    sel.appendChild(o);
  }
  if (r.body.error) say(r.body.error, true);
  showExperiment();
}

function startPayload() {
  const set = {};
  for (const input of document.querySelectorAll("#params input")) {
    if (input.value === input.dataset.initial) continue;
    try { set[input.dataset.param] = JSON.parse(input.value); }
    catch (e) { throw new Error(`${input.dataset.param}: not a JSON value (${input.value})`); }
  }
  const payload = { experiment: $("experiment").value, controller: $("controller").value || null };
  if (Object.keys(set).length) payload.set = set;
  if ($("seed").value !== "") payload.seed = parseInt($("seed").value, 10);
  return payload;
}

// ---- runs -----------------------------------------------------------------------------------
async function loadRuns() {
  const r = await api("/api/runs?limit=50");
  if (!r.ok) return;
  $("runs-dir").textContent = r.body.runs_dir;
  const tbody = $("runs").querySelector("tbody");
  tbody.textContent = "";
  for (const run of r.body.runs) {
    const tr = document.createElement("tr");
    for (const v of [run.run_id, run.experiment, run.controller, run.outcome || "running",
                     (run.started || "").replace("T", " ").slice(0, 19)]) {
      const td = document.createElement("td");
      td.textContent = v === null || v === undefined ? "–" : v;
      tr.appendChild(td);
    }
    tr.dataset.run = run.run_id;
    tr.addEventListener("click", () => showRun(run.run_id));
    tbody.appendChild(tr);
  }
}

let detailChart = null;

function metricRows(obj, prefix, out) {
  for (const [k, v] of Object.entries(obj || {})) {
    const key = prefix ? prefix + "." + k : k;
    if (v !== null && typeof v === "object" && !Array.isArray(v)) metricRows(v, key, out);
    else out.push([key, Array.isArray(v) ? JSON.stringify(v).slice(0, 200)
                                         : (typeof v === "number" ? +v.toPrecision(5) : v)]);
  }
  return out;
}

async function showRun(id) {
  const detail = $("detail");
  detail.textContent = "loading " + id + "…";
  const r = await api("/api/runs/" + encodeURIComponent(id));
  if (!r.ok) { detail.textContent = r.body.error.message; return; }
  const d = r.body;
  detail.textContent = "";
  const h = document.createElement("h3");
  h.textContent = `${id} — ${d.summary.outcome || "running"}`;
  detail.appendChild(h);
  if (d.summary.fault) {
    const p = document.createElement("p");
    p.className = "bad";
    p.textContent = `fault ${d.summary.fault.code}: ${d.summary.fault.message}`;
    detail.appendChild(p);
  }
  const chartEl = document.createElement("div");
  chartEl.className = "chart";
  detail.appendChild(chartEl);
  const table = document.createElement("table");
  table.className = "metrics";
  for (const [k, v] of metricRows(d.metrics, "", [])) {
    const tr = document.createElement("tr");
    tr.innerHTML = "<th></th><td></td>";
    tr.children[0].textContent = k;
    tr.children[1].textContent = v;
    table.appendChild(tr);
  }
  if (!d.metrics) table.innerHTML = "<tr><td>no metrics (not scored, or not finished)</td></tr>";
  detail.appendChild(table);
  if (d.report && d.has_samples && d.summary.outcome) {  // `vo2rig report`'s figure
    const img = document.createElement("img");
    img.src = `/api/runs/${encodeURIComponent(id)}/report.png`;
    img.alt = "report figure of " + id;
    img.className = "report";
    detail.appendChild(img);
  }
  for (const name of d.figures) {
    const img = document.createElement("img");
    img.src = `/api/runs/${encodeURIComponent(id)}/files/${encodeURIComponent(name)}`;
    img.alt = name;
    detail.appendChild(img);
  }
  if (!d.has_samples) return;
  const s = await api(`/api/runs/${encodeURIComponent(id)}/samples?max_points=3000`);
  if (!s.ok) { chartEl.textContent = s.body.error.message; return; }
  const c = s.body.columns;
  const kind = (d.meta.experiment || {}).kind;
  const temperature = kind === "sweep";
  if (detailChart) detailChart.destroy();
  const series = temperature
    ? [["reference (°C)", "#222", [6, 4], c.reference], ["RTD (°C)", "#ff7f0e", null,
       c.temperature_C]]
    : [["reference", "#222", [6, 4], c.reference], ["self-sensed (µm)", "#d62728", null,
       c.deflection_self_um], ["PSD (µm)", "#1f77b4", null, c.deflection_actual_um]];
  detailChart = new uPlot({
    title: `${id}: ${temperature ? "temperature" : "deflection"}`, width: chartEl.clientWidth || 600,
    height: 240, scales: { x: { time: false } },
    axes: [{ label: "t from start (s)" }, { label: temperature ? "°C" : "µm", size: 60 }],
    series: [{ label: "t (s)" }, ...series.map(([label, stroke, dash]) => ({ label, stroke,
      dash, width: 1.2 }))],
  }, [c.t_s, ...series.map((x) => x[3])], chartEl);
}

// ---- wiring ---------------------------------------------------------------------------------
function wire() {
  $("experiment").addEventListener("change", showExperiment);
  $("start").addEventListener("click", () => {
    let payload;
    try { payload = startPayload(); } catch (e) { say(e.message, true); return; }
    command("start", payload);
  });
  for (const cmd of ["stop", "abort", "reset"]) $(cmd).addEventListener("click", () => command(cmd));
  $("window").addEventListener("change", () => { state.keep_s = +$("window").value; });
  $("follow").addEventListener("change", () => setFollow($("follow").checked));
}

buildCharts();
wire();
connect();
loadExperiments();
loadRuns();
requestAnimationFrame(redraw);
