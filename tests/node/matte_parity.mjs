// Parity of the person matte (pipeline/matting/person_matte.h: Robust Video Matting's rvm.json in
// our libtorch graph runtime) against @tensorflow/tfjs (pure JS CPU backend): the C++ tool
// (tests/pipeline/matting/matte_parity_tool) writes each photo's network input, our matte and
// how it ran; tfjs runs the same graph on the identical input, downsample ratio and empty
// recurrent state. Pass: max |ours - tfjs| <= 1e-3 for every photo (the matte is in [0, 1]).
// Exit 0 = pass, 1 = fail, 77 = skipped.
//
// usage: node matte_parity.mjs --tool PATH --model rvm.json --photos DIR[,DIR...] --work DIR
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { tf, loadGraphModelFromDisk, readRawTensor } from './tfjs_model.mjs';

const args = {};
for (let i = 2; i + 1 < process.argv.length; i += 2) args[process.argv[i].replace(/^--/, '')] = process.argv[i + 1];
for (const k of ['tool', 'model', 'photos', 'work']) {
  if (!args[k]) { console.error(`missing --${k}`); process.exit(2); }
}
if (!fs.existsSync(args.model)) {
  console.log(`SKIP: no model at ${args.model} (run deploy/install_assets.sh)`);
  process.exit(77);
}
const maxPerDir = 2;  // tfjs takes seconds per photo: keeps the test around a minute
const photos = [];
for (const dir of args.photos.split(',')) {
  if (!fs.existsSync(dir)) continue;
  const files = fs.readdirSync(dir).filter((f) => /\.(jpe?g|png)$/i.test(f)).sort();
  photos.push(...files.slice(0, maxPerDir).map((f) => path.join(dir, f)));
}
if (photos.length < 2) {
  console.log(`SKIP: need at least 2 photos in ${args.photos} (run deploy/install_test_data.sh)`);
  process.exit(77);
}
fs.rmSync(args.work, { recursive: true, force: true });
execFileSync(args.tool, [args.work, ...photos], { stdio: 'inherit' });

const model = await loadGraphModelFromDisk(args.model);
let failures = 0;
for (let k = 0; k < photos.length; ++k) {
  const run = JSON.parse(fs.readFileSync(path.join(args.work, `${k}.json`), 'utf8'));
  const src = readRawTensor(path.join(args.work, `${k}.input`), [1, run.height, run.width, 3]);
  const ours = readRawTensor(path.join(args.work, `${k}.ours`), [1, run.height, run.width, 1]);
  const feed = { src, downsample_ratio: tf.scalar(run.downsample_ratio) };
  for (const state of ['r1i', 'r2i', 'r3i', 'r4i']) feed[state] = tf.scalar(0);
  const t0 = Date.now();
  const ref = await model.executeAsync(feed, 'pha');  // the graph has tf.cond: async only
  const tfjsMs = Date.now() - t0;
  const diff = tf.abs(tf.sub(ours, ref));
  const maxDiff = tf.max(diff).dataSync()[0];
  const meanDiff = tf.mean(diff).dataSync()[0];
  const ok = ref.shape.every((s, i) => s === ours.shape[i]) && Number.isFinite(maxDiff) && maxDiff <= 1e-3;
  console.log(`${path.basename(photos[k])} ${run.width}x${run.height} ratio ${run.downsample_ratio.toFixed(3)}: ` +
    `max|diff| ${maxDiff.toExponential(2)} mean ${meanDiff.toExponential(2)} ${ok ? 'ok' : 'FAIL'} ` +
    `(ours ${run.ms.toFixed(0)} ms${k === 0 ? ' with the model load' : ''}, tfjs ${tfjsMs} ms)`);
  if (!ok) ++failures;
  tf.dispose([ours, ref, diff, ...Object.values(feed)]);
}
process.exit(failures ? 1 : 0);
