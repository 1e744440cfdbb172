// The real rig from the page (issue 18), end to end against the emulated QUBE: the page's rig worker
// speaks the serial protocol through the test relay (rig-relay.mjs) to `lab-native emulate` on a pty.
import fs from 'node:fs';
import path from 'node:path';
import { openLab, state, assert } from './lib.mjs';
import { startEmulator, stopEmulator, startRelay, boostRigPath } from './rig-relay.mjs';

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** The emulator's JSON-lines log: its tick records and end event. */
function readLog(file) {
  const ticks = [];
  const events = [];
  let end = null;
  for (const line of fs.readFileSync(file, 'utf8').split('\n')) {
    if (!line.trim()) continue;
    let o;
    try { o = JSON.parse(line); } catch { continue; }
    if (o.event === 'end') end = o;
    else if (o.fate !== undefined) ticks.push(o);
    else if (o.event) events.push(o);
  }
  return { ticks, events, end };
}

const boostedPages = new WeakSet();

/** Fill the Rig tab and press Connect, then Drive (the confirm step). */
async function drive(page, { limit = 5, calibrate = true, record = false, duration = '', policy = 'swingup' } = {}) {
  await page.click('#tab-rig');
  await page.selectOption('#sel-realrig-policy', policy);
  await page.fill('#inp-realrig-limit', String(limit));
  await page.fill('#inp-realrig-duration', String(duration));
  if ((await page.isChecked('#chk-realrig-calibrate')) !== calibrate) await page.click('#chk-realrig-calibrate');
  if ((await page.isChecked('#chk-realrig-record')) !== record) await page.click('#chk-realrig-record');
  // Real-time priority for the relay path where permitted (before the run: the relay, the network
  // service, the renderers' IO threads; the rig worker's thread once it exists, below).
  const boosted = boostedPages.has(page) ? [] : await boostRigPath();
  boostedPages.add(page);
  await page.click('#btn-realrig-connect');
  await page.waitForSelector('#realrig-confirm:not([hidden])');
  const said = await page.textContent('#txt-realrig-confirm');
  assert(said.includes(`${limit.toFixed(1)} V`), `the confirm step names the limit: ${said}`);
  assert((await state(page)).realRigRunning !== '1', 'nothing runs before the confirmation');
  await page.click('#btn-realrig-start');
  await page.waitForFunction(() => document.body.dataset.realRigRunning === '1', null, { polling: 50 });
  // The rig worker's thread exists once it opened the relay (`Opened` moved the phase on).
  await page.waitForFunction(() => document.body.dataset.realRigPhase !== 'opening', null, { timeout: 15_000, polling: 50 });
  return [...new Set([...boosted, ...(await boostRigPath({ workersOnly: true }))])];
}

/** Wait for `fn` in the page; on a timeout, say where the rig was. */
async function waitRig(page, fn, timeout) {
  try {
    await page.waitForFunction(fn, null, { timeout, polling: 100 });
  } catch (e) {
    const s = await state(page);
    const rig = Object.fromEntries(Object.entries(s).filter(([k]) => k.startsWith('realRig')));
    throw new Error(`${e.message}\n        rig: ${JSON.stringify(rig)}\n        ${await page.textContent('#realrig-reason')}`);
  }
}

const waitStopped = (page, timeout) =>
  page.waitForFunction(() => document.body.dataset.realRigStop, null, { timeout });

export function rigTests({ browser, server, outDir, labNative, tmp }) {
  let relay = null;
  let pageUrl = null;
  const ensureRelay = async () => {
    if (!relay) {
      relay = await startRelay();
      // This shared 2-core machine: the link's state timeout raised to 1 s (the CLI's tests use 300 ms);
      // the view (not looked at here) at a quarter scale, drawn every 30th frame: the Rig tab's tests
      // took 208 s of CPU drawing every sixth, 139 s so, and the bridge missed fewer commands
      // (BENCHMARKS.md, "The test suite on a fresh clone").
      pageUrl = `${server.url}?rig-relay=${encodeURIComponent(relay.url)}&rig-state-timeout-ms=1000&render-scale=0.25&draw-every=30`;
    }
  };
  const emulate = async (name, args) => {
    await ensureRelay();
    const log = path.join(outDir, `realrig-emulate-${name}.jsonl`);
    // --realtime: SCHED_FIFO where permitted; --watchdog-periods 250 (0.5 s) as the CLI's tests on
    // this loaded machine (the protocol's 5 are kept on a real bridge).
    const emu = await startEmulator(labNative, ['--system', 'furuta', '--realtime', '--watchdog-periods', '250', '--log', log, ...args]);
    relay.relay.target = emu.path;
    return { emu, log };
  };
  const finish = async ({ emu, log }) => {
    await stopEmulator(emu);
    return readLog(log);
  };
  const open = async () => {
    await ensureRelay();
    return openLab(browser, pageUrl);
  };
  const figures = {};

  return [
    ['rig tab: Connect is disabled without Web Serial and the page says why; with it, it names the bridge', async () => {
      // This chromium on http://127.0.0.1 (a secure context) has Web Serial; a browser without it is
      // played by removing `navigator.serial` before the page's scripts run.
      const withSerial = await openLab(browser, server.url);
      await withSerial.page.click('#tab-rig');
      const s = await state(withSerial.page);
      const said = await withSerial.page.textContent('#realrig-support');
      assert(s.realRigSupport === 'serial' && /1209:0001/.test(said), `${s.realRigSupport}: ${said}`);
      assert(!(await withSerial.page.isDisabled('#btn-realrig-connect')), 'Connect is enabled with Web Serial');
      fs.writeFileSync(path.join(outDir, 'realrig-tab.png'), await withSerial.page.screenshot());
      assert(withSerial.problems.length === 0, withSerial.problems.join('\n'));
      await withSerial.page.close();
      const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
      await page.addInitScript(() => { delete Navigator.prototype.serial; });
      await page.goto(server.url, { waitUntil: 'load' });
      await page.waitForFunction(() => document.body.dataset.ready === '1');
      await page.click('#tab-rig');
      const without = await page.textContent('#realrig-support');
      assert((await state(page)).realRigSupport === 'none', 'no Web Serial detected');
      assert(await page.isDisabled('#btn-realrig-connect'), 'Connect is disabled without Web Serial');
      assert(/no Web Serial: use Chromium, Chrome or Edge/.test(without), `the reason: ${without}`);
      console.log(`        with Web Serial: "${said}"; without: "${without}"`);
      await page.close();
    }],
    ['rig over the test relay: calibrate, swing up and balance with the analytic model, stop with Space', async () => {
      const run = await emulate('analytic', ['--plant', 'realistic']);
      const { page, problems } = await open();
      const t0 = Date.now();
      const boosted = await drive(page, { limit: 10, calibrate: true });
      console.log(`        real-time priority: ${boosted.length ? boosted.join(' ') : 'not permitted'}`);
      await waitRig(page, () => document.body.dataset.realRigConnected === '1', 10_000);
      await waitRig(page, () => document.body.dataset.realRigPhase === 'calibrating', 10_000);
      await waitRig(page, () => Number(document.body.dataset.realRigCalStep) >= 2, 30_000);
      fs.writeFileSync(path.join(outDir, 'realrig-calibrating.png'), await page.screenshot());
      await waitRig(page, () => document.body.dataset.realRigPhase === 'running', 60_000);
      const tCal = Date.now();
      // Live gains: a Control-tab slider moved during the run reaches the rig worker (the confirmed
      // voltage limit stays); the swing-up and balance below run with it.
      await page.click('#tab-control');
      await page.focus('#k-energy');
      await page.keyboard.press('ArrowRight');
      await waitRig(page, () => Number(document.body.dataset.realRigGains) >= 1, 5_000);
      await page.click('#tab-rig');
      await waitRig(page, () => Number(document.body.dataset.realRigBalanceS) > 3, 40_000);
      const tBal = Date.now();
      const s = await state(page);
      assert(s.realRigBalancing === '1', `balancing: ${s.realRigBalancing}, mode ${s.realRigMode}`);
      fs.writeFileSync(path.join(outDir, 'realrig-balancing.png'), await page.screenshot());
      await page.keyboard.press('Space');
      await waitStopped(page, 5_000);
      const e = await state(page);
      const reason = await page.textContent('#realrig-reason');
      assert(e.realRigStop === 'stopped' && /Space/.test(reason) && /amplifier off/.test(reason), `${e.realRigStop}: ${reason}`);
      assert(e.realRigConfirmed === '1', 'the bridge confirmed the stop');
      const log = await finish(run);
      const last = log.ticks[log.ticks.length - 1];
      assert(last && !last.amp && last.duty === 0, `the emulator's last tick: ${JSON.stringify(last)}`);
      figures.analytic = { p50: Number(e.realRigLatencyP50), p99: Number(e.realRigLatencyP99), max: Number(e.realRigLatencyMax), states: Number(e.realRigStates), missing: Number(e.realRigCmdMissing), late: Number(e.realRigCmdLate), lost: Number(e.realRigLost) };
      console.log(`        calibrated in ${((tCal - t0) / 1000).toFixed(1)} s, balanced 3 s after ${((tBal - tCal) / 1000).toFixed(1)} s; loop latency p50 ${e.realRigLatencyP50} µs, p99 ${e.realRigLatencyP99} µs, max ${e.realRigLatencyMax} µs over ${e.realRigStates} states; bridge: ${e.realRigCmdMissing} missing, ${e.realRigCmdLate} late; ${e.realRigLost} lost`);
      assert(problems.length === 0, problems.join('\n'));
      await page.close();
    }],
    ['rig over the test relay: a DeLaN trained in the page swings up, balances and records 30 s into the data set', async () => {
      const { page, problems } = await open();
      await page.click('#tab-learn');
      await page.click('#btn-learn');
      await page.waitForFunction(() => ['done', 'failed'].includes(document.body.dataset.learn), null, { timeout: 300_000 });
      const l = await state(page);
      assert(l.learn === 'done' && l.model === 'delan', `Learn: ${l.learn}, model ${l.model}: ${await page.textContent('#txt-learn')}`);
      const run = await emulate('delan', ['--plant', 'realistic']);
      await drive(page, { limit: 10, calibrate: true, record: true, duration: 30 });
      await waitRig(page, () => document.body.dataset.realRigPhase === 'running', 60_000);
      await waitStopped(page, 45_000);
      await waitRig(page, () => document.body.dataset.realRigRecorded, 5_000);
      const s = await state(page);
      const reason = await page.textContent('#realrig-reason');
      assert(s.realRigModel === 'delan', `the rig ran ${s.realRigModel}`);
      assert(s.realRigStop === 'finished', `${s.realRigStop}: ${reason}`);
      assert(Number(s.realRigBalanceS) > 10, `balanced ${s.realRigBalanceS} s of 30 with DeLaN`);
      const rows = Number(s.realRigRecorded);
      assert(rows >= 14_900 && rows <= 15_001, `recorded ${rows} rows in 30 s`);
      assert(Number(s.dataset) === rows, `the data set has ${s.dataset} samples`);
      assert(/plant=rig|samples/.test(await page.textContent('#txt-dataset')), 'the data set is shown');
      fs.writeFileSync(path.join(outDir, 'realrig-delan-recorded.png'), await page.screenshot());
      const log = await finish(run);
      const last = log.ticks[log.ticks.length - 1];
      assert(last && !last.amp, 'the emulator ends with the amplifier off');
      figures.delan = { p50: Number(s.realRigLatencyP50), p99: Number(s.realRigLatencyP99), max: Number(s.realRigLatencyMax), states: Number(s.realRigStates), missing: Number(s.realRigCmdMissing), late: Number(s.realRigCmdLate) };
      console.log(`        DeLaN: balanced ${s.realRigBalanceS} s of 30; ${rows} rows recorded; loop latency p50 ${s.realRigLatencyP50} µs, p99 ${s.realRigLatencyP99} µs; bridge: ${s.realRigCmdMissing} missing, ${s.realRigCmdLate} late`);
      // Then train on it: DeLaN training in the page's worker starts on the rig's rows (the gate and
      // the swap are the Learn tab's, as for simulated data; stopped here after the first steps).
      await page.click('#tab-learn');
      const stepBefore = (await state(page)).trainStep;
      await page.click('#btn-train');
      await page.waitForFunction((before) => document.body.dataset.trainDone === '' && document.body.dataset.trainStep !== before && Number(document.body.dataset.trainStep) > 0, stepBefore, { timeout: 60_000 });
      const trained = await state(page);
      assert(Number(trained.dataset) === rows, `training on the recording (${trained.dataset} samples)`);
      await page.click('#btn-train-stop');
      console.log(`        training on the recording started: step ${trained.trainStep} on ${trained.dataset} samples`);
      // SysID fits the same recording, prepared as DeLaN's data are (the causal estimates re-derived).
      await page.click('#btn-sysid');
      await page.waitForFunction(() => document.body.dataset.sysid === 'fitted' || /failed|could not/.test(document.getElementById('txt-sysid').textContent), null, { timeout: 90_000 });
      const fit = await page.textContent('#txt-sysid');
      assert((await state(page)).sysid === 'fitted', `SysID on the rig recording: ${fit}`);
      console.log(`        SysID on the recording: ${fit.split('\n')[0]}`);
      assert(problems.length === 0, problems.join('\n'));
      await page.close();
    }],
    ['rig over the test relay: the stop button, a hidden tab, every emulator fault, a NaN, a dead worker, reload and close end in the safe state (the reason on screen)', async () => {
      const { page, problems } = await open();
      const cases = [
        ['stop button', [], async () => { await sleep(1500); await page.click('#btn-realrig-stop'); }, /stop button/, ['stopped']],
        ['hidden tab', [], async () => {
          await sleep(1500);
          await page.evaluate(() => { Object.defineProperty(document, 'hidden', { value: true, configurable: true }); document.dispatchEvent(new Event('visibilitychange')); });
        }, /hidden/, ['stopped']],
        ['drop', ['--faults', 'drop=100%@2.5'], null, /State frame|no State|silent|timeout/i, ['timeout']],
        ['corrupt', ['--faults', 'corrupt=100%@2.5'], null, /bad|undecodable|segments|CRC/i, ['bad-frames']],
        ['late', ['--faults', 'late=100%:15@2.5'], null, /./, ['timeout', 'device-fault']],
        ['drop-cmd', ['--faults', 'drop-cmd=100%@2.5'], null, /watchdog/i, ['device-fault']],
        ['disconnect', ['--faults', 'disconnect@2.5'], null, /went away|disconnect/i, ['disconnected']],
        ['silence', ['--faults', 'silence@2.5'], null, /State frame|silent|timeout/i, ['timeout']],
        ['stall', ['--faults', 'stall@2.5'], null, /stall/i, ['device-fault']],
        ['ampfault', ['--faults', 'ampfault@2.5'], null, /amp-fault/i, ['device-fault']],
        ['deaf', ['--faults', 'deaf@2.5'], null, /watchdog/i, ['device-fault']],
      ];
      const lines = [];
      for (const [name, args, act, want, codes] of cases) {
        const t0 = Date.now();
        const run = await emulate(name.replace(/ /g, '-'), ['--plant', 'ideal', ...args]);
        await drive(page, { limit: 5, calibrate: false });
        // A fault 2.5 s into the emulator's run (its clock starts before the page has connected: at
        // 1.5 s a loaded machine had streamed fewer than the 500 States asked for below) may have
        // stopped the run before this poll saw it running.
        await waitRig(page, () => document.body.dataset.realRigPhase === 'running' || document.body.dataset.realRigStop, 10_000);
        // The page's own stops act once the rig has run for a while (States counted, not wall time:
        // on a loaded machine the first second may bring fewer).
        if (act) await waitRig(page, () => Number(document.body.dataset.realRigStates) > 600 || document.body.dataset.realRigStop, 15_000);
        if (act) await act();
        await waitStopped(page, 15_000);
        const s = await state(page);
        const reason = await page.textContent('#realrig-reason');
        const visible = await page.isVisible('#realrig-reason');
        const log = await finish(run);
        const last = log.ticks[log.ticks.length - 1];
        const safe = name === 'disconnect' || (last && !last.amp && last.duty === 0);
        assert(Number(s.realRigStates) > 500 && log.ticks.some((t) => t.amp), `${name}: the rig ran before the fault (${s.realRigStates} states)`);
        lines.push(`${name} (${((Date.now() - t0) / 1000).toFixed(1)} s): ${s.realRigStop} — ${reason}`);
        assert(codes.includes(s.realRigStop), `${name}: stopped as ${s.realRigStop}: ${reason}`);
        assert(visible && want.test(reason), `${name}: the reason on screen: ${reason}`);
        assert(safe, `${name}: the emulator's last tick drives: ${JSON.stringify(last)}`);
        if (name === 'ampfault' || name === 'disconnect') {
          await page.evaluate(() => document.getElementById('realrig-reason').scrollIntoView({ block: 'center' }));
          fs.writeFileSync(path.join(outDir, `realrig-fault-${name}.png`), await page.screenshot());
        }
        if (name === 'hidden tab') await page.evaluate(() => { delete document.hidden; });
      }
      // A NaN in the state and a worker that dies (the tests' hooks, as `lab-native --test-hook`).
      for (const [name, hook, want, code] of [
        ['nan', 'nan@1.5', /non-finite|NaN/, 'non-finite'],
        ['worker panic', 'panic@1.5', /rig worker failed/, 'error'],
      ]) {
        const t0 = Date.now();
        const hooked = await openLab(browser, `${pageUrl}&rig-test-hook=${hook}`);
        const run = await emulate(name.replace(/ /g, '-'), ['--plant', 'ideal']);
        await drive(hooked.page, { limit: 5, calibrate: false });
        await waitRig(hooked.page, () => document.body.dataset.realRigPhase === 'running' || document.body.dataset.realRigStop, 10_000);
        await waitStopped(hooked.page, 15_000);
        const s = await state(hooked.page);
        const reason = await hooked.page.textContent('#realrig-reason');
        const visible = await hooked.page.isVisible('#realrig-reason');
        await sleep(1000);
        const log = await finish(run);
        const last = log.ticks[log.ticks.length - 1];
        const stopFrame = log.events.some((e) => e.event === 'stop');
        lines.push(`${name} (${((Date.now() - t0) / 1000).toFixed(1)} s): ${s.realRigStop} — ${reason} [Stop frame at the emulator: ${stopFrame ? 'yes' : 'no'}]`);
        assert(s.realRigStop === code, `${name}: stopped as ${s.realRigStop}: ${reason}`);
        assert(visible && want.test(reason), `${name}: the reason on screen: ${reason}`);
        assert(last && !last.amp && last.duty === 0, `${name}: the emulator's last tick drives: ${JSON.stringify(last)}`);
        if (name === 'worker panic') {
          assert(stopFrame, "the panic hook's Stop reached the emulator");
          fs.writeFileSync(path.join(outDir, 'realrig-fault-worker-panic.png'), await hooked.page.screenshot());
          // The panic itself is the expected page error here.
          hooked.problems.splice(0, hooked.problems.length, ...hooked.problems.filter((p) => !/panic|unreachable|rig worker/i.test(p)));
        }
        assert(hooked.problems.length === 0, hooked.problems.join('\n'));
        await hooked.page.close();
      }
      // Reloading and closing the tab while the rig runs: the page's Stop (or, if the worker was
      // ended first, the bridge's watchdog) leaves the amplifier off.
      for (const name of ['reload', 'close']) {
        const t0 = Date.now();
        const run = await emulate(name, ['--plant', 'ideal']);
        await drive(page, { limit: 5, calibrate: false });
        await waitRig(page, () => document.body.dataset.realRigPhase === 'running', 10_000);
        await sleep(1500);
        if (name === 'reload') {
          await page.reload({ waitUntil: 'load' });
          await page.waitForFunction(() => document.body.dataset.ready === '1');
          assert((await state(page)).realRigRunning !== '1', 'nothing runs after the reload');
        } else {
          await page.close({ runBeforeUnload: true });
        }
        await sleep(1500);
        const log = await finish(run);
        const last = log.ticks[log.ticks.length - 1];
        const stopFrame = log.events.some((e) => e.event === 'stop');
        lines.push(`${name} (${((Date.now() - t0) / 1000).toFixed(1)} s): the emulator's last tick ${JSON.stringify(last && { amp: last.amp, duty: last.duty })}, Stop frame received: ${stopFrame ? 'yes' : 'no (the watchdog)'}; end: ${log.end && log.end.reason}`);
        assert(last && !last.amp && last.duty === 0, `${name}: the emulator's last tick drives: ${JSON.stringify(last)}`);
      }
      console.log(`        ${lines.join('\n        ')}`);
      assert(problems.length === 0, problems.join('\n'));
      if (figures.analytic) fs.writeFileSync(path.join(outDir, 'realrig-timing.json'), JSON.stringify(figures, null, 2));
      await relay.close();
      relay = null;
    }],
  ];
}
