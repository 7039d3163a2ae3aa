// vlic viewer entry: reads the token from the URL fragment, keeps the client's view state,
// sends it to the session (at most one render in flight, input coalesced per display
// frame), paints the frames and shows the status. Protocol: docs/protocol.md.

import { Connection } from './connection.js';
import * as cam from './camera.js';
import {
  build, viewDoc, applyViewDoc, toBase64Url, fromBase64Url, sceneScalars, sceneMeshes, SERVER_ANIMATIONS,
} from './view_doc.js';
import { Panels, SHIFT_STEP } from './panels.js';

const $ = (id) => document.getElementById(id);
const MAX_SIZE = 4096;
const MAX_FRAMES = 2000, MAX_SENT = 500;
// Send order: the camera first; clip planes before the arrows that may attach to them.
// The meshes before clip_geometry: a stencil clip refuses a translucent mesh the session
// still shows.
const ORDER = ['camera', 'transfer_function', 'lut_shift', 'clip_plane', 'vector_plane', 'voi', 'fusion', 'surface',
  'mesh', 'clip_geometry', 'time_geometry', 'animation'];

// ---- token and fragment ------------------------------------------------------------------
// The token arrives in the fragment (never sent to the server by the browser); it is moved
// to this tab's sessionStorage at once and the fragment is dropped from the address bar,
// so that it is not bookmarked, shared or shown on screen. (The browser's history keeps the
// address it was opened with.)
function readFragment() {
  const params = new URLSearchParams(location.hash.replace(/^#/, ''));
  const scene = params.get('scene');
  const out = { view: params.get('view'), scene: scene && /^[A-Za-z0-9_-]{1,64}$/.test(scene) ? scene : null };
  const token = params.get('token');
  if (token) sessionStorage.setItem('vlic.token', token.trim());
  if (location.hash) history.replaceState(null, '', location.pathname + location.search);
  out.token = sessionStorage.getItem('vlic.token') || '';
  return out;
}

const fragment = readFragment();

// ---- state -------------------------------------------------------------------------------
const state = {};  // one object for the page's life (window.vlic.state), refilled per scene

// The fusion editor's first points, before the user edits: blue at the scalar's lowest
// values to orange at its highest, faint to a third.
const FUSION_POINTS = () => ({ color: [[0, 0.1, 0.3, 1], [255, 1, 0.5, 0]], alpha: [[0, 0], [255, 0.3]] });

function defaults(info, fps = 8) {
  const box = cam.sceneBox(info);
  const sc = sceneScalars(info)[0];
  // The page is served by its own server (embedded at build time): scene_info always
  // carries the first camera, the first table as points and the presets' points.
  const tf = info.transfer_function;
  return {
    scene: info.name,
    camera: cam.sceneCamera(info),
    tf: { color: tf.color.map((p) => [...p]), alpha: tf.alpha.map((p) => [...p]), preset: null },
    lutShift: 0,
    clipPlanes: [],
    arrows: { enabled: false, attach: null, point: [...box.centre], normal: [0, 0, 1], stride: 4, min_length: 1,
      max_length: 4, phase: 1, animate: false },
    voi: { enabled: false, field: sc?.name || 'speed', min: sc?.min ?? 0, max: sc?.max ?? 1 },
    // preset: a preset's name, placed by the server from the scalar's histogram, or null:
    // the points of the fusion editor.
    fusion: { enabled: false, field: sc?.name || 'speed', preset: 'semi-transparent', ...FUSION_POINTS() },
    surface: { enabled: false },
    // The scene's mesh files by name, as the scene shows them at first.
    meshes: sceneMeshes(info),
    // mesh: a clip solid's name in place of a time volume ('' for none).
    clipGeometry: { enabled: false, method: 'texture', keep: 'inside', volume: 0, width: 1, join: 'surfaces', mesh: '' },
    timeVolumes: info.time_volumes || 0,
    timeGeometry: { enabled: false, show: 'surfaces', every: 1, opacity: 1, volume: 0, width: 1, join: 'surfaces',
      color: null },  // color: [r, g, b] in [0, 1], or null: each surface by its time
    animation: { mode: 'off', style: 'colour', frame: 0, fps, playing: false },
  };
}

// ---- test hook ---------------------------------------------------------------------------
let resolveReady;
const hook = {
  get state() { return state; },
  connection: 'connecting',
  frames: [],
  arrivals: [],  // every frame message as it came: {id, still, t}, painted or not
  sent: [],      // every message sent, with the time it went: t (the token masked)
  errors: [],
  sceneInfo: null,
  progress: [],
  ready: new Promise((r) => { resolveReady = r; }),
  viewDoc: () => viewDoc(state),
  // What a drag asks for: 'interactive' (reduced JPEG frames, the default) or 'full'
  // (full-size PNG frames: bench/web_bench.mjs measures both). When the next render may go
  // out: 'arrived' (the default: the frame before it is in the page's hands) or 'painted'
  // (it is drawn; the bench compares the two).
  settings: { dragFrames: 'interactive', nextRender: 'arrived' },
  get tfEditor() { return panels.tf; },
  get fusionEditor() { return panels.fusionTf; },
  // The encoded image of the last frame painted during a drag, and the page's two ways to
  // decode one: bench/web_bench.mjs times both on the same bytes.
  lastDragImage: null,
  decoders: {
    imageDecoder: (bytes, type) => decodeWithImageDecoder(bytes, type),
    blob: (bytes, type) => createImageBitmap(new Blob([bytes], { type })),
  },
};
window.vlic = hook;

function setConnection(s) {
  hook.connection = s;
  document.body.dataset.connection = s;
  updateStatus();
}

// ---- errors ------------------------------------------------------------------------------
function showError(err) {
  if (!err || err.code === 'superseded' || err.code === 'disconnected') return;
  hook.errors.push({ code: err.code, message: err.message });
  const box = $('error');
  const text = `${err.code}: ${err.message}`;
  const lines = box.querySelectorAll('div');
  const last = lines[lines.length - 1];
  if (last && last.dataset.text === text) {
    // The same error again (e.g. every frame of an animation): count it, one line.
    last.dataset.count = String(Number(last.dataset.count) + 1);
    last.textContent = `${text} (${last.dataset.count}×)`;
  } else {
    const line = document.createElement('div');
    line.dataset.text = text;
    line.dataset.count = '1';
    line.textContent = text;
    box.append(line);
  }
  while (box.querySelectorAll('div').length > 4) box.querySelector('div').remove();
  if (!box.querySelector('button')) {
    const close = document.createElement('button');
    close.type = 'button';
    close.className = 'dismiss';  // its × is drawn by CSS, so the area's text is the errors only
    close.title = 'dismiss';
    close.setAttribute('aria-label', 'dismiss');
    close.addEventListener('click', () => { box.replaceChildren(); box.hidden = true; });
    box.prepend(close);
  }
  box.hidden = false;
}

// ---- app object shared with the panels -----------------------------------------------------
const canvas = $('view');
const ctx2d = canvas.getContext('2d');
const app = {
  state,
  sceneInfo: null,
  box: { lo: [0, 0, 0], hi: [1, 1, 1], centre: [0.5, 0.5, 0.5], extent: [1, 1, 1] },
  vectorFirst: false,
  change, changeMesh, layoutCanvas, loadPreset, setAnimationMode, setAnimationFrame, togglePlay, frameCount, tickAnimations,
};
const panels = new Panels(app);

// ---- scheduling --------------------------------------------------------------------------
const dirty = new Set();
const dirtyMeshes = new Set();  // meshes whose message is due (dirty holds 'mesh' then)
let wish = null;          // the latest frame wanted: 'interactive' | 'full' | 'anim'
let inputT0 = null;       // when the first input since the last render request came
let inflight = null;      // the render request in flight
let pendingFit = null;    // 'box' | 'scene'
let lastCameraId = 0;
let rafPending = false;
let ready = false;        // hello, scene and (re)sent view done: requests may go out
let dragging = null;
const requests = new Map();  // render id -> {t0, width, height}, for painting and latency

let sentThisDisplayFrame = false;  // a render went out since the last animation frame

function change(types, kind = 'full') {
  for (const t of types) dirty.add(t);
  if (inputT0 === null) inputT0 = performance.now();
  wish = kind;  // only the latest wish counts
  // The first change of a display frame goes out at once when nothing is in flight (no
  // wait for the next animation frame); later ones wait for it: at most one render per
  // display frame, however fast the input events come.
  if (!sentThisDisplayFrame && !inflight) flush();
  schedule();
}

function schedule() {
  if (rafPending) return;
  rafPending = true;
  requestAnimationFrame(tick);
}

function tick() {
  rafPending = false;
  sentThisDisplayFrame = false;
  stepAnimations(performance.now());
  flush();
  if (animating() || sentThisDisplayFrame) schedule();
}

function markAll() {
  // What a fresh session lacks: the session starts from the scene's own view.
  dirty.add('camera');
  dirty.add('transfer_function');
  if (state.lutShift) dirty.add('lut_shift');
  if (state.clipPlanes.length) dirty.add('clip_plane');
  if (state.arrows.enabled) dirty.add('vector_plane');
  for (const [t, on] of [['voi', state.voi.enabled], ['fusion', state.fusion.enabled], ['surface', state.surface.enabled],
    ['clip_geometry', state.clipGeometry.enabled], ['time_geometry', state.timeGeometry.enabled]]) if (on) dirty.add(t);
  if (SERVER_ANIMATIONS.includes(state.animation.mode)) dirty.add('animation');
  if (Object.keys(state.meshes || {}).length) {
    for (const name of Object.keys(state.meshes)) dirtyMeshes.add(name);
    dirty.add('mesh');
  }
}

/** Marks mesh `name` changed: its mesh message goes out with the next render. */
function changeMesh(name, kind = 'full') {
  dirtyMeshes.add(name);
  change(['mesh'], kind);
}

function sendMessage(type) {
  if (type === 'mesh') {
    // One message per mesh that changed.
    for (const name of dirtyMeshes) {
      if (state.meshes[name]) conn.send({ type, name, ...build.mesh(state, name) }, { reject: showError });
    }
    dirtyMeshes.clear();
    return;
  }
  const msg = { type, ...build[type](state) };
  if (type === 'camera') {
    const id = conn.send(msg, { resolve: (m) => onCameraReply(id, m, false), reject: showError });
    lastCameraId = id;
  } else {
    conn.send(msg, { reject: showError });
  }
}

/** Sends what changed, then one render, unless a render is in flight (then it waits). */
function flush() {
  if (!ready || inflight || !conn.authed) return;
  if (!wish && !dirty.size && !pendingFit) return;
  if (pendingFit) {
    const fit = pendingFit;
    pendingFit = null;
    // "box" frames along the local camera's direction, moves not yet sent included (the
    // server applies the other fields first); "scene" replaces the camera anyway.
    const msg = fit === 'box' ? { type: 'camera', ...build.camera(state), fit } : { type: 'camera', fit };
    dirty.delete('camera');
    const id = conn.send(msg, {
      resolve: (m) => onCameraReply(id, m, true),
      reject: showError,
    });
    lastCameraId = id;
  }
  const order = [...ORDER];
  if (app.vectorFirst) {
    order.splice(order.indexOf('vector_plane'), 1);
    order.splice(order.indexOf('clip_plane'), 0, 'vector_plane');
    app.vectorFirst = false;
  }
  // The meshes go before clip_geometry (a stencil clip refuses a translucent mesh the
  // session still shows), unless the clip they wait for is the one that ends a stencil.
  if (dirty.has('mesh') && dirty.has('clip_geometry') &&
      !(state.clipGeometry.enabled && state.clipGeometry.method === 'stencil')) {
    order.splice(order.indexOf('mesh'), 1);
    order.splice(order.indexOf('clip_geometry') + 1, 0, 'mesh');
  }
  for (const t of order) if (dirty.has(t)) sendMessage(t);
  dirty.clear();
  sendRender(wish || 'full');
  updateViewJson();
}

function sendRender(kind) {
  const [width, height] = renderSize();
  lastSize = [width, height];
  const msg = { type: 'render', width, height, method: state.method, spacing: state.spacing };
  if (kind === 'interactive' && width >= 2 && height >= 2) Object.assign(msg, { format: 'jpeg', quality: 70, reduction: 2 });
  else if (kind === 'anim') Object.assign(msg, { format: 'jpeg', quality: 90 });
  else msg.format = 'png';
  const t0 = inputT0 ?? performance.now();
  inputT0 = null;
  wish = null;
  const req = { t0, sent: performance.now(), width, height, kind, drag: !!dragging };
  const id = conn.send(msg, {
    // The next render goes out when this frame arrives, so that the server renders it while
    // the page decodes this one. Waiting for the paint halves the decode where the server
    // shares the page's two cores, but its effect on input->paint went both ways between
    // runs (bench/web_bench.mjs: 0.97x and 1.15x, docs/performance.md has the last); on two
    // machines it could only lose.
    resolve: () => {
      const next = () => { if (inflight === req) inflight = null; afterFrame(); };
      if (hook.settings.nextRender === 'arrived') next();
      else paintChain.then(next, next);
    },
    reject: (err) => {
      if (inflight === req) inflight = null;
      showError(err);
      afterFrame();
    },
  });
  if (!id) return;
  req.id = id;
  inflight = req;
  sentThisDisplayFrame = true;
  schedule();  // the next animation frame clears the flag
  requests.set(id, req);
  if (requests.size > 64) requests.delete(requests.keys().next().value);
}

function afterFrame() {
  // The wish remembered while the frame was in flight goes out now, unless a render went
  // out in this display frame already: then at the next one.
  if (!sentThisDisplayFrame) flush();
  schedule();
}

function onCameraReply(id, m, isFit) {
  // Only the reply to the latest camera message, and only while no newer local change
  // waits: an older reply must not pull the camera back under the user's drag.
  if (!m.camera || id !== lastCameraId || dirty.has('camera') || (dragging && !isFit)) return;
  const c = cam.sceneCamera({ camera: m.camera });
  state.camera = c;
  panels.syncCamera();
  updateViewJson();
}

function fitView(kind) {
  pendingFit = kind;
  if (inputT0 === null) inputT0 = performance.now();
  wish = 'full';
  schedule();
}

// ---- render size and canvas layout ----------------------------------------------------------
function renderSize() {
  let w, h;
  if (state.sizeChoice === 'fit') {
    const r = $('main').getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    w = Math.round(r.width * dpr);
    h = Math.round(r.height * dpr);
  } else {
    [w, h] = state.sizeChoice.split('x').map(Number);
  }
  w = Math.max(1, Math.min(MAX_SIZE, w || 640));
  h = Math.max(1, Math.min(MAX_SIZE, h || 400));
  state.renderSize = [w, h];
  return [w, h];
}

const aspect = () => { const [w, h] = renderSize(); return w / h; };

function layoutCanvas() {
  if (state.sizeChoice === 'fit') {
    canvas.style.width = '';
    canvas.style.height = '';
  } else {
    // A fixed size: shown at its pixel size when it fits, scaled down keeping its aspect.
    const [w, h] = renderSize();
    const r = $('main').getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const s = Math.min(1 / dpr, r.width / w, r.height / h);
    canvas.style.width = `${Math.floor(w * s)}px`;
    canvas.style.height = `${Math.floor(h * s)}px`;
  }
  renderSize();
}

let resizeTimer = 0;
let lastSize = null;  // of the last render request
new ResizeObserver(() => {
  layoutCanvas();
  clearTimeout(resizeTimer);
  // A new frame only when the size to render changed (not for the first layout).
  resizeTimer = setTimeout(() => {
    const [w, h] = renderSize();
    if (ready && lastSize && (lastSize[0] !== w || lastSize[1] !== h)) change([], 'full');
  }, 120);
}).observe($('main'));

// ---- frames ------------------------------------------------------------------------------
let paintChain = Promise.resolve();
let lastPaintedId = 0;
let lastFrame = null;

// A digest of the encoded image: tests tell distinct frames apart by it.
function fnv1a(bytes) {
  let h = 2166136261;
  for (let i = 0; i < bytes.length; ++i) h = Math.imul(h ^ bytes[i], 16777619);
  return (h >>> 0).toString(16);
}

// Decodes one frame's image through WebCodecs' ImageDecoder, which decodes the buffer it
// is given. Turned into an ImageBitmap, that beats createImageBitmap on a Blob in Chromium,
// whose bytes travel through the blob store first: bench/web_bench.mjs times both on the
// same bytes, PNG 1.5-1.7x and JPEG 1.3x (640x360) to 2x (320x200) faster. (A run under
// load once had JPEG at 0.76x, from the YUV frame ImageDecoder hands over; with the page
// no longer decoding while the server renders, that is gone.) ImageDecoder exists in
// secure contexts only (a page from 127.0.0.1, or https); elsewhere the Blob serves.
const imageDecoderFailed = new Set();  // types it failed on: the Blob from then on
async function decodeImage(bytes, type) {
  if (typeof ImageDecoder === 'function' && !imageDecoderFailed.has(type)) {
    try {
      return await decodeWithImageDecoder(bytes, type);
    } catch {
      imageDecoderFailed.add(type);  // e.g. a browser whose ImageDecoder lacks the type
    }
  }
  return createImageBitmap(new Blob([bytes], { type }));
}

async function decodeWithImageDecoder(bytes, type) {
  const decoder = new ImageDecoder({ data: bytes, type });
  try {
    const { image } = await decoder.decode();
    try {
      return await createImageBitmap(image);
    } finally {
      image.close();
    }
  } finally {
    decoder.close();
  }
}

function onFrame(header, bytes) {
  const received = performance.now();
  hook.arrivals.push({ id: header.id, still: !!header.still, t: received });
  if (hook.arrivals.length > MAX_FRAMES) hook.arrivals.splice(0, hook.arrivals.length - MAX_FRAMES);
  const req = requests.get(header.id);
  const type = header.format === 'jpeg' ? 'image/jpeg' : 'image/png';
  // Decoding is asynchronous; the chain keeps frames painted in their order of arrival.
  paintChain = paintChain.then(async () => {
    // A late still frame of an older request must not cover a newer frame.
    if (header.id < lastPaintedId) return;
    let bmp, decoded = 0;
    try {
      bmp = await decodeImage(bytes, type);
      decoded = performance.now();
    } catch {
      showError({ code: 'decode_failed', message: `frame ${header.seq}: the ${header.format} image could not be decoded` });
      return;
    }
    const w = req ? req.width : header.width, h = req ? req.height : header.height;
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    ctx2d.imageSmoothingEnabled = true;
    ctx2d.drawImage(bmp, 0, 0, w, h);  // reduced frames scaled up to the canvas
    bmp.close();
    lastPaintedId = header.id;
    if (req && req.drag && !header.still) hook.lastDragImage = { bytes, type };
    const paint = performance.now();
    const f = {
      seq: header.seq, id: header.id, width: header.width, height: header.height, format: header.format,
      still: !!header.still, render_ms: header.render_ms, encode_ms: header.encode_ms, bytes: header.bytes ?? bytes.length,
      latency_ms: req ? Math.round((paint - req.t0) * 10) / 10 : null, paint_time: paint,
      // From the render request sent to the frame painted: what `vlic bench` measures (to
      // the frame received), plus the decode and the draw.
      send_to_paint_ms: req ? Math.round((paint - req.sent) * 10) / 10 : null,
      receive_ms: req ? Math.round((received - req.sent) * 10) / 10 : null,  // sent -> message in hand
      decode_ms: Math.round((decoded - received) * 10) / 10,                 // message -> ImageBitmap
      draw_ms: Math.round((paint - decoded) * 10) / 10,
      reduced: header.width < w, kind: req ? req.kind : null, drag: req ? req.drag : false,
      hash: fnv1a(bytes),
    };
    lastFrame = f;
    hook.frames.push(f);
    if (hook.frames.length > MAX_FRAMES) hook.frames.splice(0, hook.frames.length - MAX_FRAMES);
    $('notice').hidden = true;
    // The status line at most every 250 ms (and every 500 ms by the timer below), for the
    // reason the view JSON box waits.
    if (paint - lastStatusTime >= 250) updateStatus();
    if (hook.ready !== true) {
      resolveReady(true);
      hook.ready = true;
    }
  }).catch((e) => {
    // A frame that could not be drawn must not stop the frames after it (nor the next
    // render, which waits for this chain).
    showError({ code: 'paint_failed', message: `frame ${header.seq} could not be drawn: ${e && e.message}` });
  });
}

// ---- status ------------------------------------------------------------------------------
const CONN_TEXT = {
  'connecting': 'connecting…',
  'connected': 'connected',
  'reconnecting': 'reconnecting… (the server is not reachable, or refused this page\'s origin; retrying)',
  'idle': 'disconnected while idle: click, scroll or press a key to connect again',
  'refused': 'refused: the server did not accept the access token (bad token); open the URL vlic-server printed',
  'no-token': 'no access token: open the URL printed by vlic-server (it ends with #token=…)',
};

let lastStatusTime = -Infinity;
function updateStatus() {
  lastStatusTime = performance.now();
  let t = CONN_TEXT[hook.connection] || hook.connection;
  if (hook.connection === 'connected' && state.scene) t += ` · scene ${state.scene}`;
  $('status-conn').textContent = t;
  const f = lastFrame;
  if (!f) { $('status-stats').textContent = ''; return; }
  const now = performance.now();
  let n = 0;
  for (let i = hook.frames.length - 1; i >= 0 && now - hook.frames[i].paint_time <= 1000; --i) ++n;
  const ms = (v) => (Number.isFinite(v) ? v.toFixed(1) : '–');
  $('status-stats').textContent = `${n} frames/s · render ${ms(f.render_ms)} ms · encode ${ms(f.encode_ms)} ms · ` +
    `latency ${ms(f.latency_ms)} ms · ${(f.bytes / 1024).toFixed(1)} KiB/frame · ${f.width}×${f.height} ${f.format}` +
    (f.still ? ' (still)' : '');
}
setInterval(updateStatus, 500);

// ---- camera input ------------------------------------------------------------------------
// A connection the server closed while the page was idle opens again on the user's return.
for (const ev of ['pointerdown', 'keydown', 'wheel', 'focus']) window.addEventListener(ev, () => conn.wake(), true);
document.addEventListener('visibilitychange', () => { if (!document.hidden) conn.wake(); });

canvas.addEventListener('contextmenu', (e) => e.preventDefault());
canvas.addEventListener('pointerdown', (e) => {
  if (!app.sceneInfo) return;
  const panMode = e.button === 2 || e.button === 1 || (e.button === 0 && e.shiftKey);
  if (e.button !== 0 && !panMode) return;
  dragging = { mode: panMode ? 'pan' : 'orbit', x: e.clientX, y: e.clientY, moved: false, pointer: e.pointerId };
  canvas.setPointerCapture(e.pointerId);
  canvas.classList.add('dragging');
  canvas.focus({ preventScroll: true });
  e.preventDefault();
});
canvas.addEventListener('pointermove', (e) => {
  if (!dragging || e.pointerId !== dragging.pointer) return;
  const dx = e.clientX - dragging.x, dy = e.clientY - dragging.y;
  if (!dx && !dy) return;
  dragging.x = e.clientX;
  dragging.y = e.clientY;
  dragging.moved = true;
  const hCss = canvas.getBoundingClientRect().height || 1;
  state.camera = dragging.mode === 'pan' ? cam.pan(state.camera, dx, dy, hCss) : cam.orbit(state.camera, dx, dy);
  change(['camera'], hook.settings.dragFrames);
});
const endDrag = (e) => {
  if (!dragging || e.pointerId !== dragging.pointer) return;
  const moved = dragging.moved;
  dragging = null;
  canvas.classList.remove('dragging');
  if (canvas.hasPointerCapture(e.pointerId)) canvas.releasePointerCapture(e.pointerId);
  if (moved) change([], 'full');  // one full-size frame when the user lets go
};
canvas.addEventListener('pointerup', endDrag);
canvas.addEventListener('pointercancel', endDrag);

let wheelTimer = 0;
canvas.addEventListener('wheel', (e) => {
  if (!app.sceneInfo) return;
  e.preventDefault();
  const px = e.deltaMode === 1 ? e.deltaY * 16 : e.deltaMode === 2 ? e.deltaY * 400 : e.deltaY;
  const factor = Math.exp(Math.max(-200, Math.min(200, px)) * 0.0015);
  state.camera = cam.zoom(state.camera, factor, 1e-3 * Math.max(...app.box.extent));
  change(['camera'], hook.settings.dragFrames);
  clearTimeout(wheelTimer);
  wheelTimer = setTimeout(() => change([], 'full'), 200);
}, { passive: false });

canvas.addEventListener('dblclick', (e) => {
  if (!app.sceneInfo) return;
  const r = canvas.getBoundingClientRect();
  const nx = ((e.clientX - r.left) / r.width) * 2 - 1, ny = 1 - ((e.clientY - r.top) / r.height) * 2;
  const ray = cam.pixelRay(state.camera, aspect(), nx, ny);
  const t = cam.intersect(ray.o, ray.d, app.box.lo, app.box.hi, state.clipPlanes);
  if (t === null) return;
  state.camera = cam.recentre(state.camera, cam.add(ray.o, cam.scale(ray.d, t)));
  change(['camera'], 'full');
});

// ---- keyboard and buttons ----------------------------------------------------------------
const NON_TEXT_INPUTS = new Set(['checkbox', 'radio', 'range', 'button', 'submit', 'reset', 'color', 'file']);
document.addEventListener('keydown', (e) => {
  const t = e.target;
  if (e.ctrlKey || e.metaKey || e.altKey || e.repeat) return;
  // Keys belong to the page unless the user types: text fields, and selects (type-ahead)
  // for letters. Space is play/pause even on a focused button or checkbox (its default
  // action, a click, is prevented).
  const typing = t instanceof HTMLElement && (t.isContentEditable || t.tagName === 'TEXTAREA' ||
    (t.tagName === 'INPUT' && !NON_TEXT_INPUTS.has(t.type)));
  if (typing) return;
  if (e.key === ' ') {
    e.preventDefault();
    togglePlay();
  } else if (t instanceof HTMLElement && t.tagName === 'SELECT') {
    return;
  } else if (e.key === 'r' || e.key === 'R') {
    fitView('scene');
  } else if (e.key === 'f' || e.key === 'F') {
    fitView('box');
  }
});
$('reset-view').addEventListener('click', () => fitView('scene'));
$('fit-box').addEventListener('click', () => fitView('box'));

$('save-image').addEventListener('click', () => {
  canvas.toBlob((blob) => {
    if (!blob) return;
    const url = URL.createObjectURL(blob);
    const a = $('download');
    a.href = url;
    a.download = `vlic-${state.scene || 'view'}-${lastFrame ? lastFrame.seq : 0}.png`;
    a.click();
    setTimeout(() => URL.revokeObjectURL(url), 30000);
  }, 'image/png');
});

// The view JSON box follows the view at most every 250 ms: rewriting a textarea on every
// frame of a drag makes Chromium lay out and paint it each time, on the cores the server
// renders with.
let viewJsonTimer = 0;
function updateViewJson() {
  if (viewJsonTimer) return;
  viewJsonTimer = setTimeout(() => {
    viewJsonTimer = 0;
    if (app.sceneInfo) $('view-json').value = JSON.stringify(viewDoc(state), null, 1);
  }, 250);
}

function copyText(text, what) {
  const ta = $('view-json');
  ta.value = text;
  const showIt = () => {
    // No clipboard here (or no permission): the text is in the box, selected for Ctrl+C.
    $('sec-view').open = true;
    ta.focus();
    ta.select();
  };
  if (navigator.clipboard && navigator.clipboard.writeText) {
    navigator.clipboard.writeText(text).then(() => flashStatus(`${what} copied`), showIt);
  } else {
    showIt();
  }
}

let flashTimer = 0;
function flashStatus(text) {
  const n = $('notice');
  n.textContent = text;
  n.hidden = false;
  clearTimeout(flashTimer);
  flashTimer = setTimeout(() => { n.hidden = true; }, 1500);
}

$('copy-view').addEventListener('click', () => copyText(JSON.stringify(viewDoc(state), null, 1), 'view'));
$('copy-link').addEventListener('click', () => {
  // Without the token: whoever opens it adds their own (&token=... in the fragment).
  const view = toBase64Url(JSON.stringify(viewDoc(state)));
  copyText(`${location.origin}${location.pathname}#scene=${encodeURIComponent(state.scene)}&view=${view}`, 'link');
});

// ---- transfer function presets -------------------------------------------------------------
function loadPreset(name) {
  const p = app.sceneInfo.presets[name];
  state.tf = { color: p.color.map((q) => [...q]), alpha: p.alpha.map((q) => [...q]), preset: null };
  panels.syncTf();
  change(['transfer_function'], 'full');
}

// ---- animation -----------------------------------------------------------------------------
let lastAnimStep = 0, lastArrowStep = 0;

function frameCount() {
  const a = state.animation, tv = app.sceneInfo?.time_volumes || 0;
  if (a.mode === 'shift' || !tv) return 16;
  if (a.mode === 'clip') return state.clipGeometry.join === 'box' ? tv + 1 : tv;
  if (a.mode === 'surfaces') {
    const g = state.timeGeometry;
    if (g.enabled && g.show === 'volume') return g.join === 'box' ? tv + 1 : Math.max(1, tv - g.width + 1);
    return tv + 1;
  }
  return tv;
}

function animating() {
  return (state.animation?.playing && state.animation.mode !== 'off') || (state.arrows?.enabled && state.arrows.animate);
}

function tickAnimations() {
  if (animating()) schedule();
}

function applyFrame(kind) {
  const a = state.animation;
  if (a.mode === 'shift') {
    state.lutShift = a.frame * SHIFT_STEP;
    panels.syncLutShift();
    change(['lut_shift'], kind);
  } else if (SERVER_ANIMATIONS.includes(a.mode)) {
    change(['animation'], kind);
  }
  $('anim-frame').value = String(a.frame);
  $('anim-frame-out').textContent = String(a.frame);
}

function setAnimationFrame(k, kind) {
  state.animation.frame = Math.max(0, Math.min(frameCount() - 1, k));
  applyFrame(kind);
}

function setAnimationMode(mode) {
  const a = state.animation, was = a.mode;
  a.mode = mode;
  if (mode === 'off') a.playing = false;
  a.frame = Math.min(a.frame, frameCount() - 1);
  panels.syncAnimation();
  if (SERVER_ANIMATIONS.includes(was) && (mode === 'off' || mode === 'shift')) dirty.add('animation');
  if (mode === 'off') change([], 'full');
  else applyFrame('full');
}

function togglePlay() {
  const a = state.animation;
  if (!a.playing && a.mode === 'off') setAnimationMode(app.sceneInfo?.time_volumes ? 'lut' : 'shift');
  a.playing = !a.playing;
  lastAnimStep = 0;
  panels.syncAnimation();
  tickAnimations();
}

/** Steps the animations, at most one frame in flight: called once per display frame. */
function stepAnimations(now) {
  if (inflight || !ready) return;
  const a = state.animation;
  if (a.playing && a.mode !== 'off' && now - lastAnimStep >= 1000 / a.fps) {
    lastAnimStep = now;
    a.frame = (a.frame + 1) % frameCount();
    applyFrame('anim');
  }
  const ar = state.arrows;
  if (ar.enabled && ar.animate && now - lastArrowStep >= 40) {
    // About 1 Hz: the phase follows the clock, however fast frames come.
    lastArrowStep = now;
    ar.phase = (now / 1000) % 1;
    change(['vector_plane'], 'anim');
  }
}

// ---- scenes --------------------------------------------------------------------------------
function setScene(info, reset) {
  hook.sceneInfo = info;
  app.sceneInfo = info;
  app.box = cam.sceneBox(info);
  // A reconnect keeps the view, but the scene may have been baked again with other surfaces.
  state.timeVolumes = info.time_volumes || 0;
  if (!reset && state.meshes) {
    // Its meshes too: those it still has keep their state, new ones start as it shows them.
    const fresh = sceneMeshes(info);
    for (const name of Object.keys(fresh)) if (state.meshes[name]) fresh[name] = state.meshes[name];
    state.meshes = fresh;
    const g = state.clipGeometry;
    if (g.mesh && !(info.meshes || []).some((m) => m.name === g.mesh && m.clip)) Object.assign(g, { enabled: false, mesh: '' });
  }
  if (reset) {
    // Render settings are the client's own and outlive a scene; the rest starts again.
    const keep = { sizeChoice: state.sizeChoice || 'fit', method: state.method || 'raycast', spacing: state.spacing || 1 };
    const fps = state.animation?.fps || 8;
    for (const k of Object.keys(state)) delete state[k];
    Object.assign(state, defaults(info, fps), keep);
    dirty.clear();
    dirtyMeshes.clear();
    pendingFit = null;
  }
  renderSize();
  panels.syncAll();
  updateStatus();
}

function refreshSceneList() {
  conn.send({ type: 'scene_list' }, { resolve: (l) => panels.setSceneList(l), reject: showError });
}

function showProgress(m) {
  hook.progress.push(m);
  if (hook.progress.length > 2000) hook.progress.splice(0, 1000);
  const p = $('scene-progress');
  p.hidden = false;
  p.value = Math.max(0, Math.min(1, m.fraction || 0));
  $('scene-progress-text').textContent = `baking: ${m.stage} ${Math.round((m.fraction || 0) * 100)}%`;
}

function hideProgress(text = '') {
  $('scene-progress').hidden = true;
  $('scene-progress-text').textContent = text;
}

let loading = false;
$('scene').addEventListener('change', (e) => {
  const name = e.target.value;
  if (!ready || loading || name === state.scene) {
    e.target.value = state.scene;
    return;
  }
  loading = true;
  e.target.disabled = true;
  $('scene-progress-text').textContent = `loading ${name}…`;
  state.animation.playing = false;
  conn.send({ type: 'load_scene', name }, {
    progress: showProgress,
    resolve: (info) => {
      loading = false;
      e.target.disabled = false;
      hideProgress();
      setScene(info, true);
      refreshSceneList();
      change(['camera'], 'full');
    },
    reject: (err) => {
      loading = false;
      e.target.disabled = false;
      hideProgress();
      e.target.value = state.scene;
      showError(err);
    },
  });
});

// ---- connection ----------------------------------------------------------------------------
async function onOpen(welcome) {
  ready = false;
  inflight = null;
  try {
    let info;
    if (!app.sceneInfo) {
      // A link names its scene: load it first (with the bake's progress), then its view.
      info = fragment.scene && fragment.scene !== welcome.scene
        ? await conn.call({ type: 'load_scene', name: fragment.scene }, showProgress).finally(hideProgress)
        : await conn.call({ type: 'scene_info' });
      fragment.scene = null;
      setScene(info, true);
      applyFragmentView();
    } else if (welcome.scene && welcome.scene !== state.scene) {
      // A restarted server views its default scene: back to the one the user was viewing.
      try {
        info = await conn.call({ type: 'load_scene', name: state.scene }, showProgress);
        hideProgress();
        setScene(info, false);
      } catch (err) {
        hideProgress();
        if (err.code === 'disconnected') return;
        showError(err);
        info = await conn.call({ type: 'scene_info' });
        setScene(info, true);
      }
    } else {
      info = await conn.call({ type: 'scene_info' });
      setScene(info, false);
    }
  } catch (err) {
    showError(err);
    return;
  }
  refreshSceneList();
  ready = true;
  markAll();
  change([], 'full');
  flush();
}

function applyFragmentView() {
  if (!fragment.view) return;
  let doc;
  try {
    doc = JSON.parse(fromBase64Url(fragment.view));
  } catch {
    showError({ code: 'bad_view', message: 'view: the link\'s view is not base64url-encoded JSON' });
    return;
  }
  fragment.view = null;  // once: a reconnect keeps the state the user has made since
  for (const p of applyViewDoc(state, doc, app.sceneInfo?.presets)) showError({ code: 'bad_view', message: p });
  layoutCanvas();
  panels.syncAll();
}

// Behind a TLS proxy the page is https: and its WebSocket wss: (the same origin either way).
const wsUrl = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`;
const conn = new Connection(wsUrl, fragment.token, {
  onState: setConnection,
  onOpen,
  onFrame,
  onError: showError,
  onDisconnect: () => {
    ready = false;
    inflight = null;
    if (loading) {
      loading = false;
      $('scene').disabled = false;
      hideProgress();
    }
  },
  onSent: (m) => {
    hook.sent.push({ ...m, t: performance.now() });
    if (hook.sent.length > MAX_SENT) hook.sent.splice(0, hook.sent.length - MAX_SENT);
  },
});

state.sizeChoice = 'fit';
state.method = 'raycast';
state.spacing = 1;
renderSize();
if (!fragment.token) {
  setConnection('no-token');
  const n = $('notice');
  n.textContent = 'No access token. Open the URL that vlic-server printed when it started ' +
    '(http://HOST:PORT/#token=…); the token stays in this tab only.';
  n.hidden = false;
} else {
  setConnection('connecting');
  conn.start();
}
