// The virtual Kinect: the workbench camera's point cloud (a downsampled registered cloud,
// world frame) drawn from above, lowest points first so the tops of things stay visible.

import { getJSON, parseData, start } from "./common.js";

const MARGIN = 0.25; // m around the table
const DOT = 5; // px

const canvas = document.getElementById("cloud");
const ctx = canvas.getContext("2d");
const info = document.getElementById("cloud-info");
const stats = { clouds: 0, points: 0, lastAt: null, t: null };
window.cobench = Object.assign(window.cobench || {}, { kinect: stats });

const layout = await getJSON("/api/layout");
const [tableX, tableY] = layout.table;
const x0 = -tableX / 2 - MARGIN;
const y1 = tableY / 2 + MARGIN;
const scale = canvas.width / (tableX + 2 * MARGIN);
canvas.height = Math.round((tableY + 2 * MARGIN) * scale);

function toCanvas(x, y) {
  return [(x - x0) * scale, (y1 - y) * scale];
}

function drawBackground() {
  ctx.fillStyle = "#111318";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  const [px, py] = toCanvas(-tableX / 2, tableY / 2);
  ctx.strokeStyle = "rgba(255, 255, 255, 0.35)";
  ctx.lineWidth = 1;
  ctx.strokeRect(px, py, tableX * scale, tableY * scale);
}

function draw(cloud) {
  drawBackground();
  const points = cloud.points || [];
  const colors = cloud.colors || [];
  const order = points.map((_, i) => i).sort((a, b) => points[a][2] - points[b][2]);
  for (const i of order) {
    const [x, y] = points[i];
    const [r, g, b] = colors[i] || [200, 200, 200];
    const [px, py] = toCanvas(x, y);
    ctx.fillStyle = `rgb(${r}, ${g}, ${b})`;
    ctx.fillRect(px - DOT / 2, py - DOT / 2, DOT, DOT);
  }
  stats.clouds++;
  stats.points = points.length;
  stats.lastAt = performance.now();
  stats.t = cloud.t ?? null;
  const t = typeof cloud.t === "number" ? ` · t ${cloud.t.toFixed(2)} s` : "";
  info.textContent = `${points.length} points${t}`;
}

drawBackground();
const { config, ros } = await start();
if (!config.mode) info.textContent = "no simulation is running (task tree only)";
ros.subscribe("/kinect/points", "std_msgs/String", (msg) => {
  const cloud = parseData(msg);
  if (cloud) draw(cloud);
});
