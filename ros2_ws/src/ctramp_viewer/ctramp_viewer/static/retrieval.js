// Retrieval page: a stroke drawn on the canvas goes to /api/retrieve and /api/whatif in metres.
"use strict";

const canvas = document.getElementById("draw"), ctx = canvas.getContext("2d");
const state = window.ctrampRetrieval = {sizeM: 30, poolSize: 0, stroke: [], drawing: false,
                                         history: [], lastMs: null, lastMessage: "", results: 0};
let requestId = 0;

function toMetres(ev) {
  const rect = canvas.getBoundingClientRect();
  const u = (ev.clientX - rect.left) / rect.width, v = (ev.clientY - rect.top) / rect.height;
  return [u * state.sizeM, (1 - v) * state.sizeM];
}
function toPx([x, y]) { return [x / state.sizeM * canvas.width, (1 - y / state.sizeM) * canvas.height]; }

function drawGrid() {
  ctx.fillStyle = "#1c1f26"; ctx.fillRect(0, 0, canvas.width, canvas.height);
  ctx.strokeStyle = "#333"; ctx.fillStyle = "#777"; ctx.font = "11px system-ui";
  for (let m = 0; m <= state.sizeM; m += 5) {
    const [u] = toPx([m, 0]), [, v] = toPx([0, m]);
    ctx.beginPath(); ctx.moveTo(u, 0); ctx.lineTo(u, canvas.height); ctx.moveTo(0, v); ctx.lineTo(canvas.width, v); ctx.stroke();
    if (m > 0 && m < state.sizeM) { ctx.fillText(m + " m", u + 2, canvas.height - 4); ctx.fillText(m + " m", 2, v - 2); }
  }
}

function drawStroke() {
  drawGrid();
  if (!state.stroke.length) return;
  ctx.strokeStyle = "#ff5a5a"; ctx.lineWidth = 3; ctx.beginPath();
  state.stroke.forEach((p, i) => { const [u, v] = toPx(p); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
  ctx.stroke();
  const [u, v] = toPx(state.stroke[0]); ctx.fillStyle = "#ff5a5a"; ctx.beginPath(); ctx.arc(u, v, 5, 0, 2 * Math.PI); ctx.fill();
}

function say(text, isError) {
  const el = document.getElementById("message");
  el.textContent = text; el.className = "message " + (isError ? "error" : "info");
  state.lastMessage = text;
}

canvas.addEventListener("mousedown", ev => {
  state.drawing = true; state.stroke = [toMetres(ev)]; drawStroke(); ev.preventDefault();
});
// moves and the release are followed on the window, so a stroke that leaves the square is seen
window.addEventListener("mousemove", ev => {
  if (!state.drawing) return;
  state.stroke.push(toMetres(ev)); drawStroke();
});
window.addEventListener("mouseup", ev => {
  if (!state.drawing) return;
  state.drawing = false;
  strokeDone(performance.now());
});

async function postJson(url, body) {
  const resp = await fetch(url, {method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(body)});
  const answer = await resp.json();
  if (!resp.ok) throw new Error(answer.error || ("HTTP " + resp.status));
  return answer;
}

function card(r) {
  const div = document.createElement("div"); div.className = "card";
  const img = document.createElement("img"); img.src = r.image; img.alt = "pool map " + r.index;
  const cap = document.createElement("div");
  cap.textContent = `#${r.rank}  score ${r.score.toFixed(3)}  map ${r.index}`;
  div.append(img, cap);
  div.addEventListener("click", () => { setObserver(r.index); if (state.stroke.length >= 2) whatIf(++requestId); });
  return div;
}

async function strokeDone(t0) {
  const id = ++requestId, k = parseInt(document.getElementById("k").value, 10) || 10;
  const points = state.stroke.map(([x, y]) => [Math.round(x * 1000) / 1000, Math.round(y * 1000) / 1000]);
  try {
    const answer = await postJson("/api/retrieve", {points, k});
    if (id !== requestId) return;
    const box = document.getElementById("results"); box.innerHTML = "";
    answer.results.forEach(r => box.appendChild(card(r)));
    document.getElementById("k-shown").textContent = answer.k;
    await Promise.all([...box.querySelectorAll("img")].map(im => im.decode().catch(() => null)));
    const ms = performance.now() - t0;
    state.lastMs = ms; state.results = answer.k;
    state.history.push({ms, server_ms: answer.retrieval_ms, k: answer.k, pool: answer.pool_size});
    document.getElementById("timing").textContent =
      `top-${answer.k} of ${answer.pool_size} in ${ms.toFixed(0)} ms (model ${answer.retrieval_ms.toFixed(1)} ms)`;
    say(`Stroke of ${points.length} points: ${answer.k} maps retrieved.`, false);
    whatIf(id);
  } catch (err) {
    if (id !== requestId) return;
    document.getElementById("results").innerHTML = ""; document.getElementById("whatif").innerHTML = "";
    state.results = 0;
    say(err.message, true);
  }
}

async function whatIf(id) {
  const observer = parseInt(document.getElementById("observer").value, 10) || 0;
  try {
    const answer = await postJson("/api/whatif", {points: state.stroke, observer_index: observer});
    if (id !== requestId) return;
    const box = document.getElementById("whatif"); box.innerHTML = "";
    const fig = (src, text) => {
      const f = document.createElement("figure"), img = document.createElement("img"), c = document.createElement("figcaption");
      img.src = src; c.textContent = text; f.append(img, c); box.appendChild(f);
    };
    fig(`/api/pool/${observer}.png`, `observer map ${observer}: ${answer.observed_cells} cells observed`);
    for (const p of answer.panels) fig(p.image, `${p.label}: ${p.predicted_cells} cells predicted (I = ${p.info_gain.toFixed(3)})`);
  } catch (err) {
    if (id === requestId) say(err.message, true);
  }
}

function setObserver(index) {
  const max = Math.max(0, state.poolSize - 1), i = Math.min(max, Math.max(0, index | 0));
  document.getElementById("observer").value = i;
  document.getElementById("observer-img").src = `/api/pool/${i}.png`;
  document.querySelectorAll(".card").forEach(c => c.classList.toggle("chosen", c.querySelector("img").alt === "pool map " + i));
}

document.getElementById("clear").addEventListener("click", () => {
  state.stroke = []; drawStroke(); requestId++;
  document.getElementById("results").innerHTML = ""; document.getElementById("whatif").innerHTML = "";
  say("Press, drag and release inside the square.", false);
});
document.getElementById("observer").addEventListener("change", ev => {
  setObserver(parseInt(ev.target.value, 10)); if (state.stroke.length >= 2) whatIf(++requestId);
});
document.getElementById("random").addEventListener("click", () => {
  setObserver(Math.floor(Math.random() * state.poolSize)); if (state.stroke.length >= 2) whatIf(++requestId);
});

fetch("/api/pool").then(r => r.json()).then(info => {
  state.sizeM = info.size_m; state.poolSize = info.size;
  document.getElementById("pool-info").textContent = `pool: ${info.description}; methods: ${info.methods.join(", ")}`;
  document.getElementById("k").value = info.k; document.getElementById("k-shown").textContent = info.k;
  document.getElementById("observer").max = info.size - 1;
  drawStroke(); setObserver(0);
  state.ready = true;
});
drawGrid();
