//! The bridge's status LED colours (`lab_core::control::led`).

use lab_core::control::led::*;

#[test]
fn every_phase_has_its_own_colour() {
    let all = [LedPhase::Idle, LedPhase::Calibrating, LedPhase::SwingUp, LedPhase::Balance];
    for (i, a) in all.iter().enumerate() {
        for b in &all[i + 1..] {
            assert_ne!(a.rgb(), b.rgb(), "{a:?} and {b:?}");
        }
    }
    assert_eq!(LedPhase::of_run(true), LedPhase::Balance);
}
