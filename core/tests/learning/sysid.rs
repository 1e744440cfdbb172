//! System identification (the paper's baseline): the rigid-body structure against the analytic
//! plants, the regressor's linearity and rank, exact recovery on the ideal plant, a sensible and
//! honestly reported fit on realistic sensor data, degenerate data flagged, analytic `∂H/∂q` against
//! finite differences, and the model file.
use core::f64::consts::PI;
use lab_core::control::swingup::{self, SwingUpGains};
use lab_core::dataset::{columns, Dataset, ExtraColumn, Sample};
use lab_core::model::{inverse_dynamics, LagrangianModel, State, StateTerms};
use lab_core::rng::Rng;
use lab_core::sim::plant::Columns;
use lab_core::sim::{Plant, PlantConfig, PlantSample};
use lab_core::sysid::file::{self, data_hash, DataInfo, SysidFile};
use lab_core::sysid::fit::{self, Derivatives, FitOptions, Severity};
use lab_core::sysid::regressor::regressor_rows;
use lab_core::sysid::rigid::{link_mass_matrix, LinkParams};
use lab_core::sysid::svd::{svd, DMatrix};
use lab_core::sysid::{BaseParameters, Layout, StandardParams, Structure, SysidModel};
use lab_core::systems::{AnalyticModel, FrictionParams, System};
use lab_testkit::{assert_close, central_difference};

/// Record `seconds` of the energy swing-up on a simulated rig, as `lab-native simulate` writes it.
fn record(config: PlantConfig, seconds: f64, seed: u64, which: Columns) -> Dataset<2> {
    let system = config.system();
    let mut plant = Plant::new(config, State::new([0.0, PI - 0.05], [0.0, 0.0]), seed).unwrap();
    let gains = SwingUpGains::for_system(system);
    let names = PlantSample::extra_column_names(which);
    let mut data = Dataset::<2> {
        extras: names.iter().map(|n| ExtraColumn { name: n.clone(), values: Vec::new() }).collect(),
        ..Dataset::default()
    };
    for _ in 0..=(seconds * 500.0) as usize {
        let v = swingup::swingup_voltage(plant.model(), plant.motor(), &plant.feedback_state(), &gains);
        let (row, extras) = plant.step(v).to_dataset(which);
        data.samples.push(row);
        for (c, x) in data.extras.iter_mut().zip(extras) {
            c.values.push(x);
        }
    }
    data
}

fn random_params(rng: &mut Rng, layout: Layout) -> Vec<f64> {
    (0..layout.len()).map(|_| rng.uniform_range(-1.0, 1.0) * 1e-3).collect()
}

fn random_state(rng: &mut Rng) -> ([f64; 2], [f64; 2], [f64; 2]) {
    (
        [rng.uniform_range(-2.0, 2.0), rng.uniform_range(-4.0, 4.0)],
        [rng.uniform_range(-8.0, 8.0), rng.uniform_range(-15.0, 15.0)],
        [rng.uniform_range(-200.0, 200.0), rng.uniform_range(-200.0, 200.0)],
    )
}

const LAYOUTS: [Layout; 2] = [Layout { coulomb: false }, Layout { coulomb: true }];

/// The analytic model with a Coulomb term on both joints (to exercise the Coulomb columns).
fn with_coulomb(model: AnalyticModel) -> AnalyticModel {
    let mut m = model;
    let [a, p] = m.friction_params();
    let s = if m.system() == System::Furuta { 1e-3 } else { 0.5 };
    m.set_friction_params([FrictionParams { coulomb: s, ..a }, FrictionParams { coulomb: 0.01 * s, ..p }]);
    m
}

fn recommended() -> FitOptions {
    FitOptions {
        derivatives: Derivatives::ZeroPhase { cutoff_rad_s: 200.0 },
        parallel_filter_rad_s: 50.0,
        ..FitOptions::default()
    }
}

lab_testkit::lab_test! {
    fn link_mass_matrix_derivatives_match_finite_differences() {
        let mut rng = Rng::seed_from_u64(1);
        for system in System::ALL {
            let structure = Structure::default_for(system);
            for _ in 0..50 {
                let p: Vec<f64> = (0..10).map(|_| rng.uniform_range(-1.0, 1.0)).collect();
                let link = LinkParams::from_vector(&p);
                let (q, _, _) = random_state(&mut rng);
                for l in 0..2 {
                    let (_, dh) = link_mass_matrix(&structure.kinematics(&q)[l], &link);
                    for k in 0..2 {
                        for i in 0..2 {
                            for j in 0..2 {
                                let fd = central_difference(
                                    |x| {
                                        let mut qq = q;
                                        qq[k] = x;
                                        link_mass_matrix(&structure.kinematics(&qq)[l], &link).0[i][j]
                                    },
                                    q[k],
                                    1e-6,
                                );
                                assert_close("∂H_link/∂q", dh[k][i][j], fd, 1e-9, 1e-7);
                            }
                        }
                    }
                }
            }
        }
    }

    fn fitted_model_mass_and_potential_derivatives_match_finite_differences() {
        let mut rng = Rng::seed_from_u64(2);
        for system in System::ALL {
            for layout in LAYOUTS {
                let structure = Structure::default_for(system);
                let model = SysidModel::from_vector(structure, layout, &random_params(&mut rng, layout)).unwrap();
                for _ in 0..40 {
                    let (q, _, _) = random_state(&mut rng);
                    let t = model.config_terms(&q);
                    for k in 0..2 {
                        let at = |x: f64| {
                            let mut qq = q;
                            qq[k] = x;
                            model.config_terms(&qq)
                        };
                        for i in 0..2 {
                            for j in 0..2 {
                                let fd = central_difference(|x| at(x).mass[i][j], q[k], 1e-6);
                                assert_close("∂H/∂q", t.mass_dq[k][i][j], fd, 1e-12, 1e-7);
                            }
                        }
                        let fd = central_difference(|x| at(x).potential, q[k], 1e-6);
                        assert_close("∂V/∂q", t.gravity[k], fd, 1e-12, 1e-7);
                    }
                    assert!(t.mass[0][1] == t.mass[1][0], "H symmetric");
                }
            }
        }
    }

    fn true_base_parameters_reproduce_the_analytic_models() {
        // The structure, independently of any fit: the representative standard parameters of the
        // plant's true base parameters give the manufacturer's H, ∂H/∂q, V, ∂V/∂q and friction.
        let mut rng = Rng::seed_from_u64(3);
        for system in System::ALL {
            for layout in LAYOUTS {
                let truth = with_coulomb(AnalyticModel::default_for(system));
                let structure = Structure::from_analytic(&truth);
                let base = BaseParameters::new(&structure, layout);
                let pi = base.representative(&base.true_values(&truth, layout));
                let model = SysidModel::from_vector(structure, layout, &pi).unwrap();
                for _ in 0..100 {
                    let (q, dq, ddq) = random_state(&mut rng);
                    let a = truth.config_terms(&q);
                    let b = model.config_terms(&q);
                    for i in 0..2 {
                        for j in 0..2 {
                            assert_close("H", b.mass[i][j], a.mass[i][j], 1e-15, 1e-12);
                            for k in 0..2 {
                                assert_close("∂H/∂q", b.mass_dq[k][i][j], a.mass_dq[k][i][j], 1e-15, 1e-12);
                            }
                        }
                        assert_close("∂V/∂q", b.gravity[i], a.gravity[i], 1e-15, 1e-12);
                    }
                    assert_close("V", b.potential, a.potential, 1e-15, 1e-12);
                    if layout.coulomb {
                        let (fa, fb) = (truth.friction(&q, &dq), model.friction(&q, &dq));
                        for i in 0..2 {
                            assert_close("τ_f", fb[i], fa[i], 1e-15, 1e-12);
                        }
                        let (ia, ib) = (inverse_dynamics(&truth, &q, &dq, &ddq), inverse_dynamics(&model, &q, &dq, &ddq));
                        for i in 0..2 {
                            assert_close("τ_M", ib[i], ia[i], 1e-12, 1e-11);
                        }
                    }
                }
                // K E = 1: the representative has exactly these base parameters.
                let beta = base.true_values(&truth, layout);
                let back = base.from_standard(&pi);
                for (x, y) in back.iter().zip(&beta) {
                    assert_close("K E β = β", *x, *y, 1e-18, 1e-14);
                }
            }
        }
    }

    fn regressor_is_linear_in_the_parameters_and_its_rank_is_the_number_of_base_parameters() {
        let mut rng = Rng::seed_from_u64(4);
        for system in System::ALL {
            for layout in LAYOUTS {
                let structure = Structure::default_for(system);
                let p = layout.len();
                let base = BaseParameters::new(&structure, layout);
                let pi = random_params(&mut rng, layout);
                let model = SysidModel::from_vector(structure, layout, &pi).unwrap();
                let mut rows = vec![0.0; 2 * p];
                let mut stacked = Vec::new();
                // I − E K: its columns span the structural null space.
                let ek = base.e.mul(&base.k);
                for _ in 0..60 {
                    let (q, dq, ddq) = random_state(&mut rng);
                    regressor_rows(&structure, layout, &q, &dq, &ddq, &mut rows);
                    let tau = inverse_dynamics(&model, &q, &dq, &ddq);
                    for j in 0..2 {
                        let r = &rows[j * p..(j + 1) * p];
                        let y_pi: f64 = r.iter().zip(&pi).map(|(a, b)| a * b).sum();
                        assert_close("Y π = τ_M(π)", y_pi, tau[j], 1e-12, 1e-10);
                        // Y (I − E K) = 0: the base parameters say everything the dynamics depend on.
                        for c in 0..p {
                            let v: f64 = (0..p).map(|k| r[k] * ((if k == c { 1.0 } else { 0.0 }) - ek.get(k, c))).sum();
                            assert!(v.abs() < 1e-9 * (1.0 + r.iter().map(|x| x.abs()).fold(0.0, f64::max)), "Y(I−EK) ≠ 0");
                        }
                        stacked.push(r.to_vec());
                    }
                }
                // On rich random samples the full regressor has rank b, the base regressor full rank.
                let a = DMatrix::from_rows(&stacked);
                let scale = |m: &DMatrix| {
                    let mut s = m.clone();
                    for c in 0..m.cols {
                        let n = m.column(c).iter().map(|x| x * x).sum::<f64>().sqrt();
                        for r in 0..m.rows {
                            *s.at(r, c) = if n > 0.0 { m.get(r, c) / n } else { 0.0 };
                        }
                    }
                    s
                };
                assert_eq!(svd(&scale(&a)).rank(1e-10), base.len(), "{system:?} coulomb={}", layout.coulomb);
                assert_eq!(svd(&scale(&a.mul(&base.e))).rank(1e-10), base.len());
            }
        }
    }

    fn ideal_plant_data_recover_the_analytic_model_exactly() {
        let mut rng = Rng::seed_from_u64(6);
        for system in System::ALL {
            for layout in LAYOUTS {
                let mut config = PlantConfig::ideal(system);
                config.model = if layout.coulomb { with_coulomb(config.model) } else { config.model };
                let truth = config.model;
                let data = record(config, 20.0, 0, Columns::Truth);
                let options = FitOptions { coulomb: layout.coulomb, ..FitOptions::default() };
                let f = fit::fit(&Structure::from_analytic(&truth), &data, &options, Some(&truth)).unwrap();
                let r = &f.report;
                assert_eq!(r.base.rank, r.structural_rank, "{system:?}: base rank");
                assert_eq!(r.full.rank, r.structural_rank, "{system:?}: the full regressor has exactly rank b");
                assert!(r.full.rank < r.full.columns && r.full.condition_number.is_none());
                assert!(r.base.condition_number.unwrap() < 100.0, "{:?}", r.base.condition_number);
                assert_eq!(r.warnings().count(), 0, "{:?}", r.flags);
                assert!(r.has_flag("standard_parameters_not_identifiable"));
                for b in &r.base_parameters {
                    let t = b.true_value.unwrap();
                    // Base parameters exactly, up to rounding: relative 1e-9, or 1e-13 of the
                    // parameter scale for the ones that are zero.
                    let tol = if t == 0.0 { 1e-13 } else { 1e-9 * t.abs() };
                    assert!((b.value - t).abs() <= tol, "{system:?} {}: {} vs {t}", b.name, b.value);
                }
                for j in 0..2 {
                    assert!(r.nmse_inverse[j].unwrap() < 1e-18, "nMSE {:?}", r.nmse_inverse);
                }
                // And the model: H, g and friction as the analytic model's, anywhere.
                for _ in 0..100 {
                    let (q, dq, _) = random_state(&mut rng);
                    let a = truth.config_terms(&q);
                    let b = f.model.config_terms(&q);
                    for i in 0..2 {
                        for j in 0..2 {
                            assert_close("H", b.mass[i][j], a.mass[i][j], 1e-15, 1e-9);
                        }
                        assert_close("g", b.gravity[i], a.gravity[i], 1e-13, 1e-9);
                        let (fa, fb) = (truth.friction(&q, &dq), f.model.friction(&q, &dq));
                        assert_close("τ_f", fb[i], fa[i], 1e-13, 1e-9);
                    }
                }
                assert_close("E*", f.model.upright_energy_j(), truth.upright_energy_j(), 0.0, 1e-9);
            }
        }
    }

    fn realistic_sensor_data_give_a_sensible_fit_with_reported_rank_and_condition() {
        for system in System::ALL {
            let config = PlantConfig::realistic(system);
            let truth = config.model;
            let structure = Structure::from_analytic(&truth);
            let data = record(config, 40.0, 1, Columns::Sensor);
            let f = fit::fit(&structure, &data, &recommended(), Some(&truth)).unwrap();
            let r = &f.report;
            assert_eq!(r.base.rank, r.structural_rank);
            let cond = r.base.condition_number.unwrap();
            assert!(cond > 1.0 && cond < fit::ILL_CONDITIONED, "condition number {cond}");
            assert_eq!(r.base.singular_values.len(), r.structural_rank);
            assert!(r.min_mass_eigenvalue_grid > 0.0 && f.model.params.potential_mass_kg > 0.0);
            // The pendulum's inertia, coupling and potential within 25 % of the truth; the arm's or
            // cart's inertia within 25 % (friction absorbs stiction, so it is not pinned).
            let names = match system {
                System::Furuta => ["J_arm", "k_cos", "J_pend", "m_V"],
                System::Cartpole => ["M", "k_cos", "J_pend", "m_V"],
            };
            for b in r.base_parameters.iter().filter(|b| names.contains(&b.name.as_str())) {
                let t = b.true_value.unwrap();
                assert!((b.value - t).abs() < 0.25 * t, "{system:?} {}: {} vs {t}", b.name, b.value);
            }
            assert!(r.nmse_inverse[0].unwrap() < 0.1, "{:?}", r.nmse_inverse);
        }
    }

    fn every_implausible_fit_is_flagged() {
        // Whatever the data, the flags say what the numbers show: the causal online pipeline's lagged
        // accelerations are the realistic case where the fit goes wrong.
        for system in System::ALL {
            let config = PlantConfig::realistic(system);
            let truth = config.model;
            let data = record(config, 40.0, 1, Columns::Sensor);
            for options in [FitOptions::default(), recommended()] {
                let f = fit::fit(&Structure::from_analytic(&truth), &data, &options, Some(&truth)).unwrap();
                let r = &f.report;
                let p = &f.model.params;
                assert_eq!(r.has_flag("potential_amplitude_not_positive"), !(p.potential_mass_kg > 0.0));
                assert_eq!(
                    r.has_flag("mass_matrix_not_positive_definite"),
                    !(r.min_mass_eigenvalue_data > 0.0 && r.min_mass_eigenvalue_grid > 0.0)
                );
                assert_eq!(r.has_flag("negative_friction"), p.viscous.iter().chain(&p.coulomb).any(|d| *d < 0.0));
                let by_name = |n: &str| r.base_parameters.iter().find(|b| b.name == n).unwrap().value;
                let diag = if system == System::Furuta { "J_arm" } else { "M" };
                assert_eq!(r.has_flag("negative_mass_or_inertia"), !(by_name(diag) > 0.0 && by_name("J_pend") > 0.0));
                if !(r.min_mass_eigenvalue_data > 0.0) {
                    // H not positive definite on the data: H's eigenvalues were checked, sample by sample.
                    let worst = data.samples.iter().map(|s| fit::min_eigenvalue_2x2(&f.model.mass_matrix(&s.q))).fold(f64::INFINITY, f64::min);
                    assert_close("min eig", r.min_mass_eigenvalue_data, worst, 0.0, 1e-12);
                }
            }
        }
        // The online-filtered Furuta data (what `simulate --plant realistic --sensor` writes) give an
        // unphysical fit, and it is reported, not silently returned.
        let config = PlantConfig::realistic(System::Furuta);
        let data = record(config, 40.0, 1, Columns::Sensor);
        let f = fit::fit(&Structure::from_analytic(&config.model), &data, &FitOptions::default(), None).unwrap();
        assert!(f.report.warnings().count() > 0, "{:?}", f.report.flags);
    }

    fn data_that_never_move_are_reported_not_fit() {
        for system in System::ALL {
            let mut plant = Plant::new(PlantConfig::ideal(system), State::new([0.0, PI], [0.0, 0.0]), 0).unwrap();
            let mut data = Dataset::<2>::default();
            for _ in 0..500 {
                data.samples.push(plant.step(0.0).to_dataset(Columns::Truth).0);
            }
            let f = fit::fit(&Structure::default_for(system), &data, &FitOptions::default(), None).unwrap();
            let r = &f.report;
            assert_eq!(r.base.rank, 0, "{:?}", r.base.singular_values);
            assert!(r.has_flag("no_excitation"), "{:?}", r.flags);
            assert!(r.has_flag("potential_amplitude_not_positive") || r.has_flag("mass_matrix_not_positive_definite"));
        }
    }

    fn a_clamped_active_joint_is_reported_rank_deficient_naming_what_was_not_excited() {
        // The arm (cart) held still while the pendulum swings: samples of the analytic model with
        // q_a ≡ 0; the active joint's recorded force is the one holding it.
        for system in System::ALL {
            let truth = AnalyticModel::default_for(system);
            let mut s = State::new([0.0, PI / 2.0], [0.0, 0.0]);
            let mut data = Dataset::<2>::default();
            let h = 0.002;
            let accel = |s: &State<2>| {
                let t = truth.config_terms(&s.q);
                let st = StateTerms::from_config(t, &s.dq, truth.friction(&s.q, &s.dq));
                // Pendulum row with q̈_a = 0: H₂₂ α̈ = −c₂ − g₂ + τ_f,2.
                (-st.coriolis[1] - t.gravity[1] + st.friction[1]) / t.mass[1][1]
            };
            for k in 0..3000 {
                let a = accel(&s);
                let ddq = [0.0, a];
                let tau = inverse_dynamics(&truth, &s.q, &s.dq, &ddq);
                data.samples.push(Sample { t: k as f64 * h, q: s.q, dq: s.dq, ddq, tau: [tau[0], 0.0] });
                // RK4 on the pendulum alone.
                let f = |q1: f64, w: f64| accel(&State::new([0.0, q1], [0.0, w]));
                let (q1, w) = (s.q[1], s.dq[1]);
                let k1 = (w, f(q1, w));
                let k2 = (w + 0.5 * h * k1.1, f(q1 + 0.5 * h * k1.0, w + 0.5 * h * k1.1));
                let k3 = (w + 0.5 * h * k2.1, f(q1 + 0.5 * h * k2.0, w + 0.5 * h * k2.1));
                let k4 = (w + h * k3.1, f(q1 + h * k3.0, w + h * k3.1));
                s.q[1] += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                s.dq[1] += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            }
            let f = fit::fit(&Structure::from_analytic(&truth), &data, &FitOptions::default(), Some(&truth)).unwrap();
            let r = &f.report;
            let not_excited: &[&str] = match system {
                System::Furuta => &["J_arm", "J_sin2", "J_sincos", "D_arm"],
                System::Cartpole => &["M", "D_cart"],
            };
            // One more direction is lost: with the active joint clamped the passive joint's equation
            // is homogeneous, `J_pend α̈ − m_V g l sin α + D_pend α̇ = 0`, so only the ratios of
            // (J_pend, m_V, D_pend) are identified, not their scale.
            assert_eq!(r.base.rank, r.structural_rank - not_excited.len() - 1, "{system:?}");
            let flag = r.flags.iter().find(|f| f.code == "rank_deficient").expect("rank_deficient flag");
            assert_eq!(flag.severity, Severity::Warning);
            for n in not_excited.iter().chain(&["J_pend", "m_V"]) {
                assert!(flag.message.contains(n), "{} does not name {n}", flag.message);
            }
            for n in not_excited {
                let b = r.base_parameters.iter().find(|b| b.name == *n).unwrap();
                assert_eq!(b.value, 0.0, "{n}: not excited, so not fitted");
            }
            // The coupling (from the clamp's force) is still identified exactly; the pendulum's
            // scale is not — the minimum-norm solution drops the true direction, leaving the
            // pendulum without mass: the paper's "too low mass for the pendulum" in its purest form.
            let value = |n: &str| r.base_parameters.iter().find(|b| b.name == n).unwrap().clone();
            let k = value("k_cos");
            assert!((k.value - k.true_value.unwrap()).abs() <= 1e-8 * k.true_value.unwrap(), "k_cos {k:?}");
            for n in ["J_pend", "m_V", "D_pend"] {
                let b = value(n);
                assert!(b.value.abs() < 1e-6 * b.true_value.unwrap(), "{n}: {b:?}");
            }
            assert!(r.has_flag("negative_mass_or_inertia") && r.has_flag("mass_matrix_not_positive_definite"));
        }
    }

    fn options_and_inputs_are_checked_naming_the_field() {
        let data = record(PlantConfig::ideal(System::Furuta), 1.0, 0, Columns::Truth);
        let s = Structure::default_for(System::Furuta);
        let bad = |o: FitOptions| fit::fit(&s, &data, &o, None).unwrap_err().field;
        assert_eq!(bad(FitOptions { rcond: 0.0, ..FitOptions::default() }), "options.rcond");
        assert_eq!(bad(FitOptions { joint_weights: [1.0, -1.0], ..FitOptions::default() }), "options.joint_weights[1]");
        assert_eq!(bad(FitOptions { parallel_filter_rad_s: f64::NAN, ..FitOptions::default() }), "options.parallel_filter_rad_s");
        assert_eq!(
            bad(FitOptions { derivatives: Derivatives::ZeroPhase { cutoff_rad_s: -1.0 }, ..FitOptions::default() }),
            "options.derivatives.zero_phase.cutoff_rad_s"
        );
        let empty = Dataset::<2>::default();
        assert_eq!(fit::fit(&s, &empty, &FitOptions::default(), None).unwrap_err().field, "data");
        let mut gappy = data.clone();
        gappy.samples.remove(100);
        assert_eq!(fit::fit(&s, &gappy, &recommended(), None).unwrap_err().field, "data.t");
        let cart = AnalyticModel::default_for(System::Cartpole);
        assert_eq!(fit::fit(&s, &data, &FitOptions::default(), Some(&cart)).unwrap_err().field, "truth");
        let bad_geometry = Structure::Furuta(lab_core::sysid::structure::FurutaStructure {
            g_m_s2: 9.81,
            arm_length_m: 0.0,
            pendulum_com_m: 0.06,
        });
        assert_eq!(fit::fit(&bad_geometry, &data, &FitOptions::default(), None).unwrap_err().field, "structure.geometry.arm_length_m");
        // Contact samples can be left out.
        let mut touching = data.clone();
        let n = touching.len();
        let contact = touching.extras.iter_mut().find(|c| c.name == columns::CONTACT).unwrap();
        contact.values.iter_mut().take(10).for_each(|v| *v = 1.0);
        let f = fit::fit(&s, &touching, &FitOptions { exclude_contact: true, ..FitOptions::default() }, None).unwrap();
        assert_eq!(f.report.samples_used, n - 10);
    }

    fn model_file_round_trips_and_bad_files_name_the_field() {
        let truth = AnalyticModel::default_for(System::Cartpole);
        let data = record(PlantConfig::ideal(System::Cartpole), 5.0, 0, Columns::Truth);
        let f = fit::fit(&Structure::from_analytic(&truth), &data, &FitOptions { coulomb: true, ..FitOptions::default() }, Some(&truth)).unwrap();
        let info = DataInfo { file: Some("c.csv".into()), hash: Some(data_hash(b"x")), samples: data.len(), samples_used: data.len() };
        let text = SysidFile::from_fit(&f, info.clone()).to_json();
        let back = SysidFile::from_json(&text).unwrap();
        assert_eq!(back.kind, "sysid");
        assert_eq!(back.data, info);
        assert_eq!(back.report, f.report);
        let model = file::load_model(&text).unwrap();
        assert_eq!(model, f.model, "bit-exact parameters after the round trip");
        let env = file::read_envelope(&text).unwrap();
        assert_eq!((env.format.as_str(), env.version, env.kind.as_str(), env.dof), ("delan-lab-model", 1, "sysid", 2));

        let edit = |from: &str, to: &str| {
            assert!(text.contains(from), "{from}");
            file::load_model(&text.replacen(from, to, 1)).unwrap_err()
        };
        assert_eq!(edit("\"kind\": \"sysid\"", "\"kind\": \"delan\"").field, "kind");
        assert_eq!(edit("\"format\": \"delan-lab-model\"", "\"format\": \"other\"").field, "format");
        assert_eq!(edit("\"version\": 1", "\"version\": 2").field, "version");
        assert_eq!(edit("\"dof\": 2", "\"dof\": 3").field, "dof");
        assert_eq!(edit("\"pendulum_com_m\": 0.3302", "\"pendulum_com_m\": -0.3302").field, "geometry.pendulum_com_m");
        let e = edit("\"g_m_s2\": 9.81", "\"g_m_s2\": 9.81, \"arm_length_m\": 0.1");
        assert_eq!(e.field, "geometry");
        assert!(e.message.contains("arm_length_m"), "{e}");
        let e = edit("\"potential_mass_kg\":", "\"potential_mas_kg\":");
        assert!(e.line > 0 && e.message.contains("potential_mas_kg"), "{e}");
        let e = edit("\"viscous\": [", "\"viscous\": [\"x\", ");
        assert!(e.line > 0 && e.to_string().contains("line"), "{e}");
        let e = edit("\"coulomb_fitted\": true", "\"coulomb_fitted\": false");
        assert!(e.field.starts_with("parameters.standard.coulomb["), "{e}");
        let e = file::load_model(&text[..text.len() / 2]).unwrap_err();
        assert!(e.line > 0, "truncated file: {e}");
        let e = file::load_model("[1, 2]").unwrap_err();
        assert!(!e.message.is_empty());
        assert!(e.to_string().contains("line 1"), "{e}");
    }

    fn data_hash_is_fnv1a_64() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(data_hash(b""), "fnv1a64:cbf29ce484222325");
        assert_eq!(data_hash(b"a"), "fnv1a64:af63dc4c8601ec8c");
        assert_eq!(data_hash(b"foobar"), "fnv1a64:85944171f73967e8");
    }

    fn standard_params_vector_round_trip() {
        let mut rng = Rng::seed_from_u64(8);
        for layout in LAYOUTS {
            let v = random_params(&mut rng, layout);
            let p = StandardParams::from_vector(layout, &v);
            assert_eq!(p.to_vector(layout), v);
        }
    }
}
