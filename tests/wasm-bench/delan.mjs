// Times the DeLaN workload in wasm: node delan.mjs [steps] [evals] [--samples N]
// (the same code `lab-native bench --json [--samples N]` times natively; one thread; the batches are
// drawn from N synthetic samples, 4096 by default, whose inputs stay in L2).
// node delan.mjs --products [rows]: each matrix product of a step alone (as `lab-native bench
// --products`; best of five, default one chunk's 195 rows) and the activation forward pass, one JSON object.
import { createRequire } from 'node:module';
const require = createRequire(import.meta.url);
const { DelanTrain, DelanEval, DelanProduct, DelanActivation, delan_kernels, delan_multiply_add_peak } = require(process.env.LAB_WASM_BENCH_PKG || './pkg/lab_wasm_bench.js');
const args = process.argv.slice(2);
const samplesAt = args.indexOf('--samples');
const samples = samplesAt >= 0 ? Number(args.splice(samplesAt, 2)[1]) : 4096;
if (args[0] === '--products') {
  const rows = Number(args[1] ?? 195);
  const products = [];
  // Every product for 300 ms first: V8 compiles the kernels with its optimising tier (TurboFan) in
  // the background while the baseline code runs; one product's own warm-up timed part of that.
  {
    const warm = Array.from({ length: DelanProduct.count() }, (_, i) => new DelanProduct(i, rows));
    for (const w0 = performance.now(); performance.now() - w0 < 300;) for (const p of warm) p.run(1);
    for (const p of warm) p.free();
  }
  for (let i = 0; i < DelanProduct.count(); i++) {
    const p = new DelanProduct(i, rows);
    const reps = Math.max(3, Math.round(1e8 / p.flops()));
    p.run(reps); // V8's optimising tier first
    let best = Infinity;
    for (let r = 0; r < 5; r++) {
      const t = performance.now();
      p.run(reps);
      best = Math.min(best, (performance.now() - t) / 1000 / reps);
    }
    products.push({ product: p.describe(), us: Math.round(best * 1e7) / 10, gflops: Math.round(p.flops() / best / 1e8) / 10 });
    p.free();
  }
  const act = new DelanActivation(rows);
  const actReps = Math.max(3, Math.round(3e6 / act.elements()));
  act.run(actReps);
  let actBest = Infinity;
  for (let r = 0; r < 5; r++) {
    const t = performance.now();
    act.run(actReps);
    actBest = Math.min(actBest, (performance.now() - t) / 1000 / actReps);
  }
  const activation_forward = { us: Math.round(actBest * 1e7) / 10, ns_per_element: Math.round(actBest * 1e12 / act.elements()) / 1000 };
  act.free();
  delan_multiply_add_peak(1 << 22); // the optimising tier first
  const t1 = performance.now();
  const flops = delan_multiply_add_peak(1 << 24);
  const peak = flops / ((performance.now() - t1) / 1000) / 1e9;
  console.log(JSON.stringify({ benchmark: 'delan products (wasm, node ' + process.version + ', 1 thread)', kernels: delan_kernels(), rows, products, activation_forward, multiply_add_peak_gflops: Math.round(peak * 10) / 10 }, null, 1));
  process.exit(0);
}
const steps = Number(args[0] ?? 300);
const evals = Number(args[1] ?? 20000);
const train = DelanTrain.with_samples(0, samples);
// Untimed steps for 300 ms first (on a trainer of their own, so that the timed one's loss does not
// depend on them): V8 runs new wasm code from its baseline compiler (Liftoff) until the optimising
// tier (TurboFan) has compiled it in the background; ten steps timed part of that (and measured
// ≈ 12 % less). The JAX anchor's first, compiling step is untimed too.
{
  const warm = DelanTrain.with_samples(1, samples);
  for (const w0 = performance.now(); performance.now() - w0 < 300;) warm.run(10);
  warm.free();
}
train.run(10);
let t0 = performance.now();
const loss = train.run(steps);
const trainS = (performance.now() - t0) / 1000;
const ev = new DelanEval(0);
ev.run(1000);
t0 = performance.now();
const sink = ev.run(evals);
const evalS = (performance.now() - t0) / 1000;
ev.run_f64(1000);
t0 = performance.now();
const sink64 = ev.run_f64(evals);
const eval64S = (performance.now() - t0) / 1000;
// The multiply-add peak of this thread (register-only loop, ≈ 0.25 s after a short calibration).
let t1 = performance.now();
delan_multiply_add_peak(1 << 20);
const perIter = Math.max(performance.now() - t1, 1e-3) / (1 << 20);
const iters = Math.min(Math.max(Math.round(250 / perIter), 1 << 20), 2 ** 32 - 1);
t1 = performance.now();
const peakFlops = delan_multiply_add_peak(iters);
const peakGflops = peakFlops / ((performance.now() - t1) / 1000) / 1e9;
const samplesPerS = steps * train.samples_per_step() / trainS;
const productsGflops = samplesPerS * train.product_flops_per_sample() / 1e9;
console.log(JSON.stringify({
  benchmark: 'delan (wasm, node ' + process.version + ', 1 thread)', kernels: delan_kernels(), steps,
  batch: train.samples_per_step(), samples, train_samples_per_s: Math.round(samplesPerS),
  eval_us_per_state: Math.round(evalS / evals * 1e9) / 1000,
  eval_f64_us_per_state: Math.round(eval64S / evals * 1e9) / 1000, final_loss: loss, checksum: sink + sink64,
  product_flop_per_sample: train.product_flops_per_sample(),
  products_gflops: Math.round(productsGflops * 10) / 10, multiply_add_peak_gflops: Math.round(peakGflops * 10) / 10,
  products_share_of_peak: Math.round(productsGflops / peakGflops * 1000) / 1000,
}));
