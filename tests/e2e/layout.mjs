// Layout, camera and touch checks of the page on the screens a class uses (issue 12): the four
// viewports, no overlapping panels, plots or labels, every control reachable, the pendulum's tip inside
// the 3D view whatever its angle, plots at device resolution whatever the scene's scale, pinch and tap.
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';
import { openLab, state, waitSimTime, pixelDifference, assert } from './lib.mjs';

/** The viewports the layout is checked at (CSS px). */
export const VIEWPORTS = [[1280, 800], [1024, 768], [768, 1024], [390, 844]];

// In the page: boxes of the regions and labels, clipped by their scrolling ancestors, and what covers
// what. Returns a list of problems (empty = fine) and a summary.
export function inspectLayout() {
  const problems = [];
  const vw = window.innerWidth; const vh = window.innerHeight;
  const visible = (el) => {
    if (!el.isConnected || el.closest('[hidden]')) return null;
    const cs = getComputedStyle(el);
    if (cs.display === 'none' || cs.visibility === 'hidden' || Number(cs.opacity) === 0) return null;
    const r = el.getBoundingClientRect();
    if (r.width <= 1 && r.height <= 1) return null; // visually hidden (kept for screen readers)
    let x0 = r.left; let y0 = r.top; let x1 = r.right; let y1 = r.bottom;
    for (let a = el.parentElement; a; a = a.parentElement) {
      const s = getComputedStyle(a);
      if (s.overflowX !== 'visible' || s.overflowY !== 'visible') {
        const ar = a.getBoundingClientRect();
        x0 = Math.max(x0, ar.left); y0 = Math.max(y0, ar.top); x1 = Math.min(x1, ar.right); y1 = Math.min(y1, ar.bottom);
      }
    }
    x0 = Math.max(x0, 0); y0 = Math.max(y0, 0); x1 = Math.min(x1, vw); y1 = Math.min(y1, vh);
    return x1 - x0 >= 1 && y1 - y0 >= 1 ? { x0, y0, x1, y1 } : null;
  };
  const overlap = (a, b) => Math.max(0, Math.min(a.x1, b.x1) - Math.max(a.x0, b.x0)) * Math.max(0, Math.min(a.y1, b.y1) - Math.max(a.y0, b.y0));
  const name = (el) => `${el.tagName.toLowerCase()}${el.id ? '#' + el.id : ''}${el.className && typeof el.className === 'string' ? '.' + el.className.trim().split(/\s+/).join('.') : ''} "${(el.textContent || el.value || '').trim().slice(0, 30)}"`;

  // 1. Regions: the bar, the 3D view, each plot, the panel must not overlap.
  const regions = [...document.querySelectorAll('header.bar, #slot-view, figure.plot, aside.panel')]
    .map((el) => ({ el, r: visible(el) })).filter((x) => x.r);
  for (let i = 0; i < regions.length; i++) {
    for (let j = i + 1; j < regions.length; j++) {
      const a = overlap(regions[i].r, regions[j].r);
      if (a > 1) problems.push(`regions overlap by ${a.toFixed(0)} px²: ${name(regions[i].el)} and ${name(regions[j].el)}`);
    }
  }
  // 2. Labels: text must not overlap other text or another plot's area, nor be covered.
  const selector = 'h1, h2, .help, label, button, select, input, dt, dd, .status-line, figcaption > span, .legend .key, .ticks .tx, .ticks .ty, .ticks .axis-label, .hud > *, #status, .hint, progress, .table-wrap';
  const labels = [...document.querySelectorAll(selector)]
    .filter((el) => !(el.tagName === 'INPUT' && el.type === 'file'))
    .map((el) => ({ el, r: visible(el) })).filter((x) => x.r);
  for (let i = 0; i < labels.length; i++) {
    for (let j = i + 1; j < labels.length; j++) {
      const A = labels[i]; const B = labels[j];
      if (A.el.contains(B.el) || B.el.contains(A.el)) continue;
      // A label and the control it names may sit on one line (a label wraps its radio button).
      if (A.el.tagName === 'LABEL' && (A.el.htmlFor === B.el.id || A.el.contains(B.el))) continue;
      if (B.el.tagName === 'LABEL' && (B.el.htmlFor === A.el.id || B.el.contains(A.el))) continue;
      const a = overlap(A.r, B.r);
      if (a > 2) problems.push(`labels overlap by ${a.toFixed(0)} px²: ${name(A.el)} and ${name(B.el)}`);
    }
  }
  const areas = [...document.querySelectorAll('.plot-area')].map((el) => ({ el, r: visible(el) })).filter((x) => x.r);
  for (const L of labels) {
    for (const A of areas) {
      if (A.el.contains(L.el)) continue;
      const a = overlap(L.r, A.r);
      if (a > 2) problems.push(`a label covers a plot by ${a.toFixed(0)} px²: ${name(L.el)} on ${A.el.dataset.plot}`);
    }
  }
  let covered = 0;
  for (const L of labels) {
    const cx = (L.r.x0 + L.r.x1) / 2; const cy = (L.r.y0 + L.r.y1) / 2;
    const hit = document.elementFromPoint(cx, cy);
    if (hit && !(hit === L.el || L.el.contains(hit) || hit.contains(L.el))) {
      covered++;
      if (covered <= 8) problems.push(`covered: ${name(L.el)} lies under ${name(hit)}`);
    }
  }
  const view = visible(document.getElementById('slot-view'));
  return { problems, labels: labels.length, regions: regions.length, viewH: view ? view.y1 - view.y0 : 0, viewW: view ? view.x1 - view.x0 : 0 };
}

// In the page: every control of the visible pane and the bar can be scrolled into view and is then the
// element under its own centre (nothing drawn over it).
export function inspectReach() {
  const problems = [];
  const controls = [...document.querySelectorAll('header button, header select, #slot-view button, .tabs [role=tab], .pane:not([hidden]) button, .pane:not([hidden]) select, .pane:not([hidden]) input, .pane:not([hidden]) .file-button')]
    // (Controls not displayed at all — the realistic plant's sliders on the ideal plant — are not offered.)
    .filter((el) => !(el.tagName === 'INPUT' && el.type === 'file') && el.getClientRects().length > 0);
  for (const el of controls) {
    el.scrollIntoView({ block: 'center', inline: 'center' });
    const r = el.getBoundingClientRect();
    const cx = (r.left + r.right) / 2; const cy = (r.top + r.bottom) / 2;
    if (r.width < 1 || r.height < 1) { problems.push(`no size: #${el.id || el.name}`); continue; }
    if (cx < 0 || cy < 0 || cx > window.innerWidth || cy > window.innerHeight) { problems.push(`cannot be scrolled into view: #${el.id || el.name}`); continue; }
    const hit = document.elementFromPoint(cx, cy);
    if (!(hit === el || el.contains(hit) || (hit && hit.closest('label') && hit.closest('label').contains(el)) || (el.tagName === 'INPUT' && hit && hit.tagName === 'LABEL' && hit.contains(el)))) {
      problems.push(`#${el.id || el.name || el.textContent.trim()} is under ${hit ? hit.tagName.toLowerCase() + (hit.id ? '#' + hit.id : '') : 'nothing'}`);
    }
  }
  document.getElementById('stage').scrollTop = 0;
  document.querySelector('aside.panel').scrollTop = 0;
  window.scrollTo(0, 0);
  return { problems, controls: controls.length };
}

// In the page: sample the pendulum tip every animation frame (the last drawn frame's: its place and
// the pendulum's angle in it); classify hanging / mid-swing / upright.
function watchTip() {
  window.__tip = { outside: [], seen: { hanging: 0, mid: 0, upright: 0 }, n: 0, worst: 1e9 };
  const tick = () => {
    const d = document.body.dataset;
    if (d.tip) {
      const [x, y, w, h, a] = d.tip.split(',').map(Number);
      const wrapped = Math.abs(Math.atan2(Math.sin(a), Math.cos(a)));
      const T = window.__tip; T.n++;
      const margin = Math.min(x, y, w - x, h - y);
      T.worst = Math.min(T.worst, margin);
      if (margin < 0 && T.outside.length < 5) T.outside.push(`α ${a.toFixed(2)}: tip (${x}, ${y}) in ${w} × ${h}`);
      if (wrapped > 2.6) T.seen.hanging++; else if (wrapped > 1.2 && wrapped < 1.9) T.seen.mid++; else if (wrapped < 0.3) T.seen.upright++;
    }
    requestAnimationFrame(tick);
  };
  tick();
}

/** The layout tests, run by run.mjs with its browser, server and output folder. */
export function layoutTests({ browser, server, outDir, dist }) {
  const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
  return [
    ['the two wasm modules stay under the page budget of 2 MB gzipped', async () => {
      // The page's module and the training worker's load with the page; the rig worker's
      // (lab-web-rig) only when a run on the real rig starts, so it has its own budget.
      const all = fs.readdirSync(dist).filter((f) => f.endsWith('.wasm'));
      const gz = (f) => zlib.gzipSync(fs.readFileSync(path.join(dist, f)), { level: 9 }).length;
      const files = all.filter((f) => f !== 'lab-web-rig_bg.wasm');
      const sizes = files.map((f) => [f, gz(f)]);
      const total = sizes.reduce((n, [, b]) => n + b, 0);
      const rig = all.includes('lab-web-rig_bg.wasm') ? gz('lab-web-rig_bg.wasm') : null;
      console.log(`        ${sizes.map(([f, b]) => `${f} ${(b / 1e6).toFixed(3)} MB`).join(', ')}; total ${(total / 1e6).toFixed(3)} MB gzipped; on demand: lab-web-rig_bg.wasm ${rig === null ? '–' : (rig / 1e6).toFixed(3)} MB`);
      assert(files.length === 2, `expected the page's and the worker's module, found ${files.join(', ')}`);
      assert(total < 2e6, `the modules are ${(total / 1e6).toFixed(2)} MB gzipped (budget 2 MB)`);
      assert(rig !== null && rig < 0.5e6, `the rig worker's module: ${rig} bytes gzipped (budget 0.5 MB)`);
    }],
    ['layout at 1280×800, 1024×768, 768×1024, 390×844: no overlaps, every control reachable, readable view', async () => {
      const report = [];
      for (const [width, height] of VIEWPORTS) {
        for (const system of ['furuta', 'cartpole']) {
          // The view drawn every sixth frame (at full scale: the screenshots show it); the layout is
          // the page's, whatever the view draws (BENCHMARKS.md: the sweeps' CPU).
          const { page, problems } = await openLab(browser, `${server.url}?draw-every=6#system=${system}`, { width, height });
          await waitSimTime(page, 1.5);
          await page.screenshot({ path: path.join(outDir, `layout-${system}-${width}x${height}.png`) });
          const all = [];
          for (const tab of ['control', 'plant', 'learn', 'files']) {
            await page.click(`#tab-${tab}`);
            await sleep(50);
            const l = await page.evaluate(inspectLayout);
            const r = await page.evaluate(inspectReach);
            all.push(...l.problems.map((p) => `[${tab}] ${p}`), ...r.problems.map((p) => `[${tab}] ${p}`));
            if (tab === 'control') {
              report.push(`${system} ${width}×${height}: view ${l.viewW.toFixed(0)}×${l.viewH.toFixed(0)}, ${l.labels} labels, ${r.controls} controls`);
              assert(l.viewH >= 200 && l.viewW >= 300, `${system} ${width}×${height}: the 3D view is only ${l.viewW}×${l.viewH}`);
            }
          }
          if (system === 'furuta') await page.screenshot({ path: path.join(outDir, `layout-${width}x${height}-files-tab.png`) });
          assert(all.length === 0, `${system} ${width}×${height}:\n${[...new Set(all)].slice(0, 20).join('\n')}`);
          assert(problems.length === 0, problems.join('\n'));
          await page.close();
        }
      }
      console.log(`        ${report.join('\n        ')}`);
    }],
    ['the camera keeps the pendulum tip in the 3D view at hanging, mid-swing and upright, both systems, four viewports', async () => {
      const report = [];
      for (const [width, height] of VIEWPORTS) {
        for (const system of ['furuta', 'cartpole']) {
          // The camera's framing is a function of the view's aspect and the system, not of the
          // frame rate or the scene's resolution: a third of the frames drawn, at a quarter scale.
          const { page, problems } = await openLab(browser, `${server.url}?render-scale=0.25&draw-every=3#system=${system}`, { width, height });
          await page.evaluate(watchTip);
          await page.click('#reset');
          await page.waitForFunction(() => window.__tip.seen.upright > 30 && window.__tip.seen.mid >= 2 && window.__tip.seen.hanging >= 2, null, { timeout: 60_000 })
            .catch(async () => { throw new Error(`${system} ${width}×${height}: states seen ${JSON.stringify(await page.evaluate(() => window.__tip.seen))}`); });
          const T = await page.evaluate(() => window.__tip);
          report.push(`${system} ${width}×${height}: ${T.n} frames, closest approach to the view's edge ${T.worst.toFixed(0)} px`);
          assert(T.outside.length === 0, `${system} ${width}×${height}: the tip left the view: ${T.outside.join('; ')}`);
          assert(problems.length === 0, problems.join('\n'));
          await page.close();
        }
      }
      console.log(`        ${report.join('\n        ')}`);
    }],
    ['the plots stay at device resolution when the scene renders at 0.4×', async () => {
      const shots = {};
      for (const scale of ['1', '0.4']) {
        const { page, problems } = await openLab(browser, `${server.url}?render-scale=${scale}`, { width: 1280, height: 800 });
        await waitSimTime(page, 1.0);
        // The training-loss plot holds no data yet: its frame and grid are the same picture at any time.
        shots[scale] = {
          loss: await page.locator('[data-plot=loss]').screenshot(),
          view: await page.locator('#slot-view').screenshot(),
          ratio: (await state(page)).pixelRatio,
          scale: (await state(page)).renderScale,
        };
        assert(problems.length === 0, problems.join('\n'));
        await page.close();
      }
      fs.writeFileSync(path.join(outDir, 'render-scale-0.4-view.png'), shots['0.4'].view);
      fs.writeFileSync(path.join(outDir, 'render-scale-0.4-loss-plot.png'), shots['0.4'].loss);
      const plotDiff = await (async () => {
        const { page } = await openLab(browser, server.url);
        const d = await pixelDifference(page, shots['1'].loss, shots['0.4'].loss);
        await page.close();
        return d;
      })();
      console.log(`        loss plot: ${(100 * plotDiff).toFixed(3)} % of pixels differ between scene scale 1 and 0.4; surface ${shots['0.4'].ratio} px/CSS px`);
      assert(shots['0.4'].scale === '0.40' && shots['1'].scale === '1.00', `scene scales ${shots['0.4'].scale}, ${shots['1'].scale}`);
      assert(shots['0.4'].ratio === shots['1'].ratio, `pixel ratio ${shots['0.4'].ratio} vs ${shots['1'].ratio}`);
      assert(plotDiff < 0.002, `the plot changed with the scene's scale: ${(100 * plotDiff).toFixed(2)} % of pixels differ`);
    }],
    ['touch: pinch zooms and keeps the view on resize, Reset view frames again, a tap pushes the pendulum', async () => {
      const context = await browser.newContext({ viewport: { width: 768, height: 1024 }, hasTouch: true, isMobile: false });
      const page = await context.newPage();
      const problems = [];
      page.on('pageerror', (e) => problems.push(e.message));
      await page.goto(server.url);
      await page.waitForFunction(() => document.body.dataset.ready === '1');
      await waitSimTime(page, 1.0);
      const cdp = await context.newCDPSession(page);
      const box = await page.locator('#slot-view').boundingBox();
      const cx = box.x + box.width / 2; const cy = box.y + box.height * 0.8;
      const d0 = Number((await state(page)).cameraDistance);
      const touch = (type, spread) => cdp.send('Input.dispatchTouchEvent', {
        type, touchPoints: type === 'touchEnd' ? [] : [{ x: cx - spread, y: cy, id: 1 }, { x: cx + spread, y: cy, id: 2 }],
      });
      await touch('touchStart', 40);
      for (let s = 50; s <= 160; s += 10) { await touch('touchMove', s); await sleep(20); }
      await touch('touchEnd', 0);
      await sleep(100);
      const pinched = await state(page);
      console.log(`        pinch out: camera ${d0.toFixed(3)} m → ${Number(pinched.cameraDistance).toFixed(3)} m`);
      assert(Number(pinched.cameraDistance) < 0.6 * d0 && pinched.cameraUser === '1', `pinch did not zoom in: ${d0} → ${pinched.cameraDistance}`);
      await page.setViewportSize({ width: 1024, height: 768 });
      await sleep(300);
      assert((await state(page)).cameraDistance === pinched.cameraDistance, 'a resize threw away the user\'s zoom');
      await page.tap('#btn-view-reset');
      await page.waitForFunction(() => document.body.dataset.cameraUser === '0');
      await sleep(100);
      const framed = Number((await state(page)).cameraDistance);
      assert(framed > Number(pinched.cameraDistance) * 1.5, `Reset view did not frame again: ${framed}`);
      // A slider follows a finger: a tap near its right end sets a high value.
      const ke0 = (await state(page)).ke;
      const slider = await page.locator('#k-energy').boundingBox();
      await page.touchscreen.tap(slider.x + slider.width * 0.95, slider.y + slider.height / 2);
      await page.waitForFunction((ke0) => document.body.dataset.ke !== ke0, ke0, { timeout: 5000 })
        .catch(() => { throw new Error('a tap on the energy-gain slider did not change it'); });
      // A tap on the pendulum pushes it.
      await page.click('#btn-play');
      await page.waitForFunction(() => document.body.dataset.running === '0');
      const vbox = await page.locator('#slot-view').boundingBox();
      const [x, y] = (await state(page)).tip.split(',').map(Number);
      const piv = await page.evaluate(() => document.body.dataset.tip);
      await page.touchscreen.tap(vbox.x + x, vbox.y + y);
      await page.waitForFunction(() => document.body.dataset.pushed !== undefined, null, { timeout: 5000 })
        .catch(() => { throw new Error(`a tap at the tip (${piv}) did not push the pendulum`); });
      assert(problems.length === 0, problems.join('\n'));
      await context.close();
    }],
  ];
}
