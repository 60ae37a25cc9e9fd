// neuroctl monitor page: trends on <canvas>, status tiles, set-point entry.  No external code.
//
// Data arrive by WebSocket (/ws): one "init" with the trend buffers in columns, then "update"s
// with new points as rows.  Set points go to POST /api/setpoint, which checks them by the
// controller's rule and answers from the controller's status; the page only shows the answer.
"use strict";

const COLORS = { y: "#1f4e99", sp: "#111", target: "#8a8f98", u: "#2e6b30", du: "#2e6b30",
                 bound: "#b3261e", fallback: "rgba(230, 150, 20, 0.16)", stale: "rgba(179, 38, 30, 0.10)" };
const WINDOWS = [[60, "1 min"], [300, "5 min"], [900, "15 min"], [3600, "1 h"], [Infinity, "all"]];
const MAX_POINTS = 50000;

const S = {
  info: null, status: null, link: null, windowS: 300, zoom: false, hold: false,
  d: null, total: 0, charts: [], spRowsFor: null, typed: false, lastEvent: 0, drawQueued: false, ws: null, retry: 500,
};

// --- data ----------------------------------------------------------------------------------------

function emptyData(nY, nU) {
  const cols = (n) => Array.from({ length: n }, () => []);
  return { t: [], steps: [], mode: [], stale: [], y: cols(nY), setpoint: cols(nY), setpoint_target: cols(nY), u: cols(nU) };
}

function fromColumns(c, nY, nU) {
  const d = emptyData(nY, nU);
  d.t = c.t.slice(); d.steps = c.steps.slice(); d.mode = c.mode.slice(); d.stale = c.stale.slice();
  for (const k of ["y", "setpoint", "setpoint_target", "u"]) {
    const n = k === "u" ? nU : nY;
    for (let i = 0; i < n; i++) d[k][i] = (c[k] && c[k][i]) ? c[k][i].slice() : d.t.map(() => null);
  }
  return d;
}

function addPoint(d, p) {
  d.t.push(p.t); d.steps.push(p.steps); d.mode.push(p.mode); d.stale.push(p.stale);
  for (const k of ["y", "setpoint", "setpoint_target", "u"]) {
    for (let i = 0; i < d[k].length; i++) d[k][i].push(p[k] ? (p[k][i] ?? null) : null);
  }
  if (d.t.length > MAX_POINTS) {
    const cut = d.t.length - MAX_POINTS;
    for (const k of ["t", "steps", "mode", "stale"]) d[k].splice(0, cut);
    for (const k of ["y", "setpoint", "setpoint_target", "u"]) d[k].forEach((a) => a.splice(0, cut));
  }
}

// --- number formatting and axes -------------------------------------------------------------

function fmt(v, digits = 4) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  if (v === Infinity) return "∞";
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e6 || a < 1e-3)) return v.toExponential(2);
  return Number(v.toPrecision(digits)).toString();
}

function niceTicks(lo, hi, target) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / target, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) || 10 * mag;
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return ticks;
}

function withUnit(name, unit) { return unit ? `${name} [${unit}]` : name; }

// --- charts ----------------------------------------------------------------------------------

function makeChart(kind, index, title, keys, height) {
  const fig = document.createElement("figure");
  fig.className = "chart"; fig.id = `chart-${kind}-${index}`; fig.dataset.kind = kind;
  const cap = document.createElement("figcaption");
  cap.innerHTML = `<span class="title"></span>` + keys.map(([style, label]) =>
    `<span class="key"><i style="${style}"></i>${label}</span>`).join("") + `<span class="now"></span>`;
  cap.querySelector(".title").textContent = title;
  const canvas = document.createElement("canvas");
  canvas.style.height = `${height}px`;
  fig.append(cap, canvas);
  document.getElementById("charts").append(fig);
  return { kind, index, fig, canvas, now: cap.querySelector(".now"), height };
}

function buildCharts() {
  const box = document.getElementById("charts");
  box.innerHTML = "";
  S.charts = [];
  const info = S.info;
  const line = (c, dash = "solid") => `border-top: 2px ${dash} ${c}`;
  info.outputs.forEach((name, i) => {
    S.charts.push(makeChart("y", i, `Output ${withUnit(name, info.output_units[i])}`, [
      [line(COLORS.y), `${name} (measured)`], [line(COLORS.sp, "dashed"), "set point in force"],
      [line(COLORS.target, "dotted"), "set-point target"], [line(COLORS.bound, "dotted"), "set-point range"],
      [`height:10px;border:0;background:${COLORS.fallback}`, "fallback"]], 190));
  });
  info.inputs.forEach((name, j) => {
    S.charts.push(makeChart("u", j, `Input ${withUnit(name, info.input_units[j])}`, [
      [line(COLORS.u), `${name} applied (zero-order hold)`], [line(COLORS.bound, "dashed"), "bounds u_min / u_max"]], 170));
    S.charts.push(makeChart("du", j, `Input move Δ${name} per sample`, [
      [line(COLORS.du), `Δ${name} = ${name}[k] − ${name}[k−1]`], [line(COLORS.bound, "dashed"), "rate limit ±du_max"]], 110));
  });
}

function xRange(d) {
  const n = d.t.length;
  if (!n) return [0, 1];
  const ts = S.info.ts || 0;
  const end = d.t[n - 1] + ts;                       // the last input holds for one more sample
  const start = S.windowS === Infinity ? d.t[0] : Math.max(d.t[0], end - S.windowS);
  return start < end ? [start, end] : [end - 1, end];
}

function firstIndex(t, x0) {   // first point at or after x0 (minus one, for a line entering the window)
  let lo = 0, hi = t.length;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (t[mid] < x0) lo = mid + 1; else hi = mid; }
  return Math.max(0, lo - 1);
}

function moves(d, j, i0) {    // mean input move per sample between consecutive records
  const out = [];
  for (let k = i0; k < d.t.length; k++) {
    const a = d.u[j][k - 1], b = d.u[j][k], n = d.steps[k] - d.steps[k - 1];
    out.push(k > 0 && a !== null && b !== null && n > 0 ? (b - a) / n : null);
  }
  return out;
}

function range(values, extra) {
  let lo = Infinity, hi = -Infinity;
  for (const arr of values) for (const v of arr) if (v !== null && v !== undefined) { if (v < lo) lo = v; if (v > hi) hi = v; }
  for (const v of extra) if (v !== null && v !== undefined && Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (lo === Infinity) return [0, 1];
  if (lo === hi) { const m = Math.abs(lo) * 0.05 || 0.5; return [lo - m, hi + m]; }
  const m = (hi - lo) * 0.06;
  return [lo - m, hi + m];
}

function drawAll() {
  S.drawQueued = false;
  const d = S.d;
  if (!d || !S.info) return;
  const [x0, x1] = xRange(d);
  const i0 = firstIndex(d.t, x0);
  const t = d.t.slice(i0);
  const lim = S.info.limits;
  for (const c of S.charts) {
    const j = c.index;
    let series = [], hlines = [], yr;
    if (c.kind === "y") {
      const y = d.y[j].slice(i0), sp = d.setpoint[j].slice(i0), tg = d.setpoint_target[j].slice(i0);
      const lo = lim ? lim.setpoint_min[j] : null, hi = lim ? lim.setpoint_max[j] : null;
      series = [{ ys: tg, color: COLORS.target, dash: [2, 3], width: 1.5, step: true },
                { ys: y, color: COLORS.y, width: 2 },
                { ys: sp, color: COLORS.sp, dash: [7, 4], width: 1.6, step: true }];
      if (lim) hlines = [{ y: lo, color: COLORS.bound, dash: [2, 3], label: `SP min ${fmt(lo)}` },
                         { y: hi, color: COLORS.bound, dash: [2, 3], label: `SP max ${fmt(hi)}` }];
      yr = S.zoom || !lim ? range([y, sp, tg], []) : range([y, sp, tg], [lo, hi]);
      const last = (a) => a.length ? a[a.length - 1] : null;
      c.now.textContent = `${S.info.outputs[j]} ${fmt(last(y))}   SP ${fmt(last(sp))}` +
        (last(tg) !== last(sp) ? ` → ${fmt(last(tg))}` : "") + ` ${S.info.output_units[j] || ""}`;
    } else if (c.kind === "u") {
      const u = d.u[j].slice(i0);
      const lo = lim ? lim.u_min[j] : null, hi = lim ? lim.u_max[j] : null;
      series = [{ ys: u, color: COLORS.u, width: 2, step: true, holdTo: x1 }];
      if (lim) hlines = [{ y: lo, color: COLORS.bound, dash: [6, 4], label: `u_min ${fmt(lo)}`, shadeBelow: true },
                         { y: hi, color: COLORS.bound, dash: [6, 4], label: `u_max ${fmt(hi)}`, shadeAbove: true }];
      yr = S.zoom || !lim ? range([u], []) : range([u], [lo, hi]);
      c.now.textContent = `${S.info.inputs[j]} ${fmt(u.length ? u[u.length - 1] : null)} ${S.info.input_units[j] || ""}`;
    } else {
      const du = moves(d, j, i0);
      const m = lim ? lim.du_max[j] : null;
      series = [{ ys: du, color: COLORS.du, width: 1.5, step: true, holdTo: x1 }];
      let peak = 0;
      for (const v of du) if (v !== null) peak = Math.max(peak, Math.abs(v));
      const span = S.zoom || m === null ? Math.max(peak * 1.2, 1e-9) : Math.max(m, peak) * 1.15;
      yr = [-span, span];
      if (m !== null) hlines = [{ y: m, color: COLORS.bound, dash: [6, 4], label: `+du_max ${fmt(m)}` },
                                { y: -m, color: COLORS.bound, dash: [6, 4], label: `−du_max ${fmt(-m)}` }];
      c.now.textContent = m !== null && m > span ? `rate limit ±${fmt(m)} off scale (zoomed)` : "";
    }
    const unit = c.kind === "y" ? S.info.output_units[j] : S.info.input_units[j];
    const name = c.kind === "y" ? S.info.outputs[j] : (c.kind === "u" ? S.info.inputs[j] : `Δ${S.info.inputs[j]}`);
    drawChart(c, { t, x0, x1, yr, series, hlines, mode: d.mode.slice(i0), stale: d.stale.slice(i0),
                   yLabel: withUnit(name, unit) });
    c.fig.dataset.points = String(t.length);
  }
  document.getElementById("trend-hint").textContent = trendHint(d);
}

function trendHint(d) {
  const n = d.t.length;
  if (n < 2) return n ? "1 point" : "no trend points yet";
  const gaps = [];
  for (let k = Math.max(1, n - 50); k < n; k++) gaps.push(d.steps[k] - d.steps[k - 1]);
  gaps.sort((a, b) => a - b);
  const g = gaps[gaps.length >> 1];
  return `${n} points · one per status record` + (g > 1 ? ` (every ${g} samples: set status.period_s to ts for every sample)` : " (every sample)");
}

function drawChart(c, o) {
  const cv = c.canvas, dpr = window.devicePixelRatio || 1;
  const W = cv.clientWidth, H = c.height;
  if (cv.width !== Math.round(W * dpr) || cv.height !== Math.round(H * dpr)) { cv.width = Math.round(W * dpr); cv.height = Math.round(H * dpr); }
  const g = cv.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, W, H);
  const L = 64, R = 10, T = 6, B = 30;
  const pw = W - L - R, ph = H - T - B;
  if (pw < 20 || ph < 10) return;
  const [y0, y1] = o.yr;
  const X = (x) => L + (x - o.x0) / (o.x1 - o.x0) * pw;
  const Y = (y) => T + (1 - (y - y0) / (y1 - y0)) * ph;

  g.fillStyle = "#fff"; g.fillRect(L, T, pw, ph);
  // Fallback and stale periods behind everything: each point's state holds until the next one.
  const shade = (flag, color) => {
    g.fillStyle = color;
    for (let k = 0; k < o.t.length; k++) {
      if (!flag(k)) continue;
      const a = Math.max(X(o.t[k]), L), b = Math.min(k + 1 < o.t.length ? X(o.t[k + 1]) : X(o.x1), L + pw);
      if (b > a) g.fillRect(a, T, b - a, ph);
    }
  };
  shade((k) => o.mode[k] === "fallback", COLORS.fallback);
  shade((k) => o.stale[k], COLORS.stale);

  // grid and axes
  g.font = "11px system-ui, sans-serif"; g.strokeStyle = "#e3e5e8"; g.lineWidth = 1; g.fillStyle = "#555";
  g.textAlign = "right"; g.textBaseline = "middle";
  for (const v of niceTicks(y0, y1, Math.max(3, Math.floor(ph / 26)))) {
    const py = Math.round(Y(v)) + 0.5;
    g.beginPath(); g.moveTo(L, py); g.lineTo(L + pw, py); g.stroke();
    g.fillText(fmt(v), L - 5, py);
  }
  g.textAlign = "center"; g.textBaseline = "top";
  for (const v of niceTicks(o.x0, o.x1, Math.max(2, Math.floor(pw / 90)))) {
    const px = Math.round(X(v)) + 0.5;
    g.beginPath(); g.moveTo(px, T); g.lineTo(px, T + ph); g.stroke();
    g.fillText(fmt(v, 6), px, T + ph + 4);
  }
  g.textAlign = "right"; g.fillStyle = "#333";
  g.fillText("t [s]", L + pw, T + ph + 16);
  g.save(); g.translate(12, T + ph / 2); g.rotate(-Math.PI / 2); g.textAlign = "center"; g.textBaseline = "middle";
  g.fillText(o.yLabel, 0, 0); g.restore();

  g.save();
  g.beginPath(); g.rect(L, T, pw, ph); g.clip();
  // bounds: the region beyond each bound lightly hatched in red, the bound itself dashed
  for (const h of o.hlines) {
    if (h.y === null || h.y === undefined || !Number.isFinite(h.y)) continue;
    const py = Y(h.y);
    if (h.shadeAbove || h.shadeBelow) {
      g.fillStyle = "rgba(179, 38, 30, 0.06)";
      if (h.shadeAbove) g.fillRect(L, T, pw, Math.max(0, py - T)); else g.fillRect(L, py, pw, Math.max(0, T + ph - py));
    }
    g.strokeStyle = h.color; g.lineWidth = 1.3; g.setLineDash(h.dash || []);
    g.beginPath(); g.moveTo(L, py); g.lineTo(L + pw, py); g.stroke();
  }
  g.setLineDash([]);
  for (const s of o.series) {
    g.strokeStyle = s.color; g.lineWidth = s.width || 1.5; g.setLineDash(s.dash || []);
    g.beginPath();
    let pen = false;
    for (let k = 0; k < o.t.length; k++) {
      const v = s.ys[k];
      if (v === null || v === undefined) { pen = false; continue; }
      const px = X(o.t[k]), py = Y(v);
      if (!pen) { g.moveTo(px, py); pen = true; } else if (s.step) { g.lineTo(px, Y(s.ys[k - 1])); g.lineTo(px, py); } else g.lineTo(px, py);
      if (s.step && (k + 1 === o.t.length || s.ys[k + 1] === null)) {   // hold to the next sample
        const next = k + 1 < o.t.length ? X(o.t[k + 1]) : X(s.holdTo ?? o.t[k]);
        g.lineTo(next, py);
      }
    }
    g.stroke();
  }
  g.setLineDash([]);
  g.restore();
  // bound labels at the right edge, inside the plot
  g.textAlign = "right"; g.textBaseline = "bottom"; g.font = "10px system-ui, sans-serif";
  for (const h of o.hlines) {
    if (h.y === null || h.y === undefined || !Number.isFinite(h.y)) continue;
    const py = Y(h.y);
    if (py < T || py > T + ph) continue;
    g.fillStyle = h.color;
    g.textBaseline = py < T + 14 ? "top" : "bottom";   // below a line at the top edge, else above
    g.fillText(h.label, L + pw - 4, py < T + 14 ? py + 2 : py - 2);
  }
  g.strokeStyle = "#9aa0a8"; g.lineWidth = 1; g.strokeRect(L + 0.5, T + 0.5, pw - 1, ph - 1);
}

function queueDraw() {
  if (S.hold || S.drawQueued) return;
  S.drawQueued = true;
  requestAnimationFrame(drawAll);
}

// --- status tiles and tables ---------------------------------------------------------------------

function setTile(id, value, sub, level) {
  document.getElementById(id).textContent = value;
  if (sub !== undefined) document.getElementById(`${id}-sub`).textContent = sub;
  const tile = document.getElementById(id).closest(".tile");
  tile.classList.remove("ok", "warn", "bad");
  if (level) tile.classList.add(level);
}

const sum = (o) => Object.values(o || {}).reduce((a, b) => a + b, 0);

function renderStatus() {
  const s = S.status;
  if (!s) return;
  const fb = s.mode === "fallback";
  setTile("mode", fb ? "FALLBACK" : "MODEL", fb ? `why: ${s.fallback_reason || "?"}` :
    `fallback entries ${s.fallback_entries ?? "–"}`, fb ? "warn" : "ok");
  setTile("stale", s.stale ? "STALE" : "fresh", `stale periods ${s.stale_periods ?? "–"}`, s.stale ? "bad" : null);
  const fbSteps = s.fallback_steps ? sum(s.fallback_steps) : (s.fallback_steps_total ?? 0);   // CAN: a total
  setTile("steps", String(s.steps), `t = ${fmt(s.t ?? null, 6)} s · model ${s.model_steps ?? "–"} · fallback ${fbSteps}`);
  setTile("misses", String(s.deadline_misses ?? "–"), s.timing === "lockstep" ? "lockstep: none" : "periodic ticks skipped",
    s.deadline_misses > 0 ? "warn" : null);
  const j = s.jitter_us;
  setTile("jitter", j ? `${fmt(j.last, 3)} µs` : "–", j ? `mean ${fmt(j.mean, 3)} · max ${fmt(j.max, 3)} µs` : "lockstep: no ticks");
  setTile("steptime", `${fmt(s.last_step_us, 3)} µs`, `max ${fmt(s.max_step_us, 3)} µs`);
  const rj = s.rejected || {}, totals = s.rejected_total;   // the CAN summary has totals, no reasons
  const rt = totals ? totals.transport : sum(rj.transport), rl = totals ? totals.loop : sum(rj.loop);
  const rc = totals ? totals.core : sum(rj.core);
  setTile("rej", String(rt + rl + rc), `transport ${rt} · loop ${rl} · core ${rc}`, rt + rl + rc > 0 ? "warn" : null);
  const lm = s.limited || {};
  const lz = s.limited ? 0 : "–";   // a limit never hit has no counter yet
  setTile("limited", `rate ${lm.rate ?? lz}`, `bounds ${lm.bounds ?? lz} samples`);
  const ln = s.link;
  setTile("link", ln ? `lost ${ln.lost}` : "–", ln ? `restarts ${ln.restarts} · resent ${ln.resent} · recv ${s.received} · sent ${s.sent}` :
    `recv ${s.received ?? "–"} · sent ${s.sent ?? "–"}`, ln && ln.lost > 0 ? "warn" : null);

  const rows = [];
  for (const where of ["transport", "loop", "core"]) {
    for (const [reason, n] of Object.entries(rj[where] || {})) rows.push(`<tr><td>${esc(reason)}</td><td class="muted">${where}</td><td class="num">${n}</td></tr>`);
  }
  document.querySelector("#rejected tbody").innerHTML = rows.length ? `<tr><th>reason</th><th>where</th><th class="num">count</th></tr>` + rows.join("")
    : `<tr><td class="muted">none</td></tr>`;
  document.getElementById("loop-id").textContent =
    `model ${s.model || S.info.model || "?"} · plant ${S.info.plant || "?"} · ${s.timing}` +
    (S.info.ts ? `, ts ${fmt(S.info.ts)} s` : "") + ` · ${S.info.transport}`;
}

function renderLink() {
  const l = S.link;
  if (!l) return;
  const age = l.last_record_age_s;
  if (l.error) { setTile("age", "NO LINK", l.error, "bad"); return; }
  setTile("age", age === null ? "none yet" : `${fmt(age, 2)} s ago`,
    (l.silent ? "no status from the controller · " : "") + (l.status_period_s ? `every ${fmt(l.status_period_s, 3)} s · ` : "") + `${l.records} records`,
    l.silent ? "bad" : null);
}

function renderLimits() {
  const lim = S.info.limits, body = document.querySelector("#limits tbody");
  document.getElementById("limits-src").textContent = `from ${S.info.source}`;
  if (!lim) { body.innerHTML = `<tr><td class="muted">not known yet (the controller's status carries them)</td></tr>`; return; }
  const rows = [`<tr><th>signal</th><th class="num">min</th><th class="num">max</th><th class="num">rate</th></tr>`];
  S.info.inputs.forEach((n, j) => rows.push(`<tr><td>${esc(withUnit(n, S.info.input_units[j]))}</td><td class="num">${fmt(lim.u_min[j])}</td>` +
    `<td class="num">${fmt(lim.u_max[j])}</td><td class="num">${fmt(lim.du_max[j])}/sample</td></tr>`));
  S.info.outputs.forEach((n, i) => rows.push(`<tr><td>SP ${esc(withUnit(n, S.info.output_units[i]))}</td><td class="num">${fmt(lim.setpoint_min[i])}</td>` +
    `<td class="num">${fmt(lim.setpoint_max[i])}</td><td class="num">${lim.setpoint_max_rate[i] === null ? "step" : fmt(lim.setpoint_max_rate[i]) + "/s"}</td></tr>`));
  body.innerHTML = rows.join("");
}

function renderEvents(events) {
  const ol = document.getElementById("events");
  for (const e of events) {
    if (e.n <= S.lastEvent) continue;
    S.lastEvent = e.n;
    const li = document.createElement("li");
    li.className = e.level;
    li.innerHTML = `<time>${new Date(e.wall * 1000).toLocaleTimeString()}</time>`;
    li.append(document.createTextNode(e.text));
    ol.prepend(li);
  }
  while (ol.children.length > 50) ol.lastChild.remove();
}

function esc(s) { return String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]); }

// --- set point -----------------------------------------------------------------------------------

function buildSetpointRows() {
  const key = JSON.stringify([S.info.outputs, S.info.output_units, S.info.limits]);
  if (S.spRowsFor === key) return;
  S.spRowsFor = key;
  const lim = S.info.limits;
  document.getElementById("sp-rows").innerHTML = S.info.outputs.map((n, i) => {
    const hint = lim ? `range ${fmt(lim.setpoint_min[i])} … ${fmt(lim.setpoint_max[i])}` +
      (lim.setpoint_max_rate[i] === null ? ", steps at once" : `, ramps at ${fmt(lim.setpoint_max_rate[i])}/s`) : "range: checked by the controller";
    return `<div class="sp-row"><label for="sp-input-${i}">${esc(withUnit(n, S.info.output_units[i]))}</label>` +
      `<input id="sp-input-${i}" name="sp-${i}" inputmode="decimal" spellcheck="false"><div class="range">${esc(hint)}</div></div>`;
  }).join("");
  // Once the operator touches a field, updates no longer overwrite it (until a set point is accepted).
  document.querySelectorAll("#sp-rows input").forEach((el) => {
    for (const ev of ["focus", "input"]) el.addEventListener(ev, () => { S.typed = true; });
  });
  S.typed = false;
}

function prefillSetpoint() {
  if (S.typed || !S.status) return;
  const tg = S.status.setpoint_target;
  if (!Array.isArray(tg)) return;
  tg.forEach((v, i) => { const el = document.getElementById(`sp-input-${i}`); if (el && v !== null) el.value = fmt(v, 8); });
}

async function sendSetpoint(ev) {
  ev.preventDefault();
  const inputs = [...document.querySelectorAll("#sp-rows input")];
  const text = inputs.map((el) => el.value.trim()).join(",");
  const out = document.getElementById("sp-result"), btn = document.getElementById("sp-send");
  out.className = "result pending"; out.dataset.state = "pending"; out.textContent = `sending ${text} …`;
  btn.disabled = true;
  try {
    const r = await fetch("/api/setpoint", { method: "POST", headers: { "Content-Type": "application/json" },
                                             body: JSON.stringify({ values: text }) });
    const a = await r.json();
    out.className = `result ${a.state}`; out.dataset.state = a.state;
    const head = { accepted: "Accepted", refused: "Refused", unconfirmed: "Sent", not_sent: "Not sent" }[a.state] || a.state;
    out.textContent = `${head}: ${a.message}`;
    if (a.state === "accepted") S.typed = false;
  } catch (e) {
    out.className = "result not_sent"; out.dataset.state = "not_sent"; out.textContent = `Not sent: ${e}`;
  } finally {
    btn.disabled = false;
  }
}

// --- the push channel ----------------------------------------------------------------------------

function onInit(m) {
  S.info = m.info;
  S.windowS = S.windowS || m.window_s;
  S.d = fromColumns(m.trends, m.info.outputs.length, m.info.inputs.length);
  S.total = m.total;
  S.status = m.status; S.link = m.link;
  buildCharts(); buildSetpointRows(); renderLimits(); renderStatus(); renderLink(); prefillSetpoint();
  renderEvents(m.events || []);
  queueDraw();
}

function onUpdate(m) {
  const fresh = m.points.filter((p) => p.n > S.total);   // the init may already hold some of them
  for (const p of fresh) addPoint(S.d, p);
  if (fresh.length) S.total = fresh[fresh.length - 1].n;
  if (m.status) S.status = m.status;
  S.link = m.link;
  renderStatus(); renderLink(); prefillSetpoint(); renderEvents(m.events || []);
  if (fresh.length) queueDraw();
}

function connect() {
  const conn = document.getElementById("conn");
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  S.ws = ws;
  ws.onopen = () => { conn.textContent = "live"; conn.className = "conn ok"; S.retry = 500; };
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "init") onInit(m); else if (m.type === "update" && S.d) onUpdate(m);
  };
  ws.onclose = () => {
    conn.textContent = "monitor unreachable, retrying…"; conn.className = "conn bad";
    setTimeout(connect, S.retry); S.retry = Math.min(S.retry * 2, 5000);
  };
}

function buildWindowButtons() {
  const box = document.getElementById("windows");
  for (const [s, label] of WINDOWS) {
    const b = document.createElement("button");
    b.type = "button"; b.textContent = label; b.dataset.window = String(s);
    b.addEventListener("click", () => { S.windowS = s; markWindow(); queueDraw(); });
    box.append(b);
  }
}

function markWindow() {
  document.querySelectorAll("#windows button").forEach((b) => b.classList.toggle("on", Number(b.dataset.window) === S.windowS));
}

window.addEventListener("DOMContentLoaded", () => {
  S.windowS = null;
  buildWindowButtons();
  document.getElementById("zoom").addEventListener("change", (e) => { S.zoom = e.target.checked; queueDraw(); });
  document.getElementById("hold").addEventListener("change", (e) => { S.hold = e.target.checked; if (!S.hold) queueDraw(); });
  document.getElementById("sp-form").addEventListener("submit", sendSetpoint);
  window.addEventListener("resize", queueDraw);
  connect();
  const wait = setInterval(() => { if (S.windowS !== null) { markWindow(); clearInterval(wait); } }, 100);
});

// For scripts and tests: what the page holds.
window.neuroctlMonitor = { points: () => (S.d ? S.d.t.length : 0), lastStatus: () => S.status };
