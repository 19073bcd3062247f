// The ground station's dashboard: draws each snapshot that /api/live streams (server-sent events).
"use strict";

const SPEED_COLOURS = ["#16a34a", "#f59e0b", "#dc2626", "#7c3aed", "#0891b2"];
const cards = new Map();
window.__snapshots = 0;      // read by the browser test and the latency bench
window.__latencies = [];     // seconds from a report's ts (the publisher's clock) to its drawing

function text(card, field, value) {
  const el = card.querySelector(`[data-field="${field}"]`);
  el.textContent = value === null || value === undefined ? "–" : String(value);
}

function fixed(value) {
  return value === null || value === undefined ? "–" : value.toFixed(2);
}

function routeBox(route, station) {
  const pts = [...route, station];
  const ns = pts.map(p => p[0]), es = pts.map(p => p[1]);
  const minN = Math.min(...ns), maxN = Math.max(...ns), minE = Math.min(...es), maxE = Math.max(...es);
  const span = Math.max(maxN - minN, maxE - minE, 1);
  // North up, east right, 10 % margin.
  return p => [10 + 80 * (p[1] - minE) / span, 90 - 80 * (p[0] - minN) / span];
}

function drawMap(svg, plan, uav) {
  const key = JSON.stringify(plan);
  if (svg.dataset.plan !== key) {
    svg.dataset.plan = key;
    const xy = routeBox(plan.route_ned, plan.station_ned);
    const points = plan.route_ned.map(p => xy(p).join(",")).join(" ");
    const [sx, sy] = xy(plan.station_ned);
    svg.innerHTML = `<polygon points="${points}" fill="none" stroke="#9ca3af" stroke-width="1.5"/>` +
      `<rect x="${sx - 3}" y="${sy - 3}" width="6" height="6" fill="#1f2937"><title>station</title></rect>` +
      `<circle class="position" r="4" cx="-10" cy="-10" stroke="#111" stroke-width="0.8"/>`;
    svg.__xy = xy;
  }
  const dot = svg.querySelector(".position");
  if (uav.position) {
    const [x, y] = svg.__xy(uav.position);
    dot.setAttribute("cx", x);
    dot.setAttribute("cy", y);
  }
  const level = uav.speed_level;
  dot.setAttribute("fill", level === null || level === undefined ? "#ffffff" : SPEED_COLOURS[level % SPEED_COLOURS.length]);
}

function drawCells(el, byCell) {
  const entries = Object.entries(byCell);
  const most = Math.max(1, ...entries.map(([, n]) => n));
  el.innerHTML = entries.map(([cell, n]) =>
    `<div style="height:${Math.round(100 * n / most)}%" title="cell ${cell}: ${n} packets"><span>${n}</span><b>cell ${cell}</b></div>`).join("");
}

function card(id) {
  if (!cards.has(id)) {
    const node = document.getElementById("uav-card").content.firstElementChild.cloneNode(true);
    node.id = `uav-${id}`;
    node.dataset.uav = id;
    node.querySelector(".name").textContent = id;
    const siblings = [...document.getElementById("uavs").children].filter(c => c.dataset.uav > id);
    document.getElementById("uavs").insertBefore(node, siblings[0] || null);
    cards.set(id, node);
  }
  return cards.get(id);
}

function draw(snapshot) {
  const now = Date.now() / 1000;
  const f = snapshot.fleet;
  for (const [key, value] of Object.entries({uavs: f.uavs, online: f.online, packets: f.packets_total,
      slots: f.slots_total, charges: f.charges_total, quarantined: f.quarantined})) {
    document.getElementById(`fleet-${key}`).textContent = value;
  }
  for (const [id, uav] of Object.entries(snapshot.uavs)) {
    const c = card(id);
    if (uav.updated_at !== null && c.dataset.updatedAt !== String(uav.updated_at)) {
      if (c.dataset.updatedAt !== undefined) window.__latencies.push(now - uav.updated_at);
      c.dataset.updatedAt = String(uav.updated_at);
    }
    const status = c.querySelector('[data-field="status"]');
    status.textContent = uav.status || "unknown";
    status.className = `badge ${uav.status || ""}`;
    for (const field of ["mode", "state", "slot", "speed_level", "packets", "charges"]) text(c, field, uav[field]);
    text(c, "energy", uav.energy === null ? null : `${uav.energy} / ${uav.battery_units}`);
    c.querySelector('[data-field="battery"]').value = uav.energy === null ? 0 : uav.energy / uav.battery_units;
    text(c, "realized_gain", fixed(uav.realized_gain));
    text(c, "expected_gain", fixed(uav.expected_gain));
    drawMap(c.querySelector(".map"), snapshot.routes[id], uav);
    drawCells(c.querySelector('[data-field="packets_by_cell"]'), uav.packets_by_cell);
  }
  const speeds = Object.values(snapshot.routes)[0]?.speeds_mps || [];
  document.getElementById("legend").innerHTML = speeds.map((s, i) =>
    `<span class="swatch" style="background:${SPEED_COLOURS[i % SPEED_COLOURS.length]}"></span>${i} (${s} m/s)`).join("");
  window.__snapshots += 1;
}

function connect() {
  const link = document.getElementById("link");
  const source = new EventSource("/api/live");
  source.onopen = () => { link.textContent = "live"; link.className = "badge online"; };
  source.onerror = () => { link.textContent = "reconnecting…"; link.className = "badge offline"; };
  source.onmessage = event => draw(JSON.parse(event.data));
}

connect();
