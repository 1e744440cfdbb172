// Browser benchmarks of DeLaN Lab (not tests): time to first frame, frame time while training in the
// worker, wasm size gzipped, and the time from "record 120 s" to a learned swing-up.
// Usage: node tests/e2e/bench.mjs [--dist DIR] [--json]
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';
import { fileURLToPath } from 'node:url';
import { serveStatic, launchChromium, openLab, state } from './lib.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const argv = process.argv.slice(2);
const opt = (name, dflt) => { const i = argv.indexOf(name); return i >= 0 ? argv[i + 1] : dflt; };
const dist = path.resolve(opt('--dist', path.join(here, '..', '..', 'dist')));
const server = await serveStatic(dist);
const { browser, cleanup } = await launchChromium();
const result = { chromium: browser.version() };

try {
  for (const f of fs.readdirSync(dist).filter((f) => f.endsWith('.wasm'))) {
    const bytes = fs.readFileSync(path.join(dist, f));
    result[`wasm_${f.replace(/[^a-z]/gi, '_')}`] = { bytes: bytes.length, gzip_bytes: zlib.gzipSync(bytes, { level: 9 }).length };
  }
  const js = fs.readdirSync(dist).filter((f) => f.endsWith('.js')).reduce((n, f) => n + zlib.gzipSync(fs.readFileSync(path.join(dist, f))).length, 0);
  result.js_gzip_bytes = js;

  // Time to first frame: three cold loads, each in a fresh context (no cache).
  const firsts = [];
  for (let i = 0; i < 3; i++) {
    const ctx = await browser.newContext();
    const page = await ctx.newPage();
    await page.goto(server.url, { waitUntil: 'load' });
    await page.waitForFunction(() => document.body.dataset.firstFrameMs, null, { timeout: 30_000 });
    firsts.push(Number((await state(page)).firstFrameMs));
    await ctx.close();
  }
  firsts.sort((a, b) => a - b);
  result.first_frame_ms = { median: firsts[1], all: firsts };

  // Record 120 s → train (default settings) → DeLaN swings up: wall time, and frame times meanwhile.
  const { page } = await openLab(browser, server.url);
  await page.evaluate(() => {
    window.__frames = []; let last = performance.now();
    const tick = (now) => { window.__frames.push(now - last); last = now; requestAnimationFrame(tick); };
    requestAnimationFrame(tick);
  });
  await page.click('#tab-learn');
  const t0 = Date.now();
  await page.fill('#inp-record-s', '120');
  await page.click('#btn-record');
  await page.waitForFunction(() => document.body.dataset.recording === 'done', null, { timeout: 120_000 });
  const tRecorded = Date.now();
  await page.evaluate(() => { window.__frames = []; });
  await page.click('#btn-train');
  await page.waitForFunction(() => document.body.dataset.trainDone, null, { timeout: 600_000 });
  const tTrained = Date.now();
  const frames = await page.evaluate(() => window.__frames.slice(5));
  const s = await state(page);
  await page.selectOption('#sel-model', 'delan');
  await page.click('#reset');
  await page.waitForFunction(() => {
    const d = document.body.dataset; const a = Number(d.alpha);
    return d.mode === 'balance' && Math.abs(Math.atan2(Math.sin(a), Math.cos(a))) < 0.2 && Number(d.t) > 0.5;
  }, null, { timeout: 60_000 });
  const tBalanced = Date.now();
  frames.sort((a, b) => a - b);
  const pct = (p) => frames[Math.min(frames.length - 1, Math.floor(p * frames.length))];
  result.training = {
    steps: Number(s.trainStep), wall_s: Number(s.trainDone), steps_per_s_last_chunk: Number(s.trainStepsPerS),
    frame_ms_while_training: { median: pct(0.5), p95: pct(0.95), max: frames[frames.length - 1], frames: frames.length },
    render_scale_at_the_end: Number(s.renderScale),
  };
  result.record_120s_to_learned_swingup_s = {
    total: (tBalanced - t0) / 1000, record: (tRecorded - t0) / 1000, train: (tTrained - tRecorded) / 1000, swing_up: (tBalanced - tTrained) / 1000,
  };
  await page.close();

  // One click, the page's defaults: "Learn" → trained and installed → balanced, for each system.
  for (const system of ['furuta', 'cartpole']) {
    const { page: p } = await openLab(browser, `${server.url}#system=${system}`);
    await p.click('#tab-learn');
    const c0 = Date.now();
    await p.click('#btn-learn');
    await p.waitForFunction(() => ['done', 'failed'].includes(document.body.dataset.learn), null, { timeout: 600_000 });
    const cLearned = Date.now();
    const st = await state(p);
    let cBalanced = null;
    if (st.learn === 'done') {
      await p.waitForFunction(() => {
        const d = document.body.dataset; const a = Number(d.alpha);
        return d.mode === 'balance' && Math.abs(Math.atan2(Math.sin(a), Math.cos(a))) < 0.2 && Number(d.t) > 0.5;
      }, null, { timeout: 120_000 }).then(() => { cBalanced = Date.now(); }, () => {});
    }
    result[`one_click_${system}_s`] = {
      outcome: st.learn, steps: Number(st.trainStep), learned: (cLearned - c0) / 1000,
      balanced: cBalanced === null ? null : (cBalanced - c0) / 1000, train_wall_s: Number(st.trainDone),
    };
    await p.close();
  }
} finally {
  await cleanup();
  await server.close();
}
console.log(JSON.stringify(result, null, argv.includes('--json') ? 0 : 2));
