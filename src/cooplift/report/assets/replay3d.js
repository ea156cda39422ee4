// cooplift report: the 3-D replay of a scene with meshes (URDF arm teams), drawn by three.js.
//
// Reads the same scene as replay.js (#replay-data); when it has "meshes" it adds a WebGL
// view below the canvas replay, follows its time slider (#replay-slider) and draws each
// mesh instance at its placement of the current frame, with the scene's line layers
// (arm skeletons, the object's box, the paths).  three.js and its OrbitControls are
// vendored in cooplift/report/assets/three and inlined into the page (import map), so
// nothing is fetched.  document.body.dataset.replay3d says what happened
// ("meshes N" once drawn, or "failed: why").
import * as THREE from "three";
import { OrbitControls } from "three/addons/OrbitControls.js";

function segments(points, n) {
  // polyline points [[x,y,z] | [null,..]] of one frame -> flat segment pairs (nulls break)
  const out = [];
  for (let i = 0; i + 1 < n; i++) {
    const a = points[i], b = points[i + 1];
    if (a[0] === null || b[0] === null) continue;
    out.push(a[0], a[1], a[2], b[0], b[1], b[2]);
  }
  return out;
}

function start() {
  const el = document.getElementById("replay-data");
  if (!el) return;
  const data = JSON.parse(el.textContent);
  if (!data.meshes) return;
  const host = document.createElement("div");
  host.id = "replay3d";
  host.style.cssText = "border:1px solid #ddd;padding:0.5em;margin-top:0.6em";
  const note = document.createElement("p");
  note.className = "note";
  note.textContent = "URDF meshes (three.js): drag to orbit, wheel to zoom, right-drag to pan; " +
    "the time follows the slider above.";
  const replay = document.getElementById("replay");
  replay.after(host);
  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true });
  } catch (err) {
    host.append(Object.assign(document.createElement("p"), {
      className: "note", textContent: "No 3-D view: this browser offers no WebGL (" + err + ")."
    }));
    document.body.dataset.replay3d = "failed: " + err;
    return;
  }
  const width = Math.max(320, replay.clientWidth - 16), height = Math.round(width * 0.6);
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(width, height);
  renderer.setClearColor(0xffffff);
  host.append(renderer.domElement, note);

  const scene = new THREE.Scene();
  scene.add(new THREE.HemisphereLight(0xffffff, 0x888888, 2.0));
  const sun = new THREE.DirectionalLight(0xffffff, 1.5);
  sun.position.set(2, -3, 4);
  scene.add(sun);
  const [lo, hi] = data.bounds;
  const centre = new THREE.Vector3((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2);
  const size = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 0.5);
  const camera = new THREE.PerspectiveCamera(40, width / height, size / 100, size * 100);
  camera.up.set(0, 0, 1);
  camera.position.set(centre.x + 0.9 * size, centre.y - 0.8 * size, centre.z + 0.55 * size);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.target.copy(centre);
  controls.update();
  const grid = new THREE.GridHelper(2 * size, 20, 0xcccccc, 0xeeeeee);
  grid.rotation.x = Math.PI / 2;
  grid.position.set(centre.x, centre.y, Math.min(0, lo[2]));
  scene.add(grid);

  const geometries = data.meshes.geometries.map((g) => {
    const geo = new THREE.BufferGeometry();
    geo.setAttribute("position", new THREE.Float32BufferAttribute(g.positions, 3));
    geo.setIndex(g.indices);
    geo.computeVertexNormals();
    return geo;
  });
  const tints = [0xf0f0f0, 0xd8e4f0, 0xf0dcd8, 0xdcf0dc];
  const meshes = data.meshes.instances.map((inst) => {
    const g = data.meshes.geometries[inst.geometry];
    const base = new THREE.Color(g.color[0], g.color[1], g.color[2]);
    const mat = new THREE.MeshStandardMaterial({
      color: base.multiply(new THREE.Color(tints[inst.arm % tints.length])),
      roughness: 0.6, metalness: 0.1, opacity: g.color[3], transparent: g.color[3] < 1,
    });
    const m = new THREE.Mesh(geometries[inst.geometry], mat);
    scene.add(m);
    return m;
  });
  const lines = data.layers.map((ly) => {
    const geo = new THREE.BufferGeometry();
    const mat = ly.dashed
      ? new THREE.LineDashedMaterial({ color: ly.color, dashSize: size / 60, gapSize: size / 90 })
      : new THREE.LineBasicMaterial({ color: ly.color });
    const obj = new THREE.LineSegments(geo, mat);
    scene.add(obj);
    return { ly, geo, obj };
  });

  const frames = data.time.length;
  let shown = -1;
  function place(j) {
    data.meshes.instances.forEach((inst, k) => {
      const f = inst.frames[Math.min(j, inst.frames.length - 1)];
      meshes[k].position.set(f[0], f[1], f[2]);
      meshes[k].quaternion.set(f[3], f[4], f[5], f[6]);
    });
    for (const { ly, geo, obj } of lines) {
      let pts;
      if (ly.static) pts = segments(ly.data, ly.data.length);
      else if (ly.trail) pts = segments(ly.data, j + 1);
      else pts = segments(ly.data.slice(j * ly.points, (j + 1) * ly.points), ly.points);
      geo.setAttribute("position", new THREE.Float32BufferAttribute(pts, 3));
      geo.computeBoundingSphere();
      if (ly.dashed) obj.computeLineDistances();
    }
    shown = j;
  }
  const slider = document.getElementById("replay-slider");
  function frame() {
    const j = slider ? Math.max(0, Math.min(frames - 1, Number(slider.value) || 0)) : 0;
    if (j !== shown) place(j);
    controls.update();
    renderer.render(scene, camera);
    requestAnimationFrame(frame);
  }
  place(0);
  renderer.render(scene, camera);
  document.body.dataset.replay3d = "meshes " + meshes.length;
  requestAnimationFrame(frame);
}

try {
  start();
} catch (err) {
  document.body.dataset.replay3d = "failed: " + err;
}
