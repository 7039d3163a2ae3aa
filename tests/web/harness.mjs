// What the browser tests and the browser benchmark share: a real vlic-server on a free
// loopback port over scenes of their own, and Debian's Chromium driven by playwright-core.
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { chromium } from 'playwright-core';

export const SERVER_BIN = process.env.VLIC_SERVER_BIN ?? path.resolve('build/bin/vlic-server');
export const CHROMIUM = process.env.VLIC_CHROMIUM ?? '/usr/bin/chromium';
export const OUT_DIR = process.env.VLIC_WEB_OUT ?? path.resolve('build/web-test-out');

// Tiny scenes: a 48^3 plain one, one with 8 time surfaces, and one baked only when the
// scene picker asks for it (so that the bake's progress shows).
export const SCENES = {
  tiny: { name: 'tiny', resolution: [48, 48, 48], lic: { length_voxels: 5, step_voxels: 0.5 } },
  'tiny-animated': {
    name: 'tiny-animated', resolution: [48, 48, 48], lic: { length_voxels: 5, step_voxels: 0.5 },
    view: { preset: 'semi-transparent' },
    time_surfaces: {
      seed: { shape: 'rectangle', centre: [0.5, 0.275, 0.5], normal: [1, 0, 0], u_axis: [0, 1, 0],
              extent: [0.45, 0.9], resolution: [4, 8] },
      dt: 0.08, steps: 8, substeps: 1,
    },
  },
  // The example ring (scenes/meshes/ring.stl), hidden at first and a clip solid.
  'tiny-ring': {
    name: 'tiny-ring', resolution: [48, 48, 48], lic: { length_voxels: 5, step_voxels: 0.5 },
    meshes: [{ name: 'ring', file: path.resolve('scenes/meshes/ring.stl'), clip: true, show: false,
               color: [0.9, 0.5, 0.2] }],
  },
  // World units far from the unit cube and no view: the viewer must frame it by itself.
  offset: {
    name: 'offset', field: { kind: 'analytic', name: 'abc' }, resolution: [56, 40, 32],
    box: { min: [1000, -250, 40], max: [1089.6, -186, 91.2] },
    lic: { length_voxels: 6, step_voxels: 0.5 },
  },
};

/** A scratch folder under the system's temporary directory, removed by cleanup(). */
export function scratch(prefix) {
  return fs.mkdtempSync(path.join(os.tmpdir(), prefix));
}

/**
 * Starts `vlic-server serve` on `scenes` (default: `dir/scenes`, written from SCENES), with
 * its cache in `cache` (default `dir/cache`), and resolves once it prints its port. `port` 0 picks a free one; a restart
 * passes the old one. Everything it writes is kept in `.log` (for the token check).
 */
export async function startServer(dir, { port = 0, scene = 'tiny', extra = [], scenes = null, cache = null } = {}) {
  if (!scenes) {
    scenes = path.join(dir, 'scenes');
    fs.mkdirSync(scenes, { recursive: true });
    for (const [name, s] of Object.entries(SCENES)) fs.writeFileSync(path.join(scenes, `${name}.json`), JSON.stringify(s));
  }
  const tokenFile = path.join(dir, 'token');
  const args = ['--cache', cache ?? path.join(dir, 'cache'), 'serve', '--scene', scene, '--scenes', scenes,
                '--listen', `127.0.0.1:${port}`, '--token-file', tokenFile, ...extra];
  const proc = spawn(SERVER_BIN, args, { stdio: ['ignore', 'pipe', 'pipe'] });
  const server = { proc, log: '', stdout: '', port: 0, token: '', url: '', tokenFile };
  proc.stderr.on('data', (d) => { server.log += d; });
  await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`vlic-server did not start:\n${server.log}`)), 120000);
    proc.on('exit', (code) => reject(new Error(`vlic-server exited ${code}:\n${server.log}`)));
    proc.stdout.on('data', (d) => {
      server.stdout += d;
      const m = server.stdout.match(/vlic-server: open (http:\/\/127\.0\.0\.1:(\d+)\/#token=([0-9a-f]+))\n/);
      if (m) {
        clearTimeout(timer);
        server.url = m[1];
        server.port = Number(m[2]);
        server.token = m[3];
        resolve();
      }
    });
  });
  server.origin = `http://127.0.0.1:${server.port}`;
  server.stop = () => new Promise((resolve) => {
    if (proc.exitCode !== null) return resolve();
    proc.once('exit', () => resolve());
    proc.kill('SIGTERM');
  });
  server.kill = () => new Promise((resolve) => {
    if (proc.exitCode !== null) return resolve();
    proc.once('exit', () => resolve());
    proc.kill('SIGKILL');
  });
  return server;
}

/** Headless Chromium as this machine runs it (root, no GPU, no network beyond loopback). */
export async function launchBrowser() {
  if (!fs.existsSync(CHROMIUM)) throw new Error(`${CHROMIUM} not found: scripts/install-deps.sh installs chromium`);
  return chromium.launch({
    executablePath: CHROMIUM,
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
           '--disable-component-update', '--disable-sync', '--disable-default-apps'],
  });
}

/**
 * A page that records everything the tests assert on: console messages and page errors,
 * and every request URL.
 */
export async function openPage(browser, url, { width = 1280, height = 800 } = {}) {
  const context = await browser.newContext({ viewport: { width, height } });
  const page = await context.newPage();
  const rec = { console: [], pageErrors: [], requests: [] };
  page.on('console', (m) => rec.console.push({ type: m.type(), text: m.text(), time: Date.now() }));
  page.on('pageerror', (e) => rec.pageErrors.push(String(e)));
  page.on('request', (r) => rec.requests.push(r.url()));
  page.on('websocket', (ws) => rec.requests.push(ws.url()));
  await page.goto(url);
  return { context, page, rec };
}

/** Waits until the page has painted more than `n` frames; returns the count. */
export async function waitFrames(page, n, timeout = 20000) {
  await page.waitForFunction((k) => window.vlic && window.vlic.frames.length > k, n, { timeout });
  return page.evaluate(() => window.vlic.frames.length);
}

/** Waits until no frame has been painted for `quietMs` (the still frame included). */
export async function settle(page, quietMs = 700, timeout = 20000) {
  const t0 = Date.now();
  let last = await page.evaluate(() => window.vlic.frames.length);
  let since = Date.now();
  while (Date.now() - t0 < timeout) {
    await page.waitForTimeout(100);
    const n = await page.evaluate(() => window.vlic.frames.length);
    if (n !== last) { last = n; since = Date.now(); }
    if (Date.now() - since >= quietMs) return n;
  }
  throw new Error('frames kept coming');
}

/** The view canvas's pixels: a digest, the mean and the standard deviation of luminance. */
export async function canvasStats(page) {
  return page.evaluate(() => {
    const c = document.getElementById('view');
    const g = c.getContext('2d');
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let h = 2166136261 >>> 0, sum = 0, sum2 = 0;
    const n = d.length / 4;
    for (let i = 0; i < d.length; i += 4) {
      const l = 0.2126 * d[i] + 0.7152 * d[i + 1] + 0.0722 * d[i + 2];
      sum += l; sum2 += l * l;
      h = Math.imul(h ^ d[i] ^ (d[i + 1] << 8) ^ (d[i + 2] << 16), 16777619) >>> 0;
    }
    const mean = sum / n;
    return { hash: h, mean, std: Math.sqrt(Math.max(0, sum2 / n - mean * mean)), width: c.width, height: c.height };
  });
}

/**
 * Keeps the view canvas's pixels in the page (they stay there: a megapixel is slow to move
 * over the DevTools protocol) and returns a handle for changedFraction.
 */
export async function captureCanvas(page) {
  const key = await page.evaluate(() => {
    const c = document.getElementById('view');
    window.__captures ??= [];
    window.__captures.push(c.getContext('2d').getImageData(0, 0, c.width, c.height));
    return window.__captures.length - 1;
  });
  return { page, key };
}

/** Fraction of pixels whose R, G or B differs by more than `tol` (0..255) between two captures. */
export async function changedFraction(a, b, tol = 8) {
  return a.page.evaluate(([ka, kb, t]) => {
    const x = window.__captures[ka], y = window.__captures[kb];
    if (x.width !== y.width || x.height !== y.height) return 1;
    let changed = 0;
    for (let i = 0; i < x.data.length; i += 4) {
      if (Math.abs(x.data[i] - y.data[i]) > t || Math.abs(x.data[i + 1] - y.data[i + 1]) > t ||
          Math.abs(x.data[i + 2] - y.data[i + 2]) > t) ++changed;
    }
    return changed / (x.data.length / 4);
  }, [a.key, b.key, tol]);
}

export async function screenshot(page, name) {
  fs.mkdirSync(OUT_DIR, { recursive: true });
  const file = path.join(OUT_DIR, `${name}.png`);
  await page.screenshot({ path: file });
  return file;
}

/** A drag with the mouse from (x0, y0) by (dx, dy) in `steps` moves, one per animation frame. */
export async function drag(page, x0, y0, dx, dy, { steps = 20, button = 'left', modifiers = [] } = {}) {
  for (const m of modifiers) await page.keyboard.down(m);
  await page.mouse.move(x0, y0);
  await page.mouse.down({ button });
  for (let i = 1; i <= steps; ++i) {
    await page.mouse.move(x0 + (dx * i) / steps, y0 + (dy * i) / steps);
    await page.waitForTimeout(16);
  }
  await page.mouse.up({ button });
  for (const m of modifiers) await page.keyboard.up(m);
}
