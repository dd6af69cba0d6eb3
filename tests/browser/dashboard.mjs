// Headless Chromium on a running dashboard: opens a subject's page, waits for it to go
// live, then watches it for a while and prints what it saw as one JSON line (the Rust
// test compares it with the service's topics). Requests to any other host are blocked
// and reported.
//
// node dashboard.mjs --url http://127.0.0.1:PORT --subject 1 --watch-s 20 --out DIR
//   [--overview-only] [--subjects N]

import { chromium } from "playwright-core";
import fs from "node:fs";
import path from "node:path";
import os from "node:os";

const args = Object.fromEntries(
  process.argv.slice(2).reduce((acc, a, i, all) => {
    if (a.startsWith("--")) acc.push([a.slice(2), all[i + 1] && !all[i + 1].startsWith("--") ? all[i + 1] : "1"]);
    return acc;
  }, []),
);
const base = args.url;
const subject = Number(args.subject || 1);
const watchMs = Number(args["watch-s"] || 20) * 1000;
const out = args.out;
const subjects = Number(args.subjects || 1);
fs.mkdirSync(out, { recursive: true });

export const CHROMIUM_ARGS = [
  "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
  "--disable-background-networking", "--disable-component-update", "--disable-sync",
];

const userData = fs.mkdtempSync(path.join(os.tmpdir(), "ergostream-chromium-"));
const context = await chromium.launchPersistentContext(userData, {
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: CHROMIUM_ARGS,
  headless: true,
  viewport: { width: 1280, height: 860 },
});
const result = { foreign_requests: [], console_errors: [] };
try {
  const origin = new URL(base).origin;
  await context.route("**/*", (route) => {
    const u = route.request().url();
    if (u.startsWith(origin) || u.startsWith(origin.replace("http", "ws"))) return route.continue();
    result.foreign_requests.push(u);
    return route.abort();
  });
  const page = context.pages()[0] || (await context.newPage());
  page.on("console", (m) => { if (m.type() === "error") result.console_errors.push(m.text()); });
  page.on("pageerror", (e) => result.console_errors.push(String(e)));

  if (args["overview-only"] === undefined) {
    const opened = Date.now();
    await page.goto(`${base}/subject/${subject}`);
    await page.waitForSelector("body[data-state=live]", { timeout: 90_000 });
    result.live_after_ms = Date.now() - opened;
    result.opened_ms = opened;
    result.live_ms = Date.now();
    const compression = new Map();
    const alerts = new Map();
    const hip = [];
    const rate = [];
    const t0 = Date.now();
    while (Date.now() - t0 < watchMs) {
      const s = await page.evaluate(() => {
        const c = document.getElementById("compression");
        const rows = [...document.querySelectorAll("#alerts tbody tr")].map((r) => ({
          key: r.dataset.key, start_ns: r.dataset.startNs, shown_ms: Number(r.dataset.shownMs),
        }));
        return {
          value: c.dataset.value, sequence: c.dataset.sequence, frame_ns: c.dataset.frameNs,
          hip: document.getElementById("figure").dataset.hipDeg,
          updates: Number(document.body.dataset.updates || 0), now: Date.now(),
          dropped: Number(document.getElementById("status").dataset.dropped || 0),
          rows,
        };
      });
      if (s.sequence && !compression.has(s.sequence) && compression.size < 400) {
        compression.set(s.sequence, { sequence: Number(s.sequence), value: Number(s.value), frame_ns: s.frame_ns });
      }
      for (const r of s.rows) if (!alerts.has(r.key)) alerts.set(r.key, r);
      if (s.hip !== undefined) hip.push(Number(s.hip));
      rate.push([s.now, s.updates]);
      result.dropped = s.dropped;
      await page.waitForTimeout(40);
    }
    result.compression = [...compression.values()];
    result.alerts = [...alerts.values()];
    result.hip_min = Math.min(...hip);
    result.hip_max = Math.max(...hip);
    const [a, b] = [rate[0], rate[rate.length - 1]];
    result.updates_per_s = ((b[1] - a[1]) * 1000) / (b[0] - a[0]);
    await page.screenshot({ path: path.join(out, "subject.png") });
  }

  await page.goto(`${base}/`);
  await page.waitForFunction(
    (n) => document.querySelectorAll(".tile[data-state=live]").length >= n,
    subjects, { timeout: 90_000 },
  );
  const ov0 = await page.evaluate(() => [Date.now(), Number(document.body.dataset.updates || 0)]);
  await page.waitForTimeout(3000);
  const ov1 = await page.evaluate(() => [Date.now(), Number(document.body.dataset.updates || 0)]);
  result.overview_updates_per_s = ((ov1[1] - ov0[1]) * 1000) / (ov1[0] - ov0[0]);
  result.overview_live = await page.evaluate(() => document.querySelectorAll(".tile[data-state=live]").length);
  result.overview_tile = await page.evaluate((id) => {
    const t = document.querySelector(`.tile[data-subject="${id}"]`);
    return t && { compression: t.dataset.compression, sequence: t.dataset.sequence, state: t.dataset.state };
  }, subject);
  await page.screenshot({ path: path.join(out, "overview.png"), fullPage: subjects > 1 });
} finally {
  await context.close();
  fs.rmSync(userData, { recursive: true, force: true });
}
console.log(JSON.stringify(result));
