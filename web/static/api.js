// The client of `cdp serve`'s JSON API.

/** An HTTP or network failure of an API request, with the server's error body if it sent one. */
export class ApiError extends Error {
  constructor(message, { status = 0, body = null, url = '' } = {}) {
    super(message);
    this.name = 'ApiError';
    this.status = status;
    this.body = body;
    this.url = url;
  }
}

const fmtInt = (n) => Number(n).toLocaleString('en-US');

async function getJson(url, { signal } = {}) {
  let res;
  try {
    res = await fetch(url, { signal, headers: { accept: 'application/json' } });
  } catch (e) {
    if (e.name === 'AbortError') throw e;
    throw new ApiError(`request failed: ${url} (${e.message}); is the server running?`, { url });
  }
  let body = null;
  const text = await res.text();
  try {
    body = text ? JSON.parse(text) : null;
  } catch {
    body = null;
  }
  if (!res.ok) {
    let msg = (body && body.error) || text.trim().slice(0, 200) || res.statusText;
    if (res.status === 413 && body && body.count != null && !msg.includes(String(body.count))) {
      msg = `${msg}: ${fmtInt(body.count)} triangles, the server's limit is ${fmtInt(body.max)}`;
    }
    throw new ApiError(`${res.status} ${msg}`, { status: res.status, body, url });
  }
  if (body === null) throw new ApiError(`bad JSON from ${url}`, { status: res.status, url });
  return body;
}

const seg = encodeURIComponent;
const bboxParam = (b) => b.map((v) => String(+v.toPrecision(12))).join(',');

export const api = {
  pyramids: (opts) => getJson('/api/pyramids', opts),
  pyramid: (name, opts) => getJson(`/api/pyramids/${seg(name)}`, opts),
  /** The triangles, vertices and constraint edges of one level that meet bbox. */
  triangles: (name, level, bbox, opts) =>
    getJson(`/api/pyramids/${seg(name)}/levels/${level}/triangles?bbox=${bboxParam(bbox)}`, opts),
  height: (name, x, y, level, opts) =>
    getJson(`/api/pyramids/${seg(name)}/height?x=${x}&y=${y}&level=${level}`, opts),
  /** The coarsest level whose ε is within tolerance pixels when bbox is shown width pixels wide. */
  levelFor: (name, bbox, width, tolerance, opts) =>
    getJson(
      `/api/pyramids/${seg(name)}/level-for?bbox=${bboxParam(bbox)}&width=${Math.round(width)}&tolerance=${tolerance}`,
      opts,
    ),
};
