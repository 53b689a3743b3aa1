// oacfw web replay: one run's trace drawn with MeshCat's viewer (three.js), offline.
// Data: the JSON in <script id="replay-data"> written by oacfw/reporting/replay.py (arrays
// as base64 little-endian float32 / int32 / uint8; world frame, metres, seconds).
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("replay-data").textContent);
  const THREE = MeshCat.THREE;

  function bytes(b64) {
    const s = atob(b64), u = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return u;
  }
  const f32 = (b) => new Float32Array(bytes(b).buffer);
  const i32 = (b) => new Int32Array(bytes(b).buffer);
  const u32 = (b) => new Uint32Array(bytes(b).buffer);
  const u8 = (b) => bytes(b);

  const F = D.n_frames, t = f32(D.t);
  const sceneEl = document.getElementById("scene");
  const viewer = new MeshCat.Viewer(sceneEl);
  // MeshCat sizes its canvas to the window's height: size it to the scene's box instead
  // (the constructor's own resize calls look the method up when they run)
  const paneSize = viewer.set_3d_pane_size;
  viewer.set_3d_pane_size = (w, h) => paneSize.call(viewer, w === undefined ? sceneEl.offsetWidth : w,
                                                    h === undefined ? sceneEl.offsetHeight : h);
  viewer.set_3d_pane_size();
  viewer.set_property(["Grid"], "visible", true);

  // MeshCat draws its z-up world in three.js's y-up one: world (x, y, z) is three.js
  // (x, z, -y), the frame of the camera and its orbit controls
  const three = (p) => [p[0], p[2], -p[1]];
  const tgt = D.view.target, eye = tgt.map((x, i) => x + D.view.offset[i]);
  viewer.set_property(["Cameras", "default", "rotated", "<object>"], "position", three(eye));
  viewer.controls.target.set(...three(tgt));
  viewer.controls.update();

  function put(path, obj) { viewer.set_object(path, obj); return obj; }
  function node(path) { return viewer.scene_tree.find(path).object; }

  // --- robot bodies -------------------------------------------------------------------
  const M = D.meshes.length, poses = f32(D.poses);  // (F, M, 12): rows of [R | p]
  const bodyPaths = D.meshes.map((m) => {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(f32(m.vertices), 3));
    g.setIndex(new THREE.BufferAttribute(u32(m.triangles), 1));
    g.computeVertexNormals();
    const mat = new THREE.MeshLambertMaterial({ color: new THREE.Color(m.color[0], m.color[1], m.color[2]) });
    put(["robot", m.name], new THREE.Mesh(g, mat));
    return ["robot", m.name];
  });
  const mtx = new THREE.Matrix4();
  function poseMatrix(f, j) {
    const o = (f * M + j) * 12, p = poses;
    mtx.set(p[o], p[o + 1], p[o + 2], p[o + 3], p[o + 4], p[o + 5], p[o + 6], p[o + 7],
            p[o + 8], p[o + 9], p[o + 10], p[o + 11], 0, 0, 0, 1);
    return mtx.toArray();
  }

  // --- obstacles ------------------------------------------------------------------------
  const N = D.obstacles.radius.length, obsPos = f32(D.obstacles.pos), obsVis = u8(D.obstacles.visible);
  const obsMats = [];
  for (let i = 0; i < N; i++) {
    const r = Math.max(D.obstacles.radius[i], D.obstacles.min_drawn_radius);
    const mat = new THREE.MeshLambertMaterial({ color: 0xd62728, transparent: true, opacity: 0.55 });
    obsMats.push(mat);
    put(["obstacles", "o" + i], new THREE.Mesh(new THREE.SphereGeometry(r, 24, 16), mat));
  }

  // --- paths ----------------------------------------------------------------------------
  function line(path, pts, color, dashed) {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(pts, 3));
    const mat = dashed ? new THREE.LineDashedMaterial({ color: color, dashSize: 0.01, gapSize: 0.008 })
                       : new THREE.LineBasicMaterial({ color: color });
    const l = new THREE.Line(g, mat);
    if (dashed) l.computeLineDistances();
    return put(path, l);
  }
  line(["paths", "reference"], f32(D.ref_path), 0x222222, true);
  line(["paths", "ee"], f32(D.ee_path), 0x1f77b4, false);
  const eePath = f32(D.ee_path);
  put(["paths", "ee_now"], new THREE.Mesh(new THREE.SphereGeometry(0.008, 12, 8),
    new THREE.MeshLambertMaterial({ color: 0x1f77b4 })));

  // --- closest robot-obstacle pair --------------------------------------------------------
  const C = D.closest, cRobot = f32(C.robot), cObs = f32(C.obstacle_point), cClear = f32(C.clearance),
        cIdx = i32(C.obstacle), cLink = i32(C.link);
  const pairGeom = new THREE.BufferGeometry();
  pairGeom.setAttribute("position", new THREE.BufferAttribute(new Float32Array(6), 3));
  const pairMat = new THREE.LineBasicMaterial({ color: 0xff7f0e });
  const pairLine = put(["closest_pair", "line"], new THREE.Line(pairGeom, pairMat));
  const pairEnd = put(["closest_pair", "robot_point"], new THREE.Mesh(
    new THREE.SphereGeometry(0.006, 10, 8), new THREE.MeshBasicMaterial({ color: 0xff7f0e })));

  const selfPair = i32(D.self.pair), selfClear = f32(D.self.clearance);

  // --- control points and their repulsion -----------------------------------------------
  const CP = D.control_points;
  const arrows = [], cpBalls = [];
  let cpPos, cpDir, cpMag, cpUsed, cpAct, K = 0;
  if (CP) {
    K = CP.k; cpPos = f32(CP.pos); cpDir = f32(CP.dir); cpMag = f32(CP.mag);
    cpUsed = u8(CP.used); cpAct = u8(CP.active);
    for (let k = 0; k < K; k++) {
      arrows.push(put(["control_points", "v" + k], new THREE.ArrowHelper(
        new THREE.Vector3(1, 0, 0), new THREE.Vector3(), 0.1, 0xff7f0e, 0.02, 0.012)));
      cpBalls.push(put(["control_points", "p" + k], new THREE.Mesh(
        new THREE.SphereGeometry(0.012, 12, 8), new THREE.MeshLambertMaterial({ color: 0xffbb00 }))));
    }
  }

  // --- the frame ------------------------------------------------------------------------
  const slider = document.getElementById("slider"), tlabel = document.getElementById("tlabel"),
        info = document.getElementById("info"), cursor = document.getElementById("cursor"),
        plot = document.getElementById("plot"), playBtn = document.getElementById("play"),
        speedSel = document.getElementById("speed");
  slider.max = F - 1;
  let frame = -1;
  const v3 = new THREE.Vector3(), dir = new THREE.Vector3();

  function fmt(x, d) { return Number.isFinite(x) ? x.toFixed(d) : "n/a"; }

  function setFrame(f) {
    f = Math.max(0, Math.min(F - 1, Math.round(f)));
    frame = f;
    for (let j = 0; j < M; j++) viewer.set_transform(bodyPaths[j], poseMatrix(f, j));
    for (let i = 0; i < N; i++) {
      const o = (f * N + i) * 3;
      viewer.set_transform(["obstacles", "o" + i],
        new THREE.Matrix4().makeTranslation(obsPos[o], obsPos[o + 1], obsPos[o + 2]).toArray());
      obsMats[i].opacity = obsVis[f * N + i] ? 0.55 : 0.15;
    }
    viewer.set_transform(["paths", "ee_now"], new THREE.Matrix4().makeTranslation(
      eePath[3 * f], eePath[3 * f + 1], eePath[3 * f + 2]).toArray());
    const pa = pairGeom.attributes.position.array;
    for (let a = 0; a < 3; a++) { pa[a] = cRobot[3 * f + a]; pa[3 + a] = cObs[3 * f + a]; }
    pairGeom.attributes.position.needsUpdate = true;
    pairGeom.computeBoundingSphere();
    const hasPair = cIdx[f] >= 0;
    pairLine.visible = pairEnd.visible = hasPair;
    pairMat.color.set(cClear[f] < 0 ? 0xd62728 : 0xff7f0e);
    if (hasPair) pairEnd.position.set(cRobot[3 * f], cRobot[3 * f + 1], cRobot[3 * f + 2]);
    for (let k = 0; k < K; k++) {
      const o = f * K + k, used = cpUsed[o] === 1;
      const m = cpMag[o], len = m * D.arrow_s;
      cpBalls[k].visible = used;
      cpBalls[k].position.set(cpPos[3 * o], cpPos[3 * o + 1], cpPos[3 * o + 2]);
      arrows[k].visible = used && len > 1e-4;
      if (arrows[k].visible) {
        arrows[k].position.copy(cpBalls[k].position);
        arrows[k].setDirection(dir.set(cpDir[3 * o], cpDir[3 * o + 1], cpDir[3 * o + 2]).normalize());
        arrows[k].setLength(len, Math.min(0.02, 0.4 * len), Math.min(0.012, 0.25 * len));
        arrows[k].setColor(cpAct[o] ? 0xff7f0e : 0x888888);
      }
    }
    viewer.set_dirty();
    slider.value = f;
    tlabel.textContent = "t = " + t[f].toFixed(3) + " s / " + D.t_end.toFixed(3) + " s";
    let txt = "closest pair: " + (hasPair ? ("obstacle " + cIdx[f] + " \u2013 panda_link" + cLink[f] +
      ", clearance " + fmt(cClear[f], 4) + " m" + (cClear[f] < 0 ? "  (collision)" : "")) : "none");
    const sp = selfPair[f], sc = selfClear[f];
    if (sp >= 0) txt += "\nclosest own bodies: " + D.self.names[sp] + ", " + fmt(sc, 4) + " m" +
      (sc < 0 ? "  (self-collision)" : "");
    info.textContent = txt;
    const frac = (t[f] - D.plot.t0) / (D.plot.t1 - D.plot.t0);
    cursor.style.left = ((D.plot.x0 + frac * (D.plot.x1 - D.plot.x0)) * plot.clientWidth) + "px";
  }

  // --- timeline marks -------------------------------------------------------------------
  const marks = document.getElementById("marks");
  function mark(iv, cls) {
    const s = document.createElement("span");
    s.className = "mark " + cls;
    const span = D.t_end - t[0];
    s.style.left = (100 * (iv[0] - t[0]) / span) + "%";
    s.style.width = Math.max(0.25, 100 * (iv[1] - iv[0]) / span) + "%";
    s.title = cls + " " + iv[0].toFixed(3) + "\u2013" + iv[1].toFixed(3) + " s";
    marks.appendChild(s);
  }
  D.collisions.forEach((iv) => mark(iv, "collision"));
  D.self_collisions.forEach((iv) => mark(iv, "self-collision"));

  // --- playback ---------------------------------------------------------------------------
  let playing = false, last = 0, clock = 0;
  function tick(now) {
    if (!playing) return;
    clock += (now - last) / 1000 * Number(speedSel.value);
    last = now;
    let f = frame;
    while (f < F - 1 && t[f + 1] <= t[0] + clock) f++;
    setFrame(f);
    if (f >= F - 1) { pause(); return; }
    requestAnimationFrame(tick);
  }
  function play() {
    if (frame >= F - 1) setFrame(0);
    playing = true; playBtn.textContent = "pause";
    clock = t[frame] - t[0]; last = performance.now();
    requestAnimationFrame(tick);
  }
  function pause() { playing = false; playBtn.textContent = "play"; }
  playBtn.addEventListener("click", () => (playing ? pause() : play()));
  slider.addEventListener("input", () => { pause(); setFrame(Number(slider.value)); });
  plot.addEventListener("click", (e) => {
    const r = plot.getBoundingClientRect();
    const frac = ((e.clientX - r.left) / r.width - D.plot.x0) / (D.plot.x1 - D.plot.x0);
    const tt = D.plot.t0 + frac * (D.plot.t1 - D.plot.t0);
    let f = 0;
    while (f < F - 1 && t[f + 1] <= tt) f++;
    pause(); setFrame(f);
  });
  window.addEventListener("resize", () => setFrame(frame));
  document.addEventListener("keydown", (e) => {
    if (e.key === " ") { e.preventDefault(); playing ? pause() : play(); }
    else if (e.key === "ArrowRight") { pause(); setFrame(frame + 1); }
    else if (e.key === "ArrowLeft") { pause(); setFrame(frame - 1); }
  });

  setFrame(0);

  // what a test (or a user's console) can ask of the page
  window.oacfwReplay = {
    nFrames: F, viewer: viewer,
    frame: () => frame, time: () => t[frame], setFrame: setFrame, play: play, pause: pause,
    playing: () => playing,
    setVisible: (name, on) => { node([name]).visible = on; viewer.set_dirty(); },
    // screen position [CSS px] of each body's origin at the current frame
    bodyPixels: () => {
      viewer.render();
      const c = viewer.renderer.domElement.getBoundingClientRect();
      return bodyPaths.map((p, j) => {
        const o = (frame * M + j) * 12;
        v3.set(poses[o + 3], poses[o + 7], poses[o + 11]).applyMatrix4(viewer.scene.matrixWorld)
          .project(viewer.camera);
        return [c.left + (v3.x + 1) / 2 * c.width, c.top + (1 - v3.y) / 2 * c.height];
      });
    },
  };
  document.body.setAttribute("data-ready", "1");
})();
