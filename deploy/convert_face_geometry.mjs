// Extracts MediaPipe's canonical face model (the 468-point frontal, upright head its
// face-geometry module fits poses against) and its Procrustes landmark weights from the packed
// assets of @mediapipe/face_mesh, into a plain JSON file that the C++ pipeline reads. Run by
// deploy/install_assets.sh.
// Usage: node convert_face_geometry.mjs PACKAGE_DIR OUT_JSON
//
// The packed assets are one file with byte ranges listed in the loader script; the metadata is
// a GeometryPipelineMetadata protobuf (mediapipe/modules/face_geometry/protos):
//   canonical_mesh = 1 (Mesh3d: vertex_type = 1, primitive_type = 2, vertex_buffer = 3 as
//   x, y, z, u, v floats, index_buffer = 4), procrustes_landmark_basis = 2 (landmark_id = 1,
//   weight = 2).
import { readFileSync, writeFileSync } from 'node:fs';

const [, , packageDir, outputPath] = process.argv;
if (!packageDir || !outputPath) {
  console.error('usage: convert_face_geometry.mjs PACKAGE_DIR OUT_JSON');
  process.exit(2);
}
const loader = readFileSync(`${packageDir}/face_mesh_solution_packed_assets_loader.js`, 'utf8');
const entry = loader.match(
  /"filename":\s*"[^"]*\/geometry_pipeline_metadata_landmarks\.binarypb",\s*"start":\s*(\d+),\s*"end":\s*(\d+)/);
if (!entry) throw new Error('geometry metadata not listed in the packed assets');
const packed = readFileSync(`${packageDir}/face_mesh_solution_packed_assets.data`);
const metadata = packed.subarray(Number(entry[1]), Number(entry[2]));

// Decodes one protobuf message into [field, value] pairs (varints, 32-bit floats, and
// length-delimited bytes; packed repeated floats are expanded).
function decode(bytes) {
  const out = [];
  let at = 0;
  const varint = () => {
    let value = 0;
    for (let shift = 0; ; shift += 7) {
      const b = bytes[at++];
      value += (b & 0x7f) * 2 ** shift;
      if (!(b & 0x80)) return value;
    }
  };
  while (at < bytes.length) {
    const key = varint();
    const field = Math.floor(key / 8);
    switch (key & 7) {
      case 0: out.push([field, varint()]); break;
      case 5: out.push([field, bytes.readFloatLE(at)]); at += 4; break;
      case 2: {
        const length = varint();
        out.push([field, bytes.subarray(at, at + length)]);
        at += length;
        break;
      }
      default: throw new Error(`unsupported protobuf wire type ${key & 7}`);
    }
  }
  return out;
}
const floats = (v) => (typeof v === 'number' ? [v]
  : Array.from({ length: v.length / 4 }, (_, i) => v.readFloatLE(4 * i)));

const top = decode(metadata);
const mesh = decode(top.find(([f]) => f === 1)[1]);
const buffer = mesh.filter(([f]) => f === 3).flatMap(([, v]) => floats(v));
if (buffer.length !== 468 * 5) throw new Error(`expected 468 vertices, got ${buffer.length / 5}`);
// MediaPipe's frame is x right, y up, z towards the viewer (centimetres); the pipeline's is
// x right, y down, z away from the viewer (pipeline/render/mesh.h).
const vertices = [];
const uv = [];
for (let i = 0; i < 468; i++) {
  const [x, y, z, u, v] = buffer.slice(5 * i, 5 * i + 5);
  vertices.push([x, -y, -z].map((c) => Number(c.toFixed(6))));
  uv.push([u, v].map((c) => Number(c.toFixed(6))));
}
const weights = top.filter(([f]) => f === 2).map(([, v]) => {
  const ref = Object.fromEntries(decode(v));
  return [ref[1] ?? 0, Number((ref[2] ?? 0).toFixed(8))];
});
if (weights.length === 0) throw new Error('no Procrustes landmark weights');
writeFileSync(outputPath, `${JSON.stringify({
  source: '@mediapipe/face_mesh geometry_pipeline_metadata_landmarks.binarypb (Apache-2.0)',
  units: 'centimetres; x right, y down, z away from the viewer',
  vertices,
  uv,
  procrustes_weights: weights,
})}\n`);
