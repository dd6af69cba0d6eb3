// Shared by both pages: the WebSocket to the dashboard, reconnecting, and the status line.
"use strict";

const QUANTITIES = ["extension", "lateral flexion", "twist", "compression", "lifting index", "RULA", "REBA"];
const UNITS = ["N m", "N m", "N m", "N", "", "", ""];

function fmt(v, digits) {
  if (v === null || v === undefined || !isFinite(v)) return "–";
  const s = v.toFixed(digits);
  return s === "-0" || /^-0\.0*$/.test(s) ? s.slice(1) : s;
}

// Opens the stream of `ask` ({view: ...}) and calls `onMessage` with each update.
function connect(ask, onMessage) {
  const status = document.getElementById("status");
  let dropped = 0;
  let errorText = "";
  const show = (text) => {
    status.textContent = text + (dropped > 0 ? ` · ${dropped} updates dropped (this browser did not keep up)` : "");
    status.classList.toggle("lagging", dropped > 0);
    status.dataset.dropped = String(dropped);
  };
  const open = () => {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    ws.onopen = () => { ws.send(JSON.stringify(ask)); show("live"); };
    ws.onmessage = (ev) => {
      let m;
      try { m = JSON.parse(ev.data); } catch (e) { return; }
      if (m.type === "dropped") { dropped = m.count; show("live"); return; }
      if (m.type === "error") { errorText = m.message; show("error: " + m.message); return; }
      onMessage(m);
    };
    ws.onclose = () => { show(errorText ? "error: " + errorText : "disconnected, retrying…"); setTimeout(open, 1000); };
  };
  open();
}

window.ergostream = { connect, fmt, QUANTITIES, UNITS };
