// The live page of `guidance web`: follows api/stream (Server-Sent Events: a snapshot, then
// one update per telemetry sample) and draws every vehicle: map (mission, track, vehicle,
// reference and virtual points), state, facts, last events and the command plots. It keeps
// the same caps as the server (the snapshot's `limits`). It only reads: it sends nothing.
"use strict";

const fleet = new Map(); // name -> {data, view, dirty}
let limits = { track_points_max: 5000, command_points_max: 3000, events_max: 8 };
const REDRAW_MS = 200;
const PLOT_HEIGHT_PX = 150;

function number(value, digits) {
  return typeof value === "number" && Number.isFinite(value) ? value.toFixed(digits) : "–";
}

function clock(unixS) {
  if (typeof unixS !== "number") return "";
  const d = new Date(unixS * 1000);
  return d.toTimeString().slice(0, 8);
}

function element(tag, className, text) {
  const node = document.createElement(tag);
  if (className) node.className = className;
  if (text !== undefined) node.textContent = text;
  return node;
}

function emptyData() {
  return {
    alive: null, state: null, received_unix_s: null, mission: [], track: [], commands: [],
    events: [], invalid: 0, last_problem: "",
  };
}

function capped(list, max) {
  if (list.length > max) list.splice(0, list.length - max);
}

// The view of one vehicle: built once, its text and drawings refreshed on change.

function makePlot(host, label, unit, stroke) {
  const opts = {
    width: Math.max(200, host.clientWidth || 520),
    height: PLOT_HEIGHT_PX,
    legend: { show: false },
    cursor: { show: false },
    scales: { x: { time: true } },
    axes: [{}, { label: unit, size: 56, space: 16 }],
    series: [{}, { label, stroke, width: 1.5 }],
  };
  return new uPlot(opts, [[], []], host);
}

function buildView(name) {
  const card = element("article", "vehicle");
  card.dataset.vehicle = name;
  const title = element("h2");
  title.append(element("span", "name", name));
  const alive = element("span", "badge alive", "?");
  const state = element("span", "badge state", "–");
  title.append(alive, state);
  card.append(title);

  const facts = element("dl", "facts");
  const cells = {};
  for (const [key, label] of [
    ["controller", "controller"], ["leg", "leg"], ["position", "north, east"],
    ["yaw", "yaw"], ["cross", "cross-track"], ["surge", "surge"], ["yawrate", "yaw rate"],
    ["age", "last sample"], ["track", "track points"], ["invalid", "invalid samples"],
  ]) {
    facts.append(element("dt", "", label));
    const dd = element("dd", key === "track" ? "track-count" : "fact-" + key, "–");
    facts.append(dd);
    cells[key] = dd;
  }
  const left = element("div", "column");
  const right = element("div", "column");
  const body = element("div", "body");
  body.append(left, right);
  card.append(body);
  left.append(facts);

  const canvas = element("canvas", "map");
  left.append(canvas);
  const legend = element("div", "legend");
  for (const [cls, text] of [
    ["mission", "mission"], ["track", "track"], ["reference", "reference point"],
    ["virtual", "virtual point"],
  ]) {
    const item = element("span", cls);
    item.append(element("i"), document.createTextNode(text));
    legend.append(item);
  }
  left.append(legend);

  const problem = element("p", "problem");
  right.append(element("h3", "", "last events"));
  right.append(problem);
  const events = element("ul", "events");
  right.append(events);

  const plots = element("div", "plots");
  plots.append(element("h3", "", "surge command (m/s)"));
  const surgeHost = element("div", "surge-plot");
  plots.append(surgeHost);
  plots.append(element("h3", "", "yaw-rate command (rad/s)"));
  const yawHost = element("div", "yaw-plot");
  plots.append(yawHost);
  right.append(plots);

  insertSorted(card, name);
  const view = {
    card, alive, state, cells, canvas, problem, events,
    surge: makePlot(surgeHost, "surge", "m/s", "#2f6fb3"),
    yaw: makePlot(yawHost, "yaw rate", "rad/s", "#e07b00"),
  };
  new ResizeObserver(() => {
    const width = Math.max(200, plots.clientWidth);
    view.surge.setSize({ width, height: PLOT_HEIGHT_PX });
    view.yaw.setSize({ width, height: PLOT_HEIGHT_PX });
    markDirty(name);
  }).observe(plots);
  return view;
}

function insertSorted(card, name) {
  const main = document.getElementById("vehicles");
  const after = [...main.querySelectorAll(".vehicle")].find((c) => c.dataset.vehicle > name);
  main.insertBefore(card, after || null);
  document.getElementById("empty").hidden = true;
}

function entry(name) {
  let item = fleet.get(name);
  if (!item) {
    item = { data: emptyData(), view: buildView(name), dirty: true };
    fleet.set(name, item);
  }
  return item;
}

function markDirty(name) {
  const item = fleet.get(name);
  if (item) item.dirty = true;
}

function removeVehicle(name) {
  const item = fleet.get(name);
  if (!item) return;
  item.view.surge.destroy();
  item.view.yaw.destroy();
  item.view.card.remove();
  fleet.delete(name);
  document.getElementById("empty").hidden = fleet.size > 0;
}

// What the stream says.

function applySnapshot(snapshot) {
  limits = snapshot.limits || limits;
  document.getElementById("prefix").textContent = "under " + snapshot.prefix + "/";
  for (const name of [...fleet.keys()]) {
    if (!(name in snapshot.vehicles)) removeVehicle(name);
  }
  for (const [name, data] of Object.entries(snapshot.vehicles)) {
    const item = entry(name);
    item.data = Object.assign(emptyData(), data);
    item.dirty = true;
  }
}

function applyUpdate(update) {
  const item = entry(update.vehicle);
  const data = item.data;
  if ("alive" in update) data.alive = update.alive;
  if ("state" in update) {
    data.state = update.state;
    data.received_unix_s = update.received_unix_s;
  }
  if (update.track_point) {
    data.track.push(update.track_point);
    capped(data.track, limits.track_points_max);
  }
  if (update.mission) data.mission = update.mission;
  if (update.commands) {
    data.commands.push(...update.commands);
    capped(data.commands, limits.command_points_max);
  }
  if (update.event) {
    data.events.unshift(update.event);
    data.events.length = Math.min(data.events.length, limits.events_max);
  }
  if ("invalid" in update) {
    data.invalid = update.invalid;
    data.last_problem = update.last_problem;
  }
  item.dirty = true;
}

// Drawing.

function renderAge(item, nowS) {
  const received = item.data.received_unix_s;
  item.view.cells.age.textContent = received ? `${number(nowS - received, 1)} s ago` : "–";
}

function renderText(item) {
  const { data, view } = item;
  const s = data.state || {};
  view.card.dataset.alive = String(data.alive);
  view.alive.dataset.alive = String(data.alive);
  view.alive.textContent = data.alive === null ? "?" : data.alive ? "alive" : "gone";
  view.state.dataset.state = s.state || "";
  view.state.textContent = s.state || "–";
  const deg = 180 / Math.PI;
  const c = view.cells;
  c.controller.textContent = s.controller || "–";
  c.leg.textContent = typeof s.leg === "number" ? String(s.leg) : "–";
  c.position.textContent = `${number(s.x_m, 2)} m, ${number(s.y_m, 2)} m`;
  c.yaw.textContent = typeof s.yaw_rad === "number" ? `${number(s.yaw_rad * deg, 1)}°` : "–";
  c.cross.textContent = `${number(s.cross_track_m, 2)} m`;
  c.surge.textContent = `${number(s.surge_m_s, 2)} m/s`;
  c.yawrate.textContent = `${number(s.yaw_rate_rad_s, 3)} rad/s`;
  c.track.textContent = String(data.track.length);
  c.invalid.textContent = String(data.invalid);
  view.problem.textContent = s.fault ? `fault: ${s.fault}` : data.last_problem ? `last invalid: ${data.last_problem}` : "";
  view.events.replaceChildren(
    ...data.events.map((event, i) => {
      const li = element("li", i === 0 ? "last-event" : "");
      li.append(element("time", "", clock(event.stamp_unix_s)));
      li.append(document.createTextNode(`${event.kind}: ${event.message}`));
      return li;
    }),
  );
}

function renderPlots(item) {
  const commands = item.data.commands;
  const t = commands.map((p) => p[0]);
  item.view.surge.setData([t, commands.map((p) => p[1])]);
  item.view.yaw.setData([t, commands.map((p) => p[2])]);
}

function niceStep(spanM) {
  const raw = spanM / 6;
  const power = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * power >= raw) return m * power;
  return 10 * power;
}

function renderMap(item) {
  const { data, view } = item;
  const canvas = view.canvas;
  const ratio = window.devicePixelRatio || 1;
  const width = canvas.clientWidth;
  const height = canvas.clientHeight;
  if (!width || !height) return;
  canvas.width = Math.round(width * ratio);
  canvas.height = Math.round(height * ratio);
  const g = canvas.getContext("2d");
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  g.clearRect(0, 0, width, height);
  const s = data.state || {};
  const points = [...data.mission, ...data.track];
  for (const [x, y] of [[s.x_m, s.y_m], [s.reference_x_m, s.reference_y_m], [s.virtual_x_m, s.virtual_y_m]]) {
    if (typeof x === "number" && typeof y === "number") points.push([x, y]);
  }
  if (!points.length) {
    g.fillStyle = "#66717d";
    g.fillText("no position yet", 10, 20);
    return;
  }
  // North up, east right: a point [north, east] goes to (east, -north), equal scales.
  let minN = Infinity, maxN = -Infinity, minE = Infinity, maxE = -Infinity;
  for (const [n, e] of points) {
    minN = Math.min(minN, n); maxN = Math.max(maxN, n);
    minE = Math.min(minE, e); maxE = Math.max(maxE, e);
  }
  const spanM = Math.max(maxN - minN, maxE - minE, 2);
  const margin = 24;
  const scale = Math.min((width - 2 * margin) / Math.max(maxE - minE, 1e-9), (height - 2 * margin) / Math.max(maxN - minN, 1e-9), (Math.min(width, height) - 2 * margin) / spanM);
  const midN = (minN + maxN) / 2, midE = (minE + maxE) / 2;
  const px = (e) => width / 2 + (e - midE) * scale;
  const py = (n) => height / 2 - (n - midN) * scale;

  const step = niceStep(Math.max(width, height) / scale);
  g.strokeStyle = "#eef1f4";
  g.lineWidth = 1;
  g.beginPath();
  const eFrom = Math.floor((midE - width / 2 / scale) / step) * step;
  for (let e = eFrom; px(e) <= width; e += step) { g.moveTo(px(e), 0); g.lineTo(px(e), height); }
  const nFrom = Math.floor((midN - height / 2 / scale) / step) * step;
  for (let n = nFrom; py(n) >= 0; n += step) { g.moveTo(0, py(n)); g.lineTo(width, py(n)); }
  g.stroke();

  const css = getComputedStyle(document.documentElement);
  const colour = (name) => css.getPropertyValue(name).trim();

  if (data.mission.length) {
    g.strokeStyle = colour("--mission");
    g.lineWidth = 2;
    g.setLineDash([6, 4]);
    g.beginPath();
    data.mission.forEach(([n, e], i) => (i ? g.lineTo(px(e), py(n)) : g.moveTo(px(e), py(n))));
    g.stroke();
    g.setLineDash([]);
    g.fillStyle = colour("--mission");
    data.mission.forEach(([n, e], i) => {
      g.beginPath();
      g.arc(px(e), py(n), 3.5, 0, 2 * Math.PI);
      g.fill();
      g.fillText(String(i), px(e) + 6, py(n) - 6);
    });
  }
  if (data.track.length > 1) {
    g.strokeStyle = colour("--track");
    g.lineWidth = 1.5;
    g.beginPath();
    data.track.forEach(([n, e], i) => (i ? g.lineTo(px(e), py(n)) : g.moveTo(px(e), py(n))));
    g.stroke();
  }
  if (typeof s.reference_x_m === "number" && typeof s.reference_y_m === "number") {
    g.fillStyle = colour("--reference");
    g.beginPath();
    g.arc(px(s.reference_y_m), py(s.reference_x_m), 5, 0, 2 * Math.PI);
    g.fill();
  }
  if (typeof s.virtual_x_m === "number" && typeof s.virtual_y_m === "number") {
    g.fillStyle = colour("--virtual");
    const x = px(s.virtual_y_m), y = py(s.virtual_x_m);
    g.beginPath();
    g.moveTo(x, y - 6); g.lineTo(x + 6, y); g.lineTo(x, y + 6); g.lineTo(x - 6, y);
    g.closePath();
    g.fill();
  }
  if (typeof s.x_m === "number" && typeof s.y_m === "number") {
    const yaw = typeof s.yaw_rad === "number" ? s.yaw_rad : 0;
    g.save();
    g.translate(px(s.y_m), py(s.x_m));
    g.rotate(yaw); // yaw from north, clockwise: the same turn on a y-down screen
    g.fillStyle = data.alive === false ? "#9aa4ae" : colour("--bad");
    g.beginPath();
    g.moveTo(0, -11); g.lineTo(7, 8); g.lineTo(0, 4); g.lineTo(-7, 8);
    g.closePath();
    g.fill();
    g.restore();
  }
  // Scale bar and north arrow.
  g.fillStyle = "#66717d";
  g.strokeStyle = "#66717d";
  g.lineWidth = 2;
  g.beginPath();
  g.moveTo(10, height - 10); g.lineTo(10 + step * scale, height - 10);
  g.stroke();
  g.fillText(`${step} m`, 12, height - 14);
  g.fillText("N ↑", width - 30, 16);
}

function redraw() {
  const nowS = Date.now() / 1000;
  for (const item of fleet.values()) {
    renderAge(item, nowS);
    if (!item.dirty) continue;
    item.dirty = false;
    renderText(item);
    renderMap(item);
    renderPlots(item);
  }
}

// The stream.

function connect() {
  const link = document.getElementById("link");
  const source = new EventSource("api/stream");
  source.addEventListener("open", () => {
    link.dataset.link = "live";
    link.textContent = "live";
  });
  source.addEventListener("error", () => {
    link.dataset.link = "lost";
    link.textContent = "connection lost: retrying…";
  });
  source.addEventListener("snapshot", (e) => applySnapshot(JSON.parse(e.data)));
  source.addEventListener("update", (e) => applyUpdate(JSON.parse(e.data)));
  source.addEventListener("removed", (e) => removeVehicle(JSON.parse(e.data).vehicle));
}

connect();
setInterval(redraw, REDRAW_MS);
