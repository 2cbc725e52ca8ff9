// Loads a TF.js graph or layers model (model.json + weight shards) from disk into
// @tensorflow/tfjs with its pure-JS CPU backend: no tfjs-node, no fetch. Shared by tfjs_parity.mjs and tfjs_bench.mjs.
import fs from 'node:fs';
import path from 'node:path';
import * as tf from '@tensorflow/tfjs';

export { tf };

// The model.json and its weights as a tfjs IO handler.
function handlerFromDisk(modelJson) {
  const json = JSON.parse(fs.readFileSync(modelJson, 'utf8'));
  const dir = path.dirname(modelJson);
  const weightSpecs = [];
  const buffers = [];
  for (const group of json.weightsManifest) {
    weightSpecs.push(...group.weights);
    for (const p of group.paths) buffers.push(fs.readFileSync(path.join(dir, p)));
  }
  const all = Buffer.concat(buffers);
  const weightData = all.buffer.slice(all.byteOffset, all.byteOffset + all.byteLength);
  return tf.io.fromMemory({
    modelTopology: json.modelTopology,
    format: json.format,
    generatedBy: json.generatedBy,
    convertedBy: json.convertedBy,
    signature: json.signature,
    weightSpecs,
    weightData,
  });
}

export async function loadGraphModelFromDisk(modelJson) {
  await tf.setBackend('cpu');
  return tf.loadGraphModel(handlerFromDisk(modelJson));
}

// A Keras layers model (tf.loadLayersModel) whose outputs are the named layers' outputs.
export async function loadLayersFromDisk(modelJson, layerNames) {
  await tf.setBackend('cpu');
  const model = await tf.loadLayersModel(handlerFromDisk(modelJson));
  return tf.model({ inputs: model.inputs, outputs: layerNames.map((n) => model.getLayer(n).output) });
}

// A float32 tensor from a raw little-endian file written by the C++ side.
export function readRawTensor(file, shape) {
  const buf = fs.readFileSync(file);
  const data = new Float32Array(buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength));
  return tf.tensor(data, shape, 'float32');
}
