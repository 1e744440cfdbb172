//! The rig's protocol and session, one test binary (issue 16: one binary per theme, each module a
//! former `core/tests/*.rs` file): frames, decoder, bridge and host state machines (fixed vectors, and
//! property tests natively), the bridge firmware's runner, and the rig session against a simulated
//! plant. Runs natively and in wasm.

mod protocol;
// proptest does not build for wasm32 (core/Cargo.toml).
#[cfg(not(target_arch = "wasm32"))]
mod protocol_prop;
mod protocol_runner;
mod rig_session;
