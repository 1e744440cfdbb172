//! DeLaN learning on seeded small data: the trained model's inverse nMSE, its unsupervised force
//! decomposition against the plant (`H`, `g`, friction on held-out states), and a swing-up of the
//! simulated Furuta pendulum with the unchanged energy controller using the learned model. The
//! heavy tests run natively only; wasm runs a tiny training smoke test.

use crate::delan_common;

use lab_core::delan::config::TrainConfig;
use lab_core::delan::train::{Serial, Trainer};
use lab_core::model::StateTerms;

/// Torque noise of the exploration data (N·m; the motor's RMS torque is ≈ 0.013 N·m).
const NOISE_NM: f64 = 5e-4;

fn config(steps: u64, seed: u64) -> TrainConfig {
    let mut c = TrainConfig { steps, seed, ..TrainConfig::default() };
    c.energy_clamp.energy_j = lab_core::systems::furuta::FurutaParams::default().upright_energy_j();
    c
}

lab_testkit::lab_test! {
    fn delan_learn_smoke_loss_decreases_and_model_is_usable() {
        let data = delan_common::furuta_exploration(2.0, 3, NOISE_NM);
        let mut c = config(60, 3);
        c.architecture.hidden = vec![16, 16];
        c.batch_size = 64;
        let mut t = Trainer::<f32, 2>::new(&c, &data, None).unwrap();
        let before = t.evaluate(false).total;
        let p = t.run(60, &mut Serial { shards: 1 });
        let after = t.evaluate(false).total;
        assert_eq!(p.step, 60);
        assert!(after < 0.5 * before, "training reduces the loss: {before} → {after}");
        let m = t.model();
        let st = StateTerms::evaluate(&m, &[0.1, 2.0], &[1.0, -3.0]);
        assert!(st.forward(&[0.01, 0.0]).is_some_and(|a| a.iter().all(|v| v.is_finite())));
    }
}

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use super::*;
    use lab_core::control::swingup::{pendulum_energy, swingup_voltage, SwingUpGains};
    use lab_core::dataset::Dataset;
    use lab_core::delan::data::Split;
    use lab_core::delan::metrics;
    use lab_core::delan::DelanModel;
    use lab_core::model::{LagrangianModel, State};
    use lab_core::sim;
    use lab_core::systems::furuta::FurutaModel;

    /// The held-out samples of a run.
    fn test_data(t: &Trainer<f32, 2>, data: &Dataset<2>) -> Dataset<2> {
        Dataset { samples: Split::samples(data, &t.split().test), ..Dataset::default() }
    }

    struct Learned {
        model: DelanModel<2>,
        test: Dataset<2>,
        data: Dataset<2>,
    }

    fn learn(duration_s: f64, steps: u64, seed: u64) -> Learned {
        let data = delan_common::furuta_exploration(duration_s, seed, NOISE_NM);
        let mut t = Trainer::<f32, 2>::new(&config(steps, seed), &data, None).unwrap();
        let p = t.run(steps, &mut Serial { shards: 1 });
        assert!(p.loss.total.is_finite());
        Learned { model: t.model(), test: test_data(&t, &data), data }
    }

    /// RMS of `f(truth) − f(learned)` relative to the RMS of `f(truth)` over held-out states.
    fn relative_rms(states: &[State<2>], f: impl Fn(&State<2>) -> (f64, f64)) -> f64 {
        let (mut e, mut n) = (0.0, 0.0);
        for s in states {
            let (truth, est) = f(s);
            e += (truth - est) * (truth - est);
            n += truth * truth;
        }
        (e / n).sqrt()
    }

    /// Swing up the simulated plant with the unchanged energy controller using `model`; returns the best
    /// true pendulum energy reached in `duration_s` (as a fraction of `E*`).
    fn swing_up(model: &dyn LagrangianModel<2>, duration_s: f64) -> f64 {
        let plant = FurutaModel::default();
        let p = plant.params;
        let motor = p.motor();
        let gains = SwingUpGains::furuta();
        let mut state = State::new([0.0, core::f64::consts::PI - 0.05], [0.0, 0.0]);
        let mut best = 0.0_f64;
        for _ in 0..(duration_s * sim::CONTROL_RATE_HZ) as usize {
            let v = swingup_voltage(model, &motor, &state, &gains);
            state = sim::advance_period(&state, sim::CONTROL_PERIOD_S, 4, |s| {
                let tau = [p.motor_torque_nm(v, s.dq[0]), 0.0];
                StateTerms::evaluate(&plant, &s.q, &s.dq).forward(&tau).unwrap_or([0.0; 2])
            });
            best = best.max(pendulum_energy(&plant, &state));
        }
        best / p.upright_energy_j()
    }

    /// Inverse nMSE of the active joint and forward nMSE of both, learned against the analytic model
    /// on the same held-out noisy samples.
    fn compare(l: &Learned) -> (metrics::Evaluation, metrics::Evaluation) {
        (metrics::evaluate(&l.model, &l.test, 1e-3), metrics::evaluate(&FurutaModel::default(), &l.test, 1e-3))
    }

    // Thresholds are about twice what was measured (seed 1, 30 s, 10 000 steps, torque noise 0.5 mN·m:
    // inverse nMSE of the arm 0.0016 against the analytic model's 0.0011 on the same noisy held-out
    // samples, forward nMSE 0.044 / 0.0068 against 0.040 / 0.0045 — the noise floor; H within 3.5 %,
    // 3.0 %, 7.3 % RMS, g within 7.0 %, friction within 4.0 % (arm) and 32 % (pendulum, ≈ 1 % of its
    // torque); the learned model pumps the true pendulum to 1.003 E*, the analytic one to 1.002 E*).
    #[test]
    fn delan_learn_30s_exploration_learns_dynamics_decomposition_and_swings_up() {
        let l = learn(30.0, 10_000, 1);
        let (e, a) = compare(&l);
        eprintln!("learned {}\nanalytic {}", metrics::summary(&e), metrics::summary(&a));
        assert!(l.test.len() > 2000, "held-out segments: {}", l.test.len());
        assert!(e.inverse.nmse[0] < 0.004, "inverse nMSE (active joint) {:?}", e.inverse.nmse);
        assert!(e.inverse.nmse[0] < 2.0 * a.inverse.nmse[0], "{:?} vs analytic {:?}", e.inverse.nmse, a.inverse.nmse);
        for j in 0..2 {
            assert!(
                e.forward.nmse[j] < 2.0 * a.forward.nmse[j],
                "forward {:?} vs {:?}",
                e.forward.nmse,
                a.forward.nmse
            );
        }
        let plant = FurutaModel::default();
        let states: Vec<State<2>> = l.test.samples.iter().map(|s| State::new(s.q, s.dq)).collect();
        for (i, j, tol) in [(0, 0, 0.07), (0, 1, 0.06), (1, 1, 0.15)] {
            let r =
                relative_rms(&states, |s| (plant.config_terms(&s.q).mass[i][j], l.model.config_terms(&s.q).mass[i][j]));
            eprintln!("H[{i}][{j}] relative RMS error {r}");
            assert!(r < tol, "H[{i}][{j}] relative RMS error {r} on held-out states");
        }
        let r = relative_rms(&states, |s| (plant.config_terms(&s.q).gravity[1], l.model.config_terms(&s.q).gravity[1]));
        eprintln!("gravity relative RMS error {r}");
        assert!(r < 0.14, "gravity relative RMS error {r}");
        for (j, tol) in [(0, 0.10), (1, 0.6)] {
            let r = relative_rms(&states, |s| (plant.friction(&s.q, &s.dq)[j], l.model.friction(&s.q, &s.dq)[j]));
            eprintln!("friction[{j}] relative RMS error {r}");
            assert!(r < tol, "friction[{j}] relative RMS error {r}");
        }
        // The clamp: the learned energy at q* is the plant's upright energy.
        let e_star = plant.params.upright_energy_j();
        assert!((l.model.potential_energy(&[0.0, 0.0]) - e_star).abs() < 1e-6 * e_star);
        let reached = swing_up(&l.model, 10.0);
        let untrained = Trainer::<f32, 2>::new(&config(1, 1), &l.data, None).unwrap().model();
        let untrained_reached = swing_up(&untrained, 10.0);
        let analytic_reached = swing_up(&plant, 10.0);
        eprintln!(
            "swing-up: learned {reached} E*, analytic {analytic_reached} E*, untrained network {untrained_reached} E*"
        );
        assert!(untrained_reached < 0.9, "an untrained network does not swing up ({untrained_reached} E*)");
        assert!(reached >= 0.9, "learned model pumps the true pendulum energy to {reached} E*");
        assert!(reached < 1.5, "and not far beyond ({reached} E*)");
    }

    /// 120 s of data (the paper's Furuta duration): the learned inverse nMSE of the actuated joint is
    /// within 3× of the analytic model's on the same noisy test data (the passive joint's torque is
    /// zero, so the analytic model's nMSE there is only the finite-difference error and no ratio applies).
    #[test]
    fn delan_learn_120s_inverse_nmse_within_3x_of_analytic() {
        let l = learn(120.0, 10_000, 2);
        let (e, a) = compare(&l);
        eprintln!("learned {}\nanalytic {}", metrics::summary(&e), metrics::summary(&a));
        assert!(e.inverse.nmse[0] < 3.0 * a.inverse.nmse[0], "{:?} vs analytic {:?}", e.inverse.nmse, a.inverse.nmse);
        assert!(e.forward.nmse[0] < 3.0 * a.forward.nmse[0].max(1e-4), "{:?} vs {:?}", e.forward.nmse, a.forward.nmse);
    }
}
