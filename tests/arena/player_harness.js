// Runs arena.replay_html's player script on a fake page (no browser) and prints, as JSON, what
// it drew: per drawn frame the step label, the standings' lines and the cars' polygons.
// Usage: node player_harness.js PLAYER_HTML_FILE SCRIPT_FILE FRAMES [SPEED]
"use strict";
const fs = require("fs");
const [playerFile, scriptFile, framesArg, speedArg] = process.argv.slice(2);
const markup = fs.readFileSync(playerFile, "utf8");
const json = markup.match(/<script type="application\/json">([\s\S]*?)<\/script>/)[1];

const drawn = [];
let polygons = [];
let path = [];
const ctx = {
  drawImage() { polygons = []; },
  beginPath() { path = []; },
  moveTo(x, y) { path.push([x, y]); },
  lineTo(x, y) { path.push([x, y]); },
  closePath() {},
  fill() { polygons.push({ colour: this.fillStyle, points: path.slice() }); },
  stroke() {},
};
function element(tag) {
  return {
    tag, children: [], style: {}, textContent: "", value: "0", max: "0", listeners: {},
    appendChild(child) {
      const at = this.children.indexOf(child);
      if (at >= 0) this.children.splice(at, 1);
      this.children.push(child);
      return child;
    },
    addEventListener(type, fn) { this.listeners[type] = fn; },
  };
}
const canvas = element("canvas");
canvas.getContext = () => ctx;
const parts = {
  "script[type='application/json']": { textContent: json },
  canvas,
  input: element("input"),
  button: element("button"),
  select: Object.assign(element("select"), { value: speedArg || "1" }),
  ".step": element("span"),
  ol: element("ol"),
};
const root = { querySelector: (q) => parts[q] };
global.document = {
  querySelectorAll: () => [root],
  createElement: (tag) => element(tag),
};
global.atob = (b64) => Buffer.from(b64, "base64").toString("binary");
const pending = [];
global.window = { requestAnimationFrame: (fn) => pending.push(fn) };
class FakeImage { set src(v) { this._src = v; setImmediate(() => this.onload()); } }
global.Image = FakeImage;

const record = () => drawn.push({
  label: parts[".step"].textContent,
  slider: parts.input.value,
  standings: parts.ol.children.map((li) => li.children[1].textContent),
  polygons,
});
eval(fs.readFileSync(scriptFile, "utf8"));  // the player, as a page runs it
setImmediate(() => {
  record();  // the first frame, drawn on load
  let now = 0;
  for (let i = 0; i < Number(framesArg); i++) {
    const fn = pending.shift();
    const before = parts[".step"].textContent;
    fn(now);
    now += 31.25;  // one frame at 32 fps (exact in binary)
    if (parts[".step"].textContent !== before) record();
  }
  // Pause, then drag the slider to the last frame.
  parts.button.listeners.click();
  const paused = parts.button.textContent;
  parts.input.value = parts.input.max;
  parts.input.listeners.input();
  record();
  process.stdout.write(JSON.stringify({ drawn, paused, max: parts.input.max }));
});
