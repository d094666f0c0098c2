// The emergency stop, on every page that shows the robot: a big EMERGENCY STOP button in a
// strip that stays in view while the page scrolls. Pressing it publishes /emergency_stop
// (std_msgs/Bool true) through the page's rosbridge connection; the strip shows the arms'
// owner's /emergency_stop/state (latched, so a page opened later sees a stop that holds),
// and while the stop holds it asks who releases it: a person's name, published on
// /emergency_stop/release. Nothing else releases it.

import { el, parseData } from "./common.js";

const STOP = "/emergency_stop";
const RELEASE = "/emergency_stop/release";
const STATE = "/emergency_stop/state";
const CONFIRM_MS = 1500; // no engaged state this long after a press: say nobody confirmed

/**
 * Put the strip at the top of `main` (before it) and return {attach(ros)}: the button works
 * once the page's rosbridge connection is attached; until then a press says it was not sent.
 */
export function mountEmergencyStop() {
  const strip = el("section", "estop");
  strip.id = "estop";
  strip.dataset.state = "unknown";
  strip.setAttribute("aria-label", "Emergency stop");
  const button = el("button", "estop-button", "EMERGENCY STOP");
  button.id = "estop-button";
  button.type = "button";
  const status = el("div", "estop-status", "emergency stop: waiting for the robot…");
  status.id = "estop-status";
  status.setAttribute("role", "status");
  status.setAttribute("aria-live", "assertive");
  const form = el("form", "estop-release hidden");
  form.id = "estop-release";
  const label = el("label", "", "Released by");
  label.htmlFor = "estop-by";
  const name = el("input");
  name.id = "estop-by";
  name.type = "text";
  name.placeholder = "your name";
  name.autocomplete = "name";
  name.spellcheck = false;
  const release = el("button", "primary", "Release");
  release.id = "estop-release-button";
  release.type = "submit";
  form.append(label, name, release);
  strip.append(button, status, form);
  const main = document.querySelector("main");
  main.parentNode.insertBefore(strip, main);

  const shared = { state: null, pressed: 0, released: 0, notSent: 0 };
  window.cobench = Object.assign(window.cobench || {}, { estop: shared });
  let ros = null;
  let waiting = null; // the timer of a press not yet confirmed

  const say = (text, kind = "") => {
    status.textContent = text;
    status.className = `estop-status ${kind}`.trim();
  };

  const show = (state) => {
    shared.state = state;
    const engaged = state.engaged === true;
    strip.dataset.state = engaged ? "engaged" : "released";
    form.classList.toggle("hidden", !engaged);
    if (engaged) {
      if (waiting !== null) clearTimeout(waiting);
      waiting = null;
      say(`STOPPED by the ${state.source ?? "?"}: every arm holds until a person releases it.`, "engaged");
    } else {
      const by = state.released_by ? ` (released by ${state.released_by})` : "";
      say(`Arms free to move${by}.`, "");
    }
    if (state.refused) say(`${status.textContent} Refused: ${state.refused}`, engaged ? "engaged" : "error");
  };

  button.addEventListener("click", () => {
    shared.pressed++;
    if (!ros || !ros.publish(STOP, { data: true })) {
      shared.notSent++;
      say("NOT SENT: this page is not connected to the robot. Use another stop!", "error");
      return;
    }
    say("Stop sent…", "engaged");
    if (waiting !== null) clearTimeout(waiting);
    waiting = setTimeout(() => {
      waiting = null;
      if (!shared.state || shared.state.engaged !== true) {
        say("Stop sent, but no owner of the arms confirmed it. Use another stop!", "error");
      }
    }, CONFIRM_MS);
  });

  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const by = name.value.trim();
    if (!by) {
      say("A release needs the name of the person releasing the stop.", "error");
      name.focus();
      return;
    }
    if (!ros || !ros.publish(RELEASE, { data: JSON.stringify({ by }) })) {
      say("Release not sent: this page is not connected to the robot.", "error");
      return;
    }
    shared.released++;
    say(`Release by ${by} sent…`, "engaged");
  });

  return {
    attach(connection) {
      ros = connection;
      ros.advertise(STOP, "std_msgs/Bool");
      ros.advertise(RELEASE, "std_msgs/String");
      ros.subscribe(STATE, "std_msgs/String", (msg) => {
        const state = parseData(msg);
        if (state && typeof state.engaged === "boolean") show(state);
      });
    },
  };
}
