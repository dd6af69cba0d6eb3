// Overview: one tile per subject, built once, then only its text and classes change.
"use strict";

(() => {
  const { connect, fmt, QUANTITIES, UNITS } = window.ergostream;
  const root = document.getElementById("tiles");
  const tiles = new Map();
  let updates = 0;

  const el = (tag, cls, parent, text) => {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  };

  function bar(parent, label, unit) {
    const row = el("div", "bar-row", parent);
    el("span", "bar-label", row, label);
    const track = el("span", "bar-track", row);
    const fill = el("span", "bar-fill", track);
    const warn = el("span", "bar-mark warn", track);
    const num = el("span", "bar-num", row, "–");
    el("span", "bar-unit", row, unit);
    return { row, fill, warn, num };
  }

  function make(id) {
    const a = el("a", "tile", root);
    a.href = "/subject/" + id;
    a.dataset.subject = String(id);
    const head = el("div", "tile-head", a);
    el("span", "tile-name", head, "subject " + id);
    const state = el("span", "state", head, "waiting");
    const ext = bar(a, "ext", "N m");
    const comp = bar(a, "comp", "N");
    const alert = el("div", "tile-alert", a, "");
    const foot = el("div", "tile-foot", a);
    const t = { a, state, ext, comp, alert, foot };
    tiles.set(id, t);
    return t;
  }

  function setBar(b, value, levels, sev, digits) {
    const top = levels.critical || levels.warning || (digits === 0 ? 6400 : 200);
    const frac = value === null ? 0 : Math.max(0, Math.min(1, value / top));
    b.fill.style.width = (frac * 100).toFixed(1) + "%";
    b.fill.className = "bar-fill sev" + sev;
    b.row.className = "bar-row sev" + sev;
    if (levels.warning && levels.critical) {
      b.warn.style.left = ((levels.warning / levels.critical) * 100).toFixed(1) + "%";
      b.warn.hidden = false;
    } else {
      b.warn.hidden = true;
    }
    const shown = fmt(value, digits);
    b.num.textContent = shown;
    return shown;
  }

  function update(m) {
    updates++;
    document.body.dataset.updates = String(updates);
    for (const tile of m.tiles) {
      const t = tiles.get(tile.id) || make(tile.id);
      t.state.textContent = tile.state.replace("_", " ");
      t.state.className = "state " + tile.state;
      t.a.dataset.state = tile.state;
      setBar(t.ext, tile.extension, tile.extension_levels, tile.extension_severity, 0);
      const shown = setBar(t.comp, tile.compression, tile.compression_levels, tile.compression_severity, 0);
      t.a.dataset.compression = shown;
      t.a.dataset.sequence = tile.sequence === null ? "" : String(tile.sequence);
      const sev = Math.max(tile.extension_severity, tile.compression_severity, tile.alert ? tile.alert.severity : 0);
      t.a.className = "tile sev" + sev + (tile.state === "live" ? "" : " idle");
      if (tile.alert) {
        const q = tile.alert.quantity;
        t.alert.textContent = (tile.alert.severity === 2 ? "CRITICAL " : "warning ") + QUANTITIES[q] +
          " since " + fmt(tile.alert.start_s, 1) + " s, peak " + fmt(tile.alert.peak, 0) + " " + UNITS[q];
        t.alert.className = "tile-alert sev" + tile.alert.severity;
      } else {
        t.alert.textContent = "no alert";
        t.alert.className = "tile-alert none";
      }
      t.foot.textContent = "lifts " + fmt(tile.lifts, 0) + " · impulse " + fmt(tile.extension_impulse, 0) +
        " N m s · above warning " + fmt(tile.seconds_above_warning, 1) + " s" +
        (tile.hand_load_kg ? " · " + fmt(tile.hand_load_kg, 1) + " kg" : "");
    }
  }

  connect({ view: "overview" }, (m) => { if (m.type === "overview") update(m); });
})();
