//! The gradient of the loss over one shard of a batch: gather → batched forward (value + tangents)
//! → per-sample loss and adjoints → batched backward. Pure: a shell with threads computes several
//! shards at once and sums their gradients (the loss is a sum over samples, so the sum of the shard
//! gradients is the batch gradient; weight decay is added once, by the trainer).
//!
//! A batch is made of consecutive pairs `(i, i + 1)` (rows `2p`, `2p + 1`) so that the energy
//! coherence needs no extra evaluations; one more row holds `q*`, whose `v(q*)` clamps the potential.
//! Gradients come from hand-derived adjoints ([`loss`](super::loss) for the per-sample algebra,
//! [`net::assemble_backward`](super::net) for the heads, the trunk's batched backward in
//! [`Delan`]) — there is no tape.

use super::config::LossWeights;
use super::data::TrainSet;
use super::friction::{Prepared, Scales};
use super::kernels::{self, Isa};
use super::lanewise::{inlined, lanes, Lanewise, Pack, PACK};
use super::loss::{sample_backward, sample_forward, LossSums};
use super::net::{assemble, assemble_backward, Consts, Delan, Workspace};
use super::Real;
use alloc::vec;
use alloc::vec::Vec;

/// What one shard computes, with its reusable buffers.
#[derive(Clone, Debug, Default)]
pub struct ShardOutput<R: Real> {
    /// Gradient of the shard's share of the batch loss (network and friction parameters; no weight
    /// decay).
    pub grad: Vec<R>,
    /// Sums of the normalised squared errors.
    pub sums: LossSums,
    /// The coherence targets `(T̃, Ṽ)` used for each pair.
    pub targets: Vec<[R; 2]>,
    pub(crate) ws: Workspace<R>,
}

/// One shard's inputs.
#[derive(Clone, Copy, Debug)]
pub struct ShardInput<'a, R: Real, const N: usize> {
    /// The network.
    pub net: &'a Delan<R, N>,
    /// The data.
    pub data: &'a TrainSet<R, N>,
    /// Anchor indices of this shard's pairs (into `data`).
    pub pairs: &'a [u32],
    /// Loss weights.
    pub weights: &'a LossWeights,
    /// Samples in the whole batch (all shards): the mean's denominator.
    pub batch_samples: usize,
    /// Pairs in the whole batch.
    pub batch_pairs: usize,
    /// Use these coherence targets instead of bootstrapping them from the current parameters (for
    /// finite-difference checks, which must hold the targets fixed as the gradient does).
    pub frozen_targets: Option<&'a [[R; 2]]>,
    /// Compute the gradient (otherwise only the loss sums).
    pub want_grad: bool,
    /// Instruction set for the kernels.
    pub isa: Isa,
    /// Run the per-sample mechanics over packs of samples, one per SIMD lane (the default), or one
    /// sample at a time — the reference the packed path is tested against bit for bit.
    pub packed: bool,
}

impl<'a, R: Real, const N: usize> ShardInput<'a, R, N> {
    /// Inputs for the loss and gradient of `pairs` as a whole batch, with the best kernels.
    pub fn new(net: &'a Delan<R, N>, data: &'a TrainSet<R, N>, pairs: &'a [u32], weights: &'a LossWeights) -> Self {
        Self {
            net,
            data,
            pairs,
            weights,
            batch_samples: 2 * pairs.len(),
            batch_pairs: pairs.len(),
            frozen_targets: None,
            want_grad: true,
            isa: kernels::current(),
            packed: true,
        }
    }
}

/// Pairs per chunk of a shard. The batched passes run chunk by chunk (each chunk with its own `q*`
/// row, one extra row in 65), so that a chunk's activations, tangents and adjoints (≈ 0.4 MB for the
/// paper-sized network) stay in the core's L2 cache instead of streaming a whole shard's (≈ 1.6 MB for
/// 256 pairs) through the L3: the products with four inputs or four outputs and the activation passes
/// are bound by that traffic (BENCHMARKS.md, "DeLaN training"). The loss sums and the friction gradient
/// accumulate in pair order across chunks, as in one pass; the network's gradient is summed chunk by
/// chunk.
pub const CHUNK_PAIRS: usize = 32;

/// Running sums of a shard across its chunks.
struct Sums<R: Real, const N: usize> {
    inverse: f64,
    forward: f64,
    conservation: f64,
    coherence: f64,
    friction: [[R; N]; 4],
}

/// Compute one shard's loss sums and (if asked) gradient into `out`.
pub fn shard_gradient<R: Real, const N: usize>(inp: &ShardInput<'_, R, N>, out: &mut ShardOutput<R>) {
    let lay = inp.net.layout();
    let npairs = inp.pairs.len();
    out.targets.clear();
    out.targets.resize(npairs, [R::ZERO; 2]);
    if inp.want_grad {
        if out.grad.len() != lay.len {
            out.grad = vec![R::ZERO; lay.len];
        } else {
            out.grad.iter_mut().for_each(|g| *g = R::ZERO);
        }
    }
    let mut sums = Sums { inverse: 0.0, forward: 0.0, conservation: 0.0, coherence: 0.0, friction: [[R::ZERO; N]; 4] };
    // The features of `q*`, whose row ends every chunk.
    let d0 = inp.net.input_width();
    let mut star = vec![R::ZERO; (N + 1) * d0];
    {
        let (phi, dphi) = star.split_at_mut(d0);
        inp.net.features(&inp.net.clamp_q, phi, dphi);
    }
    for (c, pairs) in inp.pairs.chunks(CHUNK_PAIRS).enumerate() {
        let p0 = c * CHUNK_PAIRS;
        let targets = &mut out.targets[p0..p0 + pairs.len()];
        let frozen = inp.frozen_targets.map(|t| &t[p0..p0 + pairs.len()]);
        chunk_gradient(inp, pairs, frozen, &star, &mut out.ws, &mut out.grad, targets, &mut sums);
    }
    out.sums = LossSums {
        inverse: sums.inverse,
        forward: sums.forward,
        energy_conservation: sums.conservation,
        energy_coherence: sums.coherence,
        samples: 2 * npairs as u64,
        pairs: npairs as u64,
    };
    if inp.want_grad {
        for (b, block) in sums.friction.iter().enumerate() {
            for i in 0..N {
                out.grad[lay.friction + b * N + i] += block[i];
            }
        }
    }
}

/// Ask for every cache line the training data of `pairs` occupy (each pair two consecutive samples):
/// the pairs are scattered over a data set larger than the nearer caches (a 120 s recording's inputs
/// are ≈ 3 MB), and copying them in and gathering the mechanics' values waited on one miss after
/// another (BENCHMARKS.md, eighth stop). A hint: no value changes.
#[inline]
fn prefetch_pairs<R: Real, const N: usize>(data: &TrainSet<R, N>, pairs: &[u32], d0: usize) {
    for &a in pairs {
        let i = a as usize;
        let (p0, p1) = (i * d0, (i + 2) * d0 - 1);
        let (t0, t1) = (i * N * d0, (i + 2) * N * d0 - 1);
        for x in [&data.phi[p0], &data.phi[p1], &data.dphi[t0], &data.dphi[t1]] {
            kernels::prefetch(x);
        }
        kernels::prefetch(&data.dq[i]);
        kernels::prefetch(&data.ddq[i]);
        kernels::prefetch(&data.tau[i]);
        kernels::prefetch(&data.dt[i]);
    }
}

/// One chunk of a shard (`pairs`, their targets; `star`: the features `[φ ; ∂φ/∂q]` of `q*`): forward,
/// per-sample loss and adjoints, backward (the network's gradient added to `grad`); the loss sums and
/// the friction gradient into `sums`.
#[allow(clippy::too_many_arguments)]
fn chunk_gradient<R: Real, const N: usize>(
    inp: &ShardInput<'_, R, N>,
    pairs: &[u32],
    frozen_targets: Option<&[[R; 2]]>,
    star_features: &[R],
    ws: &mut Workspace<R>,
    grad: &mut [R],
    targets: &mut [[R; 2]],
    sums: &mut Sums<R, N>,
) {
    let net = inp.net;
    let lay = net.layout();
    let m = lay.heads;
    let mv = m - 1;
    let d0 = net.input_width();
    let npairs = pairs.len();
    let rows = 2 * npairs + 1;
    let star = rows - 1;
    ws.ensure(net, rows);
    let data = inp.data;
    // Every miss of the chunk's data at once, before the copies (and later the mechanics) wait on
    // them one after another. (Issued a chunk ahead instead, while the previous chunk computes, they
    // were no faster.)
    prefetch_pairs(data, pairs, d0);
    for (p, &a) in pairs.iter().enumerate() {
        for (r, i) in [(2 * p, a as usize), (2 * p + 1, a as usize + 1)] {
            ws.set_input::<N>(d0, r, &data.phi[i * d0..(i + 1) * d0], &data.dphi[i * N * d0..(i + 1) * N * d0]);
        }
    }
    ws.set_input::<N>(d0, star, &star_features[..d0], &star_features[d0..]);
    net.forward_batch(inp.isa, ws);

    let norm = net.normalisation();
    let w = inp.weights;
    let ns = R::from_f64(inp.batch_samples.max(1) as f64);
    let np = R::from_f64(inp.batch_pairs.max(1) as f64);
    let two = R::from_f64(2.0);
    // Per-joint coefficients c = weight / scale²: loss = Σ c e², adjoint = 2 c e / count.
    let c_inv: [R; N] =
        core::array::from_fn(|j| R::from_f64(w.inverse / (norm.torque_scale[j] * norm.torque_scale[j])));
    let c_fwd: [R; N] =
        core::array::from_fn(|j| R::from_f64(w.forward / (norm.acceleration_scale[j] * norm.acceleration_scale[j])));
    let c_con = R::from_f64(w.energy_conservation / (norm.power_scale * norm.power_scale));
    let c_coh = R::from_f64(w.energy_coherence / (norm.energy_scale * norm.energy_scale));
    let u_inv: [f64; N] = core::array::from_fn(|j| 1.0 / (norm.torque_scale[j] * norm.torque_scale[j]));
    let u_fwd: [f64; N] = core::array::from_fn(|j| 1.0 / (norm.acceleration_scale[j] * norm.acceleration_scale[j]));
    let u_con = 1.0 / (norm.power_scale * norm.power_scale);
    let u_coh = 1.0 / (norm.energy_scale * norm.energy_scale);

    let fric_raw = &net.params()[lay.friction..];
    let fric = Prepared::<R, N>::new(fric_raw, net.friction_config(), &Scales::new(norm));
    if inp.want_grad {
        ws.zbar[..(N + 1) * rows * m].iter_mut().for_each(|v| *v = R::ZERO);
    }
    let (inv_ns, inv_np) = (R::ONE / ns, R::ONE / np);
    let mech = Mechanics {
        consts: &net.consts,
        fric: &fric,
        data,
        pairs,
        frozen_targets,
        targets,
        sums,
        z: &ws.z,
        zbar: &mut ws.zbar,
        rows,
        want_grad: inp.want_grad,
        k_inv: core::array::from_fn(|j| two * c_inv[j] * inv_ns),
        k_fwd: core::array::from_fn(|j| two * c_fwd[j] * inv_ns),
        k_con: two * c_con * inv_ns,
        k_coh: two * c_coh * inv_np,
        u_inv,
        u_fwd,
        u_con,
        u_coh,
        vbar_star: R::ZERO,
    };
    let vbar_star = if inp.packed {
        let mut k = Packed::<_, N, PACK>(mech);
        kernels::run_kernel(inp.isa, &mut k);
        k.0.vbar_star
    } else {
        let mut k = Packed::<_, N, 1>(mech);
        kernels::run_kernel(inp.isa, &mut k);
        k.0.vbar_star
    };
    if inp.want_grad {
        // V = s_V (v(q) − v(q*)) + E*: every V̄ also flows, negated, into v(q*) (this chunk's row).
        ws.zbar[mv * (N + 1) * rows + star] = -net.consts.s_v * vbar_star;
        net.backward_batch(inp.isa, ws, grad);
    }
}

/// The per-sample mechanics of one chunk — assembly of `H`, `∂H/∂q`, `V`, `g` from the head
/// outputs, the friction prior, the loss terms and their adjoints back to the head outputs — run by
/// [`Packed`].
struct Mechanics<'a, R: Real, const N: usize> {
    consts: &'a Consts<R, N>,
    fric: &'a Prepared<R, N>,
    data: &'a TrainSet<R, N>,
    pairs: &'a [u32],
    frozen_targets: Option<&'a [[R; 2]]>,
    targets: &'a mut [[R; 2]],
    sums: &'a mut Sums<R, N>,
    /// The heads' outputs, head by head: `z[(j · (N + 1) + s) · rows + row]`.
    z: &'a [R],
    /// Their adjoints, same layout.
    zbar: &'a mut [R],
    rows: usize,
    want_grad: bool,
    /// Adjoint factors `2 c / count` and loss factors `1 / scale²` per term.
    k_inv: [R; N],
    k_fwd: [R; N],
    k_con: R,
    k_coh: R,
    u_inv: [f64; N],
    u_fwd: [f64; N],
    u_con: f64,
    u_coh: f64,
    /// `Σ V̄` over the chunk's rows (flows into `v(q*)`).
    vbar_star: R,
}

/// [`Mechanics`] over [`Pack`]s of `W` rows (`W / 2` consecutive pairs, or one row for `W = 1`) at
/// once, the loss sums, targets, `V̄(q*)` and friction gradient accumulated lane by lane in row order
/// (the bits of one row at a time).
struct Packed<'a, R: Real, const N: usize, const W: usize>(Mechanics<'a, R, N>);

impl<R: Real, const N: usize, const W: usize> kernels::Kernel for Packed<'_, R, N, W> {
    #[inline(always)]
    fn run(&mut self) {
        let rows = 2 * self.0.pairs.len();
        for r0 in (0..rows).step_by(W) {
            self.0.pack::<W>(r0, (rows - r0).min(W));
        }
    }
}

impl<R: Real, const N: usize> Mechanics<'_, R, N> {
    /// Rows `r0 ..` (`valid` of them; the pack's other lanes repeat its first row and are dropped).
    #[inline(always)]
    fn pack<const W: usize>(&mut self, r0: usize, valid: usize) {
        type P<R, const W: usize> = Pack<R, W>;
        let (rows, data) = (self.rows, self.data);
        let row: [usize; W] = lanes!(|l| r0 + if l < valid { l } else { 0 });
        let sample: [usize; W] = lanes!(|l| self.pairs[row[l] / 2] as usize + row[l] % 2);
        let gather = inlined(
            #[cfg_attr(not(target_arch = "wasm32"), inline(always))]
            |v: &[[R; N]]| -> [P<R, W>; N] { lanes!(|k| Pack(lanes!(|l| v[sample[l]][k]))) },
        );
        let (dq, ddq, tau) = (gather(&data.dq), gather(&data.ddq), gather(&data.tau));
        let z = self.z;
        // Head `j`, stream `s` of the pack's rows: `W` consecutive values for a whole pack.
        let at = |s: usize, j: usize| (j * (N + 1) + s) * rows;
        let zf = inlined(
            #[cfg_attr(not(target_arch = "wasm32"), inline(always))]
            |s: usize, j: usize| -> P<R, W> {
                let z = &z[at(s, j)..];
                Pack(lanes!(|l| if valid == W { z[r0 + l] } else { z[row[l]] }))
            },
        );
        let st = assemble(self.consts, zf);
        let (tf, stribeck) = self.fric.force(&dq);
        let f = sample_forward(&st, &tf, &dq, &ddq, &tau);

        let sums = &mut *self.sums;
        let mut rb_t = [R::ZERO; W];
        let mut rb_v = [R::ZERO; W];
        for l in 0..valid {
            for j in 0..N {
                let (ei, ef) = (f.e_inv[j].lane(l).to_f64(), f.e_fwd[j].lane(l).to_f64());
                sums.inverse += ei * ei * self.u_inv[j];
                sums.forward += ef * ef * self.u_fwd[j];
            }
            let re = f.r_e.lane(l).to_f64();
            sums.conservation += re * re * self.u_con;
            let p = row[l] / 2;
            if row[l] % 2 == 0 {
                let dt = data.dt[sample[l]];
                self.targets[p] = match self.frozen_targets {
                    Some(t) => t[p],
                    None => [
                        f.kinetic.lane(l) + f.kinetic_power.lane(l) * dt,
                        st.v.lane(l) + f.potential_power.lane(l) * dt,
                    ],
                };
            } else {
                let target = self.targets[p];
                let (rt, rv) = (f.kinetic.lane(l) - target[0], st.v.lane(l) - target[1]);
                sums.coherence += (rt.to_f64() * rt.to_f64() + rv.to_f64() * rv.to_f64()) * self.u_coh;
                rb_t[l] = self.k_coh * rt;
                rb_v[l] = self.k_coh * rv;
            }
        }
        if !self.want_grad {
            return;
        }
        let eb_inv: [P<R, W>; N] = lanes!(|j| P::lw_splat(self.k_inv[j]) * f.e_inv[j]);
        let eb_fwd: [P<R, W>; N] = lanes!(|j| P::lw_splat(self.k_fwd[j]) * f.e_fwd[j]);
        let rb_e = P::lw_splat(self.k_con) * f.r_e;
        let bar = sample_backward(&f, &dq, &ddq, &eb_inv, &eb_fwd, rb_e, Pack(rb_t), Pack(rb_v));
        for l in 0..valid {
            self.vbar_star += bar.v.lane(l);
        }
        let zbar = &mut *self.zbar;
        assemble_backward(
            self.consts,
            &st,
            zf,
            &bar.h,
            &bar.hk,
            &bar.g,
            bar.v,
            #[cfg_attr(not(target_arch = "wasm32"), inline(always))]
            |s, j, v: P<R, W>| {
                let zbar = &mut zbar[at(s, j)..];
                if valid == W {
                    zbar[r0..r0 + W].copy_from_slice(&v.0);
                } else {
                    for l in 0..valid {
                        zbar[row[l]] = v.lane(l);
                    }
                }
            },
        );
        let terms = self.fric.grad_terms(&dq, &stribeck, &bar.tf);
        for l in 0..valid {
            for (acc, t) in sums.friction.iter_mut().zip(&terms) {
                for i in 0..N {
                    acc[i] -= t[i].lane(l);
                }
            }
        }
    }
}

/// Add the weight-decay gradient `2 λ θ` (network parameters only) to `grad`; returns `Σ θ²`.
pub fn add_weight_decay<R: Real, const N: usize>(net: &Delan<R, N>, weight_decay: f64, grad: &mut [R]) -> f64 {
    reduce_shards(kernels::current(), net, weight_decay, grad, &[]).0
}

/// `Σ x²` in `f64`, in eight interleaved partial sums added pairwise at the end: a fixed order (the
/// same bits on every target) that the compiler vectorises, where one running sum is a chain of
/// dependent additions (≈ 3 µs of the serial part of a step for the paper's ≈ 4 700 weights).
#[inline(always)]
pub fn sum_of_squares<R: Real>(x: &[R]) -> f64 {
    let mut acc = [0.0_f64; 8];
    let chunks = x.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            let v = v.to_f64();
            *a += v * v;
        }
    }
    for (a, v) in acc.iter_mut().zip(rest) {
        let v = v.to_f64();
        *a += v * v;
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

/// A step's gradient from its shards': `grad` (the first shard's) plus the others' in shard order,
/// plus the weight decay `2 λ θ` on the network parameters; returns `Σ θ²`
/// of those and whether every element of the sum is finite. The same passes, in the same order, as
/// the loops they replace, compiled for `isa` (the serial part of a step, between the shards).
pub(crate) fn reduce_shards<R: Real, const N: usize>(
    isa: Isa,
    net: &Delan<R, N>,
    weight_decay: f64,
    grad: &mut [R],
    rest: &[ShardOutput<R>],
) -> (f64, bool) {
    let nf = net.layout().friction;
    let mut k =
        Reduce { grad, rest, params: &net.params()[..nf], wd: R::from_f64(2.0 * weight_decay), l2: 0.0, finite: true };
    kernels::run_kernel(isa, &mut k);
    (k.l2, k.finite)
}

/// [`reduce_shards`]' passes.
struct Reduce<'a, R: Real> {
    grad: &'a mut [R],
    rest: &'a [ShardOutput<R>],
    params: &'a [R],
    wd: R,
    l2: f64,
    finite: bool,
}

impl<R: Real> kernels::Kernel for Reduce<'_, R> {
    #[inline(always)]
    fn run(&mut self) {
        for o in self.rest {
            for (g, x) in self.grad.iter_mut().zip(&o.grad) {
                *g += *x;
            }
        }
        for (g, p) in self.grad.iter_mut().zip(self.params) {
            *g += self.wd * *p;
        }
        self.l2 = sum_of_squares(self.params);
        // Without short-circuiting, so that it vectorises.
        self.finite = self.grad.iter().fold(true, |ok, g| ok & g.is_finite());
    }
}

/// The whole loss of `pairs` as one batch and its gradient (every term, weight decay included),
/// serially; `frozen_targets` as in [`ShardInput`].
pub fn batch_gradient<R: Real, const N: usize>(
    net: &Delan<R, N>,
    data: &TrainSet<R, N>,
    pairs: &[u32],
    weights: &LossWeights,
    frozen_targets: Option<&[[R; 2]]>,
) -> (Vec<R>, super::loss::LossTerms, Vec<[R; 2]>) {
    let mut inp = ShardInput::new(net, data, pairs, weights);
    inp.frozen_targets = frozen_targets;
    let mut out = ShardOutput::default();
    shard_gradient(&inp, &mut out);
    let l2 = add_weight_decay(net, weights.weight_decay, &mut out.grad);
    let terms = super::loss::LossTerms::from_sums(&out.sums, weights, l2);
    (out.grad, terms, out.targets)
}
