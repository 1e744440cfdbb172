//! `lab-native bench`: DeLaN training throughput and single-state evaluation time of the paper-sized
//! network (2 DoF, trunk 2 × 64 softplus, batch 512; `f32` training, `f64` evaluation).

use crate::error::{CliError, CliResult};
use crate::threads::Threads;
use lab_core::delan::bench::{product_shapes, ActivationBench, EvalBench, ProductBench, ProductShape, TrainBench};
use lab_core::delan::kernels::{self, Isa};
use std::time::Instant;

/// The `f32` multiply-add peak (GFLOP/s) of `threads` threads running
/// [`kernels::multiply_add_peak`] at once for about a quarter of a second.
fn multiply_add_peak(isa: Isa, threads: usize) -> f64 {
    // Calibrate the iterations to ≈ 0.25 s on one thread.
    let t0 = Instant::now();
    let (sink, _) = kernels::multiply_add_peak(isa, 1 << 20);
    std::hint::black_box(sink);
    let per_iter = t0.elapsed().as_secs_f64().max(1e-9) / f64::from(1u32 << 20);
    let iters = ((0.25 / per_iter) as usize).clamp(1 << 20, 1 << 32);
    let t1 = Instant::now();
    let flops: u64 = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads).map(|_| s.spawn(|| kernels::multiply_add_peak(isa, iters))).collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().map_or(0, |(sink, f)| {
                    std::hint::black_box(sink);
                    f
                })
            })
            .sum()
    });
    flops as f64 / t1.elapsed().as_secs_f64() / 1e9
}

/// Arguments of `bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Timed training steps (batch 512 each). The default, ≈ 0.25 s on two threads, is a window like
    /// the JAX anchor's (300 steps, ≈ 0.3 s): one of 300 steps (≈ 40 ms) moved by a third with a
    /// single hiccup of the VM.
    #[arg(long, default_value_t = 2000)]
    steps: u64,
    /// Untimed training steps first, for at least this long (ms): the threads, caches and clocks
    /// settle (the JAX anchor's first, compiling step is untimed too).
    #[arg(long, default_value_t = 200)]
    warmup_ms: u64,
    /// Timed single-state evaluations.
    #[arg(long, default_value_t = 20_000)]
    evals: usize,
    /// Threads for training.
    #[arg(long, default_value_t = 2, value_parser = crate::cli::common::parse_threads)]
    threads: usize,
    /// Limit the kernels to an instruction set (scalar, avx2, avx512) to compare them.
    #[arg(long)]
    isa: Option<String>,
    /// Synthetic samples the training batches are drawn from. The default's inputs stay in L2, as the
    /// JAX anchor's batches do; 60000 is the page's 120 s recording (its batches gather from beyond L2).
    #[arg(long, default_value_t = TrainBench::SAMPLES)]
    samples: usize,
    /// Instead: time each matrix product of a training step alone at its shape, for `ROWS` rows of the
    /// three streams (one thread, best of five; default one chunk of a shard, 3 × (2·32 + 1) = 195;
    /// 3075 is a whole unchunked batch of 512).
    #[arg(long, value_name = "ROWS", num_args = 0..=1, default_missing_value = "195")]
    products: Option<usize>,
}

/// The fastest of five timings of `run(reps)`, in seconds per repetition.
fn best_of_five(reps: usize, mut run: impl FnMut(usize) -> f32) -> f64 {
    (0..5)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(run(reps));
            t.elapsed().as_secs_f64() / reps as f64
        })
        .fold(f64::MAX, f64::min)
}

/// `bench --products ROWS`: each product of the paper-sized network's step alone, `f32`.
fn time_products(isa: Isa, rows: usize, json: bool) -> CliResult {
    if rows == 0 || rows > MAX_PRODUCT_ROWS {
        return Err(CliError::Usage(format!("--products {rows}: ROWS must be 1…{MAX_PRODUCT_ROWS}")));
    }
    let mut out = Vec::new();
    for shape in product_shapes(rows) {
        let ProductShape { what, m, n, k, .. } = shape;
        let mut p = ProductBench::new(shape);
        let best = best_of_five(((2e8 / (m * n * k) as f64) as usize).max(3), |reps| p.run(isa, reps));
        let gflops = p.flops() / best / 1e9;
        if !json {
            println!("  {what:38} {m:>5} × {n:>3} × {k:>5}  {:>8.1} µs  {gflops:>6.1} GFLOP/s", best * 1e6);
        }
        out.push(serde_json::json!({ "product": what, "m": m, "n": n, "k": k, "us": best * 1e6, "gflops": gflops }));
    }
    let mut act = ActivationBench::new(rows);
    let elements = act.elements();
    let best = best_of_five(((3e6 / elements as f64) as usize).max(3), |reps| act.run(isa, reps));
    let ns_per_element = best * 1e9 / elements as f64;
    if !json {
        println!(
            "  {:38} {rows:>5} × {:>3}{:8}  {:>8.1} µs  {ns_per_element:>6.3} ns an element",
            "activation forward (2 tangents)",
            ActivationBench::WIDTH,
            "",
            best * 1e6
        );
    }
    let peak = multiply_add_peak(isa, 1);
    if json {
        let act = serde_json::json!({ "us": best * 1e6, "ns_per_element": ns_per_element });
        println!(
            "{}",
            serde_json::json!({ "isa": isa.name(), "rows": rows, "products": out, "activation_forward": act, "fma_peak_gflops_1thread": peak })
        );
    } else {
        println!("  the f32 multiply-add peak of one thread: {peak:.1} GFLOP/s (kernels {})", isa.name());
    }
    Ok(())
}

/// The largest `--samples`.
const MAX_SAMPLES: usize = 2_000_000;
/// The largest `--steps` (each timed step keeps its time: 80 MB here, ≈ 20 min of training).
const MAX_STEPS: u64 = 10_000_000;
/// The largest `--evals` (≈ 10 s at 1 µs an evaluation).
const MAX_EVALS: usize = 10_000_000;
/// The largest `--products` row count (each product's operands ≈ 100 MB at this size).
const MAX_PRODUCT_ROWS: usize = 100_000;

/// Run `bench`.
pub fn run(args: Args) -> CliResult {
    if let Some(name) = &args.isa {
        let isa =
            Isa::from_name(name).ok_or_else(|| CliError::Usage(format!("--isa: unknown instruction set `{name}`")))?;
        if !isa.is_available() {
            return Err(CliError::Usage(format!("--isa {name}: not available on this machine")));
        }
        kernels::set_isa_limit(Some(isa));
    }
    if args.steps == 0 || args.steps > MAX_STEPS {
        return Err(CliError::Usage(format!("--steps {}: must be 1…{MAX_STEPS}", args.steps)));
    }
    if args.evals == 0 || args.evals > MAX_EVALS {
        return Err(CliError::Usage(format!("--evals {}: must be 1…{MAX_EVALS}", args.evals)));
    }
    let isa = kernels::best();
    if let Some(rows) = args.products {
        return time_products(isa, rows, args.json);
    }
    // The timed trainer and the warm-up's, built once (a large data set's simulation takes a while;
    // each timing starts from a copy) and before any timing, so that a data set the trainer cannot use
    // is a usage error (as one whose simulation would take minutes: 2 000 000 samples are 67 min of a
    // 500 Hz recording, ≈ 150 MB).
    if args.samples > MAX_SAMPLES {
        return Err(CliError::Usage(format!("--samples {}: at most {MAX_SAMPLES}", args.samples)));
    }
    let fresh = |seed| {
        TrainBench::with_samples(seed, args.samples)
            .map_err(|e| CliError::Usage(format!("--samples {}: {e}", args.samples)))
    };
    let (timed, warm_up) = (fresh(0)?, fresh(1)?);
    // Samples/s, the last loss, the 5th percentile of the step times (µs: the machine's undisturbed
    // speed, when the VM's other tenants move the mean) and the products' FLOP per sample.
    let time_training = |threads: usize| {
        let mut exec = Threads::new(threads);
        // The warm-up on a trainer of its own, so that the timed one's loss does not depend on it.
        let mut warm = warm_up.clone();
        let t_warm = Instant::now();
        while t_warm.elapsed().as_millis() < u128::from(args.warmup_ms) {
            warm.run_with(10, &mut exec);
        }
        let mut b = timed.clone();
        b.run_with(10, &mut exec);
        let mut steps_us = Vec::with_capacity(args.steps as usize);
        let mut loss = f64::NAN;
        let t0 = Instant::now();
        for _ in 0..args.steps {
            let t = Instant::now();
            loss = b.run_with(1, &mut exec);
            steps_us.push(t.elapsed().as_secs_f64() * 1e6);
        }
        let dt = t0.elapsed().as_secs_f64();
        steps_us.sort_by(f64::total_cmp);
        let p5 = steps_us[steps_us.len() / 20];
        let batch = b.samples_per_step();
        ((args.steps as f64) * batch as f64 / dt, loss, p5, b.product_flops_per_sample() as f64, batch)
    };
    let (sps, loss, p5, flops, batch) = time_training(args.threads);
    let (sps1, p5_1) = if args.threads == 1 {
        (sps, p5)
    } else {
        let (s, _, p, _, _) = time_training(1);
        (s, p)
    };
    let e = EvalBench::new(0);
    // The two precisions in alternating blocks, each figure the median block: drifts of the machine
    // (clock, other tenants) reach both alike, and neither runs first on a cold core.
    let mut sink = e.run(1000) + e.run_f64(1000);
    let blocks = 11;
    let per_block = (args.evals / blocks).max(1);
    let (mut t32, mut t64) = (Vec::with_capacity(blocks), Vec::with_capacity(blocks));
    for _ in 0..blocks {
        let t0 = Instant::now();
        sink += e.run(per_block);
        t32.push(t0.elapsed().as_secs_f64() * 1e6 / per_block as f64);
        let t1 = Instant::now();
        sink += e.run_f64(per_block);
        t64.push(t1.elapsed().as_secs_f64() * 1e6 / per_block as f64);
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (eval_us, eval_f64_us) = (median(t32), median(t64));
    std::hint::black_box(sink);
    let peak1 = multiply_add_peak(isa, 1);
    let peak = if args.threads == 1 { peak1 } else { multiply_add_peak(isa, args.threads) };
    let products_gflops = sps * flops / 1e9;
    let vector = isa != Isa::Scalar;
    if args.json {
        let out = serde_json::json!({
            "train_samples_per_s": sps.round(),
            "train_samples_per_s_1thread": sps1.round(),
            "train_step_us_p5": (p5 * 10.0).round() / 10.0,
            "train_step_us_p5_1thread": (p5_1 * 10.0).round() / 10.0,
            "eval_us_per_state": (eval_us * 1000.0).round() / 1000.0,
            "eval_f64_us_per_state": (eval_f64_us * 1000.0).round() / 1000.0,
            "threads": args.threads,
            "isa": isa.name(),
            "batch": batch,
            "width": 64,
            "steps": args.steps,
            "samples": args.samples,
            "final_loss": loss,
            "product_flop_per_sample": flops,
            "products_gflops": (products_gflops * 10.0).round() / 10.0,
            // The scalar loop is no bound for the scalar kernels (the compiler vectorises their
            // products for the baseline target): no peak for them.
            "fma_peak_gflops": vector.then(|| (peak * 10.0).round() / 10.0),
            "fma_peak_gflops_1thread": vector.then(|| (peak1 * 10.0).round() / 10.0),
            "products_share_of_peak": vector.then(|| (products_gflops / peak * 1000.0).round() / 1000.0),
        });
        println!("{out}");
    } else {
        println!(
            "DeLaN bench (2 DoF, 2×64 softplus, batch {batch} of {} samples, f32 training and network evaluation, \
             kernels {})",
            args.samples,
            isa.name()
        );
        println!(
            "  training:   {:>10.0} samples/s on {} thread(s) ({:.0} on 1); step p5 {:.0} µs ({:.0} on 1)",
            sps, args.threads, sps1, p5, p5_1
        );
        println!(
            "  evaluation: {:>10.3} µs per state (H, c, g, V, T; the controllers' model, network in f32)",
            eval_us
        );
        println!("  evaluation: {:>10.3} µs per state with the network in f64 (for comparison)", eval_f64_us);
        if vector {
            println!(
                "  roofline:   the products ({:.1} kFLOP per sample) ran at {:.1} GFLOP/s, {:.0} % of the {:.1} \
                 GFLOP/s f32 multiply-add peak of {} thread(s) ({:.1} on 1)",
                flops / 1e3,
                products_gflops,
                100.0 * products_gflops / peak,
                peak,
                args.threads,
                peak1
            );
        }
    }
    Ok(())
}
