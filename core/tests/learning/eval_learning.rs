//! The learning loop's preprocessing and configuration (`lab_core::eval::learning`).

use lab_core::dataset::Dataset;
use lab_core::delan::config::{JointFeature, TrainConfig};
use lab_core::eval::learning::*;
use lab_core::systems::System;

/// What a rig records (the host's causal velocity and acceleration estimates, the motor force from
/// the commanded voltage through the nominal constants) becomes learnable data by the default
/// preparation: the pendulum's acceleration re-derived offline from the recorded positions follows
/// the truth far more closely than the recorded estimate, which lags it (docs/reproduction.md,
/// "Learning from what a rig records"; 20 s of the `rig` plant per system, seed 3: nMSE 0.22 → 0.028
/// on the Furuta, 0.050 → 0.009 on the Cartpole).
#[test]
fn rig_recordings_get_their_accelerations_back_from_the_positions() {
    use lab_core::collect::{collect, ExplorationConfig};
    use lab_core::sim::{PlantConfig, PlantMode};
    for system in [System::Furuta, System::Cartpole] {
        let plant = PlantConfig::new(system, PlantMode::Rig);
        let config = ExplorationConfig {
            duration_s: 20.0,
            seed: 3,
            derivative_cutoff_rad_s: None,
            ..ExplorationConfig::for_system(system)
        };
        let recorded = collect(&plant, config).unwrap();
        let motor = lab_core::systems::AnalyticModel::default_for(system).motor();
        let (prepared, how) = prepare_or_keep(&recorded, &motor);
        assert!(matches!(how, Preparation::Prepared), "{system:?}: {how:?}");
        let truth = recorded.extra("true_ddq1").expect("the simulator's truth column");
        let nmse = |d: &Dataset<2>| {
            // Skip the filters' edges.
            let n = d.samples.len();
            let (lo, hi) = (n / 20, n - n / 20);
            let mean = truth[lo..hi].iter().sum::<f64>() / (hi - lo) as f64;
            let var: f64 = truth[lo..hi].iter().map(|t| (t - mean) * (t - mean)).sum();
            let err: f64 = (lo..hi).map(|k| (d.samples[k].ddq[1] - truth[k]).powi(2)).sum();
            err / var
        };
        let (raw, clean) = (nmse(&recorded), nmse(&prepared));
        assert!(clean < 0.05, "{system:?}: prepared pendulum acceleration nMSE {clean}");
        assert!(clean < 0.3 * raw, "{system:?}: prepared {clean} vs recorded {raw}");
    }
}

#[test]
fn a_given_configuration_keeps_what_it_sets_and_gets_the_labs_rules_for_the_rest() {
    // Open: the clamp and the features come from the lab's builder.
    let c = complete_train_config(TrainConfig { steps: 7, ..TrainConfig::default() }, System::Cartpole, 0.3, false);
    let lab = train_config(System::Cartpole, 0.3, 7, 0);
    assert_eq!((c.energy_clamp.energy_j, &c.architecture.features), (0.3, &lab.architecture.features));
    assert_eq!(c.steps, 7);
    // Set: a given clamp and given features stay.
    let mut given = TrainConfig::default();
    given.energy_clamp.energy_j = 0.25;
    given.architecture.features = vec![JointFeature::Revolute, JointFeature::Revolute];
    let c = complete_train_config(given.clone(), System::Cartpole, 0.3, true);
    assert_eq!(c.energy_clamp.energy_j, 0.25);
    assert_eq!(c.architecture.features, given.architecture.features);
}
