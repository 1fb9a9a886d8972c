// The reconstruction page's 3D view (three.js, OrbitControls): the rig's
// cameras as frusta, the canvas rectangle, the triangulated markers coloured
// by class, the tracked objects (the head as a head-sized mesh with its axes
// and its two eyes) and the synthetic truth as a ghost.
//
// Frames: world metres in the canvas frame, origin at the canvas centre,
// x right, y up, z towards the viewer (three.js's own convention, so no
// change of basis); a camera's world_from_camera maps its OpenCV frame
// (x right, y down, z forward) to the world, so a frustum is built in that
// frame and placed by the pose as it is.
import * as THREE from 'three';
import { OrbitControls } from '../vendor/OrbitControls.js';
import { colourOf } from './common.js';

const FRUSTUM_DEPTH_M = 0.2;
const MARKER_RADIUS_M = 0.012;

// [w, x, y, z] -> THREE.Quaternion (x, y, z, w).
function quaternion(q) {
  return Array.isArray(q) && q.length === 4 ? new THREE.Quaternion(q[1], q[2], q[3], q[0]).normalize()
    : new THREE.Quaternion();
}

function vec(p) {
  return Array.isArray(p) && p.length >= 3 ? new THREE.Vector3(p[0], p[1], p[2]) : null;
}

// Lines of a pinhole camera's frustum in its OpenCV frame, to depth d.
function frustum(cam, material) {
  const w = cam.width || 640, h = cam.height || 480;
  const fx = cam.fx || w, fy = cam.fy || w, cx = cam.cx ?? w / 2, cy = cam.cy ?? h / 2;
  const d = FRUSTUM_DEPTH_M;
  const corner = (u, v) => [(u - cx) / fx * d, (v - cy) / fy * d, d];
  const c = [corner(0, 0), corner(w, 0), corner(w, h), corner(0, h)];
  const pts = [];
  for (let i = 0; i < 4; ++i) pts.push(0, 0, 0, ...c[i], ...c[i], ...c[(i + 1) % 4]);
  // a tick on the image's top edge ("up" in the image is -y)
  pts.push(...corner(w * 0.4, 0), ...corner(w / 2, -h * 0.12), ...corner(w / 2, -h * 0.12), ...corner(w * 0.6, 0));
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(pts, 3));
  return new THREE.LineSegments(g, material);
}

// A head-sized mesh (an ellipsoid 15 x 22 x 19 cm), its axes and a nose, in
// the head frame of server/sim/scene.h (OpenXR's view convention): origin
// between the eyes, x right, y up, z out of the back of the head, so the
// face looks along -z. The eyes are objects of their own (points).
function headMesh(opacity, colour) {
  const group = new THREE.Group();
  const material = new THREE.MeshStandardMaterial({ color: colour, transparent: opacity < 1, opacity,
    roughness: 0.8, depthWrite: opacity >= 1 });
  const skull = new THREE.Mesh(new THREE.SphereGeometry(1, 24, 16), material);
  skull.scale.set(0.075, 0.11, 0.095);
  skull.position.set(0, 0.03, 0.085);
  const nose = new THREE.Mesh(new THREE.ConeGeometry(0.012, 0.035, 12), material);
  nose.rotation.x = -Math.PI / 2;  // the cone's +y to -z
  nose.position.set(0, -0.035, -0.02);
  group.add(skull, nose, new THREE.AxesHelper(0.15));
  return group;
}

export class Scene {
  constructor(container) {
    this.container = container;
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x0b0c0e);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 50);
    this.camera.position.set(0.6, 0.5, 2.2);
    this.renderer = null;
    try {
      this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
      this.renderer.setPixelRatio(window.devicePixelRatio || 1);
      container.append(this.renderer.domElement);
      this.controls = new OrbitControls(this.camera, this.renderer.domElement);
      this.controls.target.set(0, 0, 0.5);
      this.controls.update();
    } catch (e) {
      // No WebGL (a GPU-less headless browser): the scene graph still runs.
      this.renderer = null;
      container.append(Object.assign(document.createElement('p'),
        { className: 'hint', textContent: `3D view unavailable: ${e.message}` }));
    }
    this.scene.add(new THREE.AmbientLight(0xffffff, 0.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.2);
    sun.position.set(1, 2, 3);
    this.floor = new THREE.GridHelper(4, 20, 0x333333, 0x222222);  // moved under the canvas by setInfo
    this.floor.position.set(0, -0.5, 1);
    this.scene.add(sun, this.floor);
    this.rig = new THREE.Group();
    this.markers = new THREE.Group();
    this.objects = new Map();  // name -> Object3D
    this.scene.add(this.rig, this.markers);
    this.markerGeometry = new THREE.SphereGeometry(MARKER_RADIUS_M, 12, 8);
    this.pointGeometry = new THREE.SphereGeometry(0.008, 12, 8);
    this.truth = new THREE.Group();
    this.truthHead = headMesh(0.25, 0xffffff);
    this.truthEyes = [0, 1].map(() => new THREE.Mesh(this.pointGeometry,
      new THREE.MeshBasicMaterial({ color: 0xffffff, transparent: true, opacity: 0.4 })));
    this.truth.add(this.truthHead, ...this.truthEyes);
    this.truth.visible = false;
    this.scene.add(this.truth);
    this.resize();
    window.addEventListener('resize', () => this.resize());
    const loop = () => {
      if (this.renderer) this.renderer.render(this.scene, this.camera);
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  resize() {
    const w = this.container.clientWidth || 640, h = this.container.clientHeight || 480;
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    if (this.renderer) this.renderer.setSize(w, h);
  }

  setInfo(info) {
    this.rig.clear();
    const material = new THREE.LineBasicMaterial({ color: 0x4fc3f7 });
    for (const cam of info.rig || []) {
      const f = frustum(cam, material);
      const p = vec(cam.position);
      if (p) f.position.copy(p);
      f.quaternion.copy(quaternion(cam.orientation));
      f.name = `camera${cam.index}`;
      this.rig.add(f);
    }
    const c = info.canvas || {};
    if (c.width_m > 0 && c.height_m > 0) {
      const plane = new THREE.Mesh(new THREE.PlaneGeometry(c.width_m, c.height_m),
        new THREE.MeshBasicMaterial({ color: 0x607d8b, transparent: true, opacity: 0.15, side: THREE.DoubleSide }));
      const edge = new THREE.LineSegments(new THREE.EdgesGeometry(plane.geometry),
        new THREE.LineBasicMaterial({ color: 0x90a4ae }));
      this.rig.add(plane, edge);
      this.floor.position.set(0, -c.height_m / 2, 1);
    }
    this.infoObjects = info.objects || [];
  }

  material(colour) {
    if (!this.materials) this.materials = new Map();
    if (!this.materials.has(colour)) {
      this.materials.set(colour, new THREE.MeshStandardMaterial({ color: colourOf(colour) }));
    }
    return this.materials.get(colour);
  }

  // The object name that is the head: kind "head", or a 6-dof object named head.
  headName() {
    const byKind = (this.infoObjects || []).find((o) => o.kind === 'head');
    if (byKind) return byKind.name;
    return (this.infoObjects || []).some((o) => o.name === 'head') ? 'head' : null;
  }

  objectNode(o) {
    let node = this.objects.get(o.name);
    if (node) return node;
    const head = this.headName();
    if (o.name === head || (head === null && o.kind === 'head')) {
      node = headMesh(1, 0xd7a98c);
      this.head = node;
    } else if (Array.isArray(o.orientation)) {
      node = new THREE.Group();
      node.add(new THREE.AxesHelper(0.1));
    } else {
      const eye = /\.(left|right)_eye$/.test(o.name);
      node = new THREE.Mesh(this.pointGeometry, new THREE.MeshStandardMaterial({ color: eye ? 0x29b6f6 : 0xffffff }));
    }
    node.name = o.name;
    this.objects.set(o.name, node);
    this.scene.add(node);
    return node;
  }

  setState(state) {
    // One mesh per marker, kept from state to state; one material per class.
    const list = (state.markers || []).filter((m) => vec(m.position));
    while (this.markers.children.length < list.length) {
      this.markers.add(new THREE.Mesh(this.markerGeometry));
    }
    this.markers.children.forEach((mesh, i) => {
      mesh.visible = i < list.length;
      if (!mesh.visible) return;
      mesh.position.copy(vec(list[i].position));
      mesh.material = this.material(list[i].colour);
    });
    for (const o of state.objects || []) {
      const node = this.objectNode(o);
      const p = vec(o.position);
      node.visible = !!p && o.tracked !== false;
      if (p) node.position.copy(p);
      if (Array.isArray(o.orientation)) node.quaternion.copy(quaternion(o.orientation));
    }
    const t = state.truth;
    this.truth.visible = !!(t && t.head && vec(t.head.position));
    if (this.truth.visible) {
      this.truthHead.position.copy(vec(t.head.position));
      this.truthHead.quaternion.copy(quaternion(t.head.orientation));
      [t.left_eye, t.right_eye].forEach((e, i) => {
        const p = vec(e);
        this.truthEyes[i].visible = !!p;
        if (p) this.truthEyes[i].position.copy(p);
      });
    }
    this.scene.updateMatrixWorld();
  }

  // The head mesh's world position from the scene graph, or null.
  headInScene() {
    if (!this.head) return null;
    this.scene.updateMatrixWorld();
    const p = new THREE.Vector3().setFromMatrixPosition(this.head.matrixWorld);
    return [p.x, p.y, p.z];
  }
}
