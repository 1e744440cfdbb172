//! The rig's protocol and session, one test binary of lab-core's five (issue 16: one binary per theme;
//! lab-core has no unit tests, so the library is compiled once for them): COBS and CRC, frames,
//! decoder, bridge and host state machines (fixed vectors, and property tests natively), the bridge
//! firmware's runner, the host's per-frame step on recorded streams, the velocity estimator, and the
//! rig session against a simulated plant. Runs natively and in wasm.

mod cobs;
mod crc;
mod estimator;
mod host_step;
mod protocol;
// proptest does not build for wasm32 (core/Cargo.toml).
#[cfg(not(target_arch = "wasm32"))]
mod protocol_prop;
mod protocol_runner;
mod rig_session;
