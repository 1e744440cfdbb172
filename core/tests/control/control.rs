//! Swing-up, balance, LQR, the mode switch, the safety layer and the trial runner (natively and in
//! wasm). The property tests of the safety layer are in `control_prop.rs` (native only).
use core::f64::consts::PI;
use lab_core::control::balance::{self, design_lqr, linearise_upright, BalanceDesign, BalanceGains};
use lab_core::control::lqr::{discretise_zoh, dlqr, spectral_radius, LqrError};
use lab_core::control::safety::{SafetyAction, SafetyConfig, SafetyLayer};
use lab_core::control::swingup::{self, SwingUpGains};
use lab_core::control::{ControlGains, ControlMode, SafeController, SwingUpBalance};
use lab_core::eval::trials::{self, feedback_settings, initial_condition, run_trial, run_trials, TrialConfig};
use lab_core::linalg::Vector;
use lab_core::model::{forward_dynamics, ConfigTerms, LagrangianModel, State};
use lab_core::rng::Rng;
use lab_core::sim::{Plant, PlantConfig, CONTROL_PERIOD_S};
use lab_core::systems::{AnalyticModel, System};
use lab_testkit::assert_close;

/// A model whose mass matrix and potential are the analytic model's scaled by `scale` plus a constant
/// potential offset: the kind of energy-scale error the paper reports for learned models.
struct Scaled {
    inner: AnalyticModel,
    scale: f64,
    offset_j: f64,
}

impl LagrangianModel<2> for Scaled {
    fn config_terms(&self, q: &Vector<2>) -> ConfigTerms<2> {
        let mut t = self.inner.config_terms(q);
        let s = self.scale;
        t.mass = t.mass.map(|r| r.map(|v| s * v));
        t.mass_dq = t.mass_dq.map(|m| m.map(|r| r.map(|v| s * v)));
        t.potential = s * t.potential + self.offset_j;
        t.gravity = t.gravity.map(|v| s * v);
        t
    }
    fn friction(&self, q: &Vector<2>, dq: &Vector<2>) -> Vector<2> {
        self.inner.friction(q, dq).map(|v| self.scale * v)
    }
}

/// The swing-up law alone (no active-joint P-D), to look at the pumping term's sign.
fn pump_only(system: System) -> SwingUpGains {
    SwingUpGains { position_gain: 0.0, velocity_gain: 0.0, ..SwingUpGains::for_system(system) }
}

/// `dE_p/dt` of the true plant at `state` under voltage `v`: `α̇ (H_pp α̈ + ∂V/∂α)` (both plants have a
/// constant `H_pp`), with `α̈` from the analytic model's forward dynamics.
fn pendulum_power(model: &AnalyticModel, state: &State<2>, v: f64) -> f64 {
    let tau = model.motor().generalised_force(model.motor().clamp_voltage(v), &state.dq);
    let ddq = forward_dynamics(model, &state.q, &state.dq, &tau).unwrap();
    let t = model.config_terms(&state.q);
    state.dq[1] * (t.mass[1][1] * ddq[1] + t.gravity[1])
}

fn matrix_close(what: &str, a: &[[f64; 2]; 2], b: &[[f64; 2]; 2], tol: f64) {
    for i in 0..2 {
        for j in 0..2 {
            assert_close(&format!("{what}[{i}][{j}]"), a[i][j], b[i][j], tol, tol);
        }
    }
}

lab_testkit::lab_test! {
    fn swing_up_pumps_energy_in_below_target_and_out_above_it_for_both_systems() {
        // Over a grid of pendulum states with the active joint at rest at its centre, the pumping term
        // changes the pendulum's power (against the same law with k_E = 0, which holds the active joint
        // still through the model) by the sign of (E* − E_p): the energy rises when it should. The
        // paper's literal sign (E_p − E*) with the same positive gain does the opposite.
        for system in System::ALL {
            let model = AnalyticModel::default_for(system);
            let motor = model.motor();
            let e_star = swingup::target_energy(&model, 0.0);
            let gains = pump_only(system);
            let literal = SwingUpGains { energy_gain: -gains.energy_gain, ..gains };
            let hold = SwingUpGains { energy_gain: 0.0, ..gains };
            let (mut below, mut above) = (0, 0);
            for i in 0..24 {
                let alpha = -PI + (i as f64 + 0.5) * 2.0 * PI / 24.0;
                if alpha.cos().abs() < 0.05 {
                    continue;
                }
                for alpha_dot in [-12.0, -6.0, -2.0, -0.5, 0.5, 2.0, 6.0, 12.0] {
                    let s = State::new([0.0, alpha], [0.0, alpha_dot]);
                    let e = swingup::pendulum_energy(&model, &s);
                    if (e - e_star).abs() < 0.05 * e_star {
                        continue;
                    }
                    let base = pendulum_power(&model, &s, swingup::swingup_voltage(&model, &motor, &s, &hold));
                    let pump = pendulum_power(&model, &s, swingup::swingup_voltage(&model, &motor, &s, &gains)) - base;
                    let braked =
                        pendulum_power(&model, &s, swingup::swingup_voltage(&model, &motor, &s, &literal)) - base;
                    if e < e_star {
                        below += 1;
                        assert!(pump > 0.0, "{system:?} at α={alpha:.2}, α̇={alpha_dot}: E_p<E* but pump power {pump:e}");
                        assert!(braked < 0.0, "{system:?}: the literal sign should brake, got {braked:e}");
                    } else {
                        above += 1;
                        assert!(pump < 0.0, "{system:?} at α={alpha:.2}, α̇={alpha_dot}: E_p>E* but pump power {pump:e}");
                    }
                }
            }
            assert!(below > 50 && above >= 10, "{system:?}: grid covered {below} below / {above} above E*");
        }
    }

    fn swing_up_raises_the_true_pendulum_energy_over_a_period_of_the_ideal_plant() {
        // The same claim integrated: one 2 ms period of the ideal plant (RK4) from a state below E*
        // ends with more pendulum energy under the swing-up voltage than under the law with k_E = 0.
        for system in System::ALL {
            let config = PlantConfig::ideal(system);
            let model = config.model;
            let gains = pump_only(system);
            for (alpha, alpha_dot) in [(PI - 0.3, 1.0), (PI - 0.3, -1.0), (-2.0, 4.0), (2.5, -3.0), (0.8, 2.0)] {
                let s = State::new([0.0, alpha], [0.0, alpha_dot]);
                let after = |v: f64| {
                    let mut p = Plant::new(config, s, 0).unwrap();
                    p.step(v);
                    swingup::pendulum_energy(&model, p.state())
                };
                let v = swingup::swingup_voltage(&model, &model.motor(), &s, &gains);
                let hold = SwingUpGains { energy_gain: 0.0, ..gains };
                let v0 = swingup::swingup_voltage(&model, &model.motor(), &s, &hold);
                assert!(after(v) > after(v0), "{system:?} from α={alpha}, α̇={alpha_dot}: v={v}, v0={v0}");
            }
        }
    }

    fn target_energy_is_the_model_energy_at_rest_upright() {
        for system in System::ALL {
            let model = AnalyticModel::default_for(system);
            assert_close("E*", swingup::target_energy(&model, 0.0), model.upright_energy_j(), 1e-15, 1e-12);
            let skewed = Scaled { inner: model, scale: 1.3, offset_j: 0.25 };
            assert_close(
                "E* of a scaled model",
                swingup::target_energy(&skewed, 0.0),
                1.3 * model.upright_energy_j() + 0.25,
                1e-15,
                1e-12,
            );
        }
    }

    fn swing_up_is_invariant_to_a_scaled_model_energy() {
        // Scaling T and V of the model by the same factor leaves the commanded acceleration unchanged:
        // the law regulates the model's own energy scale consistently.
        let mut rng = Rng::seed_from_u64(5);
        for system in System::ALL {
            let model = AnalyticModel::default_for(system);
            let scaled = Scaled { inner: model, scale: 2.7, offset_j: 0.0 };
            let gains = SwingUpGains::for_system(system);
            for _ in 0..200 {
                let s = State::new(
                    [rng.uniform_range(-0.3, 0.3), rng.uniform_range(-PI, PI)],
                    [rng.uniform_range(-2.0, 2.0), rng.uniform_range(-10.0, 10.0)],
                );
                let a = swingup::swingup_command(&model, &model.motor(), &s, &gains);
                let b = swingup::swingup_command(&scaled, &model.motor(), &s, &gains);
                assert_close("acceleration", a.acceleration, b.acceleration, 1e-9, 1e-9);
                assert_close("force", 2.7 * a.force, b.force, 1e-9, 1e-9);
            }
        }
    }

    fn model_based_force_produces_the_commanded_acceleration() {
        // Collocated partial feedback linearisation: the force the model is asked for gives, through
        // the same model's forward dynamics (its friction included), exactly the commanded q̈_a.
        let mut rng = Rng::seed_from_u64(9);
        for system in System::ALL {
            let model = AnalyticModel::default_for(system);
            for _ in 0..200 {
                let s = State::new(
                    [rng.uniform_range(-0.3, 0.3), rng.uniform_range(-PI, PI)],
                    [rng.uniform_range(-3.0, 3.0), rng.uniform_range(-12.0, 12.0)],
                );
                let a = rng.uniform_range(-50.0, 50.0);
                let f = swingup::force_for_acceleration(&model, &s, a, true);
                let ddq = forward_dynamics(&model, &s.q, &s.dq, &[f, 0.0]).unwrap();
                assert_close("q̈_a", ddq[0], a, 1e-9, 1e-9);
                // Without compensation the model's friction is left acting.
                let g = swingup::force_for_acceleration(&model, &s, a, false);
                let ddq = forward_dynamics(&model, &s.q, &s.dq, &[g, 0.0]).unwrap();
                let fr = model.friction(&s.q, &s.dq);
                let with = forward_dynamics(&model, &s.q, &s.dq, &[g - fr[0], -fr[1]]).unwrap();
                assert_close("q̈_a without friction", with[0], a, 1e-9, 1e-9);
                // ... and then the friction shows: the acceleration differs by (H⁻¹ τ_f)_a, where
                // H⁻¹ τ_f = forward(0) − forward(−τ_f).
                let zero = forward_dynamics(&model, &s.q, &s.dq, &[0.0, 0.0]).unwrap();
                let cancel = forward_dynamics(&model, &s.q, &s.dq, &[-fr[0], -fr[1]]).unwrap();
                assert_close("friction effect", ddq[0] - a, zero[0] - cancel[0], 1e-9, 1e-9);
            }
        }
    }

    fn zoh_discretisation_matches_closed_forms() {
        // Scalar: A_d = e^{aT}, B_d = (e^{aT} − 1)/a · b.
        for (a, b, t) in [(-3.0, 2.0, 0.002), (5.0, -1.0, 0.1), (40.0, 1.0, 0.3)] {
            let (ad, bd) = discretise_zoh(&[[a]], &[b], t);
            assert_close("A_d", ad[0][0], (a * t).exp(), 1e-15, 1e-12);
            assert_close("B_d", bd[0], ((a * t).exp() - 1.0) / a * b, 1e-15, 1e-12);
        }
        // Double integrator: A_d = [[1, T], [0, 1]], B_d = [T²/2, T].
        let t = 0.37;
        let (ad, bd) = discretise_zoh(&[[0.0, 1.0], [0.0, 0.0]], &[0.0, 1.0], t);
        matrix_close("A_d", &ad, &[[1.0, t], [0.0, 1.0]], 1e-14);
        assert_close("B_d[0]", bd[0], 0.5 * t * t, 1e-15, 1e-12);
        assert_close("B_d[1]", bd[1], t, 1e-15, 1e-12);
        // Harmonic oscillator ω: a rotation.
        let w = 7.0;
        let (ad, _) = discretise_zoh(&[[0.0, 1.0], [-w * w, 0.0]], &[0.0, 1.0], t);
        let (s, c) = (w * t).sin_cos();
        matrix_close("A_d", &ad, &[[c, s / w], [-w * s, c]], 1e-12);
    }

    fn spectral_radius_matches_known_eigenvalues() {
        assert_close("diag", spectral_radius(&[[0.5, 0.0], [0.0, -0.9]]), 0.9, 1e-12, 1e-9);
        let (s, c) = 0.7_f64.sin_cos();
        assert_close("rotation", spectral_radius(&[[0.8 * c, -0.8 * s], [0.8 * s, 0.8 * c]]), 0.8, 1e-12, 1e-9);
        // Jordan block: eigenvalue 0.95, not its norm.
        assert_close("jordan", spectral_radius(&[[0.95, 10.0], [0.0, 0.95]]), 0.95, 1e-12, 1e-6);
        assert_eq!(spectral_radius(&[[0.0, 0.0], [0.0, 0.0]]), 0.0);
    }

    fn dlqr_matches_the_scalar_closed_form() {
        // p = q + a²p − a²b²p²/(r + b²p)  ⇔  b²p² + (r − a²r − qb²)p − qr = 0, take the positive root.
        for (a, b, q, r) in [(1.2_f64, 0.5_f64, 1.0_f64, 2.0_f64), (0.9, 1.0, 3.0, 0.1), (2.0, 0.01, 1.0, 1e-4), (-1.5, 2.0, 0.5, 1.0)] {
            let bb = (r - a * a * r - q * b * b) / (b * b);
            let p = 0.5 * (-bb + (bb * bb + 4.0 * q * r / (b * b)).sqrt());
            let sol = dlqr(&[[a]], &[b], &[[q]], r).unwrap();
            assert_close("P", sol.p[0][0], p, 1e-12, 1e-9);
            assert_close("K", sol.k[0], a * b * p / (r + b * b * p), 1e-12, 1e-9);
            assert!((a - b * sol.k[0]).abs() < 1.0);
        }
    }

    fn dlqr_of_a_fast_sampled_double_integrator_approaches_the_continuous_gain() {
        // ẍ = u, Q = I, R = 1: the continuous LQR gain is K = [1, √3]. Sampling at T with Q T, R T
        // converges to it as T → 0 (error O(T)).
        let t = 1e-3;
        let (ad, bd) = discretise_zoh(&[[0.0, 1.0], [0.0, 0.0]], &[0.0, 1.0], t);
        let sol = dlqr(&ad, &bd, &[[t, 0.0], [0.0, t]], t).unwrap();
        assert_close("K[0]", sol.k[0], 1.0, 0.0, 5e-3);
        assert_close("K[1]", sol.k[1], 3f64.sqrt(), 0.0, 5e-3);
        assert!(sol.closed_loop_radius < 1.0);
    }

    fn dlqr_reports_bad_problems() {
        assert_eq!(dlqr(&[[1.0]], &[1.0], &[[1.0]], 0.0).unwrap_err(), LqrError::BadInput);
        assert_eq!(dlqr(&[[f64::NAN]], &[1.0], &[[1.0]], 1.0).unwrap_err(), LqrError::BadInput);
        // An unstable mode the input cannot reach: not stabilisable.
        let e = dlqr(&[[1.5, 0.0], [0.0, 0.5]], &[0.0, 1.0], &[[1.0, 0.0], [0.0, 1.0]], 1.0).unwrap_err();
        assert!(matches!(e, LqrError::NoConvergence | LqrError::Unstable(_) | LqrError::Residual(_)), "{e:?}");
    }

    fn cartpole_linearisation_matches_the_closed_form() {
        // M ẍ − m l α̈ = F − B_eq ẋ,  −m l ẍ + J α̈ − m g l α = −B_p α̇,  F = a u − b ẋ  (upright, α small).
        let model = AnalyticModel::default_for(System::Cartpole);
        let AnalyticModel::Cartpole(cp) = model else { unreachable!() };
        let p = cp.params;
        let (m, ml, j) = (
            p.equivalent_cart_mass_kg() + p.pendulum_mass_kg,
            p.pendulum_mass_kg * p.pendulum_com_m,
            p.pendulum_inertia_kg_m2 + p.pendulum_mass_kg * p.pendulum_com_m * p.pendulum_com_m,
        );
        let motor = model.motor();
        let det = m * j - ml * ml;
        let (c_x, c_v, c_p) = (p.cart_friction.viscous + motor.back_emf_damping, p.pendulum_friction.viscous, ml * p.g_m_s2);
        // [ẍ, α̈] = H⁻¹ [a u − c_x ẋ, m g l α − c_p α̇], H⁻¹ = [[j, ml], [ml, m]] / det.
        let want_a = [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, ml * c_p / det, -j * c_x / det, -ml * c_v / det],
            [0.0, m * c_p / det, -ml * c_x / det, -m * c_v / det],
        ];
        let want_b = [0.0, 0.0, j * motor.force_per_volt / det, ml * motor.force_per_volt / det];
        let (a, b) = linearise_upright(&model, &motor, 0.0).unwrap();
        for i in 0..4 {
            for k in 0..4 {
                assert_close(&format!("A[{i}][{k}]"), a[i][k], want_a[i][k], 1e-6, 1e-6);
            }
            assert_close(&format!("B[{i}]"), b[i], want_b[i], 1e-6, 1e-6);
        }
    }

    fn default_balance_gains_are_the_lqr_of_the_default_analytic_model() {
        for system in System::ALL {
            let model = AnalyticModel::default_for(system);
            let sol = design_lqr(&model, &model.motor(), 0.0, &BalanceDesign::for_system(system), CONTROL_PERIOD_S).unwrap();
            assert!(sol.closed_loop_radius < 1.0);
            let k = BalanceGains::for_system(system).k;
            for i in 0..4 {
                assert_close(&format!("{system:?} K[{i}]"), k[i], sol.k[i], 0.0, 1e-3);
            }
        }
    }

    fn balance_catches_the_pendulum_near_upright_on_both_plants() {
        for system in System::ALL {
            for config in [PlantConfig::ideal(system), PlantConfig::realistic(system)] {
                let model = config.model;
                let mut gains = ControlGains::for_system(system);
                gains.feedback = feedback_settings(&config);
                let mut c = SafeController::new(model.motor(), gains);
                let mut plant = Plant::new(config, State::new([0.0, 0.08], [0.0, 0.3]), 3).unwrap();
                let mut worst: f64 = 0.0;
                for _ in 0..(3 * 500) {
                    let cmd = c.command(&model, &plant.feedback_state());
                    assert_eq!(cmd.control.mode, ControlMode::Balance, "{system:?}: left balance");
                    plant.step(cmd.voltage_v);
                    worst = worst.max(plant.state().q[1].abs());
                }
                let s = plant.state();
                assert!(worst < 0.2 && s.q[1].abs() < 0.02, "{system:?} {:?}: α peak {worst}, final {:?}", config.mode, s);
                assert!(s.q[0].abs() < 0.5 * model.active_limits().soft, "{system:?}: active joint drifted to {}", s.q[0]);
            }
        }
    }

    fn capture_switch_has_hysteresis_and_does_not_chatter_at_the_boundary() {
        for system in System::ALL {
            let model = AnalyticModel::default_for(system);
            let gains = ControlGains::for_system(system);
            let cap = gains.capture;
            let mut c = SwingUpBalance::new(model.motor(), gains);
            // Hover at the entry angle: in and out of it by ±2 % for 400 periods, slowly.
            let mut switches = Vec::new();
            for k in 0..400 {
                let wiggle = if k % 2 == 0 { 0.98 } else { 1.02 };
                let s = State::new([0.0, wiggle * cap.enter_angle_rad], [0.0, 0.1]);
                let out = c.update(&model, &s);
                if out.switched {
                    switches.push((k, out.mode));
                }
            }
            assert_eq!(switches, vec![(0, ControlMode::Balance)], "{system:?}: chatter at the entry angle");
            // Between entry and exit it stays in balance; beyond exit it gives up once.
            let between = 0.5 * (cap.enter_angle_rad + cap.exit_angle_rad);
            assert_eq!(c.update(&model, &State::new([0.0, -between], [0.0, 0.0])).mode, ControlMode::Balance);
            let out = c.update(&model, &State::new([0.0, 1.01 * cap.exit_angle_rad], [0.0, 0.0]));
            assert!(out.switched && out.mode == ControlMode::SwingUp);
            // Coming back between the two angles does not re-engage.
            assert_eq!(c.update(&model, &State::new([0.0, between], [0.0, 0.0])).mode, ControlMode::SwingUp);
            // A fast pendulum inside the entry angle does not engage either.
            let fast = State::new([0.0, 0.5 * cap.enter_angle_rad], [0.0, 2.0 * cap.max_pendulum_speed_rad_s]);
            assert_eq!(c.update(&model, &fast).mode, ControlMode::SwingUp);
            // The turned-over pendulum is upright too (α wrapped).
            let over = State::new([0.0, 2.0 * PI + 0.5 * cap.enter_angle_rad], [0.0, 0.0]);
            assert_eq!(c.update(&model, &over).mode, ControlMode::Balance);
            assert_eq!(c.switches(), 3);
        }
    }

    fn balance_law_is_minus_k_times_the_wrapped_error() {
        let gains = BalanceGains { k: [1.0, 2.0, 3.0, 4.0] };
        let s = State::new([0.1, 2.0 * PI - 0.05], [0.2, -0.3]);
        let want = -(1.0 * 0.1 + 2.0 * -0.05 + 3.0 * 0.2 + 4.0 * -0.3);
        assert_close("u", balance::balance_voltage(&s, &gains, 0.0), want, 1e-12, 1e-12);
    }

    fn safety_layer_clamps_walls_and_zeroes_non_finite_input() {
        let cfg = SafetyConfig { voltage_limit_v: 10.0, soft_limit: 1.5, wall_stiffness_v: 20.0, wall_damping_v: 2.0 };
        let s = SafetyLayer::new(cfg);
        let at = |x: f64, v: f64| State::new([x, PI], [v, 0.0]);
        assert_eq!(s.filter(&at(0.0, 0.0), 3.0).voltage_v, 3.0);
        assert_eq!(s.filter(&at(0.0, 0.0), 3.0).action, SafetyAction::Pass);
        assert_eq!(s.filter(&at(0.0, 0.0), -30.0).voltage_v, -10.0);
        assert_eq!(s.filter(&at(0.0, 0.0), -30.0).action, SafetyAction::Clamped);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(s.filter(&at(0.0, 0.0), bad).voltage_v, 0.0);
            assert_eq!(s.filter(&at(0.0, 0.0), bad).action, SafetyAction::NonFinite);
            assert_eq!(s.filter(&State::new([bad, 0.0], [0.0, 0.0]), 1.0).voltage_v, 0.0);
            assert_eq!(s.filter(&State::new([0.0, 0.0], [0.0, bad]), 1.0).voltage_v, 0.0);
        }
        // Beyond the wall, moving out: the outward command is replaced by push-back 20·0.1 + 2·1 = 4 V.
        let out = s.filter(&at(1.6, 1.0), 5.0);
        assert_close("push-back", out.voltage_v, -4.0, 1e-12, 1e-12);
        assert_eq!(out.action, SafetyAction::Wall);
        // A stronger inward command is kept; on the other wall the signs mirror.
        assert_eq!(s.filter(&at(1.6, 1.0), -7.0).voltage_v, -7.0);
        assert_close("mirror", s.filter(&at(-1.6, -1.0), -5.0).voltage_v, 4.0, 1e-12, 1e-12);
        // Beyond the wall at rest exactly on it: the outward command is zeroed.
        assert!(s.filter(&at(1.5 + 1e-12, 0.0), 5.0).voltage_v.abs() < 1e-9);
        // A misconfigured layer fails safe.
        let broken = SafetyLayer::new(SafetyConfig { voltage_limit_v: f64::NAN, ..cfg });
        assert_eq!(broken.filter(&at(0.0, 0.0), 1.0).voltage_v, 0.0);
    }

    fn safety_layer_holds_its_invariants_over_seeded_random_inputs() {
        // The wasm-side counterpart of the property tests: seeded random states and commands,
        // including non-finite and huge values.
        let mut rng = Rng::seed_from_u64(77);
        let specials = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300, 0.0, -0.0];
        let pick = |rng: &mut Rng, scale: f64| {
            if rng.uniform() < 0.1 { specials[rng.below(specials.len() as u64) as usize] } else { rng.uniform_range(-scale, scale) }
        };
        for system in System::ALL {
            let model = AnalyticModel::default_for(system);
            let s = SafetyLayer::for_model(&model);
            let (lim, soft) = (s.config().voltage_limit_v, s.config().soft_limit);
            for _ in 0..20_000 {
                let state = State::new([pick(&mut rng, 3.0 * soft), pick(&mut rng, 10.0)], [pick(&mut rng, 20.0), pick(&mut rng, 50.0)]);
                let cmd = pick(&mut rng, 100.0);
                let out = s.filter(&state, cmd);
                assert!(out.voltage_v.is_finite() && out.voltage_v.abs() <= lim, "{state:?} {cmd} → {out:?}");
                if !cmd.is_finite() || !state.is_finite() {
                    assert_eq!(out.voltage_v, 0.0);
                } else if state.q[0].abs() > soft {
                    assert!(out.voltage_v * state.q[0].signum() <= 0.0, "drives into the wall: {state:?} {cmd} → {out:?}");
                } else {
                    assert_eq!(out.voltage_v, cmd.clamp(-lim, lim));
                }
            }
        }
    }

    fn gains_load_from_partial_json_and_name_bad_fields() {
        let base = ControlGains::for_system(System::Cartpole);
        let g = ControlGains::from_json_patch(&base, r#"{"swing_up": {"energy_gain": 99}, "balance": {"k": [1, 2, 3, 4]}}"#).unwrap();
        assert_eq!(g.swing_up.energy_gain, 99.0);
        assert_eq!(g.swing_up.max_pump_acceleration, base.swing_up.max_pump_acceleration);
        assert_eq!(g.balance.k, [1.0, 2.0, 3.0, 4.0]);
        assert_eq!(g.capture, base.capture);
        let e = ControlGains::from_json_patch(&base, r#"{"swing_up": {"energy_gian": 1}}"#).unwrap_err();
        assert_eq!(e.field, "swing_up.energy_gian");
        assert!(e.message.contains("unknown field") && e.message.contains("energy_gain"), "{e}");
        let e = ControlGains::from_json_patch(&base, r#"{"balance": {"k": [1, 2]}}"#).unwrap_err();
        assert_eq!(e.field, "balance.k");
        let e = ControlGains::from_json_patch(&base, r#"{"capture": {"exit_angle_rad": 0.01}}"#).unwrap_err();
        assert_eq!(e.field, "capture.exit_angle_rad");
        let e = ControlGains::from_json_patch(&base, r#"{"safety": {"soft_limit": -1}}"#).unwrap_err();
        assert_eq!(e.field, "safety.soft_limit");
        let e = ControlGains::from_json_patch(&base, r#"{"swing_up": {"position_gain": "high"}}"#).unwrap_err();
        assert_eq!(e.field, "swing_up.position_gain");
        assert!(ControlGains::from_json_patch(&base, "[1]").is_err());
        // Round trip of the complete document.
        let back = ControlGains::from_json_patch(&base, &base.to_json_pretty()).unwrap();
        assert_eq!(back, base);
    }

    fn initial_conditions_follow_the_documented_distribution() {
        for system in System::ALL {
            let dist = TrialConfig::for_system(system).initial;
            for i in 0..200 {
                let (s, _) = initial_condition(&dist, 7, i);
                assert!((s.q[1] - PI).abs() < dist.alpha_spread_rad);
                assert!(s.dq[1].abs() < dist.alpha_dot_spread_rad_s);
                assert!(s.q[0].abs() < dist.active_spread);
                assert_eq!(s.dq[0], 0.0);
            }
            assert_eq!(initial_condition(&dist, 7, 3), initial_condition(&dist, 7, 3));
            assert_ne!(initial_condition(&dist, 7, 3), initial_condition(&dist, 8, 3));
        }
    }

    fn seeded_swing_up_and_balance_succeeds_on_both_plants_of_both_systems() {
        // One trial per system and plant, with the default gains and the analytic model: swings up,
        // switches to balance exactly once, holds it, never reaches the stops or the soft wall.
        for system in System::ALL {
            for config in [PlantConfig::ideal(system), PlantConfig::realistic(system)] {
                let model = config.model;
                let mut gains = ControlGains::for_system(system);
                gains.feedback = feedback_settings(&config);
                let tc = TrialConfig { trials: 1, seed: 11, ..TrialConfig::for_system(system) };
                let r = run_trial(&config, &model, &gains, &tc, 0).unwrap();
                let what = format!("{system:?} {:?}", config.mode);
                assert!(r.success, "{what}: {:?} after {} s", r.failure, r.duration_s);
                let t = r.time_to_balance_s.unwrap();
                assert!(t > 0.5 && t < 12.0, "{what}: time to balance {t}");
                assert_eq!(r.mode_switches.len(), 1, "{what}: {:?}", r.mode_switches);
                assert_eq!(r.mode_switches[0].mode, ControlMode::Balance);
                assert!(r.max_active_excursion < model.active_limits().soft, "{what}: {}", r.max_active_excursion);
                assert_eq!(r.stopped_periods, 0);
                // The orbit starts near hanging, reaches E* and ends balanced near (0, 0).
                let first = r.orbit.first().unwrap();
                let last = r.orbit.last().unwrap();
                assert!(first.energy_j < 0.2 * r.target_energy_j);
                let peak = r.orbit.iter().map(|p| p.energy_j).fold(0.0, f64::max);
                assert!(peak > 0.95 * r.target_energy_j, "{what}: peak energy {peak}");
                assert!(lab_core::math::wrap_angle(last.alpha_rad).abs() < 0.05 && last.alpha_dot_rad_s.abs() < 0.5);
                assert_eq!(last.mode, ControlMode::Balance);
            }
        }
    }

    fn trials_are_deterministic_and_independent_of_their_order() {
        let system = System::Furuta;
        let config = PlantConfig::realistic(system);
        let model = config.model;
        let mut gains = ControlGains::for_system(system);
        gains.feedback = feedback_settings(&config);
        let tc = TrialConfig { trials: 3, seed: 5, time_limit_s: 3.0, hold_s: 0.5, orbit_stride: 10, ..TrialConfig::for_system(system) };
        let all = run_trials(&config, &model, &gains, &tc).unwrap();
        assert_eq!(all.results.len(), 3);
        let alone = run_trial(&config, &model, &gains, &tc, 2).unwrap();
        assert_eq!(all.results[2], alone);
        assert_eq!(run_trials(&config, &model, &gains, &tc).unwrap(), all);
        assert_eq!(all.success_rate, f64::from(all.successes) / 3.0);
        assert!(all.results.iter().all(|r| r.orbit.len() <= 151));
    }

    fn trial_fails_at_the_hard_stop() {
        // A controller whose gains drive the arm away (negative position gain, no pump) hits the stop.
        let system = System::Furuta;
        let config = PlantConfig::ideal(system);
        let mut gains = ControlGains::for_system(system);
        gains.swing_up = SwingUpGains { energy_gain: 0.0, position_gain: -50.0, velocity_gain: 0.0, ..gains.swing_up };
        gains.safety.soft_limit = 100.0; // no wall, so nothing stops it
        let tc = TrialConfig { initial: trials::InitialDistribution { active_spread: 0.1, ..TrialConfig::for_system(system).initial }, ..TrialConfig::for_system(system) };
        let r = run_trial(&config, &config.model, &gains, &tc, 0).unwrap();
        assert_eq!(r.failure, Some(trials::TrialFailure::HardStop));
        assert!(!r.success && r.time_to_balance_s.is_none());
        assert!(r.max_active_excursion >= config.model.active_limits().hard);
    }

    fn safety_wall_keeps_a_runaway_controller_off_the_stop() {
        // The same runaway controller with the safety layer's default wall never reaches the stop.
        let system = System::Furuta;
        let config = PlantConfig::ideal(system);
        let mut gains = ControlGains::for_system(system);
        gains.swing_up = SwingUpGains { energy_gain: 0.0, position_gain: -50.0, velocity_gain: 0.0, ..gains.swing_up };
        let tc = TrialConfig { time_limit_s: 5.0, ..TrialConfig::for_system(system) };
        let r = run_trial(&config, &config.model, &gains, &tc, 0).unwrap();
        assert_eq!(r.failure, Some(trials::TrialFailure::Timeout));
        assert!(r.wall_periods > 0);
        assert!(r.max_active_excursion < config.model.active_limits().hard, "{}", r.max_active_excursion);
    }
}

lab_testkit::lab_test! {
    fn the_papers_pd_balancer_swings_up_and_holds_the_analytic_model_on_both_systems() {
        use lab_core::control::balance::BalanceGains;
        for system in [System::Furuta, System::Cartpole] {
            let config = PlantConfig::new(system, lab_core::sim::PlantMode::Ideal);
            let model = AnalyticModel::default_for(system);
            let mut gains = ControlGains::for_system(system);
            gains.safety = SafetyConfig::for_model(&model);
            gains.feedback = feedback_settings(&config);
            gains.balance = BalanceGains::paper_pd(system);
            let tc = TrialConfig { trials: 10, seed: 3, orbit_stride: 0, ..TrialConfig::for_system(system) };
            let s = run_trials(&config, &model, &gains, &tc).unwrap();
            assert_eq!(s.successes, 10, "{system:?}: {:?}", s.results.iter().map(|r| r.failure).collect::<Vec<_>>());
        }
    }
}
