//! Batched Table I trials (`lab_core::eval::batch`) count what the trial runner gives case by case.

use lab_core::any_model::AnyModel;
use lab_core::control::safety::SafetyConfig;
use lab_core::control::ControlGains;
use lab_core::eval::batch::*;
use lab_core::eval::trials::{self, TrialConfig};
use lab_core::sim::PlantConfig;
use lab_core::systems::AnalyticModel;
use lab_core::systems::System;

#[test]
fn batch_rows_count_what_run_trials_gives_for_each_case() {
    let truth = AnalyticModel::default_for(System::Furuta);
    let mut gains = ControlGains::for_system(System::Furuta);
    gains.safety = SafetyConfig::for_model(&truth);
    let mut batch = TrialBatch::new(truth, gains, std::vec![AnyModel::Analytic(truth)], 2, 5);
    let mut p = batch.run(1);
    assert_eq!((p.done_trials, p.total_trials, p.done), (1, 4, false));
    while !p.done {
        p = batch.run(3);
    }
    for row in &p.rows {
        let plant = PlantConfig::new(System::Furuta, row.plant);
        let mut g = gains;
        g.feedback = trials::feedback_settings(&plant);
        let config = TrialConfig { trials: 2, seed: 5, orbit_stride: 0, ..TrialConfig::for_system(System::Furuta) };
        let s = trials::run_trials(&plant, &truth, &g, &config).unwrap();
        assert_eq!((row.trials, row.successes, row.errors), (2, s.successes, 0), "{row:?}");
    }
}
