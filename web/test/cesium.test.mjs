// The browser test of cdp's Cesium terrain: builds pyramids of jacksboro (EPSG:4326, with its
// streams) and of the valley (EPSG:32633, with its river, ridge and lake shore), runs the
// real `cdp serve` on them, and opens CesiumJS (npm `cesium`, pinned in package-lock.json)
// in headless Debian Chromium (playwright-core) from a static server on another origin, so
// that the tiles are fetched cross-origin as any Cesium client on its own site does. A
// `CesiumTerrainProvider` of each pyramid loads its terrain; `Cesium.sampleTerrain` at 20
// points, at a zoom cut from each level, must give the heights of `cdp height` at that level
// (the reference: the CLI on the pyramid file, not the tile cutter). Saves
// docs/cesium-valley.png, the valley's river as a breakline of the terrain mesh.
//
//   node web/test/cesium.test.mjs        (scripts/browser-test.sh installs what it needs)
//
// Environment: CHROMIUM (default /usr/bin/chromium), CDP_BIN (a cdp binary to use instead of
// `cargo build --release`'s target/release/cdp), CESIUM_UNMINIFIED=1 serves Cesium's unminified build (readable stacks), CDP_TEST_KEEP=1 keeps the temporary
// directory (pyramids, server log). Needs PROJ's cs2cs (Debian proj-bin) for the valley's
// points: an independent reprojection, not the server's proj4rs.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { CdpServe, freePort, sleep } from './serve.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const repo = path.resolve(here, '../..');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'cdp-cesium-test-'));
const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
const cesiumDir = path.join(here, 'node_modules/cesium/Build', process.env.CESIUM_UNMINIFIED ? 'CesiumUnminified' : 'Cesium');
const cdpBin = process.env.CDP_BIN || path.join(repo, 'target/release/cdp');
const POINTS = 20;

const pyramids = {
  jacksboro: {
    build: ['data/jacksboro.tif', '--breaklines', 'data/jacksboro-streams.geojson'],
  },
  valley: {
    build: ['data/valley.tif', '--breaklines', 'data/valley-breaklines.geojson'],
  },
};

let server = null; // CdpServe
let base = ''; // cdp serve
let staticServer = null;
let pageBase = ''; // the static server of the page and of Cesium's files
let browser = null;
let page = null;
const tileResponses = []; // {url, status, origin} of every /tiles/ answer the page got
const outside = []; // requests to anywhere but the two local servers (aborted)
const pageErrors = [];

function runChecked(cmd, args, opts = {}) {
  const r = spawnSync(cmd, args, { cwd: repo, encoding: 'utf8', maxBuffer: 1 << 26, ...opts });
  if (r.status !== 0) {
    throw new Error(`${cmd} ${args.join(' ')} failed with status ${r.status}:\n${r.stderr || ''}`);
  }
  return r.stdout;
}

const TYPES = {
  '.html': 'text/html; charset=utf-8',
  '.js': 'text/javascript',
  '.mjs': 'text/javascript',
  '.css': 'text/css',
  '.json': 'application/json',
  '.png': 'image/png',
  '.jpg': 'image/jpeg',
  '.svg': 'image/svg+xml',
  '.wasm': 'application/wasm',
  '.glb': 'model/gltf-binary',
};

/** The page (`/`) and Cesium's built files (`/cesium/...`), on a port of their own. */
function startStaticServer(port) {
  const s = http.createServer((req, res) => {
    const url = new URL(req.url, 'http://x');
    let file = null;
    if (url.pathname === '/') file = path.join(here, 'cesium.html');
    else if (url.pathname.startsWith('/cesium/')) {
      const rel = decodeURIComponent(url.pathname.slice('/cesium/'.length));
      const p = path.resolve(cesiumDir, rel);
      if (p.startsWith(cesiumDir + path.sep)) file = p;
    }
    if (!file || !fs.existsSync(file) || !fs.statSync(file).isFile()) {
      res.writeHead(404, { 'content-type': 'text/plain' });
      res.end('not found');
      return;
    }
    res.writeHead(200, { 'content-type': TYPES[path.extname(file)] || 'application/octet-stream' });
    fs.createReadStream(file).pipe(res);
  });
  return new Promise((resolve) => s.listen(port, '127.0.0.1', () => resolve(s)));
}

/** A seeded generator of numbers in [0, 1) (mulberry32), so that the points are the same each run. */
function random(seed) {
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}

/** `points` ([x, y] in `crs`) to longitude/latitude with PROJ's cs2cs (EPSG:4326: as they are). */
function toLonLat(crs, points) {
  if (crs === 'EPSG:4326') return points.map((p) => [...p]);
  const out = runChecked('cs2cs', ['-f', '%.12f', crs, '+to', '+proj=longlat', '+datum=WGS84'], {
    input: points.map((p) => `${p[0]} ${p[1]}\n`).join(''),
  });
  const got = out.trim().split('\n').map((l) => l.trim().split(/\s+/).slice(0, 2).map(Number));
  assert.equal(got.length, points.length, `cs2cs gave ${got.length} points for ${points.length}`);
  return got;
}

/** `cdp height FILE --level K -` at `points`: the heights (NaN outside the level). */
function cdpHeights(file, level, points) {
  const out = runChecked(cdpBin, ['height', file, '--level', String(level), '-'], {
    input: points.map((p) => `${p[0]} ${p[1]}\n`).join(''),
  });
  const z = out.trim().split('\n').map((l) => Number(l.trim().split(/\s+/)[2]));
  assert.equal(z.length, points.length);
  return z;
}

/** Cesium's geometric error of a tile of zoom `z`, as docs/API.md gives it. */
const geometricError = (z) => (6378137 * 2 * Math.PI * 0.25) / (65 * 2) / 2 ** z;

/**
 * The level a zoom is cut from by the rule of docs/API.md ("Level of a zoom"): the coarsest
 * level whose ε ≤ g(z), the finest if none is, and the finest at the deepest zoom.
 */
function levelsOfZooms(epsilons, maxZoom) {
  const levels = [];
  for (let z = 0; z <= maxZoom; z++) {
    const k = epsilons.findIndex((e) => e <= geometricError(z));
    levels.push(z === maxZoom || k < 0 ? epsilons.length - 1 : k);
  }
  return levels;
}

before(async () => {
  if (!process.env.CDP_BIN) {
    console.log('# building cdp (cargo build --release)');
    runChecked('cargo', ['build', '--quiet', '--release', '--bin', 'cdp'], { stdio: ['ignore', 'ignore', 'inherit'] });
  }
  console.log('# building the pyramids of jacksboro and of the valley');
  for (const [name, p] of Object.entries(pyramids)) {
    p.file = path.join(tmp, `${name}.cdp`);
    runChecked(cdpBin, ['build', ...p.build, '-o', p.file, '--force']);
  }

  const port = await freePort();
  base = `http://127.0.0.1:${port}`;
  const files = Object.values(pyramids).map((p) => p.file);
  server = new CdpServe(base, cdpBin, ['serve', ...files, '--addr', `127.0.0.1:${port}`], { cwd: tmp });
  await server.ready(60000);
  for (const [name, p] of Object.entries(pyramids)) {
    p.info = await server.getJson(`/api/pyramids/${name}`);
    p.layer = await server.getJson(`/tiles/${name}/layer.json`);
  }

  const staticPort = await freePort();
  pageBase = `http://127.0.0.1:${staticPort}`;
  staticServer = await startStaticServer(staticPort);

  browser = await chromium.launch({
    executablePath,
    headless: true,
    args: [
      '--no-sandbox',
      '--disable-quic',
      '--no-first-run',
      '--disable-background-networking',
      '--disable-component-update',
      '--disable-sync',
      '--ignore-gpu-blocklist',
      '--use-angle=swiftshader',
      '--enable-unsafe-swiftshader',
    ],
  });
  const context = await browser.newContext({ viewport: { width: 960, height: 600 } });
  // Nothing but the two local servers: Cesium must need no ion, no imagery, no internet.
  await context.route('**/*', (route) => {
    const u = route.request().url();
    if (u.startsWith(base + '/') || u.startsWith(pageBase + '/') || u.startsWith('data:') || u.startsWith('blob:')) {
      return route.continue();
    }
    outside.push(u);
    return route.abort();
  });
  page = await context.newPage();
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.on('console', (m) => {
    if (m.type() === 'error') pageErrors.push(`console: ${m.text()}`);
  });
  // Every page's tile answers (the oblique view has a page of its own).
  context.on('response', (r) => {
    if (r.url().startsWith(`${base}/tiles/`)) {
      tileResponses.push({ url: r.url(), status: r.status(), origin: r.headers()['access-control-allow-origin'] });
    }
  });
  await page.goto(`${pageBase}/?server=${encodeURIComponent(base)}`);
  await page.waitForFunction(() => window.cdpCesium && window.cdpCesium.ready, null, { timeout: 30000 });
});

after(async () => {
  if (browser) await browser.close().catch(() => {});
  if (staticServer) staticServer.close();
  if (server) await server.stop();
  if (process.env.CDP_TEST_KEEP) {
    if (server) fs.writeFileSync(path.join(tmp, 'server.log'), server.log);
    console.log(`kept ${tmp}`);
  } else {
    fs.rmSync(tmp, { recursive: true, force: true });
  }
});

test("layer.json's level of each zoom follows the documented rule", () => {
  for (const [name, p] of Object.entries(pyramids)) {
    const eps = p.info.levels.map((l) => l.epsilon);
    const want = levelsOfZooms(eps, p.layer.maxzoom);
    console.log(`${name}: ε ${eps.map((e) => e.toPrecision(3)).join(', ')}; zooms 0-${p.layer.maxzoom} cut from levels ${want.join(',')}`);
    assert.deepEqual(p.layer.cdpLevels, want, `${name}: the level of each zoom`);
    assert.ok(new Set(want).size >= 3, `${name}: the zooms use several levels (${want})`);
  }
});

for (const name of Object.keys(pyramids)) {
  test(`Cesium.sampleTerrain of ${name} at ${POINTS} points gives cdp height at each zoom's level`, async () => {
    const p = pyramids[name];
    const b = p.info.bounds;
    const crs = p.info.crs;
    const levels = p.layer.cdpLevels;
    const rand = random(15 + name.length);
    // 20 points well inside the data (5 % from its bounds), in the pyramid's CRS.
    const inset = 0.05;
    const native = Array.from({ length: POINTS }, () => [
      b.min_x + (inset + (1 - 2 * inset) * rand()) * (b.max_x - b.min_x),
      b.min_y + (inset + (1 - 2 * inset) * rand()) * (b.max_y - b.min_y),
    ]);
    const lonLat = toLonLat(crs, native);
    // Metres per unit of the CRS (for the height's sensitivity to the tile's u/v grid).
    const lat0 = lonLat[0][1];
    const metresPerDegree = 111320;
    let worst = null;
    let checked = 0;
    const fails = [];
    // Each level at the deepest zoom cut from it (the finest u/v grid that level gets).
    for (const level of [...new Set(levels)]) {
      const zoom = levels.lastIndexOf(level);
      const got = await page.evaluate(([n, z, pts]) => window.cdpCesium.sample(n, z, pts), [name, zoom, lonLat]);
      // The tolerance: quantized-mesh stores u and v on a grid of 32767 steps per tile and
      // heights in 32767 steps of the tile's height range; moving a vertex by half a grid step
      // moves the surface by at most about the local slope times that distance. The slope is
      // measured from `cdp height` itself one grid step either side of the point.
      const stepDeg = 180 / 2 ** zoom / 32767;
      const step = crs === 'EPSG:4326' ? stepDeg : stepDeg * metresPerDegree; // CRS units
      const around = native.flatMap(([x, y]) => [
        [x - step, y],
        [x + step, y],
        [x, y - step],
        [x, y + step],
      ]);
      // The points and their neighbours in one `cdp height` call: the reference heights, and
      // the slope from the same level's heights.
      const all = cdpHeights(p.file, level, [...native, ...around]);
      const want = all.slice(0, POINTS);
      const zs = all.slice(POINTS);
      const heightStep = (b.max_z - b.min_z) / 32767;
      for (let i = 0; i < POINTS; i++) {
        assert.ok(Number.isFinite(want[i]), `cdp height of point ${i} ${native[i]} at level ${level}`);
        assert.ok(got[i] !== null, `${name} zoom ${zoom}: Cesium gave no height at ${lonLat[i]}`);
        const slope = Math.max(...zs.slice(4 * i, 4 * i + 4).map((z) => Math.abs(z - want[i]) / step));
        // Half a step in u and in v: √2/2 of a step; doubled for the triangle's shape and the
        // reprojection's curvature (a tile of the valley is a few hundred metres).
        // And never more than the level's ε (the bound), whichever is smaller.
        const tol = Math.min(p.info.levels[level].epsilon, heightStep + 2 * (Math.SQRT2 / 2) * step * slope + 0.01);
        const err = Math.abs(got[i] - want[i]);
        const row = { level, zoom, point: i, at: lonLat[i], cesium: got[i], cdp: want[i], err, tol };
        if (!worst || err / tol > worst.err / worst.tol) worst = row;
        if (!(err <= tol)) fails.push(row);
        checked++;
      }
    }
    console.log(
      `${name}: ${checked} heights (${POINTS} points at ${new Set(levels).size} zooms); worst ` +
        `|Cesium − cdp height| = ${worst.err.toFixed(4)} m (tolerance ${worst.tol.toFixed(4)} m) ` +
        `at level ${worst.level}, zoom ${worst.zoom}, (${worst.at.map((v) => v.toFixed(6))})`,
    );
    assert.deepEqual(fails, [], `${name}: ${fails.length} of ${checked} heights off cdp height at their level`);
  });
}

/** How many distinct colours (5 bits a channel) the WebGL canvas of `pg` shows. */
function canvasStats(pg = page) {
  return pg.evaluate(() => {
    // The drawing buffer is cleared once shown: draw a frame and read it in the same task.
    window.cdpCesium.render();
    const c = document.querySelector('#globe canvas');
    const t = document.createElement('canvas');
    t.width = c.width;
    t.height = c.height;
    const g = t.getContext('2d', { willReadFrequently: true });
    g.drawImage(c, 0, 0);
    const d = g.getImageData(0, 0, t.width, t.height).data;
    const colours = new Set();
    for (let i = 0; i < d.length; i += 4) colours.add(((d[i] >> 3) << 10) | ((d[i + 1] >> 3) << 5) | (d[i + 2] >> 3));
    return { width: t.width, height: t.height, colours: colours.size };
  });
}

/** The camera above the middle of the pyramid. */
function viewOf(name, extra) {
  const p = pyramids[name];
  const [w, s, e, n] = p.layer.bounds;
  const b = p.info.bounds;
  return {
    lon: (w + e) / 2,
    lat: (s + n) / 2,
    material: { type: 'ElevationRamp', min: b.min_z, max: b.max_z },
    ...extra,
  };
}

/** Shows `view` of pyramid `name` on `pg`; what it took, and the tile answers meanwhile. */
async function show(pg, name, view) {
  const before = tileResponses.length;
  const shown = await pg.evaluate(([n, v]) => window.cdpCesium.show(n, v), [name, view]);
  const mine = tileResponses.slice(before).filter((r) => r.url.includes(`/tiles/${name}/`));
  const zooms = mine.map((r) => Number(new URL(r.url).pathname.split('/')[3])).filter(Number.isFinite);
  console.log(
    `${name}: drawn in ${(shown.ms / 1000).toFixed(1)} s (${shown.frames} frames), ${mine.length} tile requests, ` +
      `zooms ${Math.min(...zooms)}-${Math.max(...zooms)}`,
  );
  return { shown, mine, zooms };
}

// Looking down on the middle of each pyramid, the view within its data (jacksboro about
// 30 km across, the valley 2.56 km).
for (const [name, extra] of [
  ['jacksboro', { heading: 0, pitch: -89, range: 24000, exaggeration: 2, height: 600 }],
  ['valley', { heading: 0, pitch: -89, range: 1300, exaggeration: 1.5, height: 450, wireframe: true }],
]) {
  test(`CesiumJS draws the terrain of ${name}`, async () => {
    const { shown, mine, zooms } = await show(page, name, viewOf(name, extra));
    assert.equal(shown.available, true, 'the provider has the availability of layer.json');
    assert.equal(shown.normals, true, 'the provider has vertex normals (octvertexnormals)');
    assert.ok(mine.filter((r) => r.url.endsWith('.terrain') && r.status === 200).length >= 4, 'tiles were loaded');
    assert.ok(Math.max(...zooms) >= 10, `the camera close to the ground asks for deep tiles (zoom ${Math.max(...zooms)})`);
    const px = await canvasStats();
    console.log(`canvas ${px.width}x${px.height}: ${px.colours} colours`);
    assert.ok(px.colours > 20, `the canvas shows the terrain (${px.colours} colours)`);
    if (name === 'valley') {
      // The river's meanders: the level's breakline, kept through the cut as a chain of
      // triangle edges (the wireframe), across tile boundaries.
      fs.mkdirSync(path.join(repo, 'docs'), { recursive: true });
      await page.screenshot({ path: path.join(repo, 'docs/cesium-valley.png') });
    }
  });
}

// A view that also shows the ground beyond the data's edge. Cesium refines the tiles there
// by upsampling their parents (they are not in layer.json's `available`), so every tile must
// cover its whole rectangle: the part outside the data is the fill (docs/API.md,
// "Availability"), or the upsampled children get no triangles and Cesium 1.148 stops
// rendering ("Invalid array length" in the frustum set-up). On a page of its own, so that
// the globe's tiles of the views above are not reused.
test('CesiumJS draws an oblique view across the edge of the valley', async () => {
  const p2 = await page.context().newPage();
  // A smaller canvas: SwiftShader draws the many tiles up to the horizon a frame in
  // seconds on a loaded machine.
  await p2.setViewportSize({ width: 640, height: 400 });
  const errors = [];
  p2.on('pageerror', (e) => errors.push(e.message));
  p2.on('console', (m) => {
    if (m.type() === 'error') errors.push(`console: ${m.text()}`);
  });
  await p2.goto(`${pageBase}/?server=${encodeURIComponent(base)}`);
  await p2.waitForFunction(() => window.cdpCesium && window.cdpCesium.ready, null, { timeout: 30000 });
  try {
    const view = viewOf('valley', { heading: -25, pitch: -38, range: 3600, exaggeration: 1.5, height: 450, timeoutMs: 400000 });
    const { mine } = await show(p2, 'valley', view);
    assert.ok(mine.filter((r) => r.url.endsWith('.terrain') && r.status === 200).length >= 4, 'tiles were loaded');
    // The view does show ground beyond the data: some of a grid of canvas points sees the
    // globe outside the pyramid's bounds (layer.json's, grown by 1 %), some inside.
    const [w, s, e, n] = pyramids.valley.layer.bounds;
    const seen = await p2.evaluate(() => {
      const out = [];
      for (let i = 0; i <= 10; i++) for (let j = 0; j <= 10; j++) out.push(window.cdpCesium.pick(i / 10, j / 10));
      return out;
    });
    const ground = seen.filter((p) => p !== null);
    const beyond = ground.filter(([lon, lat]) => lon < w || lon > e || lat < s || lat > n);
    console.log(`valley, oblique: ${ground.length} of ${seen.length} canvas points see the ground, ${beyond.length} beyond the data`);
    assert.ok(beyond.length >= 5, `the view shows the ground beyond the data (${beyond.length} points)`);
    assert.ok(ground.length - beyond.length >= 5, `and the data (${ground.length - beyond.length} points)`);
    const px = await canvasStats(p2);
    console.log(`canvas ${px.width}x${px.height}: ${px.colours} colours`);
    assert.ok(px.colours > 20, `the canvas shows the terrain (${px.colours} colours)`);
  } finally {
    await p2.close();
  }
  assert.deepEqual(errors, [], 'no errors in the page (Cesium kept rendering)');
});

test('every tile Cesium asked for existed, cross-origin', () => {
  const bad = tileResponses.filter((r) => r.status !== 200);
  console.log(`${tileResponses.length} /tiles/ requests, ${bad.length} not 200`);
  assert.ok(tileResponses.length > 20);
  assert.deepEqual(bad, [], 'no tile request answered other than 200 (layer.json availability)');
  assert.ok(tileResponses.every((r) => r.origin === '*'), 'Access-Control-Allow-Origin: * on every answer');
});

test('no request left the machine, no errors in the page', () => {
  assert.deepEqual(outside, []);
  assert.deepEqual(pageErrors, []);
});
