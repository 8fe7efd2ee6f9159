// Live page: one websocket, server-pushed "hello", "state" and "map" messages (protocol.py).
"use strict";

const COLORS = ["#ff6b6b", "#4dabf7", "#ffd43b", "#69db7c", "#da77f2", "#ffa94d"];
const viewer = window.ctrampViewer = {
  connected: false, hello: null, state: null, mapEvents: [], errors: [], layers: {}, versions: {},
};
const panels = {};  // robot -> {box, img, canvas, select, title, empty}

function colorOf(robot) {
  const ids = Object.keys((viewer.state && viewer.state.robots) || {}).sort();
  const k = Math.max(0, ids.indexOf(robot));
  return COLORS[k % COLORS.length];
}

function fmtBytes(n) {
  if (n === null || n === undefined) return "--";
  if (n >= 1e6) return (n / 1e6).toFixed(2) + " MB";
  if (n >= 1e3) return (n / 1e3).toFixed(1) + " kB";
  return n + " B";
}

function makePanel(robot) {
  const hello = viewer.hello || {layers: ["working"], layer_labels: {working: "working map"}};
  const panel = document.createElement("div");
  panel.className = "panel"; panel.id = "panel-" + robot;
  const title = document.createElement("h2");
  const select = document.createElement("select");
  select.id = "layer-" + robot;
  for (const layer of hello.layers) {
    const opt = document.createElement("option");
    opt.value = layer; opt.textContent = hello.layer_labels[layer] || layer;
    select.appendChild(opt);
  }
  select.addEventListener("change", () => send({type: "select", robot, layer: select.value}));
  const box = document.createElement("div"); box.className = "mapbox";
  const img = document.createElement("img"); img.id = "map-" + robot; img.alt = robot + " map"; img.hidden = true;
  const canvas = document.createElement("canvas"); canvas.width = 720; canvas.height = 720;
  const empty = document.createElement("div"); empty.className = "empty"; empty.textContent = "no map yet";
  empty.id = "empty-" + robot;
  box.append(img, canvas, empty);
  const sub = document.createElement("div"); sub.className = "sub"; sub.id = "sub-" + robot;
  panel.append(title, select, box, sub);
  document.getElementById("robots").appendChild(panel);
  panels[robot] = {panel, title, select, box, img, canvas, empty, sub};
  document.getElementById("no-robots").hidden = true;
  return panels[robot];
}

function toPx(grid, W, H) {
  const w = grid.width * grid.resolution_m, h = grid.height * grid.resolution_m;
  return ([x, y]) => [(x - grid.origin[0]) / w * W, (1 - (y - grid.origin[1]) / h) * H];
}

function drawOverlay(robot) {
  const p = panels[robot], st = viewer.state;
  if (!p || !st) return;
  const r = st.robots[robot], ctx = p.canvas.getContext("2d");
  const W = p.canvas.width, H = p.canvas.height, px = toPx(r.grid, W, H);
  ctx.clearRect(0, 0, W, H);
  const line = (pts, color, width, dash) => {
    if (!pts || pts.length < 2) return;
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.setLineDash(dash || []); ctx.beginPath();
    pts.forEach((q, i) => { const [u, v] = px(q); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
    ctx.stroke(); ctx.setLineDash([]);
  };
  for (const link of st.links) {  // open links from this robot
    if (link.src !== robot || !link.in_range) continue;
    const a = r.pose, b = st.robots[link.dst] && st.robots[link.dst].pose;
    if (!a || !b) continue;
    line([a, b], "rgba(255,255,255,0.8)", 2, [4, 4]);
    const [u, v] = px([(a[0] + b[0]) / 2, (a[1] + b[1]) / 2]);
    ctx.fillStyle = "#fff"; ctx.font = "20px system-ui"; ctx.fillText(fmtBytes(link.bytes_delivered), u + 6, v - 6);
  }
  line(r.trajectory, colorOf(robot), 3);
  line(r.plan, "#ffffff", 2.5, [10, 6]);
  if (r.goal) {
    const [u, v] = px(r.goal);
    ctx.strokeStyle = "#fff"; ctx.lineWidth = 3; ctx.beginPath(); ctx.arc(u, v, 12, 0, 2 * Math.PI); ctx.stroke();
  }
  for (const [other, o] of Object.entries(st.robots)) {
    if (!o.pose) continue;
    const [u, v] = px(o.pose);
    ctx.fillStyle = colorOf(other); ctx.strokeStyle = "#000"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(u, v, other === robot ? 10 : 7, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  }
}

function onState(st) {
  viewer.state = st;
  const ids = Object.keys(st.robots).sort();
  document.getElementById("robot-count").textContent = ids.length;
  document.getElementById("sim-time").textContent = st.sim_time_s === null ? "--" : st.sim_time_s.toFixed(1) + " s";
  document.getElementById("rtf").textContent = st.rtf === null ? "--" : st.rtf.toFixed(2);
  for (const robot of ids) {
    const p = panels[robot] || makePanel(robot), r = st.robots[robot];
    p.title.innerHTML = "";
    const sw = document.createElement("span"); sw.className = "swatch"; sw.style.background = colorOf(robot);
    p.title.append(sw, document.createTextNode(robot + (r.goal_state ? " \u2014 " + r.goal_state : "")));
    const pct = v => (v === null ? "--" : (100 * v).toFixed(1) + " %");
    p.sub.textContent = `coverage ${pct(r.coverage)} \u00b7 info gain ${r.info_gain === null ? "--" : r.info_gain.toFixed(3)}` +
      ` \u00b7 predictions ${r.predictions}` + (r.has_map ? "" : " \u00b7 no map yet");
    drawOverlay(robot);
  }
  const body = document.querySelector("#links tbody"); body.innerHTML = "";
  for (const l of st.links) {
    const tr = document.createElement("tr");
    const cells = [`${l.src} \u2192 ${l.dst}`, l.in_range ? "\u25cf yes" : "no",
      l.distance_m === null ? "--" : l.distance_m.toFixed(1), fmtBytes(l.bytes_sent), fmtBytes(l.bytes_delivered),
      l.messages_delivered ?? "--"];
    for (const c of cells) { const td = document.createElement("td"); td.textContent = c; tr.appendChild(td); }
    body.appendChild(tr);
  }
  document.getElementById("no-links").hidden = st.links.length > 0;
  drawHealth(st.health || []);
  const seriesOf = key => ids.map(r => ({points: st.series[key][r] || [], color: colorOf(r), label: r}));
  drawPlot(document.getElementById("plot-coverage"), seriesOf("coverage"), {vMin: 0, format: v => (100 * v).toFixed(0) + "%"});
  drawPlot(document.getElementById("plot-info-gain"), seriesOf("info_gain"), {format: v => v.toFixed(3)});
  drawPlot(document.getElementById("plot-rtf"), [{points: st.series.rtf, color: "#e6e6e6"}], {vMin: 0});
}

function drawHealth(nodes) {  // one badge per node: its newest /diagnostics level, message on hover
  const box = document.getElementById("health"); box.innerHTML = "";
  let group = null, hw = null;
  for (const n of nodes) {
    if (n.hardware_id !== hw) {
      hw = n.hardware_id; group = document.createElement("div"); group.className = "health-group";
      const label = document.createElement("span"); label.className = "hw"; label.textContent = hw || "-";
      group.appendChild(label); box.appendChild(group);
    }
    const badge = document.createElement("span");
    badge.className = "badge level-" + n.level.toLowerCase();
    badge.dataset.node = n.name; badge.dataset.level = n.level;
    badge.title = n.name + " \u2014 " + n.message;
    badge.textContent = n.name.split(": ")[0].split("/").pop() + " " + n.level;
    group.appendChild(badge);
  }
  document.getElementById("no-health").hidden = nodes.length > 0;
}

function onMap(m) {
  const p = panels[m.robot] || makePanel(m.robot);
  if (p.select.value !== m.layer) return;  // an answer to an older selection
  viewer.versions[m.robot] = m.version;
  if (m.image === null) {
    p.img.hidden = true; p.empty.hidden = false;
    p.empty.textContent = "no " + ((viewer.hello && viewer.hello.layer_labels[m.layer]) || m.layer) + " yet";
    return;
  }
  p.img.onload = () => {
    viewer.mapEvents.push({robot: m.robot, layer: m.layer, version: m.version, stamp_s: m.stamp_s,
                           received_s: Date.now() / 1000});
    if (viewer.mapEvents.length > 500) viewer.mapEvents.shift();
  };
  p.img.src = m.image; p.img.dataset.version = m.version; p.img.dataset.layer = m.layer;
  p.img.hidden = false; p.empty.hidden = true;
}

let ws = null, retryMs = 500;
function send(body) { if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(body)); }

function connect() {
  ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  ws.onopen = () => {
    viewer.connected = true; retryMs = 500;
    document.getElementById("conn").className = "dot on"; document.getElementById("conn-text").textContent = "live";
    for (const [robot, p] of Object.entries(panels)) send({type: "select", robot, layer: p.select.value});
  };
  ws.onclose = () => {
    viewer.connected = false;
    document.getElementById("conn").className = "dot"; document.getElementById("conn-text").textContent = "reconnecting";
    setTimeout(connect, retryMs); retryMs = Math.min(5000, retryMs * 2);
  };
  ws.onmessage = ev => {
    const m = JSON.parse(ev.data);
    if (m.type === "hello") {
      viewer.hello = m;
      document.getElementById("colorbar").src = m.colorbar;
      document.getElementById("tick-max").textContent = m.height_max_m.toFixed(1) + " m";
      document.getElementById("tick-mid").textContent = (m.height_max_m / 2).toFixed(1) + " m";
    } else if (m.type === "state") onState(m);
    else if (m.type === "map") onMap(m);
    else if (m.type === "error") { viewer.errors.push(m.message); console.warn(m.message); }
  };
}
connect();
