//! The simulated rigs: integrator accuracy, energy conservation and balance, small oscillations,
//! the torques against an independent implementation of DESIGN §4, the realistic effects, and
//! bit-identical seeded trajectories (a golden hash, the same natively and in wasm).
use core::f64::consts::PI;
use lab_core::control::swingup::{self, SwingUpGains};
use lab_core::linalg;
use lab_core::model::{State, StateTerms};
use lab_core::sim::{self, Plant, PlantConfig, PlantSample};
use lab_core::systems::{AnalyticModel, FrictionParams, System};
use lab_testkit::{assert_close, Fnv1a};

const T: f64 = sim::CONTROL_PERIOD_S;

fn run(plant: &mut Plant, steps: usize, mut voltage: impl FnMut(&Plant, usize) -> f64) -> Vec<PlantSample> {
    (0..steps)
        .map(|k| {
            let v = voltage(plant, k);
            plant.step(v)
        })
        .collect()
}

/// A voltage that exercises the dynamics: a chirp-like sum of sines (V).
fn excitation(k: usize) -> f64 {
    let t = k as f64 * T;
    3.0 * (2.1 * t).sin() + 2.0 * (7.3 * t + 0.4).sin() + 1.5 * (0.2 * t * t).sin()
}

/// The ideal plant with friction removed and the motor disconnected (no input force at any voltage).
fn conservative(system: System) -> PlantConfig {
    let mut c = PlantConfig::ideal(system);
    c.model.set_friction_params([FrictionParams::none(); 2]);
    match &mut c.model {
        AnalyticModel::Furuta(m) => m.params.motor_torque_constant = 0.0,
        AnalyticModel::Cartpole(m) => m.params.motor_torque_constant = 0.0,
    }
    c
}

fn swing_state(system: System) -> State<2> {
    match system {
        System::Furuta => State::new([0.2, PI / 2.0], [2.0, 1.0]),
        System::Cartpole => State::new([0.1, PI / 2.0], [0.3, 1.0]),
    }
}

lab_testkit::lab_test! {
    fn plant_integrator_is_at_least_as_accurate_as_rk4_at_500hz() {
        for system in System::ALL {
            let init = swing_state(system);
            let traj = |substeps: u32| {
                let mut c = PlantConfig::ideal(system);
                c.substeps = substeps;
                let mut p = Plant::new(c, init, 0).unwrap();
                run(&mut p, 1000, |_, k| excitation(k));
                *p.state()
            };
            let reference = traj(256);
            let err = |s: State<2>| {
                (0..2).map(|i| (s.q[i] - reference.q[i]).abs() + T * (s.dq[i] - reference.dq[i]).abs()).sum::<f64>()
            };
            let rk4_500 = err(traj(1));
            let default = err(traj(PlantConfig::ideal(system).substeps));
            assert!(default <= rk4_500, "{system:?}: default {default:e} vs RK4 at 500 Hz {rk4_500:e}");
            // Fourth order: four sub-steps are ~4⁴ = 256 times more accurate than one.
            assert!(default < rk4_500 / 50.0, "{system:?}: default {default:e} vs RK4 at 500 Hz {rk4_500:e}");
            assert!(default < 1e-9, "{system:?}: error after 2 s {default:e}");
        }
    }

    fn energy_drift_without_friction_and_input_is_below_1e_6_over_10_s() {
        for system in System::ALL {
            let mut p = Plant::new(conservative(system), swing_state(system), 0).unwrap();
            let samples = run(&mut p, 5001, |_, k| excitation(k));
            let e0 = samples[0].kinetic_energy_j + samples[0].potential_energy_j;
            let mut worst = 0.0_f64;
            for s in &samples {
                assert_eq!(s.forces.motor, [0.0, 0.0]);
                let e = s.kinetic_energy_j + s.potential_energy_j;
                worst = worst.max(((e - e0) / e0).abs());
            }
            assert!(worst < 1e-6, "{system:?}: relative energy drift {worst:e} over 10 s");
            // The pendulum really swung (a test that cannot fail on a frozen plant is no test).
            let span = samples.iter().map(|s| s.state.q[1]).fold(f64::NEG_INFINITY, f64::max)
                - samples.iter().map(|s| s.state.q[1]).fold(f64::INFINITY, f64::min);
            assert!(span > 1.0, "{system:?}: α span {span}");
        }
    }

    fn power_balance_holds_with_friction() {
        for system in System::ALL {
            let mut c = PlantConfig::ideal(system);
            let [a, p] = c.model.friction_params();
            let s = if system == System::Furuta { 5e-4 } else { 0.3 };
            c.model.set_friction_params([
                FrictionParams { coulomb: s, stribeck: s, stribeck_nu: 0.5, ..a },
                FrictionParams { coulomb: 0.01 * s, ..p },
            ]);
            let mut plant = Plant::new(c, swing_state(system), 0).unwrap();
            let v = if system == System::Furuta { 1.5 } else { 2.0 };
            let samples = run(&mut plant, 1501, |_, _| v);
            let model = plant.model();
            // Pointwise: Ė = q̇ᵀ H q̈ + ½ q̇ᵀ Ḣ q̇ + q̇ᵀ g equals q̇ᵀ (τ_M + τ_f).
            let mut work = 0.0;
            let mut abs_work = 0.0;
            for (k, s) in samples.iter().enumerate() {
                let terms = StateTerms::evaluate(model, &s.state.q, &s.state.dq);
                let edot = terms.power(&s.ddq);
                let supplied = linalg::dot(&s.state.dq, &linalg::add(&s.forces.motor, &s.forces.friction));
                assert_close("Ė", edot, supplied, 1e-12 * (1.0 + supplied.abs()), 1e-9);
                if k > 0 {
                    let prev = &samples[k - 1];
                    let p0 = linalg::dot(&prev.state.dq, &linalg::add(&prev.forces.motor, &prev.forces.friction));
                    work += 0.5 * T * (p0 + supplied);
                    abs_work += 0.5 * T * (p0.abs() + supplied.abs());
                }
            }
            // Integrated: E(t) − E(0) = ∫ q̇ᵀ (τ_M + τ_f) dt (trapezoid on the 2 ms samples).
            let first = &samples[0];
            let last = samples.last().unwrap();
            let de = (last.kinetic_energy_j + last.potential_energy_j) - (first.kinetic_energy_j + first.potential_energy_j);
            assert_close(&format!("{system:?} ΔE vs work"), de, work, 2e-4 * abs_work, 0.0);
            assert!(abs_work > 0.1 * model.upright_energy_j(), "{system:?}: work done {abs_work}");
        }
    }

    fn small_oscillations_about_hanging_have_the_linearised_frequency() {
        for system in System::ALL {
            let c = conservative(system);
            // Linearised about q = (0, π): M q̈ + K q = 0 with M = H(0, π), K = diag(0, m g l_c).
            // One zero mode (the free active joint) and ω² = K_αα H_aa / det H.
            let h = lab_core::model::LagrangianModel::mass_matrix(&c.model, &[0.0, PI]);
            let mgl = 0.5 * c.model.upright_energy_j();
            let omega = (mgl * h[0][0] / (h[0][0] * h[1][1] - h[0][1] * h[1][0])).sqrt();
            let eps = 0.01;
            let mut p = Plant::new(c, State::new([0.0, PI + eps], [0.0, 0.0]), 0).unwrap();
            let samples = run(&mut p, 5000, |_, _| 0.0);
            // Upward zero crossings of α − π, linearly interpolated.
            let mut crossings = Vec::new();
            for w in samples.windows(2) {
                let (a, b) = (w[0].state.q[1] - PI, w[1].state.q[1] - PI);
                if a < 0.0 && b >= 0.0 {
                    crossings.push(w[0].t_s + T * a / (a - b));
                }
            }
            assert!(crossings.len() >= 5, "{system:?}: {} crossings", crossings.len());
            let period = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
            let measured = core::f64::consts::TAU / period;
            // Amplitude correction of a pendulum is ~ε²/16 ≈ 6e-6; interpolation error is smaller.
            assert_close(&format!("{system:?} ω"), measured, omega, 0.0, 1e-4);
            // The locked-arm frequency √(m g l_c / H_αα) is measurably different: the test can tell.
            let locked = (mgl / h[1][1]).sqrt();
            assert!((locked - omega).abs() / omega > 1e-2, "{system:?}");
        }
    }

    fn ideal_plant_samples_satisfy_the_inverse_dynamics_identity() {
        for system in System::ALL {
            let mut p = Plant::new(PlantConfig::ideal(system), swing_state(system), 0).unwrap();
            let samples = run(&mut p, 2000, |_, k| excitation(k));
            for s in &samples {
                let terms = StateTerms::evaluate(p.model(), &s.state.q, &s.state.dq);
                let tau = terms.inverse(&s.ddq);
                let scale = s.forces.inertial[0].abs() + s.forces.gravity[1].abs() + s.forces.motor[0].abs();
                assert_close("τ0", tau[0], s.forces.motor[0], 1e-12 * scale, 1e-10);
                assert!(tau[1].abs() <= 1e-12 * scale, "{system:?}: passive torque {} at t = {}", tau[1], s.t_s);
                assert_eq!(s.external, [0.0, 0.0]);
            }
        }
    }

    fn simulated_torques_match_an_independent_implementation_of_design_section_4() {
        // DESIGN §4 written out by hand, not through lab_core::model: the Euler–Lagrange equations of
        // the given mass matrices, Furuta in the hanging-zero angle α_h = α + π.
        fn furuta_residual(q: [f64; 2], dq: [f64; 2], ddq: [f64; 2], v: f64) -> ([f64; 2], f64, f64) {
            let (r_m, k_t, k_m) = (8.4, 0.042, 0.042);
            let (m_r, l_r, m_p, l_p) = (0.095, 0.085, 0.024, 0.129);
            let (j_r, j_p) = (m_r * l_r * l_r / 12.0, m_p * l_p * l_p / 12.0);
            let (d_r, d_p, g) = (2.7e-4, 5e-5, 9.81);
            let tau = k_t * (v - k_m * dq[0]) / r_m;
            let ah = q[1] + PI;
            let (s, c) = (ah.sin(), ah.cos());
            let (th_d, al_d) = (dq[0], dq[1]);
            let (th_dd, al_dd) = (ddq[0], ddq[1]);
            let r0 = (j_r + m_p * l_r * l_r + 0.25 * m_p * l_p * l_p * s * s) * th_dd
                + 0.5 * m_p * l_p * l_r * c * al_dd
                + 0.5 * m_p * l_p * l_p * s * c * th_d * al_d
                - 0.5 * m_p * l_p * l_r * s * al_d * al_d
                + d_r * th_d
                - tau;
            let r1 = 0.5 * m_p * l_p * l_r * c * th_dd + (j_p + 0.25 * m_p * l_p * l_p) * al_dd
                - 0.25 * m_p * l_p * l_p * s * c * th_d * th_d
                + 0.5 * m_p * l_p * g * s
                + d_p * al_d;
            let scale = (j_r + m_p * l_r * l_r) * th_dd.abs() + 0.5 * m_p * l_p * g + tau.abs();
            ([r0, r1], tau, scale)
        }
        fn cartpole_residual(q: [f64; 2], dq: [f64; 2], ddq: [f64; 2], v: f64) -> ([f64; 2], f64, f64) {
            let (m_c, m_p, l_p, full) = (0.57, 0.230, 0.3302, 0.6413);
            let j_p = m_p * full * full / 12.0;
            let (b_eq, b_p, g) = (4.3, 0.0024, 9.81);
            let (r_m, k_t, k_m, k_g, r_mp, j_m) = (2.6, 0.00767, 0.00767, 3.71, 6.35e-3, 3.9e-7);
            let force = k_g * k_t * (v - k_g * k_m * dq[0] / r_mp) / (r_m * r_mp);
            let m = m_c + m_p + k_g * k_g * j_m / (r_mp * r_mp);
            let (s, c) = (q[1].sin(), q[1].cos());
            let r0 = m * ddq[0] - m_p * l_p * c * ddq[1] + m_p * l_p * s * dq[1] * dq[1] + b_eq * dq[0] - force;
            let r1 = -m_p * l_p * c * ddq[0] + (j_p + m_p * l_p * l_p) * ddq[1] - m_p * g * l_p * s + b_p * dq[1];
            let scale = m * ddq[0].abs() + m_p * g * l_p + force.abs();
            ([r0, r1], force, scale)
        }
        for system in System::ALL {
            let mut p = Plant::new(PlantConfig::ideal(system), swing_state(system), 0).unwrap();
            let gains = SwingUpGains::for_system(system);
            // Half the run under the excitation, half under the swing-up controller.
            let samples = run(&mut p, 3000, |pl, k| {
                if k < 1500 { excitation(k) } else { swingup::swingup_voltage(pl.model(), pl.motor(), &pl.feedback_state(), &gains) }
            });
            let mut worst = 0.0_f64;
            for s in &samples {
                let (r, tau, scale) = match system {
                    System::Furuta => furuta_residual(s.state.q, s.state.dq, s.ddq, s.applied_v),
                    System::Cartpole => cartpole_residual(s.state.q, s.state.dq, s.ddq, s.applied_v),
                };
                assert_close("motor force", s.forces.motor[0], tau, 1e-15, 1e-12);
                assert_eq!(s.forces.motor[1], 0.0);
                worst = worst.max(r[0].abs().max(r[1].abs()) / scale);
            }
            assert!(worst < 1e-12, "{system:?}: worst relative EOM residual {worst:e}");
        }
    }

    fn actuation_delay_applies_each_command_one_period_late() {
        for system in System::ALL {
            let mut c = PlantConfig::ideal(system);
            c.actuation_delay = true;
            let mut p = Plant::new(c, swing_state(system), 0).unwrap();
            let cmds = [1.0, -2.0, 3.5, 0.25];
            let applied: Vec<f64> = cmds.iter().map(|&v| p.step(v).applied_v).collect();
            assert_eq!(applied, vec![0.0, 1.0, -2.0, 3.5]);
            assert_eq!(p.pending_voltage_v(), 0.25);
            // Without the delay the command drives its own period; the delayed plant is the undelayed
            // one fed the shifted command sequence.
            let mut a = Plant::new(PlantConfig::ideal(system), swing_state(system), 0).unwrap();
            let mut b = Plant::new(c, swing_state(system), 0).unwrap();
            for k in 0..200 {
                let sa = a.step(if k == 0 { 0.0 } else { excitation(k - 1) });
                let sb = b.step(excitation(k));
                assert_eq!(sa.state, sb.state);
                assert_eq!(sa.applied_v, sb.applied_v);
            }
        }
    }

    fn amplifier_clamps_and_rejects_non_finite_commands() {
        for system in System::ALL {
            let mk = || Plant::new(PlantConfig::ideal(system), swing_state(system), 0).unwrap();
            let (mut a, mut b, mut n) = (mk(), mk(), mk());
            for _ in 0..50 {
                let sa = a.step(1e3);
                let sb = b.step(10.0);
                assert_eq!(sa.applied_v, 10.0);
                assert_eq!(sa.state, sb.state);
                let sn = n.step(f64::NAN);
                assert_eq!(sn.applied_v, 0.0);
                assert!(sn.command_v.is_nan());
            }
            assert!(n.state().is_finite());
        }
    }

    fn realistic_forces_balance_and_hard_stops_hold() {
        for system in System::ALL {
            let mut p = Plant::new(PlantConfig::realistic(system), State::new([0.0, PI], [0.0, 0.0]), 3).unwrap();
            let stop = p.model().active_limits().hard;
            let samples = run(&mut p, 3000, |_, _| 8.0);
            let mut contact = 0;
            let mut furthest = 0.0_f64;
            for s in &samples {
                let f = &s.forces;
                for i in 0..2 {
                    let lhs = f.motor[i] + f.friction[i] + s.external[i];
                    let rhs = f.inertial[i] + f.coriolis[i] + f.gravity[i];
                    let scale = f.motor[0].abs() + f.inertial[i].abs() + s.external[i].abs() + f.gravity[1].abs();
                    assert_close("force balance", lhs, rhs, 1e-12 * scale, 1e-10);
                }
                contact += usize::from(s.in_contact);
                furthest = furthest.max(s.state.q[0].abs());
                assert_eq!(s.in_contact, s.state.q[0].abs() > stop);
            }
            // 8 V drives the active joint into its stop within 6 s; contact holds it within a few
            // per cent of the stop.
            assert!(contact > 500, "{system:?}: {contact} samples in contact");
            assert!(furthest > stop && furthest < stop * 1.05, "{system:?}: reached {furthest} (stop {stop})");
            let last = samples.last().unwrap();
            assert!(last.state.dq[0].abs() < 1e-2 * (1.0 + stop), "{system:?}: resting on the stop");
            // The ideal plant has no stop.
            let mut ideal = Plant::new(PlantConfig::ideal(system), State::new([0.0, PI], [0.0, 0.0]), 3).unwrap();
            run(&mut ideal, 3000, |_, _| 8.0);
            assert!(ideal.state().q[0].abs() > 1.5 * stop, "{system:?}");
        }
    }

    fn stiction_holds_the_active_joint_below_breakaway() {
        for system in System::ALL {
            let c = PlantConfig::realistic(system);
            let motor = c.model.motor();
            let st = c.realism.stiction[0];
            // A voltage whose stall force is 60 % of the breakaway force.
            let force = 0.6 * st.breakaway;
            let v = force / motor.force_per_volt;
            let mut quiet = c;
            quiet.realism.motor_noise_std = 0.0;
            quiet.realism.cable_stiffness = 0.0;
            let start = State::new([0.0, PI], [0.0, 0.0]);
            let mut real = Plant::new(quiet, start, 0).unwrap();
            let samples = run(&mut real, 1500, |_, _| v);
            let mut ideal = Plant::new(PlantConfig::ideal(system), start, 0).unwrap();
            run(&mut ideal, 1500, |_, _| v);
            let crept = real.state().q[0].abs();
            let moved = ideal.state().q[0].abs();
            assert!(crept < 0.05 * moved, "{system:?}: stiction let it move {crept} (ideal {moved})");
            // The regularised stiction creeps at the speed where it balances the push:
            // F = (F_c + (F_s − F_c) e^{−(v/v_s)²}) tanh(v/v_ε) + (d + b) v, solved here by bisection.
            let damping = c.model.friction_params()[0].viscous + motor.back_emf_damping;
            let residual = |w: f64| {
                let level = st.coulomb + (st.breakaway - st.coulomb) * (-(w / st.stribeck_velocity).powi(2)).exp();
                force - level * (w / st.smoothing_velocity).tanh() - damping * w
            };
            let (mut lo, mut hi) = (0.0, force / damping);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if residual(mid) > 0.0 { lo = mid } else { hi = mid }
            }
            let mean_speed = (samples[1499].state.q[0] - samples[1000].state.q[0]) / (499.0 * T);
            assert_close(&format!("{system:?} creep speed"), mean_speed, lo, 0.0, 0.02);
            // Above breakaway it moves.
            let mut real = Plant::new(quiet, start, 0).unwrap();
            run(&mut real, 1500, |_, _| 3.0 * st.breakaway / motor.force_per_volt);
            assert!(real.state().q[0].abs() > 0.1 * moved, "{system:?}");
        }
    }

    fn cable_spring_pulls_the_qube_arm_back() {
        let mut c = PlantConfig::realistic(System::Furuta);
        c.realism.stiction = [Default::default(); 2];
        c.realism.motor_noise_std = 0.0;
        let mut p = Plant::new(c, State::new([1.0, PI], [0.0, 0.0]), 0).unwrap();
        let s = p.step(0.0);
        assert_close("cable torque", s.external[0], -c.realism.cable_stiffness * 1.0, 1e-15, 1e-12);
        run(&mut p, 200, |_, _| 0.0);
        assert!(p.state().q[0] < 1.0 && p.state().dq[0] < 0.0, "arm {:?}", p.state());
    }

    fn realistic_sensors_read_the_encoder_grid_and_feed_the_controller() {
        for system in System::ALL {
            let c = PlantConfig::realistic(system);
            let res = c.sensor.encoder_resolution;
            let mut p = Plant::new(c, swing_state(system), 5).unwrap();
            let samples = run(&mut p, 500, |_, k| excitation(k));
            for s in &samples {
                for i in 0..2 {
                    let counts = s.measured.q[i] / res[i];
                    assert!((counts - counts.round()).abs() < 1e-6, "{system:?} joint {i}: {counts} counts");
                    assert!((s.measured.q[i] - s.state.q[i]).abs() <= 0.5 * res[i] * (1.0 + 1e-9));
                }
                let m = c.model.motor();
                assert_eq!(s.measured.tau, [m.force(s.applied_v, s.measured.dq[0]), 0.0]);
            }
            let fb = p.feedback_state();
            assert_eq!(fb.q, p.reading().q);
            assert_ne!(fb.q, p.state().q);
            // The ideal plant's controller sees the truth.
            let ideal = Plant::new(PlantConfig::ideal(system), swing_state(system), 5).unwrap();
            assert_eq!(ideal.feedback_state(), *ideal.state());
        }
    }

    fn same_seed_gives_bit_identical_trajectories_and_seeds_differ() {
        for system in System::ALL {
            let go = |seed: u64| {
                let mut p = Plant::new(PlantConfig::realistic(system), swing_state(system), seed).unwrap();
                run(&mut p, 1000, |_, k| excitation(k))
            };
            let (a, b, c) = (go(9), go(9), go(10));
            assert_eq!(a, b);
            assert_ne!(a.last().unwrap().state, c.last().unwrap().state);
        }
    }

    fn realistic_swing_up_trajectories_match_the_golden_hashes() {
        // FNV-1a over the bits of the true state, acceleration, motor force and measurement of 2 s of a
        // realistic-plant swing-up. The same constants must come out natively and under
        // `wasm-pack test --node core`: any change to the plant, integrator, noise or math changes them.
        const GOLDEN: [(System, u64); 2] = [(System::Furuta, 0x3a36_eec9_6806_3241), (System::Cartpole, 0x4d1e_1788_32c4_0179)];
        for (system, want) in GOLDEN {
            let mut p = Plant::new(PlantConfig::realistic(system), State::new([0.05, PI - 0.1], [0.0, 0.0]), 42).unwrap();
            let gains = SwingUpGains::for_system(system);
            let mut h = Fnv1a::new();
            for s in run(&mut p, 1000, |pl, _| swingup::swingup_voltage(pl.model(), pl.motor(), &pl.feedback_state(), &gains)) {
                for x in s.state.q.iter().chain(&s.state.dq).chain(&s.ddq).chain(&s.forces.motor).chain(&s.measured.q)
                    .chain(&s.measured.dq).chain(&s.measured.ddq).chain(&[s.applied_v])
                {
                    h.f64(*x);
                }
            }
            assert_eq!(h.finish(), want, "{system:?}: golden hash {:#018x}", h.finish());
        }
    }
}
