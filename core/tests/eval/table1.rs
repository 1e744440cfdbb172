//! The reproduction pipeline (`eval::table1`): its energy diagnostic against closed forms, the
//! decomposition series against the simulator's truth, DeLaN's data preparation against the filters
//! it claims to apply, and a tiny seeded run stepped chunk by chunk (stage order, progress,
//! determinism; the report rendered from it is tested in `lab-native`).

use lab_core::any_model::ModelKind;
use lab_core::dataset::{columns, Dataset, ExtraColumn, Sample};
use lab_core::delan::train::Serial;
use lab_core::eval::table1::{
    decomposition_series, delan_training_data, energy_diagnostic, true_decomposition_series, DelanPreprocessing, Stage,
    Table1Config, Table1Run,
};
use lab_core::model::LagrangianModel;
use lab_core::sensor;
use lab_core::sim::plant::Columns;
use lab_core::sim::{Plant, PlantConfig, PlantMode, CONTROL_PERIOD_S};
use lab_core::systems::cartpole::{CartpoleModel, CartpoleParams};
use lab_core::systems::{AnalyticModel, System};

fn tiny(system: System, plant: PlantMode) -> Table1Config {
    Table1Config::tiny(system, plant, 5)
}

lab_testkit::lab_test! {
    fn on_the_rig_plant_each_seed_is_a_unit_and_sysid_learns_from_delans_data() {
        let mut c = tiny(System::Furuta, PlantMode::Rig);
        c.shared_preprocessing = true;
        let mut job = Table1Run::new(c.clone()).unwrap();
        assert_eq!(job.cell_trial_setup(0).unwrap().0.rig.unit_seed, 5, "unit = the run's seed");
        let r = job.run_to_end(&mut Serial { shards: 1 }).unwrap();
        let options = r.cells[0].sysid.options;
        assert_eq!(options.derivatives, lab_core::sysid::fit::Derivatives::Recorded, "the data come prepared");
        assert_eq!(options.parallel_filter_rad_s, 0.0);
        // Without the switch SysID prepares the raw data by its own options.
        c.shared_preprocessing = false;
        let r = Table1Run::new(c.clone()).unwrap().run_to_end(&mut Serial { shards: 1 }).unwrap();
        assert_eq!(r.cells[0].sysid.options, c.sysid);
    }

    fn energy_diagnostic_is_zero_for_the_truth_and_a_coherent_scaling_and_matches_the_closed_form_otherwise() {
        let truth = CartpoleModel::default();
        let positions = [-0.1, 0.0, 0.1];
        let d = energy_diagnostic(&truth, &truth, &positions);
        assert!(d.orbit_error_mean.abs() < 1e-12 && d.orbit_error_min.abs() < 1e-12 && d.orbit_error_max.abs() < 1e-12);
        assert!((d.kinetic_scale - 1.0).abs() < 1e-12 && (d.potential_scale - 1.0).abs() < 1e-12);

        // Half the pendulum (mass and inertia): kinetic and potential energy scale together, and the
        // model's own E* halves with them — the controller aims at the same orbit.
        let p = CartpoleParams::default();
        let half = CartpoleModel::new(CartpoleParams {
            pendulum_mass_kg: 0.5 * p.pendulum_mass_kg,
            pendulum_inertia_kg_m2: 0.5 * p.pendulum_inertia_kg_m2,
            ..p
        });
        let d = energy_diagnostic(&half, &truth, &positions);
        assert!(d.orbit_error_max.abs() < 1e-12 && d.orbit_error_min.abs() < 1e-12, "{d:?}");
        assert!((d.kinetic_scale - 0.5).abs() < 1e-12 && (d.potential_scale - 0.5).abs() < 1e-12);

        // A heavier pendulum inertia only: T scales by s = Ĥ₂₂/H₂₂, V does not. On the true E* orbit
        // ½ H₂₂ α̇² = E* − V = mgl (1 − cos α), so E_p/E* − 1 = (s − 1)(1 − cos α)/2.
        let dj = 0.004;
        let heavy = CartpoleModel::new(CartpoleParams { pendulum_inertia_kg_m2: p.pendulum_inertia_kg_m2 + dj, ..p });
        let h22 = truth.config_terms(&[0.0, 0.0]).mass[1][1];
        let s = (h22 + dj) / h22;
        let closed: Vec<f64> = (0..=360).map(|i| -3.0 + 6.0 * i as f64 / 360.0).map(|a: f64| (s - 1.0) * (1.0 - a.cos()) / 2.0).collect();
        let mean = closed.iter().sum::<f64>() / closed.len() as f64;
        let max = closed.iter().copied().fold(f64::MIN, f64::max);
        let d = energy_diagnostic(&heavy, &truth, &positions);
        assert!((d.orbit_error_mean - mean).abs() < 1e-9 * mean, "{} vs {mean}", d.orbit_error_mean);
        assert!((d.orbit_error_max - max).abs() < 1e-9 * max && d.orbit_error_min.abs() < 1e-6);
        assert!((d.kinetic_scale - s).abs() < 1e-12 && (d.potential_scale - 1.0).abs() < 1e-12);
    }

    fn the_analytic_decomposition_along_true_states_is_the_simulators_truth() {
        for system in System::ALL {
            let config = PlantConfig::new(system, PlantMode::Ideal);
            let mut plant = Plant::new(config, lab_core::model::State::new([0.0, 2.5], [0.3, -1.0]), 1).unwrap();
            let names = lab_core::sim::PlantSample::extra_column_names(Columns::Truth);
            let mut extras: Vec<ExtraColumn> =
                names.into_iter().map(|name| ExtraColumn { name, values: Vec::new() }).collect();
            let mut samples = Vec::new();
            for k in 0..400 {
                let v = 3.0 * (k as f64 * 0.05).sin();
                let (row, ex) = plant.step(v).to_dataset(Columns::Truth);
                samples.push(row);
                for (c, x) in extras.iter_mut().zip(ex) {
                    c.values.push(x);
                }
            }
            // The truth series wants `true_tau`: on truth columns the motor force is `tau`.
            for j in 0..2 {
                let values = samples.iter().map(|s: &Sample<2>| s.tau[j]).collect();
                extras.push(ExtraColumn { name: columns::indexed(columns::TRUE_TAU, j), values });
            }
            let data = Dataset { samples, extras, comments: Vec::new() };
            let truth = true_decomposition_series(&data).expect("simulated data carry the truth");
            let model = decomposition_series(&AnalyticModel::default_for(system), &data);
            for ((name, joint, t), (_, _, m)) in truth.signals().into_iter().zip(model.signals()) {
                let scale = t.iter().fold(1e-6_f64, |a, x| a.max(x.abs()));
                let err = t.iter().zip(m).fold(0.0_f64, |a, (x, y)| a.max((x - y).abs()));
                assert!(err <= 1e-9 * scale, "{system:?} {name}{joint:?}: max error {err} of {scale}");
            }
        }
    }

    fn delan_data_rederive_the_derivatives_and_low_pass_the_motor_force_like_the_accelerations() {
        let config = PlantConfig::new(System::Furuta, PlantMode::Ideal);
        let motor = config.model.motor();
        let n = 1500;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * CONTROL_PERIOD_S).collect();
        // A slow swing plus a fast component above the cutoff, and a voltage with both too.
        let q0: Vec<f64> = t.iter().map(|t| 0.3 * (3.0 * t).sin() + 0.01 * (300.0 * t).sin()).collect();
        let q1: Vec<f64> = t.iter().map(|t| 3.0 + 0.5 * (5.0 * t).cos()).collect();
        let volts: Vec<f64> = t.iter().map(|t| 2.0 * (4.0 * t).sin() + 1.0 * (280.0 * t).sin()).collect();
        let samples =
            (0..n).map(|i| Sample { t: t[i], q: [q0[i], q1[i]], dq: [0.0; 2], ddq: [0.0; 2], tau: [0.0; 2] }).collect();
        let data = Dataset {
            samples,
            extras: vec![ExtraColumn { name: columns::VOLTAGE_APPLIED.into(), values: volts.clone() }],
            comments: vec!["system=furuta".into(), "derivatives=zero-phase cutoff_rad_s=200".into()],
        };
        for filter_torque in [false, true] {
            let pre = DelanPreprocessing { derivative_cutoff_rad_s: 100.0, filter_torque };
            let out = delan_training_data(&data, &motor, &pre).unwrap();
            let (dq0, ddq0) = sensor::zero_phase_derivatives(&q0, 100.0, CONTROL_PERIOD_S);
            let raw: Vec<f64> = (0..n).map(|i| motor.force(volts[i], dq0[i])).collect();
            let lp = |x: &[f64]| sensor::zero_phase_lowpass(x, 100.0, CONTROL_PERIOD_S);
            let want = if filter_torque { lp(&lp(&raw)) } else { raw.clone() };
            for i in 0..n {
                let s = &out.samples[i];
                assert_eq!((s.dq[0], s.ddq[0]), (dq0[i], ddq0[i]));
                assert!((s.tau[0] - want[i]).abs() <= 1e-15 * want[i].abs().max(1.0));
                assert_eq!(s.tau[1], 0.0);
            }
            assert!(out.comments.iter().filter(|c| c.starts_with("derivatives=")).count() == 1);
            assert_eq!(out.comments.iter().any(|c| c.contains("torque=low-pass")), filter_torque);
        }
        let mut no_volts = data.clone();
        no_volts.extras.clear();
        let e = delan_training_data(&no_volts, &motor, &DelanPreprocessing::default()).unwrap_err();
        assert_eq!(e.column.as_deref(), Some(columns::VOLTAGE_APPLIED));
    }

    fn bad_table1_settings_name_the_field() {
        let bad = |f: &dyn Fn(&mut Table1Config)| {
            let mut c = Table1Config::paper(0);
            f(&mut c);
            Table1Run::new(c).unwrap_err().field
        };
        assert!(bad(&|c| c.trials = 0).contains("trials"));
        assert!(bad(&|c| c.systems.clear()).contains("systems"));
        assert!(bad(&|c| c.exploration_s = Some(-1.0)).contains("exploration_s"));
        assert!(bad(&|c| c.delan_data.derivative_cutoff_rad_s = 5000.0).contains("delan_data.derivative_cutoff_rad_s"));
        assert!(bad(&|c| c.sysid.rcond = 2.0).contains("sysid"));
        assert!(bad(&|c| c.chunks.train_steps = 0).contains("chunks"));
    }

    fn a_tiny_run_steps_through_every_stage_in_order_and_is_reproducible() {
        let config = tiny(System::Furuta, PlantMode::Realistic);
        let mut run = Table1Run::new(config.clone()).unwrap();
        let mut stages = Vec::new();
        let mut last_fraction = 0.0;
        let mut steps = 0;
        while !run.is_done() {
            let p = run.step(&mut Serial { shards: 2 }).unwrap();
            assert!(p.fraction >= last_fraction - 1e-12, "progress went back: {} → {}", last_fraction, p.fraction);
            last_fraction = p.fraction;
            if stages.last() != Some(&p.stage) {
                stages.push(p.stage);
            }
            steps += 1;
            assert!(steps < 10_000);
        }
        assert_eq!(last_fraction, 1.0);
        assert_eq!(stages, [Stage::Exploration, Stage::TestTrajectory, Stage::Sysid, Stage::DelanSetup,
                            Stage::Training, Stage::Evaluation, Stage::Trials, Stage::Done]);
        // 3 s of exploration in chunks of 400 periods, 6 training steps in chunks of 4, 2 trials × 3 models.
        assert!(steps >= 4 + 1 + 1 + 1 + 2 + 1 + 6, "{steps} steps");
        let result = run.result().unwrap();
        let cell = result.cell(System::Furuta, PlantMode::Realistic).unwrap();
        assert_eq!(cell.exploration.samples, 1500);
        assert_eq!(cell.test.samples, 500 - 2 * lab_core::eval::table1::TEST_EDGE_SAMPLES);
        assert_eq!(cell.delan.steps, 6);
        assert_eq!(cell.sysid.full_rank.map(|r| r[1]), Some(23));
        for kind in ModelKind::ALL {
            let m = cell.model(kind);
            assert!(m.available && m.trials == 2 && m.nmse.is_some() && m.energy.is_some(), "{kind:?}");
            assert_eq!(m.success_rate, f64::from(m.successes) / 2.0);
        }
        let figs = run.figures(0).unwrap();
        assert_eq!(figs.models.len(), 3);
        assert!(figs.orbits.iter().all(|o| o.trials.len() == 2 && o.e_star_orbit.len() == 721));
        assert!(figs.truth.is_some());

        // The same configuration, run to the end in one go: the same result bit for bit.
        let again = Table1Run::new(config).unwrap().run_to_end(&mut Serial { shards: 2 }).unwrap();
        assert_eq!(again, result);
        // The report's shape (JSON and markdown) is the shell's: `lab-native`'s `cli/table1/report.rs`
        // checks it on this same run.
    }
}

/// DeLaN on the Cartpole (the lab's first Cartpole learning test): 60 s of exploration on the ideal
/// plant, prepared and trained as `table1` does (derivatives at 100 rad/s, the motor force through the
/// same low-pass, the paper's configuration), judged by the quality gate on the held-out data every
/// 500 steps and stopped once it accepts (at the latest after the paper's 30 000 steps). The learned
/// pendulum energies must then be coherent against the *true* model — its `E_p` on the true `E*` orbit
/// within half a percent of its `E*` on average, which is what the Cartpole's narrow capture region
/// needs, and what the gate estimated from data alone — and the unchanged controller must swing up
/// and balance with the model.
#[cfg(not(target_arch = "wasm32"))]
mod native {
    use super::*;
    use lab_core::collect::{collect, ExplorationConfig};
    use lab_core::delan::gate::{self, GateThresholds};
    use lab_core::delan::grad::{shard_gradient, ShardInput, ShardOutput};
    use lab_core::delan::train::{Executor, Trainer};
    use lab_core::delan::Real;
    use lab_core::eval::trials::{feedback_settings, run_trials, TrialConfig};

    /// Two shards per batch on scoped threads.
    struct Scoped;

    impl Executor for Scoped {
        fn shards(&self) -> usize {
            2
        }
        fn execute<R: Real, const N: usize>(&mut self, jobs: &mut [(ShardInput<'_, R, N>, &mut ShardOutput<R>)]) {
            std::thread::scope(|s| {
                for (inp, out) in jobs.iter_mut() {
                    s.spawn(move || shard_gradient(inp, out));
                }
            });
        }
    }

    // The paper's 30 000 steps (the comment's measurement, seed 1): orbit error +0.09 % mean, within
    // [−0.50, +0.99] %; 5/5 trials. Stopped at the gate's acceptance it is cheaper by an order of
    // magnitude and must hold the same thresholds (issue 16, item 7: the heavy checks on the least
    // work that still fails on a regression).
    #[test]
    fn delan_learns_the_cartpole_with_coherent_energies_and_swings_it_up() {
        let system = System::Cartpole;
        let plant = PlantConfig::new(system, PlantMode::Ideal);
        let explore = ExplorationConfig { duration_s: 60.0, seed: 1, ..ExplorationConfig::for_system(system) };
        let raw = collect(&plant, explore).unwrap();
        let config = Table1Config::paper(1);
        let data = delan_training_data(&raw, &plant.model.motor(), &config.delan_data).unwrap();
        let tc = Table1Run::train_config(&config, &plant);
        assert_eq!(tc.steps, 30_000);
        let mut trainer = Trainer::<f32, 2>::new(&tc, &data, None).unwrap();
        let held_out = lab_core::eval::learning::held_out(&trainer, &data);
        let report = loop {
            let p = trainer.run(500, &mut Scoped);
            assert!(p.loss.total.is_finite() && p.skipped == 0, "{p:?}");
            let report = gate::assess(&trainer.model(), &held_out, &GateThresholds::default());
            if report.is_ready() || trainer.steps_done() >= tc.steps {
                break report;
            }
        };
        eprintln!("cartpole DeLaN after {} steps: {}", trainer.steps_done(), report.message);
        assert!(report.is_ready(), "{}", report.message);
        let model = trainer.model();
        let soft = plant.model.active_limits().soft;
        let d = energy_diagnostic(&model, &plant.model, &[-0.4 * soft, 0.0, 0.4 * soft]);
        eprintln!("cartpole DeLaN energy diagnostic: {d:?}");
        assert!(d.orbit_error_mean.abs() < 0.005, "{d:?}");
        assert!(d.orbit_error_min > -0.02 && d.orbit_error_max < 0.02, "{d:?}");
        let mut gains = lab_core::control::ControlGains::for_system(system);
        gains.safety = lab_core::control::safety::SafetyConfig::for_model(&plant.model);
        gains.feedback = feedback_settings(&plant);
        let trials = TrialConfig { trials: 5, seed: 1, orbit_stride: 0, ..TrialConfig::for_system(system) };
        let summary = run_trials(&plant, &model, &gains, &trials).unwrap();
        assert_eq!(summary.successes, 5, "{:?}", summary.results.iter().map(|r| r.failure).collect::<Vec<_>>());
    }
}
