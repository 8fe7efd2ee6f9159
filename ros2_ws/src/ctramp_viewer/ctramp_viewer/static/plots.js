// Small line plots on a canvas: drawPlot(canvas, [{points: [[t, v], ...], color, label}], opts)
"use strict";

function drawPlot(canvas, series, opts) {
  opts = opts || {};
  const ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height, L = 38, B = 16, T = 6, R = 6;
  ctx.clearRect(0, 0, W, H);
  let tMin = Infinity, tMax = -Infinity, vMin = opts.vMin ?? Infinity, vMax = opts.vMax ?? -Infinity;
  for (const s of series) {
    for (const [t, v] of s.points) {
      tMin = Math.min(tMin, t); tMax = Math.max(tMax, t);
      if (opts.vMin === undefined) vMin = Math.min(vMin, v);
      if (opts.vMax === undefined) vMax = Math.max(vMax, v);
    }
  }
  ctx.fillStyle = "#9aa0aa"; ctx.font = "10px system-ui, sans-serif";
  if (!isFinite(tMin)) { ctx.fillText("no data yet", L + 4, H / 2); return; }
  if (vMax - vMin < 1e-9) { vMax = vMin + 1; }
  if (tMax - tMin < 1e-9) { tMax = tMin + 1; }
  const x = t => L + (t - tMin) / (tMax - tMin) * (W - L - R);
  const y = v => T + (1 - (v - vMin) / (vMax - vMin)) * (H - T - B);
  ctx.strokeStyle = "#444"; ctx.beginPath(); ctx.moveTo(L, T); ctx.lineTo(L, H - B); ctx.lineTo(W - R, H - B); ctx.stroke();
  const fmt = opts.format || (v => v.toPrecision(3));
  ctx.fillText(fmt(vMax), 2, T + 8); ctx.fillText(fmt(vMin), 2, H - B);
  // wall-clock stamps (real robots, a bag) read better as a span; sim time as it is
  const right = tMax > 1e6 ? "now" : "t = " + tMax.toFixed(0) + " s";
  ctx.fillText(tMax > 1e6 ? "-" + (tMax - tMin).toFixed(0) + " s" : tMin.toFixed(0) + " s", L, H - 3);
  ctx.fillText(right, W - R - ctx.measureText(right).width, H - 3);
  let legendX = L + 6;
  for (const s of series) {
    if (!s.points.length) continue;
    ctx.strokeStyle = s.color; ctx.lineWidth = 1.5; ctx.beginPath();
    s.points.forEach(([t, v], i) => (i ? ctx.lineTo(x(t), y(v)) : ctx.moveTo(x(t), y(v))));
    ctx.stroke(); ctx.lineWidth = 1;
    if (s.label) { ctx.fillStyle = s.color; ctx.fillText(s.label, legendX, T + 10); legendX += ctx.measureText(s.label).width + 10; }
  }
}
