// The live view of `ahrs run --web`: reads the frames of /events (Server-Sent Events, one JSON
// object per frame, fields as live_frame_json() in firmware/run/web_server.cpp writes them) and
// draws the 3-D board (three.js), the horizon and heading, 30 s charts and the health counters.
'use strict';

(function () {
  const WINDOW_S = 30;  // chart span, seconds of sample time
  const view = {        // state that tests (and curious users, in the console) can read
    frames: 0, last: null, connected: false, webgl: false, errors: 0, info: null,
  };
  window.ahrsView = view;
  const $ = (id) => document.getElementById(id);

  // ---- history for the charts (ring of the last WINDOW_S seconds) ---------------------------
  const history = [];
  function remember(f) {
    if (history.length && f.t < history[history.length - 1].t) history.length = 0;  // a new run
    history.push({ t: f.t, rpy: f.rpy, rate: f.rate });
    while (history.length && history[0].t < f.t - WINDOW_S) history.shift();
  }

  // ---- 3-D view --------------------------------------------------------------------------------
  // World: NED mapped to three.js (y up): x_three = east, y_three = up, z_three = south, so that
  // north is into the screen. The board is drawn in its own FRD axes; its matrix is M * R(q_ned).
  let renderer = null, scene = null, camera = null, board = null;
  function setup3d() {
    const box = $('scene');
    if (typeof THREE === 'undefined') { $('nogl').hidden = false; return; }
    try {
      renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    } catch (e) {
      renderer = null;
    }
    if (!renderer || !renderer.getContext()) { $('nogl').hidden = false; return; }
    view.webgl = true;
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    renderer.setClearColor(0x1d2129);
    box.appendChild(renderer.domElement);
    scene = new THREE.Scene();
    camera = new THREE.PerspectiveCamera(40, 1, 0.1, 100);
    camera.position.set(1.2, 3.4, 8.2);  // south of the board, a little east and above
    camera.lookAt(0, 0, 0);
    scene.add(new THREE.AmbientLight(0xffffff, 0.55));
    const sun = new THREE.DirectionalLight(0xffffff, 0.7);
    sun.position.set(3, 8, 5);
    scene.add(sun);
    const grid = new THREE.GridHelper(10, 10, 0x556070, 0x333a44);
    grid.position.y = -1.6;
    scene.add(grid);
    // north marker on the ground
    const north = new THREE.Mesh(new THREE.ConeGeometry(0.25, 0.8, 16),
      new THREE.MeshLambertMaterial({ color: 0xd04040 }));
    north.rotation.x = -Math.PI / 2;
    north.position.set(0, -1.5, -4.5);
    scene.add(north);
    board = new THREE.Group();
    board.matrixAutoUpdate = false;
    const body = new THREE.Mesh(new THREE.BoxGeometry(3.0, 2.0, 0.3),
      new THREE.MeshLambertMaterial({ color: 0x2e7d5b }));
    board.add(body);
    const chip = new THREE.Mesh(new THREE.BoxGeometry(0.6, 0.6, 0.1),
      new THREE.MeshLambertMaterial({ color: 0x111111 }));
    chip.position.set(0.4, 0, -0.2);  // on the top side (-z in FRD)
    board.add(chip);
    const nose = new THREE.Mesh(new THREE.ConeGeometry(0.2, 0.6, 16),
      new THREE.MeshLambertMaterial({ color: 0xffc107 }));
    nose.rotation.z = -Math.PI / 2;  // cone along +x (forward)
    nose.position.set(1.8, 0, 0);
    board.add(nose);
    board.add(new THREE.AxesHelper(2.4));
    scene.add(board);
    resize3d();
    window.addEventListener('resize', resize3d);
  }
  function resize3d() {
    if (!renderer) return;
    const box = $('scene');
    const w = box.clientWidth || 400, h = box.clientHeight || 300;
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }
  function draw3d(f) {
    if (!renderer) return;
    if (f) {
      const [w, x, y, z] = f.q_ned;
      // R: body FRD -> NED (rows N, E, D)
      const r = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
      ];
      // M * R with M: x_three = E, y_three = -D, z_three = -N
      const e = r[1], u = r[2].map((v) => -v), s = r[0].map((v) => -v);
      board.matrix.set(e[0], e[1], e[2], 0, u[0], u[1], u[2], 0, s[0], s[1], s[2], 0, 0, 0, 0, 1);
      board.matrixWorldNeedsUpdate = true;
    }
    renderer.render(scene, camera);
  }

  // ---- horizon and heading ---------------------------------------------------------------------
  function drawHorizon(f) {
    const c = $('horizon'), g = c.getContext('2d');
    const W = c.width, H = c.height, tapeH = 40, cx = W / 2, cy = tapeH + (H - tapeH) / 2;
    const pxPerDeg = (H - tapeH) / 60;
    g.save();
    g.fillStyle = '#0e1116';
    g.fillRect(0, 0, W, H);
    g.beginPath();
    g.rect(0, tapeH, W, H - tapeH);
    g.clip();
    const roll = f ? f.rpy[0] : 0, pitch = f ? f.rpy[1] : 0;
    g.translate(cx, cy);
    g.rotate(-roll * Math.PI / 180);
    g.translate(0, pitch * pxPerDeg);
    g.fillStyle = '#3b7dd8';
    g.fillRect(-2 * W, -4 * H, 4 * W, 4 * H);
    g.fillStyle = '#7a5230';
    g.fillRect(-2 * W, 0, 4 * W, 4 * H);
    g.strokeStyle = '#ffffff';
    g.fillStyle = '#ffffff';
    g.lineWidth = 2;
    g.beginPath();
    g.moveTo(-2 * W, 0);
    g.lineTo(2 * W, 0);
    g.stroke();
    g.lineWidth = 1;
    g.font = '11px sans-serif';
    for (let p = -90; p <= 90; p += 10) {
      if (p === 0) continue;
      const yy = -p * pxPerDeg, half = p % 20 === 0 ? 40 : 22;
      g.beginPath();
      g.moveTo(-half, yy);
      g.lineTo(half, yy);
      g.stroke();
      if (p % 20 === 0) g.fillText(String(p), half + 4, yy + 4);
    }
    g.restore();
    // the aircraft symbol (fixed)
    g.strokeStyle = '#ffc107';
    g.lineWidth = 3;
    g.beginPath();
    g.moveTo(cx - 60, cy);
    g.lineTo(cx - 20, cy);
    g.lineTo(cx - 10, cy + 10);
    g.moveTo(cx + 60, cy);
    g.lineTo(cx + 20, cy);
    g.lineTo(cx + 10, cy + 10);
    g.stroke();
    g.beginPath();
    g.arc(cx, cy, 3, 0, 2 * Math.PI);
    g.stroke();
    // heading tape
    const hdg = f ? f.heading : 0, pxPerHdg = 4;
    g.fillStyle = '#0e1116';
    g.fillRect(0, 0, W, tapeH);
    g.strokeStyle = '#cfd6dd';
    g.fillStyle = '#cfd6dd';
    g.lineWidth = 1;
    g.font = '12px sans-serif';
    g.textAlign = 'center';
    const names = { 0: 'N', 90: 'E', 180: 'S', 270: 'W' };
    for (let d = Math.floor((hdg - 50) / 5) * 5; d <= hdg + 50; d += 5) {
      const x = cx + (d - hdg) * pxPerHdg, dd = ((d % 360) + 360) % 360;
      g.beginPath();
      g.moveTo(x, tapeH);
      g.lineTo(x, tapeH - (dd % 10 === 0 ? 12 : 6));
      g.stroke();
      if (dd % 30 === 0) g.fillText(names[dd] || String(dd), x, 16);
    }
    g.fillStyle = '#ffc107';
    g.beginPath();
    g.moveTo(cx, tapeH - 14);
    g.lineTo(cx - 6, tapeH - 24);
    g.lineTo(cx + 6, tapeH - 24);
    g.closePath();
    g.fill();
    g.textAlign = 'start';
  }

  // ---- charts ------------------------------------------------------------------------------------
  const COLORS = ['#ef5350', '#66bb6a', '#42a5f5'];
  function drawChart(id, key, names, fixedRange) {
    const c = $(id), g = c.getContext('2d');
    const W = c.width, H = c.height, L = 46, R = 8, T = 8, B = 22;
    g.fillStyle = '#0e1116';
    g.fillRect(0, 0, W, H);
    // the last WINDOW_S seconds; before there are that many, from the first frame on (filling up)
    const tFirst = history.length ? history[0].t : 0;
    const tStart = history.length ? Math.max(tFirst, history[history.length - 1].t - WINDOW_S) : 0;
    const tEnd = tStart + WINDOW_S;
    let lo, hi;
    if (fixedRange) {
      [lo, hi] = fixedRange;
    } else {
      let m = 10;
      for (const h of history) for (const v of h[key]) if (v !== null && Math.abs(v) > m) m = Math.abs(v);
      const step = m > 200 ? 100 : m > 50 ? 50 : 10;
      hi = Math.ceil(m / step) * step;
      lo = -hi;
    }
    const X = (t) => L + (t - tStart) / WINDOW_S * (W - L - R);
    const Y = (v) => T + (hi - v) / (hi - lo) * (H - T - B);
    g.strokeStyle = '#333a44';
    g.fillStyle = '#9aa3ad';
    g.font = '11px sans-serif';
    g.lineWidth = 1;
    const ystep = (hi - lo) / 4;
    for (let i = 0; i <= 4; ++i) {
      const v = lo + i * ystep, y = Y(v);
      g.beginPath();
      g.moveTo(L, y);
      g.lineTo(W - R, y);
      g.stroke();
      g.fillText(String(Math.round(v)), 4, y + 4);
    }
    for (let s = Math.ceil(tStart / 5) * 5; s <= tEnd; s += 5) {
      const x = X(s);
      g.beginPath();
      g.moveTo(x, T);
      g.lineTo(x, H - B);
      g.stroke();
      g.fillText(s.toFixed(0) + ' s', x - 10, H - 6);
    }
    for (let k = 0; k < 3; ++k) {
      g.strokeStyle = COLORS[k];
      g.lineWidth = 1.5;
      g.beginPath();
      let prev = null;
      for (const h of history) {
        const v = h[key][k];
        if (v === null) { prev = null; continue; }
        // a wrap of the yaw (+-180) is not a line across the chart
        if (prev === null || Math.abs(v - prev) > 180) g.moveTo(X(h.t), Y(v));
        else g.lineTo(X(h.t), Y(v));
        prev = v;
      }
      g.stroke();
      g.fillStyle = COLORS[k];
      g.fillText(names[k], L + 8 + k * 70, T + 12);
    }
  }

  // ---- numbers -------------------------------------------------------------------------------------
  const fmt = (v, d) => (v === null || v === undefined ? '–' : Number(v).toFixed(d));
  // The sample rate over the last second or more of sample time: null until a second has passed
  // (6 frames in 0.1 s say nothing about a rate). win = [[span s, samples], ...], oldest first.
  function sampleRate(win) {
    if (win.length < 2) return null;
    const a = win[0], b = win[win.length - 1], ds = b[0] - a[0];
    return ds >= 1.0 ? (b[1] - a[1]) / ds : null;
  }
  view.sampleRate = sampleRate;
  let rateWindow = [];  // [span s, samples]: from the newest frame at least 1 s old to now
  function setText(id, text, value) {
    const el = $(id);
    el.textContent = text;
    if (value !== undefined) el.dataset.value = String(value);
  }
  function showNumbers(f) {
    $('t').dataset.t = f.t.toFixed(4);
    $('t').textContent = f.t.toFixed(2);
    setText('roll', fmt(f.rpy[0], 2), f.rpy[0]);
    setText('pitch', fmt(f.rpy[1], 2), f.rpy[1]);
    setText('yaw', fmt(f.rpy[2], 2), f.rpy[2]);
    setText('heading', fmt(f.heading, 1), f.heading);
    if (rateWindow.length && f.span < rateWindow[rateWindow.length - 1][0]) rateWindow = [];  // a new run
    rateWindow.push([f.span, f.samples]);
    while (rateWindow.length > 2 && rateWindow[1][0] <= f.span - 1.0) rateWindow.shift();
    const rate = sampleRate(rateWindow);
    setText('c-samples', String(f.samples), f.samples);
    if (rate === null) setText('c-rate', '– (< 1 s)');
    else setText('c-rate', rate.toFixed(1) + ' Hz', rate);
    setText('c-missed', String(f.missed + f.drdy_missed_driver), f.missed + f.drdy_missed_driver);
    setText('c-late', String(f.late), f.late);
    setText('c-gaps', String(f.gaps), f.gaps);
    setText('c-bus', String(f.bus_errors), f.bus_errors);
    setText('c-readfail', String(f.read_failures), f.read_failures);
    setText('c-resets', String(f.resets), f.resets);
    setText('c-mag-used', String(f.mag_used), f.mag_used);
    setText('c-mag-rejected', String(f.mag_rejected), f.mag_rejected);
    setText('c-mag-ovf', String(f.mag_overflows), f.mag_overflows);
    if (!f.mag_learn)
      setText('c-mag-learn', 'off');
    else
      setText(
          'c-mag-learn',
          ['collecting', 'consistent', 'candidate', 'accepted'][f.mag_learn - 1] + ', coverage ' +
              fmt(100 * f.mag_learn_coverage, 0) + ' %, residual ' + fmt(f.mag_learn_residual, 2) +
              ' µT, field ' + fmt(f.mag_learn_field, 1) + ' µT, dip ' + fmt(f.mag_learn_dip, 1) + '°, age ' +
              (f.mag_learn_age < 0 ? '–' : fmt(f.mag_learn_age, 0) + ' s'));
    setText('c-bias', f.bias.map((v) => fmt(v, 3)).join(' '), f.bias.join(','));
    setText('c-field', fmt(f.field, 1) + ' µT, ' + fmt(f.dip, 1) + '°');
    setText('c-temp', fmt(f.temp, 1) + ' °C');
    const estHex = '0x' + f.est.toString(16);
    let estText = estHex;
    if (f.init) estText = 'initialising';
    else if (f.est & 0x400) estText = 'SENSOR FROZEN: attitude invalid ' + estHex;  // kFlagSensorFrozen
    else if (f.valid === false) estText = 'attitude invalid ' + estHex;
    setText('c-est', estText, f.est);
    setText('c-tele', f.outputs + ', ' + f.bytes_dropped);
    // One line per output: its label (/api/info), bytes, messages, dropped, receivers now.
    const outs = (f.out || []).map((o, i) => {
      const info = view.info && view.info.outputs && view.info.outputs[i];
      const name = info ? info.label.replace(/^output \d+ \((.*)\)$/, '$1') : 'output ' + (i + 1);
      return `${name}: ${o.bytes} B, ${o.messages} msgs, ${o.dropped} B dropped, ${o.clients} receivers` +
        (o.slow ? `, ${o.slow} slow closed` : '');
    });
    setText('c-outs', outs.length ? outs.join('\n') : 'none', outs.join('|'));
    setText('c-frames', String(view.frames), view.frames);
  }

  // ---- the stream ------------------------------------------------------------------------------
  function setStatus(ok, text) {
    const s = $('status');
    s.textContent = text;
    s.className = 'status ' + (ok ? 'good' : 'bad');
  }
  function connect() {
    const es = new EventSource('events');
    es.onopen = () => { view.connected = true; setStatus(true, 'live'); };
    es.onerror = () => { view.connected = false; setStatus(false, 'reconnecting…'); };
    es.onmessage = (ev) => {
      let f;
      try {
        f = JSON.parse(ev.data);
      } catch (e) {
        view.errors++;
        return;
      }
      view.frames++;
      view.last = f;
      remember(f);
      showNumbers(f);
      dirty = true;
    };
  }
  fetch('api/info').then((r) => r.json()).then((i) => {
    view.info = i;
    $('info').textContent = `${i.program} · ${i.device} · ${i.sample_rate_hz} Hz · estimator ${i.estimator}` +
      (i.protocols ? ` · ${i.protocols} at ${i.output_rate_hz} Hz` : '');
  }).catch(() => { $('info').textContent = 'no /api/info'; });

  let dirty = true;
  function frame() {
    if (dirty) {
      dirty = false;
      drawHorizon(view.last);
      drawChart('chart-att', 'rpy', ['roll', 'pitch', 'yaw'], [-180, 180]);
      drawChart('chart-rate', 'rate', ['x', 'y', 'z'], null);
      draw3d(view.last);
    }
    requestAnimationFrame(frame);
  }
  setup3d();
  connect();
  requestAnimationFrame(frame);
})();
