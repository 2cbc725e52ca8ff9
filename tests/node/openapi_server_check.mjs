// Validates openapi.yaml (OpenAPI 3.1) and checks real responses of a running portrait3d
// server against the documented statuses, headers and JSON schemas.
// Usage: node openapi_server_check.mjs OPENAPI.yaml SERVER_EXE [ARGS...]
// The server is started as `SERVER_EXE DATA_DIR PORT_FILE 2` (tests/server/server_child.cc:
// the real server with a fast stand-in job function) on a free loopback port.
import { spawn } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import zlib from "node:zlib";
import YAML from "yaml";
import { Validator } from "@seriousme/openapi-schema-validator";
import Ajv2020 from "ajv/dist/2020.js";
import addFormats from "ajv-formats";

const [specFile, serverExe] = process.argv.slice(2);
const spec = YAML.parse(fs.readFileSync(specFile, "utf8"));
const failures = [];
const fail = (message) => {
  failures.push(message);
  console.error("FAIL " + message);
};

const structural = await new Validator().validate(spec);
if (!structural.valid) fail("openapi.yaml is not valid OpenAPI: " + JSON.stringify(structural.errors));

const ajv = new Ajv2020({ strict: false, allErrors: true });
addFormats(ajv);
ajv.addSchema({ $id: "spec", components: spec.components });
const withSpecRefs = (schema) =>
  JSON.parse(JSON.stringify(schema).replaceAll('"#/components/', '"spec#/components/'));
const resolve = (node) => {
  while (node && node.$ref) {
    node = node.$ref.replace("#/", "").split("/").reduce((n, k) => n[k], spec);
  }
  return node;
};

// The path template of a concrete path, e.g. /v1/jobs/{id}.
function templateOf(pathname) {
  for (const template of Object.keys(spec.paths)) {
    const pattern = "^" + template.replace(/\{[^}]+\}/g, "[^/]+") + "$";
    if (new RegExp(pattern).test(pathname)) return template;
  }
  return null;
}

let checked = 0;
// Checks one real response against the document; returns the parsed body.
async function check(label, method, url, response) {
  const pathname = new URL(url).pathname;
  const template = templateOf(pathname);
  const operation = template && spec.paths[template][method.toLowerCase()];
  const body = Buffer.from(await response.arrayBuffer());
  checked++;
  if (!operation) return fail(`${label}: ${method} ${pathname} is not documented`);
  const documented = resolve(operation.responses[String(response.status)]);
  if (!documented) return fail(`${label}: status ${response.status} is not documented for ${method} ${template}`);
  for (const [name, header] of Object.entries(documented.headers ?? {})) {
    if (resolve(header).required && !response.headers.has(name)) {
      fail(`${label}: required header ${name} missing`);
    }
  }
  if (!documented.content) {
    if (body.length) fail(`${label}: ${response.status} should have no body`);
    return null;
  }
  const type = (response.headers.get("content-type") ?? "").split(";")[0].trim();
  const media = documented.content[type];
  if (!media) return fail(`${label}: content type '${type}' not documented for ${response.status}`);
  if (!type.includes("json")) return body;
  let json;
  try {
    json = JSON.parse(body.toString("utf8"));
  } catch {
    return fail(`${label}: body is not JSON`);
  }
  const validate = ajv.compile(withSpecRefs(media.schema ?? {}));
  if (!validate(json)) {
    fail(`${label}: body does not match the schema: ${ajv.errorsText(validate.errors)}\n  ${JSON.stringify(json).slice(0, 400)}`);
  }
  return json;
}

// --- a real server on a free loopback port -----------------------------------------------------
const dir = fs.mkdtempSync(path.join(os.tmpdir(), "p3d-openapi-"));
const portFile = path.join(dir, "port");
const server = spawn(serverExe, [path.join(dir, "data"), portFile, "2"], { stdio: ["ignore", "ignore", "inherit"] });
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
for (let i = 0; i < 500 && !fs.existsSync(portFile); i++) await sleep(20);
const base = `http://127.0.0.1:${fs.readFileSync(portFile, "utf8").trim()}`;

async function call(label, method, route, init = {}) {
  const url = base + route;
  const response = await fetch(url, { method, ...init });
  return { status: response.status, headers: response.headers, body: await check(label, method, url, response) };
}

// A valid 64x64 grey PNG, built here so the script needs no image library.
function crc32(buffer) {
  let c = ~0;
  for (const b of buffer) {
    c ^= b;
    for (let k = 0; k < 8; k++) c = c & 1 ? (c >>> 1) ^ 0xedb88320 : c >>> 1;
  }
  return ~c >>> 0;
}
function pngChunk(type, data) {
  const len = Buffer.alloc(4);
  len.writeUInt32BE(data.length);
  const typed = Buffer.concat([Buffer.from(type), data]);
  const crc = Buffer.alloc(4);
  crc.writeUInt32BE(crc32(typed));
  return Buffer.concat([len, typed, crc]);
}
function greyPng(size) {
  const raw = Buffer.alloc((size * 3 + 1) * size, 0x80);
  for (let y = 0; y < size; y++) raw[y * (size * 3 + 1)] = 0;  // filter: none
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(size, 0);
  ihdr.writeUInt32BE(size, 4);
  ihdr[8] = 8;  // bit depth
  ihdr[9] = 2;  // RGB
  return Buffer.concat([Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]),
                        pngChunk("IHDR", ihdr), pngChunk("IDAT", zlib.deflateSync(raw)),
                        pngChunk("IEND", Buffer.alloc(0))]);
}

function jobForm(params, content = greyPng(64), driving = undefined) {
  const form = new FormData();
  form.append("content", new Blob([content], { type: "image/png" }), "content.png");
  form.append("style", new Blob([greyPng(64)], { type: "image/png" }), "style.png");
  if (params !== undefined) form.append("params", new Blob([params], { type: "application/json" }));
  if (driving !== undefined) form.append("driving", new Blob([driving], { type: "video/webm" }), "driving.webm");
  return form;
}

// A tiny VP8 clip of the fuzz corpus, the driving video of the reenactment calls.
const tinyWebm = fs.readFileSync(new URL("../fuzz/corpus/video/tiny.webm", import.meta.url));
function drivingForm(video = tinyWebm) {
  const form = new FormData();
  form.append("driving", new Blob([video], { type: "video/webm" }), "driving.webm");
  return form;
}

async function waitFinished(id) {
  for (let i = 0; i < 500; i++) {
    const r = await call("poll", "GET", `/v1/jobs/${id}`);
    if (["succeeded", "failed", "canceled"].includes(r.body?.state)) return r.body;
    await sleep(20);
  }
  return null;
}

try {
  await call("healthz", "GET", "/healthz");
  await call("readyz", "GET", "/readyz");
  await call("limits", "GET", "/v1/limits");
  await call("web app", "GET", "/");
  const created = await call("create", "POST", "/v1/jobs", { body: jobForm('{"seed": 3, "preset": "fast"}'), headers: { "Idempotency-Key": "k-1" } });
  if (created.status !== 202) fail("create: expected 202, got " + created.status);
  const id = created.body.id;
  const replay = await call("replay", "POST", "/v1/jobs", { body: jobForm('{"seed": 3}'), headers: { "Idempotency-Key": "k-1" } });
  if (replay.body?.id !== id) fail("replay: a reused Idempotency-Key must return the same job");
  await call("get queued or running", "GET", `/v1/jobs/${id}`);
  await call("events", "GET", `/v1/jobs/${id}/events`);
  const done = await waitFinished(id);
  if (done?.state !== "succeeded") fail("job did not succeed: " + JSON.stringify(done));
  await call("get succeeded", "GET", `/v1/jobs/${id}`);
  const glb = await call("artifact", "GET", `/v1/jobs/${id}/artifacts/model.glb`);
  await call("artifact 304", "GET", `/v1/jobs/${id}/artifacts/model.glb`, { headers: { "If-None-Match": glb.headers.get("etag") } });
  await call("view", "GET", `/v1/jobs/${id}/artifacts/views/0.png`);
  await call("missing artifact", "GET", `/v1/jobs/${id}/artifacts/landmarks.json`);
  const driven = await call("create with driving", "POST", "/v1/jobs", { body: jobForm('{"seed": 4}', greyPng(64), tinyWebm) });
  if (driven.status !== 202 || driven.body?.kind !== "stylize") fail("create with driving: expected 202 of a stylization, got " + driven.status);
  if ((await waitFinished(driven.body.id))?.state !== "succeeded") fail("the job with a driving video did not succeed");
  await call("reenactment clip", "GET", `/v1/jobs/${driven.body.id}/artifacts/reenactment.webm`);
  const animated = await call("animate", "POST", `/v1/jobs/${driven.body.id}/animations`, { body: drivingForm(), headers: { "Idempotency-Key": "anim-1" } });
  if (animated.status !== 202 || animated.body?.kind !== "animation" || animated.body?.parent !== driven.body.id) {
    fail("animate: expected 202 with kind animation and the parent, got " + animated.status + " " + JSON.stringify(animated.body));
  }
  if ((await waitFinished(animated.body.id))?.state !== "succeeded") fail("the animation did not succeed");
  await call("get animation", "GET", `/v1/jobs/${animated.body.id}`);
  await call("animation record", "GET", `/v1/jobs/${animated.body.id}/artifacts/animation.json`);
  await call("animate unknown", "POST", "/v1/jobs/0123456789abcdef0123456789abcdef/animations", { body: drivingForm() });
  await call("animate an animation", "POST", `/v1/jobs/${animated.body.id}/animations`, { body: drivingForm() });
  await call("animate not a video", "POST", `/v1/jobs/${driven.body.id}/animations`, { body: drivingForm(Buffer.from("not a video")) });
  await call("driving not a video", "POST", "/v1/jobs", { body: jobForm(undefined, greyPng(64), Buffer.from("not a video")) });
  const failedId = (await call("fail", "POST", "/v1/jobs", { body: jobForm('{"seed": 13}') })).body.id;
  await waitFinished(failedId);
  await call("failed job", "GET", `/v1/jobs/${failedId}`);
  const conflict = await call("animate a failed job", "POST", `/v1/jobs/${failedId}/animations`, { body: drivingForm() });
  if (conflict.status !== 409) fail("animate a failed job: expected 409, got " + conflict.status);
  await call("list", "GET", "/v1/jobs?limit=1");
  await call("list by state", "GET", "/v1/jobs?state=succeeded");
  await call("list bad limit", "GET", "/v1/jobs?limit=1000");
  await call("not multipart", "POST", "/v1/jobs", { body: "{}", headers: { "Content-Type": "application/json" } });
  await call("not an image", "POST", "/v1/jobs", { body: jobForm(undefined, Buffer.from("hello")) });
  await call("bad params", "POST", "/v1/jobs", { body: jobForm('{"seed": -1}') });
  await call("too large", "POST", "/v1/jobs", { body: jobForm(undefined, Buffer.alloc(40 << 20, 1)) });
  await call("unknown job", "GET", "/v1/jobs/0123456789abcdef0123456789abcdef");
  const long = await call("long", "POST", "/v1/jobs", { body: jobForm('{"iterations": 1000}') });
  const queued = await call("queued", "POST", "/v1/jobs", { body: jobForm() });
  for (let i = 0; i < 250; i++) {
    const r = await call("wait running", "GET", `/v1/jobs/${long.body.id}`);
    if (r.body?.state === "running") break;
    await sleep(20);
  }
  const canceledQueued = await call("cancel queued", "DELETE", `/v1/jobs/${queued.body.id}`);
  const canceledRunning = await call("cancel running", "DELETE", `/v1/jobs/${long.body.id}`);
  if (canceledQueued.status !== 200 || canceledRunning.status !== 202) fail("cancel statuses: " + canceledQueued.status + " " + canceledRunning.status);
  await waitFinished(long.body.id);
  const deleted = await call("delete finished", "DELETE", `/v1/jobs/${id}`);
  if (deleted.status !== 204) fail("delete finished: expected 204, got " + deleted.status);
  const metrics = await call("metrics", "GET", "/metrics");
  if (!String(metrics.body).includes("portrait3d_http_requests_total")) fail("metrics: no request counter");
} finally {
  server.kill("SIGTERM");
  await new Promise((r) => server.on("exit", r));
  fs.rmSync(dir, { recursive: true, force: true });
}
console.log(`${checked} responses checked against ${specFile}; ${failures.length} failures`);
process.exit(failures.length ? 1 : 0);
