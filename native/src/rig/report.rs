//! The end of every run that got a link: the safe stop first, then the report (stderr, and JSON on
//! stdout with `--json`) and the exit code.

use super::link::RigLink;
use super::options::RigOptions;
use super::outcome::Outcome;
use super::recorder::Recorder;
use super::timing::{LoopTiming, TransportJitter};
use crate::error::{CliError, CliResult};
use lab_core::protocol::frame::Info;
use lab_core::rig::{Calibration, Session};
use serde_json::json;

/// The safe stop, the report (stderr, and JSON on stdout), the exit code.
pub(super) fn finish(
    opts: &RigOptions,
    rl: &mut RigLink,
    info: Option<&Info>,
    model: Option<&(String, String)>,
    outcome: Outcome,
    session: Option<&Session>,
    timing: Option<(&LoopTiming, &TransportJitter)>,
    recorder: Option<&mut Recorder>,
) -> CliResult {
    // First of all: zero volts, amplifier off, Stop.
    let stop = rl.safe_stop();
    let mut outcome = outcome;
    let mut rows = None;
    let mut record_path = None;
    // A failed flush or `fsync` of the recording is said whatever else ended the run (after a fault
    // too, when the recording matters most): the exit code is the first failure's.
    let mut record_error = None;
    if let Some(r) = recorder {
        if let Err(e) = r.finish() {
            record_error = Some(e.to_string());
            if outcome.exit_code() == 0 {
                outcome = Outcome::Recording(e.to_string());
            }
        }
        if r.started() {
            rows = Some(r.rows());
            record_path = Some(r.path().display().to_string());
        }
    }
    let c = *rl.counters();
    let summary = timing.map(|(t, _)| t.summary());
    let jitter = timing.map(|(_, j)| j.summary());
    let report = session.map(|s| s.report());
    let (code, message, reason) = if outcome.exit_code() == 0 && !stop.confirmed {
        // Finished, but the bridge never confirmed the Stop: its watchdog is the only certainty left.
        (5, "finished, but the bridge did not confirm the stop".to_string(), "stop_unconfirmed")
    } else {
        (outcome.exit_code(), outcome.message(), outcome.id())
    };
    if opts.json {
        let v = json!({
            "device": opts.device.display().to_string(),
            "info": info.map(info_json),
            "policy": opts.policy.id(),
            "model": model.map(|m| m.0.clone()), "model_kind": model.map(|m| m.1.clone()),
            "exit": {"code": code, "reason": reason, "message": message},
            "safe_stop": {"sent": stop.sent, "confirmed": stop.confirmed},
            "calibration": calibration_json(&report.and_then(|r| r.calibration)),
            "run_s": report.map(|r| r.run_s),
            "balance_s": report.map(|r| r.balance_s),
            "first_balance_s": report.and_then(|r| r.first_balance_s),
            "balancing_at_end": report.map(|r| r.balancing_at_end),
            "max_active_excursion": report.map(|r| r.max_active_excursion),
            "loop_latency_us": summary.map(|s| json!({"p50": s.p50_us, "p99": s.p99_us, "max": s.max_us})),
            "periods": summary.map(|s| s.periods),
            "deadline_misses": summary.map(|s| s.deadline_misses),
            "transport_jitter_us": jitter.map(|j| json!({"p50": j[0], "p99": j[1], "max": j[2]})),
            "link": {
                "states": c.states, "missed_periods": c.missed_periods, "decode_errors": c.decode_errors,
                "crc_errors": c.crc_errors, "out_of_order": c.out_of_order, "max_error_streak": c.max_error_streak,
                "commands_sent": c.commands_sent, "bridge_cmd_missing": c.device_cmd_missing,
                "bridge_cmd_late": c.device_cmd_late,
            },
            "record": record_path, "rows": rows, "record_error": record_error,
        });
        print_json_report(&v);
    } else {
        if let Some(s) = summary {
            eprintln!(
                "lab-native: loop latency p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs over {} periods; {} deadline misses \
                 (> {:.0} µs); bridge: {} ticks without a fresh command, {} late; {} State frames lost, {} bad frames",
                s.p50_us,
                s.p99_us,
                s.max_us,
                s.periods,
                s.deadline_misses,
                s.period_us,
                c.device_cmd_missing,
                c.device_cmd_late,
                c.missed_periods,
                c.decode_errors
            );
        }
        if let Some(r) = report {
            if r.run_s > 0.0 {
                eprintln!(
                    "lab-native: ran {:.1} s, balanced {:.1} s{}",
                    r.run_s,
                    r.balance_s,
                    r.first_balance_s.map_or(String::new(), |t| format!(" (first at {t:.2} s)"))
                );
            }
        }
        match (&record_path, rows, &record_error) {
            (Some(p), Some(n), None) => eprintln!("lab-native: recorded {n} rows to {p}"),
            (Some(p), Some(n), Some(e)) => {
                eprintln!("lab-native: the recording of {n} rows to {p} may be incomplete: {e}")
            }
            (_, _, Some(e)) => eprintln!("lab-native: the recording failed: {e}"),
            _ => {}
        }
        if stop.sent {
            eprintln!(
                "lab-native: safe stop sent (0 V, amplifier off, Stop){}",
                if stop.confirmed { ", confirmed by the bridge" } else { "; the bridge did not confirm" }
            );
        }
    }
    if code == 0 {
        return Ok(());
    }
    Err(CliError::Rig { code, message: format!("{}: {message}", opts.device.display()) })
}

fn info_json(i: &Info) -> serde_json::Value {
    json!({
        "device": i.device.id(), "firmware_id": i.firmware_id_str(), "version": i.version, "minor": i.minor,
        "features": i.features, "counts_per_rev": i.counts_per_rev, "travel_um_per_rev": i.travel_um_per_rev,
        "tick_hz": i.tick_hz, "watchdog_periods": i.watchdog_periods, "max_voltage_mv": i.max_voltage_mv,
        "full_scale_mv": i.full_scale_mv,
    })
}

fn calibration_json(c: &Option<Calibration>) -> serde_json::Value {
    match c {
        None => serde_json::Value::Null,
        Some(c) => json!({
            "skipped": c.skipped, "active_zero_counts": c.offsets.active_zero_counts,
            "pendulum_hanging_counts": c.offsets.pendulum_hanging_counts, "ends_counts": c.ends_counts,
            "span": c.span, "duration_s": c.duration_s,
        }),
    }
}

/// Print a `--json` report on standard output. A closed or failing output (`… --json | head -c 0`)
/// is said on stderr and changes nothing else: the link was closed safely before the report, the
/// recording is written, and the exit code stays the run's.
pub(crate) fn print_json_report(v: &serde_json::Value) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{v}").and_then(|()| out.flush()) {
        eprintln!("lab-native: warning: the --json report could not be written to standard output: {e}");
    }
}
