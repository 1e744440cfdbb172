//! Control, one test binary (issue 16: one binary per theme, each module a former `core/tests/*.rs`
//! file): swing-up, balance, LQR, the safety layer (seeded, and property-tested natively), the
//! exploration policy, and the lab's state machine that drives them. Runs natively and in wasm.

mod control;
// proptest does not build for wasm32 (core/Cargo.toml).
#[cfg(not(target_arch = "wasm32"))]
mod control_prop;
mod explore;
mod lab;
mod lab_energy_pump;
