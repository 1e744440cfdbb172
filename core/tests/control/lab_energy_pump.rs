//! The lab's default session (the simulated Furuta pendulum) pumps the pendulum's energy towards `E*`, and
//! not at all with a zero energy gain.
use lab_core::lab::Lab;

lab_testkit::lab_test! {
    fn energy_pump_raises_pendulum_energy_towards_upright() {
        let mut lab = Lab::new();
        let e0 = lab.snapshot().pendulum_energy_j;
        let mut best = e0;
        for _ in 0..(8 * 500) {
            lab.step();
            best = best.max(lab.snapshot().pendulum_energy_j);
        }
        let target = lab.snapshot().target_energy_j;
        assert!(e0 < 0.05 * target, "starts near hanging: {e0} vs {target}");
        assert!(best > 0.8 * target, "pumped to {best} of {target} J in 8 s");
    }

    fn zero_energy_gain_pumps_nothing() {
        let mut lab = Lab::new();
        lab.set_energy_gain(0.0).unwrap();
        for _ in 0..(4 * 500) {
            lab.step();
        }
        let s = lab.snapshot();
        assert!(s.pendulum_energy_j < 0.05 * s.target_energy_j, "{}", s.pendulum_energy_j);
    }
}
