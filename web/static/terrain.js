// three.js objects for one level (or one window of a level) of a pyramid: the shaded surface,
// its wireframe and the constraint edges. Coordinates are made relative to an origin (the
// pyramid's bounds centre) before they become float32, so UTM-sized values keep their
// precision; degrees of a geographic CRS are scaled to metres (sx, sy); the vertical
// exaggeration is the group's z scale.
import * as THREE from './vendor/three.module.min.js';
import { LineSegments2 } from './vendor/LineSegments2.js';
import { LineSegmentsGeometry } from './vendor/LineSegmentsGeometry.js';
import { LineMaterial } from './vendor/LineMaterial.js';

export const COLORS = {
  real: 0x1565ff, // breaklines kept as they are
  generalized: 0xff5a14, // generalized breaklines (paths through the level's vertices)
  wire: 0x1b1b1b,
  background: 0xdde5ec,
};

// Hypsometric tint, from the lowest to the highest z of the pyramid.
const RAMP = [
  [0.0, [0.16, 0.42, 0.27]],
  [0.25, [0.42, 0.62, 0.31]],
  [0.5, [0.8, 0.76, 0.46]],
  [0.75, [0.7, 0.56, 0.4]],
  [0.9, [0.55, 0.5, 0.47]],
  [1.0, [0.97, 0.97, 0.97]],
];

export function rampColor(t, out = [0, 0, 0]) {
  t = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0));
  let i = 1;
  while (i < RAMP.length - 1 && RAMP[i][0] < t) i++;
  const [t0, c0] = RAMP[i - 1];
  const [t1, c1] = RAMP[i];
  const f = t1 > t0 ? (t - t0) / (t1 - t0) : 0;
  for (let j = 0; j < 3; j++) out[j] = c0[j] + (c1[j] - c0[j]) * f;
  return out;
}

/** A CSS linear-gradient of the ramp, for the legend. */
export function rampCss() {
  const stops = RAMP.map(([t, c]) => `rgb(${c.map((v) => Math.round(v * 255)).join(',')}) ${t * 100}%`);
  return `linear-gradient(to right, ${stops.join(', ')})`;
}

const surfaceMaterial = new THREE.MeshLambertMaterial({
  vertexColors: true,
  side: THREE.DoubleSide,
  // Push the surface back in depth so the edges drawn on it are not hidden by it.
  polygonOffset: true,
  polygonOffsetFactor: 1,
  polygonOffsetUnits: 1,
});
// The coarse whole-pyramid surface shown around a window in zoom mode: pushed further back
// in depth, and clipped inside the window (the intersection of four vertical planes).
const baseMaterial = surfaceMaterial.clone();
baseMaterial.polygonOffsetFactor = 4;
baseMaterial.polygonOffsetUnits = 4;
baseMaterial.clipIntersection = true;
baseMaterial.clippingPlanes = [0, 1, 2, 3].map(() => new THREE.Plane());
/**
 * Hides the base surface inside the scene rectangle [x0, y0, x1, y1] (null: nowhere). The
 * renderer needs localClippingEnabled.
 */
export function setBaseHole(rect) {
  const [px0, px1, py0, py1] = baseMaterial.clippingPlanes;
  if (!rect) {
    // An empty hole: no point is inside all four.
    px0.set(new THREE.Vector3(-1, 0, 0), -1e30);
    px1.set(new THREE.Vector3(1, 0, 0), -1e30);
    py0.set(new THREE.Vector3(0, -1, 0), -1e30);
    py1.set(new THREE.Vector3(0, 1, 0), -1e30);
    return;
  }
  const [x0, y0, x1, y1] = rect;
  px0.set(new THREE.Vector3(-1, 0, 0), x0); // negative (clipped) where x > x0
  px1.set(new THREE.Vector3(1, 0, 0), -x1); // where x < x1
  py0.set(new THREE.Vector3(0, -1, 0), y0);
  py1.set(new THREE.Vector3(0, 1, 0), -y1);
}
setBaseHole(null);

const wireMaterial = new THREE.MeshBasicMaterial({
  color: COLORS.wire,
  wireframe: true,
  transparent: true,
  opacity: 0.28,
  depthWrite: false,
});
// Constraint edges: screen-space wide lines (WebGL's own lines are one pixel wide).
const LINE_WIDTH_PX = 2.5;
const lineMaterials = {
  real: new LineMaterial({ color: COLORS.real, linewidth: LINE_WIDTH_PX, depthFunc: THREE.LessEqualDepth }),
  generalized: new LineMaterial({ color: COLORS.generalized, linewidth: LINE_WIDTH_PX, depthFunc: THREE.LessEqualDepth }),
};
/** The width of the constraint edges in device pixels. */
export function setLineWidth(px) {
  for (const m of Object.values(lineMaterials)) m.linewidth = px;
}

/**
 * Builds the objects of one answer of the triangles API.
 * @param data {vertices: [[id,x,y,z]...], triangles: [[a,b,c]...], constraints: [[a,b,kind]...]}
 * @param origin {x,y,z,sx,sy}: scene = ((x - origin.x) * sx, (y - origin.y) * sy, z - origin.z)
 * @param zRange [minZ, maxZ] of the colour ramp
 * @param base the coarse surface around zoom mode's windows: the base material, no wireframe
 *   and no constraint edges
 * @returns {group, surface, wire, lines: {real, generalized}, counts}
 */
export function buildLevel(data, origin, zRange, { base = false } = {}) {
  const verts = data.vertices;
  const n = verts.length;
  const index = new Map();
  const pos = new Float32Array(n * 3);
  const col = new Float32Array(n * 3);
  const [z0, z1] = zRange;
  const dz = z1 > z0 ? z1 - z0 : 1;
  const c = [0, 0, 0];
  for (let i = 0; i < n; i++) {
    const [id, x, y, z] = verts[i];
    index.set(id, i);
    pos[3 * i] = (x - origin.x) * origin.sx;
    pos[3 * i + 1] = (y - origin.y) * origin.sy;
    pos[3 * i + 2] = z - origin.z;
    rampColor((z - z0) / dz, c);
    col[3 * i] = c[0];
    col[3 * i + 1] = c[1];
    col[3 * i + 2] = c[2];
  }

  const tris = data.triangles;
  const idx = n > 65535 ? new Uint32Array(tris.length * 3) : new Uint16Array(tris.length * 3);
  let m = 0;
  for (const [a, b, cc] of tris) {
    const ia = index.get(a);
    const ib = index.get(b);
    const ic = index.get(cc);
    if (ia === undefined || ib === undefined || ic === undefined) continue; // a vertex the answer lacks
    idx[m++] = ia;
    idx[m++] = ib;
    idx[m++] = ic;
  }

  const geom = new THREE.BufferGeometry();
  geom.setAttribute('position', new THREE.BufferAttribute(pos, 3));
  geom.setAttribute('color', new THREE.BufferAttribute(col, 3));
  geom.setIndex(new THREE.BufferAttribute(m === idx.length ? idx : idx.slice(0, m), 1));
  geom.computeVertexNormals();
  geom.computeBoundingBox();
  geom.computeBoundingSphere();

  const group = new THREE.Group();
  group.name = 'level';
  const surface = new THREE.Mesh(geom, base ? baseMaterial : surfaceMaterial);
  surface.name = base ? 'base' : 'surface';
  const wire = new THREE.Mesh(geom, wireMaterial);
  wire.name = 'wireframe';
  wire.visible = false;
  wire.raycast = () => {};
  group.add(surface, wire);

  const lines = {};
  const counts = { triangles: m / 3, vertices: n, real: 0, generalized: 0 };
  for (const kind of ['real', 'generalized']) {
    const edges = base ? [] : (data.constraints || []).filter((e) => e[2] === kind);
    const lp = new Float32Array(edges.length * 6);
    let k = 0;
    for (const [a, b] of edges) {
      const ia = index.get(a);
      const ib = index.get(b);
      if (ia === undefined || ib === undefined) continue;
      for (const i of [ia, ib]) {
        lp[k++] = pos[3 * i];
        lp[k++] = pos[3 * i + 1];
        lp[k++] = pos[3 * i + 2];
      }
    }
    const lg = new LineSegmentsGeometry();
    if (k > 0) lg.setPositions(k === lp.length ? lp : lp.slice(0, k));
    const seg = new LineSegments2(lg, lineMaterials[kind]);
    seg.visible = k > 0;
    seg.name = `constraints-${kind}`;
    seg.renderOrder = 2;
    seg.raycast = () => {};
    lines[kind] = seg;
    counts[kind] = k / 6;
    group.add(seg);
  }
  return { group, surface, wire, lines, counts };
}

/** Frees the GPU buffers of what buildLevel made (the shared materials stay). */
export function disposeLevel(level) {
  if (!level) return;
  level.surface.geometry.dispose();
  for (const l of Object.values(level.lines)) l.geometry.dispose();
  level.group.removeFromParent();
}
