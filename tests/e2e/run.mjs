// Browser end-to-end tests of DeLaN Lab. Usage: node tests/e2e/run.mjs [--dist DIR] [--out DIR] [--only NAME]
//   [--group page|layout|rig|all, or a comma-separated list]: the page's own tests, its layout and camera
//   sweeps (layout.mjs), the Rig tab's against the emulated rig (real time), or all of them (default).
// Serves the Trunk build (dist/) itself and drives Debian's chromium through playwright-core.
import fs from 'node:fs';
import os from 'node:os';
import { execFileSync } from 'node:child_process';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { serveStatic, launchChromium, openLab, state, waitSimTime, pixelStats, pixelDifference, runTests, assert } from './lib.mjs';
import { layoutTests, inspectLayout, inspectReach } from './layout.mjs';
import { rigTests } from './rig.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const argv = process.argv.slice(2);
const opt = (name, dflt) => { const i = argv.indexOf(name); return i >= 0 ? argv[i + 1] : dflt; };
const dist = path.resolve(opt('--dist', path.join(here, '..', '..', 'dist')));
const outDir = path.resolve(opt('--out', path.join(here, '..', '..', 'target', 'e2e')));
const only = opt('--only', undefined);
const groups = opt('--group', 'all').split(',');
if (!groups.every((g) => ['page', 'layout', 'rig', 'all'].includes(g))) {
  console.error(`--group ${groups.join(',')}: expected page, layout, rig or all (or a comma-separated list)`);
  process.exit(2);
}
// lab-native for the round trips between the page and the command line (cargo builds it in the test step).
const labNative = path.resolve(opt('--lab-native', process.env.LAB_NATIVE || path.join(here, '..', '..', 'target', 'debug', 'lab-native')));
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'lab-e2e-'));
fs.mkdirSync(outDir, { recursive: true });
if (!fs.existsSync(path.join(dist, 'index.html'))) {
  console.error(`no ${path.join(dist, 'index.html')}: build the lab first (trunk build --release)`);
  process.exit(2);
}

const server = await serveStatic(dist);
const { browser, cleanup } = await launchChromium();
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
// The page at a fixed quarter render scale, drawn every 30th animation frame (twice a second; the lab
// steps and handles its workers every frame), for the tests that do not look at the 3D view: software
// WebGL at full scale cost a core of this 2-core machine per open page, and every sixth frame still
// 143 s of CPU for these tests against 106 s (BENCHMARKS.md, "The test suite on a fresh clone"); the
// tests of the picture itself open it at the page's own scale.
const lite = (hash = '') => `${server.url}?render-scale=0.25&draw-every=30${hash}`;

// Wait until the pendulum has been balanced (|α| < 0.2 rad, balance mode) for `seconds` of simulated time.
async function waitBalanced(page, seconds, timeout) {
  await page.evaluate(() => {
    window.__held = 0; window.__last = null;
    const tick = () => {
      const d = document.body.dataset; const t = Number(d.t); const a = Number(d.alpha);
      const wrapped = Math.atan2(Math.sin(a), Math.cos(a));
      if (window.__last !== null && Math.abs(wrapped) < 0.2 && d.mode === 'balance') window.__held += t - window.__last; else if (Math.abs(wrapped) >= 0.2) window.__held = 0;
      window.__last = t; requestAnimationFrame(tick);
    }; tick();
  });
  await page.waitForFunction((s) => window.__held > s, seconds, { timeout });
}

const pageTests = () => [
  ['page loads without console errors and reports its renderer', async () => {
    const { page, problems } = await openLab(browser, server.url);
    await waitSimTime(page, 1.0);
    const s = await state(page);
    assert(['webgpu', 'webgl2'].includes(s.backend), `backend ${s.backend}`);
    assert(Number(s.frames) > 10, `frames drawn: ${s.frames}`);
    assert(problems.length === 0, `console/page errors:\n${problems.join('\n')}`);
    await page.close();
  }],
  ['canvas shows a pendulum that moves', async () => {
    const { page, problems } = await openLab(browser, server.url);
    await waitSimTime(page, 1.0);
    // While the pendulum swings up (after a reset), the picture changes quickly.
    await page.click('#reset');
    await page.waitForFunction(() => Number(document.body.dataset.t) > 0.3 && Number(document.body.dataset.t) < 1.0);
    const canvas = page.locator('#scene');
    const a = await canvas.screenshot();
    await sleep(300);
    const b = await canvas.screenshot();
    await waitSimTime(page, 3.0);
    fs.writeFileSync(path.join(outDir, 'furuta-a.png'), a);
    fs.writeFileSync(path.join(outDir, 'furuta-b.png'), b);
    await page.screenshot({ path: path.join(outDir, 'lab-page.png') });
    const st = await pixelStats(page, a);
    assert(st.nonBackground > 0.02, `canvas is (nearly) blank: ${(100 * st.nonBackground).toFixed(2)} % non-background pixels`);
    const diff = await pixelDifference(page, a, b);
    assert(diff > 0.0005, `canvas did not change between two moments (${(100 * diff).toFixed(3)} % pixels differ)`);
    assert(problems.length === 0, problems.join('\n'));
    console.log(`        canvas ${st.width}x${st.height}: ${(100 * st.nonBackground).toFixed(1)} % drawn, ${(100 * diff).toFixed(2)} % changed in 0.3 s`);
    await page.close();
  }],
  ['energy-gain slider changes the reported gain and the swing-up', async () => {
    // Same start state, two gains: with k_E = 0 nothing is pumped; at the default gain the pendulum
    // energy approaches E* within a few simulated seconds.
    const run = async (setGain) => {
      const { page, problems } = await openLab(browser, lite());
      await setGain(page);
      await page.click('#reset');
      await page.waitForFunction(() => Number(document.body.dataset.t) < 0.5);
      const ke = Number((await state(page)).ke);
      await page.evaluate(() => { window.__maxE = 0; const tick = () => { window.__maxE = Math.max(window.__maxE, Number(document.body.dataset.energy)); requestAnimationFrame(tick); }; tick(); });
      const t0 = Number((await state(page)).t);
      await waitSimTime(page, t0 + 4.0);
      const maxE = await page.evaluate(() => window.__maxE);
      const target = Number((await state(page)).targetEnergy);
      assert(problems.length === 0, problems.join('\n'));
      await page.close();
      return { ke, maxE, target };
    };
    const off = await run(async (page) => {
      await page.focus('#k-energy');
      await page.keyboard.press('Home'); // keyboard-operable slider: Home = minimum
      await page.waitForFunction(() => document.body.dataset.ke === '0');
    });
    const on = await run(async (page) => {
      await page.focus('#k-energy');
      await page.keyboard.press('End');
      const max = Number(await page.getAttribute('#k-energy', 'max'));
      await page.waitForFunction((max) => Number(document.body.dataset.ke) === max, max);
    });
    console.log(`        k_E=${off.ke}: max E_p ${(1e3 * off.maxE).toFixed(2)} mJ; k_E=${on.ke}: max E_p ${(1e3 * on.maxE).toFixed(2)} mJ (E* ${(1e3 * on.target).toFixed(2)} mJ)`);
    assert(off.ke === 0 && on.ke > 0, `reported gains ${off.ke}, ${on.ke}`);
    assert(off.maxE < 0.1 * off.target, `with k_E = 0 the energy still rose to ${off.maxE}`);
    assert(on.maxE > 0.9 * on.target, `with k_E = ${on.ke} the energy only reached ${on.maxE}`);
  }],
  ['record → train in the worker → swap to DeLaN → the learned model swings the pendulum up', async () => {
    const { page, problems } = await openLab(browser, lite());
    await page.click('#tab-learn');
    await page.fill('#inp-record-s', '30');
    await page.click('#btn-record');
    await page.waitForFunction(() => document.body.dataset.recording === 'done', null, { timeout: 60_000 });
    const n = Number((await state(page)).dataset);
    assert(n === 15000, `recorded ${n} samples for 30 s`);
    await page.fill('#inp-steps', '3000');
    // Two data-parallel replicas (the worker pair swaps shard gradients every step).
    await page.selectOption('#sel-workers', '2');
    await page.click('#btn-train');
    // Progress arrives while training runs, and the simulation keeps animating meanwhile.
    await page.waitForFunction(() => Number(document.body.dataset.trainStep) > 0, null, { timeout: 60_000 });
    const t0 = Number((await state(page)).t);
    await page.waitForFunction(() => document.body.dataset.trainDone, null, { timeout: 240_000 });
    const s1 = await state(page);
    assert(Number(s1.t) > t0, 'the simulation kept running during training');
    const loss = await page.textContent('#txt-train');
    assert(/inverse/.test(loss), `training status shows the loss terms: ${loss}`);
    console.log(`        trained ${s1.trainStep} steps in ${Number(s1.trainDone).toFixed(1)} s (${s1.trainStepsPerS} steps/s in the last chunk; stops once the gate accepts)`);
    assert(s1.trainGate === 'ready', `the quality gate's verdict: ${s1.trainGate} (${loss})`);
    assert(s1.trainWorkers === '2', `trained in ${s1.trainWorkers} workers`);
    assert(/ready for swing-up/.test(loss), `the page says the model is ready: ${loss}`);
    assert(s1.models.includes('delan'), `models available: ${s1.models}`);
    await page.selectOption('#sel-model', 'delan');
    await page.waitForFunction(() => document.body.dataset.model === 'delan');
    await page.click('#reset');
    // Balanced (|α| < 0.2 rad) for 2 simulated seconds within 15 s.
    await waitBalanced(page, 2.0, 60_000);
    fs.writeFileSync(path.join(outDir, 'delan-balanced.png'), await page.screenshot());
    assert(problems.length === 0, problems.join('\n'));
    // The trained model and the data set survive a reload.
    await page.reload({ waitUntil: 'load' });
    await page.waitForFunction(() => document.body.dataset.ready === '1');
    await page.waitForFunction(() => document.body.dataset.restoredDataset === '1', null, { timeout: 30_000 });
    const r = await state(page);
    assert(r.restored.includes('DeLaN (furuta)'), `restored after reload: ${r.restored}`);
    assert(r.models.includes('delan'), `models after reload: ${r.models}`);
    await page.close();
  }],
  ['one click on the Cartpole with the page defaults: Learn records, trains until the gate accepts, installs, balances', async () => {
    const { page, problems } = await openLab(browser, lite(`#system=cartpole`));
    await page.click('#tab-learn');
    const t0 = Date.now();
    await page.click('#btn-learn');
    await page.waitForFunction(() => ['done', 'failed'].includes(document.body.dataset.learn), null, { timeout: 300_000 });
    const s = await state(page);
    const said = await page.textContent('#txt-learn');
    assert(s.learn === 'done', `Learn did not finish: ${said} / ${await page.textContent('#txt-train')}`);
    assert(s.model === 'delan', `the controller uses ${s.model}`);
    assert(/ready for swing-up/.test(await page.textContent('#txt-train')), 'the gate verdict is shown');
    const tLearned = Date.now();
    await waitBalanced(page, 2.0, 120_000);
    const tBalanced = Date.now();
    fs.writeFileSync(path.join(outDir, 'cartpole-learned-balanced.png'), await page.screenshot());
    console.log(`        Cartpole: learned in ${Number(s.learnS).toFixed(1)} s (${s.trainStep} steps), balanced ${((tBalanced - tLearned) / 1000).toFixed(1)} s later; ${((tBalanced - t0) / 1000).toFixed(1)} s from the click`);
    assert(problems.length === 0, problems.join('\n'));
    await page.close();
  }],
  ['a model the quality gate rejects is not installed, and the page says why', async () => {
    const { page, problems } = await openLab(browser, lite());
    await page.click('#tab-learn');
    await page.fill('#inp-record-s', '20');
    await page.click('#btn-record');
    await page.waitForFunction(() => document.body.dataset.recording === 'done', null, { timeout: 60_000 });
    // Far too few steps for a usable model: the gate judges the final model and rejects it.
    await page.fill('#inp-steps', '20');
    await page.selectOption('#sel-workers', '1');
    await page.click('#btn-train');
    await page.waitForFunction(() => document.body.dataset.trainDone, null, { timeout: 60_000 });
    const s = await state(page);
    const said = await page.textContent('#txt-train');
    assert(s.trainGate === 'rejected', `gate: ${s.trainGate} (${said})`);
    assert(/not installed: .*train longer \/ record more/.test(said), `the page says why: ${said}`);
    assert(!s.models.split(',').includes('delan'), `a rejected model was installed: ${s.models}`);
    assert(problems.length === 0, problems.join('\n'));
    await page.close();
  }],
  ['the setup lives in the URL fragment, and a hostile fragment falls back to defaults with a message', async () => {
    const { page, problems } = await openLab(browser, lite(`#system=cartpole&gains.swing_up.energy_gain=120&seed=5`));
    let s = await state(page);
    assert(s.system === 'cartpole' && Number(s.ke) === 120, `from the link: ${s.system}, k_E ${s.ke}`);
    assert((await page.inputValue('#inp-seed')) === '5', 'seed from the link');
    await page.focus('#k-energy');
    await page.keyboard.press('ArrowRight');
    await page.waitForFunction(() => Number(document.body.dataset.ke) !== 120);
    const ke = Number((await state(page)).ke);
    const hash = await page.evaluate(() => location.hash);
    assert(hash.includes(`gains.swing_up.energy_gain=${ke}`), `the fragment follows the slider: ${hash}`);
    await page.click('#btn-share');
    await page.waitForFunction(() => document.body.dataset.shared);
    const shared = (await state(page)).shared;
    await page.close();
    const again = await openLab(browser, shared);
    s = await state(again.page);
    assert(s.system === 'cartpole' && Number(s.ke) === ke, `round trip through the shared link: ${s.system}, ${s.ke}`);
    await again.page.close();
    const bad = await openLab(browser, lite(`#system=furuta&gains.swing_up.energy_gain=abc&x=<script>`));
    s = await state(bad.page);
    assert(s.linkError && /energy_gain/.test(s.linkError), `message names the setting: ${s.linkError}`);
    assert(s.system === 'furuta' && Number(s.ke) === 1000, `defaults in use: ${s.system} ${s.ke}`);
    assert(await bad.page.isVisible('#notice'), 'the message is visible');
    assert(problems.length === 0 && bad.problems.length === 0, [...problems, ...bad.problems].join('\n'));
    await bad.page.close();
  }],
  ['import a CSV from lab-native, train, export a model JSON that lab-native eval loads', async () => {
    assert(fs.existsSync(labNative), `lab-native not built at ${labNative}`);
    const csv = path.join(tmp, 'rig.csv');
    execFileSync(labNative, ['collect', '--system', 'furuta', '--duration', '20', '--seed', '4', '--out', csv], { stdio: 'pipe' });
    const { page, problems } = await openLab(browser, lite());
    await page.click('#tab-files');
    // A broken file first: the error names the line and the column.
    const broken = path.join(tmp, 'broken.csv');
    fs.writeFileSync(broken, 't,q0,q1,dq0,dq1,ddq0,ddq1,tau0,tau1\n0,0,0,0,0,0,0,0,0\n0.002,0,zero,0,0,0,0,0,0\n');
    await page.setInputFiles('#file-csv', broken);
    await page.waitForFunction(() => document.body.dataset.importError);
    const err = (await state(page)).importError;
    assert(/line 3, column `q1`/.test(err), `import error: ${err}`);
    await page.setInputFiles('#file-csv', csv);
    await page.waitForFunction(() => Number(document.body.dataset.imported) === 10000);
    await page.click('#tab-learn');
    await page.fill('#inp-steps', '3000');
    await page.click('#btn-train');
    await page.waitForFunction(() => document.body.dataset.trainDone, null, { timeout: 120_000 });
    assert((await state(page)).trainGate === 'ready', `gate: ${await page.textContent('#txt-train')}`);
    await page.click('#tab-files');
    const [download] = await Promise.all([page.waitForEvent('download'), page.click('#btn-export-delan')]);
    const model = path.join(tmp, 'from-the-page.json');
    await download.saveAs(model);
    // The exported file imports back into a fresh page.
    const fresh = await openLab(browser, lite());
    await fresh.page.click('#tab-files');
    await fresh.page.setInputFiles('#file-model', model);
    await fresh.page.waitForFunction(() => /imported a DeLaN model/.test(document.getElementById('txt-files').textContent));
    assert((await state(fresh.page)).models.split(',').includes('delan'), 'the imported DeLaN is offered as a model');
    assert(fresh.problems.length === 0, fresh.problems.join('\n'));
    await fresh.page.close();
    const out = execFileSync(labNative, ['eval', '--model', model, '--system', 'furuta', '--data', csv, '--json'], { encoding: 'utf8' });
    const report = JSON.parse(out);
    assert(report.nmse && report.nmse.inverse.length === 2 && report.nmse.inverse.every(Number.isFinite), `eval: ${out.slice(0, 200)}`);
    console.log(`        lab-native eval of the page's model: inverse nMSE ${report.nmse.inverse.map((v) => v.toFixed(3)).join(', ')}`);
    assert(problems.length === 0, problems.join('\n'));
    await page.close();
  }],
  ['record → fit SysID in the worker → Table I trials in the page; the view exports as PNG', async () => {
    const { page, problems } = await openLab(browser, lite());
    await page.click('#tab-learn');
    await page.fill('#inp-record-s', '30');
    await page.click('#btn-record');
    await page.waitForFunction(() => document.body.dataset.recording === 'done', null, { timeout: 120_000 });
    await page.click('#btn-sysid');
    await page.waitForFunction(() => document.body.dataset.sysid === 'fitted', null, { timeout: 60_000 });
    assert((await state(page)).models.split(',').includes('sysid'), 'SysID is offered as a model');
    await page.fill('#inp-trials', '4');
    await page.click('#btn-trials');
    await page.waitForFunction(() => document.body.dataset.trials === 'done', null, { timeout: 120_000 });
    const table = await page.textContent('#table-trials');
    // Both models, both plants, 4 trials each; the analytic model swings up every time.
    assert(/Analytic model\s*1\.00 \(4\/4\)\s*1\.00 \(4\/4\)/.test(table), `trials table: ${table}`);
    assert(/System identification/.test(table), `SysID row: ${table}`);
    console.log(`        ${table.replace(/\s+/g, ' ').trim()}`);
    await page.click('#tab-files');
    const [download] = await Promise.all([page.waitForEvent('download'), page.click('#btn-export-png')]);
    const png = path.join(tmp, 'view.png');
    await download.saveAs(png);
    const head = fs.readFileSync(png).subarray(0, 8);
    assert(head.equals(Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a])), 'the exported view is a PNG');
    assert(problems.length === 0, problems.join('\n'));
    await page.close();
  }],
  ['the ? overlay opens from the keyboard and Escape closes it, giving the focus back', async () => {
    const { page } = await openLab(browser, lite());
    await page.click('#slot-view', { position: { x: 5, y: 5 } });
    await page.keyboard.press('?');
    await page.waitForFunction(() => document.body.dataset.help === 'open');
    assert(await page.isVisible('#help'), 'help is visible');
    assert(/Keyboard shortcuts/.test(await page.textContent('#help')), 'help text');
    await page.keyboard.press('Escape');
    await page.waitForFunction(() => document.body.dataset.help === 'closed');
    assert(!(await page.isVisible('#help')), 'help is hidden again');
    // The focus goes back to the view that had it, not left on the hidden close button (where Space,
    // pressed before the browser's next rendering update, was a button's key and did not pause).
    assert(await page.evaluate(() => document.activeElement?.id) === 'slot-view', 'the focus is back on the view');
    // Space pauses, '.' steps by one period.
    await page.keyboard.press(' ');
    await page.waitForFunction(() => document.body.dataset.running === '0');
    const t = Number((await state(page)).t);
    await page.keyboard.press('.');
    await page.waitForFunction((t) => Math.abs(Number(document.body.dataset.t) - t - 0.002) < 1e-6, t);
    await page.close();
  }],
  ['Cartpole view, ghost and plant switch render without errors', async () => {
    const { page, problems } = await openLab(browser, `${server.url}#system=cartpole&ghost=analytic&plant.mode=realistic&plant.actuation_delay=true`);
    await waitSimTime(page, 1.0);
    const s = await state(page);
    assert(s.system === 'cartpole' && s.plant === 'realistic', `${s.system} ${s.plant}`);
    fs.writeFileSync(path.join(outDir, 'cartpole.png'), await page.screenshot());
    const st = await pixelStats(page, await page.locator('#scene').screenshot());
    assert(st.nonBackground > 0.02, 'cartpole drawn');
    assert(problems.length === 0, problems.join('\n'));
    await page.close();
  }],
  ['the rig plant: one toggle per effect, all on; one off rebuilds the plant, travels in the link and survives a system switch; the swing-up still runs', async () => {
    const { page, problems } = await openLab(browser, lite());
    await page.click('#tab-plant');
    assert(!(await page.isVisible('#rig-effects')), 'no rig toggles on the ideal plant');
    await page.check('input[name=plant-mode][value=rig]');
    await page.waitForFunction(() => document.body.dataset.plant === 'rig');
    assert(await page.isVisible('#rig-effects'), 'the toggles show on the rig plant');
    const boxes = () => page.$$eval('#rig-toggles input[type=checkbox]', (els) => els.map((e) => ({
      id: e.dataset.effect, checked: e.checked, disabled: e.disabled, title: e.title, label: e.closest('label').textContent.trim(), on: e.closest('label').dataset.on,
    })));
    let b = await boxes();
    assert(b.length === 10 && b.every((x) => x.checked && !x.disabled && x.on === '1'), `all on by default: ${JSON.stringify(b)}`);
    const amp = b.find((x) => x.id === 'amplifier');
    assert(/dead band 0\.3 V/.test(amp.title) && /current limit 2 A/.test(amp.title), `the tooltip says the magnitude: ${amp.title}`);
    assert(b.every((x) => x.label.length > 3 && x.title.length > 10), 'every toggle has a label and a tooltip');
    let s = await state(page);
    assert(s.rigOn.split(',').length === 10, `data-rig-on: ${s.rigOn}`);
    let rig = JSON.parse(s.rig);
    assert(rig.deadband_v === 0.3 && rig.current_limit_a === 2 && rig.nominal_labels === true, `the plant's rig: ${s.rig}`);
    assert(!s.fragment.includes('plant.rig'), `all on is the committed rig, nothing to write: ${s.fragment}`);

    // One effect off: the plant is rebuilt without it, the run goes on from the same state.
    const t0 = Number(s.t);
    await page.uncheck('#rig-amplifier');
    await page.waitForFunction(() => !document.body.dataset.rigOn.split(',').includes('amplifier'));
    s = await state(page);
    rig = JSON.parse(s.rig);
    assert(rig.deadband_v === 0 && rig.current_limit_a === 0 && rig.tilt_rad > 0 && rig.late_probability > 0, `amplifier off, the rest on: ${s.rig}`);
    assert(s.rigOn.split(',').length === 9 && Number(s.t) >= t0, `${s.rigOn}, t ${t0} → ${s.t}`);
    assert((await page.getAttribute('label[data-effect=amplifier]', 'data-on')) === '0', 'the label says off');
    const said = await page.textContent('#txt-rig');
    assert(/amplifier .* off: .*dead band 0\.3 V/.test(said), `the panel says what was switched: ${said}`);
    assert(s.fragment.includes('plant.mode=rig') && s.fragment.includes('plant.rig.deadband_v=0') && s.fragment.includes('plant.rig.current_limit_a=0'), `the link carries the toggle: ${s.fragment}`);
    assert((await page.evaluate(() => location.hash)).includes('plant.rig.deadband_v=0'), 'the URL follows');

    // Nothing breaks: from a reset the energy controller still pumps the pendulum up to E*.
    await page.evaluate(() => { window.__maxE = 0; const tick = () => { window.__maxE = Math.max(window.__maxE, Number(document.body.dataset.trueEnergy)); requestAnimationFrame(tick); }; tick(); });
    await page.click('#reset');
    await page.waitForFunction(() => Number(document.body.dataset.t) < 0.5);
    await page.evaluate(() => { window.__maxE = 0; });
    const tr = Number((await state(page)).t);
    await waitSimTime(page, tr + 6.0);
    s = await state(page);
    const maxE = await page.evaluate(() => window.__maxE);
    console.log(`        rig without the amplifier: max E_p ${(1e3 * maxE).toFixed(2)} mJ of E* ${(1e3 * Number(s.targetEnergy)).toFixed(2)} mJ in 6 s, mode ${s.mode}`);
    assert(s.mode !== 'stopped' && !s.fault, `the run stopped: ${s.fault}`);
    assert(maxE > 0.9 * Number(s.targetEnergy), `the swing-up reached only ${maxE} J`);

    // The Cartpole: the same effect stays off; its rig has no unmodelled inertia (disabled, says why).
    await page.selectOption('#sel-system', 'cartpole');
    await page.waitForFunction(() => document.body.dataset.system === 'cartpole');
    s = await state(page);
    assert(s.plant === 'rig' && !s.rigOn.split(',').includes('amplifier'), `after the switch: ${s.plant}, ${s.rigOn}`);
    b = await boxes();
    const inertia = b.find((x) => x.id === 'inertia');
    assert(inertia.disabled && !inertia.checked && /IP02/.test(inertia.title), `the IP02 has no inertia effect: ${JSON.stringify(inertia)}`);
    assert(/current limit 4 A/.test(b.find((x) => x.id === 'amplifier').title), 'the tooltips follow the system');
    assert(JSON.parse(s.rig).ripple_amplitude === 0.15, `the IP02's magnitudes: ${s.rig}`);
    await page.click('#btn-rig-all-off');
    await page.waitForFunction(() => document.body.dataset.rigOn === '');
    assert((await boxes()).every((x) => !x.checked), 'all off');
    await page.click('#btn-rig-all-on');
    await page.waitForFunction(() => document.body.dataset.rigOn.split(',').length === 9);
    await page.uncheck('#rig-tilt');
    await page.waitForFunction(() => !document.body.dataset.rigOn.split(',').includes('tilt'));
    await page.selectOption('#sel-system', 'furuta');
    await page.waitForFunction(() => document.body.dataset.system === 'furuta');
    s = await state(page);
    assert(s.rigOn.split(',').includes('inertia') && !s.rigOn.split(',').includes('tilt'), `back on the Furuta: ${s.rigOn}`);

    // The shared link opens the same toggles.
    await page.click('#btn-share');
    await page.waitForFunction(() => document.body.dataset.shared);
    const shared = (await state(page)).shared;
    const again = await openLab(browser, shared);
    const s2 = await state(again.page);
    assert(s2.plant === 'rig' && s2.rigOn === s.rigOn, `through the link: ${s2.plant}, ${s2.rigOn} (${shared})`);
    assert(!(await again.page.isChecked('#rig-tilt')) && (await again.page.isChecked('#rig-amplifier')), 'the boxes follow the link');
    // Leaving the rig plant hides the toggles; coming back keeps them.
    await again.page.click('#tab-plant');
    await again.page.check('input[name=plant-mode][value=realistic]');
    await again.page.waitForFunction(() => document.body.dataset.plant === 'realistic');
    assert(!(await again.page.isVisible('#rig-effects')) && (await state(again.page)).rigOn === '', 'hidden off the rig plant');
    await again.page.check('input[name=plant-mode][value=rig]');
    await again.page.waitForFunction(() => document.body.dataset.plant === 'rig');
    assert((await state(again.page)).rigOn === s.rigOn, 'the toggles survive a visit to another plant');
    assert(again.problems.length === 0, again.problems.join('\n'));
    await again.page.close();
    assert(problems.length === 0, problems.join('\n'));
    await page.close();

    // Tidy at a desktop and a phone size: no overlaps, every toggle reachable.
    for (const [width, height] of [[1280, 800], [390, 844]]) {
      const v = await openLab(browser, `${server.url}#system=furuta&plant.mode=rig&plant.actuation_delay=true&plant.rig.late_probability=0`, { width, height });
      await v.page.click('#tab-plant');
      await sleep(100);
      const l = await v.page.evaluate(inspectLayout);
      const r = await v.page.evaluate(inspectReach);
      await v.page.evaluate(() => document.getElementById('rig-effects').scrollIntoView({ block: 'start' }));
      await sleep(100);
      fs.writeFileSync(path.join(outDir, `rig-plant-tab-${width}x${height}.png`), await v.page.screenshot());
      fs.writeFileSync(path.join(outDir, `rig-effects-${width}x${height}.png`), await v.page.locator('#rig-effects').screenshot());
      assert(!(await v.page.isChecked('#rig-latency')) && (await v.page.isChecked('#rig-tilt')), 'the link sets the toggles');
      assert(l.problems.length === 0 && r.problems.length === 0, `${width}×${height}:\n${[...l.problems, ...r.problems].slice(0, 20).join('\n')}`);
      assert(v.problems.length === 0, v.problems.join('\n'));
      await v.page.close();
    }
  }],
];
const want = (g) => groups.includes('all') || groups.includes(g);
const tests = [
  ...(want('page') ? pageTests() : []),
  ...(want('layout') ? layoutTests({ browser, server, outDir, dist }) : []),
  ...(want('rig') ? rigTests({ browser, server, outDir, labNative, tmp }) : []),
];

let failed = 1;
try {
  failed = await runTests(tests, { only });
} finally {
  await cleanup();
  await server.close();
  fs.rmSync(tmp, { recursive: true, force: true });
}
console.log(`screenshots: ${outDir}`);
process.exit(failed ? 1 : 0);
