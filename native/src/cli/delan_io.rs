//! File helpers shared by the DeLaN subcommands: data sets, configurations and model files, with
//! errors that name the file, line and field.

use crate::error::{CliError, CliResult};
use lab_core::dataset::Dataset;
use lab_core::delan::config::TrainConfig;
use lab_core::systems::System;
use std::path::Path;

/// Read a data set, model, configuration or checkpoint file to a string (at most the data-set
/// limit, `files::DATA_FILE_LIMIT`).
pub fn read_text(path: &Path) -> CliResult<String> {
    crate::files::read_text(path, crate::files::DATA_FILE_LIMIT)
}

/// Read a 2-DoF data set (CSV, the dataset format).
pub fn read_dataset(path: &Path) -> CliResult<Dataset<2>> {
    let text = read_text(path)?;
    let data = Dataset::<2>::from_csv(&text)
        .map_err(|e| CliError::BadFile { path: path.to_path_buf(), message: e.to_string() })?;
    if data.is_empty() {
        return Err(CliError::BadFile { path: path.to_path_buf(), message: "no samples".into() });
    }
    Ok(data)
}

/// The system named by a `# system=…` comment of a data set, if any.
pub fn system_of(data: &Dataset<2>) -> Option<System> {
    data.comment("system").and_then(System::from_id)
}

/// Read a training configuration (JSON; every field optional, unknown fields rejected). Also
/// returns the names of the top-level fields the file sets.
pub fn read_config(path: &Path) -> CliResult<(TrainConfig, Vec<String>)> {
    let text = crate::files::read_text(path, crate::files::MODEL_FILE_LIMIT)?;
    let bad = |message: String| CliError::BadFile { path: path.to_path_buf(), message };
    let config: TrainConfig = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let keys = value.as_object().map(|o| o.keys().cloned().collect()).unwrap_or_default();
    Ok((config, keys))
}

/// Write a file: all or nothing (`files::write_atomic`).
pub fn write_text(path: &Path, text: &str) -> CliResult {
    crate::files::write_atomic(path, text.as_bytes())
}
