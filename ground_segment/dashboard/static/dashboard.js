// COMETS-Z dashboard: draws the LiveView sections pushed over /ws; sends UAV commands to /api/command.
// The map is an SVG whose user units are metres of the mission frame: x = east, y = -north.
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const FRAME_REFRESH_MS = 500;            // each video tile asks for a new image at most this often
const comets = { sections: {}, messages: 0 };   // what the page holds, for people and tests to inspect
window.comets = comets;

const $ = (selector) => document.querySelector(selector);
const fmt = (v, digits = 0) => (v === null || v === undefined ? "-" : Number(v).toFixed(digits));

function svg(tag, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}
const points = (line) => line.map(([e, n]) => `${e},${-n}`).join(" ");

// -- the map's view: zoom with the wheel, pan by dragging, click to pick a target ----------------------
const map = $("#map");
let view = { x: -300, y: -300, w: 600, h: 600 };
let userMoved = false;

function setView(v) {
  view = v;
  map.setAttribute("viewBox", `${v.x} ${v.y} ${v.w} ${v.h}`);
}

function toMap(event) {
  const p = map.createSVGPoint();
  p.x = event.clientX; p.y = event.clientY;
  const q = p.matrixTransform(map.getScreenCTM().inverse());
  return { e: q.x, n: -q.y };
}

map.addEventListener("wheel", (event) => {
  event.preventDefault();
  const at = toMap(event);
  const k = event.deltaY > 0 ? 1.2 : 1 / 1.2;
  const w = Math.min(Math.max(view.w * k, 20), 5000), h = w * view.h / view.w;
  setView({ x: at.e - (at.e - view.x) * w / view.w, y: -at.n - (-at.n - view.y) * h / view.h, w, h });
  userMoved = true;
}, { passive: false });

let drag = null;
map.addEventListener("pointerdown", (event) => { drag = { start: toMap(event), moved: false }; });
map.addEventListener("pointermove", (event) => {
  if (!drag) return;
  const at = toMap(event);
  const de = at.e - drag.start.e, dn = at.n - drag.start.n;
  if (Math.hypot(de, dn) > view.w / 200) {
    drag.moved = true;
    userMoved = true;
    setView({ ...view, x: view.x - de, y: view.y + dn });
  }
});
map.addEventListener("pointerup", (event) => {
  if (drag && !drag.moved) pickTarget(toMap(event));
  drag = null;
});
$("#fit").addEventListener("click", () => { userMoved = false; fitView(); });

function fitView() {
  const box = comets.sections.map?.data;
  if (box) {
    const pad = 20;
    setView({ x: box.east_min - pad, y: -box.north_max - pad,
              w: box.east_max - box.east_min + 2 * pad, h: box.north_max - box.north_min + 2 * pad });
  } else {
    setView({ x: -300, y: -300, w: 600, h: 600 });
  }
}

function pickTarget(at) {
  $("#command [name=target]").value = `${at.e.toFixed(0)},${at.n.toFixed(0)},0`;
  const mark = $("#target-mark");
  mark.replaceChildren();
  const r = view.w / 80;
  svg("path", { d: `M${at.e - r},${-at.n}h${2 * r}M${at.e},${-at.n - r}v${2 * r}` }, mark);
}

(function drawGrid() {
  const grid = $("#grid");
  for (let m = -1000; m <= 1000; m += 50) {
    svg("line", { x1: m, y1: -1000, x2: m, y2: 1000 }, grid);
    svg("line", { x1: -1000, y1: m, x2: 1000, y2: m }, grid);
    if (m % 100 === 0) svg("text", { x: m + 2, y: -2 }, grid).textContent = `${m}`;
  }
})();

// -- the sections ------------------------------------------------------------------------------------
function drawFleet(data) {
  const body = $("#fleet tbody");
  body.replaceChildren();
  const uavs = $("#uavs"), trails = $("#trails");
  uavs.replaceChildren(); trails.replaceChildren();
  for (const u of data.uavs) {
    const row = body.insertRow();
    row.className = u.link;
    const cams = u.cameras.map((c) => `${c.camera} ${fmt(c.frame_hz, 1)} Hz ${fmt(c.latency_ms)} ms`).join(", ");
    const cells = [u.uav, u.link, ...(u.enu || [null, null, null]).map((v) => fmt(v, 1)), fmt(u.yaw_deg),
                   u.battery === null ? "-" : `${Math.round(u.battery * 100)}%`, u.mode || "-", cams];
    cells.forEach((text, i) => { const td = row.insertCell(); td.textContent = text; if (i >= 2 && i <= 6) td.className = "num"; });
    if (u.trail.length > 1) svg("polyline", { points: points(u.trail) }, trails);
    if (!u.enu) continue;
    const marker = svg("g", { class: `uav ${u.present ? "" : "gone"}`, "data-uav": u.uav,
                              "data-east": u.enu[0], "data-north": u.enu[1],
                              transform: `translate(${u.enu[0]},${-u.enu[1]})` }, uavs);
    const s = view.w / 60;
    svg("path", { d: `M0,${-s} L${s * 0.6},${s * 0.7} L0,${s * 0.35} L${-s * 0.6},${s * 0.7} Z`,
                  transform: `rotate(${u.yaw_deg || 0})` }, marker);
    svg("text", { x: s, y: -s / 2, "font-size": s }, marker).textContent = u.uav;
  }
  $("#services").textContent = "services: " + (data.services.map((s) => `${s.role}/${s.name}${s.present ? "" : " (gone)"}`).join(", ") || "none yet");
  const select = $("#command [name=uav]");
  const names = data.uavs.map((u) => u.uav);
  if ([...select.options].map((o) => o.value).join() !== names.join()) {
    const chosen = select.value;
    select.replaceChildren(...names.map((n) => new Option(n, n, false, n === chosen)));
    updateCameraChoice();
  }
}

function updateCameraChoice() {
  const uav = $("#command [name=uav]").value;
  const select = $("#command [name=camera]");
  const cams = (comets.sections.cameras?.data || []).filter((c) => c.uav === uav).map((c) => c.camera);
  select.replaceChildren(new Option("first", ""), ...cams.map((c) => new Option(c, c)));
}
$("#command [name=uav]").addEventListener("change", updateCameraChoice);

function refreshImage(img) {
  // The next image once this one has loaded (or failed), at most every FRAME_REFRESH_MS; none while the tab
  // is hidden (the dashboard then stops receiving the camera's pixels, and takes them again when shown).
  const load = () => { img.src = `${img.dataset.src}?t=${Date.now()}`; };
  const next = () => setTimeout(() => {
    if (!document.hidden) { load(); return; }
    document.addEventListener("visibilitychange", load, { once: true });
  }, FRAME_REFRESH_MS);
  img.onload = () => { img.dataset.loaded = String(Number(img.dataset.loaded || 0) + 1); next(); };
  img.onerror = next;
  load();
}

function drawCameras(data) {
  const video = $("#video");
  for (const c of data) {
    const id = `camera-${c.uav}-${c.camera}`;
    if (document.getElementById(id)) continue;
    const card = document.createElement("div");
    card.className = "camera"; card.id = id;
    card.innerHTML = `<h3>${c.uav} · ${c.camera}${c.channel ? ` (${c.channel})` : ""}</h3><div class="pair">
      <figure><img alt="raw"><figcaption>raw</figcaption></figure>
      <figure><img alt="stabilised"><figcaption>stabilised</figcaption></figure></div>`;
    video.appendChild(card);
    const [raw, stabilised] = card.querySelectorAll("img");
    raw.dataset.src = `/api/frame/${c.uav}/${c.camera}/raw.jpg`;
    stabilised.dataset.src = `/api/frame/${c.uav}/${c.camera}/stabilised.jpg`;
    raw.className = "raw"; stabilised.className = "stabilised";
    refreshImage(raw); refreshImage(stabilised);
  }
  updateCameraChoice();
}

function drawMap(data) {
  if (!data) return;
  const image = $("#mosaic");
  image.setAttribute("href", `/api/map.png?v=${data.stamp_ns}`);
  image.setAttribute("x", data.east_min); image.setAttribute("y", -data.north_max);
  image.setAttribute("width", data.east_max - data.east_min);
  image.setAttribute("height", data.north_max - data.north_min);
  if (!userMoved) fitView();
}

function drawTracks(data) {
  const g = $("#tracks");
  g.replaceChildren();
  for (const t of data) {
    const dot = svg("circle", { cx: t.enu[0], cy: -t.enu[1], r: view.w / 150, class: "track", "data-track": t.track_id }, g);
    svg("title", {}, dot).textContent = `${t.uav}/${t.camera} track ${t.track_id} (${t.state})`;
  }
}

function drawAlarms(data) {
  const g = $("#alarms");
  g.replaceChildren();
  const body = $("#alarms-table tbody");
  body.replaceChildren();
  for (const a of data) {
    const shape = a.outline.length >= 3
      ? svg("polygon", { points: points(a.outline) }, g)
      : svg("circle", { cx: a.enu[0], cy: -a.enu[1], r: Math.max(a.radius_m, 3) }, g);
    shape.setAttribute("class", `alarm ${a.state}`);
    shape.setAttribute("data-alarm", a.alarm_id);
    svg("title", {}, shape).textContent = `${a.alarm_id}: ${a.state} ${a.reason}`;
    const row = body.insertRow();
    [a.alarm_id, a.state, fmt(a.enu[0], 1), fmt(a.enu[1], 1), a.uavs.join(" "), a.reason].forEach((text, i) => {
      const td = row.insertCell(); td.textContent = text;
      if (i === 1) td.className = `state-${a.state}`;
      if (i === 2 || i === 3) td.className = "num";
    });
  }
}

function drawFront(data) {
  if (!data) return;
  const now = $("#front"), past = $("#front-history"), burnt = $("#burnt"), withheld = $("#withheld");
  now.replaceChildren(); past.replaceChildren(); burnt.replaceChildren(); withheld.replaceChildren();
  for (const line of data.lines) svg("polyline", { points: points(line), class: "current" }, now);
  for (const old of data.history) for (const line of old.lines) svg("polyline", { points: points(line) }, past);
  for (const ring of data.burnt) if (ring.length >= 3) svg("polygon", { points: points(ring) }, burnt);
  for (const w of data.withheld) {
    if (w.outline.length < 3) continue;
    const shape = svg("polygon", { points: points(w.outline), class: `withheld ${w.status}` }, withheld);
    svg("title", {}, shape).textContent = `not fire (${w.status}, ${w.area_m2} m²): ${w.reason}`;
  }
  const est = (label, e, unit) => (e ? `${label} ${e[0].toFixed(2)} ± ${e[1].toFixed(2)} ${unit}` : `${label} -`);
  $("#front-figures").textContent = [est("rate of spread", data.rate_of_spread_mps, "m/s"),
    est("flame length", data.flame_length_m, "m"), est("flame height", data.flame_height_m, "m"),
    `${data.history.length + 1} fronts`, `seen by ${data.uavs.join(", ") || "-"}`,
    `${data.withheld.length} fire-like regions withheld`].join(" · ");
}

function drawLatency(data) {
  const parts = [["frame", "raw frame"], ["motion", "motion"], ["tracks", "tracks"], ["fire", "fire"]]
    .map(([k, label]) => (data[k] ? `${label} ${fmt(data[k].median_ms)}/${fmt(data[k].p95_ms)} ms` : `${label} -`));
  $("#latency").textContent = "exposure → " + parts.join(" · ");
}

function drawAcks(data) {
  $("#acks").replaceChildren(...data.slice().reverse().map((a) => {
    const li = document.createElement("li");
    li.textContent = `${a.uav} ${a.status} ${a.verb} (${a.issuer}): ${a.reason}`;
    return li;
  }));
}

function drawErrors(data) {
  $("#errors").replaceChildren(...data.map((e) => {
    const li = document.createElement("li");
    li.textContent = `${e.component}: ${e.count} × ${e.kind} (last: ${e.reason})`;
    return li;
  }));
}

function drawExtensions(data) {
  $("#extensions").replaceChildren(...data.map((x) => {
    const li = document.createElement("li");
    li.textContent = `${x.key}: ${x.count} × ${x.schema}${x.installed ? "" : " (schema not installed here)"}`;
    return li;
  }));
}

const DRAW = { fleet: drawFleet, cameras: drawCameras, map: drawMap, tracks: drawTracks, alarms: drawAlarms,
               front: drawFront, latency: drawLatency, acks: drawAcks, errors: drawErrors,
               extensions: drawExtensions };

function apply(message) {
  comets.messages += 1;
  if (message.mission) { $("#mission").textContent = `· mission ${message.mission}`; document.title = `COMETS-Z ${message.mission}`; }
  for (const [name, section] of Object.entries(message)) {
    if (!DRAW[name]) continue;
    comets.sections[name] = section;
    try { DRAW[name](section.data); } catch (err) { console.error(`drawing ${name}:`, err); }
  }
}

// -- live updates, reconnecting ----------------------------------------------------------------------
function connect(delay = 500) {
  const socket = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  const link = $("#link");
  socket.onopen = () => { link.textContent = "live"; link.className = "link up"; delay = 500; };
  socket.onmessage = (event) => apply(JSON.parse(event.data));
  socket.onclose = () => {
    link.textContent = "reconnecting"; link.className = "link down";
    setTimeout(() => connect(Math.min(delay * 2, 8000)), delay);
  };
}
connect();

// -- commands ----------------------------------------------------------------------------------------
// Beyond loopback, commands carry the dashboard's token, given in the address it printed (#token=...).
const token = (() => {
  const given = new URLSearchParams(location.hash.slice(1)).get("token");
  if (given) { sessionStorage.setItem("comets-token", given); history.replaceState(null, "", location.pathname); }
  return sessionStorage.getItem("comets-token");
})();

function numbers(text, count, what) {
  if (!text.trim()) return null;
  const values = text.split(",").map(Number);
  if (values.length !== count || values.some((v) => !Number.isFinite(v))) throw new Error(`${what}: ${count} numbers separated by commas`);
  return values;
}

$("#command").addEventListener("submit", async (event) => {
  event.preventDefault();
  const form = event.target, out = $("#command-result");
  out.className = ""; out.textContent = "sending…";
  let body;
  try {
    const pantilt = numbers(form.pantilt.value, 2, "pan, tilt");
    body = { uav: form.uav.value, verb: form.verb.value, camera: form.camera.value || null,
             target_enu_m: numbers(form.target.value, 3, "target"),
             pan_deg: pantilt ? pantilt[0] : null, tilt_deg: pantilt ? pantilt[1] : null,
             dwell_s: form.dwell.value ? Number(form.dwell.value) : null };
  } catch (err) {
    out.className = "failed"; out.textContent = err.message; return;
  }
  try {
    const headers = { "Content-Type": "application/json", ...(token ? { "X-Comets-Token": token } : {}) };
    const answer = await fetch("/api/command", { method: "POST", headers, body: JSON.stringify(body) });
    const result = await answer.json();
    if (answer.ok) { out.className = result.status; out.textContent = `${result.uav} ${result.status} ${result.verb}: ${result.reason}`; }
    else { out.className = "failed"; out.textContent = typeof result.detail === "string" ? result.detail : JSON.stringify(result.detail); }
  } catch (err) {
    out.className = "failed"; out.textContent = `the station did not answer: ${err.message}`;
  }
});
