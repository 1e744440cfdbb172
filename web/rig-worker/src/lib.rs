//! # lab-web-rig — the real rig from the page
//!
//! A dedicated Web Worker that runs the host's loop on the rig, so the page's rendering never delays
//! a command: bytes from the bridge → the core's per-frame step ([`lab_core::rig::RigHost`]: the
//! frame decoder, the host link, calibration and the policy through the same safety layer as
//! `lab-native --device`) → the command written at once. The bridge owns the clock; its watchdog stays
//! the backstop when nothing can be sent.
//!
//! * [`runtime`]: the loop without the browser — [`runtime::RigLoop`] over a [`runtime::Transport`],
//!   the start request checked ([`runtime::plan`]); unit-tested natively.
//! * `worker` (wasm only): the message handler, the two transports — Web Serial (the port the user
//!   granted on the page, found again with `navigator.serial.getPorts()` by the bridge's USB ids) and
//!   a WebSocket (the browser tests' relay to `lab-native emulate`, `?rig-relay=ws://…`) — the 5 ms
//!   timer, and a panic hook that writes the safe frames before the worker dies.
//!
//! Message shapes: [`protocol`] (`lab_worker_protocol::rig`).

pub use lab_worker_protocol::rig as protocol;

pub mod runtime;

#[cfg(target_arch = "wasm32")]
mod worker;
