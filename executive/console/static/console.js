// navexec web console: the map with the robot, its scan, path, goal and people, live
// over the WebSocket; goals and the pose by click (and drag for the heading); the
// mission controls, the emergency stop and its reset. It uses the JSON API only.
"use strict";

const token = new URLSearchParams(location.search).get("token");
const authHeaders = token ? { Authorization: "Bearer " + token } : {};
const q = token ? "?token=" + encodeURIComponent(token) : "";

const canvas = document.getElementById("map");
const ctx = canvas.getContext("2d");
const mapImage = new Image();
let info = null;
let state = null;
let tool = "goal";
let drag = null; // {x, y} in map metres where the mouse went down, and the pointer now

// ---------------------------------------------------------------- map <-> canvas

function scale() {
  return Math.min(canvas.width / info.map.width, canvas.height / info.map.height) / info.map.resolution;
}

function worldToCanvas(x, y) {
  const s = scale();
  const h = info.map.height * info.map.resolution * s;
  return [(x - info.map.origin[0]) * s, h - (y - info.map.origin[1]) * s];
}

function canvasToWorld(cx, cy) {
  const s = scale();
  const h = info.map.height * info.map.resolution * s;
  return [cx / s + info.map.origin[0], (h - cy) / s + info.map.origin[1]];
}

function eventToWorld(ev) {
  const r = canvas.getBoundingClientRect();
  const cx = (ev.clientX - r.left) * (canvas.width / r.width);
  const cy = (ev.clientY - r.top) * (canvas.height / r.height);
  return canvasToWorld(cx, cy);
}

// where on the page a map point is (for tests and tools driving the page)
function worldToClient(x, y) {
  const [cx, cy] = worldToCanvas(x, y);
  const r = canvas.getBoundingClientRect();
  return [r.left + cx * (r.width / canvas.width), r.top + cy * (r.height / canvas.height)];
}
window.navexecConsole = { worldToClient, get state() { return state; } };

// ---------------------------------------------------------------- drawing

function polygon(points, pose) {
  const c = Math.cos(pose[2]), s = Math.sin(pose[2]);
  ctx.beginPath();
  points.forEach(([px, py], i) => {
    const [cx, cy] = worldToCanvas(pose[0] + c * px - s * py, pose[1] + s * px + c * py);
    if (i === 0) ctx.moveTo(cx, cy); else ctx.lineTo(cx, cy);
  });
  ctx.closePath();
}

function arrow(pose, colour, length) {
  const [x0, y0] = worldToCanvas(pose[0], pose[1]);
  const [x1, y1] = worldToCanvas(pose[0] + length * Math.cos(pose[2]), pose[1] + length * Math.sin(pose[2]));
  ctx.strokeStyle = colour; ctx.fillStyle = colour; ctx.lineWidth = 3;
  ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.stroke();
  ctx.beginPath(); ctx.arc(x0, y0, 5, 0, 2 * Math.PI); ctx.fill();
}

function draw() {
  if (!info) return;
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const s = scale();
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(mapImage, 0, 0, info.map.width * info.map.resolution * s, info.map.height * info.map.resolution * s);
  if (!state) return;
  const line = (points, colour, width) => {
    ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.beginPath();
    points.forEach(([x, y], i) => { const [cx, cy] = worldToCanvas(x, y); if (i) ctx.lineTo(cx, cy); else ctx.moveTo(cx, cy); });
    ctx.stroke();
  };
  if (state.plan) line(state.plan, "rgba(21,101,192,0.45)", 3); // the global plan
  if (state.path) line(state.path, "#0d47a1", 2); // what the controller follows now
  if (state.people) {
    ctx.fillStyle = "rgba(239,108,0,0.6)";
    for (const [x, y, r] of state.people) {
      const [cx, cy] = worldToCanvas(x, y);
      ctx.beginPath(); ctx.arc(cx, cy, r * s, 0, 2 * Math.PI); ctx.fill();
    }
  }
  if (state.scan) {
    ctx.fillStyle = "#d32f2f";
    for (const [x, y] of state.scan) { const [cx, cy] = worldToCanvas(x, y); ctx.fillRect(cx - 1.5, cy - 1.5, 3, 3); }
  }
  if (state.goal) arrow(state.goal, "#2e7d32", 0.5);
  if (state.truth) {
    polygon(info.footprint, state.truth); ctx.setLineDash([4, 4]);
    ctx.strokeStyle = "#555"; ctx.lineWidth = 1; ctx.stroke(); ctx.setLineDash([]);
  }
  if (state.pose) {
    polygon(info.footprint, state.pose);
    ctx.fillStyle = "rgba(21,101,192,0.35)"; ctx.fill();
    ctx.strokeStyle = "#0d47a1"; ctx.lineWidth = 2; ctx.stroke();
    arrow(state.pose, "#0d47a1", 0.3);
  }
  if (drag) arrow([drag.x, drag.y, drag.th], tool === "goal" ? "#2e7d32" : "#6a1b9a", 0.6);
}

// ---------------------------------------------------------------- the panels

function text(id, value) { document.getElementById(id).textContent = value; }

function show() {
  const st = state;
  const status = document.getElementById("status");
  const what = st.kind === st.name ? st.kind : st.kind + " " + st.name;
  status.textContent = st.status + (st.kind !== "standby" ? " (" + what + ")" : "");
  status.className = st.status;
  text("activity", st.activity);
  text("localised", st.localised ? "yes" : "no");
  text("pose", st.pose ? st.pose[0].toFixed(2) + ", " + st.pose[1].toFixed(2) + " m, " + (st.pose[2] * 180 / Math.PI).toFixed(0) + "°" : "–");
  text("clock", st.t.toFixed(1) + " s");
  const o = st.outcome;
  text("outcome", o ? "Last: " + o.name + " " + o.status + (o.reason ? ": " + o.reason : "") : "");
  const e = st.estop;
  const estop = document.getElementById("estop");
  estop.textContent = e.held ? (e.pressed ? "PRESSED: the robot is held" : "held: released, waiting for the reset") : "clear (" + st.link + ")";
  estop.className = e.held ? "held" : "";
  document.getElementById("reset").disabled = !e.awaiting_reset;
  text("tree", st.tree.map(([d, n, s]) => "  ".repeat(d) + n + " [" + s + "]").join("\n"));
  text("log", st.log.slice().reverse().map(([t, line]) => t.toFixed(1) + "  " + line).join("\n"));
  document.getElementById("pause").disabled = st.status !== "running";
  document.getElementById("resume").disabled = st.status !== "paused";
  document.getElementById("abort").disabled = st.kind === "standby";
}

function message(line, error) {
  const m = document.getElementById("message");
  m.textContent = line; m.className = error ? "error" : "";
}

async function post(path, body) {
  const r = await fetch("/api/" + path, {
    method: "POST", headers: { "Content-Type": "application/json", ...authHeaders },
    body: JSON.stringify(body || {}),
  });
  const data = await r.json().catch(() => ({ error: r.statusText }));
  if (!r.ok) message(path + ": " + (data.error || r.status), true);
  else message(path + ": ok", false);
  return data;
}

// ---------------------------------------------------------------- input

function setTool(name) {
  tool = name;
  document.getElementById("tool-goal").classList.toggle("active", name === "goal");
  document.getElementById("tool-pose").classList.toggle("active", name === "pose");
  text("hint", name === "goal" ? "Click on the map for a goal; drag to give its heading."
                               : "Click where the robot is; drag to give its heading.");
}

canvas.addEventListener("mousedown", (ev) => {
  if (!info) return;
  const [x, y] = eventToWorld(ev);
  drag = { x, y, th: 0 };
  draw();
});
canvas.addEventListener("mousemove", (ev) => {
  if (!drag) return;
  const [x, y] = eventToWorld(ev);
  if (Math.hypot(x - drag.x, y - drag.y) > 0.05) drag.th = Math.atan2(y - drag.y, x - drag.x);
  draw();
});
window.addEventListener("mouseup", async (ev) => {
  if (!drag) return;
  const [x, y] = eventToWorld(ev);
  if (Math.hypot(x - drag.x, y - drag.y) > 0.05) drag.th = Math.atan2(y - drag.y, x - drag.x);
  const pose = { x: drag.x, y: drag.y, th: drag.th };
  drag = null;
  await post(tool === "goal" ? "goal" : "pose", pose);
  if (tool === "pose") setTool("goal");
});

document.getElementById("tool-goal").onclick = () => setTool("goal");
document.getElementById("tool-pose").onclick = () => setTool("pose");
document.getElementById("start").onclick = () => post("mission", { name: document.getElementById("missions").value });
document.getElementById("pause").onclick = () => post("pause");
document.getElementById("resume").onclick = () => post("resume");
document.getElementById("abort").onclick = () => post("abort");
document.getElementById("reset").onclick = () => post("reset");
document.getElementById("estop-press").onclick = () => post("estop", { pressed: true });
document.getElementById("estop-release").onclick = () => post("estop", { pressed: false });

// ---------------------------------------------------------------- the stream

function connect() {
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/api/ws" + q);
  const conn = document.getElementById("conn");
  ws.onopen = () => { conn.textContent = "live"; conn.className = "ok"; };
  ws.onmessage = (ev) => { state = JSON.parse(ev.data); show(); draw(); };
  ws.onclose = () => { conn.textContent = "disconnected: retrying"; conn.className = "bad"; setTimeout(connect, 1000); };
}

async function start() {
  const r = await fetch("/api/info" + q, { headers: authHeaders });
  info = await r.json();
  text("mode", info.mode + " · " + info.world.split("/").pop());
  for (const el of document.querySelectorAll(".sim-only")) el.hidden = info.mode !== "simulator";
  const select = document.getElementById("missions");
  for (const name of info.missions) {
    const o = document.createElement("option"); o.value = name; o.textContent = name; select.appendChild(o);
  }
  const aspect = info.map.height / info.map.width;
  canvas.height = Math.round(canvas.width * aspect);
  mapImage.onload = draw;
  mapImage.src = "/api/map.png" + q;
  connect();
}

start();
