// Converts one Keras layers model that nsfwjs ships as UMD JavaScript modules (model.min.js
// exporting {modelTopology, weightsManifest}, group1-shardNofM.min.js each exporting a base64
// string of weight bytes) into the plain TensorFlow.js layers format: model.json, whose manifest
// names one weights.bin, and weights.bin itself (the shards' bytes, unchanged, in order). Both
// our runtime (pipeline/tfjs/layers_model.h) and @tensorflow/tfjs read these files. Run by
// deploy/install_assets.sh, once per output file.
// Usage: node convert_keras_model.mjs MODEL_DIR OUT  (OUT ends in .json or .bin, maybe + .tmp)
import { readFileSync, writeFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import path from 'node:path';

const [, , modelDir, outPath] = process.argv;
if (!modelDir || !outPath) {
  console.error('usage: convert_keras_model.mjs MODEL_DIR OUT.json|OUT.bin');
  process.exit(2);
}
const require = createRequire(import.meta.url);
const load = (file) => {
  const m = require(path.resolve(modelDir, file));
  return m && m.default !== undefined ? m.default : m;
};

const model = load('model.min.js');
if (!model.modelTopology || !Array.isArray(model.weightsManifest)) {
  throw new Error(`${modelDir}/model.min.js does not export {modelTopology, weightsManifest}`);
}
const weights = model.weightsManifest.flatMap((group) => group.weights);
const kind = outPath.replace(/\.tmp$/, '').split('.').pop();

if (kind === 'json') {
  const out = {
    format: 'layers-model',
    generatedBy: `keras ${model.modelTopology.keras_version}`,
    convertedBy: 'portrait3d deploy/convert_keras_model.mjs',
    modelTopology: model.modelTopology,
    weightsManifest: [{ paths: ['weights.bin'], weights }],
  };
  writeFileSync(outPath, JSON.stringify(out));
} else if (kind === 'bin') {
  const bytesPer = { uint8: 1, uint16: 2, float16: 2 };
  let expected = 0;
  for (const w of weights) {
    const count = w.shape.reduce((a, b) => a * b, 1);
    expected += count * (w.quantization ? bytesPer[w.quantization.dtype] : 4);
  }
  const parts = [];
  for (const group of model.weightsManifest) {
    for (const p of group.paths) parts.push(Buffer.from(load(`${p}.min.js`), 'base64'));
  }
  const data = Buffer.concat(parts);
  if (data.length !== expected) {
    throw new Error(`${modelDir}: shards hold ${data.length} bytes, the manifest needs ${expected}`);
  }
  writeFileSync(outPath, data);
} else {
  throw new Error(`output ${outPath}: expected a .json or .bin name`);
}
