//! Messages between the page and the rig worker (`web/rig-worker`), which runs the host's loop on
//! the real rig over Web Serial (or, in the browser tests only, over a WebSocket relay to the
//! emulator). A message to the worker is a [`RigRequest`]; the worker answers with [`RigResponse`]s.

use serde::{Deserialize, Serialize};

/// The bridge's USB vendor id (pid.codes, `firmware/qube-bridge/src/usb.rs`).
pub const BRIDGE_USB_VENDOR_ID: u16 = 0x1209;
/// The bridge's USB product id.
pub const BRIDGE_USB_PRODUCT_ID: u16 = 0x0001;

/// How the worker reaches the bridge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RigTransport {
    /// Web Serial: the port the user granted on the page (matched by its USB ids).
    Serial,
    /// A WebSocket relay to the emulator's pty (`?rig-relay=ws://…`, the browser tests only).
    Relay {
        /// The relay's URL.
        url: String,
    },
}

/// What the page asks the rig worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum RigRequest {
    /// Connect, handshake, calibrate (unless skipped) and run the policy.
    Start {
        /// How to reach the bridge.
        transport: RigTransport,
        /// `furuta` or `cartpole`.
        system: String,
        /// The controller's model file (the format `lab-native` loads); `None`: the analytic model.
        model: Option<String>,
        /// The model's name, for the panel and the recording.
        model_name: String,
        /// The page's gains (`ControlGains` as JSON): swing-up and balance as set in the page.
        gains: String,
        /// The voltage limit the user confirmed (V).
        voltage_limit_v: f64,
        /// `swingup` or `excite`.
        policy: String,
        /// Calibrate first (else trust the counters).
        calibrate: bool,
        /// Stop after this long running the policy (s).
        duration_s: Option<f64>,
        /// Keep the run's rows as a data set.
        record: bool,
        /// The excite policy's seed.
        seed: u64,
        /// The browser tests only (with the relay): no State frame for this long stops the run (ms;
        /// the protocol's 20 ms when `None`), as `lab-native --state-timeout-ms` on a loaded machine.
        #[serde(default)]
        state_timeout_ms: Option<f64>,
        /// The browser tests only (with the relay): a fault to provoke, as `lab-native --test-hook`:
        /// `nan@S` (a NaN velocity in the state from S s into the run) or `panic@S` (the rig worker
        /// panics S s into the run).
        #[serde(default)]
        test_hook: Option<String>,
    },
    /// Live gains: the page's swing-up, balance and capture gains (`ControlGains` as JSON) changed
    /// during the run. The run's safety limits (the confirmed voltage limit) and feedback conditioning
    /// stay those it started with.
    Gains {
        /// The page's gains as JSON.
        gains: String,
    },
    /// Stop now: 0 V with the amplifier off, then Stop.
    Stop {
        /// Why (shown on the page): `button`, `space`, `hidden tab`, `page closed`…
        reason: String,
    },
}

/// What the rig worker tells the page.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum RigResponse {
    /// The transport is open; the handshake runs.
    Opened {
        /// What was opened.
        what: String,
    },
    /// The bridge answered.
    Connected {
        /// Its firmware id.
        firmware: String,
        /// Tick rate (Hz).
        tick_hz: u16,
        /// Watchdog (ticks).
        watchdog_periods: u8,
        /// The bridge's clamp (V).
        max_voltage_v: f64,
    },
    /// A few times a second while running.
    Status(RigStatus),
    /// A batch of states for the 3D view and the plots: `[t, q0, q1, dq0, dq1, voltage]` per period.
    States {
        /// Six numbers per period.
        rows: Vec<f64>,
    },
    /// The run stopped (the safe command and Stop were sent, unless nothing could be sent).
    Stopped {
        /// Short code (`finished`, `stopped`, `device-fault`, `timeout`, `bad-frames`, `disconnected`…).
        code: String,
        /// The reason in words.
        reason: String,
        /// The safe frames were written.
        sent: bool,
        /// The bridge confirmed with its last State frame.
        confirmed: bool,
        /// The final status.
        status: RigStatus,
    },
    /// The run's recording as a data set (CSV in the lab's format).
    Recording {
        /// The CSV text.
        csv: String,
        /// Rows.
        rows: usize,
    },
    /// Something the page should show that does not stop the run (gains the run refused).
    Notice {
        /// What.
        message: String,
    },
    /// Something went wrong before the run could start.
    Error {
        /// What.
        message: String,
    },
}

/// The run's state and the loop's timing, as the CLI's status line and report show them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RigStatus {
    /// `handshake`, `calibrating`, `running`, `stopped`.
    pub phase: String,
    /// Calibration step 1–4 (0 otherwise) and its name.
    pub calibration_step: u8,
    /// The step's or the mode's name (`seek +end`, `swing-up`, `balance`…).
    pub mode: String,
    /// Time running the policy (s).
    pub t_s: f64,
    /// Calibrated positions (running only).
    pub q: [f64; 2],
    /// Velocities.
    pub dq: [f64; 2],
    /// The last command (V).
    pub voltage_v: f64,
    /// Pendulum energy and its target (J), running only.
    pub energy_j: Option<[f64; 2]>,
    /// Balancing now.
    pub balancing: bool,
    /// Time in balance (s).
    pub balance_s: f64,
    /// Loop latency p50 (µs): State bytes in to the command written.
    pub latency_p50_us: f64,
    /// Loop latency p99 (µs).
    pub latency_p99_us: f64,
    /// Loop latency maximum (µs).
    pub latency_max_us: f64,
    /// Commands written more than one period after their State frame.
    pub deadline_misses: u64,
    /// State frames accepted.
    pub states: u64,
    /// Periods lost (sequence gaps).
    pub missed_periods: u64,
    /// Undecodable segments.
    pub decode_errors: u64,
    /// Ticks the bridge had no fresh command (`CMD_MISSING`).
    pub cmd_missing: u64,
    /// Commands the bridge applied one period late (`CMD_LATE`).
    pub cmd_late: u64,
    /// Rows recorded.
    pub recorded: usize,
    /// Live gain changes the run took.
    pub gains_updates: u64,
}
