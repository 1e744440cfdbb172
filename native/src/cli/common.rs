//! Argument parsers and loaders shared by the subcommands.

use crate::error::{CliError, CliResult};
use lab_core::model::State;
use lab_core::sim::{PlantConfig, PlantMode};
use lab_core::systems::System;
use std::path::Path;

/// `--system furuta|cartpole`.
pub fn parse_system(s: &str) -> Result<System, String> {
    System::from_id(s).ok_or_else(|| format!("unknown system `{s}` (expected furuta or cartpole)"))
}

/// `--plant ideal|realistic|rig`.
pub fn parse_mode(s: &str) -> Result<PlantMode, String> {
    PlantMode::from_id(s).ok_or_else(|| format!("unknown plant `{s}` (expected ideal, realistic or rig)"))
}

/// `--init q0,q1,dq0,dq1`: four finite numbers; the error names the offending field.
pub fn parse_init(s: &str) -> Result<State<2>, String> {
    const NAMES: [&str; 4] = ["q0", "q1", "dq0", "dq1"];
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 4 {
        return Err(format!("expected 4 comma-separated numbers q0,q1,dq0,dq1, found {} field(s)", parts.len()));
    }
    let mut v = [0.0; 4];
    for (i, p) in parts.iter().enumerate() {
        let x: f64 = p.parse().map_err(|_| format!("{}: `{p}` is not a number", NAMES[i]))?;
        if !x.is_finite() {
            return Err(format!("{}: `{p}` is not finite", NAMES[i]));
        }
        v[i] = x;
    }
    Ok(State::new([v[0], v[1]], [v[2], v[3]]))
}

/// The preset for `system` and `mode`, with the JSON file at `params` (if any) laid over it.
pub fn load_config(system: System, mode: PlantMode, params: Option<&Path>) -> CliResult<PlantConfig> {
    let base = PlantConfig::new(system, mode);
    let Some(path) = params else { return Ok(base) };
    let text = crate::files::read_text(path, crate::files::MODEL_FILE_LIMIT)?;
    let config = PlantConfig::from_json_patch(&base, &text)
        .map_err(|e| CliError::BadFile { path: path.to_path_buf(), message: e.to_string() })?;
    if config.system() != system {
        return Err(CliError::BadFile {
            path: path.to_path_buf(),
            message: format!(
                "model.system: the file describes `{}` but --system is `{}`",
                config.system().id(),
                system.id()
            ),
        });
    }
    Ok(config)
}

/// Most swing-up trials one run takes (`--trials`; Table I's limit too).
pub use lab_core::eval::trials::MAX_TRIALS;

/// Most seeds one run takes (`--seeds`): each is a recording, a training and its trials (seconds to
/// minutes), so more is a typo — and a range is collected before the first seed runs.
pub const MAX_SEEDS: u64 = 10_000;

/// Most training threads a command takes (`--threads`): far above any useful count on the machines
/// the lab runs on, low enough that a typo does not start a hundred thousand threads.
pub const MAX_THREADS: usize = 64;

/// Parse `--threads`: a whole number in `1..=MAX_THREADS`.
pub fn parse_threads(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=MAX_THREADS).contains(&n) => Ok(n),
        _ => Err(format!("expected a whole number of threads in 1..={MAX_THREADS}, found `{s}`")),
    }
}

/// `path` and `other` are one file (the same name, or the same file once both are resolved).
pub fn same_file(path: &Path, other: &Path) -> bool {
    path == other || matches!((std::fs::canonicalize(path), std::fs::canonicalize(other)), (Ok(x), Ok(y)) if x == y)
}

/// An output (`--out` and the like) must not be one of the run's inputs: writing it would destroy the
/// input the run read. `inputs` are `(option, path)`; the error names both options.
pub fn refuse_overwriting_inputs(output: (&str, &Path), inputs: &[(&str, Option<&Path>)]) -> CliResult {
    let (out_name, out) = output;
    for (name, p) in inputs {
        if let Some(p) = p {
            if same_file(out, p) {
                return Err(CliError::Usage(format!(
                    "{out_name} {} is also {name}: it would overwrite its own input",
                    out.display()
                )));
            }
        }
    }
    Ok(())
}
