//! The seeded RNG (`lab_core::rng`): sequences, streams, moments, ranges.

use lab_core::rng::*;

#[test]
fn same_seed_same_sequence_and_streams_differ() {
    let mut a = Rng::seed_from_u64(7);
    let mut b = Rng::seed_from_u64(7);
    for _ in 0..100 {
        assert_eq!(a.next_u64(), b.next_u64());
    }
    let mut s1 = Rng::stream(7, 1);
    let mut s2 = Rng::stream(7, 2);
    assert_ne!(s1.next_u64(), s2.next_u64());
}

#[test]
fn normal_has_unit_moments() {
    let mut r = Rng::seed_from_u64(1);
    let n = 200_000;
    let (mut m1, mut m2) = (0.0, 0.0);
    for _ in 0..n {
        let z = r.normal();
        m1 += z;
        m2 += z * z;
    }
    m1 /= n as f64;
    m2 /= n as f64;
    assert!(m1.abs() < 0.01, "mean {m1}");
    assert!((m2 - 1.0).abs() < 0.01, "variance {m2}");
}

#[test]
fn below_stays_in_range_and_shuffle_is_a_permutation() {
    let mut r = Rng::seed_from_u64(3);
    for _ in 0..1000 {
        assert!(r.below(7) < 7);
    }
    let mut v: [u32; 10] = core::array::from_fn(|i| i as u32);
    r.shuffle(&mut v);
    let mut s = v;
    s.sort_unstable();
    assert_eq!(s, core::array::from_fn(|i| i as u32));
}
