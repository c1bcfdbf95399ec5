// recompose viewfinder: the camera's preview, frames to the server, the coach's hints drawn back.
// No framework, no CDN. The messages are described in docs/schema.md ("The viewfinder's WebSocket").
"use strict";

const SEND_SIDE = 640;            // frames are sent with their long side at about this many pixels
const JPEG_QUALITY = 0.8;
const PHOTO_QUALITY = 0.92;
const KIND_FRAME = 0x46, KIND_PHOTO = 0x50;  // "F", "P": the first byte of a binary message
const STALL_MS = 5000;            // an answer this late is given up, and the next frame sent
const SPEAK_GAP_MS = 1500;        // spoken advice at most this often (the latest waits)
// the colours of adapters/draw.py (there BGR)
const GUIDE = "rgb(255,215,0)", GOOD = "rgb(40,215,90)", TILTED = "rgb(255,90,30)";
const WHITE = "rgb(255,255,255)", DIM = "rgb(200,200,200)", DARK = "rgb(0,0,0)";
const LEVEL_OK_DEG = 1.0, ZOOM_CUE = 1.05, PAN_CUE = 0.01;
const GRID_ALPHA = 0.45, TARGET_GRID_ALPHA = 0.25, SHADE = 0.7;

const $ = (id) => document.getElementById(id);
const video = $("preview"), canvas = $("overlay"), ctx = canvas.getContext("2d");
const grab = document.createElement("canvas"), gctx = grab.getContext("2d");
const token = new URLSearchParams(location.search).get("token");

// what the page knows; window.viewfinder exposes it (for tests and for a look in the console)
const vf = {
  ws: null, facing: "environment", stream: null, seq: 0, inFlight: null, paused: false, photoOpen: false,
  last: null, shown: null, log: [], rtts: [], drawn: 0, sent: 0, errors: [], spoken: [], vibrations: 0,
  speak: false, buzz: true, lastAdvice: null, lastState: null, speakTimer: null, lastSpoke: 0,
  photo: null, closed: null,
  pause() { this.paused = true; },
  resume() { this.paused = false; if (this.last) draw(this.last); },
  stats() { return rttStats(); },
};
window.viewfinder = vf;

// ---------------------------------------------------------------------------------
// the camera
// ---------------------------------------------------------------------------------
async function openCamera() {
  if (!window.isSecureContext || !navigator.mediaDevices || !navigator.mediaDevices.getUserMedia) {
    status("This browser opens the camera only on https or on localhost. Start the server with " +
           "`recompose serve --self-signed` and open the https address it prints.");
    return;
  }
  if (vf.stream) vf.stream.getTracks().forEach((t) => t.stop());
  try {
    vf.stream = await navigator.mediaDevices.getUserMedia({
      audio: false, video: { facingMode: { ideal: vf.facing }, width: { ideal: 1280 }, height: { ideal: 720 } } });
  } catch (e) {
    const why = e.name === "NotAllowedError" ? "the camera was not allowed: allow it in the browser's settings"
      : e.name === "NotFoundError" ? "no camera was found" : `the camera could not be opened (${e.name}: ${e.message})`;
    status(why);
    return;
  }
  video.srcObject = vf.stream;
  status("");
  if (vf.ws && vf.ws.readyState === WebSocket.OPEN) vf.ws.send(JSON.stringify({ type: "reset" }));
}

function status(text) { $("status").textContent = text; }

// ---------------------------------------------------------------------------------
// the connection
// ---------------------------------------------------------------------------------
function connect() {
  const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws` +
    (token ? `?token=${encodeURIComponent(token)}` : "");
  const ws = new WebSocket(url);
  ws.binaryType = "arraybuffer";
  vf.ws = ws;
  ws.onopen = () => { vf.closed = null; vf.inFlight = null; if (!vf.busy) status(""); next(); };
  ws.onmessage = (ev) => (typeof ev.data === "string" ? onText(JSON.parse(ev.data)) : onBinary(ev.data));
  ws.onclose = (ev) => {
    vf.closed = { code: ev.code, reason: ev.reason };
    vf.inFlight = null;
    if (!vf.busy) status(`The connection to the server closed (${ev.code}${ev.reason ? ": " + ev.reason : ""}); ` +
                         "trying again.");
    setTimeout(connect, vf.busy ? 5000 : 2000);
  };
}

function onText(msg) {
  if (msg.type === "hints") onHints(msg);
  else if (msg.type === "photo") { if (vf.photo && vf.photo.id === msg.id) vf.photo.meta = msg; }
  else if (msg.type === "error") onError(msg);
}

function onError(msg) {
  vf.errors.push(msg);
  if (msg.code === "busy") { vf.busy = true; status(msg.message); return; }
  if (vf.photo && msg.id === vf.photo.id) { $("photo-info").textContent = `not recomposed: ${msg.message}`; }
  status(msg.message);
  setTimeout(() => { if ($("status").textContent === msg.message) status(""); }, 3000);
  if (vf.inFlight && (msg.id === vf.inFlight.id || msg.id === null)) { vf.inFlight = null; next(); }
}

function onHints(msg) {
  const sent = vf.inFlight;
  if (!sent || msg.id !== sent.id) return;  // an answer given up on
  vf.busy = false;
  vf.last = msg;
  if (!vf.paused) draw(msg);
  const rtt = performance.now() - sent.t0;  // encoding, the WebSocket, the engine and the drawing
  vf.rtts.push(rtt);
  if (vf.rtts.length > 300) vf.rtts.shift();
  const hint = msg.frame.hint;
  vf.log.push({ id: msg.id, t: performance.now(), rtt, state: hint.state, text: hint.text, reset: msg.frame.reset,
                target: hint.target, width: msg.width, height: msg.height, server_ms: msg.server_ms });
  if (vf.log.length > 2000) vf.log.shift();
  $("hint").textContent = hint.text || (hint.state === "no subject" ? "no subject" : "");
  const s = rttStats();
  $("rtt").textContent = `${Math.round(rtt)} ms round trip (median ${Math.round(s.p50)}), ${s.fps.toFixed(1)} fps`;
  advise(hint);
  vf.inFlight = null;
  next();
}

function rttStats() {
  const v = vf.rtts.slice().sort((a, b) => a - b);
  const q = (p) => (v.length ? v[Math.min(v.length - 1, Math.floor(p * v.length))] : NaN);
  const recent = vf.log.slice(-30);
  const span = recent.length > 1 ? (recent[recent.length - 1].t - recent[0].t) / 1000 : 0;
  return { p50: q(0.5), p95: q(0.95), n: v.length, fps: span > 0 ? (recent.length - 1) / span : 0 };
}

// the newest frame wins: the next frame goes only when the answer to the last is back
function next() { requestAnimationFrame(sendFrame); }

async function sendFrame() {
  const ws = vf.ws;
  if (!ws || ws.readyState !== WebSocket.OPEN || vf.inFlight || vf.photoOpen) return;
  if (!video.videoWidth || video.readyState < 2) { setTimeout(next, 100); return; }
  const t0 = performance.now();
  const k = Math.min(1, SEND_SIDE / Math.max(video.videoWidth, video.videoHeight));
  grab.width = Math.round(video.videoWidth * k);
  grab.height = Math.round(video.videoHeight * k);
  const id = (vf.seq = (vf.seq + 1) >>> 0);
  vf.inFlight = { id, t0 };
  gctx.drawImage(video, 0, 0, grab.width, grab.height);
  const blob = await new Promise((done) => grab.toBlob(done, "image/jpeg", JPEG_QUALITY));
  if (vf.inFlight && vf.inFlight.id === id && ws.readyState === WebSocket.OPEN) {
    ws.send(withHeader(KIND_FRAME, id, blob));
    vf.sent++;
  }
  setTimeout(() => { if (vf.inFlight && vf.inFlight.id === id) { vf.inFlight = null; next(); } }, STALL_MS);
}

function withHeader(kind, id, blob) {
  const head = new DataView(new ArrayBuffer(5));
  head.setUint8(0, kind);
  head.setUint32(1, id);
  return new Blob([head.buffer, blob]);
}

// ---------------------------------------------------------------------------------
// spoken hints and vibration
// ---------------------------------------------------------------------------------
function advise(hint) {
  // the advice, not its numbers: "zoom out 1.3x" then "1.4x" is the same advice
  const advice = hint.state === "adjust" ? hint.text.replace(/[\d.]+\s*x|\d+°/g, "").replace(/\s+/g, " ").trim()
    : hint.state;
  if (advice !== vf.lastAdvice) {
    vf.lastAdvice = advice;
    if (vf.speak && hint.text) saySoon(hint.text);
  }
  if (hint.state === "good" && vf.lastState !== null && vf.lastState !== "good" && vf.buzz) {
    vf.vibrations++;
    if (navigator.vibrate) navigator.vibrate(120);
  }
  vf.lastState = hint.state;
}

function saySoon(text) {
  clearTimeout(vf.speakTimer);
  const wait = Math.max(0, vf.lastSpoke + SPEAK_GAP_MS - performance.now());
  vf.speakTimer = setTimeout(() => say(text), wait);
}

function say(text) {
  vf.lastSpoke = performance.now();
  vf.spoken.push(text);
  if (!window.speechSynthesis) return;
  speechSynthesis.cancel();  // stale advice is not finished
  speechSynthesis.speak(new SpeechSynthesisUtterance(text));
}

// ---------------------------------------------------------------------------------
// the overlay: what adapters/draw.py draws over video frames, on a canvas
// ---------------------------------------------------------------------------------
function layout(msg) {
  const dpr = window.devicePixelRatio || 1;
  const cw = canvas.clientWidth, ch = canvas.clientHeight;
  if (canvas.width !== Math.round(cw * dpr) || canvas.height !== Math.round(ch * dpr)) {
    canvas.width = Math.round(cw * dpr);
    canvas.height = Math.round(ch * dpr);
  }
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  const vw = video.videoWidth || msg.width, vh = video.videoHeight || msg.height;
  const s = Math.min(cw / vw, ch / vh);  // object-fit: contain
  const dw = vw * s, dh = vh * s;
  const L = { ox: (cw - dw) / 2, oy: (ch - dh) / 2, W: dw, H: dh, kx: dw / msg.width, ky: dh / msg.height };
  const side = Math.min(dw, dh);
  L.t = Math.max(1.5, side / 300);
  L.font = Math.max(12, side / 26);
  return L;
}

function draw(msg) {
  const L = layout(msg);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.save();
  ctx.translate(L.ox, L.oy);
  const hint = msg.frame.hint;
  const quiet = hint.state === "no subject", good = hint.state === "good";
  const box = quiet || good ? null : targetBox(hint.target, L);
  if (box) shadeOutside(box, L);
  blendLines(thirds(0, 0, L.W, L.H), WHITE, Math.max(1, L.t / 2), GRID_ALPHA);
  let vis = null;
  if (box) {
    blendLines(thirds(...box), WHITE, 1, TARGET_GRID_ALPHA);
    vis = drawTarget(box, L);
  }
  const pan = quiet || good ? null : panPx(hint.pan, L);
  if (Number.isFinite(hint.tilt_deg)) drawLevel(hint.tilt_deg, L, pan ? ringRadius(L) + 2 * L.t : 0);
  if (!quiet && !good && vis && hint.zoom > 0 && Math.max(hint.zoom, 1 / hint.zoom) >= ZOOM_CUE) {
    drawZoomCue(vis, hint.zoom, L);
  }
  if (pan) drawPanArrow(pan, L);
  if (good) drawGood(L);
  const margin = Math.max(4, 0.025 * Math.min(L.W, L.H)) + (good ? 2 * L.t : 0);
  if (quiet) {
    text("no subject", margin, margin + 0.8 * L.font, DIM, 0.8 * L.font, { align: "left" });
  } else {
    if (hint.text) drawHintText(hint.text, L, margin);
    if (Number.isFinite(hint.score)) {
      text(String(Math.round(hint.score)), L.W - margin, margin + 0.8 * L.font, good ? GOOD : WHITE, 0.8 * L.font,
           { align: "right", box: true });
    }
  }
  ctx.restore();
  vf.shown = msg;
  vf.drawn++;
}

function targetBox(t, L) {
  if (!t || ![t.x, t.y, t.w, t.h].every(Number.isFinite) || t.w <= 0 || t.h <= 0) return null;
  return [t.x * L.kx, t.y * L.ky, (t.x + t.w) * L.kx, (t.y + t.h) * L.ky];
}

function thirds(x0, y0, x1, y1) {
  const w = x1 - x0, h = y1 - y0, segs = [];
  for (const f of [1 / 3, 2 / 3]) {
    segs.push([[x0 + f * w, y0], [x0 + f * w, y1]]);
    segs.push([[x0, y0 + f * h], [x1, y0 + f * h]]);
  }
  return segs;
}

function blendLines(segs, color, width, alpha) {
  ctx.save();
  ctx.globalAlpha = alpha;
  ctx.strokeStyle = color;
  ctx.lineWidth = width;
  ctx.beginPath();
  for (const [p, q] of segs) { ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); }
  ctx.stroke();
  ctx.restore();
}

function line(p, q, color, width, dash) {
  ctx.save();
  ctx.lineCap = "butt";
  ctx.setLineDash(dash ? [dash, dash] : []);
  for (const [c, extra] of [[DARK, 2], [color, 0]]) {  // a dark shadow under it: it reads on sky and shadow
    ctx.strokeStyle = c;
    ctx.lineWidth = width + extra;
    ctx.beginPath();
    ctx.moveTo(p[0], p[1]);
    ctx.lineTo(q[0], q[1]);
    ctx.stroke();
  }
  ctx.restore();
}

function shadeOutside(box, L) {
  const [x0, y0, x1, y1] = box.map((v, i) => Math.min(Math.max(v, 0), i % 2 ? L.H : L.W));
  ctx.save();
  ctx.fillStyle = `rgba(0,0,0,${1 - SHADE})`;
  ctx.fillRect(0, 0, L.W, y0);
  ctx.fillRect(0, y1, L.W, L.H - y1);
  ctx.fillRect(0, y0, x0, y1 - y0);
  ctx.fillRect(x1, y0, L.W - x1, y1 - y0);
  ctx.restore();
}

function drawTarget(box, L) {
  // the target's visible part; a side beyond the frame is dashed along the frame's edge, an arrowhead out
  const { W, H, t } = L;
  const [x0, y0, x1, y1] = box;
  const out = { left: x0 < 0, top: y0 < 0, right: x1 > W, bottom: y1 > H };
  const clamp = (v, hi) => Math.min(Math.max(v, 0), hi);
  const vx0 = clamp(out.left ? t : x0, W), vy0 = clamp(out.top ? t : y0, H);
  const vx1 = clamp(out.right ? W - t : x1, W), vy1 = clamp(out.bottom ? H - t : y1, H);
  const visible = x1 > 0 && x0 < W && y1 > 0 && y0 < H;
  const dash = 6 * t + 4;
  if (visible) {
    line([vx0, vy0], [vx1, vy0], GUIDE, t, out.top && dash);
    line([vx0, vy1], [vx1, vy1], GUIDE, t, out.bottom && dash);
    line([vx0, vy0], [vx0, vy1], GUIDE, t, out.left && dash);
    line([vx1, vy0], [vx1, vy1], GUIDE, t, out.right && dash);
  }
  const a = 5 * t + 5, my = (vy0 + vy1) / 2, mx = (vx0 + vx1) / 2;
  const heads = [];
  if (out.left) heads.push([[0, my], [a, my - a], [a, my + a]]);
  if (out.right) heads.push([[W, my], [W - a, my - a], [W - a, my + a]]);
  if (out.top) heads.push([[mx, 0], [mx - a, a], [mx + a, a]]);
  if (out.bottom) heads.push([[mx, H], [mx - a, H - a], [mx + a, H - a]]);
  for (const tri of heads) {
    ctx.beginPath();
    tri.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
    ctx.closePath();
    ctx.lineWidth = 2; ctx.strokeStyle = DARK; ctx.stroke();
    ctx.fillStyle = GUIDE; ctx.fill();
  }
  return visible ? [vx0, vy0, vx1, vy1] : null;
}

function drawZoomCue(vis, zoom, L) {
  // diagonal ticks at the target's corners: pointing in to zoom in, out to zoom out
  const [vx0, vy0, vx1, vy1] = vis;
  const s = Math.min(L.W, L.H), side = Math.min(vx1 - vx0, vy1 - vy0);
  const gap = Math.max(2, 0.08 * side), size = Math.max(3, Math.min(0.035 * s, 0.15 * side));
  const cx = (vx0 + vx1) / 2, cy = (vy0 + vy1) / 2;
  for (const [px, py] of [[vx0, vy0], [vx1, vy0], [vx0, vy1], [vx1, vy1]]) {
    const ux = Math.sign(cx - px), uy = Math.sign(cy - py);
    const near = [px + ux * gap, py + uy * gap], far = [px + ux * (gap + size), py + uy * (gap + size)];
    const [p, q] = zoom > 1 ? [near, far] : [far, near];
    arrow(p, q, GUIDE, L.t, 0.45 * Math.hypot(q[0] - p[0], q[1] - p[1]));
  }
}

function arrow(p, q, color, width, head) {
  const ang = Math.atan2(q[1] - p[1], q[0] - p[0]);
  const wing = (s) => [q[0] - head * Math.cos(ang + s * Math.PI / 4), q[1] - head * Math.sin(ang + s * Math.PI / 4)];
  for (const [c, extra] of [[DARK, 2], [color, 0]]) {
    ctx.strokeStyle = c;
    ctx.lineWidth = width + extra;
    ctx.lineCap = "round";
    ctx.beginPath();
    ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]);
    const [a, b] = [wing(1), wing(-1)];
    ctx.moveTo(a[0], a[1]); ctx.lineTo(q[0], q[1]); ctx.lineTo(b[0], b[1]);
    ctx.stroke();
  }
}

function drawLevel(tilt, L, hole) {
  // a bar through the centre at the horizon's angle between two fixed level ticks; green within 1 degree
  const { W, H, t } = L;
  const cx = W / 2, cy = H / 2, half = 0.11 * W, gap = 0.015 * W + t, stub = 0.05 * W;
  const color = Math.abs(tilt) < LEVEL_OK_DEG ? GOOD : TILTED;
  for (const sg of [-1, 1]) line([cx + sg * (half + gap), cy], [cx + sg * (half + gap + stub), cy], WHITE, t);
  const a = tilt * Math.PI / 180, ux = Math.cos(a), uy = Math.sin(a);  // y down: positive lowers the right end
  if (hole > 0) {
    for (const sg of [-1, 1]) {
      line([cx + sg * hole * ux, cy + sg * hole * uy], [cx + sg * half * ux, cy + sg * half * uy], color, t + 1);
    }
  } else {
    line([cx - half * ux, cy - half * uy], [cx + half * ux, cy + half * uy], color, t + 1);
  }
  const size = 0.8 * L.font;
  text(`${Math.abs(tilt).toFixed(1)}°`, cx + half + 2 * gap + stub, cy + size / 2.6, color, size, { align: "left" });
}

function ringRadius(L) { return 3 * L.t + 2; }

function panPx(pan, L) {
  if (!pan || !pan.every(Number.isFinite)) return null;
  const dx = pan[0] * L.W, dy = pan[1] * L.H;
  return Math.hypot(dx, dy) <= PAN_CUE * L.W ? null : [dx, dy];
}

function drawPanArrow([dx, dy], L) {
  const cx = L.W / 2, cy = L.H / 2, r = ringRadius(L), n = Math.hypot(dx, dy);
  for (const [c, w] of [[DARK, L.t + 4], [GUIDE, L.t + 2]]) {
    ctx.strokeStyle = c;
    ctx.lineWidth = w - L.t;
    ctx.beginPath();
    ctx.arc(cx, cy, r, 0, 2 * Math.PI);
    ctx.stroke();
  }
  if (n > r) {
    const p = [cx + dx / n * r, cy + dy / n * r], q = [cx + dx, cy + dy];
    arrow(p, q, GUIDE, L.t + 2, Math.min(0.6 * (n - r), 5 * L.t + 6));
  }
}

function drawGood(L) {
  // a green border round the frame and a "looks good" badge at the top
  const { W, t } = L;
  const b = Math.max(2, 2 * t);
  ctx.save();
  ctx.strokeStyle = GOOD;
  ctx.lineWidth = b;
  ctx.strokeRect(b / 2, b / 2, W - b, L.H - b);
  const size = L.font, label = "looks good";
  ctx.font = `600 ${size}px system-ui, sans-serif`;
  const tw = ctx.measureText(label).width, pad = 0.45 * size, mark = size;
  const bw = tw + mark + 2 * pad, bh = size + 2 * pad;
  const x0 = (W - bw) / 2, y0 = b + 0.5 * size;
  ctx.fillStyle = GOOD;
  ctx.fillRect(x0, y0, bw, bh);
  ctx.strokeStyle = DARK;
  ctx.lineWidth = Math.max(2, size / 8);
  ctx.beginPath();  // a tick mark, then the words, dark on the green
  ctx.moveTo(x0 + pad, y0 + pad + 0.55 * size);
  ctx.lineTo(x0 + pad + 0.35 * size, y0 + pad + 0.95 * size);
  ctx.lineTo(x0 + pad + 0.8 * size, y0 + pad + 0.1 * size);
  ctx.stroke();
  ctx.fillStyle = DARK;
  ctx.textBaseline = "alphabetic";
  ctx.fillText(label, x0 + pad + mark, y0 + pad + 0.85 * size);
  ctx.restore();
}

function drawHintText(words, L, margin) {
  let size = L.font;
  ctx.font = `${size}px system-ui, sans-serif`;
  const tw = ctx.measureText(words).width;
  if (tw > 0.92 * L.W) size = Math.max(10, size * 0.92 * L.W / tw);  // a long hint shrinks to fit
  // above the arrowhead a target beyond the bottom edge puts there, and above the buttons
  const controls = $("controls").getBoundingClientRect().top - canvas.getBoundingClientRect().top;
  const hidden = Math.max(0, L.oy + L.H - controls);
  const bottom = Math.max(margin, 5 * L.t + 7, hidden + 0.4 * size) + 0.3 * size;
  text(words, L.W / 2, L.H - bottom, WHITE, size, { align: "center", box: true });
}

function text(words, x, y, color, size, { align = "left", box = false } = {}) {
  // words with a dark halo, on a dark translucent box when `box`; (x, y) on the baseline
  ctx.save();
  ctx.font = `${size}px system-ui, sans-serif`;
  ctx.textAlign = align;
  ctx.textBaseline = "alphabetic";
  if (box) {
    const w = ctx.measureText(words).width, pad = 0.35 * size;
    const left = align === "center" ? x - w / 2 : align === "right" ? x - w : x;
    ctx.fillStyle = "rgba(0,0,0,0.55)";
    ctx.fillRect(left - pad, y - size - pad / 2, w + 2 * pad, 1.3 * size + pad);
  }
  ctx.lineJoin = "round";
  ctx.lineWidth = Math.max(2, size / 6);
  ctx.strokeStyle = "rgba(0,0,0,0.85)";
  ctx.strokeText(words, x, y);
  ctx.fillStyle = color;
  ctx.fillText(words, x, y);
  ctx.restore();
}

// ---------------------------------------------------------------------------------
// photo mode: a still, recomposed by the whole chain, beside the original
// ---------------------------------------------------------------------------------
async function takePhoto() {
  const ws = vf.ws;
  if (!ws || ws.readyState !== WebSocket.OPEN || !video.videoWidth) { status("no camera or no server yet"); return; }
  const still = document.createElement("canvas");
  still.width = video.videoWidth;
  still.height = video.videoHeight;
  still.getContext("2d").drawImage(video, 0, 0);
  const blob = await new Promise((done) => still.toBlob(done, "image/jpeg", PHOTO_QUALITY));
  const id = (vf.seq = (vf.seq + 1) >>> 0);
  if (vf.photo) { URL.revokeObjectURL(vf.photo.original); if (vf.photo.result) URL.revokeObjectURL(vf.photo.result); }
  vf.photo = { id, t0: performance.now(), original: URL.createObjectURL(blob), width: still.width,
               height: still.height, meta: null, result: null };
  $("photo-original").src = vf.photo.original;
  $("photo-result").removeAttribute("src");
  $("photo-info").textContent = `${still.width}×${still.height}: recomposing…`;
  $("photo").hidden = false;
  vf.photoOpen = true;
  ws.send(withHeader(KIND_PHOTO, id, blob));
}

function onBinary(buf) {
  const view = new DataView(buf);
  if (buf.byteLength < 5 || view.getUint8(0) !== KIND_PHOTO) return;
  const id = view.getUint32(1);
  const p = vf.photo;
  if (!p || p.id !== id) return;
  p.result = URL.createObjectURL(new Blob([buf.slice(5)], { type: "image/jpeg" }));
  p.ms = performance.now() - p.t0;
  $("photo-result").src = p.result;
  $("photo-download").href = p.result;
  const m = p.meta || {};
  const warp = m.image && m.image.warp ? (m.image.warp.fallback ? "the crop alone" : "cropped and warped") : "";
  $("photo-info").textContent = `${m.width}×${m.height}, ${warp}, ${Math.round(p.ms)} ms` +
    (m.image && m.image.reason ? ` (${m.image.reason})` : "");
}

function closePhoto() {
  $("photo").hidden = true;
  vf.photoOpen = false;
  next();
}

// ---------------------------------------------------------------------------------
// controls
// ---------------------------------------------------------------------------------
function toggle(button, key) {
  vf[key] = !vf[key];
  button.setAttribute("aria-pressed", String(vf[key]));
  if (key === "speak" && vf[key] && window.speechSynthesis) {
    speechSynthesis.speak(new SpeechSynthesisUtterance("hints on"));  // a gesture unlocks speech on phones
  }
}

$("switch").onclick = () => { vf.facing = vf.facing === "environment" ? "user" : "environment"; openCamera(); };
$("shutter").onclick = takePhoto;
$("speak").onclick = (e) => toggle(e.currentTarget, "speak");
$("buzz").onclick = (e) => toggle(e.currentTarget, "buzz");
$("photo-close").onclick = closePhoto;
video.addEventListener("playing", next);
window.addEventListener("resize", () => { if (vf.last) draw(vf.last); });

openCamera();
connect();
