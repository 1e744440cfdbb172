//! The lab's plotted histories (`lab_core::lab::history`): the ring buffer and the decimator.

use lab_core::lab::history::*;

#[test]
fn ring_keeps_the_newest_values_in_order() {
    let mut r = Ring::new(3);
    for i in 0..5 {
        r.push(i);
    }
    assert_eq!(r.to_vec(), std::vec![2, 3, 4]);
    assert_eq!(r.last(), Some(&4));
    r.clear();
    assert!(r.is_empty());
}

#[test]
fn decimator_passes_every_kth_tick() {
    let mut d = Decimator::new(4);
    let passed: Vec<bool> = (0..9).map(|_| d.tick()).collect();
    assert_eq!(passed, std::vec![true, false, false, false, true, false, false, false, true]);
}
