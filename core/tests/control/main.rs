//! Control, one test binary of lab-core's five (issue 16: one binary per theme; lab-core has no unit
//! tests, so the library is compiled once for them): swing-up, balance, LQR, the safety layer (seeded,
//! and property-tested natively), the exploration policy, the status LED, and the lab's state machine
//! that drives them (setup, links, histories, a model failing mid-run). Runs natively and in wasm.

mod control;
// proptest does not build for wasm32 (core/Cargo.toml).
#[cfg(not(target_arch = "wasm32"))]
mod control_prop;
mod explore;
mod history;
mod lab;
mod lab_energy_pump;
mod lab_fault;
mod led;
mod lqr;
mod setup;
mod share;
