// The live map: reads the daemon's server-sent events (one whole state per cycle) and draws it.
// Read-only: nothing here sends anything but GET requests. No library, no build step.
//
// The SVG is drawn in planning-frame kilometres: x east, and y north drawn as -y (SVG's y runs
// down). Each aircraft is one <g data-aircraft-id data-side>, each plan one <g data-plan-for>,
// kept and updated in place from cycle to cycle (stable hooks for tests and for the eye).
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
const els = { aircraft: new Map(), trails: new Map(), plans: new Map(), threats: new Map() };
let frame = null; // the fixed part of the state (frame, origin, radii), once known
let origin = null;

function svg(tag, attrs = {}, parent = null) {
  const e = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function fmt(v, digits = 2, unit = "") {
  return v === null || v === undefined ? "-" : `${Number(v).toFixed(digits)}${unit}`;
}

// --- geodetic coordinates under the cursor (WGS84; the frame is ENU around the origin) --------

const WGS84_A = 6378137.0;
const WGS84_F = 1 / 298.257223563;
const WGS84_E2 = WGS84_F * (2 - WGS84_F);

function enuToGeodetic(eastM, northM, upM, o) {
  const lat0 = (o.lat_deg * Math.PI) / 180;
  const lon0 = (o.lon_deg * Math.PI) / 180;
  const sLat = Math.sin(lat0), cLat = Math.cos(lat0), sLon = Math.sin(lon0), cLon = Math.cos(lon0);
  const n0 = WGS84_A / Math.sqrt(1 - WGS84_E2 * sLat * sLat);
  const x0 = (n0 + o.alt_m) * cLat * cLon;
  const y0 = (n0 + o.alt_m) * cLat * sLon;
  const z0 = (n0 * (1 - WGS84_E2) + o.alt_m) * sLat;
  const x = x0 - sLon * eastM - sLat * cLon * northM + cLat * cLon * upM;
  const y = y0 + cLon * eastM - sLat * sLon * northM + cLat * sLon * upM;
  const z = z0 + cLat * northM + sLat * upM;
  const p = Math.hypot(x, y);
  let lat = Math.atan2(z, p * (1 - WGS84_E2));
  for (let i = 0; i < 6; i++) { // converges to well under a millimetre near the surface
    const s = Math.sin(lat);
    const n = WGS84_A / Math.sqrt(1 - WGS84_E2 * s * s);
    const h = p / Math.cos(lat) - n;
    lat = Math.atan2(z, p * (1 - (WGS84_E2 * n) / (n + h)));
  }
  return { lat: (lat * 180) / Math.PI, lon: (Math.atan2(y, x) * 180) / Math.PI };
}

function onHover(ev) {
  if (!frame) return;
  const map = $("map");
  const pt = map.createSVGPoint();
  pt.x = ev.clientX;
  pt.y = ev.clientY;
  const ctm = map.getScreenCTM();
  if (!ctm) return;
  const p = pt.matrixTransform(ctm.inverse());
  const xKm = p.x, yKm = -p.y;
  const g = enuToGeodetic(xKm * 1000, yKm * 1000, 0, origin);
  $("hover").textContent =
    `x ${xKm.toFixed(2)} km  y ${yKm.toFixed(2)} km   ` +
    `${g.lat.toFixed(5)}°, ${g.lon.toFixed(5)}°`;
}

// --- the fixed drawing: view box, km grid, the area -------------------------------------------

function drawFrame(f) {
  frame = f;
  origin = f.origin;
  const w = f.half_width_km;
  const pad = Math.max(2, w * 0.15);
  const span = 2 * (w + pad);
  const map = $("map");
  map.setAttribute("viewBox", `${-w - pad} ${-w - pad} ${span} ${span}`);
  map.style.setProperty("--u", String(span / 44));
  const grid = $("grid");
  grid.replaceChildren();
  const step = w <= 12 ? 2 : w <= 30 ? 5 : 10;
  const lim = Math.ceil((w + pad) / step) * step;
  for (let v = -lim; v <= lim; v += step) {
    const cls = v === 0 ? "gridline axis" : "gridline";
    svg("line", { x1: v, y1: -lim, x2: v, y2: lim, class: cls }, grid);
    svg("line", { x1: -lim, y1: v, x2: lim, y2: v, class: cls }, grid);
    if (v !== 0 && Math.abs(v) <= w) {
      const t = svg("text", { x: v + 0.1, y: w + pad - 0.3, class: "gridlabel" }, grid);
      t.textContent = `${v} km`;
      const u = svg("text", { x: -w - pad + 0.2, y: -v - 0.1, class: "gridlabel" }, grid);
      u.textContent = `${v} km`;
    }
  }
  svg("rect", { x: -w, y: -w, width: 2 * w, height: 2 * w, class: "area" }, grid);
}

// --- per cycle ------------------------------------------------------------------------------

function sync(map, group, ids, make) {
  // Keep one element per id: make the missing ones, drop those gone.
  for (const id of ids) if (!map.has(id)) map.set(id, make(id));
  for (const [id, el] of map) {
    if (!ids.has(id)) {
      el.remove();
      map.delete(id);
    }
  }
}

function drawAircraft(state) {
  const all = [
    ...state.own.map((a) => ({ ...a, side: "own" })),
    ...state.enemies.map((a) => ({ ...a, side: "enemy" })),
  ];
  const ids = new Set(all.map((a) => a.id));
  const size = frame.half_width_km / 28;
  sync(els.aircraft, $("aircraft"), ids, (id) => {
    const g = svg("g", { "data-aircraft-id": id }, $("aircraft"));
    svg("path", { class: "glyph", d: `M0 ${-size} L${size * 0.7} ${size} L0 ${size * 0.5} L${-size * 0.7} ${size} Z` }, g);
    svg("text", { x: size * 1.2, y: -size * 0.6 }, g);
    svg("title", {}, g);
    return g;
  });
  sync(els.trails, $("trails"), ids, (id) => svg("polyline", { "data-trail-for": id }, $("trails")));
  for (const a of all) {
    const g = els.aircraft.get(a.id);
    g.setAttribute("data-side", a.side);
    const cls = ["aircraft", a.side];
    if (a.side === "own" && a.done) cls.push("done");
    if (a.side === "own" && !a.heard) cls.push("silent");
    if (a.side === "enemy" && !a.alive) cls.push("struck");
    g.setAttribute("class", cls.join(" "));
    g.setAttribute("transform", `translate(${a.x_km} ${-a.y_km})`);
    const heading = a.heading_deg === null ? 0 : a.heading_deg;
    g.querySelector(".glyph").setAttribute("transform", `rotate(${heading})`);
    const status = a.side === "own"
      ? (a.done ? " done" : a.heard ? "" : " silent") + (a.operator ? ` ${a.operator}` : "")
      : (a.alive ? "" : " struck") + (a.track !== "fresh" ? ` ${a.track}` : "");
    g.querySelector("text").textContent = a.id + status;
    g.querySelector("title").textContent =
      `${a.id} (${a.side}) x ${a.x_km} km, y ${a.y_km} km, heading ${fmt(a.heading_deg, 0, "°")}, ` +
      `${a.lat_deg.toFixed(5)}°, ${a.lon_deg.toFixed(5)}°` + (a.target ? `, target ${a.target}` : "");
    const trail = els.trails.get(a.id);
    trail.setAttribute("class", `trail ${a.side}`);
    trail.setAttribute("points", a.trail.map(([x, y]) => `${x},${-y}`).join(" "));
  }
}

function drawThreats(state) {
  const live = state.enemies.filter((e) => e.alive);
  sync(els.threats, $("threats"), new Set(live.map((e) => e.id)), () => {
    const g = svg("g", {}, $("threats"));
    svg("circle", { class: "missile" }, g);
    svg("circle", { class: "threat" }, g);
    return g;
  });
  for (const e of live) {
    const g = els.threats.get(e.id);
    const [missile, threat] = g.querySelectorAll("circle");
    for (const c of [missile, threat]) {
      c.setAttribute("cx", e.x_km);
      c.setAttribute("cy", -e.y_km);
    }
    missile.setAttribute("r", e.missile_km);
    threat.setAttribute("r", e.threat_km);
    threat.setAttribute("class", `threat ${e.track}`);
  }
}

function drawPlans(state) {
  const byId = new Map(state.own.map((u) => [u.id, u]));
  const enemies = new Map(state.enemies.map((e) => [e.id, e]));
  sync(els.plans, $("plans"), new Set(state.plans.map((p) => p.id)), (id) => {
    const g = svg("g", { "data-plan-for": id, class: "plan" }, $("plans"));
    svg("polyline", {}, g);
    svg("line", { class: "to-target" }, g);
    svg("g", { class: "waypoints" }, g);
    return g;
  });
  const r = frame.half_width_km / 110;
  for (const p of state.plans) {
    const g = els.plans.get(p.id);
    g.setAttribute("class", p.holding ? "plan holding" : "plan");
    g.setAttribute("data-target", p.target);
    const uav = byId.get(p.id);
    const pts = (uav ? [[uav.x_km, uav.y_km]] : []).concat(p.waypoints);
    g.querySelector("polyline").setAttribute("points", pts.map(([x, y]) => `${x},${-y}`).join(" "));
    const last = p.waypoints.length ? p.waypoints[p.waypoints.length - 1] : pts[0];
    const target = enemies.get(p.target);
    const line = g.querySelector(".to-target");
    if (target && last) {
      line.setAttribute("x1", last[0]); line.setAttribute("y1", -last[1]);
      line.setAttribute("x2", target.x_km); line.setAttribute("y2", -target.y_km);
    }
    const wps = g.querySelector(".waypoints");
    wps.replaceChildren();
    for (const [x, y] of p.waypoints) svg("circle", { cx: x, cy: -y, r }, wps);
  }
}

function drawMarks(state) {
  // Strikes: a ring where the struck enemy is; lost tracks: a square where it is held.
  const marks = $("marks");
  marks.replaceChildren();
  const s = frame.half_width_km / 25;
  for (const e of state.enemies) {
    if (!e.alive) svg("circle", { cx: e.x_km, cy: -e.y_km, r: s * 1.6, class: "mark" }, marks);
    else if (e.track === "lost") {
      svg("rect", { x: e.x_km - s, y: -e.y_km - s, width: 2 * s, height: 2 * s, class: "mark" }, marks);
    }
  }
}

function drawPanel(state) {
  const m = state.metrics;
  const cycle = document.querySelector("[data-cycle]");
  cycle.textContent = String(state.cycle);
  cycle.setAttribute("data-cycle", String(state.cycle));
  $("t").textContent = fmt(state.t_s, 1);
  $("plan-ms").textContent = fmt(m.plan_ms, 1, " ms");
  $("cost").textContent = fmt(m.cost, 4);
  const viol = $("violation");
  viol.textContent = m.violation === null ? "-" : `${fmt(m.violation, 4)}${m.feasible ? "" : " (infeasible)"}`;
  viol.className = m.feasible ? "" : "bad";
  $("upload-summary").textContent =
    `${m.uploaded}/${m.planned} accepted, ${m.unchanged} unchanged, ${m.pending} pending, ` +
    `${m.failed} failed, ${m.retries} retries`;
  $("upload-ms").textContent = fmt(m.upload_ms, 1, " ms");
  const g = state.margins;
  setMargin("m-threat", g.threat_km, 2, " km");
  setMargin("m-sep", g.separation_km, 2, " km");
  setMargin("m-turn", g.turn_deg, 1, "°");
  const body = document.querySelector("#uploads tbody");
  body.replaceChildren();
  const plans = new Map(state.plans.map((p) => [p.id, p]));
  for (const u of state.own) {
    const tr = document.createElement("tr");
    const plan = plans.get(u.id);
    const status = state.uploads[u.id] || (u.done ? "done" : "not planned");
    for (const text of [u.id, u.target, status, plan ? `cycle ${plan.cycle}` : "-"]) {
      const td = document.createElement("td");
      td.textContent = text;
      tr.appendChild(td);
    }
    if (["rejected", "timeout", "error"].includes(status)) tr.className = "bad";
    body.appendChild(tr);
  }
  const list = $("events");
  list.replaceChildren();
  for (const e of state.events.slice().reverse()) {
    const li = document.createElement("li");
    li.className = e.kind;
    li.textContent = `t=${fmt(e.t_s, 1)} s  ${e.kind}  ${e.id}`;
    list.appendChild(li);
  }
}

function setMargin(id, v, digits, unit) {
  const e = $(id);
  e.textContent = v === null ? "nothing near" : fmt(v, digits, unit);
  e.className = v !== null && v < 0 ? "bad" : "";
}

function drawChart(history) {
  // Three strips (threat km, separation km, turn deg), each scaled to its own range; the red
  // dashed line is the limit (margin 0).
  const chart = $("chart");
  chart.replaceChildren();
  const rows = [["threat km", 2, "#ff7043"], ["separation km", 3, "#4fc3f7"], ["turn °", 4, "#aed581"]];
  const h = 40, left = 4, right = 296;
  const n = history.length;
  rows.forEach(([label, col, colour], i) => {
    const top = 4 + i * 43;
    svg("line", { x1: left, y1: top + h, x2: right, y2: top + h, class: "chart-axis" }, chart);
    const vals = history.map((r) => r[col]).filter((v) => v !== null);
    const lo = Math.min(0, ...vals), hi = Math.max(0.001, ...vals);
    const y = (v) => top + h - ((v - lo) / (hi - lo)) * h;
    svg("line", { x1: left, y1: y(0), x2: right, y2: y(0), class: "chart-zero" }, chart);
    const pts = [];
    history.forEach((r, k) => {
      if (r[col] !== null) pts.push(`${left + (n > 1 ? (k / (n - 1)) * (right - left) : 0)},${y(r[col])}`);
    });
    svg("polyline", { points: pts.join(" "), class: "chart-line", stroke: colour }, chart);
    const last = vals.length ? vals[vals.length - 1] : null;
    const t = svg("text", { x: left + 2, y: top + 10, class: "chart-label" }, chart);
    t.textContent = `${label}: ${last === null ? "-" : last.toFixed(2)}`;
  });
}

function render(state) {
  if (!frame || JSON.stringify(frame) !== JSON.stringify(state.frame)) drawFrame(state.frame);
  drawThreats(state);
  drawAircraft(state);
  drawPlans(state);
  drawMarks(state);
  drawPanel(state);
  drawChart(state.history);
}

function connect() {
  const link = $("link");
  const source = new EventSource("/events");
  source.addEventListener("open", () => { link.textContent = "live"; link.className = "link live"; });
  source.addEventListener("error", () => { link.textContent = "reconnecting"; link.className = "link waiting"; });
  source.addEventListener("cycle", (ev) => render(JSON.parse(ev.data)));
}

document.addEventListener("DOMContentLoaded", () => {
  $("map").addEventListener("mousemove", onHover);
  connect();
});
