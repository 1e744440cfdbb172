//! The `rig` plant on the plant level: every effect is active when switched on, the labels are
//! what a rig's host can compute (the commanded voltage through the nominal constants), the
//! latency and the encoder offsets behave as documented, and a rig trajectory is pinned bit for bit.
use lab_core::model::State;
use lab_core::sim::rig::{RigEffect, RigEffects};
use lab_core::sim::{Plant, PlantConfig, PlantMode};
use lab_core::systems::System;
use lab_testkit::Fnv1a;

fn rig(system: System, effects: RigEffects) -> PlantConfig {
    let mut c = PlantConfig::new(system, PlantMode::Rig);
    c.rig = effects;
    c
}

fn start() -> State<2> {
    State::new([0.05, 0.3], [0.0, 0.0])
}

/// A command that exercises the drive: a sum of sines that crosses zero often (V). Through
/// `lab_core::math` (the pure-Rust libm), so the golden's input is the same bits natively and in wasm.
fn excitation(k: usize) -> f64 {
    use lab_core::math::sin;
    let t = k as f64 * 0.002;
    3.0 * sin(2.1 * t) + 2.0 * sin(7.3 * t + 0.4) + 0.5 * sin(23.0 * t)
}

/// The true states of 3 s of excitation from `start`.
fn trajectory(config: PlantConfig) -> Vec<State<2>> {
    let mut p = Plant::new(config, start(), 7).unwrap();
    (0..1500).map(|k| p.step(excitation(k)).state).collect()
}

lab_testkit::lab_test! {
    fn every_rig_effect_changes_the_motion_or_the_record_when_switched_on() {
        for system in [System::Furuta, System::Cartpole] {
            let base = trajectory(rig(system, RigEffects::none()));
            for effect in RigEffect::ALL {
                let only = RigEffects::only(system, effect);
                if !only.is_on(effect) {
                    // Not part of this system's rig (docs/rig-plant.md says why).
                    assert!(matches!((system, effect), (System::Cartpole, RigEffect::Inertia)), "{system:?} {effect:?}");
                    continue;
                }
                if (system, effect) == (System::Cartpole, RigEffect::Amplifier) {
                    // The VoltPAQ is linear (no dead band) and its 4 A limit lies above the stall
                    // current at the ±10 V clamp: inactive on the IP02 (docs/rig-plant.md).
                    let m = PlantConfig::new(system, PlantMode::Rig).model;
                    assert!(m.motor_current_a(10.0, 0.0) < only.current_limit_a && only.deadband_v == 0.0);
                    continue;
                }
                let config = rig(system, only);
                let changed = match effect {
                    // These change what is measured or recorded, not the motion.
                    // (The labels differ from the truth only where the unit differs from the nominal
                    // model: compare them on the whole rig with and without.)
                    RigEffect::EncoderOffset | RigEffect::NominalLabels => {
                        let (a, b) = if effect == RigEffect::NominalLabels {
                            let full = RigEffects::for_system(system);
                            let mut without = full;
                            without.clear(effect);
                            (rig(system, without), rig(system, full))
                        } else {
                            (rig(system, RigEffects::none()), config)
                        };
                        let mut a = Plant::new(a, start(), 7).unwrap();
                        let mut b = Plant::new(b, start(), 7).unwrap();
                        (0..1500).any(|k| {
                            let (sa, sb) = (a.step(excitation(k)), b.step(excitation(k)));
                            sa.measured.q != sb.measured.q || sa.measured.tau != sb.measured.tau
                        })
                    }
                    _ => trajectory(config) != base,
                };
                assert!(changed, "{system:?}: {} alone changed nothing", effect.id());
            }
        }
    }

    fn the_rig_labels_are_the_commanded_voltage_through_the_nominal_constants() {
        for system in [System::Furuta, System::Cartpole] {
            let config = PlantConfig::new(system, PlantMode::Rig);
            let nominal = config.model.motor();
            let mut p = Plant::new(config, start(), 3).unwrap();
            let mut sent = 0.0;
            let mut differs = 0;
            for k in 0..1500 {
                let u = 14.0 * excitation(k) / 6.5; // beyond the ±10 V clamp at times
                let s = p.step(u);
                let believed = nominal.clamp_voltage(sent);
                assert_eq!(s.measured.voltage_v, believed, "{system:?} k = {k}: the recorded voltage is the one sent a period ago");
                assert_eq!(s.measured.tau[0], nominal.force(believed, s.measured.dq[0]));
                assert_eq!(s.measured.tau[1], 0.0);
                if (s.measured.tau[0] - s.forces.motor[0]).abs() > 1e-6 * nominal.force_per_volt {
                    differs += 1;
                }
                sent = u;
            }
            // The true motor force (the unit's constants, dead band, late commands, noise) is not the label.
            assert!(differs > 1000, "{system:?}: the label equals the truth in {} of 1500 periods", 1500 - differs);
        }
    }

    fn latency_delays_every_command_one_period_or_two_when_all_are_late() {
        for (p_late, delay) in [(0.0, 1usize), (1.0, 2)] {
            let mut effects = RigEffects::none();
            effects.late_probability = p_late;
            let mut p = Plant::new(rig(System::Furuta, effects), start(), 1).unwrap();
            let commands: Vec<f64> = (0..200).map(|k| ((k * 7919) % 17) as f64 - 8.0).collect();
            for (k, &u) in commands.iter().enumerate() {
                let s = p.step(u);
                let want = if k >= delay { commands[k - delay] } else { 0.0 };
                assert_eq!(s.applied_v, want, "p = {p_late}, k = {k}");
            }
        }
        // In between, the share of late commands follows the probability (3 % in the rig preset).
        let mut effects = RigEffects::none();
        effects.late_probability = 0.3;
        let mut p = Plant::new(rig(System::Furuta, effects), start(), 1).unwrap();
        let commands: Vec<f64> = (0..5000).map(|k| k as f64 * 1e-3).collect();
        let mut on_time = 0;
        for (k, &u) in commands.iter().enumerate() {
            let s = p.step(u);
            if k >= 1 && s.applied_v == commands[k - 1] {
                on_time += 1;
            }
        }
        let late = 1.0 - f64::from(on_time) / 4999.0;
        assert!((late - 0.3).abs() < 0.03, "late share {late}");
    }

    fn encoder_offsets_shift_every_measured_position_by_the_units_offset() {
        let mut effects = RigEffects::only(System::Furuta, RigEffect::EncoderOffset);
        effects.unit_seed = 11;
        let config = rig(System::Furuta, effects);
        let mut p = Plant::new(config, start(), 1).unwrap();
        let offset = p.rig().unwrap().unit.encoder_offset;
        assert!(offset[0].abs() <= 6.1e-3 && offset[1].abs() <= 2.8e-3 && offset[0] != 0.0 && offset[1] != 0.0);
        let resolution = config.sensor.encoder_resolution;
        for k in 0..500 {
            let s = p.step(excitation(k));
            for j in 0..2 {
                let e = s.measured.q[j] - s.state.q[j] - offset[j];
                assert!(e.abs() <= resolution[j], "k = {k}, joint {j}: {e}");
            }
            let fb = p.feedback_state();
            assert_eq!(fb.q[1], p.reading().q[1] + offset[1]);
        }
    }

    fn a_rig_trajectory_is_pinned_bit_for_bit() {
        let mut h = Fnv1a::new();
        for system in [System::Furuta, System::Cartpole] {
            let mut config = PlantConfig::new(system, PlantMode::Rig);
            config.rig.unit_seed = 5;
            let mut p = Plant::new(config, start(), 9).unwrap();
            for k in 0..2000 {
                let s = p.step(excitation(k));
                for v in s.state.q.iter().chain(&s.state.dq).chain(&s.measured.q).chain(&s.measured.tau) {
                    h.f64(*v);
                }
            }
        }
        assert_eq!(h.finish(), RIG_TRAJECTORY_HASH, "rig trajectory hash changed: {:#018x}", h.finish());
    }
}

/// FNV-1a of two 4 s rig trajectories (unit 5, seed 9), the same natively and in wasm.
const RIG_TRAJECTORY_HASH: u64 = 0x33d9_551d_c123_4009;
