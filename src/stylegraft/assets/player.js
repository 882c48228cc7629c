// stylegraft report player: skeletons side by side in one WebGL canvas, one viewport per clip.
// Plain WebGL 1, no libraries and no network: the scene is the JSON in #scene-data.
// Units: every clip is scaled to its own size (1 = its largest extent), Y up, facing +Z, the
// floor at y = 0. Bones are screen-space quads, joints round points, the grid world-fixed lines.
(function () {
  "use strict";
  var scene = JSON.parse(document.getElementById("scene-data").textContent);
  var canvas = document.getElementById("player-canvas");
  var playBtn = document.getElementById("player-play");
  var scrub = document.getElementById("player-scrub");
  var timeLabel = document.getElementById("player-time");
  var speedSel = document.getElementById("player-speed");
  var followBox = document.getElementById("player-follow");
  var status = document.getElementById("player-status");
  var BG = [0.969, 0.965, 0.949];
  var GRID = [0.80, 0.79, 0.76];
  var BONE = [0.27, 0.28, 0.31];
  var FOV = 35 * Math.PI / 180;

  function decode(b64, Type) {
    var bin = atob(b64), u8 = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) u8[i] = bin.charCodeAt(i);
    return new Type(u8.buffer);
  }

  var clips = scene.clips.map(function (c) {
    var q = decode(c.positions, Int16Array), n = q.length / 3, pos = new Float32Array(q.length);
    for (var i = 0; i < n; i++) {
      for (var a = 0; a < 3; a++) {
        pos[3 * i + a] = c.lo[a] + (q[3 * i + a] + 32767) * (c.hi[a] - c.lo[a]) / 65534;
      }
    }
    return {title: c.title, fps: c.fps, frames: c.frames, points: c.points, parents: c.parents,
            colour: c.colour, bone: c.bone, joints: c.joints, pos: pos,
            follow: decode(c.follow, Float32Array), centre: c.centre, radius: c.radius};
  });
  var duration = Math.max.apply(null, clips.map(function (c) { return (c.frames - 1) / c.fps; }));
  var state = {playing: true, t: 0, speed: 1, az: -Math.PI / 2, el: 0.24, zoom: 1, follow: true,
               frames: 0};
  var api = {state: state, duration: duration, ready: false, webgl: false};
  window.stylegraftPlayer = api;

  scrub.max = String(duration);
  scrub.step = String(1 / Math.max.apply(null, clips.map(function (c) { return c.fps; })));

  var gl = canvas.getContext("webgl", {antialias: true, preserveDrawingBuffer: true}) ||
           canvas.getContext("experimental-webgl", {preserveDrawingBuffer: true});
  if (!gl) {
    status.textContent = "This browser has no WebGL: the 3D player cannot run (the numbers and plots below are unaffected).";
    api.ready = true;
    return;
  }
  api.webgl = true;

  var VS = "attribute vec3 a_pos; attribute vec3 a_col; attribute float a_size;" +
           "varying vec3 v_col; void main() { gl_Position = vec4(a_pos, 1.0);" +
           "gl_PointSize = a_size; v_col = a_col; }";
  var FS = "precision mediump float; varying vec3 v_col; uniform float u_round;" +
           "void main() { if (u_round > 0.5) { vec2 d = gl_PointCoord - vec2(0.5);" +
           "if (dot(d, d) > 0.25) discard; } gl_FragColor = vec4(v_col, 1.0); }";
  function shader(type, src) {
    var s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  }
  var prog = gl.createProgram();
  gl.attachShader(prog, shader(gl.VERTEX_SHADER, VS));
  gl.attachShader(prog, shader(gl.FRAGMENT_SHADER, FS));
  gl.linkProgram(prog);
  gl.useProgram(prog);
  var aPos = gl.getAttribLocation(prog, "a_pos"), aCol = gl.getAttribLocation(prog, "a_col");
  var aSize = gl.getAttribLocation(prog, "a_size"), uRound = gl.getUniformLocation(prog, "u_round");
  var buf = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, buf);
  gl.enableVertexAttribArray(aPos);
  gl.enableVertexAttribArray(aCol);
  gl.enableVertexAttribArray(aSize);
  gl.vertexAttribPointer(aPos, 3, gl.FLOAT, false, 28, 0);
  gl.vertexAttribPointer(aCol, 3, gl.FLOAT, false, 28, 12);
  gl.vertexAttribPointer(aSize, 1, gl.FLOAT, false, 28, 24);
  gl.enable(gl.DEPTH_TEST);
  gl.enable(gl.SCISSOR_TEST);
  var pointRange = gl.getParameter(gl.ALIASED_POINT_SIZE_RANGE);

  // camera: eye on a sphere around the followed point; returns a projector to NDC
  function camera(c, f, aspect) {
    var fx = state.follow ? c.follow[2 * f] : c.follow[0], fz = state.follow ? c.follow[2 * f + 1] : c.follow[1];
    var tx = fx + c.centre[0], ty = c.centre[1], tz = fz + c.centre[2];
    var half = Math.min(FOV / 2, Math.atan(Math.tan(FOV / 2) * aspect));
    var dist = state.zoom * 1.05 * c.radius / Math.sin(half);
    var ce = Math.cos(state.el);
    var bx = ce * Math.sin(state.az), by = Math.sin(state.el), bz = ce * Math.cos(state.az);
    var ex = tx + dist * bx, ey = ty + dist * by, ez = tz + dist * bz;
    var rl = Math.hypot(bz, bx) || 1, rx = bz / rl, ry = 0, rz = -bx / rl; // up x back
    var ux = by * rz - bz * ry, uy = bz * rx - bx * rz, uz = bx * ry - by * rx; // back x right
    var fy = 1 / Math.tan(FOV / 2), near = dist * 0.05, far = dist * 4;
    return {x: fx, z: fz, proj: function (px, py, pz, out) {
      var dx = px - ex, dy = py - ey, dz = pz - ez;
      var cx = dx * rx + dy * ry + dz * rz, cy = dx * ux + dy * uy + dz * uz;
      var cz = -(dx * bx + dy * by + dz * bz);
      if (cz < near) { out[3] = 0; return out; }
      out[0] = fy / aspect * cx / cz;
      out[1] = fy * cy / cz;
      out[2] = Math.min(0.999, (cz - near) / (far - near) * 2 - 1);
      out[3] = 1;
      return out;
    }};
  }

  var verts = new Float32Array(1 << 16);
  var nverts = 0;
  function push(x, y, z, col, size) {
    if ((nverts + 1) * 7 > verts.length) {
      var bigger = new Float32Array(verts.length * 2);
      bigger.set(verts);
      verts = bigger;
    }
    var o = nverts * 7;
    verts[o] = x; verts[o + 1] = y; verts[o + 2] = z;
    verts[o + 3] = col[0]; verts[o + 4] = col[1]; verts[o + 5] = col[2]; verts[o + 6] = size;
    nverts++;
  }
  function flush(mode, round) {
    if (!nverts) return;
    gl.bufferData(gl.ARRAY_BUFFER, verts.subarray(0, nverts * 7), gl.STREAM_DRAW);
    gl.uniform1f(uRound, round ? 1 : 0);
    gl.drawArrays(mode, 0, nverts);
    nverts = 0;
  }
  function fade(col, t) {
    return [col[0] + (BG[0] - col[0]) * t, col[1] + (BG[1] - col[1]) * t, col[2] + (BG[2] - col[2]) * t];
  }

  var A = [0, 0, 0, 0], B = [0, 0, 0, 0], P = [];
  function drawClip(c, f, vw, vh) {
    var cam = camera(c, f, vw / vh);
    var dpr = window.devicePixelRatio || 1;
    // grid: world-fixed lines inside a disk around the followed point
    var step = 0.125, r = 1.6 * c.radius;
    for (var axis = 0; axis < 2; axis++) {
      var cc = axis === 0 ? cam.x : cam.z, co = axis === 0 ? cam.z : cam.x;
      for (var k = Math.ceil((cc - r) / step); k <= Math.floor((cc + r) / step); k++) {
        var v = k * step, half = Math.sqrt(Math.max(r * r - (v - cc) * (v - cc), 0));
        if (axis === 0) { cam.proj(v, 0, co - half, A); cam.proj(v, 0, co + half, B); }
        else { cam.proj(co - half, 0, v, A); cam.proj(co + half, 0, v, B); }
        if (A[3] && B[3]) { push(A[0], A[1], A[2], GRID, 1); push(B[0], B[1], B[2], GRID, 1); }
      }
    }
    flush(gl.LINES, false);
    var base = f * c.points * 3, zmin = 1e9, zmax = -1e9;
    for (var i = 0; i < c.points; i++) {
      var p = P[i] || (P[i] = [0, 0, 0, 0]);
      cam.proj(c.pos[base + 3 * i], c.pos[base + 3 * i + 1], c.pos[base + 3 * i + 2], p);
      if (p[3]) { zmin = Math.min(zmin, p[2]); zmax = Math.max(zmax, p[2]); }
    }
    var zs = Math.max(zmax - zmin, 1e-6);
    var lw = Math.max(1.5, vh / 160) * dpr;
    for (i = 0; i < c.points; i++) {
      var j = c.parents[i];
      if (j < 0) continue;
      var a = P[j], b = P[i];
      if (!a[3] || !b[3]) continue;
      var col = fade(c.bone[i] || BONE, ((a[2] + b[2]) / 2 - zmin) / zs * 0.4);
      var w = (c.bone[i] ? lw : lw * 0.7) / 2;
      var dx = (b[0] - a[0]) * vw, dy = (b[1] - a[1]) * vh, len = Math.hypot(dx, dy) || 1;
      var nx = -dy / len * w * 2 / vw, ny = dx / len * w * 2 / vh;
      push(a[0] + nx, a[1] + ny, a[2], col, 1); push(a[0] - nx, a[1] - ny, a[2], col, 1);
      push(b[0] + nx, b[1] + ny, b[2], col, 1);
      push(b[0] + nx, b[1] + ny, b[2], col, 1); push(a[0] - nx, a[1] - ny, a[2], col, 1);
      push(b[0] - nx, b[1] - ny, b[2], col, 1);
    }
    flush(gl.TRIANGLES, false);
    var ps = Math.min(pointRange[1], Math.max(3, vh / 90) * dpr);
    for (i = 0; i < c.joints; i++) {
      if (!P[i][3]) continue;
      var jc = c.colour[i];
      push(P[i][0], P[i][1], P[i][2] - 0.002, fade(jc || BONE, (P[i][2] - zmin) / zs * 0.4), jc ? ps : ps * 0.7);
    }
    flush(gl.POINTS, true);
  }

  function frameOf(c, t) {
    return Math.round(t * c.fps) % c.frames;
  }
  api.frameOf = function (i) { return frameOf(clips[i], state.t); };

  function resize() {
    var dpr = window.devicePixelRatio || 1;
    var w = Math.max(1, Math.round(canvas.clientWidth * dpr)), h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  }

  function draw() {
    resize();
    var n = clips.length, W = canvas.width, H = canvas.height;
    for (var i = 0; i < n; i++) {
      var x0 = Math.round(i * W / n), x1 = Math.round((i + 1) * W / n);
      gl.viewport(x0, 0, x1 - x0, H);
      gl.scissor(x0, 0, x1 - x0, H);
      gl.clearColor(BG[0], BG[1], BG[2], 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      drawClip(clips[i], frameOf(clips[i], state.t), x1 - x0, H);
    }
    state.frames++;
    timeLabel.textContent = state.t.toFixed(2) + " s / " + duration.toFixed(2) + " s";
    scrub.value = String(state.t);
  }

  function setPlaying(on) {
    state.playing = on;
    playBtn.textContent = on ? "Pause" : "Play";
    playBtn.setAttribute("aria-pressed", on ? "true" : "false");
  }
  api.play = function () { setPlaying(true); };
  api.pause = function () { setPlaying(false); };
  api.seek = function (t) { state.t = Math.max(0, Math.min(duration, t)); draw(); };

  playBtn.addEventListener("click", function () { setPlaying(!state.playing); });
  scrub.addEventListener("input", function () { state.t = parseFloat(scrub.value) || 0; draw(); });
  speedSel.addEventListener("change", function () { state.speed = parseFloat(speedSel.value) || 1; });
  followBox.addEventListener("change", function () { state.follow = followBox.checked; draw(); });
  document.getElementById("player-side").addEventListener("click", function () {
    state.az = -Math.PI / 2; state.el = 0.24; draw();
  });
  document.getElementById("player-front").addEventListener("click", function () {
    state.az = 0; state.el = 0.24; draw();
  });
  var drag = null;
  canvas.addEventListener("pointerdown", function (e) {
    drag = {x: e.clientX, y: e.clientY};
    if (canvas.setPointerCapture) canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", function (e) {
    if (!drag) return;
    state.az -= (e.clientX - drag.x) * 0.01;
    state.el = Math.max(-0.2, Math.min(1.5, state.el + (e.clientY - drag.y) * 0.01));
    drag = {x: e.clientX, y: e.clientY};
    draw();
  });
  canvas.addEventListener("pointerup", function () { drag = null; });
  canvas.addEventListener("pointercancel", function () { drag = null; });
  canvas.addEventListener("wheel", function (e) {
    e.preventDefault();
    state.zoom = Math.max(0.2, Math.min(5, state.zoom * Math.exp(e.deltaY * 0.001)));
    draw();
  }, {passive: false});
  canvas.addEventListener("dblclick", function () { state.zoom = 1; state.az = -Math.PI / 2; state.el = 0.24; draw(); });
  document.addEventListener("keydown", function (e) {
    if (e.code === "Space" && e.target === document.body) { e.preventDefault(); setPlaying(!state.playing); }
  });

  var last = null;
  function tick(now) {
    if (last !== null && state.playing) {
      state.t += Math.min(0.25, (now - last) / 1000) * state.speed;
      if (state.t > duration) state.t = duration > 0 ? state.t % duration : 0;
    }
    last = now;
    draw();
    window.requestAnimationFrame(tick);
  }
  setPlaying(true);
  draw();
  api.ready = true;
  window.requestAnimationFrame(tick);
})();
