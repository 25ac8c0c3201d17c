// The cdp web viewer: a shaded 3D view of one level of a pyramid served by `cdp serve`,
// with a level slider and a zoom mode that loads finer levels for the visible part only.
import * as THREE from './vendor/three.module.min.js';
import { OrbitControls } from './vendor/OrbitControls.js';
import { api } from './api.js';
import { buildLevel, disposeLevel, rampCss, setLineWidth, setBaseHole, COLORS } from './terrain.js';
import { visibleBbox, bboxContains, padBbox, snapBbox, frameBbox, updateClipping, surfaceHeight } from './view.js';

/** Tolerance of the zoom mode: the level's ε may span this many pixels of the view. */
const TOLERANCE_PX = 1.5;
/** Wait this long after the camera stops before asking for another level (ms). */
const ZOOM_DEBOUNCE_MS = 300;
/** What is fetched around the visible window, so small pans need no new fetch. */
const ZOOM_PAD = 0.15;
/** The base surface around zoom mode's windows: the coarsest level, if it has at most this many triangles. */
const BASE_MAX_TRIANGLES = 50000;

const $ = (id) => document.getElementById(id);
const el = {
  view: $('view'),
  pyramidRow: $('pyramid-row'),
  pyramid: $('pyramid'),
  pyramidInfo: $('pyramid-info'),
  level: $('level'),
  levelValue: $('level-value'),
  levelInfo: $('level-info'),
  zoomMode: $('zoom-mode'),
  exaggeration: $('exaggeration'),
  exaggerationValue: $('exaggeration-value'),
  constraints: $('constraints'),
  wireframe: $('wireframe'),
  resetView: $('reset-view'),
  levelsBody: document.querySelector('#levels tbody'),
  zMin: $('z-min'),
  zMax: $('z-max'),
  ramp: $('ramp'),
  error: $('error'),
  errorText: $('error-text'),
  errorClose: $('error-close'),
  busy: $('busy'),
  statusCursor: $('status-cursor'),
  statusView: $('status-view'),
};

const fmtInt = (n) => Number(n).toLocaleString('en-US');
const fmt = (v, d = 2) => (Number.isFinite(v) ? Number(v).toFixed(d) : '–');
function fmtEps(v) {
  if (!Number.isFinite(v)) return '–';
  return v >= 10 ? v.toFixed(1) : v >= 1 ? v.toFixed(2) : v.toPrecision(3);
}

// ---------------------------------------------------------------------------------------
// State

const state = {
  pyramids: [],
  name: null,
  info: null, // GET /api/pyramids/{name}
  bounds: null,
  origin: null, // {x, y, z, sx, sy}
  level: null, // the level on screen
  mode: el.zoomMode.checked ? 'zoom' : 'level',
  loadedBbox: null, // the window of the level on screen (the whole bounds if all of it)
  counts: null, // of what is on screen
  fetches: 0, // triangle fetches shown
  levelForCalls: 0,
  fetchLog: [],
  exaggeration: Number(el.exaggeration.value),
  wireframe: el.wireframe.checked,
  showConstraints: el.constraints.checked,
  error: null,
  cursor: null,
};

// ---------------------------------------------------------------------------------------
// three.js scene

const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
renderer.localClippingEnabled = true; // the base surface has a hole where the window is
setLineWidth(2.5 * renderer.getPixelRatio());
el.view.appendChild(renderer.domElement);
const canvas = renderer.domElement;
canvas.id = 'canvas';

const scene = new THREE.Scene();
scene.background = new THREE.Color(COLORS.background);
const terrainRoot = new THREE.Group();
terrainRoot.scale.z = state.exaggeration;
scene.add(terrainRoot);

scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8070, 1.1));
const sun = new THREE.DirectionalLight(0xffffff, 2.2);
sun.position.set(-1, 0.6, 0.9); // from the west-north-west, fairly low, for relief
scene.add(sun);

const camera = new THREE.PerspectiveCamera(45, 1, 0.1, 1e6);
camera.up.set(0, 0, 1);
const controls = new OrbitControls(camera, canvas);
controls.screenSpacePanning = false; // pan along the ground
controls.maxPolarAngle = THREE.MathUtils.degToRad(88);
controls.zoomToCursor = true;

let current = null; // what buildLevel made, on screen
// The coarsest level, whole, shown around the window in zoom mode so that what lies outside
// it is not empty while the camera moves: {name, level, built}.
let base = null;

let renderQueued = false;
function requestRender() {
  if (renderQueued) return;
  renderQueued = true;
  requestAnimationFrame(() => {
    renderQueued = false;
    renderer.render(scene, camera);
  });
}

function resize() {
  const w = Math.max(1, el.view.clientWidth);
  const h = Math.max(1, el.view.clientHeight);
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  requestRender();
}
new ResizeObserver(() => {
  resize();
  scheduleZoom();
}).observe(el.view);
resize();

function sceneExtent() {
  const b = state.bounds;
  const o = state.origin;
  return b ? Math.max((b.max_x - b.min_x) * o.sx, (b.max_y - b.min_y) * o.sy, 1e-9) : 1;
}

controls.addEventListener('change', () => {
  updateClipping(camera, controls, sceneExtent());
  requestRender();
  scheduleZoom();
});

// ---------------------------------------------------------------------------------------
// Messages

function showError(e) {
  const msg = typeof e === 'string' ? e : e && e.message ? e.message : String(e);
  console.warn('cdp viewer:', msg);
  state.error = { message: msg, status: e && e.status };
  el.errorText.textContent = msg;
  el.error.hidden = false;
}
function clearError() {
  state.error = null;
  el.error.hidden = true;
}
el.errorClose.addEventListener('click', clearError);

let busyCount = 0;
function busy(delta) {
  busyCount = Math.max(0, busyCount + delta);
  el.busy.hidden = busyCount === 0;
}
function setPageState(s) {
  document.body.dataset.state = s;
}

// ---------------------------------------------------------------------------------------
// Loading a level (or a window of it) and putting it on screen

let loadSeq = 0;
let loadAbort = null;

/**
 * Fetches level k (all of it, or what meets bbox) and shows it. Resolves to true when it is
 * on screen, false when a later load replaced the request; rejects on a failed request.
 */
async function showLevel(k, bbox, { keepError = false } = {}) {
  const seq = ++loadSeq;
  if (loadAbort) loadAbort.abort();
  const abort = new AbortController();
  loadAbort = abort;
  const name = state.name;
  setPageState('loading');
  busy(+1);
  try {
    // The server always wants a window: all of the level is the window of the bounds.
    const data = await api.triangles(name, k, bbox || boundsBbox(), { signal: abort.signal });
    if (seq !== loadSeq || name !== state.name) return false;
    const built = buildLevel(data, state.origin, [state.bounds.min_z, state.bounds.max_z]);
    disposeLevel(current);
    current = built;
    terrainRoot.add(built.group);
    applyDisplayOptions();
    state.level = k;
    state.loadedBbox = bbox ? bbox.slice() : boundsBbox();
    state.counts = built.counts;
    state.fetches += 1;
    state.fetchLog.push({ level: k, bbox: state.loadedBbox.slice(), whole: !bbox, triangles: built.counts.triangles });
    updateBase();
    if (!keepError) clearError();
    updateLevelUi();
    requestRender();
    // The page counts as ready once the new mesh has been drawn.
    await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
    if (seq === loadSeq) setPageState('ready');
    return true;
  } catch (e) {
    if (e.name === 'AbortError' || seq !== loadSeq) return false;
    setPageState('error');
    throw e;
  } finally {
    busy(-1);
  }
}

function boundsBbox() {
  const b = state.bounds;
  return [b.min_x, b.min_y, b.max_x, b.max_y];
}

/** Fetches the base surface of the pyramid on screen (no error if it cannot be had). */
async function loadBase(name) {
  const l0 = state.info.levels[0];
  if (!l0 || l0.triangles > BASE_MAX_TRIANGLES) return;
  try {
    const data = await api.triangles(name, 0, boundsBbox());
    if (name !== state.name) return;
    disposeLevel(base && base.built);
    base = { name, level: 0, built: buildLevel(data, state.origin, [state.bounds.min_z, state.bounds.max_z], { base: true }) };
    terrainRoot.add(base.built.group);
    updateBase();
  } catch (e) {
    console.warn('cdp viewer: no base surface:', e.message);
  }
}

/** Shows the base around the window in zoom mode, when the window is not all of the pyramid. */
function updateBase() {
  if (!base) return;
  const b = state.loadedBbox;
  const o = state.origin;
  const show = state.mode === 'zoom' && !!current && !!b && !bboxContains(b, boundsBbox()) && state.level > base.level;
  base.built.group.visible = show;
  setBaseHole(show ? [(b[0] - o.x) * o.sx, (b[1] - o.y) * o.sy, (b[2] - o.x) * o.sx, (b[3] - o.y) * o.sy] : null);
  requestRender();
}

function applyDisplayOptions() {
  terrainRoot.scale.z = state.exaggeration;
  if (!current) return;
  current.wire.visible = state.wireframe;
  for (const [kind, line] of Object.entries(current.lines)) {
    line.visible = state.showConstraints && current.counts[kind] > 0;
  }
  requestRender();
}

// ---------------------------------------------------------------------------------------
// Zoom mode

let zoomTimer = null;
let zoomSeq = 0;

function scheduleZoom() {
  if (state.mode !== 'zoom' || !state.name) return;
  clearTimeout(zoomTimer);
  setPageState('pending');
  zoomTimer = setTimeout(() => {
    zoomTimer = null;
    updateZoom().catch(onLoadError);
  }, ZOOM_DEBOUNCE_MS);
}

function onLoadError(e) {
  showError(e);
}

/**
 * Zoom mode's step: the visible window, the level for it (`level-for`), and a fetch of that
 * level for the window only, unless what is on screen is that level and covers the window.
 */
async function updateZoom() {
  const seq = ++zoomSeq;
  const name = state.name;
  if (state.mode !== 'zoom' || !name) return 'stale';
  const vis = visibleBbox(camera, state.bounds, state.origin, state.exaggeration, {
    mesh: current && current.surface,
    base: base && base.built.group.visible ? base.built.surface : null,
  });
  if (!vis) {
    setPageState('ready');
    return 'nothing visible';
  }
  const width = canvas.clientWidth || el.view.clientWidth;
  busy(+1);
  let lf;
  try {
    lf = await levelFor(name, vis, width);
  } catch (e) {
    if (seq === zoomSeq) setPageState('error');
    throw e;
  } finally {
    busy(-1);
  }
  state.levelForCalls += 1;
  if (seq !== zoomSeq || state.mode !== 'zoom' || name !== state.name) return 'stale';
  // On a grid, so that nearby views of many people share one window (and one cached answer).
  const want = snapBbox(padBbox(vis, ZOOM_PAD, state.bounds), state.bounds);
  // Levels the server refused (413) for a window at most this big are not asked again.
  let k = lf.level;
  let refused = null;
  while (k > 0 && tooBig[k] && tooBig[k].area <= bboxArea(want)) {
    refused = refused || tooBig[k].error;
    k--;
  }
  if (k === state.level && state.loadedBbox && bboxContains(state.loadedBbox, vis)) {
    if (!zoomTimer && busyCount === 0) setPageState('ready');
    return 'kept';
  }
  for (; ; k--) {
    try {
      const shown = await showLevel(k, want, { keepError: refused !== null });
      if (shown && refused) {
        showError(`Showing level ${k}: level ${lf.level} of this view is refused (${refused.message}). Zoom in for finer levels.`);
      }
      return shown ? 'shown' : 'stale';
    } catch (e) {
      if (e.status === 413 && k > 0 && seq === zoomSeq) {
        if (!tooBig[k] || tooBig[k].area > bboxArea(want)) tooBig[k] = { area: bboxArea(want), error: e };
        refused = refused || e;
        continue;
      }
      throw e;
    }
  }
}

/** Per level, the smallest window the server refused (413) for the pyramid on screen. */
let tooBig = {};
const bboxArea = (b) => (b[2] - b[0]) * (b[3] - b[1]);

/**
 * `level-for` of the server for the window vis shown width pixels wide. The server divides
 * the window's width in data units by the pixels; for a geographic CRS these are degrees
 * while ε is in metres, so the tolerance is given in metres per degree there. If the
 * server's units_per_pixel shows that it converts degrees to metres itself, it is asked
 * again with the plain tolerance.
 */
async function levelFor(name, vis, width) {
  const sx = state.origin.sx;
  if (sx === 1) return api.levelFor(name, vis, width, TOLERANCE_PX);
  const lf = await api.levelFor(name, vis, width, TOLERANCE_PX * sx);
  const degreesPerPixel = (vis[2] - vis[0]) / width;
  if (lf.units_per_pixel > 10 * degreesPerPixel) return api.levelFor(name, vis, width, TOLERANCE_PX);
  return lf;
}

function setMode(mode) {
  state.mode = mode;
  el.zoomMode.checked = mode === 'zoom';
  if (mode !== 'zoom') {
    clearTimeout(zoomTimer);
    zoomTimer = null;
    zoomSeq++;
    if (busyCount === 0 && current) setPageState('ready');
  }
  updateLevelUi();
  updateBase();
  if (mode === 'zoom') scheduleZoom();
}

el.zoomMode.addEventListener('change', () => setMode(el.zoomMode.checked ? 'zoom' : 'level'));

// ---------------------------------------------------------------------------------------
// Level UI

function levelInfo(k) {
  return state.info && state.info.levels.find((l) => l.level === k);
}

function updateLevelUi() {
  const k = state.level;
  const info = levelInfo(k);
  el.level.value = k ?? 0;
  el.levelValue.textContent = k == null ? '–' : `${k} of 0–${state.info.levels.length - 1}`;
  if (info && state.counts) {
    const part = state.counts.triangles !== info.triangles;
    const b = state.loadedBbox;
    const o = state.origin;
    const win = part
      ? `<br>window ${fmt(((b[2] - b[0]) * o.sx) / 1000, 2)} × ${fmt(((b[3] - b[1]) * o.sy) / 1000, 2)} km`
      : '';
    el.levelInfo.innerHTML =
      `ε = <b id="level-epsilon">${fmtEps(info.epsilon)}</b> · ` +
      `<b id="level-triangles">${fmtInt(state.counts.triangles)}</b> triangles on screen` +
      (part ? ` (of ${fmtInt(info.triangles)})` : '') +
      `<br>${fmtInt(state.counts.real)} breakline and ${fmtInt(state.counts.generalized)} generalized edges` +
      win +
      `<br><span class="muted">${state.mode === 'zoom' ? 'zoom mode: level chosen for the view' : 'level mode: the whole level'}</span>`;
  }
  for (const tr of el.levelsBody.children) tr.classList.toggle('current', Number(tr.dataset.level) === k);
  el.statusView.textContent =
    k == null
      ? ''
      : `${state.name} · level ${k} · ${fmtInt(state.counts ? state.counts.triangles : 0)} triangles · ${state.mode} mode · ${state.info.crs || 'no CRS'}`;
}

let levelTimer = null;
el.level.addEventListener('input', () => {
  const k = Number(el.level.value);
  el.levelValue.textContent = `${k} of 0–${state.info.levels.length - 1}`;
  clearTimeout(levelTimer);
  levelTimer = setTimeout(() => setLevel(k).catch(() => {}), 120);
});

/** Shows all of level k (level mode). */
async function setLevel(k) {
  k = Number(k);
  if (!state.info || !Number.isInteger(k) || k < 0 || k >= state.info.levels.length) {
    const msg = `no level ${k} in ${state.name}`;
    showError(msg);
    throw new Error(msg);
  }
  clearTimeout(zoomTimer);
  zoomSeq++;
  if (state.mode !== 'level') {
    state.mode = 'level';
    el.zoomMode.checked = false;
  }
  try {
    await showLevel(k, null);
  } catch (e) {
    showError(e.status === 413 ? `${e.message}. Level ${k} is too big to show whole: use zoom mode.` : e);
    updateLevelUi();
    throw e;
  }
  return snapshot();
}

function fillLevelsTable() {
  el.levelsBody.textContent = '';
  for (const l of state.info.levels) {
    const tr = document.createElement('tr');
    tr.dataset.level = l.level;
    tr.innerHTML = `<td>${l.level}</td><td>${fmtEps(l.epsilon)}</td><td>${fmtInt(l.triangles)}</td><td>${fmtEps(l.max_error)}</td>`;
    tr.addEventListener('click', () => setLevel(l.level).catch(() => {}));
    el.levelsBody.appendChild(tr);
  }
}

// ---------------------------------------------------------------------------------------
// Display options

el.exaggeration.addEventListener('input', () => setExaggeration(Number(el.exaggeration.value)));
function setExaggeration(v) {
  // Keep the orbit target on the surface as it stretches.
  if (!(v > 0)) return;
  const t = controls.target;
  const tz = (t.z * v) / state.exaggeration;
  camera.position.z += tz - t.z;
  t.z = tz;
  state.exaggeration = v;
  el.exaggeration.value = v;
  el.exaggerationValue.textContent = `×${v}`;
  applyDisplayOptions();
  controls.update();
}

el.wireframe.addEventListener('change', () => setWireframe(el.wireframe.checked));
function setWireframe(on) {
  state.wireframe = !!on;
  el.wireframe.checked = state.wireframe;
  applyDisplayOptions();
}

el.constraints.addEventListener('change', () => setConstraints(el.constraints.checked));
function setConstraints(on) {
  state.showConstraints = !!on;
  el.constraints.checked = state.showConstraints;
  applyDisplayOptions();
}

el.resetView.addEventListener('click', () => resetView());
function resetView() {
  if (!state.bounds) return;
  const b = state.bounds;
  frameBbox(camera, controls, boundsBbox(), state.origin, (b.min_z + b.max_z) / 2, state.exaggeration, 0.85, { loose: true });
  requestRender();
}

// ---------------------------------------------------------------------------------------
// Height under the cursor: raycast on the mesh at once, then the server's `height` for the
// level on screen when the cursor rests.

const raycaster = new THREE.Raycaster();
const pointer = new THREE.Vector2();
let hoverQueued = false;
let lastPointer = null;
let heightTimer = null;
let heightAbort = null;

canvas.addEventListener('pointermove', (e) => {
  lastPointer = e;
  if (hoverQueued) return;
  hoverQueued = true;
  requestAnimationFrame(() => {
    hoverQueued = false;
    hover(lastPointer);
  });
});
canvas.addEventListener('pointerleave', () => {
  clearTimeout(heightTimer);
  state.cursor = null;
  el.statusCursor.textContent = 'move the cursor over the surface for its height';
});

function hover(e) {
  if (!current || !e) return;
  const r = canvas.getBoundingClientRect();
  pointer.set(((e.clientX - r.left) / r.width) * 2 - 1, -((e.clientY - r.top) / r.height) * 2 + 1);
  raycaster.setFromCamera(pointer, camera);
  clearTimeout(heightTimer);
  const o = state.origin;
  const toData = (mesh, point) => {
    const p = mesh.worldToLocal(point.clone());
    return { x: p.x / o.sx + o.x, y: p.y / o.sy + o.y, z: p.z + o.z };
  };
  let found = null;
  let level = state.level;
  const hits = raycaster.intersectObject(current.surface, false);
  if (hits.length) found = toData(current.surface, hits[0].point);
  else if (base && base.built.group.visible) {
    // The base, outside the window (inside it, it is clipped away).
    const b = state.loadedBbox;
    for (const h of raycaster.intersectObject(base.built.surface, false)) {
      const p = toData(base.built.surface, h.point);
      if (p.x < b[0] || p.x > b[2] || p.y < b[1] || p.y > b[3]) {
        found = p;
        level = base.level;
        break;
      }
    }
  }
  if (!found) {
    state.cursor = null;
    el.statusCursor.textContent = 'outside the surface';
    return;
  }
  const { x, y, z } = found;
  const d = o.sx === 1 ? 2 : 6;
  state.cursor = { x, y, z, level, apiZ: null };
  const base = `x ${x.toFixed(d)}  y ${y.toFixed(d)}  z ${z.toFixed(2)}`;
  el.statusCursor.textContent = `${base} (mesh, level ${level})`;
  const cursor = state.cursor;
  heightTimer = setTimeout(async () => {
    if (heightAbort) heightAbort.abort();
    heightAbort = new AbortController();
    try {
      const h = await api.height(state.name, x, y, level, { signal: heightAbort.signal });
      if (state.cursor !== cursor) return;
      cursor.apiZ = h.z;
      el.statusCursor.textContent = `${base} · server: z ${fmt(h.z, 2)} at level ${h.level}`;
    } catch (err) {
      if (err.name === 'AbortError' || state.cursor !== cursor) return;
      el.statusCursor.textContent = `${base} · server: ${err.message}`;
    }
  }, 250);
}

// ---------------------------------------------------------------------------------------
// Pyramids

function frameFor(bounds, crs) {
  const geographic =
    /^(EPSG:(4326|4269|4258|4979)|OGC:CRS84|CRS84)$/i.test(crs || '') ||
    (!crs &&
      Math.abs(bounds.min_x) <= 180 &&
      Math.abs(bounds.max_x) <= 180 &&
      Math.abs(bounds.min_y) <= 90 &&
      Math.abs(bounds.max_y) <= 90 &&
      bounds.max_x - bounds.min_x < 10 &&
      bounds.max_z - bounds.min_z > 10 * (bounds.max_x - bounds.min_x));
  const x = (bounds.min_x + bounds.max_x) / 2;
  const y = (bounds.min_y + bounds.max_y) / 2;
  const z = (bounds.min_z + bounds.max_z) / 2;
  if (!geographic) return { x, y, z, sx: 1, sy: 1 };
  // Degrees to metres near the centre, so that z (metres) and x, y have one scale.
  const lat = THREE.MathUtils.degToRad(y);
  return { x, y, z, sx: 111320 * Math.cos(lat), sy: 110574 };
}

async function loadPyramid(name, { level = null } = {}) {
  clearTimeout(zoomTimer);
  zoomSeq++;
  loadSeq++;
  setPageState('loading');
  const info = await api.pyramid(name);
  const entry = state.pyramids.find((p) => p.name === name) || {};
  state.name = name;
  state.info = info;
  state.bounds = info.bounds || entry.bounds;
  state.origin = frameFor(state.bounds, info.crs ?? entry.crs);
  state.level = null;
  state.loadedBbox = null;
  state.counts = null;
  disposeLevel(current);
  current = null;
  disposeLevel(base && base.built);
  base = null;
  tooBig = {};
  el.pyramid.value = name;
  el.level.max = info.levels.length - 1;
  const b = state.bounds;
  el.pyramidInfo.textContent =
    `${info.levels.length} levels · ${fmt(((b.max_x - b.min_x) * state.origin.sx) / 1000, 2)} × ` +
    `${fmt(((b.max_y - b.min_y) * state.origin.sy) / 1000, 2)} km · ${info.crs || 'no CRS'}`;
  el.zMin.textContent = fmt(b.min_z, 0);
  el.zMax.textContent = fmt(b.max_z, 0);
  fillLevelsTable();
  resetView();
  loadBase(name);
  if (level != null) {
    state.mode = 'level';
    el.zoomMode.checked = false;
    await setLevel(level);
  } else if (state.mode === 'zoom') {
    clearTimeout(zoomTimer);
    await updateZoom();
  } else {
    const lf = await levelFor(name, boundsBbox(), canvas.clientWidth);
    await setLevel(lf.level);
  }
}

el.pyramid.addEventListener('change', () => {
  loadPyramid(el.pyramid.value).catch(showError);
});

async function start() {
  el.ramp.style.background = rampCss();
  const params = new URLSearchParams(location.search);
  if (params.get('mode') === 'level') setMode('level');
  if (params.has('exaggeration')) setExaggeration(Number(params.get('exaggeration')));
  state.pyramids = await api.pyramids();
  if (!state.pyramids.length) throw new Error('the server has no pyramids');
  for (const p of state.pyramids) {
    const o = document.createElement('option');
    o.value = p.name;
    o.textContent = `${p.name} (${p.levels} levels)`;
    el.pyramid.appendChild(o);
  }
  el.pyramidRow.hidden = state.pyramids.length < 2;
  const want = params.get('pyramid');
  const name = state.pyramids.some((p) => p.name === want) ? want : state.pyramids[0].name;
  await loadPyramid(name, { level: params.has('level') ? Number(params.get('level')) : null });
}

// ---------------------------------------------------------------------------------------
// The test hook

function snapshot() {
  return {
    pyramid: state.name,
    pyramids: state.pyramids.map((p) => p.name),
    level: state.level,
    triangles: state.counts ? state.counts.triangles : 0,
    vertices: state.counts ? state.counts.vertices : 0,
    realEdges: state.counts ? state.counts.real : 0,
    generalizedEdges: state.counts ? state.counts.generalized : 0,
    fetches: state.fetches,
    levelForCalls: state.levelForCalls,
    lastFetch: state.fetchLog.length ? state.fetchLog[state.fetchLog.length - 1] : null,
    bbox: state.loadedBbox,
    mode: state.mode,
    exaggeration: state.exaggeration,
    wireframe: state.wireframe,
    constraints: state.showConstraints,
    error: state.error ? state.error.message : null,
    cursor: state.cursor,
    base: base ? { level: base.level, triangles: base.built.counts.triangles, visible: base.built.group.visible } : null,
    pageState: document.body.dataset.state,
  };
}

const ready = start().then(snapshot, (e) => {
  setPageState('error');
  showError(e);
  throw e;
});
ready.catch(() => {});

window.cdpViewer = {
  ready,
  state: snapshot,
  setLevel,
  /** Zoom mode on, the camera over bbox ([minx, miny, maxx, maxy]), and that view's level. */
  async zoomTo(bbox) {
    await ready;
    const b = state.bounds;
    state.mode = 'zoom';
    el.zoomMode.checked = true;
    const cx = (bbox[0] + bbox[2]) / 2;
    const cy = (bbox[1] + bbox[3]) / 2;
    const z = surfaceHeight(current && current.surface, state.origin, cx, cy) ?? (b.min_z + b.max_z) / 2;
    frameBbox(camera, controls, bbox, state.origin, z, state.exaggeration, 0.35);
    clearTimeout(zoomTimer);
    zoomTimer = null;
    const r = await updateZoom();
    if (r === 'kept' || r === 'nothing visible') setPageState('ready');
    return snapshot();
  },
  setWireframe,
  setConstraints,
  setExaggeration,
  setMode,
  selectPyramid: (name) => loadPyramid(name).then(snapshot),
  resetView,
  /** For debugging and measuring: the scene's objects. */
  _internals: () => ({ THREE, scene, camera, controls, renderer, mesh: current && current.surface, base: base && base.built.surface, bounds: state.bounds, origin: state.origin }),
};
