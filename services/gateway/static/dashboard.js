// FleetSight dashboard: tracks from the WebSocket stream drawn from above, plus service health.
"use strict";

const state = {
  camera: "", latest: null, received: [], dropped: 0, socket: null, stale: false,
  trails: new Map(),  // track id -> [[x, y, time ms], ...] of the last TRAIL_MS
};
const TRAIL_MS = 5000;
const COLOURS = ["#4cc9f0", "#f72585", "#b5e48c", "#ffb703", "#9d4edd", "#fb8500", "#06d6a0", "#ef476f"];
const GRID_M = 0.5;

// With gateway tokens set, the dashboard is opened once as /?token=<token>: the gateway answers
// with a redirect to / that sets an HttpOnly, SameSite=Strict cookie (auth.py). Every request of
// this page -- fetch (credentials "same-origin"), the WebSocket handshake, the preview's <img> --
// carries that cookie by itself; the script never sees the token.
function api(path) {
  return fetch(path, { credentials: "same-origin" });
}

function colourOf(trackId) { return COLOURS[trackId % COLOURS.length]; }

function yawOf(q) {
  const [x, y, z, w] = q;
  return Math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
}

function connect() {
  const params = new URLSearchParams({ max_rate_hz: "30" });
  if (state.camera) params.set("camera", state.camera);
  const query = `?${params}`;
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const socket = new WebSocket(`${scheme}://${location.host}/v1/stream/tracks${query}`);
  state.socket = socket;
  setConnection("connecting…", "");
  socket.onopen = () => setConnection("live", "live");
  socket.onmessage = (event) => {
    const message = JSON.parse(event.data);
    if (message.type === "error") { setConnection(message.message, "down"); return; }
    if (message.type === "stale") {
      state.stale = true;
      setConnection(`camera ${message.camera_id} silent for ${message.silent_s.toFixed(1)} s`, "down");
      if (state.latest) render();
      return;
    }
    if (message.type === "live") { state.stale = false; setConnection("live", "live"); return; }
    if (message.type !== "tracks") return;
    state.stale = message.stale;
    state.latest = message.data;
    remember(message.data);
    state.dropped = message.dropped_total;
    state.received.push(performance.now());
    render();
  };
  socket.onclose = () => {
    if (state.socket !== socket) return;  // replaced by a camera change
    setConnection("disconnected, retrying", "down");
    setTimeout(connect, 1000);
  };
}

function remember(set) {
  const now = performance.now();
  for (const track of set.tracks) {
    if (!track.pose || set.frame_id !== "world") continue;
    const trail = state.trails.get(track.track_id) || [];
    trail.push([track.pose.translation_m[0], track.pose.translation_m[1], now]);
    state.trails.set(track.track_id, trail);
  }
  for (const [id, trail] of state.trails) {
    while (trail.length && now - trail[0][2] > TRAIL_MS) trail.shift();
    if (!trail.length) state.trails.delete(id);
  }
}

async function offerTruth() {
  // Only a sim camera has a ground truth to overlay (GET /v1/cameras/{id} names its source).
  const toggle = document.getElementById("truth-toggle");
  try {
    const camera = await (await api(`/v1/cameras/${encodeURIComponent(state.camera)}`)).json();
    toggle.hidden = camera.source !== "sim";
  } catch (error) {
    toggle.hidden = true;
  }
}

function showPreview() {
  offerTruth();
  const image = document.getElementById("preview");
  const on = document.getElementById("preview-on").checked;
  if (!on || !state.camera) { image.removeAttribute("src"); image.dataset.loaded = ""; return; }
  const params = new URLSearchParams({ fps: "10" });
  if (document.getElementById("truth-on").checked) params.set("truth", "true");
  // Closing the old stream (a new src) is what lets the gateway stop encoding it.
  image.src = `/v1/cameras/${encodeURIComponent(state.camera)}/preview.mjpg?${params}`;
}

function setConnection(text, kind) {
  const badge = document.getElementById("connection");
  badge.textContent = text;
  badge.className = `badge ${kind}`;
}

function render() {
  const set = state.latest;
  if (!set) return;
  drawFloor(set.tracks);
  fillTable(set.tracks);
  const now = performance.now();
  state.received = state.received.filter((t) => now - t < 2000);
  document.getElementById("rate").textContent = `${(state.received.length / 2).toFixed(1)} sets/s`;
  const ageMs = (Date.now() * 1e6 - set.capture_ns) / 1e6;
  document.getElementById("latency").textContent =
    `frame ${set.seq}, age ${ageMs.toFixed(0)} ms, dropped ${state.dropped}`;
}

function viewBounds(tracks) {
  const xs = tracks.filter((t) => t.pose).map((t) => t.pose.translation_m[0]);
  const ys = tracks.filter((t) => t.pose).map((t) => t.pose.translation_m[1]);
  const half = Math.max(1.5, ...xs.map(Math.abs), ...ys.map(Math.abs)) + 0.3;
  return half;
}

function drawFloor(tracks) {
  const canvas = document.getElementById("floor");
  const context = canvas.getContext("2d");
  const half = viewBounds(tracks);
  const scale = Math.min(canvas.width, canvas.height) / (2 * half);
  const toPixel = (x, y) => [canvas.width / 2 + x * scale, canvas.height / 2 - y * scale];
  context.clearRect(0, 0, canvas.width, canvas.height);
  context.strokeStyle = "#1f252d";
  context.lineWidth = 1;
  for (let g = -Math.ceil(half * 2) * GRID_M; g <= half * 2; g += GRID_M) {
    const [gx] = toPixel(g, 0);
    const [, gy] = toPixel(0, g);
    context.beginPath(); context.moveTo(gx, 0); context.lineTo(gx, canvas.height); context.stroke();
    context.beginPath(); context.moveTo(0, gy); context.lineTo(canvas.width, gy); context.stroke();
  }
  let trailPoints = 0;
  for (const [id, trail] of state.trails) {
    if (trail.length < 2) continue;
    context.beginPath();
    trail.forEach(([x, y], i) => {
      const [px, py] = toPixel(x, y);
      if (i === 0) context.moveTo(px, py); else context.lineTo(px, py);
    });
    context.strokeStyle = colourOf(id);
    context.globalAlpha = 0.7;
    context.lineWidth = 3;
    context.stroke();
    context.globalAlpha = 1;
    trailPoints += trail.length;
  }
  canvas.dataset.trailPoints = String(trailPoints);
  let drawn = 0;
  for (const track of tracks) {
    if (!track.pose) continue;
    const [x, y] = track.pose.translation_m;
    const [px, py] = toPixel(x, y);
    const yaw = yawOf(track.pose.rotation_xyzw);
    const colour = track.state === "lost" ? "#666" : colourOf(track.track_id);
    const size = 0.16 * scale;
    context.save();
    context.translate(px, py);
    context.rotate(-yaw);
    context.beginPath();
    context.moveTo(size, 0); context.lineTo(-size * 0.7, size * 0.6); context.lineTo(-size * 0.7, -size * 0.6);
    context.closePath();
    context.lineWidth = 2;
    context.strokeStyle = colour;
    context.fillStyle = colour;
    if (track.state === "confirmed") context.fill(); else context.stroke();
    context.restore();
    context.fillStyle = "#e6e6e6";
    context.font = "13px system-ui";
    context.fillText(`#${track.track_id}`, px + size, py - size);
    drawn += 1;
  }
  canvas.dataset.drawnTracks = String(drawn);
}

function fillTable(tracks) {
  const body = document.querySelector("#tracks tbody");
  body.replaceChildren(...tracks.map((track) => {
    const row = document.createElement("tr");
    const pose = track.pose;
    const velocity = track.velocity ? track.velocity.linear_mps : [0, 0, 0];
    const cells = [
      track.track_id, track.class_name, track.state,
      pose ? pose.translation_m[0].toFixed(3) : "–", pose ? pose.translation_m[1].toFixed(3) : "–",
      pose ? (yawOf(pose.rotation_xyzw) * 180 / Math.PI).toFixed(1) : "–",
      Math.hypot(velocity[0], velocity[1]).toFixed(2), track.hits, quality(track),
    ];
    for (const value of cells) {
      const cell = document.createElement("td");
      cell.textContent = value;
      row.appendChild(cell);
    }
    row.style.color = colourOf(track.track_id);
    return row;
  }));
  document.getElementById("track-count").textContent = `(${tracks.length})`;
}

// What a reader should trust of a row: stale data, a coasting track (predicted, not seen), and
// the position's standard deviation where the tracker publishes a covariance (x, y first).
function quality(track) {
  const flags = [];
  if (state.stale) flags.push("stale");
  if (track.time_since_update > 0) flags.push(`coasting ${track.time_since_update}`);
  const c = track.covariance;
  if (c && c.length >= 2 && state.latest && state.latest.frame_id === "world") flags.push(`σ ${Math.sqrt(Math.max(0, c[0][0] + c[1][1])).toFixed(2)} m`);
  return flags.length ? flags.join(" · ") : "ok";
}

async function refreshHealth() {
  try {
    const health = await (await api("/v1/health")).json();
    const list = document.getElementById("services");
    list.replaceChildren(...health.services.map((row) => {
      const item = document.createElement("li");
      const status = row.status;
      const healthy = row.alive && !row.stale && status && status.state === "running";
      item.className = healthy ? "ok" : "bad";
      const detail = status ? ` ${status.state}, ${status.fps.toFixed(1)}/s, rejected ${status.rejected}` : " no status";
      item.textContent = `${row.service} ${row.instance}:${detail}`;
      return item;
    }));
  } catch (error) {
    console.warn("health refresh failed", error);
  }
}

async function refreshCameras() {
  try {
    const cameras = (await (await api("/v1/cameras")).json()).cameras;
    const select = document.getElementById("camera");
    const known = new Set([...select.options].map((o) => o.value));
    for (const camera of cameras) {
      if (!known.has(camera.camera_id)) select.add(new Option(camera.camera_id, camera.camera_id));
    }
    if (!state.camera && select.options.length) {
      state.camera = select.value;
      if (state.socket) { const old = state.socket; state.socket = null; old.close(); }
      connect();
      showPreview();
    }
  } catch (error) {
    console.warn("camera refresh failed", error);
  }
}

document.getElementById("preview-on").addEventListener("change", showPreview);
document.getElementById("truth-on").addEventListener("change", showPreview);
document.getElementById("preview").addEventListener("load", (event) => {
  event.target.dataset.loaded = String(event.target.naturalWidth);
});

document.getElementById("camera").addEventListener("change", (event) => {
  state.camera = event.target.value;
  state.trails.clear();
  showPreview();
  const old = state.socket;
  state.socket = null;
  if (old) old.close();
  connect();
});

refreshCameras();
setInterval(refreshCameras, 3000);
refreshHealth();
setInterval(refreshHealth, 2000);
setTimeout(() => { if (!state.socket) connect(); }, 1500);
