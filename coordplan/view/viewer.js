/* coordplan view: the plan's cell in 3D (three.js, inlined as the global THREE).
 * Everything drawn comes from the scene data in #scene-data (coordplan/view/scene.py, from
 * plan.json and trajectory.npz). Units: mm, s, rad; world frame z up. */
(function () {
  'use strict';
  var status = { ok: false, errors: [] };
  var statusEl = document.getElementById('view-status');
  function report() { statusEl.textContent = JSON.stringify(status); }
  window.addEventListener('error', function (e) { status.errors.push(String(e.message || e)); report(); });
  var consoleError = console.error;
  console.error = function () {
    status.errors.push(Array.prototype.map.call(arguments, String).join(' '));
    report();
    consoleError.apply(console, arguments);
  };
  function fail(msg) {
    var el = document.getElementById('fallback');
    el.textContent = msg;
    el.hidden = false;
    status.errors.push(msg);
    report();
  }

  var S = JSON.parse(document.getElementById('scene-data').textContent);
  function decode(b64, Type) {
    var bin = atob(b64), u = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
    return new Type(u.buffer);
  }
  var FT = decode(S.frames.t, Float64Array), FQ = decode(S.frames.q, Float32Array), NF = FT.length;
  var T_END = S.makespan_s;

  // --- the renderer -----------------------------------------------------------------------
  var renderer;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  } catch (e) {
    fail('This page needs WebGL, which this browser does not offer (' + e.message + ').');
    return;
  }
  THREE.Object3D.DEFAULT_UP.set(0, 0, 1);
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  var view = document.getElementById('view');
  view.appendChild(renderer.domElement);
  var scene = new THREE.Scene();
  scene.background = new THREE.Color(0xdfe4ea);
  var camera = new THREE.PerspectiveCamera(40, 1, 10, 100000);
  camera.up.set(0, 0, 1);
  var controls = new THREE.OrbitControls(camera, renderer.domElement);
  controls.enableDamping = false;
  controls.screenSpacePanning = true;

  var hemi = new THREE.HemisphereLight(0xffffff, 0x7c828c, 1.9);
  hemi.position.set(0, 0, 1);
  scene.add(hemi);
  var sun = new THREE.DirectionalLight(0xffffff, 1.6);
  var fill = new THREE.DirectionalLight(0xffffff, 0.6);
  scene.add(sun, sun.target, fill, fill.target);

  function mat(colour, opts) {
    var o = { color: colour, roughness: 0.55, metalness: 0.15 };
    for (var k in opts || {}) o[k] = opts[k];
    return new THREE.MeshStandardMaterial(o);
  }
  var Y = new THREE.Vector3(0, 1, 0);
  /** A mesh whose local axis runs from a to b (a capsule or cylinder of radius r). */
  function axisMesh(shape, a, b, r, material) {
    var A = new THREE.Vector3().fromArray(a), B = new THREE.Vector3().fromArray(b);
    var d = new THREE.Vector3().subVectors(B, A), L = d.length(), g;
    if (L < 1e-9) g = new THREE.SphereGeometry(r, 24, 16);
    else if (shape === 'capsule') g = new THREE.CapsuleGeometry(r, L, 8, 28);
    else g = new THREE.CylinderGeometry(r, r, L, 32);
    var m = new THREE.Mesh(g, material);
    m.position.addVectors(A, B).multiplyScalar(0.5);
    if (L >= 1e-9) m.quaternion.setFromUnitVectors(Y, d.divideScalar(L));
    return m;
  }

  // --- the arm: its frames posed from the DH chain ------------------------------------------
  function rowMajor(a) { var m = new THREE.Matrix4(); m.set.apply(m, a); return m; }
  var BASE = rowMajor(S.robot.base), TOOL = rowMajor(S.robot.tool), DH = S.robot.dh;
  var frameMats = [], frameObjs = [];
  for (var k = 0; k < 8; k++) {
    frameMats.push(new THREE.Matrix4());
    var g = new THREE.Group();
    g.matrixAutoUpdate = false;
    scene.add(g);
    frameObjs.push(g);
  }
  var dhTmp = new THREE.Matrix4();
  /** World poses of the base, the six DH frames and the tool for joint angles q (standard DH). */
  function fk(q, out) {
    out[0].copy(BASE);
    for (var j = 0; j < 6; j++) {
      var th = q[j] + DH[j][0], d = DH[j][1], a = DH[j][2], al = DH[j][3];
      var ct = Math.cos(th), st = Math.sin(th), ca = Math.cos(al), sa = Math.sin(al);
      dhTmp.set(ct, -st * ca, st * sa, a * ct, st, ct * ca, -ct * sa, a * st, 0, sa, ca, d, 0, 0, 0, 1);
      out[j + 1].multiplyMatrices(out[j], dhTmp);
    }
    out[7].multiplyMatrices(out[6], TOOL);
  }
  var BODY_COLOURS = { base: 0x4d535b, spindle: 0x34383e };
  var bodyMeshes = {};
  S.robot.bodies.forEach(function (b) {
    var colour = b.cutting ? 0xe0b020 : (BODY_COLOURS[b.name] || (b.frame <= 3 ? 0xe9edf1 : 0xaab6c4));
    // the base (frame 0, the ceiling mount) translucent: from above it would hide the cell
    var opts = b.cutting ? { metalness: 0.6, roughness: 0.3 } : b.frame === 0 ? { transparent: true, opacity: 0.5, depthWrite: false } : {};
    var m = axisMesh(b.shape, b.a, b.b, Math.max(b.r, 0.5), mat(colour, opts));
    frameObjs[b.frame].add(m);
    bodyMeshes[b.name] = m;
  });

  // --- frames: joint angles at a time --------------------------------------------------------
  function frameAt(t) {
    var lo = 0, hi = NF - 1;
    if (t <= FT[0]) return 0;
    if (t >= FT[hi]) return hi;
    while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (FT[mid] <= t) lo = mid; else hi = mid; }
    return lo;
  }
  var qNow = new Float64Array(6);
  function qAt(t, out) {
    var i = frameAt(t), j = Math.min(i + 1, NF - 1), dt = FT[j] - FT[i];
    var f = dt > 1e-6 ? Math.min(Math.max((t - FT[i]) / dt, 0), 1) : 1;
    if (j === i) f = 0;
    for (var k = 0; k < 6; k++) out[k] = FQ[6 * i + k] * (1 - f) + FQ[6 * j + k] * f;
    return out;
  }

  // --- the sheet, holes, TCP path ------------------------------------------------------------
  var sh = S.sheet;
  var sg = new THREE.BufferGeometry();
  sg.setAttribute('position', new THREE.Float32BufferAttribute(sh.vertices, 3));
  sg.setIndex(sh.faces);
  sg.computeVertexNormals();
  var sheetMesh = new THREE.Mesh(sg, mat(0xc3cad3, { metalness: 0.35, roughness: 0.45, side: THREE.DoubleSide,
    transparent: true, opacity: 0.72 }));
  scene.add(sheetMesh);
  if (sh.outline) {
    var ol = sh.outline.map(function (p) { return new THREE.Vector3(p[0], p[1], p[2] + 0.3); });
    scene.add(new THREE.LineLoop(new THREE.BufferGeometry().setFromPoints(ol), new THREE.LineBasicMaterial({ color: 0x3d434b })));
  }
  var H = S.holes, NH = H.ids.length;
  var HOLE_COLOURS = [new THREE.Color(0x3e4653), new THREE.Color(0xff6a00), new THREE.Color(0x17a34a)];
  var holeMesh = new THREE.InstancedMesh(new THREE.CylinderGeometry(H.marker_mm, H.marker_mm, 1.0, 24),
    mat(0xffffff, { roughness: 0.7, metalness: 0.0 }), Math.max(NH, 1));
  var o3 = new THREE.Object3D();
  for (var h = 0; h < NH; h++) {
    var n = new THREE.Vector3().fromArray(H.n[h]).normalize();
    o3.position.fromArray(H.p[h]).addScaledVector(n, 0.6);
    o3.quaternion.setFromUnitVectors(Y, n);
    o3.updateMatrix();
    holeMesh.setMatrixAt(h, o3.matrix);
    holeMesh.setColorAt(h, HOLE_COLOURS[0]);
  }
  holeMesh.count = NH;
  scene.add(holeMesh);
  var holeState = new Int8Array(NH).fill(-1);
  function holeStateAt(h, t) { return t < H.t0[h] ? 0 : (t <= H.t1[h] ? 1 : 2); }

  var tcpPos = new Float32Array(3 * NF), tmpMats = [];
  for (k = 0; k < 8; k++) tmpMats.push(new THREE.Matrix4());
  var qTmp = new Float64Array(6);
  var segKindAt = S.segments.length ? function (t) {
    var lo = 0, hi = S.segments.length - 1;
    while (lo < hi) { var mid = (lo + hi + 1) >> 1; if (S.segments[mid][0] <= t) lo = mid; else hi = mid - 1; }
    return S.segments[lo];
  } : function () { return null; };
  var pathColours = new Float32Array(3 * NF);
  var C_STROKE = new THREE.Color(0xd4380d), C_MOVE = new THREE.Color(0x2f6fd6);
  for (var f = 0; f < NF; f++) {
    for (k = 0; k < 6; k++) qTmp[k] = FQ[6 * f + k];
    fk(qTmp, tmpMats);
    var e = tmpMats[7].elements;
    tcpPos[3 * f] = e[12]; tcpPos[3 * f + 1] = e[13]; tcpPos[3 * f + 2] = e[14];
    var seg = segKindAt(FT[f]), c = seg && seg[2] === 2 && FT[f] < seg[1] ? C_STROKE : C_MOVE;
    pathColours[3 * f] = c.r; pathColours[3 * f + 1] = c.g; pathColours[3 * f + 2] = c.b;
  }
  var pg = new THREE.BufferGeometry();
  pg.setAttribute('position', new THREE.BufferAttribute(tcpPos, 3));
  pg.setAttribute('color', new THREE.BufferAttribute(pathColours, 3));
  var pathLine = new THREE.Line(pg, new THREE.LineBasicMaterial({ vertexColors: true, transparent: true, opacity: 0.7 }));
  scene.add(pathLine);

  // --- the bench and its pins ----------------------------------------------------------------
  var B = S.bench, pl = B.plate, pth = Math.max(B.thickness_mm, 5);
  var plate = new THREE.Mesh(new THREE.BoxGeometry(pl[2] - pl[0], pl[3] - pl[1], pth), mat(0x5b616a, { roughness: 0.8 }));
  plate.position.set((pl[0] + pl[2]) / 2, (pl[1] + pl[3]) / 2, B.z - pth / 2);
  scene.add(plate);
  var pinIndex = {};
  var pinMesh = new THREE.InstancedMesh(new THREE.CylinderGeometry(Math.max(B.pin_r, 1), Math.max(B.pin_r, 1), Math.max(B.pin_h, 1), 16),
    mat(0xc7ccd3, { metalness: 0.6, roughness: 0.35 }), Math.max(B.pins.length, 1));
  B.pins.forEach(function (p, i) {
    o3.position.set(p[2], p[3], B.z + Math.max(B.pin_h, 1) / 2);
    o3.quaternion.setFromUnitVectors(Y, new THREE.Vector3(0, 0, 1));
    o3.updateMatrix();
    pinMesh.setMatrixAt(i, o3.matrix);
    pinMesh.setColorAt(i, new THREE.Color(0xc7ccd3));
    pinIndex[p[0] + ',' + p[1]] = i;
  });
  pinMesh.count = B.pins.length;
  scene.add(pinMesh);

  // --- the agents ----------------------------------------------------------------------------
  var FX = S.fixture, baseTop = B.z + FX.base_height_mm;
  function prismGeometry(R, h) {  // a triangular prism, first corner along +x, from z = 0 to h
    var g = new THREE.CylinderGeometry(R, R, h, 3, 1, false);
    g.rotateX(Math.PI / 2);
    g.rotateZ(Math.PI / 2);
    g.translate(0, 0, h / 2);
    return g;
  }
  var agents = S.agents.map(function (A, i) {
    if (!A.base.length || !A.head.length) return null;  // an agent the plan never uses
    var colour = new THREE.Color(A.colour), dark = colour.clone().multiplyScalar(0.65);
    var grp = new THREE.Group();
    scene.add(grp);
    var envelope = new THREE.Mesh(prismGeometry(1, 1), mat(colour, { transparent: true, opacity: 0.16, depthWrite: false }));
    var edges = new THREE.LineSegments(new THREE.EdgesGeometry(prismGeometry(1, 1)), new THREE.LineBasicMaterial({ color: dark }));
    var top = new THREE.Mesh(prismGeometry(1, 1), mat(colour));
    var legs = [0, 1, 2].map(function () {
      var m = new THREE.Mesh(new THREE.CylinderGeometry(1, 1, 1, 16), mat(0x3a3f46));
      grp.add(m);
      return m;
    });
    var pkmMat = mat(dark), pkm = new THREE.Mesh(new THREE.CylinderGeometry(1, 1, 1, 24), pkmMat);
    var pkmEnds = [0, 1].map(function () { var m = new THREE.Mesh(new THREE.SphereGeometry(1, 20, 14), pkmMat); grp.add(m); return m; });
    var R = FX.head_side_mm / Math.sqrt(3);
    var head = new THREE.Mesh(prismGeometry(R, FX.head_height_mm), mat(colour, { roughness: 0.4 }));
    [envelope, edges, top, pkm, head].forEach(function (m) { grp.add(m); });
    return { keys: A, colour: A.colour, envelope: envelope, edges: edges, top: top, legs: legs, pkm: pkm, pkmEnds: pkmEnds,
      head: head, label: label('agent ' + (i + 1), A.colour), pins: new Float64Array(6), headP: new THREE.Vector3(), yaw: 0 };
  });
  /** The key rows around t (rows [t, ...]): [a, b, f], the value a (1 - f) + b f; the later key at a tie. */
  function around(keys, t) {
    var n = keys.length, lo = 0, hi = n - 1;
    if (n === 1 || t < keys[0][0]) return [keys[0], keys[0], 0];
    if (t >= keys[hi][0]) return [keys[hi], keys[hi], 0];
    while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (keys[mid][0] <= t) lo = mid; else hi = mid; }
    var a = keys[lo], b = keys[hi], dt = b[0] - a[0];
    return [a, b, dt > 1e-9 ? (t - a[0]) / dt : 0];
  }
  function lerpKeys(keys, t, out) {
    var ab = around(keys, t), a = ab[0], b = ab[1], f = ab[2];
    for (var k = 0; k + 1 < a.length; k++) out[k] = a[k + 1] * (1 - f) + b[k + 1] * f;
  }
  function poseAgent(ag, t) {
    var P = ag.pins;
    lerpKeys(ag.keys.base, t, P);
    var cx = (P[0] + P[2] + P[4]) / 3, cy = (P[1] + P[3] + P[5]) / 3;
    var Rb = Math.hypot(P[0] - cx, P[1] - cy), yaw = Math.atan2(P[1] - cy, P[0] - cx);
    [ag.envelope, ag.edges].forEach(function (m) {
      m.position.set(cx, cy, B.z); m.rotation.set(0, 0, yaw); m.scale.set(Rb, Rb, FX.base_height_mm);
    });
    ag.top.position.set(cx, cy, baseTop - 30); ag.top.rotation.set(0, 0, yaw); ag.top.scale.set(Rb * 1.12, Rb * 1.12, 30);
    var legR = Math.max(B.pin_r * 1.4, 10);
    ag.legs.forEach(function (m, j) {
      m.position.set(P[2 * j], P[2 * j + 1], (B.z + baseTop) / 2);
      m.rotation.set(Math.PI / 2, 0, 0);
      m.scale.set(legR, baseTop - B.z, legR);
    });
    // the head: parked keys stand over the base's centre
    var ab = around(ag.keys.head, t), a = ab[0], b = ab[1], f = ab[2];
    var ax = a[1] ? cx : a[2], ay = a[1] ? cy : a[3], bx = b[1] ? cx : b[2], by = b[1] ? cy : b[3];
    ag.headP.set(ax * (1 - f) + bx * f, ay * (1 - f) + by * f, a[4] * (1 - f) + b[4] * f);
    var dy = b[5] - a[5];
    dy = Math.atan2(Math.sin(dy), Math.cos(dy));
    ag.yaw = a[5] + f * dy;
    ag.head.position.set(ag.headP.x, ag.headP.y, ag.headP.z - FX.head_height_mm);
    ag.head.rotation.set(0, 0, ag.yaw);
    var A = new THREE.Vector3(cx, cy, baseTop), Bp = new THREE.Vector3(ag.headP.x, ag.headP.y, ag.headP.z - FX.head_height_mm - FX.pkm_radius_mm * 0.5);
    var d = new THREE.Vector3().subVectors(Bp, A), L = Math.max(d.length(), 1e-6), r = FX.pkm_radius_mm;
    ag.pkm.position.addVectors(A, Bp).multiplyScalar(0.5);
    ag.pkm.quaternion.setFromUnitVectors(Y, d.divideScalar(L));
    ag.pkm.scale.set(r, L, r);
    ag.pkmEnds[0].position.copy(A); ag.pkmEnds[1].position.copy(Bp);
    ag.pkmEnds.forEach(function (m) { m.scale.setScalar(r); });
  }

  // --- labels --------------------------------------------------------------------------------
  function label(text, colour) {
    var el = document.createElement('div');
    el.className = 'label';
    el.textContent = text;
    if (colour) el.style.borderColor = colour;
    document.getElementById('labels').appendChild(el);
    return el;
  }
  var armLabel = label(S.robot.name === 'robot' ? 'robot' : S.robot.name), holeLabel = label(''), clearLabel = label('');
  clearLabel.classList.add('warn');
  var sv = new THREE.Vector3();
  function place(el, p, dy) {
    sv.copy(p).project(camera);
    var w = renderer.domElement.clientWidth, hgt = renderer.domElement.clientHeight;
    if (sv.z > 1 || sv.z < -1) { el.style.display = 'none'; return; }
    el.style.display = '';
    el.style.transform = 'translate(' + Math.round((sv.x + 1) / 2 * w) + 'px,' + Math.round((1 - sv.y) / 2 * hgt + (dy || 0)) + 'px)';
  }

  // --- the least clearance -------------------------------------------------------------------
  var CL = S.clearance, active = CL;
  function targetMeshes(tg, agentOf) {
    if (!tg) return [];
    if (tg.kind === 'sheet') return [sheetMesh];
    if (tg.kind === 'plate') return [plate];
    if (tg.kind === 'body' && bodyMeshes[tg.body]) return [bodyMeshes[tg.body]];
    if (tg.kind.indexOf('agent-') === 0 && agents[tg.agent]) {
      var ag = agents[tg.agent];
      return tg.kind === 'agent-head' ? [ag.head] : tg.kind === 'agent-pkm' ? [ag.pkm].concat(ag.pkmEnds) : [ag.envelope, ag.top];
    }
    return [];
  }
  var highlighted = [];
  function setHighlight(on) {
    highlighted.forEach(function (m) { m.material.emissive.setHex(0x000000); });
    highlighted = [];
    if (!on || !active) return;
    var ms = targetMeshes({ kind: 'body', body: active.body }).concat(targetMeshes(active.target));
    ms.forEach(function (m) { m.material.emissive.setHex(0xd0001a); m.material.emissiveIntensity = 0.85; });
    highlighted = ms;
  }
  function highlightPin(on) {
    if (!active || active.target.kind !== 'pin') return;
    var i = pinIndex[active.target.pin[0] + ',' + active.target.pin[1]];
    if (i !== undefined) { pinMesh.setColorAt(i, new THREE.Color(on ? 0xd0001a : 0xc7ccd3)); pinMesh.instanceColor.needsUpdate = true; }
  }

  // --- the state at a time -------------------------------------------------------------------
  var tNow = 0, playing = false, speed = 1, follow = null, last = null, dirty = true;
  var slider = document.getElementById('time'), tLabel = document.getElementById('t-label');
  var segLabel = document.getElementById('seg-label'), agentLabel = document.getElementById('agent-label');
  slider.max = String(T_END);
  var tcpV = new THREE.Vector3(), zTool = new THREE.Vector3();
  var KIND = ['home move', 'transfer', 'stroke'];
  function agentText(i, t) {  // the last activity begun that has not ended; else parked
    var rows = S.agents[i].activity, now = null;
    for (var k = 0; k < rows.length && rows[k][0] <= t; k++) if (t <= rows[k][1]) now = rows[k];
    return 'agent ' + (i + 1) + ': ' + (now ? now[2] : 'parked');
  }
  function setTime(t) {
    tNow = Math.min(Math.max(t, 0), T_END);
    qAt(tNow, qNow);
    fk(qNow, frameMats);
    for (var k = 0; k < 8; k++) { frameObjs[k].matrix.copy(frameMats[k]); frameObjs[k].matrixWorldNeedsUpdate = true; }
    var changed = false;
    for (var h = 0; h < NH; h++) {
      var s = holeStateAt(h, tNow);
      if (s !== holeState[h]) { holeState[h] = s; holeMesh.setColorAt(h, HOLE_COLOURS[s]); changed = true; }
    }
    if (changed) holeMesh.instanceColor.needsUpdate = true;
    agents.forEach(function (ag) { if (ag) poseAgent(ag, tNow); });
    var near = active && Math.abs(tNow - active.time_s) <= S.clearance_window_s;
    setHighlight(near);
    highlightPin(near);
    var e = frameMats[7].elements;
    tcpV.set(e[12], e[13], e[14]);
    zTool.set(e[8], e[9], e[10]);
    slider.value = String(tNow);
    tLabel.textContent = 't = ' + tNow.toFixed(3) + ' s of ' + T_END.toFixed(2) + ' s';
    var seg = segKindAt(tNow);
    var hole = seg && seg[3] >= 0 ? H.ids[seg[3]] : '';
    segLabel.textContent = !seg ? '' : (tNow > seg[1] ? 'robot waiting' + (hole ? ' after ' + hole : '') :
      KIND[seg[2]] + (hole ? (seg[2] === 2 ? ' drilling ' : ' from ') + hole : ''));
    agentLabel.textContent = agents.map(function (ag, i) { return ag ? agentText(i, tNow) : 'agent ' + (i + 1) + ': not used'; }).join('\n');
    holeLabel.textContent = seg && seg[2] === 2 && tNow <= seg[1] ? hole : '';
    clearLabel.textContent = near ? 'least clearance ' + active.min_mm.toFixed(2) + ' mm: ' + active.body + ' to ' + active.obstacle : '';
  }
  function applyFollow() {
    if (follow !== 'drill') return;
    var target = tcpV.clone().addScaledVector(zTool, 10);
    // beside the spindle, on the side away from the wrist (frame 5's origin), looking down the drill
    var e5 = frameMats[5].elements, away = new THREE.Vector3(tcpV.x - e5[12], tcpV.y - e5[13], tcpV.z - e5[14]);
    away.addScaledVector(zTool, -away.dot(zTool));
    if (away.lengthSq() < 1e-6) away.set(1, 0, 0).addScaledVector(zTool, -zTool.x);
    away.normalize();
    camera.position.copy(tcpV).addScaledVector(zTool, -330).addScaledVector(away, 430);
    controls.target.copy(target);
    camera.up.set(0, 0, 1);
    controls.update();
  }
  var labelPoint = new THREE.Vector3();
  function draw() {
    applyFollow();
    renderer.render(scene, camera);
    place(armLabel, new THREE.Vector3().setFromMatrixPosition(frameMats[0]), -14);
    agents.forEach(function (ag) { if (!ag) return; labelPoint.set((ag.pins[0] + ag.pins[2] + ag.pins[4]) / 3, (ag.pins[1] + ag.pins[3] + ag.pins[5]) / 3, B.z + FX.base_height_mm * 0.45); place(ag.label, labelPoint, 0); });
    place(holeLabel, tcpV, -26);
    holeLabel.style.visibility = holeLabel.textContent ? 'visible' : 'hidden';
    place(clearLabel, tcpV, 18);
    clearLabel.style.visibility = clearLabel.textContent ? 'visible' : 'hidden';
  }

  // --- camera presets ------------------------------------------------------------------------
  var box = new THREE.Box3().setFromObject(sheetMesh);
  box.expandByPoint(new THREE.Vector3().setFromMatrixPosition(BASE));
  S.agents.forEach(function (A) { A.base.forEach(function (k) { for (var j = 0; j < 3; j++) box.expandByPoint(new THREE.Vector3(k[1 + 2 * j], k[2 + 2 * j], B.z)); }); });
  var centre = new THREE.Vector3(), size = new THREE.Vector3();
  box.getCenter(centre);
  box.getSize(size);
  var radius = size.length() / 2;
  sun.position.set(centre.x - 0.6 * radius, centre.y - 1.2 * radius, centre.z + 2.0 * radius); sun.target.position.copy(centre);
  fill.position.set(centre.x + 1.2 * radius, centre.y + 0.8 * radius, centre.z + 0.6 * radius); fill.target.position.copy(centre);
  var PRESETS = {
    iso: [-0.75, -1.45, 0.75], front: [0, -1.9, 0.12], side: [-1.9, 0, 0.12], top: [0, -0.001, 1.9], drill: null
  };
  function preset(name) {
    follow = null;
    var v = PRESETS[name];
    document.querySelectorAll('[data-view]').forEach(function (b) { b.classList.toggle('on', b.dataset.view === name); });
    if (!v) { follow = 'drill'; applyFollow(); return; }
    var d = radius * 2.1;
    camera.position.set(centre.x + v[0] * d, centre.y + v[1] * d, centre.z + v[2] * d);
    controls.target.copy(centre);
    controls.update();
  }
  controls.addEventListener('start', function () { if (follow) { follow = null; document.querySelectorAll('[data-view]').forEach(function (b) { b.classList.remove('on'); }); } });

  function resize() {
    var w = view.clientWidth, h = view.clientHeight;
    renderer.setSize(w, h, true);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
  }
  window.addEventListener('resize', function () { resize(); draw(); });

  // --- controls ------------------------------------------------------------------------------
  var playBtn = document.getElementById('play');
  function setPlaying(p) {
    playing = p && tNow < T_END;
    playBtn.textContent = playing ? 'Pause' : 'Play';
    if (!playing) writeHash();
  }
  function writeHash() {
    try { history.replaceState(null, '', '#t=' + tNow.toFixed(3)); } catch (e) { /* a sandboxed frame */ }
  }
  playBtn.addEventListener('click', function () { if (tNow >= T_END) setTime(0); setPlaying(!playing); });
  document.getElementById('speed').addEventListener('change', function (ev) { speed = parseFloat(ev.target.value); });
  slider.addEventListener('input', function () { setPlaying(false); setTime(parseFloat(slider.value)); draw(); writeHash(); });
  document.querySelectorAll('[data-view]').forEach(function (b) { b.addEventListener('click', function () { preset(b.dataset.view); draw(); }); });
  // Keys: space plays or pauses; the arrows step one frame back or on (with shift: one second).
  window.addEventListener('keydown', function (ev) {
    if (ev.target && /INPUT|SELECT|BUTTON/.test(ev.target.tagName) && ev.key === ' ') return;
    if (ev.key === ' ') { ev.preventDefault(); if (tNow >= T_END) setTime(0); setPlaying(!playing); dirty = true; }
    else if (ev.key === 'ArrowRight' || ev.key === 'ArrowLeft') {
      var i = frameAt(tNow), fwd = ev.key === 'ArrowRight';
      var t = ev.shiftKey ? tNow + (fwd ? 1 : -1) : (fwd ? FT[Math.min(i + 1, NF - 1)] : (FT[i] < tNow ? FT[i] : FT[Math.max(i - 1, 0)]));
      setPlaying(false); setTime(t); writeHash(); dirty = true;
    }
  });
  function jump(rec) { active = rec; setPlaying(false); setTime(rec.time_s); writeHash(); draw(); }
  var clBtn = document.getElementById('least');
  if (CL) {
    clBtn.addEventListener('click', function () { jump(CL); });
    document.getElementById('clear-text').textContent = 'least clearance ' + CL.min_mm.toFixed(2) + ' mm at t = ' +
      CL.time_s.toFixed(3) + ' s: ' + CL.body + ' to ' + CL.obstacle + (S.required_clearance_mm !== null ? ' (required ' + S.required_clearance_mm + ' mm)' : '');
    var list = document.getElementById('clear-list');
    CL.by_obstacle.forEach(function (r) {
      var li = document.createElement('li'), bt = document.createElement('button');
      bt.textContent = r.min_mm.toFixed(1) + ' mm';
      bt.title = 'jump to t = ' + r.time_s.toFixed(3) + ' s';
      bt.addEventListener('click', function () { jump(r); });
      li.appendChild(bt);
      li.appendChild(document.createTextNode(' ' + r.kind + ': ' + r.body + ' to ' + r.obstacle));
      list.appendChild(li);
    });
  } else {
    clBtn.disabled = true;
    document.getElementById('clear-text').textContent = 'no clearance record in the plan';
  }

  // The timeline strip under the slider: strokes, waits and the least-clearance instant.
  (function strip() {
    var cv = document.getElementById('strip'), ctx = cv.getContext('2d'), w = cv.width, h = cv.height;
    ctx.fillStyle = '#dde3ea'; ctx.fillRect(0, 0, w, h);
    S.segments.forEach(function (s) {
      ctx.fillStyle = s[2] === 2 ? '#d4380d' : '#2f6fd6';
      var x0 = s[0] / T_END * w, x1 = s[1] / T_END * w;
      ctx.fillRect(x0, s[2] === 2 ? 2 : 7, Math.max(x1 - x0, 1), s[2] === 2 ? 10 : 4);
    });
    if (CL) { ctx.fillStyle = '#d0001a'; ctx.fillRect(CL.time_s / T_END * w - 1, 0, 3, h); }
  })();

  // Drawn on demand (a time, camera or size change; every frame while playing): a still page costs nothing.
  controls.addEventListener('change', function () { dirty = true; });
  function tick(now) {
    if (playing && last !== null) {
      setTime(tNow + (now - last) / 1000 * speed);
      if (tNow >= T_END) setPlaying(false);
      dirty = true;
    }
    last = now;
    if (dirty) { dirty = false; draw(); }
    requestAnimationFrame(tick);
  }
  function fromHash() {
    var m = /(?:^#|&)t=([0-9.eE+-]+)/.exec(location.hash);
    return m && isFinite(parseFloat(m[1])) ? parseFloat(m[1]) : null;
  }
  window.addEventListener('hashchange', function () { var t = fromHash(); if (t !== null && Math.abs(t - tNow) > 1e-4) { setPlaying(false); setTime(t); draw(); } });

  /** Screen rectangles [x0, y0, x1, y1] (CSS px) of the arm's bodies and of the overlays, for the tests. */
  function screenRects() {
    var w = renderer.domElement.clientWidth, h = renderer.domElement.clientHeight, bb = new THREE.Box3(), r = [1e9, 1e9, -1e9, -1e9];
    Object.keys(bodyMeshes).forEach(function (n) {
      bb.setFromObject(bodyMeshes[n]);
      for (var i = 0; i < 8; i++) {
        sv.set(i & 1 ? bb.max.x : bb.min.x, i & 2 ? bb.max.y : bb.min.y, i & 4 ? bb.max.z : bb.min.z).project(camera);
        var x = (sv.x + 1) / 2 * w, y = (1 - sv.y) / 2 * h;
        r[0] = Math.min(r[0], x); r[1] = Math.min(r[1], y); r[2] = Math.max(r[2], x); r[3] = Math.max(r[3], y);
      }
    });
    var holes = [];
    for (var k = 0; k < NH; k++) { sv.fromArray(H.p[k]).project(camera); holes.push([(sv.x + 1) / 2 * w, (1 - sv.y) / 2 * h, holeState[k]]); }
    var overlays = Array.prototype.map.call(document.querySelectorAll('.overlay, .label'), function (el) {
      var b = el.getBoundingClientRect(); return [b.left, b.top, b.right, b.bottom];
    });
    return { arm: r, holes: holes, overlays: overlays };
  }

  resize();
  var vm = /(?:^#|&)view=(\w+)/.exec(location.hash);
  preset(vm && PRESETS.hasOwnProperty(vm[1]) ? vm[1] : 'iso');
  var t0 = fromHash();
  setTime(t0 === null ? 0 : t0);
  draw();
  var gl = renderer.getContext();
  status.ready_ms = Math.round(performance.now());
  /** The page's state now: the time, the arm's TCP and drill axis by the page's own FK, the joint
   * angles, the agents' heads and base pins, screen rectangles (read by the tests). */
  function state() {
    return { t: tNow, frames: NF, tcp: [tcpV.x, tcpV.y, tcpV.z], axis: [zTool.x, zTool.y, zTool.z],
      q: Array.prototype.slice.call(qNow), screen: screenRects(), errors: status.errors.slice(),
      agents: agents.map(function (ag) { return ag && { head: [ag.headP.x, ag.headP.y, ag.headP.z], pins: Array.prototype.slice.call(ag.pins) }; }) };
  }
  var s0 = state();
  for (var key in s0) status[key] = s0[key];
  status.ok = status.errors.length === 0;
  status.renderer = gl.getParameter(gl.VERSION);
  report();
  window.coordplanView = { setTime: function (t) { setTime(t); draw(); }, preset: preset, status: status, state: state };
  requestAnimationFrame(tick);
})();
