// The home page: says what the demo is running.

import { getJSON } from "./common.js";

const config = await getJSON("/api/config");
const parts = [];
if (config.mode) parts.push(`mode ${config.mode}`);
if (config.scenario) parts.push(config.scenario);
if (config.human) parts.push(`human ${config.human}`);
document.getElementById("mode").textContent = parts.length ? parts.join(" · ") : "task tree only";
