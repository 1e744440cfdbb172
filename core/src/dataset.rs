//! The lab's trajectory data set: a CSV format shared by the simulator, the rig, training and the
//! browser (documented in `docs/formats.md`).
//!
//! Header (for `N` degrees of freedom; the lab's systems have `N = 2`):
//! `t,q0,…,q{N−1},dq0,…,dq{N−1},ddq0,…,ddq{N−1},tau0,…,tau{N−1}` — SI units and radians; `tau` is the
//! generalised motor force after back-EMF (the passive joint's column is 0). Any further columns
//! (`voltage`, `mode`, `seq`, true decomposition columns, …) are kept by name as [`ExtraColumn`]s and
//! ignored by readers that do not know them; a value in an extra column that is not a number is
//! read as NaN rather than failing the file. Lines starting with `#` are comments (provenance such
//! as `# system=furuta`), blank lines are skipped, columns may come in any order.

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt::{self, Write as _};

/// Canonical names of the optional extra columns (documented in `docs/formats.md`). Readers ignore
/// columns they do not know; writers should use these names for these meanings.
pub mod columns {
    use alloc::format;
    use alloc::string::String;

    /// Voltage command issued at this sample (V).
    pub const VOLTAGE: &str = "voltage";
    /// Voltage that drove the period starting at this sample, after delay and clamp (V).
    pub const VOLTAGE_APPLIED: &str = "voltage_applied";
    /// Controller mode code (see [`MODE_OPEN_LOOP`] …).
    pub const MODE: &str = "mode";
    /// Period / frame sequence number (integer).
    pub const SEQ: &str = "seq";
    /// 1 while the active joint touches a hard stop or track end, else 0.
    pub const CONTACT: &str = "contact";
    /// Prefix of the true positions when the required columns hold measurements (`true_q0`, …).
    pub const TRUE_Q: &str = "true_q";
    /// Prefix of the true velocities.
    pub const TRUE_DQ: &str = "true_dq";
    /// Prefix of the true accelerations.
    pub const TRUE_DDQ: &str = "true_ddq";
    /// Prefix of the true motor forces.
    pub const TRUE_TAU: &str = "true_tau";
    /// Prefix of the true inertial force `H q̈`.
    pub const TRUE_INERTIAL: &str = "true_inertial";
    /// Prefix of the true Coriolis/centrifugal force `c`.
    pub const TRUE_CORIOLIS: &str = "true_coriolis";
    /// Prefix of the true gravitational force `g = ∂V/∂q`.
    pub const TRUE_GRAVITY: &str = "true_gravity";
    /// Prefix of the true friction force `τ_f` acting on the system (model friction plus stiction).
    pub const TRUE_FRICTION: &str = "true_friction";
    /// Prefix of the true forces no model has (cable spring, stop contact).
    pub const TRUE_EXTERNAL: &str = "true_external";
    /// True kinetic energy `T` (J).
    pub const TRUE_KINETIC: &str = "true_kinetic";
    /// True potential energy `V` (J).
    pub const TRUE_POTENTIAL: &str = "true_potential";

    /// `mode` code: open loop (constant or scripted voltage, or no controller).
    pub const MODE_OPEN_LOOP: f64 = 0.0;
    /// `mode` code: energy-based swing-up.
    pub const MODE_SWING_UP: f64 = 1.0;
    /// `mode` code: balance (linear state feedback about upright).
    pub const MODE_BALANCE: f64 = 2.0;
    /// `mode` code: stopped by the safety layer (0 V).
    pub const MODE_STOPPED: f64 = 3.0;

    /// The per-joint column name `prefix{i}`, e.g. `indexed(TRUE_GRAVITY, 1) == "true_gravity1"`.
    pub fn indexed(prefix: &str, i: usize) -> String {
        format!("{prefix}{i}")
    }
}

/// One sample: time, configuration, velocity, acceleration and motor force.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample<const N: usize> {
    /// Time (s).
    pub t: f64,
    /// Generalised positions.
    pub q: [f64; N],
    /// Generalised velocities.
    pub dq: [f64; N],
    /// Generalised accelerations.
    pub ddq: [f64; N],
    /// Generalised motor forces after back-EMF (passive joints: 0).
    pub tau: [f64; N],
}

/// A named column beyond the required ones, one value per sample.
#[derive(Clone, Debug, PartialEq)]
pub struct ExtraColumn {
    /// Column name from the header.
    pub name: String,
    /// Values, NaN where the cell was not a number.
    pub values: Vec<f64>,
}

/// A trajectory data set.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Dataset<const N: usize> {
    /// Samples in file order.
    pub samples: Vec<Sample<N>>,
    /// Extra columns, each with one value per sample.
    pub extras: Vec<ExtraColumn>,
    /// Comment lines (without the leading `#` and surrounding spaces), e.g. `system=furuta`.
    pub comments: Vec<String>,
}

/// What is wrong with a data-set text, and where.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DatasetError {
    /// 1-based line number in the text (0 when the problem is not tied to a line).
    pub line: usize,
    /// The column concerned, if any.
    pub column: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for DatasetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "line {}", self.line)?;
            if let Some(c) = &self.column {
                write!(f, ", column `{c}`")?;
            }
            write!(f, ": ")?;
        } else if let Some(c) = &self.column {
            write!(f, "column `{c}`: ")?;
        }
        f.write_str(&self.message)
    }
}

#[cfg(feature = "std")]
impl std::error::Error for DatasetError {}

/// The required column names for `N` DoF, in canonical order.
pub fn required_columns(n: usize) -> Vec<String> {
    let mut cols = Vec::with_capacity(1 + 4 * n);
    cols.push("t".to_string());
    for prefix in ["q", "dq", "ddq", "tau"] {
        for i in 0..n {
            cols.push(format!("{prefix}{i}"));
        }
    }
    cols
}

/// Format a number so that parsing it back gives the same `f64` (shortest round-trip digits).
pub fn format_number(out: &mut String, x: f64) {
    if x.is_nan() {
        out.push_str("NaN");
    } else {
        let _ = write!(out, "{x:?}");
    }
}

/// Writes a data set one row at a time (for incremental recording: each row is a complete line).
#[derive(Clone, Debug)]
pub struct CsvRowWriter<const N: usize> {
    extra_names: Vec<String>,
}

impl<const N: usize> CsvRowWriter<N> {
    /// A writer for rows with the given extra columns.
    pub fn new(extra_names: &[&str]) -> Self {
        Self { extra_names: extra_names.iter().map(|s| s.to_string()).collect() }
    }
    /// The header line (with trailing newline).
    pub fn header(&self) -> String {
        let mut cols = required_columns(N);
        cols.extend(self.extra_names.iter().cloned());
        let mut s = cols.join(",");
        s.push('\n');
        s
    }
    /// One data line (with trailing newline). `extras` must match the extra names in length.
    pub fn row(&self, s: &Sample<N>, extras: &[f64]) -> String {
        debug_assert_eq!(extras.len(), self.extra_names.len());
        let mut out = String::with_capacity(24 * (1 + 4 * N + extras.len()));
        format_number(&mut out, s.t);
        for v in s.q.iter().chain(&s.dq).chain(&s.ddq).chain(&s.tau).chain(extras) {
            out.push(',');
            format_number(&mut out, *v);
        }
        out.push('\n');
        out
    }
}

impl<const N: usize> Dataset<N> {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }
    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
    /// The extra column called `name`, if present.
    pub fn extra(&self, name: &str) -> Option<&[f64]> {
        self.extras.iter().find(|c| c.name == name).map(|c| c.values.as_slice())
    }

    /// The value of the first `# key=value` comment (trimmed), e.g. `comment("system")` → `"furuta"`.
    pub fn comment(&self, key: &str) -> Option<&str> {
        self.comments.iter().find_map(|c| c.strip_prefix(key)?.strip_prefix('=').map(str::trim))
    }

    /// The whole data set as CSV text (comments first, then header and rows).
    pub fn to_csv(&self) -> String {
        let names: Vec<&str> = self.extras.iter().map(|c| c.name.as_str()).collect();
        let w = CsvRowWriter::<N>::new(&names);
        let mut out = String::new();
        for c in &self.comments {
            out.push_str("# ");
            out.push_str(c);
            out.push('\n');
        }
        out.push_str(&w.header());
        let mut ex = Vec::with_capacity(names.len());
        for (i, s) in self.samples.iter().enumerate() {
            ex.clear();
            ex.extend(self.extras.iter().map(|c| c.values[i]));
            out.push_str(&w.row(s, &ex));
        }
        out
    }

    /// Parse CSV text. Errors name the 1-based line and the column. A leading UTF-8 byte-order mark
    /// (spreadsheet exports) is skipped.
    pub fn from_csv(text: &str) -> Result<Self, DatasetError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let err = |line: usize, column: Option<&str>, message: String| DatasetError {
            line,
            column: column.map(|c| c.to_string()),
            message,
        };
        let mut comments = Vec::new();
        let mut header: Option<(usize, Vec<String>)> = None;
        let mut required_idx: Vec<usize> = Vec::new();
        let mut extras: Vec<(usize, ExtraColumn)> = Vec::new();
        let mut samples = Vec::new();
        for (lineno0, raw) in text.lines().enumerate() {
            let lineno = lineno0 + 1;
            let line = raw.trim_end_matches('\r').trim();
            if line.is_empty() {
                continue;
            }
            if let Some(c) = line.strip_prefix('#') {
                comments.push(c.trim().to_string());
                continue;
            }
            let Some((_, names)) = &header else {
                let names: Vec<String> = line.split(',').map(|s| s.trim().to_string()).collect();
                let mut seen = alloc::collections::BTreeSet::new();
                for (i, n) in names.iter().enumerate() {
                    if n.is_empty() {
                        return Err(err(lineno, None, format!("header field {} is empty", i + 1)));
                    }
                    if !seen.insert(n.as_str()) {
                        return Err(err(lineno, Some(n), "column appears twice in the header".to_string()));
                    }
                }
                for want in required_columns(N) {
                    match names.iter().position(|n| *n == want) {
                        Some(i) => required_idx.push(i),
                        None => {
                            return Err(err(
                                lineno,
                                Some(&want),
                                format!(
                                    "required column missing from the header (expected {})",
                                    required_columns(N).join(",")
                                ),
                            ))
                        }
                    }
                }
                for (i, n) in names.iter().enumerate() {
                    if !required_idx.contains(&i) {
                        extras.push((i, ExtraColumn { name: n.clone(), values: Vec::new() }));
                    }
                }
                header = Some((lineno, names));
                continue;
            };
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != names.len() {
                return Err(err(
                    lineno,
                    None,
                    format!("expected {} fields as in the header, found {}", names.len(), cells.len()),
                ));
            }
            let get = |k: usize| -> Result<f64, DatasetError> {
                let ci = required_idx[k];
                let cell = cells[ci];
                let v: f64 = cell
                    .parse()
                    .map_err(|_| err(lineno, Some(&names[ci]), format!("expected a number, found `{cell}`")))?;
                if !v.is_finite() {
                    return Err(err(lineno, Some(&names[ci]), format!("value `{cell}` is not finite")));
                }
                Ok(v)
            };
            let mut sample = Sample { t: get(0)?, q: [0.0; N], dq: [0.0; N], ddq: [0.0; N], tau: [0.0; N] };
            for i in 0..N {
                sample.q[i] = get(1 + i)?;
                sample.dq[i] = get(1 + N + i)?;
                sample.ddq[i] = get(1 + 2 * N + i)?;
                sample.tau[i] = get(1 + 3 * N + i)?;
            }
            if let Some(prev) = samples.last().map(|s: &Sample<N>| s.t) {
                if sample.t < prev {
                    return Err(err(lineno, Some("t"), format!("time goes backwards ({} after {prev})", sample.t)));
                }
            }
            for (ci, col) in extras.iter_mut() {
                col.values.push(cells[*ci].parse().unwrap_or(f64::NAN));
            }
            samples.push(sample);
        }
        if header.is_none() {
            return Err(err(0, None, format!("no header line (expected {})", required_columns(N).join(","))));
        }
        Ok(Self { samples, extras: extras.into_iter().map(|(_, c)| c).collect(), comments })
    }
}
