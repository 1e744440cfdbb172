//! wasm entry point for the simulator-throughput benchmark: the same workload `lab-native bench-sim`
//! times natively. Built for wasm32 only (`cargo xtask bench` builds it with wasm-pack); natively the
//! crate is empty, so the native test build compiles no wasm-bindgen.
#![cfg(target_arch = "wasm32")]
use lab_core::sim::{bench, PlantMode};
use lab_core::systems::System;
use wasm_bindgen::prelude::*;

/// Simulate `seconds` of the preset plant (`system`: 0 = furuta, 1 = cartpole); returns the checksum
/// as hex so it can be compared with the native run.
#[wasm_bindgen]
pub fn simulate_seconds(system: u32, realistic: bool, seconds: f64) -> String {
    let system = if system == 0 { System::Furuta } else { System::Cartpole };
    let mode = if realistic { PlantMode::Realistic } else { PlantMode::Ideal };
    format!("{:#018x}", bench::simulate_seconds(system, mode, seconds))
}

/// The DeLaN training workload (2 DoF, trunk 2 × 64 softplus, batch 512, `f32`) — what
/// `lab-native bench` times natively — for timing from Node (`node delan.mjs`).
#[wasm_bindgen]
pub struct DelanTrain(lab_core::delan::bench::TrainBench);

#[wasm_bindgen]
impl DelanTrain {
    /// The workload on synthetic Furuta data.
    #[wasm_bindgen(constructor)]
    pub fn new(seed: u32) -> DelanTrain {
        DelanTrain(lab_core::delan::bench::TrainBench::new(u64::from(seed)))
    }
    /// The workload on `samples` synthetic samples (the default's 4096 stay in L2; 60000 is the
    /// page's 120 s recording); an error naming the field if the trainer cannot use that many.
    pub fn with_samples(seed: u32, samples: u32) -> Result<DelanTrain, JsError> {
        lab_core::delan::bench::TrainBench::with_samples(u64::from(seed), samples as usize)
            .map(DelanTrain)
            .map_err(|e| JsError::new(&format!("samples {samples}: {e}")))
    }
    /// Run `steps` training steps; returns the last loss.
    pub fn run(&mut self, steps: u32) -> f64 {
        self.0.run(u64::from(steps))
    }
    /// Samples per step.
    pub fn samples_per_step(&self) -> u32 {
        self.0.samples_per_step() as u32
    }
    /// Floating-point operations of the matrix products per sample (the roofline's numerator).
    pub fn product_flops_per_sample(&self) -> f64 {
        self.0.product_flops_per_sample() as f64
    }
}

/// `iters` iterations of the kernels' register-only multiply-add loop (`f32`, this build's widest
/// instruction set); returns the floating-point operations done, to be timed from Node (the
/// multiply-add peak of one wasm thread).
#[wasm_bindgen]
pub fn delan_multiply_add_peak(iters: u32) -> f64 {
    let isa = lab_core::delan::kernels::best();
    let (sink, flops) = lab_core::delan::kernels::multiply_add_peak(isa, iters as usize);
    core::hint::black_box(sink);
    flops as f64
}

/// Single-state evaluations of the paper-sized DeLaN model (`H`, `c`, `g`, `V`, `T`; the network in
/// `f32` as the controllers evaluate it, or in `f64` for comparison).
#[wasm_bindgen]
pub struct DelanEval(lab_core::delan::bench::EvalBench);

#[wasm_bindgen]
impl DelanEval {
    /// An initialised model and 256 states.
    #[wasm_bindgen(constructor)]
    pub fn new(seed: u32) -> DelanEval {
        DelanEval(lab_core::delan::bench::EvalBench::new(u64::from(seed)))
    }
    /// Evaluate `m` states as the controllers do; returns a checksum.
    pub fn run(&self, m: u32) -> f64 {
        self.0.run(m as usize)
    }
    /// Evaluate `m` states with the network in `f64`; returns a checksum.
    pub fn run_f64(&self, m: u32) -> f64 {
        self.0.run_f64(m as usize)
    }
}

/// One matrix product of a DeLaN training step at its shape (`lab_core::delan::bench::product_shapes`,
/// the shapes `lab-native bench --products` times), for timing from Node (`node delan.mjs --products`).
#[wasm_bindgen]
pub struct DelanProduct(lab_core::delan::bench::ProductBench);

#[wasm_bindgen]
impl DelanProduct {
    /// Product `index` (from 0, [`count`](Self::count) of them) of the step for `rows` rows of the three
    /// streams.
    #[wasm_bindgen(constructor)]
    pub fn new(index: u32, rows: u32) -> Result<DelanProduct, JsError> {
        let shapes = lab_core::delan::bench::product_shapes(rows.max(1) as usize);
        let shape = *shapes.get(index as usize).ok_or_else(|| {
            JsError::new(&format!("product {index}: there are {} (0–{})", shapes.len(), shapes.len() - 1))
        })?;
        Ok(DelanProduct(lab_core::delan::bench::ProductBench::new(shape)))
    }
    /// How many products a step has.
    pub fn count() -> u32 {
        lab_core::delan::bench::product_shapes(1).len() as u32
    }
    /// What the product is in the step, and its shape (`m × n × k`).
    pub fn describe(&self) -> String {
        let s = self.0.shape();
        format!("{} ({} × {} × {})", s.what, s.m, s.n, s.k)
    }
    /// Floating-point operations of one product.
    pub fn flops(&self) -> f64 {
        self.0.flops()
    }
    /// Run the product `reps` times; returns a checksum.
    pub fn run(&mut self, reps: u32) -> f32 {
        self.0.run(lab_core::delan::kernels::best(), reps as usize)
    }
}

/// The instruction set the DeLaN kernels use in this build (`simd128` or `scalar`).
#[wasm_bindgen]
pub fn delan_kernels() -> String {
    lab_core::delan::kernels::best().name().to_string()
}

/// The activation forward pass alone ([`lab_core::delan::bench::ActivationBench`]), for
/// `node delan.mjs --products`.
#[wasm_bindgen]
pub struct DelanActivation(lab_core::delan::bench::ActivationBench);

#[wasm_bindgen]
impl DelanActivation {
    /// The pass over `rows` rows of 64 (with two tangent streams).
    #[wasm_bindgen(constructor)]
    pub fn new(rows: u32) -> DelanActivation {
        DelanActivation(lab_core::delan::bench::ActivationBench::new(rows.max(1) as usize))
    }
    /// Activations per pass.
    pub fn elements(&self) -> u32 {
        self.0.elements() as u32
    }
    /// Run the pass `reps` times; returns a checksum.
    pub fn run(&mut self, reps: u32) -> f32 {
        self.0.run(lab_core::delan::kernels::best(), reps as usize)
    }
}
