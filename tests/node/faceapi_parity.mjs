// Parity of our libtorch port of face-api's FaceRecognitionNet (pipeline/scoring/recognition_net)
// against face-api's own implementation on @tensorflow/tfjs (pure JS CPU backend): the C++ tool
// writes each photo's 150 x 150 input and our descriptor; face-api describes the identical input.
// Pass: max |ours - face-api| <= 1e-3 * max |face-api| and cosine >= 0.9999 for every photo.
// Exit 0 = pass, 1 = fail, 77 = skipped.
//
// usage: node faceapi_parity.mjs --tool PATH --model MANIFEST.json --photos DIR --work DIR
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';
import { execFileSync } from 'node:child_process';

const require = createRequire(import.meta.url);
// The CommonJS build loads in plain Node; the tfjs it brings runs on its CPU backend.
const faceapi = require('@vladmandic/face-api/dist/face-api.node-wasm.js');
const tf = faceapi.tf;

const args = {};
for (let i = 2; i + 1 < process.argv.length; i += 2) args[process.argv[i].replace(/^--/, '')] = process.argv[i + 1];
for (const k of ['tool', 'model', 'photos', 'work']) {
  if (!args[k]) { console.error(`missing --${k}`); process.exit(2); }
}
if (!fs.existsSync(args.photos)) {
  console.log(`SKIP: no photos in ${args.photos} (run deploy/install_test_data.sh)`);
  process.exit(77);
}
const photos = fs.readdirSync(args.photos).filter((f) => /\.(jpe?g|png)$/i.test(f)).sort()
  .map((f) => path.join(args.photos, f));
if (photos.length < 2) {
  console.log(`SKIP: need at least 2 photos in ${args.photos}`);
  process.exit(77);
}
fs.rmSync(args.work, { recursive: true, force: true });
execFileSync(args.tool, [args.work, ...photos], { stdio: 'inherit' });

await tf.setBackend('cpu');
const manifest = JSON.parse(fs.readFileSync(args.model, 'utf8'));
const weights = {};
for (const group of manifest) {
  const bytes = Buffer.concat(group.paths.map((p) => fs.readFileSync(path.join(path.dirname(args.model), p))));
  Object.assign(weights, tf.io.decodeWeights(new Uint8Array(bytes).buffer, group.weights));
}
const net = new faceapi.FaceRecognitionNet();
net.loadFromWeightMap(weights);

const floats = (file) => { const b = fs.readFileSync(file); return new Float32Array(b.buffer, b.byteOffset, b.length / 4); };
let failures = 0;
for (let k = 0; k < photos.length; ++k) {
  const input = tf.tensor3d(floats(path.join(args.work, `${k}.input`)), [150, 150, 3]);
  const ref = await net.computeFaceDescriptor(input);
  const ours = floats(path.join(args.work, `${k}.ours`));
  let maxDiff = 0, maxRef = 0, dot = 0, na = 0, nb = 0;
  for (let i = 0; i < ref.length; ++i) {
    maxDiff = Math.max(maxDiff, Math.abs(ours[i] - ref[i]));
    maxRef = Math.max(maxRef, Math.abs(ref[i]));
    dot += ours[i] * ref[i]; na += ours[i] * ours[i]; nb += ref[i] * ref[i];
  }
  const cos = dot / Math.sqrt(na * nb);
  const ok = ours.length === ref.length && maxDiff <= 1e-3 * maxRef && cos >= 0.9999;
  console.log(`${path.basename(photos[k])}: ${ok ? 'ok' : 'FAIL'} max diff ${maxDiff.toExponential(2)} of ${maxRef.toFixed(3)}, cosine ${cos.toFixed(6)}`);
  if (!ok) ++failures;
  input.dispose();
}
process.exit(failures ? 1 : 0);
