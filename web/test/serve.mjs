// What both browser tests need of a real `cdp serve`: a free port, the server started in its
// own process group (so that it is stopped with everything under it, e.g. cargo), waited
// for, asked for JSON, and stopped.
import { spawn } from 'node:child_process';
import net from 'node:net';

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** A free TCP port on 127.0.0.1. */
export function freePort() {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.unref();
    s.on('error', reject);
    s.listen(0, '127.0.0.1', () => {
      const { port } = s.address();
      s.close(() => resolve(port));
    });
  });
}

/** `cmd args` (a `cdp serve` listening at `base`), started at once; its output in `log`. */
export class CdpServe {
  constructor(base, cmd, args, opts = {}) {
    this.base = base;
    this.log = '';
    this.exit = null;
    this.child = spawn(cmd, args, { ...opts, detached: true, stdio: ['ignore', 'pipe', 'pipe'] });
    this.child.stdout.on('data', (b) => (this.log += b));
    this.child.stderr.on('data', (b) => (this.log += b));
    this.child.on('exit', (code, signal) => (this.exit = signal || `status ${code}`));
  }

  /** Waits until it answers `/api/pyramids`. */
  async ready(timeoutMs) {
    const t0 = Date.now();
    while (Date.now() - t0 < timeoutMs) {
      if (this.exit) throw new Error(`cdp serve exited (${this.exit}) before answering:\n${this.log}`);
      try {
        const res = await fetch(`${this.base}/api/pyramids`);
        if (res.ok) return;
      } catch {
        // not listening yet
      }
      await sleep(250);
    }
    throw new Error(`cdp serve did not answer /api/pyramids within ${timeoutMs / 1000} s:\n${this.log}`);
  }

  /** GET `p` as JSON; throws on an error status. */
  async getJson(p) {
    const res = await fetch(this.base + p);
    const body = await res.json();
    if (!res.ok) throw new Error(`${p}: ${res.status} ${JSON.stringify(body)}`);
    return body;
  }

  /** Ctrl-C (cdp serve stops on it), then SIGKILL after 5 s. */
  async stop() {
    if (this.exit) return;
    try {
      process.kill(-this.child.pid, 'SIGINT');
    } catch {
      // already gone
    }
    for (let i = 0; i < 50 && !this.exit; i++) await sleep(100);
    if (!this.exit) process.kill(-this.child.pid, 'SIGKILL');
  }
}
