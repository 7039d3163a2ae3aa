// The client's view state as protocol messages, and as the view file that
// `vlic-server render SCENE --view VIEW.json` reads (protocol::decode_view: one key per
// message type, each decoded as that message, unknown keys refused). One set of builders
// serves both, so what is copied is what the session was sent.

const r4 = (v) => Math.round(v * 1e4) / 1e4;
const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));

export const VIEW_KEYS = ['camera', 'render', 'transfer_function', 'lut_shift', 'clip_plane', 'vector_plane',
  'voi', 'fusion', 'surface', 'clip_geometry', 'animation', 'time_geometry', 'meshes'];

/** The time animations the server runs (the others, the LUT shift, are the viewer's). */
export const SERVER_ANIMATIONS = ['lut', 'clip', 'surfaces'];

/** The surfaces 0, every, 2 every, ... up to `volumes` (the last one always). */
export function everySurface(every, volumes) {
  const out = [];
  const step = Math.max(1, Math.round(every));
  for (let k = 0; k <= volumes; k += step) out.push(k);
  if (out[out.length - 1] !== volumes) out.push(volumes);
  return out;
}

/** Transfer-function points as the server accepts them: rounded, clamped, sorted. */
export function tfPoints(tf) {
  const color = tf.color.map((p) => [r4(clamp(p[0], 0, 255)), r4(clamp(p[1], 0, 1)), r4(clamp(p[2], 0, 1)),
    r4(clamp(p[3], 0, 1))]).sort((a, b) => a[0] - b[0]);
  const alpha = tf.alpha.map((p) => [r4(clamp(p[0], 0, 255)), r4(clamp(p[1], 0, 1))]).sort((a, b) => a[0] - b[0]);
  return { color, alpha };
}

// The scalars voi and fusion can pick, each with its range and histogram: a server of one
// scalar sends only `scalar`.
export function sceneScalars(info) {
  if (Array.isArray(info.scalars) && info.scalars.length) return info.scalars;
  return info.scalar ? [info.scalar] : [];
}

// The scene's mesh files (scene_info.meshes) as the viewer's state starts them: by name,
// shown where the scene shows them, in its colour, opaque.
export function sceneMeshes(info) {
  const out = {};
  for (const m of info.meshes || []) {
    out[m.name] = { enabled: m.show !== false, color: (m.color || [0.8, 0.75, 0.7]).map(Number), opacity: 1 };
  }
  return out;
}

/** Message bodies (without v, id, type) of each aspect of the state, by message type. */
export const build = {
  camera(s) {
    const c = s.camera;
    const m = { eye: c.eye.map(Number), target: c.target.map(Number), up: c.up.map(Number), fov_deg: c.fov_deg,
      projection: c.projection };
    if (c.projection === 'orthographic') m.ortho_height = c.ortho_height;
    return m;
  },
  transfer_function(s) {
    return s.tf.preset ? { preset: s.tf.preset } : tfPoints(s.tf);
  },
  lut_shift(s) {
    return { shift: Math.round(s.lutShift) };
  },
  clip_plane(s) {
    return { planes: s.clipPlanes.map((p) => ({ normal: p.normal.map(Number), offset: Number(p.offset) })) };
  },
  vector_plane(s) {
    const a = s.arrows;
    if (!a.enabled) return { enabled: false };
    const m = {};
    if (a.attach !== null && a.attach < s.clipPlanes.length) m.attach = a.attach;
    else { m.point = a.point; m.normal = a.normal; }
    m.stride = Math.round(clamp(a.stride, 1, 64));
    m.min_length = Math.min(a.min_length, a.max_length);
    m.max_length = clamp(a.max_length, 1, 64);
    m.phase = r4(clamp(a.phase, 0, 1));
    return m;
  },
  voi(s) {
    const v = s.voi;
    return v.enabled ? { field: v.field, min: Math.min(v.min, v.max), max: Math.max(v.min, v.max) } : { enabled: false };
  },
  fusion(s) {
    const f = s.fusion;
    if (!f.enabled) return { enabled: false };
    return f.preset ? { field: f.field, preset: f.preset } : { field: f.field, ...tfPoints(f) };
  },
  surface(s) {
    return s.surface.enabled ? {} : { enabled: false };
  },
  // One mesh's message body but its name (`name` of s.meshes).
  mesh(s, name) {
    const m = s.meshes[name];
    if (!m.enabled) return { enabled: false };
    return { color: m.color.map((c) => r4(clamp(c, 0, 1))), opacity: r4(clamp(m.opacity, 0.05, 1)) };
  },
  clip_geometry(s) {
    const g = s.clipGeometry;
    if (!g.enabled) return { enabled: false };
    if (g.mesh) return { method: g.method, keep: g.keep, mesh: g.mesh };
    const m = { method: g.method, keep: g.keep, volume: g.volume, width: g.join === 'box' ? 1 : g.width };
    if (g.join === 'box') m.join = 'box';
    return m;
  },
  animation(s) {
    const a = s.animation;
    if (!SERVER_ANIMATIONS.includes(a.mode)) return { mode: 'off' };
    return { mode: a.mode, frame: a.frame, style: a.style };
  },
  time_geometry(s) {
    const g = s.timeGeometry;
    if (!g.enabled) return { enabled: false };
    const m = { show: g.show, opacity: r4(clamp(g.opacity, 0.05, 1)) };
    if (g.color) m.color = g.color.map((c) => r4(clamp(c, 0, 1)));
    if (g.show === 'volume') {
      Object.assign(m, { volume: g.volume, width: g.join === 'box' ? 1 : g.width });
      if (g.join === 'box') m.join = 'box';
    } else {
      m.surfaces = everySurface(g.every, s.timeVolumes || 0);
    }
    return m;
  },
};

/** The view file of the state: optional parts only when they are on. */
export function viewDoc(s) {
  const doc = {
    camera: build.camera(s),
    render: { width: s.renderSize[0], height: s.renderSize[1], method: s.method, spacing: s.spacing, format: 'png' },
    transfer_function: build.transfer_function(s),
    lut_shift: build.lut_shift(s),
    clip_plane: build.clip_plane(s),
  };
  if (s.arrows.enabled) doc.vector_plane = build.vector_plane(s);
  if (s.voi.enabled) doc.voi = build.voi(s);
  if (s.fusion.enabled) doc.fusion = build.fusion(s);
  if (s.surface.enabled) doc.surface = build.surface(s);
  if (s.clipGeometry.enabled) doc.clip_geometry = build.clip_geometry(s);
  if (SERVER_ANIMATIONS.includes(s.animation.mode)) doc.animation = build.animation(s);
  if (s.timeGeometry.enabled) doc.time_geometry = build.time_geometry(s);
  const names = Object.keys(s.meshes || {});
  if (names.length) doc.meshes = Object.fromEntries(names.map((n) => [n, build.mesh(s, n)]));
  return doc;
}

const isVec3 = (v) => Array.isArray(v) && v.length === 3 && v.every((x) => Number.isFinite(x));

/**
 * Applies a view file (from #view=) to the state. Returns the list of problems (shown to
 * the user); the parts that are readable are applied. `presets` maps preset names to
 * points (scene_info.presets) so that a preset stays editable.
 */
export function applyViewDoc(s, doc, presets) {
  const problems = [];
  if (!doc || typeof doc !== 'object' || Array.isArray(doc)) return ['view: not a JSON object'];
  for (const key of Object.keys(doc)) {
    if (!VIEW_KEYS.includes(key)) problems.push(`view.${key}: unknown field`);
  }
  const c = doc.camera;
  if (c) {
    for (const k of ['eye', 'target', 'up']) {
      if (c[k] !== undefined) {
        if (isVec3(c[k])) s.camera[k] = [...c[k]]; else problems.push(`view.camera.${k}: not 3 numbers`);
      }
    }
    if (Number.isFinite(c.fov_deg)) s.camera.fov_deg = c.fov_deg;
    if (c.projection === 'orthographic' || c.projection === 'perspective') s.camera.projection = c.projection;
    if (Number.isFinite(c.ortho_height) && c.ortho_height > 0) s.camera.ortho_height = c.ortho_height;
  }
  const r = doc.render;
  if (r) {
    if (Number.isInteger(r.width) && Number.isInteger(r.height)) s.sizeChoice = `${r.width}x${r.height}`;
    if (r.method === 'raycast' || r.method === 'slicing') s.method = r.method;
    if (Number.isFinite(r.spacing)) s.spacing = r.spacing;
  }
  const tf = doc.transfer_function;
  if (tf) {
    if (typeof tf.preset === 'string') {
      const p = presets?.[tf.preset];
      s.tf = p ? { color: p.color.map((q) => [...q]), alpha: p.alpha.map((q) => [...q]), preset: null }
        : { ...s.tf, preset: tf.preset };
    } else if (Array.isArray(tf.color) && Array.isArray(tf.alpha) && tf.color.length && tf.alpha.length) {
      s.tf = { color: tf.color.map((q) => [...q]), alpha: tf.alpha.map((q) => [...q]), preset: null };
    } else {
      problems.push('view.transfer_function: needs a preset or color and alpha points');
    }
  }
  if (doc.lut_shift && Number.isFinite(doc.lut_shift.shift)) s.lutShift = Math.round(doc.lut_shift.shift);
  if (doc.clip_plane && Array.isArray(doc.clip_plane.planes)) {
    s.clipPlanes = doc.clip_plane.planes.filter((p) => p && isVec3(p.normal) && Number.isFinite(p.offset))
      .slice(0, 6).map((p) => ({ normal: [...p.normal], offset: p.offset }));
  }
  const v = doc.vector_plane;
  if (v && v.enabled !== false) {
    const a = s.arrows;
    a.enabled = true;
    a.attach = Number.isInteger(v.attach) ? v.attach : null;
    if (isVec3(v.point)) a.point = [...v.point];
    if (isVec3(v.normal)) a.normal = [...v.normal];
    for (const k of ['stride', 'min_length', 'max_length', 'phase']) if (Number.isFinite(v[k])) a[k] = v[k];
  }
  if (doc.voi && doc.voi.enabled !== false && Number.isFinite(doc.voi.min) && Number.isFinite(doc.voi.max)) {
    Object.assign(s.voi, { enabled: true, min: doc.voi.min, max: doc.voi.max });
    // The server checks the name against the scene's scalars (a wrong one is shown as its
    // error); without one the protocol means the speed.
    s.voi.field = typeof doc.voi.field === 'string' ? doc.voi.field : 'speed';
  }
  if (doc.fusion && doc.fusion.enabled !== false) {
    s.fusion.enabled = true;
    s.fusion.field = typeof doc.fusion.field === 'string' ? doc.fusion.field : 'speed';
    const f = doc.fusion;
    if (typeof f.preset === 'string') {
      s.fusion.preset = f.preset;
    } else if (Array.isArray(f.color) && Array.isArray(f.alpha) && f.color.length && f.alpha.length) {
      Object.assign(s.fusion, { preset: null, color: f.color.map((q) => [...q]), alpha: f.alpha.map((q) => [...q]) });
    } else {
      problems.push('view.fusion: neither a preset nor color and alpha points');
    }
  }
  if (doc.surface && doc.surface.enabled !== false) s.surface.enabled = true;
  const g = doc.clip_geometry;
  if (g && g.enabled !== false) {
    Object.assign(s.clipGeometry, { enabled: true });
    if (g.method === 'stencil' || g.method === 'texture') s.clipGeometry.method = g.method;
    if (g.keep === 'inside' || g.keep === 'outside') s.clipGeometry.keep = g.keep;
    if (Number.isInteger(g.volume)) s.clipGeometry.volume = g.volume;
    if (Number.isInteger(g.width)) s.clipGeometry.width = g.width;
    if (g.join === 'box' || g.join === 'surfaces') s.clipGeometry.join = g.join;
    s.clipGeometry.mesh = typeof g.mesh === 'string' ? g.mesh : '';
  }
  if (doc.meshes && typeof doc.meshes === 'object') {
    for (const [name, m] of Object.entries(doc.meshes)) {
      const mine = s.meshes?.[name];
      if (!mine || !m || typeof m !== 'object') {
        problems.push(`view.meshes.${name}: this scene has no such mesh`);
        continue;
      }
      mine.enabled = m.enabled !== false;
      if (isVec3(m.color)) mine.color = m.color.map((c) => clamp(c, 0, 1));
      if (Number.isFinite(m.opacity)) mine.opacity = clamp(m.opacity, 0.05, 1);
    }
  }
  const tg = doc.time_geometry;
  if (tg && tg.enabled !== false) {
    const t = s.timeGeometry;
    t.enabled = true;
    if (tg.show === 'volume' || tg.show === 'surfaces') t.show = tg.show;
    if (Number.isFinite(tg.opacity)) t.opacity = clamp(tg.opacity, 0.05, 1);
    if (Number.isInteger(tg.volume)) t.volume = tg.volume;
    if (Number.isInteger(tg.width)) t.width = tg.width;
    if (tg.join === 'box' || tg.join === 'surfaces') t.join = tg.join;
    // A list is read back as its step (this viewer shows every k-th surface from the seed,
    // and the last): one of another form is refused with a problem, showing them all.
    const list = tg.surfaces;
    if (Array.isArray(list) && list.length) {
      const step = list.length > 1 ? list[1] - list[0] : 0;
      const regular = step >= 1 && list.every(Number.isInteger) && list[0] === 0 &&
        list.every((k, i) => i === 0 || k - list[i - 1] === step || (i === list.length - 1 && k - list[i - 1] < step && k > list[i - 1]));
      if (regular) t.every = step;
      else problems.push('view.time_geometry.surfaces: this viewer shows every k-th surface from the seed; showing all');
    }
    if (isVec3(tg.color)) t.color = tg.color.map((c) => clamp(c, 0, 1));
    else if (tg.color !== undefined) problems.push('view.time_geometry.color: not 3 numbers');
  }
  const an = doc.animation;
  if (an && SERVER_ANIMATIONS.includes(an.mode)) {
    s.animation.mode = an.mode;
    if (Number.isInteger(an.frame)) s.animation.frame = an.frame;
    if (an.style === 'colour' || an.style === 'color' || an.style === 'opacity') {
      s.animation.style = an.style === 'opacity' ? 'opacity' : 'colour';
    }
  } else if (an && an.mode === 'arrows' && s.arrows) {
    // The server's arrows animation: the viewer animates the arrows' length itself.
    s.arrows.animate = true;
  }
  return problems;
}

// base64url of UTF-8 text (RFC 4648 §5, no padding): the #view= link.
export function toBase64Url(text) {
  const bytes = new TextEncoder().encode(text);
  let bin = '';
  for (const b of bytes) bin += String.fromCharCode(b);
  return btoa(bin).replace(/\+/g, '-').replace(/\//g, '_').replace(/=+$/, '');
}

export function fromBase64Url(s) {
  const b64 = s.replace(/-/g, '+').replace(/_/g, '/') + '==='.slice((s.length + 3) % 4);
  const bin = atob(b64);
  const bytes = Uint8Array.from(bin, (ch) => ch.charCodeAt(0));
  return new TextDecoder().decode(bytes);
}
