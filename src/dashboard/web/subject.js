// One subject: the latest values, 30 s strip charts with limit lines and alert spans,
// the stick figure (front and side) from the frame origins the dashboard computes by
// forward kinematics, the alert log, and the controls when the dashboard allows them.
"use strict";

(() => {
  const { connect, fmt, QUANTITIES, UNITS } = window.ergostream;
  const id = Number(location.pathname.split("/").pop());
  document.getElementById("subject-id").textContent = String(id);
  document.title = "ergostream — subject " + id;
  const $ = (x) => document.getElementById(x);
  const SVG = "http://www.w3.org/2000/svg";

  let historyS = 30;
  let limits = [null, null, null, null];
  let samples = [];          // [t_s, ext, lat, twist, comp], oldest first
  let alerts = [];
  let now = 0;               // t_s of the latest loads
  let dirty = false;
  let updates = 0;
  let bones = [];
  let marks = {};
  let figure = null;
  const shownAt = new Map(); // alert key -> Date.now() when first shown

  function hello(m) {
    historyS = m.history_s;
    limits = m.limits || limits;
    bones = m.bones;
    marks = m.marks;
    for (const g of [$("front"), $("side")]) {
      g.replaceChildren();
      const ground = document.createElementNS(SVG, "line");
      ground.setAttribute("x1", "-900"); ground.setAttribute("x2", "900");
      ground.setAttribute("y1", "0"); ground.setAttribute("y2", "0");
      ground.setAttribute("class", "ground");
      g.appendChild(ground);
      for (let i = 0; i < bones.length; i++) {
        const l = document.createElementNS(SVG, "line");
        l.setAttribute("class", "bone");
        g.appendChild(l);
      }
    }
    if (m.control) $("controls").hidden = false;
  }

  function key(a) { return a.quantity + "/" + a.severity + "/" + a.start_s.toFixed(3); }

  function renderAlerts() {
    const body = $("alerts").tBodies[0];
    body.replaceChildren();
    for (const a of alerts.slice().reverse()) {
      const k = key(a);
      if (!shownAt.has(k)) shownAt.set(k, Date.now());
      const tr = document.createElement("tr");
      tr.className = "sev" + a.severity + (a.end_s === null ? " running" : "");
      tr.dataset.key = k;
      tr.dataset.startS = String(a.start_s);
      tr.dataset.startNs = String(a.start_ns);
      tr.dataset.shownMs = String(shownAt.get(k));
      const u = UNITS[a.quantity];
      const cells = [QUANTITIES[a.quantity], a.severity === 2 ? "critical" : "warning",
        fmt(a.level, 0) + " " + u, fmt(a.start_s, 2), a.end_s === null ? "running" : fmt(a.end_s, 2),
        a.end_s === null ? "–" : fmt(a.duration_s, 2), fmt(a.peak, 0) + " " + u, fmt(a.impulse, 0) + " " + u + " s"];
      for (const c of cells) { const td = document.createElement("td"); td.textContent = c; tr.appendChild(td); }
      body.appendChild(tr);
    }
    $("alerts").dataset.count = String(alerts.length);
  }

  function update(m) {
    updates++;
    document.body.dataset.updates = String(updates);
    document.body.dataset.state = m.state;
    $("state").textContent = m.state;
    $("state").className = "state " + m.state;
    if (m.reset) samples = [];
    const last = samples.length ? samples[samples.length - 1][0] : -Infinity;
    for (const s of m.samples) if (s[0] > last) samples.push(s);
    if (m.t_s !== null) now = m.t_s;
    const cut = now - historyS;
    let drop = 0;
    while (drop < samples.length && samples[drop][0] < cut) drop++;
    if (drop) samples.splice(0, drop);
    if (m.values) {
      for (let k = 0; k < 3; k++) {
        $("v" + k).textContent = fmt(m.values[k], 1);
        $("v" + k).className = "num sev" + m.severities[k];
      }
      const c = $("compression");
      c.textContent = fmt(m.values[3], 0);
      c.className = "num sev" + m.severities[3];
      c.dataset.value = fmt(m.values[3], 0);
      c.dataset.sequence = String(m.sequence);
      c.dataset.frameNs = String(m.frame_ns);
    }
    $("hand-load").textContent = fmt(m.hand_load_kg, 1);
    if (m.cumulative) {
      $("lifts").textContent = String(m.cumulative.lifts);
      $("impulse").textContent = fmt(m.cumulative.extension_impulse, 0);
      $("above").textContent = fmt(m.cumulative.seconds_above_warning, 1);
    }
    if (m.alerts) { alerts = m.alerts; renderAlerts(); }
    figure = m.figure;
    drawFigure();
    dirty = true;
  }

  function drawFigure() {
    if (!figure || !bones.length) return;
    const pelvis = figure[10] || [0, 0, 0];
    const views = [[$("front"), 0], [$("side"), 2]];
    for (const [g, axis] of views) {
      const lines = g.querySelectorAll("line.bone");
      bones.forEach(([p, c], i) => {
        const a = figure[p], b = figure[c], l = lines[i];
        l.setAttribute("x1", String(a[axis] - pelvis[axis]));
        l.setAttribute("y1", String(a[1]));
        l.setAttribute("x2", String(b[axis] - pelvis[axis]));
        l.setAttribute("y2", String(b[1]));
      });
    }
    if (marks.hip !== null && marks.knee !== null && marks.neck !== null) {
      const h = figure[marks.hip], k = figure[marks.knee], n = figure[marks.neck];
      const u = [k[2] - h[2], k[1] - h[1]], v = [n[2] - h[2], n[1] - h[1]];
      const cos = (u[0] * v[0] + u[1] * v[1]) / (Math.hypot(u[0], u[1]) * Math.hypot(v[0], v[1]) || 1);
      const deg = Math.acos(Math.max(-1, Math.min(1, cos))) * 180 / Math.PI;
      $("hip-deg").textContent = deg.toFixed(0);
      $("figure").dataset.hipDeg = deg.toFixed(1);
    }
  }

  function drawChart(k) {
    const canvas = $("c" + k);
    const ctx = canvas.getContext("2d");
    const W = canvas.width, H = canvas.height, pad = 34;
    ctx.clearRect(0, 0, W, H);
    const lim = limits[k] || {};
    const both = k === 1 || k === 2;
    let lo = 0, hi = 0;
    for (const s of samples) { lo = Math.min(lo, s[k + 1]); hi = Math.max(hi, s[k + 1]); }
    for (const l of [lim.warning, lim.critical]) if (l) { hi = Math.max(hi, l * 1.05); if (both) lo = Math.min(lo, -l * 1.05); }
    if (hi - lo < 1e-9) hi = lo + 1;
    const x = (t) => pad + (W - pad - 4) * (1 - (now - t) / historyS);
    const y = (v) => H - 4 - (H - 8) * (v - lo) / (hi - lo);
    for (const a of alerts) {
      if (a.quantity !== k) continue;
      const x0 = Math.max(pad, x(a.start_s)), x1 = x(a.end_s === null ? now : a.end_s);
      if (x1 < pad) continue;
      ctx.fillStyle = a.severity === 2 ? "rgba(220,40,40,0.18)" : "rgba(240,160,0,0.18)";
      ctx.fillRect(x0, 0, Math.max(1, x1 - x0), H);
    }
    ctx.strokeStyle = "#ccc"; ctx.lineWidth = 1; ctx.setLineDash([]);
    ctx.beginPath(); ctx.moveTo(pad, y(0)); ctx.lineTo(W, y(0)); ctx.stroke();
    ctx.fillStyle = "#666"; ctx.font = "11px sans-serif";
    ctx.fillText(fmt(hi, 0), 2, 12); ctx.fillText(fmt(lo, 0), 2, H - 4);
    const level = (v, color, dash) => {
      ctx.strokeStyle = color; ctx.setLineDash(dash);
      for (const s of both ? [v, -v] : [v]) { ctx.beginPath(); ctx.moveTo(pad, y(s)); ctx.lineTo(W, y(s)); ctx.stroke(); }
    };
    if (lim.warning) level(lim.warning, "#e69500", [6, 4]);
    if (lim.critical) level(lim.critical, "#d22", []);
    ctx.setLineDash([]); ctx.strokeStyle = "#1f5fbf"; ctx.lineWidth = 1.5;
    ctx.beginPath();
    let first = true;
    for (const s of samples) {
      const px = x(s[0]), py = y(s[k + 1]);
      if (first) { ctx.moveTo(px, py); first = false; } else ctx.lineTo(px, py);
    }
    ctx.stroke();
  }

  function frame() {
    if (dirty) { dirty = false; for (let k = 0; k < 4; k++) drawChart(k); }
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);

  async function post(path, body) {
    const r = await fetch("/api/subjects/" + id + "/" + path, {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    });
    let text = r.ok ? "sent" : "refused";
    try { const j = await r.json(); if (j.error) text = j.error; } catch (e) { /* no body */ }
    $("control-result").textContent = text;
  }
  $("calibrate").addEventListener("click", () => post("calibrate", {}));
  $("set-kg").addEventListener("click", () => post("hand_load", { kg: Number($("kg").value) }));

  connect({ view: "subject", id }, (m) => {
    if (m.type === "hello") hello(m);
    else if (m.type === "subject" && m.id === id) update(m);
  });
})();
