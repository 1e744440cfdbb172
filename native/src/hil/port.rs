//! A HIL card as the host's device port: an in-process bridge that speaks the lab's serial protocol.
//!
//! The host loop (`crate::rig`) talks to every device in the protocol's frames. For a HIL card the
//! "bridge" runs inside `lab-native`: a thread blocks in `hil_task_read` on the card's **hardware
//! clock** at 500 Hz (the card owns the period, as a bridge board does) and runs the bridge
//! firmware's own logic, `lab_core::protocol::Runner` (one-tick command delay, watchdog, fault latch,
//! voltage clamp), writing each tick's output to the card with `hil_write` and handing the State frame
//! to the host. The host's frames go into the same runner. So the run state machine, the safety layer,
//! calibration, recording, exit codes and timing report are those of the serial bridge, unchanged.
//!
//! Safety, in layers: the runner's watchdog (5 ticks without a command ⇒ 0 V, amplifier off); a Stop
//! or an amplifier-off command from the host is also written to the card at once, from the host's
//! thread, so a card whose task stopped delivering is still made safe within one period; a fault the
//! card reports (amplifier fault, stall error, a failed write) is answered from the bridge's thread in
//! the period that read it, before the host has heard of it; the card's
//! own **hardware watchdog** (`hil_watchdog_*`, expiration state 0 V and the enable line low) trips
//! 100 ms after the last tick if the whole process stalls; a read error writes the safe output before
//! it is reported; and dropping the port (every way out, and the panic hook) writes it again, stops the
//! task and closes the card.

use super::api::{Handle, HilApi, HARDWARE_CLOCK_0, INFINITE_SAMPLES};
use super::channels::Channels;
use crate::error::{CliError, CliResult};
use lab_core::protocol::bridge::{Output, Readings, DEVICE_FAULTS};
use lab_core::protocol::frame::{features, status, DeviceKind, Frame, Info};
use lab_core::protocol::{
    PlainDevice, Runner, RunnerEvent, RunnerHooks, DEFAULT_WATCHDOG_PERIODS, PROTOCOL_MINOR, PROTOCOL_VERSION, TICK_HZ,
};
use lab_core::systems::System;
use std::collections::VecDeque;
use std::ffi::CString;
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex, Weak};
use std::time::Duration;

/// The card's watchdog: it zeroes the outputs this long after the last tick's reload (s).
pub const HARDWARE_WATCHDOG_S: f64 = 0.1;
/// Samples the card's task buffers (2 s at 500 Hz).
const TASK_BUFFER_SAMPLES: u32 = 1000;

/// The in-process bridge's watchdog length (ticks): the protocol's 5, or `LAB_HIL_WATCHDOG_PERIODS`
/// (1–255) — for test suites on loaded machines, as `lab-native emulate --watchdog-periods` is.
fn bridge_watchdog_periods() -> CliResult<u8> {
    match std::env::var("LAB_HIL_WATCHDOG_PERIODS") {
        Err(_) => Ok(DEFAULT_WATCHDOG_PERIODS),
        Ok(v) => v.trim().parse::<u8>().ok().filter(|n| *n >= 1).ok_or_else(|| {
            CliError::Usage(format!("LAB_HIL_WATCHDOG_PERIODS must be a number of ticks in 1..=255, got `{v}`"))
        }),
    }
}

/// A `hil:CARD:ID` device name, parsed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HilSpec {
    /// Card type (`qube_servo2_usb`, `q2_usb`, `q8_usb`, …).
    pub card: String,
    /// Card identifier (`0` for the first).
    pub id: String,
}

impl HilSpec {
    /// `hil:CARD:ID` → the spec; other names → None; a malformed `hil:` name → an error.
    pub fn parse(device: &str) -> CliResult<Option<Self>> {
        let Some(rest) = device.strip_prefix("hil:") else { return Ok(None) };
        let mut parts = rest.split(':');
        match (parts.next(), parts.next(), parts.next()) {
            (Some(card), id, None)
                if !card.is_empty() && card.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') =>
            {
                let id = id.unwrap_or("0");
                if id.is_empty() || id.contains('\0') {
                    return Err(CliError::Usage(format!(
                        "--device {device}: empty card identifier (e.g. hil:{card}:0)"
                    )));
                }
                Ok(Some(Self { card: card.to_string(), id: id.to_string() }))
            }
            _ => Err(CliError::Usage(format!(
                "--device {device}: expected hil:CARD:ID, e.g. hil:qube_servo2_usb:0 or hil:q2_usb:0"
            ))),
        }
    }
}

/// Handles shared by the host thread, the bridge thread and the panic hook.
struct Shared {
    api: HilApi,
    card: Handle,
    task: Handle,
    channels: Channels,
    full_scale_mv: u16,
    runner: Mutex<Runner<PlainDevice>>,
    /// Serialises the writes to the card (bridge thread, host thread, panic hook).
    card_lock: Mutex<()>,
    stop: AtomicBool,
    /// The card is closed: nothing may be written any more.
    closed: AtomicBool,
    watchdog: bool,
}

// SAFETY: the card and task handles are plain values Quanser's library accepts from any thread; every
// write goes through `card_lock`, and the task is read by the bridge thread only.
unsafe impl Send for Shared {}
// SAFETY: as above.
unsafe impl Sync for Shared {}

impl Shared {
    /// Write `out` to the card: the motor voltage (through the amplifier's gain), the enable line and
    /// the LED.
    fn write_output(&self, out: &Output) -> i32 {
        let _guard = self.card_lock.lock().unwrap_or_else(|e| e.into_inner());
        self.write_locked(out)
    }

    /// [`write_output`](Self::write_output) with `card_lock` held by the caller.
    fn write_locked(&self, out: &Output) -> i32 {
        if self.closed.load(Ordering::SeqCst) {
            return 0;
        }
        let ch = &self.channels;
        let motor_v = out.voltage_v(self.full_scale_mv);
        let dac = (motor_v / ch.amplifier_gain).clamp(-ch.output_limit_v, ch.output_limit_v);
        let analog = [ch.motor_output];
        let analog_v = [dac];
        // Fixed arrays with counts: no allocation on the 500 Hz path or in the panic hook.
        let (digital, n_digital) = (ch.enable_output.map_or([0], |d| [d]), u32::from(ch.enable_output.is_some()));
        let digital_v = [i8::from(out.amp_enable)];
        let (other, n_other) = (ch.led_outputs.unwrap_or([0; 3]), if ch.led_outputs.is_some() { 3 } else { 0 });
        let other_v = out.led_rgb.map(|c| f64::from(c) / 255.0);
        // SAFETY: every pointer points to an array of the count passed with it (or is unused with a
        // count of 0); the card handle is open until `Drop` (which takes `card_lock` last).
        unsafe {
            (self.api.write)(
                self.card,
                analog.as_ptr(),
                1,
                std::ptr::null(),
                0,
                digital.as_ptr(),
                n_digital,
                other.as_ptr(),
                n_other,
                analog_v.as_ptr(),
                std::ptr::null(),
                digital_v.as_ptr(),
                other_v.as_ptr(),
            )
        }
    }

    /// 0 V, amplifier off (LED dim red: stopped).
    const SAFE: Output = Output { duty: 0, amp_enable: false, led_rgb: [60, 0, 0] };

    fn write_safe(&self) -> i32 {
        self.write_output(&Self::SAFE)
    }
}

/// The most recent open port, for the panic hook.
static PANIC_PORT: Mutex<Option<Weak<Shared>>> = Mutex::new(None);
static PANIC_HOOK: std::sync::Once = std::sync::Once::new();

fn install_panic_hook() {
    PANIC_HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            // The card first, before the (possibly slow) message and backtrace. Never blocks: a thread
            // that panicked while writing to the card still holds its lock (and wrote nothing unsafe).
            if let Ok(slot) = PANIC_PORT.try_lock() {
                if let Some(shared) = slot.as_ref().and_then(Weak::upgrade) {
                    if let Ok(_guard) = shared.card_lock.try_lock() {
                        shared.write_locked(&Shared::SAFE);
                    }
                }
            }
            previous(info);
        }));
    });
}

/// The open card (module docs).
pub struct HilPort {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
    from_bridge: Receiver<Result<Vec<u8>, String>>,
    pending: VecDeque<u8>,
    read_timeout: Duration,
    name: String,
}

impl std::fmt::Debug for HilPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HilPort").field("name", &self.name).finish()
    }
}

/// The sample layout of the task: which buffers hold which input.
struct Layout {
    analog: Vec<u32>,
    encoders: [u32; 2],
    digital: Vec<u32>,
    other: Vec<u32>,
}

impl Layout {
    fn of(ch: &Channels) -> Self {
        let digital =
            [ch.amp_fault_input, ch.stall_detected_input, ch.stall_error_input].into_iter().flatten().collect();
        Self {
            analog: ch.current_input.into_iter().collect(),
            encoders: ch.encoders,
            digital,
            other: ch.tach_input.into_iter().collect(),
        }
    }
}

impl HilPort {
    /// Open `spec` with the channel map `channels`; `read_timeout` bounds each [`read`](Self::read).
    pub fn open(spec: &HilSpec, channels: Channels, read_timeout: Duration) -> CliResult<Self> {
        let api = HilApi::load_default().map_err(CliError::Failed)?;
        let name = format!("hil:{}:{}", spec.card, spec.id);
        let fail = |what: &str, api: &HilApi, code: i32| {
            CliError::Failed(format!("{name}: {what} failed: {}", api.error_text(code)))
        };
        let (card_type, card_id) = (
            CString::new(spec.card.as_str()).map_err(|_| CliError::Usage(format!("{name}: bad card type")))?,
            CString::new(spec.id.as_str()).map_err(|_| CliError::Usage(format!("{name}: bad card identifier")))?,
        );
        let mut card: Handle = std::ptr::null_mut();
        // SAFETY: both strings are NUL-terminated and `card` is a valid out-pointer.
        let r = unsafe { (api.open)(card_type.as_ptr(), card_id.as_ptr(), &mut card) };
        if r < 0 || card.is_null() {
            return Err(CliError::Failed(format!(
                "{name}: cannot open the card: {} (is it plugged in and powered? `{}` loaded)",
                api.error_text(r),
                api.path
            )));
        }
        // From here on, `guard` closes the card on every error path.
        struct CardGuard<'a>(&'a HilApi, Handle, bool);
        impl Drop for CardGuard<'_> {
            fn drop(&mut self) {
                if self.2 {
                    // SAFETY: the card is open and owned by this guard.
                    unsafe { (self.0.close)(self.1) };
                }
            }
        }
        let mut guard = CardGuard(&api, card, true);
        let enc = channels.encoders;
        let zeros = [0i32; 2];
        // SAFETY: two channels, two counts.
        let r = unsafe { (api.set_encoder_counts)(card, enc.as_ptr(), 2, zeros.as_ptr()) };
        if r < 0 {
            return Err(fail("zeroing the encoders", &api, r));
        }
        // The card's watchdog: 0 V and the enable line low when it expires (not every card has one).
        let motor = [channels.motor_output];
        let zero_v = [0.0f64];
        let mut watchdog = true;
        // SAFETY: one channel with one value each; the digital states are 4-byte enums (0 = low).
        unsafe {
            watchdog &= (api.watchdog_set_analog_expiration_state)(card, motor.as_ptr(), 1, zero_v.as_ptr()) >= 0;
            if let Some(en) = channels.enable_output {
                let low = [0u32];
                watchdog &= (api.watchdog_set_digital_expiration_state)(card, [en].as_ptr(), 1, low.as_ptr()) >= 0;
            }
            let _ = (api.watchdog_clear)(card);
            watchdog = watchdog && (api.watchdog_start)(card, HARDWARE_WATCHDOG_S) >= 0;
        }
        if !watchdog {
            eprintln!(
                "lab-native: warning: {name} has no usable hardware watchdog; the in-process bridge's watchdog and \
                 the host's safety layer remain"
            );
        }
        let layout = Layout::of(&channels);
        let mut task: Handle = std::ptr::null_mut();
        let ptr = |v: &Vec<u32>| if v.is_empty() { std::ptr::null() } else { v.as_ptr() };
        // SAFETY: each channel list with its length; `task` is a valid out-pointer.
        let r = unsafe {
            (api.task_create_reader)(
                card,
                TASK_BUFFER_SAMPLES,
                ptr(&layout.analog),
                layout.analog.len() as u32,
                layout.encoders.as_ptr(),
                2,
                ptr(&layout.digital),
                layout.digital.len() as u32,
                ptr(&layout.other),
                layout.other.len() as u32,
                &mut task,
            )
        };
        if r < 0 || task.is_null() {
            return Err(fail("creating the 500 Hz reader task", &api, r));
        }
        // SAFETY: the task was just created on this card.
        let r = unsafe { (api.task_start)(task, HARDWARE_CLOCK_0, f64::from(TICK_HZ), INFINITE_SAMPLES) };
        if r < 0 {
            // SAFETY: as above.
            unsafe { (api.task_delete)(task) };
            return Err(fail("starting the reader task on the card's clock", &api, r));
        }
        guard.2 = false;
        drop(guard);

        let max_motor_mv = (channels.max_motor_v() * 1000.0).round().clamp(1.0, 65_535.0) as u16;
        let limit_mv = (lab_core::systems::AnalyticModel::default_for(channels.system).motor().voltage_limit_v * 1000.0)
            .round() as u16;
        let mut feats = 0;
        for (present, f) in [
            (channels.tach_input.is_some(), features::TACHOMETER),
            (channels.current_input.is_some(), features::MOTOR_CURRENT),
            (channels.led_outputs.is_some(), features::RGB_LED),
            (channels.amp_fault_input.is_some(), features::AMP_FAULT),
            (channels.stall_error_input.is_some(), features::STALL),
        ] {
            if present {
                feats |= f;
            }
        }
        let (firmware_id_len, firmware_id) = Info::make_firmware_id(&format!("lab-native {name}"));
        let info = Info {
            version: PROTOCOL_VERSION,
            nonce: 0,
            minor: PROTOCOL_MINOR,
            device: match channels.system {
                System::Furuta => DeviceKind::Furuta,
                System::Cartpole => DeviceKind::Cartpole,
            },
            features: feats,
            counts_per_rev: channels.counts_per_rev,
            travel_um_per_rev: channels.travel_um_per_rev,
            tick_hz: TICK_HZ,
            watchdog_periods: bridge_watchdog_periods()?,
            max_voltage_mv: limit_mv.min(max_motor_mv),
            full_scale_mv: max_motor_mv,
            firmware_id_len,
            firmware_id,
        };
        let shared = Arc::new(Shared {
            api,
            card,
            task,
            channels,
            full_scale_mv: max_motor_mv,
            runner: Mutex::new(Runner::new(info, PlainDevice)),
            card_lock: Mutex::new(()),
            stop: AtomicBool::new(false),
            closed: AtomicBool::new(false),
            watchdog,
        });
        shared.write_safe();
        install_panic_hook();
        *PANIC_PORT.lock().unwrap_or_else(|e| e.into_inner()) = Some(Arc::downgrade(&shared));
        let (tx, rx) = mpsc::channel();
        // The boot Info goes first, before anything the host's Hello gets back.
        let boot = shared.runner.lock().unwrap_or_else(|e| e.into_inner()).boot_bytes().as_bytes().to_vec();
        let thread_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("hil-bridge".into())
            .spawn(move || bridge_loop(&thread_shared, &layout, &tx))
            .map_err(|e| CliError::Failed(format!("{name}: cannot start the bridge thread: {e}")))?;
        Ok(Self { shared, thread: Some(thread), from_bridge: rx, pending: VecDeque::from(boot), read_timeout, name })
    }

    /// What the bridge sent, within the read timeout: `Ok(0)` on timeout, `Err` when the card failed
    /// (the safe output was written first) or the bridge ended.
    pub fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.pending.is_empty() {
            match self.from_bridge.recv_timeout(self.read_timeout) {
                Ok(Ok(bytes)) => self.pending.extend(bytes),
                Ok(Err(message)) => {
                    eprintln!("lab-native: {}: {message}", self.name);
                    return Err(io::Error::other(message));
                }
                Err(RecvTimeoutError::Timeout) => return Ok(0),
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(io::Error::new(io::ErrorKind::UnexpectedEof, "the HIL bridge thread ended"))
                }
            }
        }
        let n = buf.len().min(self.pending.len());
        for (b, p) in buf.iter_mut().zip(self.pending.drain(..n)) {
            *b = p;
        }
        Ok(n)
    }

    /// Hand the host's bytes to the bridge. A Stop or an amplifier-off command is also written to the
    /// card at once.
    pub fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        struct Hooks {
            replies: Vec<u8>,
            safe_now: bool,
        }
        impl RunnerHooks for Hooks {
            type Error = std::convert::Infallible;
            fn event(&mut self, event: RunnerEvent<'_>) -> Result<(), Self::Error> {
                if let RunnerEvent::Handled { frame, reply, .. } = event {
                    if let Some(r) = reply {
                        self.replies.extend_from_slice(r.as_bytes());
                    }
                    match frame {
                        Frame::Stop => self.safe_now = true,
                        Frame::Command(c) if !c.amp_enable() => self.safe_now = true,
                        _ => {}
                    }
                }
                Ok(())
            }
        }
        let mut hooks = Hooks { replies: Vec::new(), safe_now: false };
        {
            let mut runner = self.shared.runner.lock().unwrap_or_else(|e| e.into_inner());
            let _ = runner.feed(bytes, &mut hooks);
        }
        self.pending.extend(hooks.replies);
        if hooks.safe_now {
            let r = self.shared.write_safe();
            if r < 0 {
                return Err(io::Error::other(format!("hil_write: {}", self.shared.api.error_text(r))));
            }
        }
        Ok(())
    }
}

/// The in-process bridge: one card sample per tick of the card's clock (module docs).
fn bridge_loop(shared: &Shared, layout: &Layout, to_host: &Sender<Result<Vec<u8>, String>>) {
    let mut analog = vec![0.0f64; layout.analog.len()];
    let mut encoders = [0i32; 2];
    let mut digital = vec![0i8; layout.digital.len()];
    let mut other = vec![0.0f64; layout.other.len()];
    let ch = &shared.channels;
    let mut tick: u64 = 0;
    let ptr_f = |v: &mut Vec<f64>| if v.is_empty() { std::ptr::null_mut() } else { v.as_mut_ptr() };
    loop {
        if shared.stop.load(Ordering::SeqCst) {
            return;
        }
        // SAFETY: each buffer holds one sample of its channel list; the task lives until `Drop`
        // stops it and joins this thread.
        let n = unsafe {
            (shared.api.task_read)(
                shared.task,
                1,
                ptr_f(&mut analog),
                encoders.as_mut_ptr(),
                if digital.is_empty() { std::ptr::null_mut() } else { digital.as_mut_ptr() },
                ptr_f(&mut other),
            )
        };
        if shared.stop.load(Ordering::SeqCst) {
            return;
        }
        if n <= 0 {
            shared.write_safe();
            let why = if n == 0 {
                "the card's task stopped delivering samples".to_string()
            } else {
                format!("reading the card failed: {}", shared.api.error_text(n))
            };
            let _ = to_host.send(Err(format!("{why}; wrote 0 V, amplifier off")));
            return;
        }
        let bit = |line: Option<u32>| {
            line.and_then(|l| layout.digital.iter().position(|&d| d == l)).is_some_and(|i| digital[i] != 0)
        };
        let mut flags = 0;
        if bit(ch.amp_fault_input) {
            flags |= status::AMP_FAULT;
        }
        if bit(ch.stall_error_input) {
            flags |= status::STALL;
        }
        let readings = Readings {
            encoder_counts: encoders,
            tach_counts_per_s: other.first().map_or(0, |v| v.round().clamp(-8.0e6, 8.0e6) as i32),
            current_ma: analog.first().map_or(0, |a| (a * 1000.0).round().clamp(-32768.0, 32767.0) as i16),
            flags,
        };
        let wire = {
            let mut runner = shared.runner.lock().unwrap_or_else(|e| e.into_inner());
            let out = runner.begin_tick();
            let w = shared.write_output(&out);
            let mut readings = readings;
            if w < 0 {
                readings.flags |= status::DEVICE_ERROR;
            }
            if shared.watchdog {
                // SAFETY: the card is open; reload returns 0 when the watchdog had expired.
                let r = unsafe { (shared.api.watchdog_reload)(shared.card) };
                if r == 0 {
                    // The card zeroed its outputs: a fault until the host stops.
                    readings.flags |= status::DEVICE_ERROR;
                }
            }
            let t_us = (tick * 1_000_000 / u64::from(TICK_HZ)) as u32;
            let wire = runner.end_tick(&readings, t_us, false).map(|(_, wire)| wire.as_bytes().to_vec());
            (wire, readings.flags & DEVICE_FAULTS != 0)
        };
        let (wire, faulted) = wire;
        if faulted {
            // The runner has latched the fault and holds the safe output from the next tick on; a card
            // is read before it is written, so write it now, in this period, rather than leave the
            // pre-fault command on the card until then or until the host's Stop comes back (which, on a
            // loaded machine, took longer than the 2 ms period).
            shared.write_safe();
        }
        tick += 1;
        if let Some(bytes) = wire {
            if to_host.send(Ok(bytes)).is_err() {
                shared.write_safe();
                return;
            }
        }
    }
}

impl Drop for HilPort {
    fn drop(&mut self) {
        let s = &self.shared;
        s.stop.store(true, Ordering::SeqCst);
        s.write_safe();
        // SAFETY: the task and card are open; stopping the task releases a blocked `hil_task_read`.
        unsafe {
            (s.api.task_stop)(s.task);
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        // The panic hook may still reach the card through its weak reference: it takes `card_lock`,
        // held here until the card is closed.
        let _guard = s.card_lock.lock().unwrap_or_else(|e| e.into_inner());
        // SAFETY: the bridge thread has ended, so nothing else uses the task or the card.
        unsafe {
            if s.watchdog {
                (s.api.watchdog_stop)(s.card);
            }
            (s.api.task_delete)(s.task);
            (s.api.close)(s.card);
        }
        s.closed.store(true, Ordering::SeqCst);
    }
}
