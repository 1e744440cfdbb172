//! Recording on the rig, incrementally, in the lab's data-set format (`docs/formats.md`).
//!
//! The comments and the header are written in one `write` when the run starts; then every period one
//! complete line (`lab_core::dataset::CsvRowWriter::row`, newline included) is written with a single
//! `write` call on an unbuffered file, right after the command went out. The kernel has each line as
//! soon as the call returns, so a crash or `kill -9` of the host loses at most the period being
//! processed and never leaves a partial line: the file always parses with `Dataset::from_csv`. (A
//! power failure can lose what the page cache held; the file is `fsync`ed at the end of the run.)
//!
//! The file is created when the run gets connected, not before: a run that never connected (no
//! port, wrong device) leaves the path as it was. An existing file is never replaced unless the user
//! asked for it (`--force`); without it the run is refused before anything is opened. The file at
//! the path is the live recording (`tail -f` works, and after `kill -9` it holds every line written).
//!
//! Columns: the required `t, q0, q1, dq0, dq1, ddq0, ddq1, tau0, tau1` — calibrated positions,
//! filtered-difference velocities and accelerations (the host's online estimate, as `simulate
//! --sensor --filter online` gives), and the motor force the host computes from the voltage in force
//! during the period and the measured velocity, `τ = [a V − b q̇_a, 0]` (0 with the amplifier off) —
//! then `voltage` (the command sent at this sample, 0 when safe), `voltage_applied` (the command in force
//! during the period starting at this sample: the bridge's `applied_seq`, after its duty rounding and
//! clamp; 0 with the amplifier off), `mode`, `seq` (the State frame's sequence number), `status` (its
//! status bits), `enc0`, `enc1` (unwrapped raw counts). `t` is `(seq − seq₀) · T` from the start of
//! the run (after calibration), so lost frames leave gaps.

use crate::error::{CliError, CliResult};
use lab_core::dataset::{columns, CsvRowWriter, Sample};
use lab_core::protocol::frame::{status, Command, Info};
use lab_core::protocol::host::Sample as LinkSample;
use lab_core::rig::host_step::applied_voltage_v;
use lab_core::rig::RowData;
use lab_core::systems::MotorModel;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The extra columns, in order.
pub const EXTRA_COLUMNS: [&str; 7] =
    [columns::VOLTAGE, columns::VOLTAGE_APPLIED, columns::MODE, columns::SEQ, "status", "enc0", "enc1"];

/// Commands remembered to find the one in force (`applied_seq` is normally the previous frame's).
const SENT_RING: usize = 16;

/// The recorder (module docs).
pub struct Recorder {
    /// The file, once the run got connected.
    file: Option<File>,
    path: PathBuf,
    writer: CsvRowWriter<2>,
    rows: u64,
    started: bool,
    motor: MotorModel,
    /// The bridge's Info (its voltage limit and full scale), from `start`.
    info: Option<Info>,
    sent: [(u32, i16, bool); SENT_RING],
    sent_next: usize,
}

impl Recorder {
    /// A recorder for `path`; the file is created by [`start`](Self::start), when the run is
    /// connected. An existing file is refused unless `force`.
    pub fn create(path: &Path, force: bool) -> CliResult<Self> {
        if path.exists() && !force {
            return Err(CliError::Usage(format!(
                "{} exists: pass --force to replace it with the new recording (nothing was opened)",
                path.display()
            )));
        }
        if path.is_dir() {
            return Err(CliError::Usage(format!("{} is a directory, not a file to record to", path.display())));
        }
        Ok(Self {
            file: None,
            path: path.to_path_buf(),
            writer: CsvRowWriter::new(&EXTRA_COLUMNS),
            rows: 0,
            started: false,
            motor: MotorModel { force_per_volt: 0.0, back_emf_damping: 0.0, voltage_limit_v: 0.0 },
            info: None,
            sent: [(u32::MAX, 0, false); SENT_RING],
            sent_next: 0,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the header was written (the run got connected).
    pub fn started(&self) -> bool {
        self.started
    }

    /// Rows written.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Write the comments (`key=value` lines) and the header, for a rig with this bridge and motor.
    pub fn start(&mut self, comments: &[String], info: &Info, motor: MotorModel) -> std::io::Result<()> {
        self.motor = motor;
        self.info = Some(*info);
        let mut text = String::new();
        for c in comments {
            text.push_str("# ");
            text.push_str(c);
            text.push('\n');
        }
        text.push_str(&self.writer.header());
        let mut file = File::create(&self.path)?;
        file.write_all(text.as_bytes())?;
        self.file = Some(file);
        self.started = true;
        Ok(())
    }

    /// Remember a command as sent (to fill `voltage_applied` when the bridge reports it in force).
    pub fn note_sent(&mut self, cmd: &Command) {
        self.sent[self.sent_next] = (cmd.seq, cmd.motor, cmd.amp_enable());
        self.sent_next = (self.sent_next + 1) % SENT_RING;
    }

    /// Write the row of one sample: `row` from the session, `sample` the State frame, `sent` the command
    /// that answered it. One `write` call per line.
    pub fn write(&mut self, row: &RowData, sample: &LinkSample, sent: &Command) -> std::io::Result<()> {
        if !self.started {
            return Ok(());
        }
        let st = sample.state;
        let applied_v = self.info.map_or(0.0, |info| applied_voltage_v(&self.sent, &st, &info));
        let voltage = if sent.amp_enable() { f64::from(sent.motor) * 1e-3 } else { 0.0 };
        let tau0 = if st.has(status::AMP_ENABLED) { self.motor.force(applied_v, row.dq[0]) } else { 0.0 };
        let s = Sample { t: row.t_s, q: row.q, dq: row.dq, ddq: row.ddq, tau: [tau0, 0.0] };
        let extras = [
            voltage,
            applied_v,
            row.mode_code,
            f64::from(st.seq),
            f64::from(st.status),
            sample.position_counts[0] as f64,
            sample.position_counts[1] as f64,
        ];
        let line = self.writer.row(&s, &extras);
        if let Some(f) = &mut self.file {
            f.write_all(line.as_bytes())?;
        }
        self.rows += 1;
        Ok(())
    }

    /// At the end of the run: sync a recording that started to disk (one that never started was never
    /// created).
    pub fn finish(&mut self) -> CliResult {
        match self.file.take() {
            Some(f) => f.sync_all().map_err(|e| CliError::io(&self.path, e)),
            None => Ok(()),
        }
    }
}
