//! `lab-native probe`: handshake with a bridge, stream a few hundred periods with the amplifier off,
//! stop, and report what the link looked like. A bring-up check for a new bridge firmware; it never
//! drives the motor.
//!
//! With `--live` it streams until Ctrl-C (or `--periods`) and shows the encoders as they count —
//! raw counts and degrees from where the bridge zeroed them — with the tachometer, the current and
//! the status bits, so the signs can be checked by turning the arm and the pendulum by hand
//! (`docs/rig-setup.md` §5). The report then also gives each encoder's range over the run.
//!
//! The loop is the host loop of `docs/serial-protocol.md` §8 with the controller replaced by "zero,
//! amplifier off": read bytes → decoder → `HostLink` → command → write.

use crate::error::{CliError, CliResult};
use crate::port::serial::DEFAULT_BAUD;
use crate::port::DevicePort;
use lab_core::protocol::host::{HostStop, LinkConfig, LinkEvent};
use lab_core::protocol::{Decoder, HostLink};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Arguments of `probe`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The bridge's serial port (e.g. /dev/ttyACM0, or the emulator's pty or --link path), or a
    /// Quanser HIL card (`hil:qube_servo2_usb:0`).
    #[arg(long)]
    device: PathBuf,
    /// With `--device hil:CARD:ID`: the card's channel map (JSON; docs/rig-setup.md §8).
    #[arg(long, value_name = "FILE.json")]
    channels: Option<PathBuf>,
    /// State frames to answer (with the amplifier off) before stopping [default: 500, or until
    /// Ctrl-C with --live].
    #[arg(long)]
    periods: Option<u32>,
    /// Show the live encoder counts (and angles, tach, current, status) until Ctrl-C: turn the arm and
    /// the pendulum by hand to check their signs.
    #[arg(long)]
    live: bool,
    /// Baud rate (ignored by native-USB boards; UART-bridged boards need ≥ 500000).
    #[arg(long, default_value_t = DEFAULT_BAUD)]
    baud: u32,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// p50, p99 and max of `v` (unsorted), zeros if empty.
fn quantiles(v: &mut [f64]) -> [f64; 3] {
    if v.is_empty() {
        return [0.0; 3];
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    [at(0.5), at(0.99), v[v.len() - 1]]
}

/// One live line: the counts, their angles from zero, tach, current and the status bits.
fn live_line(s: &lab_core::protocol::State, counts_per_rev: [u32; 2]) -> String {
    let deg = |c: i32, cpr: u32| f64::from(c) * 360.0 / f64::from(cpr.max(1));
    format!(
        "enc0 {:+8} ({:+8.2}°)  enc1 {:+8} ({:+8.2}°)  tach {:+7} counts/s  current {:+6} mA  status {}",
        s.encoder_counts[0],
        deg(s.encoder_counts[0], counts_per_rev[0]),
        s.encoder_counts[1],
        deg(s.encoder_counts[1], counts_per_rev[1]),
        s.tach_counts_per_s,
        s.current_ma,
        {
            let names: Vec<_> = lab_core::protocol::host::status_names(s.status).collect();
            if names.is_empty() {
                "-".to_string()
            } else {
                names.join(",")
            }
        }
    )
}

/// Run `probe`.
pub fn run(args: Args) -> CliResult {
    use std::io::{IsTerminal, Write};
    let periods = args.periods.unwrap_or(if args.live { u32::MAX } else { 500 });
    let tty = std::io::stderr().is_terminal();
    let mut last_live: Option<Instant> = None;
    let mut ranges: [Option<(i32, i32)>; 2] = [None; 2];
    let path = args.device.to_string_lossy().into_owned();
    let mut port = DevicePort::open(&path, args.baud, Duration::from_millis(2), args.channels.as_deref())?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| CliError::Failed(format!("cannot install the signal handler: {e}")))?;
    }
    let clock = Instant::now();
    let now_us = || clock.elapsed().as_micros() as u64;
    let nonce = (std::process::id() as u16) | 1;
    let mut link = HostLink::new(LinkConfig { state_timeout_us: 200_000, ..LinkConfig::default() }, nonce, now_us());
    let mut decoder = Decoder::new();
    let io_err = |e: std::io::Error| CliError::Failed(format!("{path}: {e}"));
    let mut buf = [0u8; 1024];
    let mut answered = 0u32;
    let mut tick_intervals_us: Vec<f64> = Vec::new();
    let mut answer_us: Vec<f64> = Vec::new();
    let mut last_t_us: Option<(u32, u32)> = None;
    let mut stream_ended = false;
    let mut stop_sent_at: Option<u64> = None;
    loop {
        let poll = link.poll(now_us());
        if let Some(f) = poll.send {
            port.write_all(f.encode().as_bytes()).map_err(io_err)?;
        }
        if stop.load(Ordering::SeqCst) {
            link.stop(HostStop::Interrupted);
        }
        if link.is_stopped() && stop_sent_at.is_none() {
            for f in link.safe_stop_frames() {
                // Best effort: the port may be gone.
                let _ = port.write_all(f.encode().as_bytes());
            }
            stop_sent_at = Some(now_us());
        }
        if stream_ended || stop_sent_at.is_some_and(|t| now_us() - t > 100_000) {
            break;
        }
        let n = match port.read(&mut buf) {
            Ok(n) => n,
            Err(_) => {
                link.on_disconnect();
                stop_sent_at.get_or_insert(now_us());
                break;
            }
        };
        let results: Vec<_> = decoder.feed(&buf[..n]).collect();
        for r in results {
            let t = now_us();
            let ev = match r {
                Ok(f) => link.on_frame(&f, t),
                Err(e) => link.on_decode_error(&e, t),
            };
            match ev {
                LinkEvent::Connected(info) => {
                    if !args.json {
                        eprintln!(
                            "connected: {} bridge `{}`, protocol {}.{}, encoders {}/{} counts/rev, {} Hz, watchdog {} \
                             ticks, clamp {:.1} V of {:.1} V full scale",
                            info.device.id(),
                            info.firmware_id_str(),
                            info.version,
                            info.minor,
                            info.counts_per_rev[0],
                            info.counts_per_rev[1],
                            info.tick_hz,
                            info.watchdog_periods,
                            f64::from(info.max_voltage_mv) * 1e-3,
                            f64::from(info.full_scale_mv) * 1e-3
                        );
                    }
                }
                LinkEvent::State(sample) => {
                    let s = sample.state;
                    if s.has(lab_core::protocol::frame::status::STREAM_END) {
                        stream_ended = true;
                    }
                    if let Some((seq0, t0)) = last_t_us {
                        let periods = s.seq.wrapping_sub(seq0).max(1);
                        tick_intervals_us.push(f64::from(s.t_us.wrapping_sub(t0)) / f64::from(periods));
                    }
                    last_t_us = Some((s.seq, s.t_us));
                    for (r, c) in ranges.iter_mut().zip(s.encoder_counts) {
                        *r = Some(r.map_or((c, c), |(lo, hi)| (lo.min(c), hi.max(c))));
                    }
                    // 10 lines a second on a terminal (rewritten in place), one a second otherwise.
                    let every = Duration::from_millis(if tty { 100 } else { 1000 });
                    if args.live && !args.json && last_live.is_none_or(|t| t.elapsed() >= every) {
                        let cpr = link.info().map_or([1, 1], |i| i.counts_per_rev);
                        let line = live_line(&s, cpr);
                        let mut err = std::io::stderr().lock();
                        let _ = if tty { write!(err, "\r\x1b[K{line}") } else { writeln!(err, "{line}") };
                        let _ = err.flush();
                        last_live = Some(Instant::now());
                    }
                    if !link.is_stopped() {
                        let cmd = link.command(s.seq, 0.0, false, [0, 0, 40]);
                        port.write_all(cmd.encode().as_bytes()).map_err(io_err)?;
                        answer_us.push((now_us() - t) as f64);
                        answered += 1;
                        if answered >= periods {
                            link.stop(HostStop::Finished);
                        }
                    }
                }
                LinkEvent::SafeStop(_) | LinkEvent::Nothing => {}
            }
        }
    }
    if args.live && tty && !args.json {
        eprintln!();
    }
    let fault = link.fault();
    let c = *link.counters();
    let [i50, i99, imax] = quantiles(&mut tick_intervals_us);
    let [a50, a99, amax] = quantiles(&mut answer_us);
    let info = link.info().copied();
    if args.json {
        let v = serde_json::json!({
            "device": info.map(|i| i.device.id()), "firmware_id": info.map(|i| i.firmware_id_str().to_string()),
            "answered": answered, "states": c.states, "missed_periods": c.missed_periods,
            "decode_errors": c.decode_errors, "crc_errors": c.crc_errors, "out_of_order": c.out_of_order,
            "device_cmd_missing": c.device_cmd_missing, "device_cmd_late": c.device_cmd_late,
            "stream_ended": stream_ended, "fault": fault.map(|f| f.to_string()),
            "fault_is_error": fault.is_some_and(|f| f.is_error()),
            "bridge_tick_interval_us": {"p50": i50, "p99": i99, "max": imax},
            "host_answer_us": {"p50": a50, "p99": a99, "max": amax},
            "encoder_range": ranges.map(|r| r.map(|(lo, hi)| [lo, hi])),
        });
        crate::rig::print_json_report(&v);
    } else {
        eprintln!(
            "{} states ({} periods missed, {} decode errors of which {} CRC, {} out of order); the bridge reported \
             {} ticks without and {} with a late command",
            c.states,
            c.missed_periods,
            c.decode_errors,
            c.crc_errors,
            c.out_of_order,
            c.device_cmd_missing,
            c.device_cmd_late
        );
        eprintln!(
            "bridge tick interval p50/p99/max {i50:.0}/{i99:.0}/{imax:.0} µs; host answer p50/p99/max \
             {a50:.0}/{a99:.0}/{amax:.0} µs; stream end {}",
            if stream_ended { "confirmed" } else { "NOT confirmed" }
        );
        if let [Some((lo0, hi0)), Some((lo1, hi1))] = ranges {
            eprintln!("encoder ranges: enc0 {lo0}…{hi0}, enc1 {lo1}…{hi1} counts");
        }
    }
    match fault {
        Some(f) if f.is_error() => Err(CliError::Failed(format!("{path}: {f}"))),
        _ if !stream_ended => Err(CliError::Failed(format!("{path}: the bridge did not confirm the Stop"))),
        _ => Ok(()),
    }
}
