// Parity of our libtorch graph-model runtime against @tensorflow/tfjs (pure JS CPU backend):
// for each model and photo, the C++ tool (tests/pipeline/tfjs/tfjs_parity_tool) writes the input
// tensor and its outputs; this script runs tfjs on the identical input and compares every
// output: max |ours - tfjs| <= 1e-3 * max |tfjs|. Exit 0 = pass, 1 = fail, 77 = skipped.
//
// usage: node tfjs_parity.mjs --tool PATH --photos DIR[,DIR...] --work DIR
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { tf, loadGraphModelFromDisk, loadLayersFromDisk, readRawTensor } from './tfjs_model.mjs';

const args = {};
for (let i = 2; i + 1 < process.argv.length; i += 2) args[process.argv[i].replace(/^--/, '')] = process.argv[i + 1];
for (const k of ['tool', 'photos', 'work']) {
  if (!args[k]) { console.error(`missing --${k}`); process.exit(2); }
}

// Input size and normalisation as @vladmandic/human feeds each model (src/face/*.ts):
// facemesh crop / 255, blazeface x / 127.5 - 1, faceres 0..255.
// The Keras layers models of nsfwjs at their declared input sizes, fed as the texture stage feeds
// them ([-1, 1]), at the layers pipeline/texture/keras_features.cc reads (and mixed3, the deepest
// layer tried).
const models = [
  { name: 'facemesh', size: 192, scale: 1 / 255, offset: 0 },
  { name: 'blazeface', size: 256, scale: 1 / 127.5, offset: -1 },  // human 3.3.6 ships the 256 model
  { name: 'faceres', size: 224, scale: 1, offset: 0 },
  {
    name: 'inception_v3', size: 299, scale: 1 / 127.5, offset: -1,
    layers: ['activation_2', 'activation_3', 'activation_5', 'mixed0', 'mixed2', 'mixed3'],
  },
  {
    name: 'mobilenet_v2', size: 224, scale: 1 / 127.5, offset: -1,
    layers: ['Conv1_relu', 'block_1_expand_relu', 'block_3_expand_relu', 'block_6_expand_relu',
      'block_10_expand_relu'],
  },
];
const maxPerDir = 3;  // keeps the test well under a minute

const photos = [];
for (const dir of args.photos.split(',')) {
  if (!fs.existsSync(dir)) continue;
  const files = fs.readdirSync(dir).filter((f) => /\.(jpe?g|png)$/i.test(f)).sort();
  photos.push(...files.slice(0, maxPerDir).map((f) => path.join(dir, f)));
}
if (photos.length < 3) {
  console.log(`SKIP: need at least 3 photos in ${args.photos} (run deploy/install_test_data.sh)`);
  process.exit(77);
}

let failures = 0;
for (const m of models) {
  const work = path.join(args.work, m.name);
  fs.rmSync(work, { recursive: true, force: true });
  try {
    const spec = m.layers ? `${m.name}@${m.layers.join(',')}` : m.name;
    execFileSync(args.tool, [spec, String(m.size), String(m.scale), String(m.offset), work, ...photos], { stdio: 'inherit' });
  } catch (e) {
    console.log(`${m.name}: FAIL, our runtime exited with status ${e.status}`);
    ++failures;
    continue;
  }
  let model = null;
  for (let p = 0; p < photos.length; ++p) {
    const dir = path.join(work, String(p));
    const manifest = JSON.parse(fs.readFileSync(path.join(dir, 'manifest.json'), 'utf8'));
    const names = manifest.outputs.map((o) => o.name);
    if (!model) model = m.layers ? await loadLayersFromDisk(manifest.model, names) : await loadGraphModelFromDisk(manifest.model);
    const input = readRawTensor(path.join(dir, manifest.input.file), manifest.input.shape);
    let refs = m.layers ? model.predict(input) : model.execute({ [manifest.input.name]: input }, names);
    if (!Array.isArray(refs)) refs = [refs];
    for (let k = 0; k < names.length; ++k) {
      const o = manifest.outputs[k];
      const ref = refs[k];
      const ours = readRawTensor(path.join(dir, o.file), o.shape);
      const sameShape = ref.shape.length === o.shape.length && ref.shape.every((s, i) => s === o.shape[i]);
      const line = `${m.name} ${path.basename(photos[p])} ${o.name} [${o.shape}]`;
      if (!sameShape) {
        console.log(`${line}: FAIL shape, tfjs gives [${ref.shape}]`);
        ++failures;
        continue;
      }
      const maxRef = tf.max(tf.abs(ref)).dataSync()[0];
      const maxDiff = tf.max(tf.abs(tf.sub(ours, ref))).dataSync()[0];
      const ok = Number.isFinite(maxDiff) && maxDiff <= 1e-3 * maxRef;
      console.log(`${line}: max|ref| ${maxRef.toPrecision(4)} max|diff| ${maxDiff.toExponential(2)} ratio ${(maxDiff / maxRef).toExponential(2)} ${ok ? 'ok' : 'FAIL'}`);
      if (!ok) ++failures;
      ours.dispose();
      ref.dispose();
    }
    input.dispose();
  }
  model.dispose();
}
console.log(failures ? `${failures} output(s) differ` : 'all outputs match');
process.exit(failures ? 1 : 0);
