//! `lab-native bench`: DeLaN training throughput and single-state evaluation time of the paper-sized
//! network (2 DoF, trunk 2 × 64 softplus, batch 512; `f32` training, `f64` evaluation).

use crate::error::{CliError, CliResult};
use crate::threads::Threads;
use lab_core::delan::bench::{EvalBench, TrainBench};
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
    /// Timed training steps (batch 512 each).
    #[arg(long, default_value_t = 300)]
    steps: u64,
    /// Timed single-state evaluations.
    #[arg(long, default_value_t = 20_000)]
    evals: usize,
    /// Threads for training.
    #[arg(long, default_value_t = 2, value_parser = crate::cli::common::parse_threads)]
    threads: usize,
    /// Limit the kernels to an instruction set (scalar, avx2, avx512) to compare them.
    #[arg(long)]
    isa: Option<String>,
}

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
    if args.steps == 0 || args.evals == 0 {
        return Err(CliError::Usage("--steps and --evals must be positive".into()));
    }
    let isa = kernels::best();
    let time_training = |threads: usize| {
        let mut b = TrainBench::new(0);
        let mut exec = Threads::new(threads);
        b.run_with(10, &mut exec);
        let t0 = Instant::now();
        let loss = b.run_with(args.steps, &mut exec);
        let dt = t0.elapsed().as_secs_f64();
        ((args.steps as f64) * b.samples_per_step() as f64 / dt, loss)
    };
    let (sps, loss) = time_training(args.threads);
    let (sps1, _) = if args.threads == 1 { (sps, loss) } else { time_training(1) };
    let e = EvalBench::new(0);
    let mut sink = e.run(1000);
    let t0 = Instant::now();
    sink += e.run(args.evals);
    let eval_us = t0.elapsed().as_secs_f64() * 1e6 / args.evals as f64;
    let t1 = Instant::now();
    sink += e.run_f32(args.evals);
    let eval_f32_us = t1.elapsed().as_secs_f64() * 1e6 / args.evals as f64;
    std::hint::black_box(sink);
    let peak1 = multiply_add_peak(isa, 1);
    let peak = multiply_add_peak(isa, args.threads);
    let flops = TrainBench::new(0).product_flops_per_sample() as f64;
    let products_gflops = sps * flops / 1e9;
    let vector = isa != Isa::Scalar;
    if args.json {
        let out = serde_json::json!({
            "train_samples_per_s": sps.round(),
            "train_samples_per_s_1thread": sps1.round(),
            "eval_us_per_state": (eval_us * 1000.0).round() / 1000.0,
            "eval_f32_us_per_state": (eval_f32_us * 1000.0).round() / 1000.0,
            "threads": args.threads,
            "isa": isa.name(),
            "batch": 512,
            "width": 64,
            "steps": args.steps,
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
        println!("DeLaN bench (2 DoF, 2×64 softplus, batch 512, f32 training, f64 eval, kernels {})", isa.name());
        println!("  training:   {:>10.0} samples/s on {} thread(s) ({:.0} on 1)", sps, args.threads, sps1);
        println!("  evaluation: {:>10.3} µs per state (H, c, g, V, T)", eval_us);
        println!("  evaluation: {:>10.3} µs per state with the network in f32 (for comparison)", eval_f32_us);
        if vector {
            println!(
            "  roofline:   the products ({:.1} kFLOP per sample) ran at {:.1} GFLOP/s, {:.0} % of the {:.1} GFLOP/s \
             f32 multiply-add peak of {} thread(s) ({:.1} on 1)",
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
