// The live workbench (paper Fig. 2), top-down: the table, blocks, both arms, the hand marker
// (red square) and the social force as a particle field whose blue channel is the force,
// with the ellipse's outline, and each arm's own social force (/social_force/robot: its
// TCP's motion read as a hand) as an orange outline under the hand; beside it the planner's decision, where the robot believes the
// person is heading (a bar per role, or per step an instructor may point at), its candidate
// scores and the scenario's events. Dragging on the view (mouse or touch) publishes the
// virtual hand. The emergency stop's strip sits above it all.

import { el, getJSON, parseData, start } from "./common.js";
import { mountEmergencyStop } from "./estop.js";

const estop = mountEmergencyStop();

const HAND_TOPIC = "/hand/command";
const HAND_TYPE = "geometry_msgs/PointStamped";
const HAND_HEIGHT = 0.14; // m: the pointing height of the dragged hand
const HAND_PERIOD = 1000 / 30; // ms: at most 30 hand commands a second
const PARTICLE_SPACING = 0.015; // m between particles of the field
const MARGIN = 0.03; // m around the hand's reach
const MAX_EVENTS = 60;
const NO_GOAL = "none"; // the belief's hypothesis that the person heads for no goal
// States come in at 25 Hz but with network and scheduling jitter two may land in one frame;
// drawing one per frame (a small jitter buffer) shows each of them, as long as fewer than
// this many are waiting (more: the view jumps to the newest).
const MAX_BACKLOG = 4;
// How the ellipses' outlines are drawn: the human's (blue, as Fig. 2) and each arm's own
// (orange, a shorter dash), so the two never read as one another.
const HUMAN_FORCE_STYLE = { color: "rgba(90, 160, 255, 0.95)", dash: [8, 6] };
const ROBOT_FORCE_STYLE = { color: "rgba(255, 120, 0, 0.95)", dash: [6, 4] };

const canvas = document.getElementById("bench");
const ctx = canvas.getContext("2d");
const fpsText = document.getElementById("fps");
const hint = document.getElementById("hint");

const stats = {
  frames: 0, // animation frames (requestAnimationFrame callbacks)
  draws: 0, // frames that redrew the view (something had changed)
  stateMessages: 0, // /workbench/state messages received
  stateFrames: 0, // frames that drew a state not drawn before
  forceMessages: 0,
  robotForceMessages: 0, // /social_force/robot messages drawn
  robotForceIgnored: 0, // and ignored as malformed
  robotEllipses: 0, // arms' ellipses in the last drawn frame
  modeMessages: 0, // /robot/mode messages shown
  modeIgnored: 0, // and ignored as malformed
  modeRequests: 0, // mode requests the buttons published
  intentMessages: 0, // /intent/human messages drawn
  intentIgnored: 0, // and ignored as malformed
  handCommands: 0,
  lastStateAt: null, // performance.now() of the newest state
};
const events = [];
window.cobench = Object.assign(window.cobench || {}, { stats, events });

let layout = null;
let view = null; // {x0, y1, scale, width, height}
let state = null; // the state drawn
const arrived = []; // states received and not drawn yet, oldest first
let ellipse = null;
let robotForce = null; // {t, arms: {name: ellipse or null}}: the last /social_force/robot
let fieldLayer = null; // offscreen canvas holding the particle field
let particles = null; // {xs, ys, offsets, base, image}
let fieldDirty = false;
let drag = null; // {x, y} world point under the pointer while dragging
let needsDraw = true; // something changed since the last drawn frame
let decision = null;

// -- geometry -------------------------------------------------------------------------------

function setUpView() {
  const [[xmin, xmax], [ymin, ymax]] = layout.hand_bounds;
  const x0 = xmin - MARGIN;
  const x1 = xmax + MARGIN;
  const y0 = ymin - MARGIN;
  const y1 = ymax + MARGIN;
  const width = canvas.width;
  const scale = width / (x1 - x0);
  const height = Math.round((y1 - y0) * scale);
  canvas.height = height;
  view = { x0, y1, scale, width, height };
  fieldLayer = document.createElement("canvas");
  fieldLayer.width = width;
  fieldLayer.height = height;
  setUpParticles();
}

function toCanvas(x, y) {
  return [(x - view.x0) * view.scale, (view.y1 - y) * view.scale];
}
window.cobench.toCanvas = (x, y) => toCanvas(x, y);

function toWorld(px, py) {
  return [view.x0 + px / view.scale, view.y1 - py / view.scale];
}

/** Client (CSS pixel) coordinates of a world point: for tests and tools. */
function worldToClient(x, y) {
  const rect = canvas.getBoundingClientRect();
  const [px, py] = toCanvas(x, y);
  return { x: rect.left + (px * rect.width) / canvas.width, y: rect.top + (py * rect.height) / canvas.height };
}
window.cobench.worldToClient = worldToClient;

function yaw([w, x, y, z]) {
  return Math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
}

// -- the social force field ------------------------------------------------------------------

function setUpParticles() {
  const { width, height } = view;
  const step = PARTICLE_SPACING * view.scale;
  const xs = [];
  const ys = [];
  const offsets = [];
  const base = new Uint8ClampedArray(width * height * 4);
  for (let py = step / 2; py < height - 1; py += step) {
    for (let px = step / 2; px < width - 1; px += step) {
      const [x, y] = toWorld(px, py);
      const ix = Math.floor(px) - 1;
      const iy = Math.floor(py) - 1;
      xs.push(x);
      ys.push(y);
      offsets.push((iy * width + ix) * 4);
      paintDot(base, iy * width + ix, width, 0, 110);
    }
  }
  particles = {
    xs: Float64Array.from(xs),
    ys: Float64Array.from(ys),
    offsets: Int32Array.from(offsets),
    base,
    image: new ImageData(width, height),
  };
  fieldDirty = true;
}

function paintDot(data, index, width, blue, alpha, size = 3) {
  for (let row = 0; row < size; row++) {
    for (let k = 0; k < size; k++) {
      const o = (index + row * width + k) * 4;
      data[o] = 0;
      data[o + 1] = 0;
      data[o + 2] = blue;
      data[o + 3] = alpha;
    }
  }
}

/**
 * The force of ellipse `e` at (x, y): f(|A (p - c)|) with A = diag(1/axes) Rᵀ (rotation's
 * columns are the axes' directions), f(r) = max(0, 1 - r) (linear) or [r <= 1] (step), times
 * the magnitude: cobench.socialforce.ellipse.Ellipse.value. A 3-D ellipse is cut through its
 * centre (p - c has no z part).
 */
function forceAt(e, x, y) {
  return falloff(e, radius2(e, x - e.center[0], y - e.center[1]));
}

function radius2(e, dx, dy) {
  const R = e.rotation;
  let r2 = 0;
  for (let j = 0; j < e.axes.length; j++) {
    const u = (R[0][j] * dx + R[1][j] * dy) / e.axes[j];
    r2 += u * u;
  }
  return r2;
}

function falloff(e, r2) {
  const value = e.falloff === "step" ? (r2 <= 1 ? 1 : 0) : Math.max(0, 1 - Math.sqrt(r2));
  return value * (e.magnitude ?? 1);
}

window.cobench.forceAt = forceAt;

/** Calls paint(i, value) for each particle i where the force of `e` is above 0. */
function forEachForce(e, paint) {
  const c = e.center;
  const R = e.rotation;
  // Half extents of the bounding box: only particles inside it can feel the force.
  const hx = Math.hypot(...e.axes.map((a, j) => R[0][j] * a));
  const hy = Math.hypot(...e.axes.map((a, j) => R[1][j] * a));
  const { xs, ys } = particles;
  for (let i = 0; i < xs.length; i++) {
    const dx = xs[i] - c[0];
    const dy = ys[i] - c[1];
    if (Math.abs(dx) > hx || Math.abs(dy) > hy) continue;
    const value = falloff(e, radius2(e, dx, dy));
    if (value > 0) paint(i, value);
  }
}

function renderField() {
  const { base, image, offsets } = particles;
  const data = image.data;
  data.set(base);
  if (ellipse) {
    const width = view.width;
    forEachForce(ellipse, (i, value) => {
      // Black to blue as the force grows (Fig. 2); stronger particles are a little larger.
      const size = value > 0.25 ? 4 : 3;
      paintDot(data, offsets[i] / 4 - (size - 3) * (width + 1), width, Math.round(255 * value), 255, size);
    });
  }
  fieldLayer.getContext("2d").putImageData(image, 0, 0);
  fieldDirty = false;
}

/** The dashed outline of ellipse `e` and a dot at its centre, in `style` ({color, dash}). */
function drawEllipseOutline(e, style) {
  const c = e.center;
  const R = e.rotation;
  const [a, b] = e.axes;
  ctx.beginPath();
  for (let k = 0; k <= 64; k++) {
    const t = (2 * Math.PI * k) / 64;
    const u = a * Math.cos(t);
    const v = b * Math.sin(t);
    const [px, py] = toCanvas(c[0] + R[0][0] * u + R[0][1] * v, c[1] + R[1][0] * u + R[1][1] * v);
    if (k === 0) ctx.moveTo(px, py);
    else ctx.lineTo(px, py);
  }
  ctx.strokeStyle = style.color;
  ctx.lineWidth = 2;
  ctx.setLineDash(style.dash);
  ctx.stroke();
  ctx.setLineDash([]);
  const [cx, cy] = toCanvas(c[0], c[1]);
  ctx.fillStyle = style.color;
  ctx.beginPath();
  ctx.arc(cx, cy, 3, 0, 2 * Math.PI);
  ctx.fill();
}

/** Each arm's ellipse of the last /social_force/robot; counts them in `stats.robotEllipses`. */
function drawRobotForce() {
  let drawn = 0;
  for (const e of Object.values(robotForce ? robotForce.arms : {})) {
    if (!e) continue;
    drawEllipseOutline(e, ROBOT_FORCE_STYLE);
    drawn++;
  }
  stats.robotEllipses = drawn;
}

// -- drawing ----------------------------------------------------------------------------------

function rgba([r, g, b, a]) {
  return `rgba(${Math.round(r * 255)}, ${Math.round(g * 255)}, ${Math.round(b * 255)}, ${a})`;
}

function drawTable() {
  ctx.fillStyle = "#26292f";
  ctx.fillRect(0, 0, view.width, view.height);
  const [w, h] = layout.table;
  const [px, py] = toCanvas(-w / 2, h / 2);
  ctx.fillStyle = "#6b717b";
  ctx.fillRect(px, py, w * view.scale, h * view.scale);
  ctx.fillStyle = "rgba(255, 255, 255, 0.55)";
  ctx.font = "14px system-ui, sans-serif";
  ctx.fillText("robot side", px + 8, py + 18);
  ctx.fillText("human side", px + 8, py + h * view.scale - 8);
}

function drawBlocks() {
  for (const [name, block] of Object.entries(state.blocks || {})) {
    const spec = layout.blocks[name];
    if (!spec) continue;
    const [x, y] = block.position;
    const [px, py] = toCanvas(x, y);
    const [hx, hy] = spec.half_size;
    ctx.save();
    ctx.translate(px, py);
    ctx.rotate(-yaw(block.quat));
    ctx.fillStyle = rgba(spec.rgba);
    ctx.strokeStyle = "rgba(0, 0, 0, 0.6)";
    ctx.lineWidth = 1.5;
    ctx.fillRect(-hx * view.scale, -hy * view.scale, 2 * hx * view.scale, 2 * hy * view.scale);
    ctx.strokeRect(-hx * view.scale, -hy * view.scale, 2 * hx * view.scale, 2 * hy * view.scale);
    ctx.restore();
  }
}

function drawArms() {
  for (const [name, arm] of Object.entries(state.arms || {})) {
    const base = layout.arms[name];
    const moving = Boolean(arm.moving);
    const points = [...(arm.links || []), arm.tcp].filter(Boolean).map(([x, y]) => toCanvas(x, y));
    if (base) {
      const [bx, by] = toCanvas(base[0], base[1]);
      ctx.fillStyle = "#4b5361";
      ctx.beginPath();
      ctx.arc(bx, by, 0.06 * view.scale, 0, 2 * Math.PI);
      ctx.fill();
      ctx.fillStyle = "rgba(255, 255, 255, 0.8)";
      ctx.font = "13px system-ui, sans-serif";
      const job = arm.job && arm.job.node ? ` · ${arm.job.work} ${arm.job.node}` : "";
      ctx.fillText(`${name}${job}`, bx - 0.1 * view.scale, by - 0.075 * view.scale);
    }
    if (points.length > 1) {
      ctx.beginPath();
      points.forEach(([px, py], k) => (k === 0 ? ctx.moveTo(px, py) : ctx.lineTo(px, py)));
      ctx.lineCap = "round";
      ctx.lineJoin = "round";
      if (moving) {
        ctx.strokeStyle = "rgba(255, 170, 0, 0.45)";
        ctx.lineWidth = 22;
        ctx.stroke();
      }
      ctx.strokeStyle = moving ? "#ff9d00" : "#e4e7ec";
      ctx.lineWidth = 10;
      ctx.stroke();
    }
    if (arm.tcp) {
      const [tx, ty] = toCanvas(arm.tcp[0], arm.tcp[1]);
      ctx.fillStyle = moving ? "#ffd060" : "#ffffff";
      ctx.strokeStyle = "#1d2330";
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.arc(tx, ty, 7, 0, 2 * Math.PI);
      ctx.fill();
      ctx.stroke();
    }
  }
}

function drawHand() {
  const half = layout.hand_radius * view.scale;
  if (state && state.hand) {
    const [px, py] = toCanvas(state.hand[0], state.hand[1]);
    // Translucent, so the field under the hand shows through (Fig. 2: the square sits under
    // the gloved hand).
    ctx.fillStyle = "rgba(230, 20, 20, 0.55)";
    ctx.fillRect(px - half, py - half, 2 * half, 2 * half);
    ctx.strokeStyle = "rgb(200, 0, 0)";
    ctx.lineWidth = 2;
    ctx.strokeRect(px - half, py - half, 2 * half, 2 * half);
  }
  if (drag) {
    const [px, py] = toCanvas(drag.x, drag.y);
    ctx.strokeStyle = "#ff3030";
    ctx.lineWidth = 2;
    ctx.strokeRect(px - half - 3, py - half - 3, 2 * half + 6, 2 * half + 6);
  }
}

function frame() {
  requestAnimationFrame(frame);
  if (!view) return;
  stats.frames++;
  let fresh = false;
  if (arrived.length) {
    state = arrived.shift();
    fresh = true;
  }
  if (!fresh && !needsDraw && !fieldDirty) return;
  needsDraw = false;
  stats.draws++;
  if (fieldDirty) renderField();
  drawTable();
  ctx.drawImage(fieldLayer, 0, 0);
  if (state) {
    drawBlocks();
    drawArms();
  }
  drawRobotForce();
  drawHand();
  if (ellipse) drawEllipseOutline(ellipse, HUMAN_FORCE_STYLE);
  if (!state) {
    ctx.fillStyle = "#fff";
    ctx.font = "20px system-ui, sans-serif";
    ctx.fillText("waiting for the workbench…", 20, 40);
  }
  if (fresh) stats.stateFrames++;
}

// -- the indicator and the side panels ----------------------------------------------------

let lastTick = { at: performance.now(), draws: 0, states: 0 };

function tick() {
  const now = performance.now();
  const seconds = (now - lastTick.at) / 1000;
  const fps = (stats.draws - lastTick.draws) / seconds;
  const rate = (stats.stateFrames - lastTick.states) / seconds;
  lastTick = { at: now, draws: stats.draws, states: stats.stateFrames };
  const age = stats.lastStateAt === null ? "–" : `${Math.round(now - stats.lastStateAt)} ms`;
  const t = state ? `t ${state.t.toFixed(2)} s` : "no state yet";
  fpsText.textContent = `${fps.toFixed(0)} fps · state ${rate.toFixed(0)} Hz · age ${age} · ${t}`;
  showArms();
}

function fmt(value, digits = 3) {
  return typeof value === "number" ? value.toFixed(digits) : value === null || value === undefined ? "–" : String(value);
}

function showDecision() {
  document.getElementById("d-action").textContent = decision.action ?? "–";
  document.getElementById("d-role").textContent = decision.role ?? "–";
  document.getElementById("d-skill").textContent = decision.skill ?? "–";
  document.getElementById("d-t").textContent = `${fmt(decision.t, 2)} s`;
  document.getElementById("d-reason").textContent = decision.reason ?? "";
  const rows = Object.entries(decision.scores || {}).map(([role, score]) => {
    const tr = el("tr", role === decision.role ? "chosen" : "");
    tr.append(el("td", "", role), el("td", "num", fmt(score.score)), el("td", "num", fmt(score.desirability)));
    return tr;
  });
  document.getElementById("scores").replaceChildren(...rows);
  const thresholds = Object.entries(decision.thresholds || {}).map(([k, v]) => `${k} ${fmt(v, 2)}`);
  document.getElementById("thresholds").textContent = thresholds.join(" · ");
}

function showArms() {
  if (!state || !state.arms) return;
  const items = [];
  for (const [name, arm] of Object.entries(state.arms)) {
    const job = arm.job ? `${arm.job.work}${arm.job.node ? ` ${arm.job.node}` : ""}` : "idle";
    items.push(el("dt", "", name), el("dd", "", `${job}${arm.moving ? " (moving)" : ""}`));
  }
  if (typeof state.min_separation === "number") {
    items.push(el("dt", "", "closest"), el("dd", "", `${fmt(state.min_separation)} m`));
  }
  if (state.completed) items.push(el("dt", "", "task"), el("dd", "", "completed"));
  document.getElementById("arms").replaceChildren(...items);
}

function showEvent(event) {
  events.push(event);
  if (events.length > 200) events.shift();
  const list = document.getElementById("events");
  const parts = [`${fmt(event.t, 2)} s`, event.agent, event.type, event.node].filter((p) => p !== undefined && p !== null);
  const li = el("li", `type-${String(event.type).replace(/[^a-z_]/gi, "")}`, parts.join(" · "));
  if (event.reason) li.title = String(event.reason);
  list.prepend(li);
  while (list.children.length > MAX_EVENTS) list.lastChild.remove();
}

// -- where the person is heading ---------------------------------------------------------

function isObject(value) {
  return value !== null && typeof value === "object" && !Array.isArray(value);
}

function isProbability(value) {
  return typeof value === "number" && Number.isFinite(value) && value >= 0 && value <= 1;
}

/**
 * The belief an /intent/human message carries ({t, probabilities: {name: p}, most_likely}) as
 * {t, hypotheses: [[name, p], ...] with "none" last, likely}, or null when it is not one
 * (a field missing, a probability that is no number in [0, 1], most_likely not among them).
 */
function readBelief(data) {
  if (!isObject(data) || typeof data.t !== "number" || !Number.isFinite(data.t)) return null;
  const { probabilities, most_likely: likely } = data;
  if (!isObject(probabilities)) return null;
  const entries = Object.entries(probabilities);
  if (!entries.length || !entries.every(([, p]) => isProbability(p))) return null;
  if (typeof likely !== "string" || !Object.hasOwn(probabilities, likely)) return null;
  const hypotheses = [...entries.filter(([n]) => n !== NO_GOAL), ...entries.filter(([n]) => n === NO_GOAL)];
  return { t: data.t, hypotheses, likely };
}

/** One bar per hypothesis, its width the probability, the most likely one highlighted. */
function showBelief(belief) {
  const rows = belief.hypotheses.map(([name, p]) => {
    const row = el("li", name === belief.likely ? "likely" : "");
    row.dataset.hypothesis = name;
    const track = el("span", "track");
    const fill = el("span", "fill");
    fill.style.width = `${100 * p}%`;
    track.append(fill);
    row.append(el("span", "name", name), track, el("span", "value", p.toFixed(2)));
    return row;
  });
  document.getElementById("intent").replaceChildren(...rows);
  document.getElementById("intent-empty").classList.add("hidden");
  document.getElementById("intent-t").textContent = `at ${fmt(belief.t, 2)} s`;
}

// -- the robot's mode ------------------------------------------------------------------------

const MODE_REQUEST = "/robot/mode/request";
const MODES = ["student", "peer", "instructor"];
const MODE_SOURCES = {
  start: "as started",
  inferred: "inferred from the person",
  tablet: "set on the tablet",
};

/**
 * The state a /robot/mode message carries ({mode, source, pinned, adjustable, refused}), or
 * null when it is not one.
 */
function readMode(data) {
  if (!isObject(data) || !MODES.includes(data.mode)) return null;
  if (typeof data.source !== "string" || typeof data.pinned !== "boolean") return null;
  if (typeof data.adjustable !== "boolean") return null;
  if (data.refused !== null && typeof data.refused !== "string") return null;
  return data;
}

/** The mode, where it came from, and buttons that only a robot of the roles policy takes. */
function showMode(mode) {
  document.getElementById("mode-now").textContent = mode.mode;
  let from = mode.pinned ? MODE_SOURCES.tablet : MODE_SOURCES[mode.source] || mode.source;
  if (!mode.pinned && mode.source === "tablet") from += "; inference may change it";
  document.getElementById("mode-source").textContent = `(${from})`;
  for (const button of document.querySelectorAll("#mode-buttons button")) {
    button.disabled = !mode.adjustable;
    const chosen = mode.pinned ? mode.mode : "auto";
    button.classList.toggle("chosen", button.dataset.mode === chosen);
  }
  const note = mode.refused
    ? `Refused: ${mode.refused}`
    : mode.adjustable
      ? "The robot infers the person's role; a button holds a mode until Auto."
      : "The mode is fixed unless the demo runs with --policy roles.";
  document.getElementById("mode-note").textContent = note;
}

// -- the robot's own social force ---------------------------------------------------------

function isFiniteNumber(value) {
  return typeof value === "number" && Number.isFinite(value);
}

function isNumbers(value, length) {
  return Array.isArray(value) && value.length === length && value.every(isFiniteNumber);
}

/**
 * Whether `e` is an ellipse as Ellipse.to_dict() writes it, in 2-D or 3-D: a centre, positive
 * semi-axes, a square rotation whose columns are the axes; falloff and magnitude optional.
 */
function isEllipse(e) {
  if (!isObject(e) || !Array.isArray(e.axes)) return false;
  const n = e.axes.length;
  if (n < 2 || n > 3 || !e.axes.every((a) => isFiniteNumber(a) && a > 0)) return false;
  if (!isNumbers(e.center, n) || !Array.isArray(e.rotation) || e.rotation.length !== n) return false;
  if (!e.rotation.every((row) => isNumbers(row, n))) return false;
  if (e.falloff !== undefined && e.falloff !== "linear" && e.falloff !== "step") return false;
  return e.magnitude === undefined || isFiniteNumber(e.magnitude);
}

/**
 * The arms' force a /social_force/robot message carries ({t, arms: {name: ellipse or null}}),
 * or null when it is not one (no time, no arms, an arm's value neither null nor an ellipse).
 */
function readRobotForce(data) {
  if (!isObject(data) || !isFiniteNumber(data.t) || !isObject(data.arms)) return null;
  const arms = Object.entries(data.arms);
  if (!arms.every(([, e]) => e === null || isEllipse(e))) return null;
  return { t: data.t, arms: Object.fromEntries(arms) };
}

// -- dragging the virtual hand ------------------------------------------------------------

let ros = null;
let lastSent = -Infinity;
let sendTimer = null;
let pending = null;

function clampToReach(x, y) {
  const [[xmin, xmax], [ymin, ymax]] = layout.hand_bounds;
  const eps = 1e-3;
  return [Math.min(xmax - eps, Math.max(xmin + eps, x)), Math.min(ymax - eps, Math.max(ymin + eps, y))];
}

function sendHand() {
  sendTimer = null;
  if (!pending || !ros) return;
  const ms = Date.now();
  const message = {
    header: { stamp: { sec: Math.floor(ms / 1000), nanosec: (ms % 1000) * 1e6 }, frame_id: "world" },
    point: { x: pending.x, y: pending.y, z: HAND_HEIGHT },
  };
  pending = null;
  lastSent = performance.now();
  if (ros.publish(HAND_TOPIC, message)) stats.handCommands++;
}

function queueHand(x, y) {
  pending = { x, y };
  const wait = lastSent + HAND_PERIOD - performance.now();
  if (wait <= 0) sendHand();
  else if (sendTimer === null) sendTimer = setTimeout(sendHand, wait);
}

function pointerWorld(event) {
  const rect = canvas.getBoundingClientRect();
  const px = ((event.clientX - rect.left) * canvas.width) / rect.width;
  const py = ((event.clientY - rect.top) * canvas.height) / rect.height;
  return clampToReach(...toWorld(px, py));
}

function enableDragging() {
  canvas.addEventListener("pointerdown", (event) => {
    if (!view) return;
    event.preventDefault();
    canvas.setPointerCapture(event.pointerId);
    const [x, y] = pointerWorld(event);
    drag = { x, y, pointer: event.pointerId };
    needsDraw = true;
    queueHand(x, y);
  });
  canvas.addEventListener("pointermove", (event) => {
    if (!drag || drag.pointer !== event.pointerId) return;
    event.preventDefault();
    const [x, y] = pointerWorld(event);
    drag.x = x;
    drag.y = y;
    needsDraw = true;
    queueHand(x, y);
  });
  const end = (event) => {
    if (drag && drag.pointer === event.pointerId) {
      drag = null;
      needsDraw = true;
    }
  };
  canvas.addEventListener("pointerup", end);
  canvas.addEventListener("pointercancel", end);
}

// -- start ------------------------------------------------------------------------------------

layout = await getJSON("/api/layout");
setUpView();
requestAnimationFrame(frame);
setInterval(tick, 250);

const started = await start();
ros = started.ros;
estop.attach(ros);
if (started.config.human === "remote") {
  ros.advertise(HAND_TOPIC, HAND_TYPE);
  enableDragging();
} else {
  hint.textContent = "The hand is the scenario's scripted human; start the demo with the remote human to drive it by dragging.";
  canvas.style.cursor = "default";
}

ros.subscribe("/workbench/state", "std_msgs/String", (msg) => {
  const data = parseData(msg);
  if (!data) return;
  window.cobench.state = data;
  arrived.push(data);
  if (arrived.length > MAX_BACKLOG) arrived.splice(0, arrived.length - 1); // far behind: jump
  stats.stateMessages++;
  stats.lastStateAt = performance.now();
});

ros.subscribe("/social_force/human", "std_msgs/String", (msg) => {
  const data = parseData(msg);
  if (!data) return;
  const e = data.center ? data : data.ellipse;
  ellipse = e && Array.isArray(e.center) && e.center.length >= 2 ? e : null;
  stats.forceMessages++;
  fieldDirty = true;
});

ros.subscribe("/social_force/robot", "std_msgs/String", (msg) => {
  const force = readRobotForce(parseData(msg));
  if (!force) {
    stats.robotForceIgnored++;
    return;
  }
  robotForce = force;
  window.cobench.robotForce = force;
  stats.robotForceMessages++;
  needsDraw = true;
});

ros.subscribe("/planner/decision", "std_msgs/String", (msg) => {
  const data = parseData(msg);
  if (!data) return;
  decision = data;
  showDecision();
});

ros.subscribe("/intent/human", "std_msgs/String", (msg) => {
  const belief = readBelief(parseData(msg));
  if (!belief) {
    stats.intentIgnored++;
    return;
  }
  window.cobench.intent = belief;
  stats.intentMessages++;
  showBelief(belief);
});

ros.subscribe("/robot/mode", "std_msgs/String", (msg) => {
  const mode = readMode(parseData(msg));
  if (!mode) {
    stats.modeIgnored++;
    return;
  }
  window.cobench.mode = mode;
  stats.modeMessages++;
  showMode(mode);
});

for (const button of document.querySelectorAll("#mode-buttons button")) {
  button.addEventListener("click", () => {
    const request = { data: JSON.stringify({ mode: button.dataset.mode }) };
    if (ros.publish(MODE_REQUEST, request)) stats.modeRequests++;
  });
}

ros.subscribe("/scenario/events", "std_msgs/String", (msg) => {
  const data = parseData(msg);
  if (data) showEvent(data);
});
