// The web viewer's latency in a real browser: from an input event to the frame painted on
// the canvas, for a scripted orbit drag at 640x400 and 1280x720, interactive (reduction 2,
// JPEG) and still (full size, PNG), beside `vlic bench`'s figures for the same frames
// against the same server in the same run. Prints the "Browser viewer" section of
// docs/performance.md (Markdown) on stdout; `--update FILE` replaces that section in FILE.
//
//   node bench/web_bench.mjs [--build DIR] [--moves N] [--update docs/performance.md]
//
// Needs build/bin/vlic-server and build/bin/vlic, Debian's chromium and tests/web's npm
// packages (scripts/web-deps.sh). Uses scenes/cavity.json with its bundle in DIR/bundles.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { launchBrowser, openPage, scratch, settle, startServer, waitFrames } from '../tests/web/harness.mjs';

const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const build = path.resolve(opt('--build', 'build'));
const moves = Number(opt('--moves', '240'));   // mouse moves per drag, one every 1/60 s
const update = opt('--update', null);
const vlicBin = path.join(build, 'bin', 'vlic');
process.env.VLIC_SERVER_BIN ??= path.join(build, 'bin', 'vlic-server');

const log = (...m) => console.error('web_bench:', ...m);
const pct = (xs, p) => {
  if (!xs.length) return NaN;
  const s = [...xs].sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.max(0, Math.ceil((p / 100) * s.length) - 1))];  // nearest rank
};
const f1 = (x) => (Number.isFinite(x) ? x.toFixed(1) : '–');

const load = fs.readFileSync('/proc/loadavg', 'utf8').split(' ')[0];
const dir = scratch('vlic-web-bench-');
// Server, Chromium and `vlic bench` share the cores. (Pinning the server to one core and
// Chromium to the other, as if they were two machines, was tried: Chromium's processes on
// one core decoded and drew slower still, 10-17 ms page overhead per interactive frame.)
const rounds = Number(opt('--rounds', '3'));
const runs = [];  // every drag measured, in the order run
let glName = 'unknown';
try {
  const server = await startServer(dir, { scene: 'cavity', scenes: path.resolve('scenes'),
                                          cache: path.join(build, 'bundles') });
  log(`vlic-server on port ${server.port}`);
  const browser = await launchBrowser();
  try {
    // Rounds of every row, so that a slow minute of this shared machine lands in one
    // round of each row rather than in all drags of one row. The last two of a round
    // send the next render after the paint instead of on arrival (the second table).
    const plan = [[640, 400, 'interactive', 'arrived'], [640, 400, 'still', 'arrived'],
                  [1280, 720, 'interactive', 'arrived'], [1280, 720, 'still', 'arrived'],
                  [1280, 720, 'interactive', 'painted'], [1280, 720, 'still', 'painted']];
    for (let i = 0; i < rounds; ++i) {
      const order = i % 2 ? [...plan.slice(4), ...plan.slice(0, 4)] : plan;
      for (const [w, h, mode, nr] of order) runs.push(await measure(server, browser, w, h, mode, nr));
    }
  } finally {
    glName = (server.log.match(/renderer "([^"]+)"/) || [])[1] ?? glName;
    await browser.close();
    await server.stop();
  }
} finally {
  fs.rmSync(dir, { recursive: true, force: true });
}

async function measure(server, browser, w, h, mode, nextRender = 'arrived') {
  const { page, context, rec } = await openPage(browser, server.url, { width: w + 420, height: h + 120 });
  await waitFrames(page, 0, 30000);
  await page.selectOption('#size', `${w}x${h}`);
  // A drag asks for what this row measures: reduced JPEG frames, or full-size PNG ones.
  await page.evaluate(([m, nr]) => { Object.assign(window.vlic.settings, { dragFrames: m, nextRender: nr }); },
                      [mode === 'still' ? 'full' : 'interactive', nextRender]);
  await settle(page);
  const box = await page.locator('#view').boundingBox();
  const n0 = await page.evaluate(() => window.vlic.frames.length);
  const cx = box.x + box.width / 2, cy = box.y + box.height / 2;
  await page.mouse.move(cx - 150, cy);
  await page.mouse.down();  // a real press: the canvas captures the mouse pointer
  // The moves are made in the page, one per display frame: Playwright's own moves, one
  // DevTools round trip each, came at about 36 a second here.
  const { seconds, sent } = await page.evaluate(([n, x0, y0]) => new Promise((resolve) => {
    const c = document.getElementById('view');
    let i = 0, t0 = 0;
    const step = (now) => {
      if (i === 0) t0 = now;
      if (i++ === n) return resolve({ seconds: (now - t0) / 1000, sent: n });
      const a = (2 * Math.PI * i) / n;  // a slow circle: every move changes the view
      c.dispatchEvent(new PointerEvent('pointermove', { pointerId: 1, pointerType: 'mouse', bubbles: true, buttons: 1,
                                                       clientX: x0 - 150 * Math.cos(a), clientY: y0 + 60 * Math.sin(a) }));
      requestAnimationFrame(step);
    };
    requestAnimationFrame(step);
  }), [moves, cx, cy]);
  await page.mouse.up();
  await settle(page);
  const frames = (await page.evaluate((k) => window.vlic.frames.slice(k), n0)).filter((f) => f.drag && !f.still);
  // The page's two decoders on the same bytes (the drag's last frame), the server idle:
  // rounds alternate which goes first.
  const dec = await page.evaluate(async (n) => {
    const { bytes, type } = window.vlic.lastDragImage;
    const ways = window.vlic.decoders;
    const available = typeof ImageDecoder === 'function';
    const t = { imageDecoder: [], blob: [] };
    const once = async (name) => {
      const t0 = performance.now();
      const bmp = await ways[name](bytes, type);
      t[name].push(performance.now() - t0);
      bmp.close();
    };
    for (let i = 0; i < n; ++i) {
      const order = !available ? ['blob'] : i % 2 ? ['blob', 'imageDecoder'] : ['imageDecoder', 'blob'];
      for (const name of order) await once(name);
      await new Promise((r) => requestAnimationFrame(r));
    }
    return { ...t, available };
  }, 31);
  const errors = rec.console.filter((m) => m.type === 'error').length + rec.pageErrors.length;
  await context.close();
  // vlic bench on the same frames: what the page asks of the same size and format, from
  // where the page ran.
  const cli = ['bench', '--url', `ws://127.0.0.1:${server.port}/ws`, '--token-file', server.tokenFile, '--json',
               '--sequence', 'orbit', '--frames', '120', '--warmup', '5', '--size', `${w}x${h}`,
               ...(mode === 'still' ? ['--format', 'png'] : ['--format', 'jpeg', '--quality', '70', '--reduction', '2'])];
  const b = JSON.parse(execFileSync(vlicBin, cli, { encoding: 'utf8' }).trim().split('\n').pop());
  const p50 = (key) => pct(frames.map(key), 50);
  const r = {
    w, h, mode, nextRender, n: frames.length, fps: frames.length / seconds, inputRate: sent / seconds,
    p50: p50((f) => f.latency_ms), p95: pct(frames.map((f) => f.latency_ms), 95), send: p50((f) => f.send_to_paint_ms),
    render: p50((f) => f.render_ms), encode: p50((f) => f.encode_ms),
    // Beyond the server's render and encode until the message is in the page's hands.
    receive: p50((f) => f.receive_ms - f.render_ms - f.encode_ms), decode: p50((f) => f.decode_ms),
    // The browser's own cost per frame: send to paint less the server's render and encode.
    own: p50((f) => f.send_to_paint_ms - f.render_ms - f.encode_ms), bytes: p50((f) => f.bytes),
    cliP50: b.latency_p50_ms, cliRender: b.render_p50_ms, cliOwn: b.overhead_p50_ms, errors,
    decImageDecoder: pct(dec.imageDecoder, 50), decBlob: pct(dec.blob, 50), decAvailable: dec.available,
  };
  log(`${w}x${h} ${mode} (next render ${nextRender}): ${r.n} frames, ${f1(r.fps)} fps, input->paint p50 ${f1(r.p50)} ms, ` +
      `page overhead ${f1(r.own)} ms (decode ${f1(r.decode)}); vlic bench p50 ${f1(b.latency_p50_ms)} ms`);
  return r;
}

const cpu = (fs.readFileSync('/proc/cpuinfo', 'utf8').match(/model name\s*:\s*(.*)/) || [])[1] ?? 'unknown CPU';
const chromiumVersion = execFileSync('/usr/bin/chromium', ['--version'], { encoding: 'utf8' }).trim().split(' built')[0];
// One row per plan entry: the median over the rounds of each figure (p50s per drag).
const median = (xs) => pct(xs, 50);
function combine(rs) {
  const r = { ...rs[0] };
  for (const [k, v] of Object.entries(rs[0])) {
    if (typeof v === 'number' && !['w', 'h'].includes(k)) r[k] = median(rs.map((x) => x[k]));
  }
  r.errors = rs.reduce((a, x) => a + x.errors, 0);
  r.drags = rs.length;
  return r;
}
const pick = (w, h, mode, nr) => combine(runs.filter((r) => r.w === w && r.h === h && r.mode === mode && r.nextRender === nr));
const rows = [[640, 400], [1280, 720]].flatMap(([w, h]) => ['interactive', 'still'].map((m) => pick(w, h, m, 'arrived')));
const out = [];
out.push('## Browser viewer (`bench/web_bench.mjs`)');
out.push('');
out.push(`Written by \`node bench/web_bench.mjs\` on ${new Date().toISOString().slice(0, 10)} on this machine: ${cpu}, ` +
         `${os.cpus().length} hardware threads, no GPU (GL ${glName}), ${chromiumVersion} headless with software ` +
         `compositing, one run of ${rounds} rounds (1-minute load average ${load} as it began). \`vlic-server serve --scene cavity\` ` +
         '(128³, ray casting) and the page of `client-web/`, driven by playwright-core.');
out.push('');
out.push(`- **A row** is the median over ${rounds} rounds of one scripted orbit drag each (every figure a median of the drags' own): ${moves} pointer moves along a slow circle on the canvas, one ` +
         'per display frame, made in the page (Playwright\'s own moves, a DevTools round trip each, came at about 36 a ' +
         'second); the table gives their rate. ' +
         '*interactive* asks for what a drag asks for (`reduction` 2, JPEG quality 70, scaled up on the canvas); ' +
         '*still* makes the same drag ask for full-size PNG frames (the server\'s own still frames are left out of both).');
out.push('- **One machine.** Server, Chromium and `vlic bench` share the 2 cores, and each slows the other ' +
         '(compare the render columns with `vlic bench`\'s). The page sends its next render as the frame before ' +
         'it arrives, so that the server renders while the page decodes: the second table measures that against ' +
         'waiting for the paint. Pinning the server to one core and Chromium to the other, as two ' +
         'machines would be, was tried: Chromium on one core was slower still.');
out.push('- **Input→paint**: from the first input event not yet in a sent request to the frame drawn on the canvas ' +
         '(`performance.now()` after `drawImage` of the decoded `ImageBitmap`). It includes the wait for the frame ' +
         'in flight (one render request at a time). **Send→paint**: from the frame\'s own `render` sent to its paint. ' +
         'p50/p95 nearest-rank over the drag\'s frames; fps over the drag.');
out.push('- **Page overhead** = send→paint − render − encode, per frame: transfer, the page\'s receive, decode and ' +
         'draw. **Receive** = message in the page\'s hands − sent − render − encode; **decode** = the encoded image to an ' +
         '`ImageBitmap` by WebCodecs\' `ImageDecoder`, then `createImageBitmap` of its frame (the page is a ' +
         'secure context, served from 127.0.0.1), as the last table chose.');
out.push('- **`vlic bench`** ran right after each row against the same server, from the same place: `--sequence ' +
         'orbit`, the same size, format and reduction, 120 frames, one request in flight; latency is `render` sent to ' +
         'the frame received (the C++ client does not decode pixels); its overhead = latency − render − encode, the ' +
         'same quantity as the page\'s.');
out.push('');
out.push('| size | frames asked | moves/s | frames | fps | input→paint p50 ms | p95 ms | send→paint p50 ms | render p50 ms | encode p50 ms | receive p50 ms | decode p50 ms | page overhead p50 ms | bytes/frame | `vlic bench` p50 ms | its render p50 ms | its overhead p50 ms | console errors |');
out.push('|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|');
for (const r of rows) {
  out.push(`| ${r.w}×${r.h} | ${r.mode} | ${f1(r.inputRate)} | ${r.n} | ${f1(r.fps)} | ${f1(r.p50)} | ${f1(r.p95)} | ` +
           `${f1(r.send)} | ${f1(r.render)} | ${f1(r.encode)} | ${f1(r.receive)} | ${f1(r.decode)} | ${f1(r.own)} | ` +
           `${Math.round(r.bytes)} | ${f1(r.cliP50)} | ${f1(r.cliRender)} | ${f1(r.cliOwn)} | ${r.errors} |`);
}
out.push('');
out.push('The next render sent as soon as the frame before it arrives (the page\'s way) or once it is painted, ' +
         `1280×720, one drag of each way in each of the ${rounds} rounds; medians over the rounds as above:`);
out.push('');
out.push('| frames asked | next render sent | fps | input→paint p50 ms | send→paint p50 ms | render p50 ms | decode p50 ms | page overhead p50 ms |');
out.push('|---|---|---:|---:|---:|---:|---:|---:|');
const ratios = [];
for (const mode of ['interactive', 'still']) {
  const [a, b] = ['arrived', 'painted'].map((nr) => pick(1280, 720, mode, nr));
  for (const [r, nr] of [[a, 'on arrival'], [b, 'after paint']]) {
    out.push(`| ${mode} | ${nr} | ${f1(r.fps)} | ${f1(r.p50)} | ${f1(r.send)} | ${f1(r.render)} | ${f1(r.decode)} | ${f1(r.own)} |`);
  }
  ratios.push(`${mode}: input→paint ${(a.p50 / b.p50).toFixed(2)}× as long on arrival as after paint`);
}
out.push('');
out.push(ratios.join('; ') + '.');
out.push('');
out.push('The page\'s two decoders, timed on the same bytes after each drag (the drag\'s last frame, the server ' +
         'idle), 31 tries alternating which goes first, p50 per drag, median over the rounds:');
out.push('');
out.push('| size | frames asked | image | `ImageDecoder` → `ImageBitmap` ms | `createImageBitmap(Blob)` ms | Blob ÷ ImageDecoder |');
out.push('|---|---|---|---:|---:|---:|');
for (const r of rows) {
  const fmt = r.mode === 'still' ? `PNG ${r.w}×${r.h}` : `JPEG ${r.w / 2}×${r.h / 2}`;
  out.push(`| ${r.w}×${r.h} | ${r.mode} | ${fmt} | ${r.decAvailable ? f1(r.decImageDecoder) : 'not available'} | ` +
           `${f1(r.decBlob)} | ${r.decAvailable ? `${(r.decBlob / r.decImageDecoder).toFixed(2)}×` : '–'} |`);
}
out.push('');
const met = (ok) => (ok ? '**met**' : '**not met**');
const added = (r) => r.own - r.cliOwn;
out.push('Aims (issue 18), decided from the rows above:');
{
  const big = rows.find((r) => r.w === 1280 && r.mode === 'interactive');
  out.push(`- Interactive orbit at 1280×720 at ≥ 30 frames/s with input→paint p50 ≤ 40 ms: ` +
           `${f1(big.fps)} frames/s, ${f1(big.p50)} ms — ${met(big.fps >= 30 && big.p50 <= 40)}.`);
}
for (const mode of ['interactive', 'still']) {
  const rs = rows.filter((r) => r.mode === mode);
  out.push(`- The browser adds ≤ 5 ms p50 over \`vlic bench\` for the same frames (page overhead − its overhead), ` +
           `${mode} frames: ${rs.map((r) => `${f1(added(r))} ms (${r.w}×${r.h})`).join(', ')} — ` +
           `${met(rs.every((r) => added(r) <= 5))}.`);
}
const section = out.join('\n') + '\n';
process.stdout.write(section);

if (update) {
  const doc = fs.readFileSync(update, 'utf8');
  const start = doc.indexOf('## Browser viewer (');
  let next = start >= 0 ? doc.indexOf('\n## ', start + 3) : -1;
  const text = start < 0 ? `${doc.trimEnd()}\n\n${section}`
    : `${doc.slice(0, start)}${section}${next >= 0 ? doc.slice(next) : ''}`;
  fs.writeFileSync(update, text);
  log(`updated ${update}`);
}
