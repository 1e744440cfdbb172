//! The rig plant's effects (`lab_core::sim::rig`), each against its closed form, and the committed
//! configurations.

use lab_core::math;
use lab_core::model::LagrangianModel;
use lab_core::sim::rig::*;
use lab_core::systems::{AnalyticModel, System};

fn furuta() -> AnalyticModel {
    AnalyticModel::default_for(System::Furuta)
}

#[test]
fn the_spin_and_rotor_inertia_add_j_sin2_alpha_and_a_constant_to_h00() {
    let effects = RigEffects::only(System::Furuta, RigEffect::Inertia);
    let unit = RigUnit::draw(&furuta(), &effects);
    let rig = RigModel::new(&unit, &effects);
    for alpha in [0.0, 0.4, 1.2, 2.5] {
        let q = [0.3, alpha];
        let d = rig.config_terms(&q).mass[0][0] - furuta().config_terms(&q).mass[0][0];
        let want = 4.6e-6 + 3.33e-5 * math::sin(alpha) * math::sin(alpha);
        assert!((d - want).abs() < 1e-15, "α = {alpha}: {d} vs {want}");
        // ∂H/∂α against a central difference.
        let h = 1e-6;
        let fd = (rig.config_terms(&[0.3, alpha + h]).mass[0][0] - rig.config_terms(&[0.3, alpha - h]).mass[0][0])
            / (2.0 * h);
        assert!((rig.config_terms(&q).mass_dq[1][0][0] - fd).abs() < 1e-9);
    }
}

#[test]
fn a_unit_draws_its_parameter_errors_within_the_bands_once_per_unit_seed() {
    let mut effects = RigEffects::only(System::Furuta, RigEffect::Tolerances);
    let nominal = furuta();
    let AnalyticModel::Furuta(n) = nominal else { unreachable!() };
    let mut seen = Vec::new();
    for seed in 0..50 {
        effects.unit_seed = seed;
        let u = RigUnit::draw(&nominal, &effects);
        assert_eq!(u, RigUnit::draw(&nominal, &effects), "the same unit seed gives the same unit");
        let AnalyticModel::Furuta(m) = u.truth else { unreachable!() };
        let rel = |a: f64, b: f64| a / b - 1.0;
        assert!(rel(m.params.arm_mass_kg, n.params.arm_mass_kg).abs() <= 0.03);
        assert!(rel(m.params.pendulum_length_m, n.params.pendulum_length_m).abs() <= 0.01);
        assert!(rel(m.params.motor_resistance_ohm, n.params.motor_resistance_ohm).abs() <= 0.12);
        assert_eq!(m.params.motor_torque_constant, m.params.motor_back_emf_constant);
        seen.push(m.params.motor_resistance_ohm);
    }
    seen.sort_by(f64::total_cmp);
    seen.dedup();
    assert_eq!(seen.len(), 50, "different units differ");
    effects.tolerances = Tolerances::none();
    assert_eq!(RigUnit::draw(&nominal, &effects).truth, nominal, "no tolerance: the nominal unit");
}

#[test]
fn the_dead_band_removes_d_volts_and_passes_nothing_below_it() {
    assert_eq!(deadband(0.2, 0.3), 0.0);
    assert_eq!(deadband(-0.3, 0.3), 0.0);
    assert!((deadband(2.0, 0.3) - 1.7).abs() < 1e-15);
    assert!((deadband(-2.0, 0.3) + 1.7).abs() < 1e-15);
    assert_eq!(deadband(2.0, 0.0), 2.0);
}

#[test]
fn the_current_limit_caps_the_force_at_kt_i_max() {
    let m = furuta();
    let motor = m.motor();
    let AnalyticModel::Furuta(f) = m else { unreachable!() };
    // At stall, 10 V gives 10/8.4 = 1.19 A: a 0.5 A limit binds.
    let tau = current_limited_force(&m, &motor, 10.0, 0.0, 0.5);
    assert!((tau - f.params.motor_torque_constant * 0.5).abs() < 1e-12, "{tau}");
    // Below the limit nothing changes.
    assert_eq!(current_limited_force(&m, &motor, 10.0, 0.0, 2.0), motor.force(10.0, 0.0));
    assert_eq!(current_limited_force(&m, &motor, 10.0, 0.0, 0.0), motor.force(10.0, 0.0));
}

#[test]
fn asymmetry_ripple_and_the_dahl_bristle_follow_their_closed_forms() {
    assert_eq!(asymmetry_factor(1.0, 0.2), 1.2);
    assert_eq!(asymmetry_factor(-1.0, 0.2), 0.8);
    assert_eq!(asymmetry_factor(0.0, 0.2), 1.0);
    let p = core::f64::consts::TAU / 7.0;
    assert!((ripple(p / 4.0, 1e-4, p) + 1e-4).abs() < 1e-15);
    assert!(ripple(p, 1e-4, p).abs() < 1e-15);
    // Dahl: a long slide saturates the bristle; a reversal travels through zero after
    // Δq = (F/σ₀) ln 2 (from s = 1: −1 + 2 e^{−σ₀Δq/F} = 0).
    let (k, f) = (5.0, 1e-3);
    let s = dahl_update(0.0, 0.1, k, f);
    assert!((s - 1.0).abs() < 1e-12);
    let zero_at = f / k * core::f64::consts::LN_2;
    assert!(dahl_update(1.0, -zero_at, k, f).abs() < 1e-12);
    // Rate independence: two half steps equal one step.
    let two = dahl_update(dahl_update(0.3, 1e-4, k, f), 1e-4, k, f);
    assert!((two - dahl_update(0.3, 2e-4, k, f)).abs() < 1e-14);
    assert_eq!(dahl_update(0.3, 0.0, k, f), 0.3);
}

#[test]
fn the_tilt_adds_a_theta_dependent_gravity_torque_on_the_arm_and_a_constant_force_on_the_cart() {
    let effects = RigEffects::only(System::Furuta, RigEffect::Tilt);
    let unit = RigUnit::draw(&furuta(), &effects);
    let rig = RigModel::new(&unit, &effects);
    let AnalyticModel::Furuta(f) = furuta() else { unreachable!() };
    let p = f.params;
    let amp = (p.pendulum_mass_kg + 0.5 * p.arm_mass_kg) * p.arm_length_m * p.g_m_s2 * math::sin(0.0131);
    for theta in [-1.0, 0.0, 0.7, 2.0] {
        let q = [theta, 0.4];
        let g = rig.config_terms(&q).gravity[0];
        assert!((g - amp * math::sin(theta - unit.tilt_direction)).abs() < 1e-15);
        let h = 1e-6;
        let fd =
            (rig.config_terms(&[theta + h, 0.4]).potential - rig.config_terms(&[theta - h, 0.4]).potential) / (2.0 * h);
        assert!((g - fd).abs() < 1e-9, "∂V/∂θ {g} vs {fd}");
    }
    let effects = RigEffects::only(System::Cartpole, RigEffect::Tilt);
    let nominal = AnalyticModel::default_for(System::Cartpole);
    let unit = RigUnit::draw(&nominal, &effects);
    let rig = RigModel::new(&unit, &effects);
    let g0 = rig.config_terms(&[0.1, 0.2]).gravity[0];
    assert_eq!(g0, rig.config_terms(&[-0.2, 1.0]).gravity[0], "constant along the track");
    assert!(g0.abs() > 0.09 && g0.abs() < 0.12, "(M_c + m_p) g sin 0.75° ≈ 0.1 N: {g0}");
}

#[test]
fn the_committed_configurations_validate_and_every_effect_switches_alone() {
    for system in [System::Furuta, System::Cartpole] {
        let full = RigEffects::for_system(system);
        full.validate().unwrap();
        for e in RigEffect::ALL {
            let only = RigEffects::only(system, e);
            only.validate().unwrap();
            for other in RigEffect::ALL {
                let expect = other == e && full.is_on(e);
                assert_eq!(only.is_on(other), expect, "{system:?}: only {} → {} on?", e.id(), other.id());
            }
            let mut without = full;
            without.clear(e);
            assert!(!without.is_on(e));
            assert_eq!(RigEffect::from_id(e.id()), Some(e));
        }
    }
    let mut bad = RigEffects::for_system(System::Furuta);
    bad.coulomb_asymmetry[0] = 1.5;
    assert_eq!(bad.validate().unwrap_err().field, "coulomb_asymmetry[0]");
}

#[test]
fn every_committed_effect_says_its_magnitude_and_an_absent_one_says_why() {
    for system in [System::Furuta, System::Cartpole] {
        let full = RigEffects::for_system(system);
        for e in RigEffect::ALL {
            assert!(!e.what().is_empty() && !e.display_name().is_empty());
            match full.magnitude(e, system) {
                Some(m) => {
                    assert!(!m.is_empty(), "{system:?} {}", e.id());
                    assert_eq!(e.absent_because(system), None, "{system:?} {} is committed", e.id());
                }
                None => assert!(e.absent_because(system).is_some(), "{system:?} {} is absent: say why", e.id()),
            }
            let mut off = full;
            off.clear(e);
            assert_eq!(off.magnitude(e, system), None);
        }
    }
    let f = RigEffects::for_system(System::Furuta);
    assert_eq!(f.magnitude(RigEffect::Amplifier, System::Furuta).unwrap(), "dead band 0.3 V, current limit 2 A");
    assert_eq!(
        f.magnitude(RigEffect::Tilt, System::Furuta).unwrap(),
        "base tilted 0.75° (0.0131 rad), direction drawn per unit"
    );
    let c = RigEffects::for_system(System::Cartpole);
    assert_eq!(c.magnitude(RigEffect::Amplifier, System::Cartpole).unwrap(), "current limit 4 A");
    assert_eq!(
        c.magnitude(RigEffect::EncoderOffset, System::Cartpole).unwrap(),
        "cart up to ±2.0 mm, pendulum up to ±3.5 mrad"
    );
}

#[test]
fn switched_off_effects_stay_off_on_the_other_system() {
    let mut f = RigEffects::for_system(System::Furuta);
    f.unit_seed = 4;
    f.clear(RigEffect::Amplifier);
    f.clear(RigEffect::Inertia);
    let c = f.carried_to(System::Furuta, System::Cartpole);
    assert_eq!(c.unit_seed, 4);
    for e in RigEffect::ALL {
        let expect = e != RigEffect::Amplifier && RigEffects::for_system(System::Cartpole).is_on(e);
        assert_eq!(c.is_on(e), expect, "{}", e.id());
    }
    // Back: the Cartpole has no inertia effect to switch, so the Furuta's comes back committed.
    let back = c.carried_to(System::Cartpole, System::Furuta);
    assert!(back.is_on(RigEffect::Inertia) && !back.is_on(RigEffect::Amplifier));
    assert_eq!(
        RigEffects::for_system(System::Furuta).carried_to(System::Furuta, System::Cartpole),
        RigEffects::for_system(System::Cartpole)
    );
}
