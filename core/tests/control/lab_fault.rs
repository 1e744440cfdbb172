//! The lab's session when the model in use fails mid-run.

use lab_core::any_model::{AnyModel, ModelKind};
use lab_core::lab::Lab;
use lab_core::systems::{AnalyticModel, System};

/// The lab with a SysID model that passed loading but whose terms are NaN at the states the run
/// reaches (put in place without the loader's probe, which would refuse this one).
fn lab_with_a_failing_sysid() -> Lab {
    let mut lab = Lab::new();
    let mut bad = AnalyticModel::default_for(System::Furuta);
    if let AnalyticModel::Furuta(m) = &mut bad {
        m.params.pendulum_mass_kg = f64::NAN;
    }
    lab.install_unprobed_model(ModelKind::Sysid, AnyModel::Analytic(bad)).unwrap();
    lab
}

#[test]
fn regression_a_model_turning_non_finite_mid_run_stops_the_run_visibly() {
    let mut lab = lab_with_a_failing_sysid();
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

/// After a fault, Play ran on at 0 V with the same non-finite commands and no further word; only a
/// reset runs again now.
#[test]
fn regression_play_after_a_fault_does_not_run_until_a_reset() {
    let mut lab = lab_with_a_failing_sysid();
    lab.set_model(ModelKind::Sysid).unwrap();
    lab.advance(0.05);
    assert!(lab.snapshot().faulted);
    lab.set_running(true);
    assert!(!lab.is_running() && lab.advance(0.05) == 0, "Play does not run a faulted lab");
    lab.reset().unwrap();
    assert!(lab.is_running());
}

/// A ghost whose model gave no finite command ran on at 0 V without a word; it is removed, said once,
/// and the main run goes on.
#[test]
fn regression_a_failing_ghost_is_removed_with_a_notice() {
    let mut lab = lab_with_a_failing_sysid();
    lab.set_ghost(Some(ModelKind::Sysid)).unwrap();
    lab.advance(0.05);
    assert!(lab.setup().ghost.is_none(), "the ghost went");
    let notice = lab.take_notice().expect("said");
    assert!(notice.contains("ghost") && notice.contains("non-finite"), "{notice}");
    assert!(lab.take_notice().is_none(), "once");
    assert!(lab.snapshot().running && !lab.snapshot().faulted, "the main run goes on");
}

/// A motor with a zero torque constant (a plant parameter within its range) made the controllers'
/// voltage `force / 0`: the run faulted at once, blaming the model. It now runs at 0 V.
#[test]
fn regression_a_motor_without_torque_constant_gets_zero_volts_not_a_fault() {
    let motor = AnalyticModel::default_for(System::Furuta).motor();
    let dead = lab_core::systems::MotorModel { force_per_volt: 0.0, ..motor };
    assert_eq!(dead.voltage_for_force(0.3, 2.0), 0.0);
    // The page's way there: a link setting the plant's (and so the analytic model's) constant to 0.
    let setup =
        lab_core::lab::Setup::from_fragment("system=furuta&plant.model.params.motor_torque_constant=0").unwrap();
    let mut lab = Lab::with_setup(setup).unwrap();
    lab.advance(0.2);
    let s = lab.snapshot();
    assert!(!s.faulted && s.running, "{:?}", lab.fault());
    assert_eq!(s.voltage_v, 0.0);
}

/// `gains.feedback.prediction_s` was not range-checked: `1e300` in a link sent the predicted state to
/// infinity and faulted every run.
#[test]
fn regression_the_feedback_compensation_times_are_range_checked() {
    let mut g = lab_core::control::ControlGains::for_system(System::Furuta);
    g.feedback.prediction_s = 1e300;
    assert_eq!(g.validate().unwrap_err().field, "feedback.prediction_s");
    let mut g = lab_core::control::ControlGains::for_system(System::Furuta);
    g.feedback.velocity_lag_s = 5.0;
    assert_eq!(g.validate().unwrap_err().field, "feedback.velocity_lag_s");
}

/// A ripple period of `1e-300` or an encoder step of `1e-320` (finite, so accepted) made the plant's
/// state NaN or infinite at the first step; both are refused by name.
#[test]
fn regression_plant_effects_too_fine_to_simulate_are_refused_by_name() {
    for (fragment, field) in [
        ("system=furuta&plant.mode=rig&plant.rig.ripple_period=1e-300", "ripple_period"),
        ("system=furuta&plant.mode=realistic&plant.sensor.encoder_resolution.1=1e-320", "encoder_resolution[1]"),
    ] {
        let e = lab_core::lab::Setup::from_fragment(fragment).unwrap_err();
        assert!(e.to_string().contains(field), "{fragment}: {e}");
    }
    let ok =
        lab_core::lab::Setup::from_fragment("system=furuta&plant.mode=realistic&plant.sensor.encoder_resolution.1=0");
    assert!(ok.is_ok(), "0 is no quantisation: {ok:?}");
}
