//! The host's side of the rig, without any I/O: everything `lab-native --device …` and
//! `lab-native record …` decide per State frame, as state machines driven by plain data.
//!
//! * [`estimator`]: encoder counts → calibrated positions, filtered-difference velocities and
//!   accelerations (lost periods filled in);
//! * [`calibrate`]: the calibration state machine (both ends of the active joint, its centre, the
//!   pendulum at rest);
//! * [`policy`]: what drives the rig once calibrated — the swing-up and balance with its starting
//!   kick, or the lab's one exploration policy ([`crate::control::explore`]);
//! * [`session`]: the run's state machine tying them together, one [`session::Step`] per
//!   [`Sample`](crate::protocol::host::Sample);
//! * [`host_step`]: the per-frame host step without I/O — bytes from the bridge in, the commands
//!   (and on any stop the safe frames) out, with the loop-latency histogram and the recording — which
//!   the page's rig worker drives from Web Serial or a WebSocket.
//!
//! The link itself (frames, handshake, faults) is [`crate::protocol::HostLink`]. The shells own the
//! rest: `lab-native` keeps the serial port, the clock, the threads, the files, the terminal and the
//! signals (`native/src/rig/`), and hands the session the frames the link accepted; the same loop can
//! run in the page (Web Serial) or on the bridge. Time in here is always the State frames' sequence
//! number times the period, never a clock.

pub mod calibrate;
pub mod estimator;
pub mod host_step;
pub mod policy;
pub mod session;

pub use calibrate::{CalPhase, Calibration, CalibrationSettings, Calibrator};
pub use estimator::{Estimator, Offsets, RawEstimate};
pub use host_step::{LatencyHistogram, RigHost, RunPhase, RunSettings, RunStop, StepReport};
pub use policy::{parse_policy, Policy, PolicyKind};
pub use session::{RowData, Session, SessionConfig, SessionPhase, SessionReport, Step, StopCause};
