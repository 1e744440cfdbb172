//! Gradient checks of the DeLaN engine against central finite differences in `f64`: the network's
//! `∂H/∂q` and `∂V/∂q`, and the weight gradient of every loss term separately (natively and in wasm).

use crate::delan_common;

use lab_core::dataset::Dataset;
use lab_core::delan::config::{
    Activation, Architecture, EnergyClamp, FrictionConfig, InitConfig, JointFeature, LossWeights,
};
use lab_core::delan::data::{Normalisation, Split, TrainSet};
use lab_core::delan::grad::batch_gradient;
use lab_core::delan::Delan;
use lab_core::linalg;
use lab_core::model::LagrangianModel;
use lab_testkit::assert_close;

fn net<const N: usize>(data: &Dataset<N>, arch: &Architecture, seed: u64) -> Delan<f64, N> {
    let norm = Normalisation::from_samples(&data.samples).unwrap();
    let clamp = EnergyClamp { q: vec![0.1; N], energy_j: 0.0123 };
    // Init gains > 1 so that activations leave their linear range and σ'' matters.
    let init = InitConfig { gain: 1.5, head_gain: 1.5, bias: 0.1, ..InitConfig::default() };
    let fric = FrictionConfig { init_fraction: 0.05, ..FrictionConfig::default() };
    Delan::new(arch, &clamp, &fric, &norm, &init, seed).unwrap()
}

fn arch(features: Vec<JointFeature>, hidden: Vec<usize>, activation: Activation) -> Architecture {
    Architecture { features, hidden, activation, ..Architecture::default() }
}

/// `∂H/∂q_k` and `g = ∂V/∂q` of the network against central differences of `H` and `V`.
fn check_configuration_derivatives<const N: usize>(model: &Delan<f64, N>, seed: u64) {
    let mut rng = lab_core::rng::Rng::seed_from_u64(seed);
    for _ in 0..8 {
        let q: [f64; N] = core::array::from_fn(|_| rng.uniform_range(-3.0, 3.0));
        let t = model.config_terms(&q);
        let h = 1e-5;
        for k in 0..N {
            let (mut qp, mut qm) = (q, q);
            qp[k] += h;
            qm[k] -= h;
            let (tp, tm) = (model.config_terms(&qp), model.config_terms(&qm));
            let scale = t.mass.iter().flatten().fold(0.0_f64, |a, v| a.max(v.abs()));
            for i in 0..N {
                for j in 0..N {
                    let fd = (tp.mass[i][j] - tm.mass[i][j]) / (2.0 * h);
                    assert_close(&format!("dH[{i}][{j}]/dq{k} at {q:?}"), t.mass_dq[k][i][j], fd, 1e-8 * scale, 1e-6);
                }
            }
            let fd = (tp.potential - tm.potential) / (2.0 * h);
            assert_close(&format!("dV/dq{k} at {q:?}"), t.gravity[k], fd, 1e-9 * t.potential.abs().max(1e-3), 1e-6);
        }
        assert!(linalg::asymmetry(&t.mass) == 0.0, "H is symmetric");
        assert!(linalg::min_eigenvalue_symmetric(&t.mass) > 0.0, "H is positive definite");
    }
    let clamp = model.energy_clamp();
    let qs: [f64; N] = core::array::from_fn(|j| clamp.q[j]);
    assert_close("V(q*) = E*", model.potential_energy(&qs), clamp.energy_j, 1e-12, 1e-9);
}

/// The gradient of the loss with only `term` weighted, against central differences over every
/// parameter (the coherence targets held fixed, as the gradient holds them).
fn check_term<const N: usize>(model: &Delan<f64, N>, data: &Dataset<N>, weights: LossWeights, what: &str) {
    let split = Split::all(data);
    let set = TrainSet::new(model, data, &split.train);
    let pairs: Vec<u32> = set.pairs().iter().copied().step_by(2).collect();
    let (grad, terms, targets) = batch_gradient(model, &set, &pairs, &weights, None);
    assert!(terms.total > 0.0, "{what}: the term is exercised ({terms:?})");
    let mut m = model.clone();
    let gmax = grad.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    assert!(gmax > 0.0, "{what}: gradient is not zero");
    let mut nonzero = 0;
    for p in 0..grad.len() {
        let x = model.params()[p];
        let h = 1e-6 * x.abs().max(1.0);
        let mut eval = |v: f64| {
            m.params_mut()[p] = v;
            m.refresh();
            batch_gradient(&m, &set, &pairs, &weights, Some(&targets)).1.total
        };
        let fd = (eval(x + h) - eval(x - h)) / (2.0 * h);
        eval(x);
        assert_close(&format!("{what}: ∂L/∂θ[{p}]"), grad[p], fd, 2e-7 * gmax, 2e-5);
        if grad[p].abs() > 1e-6 * gmax {
            nonzero += 1;
        }
    }
    assert!(nonzero * 2 > grad.len(), "{what}: most parameters get a gradient ({nonzero} of {})", grad.len());
}

fn only(f: impl Fn(&mut LossWeights)) -> LossWeights {
    let mut w =
        LossWeights { inverse: 0.0, forward: 0.0, energy_conservation: 0.0, energy_coherence: 0.0, weight_decay: 0.0 };
    f(&mut w);
    w
}

fn all_terms<const N: usize>(model: &Delan<f64, N>, data: &Dataset<N>, tag: &str) {
    check_term(model, data, only(|w| w.inverse = 1.0), &format!("{tag} inverse"));
    check_term(model, data, only(|w| w.forward = 1.0), &format!("{tag} forward"));
    check_term(model, data, only(|w| w.energy_conservation = 1.0), &format!("{tag} energy conservation"));
    check_term(model, data, only(|w| w.energy_coherence = 1.0), &format!("{tag} energy coherence"));
    check_term(model, data, only(|w| w.weight_decay = 1e-3), &format!("{tag} weight decay"));
}

lab_testkit::lab_test! {
    fn delan_grad_mass_and_potential_derivatives_match_finite_differences() {
        let data = delan_common::random_dataset::<2>(16, 1);
        let m = net(&data, &arch(vec![], vec![16, 12], Activation::Softplus), 7);
        check_configuration_derivatives(&m, 3);
        let m = net(&data, &arch(vec![], vec![9], Activation::Tanh), 8);
        check_configuration_derivatives(&m, 4);
        let d3 = delan_common::random_dataset::<3>(16, 2);
        let f3 = vec![JointFeature::Prismatic, JointFeature::Revolute, JointFeature::Revolute];
        let m = net(&d3, &arch(f3, vec![10, 7, 5], Activation::Softplus), 9);
        check_configuration_derivatives(&m, 5);
    }

    fn delan_grad_every_loss_term_matches_finite_differences_softplus_2dof() {
        let data = delan_common::random_dataset::<2>(12, 11);
        let m = net(&data, &arch(vec![], vec![12, 10], Activation::Softplus), 12);
        all_terms(&m, &data, "softplus 2-DoF");
    }

    fn delan_grad_every_loss_term_matches_finite_differences_tanh_3dof_prismatic() {
        let data = delan_common::random_dataset::<3>(10, 13);
        let f3 = vec![JointFeature::Prismatic, JointFeature::Revolute, JointFeature::Revolute];
        let m = net(&data, &arch(f3, vec![7, 6], Activation::Tanh), 14);
        all_terms(&m, &data, "tanh 3-DoF");
    }

    fn delan_loss_terms_match_the_shared_dynamics_algebra() {
        // The loss's inverse/forward/energy quantities against `model::StateTerms` (the algebra
        // written once for every model), sample by sample, with unit weights.
        use lab_core::model::StateTerms;
        let data = delan_common::random_dataset::<2>(6, 41);
        let m = net(&data, &arch(vec![], vec![10, 8], Activation::Softplus), 42);
        let set = TrainSet::new(&m, &data, &Split::all(&data).train);
        let w = LossWeights { weight_decay: 0.0, ..LossWeights::default() };
        let norm = *m.normalisation();
        for a in 0..4usize {
            let (_, terms, _) = batch_gradient(&m, &set, &[a as u32], &w, None);
            let (mut inv, mut fwd, mut con) = (0.0, 0.0, 0.0);
            let mut energies = Vec::new();
            for s in &data.samples[a..a + 2] {
                let st = StateTerms::evaluate(&m, &s.q, &s.dq);
                let tau_hat = st.inverse(&s.ddq);
                let qdd_hat = st.forward(&s.tau).unwrap();
                for j in 0..2 {
                    inv += ((tau_hat[j] - s.tau[j]) / norm.torque_scale[j]).powi(2);
                    fwd += ((qdd_hat[j] - s.ddq[j]) / norm.acceleration_scale[j]).powi(2);
                }
                let work = linalg::dot(&s.dq, &linalg::add(&s.tau, &st.friction));
                con += ((st.power(&s.ddq) - work) / norm.power_scale).powi(2);
                let potential_power = linalg::dot(&s.dq, &st.config.gravity);
                energies.push((st.kinetic_energy(), st.potential_energy(), st.power(&s.ddq) - potential_power, potential_power));
            }
            let dt = data.samples[a + 1].t - data.samples[a].t;
            let (t0, v0, pk, pv) = energies[0];
            let (t1, v1, _, _) = energies[1];
            let coh = ((t1 - t0 - pk * dt).powi(2) + (v1 - v0 - pv * dt).powi(2)) / norm.energy_scale.powi(2);
            assert_close("inverse", terms.inverse, inv / 2.0, 0.0, 1e-9);
            assert_close("forward", terms.forward, fwd / 2.0, 0.0, 1e-9);
            assert_close("energy conservation", terms.energy_conservation, con / 2.0, 0.0, 1e-9);
            assert_close("energy coherence", terms.energy_coherence, coh, 1e-12, 1e-7);
        }
    }

    fn delan_grad_shards_sum_to_the_batch_gradient() {
        use lab_core::delan::grad::{shard_gradient, ShardInput, ShardOutput};
        let data = delan_common::random_dataset::<2>(40, 21);
        let m = net(&data, &arch(vec![], vec![16, 16], Activation::Softplus), 22);
        let set = TrainSet::new(&m, &data, &Split::all(&data).train);
        let pairs: Vec<u32> = (0..18).map(|i| 2 * i).collect();
        let w = LossWeights { weight_decay: 0.0, ..LossWeights::default() };
        let (whole, _, _) = batch_gradient(&m, &set, &pairs, &w, None);
        let mut sum = vec![0.0; whole.len()];
        for part in pairs.chunks(5) {
            let mut inp = ShardInput::new(&m, &set, part, &w);
            inp.batch_samples = 2 * pairs.len();
            inp.batch_pairs = pairs.len();
            let mut out = ShardOutput::default();
            shard_gradient(&inp, &mut out);
            for (s, g) in sum.iter_mut().zip(&out.grad) {
                *s += g;
            }
        }
        let gmax = whole.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        for (a, b) in whole.iter().zip(&sum) {
            assert_close("shard sum", *a, *b, 1e-12 * gmax, 1e-10);
        }
    }

    fn delan_grad_a_shard_in_chunks_equals_its_pairs_one_by_one() {
        // A shard of more pairs than one chunk (two whole chunks and a ragged one) against the sum of
        // one-pair shards (each a single chunk): gradient, loss sums and coherence targets.
        use lab_core::delan::grad::{shard_gradient, ShardInput, ShardOutput, CHUNK_PAIRS};
        let n = 2 * CHUNK_PAIRS + 11;
        let data = delan_common::random_dataset::<2>(2 * n + 2, 23);
        let m = net(&data, &arch(vec![], vec![16, 16], Activation::Softplus), 24);
        let set = TrainSet::new(&m, &data, &Split::all(&data).train);
        let pairs: Vec<u32> = set.pairs().iter().copied().take(n).collect();
        assert_eq!(pairs.len(), n, "enough pairs");
        let w = LossWeights { weight_decay: 0.0, ..LossWeights::default() };
        let mut whole = ShardOutput::default();
        shard_gradient(&ShardInput::new(&m, &set, &pairs, &w), &mut whole);
        let mut sum = vec![0.0; whole.grad.len()];
        let mut losses = [0.0; 4];
        for (p, pair) in pairs.chunks(1).enumerate() {
            let mut inp = ShardInput::new(&m, &set, pair, &w);
            inp.batch_samples = 2 * n;
            inp.batch_pairs = n;
            let mut one = ShardOutput::default();
            shard_gradient(&inp, &mut one);
            for (s, g) in sum.iter_mut().zip(&one.grad) {
                *s += g;
            }
            let l = one.sums;
            for (a, b) in losses.iter_mut().zip([l.inverse, l.forward, l.energy_conservation, l.energy_coherence]) {
                *a += b;
            }
            assert_eq!(one.targets[0], whole.targets[p], "coherence target of pair {p}");
        }
        let gmax = whole.grad.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        assert!(gmax > 0.0);
        for (i, (a, b)) in whole.grad.iter().zip(&sum).enumerate() {
            assert_close(&format!("∂L/∂θ[{i}]"), *a, *b, 1e-12 * gmax, 1e-10);
        }
        let l = whole.sums;
        for (what, a, b) in [
            ("inverse", l.inverse, losses[0]),
            ("forward", l.forward, losses[1]),
            ("conservation", l.energy_conservation, losses[2]),
            ("coherence", l.energy_coherence, losses[3]),
        ] {
            assert_close(what, a, b, 1e-12 * b.abs(), 1e-12);
        }
        assert_eq!((l.samples, l.pairs), (2 * n as u64, n as u64));
    }

    fn delan_grad_packed_mechanics_give_the_scalar_bits() {
        // The per-sample mechanics over packs of samples (one per SIMD lane, the training default)
        // against one sample at a time: the same bits of gradient, loss sums and coherence targets,
        // in both precisions, on every instruction set, for shards of whole packs, a ragged last pack
        // and a single pair.
        use lab_core::delan::kernels::Isa;
        fn bits<R: lab_core::delan::Real, const N: usize>(m: &Delan<R, N>, set: &TrainSet<R, N>, pairs: &[u32], isa: Isa) {
            use lab_core::delan::grad::{shard_gradient, ShardInput, ShardOutput};
            let w = LossWeights::default();
            let frozen: Vec<[R; 2]> = (0..pairs.len()).map(|p| [R::from_f64(0.01 * p as f64), R::from_f64(-0.02)]).collect();
            for (want_grad, frozen) in [(true, None), (true, Some(&frozen[..])), (false, None)] {
                let run = |packed: bool| {
                    let mut inp = ShardInput::new(m, set, pairs, &w);
                    inp.want_grad = want_grad;
                    inp.frozen_targets = frozen;
                    inp.packed = packed;
                    inp.isa = isa;
                    let mut out = ShardOutput::default();
                    shard_gradient(&inp, &mut out);
                    out
                };
                let (a, b) = (run(true), run(false));
                let tag = format!("{isa:?}, {} pairs, gradient {want_grad}, frozen targets {}", pairs.len(), frozen.is_some());
                assert_eq!(a.grad.len(), b.grad.len(), "{tag}");
                for (i, (x, y)) in a.grad.iter().zip(&b.grad).enumerate() {
                    assert_eq!(x.to_f64().to_bits(), y.to_f64().to_bits(), "{tag}: ∂L/∂θ[{i}] {x:?} vs {y:?}");
                }
                for (what, x, y) in [
                    ("inverse", a.sums.inverse, b.sums.inverse),
                    ("forward", a.sums.forward, b.sums.forward),
                    ("conservation", a.sums.energy_conservation, b.sums.energy_conservation),
                    ("coherence", a.sums.energy_coherence, b.sums.energy_coherence),
                ] {
                    assert_eq!(x.to_bits(), y.to_bits(), "{tag}: {what} sum {x} vs {y}");
                }
                for (p, (x, y)) in a.targets.iter().zip(&b.targets).enumerate() {
                    for k in 0..2 {
                        assert_eq!(x[k].to_f64().to_bits(), y[k].to_f64().to_bits(), "{tag}: target {k} of pair {p}");
                    }
                }
                if want_grad {
                    assert!(a.grad.iter().any(|g| g.to_f64() != 0.0), "{tag}: a gradient at all");
                }
            }
        }
        use lab_core::delan::grad::CHUNK_PAIRS;
        let n = 2 * CHUNK_PAIRS + 11;
        let data = delan_common::random_dataset::<2>(2 * n + 2, 41);
        let m = net(&data, &arch(vec![], vec![16, 16], Activation::Softplus), 42);
        let set = TrainSet::new(&m, &data, &Split::all(&data).train);
        let pairs: Vec<u32> = set.pairs().iter().copied().take(n).collect();
        assert_eq!(pairs.len(), n, "enough pairs");
        let m32 = m.cast::<f32>();
        let set32 = TrainSet::new(&m32, &data, &Split::all(&data).train);
        for isa in Isa::available() {
            for shard in [&pairs[..], &pairs[..8], &pairs[3..4]] {
                bits(&m, &set, shard, isa);
                bits(&m32, &set32, shard, isa);
            }
        }
    }

    fn delan_grad_sum_of_squares_gives_the_same_bits_on_every_target() {
        // The weight-decay term's `Σ θ²` in eight interleaved partial sums: close to the plain sum,
        // and the same bits natively and in wasm (the golden was computed natively).
        use lab_core::delan::grad::sum_of_squares;
        let mut rng = lab_core::rng::Rng::seed_from_u64(77);
        let x: Vec<f32> = (0..4741).map(|_| rng.uniform_range(-0.5, 0.5) as f32).collect();
        let s = sum_of_squares(&x);
        let plain: f64 = x.iter().map(|v| f64::from(*v) * f64::from(*v)).sum();
        assert_close("Σ x²", s, plain, 0.0, 1e-13);
        assert_eq!(s.to_bits(), 0x4079_31c8_c30f_8024, "Σ x² = {s:e} (bits {:#018x})", s.to_bits());
        assert_eq!(sum_of_squares::<f64>(&[]), 0.0);
        assert_eq!(sum_of_squares(&[3.0_f64]), 9.0);
    }

    fn delan_grad_f32_network_agrees_with_f64() {
        let data = delan_common::random_dataset::<2>(24, 31);
        let m64 = net(&data, &arch(vec![], vec![64, 64], Activation::Softplus), 32);
        let m32 = m64.cast::<f32>();
        let set64 = TrainSet::new(&m64, &data, &Split::all(&data).train);
        let set32 = TrainSet::new(&m32, &data, &Split::all(&data).train);
        let pairs: Vec<u32> = (0..10).map(|i| 2 * i).collect();
        let w = LossWeights::default();
        let (g64, t64, _) = batch_gradient(&m64, &set64, &pairs, &w, None);
        let (g32, t32, _) = batch_gradient(&m32, &set32, &pairs, &w, None);
        assert_close("loss f32 vs f64", t32.total, t64.total, 0.0, 1e-4);
        let gmax = g64.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        for (a, b) in g64.iter().zip(&g32) {
            assert_close("grad f32 vs f64", *a, f64::from(*b), 2e-4 * gmax, 2e-3);
        }
        let q = [0.3, -2.0];
        let (h64, h32) = (m64.config_terms(&q), m32.config_terms(&q));
        for k in 0..2 {
            for i in 0..2 {
                for j in 0..2 {
                    assert_close("dH f32", h32.mass_dq[k][i][j], h64.mass_dq[k][i][j], 1e-5 * h64.mass[0][0], 1e-4);
                }
            }
        }
    }
}
