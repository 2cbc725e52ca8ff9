// A webhook receiver for the tests of the service's webhooks (tests/server/webhook_test.cc): it
// checks every call with the Standard Webhooks reference library (npm standardwebhooks), an
// implementation independent of the server's, and records what it got.
// Usage: node webhook_receiver.mjs SECRET PORT_FILE
// Listens on 127.0.0.1 (a free port, written to PORT_FILE) and answers:
//   POST /hook...           a webhook call: 200, or 500 as the mode says; recorded either way
//   PUT  /mode/up           answer every call 200 (the start mode)
//   PUT  /mode/down         answer every call 500
//   PUT  /mode/fail-first/N answer the first N calls of each webhook-id 500, later ones 200
//   GET  /received          the calls so far, oldest first: [{id, timestamp, status, verified,
//                           verified_with_other_secret, error, body, raw, path, method,
//                           ms_after_finish: receipt minus the body's finished_at, or null,
//                           received_ms: receipt, Unix milliseconds}]
import http from "node:http";
import fs from "node:fs";
import crypto from "node:crypto";
import { Webhook } from "standardwebhooks";

const [secret, portFile] = process.argv.slice(2);
const webhook = new Webhook(secret);
// A key the server does not have: a call that verifies with it too would mean the check is void.
const other = new Webhook("whsec_" + crypto.randomBytes(32).toString("base64"));
let mode = { kind: "up", n: 0 };
const received = [];
const callsById = new Map();

function verifies(wh, body, headers) {
  try {
    wh.verify(body, headers);
    return [true, ""];
  } catch (e) {
    return [false, String(e.message ?? e)];
  }
}

const server = http.createServer((req, res) => {
  const chunks = [];
  req.on("data", (c) => chunks.push(c));
  req.on("end", () => {
    const body = Buffer.concat(chunks);
    const url = req.url;
    if (req.method === "PUT" && url.startsWith("/mode/")) {
      const [, , kind, n] = url.split("/");
      mode = { kind, n: Number(n ?? 0) };
      res.writeHead(204).end();
      return;
    }
    if (req.method === "GET" && url === "/received") {
      res.writeHead(200, { "Content-Type": "application/json" }).end(JSON.stringify(received));
      return;
    }
    const id = req.headers["webhook-id"] ?? "";
    const seen = (callsById.get(id) ?? 0) + 1;
    callsById.set(id, seen);
    const status =
      mode.kind === "down" || (mode.kind === "fail-first" && seen <= mode.n) ? 500 : 200;
    const [verified, error] = verifies(webhook, body, req.headers);
    const [verifiedWithOther] = verifies(other, body, req.headers);
    let parsed = null;
    try {
      parsed = JSON.parse(body.toString("utf8"));
    } catch {}
    received.push({
      id,
      timestamp: req.headers["webhook-timestamp"] ?? "",
      status,
      verified,
      verified_with_other_secret: verifiedWithOther,
      error,
      path: url,
      method: req.method,
      raw: body.toString("utf8"),
      body: parsed,
      ms_after_finish: parsed?.finished_at ? Date.now() - Date.parse(parsed.finished_at) : null,
      received_ms: Date.now(),
    });
    res.writeHead(status, { "Content-Type": "text/plain" }).end(status === 200 ? "ok" : "down");
  });
});

server.listen(0, "127.0.0.1", () => {
  fs.writeFileSync(portFile + ".tmp", String(server.address().port));
  fs.renameSync(portFile + ".tmp", portFile);
});
