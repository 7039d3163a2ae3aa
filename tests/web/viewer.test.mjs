// The web viewer in a real browser (Debian's Chromium) against a real vlic-server:
// `node --test tests/web/viewer.test.mjs` (ctest label `web`). Screenshots land in
// build/web-test-out/. The tests run in order and share one server and one browser.
import assert from 'node:assert/strict';
import fs from 'node:fs';
import http from 'node:http';
import { execFileSync } from 'node:child_process';
import { after, before, test } from 'node:test';
import {
  OUT_DIR, SERVER_BIN, canvasStats, captureCanvas, changedFraction, drag, launchBrowser, openPage, scratch, screenshot, settle,
  startServer, waitFrames,
} from './harness.mjs';

let dir, server, browser, viewer;
const serverLogs = [];        // every server's stderr, for the token check
const viewerRecords = [];     // console and page errors of every viewer page

before(async () => {
  dir = scratch('vlic-web-');
  server = await startServer(dir);
  browser = await launchBrowser();
});

after(async () => {
  if (browser) await browser.close();
  if (server) {
    await server.stop();
    serverLogs.push(server.log);
  }
  if (dir) fs.rmSync(dir, { recursive: true, force: true });
});

async function open(url, opts) {
  const v = await openPage(browser, url, opts);
  viewerRecords.push(v.rec);
  return v;
}

function consoleErrors(rec, { allowNetworkUntil = 0 } = {}) {
  return rec.console.filter((m) => m.type === 'error' &&
      // The browser's own line for a refused connection while the server is down (the
      // reconnect test) is not the page's doing; every other error counts.
      !(m.time <= allowNetworkUntil && /ERR_CONNECTION_REFUSED|WebSocket connection to .* failed/.test(m.text)))
    .map((m) => m.text).concat(rec.pageErrors);
}

test('the page with the token draws a non-uniform first frame and hides the token', async () => {
  viewer = await open(server.url);
  const { page } = viewer;
  await waitFrames(page, 0, 10000);
  const stats = await canvasStats(page);
  assert.ok(stats.std > 10, `first frame is uniform: luminance std ${stats.std}`);
  assert.ok(stats.mean > 5 && stats.mean < 250, `first frame mean ${stats.mean}`);
  // The fragment is gone from the address bar at once; the tab keeps the token.
  assert.equal(new URL(page.url()).hash, '');
  assert.equal(await page.evaluate(() => window.vlic.connection), 'connected');
  const info = await page.evaluate(() => window.vlic.sceneInfo);
  assert.equal(info.name, 'tiny');
  await screenshot(page, 'first-frame');
});

test('a wrong token shows a readable refusal and does not retry', async () => {
  const { page, rec, context } = await open(`${server.origin}/#token=00000000000000000000000000000000`);
  await page.waitForFunction(() => window.vlic && window.vlic.connection === 'refused', null, { timeout: 10000 });
  const status = await page.textContent('#status');
  assert.match(status, /refused/i);
  assert.match(status, /token/i);
  const sent = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'hello').length);
  await page.waitForTimeout(1500);
  assert.equal(await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'hello').length), sent);
  await screenshot(page, 'wrong-token');
  assert.deepEqual(consoleErrors(rec), []);
  await context.close();
});

test('a drag sends reduced frames, ends with a full-size one, and the image changes', async () => {
  const { page } = viewer;
  await settle(page);
  const before = await captureCanvas(page);
  const n0 = await page.evaluate(() => window.vlic.frames.length);
  const box = await page.locator('#view').boundingBox();
  await drag(page, box.x + box.width / 2, box.y + box.height / 2, 160, 60, { steps: 25 });
  await settle(page);
  const frames = await page.evaluate((k) => window.vlic.frames.slice(k), n0);
  const canvas = await page.evaluate(() => ({ w: document.getElementById('view').width, h: document.getElementById('view').height }));
  const reduced = frames.filter((f) => f.width < canvas.w);
  assert.ok(reduced.length >= 3, `${reduced.length} reduced frames of ${frames.length}`);
  assert.ok(reduced.every((f) => f.format === 'jpeg'), 'interactive frames are JPEG');
  const last = frames[frames.length - 1];
  assert.equal(last.width, canvas.w, 'the last frame is full size');
  assert.equal(last.height, canvas.h);
  const after = await captureCanvas(page);
  { const f = await changedFraction(before, after); assert.ok(f > 0.05, `the orbit changed the image: ${f}`); }
  // At most one render in flight: each render went out only after the frame of the one
  // before it had come (over the page's whole life so far).
  const { renders, arrivals } = await page.evaluate(() => ({
    renders: window.vlic.sent.filter((m) => m.type === 'render'),
    arrivals: window.vlic.arrivals.filter((a) => !a.still),
  }));
  assert.ok(renders.length >= 5, `${renders.length} renders`);
  const came = new Map(arrivals.map((a) => [a.id, a.t]));
  for (let i = 1; i < renders.length; ++i) {
    const prev = renders[i - 1];
    assert.ok(came.has(prev.id), `render ${prev.id} got no frame`);
    assert.ok(came.get(prev.id) <= renders[i].t, `render ${renders[i].id} sent while ${prev.id} was in flight`);
  }
  await screenshot(page, 'after-orbit');
});

test('pan, zoom, recentre and reset move the camera', async () => {
  const { page } = viewer;
  const cam0 = await page.evaluate(() => structuredClone(window.vlic.state.camera));
  const box = await page.locator('#view').boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.wheel(0, -400);
  await settle(page);
  const cam1 = await page.evaluate(() => structuredClone(window.vlic.state.camera));
  const dist = (c) => Math.hypot(c.eye[0] - c.target[0], c.eye[1] - c.target[1], c.eye[2] - c.target[2]);
  assert.ok(dist(cam1) < dist(cam0) * 0.95, `wheel zooms in: ${dist(cam0)} -> ${dist(cam1)}`);
  await drag(page, box.x + box.width / 2, box.y + box.height / 2, 80, 0, { steps: 8, button: 'right' });
  await settle(page);
  const cam2 = await page.evaluate(() => structuredClone(window.vlic.state.camera));
  assert.notDeepEqual(cam2.target, cam1.target, 'right-drag pans the target');
  await page.mouse.dblclick(box.x + box.width / 2 + 10, box.y + box.height / 2 + 10);
  await settle(page);
  const cam3 = await page.evaluate(() => structuredClone(window.vlic.state.camera));
  assert.notDeepEqual(cam3.target, cam2.target, 'double-click recentres');
  // On the clicked point of the volume: a point of the scene's box (the unit cube here).
  for (const c of cam3.target) assert.ok(c >= -1e-9 && c <= 1 + 1e-9, `recentred outside the box: ${cam3.target}`);
  await screenshot(page, 'recentred');
  // "Frame" (key f) frames the box along the current direction: the target at its centre.
  await page.locator('#view').focus();
  await page.keyboard.press('f');
  await settle(page);
  const framed = await page.evaluate(() => structuredClone(window.vlic.state.camera));
  for (const c of framed.target) assert.ok(Math.abs(c - 0.5) < 1e-9, `framed target ${framed.target}`);
  const dir = (c) => { const d = c.eye.map((e, i) => e - c.target[i]); const n = Math.hypot(...d); return d.map((x) => x / n); };
  const [d3, df] = [dir(cam3), dir(framed)];
  assert.ok(d3[0] * df[0] + d3[1] * df[1] + d3[2] * df[2] > 0.999999, 'the fit keeps the view direction');
  await page.click('#reset-view');
  await settle(page);
  const cam4 = await page.evaluate(() => structuredClone(window.vlic.state.camera));
  const info = await page.evaluate(() => window.vlic.sceneInfo.camera);
  for (let i = 0; i < 3; ++i) assert.ok(Math.abs(cam4.eye[i] - info.eye[i]) < 1e-9, 'reset returns to the scene camera');
  await screenshot(page, 'reset-view');
});

test('editing a transfer-function point and the LUT shift change the image', async () => {
  const { page } = viewer;
  await settle(page);
  const before = await captureCanvas(page);
  // Drag the highest alpha point of the editor down to zero opacity.
  const p = await page.evaluate(() => window.vlic.tfEditor.handlePosition('alpha', window.vlic.state.tf.alpha.length - 1));
  await drag(page, p.x, p.y, 0, 200, { steps: 6 });
  await settle(page);
  const edited = await captureCanvas(page);
  { const f = await changedFraction(before, edited); assert.ok(f > 0.02, `the transfer-function edit changed the image: ${f}`); }
  const tfSent = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'transfer_function').pop());
  assert.ok(tfSent && Array.isArray(tfSent.alpha), 'a transfer_function message with points was sent');
  await page.click('#tf-opaque');
  await settle(page);
  const opaque = await captureCanvas(page);
  await page.locator('#lut-shift').fill('64');
  await settle(page);
  const shifted = await captureCanvas(page);
  { const f = await changedFraction(opaque, shifted); assert.ok(f > 0.02, `the LUT shift changed the image: ${f}`); }
  const shift = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'lut_shift').pop());
  assert.equal(shift.shift, 64);
  await page.locator('#lut-shift').fill('0');
  await settle(page);
  await screenshot(page, 'transfer-function');
});

test('a clip plane cuts the volume', async () => {
  const { page } = viewer;
  await settle(page);
  const before = await captureCanvas(page);
  await page.click('#clip-add');
  await settle(page);
  const row = page.locator('#clip-list .clip-row').first();
  const offset = row.locator('.clip-offset');
  const max = Number(await offset.getAttribute('max'));
  const min = Number(await offset.getAttribute('min'));
  await offset.fill(String(min + 0.6 * (max - min)));
  await settle(page);
  const cut = await captureCanvas(page);
  { const f = await changedFraction(before, cut); assert.ok(f > 0.05, `the clip plane changed the image: ${f}`); }
  const planes = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'clip_plane').pop().planes);
  assert.equal(planes.length, 1);
  await screenshot(page, 'clip-plane');
  // Copy view gives what `vlic-server render --view` accepts: checked in the CLI test below.
  const doc = await page.evaluate(() => window.vlic.viewDoc());
  assert.equal(doc.clip_plane.planes.length, 1);
  fs.writeFileSync(`${dir}/view.json`, JSON.stringify(doc));
});

test('the VOI and fusion pick their scalars over their histograms and change the image', async () => {
  const { page } = viewer;
  await settle(page);
  // This scene offers the speed only; scene_info.scalars carries it with its histogram.
  const info = await page.evaluate(() => window.vlic.sceneInfo);
  assert.deepEqual(info.scalars.map((x) => x.name), ['speed']);
  assert.equal(info.scalars[0].histogram.length, 256);
  for (const id of ['#voi-scalar', '#fusion-scalar']) {
    assert.deepEqual(await page.locator(`${id} option`).allTextContents(), ['speed'], id);
  }
  const bars = async (id) => Number(await page.locator(id).getAttribute('data-bars'));
  assert.ok(await bars('#voi-hist') > 20, `the speed's histogram drawn: ${await bars('#voi-hist')} bars`);
  assert.equal(await page.locator('#voi-hist').getAttribute('data-scalar'), 'speed');
  const before = await captureCanvas(page);
  await page.check('#voi-on');
  const sc = info.scalars[0];
  await page.locator('#voi-min').fill(String(sc.min + 0.5 * (sc.max - sc.min)));
  await settle(page);
  const cut = await captureCanvas(page);
  { const f = await changedFraction(before, cut); assert.ok(f > 0.05, `the speed's range cut the image: ${f}`); }
  const voi = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'voi').pop());
  assert.equal(voi.field, 'speed');
  assert.ok(Math.abs(voi.min - (sc.min + 0.5 * (sc.max - sc.min))) < 0.01 * (sc.max - sc.min), `voi.min ${voi.min}`);
  await page.check('#fusion-on');
  await settle(page);
  const fusion = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'fusion').pop());
  assert.equal(fusion.field, 'speed');
  const doc = await page.evaluate(() => window.vlic.viewDoc());
  assert.equal(doc.voi.field, 'speed');
  assert.equal(doc.fusion.field, 'speed');
  await screenshot(page, 'voi-fusion');
  // Fusion over the whole box (the range off), behind the LIC's near-opaque table: it
  // shows where the LIC leaves light through (3.6% of the pixels measured; none without).
  await page.uncheck('#voi-on');
  await settle(page);
  const preset = await captureCanvas(page);
  { const f = await changedFraction(before, preset); assert.ok(f > 0.01, `fusion showed: ${f}`); }
  // Fusion's own editor over the speed's histogram: dragging its highest opacity point to
  // the top sends points, not the preset, and the table shows stronger.
  assert.equal(await page.evaluate(() => window.vlic.fusionEditor.histogram.length), 256);
  const p = await page.evaluate(() => window.vlic.fusionEditor.handlePosition('alpha', window.vlic.state.fusion.alpha.length - 1));
  await drag(page, p.x, p.y, 0, -200, { steps: 6 });
  await settle(page);
  const edited = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'fusion').pop());
  assert.equal(edited.field, 'speed');
  assert.equal(edited.preset, undefined);
  assert.ok(Array.isArray(edited.alpha) && edited.alpha.some((q) => q[1] > 0.9), JSON.stringify(edited.alpha));
  assert.equal(await page.locator('#fusion-preset').inputValue(), 'custom');
  { const f = await changedFraction(preset, await captureCanvas(page)); assert.ok(f > 0.02, `the fusion edit changed the image: ${f}`); }
  const editedDoc = await page.evaluate(() => window.vlic.viewDoc());
  assert.ok(Array.isArray(editedDoc.fusion.color) && Array.isArray(editedDoc.fusion.alpha));
  await page.uncheck('#fusion-on');
  await settle(page);
});

test('a scene mesh shows as context geometry and clips the volume', async () => {
  const { page, rec, context } = await open(`${server.url}&scene=tiny-ring`);
  await waitFrames(page, 0, 60000);
  await settle(page);
  const info = await page.evaluate(() => window.vlic.sceneInfo);
  assert.deepEqual(info.meshes.map((m) => [m.name, m.triangles, m.closed, m.clip, m.show]), [['ring', 2304, true, true, false]]);
  assert.equal(await page.locator('#mesh-list .mesh-row').count(), 1);
  assert.equal(await page.locator('#mc-block').isHidden(), false);
  const row = page.locator('#mesh-list .mesh-row[data-mesh="ring"]');
  // Shown: a semi-transparent LIC lets the ring through.
  await page.click('#tf-semi');
  await settle(page);
  const plain = await captureCanvas(page);
  await row.locator('.mesh-on').check();
  await settle(page);
  const shown = await captureCanvas(page);
  { const f = await changedFraction(plain, shown); assert.ok(f > 0.02, `the ring showed: ${f}`); }
  let mesh = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'mesh').pop());
  assert.equal(mesh.name, 'ring');
  assert.deepEqual(mesh.color, [0.9, 0.5, 0.2]);
  // Its opacity, translucent.
  await row.locator('.mesh-opacity').fill('0.5');
  await settle(page);
  mesh = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'mesh').pop());
  assert.equal(mesh.opacity, 0.5);
  await screenshot(page, 'mesh-shown');
  await row.locator('.mesh-on').uncheck();
  await settle(page);
  // Clipped to the ring's inside by its solid: most of the volume goes.
  await page.check('#mc-on');
  await settle(page);
  const clipped = await captureCanvas(page);
  { const f = await changedFraction(plain, clipped); assert.ok(f > 0.2, `the ring clipped the volume: ${f}`); }
  const clip = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'clip_geometry').pop());
  assert.deepEqual([clip.mesh, clip.method, clip.keep], ['ring', 'texture', 'inside']);
  assert.equal(clip.volume, undefined);
  await screenshot(page, 'mesh-clip');
  // The view file carries both, and renders offline.
  const doc = await page.evaluate(() => window.vlic.viewDoc());
  assert.equal(doc.clip_geometry.mesh, 'ring');
  assert.deepEqual(doc.meshes.ring, { enabled: false });
  fs.writeFileSync(`${dir}/ring-view.json`, JSON.stringify(doc));
  const out = `${OUT_DIR}/mesh-clip-offline.png`;
  execFileSync(SERVER_BIN, ['--cache', `${dir}/cache`, 'render', `${dir}/scenes/tiny-ring.json`, '--view',
                            `${dir}/ring-view.json`, '-o', out], { stdio: 'pipe' });
  assert.ok(fs.statSync(out).size > 1000);
  assert.deepEqual(consoleErrors(rec), []);
  await context.close();
});

test('a link with the scene and view in its fragment opens that view', async () => {
  const doc = JSON.parse(fs.readFileSync(`${dir}/view.json`, 'utf8'));
  const b64 = Buffer.from(JSON.stringify(doc)).toString('base64url');
  const { page, rec, context } = await open(`${server.url}&scene=tiny-animated&view=${b64}`);
  await waitFrames(page, 0, 60000);
  await settle(page);
  assert.equal(await page.evaluate(() => window.vlic.sceneInfo.name), 'tiny-animated');
  const got = await page.evaluate(() => window.vlic.viewDoc());
  assert.deepEqual(got.clip_plane, doc.clip_plane);
  assert.deepEqual(got.camera.eye, doc.camera.eye);
  // The view went out before the first frame: no frame of the scene's own view was asked for.
  const sent = await page.evaluate(() => window.vlic.sent.map((m) => m.type));
  assert.ok(sent.indexOf('clip_plane') >= 0 && sent.indexOf('clip_plane') < sent.indexOf('render'), sent.join(' '));
  assert.equal(new URL(page.url()).hash, '');
  await screenshot(page, 'view-link');
  assert.deepEqual(consoleErrors(rec), []);
  await context.close();
});

test('the scene picker loads another scene and shows the bake progress', async () => {
  const { page } = viewer;
  const options = await page.locator('#scene option').allTextContents();
  assert.ok(options.some((o) => o.includes('offset')), `scene list: ${options}`);
  const n0 = await page.evaluate(() => window.vlic.progress.length);
  await page.selectOption('#scene', 'offset');
  await page.waitForFunction(() => window.vlic.sceneInfo && window.vlic.sceneInfo.name === 'offset', null,
                             { timeout: 120000 });
  const progress = await page.evaluate((k) => window.vlic.progress.slice(k), n0);
  // A small bake: its progress messages replace one another while they wait to be written,
  // so as few as one may come.
  assert.ok(progress.length >= 1, `${progress.length} progress messages`);
  await settle(page);
  // A scene in world units far from the unit cube, without a view: framed, not empty.
  const stats = await canvasStats(page);
  assert.ok(stats.std > 10, `the offset scene's frame is uniform (std ${stats.std})`);
  await screenshot(page, 'offset-scene');
});

test('play on an animated scene shows distinct frames', async () => {
  const { page } = viewer;
  await page.selectOption('#scene', 'tiny-animated');
  await page.waitForFunction(() => window.vlic.sceneInfo && window.vlic.sceneInfo.name === 'tiny-animated', null,
                             { timeout: 120000 });
  await settle(page);
  await page.selectOption('#anim-mode', 'lut');
  await page.locator('#anim-fps').fill('20');
  const n0 = await page.evaluate(() => window.vlic.frames.length);
  await page.click('#anim-play');
  await waitFrames(page, n0 + 8, 30000);
  await page.click('#anim-play');  // pause
  await settle(page);
  const hashes = await page.evaluate((k) => window.vlic.frames.slice(k).map((f) => f.hash), n0);
  const distinct = new Set(hashes).size;
  assert.ok(distinct >= 8, `${distinct} distinct frames of ${hashes.length}`);
  const anims = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'animation').map((m) => m.frame));
  assert.ok(new Set(anims).size >= 8, `animation frames sent: ${anims}`);
  await screenshot(page, 'animation');
});

test('time surfaces show as geometry, translucent, and the surfaces animation steps them', async () => {
  const { page } = viewer;
  await page.selectOption('#anim-mode', 'off');
  await settle(page);
  const before = await captureCanvas(page);
  await page.check('#tg-on');
  await settle(page);
  const shown = await captureCanvas(page);
  { const f = await changedFraction(before, shown); assert.ok(f > 0.02, `the surfaces changed the image: ${f}`); }
  let msg = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'time_geometry').pop());
  assert.deepEqual(msg.surfaces, [0, 1, 2, 3, 4, 5, 6, 7, 8]);  // tiny-animated has 8 time volumes
  // Every second surface, at half opacity: another image, and the message says so.
  await page.locator('#tg-every').fill('2');
  await page.locator('#tg-opacity').fill('0.5');
  await settle(page);
  const half = await captureCanvas(page);
  { const f = await changedFraction(shown, half); assert.ok(f > 0.01, `opacity and step changed the image: ${f}`); }
  msg = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'time_geometry').pop());
  assert.deepEqual(msg.surfaces, [0, 2, 4, 6, 8]);
  assert.equal(msg.opacity, 0.5);
  assert.equal(await page.evaluate(() => window.vlic.errors.length), 0);
  // The view file carries it, and so does a link.
  const doc = await page.evaluate(() => window.vlic.viewDoc());
  assert.deepEqual(doc.time_geometry, { show: 'surfaces', opacity: 0.5, surfaces: [0, 2, 4, 6, 8] });
  // One colour instead of the hues: sent as linear RGB, and the image changes.
  await page.locator('#tg-colour').evaluate((e) => { e.value = '#ff0000'; });
  await page.selectOption('#tg-colouring', 'one');
  await settle(page);
  msg = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'time_geometry').pop());
  assert.deepEqual(msg.color, [1, 0, 0]);
  { const f = await changedFraction(half, await captureCanvas(page)); assert.ok(f > 0.01, `one colour: ${f}`); }
  await page.selectOption('#tg-colouring', 'time');
  await settle(page);
  msg = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'time_geometry').pop());
  assert.equal(msg.color, undefined);
  // The surfaces animation: one surface a frame, every frame another.
  await page.selectOption('#anim-mode', 'surfaces');
  await page.locator('#anim-fps').fill('20');
  const n0 = await page.evaluate(() => window.vlic.frames.length);
  await page.click('#anim-play');
  await waitFrames(page, n0 + 9, 30000);
  await page.click('#anim-play');
  await settle(page);
  const hashes = await page.evaluate((k) => window.vlic.frames.slice(k).map((f) => f.hash), n0);
  assert.ok(new Set(hashes).size >= 8, `${new Set(hashes).size} distinct frames of ${hashes.length}`);
  const frames = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'animation' && m.mode === 'surfaces')
    .map((m) => m.frame));
  assert.ok(frames.every((k) => k >= 0 && k <= 8) && new Set(frames).size >= 8, `surfaces frames sent: ${frames}`);
  // A closed volume behind one surface.
  await page.selectOption('#anim-mode', 'off');
  await page.selectOption('#tg-show', 'volume');
  await page.selectOption('#tg-join', 'box');
  await page.locator('#tg-volume').fill('5');
  await settle(page);
  msg = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'time_geometry').pop());
  assert.deepEqual(msg, { ...msg, show: 'volume', volume: 5, width: 1, join: 'box' });
  assert.equal(await page.evaluate(() => window.vlic.errors.length), 0);
  await screenshot(page, 'time-geometry');
  await page.uncheck('#tg-on');
  await page.selectOption('#tg-show', 'surfaces');
  await settle(page);
});

test('a server restart is survived by a reconnect that restores the view', async () => {
  const { page } = viewer;
  await settle(page);
  const view = await page.evaluate(() => JSON.stringify(window.vlic.viewDoc()));
  const port = server.port;
  await server.kill();
  serverLogs.push(server.log);
  await page.waitForFunction(() => window.vlic.connection === 'reconnecting', null, { timeout: 10000 });
  await page.waitForTimeout(1200);  // a few attempts against a closed port
  server = await startServer(dir, { port });
  await page.waitForFunction(() => window.vlic.connection === 'connected', null, { timeout: 20000 });
  const downUntil = Date.now();
  const n0 = await page.evaluate(() => window.vlic.frames.length);
  await waitFrames(page, n0, 20000);
  await settle(page);
  assert.equal(await page.evaluate(() => window.vlic.sceneInfo.name), 'tiny-animated');
  assert.equal(await page.evaluate(() => JSON.stringify(window.vlic.viewDoc())), view);
  const restored = await page.evaluate(() => window.vlic.sent.filter((m) => m.type === 'load_scene').pop());
  assert.equal(restored.name, 'tiny-animated');
  viewer.downUntil = downUntil;
  await screenshot(page, 'reconnected');
});

test('a page of another origin cannot open a session', async () => {
  // A page served from another port is another origin: the server refuses its upgrade.
  const other = http.createServer((req, res) => {
    res.writeHead(200, { 'content-type': 'text/html' });
    res.end('<!doctype html><title>other</title>');
  });
  await new Promise((r) => other.listen(0, '127.0.0.1', r));
  const ctx = await browser.newContext();
  const page = await ctx.newPage();
  await page.goto(`http://127.0.0.1:${other.address().port}/`);
  const outcome = await page.evaluate((url) => new Promise((resolve) => {
    const ws = new WebSocket(url);
    ws.onopen = () => resolve('open');
    ws.onerror = () => resolve('refused');
  }), `ws://127.0.0.1:${server.port}/ws`);
  assert.equal(outcome, 'refused');
  await screenshot(page, 'other-origin');
  const metrics = await (await fetch(`${server.origin}/metrics`)).text();
  assert.match(metrics, /vlic_errors_total\{code="forbidden_origin"\} [1-9]/);
  await ctx.close();
  other.close();
});

test('the saved view renders offline with vlic-server render', async () => {
  const out = `${OUT_DIR}/view-offline.png`;
  execFileSync(SERVER_BIN, ['--cache', `${dir}/cache`, 'render', `${dir}/scenes/tiny.json`, '--view', `${dir}/view.json`,
                            '-o', out], { stdio: 'pipe' });
  assert.ok(fs.statSync(out).size > 1000);
});

test('the token is in no request URL and no log line; no console error', async () => {
  for (const r of viewerRecords) {
    for (const u of r.requests) assert.ok(!u.includes(server.token), `token in a request URL: ${u}`);
  }
  for (const log of [...serverLogs, server.log]) assert.ok(!log.includes(server.token), 'token in the server log');
  assert.deepEqual(consoleErrors(viewer.rec, { allowNetworkUntil: viewer.downUntil ?? 0 }), []);
});
