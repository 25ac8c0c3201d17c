// What part of the ground the camera sees, and how to place the camera to see a window.
// Scene coordinates: x east, y north, z up: ((x - origin.x) * origin.sx, (y - origin.y) *
// origin.sy, (z - origin.z) * exaggeration).
import * as THREE from './vendor/three.module.min.js';

const raycaster = new THREE.Raycaster();
const ndc = new THREE.Vector2();
const hit = new THREE.Vector3();

/**
 * The ground window (data coordinates, [minx, miny, maxx, maxy]) that the camera sees: the
 * rays through a grid of points of the viewport are cast on the surface on screen (mesh, by
 * its height grid; then on the base surface around it);
 * a ray that misses it is cut with the horizontal plane at its lowest z (without a mesh: the
 * planes at the lowest and highest z of the data), and a ray that passes over the horizon
 * counts as reaching far away in its direction. The result is clipped to the data's bounds;
 * null if the camera sees none of it.
 */
export function visibleBbox(camera, bounds, origin, exaggeration, { mesh = null, base = null, samples = 6 } = {}) {
  const ext = Math.max((bounds.max_x - bounds.min_x) * origin.sx, (bounds.max_y - bounds.min_y) * origin.sy, 1);
  let zs = [bounds.min_z, bounds.max_z];
  // The surfaces to cast on: the mesh on screen first, then the base around it.
  const surfaces = [mesh, base].filter(Boolean).map((m) => {
    m.updateMatrixWorld();
    return { grid: heightGrid(m.geometry), world: m.matrixWorld, inverse: m.matrixWorld.clone().invert() };
  });
  if (surfaces.length) zs = [Math.min(...surfaces.map((s) => s.grid.zmin)) + origin.z];
  const planes = zs.map((z) => new THREE.Plane(new THREE.Vector3(0, 0, 1), -(z - origin.z) * exaggeration));
  let minx = Infinity;
  let miny = Infinity;
  let maxx = -Infinity;
  let maxy = -Infinity;
  const add = (x, y) => {
    minx = Math.min(minx, x);
    miny = Math.min(miny, y);
    maxx = Math.max(maxx, x);
    maxy = Math.max(maxy, y);
  };
  for (let i = 0; i < samples; i++) {
    for (let j = 0; j < samples; j++) {
      ndc.set((2 * i) / (samples - 1) - 1, (2 * j) / (samples - 1) - 1);
      raycaster.setFromCamera(ndc, camera);
      const ray = raycaster.ray;
      let found = false;
      for (const s of surfaces) {
        const p = marchGrid(s.grid, ray, s.world, s.inverse);
        if (p) {
          add(p.x, p.y);
          found = true;
          break;
        }
      }
      if (found) continue;
      let any = false;
      for (const p of planes) {
        if (ray.intersectPlane(p, hit)) {
          add(hit.x, hit.y);
          any = true;
        }
      }
      if (!any) {
        // Above the horizon: the ground is seen up to far away in the ray's direction.
        const d = new THREE.Vector2(ray.direction.x, ray.direction.y);
        if (d.lengthSq() < 1e-12) continue;
        d.normalize().multiplyScalar(10 * ext);
        add(ray.origin.x + d.x, ray.origin.y + d.y);
      }
    }
  }
  if (!(minx <= maxx)) return null;
  const b = [
    Math.max(minx / origin.sx + origin.x, bounds.min_x),
    Math.max(miny / origin.sy + origin.y, bounds.min_y),
    Math.min(maxx / origin.sx + origin.x, bounds.max_x),
    Math.min(maxy / origin.sy + origin.y, bounds.max_y),
  ];
  return b[0] < b[2] && b[1] < b[3] ? b : null;
}

/**
 * A coarse height field of a surface geometry (scene x, y; z before exaggeration): each cell
 * holds the highest z of the triangles that meet its square (so a ray stops at or a little
 * before the surface). Kept on the geometry.
 */
export function heightGrid(geometry) {
  if (geometry.userData.heightGrid) return geometry.userData.heightGrid;
  const pos = geometry.attributes.position.array;
  const idx = geometry.index.array;
  if (!geometry.boundingBox) geometry.computeBoundingBox();
  const bb = geometry.boundingBox;
  const n = Math.max(16, Math.min(256, Math.round(Math.sqrt(idx.length / 3) / 2)));
  const w = Math.max(bb.max.x - bb.min.x, 1e-9);
  const h = Math.max(bb.max.y - bb.min.y, 1e-9);
  const cells = new Float32Array(n * n).fill(-Infinity);
  const cx = (x) => Math.min(n - 1, Math.max(0, Math.floor(((x - bb.min.x) / w) * n)));
  const cy = (y) => Math.min(n - 1, Math.max(0, Math.floor(((y - bb.min.y) / h) * n)));
  for (let t = 0; t < idx.length; t += 3) {
    const a = 3 * idx[t];
    const b = 3 * idx[t + 1];
    const c = 3 * idx[t + 2];
    const z = Math.max(pos[a + 2], pos[b + 2], pos[c + 2]);
    const i0 = cx(Math.min(pos[a], pos[b], pos[c]));
    const i1 = cx(Math.max(pos[a], pos[b], pos[c]));
    const j0 = cy(Math.min(pos[a + 1], pos[b + 1], pos[c + 1]));
    const j1 = cy(Math.max(pos[a + 1], pos[b + 1], pos[c + 1]));
    for (let j = j0; j <= j1; j++) {
      for (let i = i0; i <= i1; i++) {
        const k = j * n + i;
        if (cells[k] < z) cells[k] = z;
      }
    }
  }
  const grid = { n, x0: bb.min.x, y0: bb.min.y, w, h, zmin: bb.min.z, zmax: bb.max.z, cells };
  geometry.userData.heightGrid = grid;
  return grid;
}

const localRay = new THREE.Ray();
const probe = new THREE.Vector3();

/** Where a (world) ray first goes below the height grid, in world coordinates; or null. */
function marchGrid(grid, ray, matrixWorld, inverse) {
  localRay.copy(ray).applyMatrix4(inverse);
  const o = localRay.origin;
  const d = localRay.direction;
  // The stretch of the ray within the grid's box.
  let t0 = 0;
  let t1 = Infinity;
  const slab = (o, d, lo, hi) => {
    if (Math.abs(d) < 1e-15) return o >= lo && o <= hi;
    let a = (lo - o) / d;
    let b = (hi - o) / d;
    if (a > b) [a, b] = [b, a];
    t0 = Math.max(t0, a);
    t1 = Math.min(t1, b);
    return t0 <= t1;
  };
  if (
    !slab(o.x, d.x, grid.x0, grid.x0 + grid.w) ||
    !slab(o.y, d.y, grid.y0, grid.y0 + grid.h) ||
    !slab(o.z, d.z, grid.zmin, grid.zmax)
  ) {
    return null;
  }
  const n = grid.n;
  const below = (t) => {
    const x = o.x + d.x * t;
    const y = o.y + d.y * t;
    const i = Math.min(n - 1, Math.max(0, Math.floor(((x - grid.x0) / grid.w) * n)));
    const j = Math.min(n - 1, Math.max(0, Math.floor(((y - grid.y0) / grid.h) * n)));
    return o.z + d.z * t <= grid.cells[j * n + i];
  };
  const steps = 2 * n;
  let prev = t0;
  for (let s = 0; s <= steps; s++) {
    const t = t0 + ((t1 - t0) * s) / steps;
    if (below(t)) {
      let lo = prev;
      let hi = t;
      for (let k = 0; k < 12 && s > 0; k++) {
        const m = (lo + hi) / 2;
        if (below(m)) hi = m;
        else lo = m;
      }
      probe.copy(d).multiplyScalar(hi).add(o).applyMatrix4(matrixWorld);
      return probe;
    }
    prev = t;
  }
  return null;
}

export function bboxContains(outer, inner) {
  return outer[0] <= inner[0] && outer[1] <= inner[1] && outer[2] >= inner[2] && outer[3] >= inner[3];
}

export function padBbox(b, frac, bounds) {
  const px = (b[2] - b[0]) * frac;
  const py = (b[3] - b[1]) * frac;
  return [
    Math.max(b[0] - px, bounds.min_x),
    Math.max(b[1] - py, bounds.min_y),
    Math.min(b[2] + px, bounds.max_x),
    Math.min(b[3] + py, bounds.max_y),
  ];
}

/**
 * b grown outward to a grid over the data: the data's extent halved k times, k chosen so
 * that a cell is at most a quarter of b's larger side. People looking at about the same
 * place at about the same scale then ask for the very same window, which the server (and
 * its cache of answers) computes once for all of them.
 */
export function snapBbox(b, bounds) {
  const extent = Math.max(bounds.max_x - bounds.min_x, bounds.max_y - bounds.min_y);
  const size = Math.max(b[2] - b[0], b[3] - b[1]);
  if (!(extent > 0) || !(size > 0)) return b.slice();
  const k = Math.max(0, Math.ceil(Math.log2((4 * extent) / size)));
  const cell = extent / 2 ** k;
  const down = (v, o) => o + Math.floor((v - o) / cell) * cell;
  const up = (v, o) => o + Math.ceil((v - o) / cell) * cell;
  return [
    Math.max(down(b[0], bounds.min_x), bounds.min_x),
    Math.max(down(b[1], bounds.min_y), bounds.min_y),
    Math.min(up(b[2], bounds.min_x), bounds.max_x),
    Math.min(up(b[3], bounds.min_y), bounds.max_y),
  ];
}

/**
 * Places the camera (and the orbit target) to show the window bbox (data coordinates) from
 * the south, tilted `tilt` radians from straight down, with the target at height z. `loose`
 * fits the window's circumscribed circle (some room around it, for an overview); otherwise
 * the window about fills the view.
 */
export function frameBbox(camera, controls, bbox, origin, z, exaggeration, tilt = 0.6, { loose = false } = {}) {
  const cx = ((bbox[0] + bbox[2]) / 2 - origin.x) * origin.sx;
  const cy = ((bbox[1] + bbox[3]) / 2 - origin.y) * origin.sy;
  const cz = (z - origin.z) * exaggeration;
  const w = (bbox[2] - bbox[0]) * origin.sx;
  const h = (bbox[3] - bbox[1]) * origin.sy;
  const vfov = THREE.MathUtils.degToRad(camera.fov);
  const hfov = 2 * Math.atan(Math.tan(vfov / 2) * camera.aspect);
  const dist = loose
    ? (0.75 * Math.hypot(w, h)) / 2 / Math.sin(Math.min(vfov, hfov) / 2)
    : Math.max(w / 2 / Math.tan(hfov / 2), (h * Math.cos(tilt)) / 2 / Math.tan(vfov / 2));
  controls.target.set(cx, cy, cz);
  camera.position.set(cx, cy - dist * Math.sin(tilt), cz + dist * Math.cos(tilt));
  camera.lookAt(controls.target);
  controls.update();
}

/** The height of the surface on screen at (x, y) (data coordinates), or null where it has none. */
export function surfaceHeight(mesh, origin, x, y) {
  if (!mesh) return null;
  mesh.updateMatrixWorld();
  const bb = mesh.geometry.boundingBox;
  const local = new THREE.Vector3((x - origin.x) * origin.sx, (y - origin.y) * origin.sy, bb.max.z + 1);
  const from = local.clone().applyMatrix4(mesh.matrixWorld);
  raycaster.set(from, new THREE.Vector3(0, 0, -1));
  const hits = raycaster.intersectObject(mesh, false);
  if (!hits.length) return null;
  return mesh.worldToLocal(hits[0].point.clone()).z + origin.z;
}

/** Keeps near and far in proportion to the distance to the target (extent: the data's, in scene units). */
export function updateClipping(camera, controls, extent) {
  const d = camera.position.distanceTo(controls.target);
  camera.near = Math.max(d / 200, 0.01);
  camera.far = d * 20 + extent * 4;
  camera.updateProjectionMatrix();
}
