//! The lab's session when the model in use fails mid-run.

use lab_core::any_model::{AnyModel, ModelKind};
use lab_core::lab::Lab;
use lab_core::systems::{AnalyticModel, System};

#[test]
fn regression_a_model_turning_non_finite_mid_run_stops_the_run_visibly() {
    let mut lab = Lab::new();
    // A model that passed loading but whose terms are NaN at the states the run reaches (put in
    // place without the loader's probe, which would refuse this one).
    let mut bad = AnalyticModel::default_for(System::Furuta);
    if let AnalyticModel::Furuta(m) = &mut bad {
        m.params.pendulum_mass_kg = f64::NAN;
    }
    lab.install_unprobed_model(ModelKind::Sysid, AnyModel::Analytic(bad)).unwrap();
    lab.set_model(ModelKind::Sysid).unwrap();
    lab.advance(0.05);
    let s = lab.snapshot();
    assert!(s.faulted && !s.running, "the run stopped on the fault");
    let why = lab.fault().unwrap();
    assert!(why.contains("non-finite") && why.contains("System identification"), "{why}");
    assert_eq!(s.voltage_v, 0.0);
    lab.set_model(ModelKind::Analytic).unwrap();
    lab.reset().unwrap();
    assert!(!lab.snapshot().faulted && lab.fault().is_none(), "a reset clears it");
    assert!(lab.snapshot().running, "and runs again");
}
