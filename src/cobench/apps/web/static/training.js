// Skill training (paper §III-C): choose the tracked features, jog the simulated arm with
// sliders (joint space) and buttons (1 cm Cartesian steps), set keyframes, save; list, show,
// play and stage skills. Everything goes through the training service over rosbridge
// (cobench.runtime.training.service); every text that comes from data is set with textContent.

import { el, parseData, start } from "./common.js";

const STATE_TOPIC = "/training/state";
const CALL_TIMEOUT = 20000; // ms
const PLAY_TIMEOUT = 180000; // ms: a paced play of a long skill

const $ = (id) => document.getElementById(id);
const message = $("message");
const armSelect = $("arm");
const nameInput = $("name");
const featureList = $("feature-list");
const referenceSelect = $("reference");
const slidersBody = $("sliders");
const skillsBody = $("skills");
const keyframeList = $("keyframes");
const repetitionsInput = $("repetitions");

let ros = null;
let catalogue = null; // the /training/features reply
let state = null; // the last /training/state
let playing = false; // a play or stage started from this page is under way
const sliders = []; // {input, readout, index (0..4 joints, 5 the gripper), pending}
const featureBoxes = new Map(); // checkbox -> [feature names]
const jobs = []; // jogs waiting to be sent, oldest first: {key, args}
let jogging = false;

// -- small helpers ---------------------------------------------------------------------------

/** Inline styles through the CSSOM (the page's CSP allows no style attributes or blocks). */
function styled(node, styles) {
  Object.assign(node.style, styles);
  return node;
}

function say(text, kind = "info") {
  message.textContent = text;
  message.className = text ? kind : "";
}

function fmt(values, digits = 3) {
  return values.map((v) => Number(v).toFixed(digits)).join(", ");
}

/** Call a training service; resolves with the reply, rejects with its error text. */
async function call(service, args = {}, timeout = CALL_TIMEOUT) {
  if (!ros) throw new Error("not connected to the robot yet");
  const reply = await ros.callService(service, args, { timeout });
  if (!reply || typeof reply !== "object") throw new Error(`${service}: no reply`);
  if (reply.state) render(reply.state);
  if (reply.ok !== true) throw new Error(reply.error || `${service} failed`);
  return reply;
}

/** Run an action from a button: the button is disabled meanwhile, errors are shown. */
async function act(button, work) {
  if (button) button.disabled = true;
  try {
    await work();
  } catch (error) {
    say(error.message, "error");
  } finally {
    if (button) button.disabled = false;
    updateControls();
  }
}

// -- the features ----------------------------------------------------------------------------

function buildArms() {
  armSelect.replaceChildren();
  for (const arm of Object.keys(catalogue.arms)) {
    armSelect.append(el("option", null, arm));
  }
  if (state && catalogue.arms[state.arm]) armSelect.value = state.arm;
}

function checkbox(label, names, checked) {
  const wrap = styled(el("label"), {
    display: "inline-flex",
    alignItems: "center",
    gap: "0.4rem",
    minHeight: "48px",
    marginRight: "1.25rem",
  });
  const box = el("input");
  box.type = "checkbox";
  box.checked = checked;
  styled(box, { width: "1.5rem", height: "1.5rem" });
  box.dataset.features = names.join(" ");
  box.addEventListener("change", buildReferences);
  featureBoxes.set(box, names);
  wrap.append(box, document.createTextNode(label));
  return wrap;
}

function buildFeatures() {
  const arm = armSelect.value;
  const found = catalogue.arms[arm];
  featureBoxes.clear();
  featureList.replaceChildren();
  const group = (title, boxes) => {
    const row = el("div");
    row.append(styled(el("strong", null, title), { marginRight: "0.75rem" }), ...boxes);
    featureList.append(row);
  };
  group(
    "Joints",
    found.joint.map((name, k) => checkbox(`joint ${k + 1}`, [name], found.default.includes(name))),
  );
  group(
    "Fingers",
    found.finger.map((name) => checkbox(name.endsWith("_l") ? "left" : "right", [name], found.default.includes(name))),
  );
  group(
    "TCP from",
    Object.entries(found.relative).map(([obj, names]) => checkbox(obj, names, false)),
  );
  buildReferences();
}

function chosenFeatures() {
  const out = [];
  for (const [box, names] of featureBoxes) if (box.checked) out.push(...names);
  return out;
}

function trackedObjects() {
  const arm = catalogue ? catalogue.arms[armSelect.value] : null;
  if (!arm) return [];
  const chosen = new Set(chosenFeatures());
  return Object.entries(arm.relative)
    .filter(([, names]) => names.every((n) => chosen.has(n)))
    .map(([obj]) => obj);
}

function buildReferences() {
  const previous = referenceSelect.value;
  referenceSelect.replaceChildren();
  const objects = trackedObjects();
  const option = (value, text) => {
    const node = el("option", null, text);
    node.value = value;
    referenceSelect.append(node);
  };
  for (const obj of objects) option(obj, obj);
  option("", "nothing (joints only)");
  const values = [...objects, ""];
  referenceSelect.value = values.includes(previous) && previous !== "" ? previous : values[0];
}

// -- jogging ---------------------------------------------------------------------------------

function buildSliders() {
  slidersBody.replaceChildren();
  sliders.length = 0;
  const add = (label, index, lower, upper, step) => {
    const row = el("tr");
    const input = el("input");
    input.type = "range";
    input.min = String(lower);
    input.max = String(upper);
    input.step = String(step);
    input.setAttribute("aria-label", label);
    input.dataset.index = String(index);
    styled(input, { width: "100%", minHeight: "48px", margin: "0" });
    const readout = el("td", "num", "–");
    const slider = { input, readout, index, pending: false };
    input.addEventListener("input", () => {
      slider.pending = true;
      readout.textContent = Number(input.value).toFixed(index < 5 ? 3 : 4);
    });
    input.addEventListener("change", () => {
      const value = Number(input.value);
      const args = index < 5 ? { joint: index + 1, value } : { gripper: value };
      jog(`slider:${index}`, args, slider);
    });
    const cell = styled(el("td"), { width: "100%" });
    cell.append(input);
    row.append(el("th", null, label), cell, readout);
    slidersBody.append(row);
    sliders.push(slider);
  };
  catalogue.limits.forEach((joint, k) => add(`joint ${k + 1}`, k, joint.lower, joint.upper, 0.005));
  add("fingers (m)", 5, 0, catalogue.finger_max, 0.0005);
}

/** Queue a jog; a slider's newer position replaces its older one still waiting. */
function jog(key, args, slider = null) {
  const waiting = jobs.findIndex((job) => job.key === key && key.startsWith("slider:"));
  if (waiting >= 0) jobs.splice(waiting, 1);
  jobs.push({ key, args, slider });
  pump();
}

async function pump() {
  if (jogging) return;
  const job = jobs.shift();
  if (!job) return;
  jogging = true;
  try {
    await call("/training/jog", job.args);
    say("");
  } catch (error) {
    say(error.message, "error");
  } finally {
    jogging = false;
    if (job.slider && !jobs.some((other) => other.slider === job.slider)) {
      job.slider.pending = false;
      if (state) render(state); // back to where the arm really is
    }
    updateControls();
    pump();
  }
}

for (const button of document.querySelectorAll("#cartesian button")) {
  styled(button, { width: "100%", fontSize: "1.2rem" });
  button.addEventListener("click", () => {
    const delta = [0, 0, 0];
    delta[Number(button.dataset.axis)] = 0.01 * Number(button.dataset.sign);
    jog("cartesian", { cartesian: delta });
  });
}

// -- the state -------------------------------------------------------------------------------

function render(next) {
  state = next;
  $("s-arm").textContent = next.arm;
  $("s-recording").textContent = next.recording === null ? "nothing" : next.recording;
  $("s-keyframes").textContent = String(next.keyframes);
  $("s-joints").textContent = fmt(next.joints);
  $("s-gripper").textContent = (next.gripper * 1000).toFixed(1);
  $("s-tcp").textContent = fmt(next.tcp);
  $("s-playing").textContent = next.playing === null ? "–" : next.playing;
  $("s-time").textContent = Number(next.time).toFixed(2);
  for (const slider of sliders) {
    if (slider.pending) continue;
    const value = slider.index < 5 ? next.joints[slider.index] : next.gripper;
    slider.input.value = String(value);
    slider.readout.textContent = Number(value).toFixed(slider.index < 5 ? 3 : 4);
  }
  if (next.recording !== null) {
    if (catalogue && catalogue.arms[next.arm]) armSelect.value = next.arm;
    nameInput.value = next.recording;
  }
  updateControls();
}

function updateControls() {
  const connected = Boolean(ros && ros.connected && catalogue);
  const recording = Boolean(state && state.recording !== null);
  const busy = Boolean(state && state.playing !== null) || playing;
  for (const id of ["start", "reset"]) $(id).disabled = !connected || recording || busy;
  for (const id of ["keyframe", "undo", "save", "cancel"]) $(id).disabled = !connected || !recording || busy;
  armSelect.disabled = recording;
  nameInput.disabled = recording;
  referenceSelect.disabled = recording;
  for (const box of featureBoxes.keys()) box.disabled = recording;
  for (const slider of sliders) slider.input.disabled = !connected || !recording || busy;
  for (const button of document.querySelectorAll("#cartesian button")) {
    button.disabled = !connected || !recording || busy;
  }
  for (const button of skillsBody.querySelectorAll("button[data-action='play'], button[data-action='stage']")) {
    button.disabled = !connected || recording || busy;
  }
  $("stop").disabled = !busy;
}

// -- recording -------------------------------------------------------------------------------

$("start").addEventListener("click", (event) =>
  act(event.currentTarget, async () => {
    const name = nameInput.value.trim();
    if (!name) throw new Error("Give the skill a name first (letters, digits, _ and -).");
    const args = { name, arm: armSelect.value, features: chosenFeatures() };
    args.reference = referenceSelect.value === "" ? null : referenceSelect.value;
    const reply = await call("/training/start", args);
    keyframeList.replaceChildren();
    const how = reply.merging ? "adding a demonstration to" : "teaching";
    say(`Recording: ${how} ${reply.name} on ${reply.arm}. Pose the arm and set keyframes.`);
  }),
);

$("reset").addEventListener("click", (event) =>
  act(event.currentTarget, async () => {
    await call("/training/reset");
    say("The training bench is back at its start layout.");
  }),
);

$("keyframe").addEventListener("click", (event) =>
  act(event.currentTarget, async () => {
    while (jogging || jobs.length) await new Promise((resolve) => setTimeout(resolve, 50));
    const reply = await call("/training/keyframe");
    const frame = reply.keyframe;
    const where = frame.end_effector ? ` at (${fmt(frame.end_effector)}) m` : "";
    const relative = frame.reference ? ` relative to ${frame.reference}` : "";
    keyframeList.append(el("li", null, `keyframe ${reply.keyframes}${where}${relative}`));
    say(`Keyframe ${reply.keyframes} set.`);
  }),
);

$("undo").addEventListener("click", (event) =>
  act(event.currentTarget, async () => {
    const reply = await call("/training/undo");
    if (keyframeList.lastChild) keyframeList.lastChild.remove();
    say(`${reply.keyframes} keyframe(s) left.`);
  }),
);

$("save").addEventListener("click", (event) =>
  act(event.currentTarget, async () => {
    const reply = await call("/training/save", { name: nameInput.value.trim() });
    keyframeList.replaceChildren();
    say(`${reply.merged ? "Merged into" : "Saved as"} ${reply.name}: a path of ${reply.path.length} keyframe(s).`);
    await loadSkills();
  }),
);

$("cancel").addEventListener("click", (event) =>
  act(event.currentTarget, async () => {
    const reply = await call("/training/cancel");
    keyframeList.replaceChildren();
    say(`Cancelled ${reply.cancelled}; nothing saved.`);
  }),
);

// -- skills ----------------------------------------------------------------------------------

async function loadSkills() {
  const reply = await call("/skills/list");
  skillsBody.replaceChildren();
  if (!reply.skills.length) {
    const row = el("tr");
    const cell = el("td", "muted", "No skills yet.");
    cell.colSpan = 2;
    row.append(cell);
    skillsBody.append(row);
  }
  for (const skill of reply.skills) {
    const row = el("tr");
    row.dataset.skill = skill.name;
    const name = el("td");
    name.append(el("strong", null, skill.name));
    const count = skill.states ?? "?";
    const about = [skill.arm || "no arm", `${count} state${count === 1 ? "" : "s"}`];
    if (skill.source !== "library") about.push(skill.source);
    name.append(el("div", "muted", about.join(" · ")));
    if (skill.error) name.append(el("div", "muted", skill.error));
    const actions = styled(el("div"), { display: "flex", flexWrap: "wrap", gap: "0.3rem" });
    const button = (label, action, work) => {
      const node = el("button", null, label);
      node.type = "button";
      node.dataset.action = action;
      styled(node, { paddingLeft: "0.7rem", paddingRight: "0.7rem" });
      node.addEventListener("click", () => act(node, work));
      actions.append(node);
    };
    button("Show", "show", () => show(skill.name));
    if (!skill.error) {
      button("Play", "play", () => play("/skills/play", { name: skill.name }));
      button("Stage", "stage", () => {
        const repetitions = Number(repetitionsInput.value);
        if (!Number.isInteger(repetitions) || repetitions < 0) {
          throw new Error("Stage repetitions must be a whole number, 0 or more.");
        }
        return play("/skills/stage", { name: skill.name, repetitions });
      });
    }
    const cell = el("td");
    cell.append(actions);
    row.append(name, cell);
    skillsBody.append(row);
  }
  updateControls();
}

function showFacts(title, facts) {
  $("details").classList.remove("hidden");
  $("details-title").textContent = title;
  const list = $("details-facts");
  list.replaceChildren();
  for (const [term, value] of facts) list.append(el("dt", null, term), el("dd", null, value));
}

async function show(name) {
  const reply = await call("/skills/show", { name });
  const skill = reply.skill;
  const short = (id) => id.slice(0, 8);
  showFacts(skill.name, [
    ["source", `${reply.source} (${reply.file})`],
    ["arm", reply.arm || "–"],
    ["features", skill.features.join(", ")],
    ["reference", skill.reference || "–"],
    ["states", String(skill.states.length)],
    ["path", reply.path.map(short).join(" → ") || "–"],
    ["goals", skill.goal_states.map(short).join(", ") || "–"],
  ]);
  const events = $("details-events");
  events.replaceChildren();
  for (const entry of skill.states) {
    const values = Object.entries(entry.values)
      .map(([feature, value]) => `${feature} ${Number(value).toFixed(3)}`)
      .join(", ");
    events.append(el("li", null, `${short(entry.id)}: ${values}`));
  }
  $("details-summary").textContent = "The skill as stored (JSON)";
  $("details-json").textContent = JSON.stringify(skill, null, 2);
}

async function play(service, args) {
  playing = true;
  updateControls();
  try {
    const what = service === "/skills/stage" ? `staging ${args.name} (${args.repetitions})` : `playing ${args.name}`;
    say(`${what[0].toUpperCase()}${what.slice(1)}…`);
    let reply;
    try {
      reply = await call(service, args, PLAY_TIMEOUT);
    } catch (error) {
      say(error.message, "error");
      return;
    }
    say(`${args.name}: ${reply.execution}, ${reply.visited.length} of ${reply.keyframes.length} keyframe(s) reached.`);
    showFacts(`${args.name}: ${reply.execution}`, [
      ["arm", reply.arm],
      ["keyframes", reply.keyframes.map((id) => id.slice(0, 8)).join(" → ") || "none"],
      ["reason", reply.reason || "–"],
    ]);
    const { state: _, ...record } = reply;
    $("details-summary").textContent = "The reply (JSON)";
    $("details-json").textContent = JSON.stringify(record, null, 2);
    const events = $("details-events");
    events.replaceChildren();
    for (const event of reply.events) {
      const at = event.keyframe === null ? "" : ` ${event.keyframe}`;
      const why = event.reason ? `: ${event.reason}` : "";
      events.append(el("li", null, `t=${Number(event.t).toFixed(2)} s ${event.kind}${at}${why}`));
    }
  } finally {
    playing = false;
    updateControls();
  }
}

$("stop").addEventListener("click", (event) =>
  act(event.currentTarget, async () => {
    const reply = await call("/skills/stop");
    say(reply.stopping ? "Stopping the skill…" : "Nothing is playing.");
  }),
);

$("refresh").addEventListener("click", (event) => act(event.currentTarget, loadSkills));

// -- start -----------------------------------------------------------------------------------

styled(repetitionsInput, { minHeight: "48px", width: "5rem", fontSize: "1rem" });
for (const select of [armSelect, referenceSelect]) styled(select, { minHeight: "48px", fontSize: "1rem" });
styled($("features"), { border: "1px solid #d5d9e0", borderRadius: "8px", margin: "0.75rem 0" });
styled($("details-json"), { whiteSpace: "pre-wrap", overflowWrap: "anywhere", maxHeight: "24rem", overflow: "auto" });
armSelect.addEventListener("change", buildFeatures);
updateControls();

async function connected() {
  try {
    const [features, current] = await Promise.all([call("/training/features"), call("/training/get")]);
    const first = catalogue === null;
    catalogue = features;
    if (first) {
      buildSliders();
      buildArms();
      buildFeatures();
    }
    render(current.state);
    await loadSkills();
    document.body.dataset.ready = "true";
  } catch (error) {
    say(`The training service did not answer: ${error.message}`, "error");
  }
}

start()
  .then((session) => {
    ros = session.ros;
    ros.subscribe(STATE_TOPIC, "std_msgs/String", (msg) => {
      const next = parseData(msg);
      if (next) render(next);
    });
    ros.on("connection", connected);
    ros.on("close", updateControls);
  })
  .catch((error) => say(`Cannot reach the demo: ${error.message}`, "error"));
