// Opens an eval report (index.html) in headless Chromium through the DevTools protocol and
// checks that every image loads and that the console shows no error; saves a screenshot.
// Run by scripts/browser_check.sh, which installs what it needs:
//   node --experimental-websocket scripts/browser_check.mjs REPORT/index.html SHOT.png
// No npm packages: Node's fetch and WebSocket (Node >= 20 with the flag, 22 without).
import { spawn } from "node:child_process";
import { mkdtempSync, readFileSync, writeFileSync, rmSync, existsSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, resolve } from "node:path";
import { pathToFileURL } from "node:url";

const [page, shot] = process.argv.slice(2);
if (!page || !shot || !existsSync(page)) {
  console.error("usage: browser_check.mjs REPORT/index.html SCREENSHOT.png (the page must exist)");
  process.exit(2);
}
const chromium = process.env.CHROMIUM || "/usr/bin/chromium";
const profile = mkdtempSync(join(tmpdir(), "browser-check-"));
// The flags keep a closed network quiet (no background connections, no component updates).
const browser = spawn(chromium, [
  "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
  "--disable-background-networking", "--disable-component-update", "--disable-sync",
  "--allow-file-access-from-files", `--user-data-dir=${profile}`, "--remote-debugging-port=0",
  "--window-size=1200,900", "about:blank",
], { stdio: ["ignore", "ignore", "pipe"] });
let stderr = "";
browser.stderr.on("data", (d) => { stderr += d; });

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
function done(code, message) {
  if (message) console.log(message);
  browser.kill("SIGKILL");
  try { rmSync(profile, { recursive: true, force: true }); } catch {}
  process.exit(code);
}
setTimeout(() => done(1, "browser_check: FAIL: timed out after 60 s"), 60_000).unref();

// Chromium writes its DevTools port to the profile folder.
let port;
for (let i = 0; i < 200 && !port; i++) {
  try { port = readFileSync(join(profile, "DevToolsActivePort"), "utf8").split("\n")[0]; } catch {}
  if (!port) await sleep(100);
}
if (!port) done(1, `browser_check: FAIL: Chromium did not start:\n${stderr}`);
const targets = await (await fetch(`http://127.0.0.1:${port}/json/list`)).json();
const target = targets.find((t) => t.type === "page");
const ws = new WebSocket(target.webSocketDebuggerUrl);
await new Promise((r, e) => { ws.onopen = r; ws.onerror = e; });

let nextId = 0;
const pending = new Map();
const errors = [];
let loaded;
const loadedP = new Promise((r) => { loaded = r; });
ws.onmessage = (ev) => {
  const m = JSON.parse(ev.data);
  if (m.id !== undefined && pending.has(m.id)) {
    pending.get(m.id)(m);
    pending.delete(m.id);
  } else if (m.method === "Runtime.consoleAPICalled" && ["error", "assert"].includes(m.params.type)) {
    errors.push(`console.${m.params.type}: ${m.params.args.map((a) => a.value ?? a.description).join(" ")}`);
  } else if (m.method === "Runtime.exceptionThrown") {
    errors.push(`exception: ${m.params.exceptionDetails.exception?.description ?? m.params.exceptionDetails.text}`);
  } else if (m.method === "Log.entryAdded" && m.params.entry.level === "error") {
    errors.push(`log: ${m.params.entry.text} ${m.params.entry.url ?? ""}`);
  } else if (m.method === "Page.loadEventFired") {
    loaded();
  }
};
const send = (method, params = {}) => new Promise((r) => {
  const id = nextId++;
  pending.set(id, r);
  ws.send(JSON.stringify({ id, method, params }));
});

for (const d of ["Page", "Runtime", "Log"]) await send(`${d}.enable`);
const url = pathToFileURL(resolve(page)).href;
await send("Page.navigate", { url });
await loadedP;
await sleep(500);
const evaluate = async (expression) =>
  (await send("Runtime.evaluate", { expression, returnByValue: true })).result.result.value;
const images = await evaluate(
  "Array.from(document.images).map(i => ({src: i.getAttribute('src'), ok: i.complete && i.naturalWidth > 0, w: i.naturalWidth, h: i.naturalHeight}))",
);
const tables = await evaluate("document.querySelectorAll('table').length");
const height = await evaluate("document.documentElement.scrollHeight");
await send("Emulation.setDeviceMetricsOverride", {
  width: 1200, height: Math.min(height, 16000), deviceScaleFactor: 1, mobile: false,
});
await sleep(300);
const png = await send("Page.captureScreenshot", { format: "png" });
writeFileSync(shot, Buffer.from(png.result.data, "base64"));

const broken = images.filter((i) => !i.ok);
console.log(`browser_check: ${url}`);
console.log(`browser_check: ${images.length} images, ${images.length - broken.length} loaded (${images.map((i) => `${i.src} ${i.w}x${i.h}`).join(", ")})`);
for (const b of broken) console.log(`browser_check: image did not load: ${b.src}`);
console.log(`browser_check: ${tables} tables; console errors: ${errors.length}`);
for (const e of errors) console.log(`browser_check: ${e}`);
console.log(`browser_check: screenshot (1200x${Math.min(height, 16000)}) -> ${shot}`);
const ok = images.length > 0 && broken.length === 0 && errors.length === 0;
done(ok ? 0 : 1, ok ? "browser_check: PASS" : "browser_check: FAIL");
