// The task tree tablet (paper Figs. 4-6): each node's owner and status, the skill the robot
// intends (red outline) and finished skills (green), preconditions, and claim / release
// buttons for the person holding the tablet, and the emergency stop. Every name and id is
// set as text.

import { el, parseData, start } from "./common.js";
import { mountEmergencyStop } from "./estop.js";

const estop = mountEmergencyStop();

const AGENT_KEY = "cobench.agent";
const ADJUST = "/task_tree/adjust";

const tree = document.getElementById("tree");
const message = document.getElementById("message");
const agentInput = document.getElementById("agent");
const taskName = document.getElementById("task-name");
const versionText = document.getElementById("version");

let snapshot = null;
let structure = ""; // the ids of the rendered tree, in order: rebuild only when it changes
const views = new Map(); // node id -> {card, badges, status, owner, intends, claim, release}
let decisionSkill = null;
let robotAgent = null;
let executing = new Set(); // skill nodes the robot's arms run now
const busy = new Set(); // node ids with a request in flight

agentInput.value = localStorage.getItem(AGENT_KEY) || "human";
agentInput.addEventListener("change", () => {
  const agent = agentInput.value.trim();
  if (agent) localStorage.setItem(AGENT_KEY, agent);
  else agentInput.value = localStorage.getItem(AGENT_KEY) || "human";
  refresh();
});

function agent() {
  return agentInput.value.trim() || "human";
}

function say(text, kind) {
  message.textContent = text;
  message.className = text ? kind : "";
}

function nodes(root) {
  const out = [];
  const walk = (node, depth) => {
    out.push([node, depth]);
    for (const child of node.children || []) walk(child, depth + 1);
  };
  walk(root, 0);
  return out;
}

function names() {
  const map = new Map();
  if (snapshot) for (const [node] of nodes(snapshot.root)) map.set(node.id, node.name);
  return map;
}

function build(node) {
  const li = el("li");
  const card = el("div", "node");
  card.dataset.node = node.id;
  const title = el("div");
  title.append(el("div", "name", node.name), el("div", "id", node.id));
  const badges = el("div", "badges");
  const status = el("span", "badge");
  const owner = el("span", "badge");
  const kind = el("span", "badge", node.kind === "skill" ? `skill ${node.skill ?? ""}`.trim() : node.kind);
  const intends = el("span", "badge intends hidden", "robot intends");
  badges.append(status, owner, kind, intends);
  const preconditions = el("div", "preconditions");
  const actions = el("div", "actions");
  const claim = el("button", "primary claim", "Claim");
  const release = el("button", "release", "Release");
  claim.type = release.type = "button";
  claim.addEventListener("click", () => adjust("claim", node.id));
  release.addEventListener("click", () => adjust("release", node.id));
  actions.append(claim, release);
  card.append(title, badges, preconditions, actions);
  li.append(card);
  views.set(node.id, { card, status, owner, intends, preconditions, claim, release });
  if (node.children && node.children.length) {
    const ul = el("ul");
    for (const child of node.children) ul.append(build(child));
    li.append(ul);
  }
  return li;
}

function render() {
  if (!snapshot) return;
  const all = nodes(snapshot.root);
  const ids = all.map(([node]) => node.id).join("\u0000");
  if (ids !== structure) {
    structure = ids;
    views.clear();
    tree.replaceChildren(build(snapshot.root));
  }
  taskName.textContent = `task ${snapshot.task}`;
  versionText.textContent = `version ${snapshot.version}`;
  refresh();
}

function refresh() {
  if (!snapshot) return;
  const me = agent();
  const label = names();
  for (const [node] of nodes(snapshot.root)) {
    const view = views.get(node.id);
    if (!view) continue;
    const done = node.status === "done";
    const intended = !done && node.kind === "skill" && (node.id === decisionSkill || executing.has(node.id));
    view.card.classList.toggle("done", done);
    view.card.classList.toggle("active", node.status === "active");
    view.card.classList.toggle("intended", intended);
    view.card.dataset.status = node.status;
    view.card.dataset.owner = node.owner ?? "";
    view.status.textContent = node.status;
    view.status.className = `badge status status-${node.status}`;
    const mine = node.owner !== null && node.owner !== undefined && node.owner === me;
    view.owner.textContent = node.owner ? `owner ${node.owner}` : "unowned";
    view.owner.className = `badge owner${mine ? " owner-me" : ""}`;
    view.intends.classList.toggle("hidden", !intended);
    view.intends.textContent = robotAgent ? `${robotAgent} intends` : "robot intends";
    const needs = (node.preconditions || []).map((id) => label.get(id) ?? id);
    view.preconditions.textContent = needs.length ? `after: ${needs.join(", ")}` : "";
    view.claim.classList.toggle("hidden", node.status !== "available");
    view.release.classList.toggle("hidden", !mine || done);
    view.claim.disabled = view.release.disabled = busy.has(node.id);
  }
}

async function adjust(op, node) {
  const who = agent();
  const name = names().get(node) ?? node;
  busy.add(node);
  refresh();
  try {
    const reply = await ros.callService(ADJUST, { op, node, agent: who });
    if (reply && reply.ok) {
      say(`${op === "claim" ? "Claimed" : "Released"} “${name}” as ${who}.`, "info");
    } else {
      const why = (reply && (reply.error || reply.reason)) || "refused";
      say(`Could not ${op} “${name}”: ${why}`, "error");
    }
  } catch (error) {
    say(`Could not ${op} “${name}”: ${error.message}`, "error");
  } finally {
    busy.delete(node);
    refresh();
  }
}

const { ros } = await start();
estop.attach(ros);

// A reconnection may reach a demo started afresh, whose versions begin again at 0: forget
// the old tree and take the latched snapshot the gateway sends.
ros.on("connection", () => {
  snapshot = null;
});

ros.subscribe("/task_tree/state", "std_msgs/String", (msg) => {
  const data = parseData(msg);
  if (!data || !data.root) return;
  if (snapshot && typeof data.version === "number" && data.version < snapshot.version && data.task === snapshot.task) return;
  snapshot = data;
  window.cobench.tree = data;
  render();
});

ros.subscribe("/planner/decision", "std_msgs/String", (msg) => {
  const decision = parseData(msg);
  if (!decision) return;
  decisionSkill = decision.skill ?? null;
  robotAgent = decision.agent ?? robotAgent;
  refresh();
});

ros.subscribe(
  "/workbench/state",
  "std_msgs/String",
  (msg) => {
    const state = parseData(msg);
    if (!state || !state.arms) return;
    const now = new Set();
    for (const arm of Object.values(state.arms)) {
      const job = arm && arm.job;
      if (job && job.node && (job.work === "task" || job.work === "demo")) now.add(job.node);
    }
    const changed = now.size !== executing.size || [...now].some((id) => !executing.has(id));
    executing = now;
    if (changed) refresh();
  },
  { throttle: 100 },
);
