// A stand-in for `cdp serve`, for working on the viewer without the Rust server: it answers
// the same API by running the `cdp` binary (info / extract / height) for each request.
// Not used by the browser test, which runs the real `cdp serve`.
//
//   node web/test/mock-server.mjs PYRAMID.cdp... [--port 8081] [--max 50000] [--cdp target/release/cdp]
import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';
import { execFile } from 'node:child_process';
import { promisify } from 'node:util';
import { fileURLToPath } from 'node:url';

const run = promisify(execFile);
const here = path.dirname(fileURLToPath(import.meta.url));
const webDir = path.resolve(here, '..');

const args = process.argv.slice(2);
let port = 8081;
let maxTriangles = 50000;
let cdp = path.resolve(here, '../../target/release/cdp');
const files = [];
for (let i = 0; i < args.length; i++) {
  if (args[i] === '--port') port = Number(args[++i]);
  else if (args[i] === '--max') maxTriangles = Number(args[++i]);
  else if (args[i] === '--cdp') cdp = args[++i];
  else files.push(path.resolve(args[i]));
}

const pyramids = new Map();
for (const f of files) {
  const { stdout } = await run(cdp, ['info', f, '--json'], { maxBuffer: 1 << 26 });
  pyramids.set(path.basename(f).replace(/\.[^.]*$/, ''), { file: f, info: JSON.parse(stdout) });
}

const types = { '.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css', '.png': 'image/png', '.svg': 'image/svg+xml' };

function send(res, status, body) {
  res.writeHead(status, { 'content-type': 'application/json' });
  res.end(JSON.stringify(body));
}

function parseBbox(s) {
  const b = (s || '').split(',').map(Number);
  return b.length === 4 && b.every(Number.isFinite) ? b : null;
}

async function handle(req, res) {
  const url = new URL(req.url, 'http://localhost');
  const p = url.pathname;
  let m;
  if (p === '/' || p.startsWith('/static/')) {
    const root = path.join(webDir, 'static');
    const f = p === '/' ? path.join(webDir, 'index.html') : path.join(root, path.normalize(decodeURIComponent(p.slice('/static/'.length))));
    if ((p !== '/' && !f.startsWith(root + path.sep)) || !fs.existsSync(f) || !fs.statSync(f).isFile()) {
      return send(res, 404, { error: 'not found' });
    }
    res.writeHead(200, { 'content-type': types[path.extname(f)] || 'application/octet-stream' });
    return fs.createReadStream(f).pipe(res);
  }
  if (p === '/api/pyramids') {
    return send(res, 200, [...pyramids].map(([name, { info }]) => ({
      name, levels: info.levels.length, bounds: info.bounds, crs: info.crs,
    })));
  }
  if ((m = p.match(/^\/api\/pyramids\/([^/]+)(\/.*)?$/))) {
    const py = pyramids.get(decodeURIComponent(m[1]));
    if (!py) return send(res, 404, { error: `no pyramid named ${m[1]}` });
    const rest = m[2] || '';
    if (rest === '') return send(res, 200, py.info);
    let lm;
    if ((lm = rest.match(/^\/levels\/(\d+)\/triangles$/))) {
      const k = Number(lm[1]);
      if (k >= py.info.levels.length) return send(res, 404, { error: `no level ${k}` });
      const a = ['extract', py.file, '--level', String(k), '--format', 'json'];
      const b = parseBbox(url.searchParams.get('bbox'));
      if (!b) return send(res, 400, { error: 'missing or bad bbox=MINX,MINY,MAXX,MAXY' });
      a.push(`--bbox=${b.join(',')}`);
      const { stdout } = await run(cdp, a, { maxBuffer: 1 << 28 });
      const out = JSON.parse(stdout);
      if (out.triangles.length > maxTriangles) {
        return send(res, 413, { error: 'too many triangles', count: out.triangles.length, max: maxTriangles });
      }
      return send(res, 200, out);
    }
    if (rest === '/height') {
      const x = url.searchParams.get('x'), y = url.searchParams.get('y');
      const level = Number(url.searchParams.get('level') ?? py.info.levels.length - 1);
      const { stdout } = await run(cdp, ['height', py.file, '--level', String(level), '--', x, y]);
      const z = Number(stdout.trim().split(/\s+/).pop());
      return send(res, Number.isFinite(z) ? 200 : 404, Number.isFinite(z) ? { x: +x, y: +y, level, z } : { error: 'outside' });
    }
    if (rest === '/level-for') {
      const b = parseBbox(url.searchParams.get('bbox'));
      const width = Number(url.searchParams.get('width'));
      const tol = Number(url.searchParams.get('tolerance') ?? 1);
      if (!b || !(width > 0)) return send(res, 400, { error: 'bad bbox or width' });
      const upp = (b[2] - b[0]) / width;
      const lv = py.info.levels;
      let pick = lv[lv.length - 1];
      for (const l of lv) if (l.epsilon <= tol * upp) { pick = l; break; }
      return send(res, 200, { level: pick.level, epsilon: pick.epsilon, units_per_pixel: upp });
    }
  }
  send(res, 404, { error: 'not found' });
}

http.createServer((req, res) => {
  handle(req, res).catch((e) => send(res, 500, { error: String(e.message || e) }));
}).listen(port, '127.0.0.1', () => console.log(`mock cdp serve on http://127.0.0.1:${port}/`));
