// longline web monitor: a websocket from the monitor process (server.py), plain canvas drawing.
// Message types (server -> page): vehicles, history, states, route, reply; (page -> server):
// select {vehicle}, cmd {id, vehicle, cmd, amount_kg}.
"use strict";
const $ = (id) => document.getElementById(id);
const WINDOW_S = 90;            // seconds of vehicle time in the charts and trails
const MAX_SAMPLES = 3000;
// redraw at most this often (10 Hz, the live rate): drawing is what the page costs, and on
// a machine it shares with the companion every frame drawn is CPU the control loop may miss
// (docs/webmonitor.md "Cost")
const REDRAW_MS = 100;
const LOC_COLORS = ["#bbb", "#8dd3c7", "#bebada", "#fb8072", "#80b1d3", "#fdb462", "#b3de69",
  "#fccde5", "#d9d9d9", "#bc80bd", "#ccebc5", "#ffed6f", "#a6cee3", "#b2df8a", "#999"];

const S = {
  ws: null, backoff: 500, vehicles: [], selected: null, names: {}, minLoad: 0.05, readOnly: false,
  zenoh: "?", samples: [], events: [], route: null, link: null, nextId: 1, dirty: true,
};
window.longline = S;  // for tests and the curious: the page's own view of the data

function wsUrl() { return (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws"; }

function connect() {
  const ws = new WebSocket(wsUrl());
  S.ws = ws;
  setBadge("conn", "page: connecting", "warn");
  ws.onopen = () => {
    S.backoff = 500;
    setBadge("conn", "page: live", "ok");
    if (S.selected) send({ type: "select", vehicle: S.selected });
  };
  ws.onclose = () => {
    setBadge("conn", "page: reconnecting", "bad");
    S.ws = null;
    updateButtons();
    setTimeout(connect, S.backoff);
    S.backoff = Math.min(4000, S.backoff * 2);
  };
  ws.onmessage = (m) => handle(JSON.parse(m.data));
}

function send(obj) { if (S.ws && S.ws.readyState === 1) S.ws.send(JSON.stringify(obj)); }

function setBadge(id, text, cls) { const e = $(id); e.textContent = text; e.className = "badge " + (cls || ""); }

function handle(msg) {
  if (msg.type === "vehicles") {
    S.vehicles = msg.vehicles; S.names = msg.location_names || S.names; S.readOnly = !!msg.read_only;
    S.minLoad = msg.min_flyable_load_kg ?? S.minLoad; S.zenoh = msg.zenoh;
    setBadge("zenoh", "zenoh: " + msg.zenoh, msg.zenoh === "connected" ? "ok" : "bad");
    fillPicker();
  } else if (msg.type === "history") {
    if (msg.vehicle !== S.selected) return;
    S.samples = msg.states || []; S.events = msg.events || []; S.route = msg.route; S.link = msg.link;
    renderEvents(true);
    redraw();
  } else if (msg.type === "route") {
    if (msg.vehicle === S.selected) { S.route = msg.route; redraw(); }
  } else if (msg.type === "states") {
    if (msg.vehicle !== S.selected) return;
    for (const s of msg.states) {
      const last = S.samples[S.samples.length - 1];
      if (last && s.t_us < last.t_us) { S.samples = []; }  // the vehicle restarted: a new time line
      S.samples.push(s);
    }
    if (S.samples.length > MAX_SAMPLES) S.samples.splice(0, S.samples.length - MAX_SAMPLES);
    if (msg.events.length) { S.events.push(...msg.events); renderEvents(false); }
    S.link = msg.link;
    redraw();
  } else if (msg.type === "reply") {
    const e = $("reply");
    e.textContent = `${msg.cmd}: ${msg.ok ? "ok" : "refused"}: ${msg.message}`;
    e.className = "reply " + (msg.ok ? "ok" : "err");
    e.dataset.ok = msg.ok; e.dataset.id = msg.id;
  }
}

function fillPicker() {
  const sel = $("vehicle");
  const want = S.selected || new URLSearchParams(location.search).get("vehicle")
    || (S.vehicles.find((v) => v.alive) || S.vehicles[0] || {}).name;
  sel.innerHTML = "";
  for (const v of S.vehicles) {
    const o = document.createElement("option");
    o.value = v.name; o.textContent = v.name + (v.alive ? "" : " (gone)");
    sel.appendChild(o);
  }
  if (want && want !== S.selected) select(want);
  if (S.selected) sel.value = S.selected;
  updateButtons();
}

function select(name) {
  S.selected = name; S.samples = []; S.events = []; S.route = null;
  renderEvents(true);
  send({ type: "select", vehicle: name });
}

function current() { return S.vehicles.find((v) => v.name === S.selected); }

function updateButtons() {
  const v = current();
  const role = v ? v.role : "unknown";
  const can = !!v && v.alive && role === "operator" && !S.readOnly && S.ws !== null && S.zenoh === "connected";
  for (const b of document.querySelectorAll("button.cmd")) b.disabled = !can;
  const text = S.readOnly ? "role: viewer (read-only)" : `role: ${role === "viewer" ? "viewer (buttons disabled)" : role}`;
  setBadge("role", text, role === "operator" && !S.readOnly ? "ok" : role === "viewer" || S.readOnly ? "warn" : "");
  $("role").title = v ? v.role_why : "";
  $("role").dataset.role = S.readOnly ? "viewer" : role;
}

for (const b of document.querySelectorAll("button.cmd")) {
  b.addEventListener("click", () => {
    let cmd = b.dataset.cmd, amount = null;
    if (cmd === "release-load") amount = parseFloat($("amount").value);
    if (cmd === "release-all") {
      const s = S.samples[S.samples.length - 1];
      cmd = "release-load";
      amount = s && s.mass_est_kg != null ? +(s.mass_est_kg - S.minLoad).toFixed(4) : NaN;
    }
    if ((cmd === "abort" || cmd === "land") && !confirmCmd(cmd)) return;
    const msg = { type: "cmd", id: S.nextId++, vehicle: S.selected, cmd };
    if (amount !== null) msg.amount_kg = amount;
    $("reply").textContent = `${cmd}: sent`; $("reply").className = "reply";
    send(msg);
  });
}
function confirmCmd(_cmd) { return true; }  // one click: the companion judges every command itself
$("vehicle").addEventListener("change", (e) => select(e.target.value));

// ------------------------------------------------------------------ rendering
const fmt = (x, d, unit) => (x === null || x === undefined || !isFinite(x)) ? "-" : x.toFixed(d) + (unit ? " " + unit : "");
const angleDeg = (s) => s.q_z == null ? null : Math.acos(Math.max(-1, Math.min(1, s.q_z))) * 180 / Math.PI;
const locName = (l) => (l == null ? "-" : `${l} ${S.names[l] || ""}`.trim());

function renderNumbers() {
  const s = S.samples[S.samples.length - 1];
  const set = (id, text, data) => { const e = $(id); e.textContent = text; if (data) Object.assign(e.dataset, data); };
  if (!s) { for (const e of document.querySelectorAll("#numbers td")) e.textContent = "-"; return; }
  set("v-phase", s.phase ?? "-");
  set("v-mode", s.mode ?? "-");
  set("v-location", locName(s.location), { location: s.location ?? "" });
  set("v-t", fmt(s.t_us / 1e6, 2, "s") + (s.t_s != null ? ` (flight ${s.t_s.toFixed(2)} s)` : ""), { tUs: s.t_us });
  set("v-mass-est", fmt(s.mass_est_kg, 4, "kg"), { value: s.mass_est_kg ?? "" });
  set("v-mass-true", fmt(s.mass_true_kg, 4, "kg"), { value: s.mass_true_kg ?? "" });
  set("v-tension", fmt(s.tension_n, 3, "N") + (s.cable_taut === 0 ? " (slack)" : s.cable_taut === 1 ? " (taut)" : ""));
  set("v-angle", fmt(angleDeg(s), 2, "deg"));
  set("v-thrust", fmt(s.thrust_n, 3, "N"));
  set("v-err", fmt(s.load_pos_err_m, 3, "m"));
  const L = S.link || {};
  set("v-age", fmt(L.age_ms, 0, "ms"));
  set("v-sp-age", L.setpoint_age_ms == null ? "not published" : fmt(L.setpoint_age_ms, 1, "ms"));
  set("v-loss", L.rx == null ? "-" : `${L.lost} (${L.loss_pct.toFixed(1)} %)` + (L.restarts ? `, ${L.restarts} restarts` : ""));
  const n = S.samples.length, k = Math.max(0, n - 50);  // the last 50 samples' arrival rate (wall clock)
  const rate = n - k > 10 ? (n - 1 - k) / ((S.samples[n - 1].rx_ms - S.samples[k].rx_ms) / 1000) : NaN;
  set("v-rate", `${L.rx ?? 0} / ${fmt(rate, 1, "Hz")}`);
}

function fitCanvas(c) {
  const r = window.devicePixelRatio || 1, w = c.clientWidth, h = c.height / (c._r || 1);
  if (!c._r || c._w !== w) { c._r = r; c._w = w; c._h = h; c.width = w * r; c.height = h * r; }
  const g = c.getContext("2d"); g.setTransform(c._r, 0, 0, c._r, 0, 0); g.clearRect(0, 0, c._w, c._h);
  return [g, c._w, c._h];
}

const MAX_DRAWN = 600;  // points per line drawn: a canvas is ~560 px wide
function recent(keep) {  // the samples of the last WINDOW_S that pass keep(s), at most ~MAX_DRAWN (the newest always)
  const sam = S.samples, n = sam.length; if (!n) return [];
  const tBeg = sam[n - 1].t_us / 1e6 - WINDOW_S;
  let i0 = n - 1; while (i0 > 0 && sam[i0 - 1].t_us / 1e6 >= tBeg) i0--;
  const step = Math.max(1, Math.ceil((n - i0) / MAX_DRAWN)), out = [];
  for (let i = n - 1; i >= i0; i -= step) if (!keep || keep(sam[i])) out.push(sam[i]);
  return out.reverse();
}

function view(canvasId, ax, bx) {  // ax, bx: keys of the horizontal and vertical axis (x/y/z)
  const c = $(canvasId); const [g, W, H] = fitCanvas(c);
  const pts = [], sam = recent((s) => s.load_x_m != null);
  const P = (s, who) => ({ x: s[who + "_x_m"], y: s[who + "_y_m"], z: s[who + "_z_m"] });
  for (const s of sam) { pts.push(P(s, "load"), P(s, "quad")); }
  const route = (S.route && S.route.route) || [];
  for (const p of route) pts.push({ x: p[0], y: p[1], z: p[2] });
  const landing = S.route && S.route.landing ? { x: S.route.landing[0], y: S.route.landing[1], z: S.route.landing[2] } : null;
  if (landing) pts.push(landing);
  if (!pts.length) { g.fillStyle = "#999"; g.fillText("no flight data yet", 10, 20); return; }
  let a0 = Infinity, a1 = -Infinity, b0 = Infinity, b1 = -Infinity;
  for (const p of pts) { a0 = Math.min(a0, p[ax]); a1 = Math.max(a1, p[ax]); b0 = Math.min(b0, p[bx]); b1 = Math.max(b1, p[bx]); }
  const pad = 0.5; a0 -= pad; a1 += pad; b0 -= pad; b1 += pad;
  const k = Math.min((W - 20) / (a1 - a0), (H - 20) / (b1 - b0));
  const X = (p) => 10 + (p[ax] - a0) * k, Y = (p) => H - 10 - (p[bx] - b0) * k;
  // ground / grid
  g.strokeStyle = "#eee"; g.lineWidth = 1;
  for (let a = Math.ceil(a0); a <= a1; a++) { g.beginPath(); g.moveTo(X({ [ax]: a }), 0); g.lineTo(X({ [ax]: a }), H); g.stroke(); }
  for (let b = Math.ceil(b0); b <= b1; b++) { g.beginPath(); g.moveTo(0, Y({ [bx]: b })); g.lineTo(W, Y({ [bx]: b })); g.stroke(); }
  g.fillStyle = "#888"; g.fillText("1 m grid", W - 50, 12);
  if (route.length) {
    g.strokeStyle = "#2a9d3a"; g.setLineDash([5, 4]); g.beginPath();
    route.forEach((p, i) => { const q = { x: p[0], y: p[1], z: p[2] }; i ? g.lineTo(X(q), Y(q)) : g.moveTo(X(q), Y(q)); });
    g.stroke(); g.setLineDash([]);
  }
  if (landing) {
    g.strokeStyle = "#c22"; g.lineWidth = 2; const x = X(landing), y = Y(landing);
    g.beginPath(); g.moveTo(x - 6, y - 6); g.lineTo(x + 6, y + 6); g.moveTo(x + 6, y - 6); g.lineTo(x - 6, y + 6); g.stroke();
    g.lineWidth = 1;
  }
  if (!sam.length) return;
  g.strokeStyle = "rgba(210,105,30,0.5)"; g.beginPath();
  sam.forEach((s, i) => { const p = P(s, "load"); i ? g.lineTo(X(p), Y(p)) : g.moveTo(X(p), Y(p)); }); g.stroke();
  const s = sam[sam.length - 1], q = P(s, "quad"), l = P(s, "load");
  if (s.ref_x_m != null) { const r = P(s, "ref"); g.fillStyle = "#2a9d3a"; g.beginPath(); g.arc(X(r), Y(r), 3, 0, 7); g.fill(); }
  g.strokeStyle = "#333"; g.lineWidth = 1.5; g.beginPath(); g.moveTo(X(q), Y(q)); g.lineTo(X(l), Y(l)); g.stroke();
  g.fillStyle = "#1f4fd1"; g.fillRect(X(q) - 9, Y(q) - 3, 18, 6);
  g.fillStyle = "#d2691e"; g.beginPath(); g.arc(X(l), Y(l), 5, 0, 7); g.fill();
  g.lineWidth = 1;
}

function chart(id, series, y0, y1) {
  const c = $(id); const [g, W, H] = fitCanvas(c);
  const sam = recent(); if (!sam.length) return;
  const tEnd = sam[sam.length - 1].t_us / 1e6, tBeg = tEnd - WINDOW_S;
  let lo = y0, hi = y1;
  for (const [key] of series) for (const s of sam) { const v = typeof key === "function" ? key(s) : s[key]; if (v != null && isFinite(v)) { lo = Math.min(lo ?? v, v); hi = Math.max(hi ?? v, v); } }
  if (lo == null) { g.fillStyle = "#999"; g.fillText("no data", 10, 20); return; }
  if (hi - lo < 1e-6) { hi += 0.5; lo -= 0.5; }
  const m = (hi - lo) * 0.08; lo -= m; hi += m;
  const X = (t) => 40 + (t - tBeg) / WINDOW_S * (W - 48), Y = (v) => H - 14 - (v - lo) / (hi - lo) * (H - 22);
  g.strokeStyle = "#ccc"; g.strokeRect(40, 4, W - 48, H - 18);
  g.fillStyle = "#666"; g.font = "10px sans-serif";
  g.fillText(hi.toPrecision(3), 2, 12); g.fillText(lo.toPrecision(3), 2, H - 14);
  g.fillText(`${tBeg.toFixed(0)} s`, 40, H - 2); g.fillText(`${tEnd.toFixed(0)} s`, W - 40, H - 2);
  for (const [key, color] of series) {
    g.strokeStyle = color; g.lineWidth = 1.5; g.beginPath(); let on = false;
    for (const s of sam) {
      const t = s.t_us / 1e6, v = typeof key === "function" ? key(s) : s[key];
      if (t < tBeg || v == null || !isFinite(v)) { on = false; continue; }
      on ? g.lineTo(X(t), Y(v)) : g.moveTo(X(t), Y(v)); on = true;
    }
    g.stroke();
  }
  g.lineWidth = 1;
}

function timeline() {
  const c = $("timeline"); const [g, W, H] = fitCanvas(c);
  const sam = S.samples.filter((s) => s.location != null); if (!sam.length) return;
  const tEnd = sam[sam.length - 1].t_us / 1e6, tBeg = Math.max(sam[0].t_us / 1e6, tEnd - WINDOW_S), span = Math.max(1, tEnd - tBeg);
  const X = (t) => 4 + (t - tBeg) / span * (W - 8);
  let i0 = 0;
  g.font = "11px sans-serif";
  for (let i = 1; i <= sam.length; i++) {
    if (i < sam.length && sam[i].location === sam[i0].location) continue;
    const a = X(Math.max(tBeg, sam[i0].t_us / 1e6)), b = X((sam[Math.min(i, sam.length - 1)].t_us) / 1e6);
    const loc = sam[i0].location;
    g.fillStyle = LOC_COLORS[loc % LOC_COLORS.length]; g.fillRect(a, 6, Math.max(1, b - a), 30);
    g.fillStyle = "#222"; if (b - a > 30) g.fillText(`${loc} ${S.names[loc] || ""}`, a + 3, 25);
    i0 = i;
  }
  g.fillStyle = "#666"; g.fillText(`${tBeg.toFixed(0)} s`, 4, H - 6); g.fillText(`${tEnd.toFixed(0)} s (vehicle time)`, W - 120, H - 6);
}

function renderEvents(reset) {
  const ol = $("events");
  if (reset) ol.innerHTML = "";
  const have = ol.children.length;
  for (const e of S.events.slice(have)) {
    const li = document.createElement("li");
    li.textContent = `[${((e.t_us || 0) / 1e6).toFixed(2)} s] ${e.kind}: ${e.text}`;
    ol.appendChild(li);
  }
  while (ol.children.length > 300) ol.removeChild(ol.firstChild);
  ol.parentElement.scrollTop = ol.parentElement.scrollHeight;
}

let lastDraw = -1e9, drawTimer = 0;
function frame() {
  if (!S.dirty) return;
  S.dirty = false; lastDraw = performance.now();
  renderNumbers(); updateButtons();
  view("top", "x", "y"); view("side", "x", "z"); timeline();
  chart("c-mass", [["mass_true_kg", "#222"], ["mass_est_kg", "#1f6fd1"]], 0);
  chart("c-force", [["thrust_n", "#7b3fbf"], ["tension_n", "#d2691e"]], 0);
  chart("c-angle", [[angleDeg, "#333"]], 0);
}
// one frame per change, at most every REDRAW_MS; nothing runs while nothing changes (a
// requestAnimationFrame loop alone cost headless Chromium 7 % of a core, docs/webmonitor.md)
function redraw() {
  S.dirty = true;
  if (drawTimer) return;
  drawTimer = setTimeout(() => { drawTimer = 0; requestAnimationFrame(frame); },
    Math.max(0, REDRAW_MS - (performance.now() - lastDraw)));
}
setInterval(redraw, 500);  // the ages move on without samples
connect();
redraw();
