//! "A model": the three kinds the lab's controllers, evaluation and plots can use, and the one
//! model-file reader both shells share.
//!
//! A model file is JSON with a top-level `kind`:
//!
//! * `"analytic"` — an analytic model with other parameters than the plant's (a deliberate model
//!   mismatch): `{"kind": "analytic", "system": "furuta", "params": {…}}`, laid over the system's
//!   published parameters;
//! * `"sysid"` — a system-identification fit (`sysid::file`);
//! * `"delan"` — a Deep Lagrangian Network (`delan::file`).
//!
//! When the file carries the shared envelope (`format`, `version`, `dof`) it is checked first,
//! whatever the kind. Errors name the field.

use crate::delan::DelanModel;
use crate::linalg::{Matrix, Vector};
use crate::model::{ConfigTerms, LagrangianModel};
use crate::sysid::SysidModel;
use crate::systems::{AnalyticModel, System};
use alloc::boxed::Box;
use alloc::format;
use alloc::string::{String, ToString};
use serde::{Deserialize, Serialize};

/// Which kind of model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// The manufacturer's analytic model.
    #[default]
    Analytic,
    /// A system-identification fit (the paper's baseline).
    Sysid,
    /// A Deep Lagrangian Network.
    Delan,
}

impl ModelKind {
    /// All kinds, in the order the lab lists them.
    pub const ALL: [ModelKind; 3] = [ModelKind::Analytic, ModelKind::Sysid, ModelKind::Delan];
    /// The identifier used in files, URLs and on the command line.
    pub const fn id(self) -> &'static str {
        match self {
            Self::Analytic => "analytic",
            Self::Sysid => "sysid",
            Self::Delan => "delan",
        }
    }
    /// The name shown to users.
    pub const fn display_name(self) -> &'static str {
        match self {
            Self::Analytic => "Analytic model",
            Self::Sysid => "System identification",
            Self::Delan => "DeLaN",
        }
    }
    /// The row name in the paper's Table I.
    pub const fn paper_name(self) -> &'static str {
        match self {
            Self::Analytic => "Analytic Model",
            Self::Sysid => "System Identification",
            Self::Delan => "DeLaN",
        }
    }
    /// Position in [`ALL`](Self::ALL) (the paper's row order).
    pub const fn index(self) -> usize {
        match self {
            Self::Analytic => 0,
            Self::Sysid => 1,
            Self::Delan => 2,
        }
    }
    /// Parse an identifier.
    pub fn from_id(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == s)
    }
}

/// A model of any kind.
#[derive(Clone, Debug)]
pub enum AnyModel {
    /// Analytic.
    Analytic(AnalyticModel),
    /// System identification.
    Sysid(SysidModel),
    /// DeLaN (boxed: the network is large).
    Delan(Box<DelanModel<2>>),
}

impl AnyModel {
    /// Which kind.
    pub fn kind(&self) -> ModelKind {
        match self {
            Self::Analytic(_) => ModelKind::Analytic,
            Self::Sysid(_) => ModelKind::Sysid,
            Self::Delan(_) => ModelKind::Delan,
        }
    }
    /// The model behind the trait.
    pub fn as_dyn(&self) -> &dyn LagrangianModel<2> {
        match self {
            Self::Analytic(m) => m,
            Self::Sysid(m) => m,
            Self::Delan(m) => m.as_ref(),
        }
    }
}

impl LagrangianModel<2> for AnyModel {
    fn config_terms(&self, q: &Vector<2>) -> ConfigTerms<2> {
        self.as_dyn().config_terms(q)
    }
    fn friction(&self, q: &Vector<2>, dq: &Vector<2>) -> Vector<2> {
        self.as_dyn().friction(q, dq)
    }
    fn mass_matrix(&self, q: &Vector<2>) -> Matrix<2> {
        self.as_dyn().mass_matrix(q)
    }
    fn potential_energy(&self, q: &Vector<2>) -> f64 {
        self.as_dyn().potential_energy(q)
    }
}

/// What is wrong with a model file: the field (dotted path, or empty) and what.
pub type ModelFileError = crate::error::FieldError;

fn bad(field: &str, message: impl Into<String>) -> ModelFileError {
    ModelFileError { field: field.to_string(), message: message.into() }
}

/// Read a model file of any kind for `system`: the file must be of that system, and the model must
/// evaluate to finite values with a positive definite mass matrix where a controller will use it
/// ([`probe`]). The one reader the page, the command line and the rig share.
pub fn load_model_file(text: &str, system: System) -> Result<AnyModel, ModelFileError> {
    let model = parse_model_file(text, system)?;
    probe(&model, system)?;
    Ok(model)
}

/// The quality gate's verdict a DeLaN model file recorded when it was written (`training.gate`);
/// `None` for other kinds, unreadable files and files without one. A shell that installs a model for
/// control refuses a recorded verdict that is not ready, unless its user asks for that model anyway:
/// a model the gate rejected is never swapped in silently.
pub fn recorded_gate(text: &str) -> Option<crate::delan::file::GateRecord> {
    crate::delan::file::DelanFile::from_json(text).ok()?.training?.gate
}

/// The refusal of a model whose recorded gate verdict is not ready, as the shells word it (`how`:
/// what the user can do to use it anyway, e.g. "pass --allow-rejected-model"), or `None` when the
/// file may be installed.
pub fn gate_refusal(text: &str, how: &str) -> Option<String> {
    let g = recorded_gate(text)?;
    (!g.is_ready()).then(|| {
        format!("the quality gate rejected this model when it was trained ({}); {how}", g.message.trim_end_matches('.'))
    })
}

/// States a loaded model is evaluated at before it is accepted: hanging, upright (the swing-up's
/// target `q*`), and between, at rest and moving; the cart near the middle and the ends of its travel.
fn probe_states(system: System) -> [([f64; 2], [f64; 2]); 6] {
    let a = match system {
        System::Furuta => [0.0, 1.0, -1.5],
        System::Cartpole => [0.0, 0.3, -0.3],
    };
    let pi = core::f64::consts::PI;
    [
        ([a[0], pi], [0.0, 0.0]),
        ([a[0], 0.0], [0.0, 0.0]),
        ([a[1], 0.5 * pi], [1.0, 8.0]),
        ([a[2], -2.0], [-2.0, -12.0]),
        ([a[1], 0.3], [0.5, -3.0]),
        ([a[2], -0.5 * pi], [-1.0, 5.0]),
    ]
}

/// Evaluate `model` at six fixed states (hanging, upright and between, at rest and moving; the cart
/// near the middle and the ends of its travel): every term finite, `H` symmetric positive definite. A model
/// that loads but cannot run (a head bias of 1e300, a singular mass matrix) is refused here, with the
/// state it failed at, instead of giving NaN energies later.
pub fn probe(model: &dyn LagrangianModel<2>, system: System) -> Result<(), ModelFileError> {
    for (q, dq) in probe_states(system) {
        let at = || format!("at q = [{:.2}, {:.2}], q̇ = [{:.1}, {:.1}]", q[0], q[1], dq[0], dq[1]);
        let st = crate::model::StateTerms::evaluate(model, &q, &dq);
        let h = st.config.mass;
        let finite = h.iter().flatten().all(|v| v.is_finite())
            && st.config.mass_dq.iter().flatten().flatten().all(|v| v.is_finite())
            && st.config.gravity.iter().all(|v| v.is_finite())
            && st.config.potential.is_finite()
            && st.coriolis.iter().all(|v| v.is_finite())
            && st.friction.iter().all(|v| v.is_finite());
        if !finite {
            return Err(bad("model", format!("cannot run: its terms are not finite {}", at())));
        }
        if crate::linalg::cholesky(&h).is_none() {
            return Err(bad("model", format!("cannot run: its mass matrix is not positive definite {}", at())));
        }
    }
    // The swing-up aims at the upright energy E* = V(q*): a model without one (a DeLaN trained with
    // no system and no energy clamp has E* = 0) leaves the law nothing to aim at.
    let e_star = crate::control::swingup::target_energy(model, 0.0);
    if !(e_star.is_finite() && e_star > 0.0) {
        return Err(bad(
            "energy_clamp",
            format!("cannot run the swing-up: its upright energy E* = V(q*) is {e_star:e} J (it must be > 0; train it with the data's system or an explicit energy clamp)"),
        ));
    }
    Ok(())
}

/// [`load_model_file`] without the probe.
fn parse_model_file(text: &str, system: System) -> Result<AnyModel, ModelFileError> {
    let mut value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| bad("", format!("not valid JSON (line {}, character {}): {e}", e.line(), e.column())))?;
    let obj = value.as_object_mut().ok_or_else(|| bad("document", "expected a JSON object with a top-level `kind`"))?;
    let kind = match obj.remove("kind") {
        Some(serde_json::Value::String(k)) => k,
        Some(other) => return Err(bad("kind", format!("expected a string, found {other}"))),
        None => return Err(bad("kind", "missing (expected \"analytic\", \"delan\" or \"sysid\")")),
    };
    if obj.contains_key("format") {
        crate::sysid::file::read_envelope(text).map_err(|e| bad("", e.to_string()))?;
        for key in ["format", "version", "dof"] {
            obj.remove(key);
        }
    }
    let check_system = |found: System| {
        if found == system {
            Ok(())
        } else {
            Err(bad("system", format!("the model is of `{}` but the lab runs `{}`", found.id(), system.id())))
        }
    };
    match ModelKind::from_id(&kind) {
        Some(ModelKind::Sysid) => {
            let model = crate::sysid::file::load_model(text).map_err(|e| bad("", e.to_string()))?;
            check_system(model.system())?;
            Ok(AnyModel::Sysid(model))
        }
        Some(ModelKind::Analytic) => {
            let file_system = match obj.get("system") {
                None => system,
                Some(s) => s.as_str().and_then(System::from_id).ok_or_else(|| {
                    bad("system", format!("unknown system {s} (expected \"furuta\" or \"cartpole\")"))
                })?,
            };
            check_system(file_system)?;
            obj.insert("system".into(), serde_json::Value::String(system.id().into()));
            let model: AnalyticModel =
                crate::patch::apply(&AnalyticModel::default_for(system), value).map_err(|e| bad("", e.to_string()))?;
            model.validate().map_err(|e| bad("params", e.to_string()))?;
            Ok(AnyModel::Analytic(model))
        }
        Some(ModelKind::Delan) => {
            let file = crate::delan::file::DelanFile::from_json(text).map_err(|e| bad("", e.to_string()))?;
            check_system(file.system().map_err(|e| bad("", e.to_string()))?)?;
            let model = file.to_model::<f32, 2>().map_err(|e| bad("", e.to_string()))?;
            Ok(AnyModel::Delan(Box::new(model)))
        }
        None => {
            Err(bad("kind", format!("unknown model kind `{kind}` (expected \"analytic\", \"delan\" or \"sysid\")")))
        }
    }
}
