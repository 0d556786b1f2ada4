// cutmap live: the operator's page. Everything it shows comes from the live process's
// state (server-sent events on /api/events) and its unrolled map (/api/map?since=V);
// protocol in docs/page.md.
"use strict";

const UNSEEN = -32768;
const $ = (id) => document.getElementById(id);
let me = null;        // { user, role, csrf }
let geo = null;       // /api/geometry
let grid = null;      // Int16Array slices × u_bins, mm
let mapVersion = 0;
let fetching = false, refetch = false;
let image = null;     // ImageData of the unrolled map (x: slice, y: column)
let state = null;     // the newest state
let pick = null;      // picked slice
let source = null;    // EventSource
const recent = [];

function fmt(x, digits) {
  return (typeof x === "number" && isFinite(x)) ? x.toFixed(digits) : "—";
}

async function api(path, opts) {
  const o = Object.assign({ credentials: "same-origin" }, opts || {});
  o.headers = Object.assign({}, o.headers || {});
  if (o.body !== undefined) o.headers["Content-Type"] = "application/json";
  if (me && o.method === "POST") o.headers["X-Cutmap-Csrf"] = me.csrf;
  return fetch(path, o);
}

async function init() {
  $("login-form").addEventListener("submit", onLogin);
  $("logout").addEventListener("click", onLogout);
  $("approve").addEventListener("click", onApprove);
  $("abort").addEventListener("click", onAbort);
  $("overlay").addEventListener("click", onPick);
  const r = await api("/api/me");
  const who = r.ok ? await r.json() : { user: null };
  if (who.user) {
    me = who;
    await start();
  } else {
    showLogin("");
  }
}

function showLogin(why) {
  if (source) { source.close(); source = null; }
  $("main").hidden = true;
  $("logout").hidden = true;
  $("login-box").hidden = false;
  $("login-error").textContent = why;
  $("who").textContent = "";
  setLink(false);
}

async function onLogin(ev) {
  ev.preventDefault();
  const body = JSON.stringify({ user: $("login-user").value, password: $("login-password").value });
  const r = await api("/api/login", { method: "POST", body });
  if (!r.ok) {
    const e = await r.json().catch(() => ({ error: r.statusText }));
    $("login-error").textContent = e.error || r.statusText;
    return;
  }
  me = await r.json();
  $("login-password").value = "";
  await start();
}

async function onLogout() {
  await api("/api/logout", { method: "POST" });
  me = null;
  showLogin("logged out");
}

async function start() {
  $("login-box").hidden = true;
  $("main").hidden = false;
  $("logout").hidden = false;
  $("who").textContent = me.user + " (" + me.role + ")";
  const g = await api("/api/geometry");
  if (!g.ok) { showLogin("the session ended: log in again"); return; }
  geo = await g.json();
  $("design-name").textContent = "— " + geo.name;
  grid = new Int16Array(geo.slices * geo.u_bins).fill(UNSEEN);
  const map = $("map"), ov = $("overlay");
  map.width = Math.max(1, geo.slices); map.height = Math.max(1, geo.u_bins);
  ov.width = map.width; ov.height = map.height;
  image = map.getContext("2d").createImageData(map.width, map.height);
  paintRows(0, geo.slices);
  mapVersion = 0;
  await fetchMap();
  source = new EventSource("/api/events");
  source.addEventListener("state", (e) => {
    setLink(true);
    state = JSON.parse(e.data);
    show();
    fetchMap();
  });
  source.onerror = async () => {
    setLink(false);
    const r = await api("/api/me").catch(() => null);
    const who = r && r.ok ? await r.json() : null;
    if (who && !who.user) showLogin("the session ended: log in again");
  };
}

function setLink(on) {
  $("link").textContent = on ? "live" : "not connected";
  $("link").className = "badge " + (on ? "on" : "off");
}

async function fetchMap() {
  if (!grid) return;
  if (fetching) { refetch = true; return; }
  fetching = true;
  try {
    do {
      refetch = false;
      const r = await api("/api/map?since=" + mapVersion);
      if (!r.ok) break;
      const buf = await r.arrayBuffer();
      const dv = new DataView(buf);
      const version = dv.getUint32(0, true), nu = dv.getUint32(4, true), rows = dv.getUint32(8, true);
      if (nu !== geo.u_bins) break;
      let o = 12, lo = geo.slices, hi = 0;
      for (let r2 = 0; r2 < rows; r2++) {
        const i = dv.getUint32(o, true); o += 4;
        for (let u = 0; u < nu; u++) { grid[i * nu + u] = dv.getInt16(o, true); o += 2; }
        lo = Math.min(lo, i); hi = Math.max(hi, i + 1);
      }
      mapVersion = version;
      if (hi > lo) paintRows(lo, hi);
    } while (refetch);
  } finally {
    fetching = false;
  }
  drawOverlay();
  if (pick !== null) drawSection();
}

function colour(mm) {
  if (mm === UNSEEN) return [42, 42, 46];
  const d = mm / 1000;
  if (d < -geo.band_under_m) {
    const t = Math.min(1, (-d - geo.band_under_m) / 0.25);
    return [200 + 55 * t, 80 - 60 * t, 80 - 60 * t];
  }
  if (d > geo.band_over_m) {
    const t = Math.min(1, (d - geo.band_over_m) / 0.25);
    return [80 - 60 * t, 120 - 60 * t, 200 + 55 * t];
  }
  const t = d / Math.max(geo.band_over_m, geo.band_under_m, 1e-3);
  return [120 + 40 * t, 190, 120 - 40 * t];
}

function paintRows(lo, hi) {
  const nu = geo.u_bins, w = geo.slices, px = image.data;
  for (let i = lo; i < hi; i++) {
    for (let u = 0; u < nu; u++) {
      const c = colour(grid[i * nu + u]), p = (u * w + i) * 4;
      px[p] = c[0]; px[p + 1] = c[1]; px[p + 2] = c[2]; px[p + 3] = 255;
    }
  }
  $("map").getContext("2d").putImageData(image, 0, 0, lo, 0, hi - lo, nu);
}

function sliceOf(chainage) { return chainage / geo.slice_m; }

function nearestBin(y, z) {
  let best = 0, bd = Infinity;
  geo.foot.forEach((f, u) => {
    const d = (f[0] - y) ** 2 + (f[1] - z) ** 2;
    if (d < bd) { bd = d; best = u; }
  });
  return best;
}

function drawOverlay() {
  const ov = $("overlay"), c = ov.getContext("2d");
  c.clearRect(0, 0, ov.width, ov.height);
  const line = (x, colour, width) => {
    c.fillStyle = colour;
    c.fillRect(Math.round(x) - width / 2, 0, width, ov.height);
  };
  const lw = Math.max(2, Math.round(geo.slices / 400));
  if (state && typeof state.face_chainage_m === "number") line(sliceOf(state.face_chainage_m), "#ff9800", lw);
  const m = state && state.last_scan && state.last_scan.chainage_m;
  if (typeof m === "number") line(sliceOf(m), "#ffeb3b", lw);
  if (pick !== null) line(pick + 0.5, "#ffffff", lw);
  const sp = (state && state.plan && state.plan.setpoints) || [];
  c.fillStyle = "#e040fb";
  const r = Math.max(2, lw);
  for (const s of sp) {
    if (s.kind !== "cut") continue;
    const x = sliceOf(s.target_chainage_m), y = nearestBin(s.target_y_m, s.target_z_m) + 0.5;
    c.fillRect(x - r, y - r, 2 * r, 2 * r);
  }
}

function onPick(ev) {
  if (!geo) return;
  const box = ev.target.getBoundingClientRect();
  const x = (ev.clientX - box.left) / box.width * geo.slices;
  pick = Math.max(0, Math.min(geo.slices - 1, Math.floor(x)));
  drawOverlay();
  drawSection();
}

function drawSection() {
  const cv = $("section"), c = cv.getContext("2d");
  c.clearRect(0, 0, cv.width, cv.height);
  const ch = (pick + 0.5) * geo.slice_m;
  $("section-chainage").textContent = fmt(ch, 2) + " m";
  const nu = geo.u_bins, foot = geo.foot, nrm = geo.normal;
  let ymin = Infinity, ymax = -Infinity, zmin = Infinity, zmax = -Infinity;
  for (const f of foot) { ymin = Math.min(ymin, f[0]); ymax = Math.max(ymax, f[0]); zmin = Math.min(zmin, f[1]); zmax = Math.max(zmax, f[1]); }
  const pad = 0.5, s = Math.min((cv.width - 20) / (ymax - ymin + 2 * pad), (cv.height - 20) / (zmax - zmin + 2 * pad));
  // The section seen from behind the machine: left (+y) on the left.
  const X = (y) => cv.width / 2 - (y - (ymin + ymax) / 2) * s;
  const Y = (z) => cv.height / 2 - (z - (zmin + zmax) / 2) * s;
  const ring = (off, colour, dash) => {
    c.beginPath(); c.setLineDash(dash); c.strokeStyle = colour;
    foot.forEach((f, u) => {
      const y = f[0] + off * nrm[u][0], z = f[1] + off * nrm[u][1];
      if (u === 0) c.moveTo(X(y), Y(z)); else c.lineTo(X(y), Y(z));
    });
    c.closePath(); c.stroke(); c.setLineDash([]);
  };
  ring(0, "#222", []);
  ring(-geo.band_under_m, "#999", [4, 3]);
  ring(geo.band_over_m, "#999", [4, 3]);
  let seen = 0;
  for (let u = 0; u < nu; u++) {
    const mm = grid[pick * nu + u];
    if (mm === UNSEEN) continue;
    seen++;
    const d = mm / 1000, k = colour(mm);
    const y = foot[u][0] + d * nrm[u][0], z = foot[u][1] + d * nrm[u][1];
    c.fillStyle = "rgb(" + k.map(Math.round).join(",") + ")";
    c.fillRect(X(y) - 2, Y(z) - 2, 4, 4);
  }
  $("section-seen").textContent = seen + " of " + nu;
  const sec = ((state && state.window && state.window.sections) || [])
    .find((w) => w.chainage_from_m <= ch && ch < w.chainage_to_m);
  $("section-under").textContent = sec ? fmt(sec.under_area_m2, 3) + " m² (" + fmt(sec.chainage_from_m, 1) + "–" + fmt(sec.chainage_to_m, 1) + " m)" : "outside the window around the machine";
  $("section-over").textContent = sec ? fmt(sec.over_area_m2, 3) + " m²" : "—";
  $("section-coverage").textContent = sec ? fmt(100 * sec.coverage, 0) + " %" + (sec.low_coverage ? " (low)" : "") : "—";
}

function text(id, v) { $(id).textContent = v; }

function show() {
  const s = state;
  const w = s.window;
  if (w) {
    text("window-range", fmt(w.from_m, 1) + "–" + fmt(w.to_m, 1) + " m");
    text("under-cells", w.cells.under);
    text("over-cells", w.cells.over);
    text("within-cells", w.cells.within);
    text("volumes", fmt(w.volume_m3.under, 3) + " m³ / " + fmt(w.volume_m3.over, 3) + " m³");
    const tb = $("sections").tBodies[0];
    tb.replaceChildren(...w.sections.map((x) => {
      const tr = document.createElement("tr");
      for (const v of [fmt(x.chainage_from_m, 1) + "–" + fmt(x.chainage_to_m, 1), fmt(x.under_area_m2, 3), fmt(x.over_area_m2, 3), x.cells_under, x.cells_over, fmt(100 * x.coverage, 0) + " %"]) {
        const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
      }
      return tr;
    }));
  }
  text("map-cells", s.map_cells.under + " / " + s.map_cells.over + " (" + s.map_scans + " scans)");
  text("face", typeof s.face_chainage_m === "number" ? fmt(s.face_chainage_m, 2) + " m" : "—");
  const l = s.last_scan;
  if (l) {
    const o = $("last-outcome");
    o.textContent = l.outcome; o.className = "badge " + l.outcome;
    text("last-scan", "#" + l.seq + (l.map_scan ? " (map scan " + l.map_scan + ")" : "") + ", " + l.points + " points" + (typeof l.chainage_m === "number" ? " at " + fmt(l.chainage_m, 2) + " m" : ""));
    text("last-reasons", l.reasons.length ? l.reasons.join("; ") : "all checks passed");
    text("latency", fmt(l.latency_ms, 1) + " ms (map " + fmt(l.map_ms, 1) + ", report " + fmt(l.report_ms, 1) + ")");
    if (!recent.length || recent[0].seq !== l.seq) {
      recent.unshift(l);
      if (recent.length > 20) recent.pop();
      $("recent").replaceChildren(...recent.map((e) => {
        const li = document.createElement("li");
        li.className = e.outcome;
        li.textContent = "#" + e.seq + " " + e.outcome + (e.reasons.length ? ": " + e.reasons.join("; ") : "") + " — " + fmt(e.latency_ms, 1) + " ms";
        return li;
      }));
    }
  }
  const c = s.counters;
  text("counters", c.scans_mapped + " / " + c.scans_rejected + " / " + c.scans_refused + " / " + c.scans_skipped);
  const g = s.guidance;
  if (g) {
    text("g-chainage", fmt(g.chainage_m, 2) + " m");
    text("g-lateral", fmt(100 * g.lateral_offset_m, 1) + " cm");
    text("g-heading", fmt(g.heading_error_deg, 2) + "°");
    text("g-pitch", fmt(g.pitch_error_deg, 2) + "°");
    text("g-roll", fmt(g.roll_deg, 2) + "°");
    text("g-correct", g.correction);
  }
  showPlan(s.plan, s.plan_pending);
  drawOverlay();
  if (pick !== null) drawSection();
}

function showPlan(p, pending) {
  const ph = $("plan-phase");
  if (!p) {
    text("plan-id", "—"); ph.textContent = "none"; ph.className = "badge";
    text("plan-summary", pending ? "a plan is being made" : "no plan yet");
    $("approve").disabled = true; $("abort").disabled = true;
    $("setpoints").tBodies[0].replaceChildren();
    return;
  }
  text("plan-id", "#" + p.plan_id);
  ph.textContent = p.phase; ph.className = "badge " + p.phase;
  let sum = p.refused ? "No plan: " + p.refused
    : p.commands + " setpoints, " + p.regions + " regions, " + p.unreachable + " unreachable, " + fmt(p.total_time_s, 1) + " s"
      + (p.stations ? ", " + p.stations + " stations" : "") + "; current at map scan " + p.current_at_scan;
  if (p.phase === "sent" || p.phase === "done") sum += "; the controller took " + p.acknowledged + " of " + p.commands;
  if (p.phase_note) sum += " — " + p.phase_note;
  if (pending) sum += " (a newer plan is being made)";
  text("plan-summary", sum);
  const operator = me && me.role === "operator";
  $("approve").disabled = !(operator && p.phase === "planned" && !pending && p.commands > 0);
  $("abort").disabled = !(operator && ["planned", "approved", "sent"].includes(p.phase));
  $("setpoints").tBodies[0].replaceChildren(...(p.setpoints || []).map((x) => {
    const tr = document.createElement("tr");
    const st = x.strokes;
    for (const v of [x.index, x.station, x.kind, fmt(x.theta1_deg, 2), fmt(x.theta2_deg, 2), fmt(x.d_m, 3),
      fmt(st.slew_left, 3) + " / " + fmt(st.slew_right, 3), fmt(st.lift, 3), fmt(st.telescopic, 3),
      fmt(x.target_chainage_m, 2), fmt(x.target_y_m, 2) + ", " + fmt(x.target_z_m, 2)]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    return tr;
  }));
}

async function act(path, body) {
  const r = await api(path, { method: "POST", body: body === undefined ? undefined : JSON.stringify(body) });
  const j = await r.json().catch(() => ({}));
  text("message", r.ok ? (j.message || "done") : "refused: " + (j.error || r.statusText));
  $("message").className = r.ok ? "" : "error";
}

function onApprove() {
  if (state && state.plan) act("/api/plan/approve", { plan_id: state.plan.plan_id });
}

function onAbort() { act("/api/plan/abort", {}); }

document.addEventListener("DOMContentLoaded", init);
