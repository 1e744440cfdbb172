//! Determinism goldens: the same inputs give the same bits natively and in wasm.
//!
//! The constants were produced by this test natively on x86-64; `wasm-pack test --node core` runs
//! the same test and must reproduce them bit for bit. If a deliberate change to the physics or the
//! controller changes a hash, update the constant in the same commit and say why.
use lab_core::lab::Lab;
use lab_core::rng::Rng;
use lab_testkit::Fnv1a;

/// 5 s of the lab's default session (Furuta swing-up) at 500 Hz.
const DEFAULT_LAB_TRAJECTORY_HASH: u64 = 0x35b7_bbab_064b_9728;
/// 10 000 draws of each kind from a seeded generator.
const RNG_STREAM_HASH: u64 = 0x2666_3d7d_a62d_a360;
/// The simulator benchmark's workload (`sim::bench::simulate_seconds`, 60 simulated s): the checksums
/// BENCHMARKS.md quotes, per (system, plant).
const BENCH_SIM_CHECKSUMS: [(&str, &str, u64); 4] = [
    ("furuta", "ideal", 0x6907_a2b5_4ced_a93a),
    ("furuta", "realistic", 0x43ec_5d95_a114_02d9),
    ("cartpole", "ideal", 0x190f_b859_1260_040b),
    ("cartpole", "realistic", 0xf467_0a40_a4ba_68fc),
];

lab_testkit::lab_test! {
    fn default_lab_trajectory_bits_are_pinned() {
        let mut lab = Lab::new();
        let mut h = Fnv1a::new();
        for _ in 0..2500 {
            lab.step();
            let s = lab.state();
            for v in s.q.iter().chain(s.dq.iter()) {
                h.f64(*v);
            }
            h.f64(lab.snapshot().voltage_v);
        }
        assert_eq!(h.finish(), DEFAULT_LAB_TRAJECTORY_HASH, "default-session trajectory hash changed: {:#018x}", h.finish());
    }

    fn the_simulator_benchmark_checksums_are_those_benchmarks_md_quotes() {
        use lab_core::systems::System;
        use lab_core::sim::plant::PlantMode;
        let mut got = Vec::new();
        for (system, mode, want) in BENCH_SIM_CHECKSUMS {
            let s = System::from_id(system).unwrap();
            let m = if mode == "ideal" { PlantMode::Ideal } else { PlantMode::Realistic };
            let h = lab_core::sim::bench::simulate_seconds(s, m, 60.0);
            got.push(format!("{system}/{mode} {h:#018x}"));
            assert_eq!(h, want, "{system}/{mode}: {h:#018x} (all: {got:?})");
        }
    }

    fn seeded_random_streams_are_pinned() {
        let mut r = Rng::stream(42, 7);
        let mut h = Fnv1a::new();
        for _ in 0..10_000 {
            h.bytes(&r.next_u64().to_le_bytes());
            h.f64(r.uniform());
            h.f64(r.normal());
        }
        assert_eq!(h.finish(), RNG_STREAM_HASH, "rng stream hash changed: {:#018x}", h.finish());
    }
}
