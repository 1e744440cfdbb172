//! The host on the real rig (or the emulator): `lab-native --device PATH …` and `lab-native record …`.
//!
//! ## The loop
//!
//! One iteration per State frame, as `docs/serial-protocol.md` §8 prescribes: bytes from the port →
//! decoder → `HostLink` ([`link::RigLink`]) → [`Session`](lab_core::rig::Session) (`lab_core::rig`:
//! estimate, calibrate, policy — the swing-up and balance through `SafeController`, or the exploration
//! policy through the same safety layer) → command written → then, outside the latency path, the
//! recording row, the timing record and the status line. Nothing in the loop allocates per period
//! except the recording line.
//!
//! The decisions (estimator, calibration, policies, the session state machine) are `lab_core::rig`,
//! with no I/O; this module is the shell around them: the port and its drop guard ([`link`]), the
//! clock and the loop timing ([`timing`]), the recording file ([`recorder`]), the terminal's status
//! line ([`status`]), real-time scheduling ([`realtime`]), the signals (`signals`), and the report
//! (`report`).
//!
//! ## The phases
//!
//! [`run`] is their sequence, each phase a function in the file named here:
//!
//! 1. the inputs checked and the guards installed before anything is sent: the exploration settings
//!    (`setup`), the recording path ([`recorder`]), the signals (`signals`), real-time scheduling;
//! 2. the link opened and the handshake (`connect`): the bridge's identification settles the system,
//!    the model and gains for it (clamped to the bridge's voltage), the period;
//! 3. the recording's header and the session (`setup`): calibration (unless skipped) and the policy
//!    run inside the core's `Session`, one decision per State frame;
//! 4. the loop at the bridge's rate, 500 Hz (`control_loop`);
//! 5. the safe stop and the report (`report`).
//!
//! ## Stopping
//!
//! Every exit path ends with the safe command (0 V, amplifier off) and Stop, written **immediately**:
//! the session or the link decides to stop while handling a State frame, so the answer to that very
//! frame is already the safe command; faults not tied to a frame (bad-frame streak, silence, Ctrl-C)
//! write the safe frames as soon as they are seen. A panic unwinds through [`link::RigLink`]'s drop
//! guard, which writes them too. After a disconnect nothing can be written; the host stops cleanly.
//!
//! ## Exit codes
//!
//! | code | meaning |
//! |---|---|
//! | 0 | the run finished (`--duration` elapsed) and the bridge confirmed the stop |
//! | 1 | an I/O error outside the link (e.g. the recording could not be written) |
//! | 2 | bad command line or input file (nothing was sent to the device) |
//! | 3 | no connection: the port cannot be opened, handshake timeout, wrong protocol version, wrong device kind |
//! | 4 | the device reported a fault: amplifier fault, stall, watchdog, device error, safe latch, limit switch |
//! | 5 | the link failed: a streak of bad frames (CRC, framing), no State frame for 20 ms, the bridge restarted or ended the stream, or it did not confirm the final Stop |
//! | 6 | the port went away (USB unplugged, the emulator's `disconnect`) |
//! | 7 | a non-finite number (NaN, ∞) in the state or the command |
//! | 8 | calibration failed |
//! | 101 | the host panicked (the drop guard sent the safe stop) |
//! | 130 | interrupted (Ctrl-C, SIGTERM) |

mod connect;
mod control_loop;
pub mod link;
mod options;
mod outcome;
pub mod realtime;
pub mod recorder;
mod report;
pub(crate) use report::print_json_report;
mod setup;
mod signals;
pub mod status;
pub mod timing;

pub use options::{parse_test_hook, Candidate, RigOptions, TestHook};
pub use outcome::Outcome;

use crate::error::{CliError, CliResult};
use lab_core::protocol::host::HostStop;
use recorder::Recorder;

/// Run on the rig: handshake, calibration, the policy, the safe stop, the report. `candidates` holds
/// the model and gains per system the run may meet (one when the system is known before the
/// handshake).
pub fn run(opts: &RigOptions, candidates: Vec<Candidate>) -> CliResult {
    let path = opts.device.to_string_lossy().into_owned();
    // 1. Checked and installed before anything is sent to the device.
    setup::check_exploration(opts, &candidates)?;
    let mut recorder = match &opts.record {
        Some(p) => Some(Recorder::create(p, opts.force)?),
        None => None,
    };
    let interrupt = signals::interrupt_flag()?;
    if opts.realtime {
        eprintln!("lab-native: {}", realtime::make_realtime(realtime::HOST_PRIORITY));
    }
    // 2. The link and the handshake.
    let mut rl = match connect::open_link(opts, &path, &candidates) {
        Ok(rl) => rl,
        Err(e) => {
            if let Some(r) = &mut recorder {
                let _ = r.finish();
            }
            return Err(CliError::Rig { code: 3, message: e.to_string() });
        }
    };
    let info = match connect::handshake(&mut rl, &interrupt) {
        Ok(info) => info,
        Err(f) => return report::finish(opts, &mut rl, None, None, Outcome::Link(f), None, None, recorder.as_mut()),
    };
    let (conn, model) = connect::adopt(opts, &path, &mut rl, info, candidates)?;
    // 3. The recording's header, the session.
    if let Some(r) = &mut recorder {
        if let Err(e) = setup::start_recording(r, opts, &path, &conn) {
            let o = Outcome::Recording(format!("{}: {e}", r.path().display()));
            rl.stop(HostStop::Safety("recording failed"));
            return report::finish(
                opts,
                &mut rl,
                Some(&conn.info),
                Some(&conn.model_meta),
                o,
                None,
                None,
                recorder.as_mut(),
            );
        }
    }
    let mut session = setup::start_session(opts, &path, &conn, model, &mut rl, recorder.as_mut())?;
    // 4. The loop.
    let (outcome, timing, jitter) =
        control_loop::run_periods(opts, &mut rl, &mut session, &interrupt, recorder.as_mut(), &conn);
    // 5. The safe stop and the report.
    report::finish(
        opts,
        &mut rl,
        Some(&conn.info),
        Some(&conn.model_meta),
        outcome,
        Some(&session),
        Some((&timing, &jitter)),
        recorder.as_mut(),
    )
}
