// The side panel's controls: each edits the client's view state and tells the app which
// messages that changes (app.change(types, kind)); the app sends them, then a render.
// "interactive" while a slider or handle moves (reduced JPEG frames), "full" when it is let
// go, "anim" for animation steps.

import { TfEditor, toHex, fromHex } from './tf_editor.js';
import { dot, offsetRange, length, sub } from './camera.js';
import { sceneScalars } from './view_doc.js';

const $ = (id) => document.getElementById(id);
const AXES = { x: [1, 0, 0], y: [0, 1, 0], z: [0, 0, 1] };
export const MAX_CLIP_PLANES = 6;
export const SHIFT_STEP = Math.round(255 / 16);

const fmt = (v) => (Math.abs(v) >= 100 ? v.toFixed(1) : Math.abs(v) >= 1 ? v.toFixed(3) : v.toPrecision(3));

function el(tag, props = {}, children = []) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(props)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else e[k] = v;
  }
  for (const c of children) e.append(c);
  return e;
}

// A scalar's 256-bin histogram on a log scale (a scalar grid's bin 0, its undefined
// voxels, left out; the speed's is its slowest values), with `range` (in the scalar's
// units) shaded; an empty canvas without a histogram. Exposes what it drew as the
// canvas's dataset, for the tests.
export function drawScalarHistogram(canvas, scalar, range) {
  const g = canvas.getContext('2d');
  const w = canvas.width, h = canvas.height;
  g.clearRect(0, 0, w, h);
  const bins = scalar && Array.isArray(scalar.histogram) ? scalar.histogram : [];
  canvas.dataset.scalar = scalar ? scalar.name : '';
  canvas.dataset.bars = '0';
  if (bins.length < 2) return;
  if (range && scalar.max > scalar.min) {
    const x = (v) => ((Math.min(Math.max(v, scalar.min), scalar.max) - scalar.min) / (scalar.max - scalar.min)) * w;
    g.fillStyle = 'rgba(90, 140, 255, 0.25)';
    g.fillRect(x(Math.min(...range)), 0, Math.max(1, x(Math.max(...range)) - x(Math.min(...range))), h);
  }
  const first = scalar.name === 'speed' ? 0 : 1;
  const top = Math.log1p(Math.max(...bins.slice(first)));
  const n = bins.length - first;
  let bars = 0;
  g.fillStyle = '#bbb';
  for (let i = first; i < bins.length; ++i) {
    if (!bins[i] || !(top > 0)) continue;
    const bh = Math.max(1, (Math.log1p(bins[i]) / top) * h);
    g.fillRect(((i - first) / n) * w, h - bh, Math.max(1, w / n), bh);
    ++bars;
  }
  canvas.dataset.bars = String(bars);
}

/** Slider-like control: 'input' while it moves, 'change' when let go. */
function onSlide(input, fn) {
  input.addEventListener('input', () => fn(true));
  input.addEventListener('change', () => fn(false));
}

export class Panels {
  constructor(app) {
    this.app = app;
    this.tf = new TfEditor($('tf-editor'), {
      onChange: (interactive) => {
        const s = app.state;
        s.tf = { color: this.tf.color, alpha: this.tf.alpha, preset: null };
        app.change(['transfer_function'], interactive ? 'interactive' : 'full');
      },
      onSelect: (rgb) => { $('tf-color').value = toHex(rgb); },
    });
    // Fusion's own table over the fused scalar's histogram (scene_info.scalars).
    this.fusionTf = new TfEditor($('fusion-editor'), {
      onChange: (interactive) => {
        const f = app.state.fusion;
        Object.assign(f, { preset: null, color: this.fusionTf.color, alpha: this.fusionTf.alpha });
        $('fusion-preset').value = 'custom';
        if (f.enabled) app.change(['fusion'], interactive ? 'interactive' : 'full');
      },
      onSelect: (rgb) => { $('fusion-color').value = toHex(rgb); },
    });
    this.bindView();
    this.bindTf();
    this.bindClip();
    this.bindArrows();
    this.bindVoi();
    this.bindMeshes();
    this.bindAnimation();
  }

  get s() { return this.app.state; }

  // ---- View ----
  bindView() {
    $('size').addEventListener('change', (e) => {
      this.s.sizeChoice = e.target.value;
      this.app.layoutCanvas();
      this.app.change([], 'full');
    });
    $('method').addEventListener('change', (e) => {
      this.s.method = e.target.value;
      this.app.change([], 'full');
    });
    onSlide($('spacing'), (interactive) => {
      this.s.spacing = Number($('spacing').value);
      $('spacing-out').textContent = String(this.s.spacing);
      this.app.change([], interactive ? 'interactive' : 'full');
    });
    $('projection').addEventListener('change', (e) => {
      const c = this.s.camera;
      if (e.target.value === 'orthographic' && c.projection !== 'orthographic') {
        // Same scale at the target as the perspective view had.
        c.ortho_height = 2 * length(sub(c.eye, c.target)) * Math.tan((c.fov_deg * Math.PI) / 360);
      }
      c.projection = e.target.value;
      this.syncCamera();
      this.app.change(['camera'], 'full');
    });
    onSlide($('fov'), (interactive) => {
      this.s.camera.fov_deg = Number($('fov').value);
      $('fov-out').textContent = `${this.s.camera.fov_deg}°`;
      this.app.change(['camera'], interactive ? 'interactive' : 'full');
    });
  }

  syncCamera() {
    const c = this.s.camera;
    $('projection').value = c.projection;
    $('fov').value = String(Math.round(c.fov_deg));
    $('fov-out').textContent = `${Math.round(c.fov_deg)}°`;
    $('fov').disabled = c.projection === 'orthographic';
  }

  // ---- Transfer function ----
  bindTf() {
    $('tf-log').addEventListener('change', (e) => this.tf.setLog(e.target.checked));
    $('tf-color').addEventListener('input', (e) => this.tf.setSelectedColor(fromHex(e.target.value), true));
    $('tf-color').addEventListener('change', (e) => this.tf.setSelectedColor(fromHex(e.target.value), false));
    $('tf-opaque').addEventListener('click', () => this.app.loadPreset('opaque'));
    $('tf-semi').addEventListener('click', () => this.app.loadPreset('semi-transparent'));
    onSlide($('lut-shift'), (interactive) => {
      this.s.lutShift = Number($('lut-shift').value);
      $('lut-shift-out').textContent = String(this.s.lutShift);
      this.app.change(['lut_shift'], interactive ? 'interactive' : 'full');
    });
  }

  syncTf() {
    const s = this.s;
    this.tf.setLog($('tf-log').checked);
    this.tf.setHistogram(this.app.sceneInfo?.histogram);
    this.tf.setPoints(s.tf.color, s.tf.alpha);
    // The editor owns the arrays from here on; state refers to them.
    s.tf.color = this.tf.color;
    s.tf.alpha = this.tf.alpha;
    this.syncLutShift();
  }

  syncLutShift() {
    const v = Math.max(-255, Math.min(255, this.s.lutShift));
    $('lut-shift').value = String(v);
    $('lut-shift-out').textContent = String(this.s.lutShift);
  }

  // ---- Clip planes ----
  bindClip() {
    $('clip-add').addEventListener('click', () => {
      const s = this.s;
      if (s.clipPlanes.length >= MAX_CLIP_PLANES) {
        $('clip-msg').textContent = `at most ${MAX_CLIP_PLANES} clip planes`;
        return;
      }
      const n = [1, 0, 0];
      s.clipPlanes.push({ normal: n, offset: dot(n, this.app.box.centre) });
      this.renderClipList();
      this.app.change(['clip_plane'], 'full');
    });
  }

  renderClipList() {
    const s = this.s, box = this.app.box;
    const list = $('clip-list');
    list.replaceChildren();
    $('clip-msg').textContent = s.clipPlanes.length >= MAX_CLIP_PLANES ? `${MAX_CLIP_PLANES} planes: the most there can be` : '';
    s.clipPlanes.forEach((p, i) => {
      const [mn, mx] = offsetRange(p.normal, box.lo, box.hi);
      const setAxis = (a) => () => {
        p.normal = [...AXES[a]];
        p.offset = dot(p.normal, box.centre);
        this.renderClipList();
        this.app.change(['clip_plane'], 'full');
      };
      const axisButton = (a) => {
        const b = el('button', { type: 'button', class: `clip-${a}`, text: a.toUpperCase(), title: `normal along ${a}` });
        if (p.normal.every((v, k) => v === AXES[a][k])) b.classList.add('on');
        b.addEventListener('click', setAxis(a));
        return b;
      };
      const flip = el('button', { type: 'button', class: 'clip-flip', text: 'Flip', title: 'keep the other side' });
      flip.addEventListener('click', () => {
        p.normal = p.normal.map((v) => (v === 0 ? 0 : -v));
        p.offset = -p.offset;
        this.renderClipList();
        this.app.change(['clip_plane'], 'full');
      });
      const remove = el('button', { type: 'button', class: 'clip-remove', text: 'Remove' });
      remove.addEventListener('click', () => this.removePlane(i));
      const normalInputs = [0, 1, 2].map((k) => {
        const inp = el('input', { type: 'number', step: '0.1', class: `clip-n${'xyz'[k]}`, value: String(+p.normal[k].toFixed(4)),
          title: `normal ${'xyz'[k]}` });
        inp.addEventListener('change', () => {
          const n = normalInputs.map((q) => Number(q.value));
          if (!n.every(Number.isFinite) || Math.hypot(...n) < 1e-9) {
            $('clip-msg').textContent = 'a clip plane needs a normal that is not zero';
            return;
          }
          p.normal = n;
          const [a, b] = offsetRange(n, box.lo, box.hi);
          p.offset = Math.min(b, Math.max(a, p.offset));
          this.renderClipList();
          this.app.change(['clip_plane'], 'full');
        });
        return inp;
      });
      const step = (mx - mn) / 1000 || 0.001;
      const offset = el('input', { type: 'range', class: 'clip-offset', min: String(mn), max: String(mx), step: String(step),
        value: String(p.offset), title: 'keeps the points x with dot(normal, x) >= offset' });
      const out = el('output', { class: 'clip-offset-out', text: fmt(p.offset) });
      onSlide(offset, (interactive) => {
        p.offset = +Number(offset.value).toPrecision(6);
        out.textContent = fmt(p.offset);
        this.app.change(['clip_plane'], interactive ? 'interactive' : 'full');
      });
      list.append(el('div', { class: 'clip-row' }, [
        el('div', { class: 'row' }, [el('span', { class: 'title', text: `Plane ${i}` }), axisButton('x'), axisButton('y'),
          axisButton('z'), flip, remove]),
        el('div', { class: 'row' }, [el('span', { class: 'small', text: 'normal' }), ...normalInputs]),
        el('div', { class: 'row' }, [el('span', { class: 'small', text: 'offset' }), offset, out]),
      ]));
    });
    this.syncArrowPlaces();
  }

  removePlane(i) {
    const s = this.s, a = s.arrows;
    const types = ['clip_plane'];
    // The server refuses to remove the plane the arrows are attached to: move the arrows
    // first (onto the centre plane, or the same plane's new index), and send that first.
    if (a.attach !== null && a.attach >= i) {
      a.attach = a.attach === i ? null : a.attach - 1;
      if (a.enabled) {
        types.unshift('vector_plane');
        this.app.vectorFirst = true;
      }
    }
    s.clipPlanes.splice(i, 1);
    this.renderClipList();
    this.app.change(types, 'full');
  }

  // ---- Arrows ----
  bindArrows() {
    const send = (kind = 'full') => this.app.change(['vector_plane'], kind);
    $('arrows-on').addEventListener('change', (e) => {
      this.s.arrows.enabled = e.target.checked;
      this.app.tickAnimations();
      send();
    });
    $('arrows-where').addEventListener('change', (e) => {
      const v = e.target.value;
      this.s.arrows.attach = v === 'plane' ? null : Number(v.slice(4));
      this.syncArrows();
      if (this.s.arrows.enabled) send();
    });
    $('arrows-axis').addEventListener('change', (e) => {
      this.s.arrows.normal = [...AXES[e.target.value]];
      this.s.arrows.point = [...this.app.box.centre];
      if (this.s.arrows.enabled) send();
    });
    const intInput = (id, key) => $(id).addEventListener('change', (e) => {
      const v = Math.round(Number(e.target.value));
      const c = Number.isFinite(v) ? Math.min(64, Math.max(1, v)) : this.s.arrows[key];
      e.target.value = String(c);
      this.s.arrows[key] = c;
      if (this.s.arrows.enabled) send();
    });
    intInput('arrows-stride', 'stride');
    intInput('arrows-length', 'max_length');
    $('arrows-animate').addEventListener('change', (e) => {
      this.s.arrows.animate = e.target.checked;
      if (!e.target.checked) this.s.arrows.phase = 1;
      this.app.tickAnimations();
      if (this.s.arrows.enabled) send();
    });
  }

  syncArrowPlaces() {
    const sel = $('arrows-where'), s = this.s;
    sel.replaceChildren(el('option', { value: 'plane', text: 'plane through the centre' }),
      ...s.clipPlanes.map((_, i) => el('option', { value: `clip${i}`, text: `on clip plane ${i}` })));
    if (s.arrows.attach !== null && s.arrows.attach >= s.clipPlanes.length) s.arrows.attach = null;
    sel.value = s.arrows.attach === null ? 'plane' : `clip${s.arrows.attach}`;
    $('arrows-axis').disabled = s.arrows.attach !== null;
  }

  syncArrows() {
    const a = this.s.arrows;
    $('arrows-on').checked = a.enabled;
    this.syncArrowPlaces();
    const axis = Object.keys(AXES).find((k) => AXES[k].every((v, i) => Math.abs(v - a.normal[i]) < 1e-9));
    if (axis) $('arrows-axis').value = axis;
    $('arrows-stride').value = String(a.stride);
    $('arrows-length').value = String(a.max_length);
    $('arrows-animate').checked = a.animate;
  }

  // ---- VOI, fusion, surface ----
  bindVoi() {
    $('voi-on').addEventListener('change', (e) => {
      this.s.voi.enabled = e.target.checked;
      this.app.change(['voi'], 'full');
    });
    const slide = (which) => (interactive) => {
      const v = this.s.voi;
      const mn = $('voi-min'), mx = $('voi-max');
      // Two thumbs: pushing one past the other moves both.
      if (which === 'min' && Number(mn.value) > Number(mx.value)) mx.value = mn.value;
      if (which === 'max' && Number(mx.value) < Number(mn.value)) mn.value = mx.value;
      // Six digits: the slider's steps leave binary fractions like 0.99973999999.
      v.min = +Number(mn.value).toPrecision(6);
      v.max = +Number(mx.value).toPrecision(6);
      this.syncVoiOut();
      drawScalarHistogram($('voi-hist'), this.scalar(v.field), [v.min, v.max]);
      if (v.enabled) this.app.change(['voi'], interactive ? 'interactive' : 'full');
    };
    onSlide($('voi-min'), slide('min'));
    onSlide($('voi-max'), slide('max'));
    $('voi-scalar').addEventListener('change', (e) => {
      // Another scalar: the range starts over as the whole of its values.
      const sc = this.scalar(e.target.value);
      if (!sc) return;
      Object.assign(this.s.voi, { field: sc.name, min: sc.min, max: sc.max });
      this.syncVoi();
      if (this.s.voi.enabled) this.app.change(['voi'], 'full');
    });
    $('fusion-on').addEventListener('change', (e) => {
      this.s.fusion.enabled = e.target.checked;
      this.app.change(['fusion'], 'full');
    });
    $('fusion-scalar').addEventListener('change', (e) => {
      this.s.fusion.field = e.target.value;
      this.syncVoi();
      if (this.s.fusion.enabled) this.app.change(['fusion'], 'full');
    });
    $('fusion-preset').addEventListener('change', (e) => {
      // "custom": the editor's points; a preset: placed by the server.
      this.s.fusion.preset = e.target.value === 'custom' ? null : e.target.value;
      if (this.s.fusion.enabled) this.app.change(['fusion'], 'full');
    });
    $('fusion-color').addEventListener('input', (e) => this.fusionTf.setSelectedColor(fromHex(e.target.value), true));
    $('fusion-color').addEventListener('change', (e) => this.fusionTf.setSelectedColor(fromHex(e.target.value), false));
    $('surface-on').addEventListener('change', (e) => {
      this.s.surface.enabled = e.target.checked;
      this.app.change(['surface'], 'full');
    });
  }

  syncVoiOut() {
    $('voi-min-out').textContent = fmt(this.s.voi.min);
    $('voi-max-out').textContent = fmt(this.s.voi.max);
  }

  // The scene's scalar named `name` (scene_info.scalars), or none.
  scalar(name) {
    return sceneScalars(this.app.sceneInfo || {}).find((x) => x.name === name) || null;
  }

  syncVoi() {
    const s = this.s, info = this.app.sceneInfo || {};
    const scalars = sceneScalars(info);
    for (const [id, field] of [['voi-scalar', s.voi.field], ['fusion-scalar', s.fusion.field]]) {
      const sel = $(id);
      sel.replaceChildren(...scalars.map((x) => new Option(x.name, x.name)));
      sel.value = field;
    }
    const sc = this.scalar(s.voi.field);
    for (const id of ['voi-on', 'voi-scalar', 'voi-min', 'voi-max', 'fusion-on', 'fusion-scalar', 'fusion-preset',
      'fusion-color']) {
      $(id).disabled = !scalars.length;
    }
    if (sc) {
      const step = (sc.max - sc.min) / 1000 || 0.001;
      for (const id of ['voi-min', 'voi-max']) {
        Object.assign($(id), { min: String(sc.min), max: String(sc.max), step: String(step) });
      }
      $('voi-min').value = String(s.voi.min);
      $('voi-max').value = String(s.voi.max);
      $('voi-field').textContent = `in [${fmt(sc.min)}, ${fmt(sc.max)}]`;
    } else {
      $('voi-field').textContent = scalars.length ? `no scalar "${s.voi.field}" here` : 'this scene offers no scalar';
    }
    drawScalarHistogram($('voi-hist'), sc, [s.voi.min, s.voi.max]);
    const fs = this.scalar(s.fusion.field);
    this.fusionTf.setHistogram(fs ? fs.histogram : []);
    this.fusionTf.setPoints(s.fusion.color, s.fusion.alpha);
    s.fusion.color = this.fusionTf.color;  // the editor owns the arrays from here on
    s.fusion.alpha = this.fusionTf.alpha;
    $('voi-on').checked = s.voi.enabled;
    this.syncVoiOut();
    $('fusion-on').checked = s.fusion.enabled;
    $('fusion-preset').value = s.fusion.preset ?? 'custom';
    const hasSurface = (info.fields || []).includes('surface');
    $('surface-on').disabled = !hasSurface;
    $('surface-on').checked = s.surface.enabled && hasSurface;
    $('surface-note').textContent = hasSurface ? '' : 'this scene has none';
  }

  // ---- Meshes: context geometry and clip solids ----
  bindMeshes() {
    const cg = () => this.s.clipGeometry;
    const send = () => this.app.change(['clip_geometry'], 'full');
    $('mc-on').addEventListener('change', (e) => {
      // One clip_geometry: a mesh in place of the time volume.
      Object.assign(cg(), { enabled: e.target.checked, mesh: e.target.checked ? $('mc-mesh').value : '' });
      this.syncMeshes();
      this.syncClipGeometry();
      send();
    });
    $('mc-mesh').addEventListener('change', (e) => { if (cg().mesh) { cg().mesh = e.target.value; send(); } });
    // Method and side are the one clip_geometry's: sent while the mesh clips, shown by both panels.
    $('mc-method').addEventListener('change', (e) => {
      cg().method = e.target.value;
      this.syncClipGeometry();
      if (cg().enabled && cg().mesh) send();
    });
    $('mc-keep').addEventListener('change', (e) => {
      cg().keep = e.target.value;
      this.syncClipGeometry();
      if (cg().enabled && cg().mesh) send();
    });
  }

  /** One row per scene mesh: shown, colour, opacity. */
  syncMeshes() {
    const info = this.app.sceneInfo || {};
    const meshes = info.meshes || [];
    const rows = [];
    for (const m of meshes) {
      const st = this.s.meshes[m.name];
      if (!st) continue;
      const on = el('input', { type: 'checkbox', checked: st.enabled, className: 'mesh-on', title: `show ${m.name}` });
      const colour = el('input', { type: 'color', value: toHex(st.color), className: 'mesh-colour' });
      const opacity = el('input', { type: 'range', min: '0.05', max: '1', step: '0.05', value: String(st.opacity),
        className: 'mesh-opacity', title: 'opacity' });
      on.addEventListener('change', () => { st.enabled = on.checked; this.app.changeMesh(m.name); });
      colour.addEventListener('input', () => { st.color = fromHex(colour.value); if (st.enabled) this.app.changeMesh(m.name, 'interactive'); });
      colour.addEventListener('change', () => { st.color = fromHex(colour.value); if (st.enabled) this.app.changeMesh(m.name); });
      onSlide(opacity, (interactive) => {
        st.opacity = Number(opacity.value);
        if (st.enabled) this.app.changeMesh(m.name, interactive ? 'interactive' : 'full');
      });
      const label = el('label', { text: m.name, title: `${m.triangles} triangles, ${m.closed ? 'closed' : 'open'}` });
      const row = el('span', { class: 'row mesh-row' }, [on, colour, opacity]);
      row.dataset.mesh = m.name;
      rows.push(label, row);
    }
    $('mesh-list').replaceChildren(...rows);
    $('mesh-note').textContent = meshes.length ? '' : 'this scene names no mesh file';
    const solids = meshes.filter((m) => m.clip);
    $('mc-block').hidden = !solids.length;
    const g = this.s.clipGeometry;
    $('mc-mesh').replaceChildren(...solids.map((m) => new Option(m.name, m.name)));
    if (g.mesh) $('mc-mesh').value = g.mesh;
    $('mc-on').checked = g.enabled && !!g.mesh;
    $('mc-method').value = g.method;
    $('mc-keep').value = g.keep;
  }

  // ---- Animation and clip geometry ----
  bindAnimation() {
    $('anim-mode').addEventListener('change', (e) => this.app.setAnimationMode(e.target.value));
    $('anim-style').addEventListener('change', (e) => {
      this.s.animation.style = e.target.value;
      if (this.s.animation.mode === 'lut') this.app.change(['animation'], 'full');
    });
    $('anim-fps').addEventListener('change', (e) => {
      const v = Number(e.target.value);
      this.s.animation.fps = Number.isFinite(v) && v > 0 ? Math.min(60, v) : 8;
      e.target.value = String(this.s.animation.fps);
    });
    onSlide($('anim-frame'), (interactive) => {
      this.app.setAnimationFrame(Number($('anim-frame').value), interactive ? 'anim' : 'full');
    });
    $('anim-play').addEventListener('click', () => this.app.togglePlay());

    const cg = () => this.s.clipGeometry;
    const send = () => this.app.change(['clip_geometry'], 'full');
    $('cg-on').addEventListener('change', (e) => {
      // A time volume in place of a mesh.
      Object.assign(cg(), { enabled: e.target.checked, mesh: '' });
      this.syncMeshes();
      send();
    });
    $('cg-method').addEventListener('change', (e) => {
      cg().method = e.target.value;
      this.syncMeshes();
      if (cg().enabled && !cg().mesh) send();
    });
    $('cg-keep').addEventListener('change', (e) => {
      cg().keep = e.target.value;
      this.syncMeshes();
      if (cg().enabled && !cg().mesh) send();
    });
    $('cg-join').addEventListener('change', (e) => {
      cg().join = e.target.value;
      this.syncClipGeometry();
      if (cg().enabled) send();
    });
    const slide = (id, key) => onSlide($(id), (interactive) => {
      cg()[key] = Number($(id).value);
      this.syncClipGeometry();
      if (!interactive && cg().enabled) send();
    });
    slide('cg-volume', 'volume');
    slide('cg-width', 'width');

    // Time surfaces as geometry: every k-th surface, or one closed volume.
    const tg = () => this.s.timeGeometry;
    const sendTg = () => {
      // The surfaces animation's frame count follows what is shown.
      const a = this.s.animation;
      a.frame = Math.min(a.frame, this.app.frameCount() - 1);
      this.app.change(a.mode === 'surfaces' ? ['time_geometry', 'animation'] : ['time_geometry'], 'full');
    };
    $('tg-on').addEventListener('change', (e) => { tg().enabled = e.target.checked; this.syncTimeGeometry(); sendTg(); });
    $('tg-show').addEventListener('change', (e) => {
      tg().show = e.target.value;
      this.syncTimeGeometry();
      if (tg().enabled) sendTg();
    });
    $('tg-join').addEventListener('change', (e) => {
      tg().join = e.target.value;
      this.syncTimeGeometry();
      if (tg().enabled) sendTg();
    });
    const tgSlide = (id, key) => onSlide($(id), (interactive) => {
      tg()[key] = Number($(id).value);
      this.syncTimeGeometry();
      if (tg().enabled) {
        if (interactive) this.app.change(['time_geometry'], 'interactive'); else sendTg();
      }
    });
    $('tg-colouring').addEventListener('change', (e) => {
      tg().color = e.target.value === 'one' ? fromHex($('tg-colour').value) : null;
      this.syncTimeGeometry();
      if (tg().enabled) sendTg();
    });
    $('tg-colour').addEventListener('change', (e) => {
      if (!tg().color) return;  // by time: the colour waits until "one colour" is chosen
      tg().color = fromHex(e.target.value);
      if (tg().enabled) sendTg();
    });
    tgSlide('tg-every', 'every');
    tgSlide('tg-volume', 'volume');
    tgSlide('tg-width', 'width');
    tgSlide('tg-opacity', 'opacity');
  }

  syncTimeGeometry() {
    const g = this.s.timeGeometry, tv = this.app.sceneInfo?.time_volumes || 0;
    const box = g.join === 'box', volume = g.show === 'volume';
    g.every = Math.max(1, Math.min(g.every, Math.max(1, tv)));
    g.volume = Math.max(0, Math.min(g.volume, box ? tv : Math.max(0, tv - 1)));
    g.width = box ? 1 : Math.max(1, Math.min(g.width, tv - g.volume));
    $('tg-on').checked = g.enabled;
    $('tg-show').value = g.show;
    $('tg-join').value = g.join;
    $('tg-join').disabled = !volume;
    Object.assign($('tg-every'), { max: String(Math.max(1, tv)), disabled: volume });
    $('tg-every').value = String(g.every);
    $('tg-every-out').textContent = String(g.every);
    Object.assign($('tg-volume'), { max: String(box ? tv : Math.max(0, tv - 1)), disabled: !volume });
    $('tg-volume').value = String(g.volume);
    $('tg-volume-out').textContent = String(g.volume);
    Object.assign($('tg-width'), { max: String(Math.max(1, tv - g.volume)), disabled: !volume || box });
    $('tg-width').value = String(g.width);
    $('tg-width-out').textContent = String(g.width);
    $('tg-opacity').value = String(g.opacity);
    $('tg-opacity-out').textContent = String(g.opacity);
    $('tg-colouring').value = g.color ? 'one' : 'time';
    if (g.color) $('tg-colour').value = toHex(g.color);
    $('tg-colour').disabled = !g.color;
  }

  syncAnimation() {
    const s = this.s, tv = this.app.sceneInfo?.time_volumes || 0;
    const a = s.animation;
    // lut, clip and surfaces need time surfaces; the LUT shift works on every scene.
    for (const o of $('anim-mode').options) o.hidden = o.disabled = o.value !== 'off' && o.value !== 'shift' && tv === 0;
    $('anim-mode').value = a.mode;
    $('anim-style').value = a.style;
    $('anim-style').disabled = a.mode !== 'lut';
    $('anim-fps').value = String(a.fps);
    const n = this.app.frameCount();
    $('anim-frame').max = String(Math.max(0, n - 1));
    $('anim-frame').value = String(a.frame);
    $('anim-frame').disabled = a.mode === 'off';
    $('anim-frame-out').textContent = String(a.frame);
    $('anim-play').textContent = a.playing ? 'Pause' : 'Play';
    $('anim-play').classList.toggle('on', a.playing);
    $('cg-block').hidden = tv === 0;
    $('tg-block').hidden = tv === 0;
    this.syncClipGeometry();
    this.syncTimeGeometry();
  }

  syncClipGeometry() {
    const g = this.s.clipGeometry, tv = this.app.sceneInfo?.time_volumes || 0;
    const box = g.join === 'box';
    // Surfaces 0 .. tv: between two (volume + width <= tv), or one joined with the box.
    g.volume = Math.max(0, Math.min(g.volume, box ? tv : Math.max(0, tv - 1)));
    g.width = box ? 1 : Math.max(1, Math.min(g.width, tv - g.volume));
    $('cg-on').checked = g.enabled && !g.mesh;
    $('cg-method').value = g.method;
    $('cg-keep').value = g.keep;
    $('cg-join').value = g.join;
    Object.assign($('cg-volume'), { max: String(box ? tv : Math.max(0, tv - 1)) });
    $('cg-volume').value = String(g.volume);
    $('cg-volume-out').textContent = String(g.volume);
    Object.assign($('cg-width'), { max: String(Math.max(1, tv - g.volume)) });
    $('cg-width').value = String(g.width);
    $('cg-width').disabled = box;
    $('cg-width-out').textContent = String(g.width);
  }

  // ---- Scene ----
  setSceneList(list) {
    const sel = $('scene');
    sel.replaceChildren(...list.scenes.map((e) => el('option', {
      value: e.name, text: e.baked ? e.name : `${e.name} (bake)`,
      title: e.baked ? (e.loaded ? 'loaded: instant' : 'baked: loads from the cache') : 'not baked yet: loading bakes it first',
    })));
    sel.value = this.s.scene;
  }

  /** Every control from the state (after a scene change or an applied view). */
  syncAll() {
    const s = this.s, info = this.app.sceneInfo;
    const size = $('size');
    if (![...size.options].some((o) => o.value === s.sizeChoice)) {
      size.append(el('option', { value: s.sizeChoice, text: s.sizeChoice.replace('x', ' × ') }));
    }
    size.value = s.sizeChoice;
    $('method').value = s.method;
    $('spacing').value = String(s.spacing);
    $('spacing-out').textContent = String(s.spacing);
    this.syncCamera();
    this.syncTf();
    this.renderClipList();
    this.syncArrows();
    this.syncVoi();
    this.syncMeshes();
    this.syncAnimation();
    if (info) {
      $('scene-info').textContent = `${info.name}: ${info.dims.join(' × ')} voxels; fields ${(info.fields || []).join(', ')}` +
        (info.time_volumes ? `; ${info.time_volumes} time volumes` : '');
      if (![...$('scene').options].some((o) => o.value === info.name)) {
        $('scene').append(el('option', { value: info.name, text: info.name }));
      }
      $('scene').value = info.name;
    }
  }
}
