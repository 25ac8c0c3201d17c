// The browser test of the web viewer: builds a sample pyramid, runs the real `cdp serve` on
// it, opens the viewer in headless Debian Chromium (playwright-core, no browser download)
// and checks what a person would see. Saves docs/viewer-level1.png, docs/viewer-level4.png
// and docs/viewer-zoom.png.
//
//   node web/test/viewer.test.mjs        (scripts/browser-test.sh installs what it needs)
//
// Environment: CHROMIUM (default /usr/bin/chromium), CDP_TEST_KEEP=1 keeps the temporary
// directory (pyramids, server log).
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { CdpServe, freePort, sleep } from './serve.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const repo = path.resolve(here, '../..');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'cdp-web-test-'));
const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
// A limit low enough that the whole finest level (about 9,000 triangles) is refused with a
// 413, and high enough for the whole of level 4 (about 4,400).
const MAX_TRIANGLES = 6000;

let server = null; // CdpServe
let base = '';
let context = null;
let page = null;
let info = null; // GET /api/pyramids/valley
const apiRequests = []; // {url, status} of every API answer the page got
const pageErrors = [];

function cargoCdp(args, opts = {}) {
  return ['cargo', ['run', '--quiet', '--release', '--bin', 'cdp', '--', ...args], { cwd: repo, ...opts }];
}

function runChecked(cmd, args, opts) {
  const r = spawnSync(cmd, args, { stdio: ['ignore', 'inherit', 'inherit'], ...opts });
  if (r.status !== 0) throw new Error(`${cmd} ${args.join(' ')} failed with status ${r.status}`);
}

/** What the WebGL canvas shows: distinct colours, the share of non-background pixels, a hash. */
function canvasStats() {
  return page.evaluate(() => {
    const c = document.querySelector('#view canvas');
    const t = document.createElement('canvas');
    t.width = c.width;
    t.height = c.height;
    const g = t.getContext('2d', { willReadFrequently: true });
    g.drawImage(c, 0, 0);
    const d = g.getImageData(0, 0, t.width, t.height).data;
    const bg = [d[0], d[1], d[2]];
    const colours = new Set();
    let other = 0;
    let hash = 2166136261;
    for (let i = 0; i < d.length; i += 4) {
      if (Math.abs(d[i] - bg[0]) + Math.abs(d[i + 1] - bg[1]) + Math.abs(d[i + 2] - bg[2]) > 12) other++;
      colours.add(((d[i] >> 3) << 10) | ((d[i + 1] >> 3) << 5) | (d[i + 2] >> 3));
      hash = Math.imul(hash ^ d[i] ^ (d[i + 1] << 8) ^ (d[i + 2] << 16), 16777619) >>> 0;
    }
    return { width: t.width, height: t.height, colours: colours.size, covered: other / (d.length / 4), hash };
  });
}

// As the viewer writes them.
const fmtInt = (n) => Number(n).toLocaleString('en-US');
const fmtEps = (v) => (v >= 10 ? v.toFixed(1) : v >= 1 ? v.toFixed(2) : v.toPrecision(3));
const escape = (s) => s.replace(/[.*+?^${}()|[\]\\]/g, '\\$&');

const viewerState = (p = page) => p.evaluate(() => window.cdpViewer.state());

/** Waits until the viewer (in page `p`) shows a mesh and `pred(state)` holds. */
async function waitForViewer(pred, what, timeout = 30000, p = page) {
  try {
    await p.waitForFunction(
      (src) => {
        const s = window.cdpViewer && window.cdpViewer.state();
        return s && document.body.dataset.state === 'ready' && new Function('s', `return (${src})(s)`)(s);
      },
      pred.toString(),
      { timeout, polling: 50 },
    );
  } catch (e) {
    throw new Error(`timed out waiting for ${what}; state: ${JSON.stringify(await viewerState(p))}`);
  }
  return viewerState();
}

async function setSlider(id, value) {
  await page.evaluate(
    ([id, value]) => {
      const el = document.getElementById(id);
      el.value = String(value);
      el.dispatchEvent(new Event('input', { bubbles: true }));
      el.dispatchEvent(new Event('change', { bubbles: true }));
    },
    [id, value],
  );
}

const trianglesRequests = () => apiRequests.filter((r) => /\/levels\/\d+\/triangles\?/.test(r.url));
const bboxOf = (url) => new URL(url).searchParams.get('bbox').split(',').map(Number);
const levelOf = (url) => Number(new URL(url).pathname.match(/\/levels\/(\d+)\//)[1]);

before(async () => {
  // A six-level pyramid of the sample valley with its breaklines, and a three-level one.
  const valley = path.join(tmp, 'valley.cdp');
  const valley3 = path.join(tmp, 'valley-3.cdp');
  const build = ['build', 'data/valley.tif', '--breaklines', 'data/valley-breaklines.geojson'];
  console.log('# building cdp and two pyramids of data/valley.tif (cargo run --release)');
  const quiet = { stdio: ['ignore', 'ignore', 'inherit'] };
  runChecked(...cargoCdp([...build, '-o', valley, '--force'], quiet));
  runChecked(...cargoCdp([...build, '--levels', '20,5,1', '-o', valley3, '--force'], quiet));
  console.log(`# built ${valley} and ${valley3}`);

  const port = await freePort();
  base = `http://127.0.0.1:${port}`;
  const [cmd, args, opts] = cargoCdp([
    'serve', valley, valley3, '--addr', `127.0.0.1:${port}`, '--web', 'web', '--max-triangles', String(MAX_TRIANGLES),
  ]);
  // Its own process group, so that the server (under cargo) is stopped with it.
  server = new CdpServe(base, cmd, args, opts);
  await server.ready(180000);
  info = await server.getJson('/api/pyramids/valley');
  assert.equal(info.levels.length, 6);
  assert.ok(
    info.levels[4].triangles <= MAX_TRIANGLES && info.levels[5].triangles > MAX_TRIANGLES,
    `MAX_TRIANGLES (${MAX_TRIANGLES}) must lie between the triangles of levels 4 and 5: ${info.levels.map((l) => l.triangles)}`,
  );

  const userDataDir = fs.mkdtempSync(path.join(tmp, 'chromium-'));
  context = await chromium.launchPersistentContext(userDataDir, {
    executablePath,
    headless: true,
    viewport: { width: 1280, height: 800 },
    args: [
      '--headless',
      '--no-sandbox',
      '--disable-gpu',
      '--disable-quic',
      '--no-first-run',
      '--disable-background-networking',
      '--disable-component-update',
      '--disable-sync',
      '--use-angle=swiftshader',
      '--enable-unsafe-swiftshader',
    ],
  });
  page = context.pages()[0] || (await context.newPage());
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.on('console', (m) => {
    if (m.type() === 'error') pageErrors.push(`console: ${m.text()}`);
  });
  page.on('response', (r) => {
    if (r.url().includes('/api/')) apiRequests.push({ url: r.url(), status: r.status() });
  });
});

after(async () => {
  if (context) await context.close().catch(() => {});
  if (server) await server.stop();
  if (process.env.CDP_TEST_KEEP) {
    if (server) fs.writeFileSync(path.join(tmp, 'server.log'), server.log);
    console.log(`kept ${tmp}`);
  } else {
    fs.rmSync(tmp, { recursive: true, force: true });
  }
});

test('the viewer loads from cdp serve and draws the surface', async () => {
  await page.goto(`${base}/`);
  const ready = await page.evaluate(() => window.cdpViewer.ready);
  assert.equal(ready.pyramid, 'valley');
  assert.deepEqual(ready.pyramids.sort(), ['valley', 'valley-3']);
  assert.equal(ready.mode, 'zoom');
  const s = await waitForViewer((s) => s.triangles > 0, 'the first mesh');
  assert.ok(s.level >= 0 && s.level < 6, `level ${s.level}`);
  assert.ok(s.fetches >= 1);
  assert.ok(trianglesRequests().some((r) => r.status === 200), 'a triangles request answered 200');
  assert.equal(await page.locator('#pyramid-row').isVisible(), true, 'the pyramid picker is shown for two pyramids');

  const px = await canvasStats();
  console.log(`canvas ${px.width}x${px.height}: ${px.colours} colours, ${(100 * px.covered).toFixed(1)}% not background`);
  assert.ok(px.width > 500 && px.height > 400, 'the canvas fills the view');
  assert.ok(px.colours > 50, `the canvas is not blank (${px.colours} colours)`);
  assert.ok(px.covered > 0.2, `the surface covers the view (${(100 * px.covered).toFixed(1)}%)`);
});

test('the level slider changes the level on screen', async () => {
  await setSlider('level', 1);
  const s1 = await waitForViewer((s) => s.level === 1 && s.mode === 'level', 'level 1');
  assert.equal(s1.triangles, info.levels[1].triangles, 'all of level 1 is shown');
  const text1 = await page.locator('#level-info').innerText();
  assert.match(text1, new RegExp(escape(`ε = ${fmtEps(info.levels[1].epsilon)} · ${fmtInt(info.levels[1].triangles)} triangles on screen`)));
  assert.match(await page.locator('#level-value').innerText(), /^1 of 0–5$/);
  await page.evaluate(() => window.cdpViewer.setWireframe(true));
  await page.waitForTimeout(200);
  const px1 = await canvasStats();
  fs.mkdirSync(path.join(repo, 'docs'), { recursive: true });
  await page.screenshot({ path: path.join(repo, 'docs/viewer-level1.png') });

  await setSlider('level', 4);
  const s4 = await waitForViewer((s) => s.level === 4, 'level 4');
  assert.equal(s4.triangles, info.levels[4].triangles);
  assert.notEqual(s4.triangles, s1.triangles, 'the triangle count changed');
  assert.ok(s4.fetches > s1.fetches);
  const text4 = await page.locator('#level-info').innerText();
  assert.match(text4, new RegExp(escape(`ε = ${fmtEps(info.levels[4].epsilon)} · ${fmtInt(info.levels[4].triangles)} triangles on screen`)));
  await page.waitForTimeout(200);
  const px4 = await canvasStats();
  assert.notEqual(px4.hash, px1.hash, 'the picture changed');
  await page.screenshot({ path: path.join(repo, 'docs/viewer-level4.png') });
  await page.evaluate(() => window.cdpViewer.setWireframe(false));
});

test('wireframe, constraint edges and vertical exaggeration change the picture', async () => {
  await page.evaluate(() => {
    window.cdpViewer.setWireframe(false);
    window.cdpViewer.setConstraints(true);
  });
  await page.waitForTimeout(200);
  const a = await canvasStats();
  await page.locator('#wireframe').check();
  await page.waitForTimeout(200);
  assert.equal((await viewerState()).wireframe, true);
  const b = await canvasStats();
  assert.notEqual(b.hash, a.hash, 'the wireframe shows');
  await page.locator('#wireframe').uncheck();

  await page.locator('#constraints').uncheck();
  await page.waitForTimeout(200);
  assert.equal((await viewerState()).constraints, false);
  const c = await canvasStats();
  assert.notEqual(c.hash, a.hash, 'hiding the constraint edges changes the picture');
  await page.locator('#constraints').check();

  await setSlider('exaggeration', 6);
  await page.waitForTimeout(200);
  assert.equal((await viewerState()).exaggeration, 6);
  assert.match(await page.locator('#exaggeration-value').innerText(), /×6/);
  const d = await canvasStats();
  assert.notEqual(d.hash, a.hash, 'the exaggeration changes the picture');
  await setSlider('exaggeration', 2);
});

test('zoom mode loads a finer level for the visible part only', async () => {
  await page.locator('#zoom-mode').check();
  await page.locator('#reset-view').click();
  const s0 = await waitForViewer((s) => s.mode === 'zoom' && s.levelForCalls > 0, 'zoom mode on the whole valley');
  const before = trianglesRequests().length;
  const f0 = s0.fetches;
  const l0 = s0.level;
  // 300 m of the river's meanders (the valley is 2,560 m wide).
  const bbox = [500850, 5201050, 501150, 5201350];
  const s = await page.evaluate((b) => window.cdpViewer.zoomTo(b), bbox);
  await waitForViewer(() => true, 'the zoomed mesh');
  console.log(`whole view: level ${l0}; zoomed to ${bbox}: level ${s.level}, ${s.triangles} triangles`);
  assert.equal(s.mode, 'zoom');
  assert.ok(s.level > l0, `a finer level (${s.level}) than for the whole view (${l0})`);
  assert.ok(s.fetches > f0, 'a fetch');
  assert.ok(s.triangles < info.levels[s.level].triangles / 2, 'only part of the level is shown');
  assert.deepEqual(s.base, { level: 0, triangles: info.levels[0].triangles, visible: true }, 'level 0 around the window');
  const req = trianglesRequests().slice(before);
  assert.ok(req.length >= 1, 'the page asked the server for triangles');
  const last = req[req.length - 1];
  assert.equal(last.status, 200);
  assert.equal(levelOf(last.url), s.level);
  const w = bboxOf(last.url);
  assert.ok(w[2] - w[0] < 0.6 * (info.bounds.max_x - info.bounds.min_x), `a window of the valley: ${w}`);
  const cx = (bbox[0] + bbox[2]) / 2;
  const cy = (bbox[1] + bbox[3]) / 2;
  assert.ok(w[0] < cx && cx < w[2] && w[1] < cy && cy < w[3], `the window ${w} holds the zoomed place`);
  assert.ok(apiRequests.slice(-5).some((r) => r.url.includes('/level-for?') && r.status === 200), 'level-for was asked');
  await page.evaluate(() => window.cdpViewer.setWireframe(true));
  await page.waitForTimeout(200);
  await page.screenshot({ path: path.join(repo, 'docs/viewer-zoom.png') });
  await page.evaluate(() => window.cdpViewer.setWireframe(false));

  // The wheel (as a person zooms out) goes back to a coarser level, after the debounce.
  await page.mouse.move(800, 400);
  for (let i = 0; i < 12; i++) await page.mouse.wheel(0, 400);
  await page.waitForTimeout(50);
  const out = await waitForViewer(() => true, 'zooming out');
  assert.ok(out.level < s.level, `zooming out shows a coarser level (${out.level} < ${s.level})`);
});

test('two people zoomed to about the same place ask the same window, answered once', async () => {
  // Two more people, each with a page of their own, zoom to the river's meanders 2 m apart.
  const people = [];
  for (const shift of [0, 2]) {
    const p = await context.newPage();
    const answers = [];
    p.on('response', (r) => {
      if (/\/levels\/\d+\/triangles\?/.test(r.url())) answers.push({ url: r.url(), cache: r.headers()['x-cache'] });
    });
    await p.goto(`${base}/`);
    await waitForViewer(() => true, 'a second viewer', 30000, p);
    await p.locator('#zoom-mode').check();
    await waitForViewer((s) => s.mode === 'zoom' && s.levelForCalls > 0, 'zoom mode', 30000, p);
    const bbox = [500850 + shift, 5201050 + shift, 501150 + shift, 5201350 + shift];
    const s = await p.evaluate((b) => window.cdpViewer.zoomTo(b), bbox);
    await waitForViewer(() => true, 'the zoomed mesh', 30000, p);
    people.push({ page: p, answers, level: s.level });
  }
  const [a, b] = people.map((q) => q.answers[q.answers.length - 1]);
  console.log(`first: ${a.url} (${a.cache}); second: ${b.url} (${b.cache})`);
  assert.equal(people[0].level, people[1].level, 'the same level for the same view');
  assert.equal(b.url, a.url, 'the same window');
  assert.equal(b.cache, 'hit', 'the second answer came from the cache');
  for (const q of people) await q.page.close();
});

test('the height under the cursor is shown', async () => {
  await page.locator('#reset-view').click();
  await waitForViewer(() => true, 'the whole valley');
  const box = await page.locator('#view canvas').boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.waitForFunction(() => /server: z/.test(document.getElementById('status-cursor').textContent), null, {
    timeout: 10000,
  });
  const text = await page.locator('#status-cursor').innerText();
  const s = await viewerState();
  console.log(`status line: ${text}`);
  const m = text.match(/x ([\d.]+)\s+y ([\d.]+)\s+z ([\d.]+).*server: z ([\d.]+) at level (\d+)/);
  assert.ok(m, text);
  const [x, y, zMesh, zServer] = m.slice(1, 5).map(Number);
  assert.ok(x > info.bounds.min_x && x < info.bounds.max_x && y > info.bounds.min_y && y < info.bounds.max_y);
  assert.equal(Number(m[5]), s.level);
  const h = await server.getJson(`/api/pyramids/valley/height?x=${s.cursor.x}&y=${s.cursor.y}&level=${s.level}`);
  assert.ok(Math.abs(h.z - zServer) < 0.01, `server z ${zServer} vs ${h.z}`);
  assert.ok(Math.abs(zMesh - zServer) < 0.05, `mesh z ${zMesh} vs server z ${zServer}`);
});

test('a refused request (413) is shown on screen', async () => {
  const s0 = await viewerState();
  const err = await page.evaluate(() => window.cdpViewer.setLevel(5).then(() => null, (e) => e.message));
  assert.ok(err, 'setLevel(5) fails: the whole finest level is over the server limit');
  await page.locator('#error').waitFor({ state: 'visible' });
  const text = await page.locator('#error-text').innerText();
  console.log(`error on screen: ${text}`);
  assert.match(text, /413/);
  assert.match(text, /6,?000/);
  const s = await viewerState();
  assert.equal(s.level, s0.level, 'the mesh on screen stays');
  assert.ok(trianglesRequests().some((r) => r.status === 413));
  await page.locator('#error-close').click();
  assert.equal(await page.locator('#error').isVisible(), false);
});

test('the pyramid picker switches pyramids', async () => {
  await page.locator('#pyramid').selectOption('valley-3');
  const s = await waitForViewer((s) => s.pyramid === 'valley-3' && s.triangles > 0, 'the other pyramid');
  assert.equal(await page.locator('#level').getAttribute('max'), '2');
  assert.equal(await page.locator('#levels tbody tr').count(), 3);
  assert.ok(s.level >= 0 && s.level <= 2);
  await page.locator('#pyramid').selectOption('valley');
  await waitForViewer((s) => s.pyramid === 'valley', 'back to valley');
});

test('no errors in the page', () => {
  // The 413 of the test above is logged by the browser as a failed resource; nothing else.
  const real = pageErrors.filter((e) => !/status of 413/.test(e));
  assert.deepEqual(real, []);
});
