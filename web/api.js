// The portrait3d HTTP API (openapi.yaml) as this page uses it: same origin, an optional API
// key sent as a Bearer token. Every call goes through fetch so the key can travel with it
// (an <img src> or an EventSource cannot send one); pictures become blob: URLs.

export const TERMINAL = new Set(['succeeded', 'failed', 'canceled']);

// A problem+json answer (or a network failure, code "network") as an exception.
export class ApiError extends Error {
  constructor(problem) {
    super(problem.detail || problem.title || problem.code);
    this.problem = problem;
  }
}

let apiKey = '';
export function setApiKey(key) {
  apiKey = key.trim();
}

function withKey(headers = {}) {
  return apiKey ? { ...headers, Authorization: `Bearer ${apiKey}` } : headers;
}

async function problemOf(res) {
  let body = null;
  try {
    body = await res.json();
  } catch {
    // not JSON: described from the status below
  }
  const problem = body && body.code ? body : {
    status: res.status,
    code: res.status >= 500 ? 'internal' : 'bad_request',
    detail: `HTTP ${res.status}`,
  };
  const retry = res.headers.get('Retry-After');
  if (retry) problem.retry_after = Number(retry);
  return problem;
}

async function request(path, options = {}) {
  let res;
  try {
    res = await fetch(path, { ...options, headers: withKey(options.headers) });
  } catch (e) {
    if (e.name === 'AbortError') throw e;
    throw new ApiError({ status: 0, code: 'network', detail: String(e.message || e) });
  }
  if (!res.ok) throw new ApiError(await problemOf(res));
  return res;
}

// The JSON body of a GET (or of `options`' request) to the API.
export const fetchJson = async (path, options) => (await request(path, options)).json();

export const getLimits = () => fetchJson('/v1/limits');
export const getJob = (id) => fetchJson(`/v1/jobs/${id}`);
export const listJobs = (limit = 10) => fetchJson(`/v1/jobs?limit=${limit}`);

// Cancels a queued or running job, deletes a finished one. Returns the job, or null (deleted).
export async function deleteJob(id) {
  const res = await request(`/v1/jobs/${id}`, { method: 'DELETE' });
  return res.status === 204 ? null : res.json();
}

function randomKey() {
  const bytes = crypto.getRandomValues(new Uint8Array(16));
  return Array.from(bytes, (b) => b.toString(16).padStart(2, '0')).join('');
}

// `driving` (a video file) is optional.
export function submitJob(content, style, params, driving = null) {
  const form = new FormData();
  form.append('content', content, content.name || 'content');
  form.append('style', style, style.name || 'style');
  form.append('params', new Blob([JSON.stringify(params)], { type: 'application/json' }));
  if (driving) form.append('driving', driving, driving.name || 'driving');
  // A retry of this very submission (a flaky network) gets the same job back, not a second one.
  return fetchJson('/v1/jobs', { method: 'POST', body: form, headers: { 'Idempotency-Key': randomKey() } });
}

// A new job that animates the finished job `id` again by the video `driving`.
export function animateJob(id, driving) {
  const form = new FormData();
  form.append('driving', driving, driving.name || 'driving');
  return fetchJson(`/v1/jobs/${id}/animations`, { method: 'POST', body: form, headers: { 'Idempotency-Key': randomKey() } });
}

// The file at `href` (an artifact or live picture) as a blob: URL; the caller revokes it.
export async function blobUrl(href) {
  const res = await request(href);
  return URL.createObjectURL(await res.blob());
}

function sleep(ms, signal) {
  return new Promise((resolve) => {
    const timer = setTimeout(resolve, ms);
    signal?.addEventListener('abort', () => {
      clearTimeout(timer);
      resolve();
    }, { once: true });
  });
}

// One "event: ...\nid: ...\ndata: ..." block of text/event-stream.
function parseEvent(block) {
  const event = { data: '' };
  for (const line of block.split('\n')) {
    if (line.startsWith(':')) continue;  // a keep-alive comment
    const colon = line.indexOf(':');
    const field = colon < 0 ? line : line.slice(0, colon);
    const value = colon < 0 ? '' : line.slice(colon + 1).replace(/^ /, '');
    if (field === 'data') event.data += value;
    else if (field === 'id' || field === 'event') event[field] = value;
  }
  return event;
}

// Follows GET /v1/jobs/{id}/events, calling onJob with the job resource of every event, until
// the job ends (resolves with it) or `signal` aborts (resolves with null). A dropped stream is
// reopened with the last event's id as Last-Event-ID, so the server sends only what is new;
// a refused one (503: too many streams) is retried with a growing delay.
export async function followEvents(id, onJob, { signal, onReconnect } = {}) {
  let lastId = '';
  let delay = 500;
  while (!signal?.aborted) {
    try {
      const headers = { Accept: 'text/event-stream' };
      if (lastId) headers['Last-Event-ID'] = lastId;
      const res = await request(`/v1/jobs/${id}/events`, { headers, signal });
      const reader = res.body.pipeThrough(new TextDecoderStream()).getReader();
      let buffer = '';
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buffer += value.replace(/\r\n?/g, '\n');
        let end;
        while ((end = buffer.indexOf('\n\n')) >= 0) {
          const event = parseEvent(buffer.slice(0, end));
          buffer = buffer.slice(end + 2);
          if (event.id) lastId = event.id;
          if (!event.data) continue;
          const job = JSON.parse(event.data);
          onJob(job);
          if (TERMINAL.has(job.state)) return job;
        }
        delay = 500;
      }
    } catch (e) {
      if (signal?.aborted || e.name === 'AbortError') return null;
      // A connection cut mid-stream rejects read() with a TypeError: reconnect as for a drop.
      const transient = !(e instanceof ApiError) ||
        e.problem.code === 'network' || e.problem.status === 503;
      if (!transient) throw e;
    }
    onReconnect?.();
    await sleep(delay, signal);
    delay = Math.min(2 * delay, 8000);
  }
  return null;
}
