/* cooplift replay: a small canvas renderer for the scene of one run.
 *
 * Reads the JSON scene written by cooplift.report.html (element #replay-data:
 * layers of polylines/points per frame, static paths, growing trails, in
 * world metres) and draws it with an orthographic projection that the user
 * orbits (drag), zooms (wheel), plays, pauses (button or space) and scrubs
 * (slider).  No libraries, no network: the report opens offline.
 *
 * window.coopliftReplay exposes the state (frame, playing, yaw, pitch,
 * draws) for the browser test.
 */
(function () {
  "use strict";

  function el(id) {
    return document.getElementById(id);
  }

  function start() {
    var holder = el("replay-data");
    var canvas = el("replay-canvas");
    if (!holder || !canvas) {
      return;
    }
    var scene = JSON.parse(holder.textContent);
    var ctx = canvas.getContext("2d");
    var slider = el("replay-slider");
    var button = el("replay-play");
    var label = el("replay-time");
    var nFrames = scene.time.length;
    var lo = scene.bounds[0];
    var hi = scene.bounds[1];
    var centre = [0, 1, 2].map(function (i) { return 0.5 * (lo[i] + hi[i]); });
    var planar = scene.dim === 2;
    // the size the view must hold: the plane's larger side, or the box's diagonal
    var span = planar
      ? 1.1 * Math.max(hi[0] - lo[0], hi[1] - lo[1])
      : Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
    span = Math.max(span, 1e-6);

    var state = {
      frame: 0,
      playing: false,
      yaw: planar ? 0.0 : -0.6,
      pitch: planar ? 0.0 : 0.45,
      zoom: 1.0,
      draws: 0,
      frames: nFrames
    };
    window.coopliftReplay = state;

    // world point -> the renderer's frame: (right, depth, up).  Planar scenes
    // live in z = 0 with y up; teams have z up.
    function toView(p) {
      var x = p[0] - centre[0];
      var y = p[1] - centre[1];
      var z = p[2] - centre[2];
      if (planar) {
        return [x, -z, y];
      }
      return [x, y, z];
    }

    function project(p) {
      var v = toView(p);
      var cy = Math.cos(state.yaw);
      var sy = Math.sin(state.yaw);
      var cp = Math.cos(state.pitch);
      var sp = Math.sin(state.pitch);
      var right = v[0] * cy - v[1] * sy;
      var depth = v[0] * sy + v[1] * cy;
      var up = v[2] * cp + depth * sp;
      var w = canvas.width;
      var h = canvas.height;
      var s = 0.9 * Math.min(w, h) / span * state.zoom;
      return [0.5 * w + s * right, 0.5 * h - s * up];
    }

    function valid(p) {
      return p !== null && p !== undefined && p[0] !== null && p[1] !== null && p[2] !== null;
    }

    function polyline(points, colour, width, dashed) {
      ctx.strokeStyle = colour;
      ctx.lineWidth = width;
      ctx.setLineDash(dashed ? [6, 4] : []);
      ctx.beginPath();
      var pen = false;
      for (var i = 0; i < points.length; i++) {
        var p = points[i];
        if (!valid(p)) {
          pen = false;
          continue;
        }
        var q = project(p);
        if (pen) {
          ctx.lineTo(q[0], q[1]);
        } else {
          ctx.moveTo(q[0], q[1]);
          pen = true;
        }
      }
      ctx.stroke();
      ctx.setLineDash([]);
    }

    function dots(points, colour, size) {
      ctx.fillStyle = colour;
      for (var i = 0; i < points.length; i++) {
        if (!valid(points[i])) {
          continue;
        }
        var q = project(points[i]);
        ctx.beginPath();
        ctx.arc(q[0], q[1], Math.max(1.5, 0.5 * size), 0, 2 * Math.PI);
        ctx.fill();
      }
    }

    function box() {
      var c = [];
      for (var i = 0; i < 8; i++) {
        c.push([i & 1 ? hi[0] : lo[0], i & 2 ? hi[1] : lo[1], i & 4 ? hi[2] : lo[2]]);
      }
      var edges = [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7],
                   [0, 4], [1, 5], [2, 6], [3, 7]];
      var pts = [];
      edges.forEach(function (e) { pts.push(c[e[0]], c[e[1]], null); });
      polyline(pts, "#d0d0d0", 1, false);
      // axis triad at the low corner
      var names = ["x", "y", "z"];
      var len = 0.15 * span;
      ctx.font = "12px sans-serif";
      for (var a = 0; a < (planar ? 2 : 3); a++) {
        var tip = lo.slice();
        tip[a] += len;
        polyline([lo, tip], "#777777", 1.5, false);
        var q = project(tip);
        ctx.fillStyle = "#555555";
        ctx.fillText(names[a], q[0] + 3, q[1] - 3);
      }
    }

    function layerFrame(layer, f) {
      var n = layer.points;
      return layer.data.slice(f * n, (f + 1) * n);
    }

    function draw() {
      var f = state.frame;
      ctx.fillStyle = "#ffffff";
      ctx.fillRect(0, 0, canvas.width, canvas.height);
      box();
      scene.layers.forEach(function (layer) {
        var pts;
        if (layer.static) {
          pts = layer.data;
        } else if (layer.trail) {
          pts = layer.data.slice(0, f + 1);
        } else {
          pts = layerFrame(layer, f);
        }
        if (layer.kind === "points") {
          dots(pts, layer.color, layer.width);
        } else {
          polyline(pts, layer.color, layer.width, layer.dashed);
        }
      });
      ctx.fillStyle = "#222222";
      ctx.font = "14px sans-serif";
      ctx.fillText(scene.title + "   t = " + scene.time[f].toFixed(2) + " s", 10, 20);
      slider.value = String(f);
      label.textContent = scene.time[f].toFixed(2) + " s";
      state.draws += 1;
    }

    // --- playback: real time, looping
    var last = null;
    var clock = 0.0;
    function tick(now) {
      if (!state.playing) {
        last = null;
        return;
      }
      if (last !== null) {
        clock += (now - last) / 1000.0;
      }
      last = now;
      var t0 = scene.time[0];
      var t1 = scene.time[nFrames - 1];
      if (t0 + clock > t1) {
        clock = 0.0;
      }
      var f = state.frame;
      while (f + 1 < nFrames && scene.time[f + 1] <= t0 + clock) {
        f += 1;
      }
      if (scene.time[f] > t0 + clock) {
        f = 0;
      }
      if (f !== state.frame) {
        state.frame = f;
        draw();
      }
      window.requestAnimationFrame(tick);
    }

    function setPlaying(on) {
      state.playing = on && nFrames > 1;
      button.textContent = state.playing ? "Pause" : "Play";
      if (state.playing) {
        clock = scene.time[state.frame] - scene.time[0];
        window.requestAnimationFrame(tick);
      }
    }

    button.addEventListener("click", function () { setPlaying(!state.playing); });
    slider.max = String(nFrames - 1);
    slider.addEventListener("input", function () {
      setPlaying(false);
      state.frame = parseInt(slider.value, 10) || 0;
      draw();
    });
    document.addEventListener("keydown", function (ev) {
      if (ev.key === " " && ev.target === document.body) {
        ev.preventDefault();
        setPlaying(!state.playing);
      }
    });

    // --- orbit and zoom
    var drag = null;
    canvas.addEventListener("pointerdown", function (ev) {
      drag = [ev.clientX, ev.clientY, state.yaw, state.pitch];
      canvas.setPointerCapture(ev.pointerId);
    });
    canvas.addEventListener("pointermove", function (ev) {
      if (drag === null) {
        return;
      }
      state.yaw = drag[2] + 0.01 * (ev.clientX - drag[0]);
      state.pitch = Math.max(-1.55, Math.min(1.55, drag[3] + 0.01 * (ev.clientY - drag[1])));
      draw();
    });
    function release() {
      drag = null;
    }
    canvas.addEventListener("pointerup", release);
    canvas.addEventListener("pointercancel", release);
    canvas.addEventListener("wheel", function (ev) {
      ev.preventDefault();
      state.zoom = Math.max(0.2, Math.min(20, state.zoom * Math.exp(-0.001 * ev.deltaY)));
      draw();
    }, { passive: false });
    el("replay-reset").addEventListener("click", function () {
      state.yaw = planar ? 0.0 : -0.6;
      state.pitch = planar ? 0.0 : 0.45;
      state.zoom = 1.0;
      draw();
    });

    function fit() {
      var w = canvas.parentElement.clientWidth || 800;
      canvas.width = Math.max(320, Math.min(1000, w));
      canvas.height = Math.round(canvas.width * 0.62);
      draw();
    }
    window.addEventListener("resize", fit);
    fit();
  }

  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", start);
  } else {
    start();
  }
})();
