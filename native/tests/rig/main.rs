//! The rig's processes in real time, one test binary (issue 16: one binary per theme, each module a
//! former `native/tests/*.rs` file): the emulator over a pseudo-terminal with a test-side host, the
//! host against the emulator, and the HIL backend against the `tests/hil-sim` double. The tests that
//! pace in real time hold [`common::lock`], so they run one at a time across all three modules.

#[path = "../common/mod.rs"]
mod common;

mod emulator_pty;
mod hil_rig;
mod rig_host;
