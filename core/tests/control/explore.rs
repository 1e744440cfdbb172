//! The exploration policy records data that cover the orbits from hanging to upright, stay on the
//! rig, and are reproducible.
use lab_core::collect::{collect, ExplorationConfig};
use lab_core::control::explore::{ExplorationPolicy, ExplorationSettings};
use lab_core::control::swingup::pendulum_energy;
use lab_core::control::ControlGains;
use lab_core::dataset::columns;
use lab_core::model::State;
use lab_core::sim::{PlantConfig, PlantMode, CONTROL_PERIOD_S};
use lab_core::systems::{AnalyticModel, System};

fn short(system: System, seconds: f64) -> ExplorationConfig {
    ExplorationConfig { duration_s: seconds, seed: 3, ..ExplorationConfig::for_system(system) }
}

lab_testkit::lab_test! {
    fn exploration_covers_hanging_to_upright_energies_on_both_systems() {
        for (system, seconds) in [(System::Furuta, 30.0), (System::Cartpole, 60.0)] {
            let cfg = PlantConfig::new(system, PlantMode::Realistic);
            let data = collect(&cfg, short(system, seconds)).unwrap();
            assert_eq!(data.len(), (seconds * 500.0) as usize);
            let model = cfg.model;
            let e_star = model.upright_energy_j();
            let tq0 = data.extra("true_q0").unwrap();
            let tq1 = data.extra("true_q1").unwrap();
            let tdq0 = data.extra("true_dq0").unwrap();
            let tdq1 = data.extra("true_dq1").unwrap();
            let energies: Vec<f64> = (0..data.len())
                .map(|i| pendulum_energy(&model, &State::new([tq0[i], tq1[i]], [tdq0[i], tdq1[i]])))
                .collect();
            let max = energies.iter().cloned().fold(f64::MIN, f64::max);
            let below_half = energies.iter().filter(|e| **e < 0.5 * e_star).count() as f64 / energies.len() as f64;
            assert!(max > 0.95 * e_star, "{system:?}: highest energy {max} of E* {e_star}");
            assert!(below_half > 0.05, "{system:?}: only {below_half} of the samples below E*/2");
            let hard = model.active_limits().hard;
            assert!(tq0.iter().all(|q| q.abs() < hard), "{system:?} hit a hard stop");
            // The motor-force column is the motor model applied to the recorded voltage and velocity.
            let motor = model.motor();
            let v = data.extra("voltage_applied").unwrap();
            for (i, s) in data.samples.iter().enumerate().step_by(97) {
                assert!((s.tau[0] - motor.force(v[i], s.dq[0])).abs() < 1e-12 && s.tau[1] == 0.0);
            }
        }
    }

    fn exploration_is_reproducible_from_its_seed() {
        let cfg = PlantConfig::new(System::Furuta, PlantMode::Realistic);
        let a = collect(&cfg, short(System::Furuta, 4.0)).unwrap();
        let b = collect(&cfg, short(System::Furuta, 4.0)).unwrap();
        assert_eq!(a, b);
        let c = collect(&cfg, ExplorationConfig { seed: 4, ..short(System::Furuta, 4.0) }).unwrap();
        assert_ne!(a.samples, c.samples);
    }

    fn bad_exploration_settings_name_the_field() {
        let cfg = PlantConfig::new(System::Furuta, PlantMode::Ideal);
        let e = collect(&cfg, ExplorationConfig { duration_s: -1.0, ..Default::default() }).unwrap_err();
        assert_eq!(e.field, "duration_s");
        let e = collect(&cfg, ExplorationConfig { energy_levels: vec![], ..Default::default() }).unwrap_err();
        assert_eq!(e.field, "energy_levels");
    }

    fn the_policy_steps_its_levels_by_time_visiting_each_once_per_pass() {
        // The shared policy (simulation and rig) as the rig drives it: some periods lost.
        let system = System::Furuta;
        let model = AnalyticModel::default_for(system);
        let settings = ExplorationSettings { seed: 9, ..ExplorationSettings::for_system(system) };
        let n = settings.energy_levels.len();
        let per_level = (settings.level_duration_s / CONTROL_PERIOD_S).round() as u64;
        let mut p =
            ExplorationPolicy::new(settings.clone(), model.motor(), ControlGains::for_system(system), CONTROL_PERIOD_S)
                .unwrap();
        let state = State::new([0.1, 3.0], [0.5, -1.0]);
        let mut blocks: Vec<f64> = Vec::new();
        for k in 0..(3 * n as u64 * per_level) {
            if k % 7 == 3 || (k / 500) % 9 == 4 {
                continue; // lost periods, single and in bursts
            }
            let s = p.step(&model, &state, k as f64 * CONTROL_PERIOD_S);
            let block = (k / per_level) as usize;
            if blocks.len() == block {
                blocks.push(s.energy_level);
            }
            assert_eq!(s.energy_level, blocks[block], "the level changes only at multiples of its duration");
            assert_eq!(s.mode_code, columns::MODE_SWING_UP);
            assert!(s.voltage_v.is_finite() && !s.non_finite);
        }
        for pass in blocks.chunks(n) {
            let mut sorted = pass.to_vec();
            sorted.sort_by(f64::total_cmp);
            assert_eq!(sorted, settings.energy_levels, "every level once per pass");
        }
        // A jump far ahead is bounded work, and a non-finite time or state is safe.
        let _ = p.step(&model, &state, 1e300);
        let _ = p.step(&model, &state, f64::NAN);
        let s = p.step(&model, &State::new([f64::NAN, 3.0], [0.0; 2]), 1.0);
        assert!(s.non_finite && s.voltage_v == 0.0 && s.mode_code == columns::MODE_STOPPED);
        let bad = ExplorationSettings { level_duration_s: 0.0, ..settings };
        let e = ExplorationPolicy::new(bad, model.motor(), ControlGains::for_system(system), CONTROL_PERIOD_S);
        assert_eq!(e.err().unwrap().field, "level_duration_s");
    }
}
