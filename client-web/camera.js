// Camera math of the viewer: orbit / pan / zoom on the client's copy of the session's
// camera, the ray through a pixel and its entry into the scene box. The conventions are the
// renderer's (renderer/src/view_state.cpp camera_ray, glm::lookAt with a vertical fov), so
// that a double-click picks the point the server drew under the cursor.

export const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
export const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
export const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
export const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
export const length = (a) => Math.hypot(a[0], a[1], a[2]);
export function normalize(a) {
  const l = length(a);
  return l > 0 ? scale(a, 1 / l) : [0, 0, 0];
}

export function cloneCamera(c) {
  return {
    eye: [...c.eye], target: [...c.target], up: [...c.up], fov_deg: c.fov_deg,
    projection: c.projection, ortho_height: c.ortho_height,
  };
}

/** The scene's box [origin, origin + dims * spacing] from a scene_info. */
export function sceneBox(info) {
  const lo = [...info.origin];
  const hi = [0, 1, 2].map((i) => info.origin[i] + info.dims[i] * info.spacing[i]);
  return { lo, hi, centre: scale(add(lo, hi), 0.5), extent: sub(hi, lo) };
}

/** The camera scene_info states (the scene's first camera). */
export function sceneCamera(info) {
  const c = info.camera;
  return {
    eye: [...c.eye], target: [...c.target], up: [...c.up], fov_deg: c.fov_deg, projection: c.projection,
    ortho_height: c.ortho_height,
  };
}

/** The camera's orthonormal frame: forward, right, true up (as glm::lookAt builds it). */
export function basis(cam) {
  const f = normalize(sub(cam.target, cam.eye));
  const r = normalize(cross(f, cam.up));
  const u = cross(r, f);
  return { f, r, u };
}

/**
 * Turntable orbit around the target: horizontal motion turns about the camera's up vector,
 * vertical motion changes the elevation, kept a little away from the poles so that up never
 * becomes parallel to the view direction (which the server refuses as bad_view).
 */
export function orbit(cam, dxPx, dyPx, radPerPx = 0.008) {
  const U = normalize(cam.up);
  const o = sub(cam.eye, cam.target);
  const dist = length(o);
  let along = dot(o, U) / dist;
  let h = sub(o, scale(U, dot(o, U)));
  if (length(h) < 1e-9 * dist) h = basis(cam).r;  // looking straight along up: any horizontal
  h = normalize(h);
  const yaw = -dxPx * radPerPx;
  // Rodrigues about U (h is perpendicular to U).
  h = add(scale(h, Math.cos(yaw)), scale(cross(U, h), Math.sin(yaw)));
  const eps = 0.02;
  const phi = Math.min(Math.PI - eps, Math.max(eps, Math.acos(Math.max(-1, Math.min(1, along))) - dyPx * radPerPx));
  const no = add(scale(U, Math.cos(phi) * dist), scale(h, Math.sin(phi) * dist));
  return { ...cloneCamera(cam), eye: add(cam.target, no) };
}

/** World units per CSS pixel at the target's depth, for a view heightPx pixels tall. */
export function worldPerPixel(cam, heightPx) {
  if (cam.projection === 'orthographic') return cam.ortho_height / heightPx;
  const dist = length(sub(cam.eye, cam.target));
  return (2 * dist * Math.tan((cam.fov_deg * Math.PI) / 360)) / heightPx;
}

/** Moves eye and target so that the scene follows the pointer. */
export function pan(cam, dxPx, dyPx, heightPx) {
  const { r, u } = basis(cam);
  const s = worldPerPixel(cam, heightPx);
  const d = add(scale(r, -dxPx * s), scale(u, dyPx * s));
  return { ...cloneCamera(cam), eye: add(cam.eye, d), target: add(cam.target, d) };
}

/** factor > 1 moves away (perspective: dolly; orthographic: a larger visible height). */
export function zoom(cam, factor, minDist) {
  const c = cloneCamera(cam);
  if (cam.projection === 'orthographic') {
    c.ortho_height = Math.max(minDist, cam.ortho_height * factor);
    return c;
  }
  const o = sub(cam.eye, cam.target);
  const d = Math.max(minDist, length(o) * factor);
  c.eye = add(cam.target, scale(normalize(o), d));
  return c;
}

/** Ray through normalised device coordinates nx, ny in [-1, 1] (ny up). */
export function pixelRay(cam, aspect, nx, ny) {
  const { f, r, u } = basis(cam);
  if (cam.projection === 'orthographic') {
    const hh = 0.5 * cam.ortho_height, hw = hh * aspect;
    return { o: add(cam.eye, add(scale(r, nx * hw), scale(u, ny * hh))), d: f };
  }
  const ty = Math.tan((cam.fov_deg * Math.PI) / 360), tx = ty * aspect;
  return { o: [...cam.eye], d: normalize(add(f, add(scale(r, nx * tx), scale(u, ny * ty)))) };
}

/**
 * Entry parameter t >= 0 of the ray o + t d into the box [lo, hi] cut by the half-spaces
 * dot(n, x) >= offset of the clip planes (what the server keeps), or null for a miss.
 */
export function intersect(o, d, lo, hi, planes = []) {
  let t0 = 0, t1 = Infinity;
  for (let i = 0; i < 3; ++i) {
    if (Math.abs(d[i]) < 1e-15) {
      if (o[i] < lo[i] || o[i] > hi[i]) return null;
      continue;
    }
    let a = (lo[i] - o[i]) / d[i], b = (hi[i] - o[i]) / d[i];
    if (a > b) [a, b] = [b, a];
    t0 = Math.max(t0, a);
    t1 = Math.min(t1, b);
  }
  for (const p of planes) {
    const dn = dot(p.normal, d), on = dot(p.normal, o);
    if (Math.abs(dn) < 1e-15) {
      if (on < p.offset) return null;
      continue;
    }
    const t = (p.offset - on) / dn;
    if (dn > 0) t0 = Math.max(t0, t); else t1 = Math.min(t1, t);
  }
  return t0 <= t1 ? t0 : null;
}

/** Recentres on the picked point: target there, eye moved by the same translation. */
export function recentre(cam, point) {
  const d = sub(point, cam.target);
  return { ...cloneCamera(cam), eye: add(cam.eye, d), target: [...point] };
}

/** [min, max] of dot(n, corner) over the box's 8 corners: the offsets that cut it. */
export function offsetRange(n, lo, hi) {
  let mn = Infinity, mx = -Infinity;
  for (let k = 0; k < 8; ++k) {
    const p = [k & 1 ? hi[0] : lo[0], k & 2 ? hi[1] : lo[1], k & 4 ? hi[2] : lo[2]];
    const v = dot(n, p);
    mn = Math.min(mn, v);
    mx = Math.max(mx, v);
  }
  return [mn, mx];
}
