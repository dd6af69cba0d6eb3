// Opens an analysis' report.html from disk in headless Chromium with the network off
// and every non-file request blocked, prints it to PDF, and prints what it shows as
// one JSON line: the per-lift peak and NIOSH tables' cells, the facts, the command, the
// charts.
//
// node report.mjs --file /path/report.html --out DIR

import { chromium } from "playwright-core";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { pathToFileURL } from "node:url";

const argv = process.argv.slice(2);
const arg = (name) => argv[argv.indexOf("--" + name) + 1];
const file = arg("file");
const out = arg("out");
fs.mkdirSync(out, { recursive: true });

const userData = fs.mkdtempSync(path.join(os.tmpdir(), "ergostream-chromium-"));
const context = await chromium.launchPersistentContext(userData, {
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  headless: true,
  offline: true,
  viewport: { width: 1000, height: 1400 },
});
const result = { requests: [], blocked: [], console_errors: [] };
try {
  await context.route("**/*", (route) => {
    const u = route.request().url();
    result.requests.push(u);
    if (u.startsWith("file:")) return route.continue();
    result.blocked.push(u);
    return route.abort();
  });
  const page = context.pages()[0] || (await context.newPage());
  page.on("console", (m) => { if (m.type() === "error") result.console_errors.push(m.text()); });
  page.on("pageerror", (e) => result.console_errors.push(String(e)));
  await page.goto(pathToFileURL(file).href, { waitUntil: "load" });
  Object.assign(result, await page.evaluate(() => ({
    title: document.title,
    header: [...document.querySelectorAll("#lifts thead th")].map((c) => c.textContent),
    lifts: [...document.querySelectorAll("#lifts tbody tr")].map((r) => [...r.cells].map((c) => c.textContent)),
    niosh_header: [...document.querySelectorAll("#niosh thead th")].map((c) => c.textContent),
    niosh: [...document.querySelectorAll("#niosh tbody tr")].map((r) => [...r.cells].map((c) => c.textContent)),
    levels: document.querySelectorAll("#levels tbody tr").length,
    alerts: document.querySelectorAll("#alerts tbody tr").length,
    facts: Object.fromEntries([...document.querySelectorAll("#facts dt")].map((dt) => [dt.textContent, dt.nextElementSibling.textContent])),
    command: document.getElementById("command").textContent,
    charts: document.querySelectorAll("figure.chart svg polyline").length,
    points: [...document.querySelectorAll("figure.chart svg polyline")].map((p) => p.points.length),
  })));
  await page.screenshot({ path: path.join(out, "report.png"), fullPage: true });
  await page.pdf({ path: path.join(out, "report.pdf"), format: "A4" });
  result.pdf_bytes = fs.statSync(path.join(out, "report.pdf")).size;
} finally {
  await context.close();
  fs.rmSync(userData, { recursive: true, force: true });
}
console.log(JSON.stringify(result));
