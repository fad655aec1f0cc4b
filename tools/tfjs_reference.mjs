// Reference outputs of a TFJS graph model, run by TensorFlow.js itself (the model's own runtime,
// pure-JS CPU backend): for every DIR/NAME.in.f32 (raw little-endian f32, the model's input shape)
// writes DIR/NAME.out.f32 (its first output, raw f32). Used by tools/convert_segmentation.sh to
// check the TorchScript conversion of examples/tfjs_to_torchscript.rs.
//
//   node tools/tfjs_reference.mjs MODEL.json DIR      (with @tensorflow/tfjs installed, NODE_PATH)
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';

const require = createRequire(path.join(process.cwd(), 'noop.js'));
const tf = require('@tensorflow/tfjs');

const [modelJson, dir] = process.argv.slice(2);
if (!modelJson || !dir) {
  console.error('usage: node tfjs_reference.mjs MODEL.json DIR');
  process.exit(2);
}
const json = JSON.parse(fs.readFileSync(modelJson, 'utf8'));
const specs = [];
const buffers = [];
for (const group of json.weightsManifest) {
  specs.push(...group.weights);
  for (const p of group.paths) buffers.push(fs.readFileSync(path.join(path.dirname(modelJson), p)));
}
const all = Buffer.concat(buffers);
const weightData = all.buffer.slice(all.byteOffset, all.byteOffset + all.byteLength);
await tf.setBackend('cpu');
const model = await tf.loadGraphModel(tf.io.fromMemory({
  modelTopology: json.modelTopology, weightSpecs: specs, weightData,
  format: json.format, generatedBy: json.generatedBy, convertedBy: json.convertedBy,
  signature: json.signature,
}));
const input = Object.values(json.signature.inputs)[0];
const shape = input.tensorShape.dim.map((d) => Number(d.size));
const outputName = Object.keys(json.signature.outputs)[0].split(':')[0];
for (const f of fs.readdirSync(dir).filter((f) => f.endsWith('.in.f32')).sort()) {
  const raw = fs.readFileSync(path.join(dir, f));
  const data = new Float32Array(raw.buffer.slice(raw.byteOffset, raw.byteOffset + raw.byteLength));
  const x = tf.tensor(data, shape, 'float32');
  const y = model.execute(x, outputName);
  const out = Buffer.from((await y.data()).buffer);
  fs.writeFileSync(path.join(dir, f.replace(/\.in\.f32$/, '.out.f32')), out);
  console.log(`${f}: output ${y.shape} written`);
  x.dispose();
  y.dispose();
}
