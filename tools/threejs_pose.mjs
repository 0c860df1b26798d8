// Posed vertices of a glTF file as three.js plays it, under Node (npm `three`):
// GLTFLoader, one AnimationMixer action per clip (LoopRepeat), AnimationMixer.setTime,
// then Mesh.getVertexPosition (morph targets, then SkinnedMesh.applyBoneTransform) and
// the mesh's matrixWorld: world-space positions.
//
//   NODE_PATH=DIR/node_modules node tools/threejs_pose.mjs FILE OUT.json [SAMPLES] [LOOPS]
//
// SAMPLES times a loop (default 16) over LOOPS loops (default 3), at (i + 0.37) / SAMPLES
// of the clip's duration so no time falls on a wrap. Writes JSON: per clip its name,
// duration, times, and per mesh node and primitive (glTF indices, from the parser's
// associations) the positions as base64 float32. Images are dropped before parsing (no
// decoder under Node; positions do not need them).
import { createRequire } from "module";
import fs from "fs";
import path from "path";

// three's FileLoader reports progress with the browser's ProgressEvent
globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) { super(type); Object.assign(this, init); }
};
const require = createRequire(path.join(process.cwd(), "x.js"));
const main = require.resolve("three");  // .../node_modules/three/build/three.cjs
const threePath = main.slice(0, main.lastIndexOf(path.sep + "build" + path.sep));
const THREE = await import(path.join(threePath, "build/three.module.js"));
const { GLTFLoader } = await import(path.join(threePath, "examples/jsm/loaders/GLTFLoader.js"));

const [file, out, samplesArg, loopsArg] = process.argv.slice(2);
const samples = Number(samplesArg || 16);
const loops = Number(loopsArg || 3);
let raw = fs.readFileSync(file);
let json, bin = null;
if (raw.readUInt32LE(0) === 0x46546c67) {
  const jlen = raw.readUInt32LE(12);
  json = JSON.parse(raw.subarray(20, 20 + jlen).toString("utf8"));
  const at = 20 + jlen;
  if (at + 8 <= raw.length) bin = raw.subarray(at + 8, at + 8 + raw.readUInt32LE(at));
} else {
  json = JSON.parse(raw.toString("utf8"));
}
// buffers as data URIs (Node's fetch reads those), images dropped
for (const b of json.buffers || []) {
  let data;
  if (b.uri === undefined) data = bin;
  else if (b.uri.startsWith("data:")) continue;
  else data = fs.readFileSync(path.join(path.dirname(file), decodeURIComponent(b.uri)));
  b.uri = "data:application/octet-stream;base64," + Buffer.from(data).toString("base64");
}
delete json.images; delete json.textures; delete json.samplers;
for (const m of json.materials || []) {
  for (const k of ["normalTexture", "occlusionTexture", "emissiveTexture"]) delete m[k];
  if (m.pbrMetallicRoughness) {
    delete m.pbrMetallicRoughness.baseColorTexture;
    delete m.pbrMetallicRoughness.metallicRoughnessTexture;
  }
  delete m.extensions;
}
const gltf = await new Promise((resolve, reject) =>
  new GLTFLoader().parse(JSON.stringify(json), "", resolve, reject));

const meshes = [];
gltf.scene.traverse((o) => {
  if (o.isMesh) {
    const a = gltf.parser.associations.get(o) || {};
    // a mesh of several primitives is a group of meshes: the group is the node
    const node = a.nodes ?? (gltf.parser.associations.get(o.parent) || {}).nodes;
    meshes.push({ object: o, node, mesh: a.meshes, primitive: a.primitives ?? 0 });
  }
});
function posed() {
  gltf.scene.updateMatrixWorld(true);
  const res = [];
  const v = new THREE.Vector3();
  for (const m of meshes) {
    const o = m.object;
    if (o.isSkinnedMesh) o.skeleton.update();
    const n = o.geometry.attributes.position.count;
    const arr = new Float32Array(n * 3);
    for (let i = 0; i < n; i++) {
      o.getVertexPosition(i, v);
      v.applyMatrix4(o.matrixWorld);
      arr[3 * i] = v.x; arr[3 * i + 1] = v.y; arr[3 * i + 2] = v.z;
    }
    res.push(Buffer.from(arr.buffer).toString("base64"));
  }
  return res;
}
const clips = [];
const mixer = new THREE.AnimationMixer(gltf.scene);
// each clip alone; then, where there are several, all of them playing together (as
// gpuskin plays unnamed animations of disjoint joints: one motion split per node)
const runs = gltf.animations.map((c) => [c]);
if (runs.length > 1) runs.push(gltf.animations);
if (!runs.length) runs.push([]);
for (const run of runs) {
  mixer.stopAllAction();
  mixer.uncacheRoot(gltf.scene);
  mixer.setTime(0);
  const duration = Math.max(0, ...run.map((c) => c.duration));
  let times = [0];
  for (const clip of run) {
    const action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopRepeat, Infinity);
    action.play();
  }
  if (run.length) {
    times = [];
    for (let i = 0; i < samples * loops; i++) times.push((i + 0.37) * duration / samples);
  }
  const frames = [];
  for (const t of times) {
    if (run.length) mixer.setTime(t);
    frames.push(posed());
  }
  const named = run.length === 1 &&
    Boolean((json.animations || [])[gltf.animations.indexOf(run[0])]?.name);
  clips.push({ name: run.length === 1 ? run[0].name : (run.length ? "*" : ""), named,
               durations: run.map((c) => c.duration), times, frames });
}
fs.writeFileSync(out, JSON.stringify({
  file: path.basename(file), three: THREE.REVISION,
  meshes: meshes.map((m) => ({ node: m.node, mesh: m.mesh, primitive: m.primitive,
                               count: m.object.geometry.attributes.position.count })),
  clips }));
