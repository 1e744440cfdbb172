//! Property tests of the safety layer: whatever the state, the command or the model says — NaN,
//! infinities, huge values, a negative-definite or singular mass matrix — the voltage that reaches
//! the amplifier is finite, within the limit, 0 V for non-finite input, and never drives the active
//! joint further beyond its soft wall. Native only (proptest does not run under wasm-pack); the
//! seeded counterpart that also runs in wasm is in `control.rs`.

use lab_core::control::safety::{SafetyAction, SafetyLayer};
use lab_core::control::{ControlGains, SafeController};
use lab_core::linalg::{Matrix, Vector};
use lab_core::model::{ConfigTerms, LagrangianModel, State};
use lab_core::systems::{AnalyticModel, System};
use proptest::prelude::*;

/// Any `f64`, with the awkward values well represented.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -10.0..10.0f64,
        2 => -1e6..1e6f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => Just(f64::MIN_POSITIVE),
        1 => any::<f64>(),
    ]
}

/// A state that is usually finite and spans both walls, sometimes not finite at all.
fn state(soft: f64) -> impl Strategy<Value = State<2>> {
    let q_a = prop_oneof![4 => (-3.0 * soft)..(3.0 * soft), 1 => wild()];
    (
        q_a,
        prop_oneof![4 => -10.0..10.0f64, 1 => wild()],
        prop_oneof![4 => -30.0..30.0f64, 1 => wild()],
        prop_oneof![4 => -60.0..60.0f64, 1 => wild()],
    )
        .prop_map(|(a, b, c, d)| State::new([a, b], [c, d]))
}

fn system() -> impl Strategy<Value = System> {
    prop_oneof![Just(System::Furuta), Just(System::Cartpole)]
}

/// A system and a state scaled to its soft wall.
fn system_and_state() -> impl Strategy<Value = (System, State<2>)> {
    system().prop_flat_map(|sys| {
        let soft = AnalyticModel::default_for(sys).active_limits().soft;
        (Just(sys), state(soft))
    })
}

/// A model that returns whatever proptest hands it: arbitrary (even negative-definite, singular,
/// non-finite) mass matrices and derivatives, potentials, gravity and friction.
#[derive(Clone, Debug)]
struct Adversary {
    mass: Matrix<2>,
    mass_dq: [Matrix<2>; 2],
    potential: f64,
    gravity: Vector<2>,
    friction: Vector<2>,
}

impl LagrangianModel<2> for Adversary {
    fn config_terms(&self, _q: &Vector<2>) -> ConfigTerms<2> {
        ConfigTerms { mass: self.mass, mass_dq: self.mass_dq, potential: self.potential, gravity: self.gravity }
    }
    fn friction(&self, _q: &Vector<2>, _dq: &Vector<2>) -> Vector<2> {
        self.friction
    }
}

fn matrix() -> impl Strategy<Value = Matrix<2>> {
    prop_oneof![
        // arbitrary entries
        3 => [[wild(), wild()], [wild(), wild()]],
        // symmetric negative definite
        1 => (0.001..10.0f64, 0.001..10.0f64).prop_map(|(a, b)| [[-a, 0.0], [0.0, -b]]),
        // singular
        1 => (wild(),).prop_map(|(a,)| [[a, a], [a, a]]),
    ]
}

fn adversary() -> impl Strategy<Value = Adversary> {
    (matrix(), matrix(), matrix(), wild(), [wild(), wild()], [wild(), wild()]).prop_map(
        |(mass, d0, d1, potential, gravity, friction)| Adversary {
            mass,
            mass_dq: [d0, d1],
            potential,
            gravity,
            friction,
        },
    )
}

/// The invariants of the safety layer for one filtered command.
fn check(
    layer: &SafetyLayer,
    s: &State<2>,
    command: f64,
    out_v: f64,
    action: SafetyAction,
) -> Result<(), TestCaseError> {
    let c = layer.config();
    prop_assert!(out_v.is_finite(), "non-finite output {out_v}");
    prop_assert!(out_v.abs() <= c.voltage_limit_v, "{out_v} beyond ±{}", c.voltage_limit_v);
    if !command.is_finite() || !s.is_finite() {
        prop_assert_eq!(out_v, 0.0);
        prop_assert_eq!(action, SafetyAction::NonFinite);
    } else if s.q[0].abs() > c.soft_limit {
        prop_assert!(out_v * s.q[0].signum() <= 0.0, "drives into the wall at q_a = {}: {out_v}", s.q[0]);
    } else {
        prop_assert_eq!(out_v, command.clamp(-c.voltage_limit_v, c.voltage_limit_v));
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn safety_layer_output_is_finite_bounded_and_respects_the_walls((sys, s) in system_and_state(), command in wild()) {
        let layer = SafetyLayer::for_model(&AnalyticModel::default_for(sys));
        let out = layer.filter(&s, command);
        check(&layer, &s, command, out.voltage_v, out.action)?;
    }

    #[test]
    fn safety_layer_never_pushes_outward_beyond_the_wall(sys in system(), depth in 1e-9..1.0f64, side in prop_oneof![Just(1.0), Just(-1.0)], speed in -20.0..20.0f64, command in -1e3..1e3f64) {
        let layer = SafetyLayer::for_model(&AnalyticModel::default_for(sys));
        let soft = layer.config().soft_limit;
        let s = State::new([side * (soft + depth), 3.0], [speed, 0.0]);
        let out = layer.filter(&s, command);
        prop_assert!(out.voltage_v * side <= 0.0);
        // Moving outward, it pushes back with at least the wall's push (clamped).
        let c = layer.config();
        let push = (c.wall_stiffness_v * depth + c.wall_damping_v * (speed * side).max(0.0)).min(c.voltage_limit_v);
        prop_assert!(-out.voltage_v * side >= push - 1e-9);
    }

    #[test]
    fn controller_with_an_adversarial_model_still_yields_a_safe_voltage((sys, s) in system_and_state(), model in adversary(), steps in 1usize..4) {
        let plant = AnalyticModel::default_for(sys);
        let mut gains = ControlGains::for_system(sys);
        gains.feedback.velocity_lag_s = 0.02;
        gains.feedback.prediction_s = 0.003;
        let mut c = SafeController::for_plant(&plant);
        let mut c2 = SafeController::new(plant.motor(), gains);
        for _ in 0..steps {
            for ctl in [&mut c, &mut c2] {
                let cmd = ctl.command(&model, &s);
                check(ctl.safety(), &s, cmd.control.voltage_v, cmd.voltage_v, cmd.safety)?;
            }
        }
    }

    #[test]
    fn controller_with_the_analytic_model_stays_within_the_limits((sys, s) in system_and_state()) {
        let plant = AnalyticModel::default_for(sys);
        let mut c = SafeController::for_plant(&plant);
        let cmd = c.command(&plant, &s);
        check(c.safety(), &s, cmd.control.voltage_v, cmd.voltage_v, cmd.safety)?;
        if s.is_finite() && s.q[0].abs() <= c.safety().config().soft_limit && s.q[1].is_finite() {
            // A finite physical state with the analytic model gives a finite command.
            prop_assert!(cmd.control.voltage_v.is_finite() || s.dq.iter().chain(&s.q).any(|v| v.abs() > 1e5), "{:?}", cmd);
        }
    }
}
