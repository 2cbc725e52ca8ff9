// Static checks of the scale-out deployment files (no Docker engine or cluster runs on the
// project's machines): deploy/compose.yaml and every document of deploy/k8s/*.yaml are parsed and
// checked for the fields each kind needs, for references that resolve (selectors, ports, Secret
// keys, the autoscaler's target, the kustomization's files), and for agreement with the
// Dockerfile (image user, port, data volume, shutdown grace, entrypoint), with the program's
// flag and environment names (read from server/config.cc's settings table and cli/*.cc at run
// time) and with the README's measured peak memory of a default-preset job. Every core Kubernetes
// object (all but KEDA's custom resources and the kustomization) is also validated against the
// Kubernetes API's own schemas, as the npm package kubernetes-models compiles them.
// Then a self-check: deliberately broken copies of the files must each be rejected.
// Usage: node deploy_manifests_check.mjs [SOURCE_ROOT]   (exit 0 = all checks passed)
import fs from "node:fs";
import { createRequire } from "node:module";
import path from "node:path";
import YAML from "yaml";

const root = path.resolve(process.argv[2] ?? path.join(import.meta.dirname, "..", ".."));

// ---------------------------------------------------------------------------------------------
// Reading the files.

function readInputs() {
  const read = (rel) => fs.readFileSync(path.join(root, rel), "utf8");
  const k8sDir = path.join(root, "deploy", "k8s");
  const k8sFiles = fs
    .readdirSync(k8sDir)
    .filter((f) => /\.ya?ml$/.test(f))
    .sort();
  const sources = {
    "server/config.cc": read("server/config.cc"),
    "server/config.h": read("server/config.h"),
  };
  for (const f of fs
    .readdirSync(path.join(root, "cli"))
    .filter((f) => f.endsWith(".cc"))
    .sort()) {
    sources[`cli/${f}`] = read(`cli/${f}`);
  }
  return {
    dockerfile: read("Dockerfile"),
    readme: read("README.md"),
    sources,
    texts: {
      "deploy/compose.yaml": read("deploy/compose.yaml"),
      ...Object.fromEntries(k8sFiles.map((f) => [`deploy/k8s/${f}`, read(`deploy/k8s/${f}`)])),
    },
  };
}

// YAML texts -> model: { compose, k8s: [{file, index, doc}], k8sFiles, ... }. Parse errors fail.
function parseInputs(inputs, fail) {
  const model = { dockerfile: inputs.dockerfile, readme: inputs.readme, sources: inputs.sources };
  model.k8s = [];
  model.k8sFiles = [];
  for (const [file, text] of Object.entries(inputs.texts)) {
    const docs = YAML.parseAllDocuments(text, { uniqueKeys: true });
    const parsed = [];
    for (const [i, d] of docs.entries()) {
      for (const e of [...d.errors, ...d.warnings]) fail(`${file}: document ${i + 1}: YAML: ${e.message}`);
      if (!d.errors.length) parsed.push(d.toJS());
    }
    if (file === "deploy/compose.yaml") {
      if (parsed.length !== 1) fail(`${file}: must be exactly one YAML document, is ${parsed.length}`);
      model.compose = parsed[0] ?? null;
    } else {
      model.k8sFiles.push(path.basename(file));
      parsed.forEach((doc, index) => model.k8s.push({ file, index, doc }));
    }
  }
  return model;
}

// ---------------------------------------------------------------------------------------------
// The Dockerfile: instructions with continuation lines joined, comments dropped.

function parseDockerfile(text, fail) {
  const lines = [];
  let current = "";
  for (const raw of text.split("\n")) {
    const line = raw.replace(/\r$/, "");
    if (/^\s*#/.test(line)) continue;
    if (!current && !line.trim()) continue;
    if (line.endsWith("\\")) {
      current += line.slice(0, -1) + " ";
      continue;
    }
    lines.push((current + line).trim());
    current = "";
  }
  if (current.trim()) lines.push(current.trim());
  const ins = lines.map((l) => {
    const m = /^(\S+)\s*(.*)$/.exec(l);
    return { kw: m[1].toUpperCase(), args: m[2] };
  });
  // Only the last stage is the image: what earlier (build) stages set does not reach it.
  const image = ins.slice(Math.max(0, ins.findLastIndex((i) => i.kw === "FROM")));
  const all = (kw) => image.filter((i) => i.kw === kw).map((i) => i.args);
  const last = (kw) => all(kw).at(-1);
  const execForm = (args) => {
    if (args === undefined) return undefined;
    if (args.startsWith("[")) {
      try {
        return JSON.parse(args);
      } catch {
        fail(`Dockerfile: not a JSON array: ${args}`);
        return undefined;
      }
    }
    return ["/bin/sh", "-c", args];
  };

  const env = {};
  for (const args of all("ENV")) {
    const pairs = [...args.matchAll(/([A-Za-z_][A-Za-z0-9_]*)=("(?:[^"\\]|\\.)*"|\S*)/g)];
    if (pairs.length) {
      for (const [, k, v] of pairs) env[k] = v.startsWith('"') ? JSON.parse(v) : v;
    } else {
      const m = /^(\S+)\s+(.*)$/.exec(args);
      if (m) env[m[1]] = m[2];
    }
  }

  // The image's user: USER names a user that a RUN creates with `useradd --uid N`.
  const users = {};
  const optionsWithValue = new Set([
    "-u",
    "--uid",
    "-g",
    "--gid",
    "-d",
    "--home-dir",
    "-s",
    "--shell",
    "-c",
    "--comment",
    "-G",
    "--groups",
    "-k",
    "--skel",
    "-K",
    "--key",
    "-e",
    "--expiredate",
    "-f",
    "--inactive",
    "-b",
    "--base-dir",
  ]);
  const groupGids = {};
  for (const run of all("RUN")) {
    for (const m of run.matchAll(/\bgroupadd\b([^&;|]*)/g)) {
      const t = m[1].trim().split(/\s+/);
      const g = t.findIndex((x) => x === "--gid" || x === "-g");
      if (g >= 0) groupGids[t.at(-1)] = Number(t[g + 1]);
    }
    for (const m of run.matchAll(/\buseradd\b([^&;|]*)/g)) {
      const tokens = m[1].trim().split(/\s+/);
      let uid, gid, name;
      for (let i = 0; i < tokens.length; i++) {
        const t = tokens[i];
        const [opt, inline] = t.includes("=") && t.startsWith("--") ? t.split("=", 2) : [t, undefined];
        if (optionsWithValue.has(opt)) {
          const value = inline ?? tokens[++i];
          if (opt === "-u" || opt === "--uid") uid = Number(value);
          if (opt === "-g" || opt === "--gid") gid = value;
        } else if (!t.startsWith("-")) {
          name = t;
        }
      }
      if (name) users[name] = { uid, gid: gid === undefined ? undefined : Number(gid) };
    }
  }
  const userArg = last("USER");
  let uid, gid;
  if (userArg === undefined) {
    fail("Dockerfile: no USER (the image would run as root)");
  } else {
    const [u, g] = userArg.split(":");
    if (/^\d+$/.test(u)) uid = Number(u);
    else if (users[u]?.uid !== undefined) uid = users[u].uid;
    else fail(`Dockerfile: USER ${u} is not created by a RUN useradd --uid N`);
    gid = g !== undefined && /^\d+$/.test(g) ? Number(g) : (users[u]?.gid ?? groupGids[u]);
    if (uid === 0) fail("Dockerfile: USER is root");
  }

  const volumeArg = last("VOLUME");
  const volumes =
    volumeArg === undefined ? [] : volumeArg.startsWith("[") ? JSON.parse(volumeArg) : volumeArg.split(/\s+/);
  const expose = all("EXPOSE")
    .flatMap((a) => a.split(/\s+/))
    .map((p) => p.replace(/\/(tcp|udp)$/, ""));
  const facts = {
    env,
    uid,
    gid: Number.isFinite(gid) ? gid : undefined,
    volumes,
    expose,
    entrypoint: execForm(last("ENTRYPOINT")),
    cmd: execForm(last("CMD")) ?? [],
  };
  if (!volumes.length) fail("Dockerfile: no VOLUME");
  if (!expose.length) fail("Dockerfile: no EXPOSE");
  if (!facts.entrypoint) fail("Dockerfile: no ENTRYPOINT");
  if (!env.PORTRAIT3D_DATA_DIR || !volumes.includes(env.PORTRAIT3D_DATA_DIR)) {
    fail(`Dockerfile: PORTRAIT3D_DATA_DIR (${env.PORTRAIT3D_DATA_DIR}) is not its VOLUME (${volumes})`);
  }
  if (!env.PORTRAIT3D_PORT || !expose.includes(env.PORTRAIT3D_PORT)) {
    fail(`Dockerfile: PORTRAIT3D_PORT (${env.PORTRAIT3D_PORT}) is not EXPOSEd (${expose})`);
  }
  return facts;
}

// ---------------------------------------------------------------------------------------------
// The program's command names, flags and environment variables, read from its sources.

// The worker's own flags: accepted where config.cc or any cli/*.cc names them.
const WORKER_FLAGS = { "health-host": "PORTRAIT3D_HEALTH_HOST", "health-port": "PORTRAIT3D_HEALTH_PORT" };
const PAIR = /\{\s*"(?:--)?([a-z][a-z0-9-]*)"\s*,\s*"(PORTRAIT3D_[A-Z0-9_]+)"/g;

function knownNames(sources, fail) {
  const config = sources["server/config.cc"] ?? "";
  const cli = Object.entries(sources)
    .filter(([f]) => f.startsWith("cli/"))
    .map(([, t]) => t);
  // The settings table: entries {"flag", "PORTRAIT3D_ENV", ..., SettingScope::kX}; an entry
  // without a scope has the default of server/config.h's Setting, and a table without scopes
  // (one command only) applies to both.
  const scoped = /SettingScope::k/.test(config);
  const defaultScope =
    /SettingScope\s+scope\s*=\s*SettingScope::k(\w+)/.exec(sources["server/config.h"] ?? "")?.[1] ?? "Serve";
  const matches = [...config.matchAll(PAIR)];
  const entries = matches.map((m, i) => {
    const endOfTable = config.indexOf("};", m.index);
    const end = Math.min(matches[i + 1]?.index ?? config.length, endOfTable < 0 ? config.length : endOfTable);
    const scope =
      /SettingScope::k(Serve|Worker|Both)\b/.exec(config.slice(m.index, end))?.[1] ??
      (scoped ? defaultScope : "Both");
    return { flag: m[1], env: m[2], scope };
  });
  if (!entries.length) fail('server/config.cc: no settings table ({"flag", "PORTRAIT3D_...", ...}) found');
  const all = new Map(entries.map((e) => [e.flag, e.env]));
  const tables = { serve: new Map(), worker: new Map() };
  for (const e of entries) {
    if (e.scope !== "Worker") tables.serve.set(e.flag, e.env);
    if (e.scope !== "Serve") tables.worker.set(e.flag, e.env);
  }
  // cli/main.cc's global flags, as {"--flag", "ENV"} pairs.
  const globals = new Map([...(sources["cli/main.cc"] ?? "").matchAll(PAIR)].map((m) => [m[1], m[2]]));
  const named = (literal) => [config, ...cli].some((t) => new RegExp(`"(?:--)?${literal}"`).test(t));
  for (const [flag, env] of Object.entries(WORKER_FLAGS)) {
    if (named(flag)) tables.worker.set(flag, tables.worker.get(flag) ?? (named(env) ? env : undefined));
  }
  const commands = new Set(
    cli.flatMap((t) => [...t.matchAll(/P3D_COMMAND\(\s*"([a-z][a-z0-9-]*)"/g)].map((m) => m[1])),
  );
  const table = (command) => tables[command] ?? new Map();
  const defaultGraceS = Number(/shutdown_grace_s\s*=\s*([\d.]+)/.exec(sources["server/config.h"] ?? "")?.[1]);
  if (!Number.isFinite(defaultGraceS)) fail("server/config.h: no default shutdown_grace_s");
  return {
    commands,
    globals,
    flags: table,
    envs: (command) => new Set([...table(command).values(), ...globals.values()].filter(Boolean)),
    envName: (flag) => all.get(flag) ?? WORKER_FLAGS[flag], // to read a setting's value
    defaultGraceS,
  };
}

// ---------------------------------------------------------------------------------------------
// Helpers.

const isObject = (v) => v !== null && typeof v === "object" && !Array.isArray(v);
const labelsMatch = (selector, labels) =>
  isObject(selector) &&
  Object.keys(selector).length > 0 &&
  isObject(labels) &&
  Object.entries(selector).every(([k, v]) => labels[k] === v);

function seconds(text) {
  const m = /^(\d+(?:\.\d+)?)(ms|s|m|h|d)?$/.exec(String(text ?? "").trim());
  if (!m) return NaN;
  return Number(m[1]) * { ms: 0.001, s: 1, m: 60, h: 3600, d: 86400 }[m[2] ?? "s"];
}

// Kubernetes quantities ("500m", "2", "768Mi", "1G").
function cpuCores(q) {
  const m = /^(\d+(?:\.\d+)?)(m?)$/.exec(String(q ?? ""));
  return m ? Number(m[1]) / (m[2] ? 1000 : 1) : NaN;
}
function k8sBytes(q) {
  const m = /^(\d+(?:\.\d+)?)(Ki|Mi|Gi|Ti|k|M|G|T)?$/.exec(String(q ?? ""));
  if (!m) return NaN;
  const unit = { Ki: 2 ** 10, Mi: 2 ** 20, Gi: 2 ** 30, Ti: 2 ** 40, k: 1e3, M: 1e6, G: 1e9, T: 1e12 };
  return Number(m[1]) * (m[2] ? unit[m[2]] : 1);
}
// Compose byte values ("768M", "2g", "1gb"): binary units.
function composeBytes(q) {
  const m = /^(\d+(?:\.\d+)?)\s*([kmg])?b?$/i.exec(String(q ?? ""));
  if (!m) return NaN;
  return Number(m[1]) * (m[2] ? { k: 2 ** 10, m: 2 ** 20, g: 2 ** 30 }[m[2].toLowerCase()] : 1);
}
const mib = (b) => `${Math.round(b / 2 ** 20)} MiB`;

// Compose interpolation with every variable unset: ${X:-d} and ${X-d} give d, $$ gives $.
function interpolate(text) {
  return String(text).replace(
    /\$\$|\$\{([A-Za-z_][A-Za-z0-9_]*)(?:(:?[-?])([^}]*))?\}/g,
    (all, name, op, def) => (all === "$$" ? "$" : op && op.endsWith("-") ? def : ""),
  );
}
const variableOf = (text) => /^\$\{([A-Za-z_][A-Za-z0-9_]*)(?::?-([^}]*))?\}$/.exec(String(text ?? ""));

function parseStoreUrl(url) {
  try {
    const u = new URL(url);
    if (u.protocol !== "postgresql:" && u.protocol !== "postgres:") return null;
    return {
      user: decodeURIComponent(u.username),
      password: decodeURIComponent(u.password),
      host: u.hostname,
      port: u.port ? Number(u.port) : 5432,
      db: u.pathname.replace(/^\//, ""),
    };
  } catch {
    return null;
  }
}

// The README's preset table: peak memory of a default-preset job and the cores a job uses.
function benchFigures(readme, fail) {
  const lines = readme.split("\n");
  const header = lines.findIndex((l) => /^\|.*peak memory.*\|/.test(l));
  if (header < 0) return (fail("README.md: no preset table with a 'peak memory' column"), null);
  const cells = (l) =>
    l
      .split("|")
      .slice(1, -1)
      .map((c) => c.trim());
  const columns = cells(lines[header]);
  const peakColumn = columns.findIndex((c) => c === "peak memory");
  const cores = Number(/job on (\d+) cores/.exec(lines[header])?.[1]);
  const row = lines.slice(header).find((l) => /^\|\s*`default`\s*\|/.test(l));
  const m = row && /^([\d.]+)\s*(MiB|GiB)$/.exec(cells(row)[peakColumn] ?? "");
  if (!m || !cores)
    return (fail("README.md: the preset table has no default-preset peak memory or cores per job"), null);
  return { peakBytes: Number(m[1]) * (m[2] === "GiB" ? 2 ** 30 : 2 ** 20), cores };
}

// portrait3d's command line: [global flags] COMMAND [--flag VALUE | --flag=VALUE]...
function parseCommandLine(argv, image, known, where, fail) {
  const args = argv ?? image.cmd;
  if (!Array.isArray(args) || !args.every((a) => typeof a === "string")) {
    fail(`${where}: the command line must be a list of strings`);
    return { command: null, flags: new Map() };
  }
  const flags = new Map();
  let i = 0;
  const take = (set, command) => {
    const arg = args[i];
    const eq = arg.indexOf("=");
    const name = arg.slice(2, eq > 0 ? eq : undefined);
    const value = eq > 0 ? arg.slice(eq + 1) : args[++i];
    if (!set.has(name)) fail(`${where}: unknown flag --${name} for ${command ?? "portrait3d"}`);
    if (value === undefined) fail(`${where}: --${name} needs a value`);
    flags.set(name, value);
    i++;
  };
  while (i < args.length && args[i].startsWith("--") && known.globals.has(args[i].slice(2).split("=")[0]))
    take(known.globals);
  const command = args[i++] ?? null;
  if (!command || !known.commands.has(command)) {
    fail(
      `${where}: '${command}' is not a command of portrait3d (P3D_COMMAND in cli/*.cc: ${[...known.commands].join(", ")})`,
    );
  }
  const table = known.flags(command);
  while (i < args.length) {
    if (!args[i].startsWith("--")) fail(`${where}: unexpected argument '${args[i++]}'`);
    else take(table, command);
  }
  return { command, flags };
}

// ---------------------------------------------------------------------------------------------
// The checks. Every failure is one message; an empty list is a pass.

const KINDS = {
  Deployment: "apps/v1",
  StatefulSet: "apps/v1",
  Service: "v1",
  Secret: "v1",
  PodDisruptionBudget: "policy/v1",
  ScaledObject: "keda.sh/v1alpha1",
  TriggerAuthentication: "keda.sh/v1alpha1",
  Kustomization: "kustomize.config.k8s.io/v1beta1",
};
// Kinds that are no core Kubernetes object: KEDA's custom resources (their schemas come with
// KEDA's CRDs, not with Kubernetes) and kustomize's file (never sent to the API server).
const CUSTOM_KINDS = new Set(["ScaledObject", "TriggerAuthentication", "Kustomization"]);
// The job states (proto/job_resource.cc) whose jobs hold or wait for a worker, sorted.
const NEEDING_A_WORKER = ["'queued'", "'running'"];
const IMAGE = "portrait3d:latest";
const POSTGRES_IMAGE = /^postgres:15(\.\d+)?(-[a-z0-9.-]+)?$/;
const EXIT_MARGIN_S = 5; // after the shutdown grace: requeue the job, close the store, exit

// ---------------------------------------------------------------------------------------------
// The Kubernetes schemas: kubernetes-models has a class per kind (module
// kubernetes-models/<apiVersion>) whose validate() runs the validator compiled from the API's
// OpenAPI schema and throws a ValidationError listing each violation. The modules are loaded
// once here, for every apiVersion the checks accept and the files use, since the checks run
// synchronously (and many times over in the self-check).

const k8sModels = (() => {
  const require = createRequire(import.meta.url);
  const pinned = require("./package.json").dependencies["kubernetes-models"];
  const installed = require("kubernetes-models/package.json").version;
  // A stale node_modules would validate against other schemas than the ones pinned.
  if (installed !== pinned)
    throw new Error(`kubernetes-models ${installed} is installed, package.json pins ${pinned}: npm ci`);
  return { version: installed, modules: new Map() };
})();

async function loadSchemas(apiVersions) {
  for (const v of apiVersions) {
    if (k8sModels.modules.has(v)) continue;
    // Only a well-formed apiVersion names a module; one the package lacks has no schema.
    let module = null;
    if (/^([a-z0-9.-]+\/)?v\d+((alpha|beta)\d+)?$/.test(v)) {
      module = await import(`kubernetes-models/${v}`).catch((e) => {
        if (e.code === "ERR_PACKAGE_PATH_NOT_EXPORTED") return null;
        throw e;
      });
    }
    k8sModels.modules.set(v, module);
  }
}

// The core kind's class, or undefined when the package has none for this apiVersion and kind.
function schemaClass(apiVersion, kind) {
  const cls = k8sModels.modules.get(apiVersion)?.[kind];
  return typeof cls === "function" && cls.kind === kind && cls.apiVersion === apiVersion ? cls : undefined;
}

function checkSchema(doc, where, fail) {
  const cls = schemaClass(doc.apiVersion, doc.kind);
  if (!cls) return fail(`${where}: Kubernetes schema: no ${doc.apiVersion} ${doc.kind} in Kubernetes`);
  try {
    new cls(doc).validate();
  } catch (e) {
    if (!Array.isArray(e.errors)) throw e; // a ValidationError carries ajv's errors; else a bug
    const found = e.errors.map((x) => `${x.instancePath || "/"} ${x.message}`);
    fail(`${where}: Kubernetes schema: ${found.join("; ")}`);
  }
}

function checkAll(model) {
  const failures = [];
  const fail = (message) => failures.push(message);
  const image = parseDockerfile(model.dockerfile, fail);
  const known = knownNames(model.sources, fail);
  const bench = benchFigures(model.readme, fail);
  const ctx = { image, known, bench, fail };
  if (model.compose === null || model.compose === undefined) fail("deploy/compose.yaml: empty");
  else checkCompose(model.compose, ctx);
  checkKubernetes(model, ctx);
  return failures;
}

// The settings a portrait3d container runs with: flag, else its environment, else the image's.
function settingsOf(line, env, image, known) {
  return (flag) => {
    if (line.flags.has(flag)) return line.flags.get(flag);
    const name = known.envName(flag);
    if (name && env[name] !== undefined) return env[name];
    if (name && image.env[name] !== undefined) return image.env[name];
    return undefined;
  };
}

function checkEnvNames(names, command, known, where, fail) {
  const envs = known.envs(command);
  for (const name of names) {
    if (name.startsWith("PORTRAIT3D_") && !envs.has(name)) {
      fail(
        `${where}: environment variable ${name} is not a setting of portrait3d ${command} (server/config.cc, cli/*.cc)`,
      );
    }
  }
}

// What API and worker processes must agree on, whichever file runs them.
function checkRole(role, setting, where, ctx) {
  const { image, bench, fail } = ctx;
  const dataDir = setting("data-dir");
  if (dataDir !== undefined && !image.volumes.includes(dataDir)) {
    fail(`${where}: data dir ${dataDir} is not the image's VOLUME ${image.volumes}`);
  }
  // Unset everywhere, the program's own default applies (server/config.h).
  const grace = seconds(setting("shutdown-grace") ?? `${ctx.known.defaultGraceS}s`);
  if (!Number.isFinite(grace))
    fail(`${where}: shutdown grace '${setting("shutdown-grace")}' is not a duration`);
  if (role === "api") {
    if (setting("workers") !== "0")
      fail(
        `${where}: an API replica must run no jobs (--workers 0 / PORTRAIT3D_WORKERS=0), has ${setting("workers")}`,
      );
    const port = setting("port");
    if (!image.expose.includes(port))
      fail(`${where}: API port ${port} is not the Dockerfile's EXPOSE ${image.expose}`);
    return { port: Number(port), grace };
  }
  const host = setting("health-host");
  if (host !== "0.0.0.0")
    fail(
      `${where}: the worker's health-host must be 0.0.0.0 in a container (is ${host ?? "unset: 127.0.0.1"})`,
    );
  const port = setting("health-port");
  if (!/^\d+$/.test(port ?? ""))
    fail(`${where}: the worker's health-port must be set explicitly (is ${port})`);
  const jobs = Number(setting("workers"));
  const threads = Number(setting("worker-threads"));
  // The defaults count the cores the process may run on: in a container, the host's.
  if (!(jobs >= 1))
    fail(
      `${where}: a worker's jobs at a time (--workers / PORTRAIT3D_WORKERS) must be set, >= 1 (is ${setting("workers")})`,
    );
  if (!(threads >= 1))
    fail(
      `${where}: a worker's --worker-threads / PORTRAIT3D_WORKER_THREADS must be set, >= 1 (is ${setting("worker-threads")})`,
    );
  return {
    port: Number(port),
    grace,
    jobs,
    threads,
    needBytes: bench ? jobs * bench.peakBytes : 0,
    needCores: jobs * threads,
  };
}

function checkCompose(compose, ctx) {
  const { image, known, fail } = ctx;
  const F = "deploy/compose.yaml";
  const services = compose.services;
  if (!isObject(services)) return fail(`${F}: no services`);
  const volumes = isObject(compose.volumes) ? compose.volumes : {};
  const envOf = (s) => {
    const e = s.environment ?? {};
    if (Array.isArray(e)) return Object.fromEntries(e.map((x) => String(x).split(/=(.*)/s).slice(0, 2)));
    return Object.fromEntries(Object.entries(e).map(([k, v]) => [k, v === null ? undefined : String(v)]));
  };
  const healthText = (s) =>
    Array.isArray(s.healthcheck?.test) ? s.healthcheck.test.join(" ") : String(s.healthcheck?.test ?? "");

  const postgres = Object.entries(services).filter(([, s]) => POSTGRES_IMAGE.test(String(s?.image ?? "")));
  const p3d = Object.entries(services).filter(([, s]) =>
    String(s?.image ?? "")
      .split("/")
      .at(-1)
      .startsWith("portrait3d"),
  );
  if (postgres.length !== 1)
    fail(`${F}: needs exactly one PostgreSQL 15 service (image postgres:15), has ${postgres.length}`);
  for (const [name, s] of Object.entries(services)) {
    if (!postgres.some(([n]) => n === name) && !p3d.some(([n]) => n === name))
      fail(`${F}: service ${name}: image ${s?.image} is neither ${IMAGE} nor postgres:15`);
  }

  const pg = {};
  for (const [name, s] of postgres) {
    const where = `${F}: service ${name}`;
    const env = envOf(s);
    pg.name = name;
    pg.user = env.POSTGRES_USER ?? "postgres";
    pg.db = env.POSTGRES_DB ?? pg.user;
    pg.password = variableOf(env.POSTGRES_PASSWORD);
    if (!pg.password)
      fail(`${where}: POSTGRES_PASSWORD must come from a variable (\${NAME:-default}), not be written here`);
    else if (pg.password[2] !== undefined && !/not-a-real|change-?me/i.test(pg.password[2])) {
      fail(
        `${where}: the password's default '${pg.password[2]}' must be clearly not real (say not-a-real...)`,
      );
    }
    if (!/\bpg_isready\b/.test(healthText(s))) fail(`${where}: healthcheck must run pg_isready`);
    const mounts = (s.volumes ?? []).map((v) =>
      typeof v === "string" ? { source: v.split(":")[0], target: v.split(":")[1] } : v,
    );
    const data = mounts.find((v) => v.target === "/var/lib/postgresql/data");
    if (!data) fail(`${where}: no volume on /var/lib/postgresql/data`);
    else if (!(data.source in volumes))
      fail(`${where}: volume ${data.source} is not a named volume of the file's volumes`);
  }

  let apis = 0;
  let workers = 0;
  for (const [name, s] of p3d) {
    const where = `${F}: service ${name}`;
    if (s.image !== IMAGE) fail(`${where}: image must be ${IMAGE}, is ${s.image}`);
    const build = typeof s.build === "string" ? { context: s.build } : s.build;
    if (!build?.context) fail(`${where}: no build (docker compose up --build must build ${IMAGE})`);
    else if (
      path.resolve(root, "deploy", build.context, build.dockerfile ?? "Dockerfile") !==
      path.join(root, "Dockerfile")
    ) {
      fail(`${where}: build does not use the project's Dockerfile`);
    }
    if (s.entrypoint !== undefined)
      fail(`${where}: entrypoint overrides the image's ${JSON.stringify(image.entrypoint)}`);
    if (s.user !== undefined && String(s.user).split(":")[0] !== String(image.uid))
      fail(`${where}: user ${s.user} is not the image's uid ${image.uid}`);
    const argv = typeof s.command === "string" ? s.command.trim().split(/\s+/) : s.command;
    const line = parseCommandLine(argv, image, known, where, fail);
    const env = Object.fromEntries(
      Object.entries(envOf(s)).map(([k, v]) => [k, v === undefined ? v : interpolate(v)]),
    );
    checkEnvNames(Object.keys(env), line.command, known, where, fail);
    const role = line.command === "serve" ? "api" : line.command === "worker" ? "worker" : null;
    if (!role) continue;
    const setting = settingsOf(line, env, image, known);
    const r = checkRole(role, setting, where, ctx);
    for (const v of s.volumes ?? []) {
      const target = typeof v === "string" ? v.split(":")[1] : v.target;
      if (target && !image.volumes.includes(target))
        fail(`${where}: volume on ${target}, the image's VOLUME is ${image.volumes}`);
    }

    // The store: PostgreSQL of this file, same credentials, password from the same variable.
    const rawStore = envOf(s).PORTRAIT3D_STORE ?? line.flags.get("store");
    const store = parseStoreUrl(interpolate(rawStore ?? ""));
    if (!store) fail(`${where}: PORTRAIT3D_STORE must be a postgresql:// URL (is ${rawStore})`);
    else if (pg.name) {
      if (store.host !== pg.name || store.port !== 5432)
        fail(`${where}: store ${store.host}:${store.port} is not the ${pg.name} service's port 5432`);
      if (store.user !== pg.user || store.db !== pg.db)
        fail(`${where}: store user/database ${store.user}/${store.db} are not ${pg.user}/${pg.db}`);
      if (pg.password && !String(rawStore).includes(`\${${pg.password[1]}`))
        fail(`${where}: the store URL's password must be \${${pg.password[1]}} as POSTGRES_PASSWORD's`);
    }
    const dependsOn = s.depends_on ?? {};
    if (pg.name && (Array.isArray(dependsOn) || dependsOn[pg.name]?.condition !== "service_healthy")) {
      fail(`${where}: depends_on ${pg.name} with condition service_healthy`);
    }
    const health = healthText(s);
    if (!/\/(healthz|readyz)\b/.test(health) || !new RegExp(`\\b${r.port}\\b`).test(health)) {
      fail(
        `${where}: healthcheck must probe /healthz or /readyz on port ${r.port} (the image's HEALTHCHECK probes 8080)`,
      );
    }
    const stop = seconds(s.stop_grace_period ?? "10s");
    if (!(stop >= r.grace + EXIT_MARGIN_S))
      fail(
        `${where}: stop_grace_period ${s.stop_grace_period ?? "10s"} leaves under ${EXIT_MARGIN_S} s after the shutdown grace ${r.grace} s`,
      );
    const res = s.deploy?.resources ?? {};
    if (!res.limits?.memory) fail(`${where}: no deploy.resources.limits.memory`);
    if (role === "api") {
      apis++;
      const ports = (s.ports ?? []).map((p) =>
        String(typeof p === "object" ? p.target : String(p).split(":").at(-1)).replace(/\/(tcp|udp)$/, ""),
      );
      if (!ports.includes(String(r.port)))
        fail(
          `${where}: publishes no port ${r.port} (container ports ${ports}; Dockerfile EXPOSE ${image.expose})`,
        );
    } else {
      workers += s.deploy?.replicas ?? 1;
      if (!(composeBytes(res.reservations?.memory) >= r.needBytes))
        fail(
          `${where}: memory reservation ${res.reservations?.memory} is under ${r.jobs} job(s) at the default preset's peak (${mib(r.needBytes)}, README)`,
        );
      if (!(composeBytes(res.limits?.memory) >= r.needBytes))
        fail(`${where}: memory limit ${res.limits?.memory} is under ${mib(r.needBytes)}`);
      if (res.limits?.cpus !== undefined && !(Number(res.limits.cpus) >= r.needCores))
        fail(`${where}: cpus limit ${res.limits.cpus} is under ${r.needCores} (jobs x worker-threads)`);
    }
  }
  if (apis !== 1) fail(`${F}: needs one API service (serve --workers 0), has ${apis}`);
  if (workers < 2) fail(`${F}: needs 2 worker processes (deploy.replicas or services), has ${workers}`);
}

function checkKubernetes(model, ctx) {
  const { image, known, bench, fail } = ctx;
  const docs = [];
  for (const { file, index, doc } of model.k8s) {
    const where = `${file}: document ${index + 1}`;
    if (!isObject(doc)) {
      fail(`${where}: not a mapping`);
      continue;
    }
    const name = doc.metadata?.name;
    if (doc.kind !== "Kustomization") {
      if (typeof name !== "string" || !/^[a-z0-9]([-a-z0-9]*[a-z0-9])?$/.test(name))
        fail(`${where}: metadata.name missing or not a DNS name (${name})`);
    }
    if (!(doc.kind in KINDS)) fail(`${where}: unexpected kind ${doc.kind}`);
    else if (doc.apiVersion !== KINDS[doc.kind])
      fail(`${where}: ${doc.kind} needs apiVersion ${KINDS[doc.kind]}, has ${doc.apiVersion}`);
    docs.push({ file, where: `${file}: ${doc.kind}/${name ?? "?"}`, doc });
    if (!CUSTOM_KINDS.has(doc.kind)) checkSchema(doc, docs.at(-1).where, fail);
  }
  const seen = new Set();
  for (const d of docs) {
    const key = `${d.doc.kind}/${d.doc.metadata?.name}`;
    if (seen.has(key)) fail(`${d.where}: defined twice`);
    seen.add(key);
  }
  const ofKind = (kind) => docs.filter((d) => d.doc.kind === kind);
  const secrets = Object.fromEntries(
    ofKind("Secret").map((d) => [
      d.doc.metadata.name,
      {
        ...d.doc.stringData,
        ...Object.fromEntries(
          Object.entries(d.doc.data ?? {}).map(([k, v]) => [k, Buffer.from(String(v), "base64").toString()]),
        ),
      },
    ]),
  );
  const services = ofKind("Service");
  const workloads = [...ofKind("Deployment"), ...ofKind("StatefulSet")];
  const secretValue = (ref, where) => {
    const value = secrets[ref?.name]?.[ref?.key];
    if (value === undefined)
      fail(`${where}: secretKeyRef ${ref?.name}/${ref?.key} is no key of a Secret here`);
    return value;
  };

  for (const d of ofKind("Secret")) {
    if (!isObject(d.doc.stringData) && !isObject(d.doc.data)) fail(`${d.where}: no data or stringData`);
  }

  // Workloads: selector, containers, probes, resources; portrait3d containers against the image.
  const roles = {};
  let postgresEnv = null;
  for (const w of workloads) {
    const spec = w.doc.spec ?? {};
    const tpl = spec.template ?? {};
    if (!labelsMatch(spec.selector?.matchLabels, tpl.metadata?.labels))
      fail(`${w.where}: spec.selector.matchLabels does not match the template labels`);
    const pod = tpl.spec ?? {};
    const containers = pod.containers;
    if (!Array.isArray(containers) || !containers.length) {
      fail(`${w.where}: no containers`);
      continue;
    }
    if (w.doc.kind === "StatefulSet") {
      const svc = services.find((s) => s.doc.metadata.name === spec.serviceName);
      if (!svc) fail(`${w.where}: serviceName ${spec.serviceName} is no Service here`);
      else if (svc.doc.spec?.clusterIP !== "None")
        fail(`${w.where}: its serviceName Service must be headless (clusterIP: None)`);
    }
    const volumeNames = new Set(
      (pod.volumes ?? [])
        .map((v) => v.name)
        .concat((spec.volumeClaimTemplates ?? []).map((v) => v.metadata?.name)),
    );
    for (const c of containers) {
      const where = `${w.where} container ${c.name}`;
      if (!c.name) fail(`${w.where}: a container without a name`);
      if (typeof c.image !== "string" || !c.image) {
        fail(`${where}: no image`);
        continue;
      }
      const ports = c.ports ?? [];
      if (
        !ports.length ||
        !ports.every(
          (p) => Number.isInteger(p.containerPort) && p.containerPort > 0 && p.containerPort < 65536,
        )
      )
        fail(`${where}: needs ports with a containerPort`);
      const portOf = (p) =>
        (typeof p === "number" ? ports.find((x) => x.containerPort === p) : ports.find((x) => x.name === p))
          ?.containerPort;
      for (const kind of ["livenessProbe", "readinessProbe"]) {
        const probe = c[kind];
        if (!isObject(probe) || !(probe.httpGet || probe.exec || probe.tcpSocket || probe.grpc))
          fail(`${where}: no ${kind}`);
      }
      for (const kind of ["livenessProbe", "readinessProbe", "startupProbe"]) {
        const probe = c[kind];
        const p = probe?.httpGet?.port ?? probe?.tcpSocket?.port;
        if (p !== undefined && portOf(p) === undefined)
          fail(`${where}: ${kind} port ${p} is not a containerPort of it`);
      }
      const req = c.resources?.requests ?? {};
      const lim = c.resources?.limits ?? {};
      if (!req.cpu || !req.memory || !lim.memory)
        fail(`${where}: resources need requests.cpu, requests.memory and limits.memory`);
      if (!(k8sBytes(req.memory) <= k8sBytes(lim.memory)))
        fail(`${where}: memory request ${req.memory} above or not comparable with limit ${lim.memory}`);
      if (lim.cpu !== undefined && !(cpuCores(req.cpu) <= cpuCores(lim.cpu)))
        fail(`${where}: cpu request ${req.cpu} above limit ${lim.cpu}`);
      const env = {};
      for (const e of c.env ?? []) {
        if (e.valueFrom?.secretKeyRef)
          env[e.name] = secretValue(e.valueFrom.secretKeyRef, `${where} env ${e.name}`);
        else env[e.name] = e.value === undefined ? undefined : String(e.value);
      }
      if (c.envFrom) fail(`${where}: envFrom hides the setting names from this check; list env one by one`);
      const sc = { ...pod.securityContext, ...c.securityContext };

      if (POSTGRES_IMAGE.test(c.image)) {
        postgresEnv = {
          workload: w,
          env,
          passwordRef: c.env?.find((e) => e.name === "POSTGRES_PASSWORD")?.valueFrom?.secretKeyRef,
          port: ports[0]?.containerPort,
        };
        if (
          !c.volumeMounts?.some((m) => m.mountPath === "/var/lib/postgresql/data" && volumeNames.has(m.name))
        )
          fail(`${where}: no volume on /var/lib/postgresql/data`);
        if (w.doc.kind !== "StatefulSet") fail(`${where}: PostgreSQL belongs in a StatefulSet`);
        continue;
      }
      if (c.image !== IMAGE) {
        fail(`${where}: image ${c.image} is neither ${IMAGE} nor postgres:15`);
        continue;
      }
      // portrait3d: the image's entrypoint, its user, its volume, a known command line.
      if (c.command !== undefined && JSON.stringify(c.command) !== JSON.stringify(image.entrypoint))
        fail(`${where}: command overrides the image's ENTRYPOINT ${JSON.stringify(image.entrypoint)}`);
      if (sc.runAsUser !== image.uid)
        fail(`${where}: runAsUser ${sc.runAsUser} is not the image's uid ${image.uid} (Dockerfile useradd)`);
      if (image.gid !== undefined && sc.runAsGroup !== undefined && sc.runAsGroup !== image.gid)
        fail(`${where}: runAsGroup ${sc.runAsGroup} is not the image's gid ${image.gid}`);
      if (sc.runAsNonRoot !== true) fail(`${where}: runAsNonRoot must be true`);
      if (sc.allowPrivilegeEscalation !== false) fail(`${where}: allowPrivilegeEscalation must be false`);
      const mount = c.volumeMounts?.find((m) => image.volumes.includes(m.mountPath));
      if (!mount || !volumeNames.has(mount.name))
        fail(`${where}: no pod volume mounted on the image's VOLUME ${image.volumes}`);
      for (const m of c.volumeMounts ?? [])
        if (!volumeNames.has(m.name)) fail(`${where}: volumeMount ${m.name} is no volume of the pod`);
      const line = parseCommandLine(c.args, image, known, where, fail);
      checkEnvNames(Object.keys(env), line.command, known, where, fail);
      const role = line.command === "serve" ? "api" : line.command === "worker" ? "worker" : null;
      if (!role) continue;
      if (w.doc.kind !== "Deployment") fail(`${where}: portrait3d ${line.command} belongs in a Deployment`);
      const setting = settingsOf(line, env, image, known);
      const r = checkRole(role, setting, where, ctx);
      const storeEnv = c.env?.find((e) => e.name === "PORTRAIT3D_STORE");
      if (!storeEnv?.valueFrom?.secretKeyRef)
        fail(`${where}: PORTRAIT3D_STORE must come from a Secret (it holds the password)`);
      else if (!parseStoreUrl(env.PORTRAIT3D_STORE ?? ""))
        fail(`${where}: PORTRAIT3D_STORE's Secret value is not a postgresql:// URL`);
      for (const [kind, path_] of [
        ["livenessProbe", "/healthz"],
        ["readinessProbe", "/readyz"],
      ]) {
        const get = c[kind]?.httpGet;
        if (get?.path !== path_) fail(`${where}: ${kind} must be an httpGet of ${path_}, is ${get?.path}`);
        else if (portOf(get.port) !== r.port)
          fail(`${where}: ${kind} is on port ${portOf(get.port)}, the ${role} listens on ${r.port}`);
      }
      if (!ports.some((p) => p.containerPort === r.port)) fail(`${where}: no containerPort ${r.port}`);
      const preStop = c.lifecycle?.preStop;
      const sleep =
        preStop?.sleep?.seconds ??
        (preStop?.exec?.command?.[0] === "sleep" ? Number(preStop.exec.command[1]) : 0);
      const tgps = pod.terminationGracePeriodSeconds ?? 30;
      if (!(tgps >= r.grace + sleep + EXIT_MARGIN_S))
        fail(
          `${where}: terminationGracePeriodSeconds ${tgps} is under preStop ${sleep} s + shutdown grace ${r.grace} s + ${EXIT_MARGIN_S} s`,
        );
      if (role === "worker") {
        if (!(k8sBytes(req.memory) >= r.needBytes))
          fail(
            `${where}: memory request ${req.memory} is under ${r.jobs} job(s) at the default preset's peak (${mib(r.needBytes)}, README)`,
          );
        if (!(cpuCores(req.cpu) >= r.needCores))
          fail(`${where}: cpu request ${req.cpu} is under ${r.needCores} (jobs x worker-threads)`);
      }
      roles[role] ??= [];
      roles[role].push({ w, c, env, r });
    }
  }
  if (!roles.api?.length) fail("deploy/k8s: no Deployment running portrait3d serve --workers 0");
  if (!roles.worker?.length) fail("deploy/k8s: no Deployment running portrait3d worker");

  // Services: select a workload; every targetPort is a containerPort of it.
  const selected = (selector) =>
    workloads.filter((w) => labelsMatch(selector, w.doc.spec?.template?.metadata?.labels));
  for (const s of services) {
    const targets = selected(s.doc.spec?.selector);
    if (!targets.length) {
      fail(`${s.where}: selector selects no Deployment or StatefulSet here`);
      continue;
    }
    const ports = targets.flatMap((w) =>
      (w.doc.spec.template.spec?.containers ?? []).flatMap((c) => c.ports ?? []),
    );
    if (!(s.doc.spec?.ports ?? []).length) fail(`${s.where}: no ports`);
    for (const p of s.doc.spec?.ports ?? []) {
      const t = p.targetPort ?? p.port;
      if (!Number.isInteger(p.port)) fail(`${s.where}: port ${p.port} is not an integer`);
      const port = ports.find((x) => (typeof t === "number" ? x.containerPort === t : x.name === t));
      if (!port)
        fail(
          `${s.where}: targetPort ${t} is not a containerPort of ${targets.map((w) => w.doc.metadata.name)}`,
        );
      else if (
        targets.some((w) => roles.api?.some((a) => a.w === w)) &&
        !image.expose.includes(String(port.containerPort))
      ) {
        fail(`${s.where}: targetPort ${t} is ${port.containerPort}, the Dockerfile EXPOSEs ${image.expose}`);
      }
    }
  }
  for (const a of roles.api ?? []) {
    if (!services.some((s) => selected(s.doc.spec?.selector).includes(a.w)))
      fail(`${a.w.where}: no Service selects the API`);
  }

  // The store URL against the bundled PostgreSQL, when the URL names its Service.
  for (const r of [...(roles.api ?? []), ...(roles.worker ?? [])]) {
    const store = parseStoreUrl(r.env.PORTRAIT3D_STORE ?? "");
    if (!store || !postgresEnv) continue;
    const svc = services.find((s) => s.doc.metadata.name === store.host.split(".")[0]);
    if (!svc) continue; // an external database
    const where = `${r.w.where} PORTRAIT3D_STORE`;
    if (!selected(svc.doc.spec?.selector).includes(postgresEnv.workload))
      fail(`${where}: host ${store.host} is a Service that does not select PostgreSQL`);
    if (!(svc.doc.spec?.ports ?? []).some((p) => p.port === store.port))
      fail(`${where}: port ${store.port} is not a port of Service ${svc.doc.metadata.name}`);
    const e = postgresEnv.env;
    if (
      store.user !== (e.POSTGRES_USER ?? "postgres") ||
      store.db !== (e.POSTGRES_DB ?? e.POSTGRES_USER ?? "postgres")
    )
      fail(
        `${where}: user/database ${store.user}/${store.db} are not PostgreSQL's ${e.POSTGRES_USER}/${e.POSTGRES_DB}`,
      );
    if (store.password !== e.POSTGRES_PASSWORD)
      fail(`${where}: the password is not the one PostgreSQL is initialised with (POSTGRES_PASSWORD)`);
    if (!/not-a-real|change-?me/i.test(store.password))
      fail(
        `${where}: the committed Secret must hold clearly-example values (not-a-real...), not '${store.password}'`,
      );
  }

  // PodDisruptionBudgets leave a drain possible.
  for (const p of ofKind("PodDisruptionBudget")) {
    const targets = selected(p.doc.spec?.selector?.matchLabels).filter((w) => w.doc.kind === "Deployment");
    if (!targets.length) fail(`${p.where}: selects no Deployment here`);
    for (const t of targets) {
      if (
        Number.isInteger(p.doc.spec.minAvailable) &&
        Number.isInteger(t.doc.spec.replicas) &&
        p.doc.spec.minAvailable >= t.doc.spec.replicas
      ) {
        fail(
          `${p.where}: minAvailable ${p.doc.spec.minAvailable} >= ${t.doc.metadata.name}'s replicas: no pod could ever be evicted`,
        );
      }
    }
  }

  // KEDA: scale the worker Deployment on the count of jobs that need a worker in PostgreSQL.
  // Queued and running ones: counting only queued jobs reads 0 once the workers have claimed
  // the queue, and KEDA scales them away mid-job. Nothing else (finished jobs need none). The
  // query is run against a real store by tests/server/job_store_test.cc (WorkerAutoscaling...).
  const scaled = ofKind("ScaledObject");
  if (!scaled.length) fail("deploy/k8s: no KEDA ScaledObject for the workers");
  for (const so of scaled) {
    const spec = so.doc.spec ?? {};
    const ref = spec.scaleTargetRef ?? {};
    const target = (roles.worker ?? []).find((r) => r.w.doc.metadata.name === ref.name);
    if (!target)
      fail(
        `${so.where}: scaleTargetRef ${ref.name} is not the worker Deployment (${(roles.worker ?? []).map((r) => r.w.doc.metadata.name)})`,
      );
    if ((ref.kind ?? "Deployment") !== "Deployment" || (ref.apiVersion ?? "apps/v1") !== "apps/v1")
      fail(`${so.where}: scaleTargetRef must be an apps/v1 Deployment`);
    if (target && target.w.doc.spec.replicas !== undefined)
      fail(`${so.where}: ${ref.name} sets spec.replicas, which every apply would reset under the autoscaler`);
    const { minReplicaCount: min = 0, maxReplicaCount: max = 100 } = spec;
    if (!Number.isInteger(min) || !Number.isInteger(max) || min < 0 || max < 1 || min > max)
      fail(
        `${so.where}: minReplicaCount ${min} / maxReplicaCount ${max} must be integers with 0 <= min <= max, max >= 1`,
      );
    const triggers = Array.isArray(spec.triggers) ? spec.triggers : [];
    const pgTriggers = triggers.filter((t) => t.type === "postgresql");
    if (!pgTriggers.length)
      fail(`${so.where}: no trigger of type postgresql (types: ${triggers.map((t) => t.type)})`);
    for (const t of pgTriggers) {
      const m = t.metadata ?? {};
      const q = String(m.query ?? "");
      if (!/^\s*select\s+count\(\s*\*\s*\)\s+from\s+jobs\b/i.test(q))
        fail(`${so.where}: query must count rows of the table jobs: ${q}`);
      const where = /\bwhere\s+state\s*(?:=\s*('[a-z]+')|in\s*\(([^)]*)\))\s*;?\s*$/i.exec(q);
      const states = where ? (where[1] ?? where[2]).split(",").map((x) => x.trim()) : [];
      if ([...states].sort().join() !== NEEDING_A_WORKER.join())
        fail(
          `${so.where}: query must count exactly the jobs that need a worker, WHERE state IN (${NEEDING_A_WORKER.join(", ")}): ${q}`,
        );
      // replicas = ceil(count / target): above a worker's jobs at a time, running jobs
      // outnumber the replicas and some lose their worker.
      if (target && Number(m.targetQueryValue) > target.r.jobs)
        fail(
          `${so.where}: targetQueryValue ${m.targetQueryValue} is over the ${target.r.jobs} job(s) a worker runs at a time: running jobs would lose their workers`,
        );
      if (typeof m.targetQueryValue !== "string" || !(Number(m.targetQueryValue) > 0))
        fail(`${so.where}: targetQueryValue must be a positive number as a string, is ${m.targetQueryValue}`);
      if (m.connectionFromEnv) {
        if (target && !target.c.env?.some((e) => e.name === m.connectionFromEnv))
          fail(`${so.where}: connectionFromEnv ${m.connectionFromEnv} is no env of the worker container`);
        else if (target && !parseStoreUrl(target.env[m.connectionFromEnv] ?? ""))
          fail(`${so.where}: connectionFromEnv ${m.connectionFromEnv} holds no postgresql:// URL`);
      } else if (t.authenticationRef?.name) {
        const auth = ofKind("TriggerAuthentication").find(
          (a) => a.doc.metadata.name === t.authenticationRef.name,
        );
        if (!auth)
          fail(`${so.where}: authenticationRef ${t.authenticationRef.name} is no TriggerAuthentication here`);
        for (const s of auth?.doc.spec?.secretTargetRef ?? []) secretValue(s, auth.where);
      } else if (!m.host) {
        fail(
          `${so.where}: the postgresql trigger has no connection (connectionFromEnv, authenticationRef or host)`,
        );
      }
    }
  }

  // The kustomization lists exactly the manifests present, each once.
  const kust = ofKind("Kustomization");
  if (kust.length !== 1 || !model.k8sFiles.includes("kustomization.yaml"))
    fail("deploy/k8s: needs one kustomization.yaml");
  for (const k of kust) {
    const listed = k.doc.resources ?? [];
    const present = model.k8sFiles.filter((f) => f !== "kustomization.yaml");
    for (const f of listed)
      if (!present.includes(f))
        fail(`deploy/k8s/kustomization.yaml: resource ${f}: no such file in deploy/k8s`);
    for (const f of present)
      if (!listed.includes(f)) fail(`deploy/k8s/kustomization.yaml: ${f} is not listed in resources`);
    if (new Set(listed).size !== listed.length)
      fail("deploy/k8s/kustomization.yaml: a resource is listed twice");
    const used = workloads.flatMap((w) =>
      (w.doc.spec?.template?.spec?.containers ?? []).map((c) => String(c.image).split(":")[0]),
    );
    for (const i of k.doc.images ?? [])
      if (!used.includes(i.name))
        fail(`deploy/k8s/kustomization.yaml: images entry ${i.name} is no image used here`);
  }
}

// ---------------------------------------------------------------------------------------------
// Self-check: each deliberately broken copy must add a failure the intact files do not have.

// The distributed mode's interface as its sources will declare it; the self-check adds these so
// its baseline knows every name the manifests use (the worker's health flags in cli/ only, as
// the worker command may declare them).
const selfCheckConfig = (config) =>
  /"store"\s*,\s*"PORTRAIT3D_STORE"/.test(config)
    ? ""
    : `\nstatic Setting self_check[] = {{"store", "PORTRAIT3D_STORE", "URL", "self-check"${/SettingScope::k/.test(config) ? ", SettingScope::kBoth" : ""}}};\n`;
const SELF_CHECK_CLI = `P3D_COMMAND("worker", "worker", "self-check");
{"health-host", "PORTRAIT3D_HEALTH_HOST", "ADDR", "self-check"},
{"health-port", "PORTRAIT3D_HEALTH_PORT", "N", "self-check"},\n`;

function selfCheck(model) {
  const problems = [];
  const base = structuredClone(model);
  base.sources["server/config.cc"] += selfCheckConfig(base.sources["server/config.cc"]);
  base.sources["cli/(self-check).cc"] = SELF_CHECK_CLI;
  const baseline = new Set(checkAll(base));
  for (const f of baseline) {
    if (/unknown flag|not a setting|not a command/.test(f))
      problems.push(`self-check: with the interface declared, still: ${f}`);
  }

  const k = (m, kind, name) =>
    m.k8s
      .map((d) => d.doc)
      .find((d) => d?.kind === kind && (name === undefined || d.metadata?.name === name));
  const container = (m, name) => k(m, "Deployment", name).spec.template.spec.containers[0];
  const api = (m) => container(m, "portrait3d-api");
  const worker = (m) => container(m, "portrait3d-worker");
  const env = (c, name) => c.env.find((e) => e.name === name);
  const svc = (m) => m.compose.services;
  const mutations = [
    [
      "Deployment selector off its template labels",
      /selector\.matchLabels does not match/,
      (m) =>
        (k(m, "Deployment", "portrait3d-api").spec.selector.matchLabels["app.kubernetes.io/component"] =
          "apx"),
    ],
    ["container without an image", /no image/, (m) => delete worker(m).image],
    ["container without a readiness probe", /no readinessProbe/, (m) => delete api(m).readinessProbe],
    ["container without resources", /resources need/, (m) => delete worker(m).resources],
    [
      "liveness probe on /readyz",
      /livenessProbe must be an httpGet of \/healthz/,
      (m) => (api(m).livenessProbe.httpGet.path = "/readyz"),
    ],
    [
      "probe on a port the container lacks",
      /port metrics is not a containerPort/,
      (m) => (worker(m).livenessProbe.httpGet.port = "metrics"),
    ],
    [
      "Service targetPort that is no containerPort",
      /targetPort 9999 is not a containerPort/,
      (m) => (k(m, "Service", "portrait3d-api").spec.ports[0].targetPort = 9999),
    ],
    [
      "Service selecting nothing",
      /selects no Deployment/,
      (m) => (k(m, "Service", "portrait3d-api").spec.selector["app.kubernetes.io/component"] = "nothing"),
    ],
    [
      "API Service on a port the Dockerfile does not EXPOSE",
      /EXPOSE/,
      (m) => {
        api(m).ports.push({ name: "alt", containerPort: 9000 });
        k(m, "Service", "portrait3d-api").spec.ports[0].targetPort = "alt";
      },
    ],
    [
      "ScaledObject scaling the API",
      /scaleTargetRef portrait3d-api is not the worker/,
      (m) => (k(m, "ScaledObject").spec.scaleTargetRef.name = "portrait3d-api"),
    ],
    [
      "trigger of another type",
      /no trigger of type postgresql/,
      (m) => (k(m, "ScaledObject").spec.triggers[0].type = "mysql"),
    ],
    [
      "query without the state",
      /exactly the jobs that need a worker/,
      (m) => (k(m, "ScaledObject").spec.triggers[0].metadata.query = "SELECT count(*) FROM jobs"),
    ],
    [
      "query counting only queued jobs",
      /exactly the jobs that need a worker/,
      (m) =>
        (k(m, "ScaledObject").spec.triggers[0].metadata.query =
          "SELECT count(*) FROM jobs WHERE state = 'queued'"),
    ],
    [
      "query counting finished jobs too",
      /exactly the jobs that need a worker/,
      (m) =>
        (k(m, "ScaledObject").spec.triggers[0].metadata.query =
          "SELECT count(*) FROM jobs WHERE state IN ('queued', 'running', 'succeeded')"),
    ],
    [
      "query with a condition beyond the states",
      /exactly the jobs that need a worker/,
      (m) =>
        (k(m, "ScaledObject").spec.triggers[0].metadata.query =
          "SELECT count(*) FROM jobs WHERE state IN ('queued', 'running') AND attempts < 2"),
    ],
    [
      "target above the jobs a worker runs",
      /targetQueryValue 2 is over the 1 job/,
      (m) => (k(m, "ScaledObject").spec.triggers[0].metadata.targetQueryValue = "2"),
    ],
    [
      "query on another table",
      /table jobs/,
      (m) =>
        (k(m, "ScaledObject").spec.triggers[0].metadata.query =
          "SELECT count(*) FROM queue WHERE state IN ('queued', 'running')"),
    ],
    [
      "minReplicaCount above maxReplicaCount",
      /minReplicaCount/,
      (m) => (k(m, "ScaledObject").spec.minReplicaCount = 50),
    ],
    [
      "target value not a string",
      /targetQueryValue/,
      (m) => (k(m, "ScaledObject").spec.triggers[0].metadata.targetQueryValue = 2),
    ],
    [
      "autoscaled Deployment with fixed replicas",
      /sets spec\.replicas/,
      (m) => (k(m, "Deployment", "portrait3d-worker").spec.replicas = 3),
    ],
    [
      "kustomization missing a file",
      /is not listed in resources/,
      (m) => k(m, "Kustomization").resources.pop(),
    ],
    [
      "kustomization listing a missing file",
      /no such file/,
      (m) => k(m, "Kustomization").resources.push("nope.yaml"),
    ],
    [
      "pod running as root",
      /runAsUser 0 is not the image's uid/,
      (m) => (k(m, "Deployment", "portrait3d-worker").spec.template.spec.securityContext.runAsUser = 0),
    ],
    [
      "API container port not the EXPOSEd one",
      /is not the Dockerfile's EXPOSE|no containerPort 8080/,
      (m) => {
        api(m).ports[0].containerPort = 8000;
        api(m).env.push({ name: "PORTRAIT3D_PORT", value: "8000" });
      },
    ],
    ["unknown flag", /unknown flag --no-such-flag/, (m) => worker(m).args.push("--no-such-flag", "1")],
    [
      "unknown environment variable",
      /PORTRAIT3D_NO_SUCH is not a setting/,
      (m) => api(m).env.push({ name: "PORTRAIT3D_NO_SUCH", value: "1" }),
    ],
    [
      "data volume elsewhere",
      /no pod volume mounted on the image's VOLUME/,
      (m) => (worker(m).volumeMounts[0].mountPath = "/data"),
    ],
    [
      "grace period shorter than the shutdown grace",
      /terminationGracePeriodSeconds 30 is under/,
      (m) => (k(m, "Deployment", "portrait3d-worker").spec.template.spec.terminationGracePeriodSeconds = 30),
    ],
    [
      "worker memory under a job's peak",
      /memory request 256Mi is under/,
      (m) => (worker(m).resources.requests.memory = "256Mi"),
    ],
    [
      "worker jobs left to the host's core count",
      /jobs at a time/,
      (m) => worker(m).env.splice(worker(m).env.indexOf(env(worker(m), "PORTRAIT3D_WORKERS")), 1),
    ],
    ["API replica running jobs", /must run no jobs/, (m) => (api(m).args = ["serve"])],
    [
      "secretKeyRef to a missing key",
      /secretKeyRef portrait3d-store\/nope/,
      (m) => (env(api(m), "PORTRAIT3D_STORE").valueFrom.secretKeyRef.key = "nope"),
    ],
    [
      "store URL as a plain value",
      /must come from a Secret/,
      (m) => {
        const e = env(worker(m), "PORTRAIT3D_STORE");
        delete e.valueFrom;
        e.value = "postgresql://u:p@h/d";
      },
    ],
    [
      "store URL on the wrong port",
      /port 5433 is not a port of Service/,
      (m) =>
        (k(m, "Secret").stringData["store-url"] = k(m, "Secret").stringData["store-url"].replace(
          ":5432/",
          ":5433/",
        )),
    ],
    [
      "store URL with another password",
      /password is not the one PostgreSQL/,
      (m) => (k(m, "Secret").stringData["postgres-password"] = "not-a-real-other-one"),
    ],
    [
      "Secret with a real-looking password",
      /clearly-example values/,
      (m) => {
        const s = k(m, "Secret").stringData;
        s["store-url"] = s["store-url"].replace(s["postgres-password"], "hunter2hunter2");
        s["postgres-password"] = "hunter2hunter2";
      },
    ],
    [
      "Deployment with an old apiVersion",
      /needs apiVersion apps\/v1/,
      (m) => (k(m, "Deployment", "portrait3d-api").apiVersion = "extensions/v1beta1"),
    ],
    [
      "misspelt kind",
      /unexpected kind Deploymnet/,
      (m) => (k(m, "Deployment", "portrait3d-api").kind = "Deploymnet"),
    ],
    [
      "document without metadata.name",
      /metadata\.name missing/,
      (m) => delete k(m, "Service", "portrait3d-api").metadata.name,
    ],
    // The Kubernetes schemas: wrong types and shapes the API server would refuse, several of
    // which no check above looks at.
    [
      "replicas as a string",
      /Kubernetes schema: .*\/spec\/replicas must be integer/,
      (m) => (k(m, "Deployment", "portrait3d-api").spec.replicas = "2"),
    ],
    [
      "containerPort as a string",
      /Kubernetes schema: .*\/containers\/0\/ports\/0\/containerPort must be integer/,
      (m) => (worker(m).ports[0].containerPort = "8081"),
    ],
    [
      "container without a name",
      /Kubernetes schema: .*\/containers\/0 must have required property name/,
      (m) => delete api(m).name,
    ],
    [
      "memory limit that is no quantity",
      /Kubernetes schema: .*\/limits\/memory must match format "quantity"/,
      (m) => (k(m, "StatefulSet").spec.template.spec.containers[0].resources.limits.memory = "1 GB"),
    ],
    [
      "Secret value that is no string",
      /Kubernetes schema: .*\/stringData\/postgres-password must be string/,
      (m) => (k(m, "Secret").stringData["postgres-password"] = 12345),
    ],
    [
      "accessModes as a string",
      /Kubernetes schema: .*\/spec\/volumeClaimTemplates\/0\/spec\/accessModes must be array/,
      (m) => (k(m, "StatefulSet").spec.volumeClaimTemplates[0].spec.accessModes = "ReadWriteOnce"),
    ],
    [
      "probe without a port",
      /Kubernetes schema: .*\/readinessProbe\/httpGet must have required property port/,
      (m) => delete worker(m).readinessProbe.httpGet.port,
    ],
    [
      "Service port without its number",
      /Kubernetes schema: .*\/spec\/ports\/0 must have required property port/,
      (m) => delete k(m, "Service", "portrait3d-postgres").spec.ports[0].port,
    ],
    [
      "worker health port not where its probes are",
      /listens on 9000/,
      (m) => (env(worker(m), "PORTRAIT3D_HEALTH_PORT").value = "9000"),
    ],
    [
      "worker health host on loopback",
      /health-host must be 0\.0\.0\.0/,
      (m) => (env(worker(m), "PORTRAIT3D_HEALTH_HOST").value = "127.0.0.1"),
    ],
    [
      "image other than portrait3d:latest",
      /neither portrait3d:latest/,
      (m) => (worker(m).image = "portrait3d-dev:1"),
    ],
    [
      "command overriding the entrypoint",
      /command overrides the image's ENTRYPOINT/,
      (m) => (api(m).command = ["/bin/sh"]),
    ],
    [
      "PodDisruptionBudget blocking every eviction",
      /no pod could ever be evicted/,
      (m) => (k(m, "PodDisruptionBudget").spec.minAvailable = 2),
    ],
    [
      "StatefulSet with an unknown serviceName",
      /serviceName pg is no Service/,
      (m) => (k(m, "StatefulSet").spec.serviceName = "pg"),
    ],
    [
      "PostgreSQL without its data volume",
      /no volume on \/var\/lib\/postgresql\/data/,
      (m) => (k(m, "StatefulSet").spec.template.spec.containers[0].volumeMounts[0].mountPath = "/tmp"),
    ],
    [
      "compose: API port not EXPOSEd",
      /publishes no port 8080/,
      (m) => (svc(m).api.ports = ["127.0.0.1:8080:9090"]),
    ],
    [
      "compose: API before PostgreSQL is healthy",
      /condition service_healthy/,
      (m) => (svc(m).api.depends_on = ["postgres"]),
    ],
    ["compose: one worker", /needs 2 worker processes/, (m) => (svc(m).worker.deploy.replicas = 1)],
    ["compose: PostgreSQL without pg_isready", /pg_isready/, (m) => delete svc(m).postgres.healthcheck],
    [
      "compose: password written in the file",
      /must come from a variable/,
      (m) => (svc(m).postgres.environment.POSTGRES_PASSWORD = "secret"),
    ],
    [
      "compose: real-looking default password",
      /clearly not real/,
      (m) => (svc(m).postgres.environment.POSTGRES_PASSWORD = "${PORTRAIT3D_DB_PASSWORD:-hunter2}"),
    ],
    [
      "compose: store password from another variable",
      /store URL's password/,
      (m) =>
        (svc(m).worker.environment.PORTRAIT3D_STORE =
          "postgresql://portrait3d:${OTHER:-x}@postgres:5432/portrait3d"),
    ],
    [
      "compose: store on another host",
      /is not the postgres service's port/,
      (m) =>
        (svc(m).api.environment.PORTRAIT3D_STORE = svc(m).api.environment.PORTRAIT3D_STORE.replace(
          "@postgres:",
          "@db:",
        )),
    ],
    [
      "compose: worker healthcheck on the API port",
      /healthcheck must probe/,
      (m) => (svc(m).worker.healthcheck.test = svc(m).api.healthcheck.test),
    ],
    [
      "compose: entrypoint override",
      /entrypoint overrides/,
      (m) => (svc(m).worker.entrypoint = ["/bin/bash"]),
    ],
    [
      "compose: unknown worker flag",
      /unknown flag --turbo/,
      (m) => svc(m).worker.command.push("--turbo", "1"),
    ],
    ["compose: unknown command", /'wrker' is not a command/, (m) => (svc(m).worker.command = ["wrker"])],
    ["compose: undeclared volume", /not a named volume/, (m) => delete m.compose.volumes.pgdata],
    [
      "compose: worker stopped before its grace",
      /stop_grace_period 10s leaves under/,
      (m) => (svc(m).worker.stop_grace_period = "10s"),
    ],
    [
      "compose: worker memory under a job's peak",
      /memory reservation 512M is under/,
      (m) => (svc(m).worker.deploy.resources.reservations.memory = "512M"),
    ],
    [
      "compose: build from another Dockerfile",
      /does not use the project's Dockerfile/,
      (m) => (svc(m).api.build.dockerfile = "Dockerfile.dev"),
    ],
    [
      "compose: service of an unknown image",
      /neither portrait3d:latest nor postgres:15/,
      (m) => (svc(m).redis = { image: "redis:7" }),
    ],
    [
      "Dockerfile EXPOSEs another port",
      /EXPOSE/,
      (m) =>
        (m.dockerfile = m.dockerfile
          .replace(/^EXPOSE 8080$/m, "EXPOSE 9090")
          .replace("PORTRAIT3D_PORT=8080", "PORTRAIT3D_PORT=9090")),
    ],
    [
      "Dockerfile user with another uid",
      /is not the image's uid 10002/,
      (m) => (m.dockerfile = m.dockerfile.replace("--uid 10001", "--uid 10002")),
    ],
    [
      "Dockerfile USER in the build stage only",
      /no USER/,
      (m) =>
        (m.dockerfile = m.dockerfile
          .replace(/^USER portrait3d\n/m, "")
          .replace(/^(FROM \S+ AS \S+\n)/m, "$1USER portrait3d\n")),
    ],
    [
      "Dockerfile volume elsewhere",
      /VOLUME/,
      (m) => (m.dockerfile = m.dockerfile.replaceAll("/var/lib/portrait3d/data", "/srv/portrait3d")),
    ],
    [
      "Dockerfile with a longer shutdown grace",
      /terminationGracePeriodSeconds 20 is under/,
      (m) =>
        (m.dockerfile = m.dockerfile.replace(
          "PORTRAIT3D_SHUTDOWN_GRACE=8s",
          "PORTRAIT3D_SHUTDOWN_GRACE=30s",
        )),
    ],
    [
      "sources without the health-port flag",
      /unknown flag --health-port|PORTRAIT3D_HEALTH_PORT is not a setting/,
      (m) => {
        for (const f in m.sources)
          m.sources[f] = m.sources[f]
            .replaceAll('"health-port"', '"health-prt"')
            .replaceAll('"PORTRAIT3D_HEALTH_PORT"', '"PORTRAIT3D_HEALTH_PRT"');
      },
    ],
    [
      "sources without the store setting",
      /PORTRAIT3D_STORE is not a setting/,
      (m) =>
        (m.sources["server/config.cc"] = m.sources["server/config.cc"].replaceAll(
          '"PORTRAIT3D_STORE"',
          '"PORTRAIT3D_STOR"',
        )),
    ],
    [
      "sources without the worker command",
      /'worker' is not a command/,
      (m) => {
        for (const f in m.sources)
          m.sources[f] = m.sources[f].replaceAll('P3D_COMMAND("worker"', 'P3D_COMMAND("wrk"');
      },
    ],
    [
      "README with a larger default-preset peak",
      /is under 1 job\(s\) at the default preset's peak \(1100 MiB/,
      (m) => (m.readme = m.readme.replace(/^(\|\s*`default`\s*\|.*\|\s*)[\d.]+ MiB(\s*\|)$/m, "$11100 MiB$2")),
    ],
  ];
  // Where the table gives each setting its commands, a setting of the other command is refused.
  if (/SettingScope::k/.test(model.sources["server/config.cc"])) {
    mutations.push(
      [
        "worker given an API-only flag",
        /unknown flag --port for worker/,
        (m) => worker(m).args.push("--port", "8080"),
      ],
      [
        "API given a worker-only setting",
        /PORTRAIT3D_HEALTH_PORT is not a setting of portrait3d serve/,
        (m) => api(m).env.push({ name: "PORTRAIT3D_HEALTH_PORT", value: "8081" }),
      ],
    );
  }
  let rejected = 0;
  for (const [name, expect, mutate] of mutations) {
    const m = structuredClone(base);
    try {
      mutate(m);
    } catch (e) {
      problems.push(
        `self-check: could not apply '${name}' (${e.message}): the files changed shape; update the self-check`,
      );
      continue;
    }
    const added = checkAll(m).filter((f) => !baseline.has(f));
    if (added.some((f) => expect.test(f))) rejected++;
    else
      problems.push(
        `self-check: '${name}' was not rejected (new failures: ${added.length ? added.join(" | ") : "none"})`,
      );
  }
  // Files that are not YAML.
  const broken = [];
  parseInputs(
    {
      ...readInputs(),
      texts: {
        "deploy/compose.yaml": "services: [1, 2",
        "deploy/k8s/a.yaml": "kind: Service\n  bad: indent",
      },
    },
    (f) => broken.push(f),
  );
  if (broken.filter((f) => /YAML/.test(f)).length >= 2) rejected++;
  else problems.push(`self-check: broken YAML was not rejected (${broken})`);
  return { problems, rejected, total: mutations.length + 1 };
}

// ---------------------------------------------------------------------------------------------

const failures = [];
const model = parseInputs(readInputs(), (f) => failures.push(f));
const coreObjects = model.k8s.filter(({ doc }) => isObject(doc) && !CUSTOM_KINDS.has(doc.kind));
await loadSchemas(
  new Set([
    ...Object.entries(KINDS)
      .filter(([kind]) => !CUSTOM_KINDS.has(kind))
      .map(([, v]) => v),
    ...coreObjects.map(({ doc }) => doc.apiVersion),
  ]),
);
failures.push(...checkAll(model));
for (const f of failures) console.error("FAIL " + f);
const self = selfCheck(model);
for (const p of self.problems) console.error("FAIL " + p);
console.log(
  `deploy manifests: ${model.k8s.length} Kubernetes documents in ${model.k8sFiles.length} files and deploy/compose.yaml, ` +
    `${coreObjects.length} of them core objects checked against the Kubernetes schemas (kubernetes-models ${k8sModels.version}); ` +
    `${failures.length} failure(s); self-check rejected ${self.rejected} of ${self.total} broken copies`,
);
process.exit(failures.length || self.problems.length ? 1 : 0);
