// Posed vertices of an FBX as three.js's FBXLoader plays it: the independent
// reader that tests/test_fbx_reference.py compares gpuskin's FBX loader against.
//
//   npm install --prefix DIR three        (DIR outside the repository)
//   THREE_DIR=DIR/node_modules/three node tools/fbx_threejs.mjs FILE.fbx OUT.json [TIMES]
//
// For every animation clip, at TIMES (default 7) times spread over the clip's keys
// (its first and last key included) and at the midpoints between them, the world
// position of every vertex of every mesh (skinned with three's applyBoneTransform,
// morph targets included), meshes in scene order, and the rest positions (the file's
// pose before any clip plays). three.js keeps the file's own unit: OUT records
// UnitScaleFactor so the caller can scale (Z-up files are turned by three as by ufbx).
import fs from 'node:fs';
import path from 'node:path';
import { pathToFileURL } from 'node:url';

const threeDir = process.env.THREE_DIR;
if (!threeDir) throw new Error('set THREE_DIR to an installed three (DIR/node_modules/three)');
const url = (p) => pathToFileURL(path.join(threeDir, p)).href;
const THREE = await import(url('build/three.module.js'));
const { FBXLoader } = await import(url('examples/jsm/loaders/FBXLoader.js'));

const [file, out, timesArg] = process.argv.slice(2);
const nTimes = Number(timesArg || 7);

// No DOM here: a camera in the file asks for the window's size, and textures become empty placeholders (vertices do not depend on them).
globalThis.window ??= { innerWidth: 640, innerHeight: 480 };
class NullLoader extends THREE.Loader {
  load() { return new THREE.Texture(); }
}
const manager = new THREE.LoadingManager();
manager.addHandler(/.*/, new NullLoader(manager));
const loader = new FBXLoader(manager);
const buf = fs.readFileSync(file);
const root = loader.parse(buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength),
                          path.dirname(file) + '/');

function meshes() {
  const list = [];
  root.traverse((o) => { if (o.isMesh) list.push(o); });
  return list;
}

function posed() {
  root.updateMatrixWorld(true);
  const v = new THREE.Vector3();
  const all = [];
  for (const m of meshes()) {
    const pos = m.geometry.attributes.position;
    for (let i = 0; i < pos.count; i++) {
      m.getVertexPosition(i, v);
      v.applyMatrix4(m.matrixWorld);
      all.push(v.x, v.y, v.z);
    }
  }
  return all;
}

const result = {
  file: path.basename(file),
  three: THREE.REVISION,
  unitScaleFactor: root.userData.unitScaleFactor ?? 1,
  meshes: meshes().map((m) => ({ name: m.name, vertices: m.geometry.attributes.position.count,
                                 skinned: !!m.isSkinnedMesh })),
  rest: posed(),
  clips: [],
};

for (const clip of root.animations) {
  const keys = new Set();
  for (const tr of clip.tracks) for (const t of tr.times) keys.add(t);
  const sorted = [...keys].sort((a, b) => a - b);
  const picks = [];
  for (let k = 0; k < nTimes; k++) {
    const i = Math.round((k * (sorted.length - 1)) / Math.max(nTimes - 1, 1));
    picks.push(sorted[i]);
    if (k + 1 < nTimes) {
      const j = Math.round(((k + 1) * (sorted.length - 1)) / Math.max(nTimes - 1, 1));
      if (j > i) picks.push((sorted[i] + sorted[i + 1]) / 2);  // between two keys
    }
  }
  const times = [...new Set(picks)].sort((a, b) => a - b);
  const frames = [];
  for (const t of times) {
    const mixer = new THREE.AnimationMixer(root);
    const action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
    mixer.update(t);
    frames.push(posed());
    action.stop();
    mixer.uncacheRoot(root);
  }
  result.clips.push({ name: clip.name, duration: clip.duration, times, frames });
}
fs.writeFileSync(out, JSON.stringify(result));
console.log(`${file}: three r${THREE.REVISION}, ${result.meshes.length} meshes, ` +
            `${result.rest.length / 3} vertices, ${result.clips.length} clips`);
