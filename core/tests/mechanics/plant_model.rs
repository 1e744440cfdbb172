//! The analytic models of both plants through the Lagrangian-model layer: mass matrix properties,
//! derivatives against finite differences, forward/inverse dynamics, friction (paper eq. 4), motor
//! models (DESIGN §4) and the serde parameter files.
use lab_core::linalg;
use lab_core::model::{forward_dynamics, inverse_dynamics, LagrangianModel, StateTerms};
use lab_core::rng::Rng;
use lab_core::sim::{PlantConfig, PlantMode};
use lab_core::systems::{AnalyticModel, CartpoleParams, FrictionParams, FurutaParams, System};
use lab_testkit::{assert_close, central_difference};

/// Both default models, plus variants with Coulomb + Stribeck friction on every joint.
fn models() -> Vec<AnalyticModel> {
    let mut out = Vec::new();
    for system in System::ALL {
        let m = AnalyticModel::default_for(system);
        out.push(m);
        let mut f = m;
        let [a, p] = m.friction_params();
        let scale = if system == System::Furuta { 1e-3 } else { 0.5 };
        f.set_friction_params([
            FrictionParams { coulomb: scale, stribeck: 0.5 * scale, stribeck_nu: 0.04, ..a },
            FrictionParams { coulomb: 0.02 * scale, stribeck: 0.01 * scale, stribeck_nu: 0.2, ..p },
        ]);
        out.push(f);
    }
    out
}

fn random_state(rng: &mut Rng, system: System) -> ([f64; 2], [f64; 2]) {
    let x = if system == System::Furuta { rng.uniform_range(-2.3, 2.3) } else { rng.uniform_range(-0.407, 0.407) };
    let q = [x, rng.uniform_range(-4.0, 4.0)];
    let dq = [rng.uniform_range(-8.0, 8.0), rng.uniform_range(-15.0, 15.0)];
    (q, dq)
}

lab_testkit::lab_test! {
    fn mass_matrix_is_symmetric_positive_definite_over_the_whole_state_range() {
        for model in models() {
            let x_range = model.active_limits().hard;
            for i in 0..=720 {
                let alpha = -core::f64::consts::PI + i as f64 * core::f64::consts::TAU / 720.0;
                for x in [-x_range, 0.0, 0.3 * x_range, x_range] {
                    let h = model.mass_matrix(&[x, alpha]);
                    assert_eq!(linalg::asymmetry(&h), 0.0, "{:?} H not symmetric at α = {alpha}", model.system());
                    let lam = linalg::min_eigenvalue_symmetric(&h);
                    // Closed form for the 2×2 case as an independent check of the eigenvalue routine.
                    let tr = h[0][0] + h[1][1];
                    let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
                    let lam_cf = 0.5 * tr - (0.25 * tr * tr - det).sqrt();
                    assert_close("λ_min", lam, lam_cf, 1e-12 * tr, 1e-6);
                    assert!(lam > 0.0 && det > 0.0, "{:?} H not positive definite at α = {alpha}: λ_min {lam}", model.system());
                }
            }
        }
    }

    fn mass_matrix_derivatives_match_central_differences() {
        let mut rng = Rng::seed_from_u64(11);
        for model in models() {
            for _ in 0..200 {
                let (q, _) = random_state(&mut rng, model.system());
                let t = model.config_terms(&q);
                for k in 0..2 {
                    for i in 0..2 {
                        for j in 0..2 {
                            let fd = central_difference(
                                |x| {
                                    let mut qq = q;
                                    qq[k] = x;
                                    model.mass_matrix(&qq)[i][j]
                                },
                                q[k],
                                1e-5,
                            );
                            let scale = t.mass[0][0].abs() + t.mass[1][1].abs();
                            assert_close(&format!("∂H[{i}][{j}]/∂q{k}"), t.mass_dq[k][i][j], fd, 1e-9 * scale, 1e-6);
                        }
                    }
                }
            }
        }
    }

    fn potential_gradient_matches_central_differences() {
        let mut rng = Rng::seed_from_u64(12);
        for model in models() {
            let e_star = model.upright_energy_j();
            for _ in 0..200 {
                let (q, _) = random_state(&mut rng, model.system());
                let t = model.config_terms(&q);
                for k in 0..2 {
                    let fd = central_difference(
                        |x| {
                            let mut qq = q;
                            qq[k] = x;
                            model.potential_energy(&qq)
                        },
                        q[k],
                        1e-5,
                    );
                    assert_close(&format!("∂V/∂q{k}"), t.gravity[k], fd, 1e-9 * e_star, 1e-6);
                }
            }
            // V = 0 hanging, E* upright (DESIGN §3).
            assert!(model.potential_energy(&[0.0, core::f64::consts::PI]).abs() < 1e-15 * e_star);
            assert_close("V(upright)", model.potential_energy(&[0.0, 0.0]), e_star, 0.0, 1e-15);
        }
    }

    fn forward_of_inverse_dynamics_is_the_identity() {
        let mut rng = Rng::seed_from_u64(13);
        for model in models() {
            for _ in 0..500 {
                let (q, dq) = random_state(&mut rng, model.system());
                let ddq = [rng.uniform_range(-50.0, 50.0), rng.uniform_range(-200.0, 200.0)];
                let tau = inverse_dynamics(&model, &q, &dq, &ddq);
                let back = forward_dynamics(&model, &q, &dq, &tau).unwrap();
                for i in 0..2 {
                    assert_close(&format!("q̈{i}"), back[i], ddq[i], 1e-9, 1e-9);
                }
                let tau2 = inverse_dynamics(&model, &q, &dq, &back);
                for i in 0..2 {
                    let scale = tau[0].abs() + tau[1].abs();
                    assert_close(&format!("τ{i}"), tau2[i], tau[i], 1e-12 * scale, 1e-10);
                }
            }
        }
    }

    fn friction_follows_paper_eq4_and_dissipates() {
        let f = FrictionParams { viscous: 0.3, coulomb: 0.2, stribeck: 0.1, stribeck_nu: 0.04 };
        for v in [-3.0_f64, -0.2, -1e-6, 1e-6, 0.05, 0.2, 2.5] {
            let want = -(0.2 + 0.1 * (-v * v / 0.04).exp()) * v.signum() - 0.3 * v;
            assert_close("τ_f", f.force(v), want, 1e-15, 1e-13);
            assert!(f.force(v) * v < 0.0, "friction must dissipate");
            assert_eq!(f.force(-v), -f.force(v), "friction must be odd");
        }
        assert_eq!(f.force(0.0), 0.0);
        // Breakaway level τ_Cv + τ_Cs just off zero, Coulomb level at speed.
        assert_close("breakaway", -f.force(1e-12), 0.3, 1e-11, 0.0);
        assert_close("coulomb", -f.force(50.0) - 0.3 * 50.0, 0.2, 1e-12, 0.0);
        assert_eq!(FrictionParams::viscous(2.0).force(1.5), -3.0);
        // The models use it per joint: q̇ᵀ τ_f ≤ 0 everywhere.
        let mut rng = Rng::seed_from_u64(14);
        for model in models() {
            for _ in 0..200 {
                let (q, dq) = random_state(&mut rng, model.system());
                let tf = model.friction(&q, &dq);
                assert!(linalg::dot(&dq, &tf) <= 0.0);
                let fp = model.friction_params();
                assert_eq!(tf, [fp[0].force(dq[0]), fp[1].force(dq[1])]);
            }
        }
    }

    fn default_parameters_are_design_section_4() {
        let f = FurutaParams::default();
        let want = [
            (f.motor_resistance_ohm, 8.4), (f.motor_torque_constant, 0.042), (f.motor_back_emf_constant, 0.042),
            (f.arm_mass_kg, 0.095), (f.arm_length_m, 0.085), (f.arm_inertia_kg_m2, 0.095 * 0.085 * 0.085 / 12.0),
            (f.pendulum_mass_kg, 0.024), (f.pendulum_length_m, 0.129), (f.pendulum_inertia_kg_m2, 0.024 * 0.129 * 0.129 / 12.0),
            (f.arm_friction.viscous, 2.7e-4), (f.pendulum_friction.viscous, 5e-5), (f.g_m_s2, 9.81),
            (f.arm_soft_limit_rad, 1.5), (f.arm_hard_stop_rad, 2.3), (f.voltage_limit_v, 10.0),
        ];
        for (i, (got, want)) in want.iter().enumerate() {
            assert_eq!(got, want, "Furuta parameter #{i}");
        }
        let c = CartpoleParams::default();
        let want = [
            (c.cart_mass_kg, 0.57), (c.pendulum_mass_kg, 0.230), (c.pendulum_com_m, 0.3302),
            (c.pendulum_inertia_kg_m2, 0.230 * 0.6413 * 0.6413 / 12.0), (c.cart_friction.viscous, 4.3),
            (c.pendulum_friction.viscous, 0.0024), (c.motor_resistance_ohm, 2.6), (c.motor_torque_constant, 0.00767),
            (c.motor_back_emf_constant, 0.00767), (c.gear_ratio, 3.71), (c.pinion_radius_m, 6.35e-3),
            (c.gearbox_efficiency, 1.0), (c.motor_efficiency, 1.0), (c.rotor_inertia_kg_m2, 3.9e-7),
            (c.track_half_length_m, 0.407),
        ];
        for (i, (got, want)) in want.iter().enumerate() {
            assert_eq!(got, want, "Cartpole parameter #{i}");
        }
        // Viscous-only friction by default.
        for m in [AnalyticModel::default_for(System::Furuta), AnalyticModel::default_for(System::Cartpole)] {
            for fp in m.friction_params() {
                assert_eq!((fp.coulomb, fp.stribeck), (0.0, 0.0));
            }
        }
    }

    fn motor_models_follow_design_formulas_with_back_emf() {
        let mut rng = Rng::seed_from_u64(15);
        let fp = FurutaParams::default();
        let cp = CartpoleParams::default();
        let fm = AnalyticModel::default_for(System::Furuta).motor();
        let cm = AnalyticModel::default_for(System::Cartpole).motor();
        for _ in 0..200 {
            let v = rng.uniform_range(-10.0, 10.0);
            let w = rng.uniform_range(-30.0, 30.0);
            // τ = k_t (V − k_m θ̇) / R_m
            let tau = 0.042 * (v - 0.042 * w) / 8.4;
            assert_close("QUBE τ", fm.force(v, w), tau, 1e-15, 1e-12);
            assert_close("QUBE τ (params)", fp.motor_torque_nm(v, w), tau, 1e-15, 1e-12);
            assert_close("QUBE V", fm.voltage_for_force(tau, w), v, 1e-12, 1e-12);
            // F = η_g K_g η_m K_t (η_m V − K_g K_m ẋ / r_mp) / (R_m r_mp)
            let xd = w / 20.0;
            let force = 3.71 * 0.00767 * (v - 3.71 * 0.00767 * xd / 6.35e-3) / (2.6 * 6.35e-3);
            assert_close("IP02 F", cm.force(v, xd), force, 1e-13, 1e-12);
            assert_close("IP02 F (params)", cp.motor_force_n(v, xd), force, 1e-13, 1e-12);
            assert_close("IP02 V", cp.voltage_for_force_v(force, xd), v, 1e-12, 1e-12);
        }
        // Efficiencies enter as in the formula.
        let eff = CartpoleParams { gearbox_efficiency: 0.9, motor_efficiency: 0.69, ..cp };
        let (v, xd) = (3.0, 0.4);
        let want = 0.9 * 3.71 * 0.69 * 0.00767 * (0.69 * v - 3.71 * 0.00767 * xd / 6.35e-3) / (2.6 * 6.35e-3);
        assert_close("IP02 F with η", eff.motor_force_n(v, xd), want, 1e-13, 1e-12);
        // Equivalent cart mass adds η_g K_g² J_m / r_mp².
        assert_close("M_eq", cp.equivalent_cart_mass_kg(), 0.57 + 3.71 * 3.71 * 3.9e-7 / (6.35e-3 * 6.35e-3), 1e-15, 1e-14);
        // Voltage clamp: ±limit, NaN and ∞ give 0 V.
        assert_eq!(fm.clamp_voltage(25.0), 10.0);
        assert_eq!(fm.clamp_voltage(-25.0), -10.0);
        assert_eq!(fm.clamp_voltage(3.5), 3.5);
        assert_eq!(fm.clamp_voltage(f64::NAN), 0.0);
        assert_eq!(fm.clamp_voltage(f64::INFINITY), 0.0);
        assert_eq!(fm.applied_force(25.0, 0.0), fm.force(10.0, 0.0));
    }

    fn generic_model_dispatch_matches_the_concrete_models() {
        let mut rng = Rng::seed_from_u64(16);
        let f = lab_core::systems::FurutaModel::default();
        let c = lab_core::systems::CartpoleModel::default();
        for _ in 0..50 {
            let (q, dq) = random_state(&mut rng, System::Furuta);
            let a = StateTerms::evaluate(&AnalyticModel::Furuta(f), &q, &dq);
            let b = StateTerms::evaluate(&f, &q, &dq);
            assert_eq!(a, b);
            let a = StateTerms::evaluate(&AnalyticModel::Cartpole(c), &q, &dq);
            let b = StateTerms::evaluate(&c, &q, &dq);
            assert_eq!(a, b);
        }
    }

    fn partial_parameter_json_keeps_defaults_and_unknown_fields_are_errors() {
        // Plain serde: missing fields take the defaults.
        let p: FurutaParams = serde_json::from_str(r#"{"pendulum_mass_kg": 0.03}"#).unwrap();
        assert_eq!(p, FurutaParams { pendulum_mass_kg: 0.03, ..FurutaParams::default() });
        let e = serde_json::from_str::<FurutaParams>(r#"{"pendulum_mas_kg": 0.03}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `pendulum_mas_kg`"), "{e}");
        // Patch loading: a nested partial object keeps its siblings (the viscous default survives).
        let base = PlantConfig::ideal(System::Furuta);
        let cfg = PlantConfig::from_json_patch(
            &base,
            r#"{"model": {"params": {"arm_friction": {"coulomb": 0.001}}}, "realism": {"stiction": [{"breakaway": 0.003}, {}]}}"#,
        )
        .unwrap();
        let fr = cfg.model.friction_params()[0];
        assert_eq!((fr.viscous, fr.coulomb), (2.7e-4, 0.001));
        assert_eq!(cfg.realism.stiction[0].breakaway, 0.003);
        assert_eq!(cfg.realism.stiction[0].coulomb, base.realism.stiction[0].coulomb);
        // Errors name the field's path.
        let e = PlantConfig::from_json_patch(&base, r#"{"model": {"params": {"arm_mas_kg": 1}}}"#).unwrap_err();
        assert_eq!(e.field, "model.params.arm_mas_kg");
        assert!(e.to_string().contains("unknown field"), "{e}");
        let e = PlantConfig::from_json_patch(&base, r#"{"sensor": {"velocity_cutoff_rad_s": "fast"}}"#).unwrap_err();
        assert_eq!(e.field, "sensor.velocity_cutoff_rad_s");
        let e = PlantConfig::from_json_patch(&base, r#"{"model": {"params": {"pendulum_mass_kg": -1}}}"#).unwrap_err();
        assert_eq!(e.field, "model.params.pendulum_mass_kg");
        let e = PlantConfig::from_json_patch(&base, r#"{"sensor": {"encoder_resolution": [1e-3]}}"#).unwrap_err();
        assert_eq!(e.field, "sensor.encoder_resolution");
        let e = PlantConfig::from_json_patch(&base, "{\"mode\": \"ideal\",\n \"substeps\": }").unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        // Another system or mode in the file rebases onto that preset.
        let cfg = PlantConfig::from_json_patch(&base, r#"{"model": {"system": "cartpole"}, "mode": "realistic"}"#).unwrap();
        assert_eq!(cfg, PlantConfig::realistic(System::Cartpole));
        // What `params --json` prints loads back bit for bit.
        for system in System::ALL {
            for mode in [PlantMode::Ideal, PlantMode::Realistic] {
                let c = PlantConfig::new(system, mode);
                assert_eq!(PlantConfig::from_json_patch(&base, &c.to_json_pretty()).unwrap(), c);
            }
        }
    }
}
