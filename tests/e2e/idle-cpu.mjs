// Chromium's CPU on an idle lab page, per process type (cores busy over 15 s, after 2 s to settle),
// for each page query given: `node tests/e2e/idle-cpu.mjs "?render-scale=0.25&draw-every=30" …`
// (dist/ from `cargo xtask test --only web-build`; DIST overrides it). BENCHMARKS.md, "The test suite on a
// fresh clone".
import { launchChromium, serveStatic, openLab } from './lib.mjs';
import fs from 'node:fs';
const server = await serveStatic(process.env.DIST || 'dist');
const { browser, cleanup } = await launchChromium();
const procs = () => {
  const out = {};
  for (const pid of fs.readdirSync('/proc').filter((d) => /^\d+$/.test(d))) {
    let cmd; try { cmd = fs.readFileSync(`/proc/${pid}/cmdline`, 'utf8'); } catch { continue; }
    if (!cmd.includes('chromium')) continue;
    const m = cmd.match(/--type=([a-z-]+)/); const type = m ? m[1] : 'browser';
    const st = fs.readFileSync(`/proc/${pid}/stat`, 'utf8').split(') ')[1].split(' ');
    out[type] = (out[type] || 0) + (Number(st[11]) + Number(st[12])) / 100;
  }
  return out;
};
for (const q of process.argv.slice(2)) {
  const { page } = await openLab(browser, `${server.url}${q}`);
  await new Promise((r) => setTimeout(r, 2000));
  const a = procs(); const t0 = Date.now();
  await new Promise((r) => setTimeout(r, 15000));
  const b = procs(); const dt = (Date.now() - t0) / 1000;
  const d = Object.fromEntries(Object.keys(b).map((k) => [k, ((b[k] - (a[k] || 0)) / dt).toFixed(2)]));
  console.log(q, JSON.stringify(d));
  await page.close();
}
await cleanup(); await server.close();
