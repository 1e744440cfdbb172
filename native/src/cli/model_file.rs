//! `--model analytic | FILE.json`: the model a controller uses, behind `dyn LagrangianModel<2>`.
//!
//! `analytic` is the plant's own analytic model (the manufacturer's parameters, as in the paper). A
//! file is JSON with a top-level `kind`:
//!
//! * `"analytic"` — an analytic model with other parameters than the plant's (a deliberate model
//!   mismatch): `{"kind": "analytic", "system": "furuta", "params": {…partial FurutaParams…}}`,
//!   the parameters laid over the system's defaults;
//! * `"sysid"` — a system-identification fit written by `lab-native sysid` (`lab_core::sysid::file`);
//! * `"delan"` — a Deep Lagrangian Network written by `lab-native train` (`lab_core::delan::file`).
//!
//! If the file carries the shared model-file envelope (`format`, `version`, `dof`), it is checked
//! first, whatever the kind.

use crate::error::{CliError, CliResult};
use lab_core::model::LagrangianModel;
use lab_core::sim::PlantConfig;
use lab_core::systems::System;
use std::path::{Path, PathBuf};

/// What `--model` names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelSpec {
    /// The plant's analytic model.
    Analytic,
    /// A model file.
    File(PathBuf),
}

/// Parse `--model`.
pub fn parse_model_spec(s: &str) -> Result<ModelSpec, String> {
    match s {
        "" => Err("expected `analytic` or the path of a model file".into()),
        "analytic" => Ok(ModelSpec::Analytic),
        path => Ok(ModelSpec::File(PathBuf::from(path))),
    }
}

/// A loaded model and how to report it.
pub struct LoadedModel {
    /// `analytic` or the file's path, for reports.
    pub name: String,
    /// The model's kind (`analytic`, …).
    pub kind: String,
    /// The model.
    pub model: Box<dyn LagrangianModel<2>>,
}

fn bad(path: &Path, message: impl Into<String>) -> CliError {
    CliError::BadFile { path: path.to_path_buf(), message: message.into() }
}

/// Whether a DeLaN file the quality gate rejected when it was trained may run (`training.gate` in the
/// file, [`lab_core::any_model::recorded_gate`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejected {
    /// Refuse it, saying why and how to run it anyway (the controllers: `swingup`, `rig`).
    Refuse,
    /// Run it as the user asked (`--allow-rejected-model`), with a warning on stderr.
    AllowWithWarning,
    /// Load it without comment (analysis: `eval` measures any model).
    Allow,
}

/// Load the model `spec` names for a run on `plant` of `system`: the core's one model-file reader
/// ([`lab_core::any_model::load_model_file`]: a file of another system, or a model that cannot run, is
/// refused with the field or state that failed); a model the quality gate rejected as `rejected` says.
pub fn load_model(spec: &ModelSpec, system: System, plant: &PlantConfig, rejected: Rejected) -> CliResult<LoadedModel> {
    let path = match spec {
        ModelSpec::Analytic => {
            return Ok(LoadedModel { name: "analytic".into(), kind: "analytic".into(), model: Box::new(plant.model) })
        }
        ModelSpec::File(p) => p,
    };
    let text = crate::files::read_text(path, crate::files::MODEL_FILE_LIMIT)?;
    let model = lab_core::any_model::load_model_file(&text, system).map_err(|e| bad(path, with_system(e, system)))?;
    match rejected {
        Rejected::Refuse => {
            if let Some(why) = lab_core::any_model::gate_refusal(&text, "pass --allow-rejected-model to run it anyway")
            {
                return Err(bad(path, why));
            }
        }
        Rejected::AllowWithWarning => {
            if let Some(why) = lab_core::any_model::gate_refusal(&text, "running it as asked (--allow-rejected-model)")
            {
                eprintln!("warning: {}: {why}", path.display());
            }
        }
        Rejected::Allow => {}
    }
    Ok(LoadedModel { name: path.display().to_string(), kind: model.kind().id().to_string(), model: Box::new(model) })
}

/// The core's message, with `--system` named where the error is about the system.
fn with_system(e: lab_core::error::FieldError, system: System) -> String {
    let text = e.to_string();
    if e.field == "system" {
        format!("{text} (--system {})", system.id())
    } else {
        text
    }
}
