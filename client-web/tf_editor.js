// Transfer-function editor (paper §4, Fig. 3): the scene's LIC histogram, the opacity
// points as a polyline with handles above, the colour points as markers on a colour strip
// below. Intensity x runs 0..255 left to right; opacity (per voxel length) 0..1 upwards.

const MAX_POINTS = 256;  // per list, the protocol's limit
const PAD = 8;          // CSS px around the plot, so that end handles stay grabbable
const STRIP_H = 18;     // colour strip height
const GAP = 10;         // between the opacity area and the strip
const HANDLE_R = 5;     // handle radius, and the pick distance (a little more)

const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));

/** Linear interpolation of points [x, ...values] at x, held beyond the ends. */
export function interpolate(points, x) {
  if (x <= points[0][0]) return points[0].slice(1);
  for (let i = 1; i < points.length; ++i) {
    const a = points[i - 1], b = points[i];
    if (x <= b[0]) {
      const t = b[0] > a[0] ? (x - a[0]) / (b[0] - a[0]) : 1;
      return a.slice(1).map((v, k) => v + t * (b[k + 1] - v));
    }
  }
  return points[points.length - 1].slice(1);
}

export const toHex = (rgb) => '#' + rgb.map((v) => Math.round(clamp(v, 0, 1) * 255).toString(16).padStart(2, '0')).join('');
export const fromHex = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16) / 255);

export class TfEditor {
  /**
   * onChange(interactive): the points changed (interactive while a drag goes on, false at
   * its end). onSelect(rgb): the selected colour point, for the colour input.
   */
  constructor(canvas, { onChange, onSelect }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.onChange = onChange;
    this.onSelect = onSelect;
    this.color = [[0, 0, 0, 0], [255, 1, 1, 1]];
    this.alpha = [[0, 0], [255, 0.5]];
    this.histogram = [];
    this.log = true;
    this.selected = 0;   // index into color
    this.drag = null;    // {list: 'alpha'|'color', index, moved}
    canvas.addEventListener('pointerdown', (e) => this.down(e));
    canvas.addEventListener('pointermove', (e) => this.move(e));
    canvas.addEventListener('pointerup', (e) => this.up(e));
    canvas.addEventListener('pointercancel', (e) => this.up(e));
    canvas.addEventListener('dblclick', (e) => this.dblclick(e));
    canvas.addEventListener('contextmenu', (e) => e.preventDefault());
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  setPoints(color, alpha) {
    this.color = color.map((p) => [...p]);
    this.alpha = alpha.map((p) => [...p]);
    this.selected = clamp(this.selected, 0, this.color.length - 1);
    this.draw();
    this.onSelect?.(this.color[this.selected].slice(1));
  }

  setHistogram(h) {
    this.histogram = Array.isArray(h) ? h : [];
    this.draw();
  }

  setLog(on) {
    this.log = on;
    this.draw();
  }

  /** Colour of the selected point from the colour input. */
  setSelectedColor(rgb, interactive) {
    const p = this.color[this.selected];
    if (!p) return;
    p[1] = rgb[0]; p[2] = rgb[1]; p[3] = rgb[2];
    this.draw();
    this.onChange(interactive);
  }

  // ---- geometry (CSS px) ----
  layout() {
    const w = this.canvas.clientWidth || 300, h = this.canvas.clientHeight || 170;
    const left = PAD, right = w - PAD;
    const stripBottom = h - PAD, stripTop = stripBottom - STRIP_H;
    return { w, h, left, right, top: PAD, bottom: stripTop - GAP, stripTop, stripBottom };
  }
  xToPx(x, L) { return L.left + (x / 255) * (L.right - L.left); }
  pxToX(px, L) { return clamp(((px - L.left) / (L.right - L.left)) * 255, 0, 255); }
  aToPx(a, L) { return L.bottom - a * (L.bottom - L.top); }
  pxToA(py, L) { return clamp((L.bottom - py) / (L.bottom - L.top), 0, 1); }

  /** Where handle `i` of list 'alpha' or 'color' is drawn, in client (viewport) pixels. */
  handlePosition(list, i) {
    const L = this.layout();
    const r = this.canvas.getBoundingClientRect();
    const p = (list === 'alpha' ? this.alpha : this.color)[i];
    const y = list === 'alpha' ? this.aToPx(p[1], L) : 0.5 * (L.stripTop + L.stripBottom);
    return { x: r.left + this.xToPx(p[0], L), y: r.top + y };
  }

  pos(e) {
    const r = this.canvas.getBoundingClientRect();
    return { x: e.clientX - r.left, y: e.clientY - r.top };
  }

  /** Nearest point of a list within the pick radius, or -1. */
  hit(list, p, L) {
    let best = -1, bestD = HANDLE_R + 4;
    if (list === 'alpha') {
      this.alpha.forEach((q, i) => {
        const d = Math.hypot(this.xToPx(q[0], L) - p.x, this.aToPx(q[1], L) - p.y);
        if (d <= bestD) { best = i; bestD = d; }
      });
    } else if (p.y >= L.stripTop - 6 && p.y <= L.stripBottom + 6) {
      this.color.forEach((q, i) => {
        const d = Math.abs(this.xToPx(q[0], L) - p.x);
        if (d <= bestD) { best = i; bestD = d; }
      });
    }
    return best;
  }

  down(e) {
    if (e.button !== 0) return;
    const L = this.layout(), p = this.pos(e);
    const inStrip = p.y >= L.stripTop - 6;
    let list = inStrip ? 'color' : 'alpha';
    let i = this.hit(list, p, L);
    if (i < 0) {
      // A click on empty space adds a point there (sorted in) and drags it at once.
      const x = this.pxToX(p.x, L);
      if (inStrip) {
        const rgb = interpolate(this.color, x);
        i = this.insert(this.color, [x, ...rgb]);
      } else {
        i = this.insert(this.alpha, [x, this.pxToA(p.y, L)]);
      }
      this.drag = { list, index: i, moved: true };
      this.onChange(true);
    } else {
      this.drag = { list, index: i, moved: false };
    }
    if (list === 'color') {
      this.selected = i;
      this.onSelect?.(this.color[i].slice(1));
    }
    this.canvas.setPointerCapture(e.pointerId);
    this.draw();
    e.preventDefault();
  }

  insert(points, p) {
    // The protocol takes at most 256 points a list: beyond, the nearest point moves instead.
    if (points.length >= MAX_POINTS) {
      let near = 0;
      points.forEach((q, k) => { if (Math.abs(q[0] - p[0]) < Math.abs(points[near][0] - p[0])) near = k; });
      return near;
    }
    let i = points.findIndex((q) => q[0] > p[0]);
    if (i < 0) i = points.length;
    points.splice(i, 0, p);
    return i;
  }

  move(e) {
    if (!this.drag) return;
    const L = this.layout(), p = this.pos(e);
    const pts = this.drag.list === 'alpha' ? this.alpha : this.color;
    const i = this.drag.index;
    // Clamped between its neighbours: the points stay sorted (equal x makes a step).
    const lo = i > 0 ? pts[i - 1][0] : 0, hi = i < pts.length - 1 ? pts[i + 1][0] : 255;
    pts[i][0] = clamp(this.pxToX(p.x, L), lo, hi);
    if (this.drag.list === 'alpha') pts[i][1] = this.pxToA(p.y, L);
    this.drag.moved = true;
    this.draw();
    this.onChange(true);
  }

  up(e) {
    if (!this.drag) return;
    const moved = this.drag.moved;
    this.drag = null;
    if (this.canvas.hasPointerCapture(e.pointerId)) this.canvas.releasePointerCapture(e.pointerId);
    if (moved) this.onChange(false);
  }

  dblclick(e) {
    const L = this.layout(), p = this.pos(e);
    const list = p.y >= L.stripTop - 6 ? 'color' : 'alpha';
    const pts = list === 'alpha' ? this.alpha : this.color;
    const i = this.hit(list, p, L);
    if (i < 0 || pts.length <= 1) return;  // at least one point stays in each list
    pts.splice(i, 1);
    if (list === 'color') {
      this.selected = clamp(this.selected >= i ? this.selected - 1 : this.selected, 0, this.color.length - 1);
      this.onSelect?.(this.color[this.selected].slice(1));
    }
    this.draw();
    this.onChange(false);
  }

  // ---- drawing ----
  draw() {
    const c = this.canvas, ctx = this.ctx, L = this.layout();
    const dpr = window.devicePixelRatio || 1;
    const W = Math.round(L.w * dpr), H = Math.round(L.h * dpr);
    if (c.width !== W || c.height !== H) { c.width = W; c.height = H; }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, L.w, L.h);
    ctx.fillStyle = '#15171c';
    ctx.fillRect(L.left, L.top, L.right - L.left, L.bottom - L.top);

    // Histogram; bin 0 (outside the volume of interest) is left out of the scale.
    const h = this.histogram;
    if (h.length === 256) {
      const f = this.log ? (v) => Math.log1p(v) : (v) => v;
      let mx = 0;
      for (let i = 1; i < 256; ++i) mx = Math.max(mx, f(h[i]));
      if (mx > 0) {
        ctx.fillStyle = '#3b4252';
        const bw = (L.right - L.left) / 256;
        for (let i = 0; i < 256; ++i) {
          const v = Math.min(1, f(h[i]) / mx) * (L.bottom - L.top);
          ctx.fillRect(L.left + i * bw, L.bottom - v, Math.max(1, bw), v);
        }
      }
    }

    const grad = () => {
      const g = ctx.createLinearGradient(L.left, 0, L.right, 0);
      for (const p of this.color) g.addColorStop(p[0] / 255, toHex(p.slice(1)));
      return g;
    };

    // The area under the opacity curve in the table's colours.
    ctx.beginPath();
    ctx.moveTo(L.left, L.bottom);
    ctx.lineTo(L.left, this.aToPx(this.alpha[0][1], L));
    for (const p of this.alpha) ctx.lineTo(this.xToPx(p[0], L), this.aToPx(p[1], L));
    ctx.lineTo(L.right, this.aToPx(this.alpha[this.alpha.length - 1][1], L));
    ctx.lineTo(L.right, L.bottom);
    ctx.closePath();
    ctx.globalAlpha = 0.35;
    ctx.fillStyle = grad();
    ctx.fill();
    ctx.globalAlpha = 1;

    ctx.beginPath();
    ctx.moveTo(L.left, this.aToPx(this.alpha[0][1], L));
    for (const p of this.alpha) ctx.lineTo(this.xToPx(p[0], L), this.aToPx(p[1], L));
    ctx.lineTo(L.right, this.aToPx(this.alpha[this.alpha.length - 1][1], L));
    ctx.strokeStyle = '#e5c07b';
    ctx.lineWidth = 1.5;
    ctx.stroke();
    for (const p of this.alpha) {
      ctx.beginPath();
      ctx.arc(this.xToPx(p[0], L), this.aToPx(p[1], L), HANDLE_R, 0, 2 * Math.PI);
      ctx.fillStyle = '#e5c07b';
      ctx.fill();
      ctx.strokeStyle = '#111';
      ctx.lineWidth = 1;
      ctx.stroke();
    }

    // Colour strip and its markers; the selected one outlined in white.
    ctx.fillStyle = grad();
    ctx.fillRect(L.left, L.stripTop, L.right - L.left, L.stripBottom - L.stripTop);
    this.color.forEach((p, i) => {
      const x = this.xToPx(p[0], L);
      ctx.fillStyle = toHex(p.slice(1));
      ctx.fillRect(x - 4, L.stripTop - 4, 8, L.stripBottom - L.stripTop + 8);
      ctx.strokeStyle = i === this.selected ? '#ffffff' : '#777';
      ctx.lineWidth = i === this.selected ? 2 : 1;
      ctx.strokeRect(x - 4, L.stripTop - 4, 8, L.stripBottom - L.stripTop + 8);
    });
  }
}
