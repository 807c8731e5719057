// The preview viewport: three.js points and polylines in 2D (orthographic, equal axes,
// pan/zoom, a labelled grid) or 3D (perspective, orbit/pan/zoom). Renders on demand
// only (after a change or a camera move), so an idle page costs nothing.
//
// A large cloud is drawn progressively, CHUNK points per animation frame (the worker
// sends its points in random order, so every chunk is an even subsample): where WebGL
// runs in software (headless Chromium, a machine without a GPU) drawing 200,000 points
// in one frame holds the page for ~170 ms, a chunk for a fraction of it. While the
// camera moves only the first chunk is drawn; the rest follows when it stops.
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { CHUNK } from "./chunk.js";

function sprite(shape) {
  const c = document.createElement("canvas");
  c.width = c.height = 32;
  const g = c.getContext("2d");
  g.fillStyle = "#fff";
  if (shape === "square") g.fillRect(6, 6, 20, 20);
  else {
    g.beginPath();
    g.arc(16, 16, shape === "dot" ? 14 : 11, 0, 2 * Math.PI);
    g.fill();
  }
  const t = new THREE.CanvasTexture(c);
  t.colorSpace = THREE.SRGBColorSpace;
  return t;
}

/** A 1–2–5 step giving about `count` grid lines over `span`. */
export function niceStep(span, count = 8) {
  const raw = span / count;
  const p = 10 ** Math.floor(Math.log10(raw || 1));
  return [1, 2, 5, 10].map((m) => m * p).find((v) => v >= raw) || p;
}


export class Viewer {
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setClearColor(0xffffff);
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.group = new THREE.Group();
    this.scene.add(this.group);
    this.textures = { dot: sprite("dot"), circle: sprite("circle"), square: sprite("square") };
    this.dim = 3;
    this.label = document.createElement("div");
    this.label.className = "viewer-scale";
    container.appendChild(this.label);
    this._camera(3);
    this.resizer = new ResizeObserver(() => this.resize());
    this.resizer.observe(container);
  }

  _camera(dim) {
    this.controls?.dispose();
    const { clientWidth: w, clientHeight: h } = this.container;
    const aspect = w / Math.max(h, 1);
    this.camera = dim === 2 ? new THREE.OrthographicCamera(-aspect, aspect, 1, -1, -1e6, 1e6) : new THREE.PerspectiveCamera(45, aspect, 1e-3, 1e7);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableRotate = dim === 3;
    this.controls.screenSpacePanning = true;
    this.controls.zoomToCursor = true;
    this.controls.addEventListener("change", () => this.render());
    this.dim = dim;
  }

  resize() {
    const { clientWidth: w, clientHeight: h } = this.container;
    if (!w || !h) return;
    this.renderer.setSize(w, h, false);
    const aspect = w / h;
    if (this.camera.isOrthographicCamera) {
      const half = (this.camera.top - this.camera.bottom) / 2;
      const cx = (this.camera.left + this.camera.right) / 2;
      this.camera.left = cx - half * aspect;
      this.camera.right = cx + half * aspect;
    } else this.camera.aspect = aspect;
    this.camera.updateProjectionMatrix();
    this.render();
  }

  clear() {
    cancelAnimationFrame(this.pending);
    for (const obj of [...this.group.children]) {
      obj.geometry?.dispose();
      obj.material?.dispose();
      this.group.remove(obj);
    }
  }

  /** Show `layers` (see preview-worker.js for their shape) in `dim` = 2 or 3. */
  show(layers, dim, { keepCamera = false } = {}) {
    this.clear();
    if (dim !== this.dim) {
      this._camera(dim);
      keepCamera = false;
    }
    const box = new THREE.Box3();
    for (const layer of layers) {
      const obj = this._object(layer);
      if (!obj) continue;
      this.group.add(obj);
      obj.geometry.computeBoundingBox();
      box.union(obj.geometry.boundingBox);
    }
    if (box.isEmpty()) box.set(new THREE.Vector3(-1, -1, -1), new THREE.Vector3(1, 1, 1));
    this.box = box;
    if (dim === 2) this._grid(box);
    // compile new shader variants without blocking the page (KHR_parallel_shader_compile)
    const token = (this.showing = {});
    this.renderer.compileAsync(this.scene, this.camera).catch(() => {}).then(() => {
      if (this.showing !== token) return;
      if (!keepCamera) this.fit();
      else this.render();
    });
  }

  _object(layer) {
    const geom = new THREE.BufferGeometry();
    geom.setAttribute("position", new THREE.BufferAttribute(layer.xyz, 3));
    const colour = new THREE.Color(layer.colour || "#333");
    if (layer.colours) geom.setAttribute("color", new THREE.BufferAttribute(layer.colours, 3));
    if (layer.kind === "points" || layer.kind === "markers") {
      const mat = new THREE.PointsMaterial({
        color: layer.colours ? 0xffffff : colour,
        vertexColors: !!layer.colours,
        size: layer.size || 2,
        sizeAttenuation: false,
        // a sprite only where a point is big enough to show its shape
        map: (layer.size || 2) >= 4 ? this.textures[layer.shape || "dot"] : null,
        alphaTest: (layer.size || 2) >= 4 ? 0.5 : 0,
        transparent: false,
        depthTest: layer.kind !== "markers",
      });
      const pts = new THREE.Points(geom, mat);
      pts.renderOrder = layer.kind === "markers" ? 3 : layer.grey ? 0 : 1;
      return pts;
    }
    if (layer.kind === "segments") {
      const mat = layer.dashed
        ? new THREE.LineDashedMaterial({ color: colour, dashSize: layer.dash, gapSize: layer.dash * 0.8 })
        : new THREE.LineBasicMaterial({ color: colour });
      const line = new THREE.LineSegments(geom, mat);
      if (layer.dashed) line.computeLineDistances();
      line.renderOrder = 2;
      return line;
    }
    return null;
  }

  _grid(box) {
    const size = box.getSize(new THREE.Vector3());
    const span = Math.max(size.x, size.y) || 1;
    const step = niceStep(span);
    const x0 = Math.floor(box.min.x / step) * step;
    const y0 = Math.floor(box.min.y / step) * step;
    const x1 = Math.ceil(box.max.x / step) * step;
    const y1 = Math.ceil(box.max.y / step) * step;
    const v = [];
    for (let x = x0; x <= x1 + step / 2; x += step) v.push(x, y0, -1, x, y1, -1);
    for (let y = y0; y <= y1 + step / 2; y += step) v.push(x0, y, -1, x1, y, -1);
    const geom = new THREE.BufferGeometry();
    geom.setAttribute("position", new THREE.BufferAttribute(new Float32Array(v), 3));
    const grid = new THREE.LineSegments(geom, new THREE.LineBasicMaterial({ color: 0xe6e6e6 }));
    grid.renderOrder = -1;
    this.group.add(grid);
    this.label.textContent = `grid ${+step.toPrecision(3)} (equal axes) · x ${+box.min.x.toPrecision(4)}…${+box.max.x.toPrecision(4)}, y ${+box.min.y.toPrecision(4)}…${+box.max.y.toPrecision(4)}`;
  }

  fit() {
    const box = this.box;
    const c = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3());
    const { clientWidth: w, clientHeight: h } = this.container;
    const aspect = w / Math.max(h, 1);
    if (this.camera.isOrthographicCamera) {
      // margins all round, and a little more below for the grid's label
      const half = Math.max(size.y / 2, size.x / 2 / aspect) * 1.12 || 1;
      const y = c.y - half * 0.05;
      Object.assign(this.camera, { left: -half * aspect, right: half * aspect, top: half, bottom: -half, zoom: 1 });
      this.camera.position.set(c.x, y, 10);
      this.controls.target.set(c.x, y, 0);
    } else {
      this.label.textContent = "drag: orbit · right-drag: pan · wheel: zoom";
      const r = size.length() / 2 || 1;
      // far enough for the bounding sphere to fit both the height and the width
      const half = (this.camera.fov * Math.PI) / 360;
      const dist = (r / Math.sin(half)) / Math.min(1, aspect);
      const dir = new THREE.Vector3(-0.9, -2.0, 1.3).normalize();
      this.camera.aspect = aspect;
      this.camera.position.copy(c).addScaledVector(dir, dist);
      this.camera.up.set(0, 0, 1);
      this.camera.near = dist / 1000;
      this.camera.far = dist * 100;
      this.controls.target.copy(c);
    }
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.render();
  }

  /** Draw the scene: at once when it is small, else chunk by chunk over frames. */
  render() {
    cancelAnimationFrame(this.pending);
    const objects = this.group.children;
    const big = objects.filter((o) => o.isPoints && o.geometry.attributes.position.count > CHUNK);
    const small = objects.filter((o) => !big.includes(o));
    if (!big.length) {
      this.renderer.autoClear = true;
      this.renderer.render(this.scene, this.camera);
      this._drawn();
      return;
    }
    const passes = Math.ceil(Math.max(...big.map((o) => o.geometry.attributes.position.count)) / CHUNK);
    const draw = (pass) => {
      // pass 0: everything, big clouds' first chunk; then one chunk of each big cloud per
      // frame; last: the small objects again, on top of the points drawn after them
      const last = pass === passes;
      for (const o of small) o.visible = pass === 0 || last;
      for (const o of big) {
        o.visible = !last && pass * CHUNK < o.geometry.attributes.position.count;
        o.geometry.setDrawRange(pass * CHUNK, CHUNK);
      }
      this.renderer.autoClear = pass === 0;
      this.renderer.render(this.scene, this.camera);
      for (const o of objects) o.visible = true;
      if (!last) this.pending = requestAnimationFrame(() => draw(pass + 1));
      else this._drawn();
    };
    draw(0);
  }

  /** Count complete pictures on the container (data-drawn), so a script can tell a
   * finished picture from one still being drawn chunk by chunk. */
  _drawn() {
    this.container.dataset.drawn = String(Number(this.container.dataset.drawn || 0) + 1);
  }

  dispose() {
    cancelAnimationFrame(this.pending);
    this.resizer.disconnect();
    this.clear();
    this.controls.dispose();
    this.renderer.dispose();
    this.container.innerHTML = "";
  }
}
