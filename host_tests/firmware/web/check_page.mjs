// Drives Debian's chromium (headless, through puppeteer-core) at the live view of a running
// `ahrs run --web`: reads what the page displays at several moments, checks that the charts and the
// 3-D view drew something and that the counters move, and keeps a screenshot.
//   node check_page.mjs URL OUTDIR [CHROMIUM]
// Writes OUTDIR/displayed.json (the displayed t, roll, pitch, yaw, heading at each moment, for
// check_web.py to compare with the text stream) and OUTDIR/live_view.png. Exit 0 = the page checks
// passed, 1 = a check failed (said on stderr).
import fs from 'node:fs';
import path from 'node:path';
import puppeteer from 'puppeteer-core';

const [url, outdir, chromium = '/usr/bin/chromium'] = process.argv.slice(2);
const fail = (msg) => { console.error('FAIL: ' + msg); process.exitCode = 1; };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

const browser = await puppeteer.launch({
  executablePath: chromium,
  headless: true,
  // root in CI: no sandbox; WebGL through SwiftShader (no GPU here)
  args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--window-size=1280,1000'],
  defaultViewport: { width: 1280, height: 1000 },
});
try {
  const page = await browser.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  const resp = await page.goto(url, { waitUntil: 'load', timeout: 20000 });
  if (!resp || resp.status() !== 200) throw new Error(`GET ${url}: ${resp ? resp.status() : 'no answer'}`);
  // bounded wait for the first second of frames (a guard, not a measurement): the page is slow to
  // take its first frames while three.js and SwiftShader start
  await page.waitForFunction(() => window.ahrsView && window.ahrsView.frames >= 30, { timeout: 30000 });

  // What the page shows, read in one go (one turn of the page's event loop: one frame's values).
  const read = () => page.evaluate(() => {
    const num = (id) => Number(document.getElementById(id).dataset.value);
    return {
      t: document.getElementById('t').dataset.t,
      roll: document.getElementById('roll').textContent,
      pitch: document.getElementById('pitch').textContent,
      yaw: document.getElementById('yaw').textContent,
      heading: document.getElementById('heading').textContent,
      samples: num('c-samples'),
      frames: window.ahrsView.frames,
      mag_used: num('c-mag-used'),
      rate: num('c-rate'),
    };
  });
  const shown = [];
  for (let i = 0; i < 12; ++i) {
    shown.push(await read());
    await sleep(400);
  }
  fs.writeFileSync(path.join(outdir, 'displayed.json'), JSON.stringify(shown, null, 1));

  // counters move, frames keep coming
  const a = shown[0], b = shown[shown.length - 1];
  if (!(b.samples > a.samples)) fail(`the sample counter did not move: ${a.samples} -> ${b.samples}`);
  if (!(b.mag_used > a.mag_used)) fail(`the magnetometer counter did not move: ${a.mag_used} -> ${b.mag_used}`);
  if (!(b.frames > a.frames + 10)) fail(`frames received: ${a.frames} -> ${b.frames}`);
  if (!(b.rate > 150 && b.rate < 250)) fail(`displayed sample rate ${b.rate} Hz (the run is at 200 Hz)`);
  // no rate over less than a second: 6 samples in 0.1 s is not "60 Hz"
  const short = await page.evaluate(() => window.ahrsView.sampleRate([[0.0, 0], [0.1, 6]]));
  const long = await page.evaluate(() => window.ahrsView.sampleRate([[0.0, 0], [0.5, 100], [1.25, 250]]));
  if (short !== null) fail(`a rate shown over 0.1 s: ${short}`);
  if (Math.abs(long - 200) > 1e-9) fail(`rate over 1.25 s: ${long}, expected 200`);
  // frames per second of sample time (the run is in real time): the server pushes 25 a second; the
  // page takes 18-25 of them a second here (headless chromium drawing WebGL on the CPU, on 2 shared
  // cores, falls behind for a while after start). At least 12: a live push, not an occasional poll.
  const per_s = (b.frames - a.frames) / (Number(b.t) - Number(a.t));
  console.log(`frames received: ${b.frames - a.frames} over ${(Number(b.t) - Number(a.t)).toFixed(2)} s of sample time = ${per_s.toFixed(1)} per s`);
  if (!(per_s >= 12)) fail(`${per_s.toFixed(1)} frames per second of sample time (pushed at 25 Hz)`);
  const ts = new Set(shown.map((s) => s.t));
  if (ts.size < shown.length / 2) fail(`the displayed time changed only ${ts.size} times in ${shown.length} reads`);

  // the charts and the horizon drew: pixels of the line colours on each canvas
  const drawn = await page.evaluate(() => {
    const count = (id, rgbs) => {
      const c = document.getElementById(id);
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      const n = rgbs.map(() => 0);
      for (let i = 0; i < d.length; i += 4)
        rgbs.forEach((c3, k) => {
          if (Math.abs(d[i] - c3[0]) < 24 && Math.abs(d[i + 1] - c3[1]) < 24 && Math.abs(d[i + 2] - c3[2]) < 24) n[k]++;
        });
      return n;
    };
    const lines = [[0xef, 0x53, 0x50], [0x66, 0xbb, 0x6a], [0x42, 0xa5, 0xf5]];
    return {
      att: count('chart-att', lines),
      rate: count('chart-rate', lines),
      horizon: count('horizon', [[0x3b, 0x7d, 0xd8], [0x7a, 0x52, 0x30]]),
      webgl: window.ahrsView.webgl,
    };
  });
  for (const k of ['att', 'rate'])
    drawn[k].forEach((n, i) => { if (n < 60) fail(`chart ${k}: line ${i} has ${n} pixels of its colour`); });
  if (drawn.horizon[0] + drawn.horizon[1] < 20000) fail(`horizon: ${drawn.horizon} sky/ground pixels`);

  // the 3-D view: WebGL drew the board (pixels other than the background)
  if (drawn.webgl) {
    const board = await page.evaluate(() => {
      const c = document.querySelector('#scene canvas');
      const g = document.createElement('canvas');
      g.width = c.width;
      g.height = c.height;
      const x = g.getContext('2d');
      x.drawImage(c, 0, 0);
      const d = x.getImageData(0, 0, g.width, g.height).data;
      let green = 0;
      for (let i = 0; i < d.length; i += 4) if (d[i + 1] > d[i] + 30 && d[i + 1] > d[i + 2] + 10) green++;
      return green;
    });
    if (board < 2000) fail(`3-D view: ${board} pixels of the green board`);
    drawn.board = board;
  } else {
    fail('no WebGL in this chromium: the 3-D view is not drawn');
  }
  if (errors.length) fail('page errors: ' + errors.join(' | '));
  await page.screenshot({ path: path.join(outdir, 'live_view.png'), fullPage: true });
  console.log(JSON.stringify({ reads: shown.length, first: a, last: b, drawn }));
} catch (e) {
  fail(String(e && e.stack ? e.stack : e));
} finally {
  await browser.close();
}
