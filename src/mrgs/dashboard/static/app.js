// mrgs mission dashboard: plain JS, no build step, no external resources.
// Talks to /ws: text frames are JSON ({type: "state"} snapshots and {type: "map"}
// headers), binary frames are PNG tiles (20-byte header: seq, x, y, w, h as u32 BE).
"use strict";

const COLOURS = ["#dc2828", "#1e6ee6", "#14a03c", "#e68c00", "#963cc8", "#00aab4",
  "#c83c8c", "#787814"];
const $ = (id) => document.getElementById(id);
const colourOf = (() => {
  const known = new Map();
  return (id, order) => {
    if (!known.has(id)) known.set(id, COLOURS[(order ?? known.size) % COLOURS.length]);
    return known.get(id);
  };
})();

function fmtBytes(n) {
  if (n === null || n === undefined || !isFinite(n)) return "—";
  const u = ["B", "kB", "MB", "GB"];
  let i = 0;
  while (Math.abs(n) >= 1000 && i < u.length - 1) { n /= 1000; i += 1; }
  return (i === 0 ? n.toFixed(0) : n.toFixed(n < 10 ? 2 : 1)) + " " + u[i];
}
const fmtRate = (n) => fmtBytes(n) + "/s";
function fmtAge(s) {
  if (s === null || s === undefined) return "never";
  if (s < 1) return "now";
  if (s < 60) return s.toFixed(0) + " s ago";
  if (s < 3600) return (s / 60).toFixed(0) + " min ago";
  return (s / 3600).toFixed(1) + " h ago";
}
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}
function svg(tag, attrs) {
  const e = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  return e;
}

// ---------------------------------------------------------------- connection
const app = {
  ws: null, snap: null, snapAt: 0, view: null, pinned: false,
  map: { header: null, image: null, ctx: null, resetSeq: 0, pending: 0,
         zoom: null, userMoved: false, cx: 0, cy: 0, bytes: 0, frames: 0 },
  order: new Map(),
};

function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/ws`);
  ws.binaryType = "arraybuffer";
  app.ws = ws;
  ws.onopen = () => {
    setConn("open", "live");
    if (app.pinned && app.view) sendView(app.view);
  };
  ws.onclose = () => {
    setConn("closed", "disconnected — retrying");
    app.map.header = null;
    setTimeout(connect, 1500);
  };
  ws.onmessage = (ev) => {
    if (typeof ev.data === "string") {
      const msg = JSON.parse(ev.data);
      if (msg.type === "state") onState(msg);
      else if (msg.type === "map") onMapHeader(msg);
    } else {
      onTile(ev.data);
    }
  };
}
function setConn(state, text) { const c = $("conn"); c.dataset.state = state; c.textContent = text; }
function sendView(view) {
  if (app.ws && app.ws.readyState === WebSocket.OPEN) {
    app.ws.send(JSON.stringify({ type: "view", kind: view[0], robot: view[1] }));
  }
}
function chooseView(view) {
  app.view = view; app.pinned = true;
  $("view-select").value = view.join(":");
  app.map.zoom = null; app.map.userMoved = false;
  sendView(view);
  renderTeam();
}

// ---------------------------------------------------------------- map
function onMapHeader(h) {
  const m = app.map;
  if (!app.pinned) app.view = h.view;
  if (h.reset || !m.image || m.image.width !== h.width || m.image.height !== h.height) {
    const c = document.createElement("canvas");
    c.width = h.width; c.height = h.height;
    m.image = c; m.ctx = c.getContext("2d");
    m.ctx.fillStyle = "#cdcdcd"; m.ctx.fillRect(0, 0, h.width, h.height);
    m.resetSeq = h.seq;
    m.pending = 0;  // tiles of older frames still decoding are dropped
    const other = !m.header || m.header.view.join(":") !== h.view.join(":");
    if (other) m.userMoved = false;
    if (!m.userMoved) m.zoom = null;  // refit as the map grows, unless the user zoomed
  }
  m.header = h;
  m.pending += h.tiles;
  m.frames += 1;
  if (h.tiles) m.lastChange = { tiles: h.tiles, total: h.tiles_total, bytes: h.tile_bytes,
    at: new Date() };
  $("view-select").value = h.view.join(":");
  drawMap();
}
async function onTile(buf) {
  const m = app.map;
  const dv = new DataView(buf);
  const seq = dv.getUint32(0), x = dv.getUint32(4), y = dv.getUint32(8);
  if (seq < m.resetSeq || !m.ctx) return;
  const bmp = await createImageBitmap(new Blob([buf.slice(20)], { type: "image/png" }));
  if (seq < m.resetSeq) return;
  m.ctx.drawImage(bmp, x, y);
  bmp.close();
  m.pending = Math.max(0, m.pending - 1);
  scheduleDraw();
}
let drawQueued = false;
function scheduleDraw() {
  if (drawQueued) return;
  drawQueued = true;
  requestAnimationFrame(() => { drawQueued = false; drawMap(); });
}
function fitMap() {
  const m = app.map, cv = $("map-canvas");
  if (!m.image) return;
  m.zoom = Math.min(cv.width / m.image.width, cv.height / m.image.height) * 0.96;
  m.cx = m.image.width / 2; m.cy = m.image.height / 2;
}
function drawMap() {
  const cv = $("map-canvas"), m = app.map, h = m.header;
  const dpr = window.devicePixelRatio || 1;
  const w = Math.round(cv.clientWidth * dpr), hh = Math.round(cv.clientHeight * dpr);
  if (cv.width !== w || cv.height !== hh) { cv.width = w; cv.height = hh; }
  const ctx = cv.getContext("2d");
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#0b0f13"; ctx.fillRect(0, 0, cv.width, cv.height);
  $("map-empty").hidden = !!m.image;
  if (!m.image || !h) return;
  if (m.zoom === null) fitMap();
  const s = m.zoom;
  ctx.setTransform(s, 0, 0, s, cv.width / 2 - m.cx * s, cv.height / 2 - m.cy * s);
  ctx.imageSmoothingEnabled = s < 1;
  ctx.drawImage(m.image, 0, 0);
  ctx.strokeStyle = "#3a4654"; ctx.lineWidth = 1 / s;
  ctx.strokeRect(0, 0, m.image.width, m.image.height);
  // robots: disc + heading, constant size on screen
  const r = 8 * dpr / s;
  const placedLabels = [];
  for (const mk of h.markers) {
    const col = colourOf(mk.id, app.order.get(mk.id));
    const c = Math.cos(mk.heading), sn = -Math.sin(mk.heading);  // image y points down
    const px = mk.px, py = mk.py;
    ctx.beginPath(); ctx.arc(px, py, r, 0, 2 * Math.PI);
    ctx.fillStyle = col; ctx.globalAlpha = 0.35; ctx.fill(); ctx.globalAlpha = 1;
    ctx.lineWidth = 1.5 * dpr / s; ctx.strokeStyle = col; ctx.stroke();
    ctx.beginPath();  // heading arrow
    ctx.moveTo(px + 1.9 * r * c, py + 1.9 * r * sn);
    ctx.lineTo(px - 0.8 * r * c - 0.75 * r * sn, py - 0.8 * r * sn + 0.75 * r * c);
    ctx.lineTo(px - 0.35 * r * c, py - 0.35 * r * sn);
    ctx.lineTo(px - 0.8 * r * c + 0.75 * r * sn, py - 0.8 * r * sn - 0.75 * r * c);
    ctx.closePath();
    ctx.fillStyle = col; ctx.fill();
    ctx.lineWidth = 1 * dpr / s; ctx.strokeStyle = "#000"; ctx.stroke();
    ctx.font = `600 ${12 * dpr / s}px ui-monospace, monospace`;
    let lx = px + 1.6 * r, ly = py - 1.2 * r;
    const lh = 14 * dpr / s;
    while (placedLabels.some(([x, y]) => Math.abs(x - lx) < 4 * lh && Math.abs(y - ly) < lh)) {
      ly -= lh;
    }
    placedLabels.push([lx, ly]);
    if (Math.abs(ly - (py - 1.2 * r)) > 1e-6) {
      ctx.beginPath(); ctx.moveTo(px, py); ctx.lineTo(lx, ly);
      ctx.lineWidth = 1 * dpr / s; ctx.strokeStyle = col; ctx.stroke();
    }
    ctx.lineWidth = 3 * dpr / s; ctx.strokeStyle = "#000";
    ctx.strokeText(mk.id, lx, ly);
    ctx.fillStyle = "#fff"; ctx.fillText(mk.id, lx, ly);
  }
  cv.dataset.drawn = String(m.frames);
  cv.dataset.pending = String(m.pending);
  cv.dataset.view = h.view.join(":");
  cv.dataset.markers = String(h.markers.length);
  const title = h.view[0] === "complete" ? `complete map as seen by ${h.view[1]}`
    : `local map of ${h.view[1]}`;
  const vers = h.versions.map(([r, v]) => `${r}@v${v}`).join(" ");
  const miss = h.source === "complete"
    ? ` · drawn from ${h.view[1]}'s own complete map (local maps of ${h.missing.join(", ")} not held here)`
    : h.missing.length ? ` · not drawn (local map not held): ${h.missing.join(", ")}` : "";
  $("map-info").textContent = `${title} · ${h.width}×${h.height} cells @ ${h.resolution} m · `
    + `${vers || "—"} · last change ${m.lastChange ? `${m.lastChange.tiles}/${m.lastChange.total}`
      + ` tiles, ${fmtBytes(m.lastChange.bytes)} at ${m.lastChange.at.toLocaleTimeString()}` : "—"}`
    + `${miss} · zoom ${(m.zoom * 100 / dpr).toFixed(0)}%`;
}
function setupMapControls() {
  const cv = $("map-canvas");
  let drag = null;
  cv.addEventListener("mousedown", (e) => { drag = { x: e.clientX, y: e.clientY }; });
  window.addEventListener("mouseup", () => { drag = null; });
  window.addEventListener("mousemove", (e) => {
    if (!drag || !app.map.zoom) return;
    const dpr = window.devicePixelRatio || 1;
    app.map.cx -= (e.clientX - drag.x) * dpr / app.map.zoom;
    app.map.cy -= (e.clientY - drag.y) * dpr / app.map.zoom;
    drag = { x: e.clientX, y: e.clientY };
    app.map.userMoved = true;
    scheduleDraw();
  });
  cv.addEventListener("wheel", (e) => {
    e.preventDefault();
    if (!app.map.zoom) return;
    app.map.zoom *= Math.exp(-e.deltaY * 0.0015);
    app.map.userMoved = true;
    scheduleDraw();
  }, { passive: false });
  $("fit-button").addEventListener("click", () => {
    app.map.zoom = null; app.map.userMoved = false; scheduleDraw();
  });
  $("view-select").addEventListener("change", (e) => chooseView(e.target.value.split(":")));
  window.addEventListener("resize", () => {
    if (!app.map.userMoved) app.map.zoom = null;
    scheduleDraw();
  });
}

// ---------------------------------------------------------------- state
function onState(s) {
  app.snap = s; app.snapAt = performance.now();
  s.robots.forEach((r, i) => { if (!app.order.has(r.id)) app.order.set(r.id, i); });
  $("team-name").textContent = s.team || "—";
  $("robot-count").textContent = s.robots.length;
  $("alive-count").textContent = s.robots.filter((r) => r.liveness === "alive").length;
  $("team-rate").textContent = fmtRate(s.robots.reduce((a, r) => a + r.rate_sent, 0));
  renderViews(s); renderTeam(); renderNetwork(s); renderRejected(s);
  renderCompression(s); renderFusion(s); renderRatePlot(s); renderTraffic(s);
}

function renderViews(s) {
  const sel = $("view-select");
  const want = s.views.map((v) => v.join(":"));
  const have = [...sel.options].map((o) => o.value);
  if (want.join("|") !== have.join("|")) {
    const cur = sel.value;
    sel.replaceChildren(...s.views.map(([k, r]) => el("option", {
      value: `${k}:${r}`, text: k === "complete" ? `complete map as seen by ${r}` : `local map of ${r}`,
    })));
    if (want.includes(cur)) sel.value = cur;
  }
}

function renderTeam() {
  const s = app.snap;
  if (!s) return;
  const body = $("team-table").tBodies[0];
  const dt = (performance.now() - app.snapAt) / 1000;
  const seen = new Set();
  for (const r of s.robots) {
    seen.add(r.id);
    let tr = body.querySelector(`tr[data-robot="${CSS.escape(r.id)}"]`);
    if (!tr) {
      tr = el("tr", { "data-robot": r.id });
      for (const f of ["id", "mode", "liveness", "map_version", "last_seen", "bytes_sent",
        "rate_sent", "bytes_received", "rate_received", "placed", "map"]) {
        tr.append(el("td", { "data-field": f, class: ["map_version", "last_seen", "bytes_sent",
          "rate_sent", "bytes_received", "rate_received"].includes(f) ? "num" : "" }));
      }
      const idc = tr.querySelector('[data-field="id"]');
      idc.append(el("span", { class: "dot" }), el("span", { class: "robot-id", text: r.id,
        title: r.id }));
      const mapc = tr.querySelector('[data-field="map"]');
      const b1 = el("button", { class: "linkbtn", type: "button", "data-action": "complete",
        text: "complete" });
      const b2 = el("button", { class: "linkbtn", type: "button", "data-action": "local",
        text: "local" });
      b1.onclick = () => chooseView(["complete", r.id]);
      b2.onclick = () => chooseView(["local", r.id]);
      mapc.append(b1, " ", b2);
      body.append(tr);
    }
    tr.querySelector(".dot").style.background = colourOf(r.id, app.order.get(r.id));
    tr.dataset.liveness = r.liveness;
    const set = (f, v) => { tr.querySelector(`[data-field="${f}"]`).textContent = v; };
    set("mode", r.mode || "—");
    const lv = tr.querySelector('[data-field="liveness"]');
    lv.replaceChildren(el("span", { class: `badge ${r.liveness}`, "data-liveness": r.liveness,
      text: r.liveness }));
    set("map_version", r.map_version ?? "—");
    set("last_seen", fmtAge(r.age === null ? null : r.age + dt));
    set("bytes_sent", fmtBytes(r.bytes_sent));
    tr.querySelector('[data-field="bytes_sent"]').dataset.value = r.bytes_sent;
    set("rate_sent", fmtRate(r.rate_sent));
    set("bytes_received", fmtBytes(r.bytes_received));
    tr.querySelector('[data-field="bytes_received"]').dataset.value = r.bytes_received;
    set("rate_received", fmtRate(r.rate_received));
    set("placed", r.placed.length ? `${r.placed.length}/${r.placed.length + r.unplaced.length}`
      : "—");
    const viewing = app.view && app.view[1] === r.id;
    tr.classList.toggle("selected", !!viewing);
    tr.querySelector('[data-action="local"]').disabled =
      !s.views.some((v) => v[0] === "local" && v[1] === r.id);
    tr.querySelector('[data-action="complete"]').disabled =
      !s.views.some((v) => v[0] === "complete" && v[1] === r.id);
  }
  for (const tr of [...body.rows]) if (!seen.has(tr.dataset.robot)) tr.remove();
}

function renderNetwork(s) {
  const g = $("net-graph");
  const W = 320, H = 240, cx = W / 2, cy = H / 2 + 6, R = Math.min(W, H) / 2 - 42;
  const n = s.robots.length;
  const pos = new Map();
  s.robots.forEach((r, i) => {
    const a = -Math.PI / 2 + (2 * Math.PI * i) / Math.max(1, n);
    pos.set(r.id, [cx + R * Math.cos(a), cy + R * Math.sin(a)]);
  });
  const defs = svg("defs");
  const marker = svg("marker", { id: "arrow", viewBox: "0 0 10 10", refX: "9", refY: "5",
    markerWidth: "9", markerHeight: "9", markerUnits: "userSpaceOnUse",
    orient: "auto-start-reverse" });
  marker.append(svg("path", { d: "M0,0 L10,5 L0,10 z", fill: "#7d8896" }));
  defs.append(marker);
  const kids = [defs];
  const maxRate = Math.max(1, ...s.links.map((l) => l.rate));
  for (const l of s.links) {
    const a = pos.get(l.src), b = pos.get(l.dst);
    if (!a || !b) continue;
    const dx = b[0] - a[0], dy = b[1] - a[1], len = Math.hypot(dx, dy) || 1;
    const ox = -dy / len * 5, oy = dx / len * 5;  // offset so a<->b show as two lines
    const sx = a[0] + dx / len * 16 + ox, sy = a[1] + dy / len * 16 + oy;
    const ex = b[0] - dx / len * 18 + ox, ey = b[1] - dy / len * 18 + oy;
    const width = 1 + 4 * Math.sqrt(l.rate / maxRate);
    kids.push(svg("line", { x1: sx, y1: sy, x2: ex, y2: ey, "stroke-width": width,
      stroke: l.heard ? colourOf(l.src, app.order.get(l.src)) : "#3b4450",
      "stroke-dasharray": l.heard ? "" : "4 3", "marker-end": "url(#arrow)",
      "stroke-opacity": l.heard ? 0.85 : 0.6, "data-link": `${l.src}>${l.dst}`,
      "data-heard": l.heard ? "1" : "0" }));
  }
  for (const r of s.robots) {
    const [x, y] = pos.get(r.id);
    const grp = svg("g", { "data-node": r.id, "data-liveness": r.liveness });
    grp.append(svg("circle", { cx: x, cy: y, r: 14,
      fill: r.liveness === "lost" ? "#2a1515" : "#1e252e",
      stroke: r.liveness === "lost" ? "#ff5d5d" : colourOf(r.id, app.order.get(r.id)),
      "stroke-width": 2.5, "stroke-dasharray": r.liveness === "lost" ? "3 2" : "" }));
    const below = y > cy;  // labels outside the ring, away from the edges
    const t = svg("text", { x, y: below ? y + 27 : y - 20, "text-anchor": "middle" });
    t.textContent = r.id.length <= 3 ? "" : r.id.length > 14 ? "…" + r.id.slice(-13) : r.id;
    const t2 = svg("text", { x, y: below ? y + 39 : y + 4, "text-anchor": "middle",
      class: "edge-label" });
    t2.textContent = below ? fmtRate(r.rate_sent) : "";
    const t3 = svg("text", { x: x + 18, y: y + 4, "text-anchor": "start", class: "edge-label" });
    t3.textContent = below ? "" : fmtRate(r.rate_sent);
    const t4 = svg("text", { x, y: y + 4, "text-anchor": "middle" });
    t4.textContent = r.id.length <= 3 ? r.id : String((app.order.get(r.id) ?? 0) + 1);
    grp.append(t, t2, t3, t4);
    kids.push(grp);
  }
  g.replaceChildren(...kids);
  const body = $("links-table").tBodies[0];
  body.replaceChildren(...s.links.map((l) => el("tr", { "data-link": `${l.src}>${l.dst}` },
    el("td", { text: `${l.src} → ${l.dst}`, class: l.heard ? "" : "muted" }),
    el("td", { class: "num", text: fmtBytes(l.bytes), "data-value": l.bytes }),
    el("td", { class: "num", text: fmtRate(l.rate) }))));
}

function renderRejected(s) {
  const ul = $("rejected");
  const perRobot = s.robots.filter((r) => Object.keys(r.rejected).length);
  if (!perRobot.length) { ul.replaceChildren(el("li", { class: "muted", text: "none" })); return; }
  const items = [];
  for (const [reason, n] of Object.entries(s.rejected).sort((a, b) => b[1] - a[1])) {
    const who = perRobot.filter((r) => r.rejected[reason]).map((r) => `${r.id}:${r.rejected[reason]}`);
    items.push(el("li", { "data-reason": reason }, el("span", { text: `${reason} ` },
      el("span", { class: "muted", text: who.join(" ") })), el("b", { text: String(n) })));
  }
  ul.replaceChildren(...items);
}

// bytes sent per channel (map, pose, status, digest, repair, other) and the team's total
function renderTraffic(s) {
  const t = s.traffic;
  if (!t) return;
  const cols = ["robot", ...t.channels, "total", "framing"];
  $("traffic-table").tHead.replaceChildren(el("tr", {}, ...cols.map((c) => el("th", { text: c }))));
  const row = (id, by, total, framing) => el("tr", { "data-robot": id },
    el("td", { text: id }),
    ...t.channels.map((c) => el("td", { class: "num", "data-channel": c, "data-value": by[c],
      text: fmtBytes(by[c]) })),
    el("td", { class: "num", text: fmtBytes(total) }),
    el("td", { class: "num", text: framing === null ? "" : fmtBytes(framing) }));
  const rows = t.robots.map((r) => row(r.id, r.by_channel, r.total, r.framing));
  rows.push(row("team", t.team.by_channel, t.team.total, null));
  $("traffic-table").tBodies[0].replaceChildren(...rows);
  const ratio = t.team.seed_over_sent;
  $("traffic-total").textContent = ratio ? `all channels ${ratio.toFixed(1)}× below the seed's maps (crop + LZ4)`
    : "bytes sent per channel";
}

function renderCompression(s) {
  const c = s.compression;
  $("comp-raw").textContent = fmtBytes(c.raw);
  $("comp-seed").textContent = fmtBytes(c.seed);
  $("comp-sent").textContent = fmtBytes(c.sent);
  $("comp-seed-ratio").textContent = c.seed ? `${(c.raw / c.seed).toFixed(1)}×` : "";
  $("comp-sent-ratio").textContent = c.sent ? `${(c.raw / c.sent).toFixed(1)}×` : "";
  const max = Math.max(1, ...s.robots.map((r) => r.compression ? r.compression.raw : 0));
  const rows = [];
  for (const r of s.robots) {
    if (!r.compression) continue;
    for (const [k, col] of [["raw", "#5b6673"], ["seed", "#f0b43c"], ["sent", "#4aa3ff"]]) {
      const v = r.compression[k];
      const fill = el("div", { class: "fill" });
      fill.style.width = `${(100 * v / max).toFixed(2)}%`; fill.style.background = col;
      rows.push(el("div", { class: "bar", "data-robot": r.id, "data-kind": k },
        el("span", { text: k === "raw" ? r.id : "", class: "robot-id" }),
        el("div", { class: "track" }, fill), el("span", { class: "v", text: `${k} ${fmtBytes(v)}` })));
    }
  }
  $("comp-bars").replaceChildren(...rows);
  // team totals over time: at every sample time, the sum of each robot's latest value
  const series = { raw: [], seed: [], sent: [] };
  for (const k of Object.keys(series)) {
    const per = Object.values(s.plots).map((p) => p[k]).filter((p) => p.length);
    const times = [...new Set(per.flatMap((p) => p.map((q) => q[0])))].sort((a, b) => a - b);
    const idx = per.map(() => -1);
    series[k] = times.map((t) => {
      let sum = 0;
      per.forEach((p, i) => {
        while (idx[i] + 1 < p.length && p[idx[i] + 1][0] <= t) idx[i] += 1;
        if (idx[i] >= 0) sum += p[idx[i]][1];
      });
      return [t, sum];
    });
  }
  plot($("compression-plot"), [
    { name: "raw", colour: "#8a96a3", pts: series.raw },
    { name: "seed", colour: "#f0b43c", pts: series.seed },
    { name: "sent", colour: "#4aa3ff", pts: series.sent },
  ], { log: true, unit: "" });
}

function renderRatePlot(s) {
  plot($("rate-plot"), s.robots.map((r) => ({
    name: r.id, colour: colourOf(r.id, app.order.get(r.id)),
    pts: (s.plots[r.id] || { sent_rate: [] }).sent_rate,
  })), { log: false, unit: "/s" });
}

function plot(cv, lines, opt) {
  const dpr = window.devicePixelRatio || 1;
  const W = Math.round(cv.clientWidth * dpr), H = Math.round(cv.clientHeight * dpr);
  if (cv.width !== W || cv.height !== H) { cv.width = W; cv.height = H; }
  const ctx = cv.getContext("2d");
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.clearRect(0, 0, W, H);
  const all = lines.flatMap((l) => l.pts);
  if (all.length < 2) {
    ctx.fillStyle = "#7d8896"; ctx.font = `${11 * dpr}px sans-serif`;
    ctx.fillText("collecting samples…", 10 * dpr, 20 * dpr);
    return;
  }
  const padL = 56 * dpr, padR = 70 * dpr, padT = 8 * dpr, padB = 18 * dpr;
  const t0 = Math.min(...all.map((p) => p[0])), t1 = Math.max(...all.map((p) => p[0]));
  const f = opt.log ? (v) => Math.log10(Math.max(1, v)) : (v) => v;
  const vmax = Math.max(opt.log ? 10 : 1, ...all.map((p) => p[1]));
  const vmin = opt.log ? Math.max(1, Math.min(...all.filter((p) => p[1] > 0).map((p) => p[1]))) : 0;
  const lo = f(vmin), hi = f(vmax) * (opt.log ? 1 : 1.08) || 1;
  const X = (t) => padL + (W - padL - padR) * (t1 > t0 ? (t - t0) / (t1 - t0) : 1);
  const Y = (v) => padT + (H - padT - padB) * (1 - (f(v) - lo) / ((hi - lo) || 1));
  ctx.strokeStyle = "#2a333e"; ctx.lineWidth = 1;
  ctx.fillStyle = "#7d8896"; ctx.font = `${10 * dpr}px ui-monospace, monospace`;
  for (let i = 0; i <= 3; i += 1) {
    const v = opt.log ? 10 ** (lo + (hi - lo) * i / 3) : vmax * 1.08 * i / 3;
    const y = Y(v);
    ctx.beginPath(); ctx.moveTo(padL, y); ctx.lineTo(W - padR, y); ctx.stroke();
    ctx.fillText(fmtBytes(v) + opt.unit, 4 * dpr, y + 3 * dpr);
  }
  ctx.fillText(`${(t1 - t0).toFixed(0)} s`, W - padR - 30 * dpr, H - 4 * dpr);
  lines.forEach((l, i) => {
    if (!l.pts.length) return;
    ctx.strokeStyle = l.colour; ctx.lineWidth = 1.6 * dpr;
    ctx.beginPath();
    l.pts.forEach(([t, v], j) => { if (j) ctx.lineTo(X(t), Y(v)); else ctx.moveTo(X(t), Y(v)); });
    ctx.stroke();
    ctx.fillStyle = l.colour;
    ctx.fillText(l.name, W - padR + 6 * dpr, padT + (12 + 12 * i) * dpr);
  });
  cv.dataset.points = String(all.length);
}

function renderFusion(s) {
  const acc = s.fusion.filter((f) => f.accepted).length;
  $("fusion-count").textContent =
    `${s.fusion.length} decisions · ${acc} accepted · ${s.fusion.length - acc} rejected`;
  const body = $("fusion-table").tBodies[0];
  body.replaceChildren(...s.fusion.slice(0, 100).map((f) => el("tr",
    { "data-accepted": f.accepted ? "1" : "0", "data-robot": f.robot },
    el("td", { class: "num", text: f.time ? new Date(f.time * 1000).toLocaleTimeString() : "—" }),
    el("td", { class: "robot-id", text: f.robot }),
    el("td", { text: `${f.left.join("+")} ⟷ ${f.right.join("+")}` }),
    el("td", { class: "num", text: f.acceptance.toFixed(3) }),
    el("td", { class: "num", text: (100 * f.overlap).toFixed(1) + " %" }),
    el("td", {}, el("span", { class: `badge ${f.accepted ? "accepted" : "rejected"}`,
      text: f.accepted ? "accepted" : "rejected" })),
    el("td", { class: f.reason ? "" : "muted", text: f.reason ? `${f.source}: ${f.reason}` : f.source }))));
}

setupMapControls();
connect();
setInterval(() => { renderTeam(); }, 1000);
