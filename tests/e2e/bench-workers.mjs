// One or two training workers in the page (a benchmark, not a test): BENCHMARKS.md, "One click, and
// one or two workers". Usage: node tests/e2e/bench-workers.mjs [--dist DIR] [--rounds 2]
//   one-click: a fresh Cartpole page, `sel-workers` = 1 or 2, click Learn, time recording and training;
//   small:     record 60 s, train 1000 steps at a 200 × 150 viewport (least main-thread rendering).
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { serveStatic, launchChromium, openLab, state } from './lib.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const argv = process.argv.slice(2);
const opt = (name, dflt) => { const i = argv.indexOf(name); return i >= 0 ? argv[i + 1] : dflt; };
const dist = path.resolve(opt('--dist', path.join(here, '..', '..', 'dist')));
const rounds = Number(opt('--rounds', '2'));
const server = await serveStatic(dist);
const { browser, cleanup } = await launchChromium();
const results = [];
try {
  for (let r = 0; r < rounds; r++) {
    for (const workers of ['1', '2']) {
      const { page } = await openLab(browser, `${server.url}#system=cartpole`);
      await page.click('#tab-learn');
      await page.selectOption('#sel-workers', workers);
      const t0 = Date.now();
      await page.click('#btn-learn');
      await page.waitForFunction(() => document.body.dataset.recording === 'done', null, { timeout: 300_000 });
      const t1 = Date.now();
      await page.waitForFunction(() => ['done', 'failed'].includes(document.body.dataset.learn), null, { timeout: 300_000 });
      const s = await state(page);
      results.push({ kind: 'one-click', workers: Number(s.trainWorkers), record_s: (t1 - t0) / 1000,
        train_s: Number(s.trainDone), steps: Number(s.trainStep), learned_s: (Date.now() - t0) / 1000, outcome: s.learn });
      await page.close();
    }
    for (const workers of ['1', '2']) {
      const { page } = await openLab(browser, `${server.url}#system=cartpole`);
      await page.click('#tab-learn');
      await page.fill('#inp-record-s', '60');
      await page.click('#btn-record');
      await page.waitForFunction(() => document.body.dataset.recording === 'done', null, { timeout: 300_000 });
      await page.selectOption('#sel-workers', workers);
      await page.fill('#inp-steps', '1000');
      await page.setViewportSize({ width: 200, height: 150 });
      await page.evaluate(() => document.getElementById('btn-train').click());
      await page.waitForFunction(() => document.body.dataset.trainDone, null, { timeout: 300_000 });
      const s = await state(page);
      results.push({ kind: 'small-viewport', workers: Number(s.trainWorkers), train_s: Number(s.trainDone), steps: Number(s.trainStep) });
      await page.close();
    }
  }
} finally {
  await cleanup();
  await server.close();
}
for (const r of results) console.log(JSON.stringify(r));
