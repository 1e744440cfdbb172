//! The lab's state machine: setups in links, live changes, models, ghost, interaction, jobs.
use lab_core::any_model::ModelKind;
use lab_core::delan::file::TrainingInfo;
use lab_core::delan::train::{Serial, Trainer};
use lab_core::lab::{learn, Lab, LabError, Setup};
use lab_core::sim::PlantMode;
use lab_core::systems::System;

fn run(lab: &mut Lab, seconds: f64) {
    for _ in 0..(seconds * 500.0) as u32 {
        lab.step();
    }
}

lab_testkit::lab_test! {
    fn setup_round_trips_through_a_link_and_only_changes_are_written() {
        let d = Setup::default();
        assert_eq!(d.to_fragment(), "system=furuta");
        let mut s = Setup::preset(System::Cartpole, PlantMode::Realistic);
        s.gains.swing_up.energy_gain = 120.0;
        s.seed = 7;
        s.ghost = Some(ModelKind::Delan);
        let f = s.to_fragment();
        assert!(f.starts_with("system=cartpole&"), "{f}");
        assert!(f.len() < 400, "link too long: {} bytes", f.len());
        assert_eq!(Setup::from_fragment(&format!("#{f}")).unwrap(), s);
    }

    fn hostile_links_are_refused_with_the_setting_named() {
        for bad in [
            "system=mars",
            "system=furuta&gains.swing_up.energy_gain=NaN",
            "system=furuta&gains.swing_up.energy_gain=1e400",
            "system=furuta&plant.model.params.pendulum_mass_kg=-1",
            "system=furuta&gains.capture.exit_angle_rad=0.01",
            "system=furuta&nonsense=1",
            "system=furuta&model=quantum",
            "%%%",
        ] {
            assert!(Setup::from_fragment(bad).is_err(), "accepted {bad}");
        }
        let e = Setup::from_fragment("system=furuta&gains.swing_up.energy_gian=3").unwrap_err();
        assert_eq!(e.field, "gains.swing_up.energy_gian");
    }

    fn the_lab_swings_up_and_balances_both_systems() {
        for system in [System::Furuta, System::Cartpole] {
            let mut lab = Lab::with_setup(Setup::for_system(system)).unwrap();
            let mut balanced_for = 0.0;
            for _ in 0..(15 * 500) {
                lab.step();
                let s = lab.snapshot();
                if lab_core::math::wrap_angle(s.q[1]).abs() < 0.2 { balanced_for += 0.002 } else { balanced_for = 0.0 }
                if balanced_for > 2.0 { break; }
            }
            assert!(balanced_for > 2.0, "{system:?} did not balance in 15 s");
            assert_eq!(lab.snapshot().mode, lab_core::control::ControlMode::Balance);
        }
    }

    fn gains_change_live_without_a_reset() {
        let mut lab = Lab::new();
        run(&mut lab, 0.5);
        let t = lab.snapshot().t_s;
        lab.set_energy_gain(0.0).unwrap();
        assert_eq!(lab.snapshot().t_s, t, "changing a gain must not reset");
        assert_eq!(lab.snapshot().energy_gain, 0.0);
        let mut bad = lab.setup().gains;
        bad.capture.exit_angle_rad = -1.0;
        assert!(matches!(lab.set_gains(bad), Err(LabError::Setup(_))));
        assert_eq!(lab.snapshot().energy_gain, 0.0, "a refused change keeps the old gains");
    }

    fn missing_models_are_refused_and_links_fall_back_with_a_notice() {
        let mut lab = Lab::new();
        assert_eq!(lab.set_model(ModelKind::Delan), Err(LabError::ModelMissing(ModelKind::Delan)));
        assert_eq!(lab.available_models(), vec![ModelKind::Analytic]);
        let s = Setup { model: ModelKind::Sysid, ..Setup::default() };
        let notice = lab.apply_setup(s).unwrap();
        assert!(notice.unwrap().contains("System identification"));
        assert_eq!(lab.setup().model, ModelKind::Analytic);
    }

    fn histories_hold_truth_and_model_forces_that_agree_for_the_analytic_model_on_the_ideal_plant() {
        let mut lab = Lab::new();
        run(&mut lab, 3.0);
        let h = lab.history();
        assert!(h.t_s.len() > 300);
        for (t, m) in h.truth[0].iter().zip(h.model[0].iter()) {
            for k in 0..5 {
                assert!((t[k] - m[k]).abs() < 1e-9 * (1.0 + t[k].abs()), "component {k}: {t:?} vs {m:?}");
            }
        }
        // Energies: the plant's and the model's agree (same model), and E_p + arm energy = E.
        for (t, m) in h.energy_true.iter().zip(h.energy_model.iter()) {
            assert!((t[0] - m[0]).abs() < 1e-12 && (t[1] - m[1]).abs() < 1e-12);
        }
    }

    fn dragging_and_pushing_move_the_pendulum() {
        let mut lab = Lab::new();
        lab.place_pendulum(1.0).unwrap();
        assert_eq!(lab.state().q[1], 1.0);
        assert_eq!(lab.state().dq, [0.0, 0.0]);
        lab.push(2.0).unwrap();
        assert_eq!(lab.state().dq[1], 2.0);
        run(&mut lab, 0.2);
        lab.reset().unwrap();
        assert_eq!(lab.state().q[1], 1.0, "reset returns to the placed angle");
    }

    fn the_ghost_runs_another_model_from_the_same_state() {
        let mut lab = Lab::new();
        lab.set_ghost(Some(ModelKind::Analytic)).unwrap();
        run(&mut lab, 1.0);
        let s = lab.snapshot();
        // Same plant, same model, same noise: the ghost is exactly on the real run.
        assert_eq!(s.ghost_q, Some(s.q));
        assert!(lab.history().ghost_orbit.len() > 100);
        assert!(lab.set_ghost(Some(ModelKind::Delan)).is_err());
    }

    fn record_fit_sysid_train_delan_and_swap_models() {
        let mut lab = Lab::with_setup(Setup::for_system(System::Furuta)).unwrap();
        lab.start_recording(20.0).unwrap();
        assert!(matches!(lab.start_recording(1.0), Err(LabError::Busy(_))));
        let mut chunks = 0;
        while lab.run_recording(2_000).is_some_and(|p| !p.done) {
            chunks += 1;
        }
        assert!(chunks >= 4, "recorded in chunks");
        let data = lab.dataset().unwrap().clone();
        assert_eq!(data.len(), 10_000);

        let (file, report) = learn::fit_sysid(&data, System::Furuta).unwrap();
        assert!(report.samples_used > 5_000);
        assert_eq!(lab.install_model_file(&file).unwrap(), ModelKind::Sysid);
        assert_eq!(lab.model_file(ModelKind::Sysid), Some(file.as_str()));

        let mut cfg = learn::delan_config(System::Furuta);
        cfg.steps = 300;
        let mut trainer = Trainer::<f64, 2>::new(&cfg, &data, None).unwrap();
        let p0 = trainer.run(1, &mut Serial { shards: 1 });
        let p1 = trainer.run(299, &mut Serial { shards: 1 });
        assert!(p1.last.total < p0.last.total, "training lowers the loss: {} -> {}", p0.last.total, p1.last.total);
        let json = trainer.model_file(TrainingInfo::default()).to_json();
        assert_eq!(lab.install_model_file(&json).unwrap(), ModelKind::Delan);
        assert_eq!(lab.available_models(), vec![ModelKind::Analytic, ModelKind::Sysid, ModelKind::Delan]);
        lab.set_model(ModelKind::Sysid).unwrap();
        run(&mut lab, 0.5);
        lab.set_model(ModelKind::Delan).unwrap();
        run(&mut lab, 0.5);
        assert!(lab.snapshot().voltage_v.is_finite());
        assert!(lab.install_model_file("{\"kind\": \"delan\", \"format\": 3}").is_err());
    }

    /// A settings change during a recording (a preset, a link, any slider) rebuilt the lab without
    /// its recorder: the page's Learn then waited for a recording that no longer ran, for good. A
    /// change of settings now keeps it; a change of system is refused until it is done.
    fn regression_a_recording_survives_a_settings_change_and_holds_off_a_system_switch() {
        let mut lab = Lab::with_setup(Setup::for_system(System::Furuta)).unwrap();
        lab.start_recording(2.0).unwrap();
        lab.run_recording(100);
        let mut s = lab.setup().clone();
        s.seed += 1;
        lab.apply_setup(s).unwrap();
        assert!(lab.recording_progress().is_some(), "the recording goes on");
        let e = lab.set_system(System::Cartpole).unwrap_err();
        assert!(e.to_string().contains("recording"), "{e}");
        assert_eq!(lab.setup().system, System::Furuta, "refused, nothing changed");
        while lab.run_recording(2_000).is_some_and(|p| !p.done) {}
        assert_eq!(lab.dataset().map(|d| d.len()), Some(1_000));
        lab.set_system(System::Cartpole).unwrap();
    }

    /// A training that finished after the user switched system was refused ("the model is of
    /// `furuta` but the lab runs `cartpole`") and lost; it now goes into its own system's slots.
    fn regression_a_model_finished_after_a_switch_is_kept_for_its_system() {
        let data = delan_data();
        let mut cfg = learn::delan_config(System::Furuta);
        cfg.steps = 5;
        cfg.architecture.hidden = vec![8, 8];
        let json = Trainer::<f64, 2>::new(&cfg, &data, None).unwrap().model_file(TrainingInfo::default()).to_json();
        let mut lab = Lab::with_setup(Setup::for_system(System::Cartpole)).unwrap();
        assert!(lab.install_model_file(&json).is_err(), "not the Cartpole's");
        assert_eq!(lab.install_model_file_for(System::Furuta, &json).unwrap(), ModelKind::Delan);
        assert!(lab.set_model(ModelKind::Delan).is_err(), "the Cartpole still has none");
        lab.set_system(System::Furuta).unwrap();
        lab.set_model(ModelKind::Delan).unwrap();
    }

    fn table1_trials_run_in_chunks() {
        let mut lab = Lab::with_setup(Setup::for_system(System::Furuta)).unwrap();
        lab.start_trials(3, 0).unwrap();
        let mut last = None;
        while let Some(p) = lab.run_trials(1) {
            last = Some(p);
        }
        let p = last.unwrap();
        assert!(p.done && p.total_trials == 6 && p.done_trials == 6);
        for row in &p.rows {
            assert_eq!((row.model, row.trials, row.successes), (ModelKind::Analytic, 3, 3), "{row:?}");
        }
        assert!(!lab.trials_running());
    }

    fn imported_csv_errors_name_line_and_column() {
        let mut lab = Lab::new();
        let e = lab.import_dataset("t,q0,q1,dq0,dq1,ddq0,ddq1,tau0,tau1\n0,0,0,x,0,0,0,0,0\n").unwrap_err();
        assert!(e.to_string().contains("line 2, column `dq0`"), "{e}");
    }

    /// A Cartpole data set imported on the Furuta page, or kept across a switch of system, trained a
    /// DeLaN with the wrong motor, energy target and joints (and the page stored it as the Furuta's).
    fn regression_a_data_set_stays_with_its_system() {
        let rows: String = (0..20).map(|i| format!("{},0,0,0,0,0,0,0,0\n", f64::from(i) * 0.002)).collect();
        let csv = |system: &str| format!("# system={system}\nt,q0,q1,dq0,dq1,ddq0,ddq1,tau0,tau1\n{rows}");
        let mut lab = Lab::new();
        assert_eq!(lab.setup().system, System::Furuta);
        let e = lab.import_dataset(&csv("cartpole")).unwrap_err();
        assert!(e.to_string().contains("cartpole") && e.to_string().contains("switch the system"), "{e}");
        assert!(lab.dataset().is_none());
        assert_eq!(lab.import_dataset(&csv("furuta")).unwrap(), 20);
        // Another setting keeps it; another system does not.
        let mut s = lab.setup().clone();
        s.seed += 1;
        lab.apply_setup(s).unwrap();
        assert!(lab.dataset().is_some(), "the same system keeps its data");
        lab.set_system(System::Cartpole).unwrap();
        assert!(lab.dataset().is_none(), "the Furuta's data are not the Cartpole's");
        assert_eq!(lab.import_dataset(&csv("cartpole")).unwrap(), 20);
    }
}

/// A short Furuta recording for the tests that need a data set.
fn delan_data() -> lab_core::dataset::Dataset<2> {
    let mut lab = Lab::with_setup(Setup::for_system(System::Furuta)).unwrap();
    lab.start_recording(2.0).unwrap();
    while lab.run_recording(2_000).is_some_and(|p| !p.done) {}
    lab.dataset().unwrap().clone()
}
