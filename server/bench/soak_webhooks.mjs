// The webhook check of `server/bench/soak.sh --distributed`: compares what the receiver
// (tests/node/webhook_receiver.mjs, which verified each call's signature with the Standard Webhooks
// library) got with the jobs the soak saw end.
// Usage: node soak_webhooks.mjs RECEIVER_URL EXPECTED DISRUPTIONS [WAIT_S]
//   EXPECTED     lines "JOB_ID STATE" of the jobs seen in a final state
//   DISRUPTIONS  lines of Unix seconds of the kills and restarts
//   WAIT_S       how long to wait for missing calls (retries) before judging (default 0)
// Prints one summary line and a line a problem; exits 1 when there is a problem.
import fs from "node:fs";

const [receiver, expectedFile, disruptionsFile, waitArg] = process.argv.slice(2);
const readLines = (file) =>
  fs.existsSync(file) ? fs.readFileSync(file, "utf8").split("\n").filter(Boolean) : [];
const expected = new Map(readLines(expectedFile).map((l) => l.split(" ")));
const disruptions = readLines(disruptionsFile).map((s) => Number(s) * 1000);
// A call repeated within this long after a kill or restart may be one whose answer the killed
// process never recorded (at-least-once); any other repeat is a duplicate delivery.
const kDisruptionWindowMs = 90000;

function judge(calls) {
  const problems = [];
  const delivered = new Map(); // webhook-id -> receipt times of its 200 answers
  const byJob = new Map(); // job id -> { start, completed: state }
  for (const c of calls) {
    if (!c.verified) problems.push(`call ${c.id} failed verification: ${c.error}`);
    if (c.verified_with_other_secret) problems.push(`call ${c.id} verified with a foreign secret`);
    if (c.status !== 200) continue;
    delivered.set(c.id, [...(delivered.get(c.id) ?? []), c.received_ms]);
    const job = c.body?.id;
    if (!job) continue;
    const seen = byJob.get(job) ?? {};
    if (c.body.state === "running") seen.start = true;
    if (["succeeded", "failed", "canceled"].includes(c.body.state)) seen.completed = c.body.state;
    byJob.set(job, seen);
  }
  let missingCompleted = 0, missingStart = 0, wrongState = 0;
  for (const [job, state] of expected) {
    const seen = byJob.get(job) ?? {};
    if (!seen.completed) missingCompleted++, problems.push(`job ${job} (${state}): no completed call`);
    else if (seen.completed !== state) {
      wrongState++, problems.push(`job ${job}: completed call says ${seen.completed}, the job ${state}`);
    }
    if (state === "succeeded" && !seen.start) missingStart++, problems.push(`job ${job}: no start call`);
  }
  let repeats = 0, nearDisruption = 0;
  for (const [id, times] of delivered) {
    if (times.length < 2) continue;
    repeats += times.length - 1;
    const first = Math.min(...times);
    if (disruptions.some((d) => first >= d - kDisruptionWindowMs && first <= d + kDisruptionWindowMs)) {
      nearDisruption += times.length - 1;
    } else {
      problems.push(`call ${id} delivered ${times.length} times, not near a kill or restart`);
    }
  }
  const summary =
    `${calls.length} calls (${calls.filter((c) => c.verified).length} verified), ` +
    `${expected.size} ended jobs: ${missingCompleted} without their completed call, ` +
    `${missingStart} succeeded without a start call, ${wrongState} with another state; ` +
    `${repeats} repeated deliveries (${nearDisruption} within ${kDisruptionWindowMs / 1000} s ` +
    `of a kill or restart)`;
  return { problems, summary };
}

const deadline = Date.now() + Number(waitArg ?? 0) * 1000;
for (;;) {
  const calls = await (await fetch(`${receiver}/received`)).json();
  const { problems, summary } = judge(calls);
  if (problems.length === 0 || Date.now() >= deadline) {
    console.log(summary);
    for (const p of problems.slice(0, 20)) console.log(`problem: ${p}`);
    process.exit(problems.length === 0 ? 0 : 1);
  }
  await new Promise((r) => setTimeout(r, 2000));
}
