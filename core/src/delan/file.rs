//! The model file: JSON with a format name, a version and a `kind` tag.
//!
//! Every model file of the lab starts with the same envelope —
//! `{"format": "delan-lab-model", "version": 1, "kind": "…", "dof": N, …}` — so a reader first
//! parses [`Envelope`] (which ignores the rest), then dispatches on `kind` to the body it knows
//! (`"delan"` here; `"analytic"` and `"sysid"` can be added beside it without touching this one).
//! A DeLaN body holds the architecture, the energy clamp, the normalisation, the weights (hidden
//! layers as `[in][out]` rows, the head as `[out][in]` rows), the friction prior (raw parameters;
//! the physical coefficients are written too, for reading, and ignored on load), the loss weights and
//! training metadata. Files load into `f64` or `f32` networks alike, natively and in wasm.
//!
//! Errors name the line and column (malformed JSON, missing or unknown fields) or the field path
//! (`weights.layers[1].weight[3]: expected 64 values, found 63`).

use super::config::{Architecture, EnergyClamp, FrictionConfig, JointFeature, LossWeights, TrainConfig};
use super::data::Normalisation;
use super::friction::Coefficients;
use super::gate::{GateReport, Verdict};
use super::loss::LossTerms;
use super::net::Delan;
use super::Real;
use crate::systems::System;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::model_file::{field_error, json_error};
pub use crate::model_file::{read_envelope, Envelope, FileError, MODEL_FORMAT, MODEL_VERSION};

/// One dense layer: `weight` as rows, `bias`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerFile {
    /// Weight rows (hidden layers: one row per input; head: one row per output).
    pub weight: Vec<Vec<f64>>,
    /// Bias, one per output.
    pub bias: Vec<f64>,
}

/// The network's weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsFile {
    /// Hidden layers, input side first.
    pub layers: Vec<LayerFile>,
    /// The heads: outputs `[diag L (N), lower L (N(N−1)/2, row-major), v]`.
    pub head: LayerFile,
}

/// The normalisation (see [`Normalisation`]), as per-joint lists.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NormalisationFile {
    /// Prismatic input offsets.
    pub input_offset: Vec<f64>,
    /// Prismatic input scales.
    pub input_scale: Vec<f64>,
    /// `S` in `H = S (L Lᵀ + ε I) S`.
    pub mass_scale: Vec<f64>,
    /// `s_V`.
    pub potential_scale: f64,
    /// `σ_τ` per joint.
    pub torque_scale: Vec<f64>,
    /// `σ_q̇` per joint.
    pub velocity_scale: Vec<f64>,
    /// `σ_q̈` per joint.
    pub acceleration_scale: Vec<f64>,
    /// `σ_P`.
    pub power_scale: f64,
    /// `σ_E`.
    pub energy_scale: f64,
}

/// Raw friction parameters (`softplus` of these, times the scales, are the coefficients).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionRawFile {
    /// Coulomb, per joint.
    pub coulomb: Vec<f64>,
    /// Stribeck amplitude, per joint.
    pub stribeck: Vec<f64>,
    /// Stribeck velocity `ν`, per joint.
    pub stribeck_velocity: Vec<f64>,
    /// Viscous, per joint.
    pub viscous: Vec<f64>,
}

/// The friction prior.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionFile {
    /// Which terms are on.
    pub config: FrictionConfig,
    /// Raw parameters.
    pub raw: FrictionRawFile,
    /// The physical coefficients (written for reading; ignored on load).
    #[serde(default)]
    pub coefficients: Option<CoefficientsFile>,
}

/// Friction coefficients in physical units, per joint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoefficientsFile {
    /// `τ_Cv`.
    pub coulomb: Vec<f64>,
    /// `τ_Cs`.
    pub stribeck: Vec<f64>,
    /// `ν`.
    pub stribeck_velocity_sq: Vec<f64>,
    /// `d`.
    pub viscous: Vec<f64>,
}

/// What is known about how a model was trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingInfo {
    /// Steps run.
    pub steps: u64,
    /// Samples processed.
    pub samples_seen: u64,
    /// Seed.
    pub seed: u64,
    /// Precision of training (`"f32"`/`"f64"`).
    pub precision: String,
    /// Training samples.
    pub train_samples: usize,
    /// Test samples.
    pub test_samples: usize,
    /// Loss terms on the whole training set at the end.
    pub final_train: Option<LossTerms>,
    /// Loss terms on the test set at the end.
    pub final_test: Option<LossTerms>,
    /// Where the data came from (file names).
    pub data: Option<String>,
    /// Wall time of training (s), if the shell measured it.
    pub wall_time_s: Option<f64>,
    /// The full configuration.
    pub config: Option<TrainConfig>,
    /// The quality gate's verdict on held-out data when the file was written (absent: not judged,
    /// e.g. a file of an older version). Readers that install the model for control refuse a file
    /// whose verdict is not `ready` unless the user asks for it ([`crate::any_model::recorded_gate`]).
    pub gate: Option<GateRecord>,
}

/// The quality gate's verdict as a model file records it (`delan::gate`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateRecord {
    /// The verdict.
    pub verdict: Verdict,
    /// The verdict as the sentence the user saw, with what to do.
    pub message: String,
    /// The kinetic/potential energy ratio against the data (1 is right), if it could be measured.
    pub energy_ratio: Option<f64>,
    /// Held-out samples the gate judged on.
    pub samples: usize,
}

impl GateRecord {
    /// True when the gate accepted the model for the swing-up.
    pub fn is_ready(&self) -> bool {
        self.verdict == Verdict::Ready
    }
}

impl From<&GateReport> for GateRecord {
    fn from(r: &GateReport) -> Self {
        Self {
            verdict: r.verdict,
            message: r.message.clone(),
            // JSON has no NaN: an unmeasured ratio is left out rather than making the file unreadable.
            energy_ratio: r.energy_ratio.is_finite().then_some(r.energy_ratio),
            samples: r.samples,
        }
    }
}

/// A DeLaN model file (`kind: "delan"`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DelanFile {
    /// [`MODEL_FORMAT`].
    pub format: String,
    /// [`MODEL_VERSION`].
    pub version: u32,
    /// `"delan"`.
    pub kind: String,
    /// Degrees of freedom.
    pub dof: usize,
    /// The system the model was trained on (`"furuta"`, `"cartpole"`); files written before it was
    /// recorded omit it, and the network's inputs tell (a prismatic first joint is the Cartpole's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub system: Option<String>,
    /// Network shape.
    pub architecture: Architecture,
    /// Energy clamp.
    pub energy_clamp: EnergyClamp,
    /// Normalisation.
    pub normalisation: NormalisationFile,
    /// Weights.
    pub weights: WeightsFile,
    /// Friction prior.
    pub friction: FrictionFile,
    /// Loss weights it was trained with.
    #[serde(default)]
    pub loss_weights: Option<LossWeights>,
    /// Training metadata.
    #[serde(default)]
    pub training: Option<TrainingInfo>,
}

/// The `kind` of a DeLaN model file.
pub const KIND_DELAN: &str = "delan";

fn check_len(field: &str, v: &[f64], n: usize) -> Result<(), FileError> {
    if v.len() != n {
        return Err(field_error(field, format!("expected {n} values, found {}", v.len())));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(field_error(format!("{field}[{i}]"), "not a finite number"));
    }
    Ok(())
}

fn to_array<const N: usize>(field: &str, v: &[f64]) -> Result<[f64; N], FileError> {
    check_len(field, v, N)?;
    Ok(core::array::from_fn(|j| v[j]))
}

impl DelanFile {
    /// The file of a model.
    pub fn from_model<R: Real, const N: usize>(
        net: &Delan<R, N>,
        loss_weights: Option<LossWeights>,
        training: Option<TrainingInfo>,
    ) -> Self {
        let lay = net.layout();
        let p: Vec<f64> = net.params().iter().map(|v| v.to_f64()).collect();
        let mut layers = Vec::new();
        for l in 0..lay.depth() {
            let (i, o) = (lay.widths[l], lay.widths[l + 1]);
            let w = &p[lay.weight[l]..lay.weight[l] + i * o];
            layers.push(LayerFile {
                weight: w.chunks(o).map(|r| r.to_vec()).collect(),
                bias: p[lay.bias[l]..lay.bias[l] + o].to_vec(),
            });
        }
        let last = lay.last_width();
        let head = LayerFile {
            weight: p[lay.head_weight..lay.head_weight + lay.heads * last].chunks(last).map(|r| r.to_vec()).collect(),
            bias: p[lay.head_bias..lay.head_bias + lay.heads].to_vec(),
        };
        let f = &p[lay.friction..];
        let n = net.normalisation();
        let c = net.friction_coefficients();
        DelanFile {
            format: MODEL_FORMAT.to_string(),
            version: MODEL_VERSION,
            kind: KIND_DELAN.to_string(),
            dof: N,
            system: (N == 2).then(|| system_of_features(&net.architecture().features).id().to_string()),
            architecture: net.architecture().clone(),
            energy_clamp: net.energy_clamp(),
            normalisation: NormalisationFile {
                input_offset: n.input_offset.to_vec(),
                input_scale: n.input_scale.to_vec(),
                mass_scale: n.mass_scale.to_vec(),
                potential_scale: n.potential_scale,
                torque_scale: n.torque_scale.to_vec(),
                velocity_scale: n.velocity_scale.to_vec(),
                acceleration_scale: n.acceleration_scale.to_vec(),
                power_scale: n.power_scale,
                energy_scale: n.energy_scale,
            },
            weights: WeightsFile { layers, head },
            friction: FrictionFile {
                config: net.friction_config().clone(),
                raw: FrictionRawFile {
                    coulomb: f[0..N].to_vec(),
                    stribeck: f[N..2 * N].to_vec(),
                    stribeck_velocity: f[2 * N..3 * N].to_vec(),
                    viscous: f[3 * N..4 * N].to_vec(),
                },
                coefficients: Some(CoefficientsFile::from(&c)),
            },
            loss_weights,
            // A loss that is not a number cannot be written as JSON (it would be `null`, which no
            // reader takes): such a summary is left out rather than making the file unreadable.
            training: training.map(|mut t| {
                t.final_train = t.final_train.filter(LossTerms::is_finite);
                t.final_test = t.final_test.filter(LossTerms::is_finite);
                t.wall_time_s = t.wall_time_s.filter(|v| v.is_finite());
                t
            }),
        }
    }

    /// The file as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a model file always serialises")
    }

    /// Parse a DeLaN model file (envelope first, then the body), without building the network.
    pub fn from_json(text: &str) -> Result<Self, FileError> {
        let env = read_envelope(text)?;
        if env.kind != KIND_DELAN {
            return Err(field_error("kind", format!("expected `{KIND_DELAN}`, found `{}`", env.kind)));
        }
        serde_json::from_str(text).map_err(json_error)
    }

    /// The system this 2-DoF model is of: the recorded `system`, checked against what the network's
    /// inputs say.
    pub fn system(&self) -> Result<System, FileError> {
        let inferred = system_of_features(&self.architecture.features);
        let Some(id) = &self.system else {
            return Ok(inferred);
        };
        let declared = System::from_id(id).ok_or_else(|| {
            field_error("system", format!("unknown system `{id}` (expected \"furuta\" or \"cartpole\")"))
        })?;
        if declared != inferred {
            return Err(field_error(
                "system",
                format!(
                    "the file says `{}` but its inputs (architecture.features) are those of `{}`",
                    declared.id(),
                    inferred.id()
                ),
            ));
        }
        Ok(declared)
    }

    /// Build the network in precision `R`, checking every shape.
    pub fn to_model<R: Real, const N: usize>(&self) -> Result<Delan<R, N>, FileError> {
        if self.dof != N {
            return Err(field_error("dof", format!("the file has {} degrees of freedom, expected {N}", self.dof)));
        }
        let nf = &self.normalisation;
        let norm = Normalisation::<N> {
            input_offset: to_array("normalisation.input_offset", &nf.input_offset)?,
            input_scale: to_array("normalisation.input_scale", &nf.input_scale)?,
            mass_scale: to_array("normalisation.mass_scale", &nf.mass_scale)?,
            potential_scale: nf.potential_scale,
            torque_scale: to_array("normalisation.torque_scale", &nf.torque_scale)?,
            velocity_scale: to_array("normalisation.velocity_scale", &nf.velocity_scale)?,
            acceleration_scale: to_array("normalisation.acceleration_scale", &nf.acceleration_scale)?,
            power_scale: nf.power_scale,
            energy_scale: nf.energy_scale,
        };
        // Shapes, against the architecture's layout (bounded before anything is allocated; the
        // network itself is built, and every other part validated, once the weights fit).
        let lay = Delan::<R, N>::layout_of(&self.architecture)?;
        let w = &self.weights;
        if w.layers.len() != lay.depth() {
            return Err(field_error(
                "weights.layers",
                format!("expected {} layers (architecture.hidden), found {}", lay.depth(), w.layers.len()),
            ));
        }
        let mut params = alloc::vec![0.0f64; lay.len];
        let mut put = |field: &str, layer: &LayerFile, rows: usize, cols: usize, at: usize, bias_at: usize| {
            if layer.weight.len() != rows {
                return Err(field_error(
                    format!("{field}.weight"),
                    format!("expected {rows} rows, found {}", layer.weight.len()),
                ));
            }
            for (r, row) in layer.weight.iter().enumerate() {
                check_len(&format!("{field}.weight[{r}]"), row, cols)?;
                params[at + r * cols..at + (r + 1) * cols].copy_from_slice(row);
            }
            let nb = if bias_at == lay.head_bias { lay.heads } else { cols };
            check_len(&format!("{field}.bias"), &layer.bias, nb)?;
            params[bias_at..bias_at + nb].copy_from_slice(&layer.bias);
            Ok(())
        };
        for l in 0..lay.depth() {
            put(
                &format!("weights.layers[{l}]"),
                &w.layers[l],
                lay.widths[l],
                lay.widths[l + 1],
                lay.weight[l],
                lay.bias[l],
            )?;
        }
        put("weights.head", &w.head, lay.heads, lay.last_width(), lay.head_weight, lay.head_bias)?;
        let f = &self.friction.raw;
        for (k, (name, v)) in [
            ("coulomb", &f.coulomb),
            ("stribeck", &f.stribeck),
            ("stribeck_velocity", &f.stribeck_velocity),
            ("viscous", &f.viscous),
        ]
        .into_iter()
        .enumerate()
        {
            check_len(&format!("friction.raw.{name}"), v, N)?;
            params[lay.friction + k * N..lay.friction + (k + 1) * N].copy_from_slice(v);
        }
        // A weight finite in the file but beyond the range of the precision the network is
        // evaluated in (`f32` for the controllers) is named here, not reported as "not finite".
        if let Some(i) = params.iter().position(|v| v.is_finite() && !R::from_f64(*v).is_finite()) {
            return Err(field_error(
                "weights",
                format!(
                    "parameter {i} ({:e}) is outside the range of the {}-bit network",
                    params[i],
                    8 * size_of::<R>()
                ),
            ));
        }
        let params = params.into_iter().map(R::from_f64).collect();
        Ok(Delan::from_parts(&self.architecture, &self.energy_clamp, &self.friction.config, &norm, Some(params))?)
    }
}

impl<const N: usize> From<&Coefficients<N>> for CoefficientsFile {
    fn from(c: &Coefficients<N>) -> Self {
        Self {
            coulomb: c.coulomb.to_vec(),
            stribeck: c.stribeck.to_vec(),
            stribeck_velocity_sq: c.stribeck_velocity_sq.to_vec(),
            viscous: c.viscous.to_vec(),
        }
    }
}

/// The system a 2-DoF network's input features describe: a prismatic first joint is the Cartpole's
/// cart, two revolute joints the Furuta pendulum's arm and pendulum.
pub fn system_of_features(features: &[JointFeature]) -> System {
    if features.first() == Some(&JointFeature::Prismatic) {
        System::Cartpole
    } else {
        System::Furuta
    }
}

/// Load a DeLaN model in the controllers' precision ([`DelanModel`](super::DelanModel)) from
/// model-file text; [`DelanFile::to_model`] gives either precision.
pub fn load_model<const N: usize>(text: &str) -> Result<super::DelanModel<N>, FileError> {
    DelanFile::from_json(text)?.to_model()
}
