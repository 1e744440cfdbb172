//! The lab's state machine, driven identically by the browser and (for tests and tools) natively.
//!
//! A [`Lab`] owns the simulated rig ([`Plant`]), the controller ([`SafeController`]: swing-up,
//! balance, safety layer), the models the controller can use (the manufacturer's analytic model and,
//! once learned or imported, a SysID fit and a DeLaN), an optional *ghost* — a second plant started
//! from the same state and controlled with another model, for comparison — the histories the plots
//! draw, the exploration recorder and the in-page Table I trials. Its setup ([`Setup`]: system,
//! plant, gains, model, ghost, seed) is plain serde data and travels in the page's URL
//! ([`Setup::to_fragment`]). Shells call [`Lab::advance`] with elapsed wall time (the lab steps its
//! fixed 500 Hz clock as often as fits, at the playback speed) and read [`Lab::snapshot`] and
//! [`Lab::history`] to draw. Nothing here knows about the DOM, the GPU or a clock.

pub mod history;
pub mod learn;
mod model_store;
mod recording;
mod setup;
pub mod share;
mod stepping;
mod trial_batch;

use crate::any_model::{AnyModel, ModelKind};
use crate::collect::{ExplorationConfig, ExploreProgress, Explorer};
use crate::control::safety::{SafetyAction, SafetyConfig};
use crate::control::swingup;
use crate::control::{ControlGains, ControlMode, SafeController};
use crate::dataset::Dataset;
use crate::eval::trials;
use crate::math;
use crate::model::{LagrangianModel, State, StateTerms};
use crate::sim::plant::ConfigError;
use crate::sim::{Plant, PlantConfig, PlantMode, PlantSample, CONTROL_PERIOD_S};
use crate::systems::{AnalyticModel, System};
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;
use history::Histories;
use serde::{Deserialize, Serialize};

use model_store::{model_of, system_index, Learned};
use setup::setup_err;
pub use setup::{default_gains, LabError, Setup, SetupError};

/// Seconds of history the time plots keep.
pub const HISTORY_S: f64 = 10.0;
/// Seconds of phase orbit kept.
pub const ORBIT_HISTORY_S: f64 = 20.0;
/// Control periods per history record (500 Hz / 4 = 125 Hz).
pub const HISTORY_DECIMATION: u32 = 4;

/// The comparison run: the same plant from the same state, another model in the controller.
#[derive(Clone, Debug)]
struct Ghost {
    kind: ModelKind,
    plant: Plant,
    controller: SafeController,
}

/// The last control period, for the read-outs.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
struct Last {
    voltage_v: f64,
    mode: ControlMode,
    safety: Option<SafetyAction>,
    pendulum_energy_j: f64,
    target_energy_j: f64,
}

/// What the shells draw and report each frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// The system.
    pub system: System,
    /// Simulated time (s).
    pub t_s: f64,
    /// The simulation advances with [`Lab::advance`].
    pub running: bool,
    /// Playback speed (simulated s per wall s).
    pub speed: f64,
    /// True positions `[active, α]`.
    pub q: [f64; 2],
    /// True velocities.
    pub dq: [f64; 2],
    /// The ghost's true positions, if a ghost runs.
    pub ghost_q: Option<[f64; 2]>,
    /// The model the controller uses.
    pub model: ModelKind,
    /// The ghost's model.
    pub ghost_model: Option<ModelKind>,
    /// The active controller law.
    pub mode: ControlMode,
    /// The safety layer changed the last command.
    pub safety_intervened: bool,
    /// Last voltage applied (V).
    pub voltage_v: f64,
    /// Pendulum energy `E_p` according to the model in use (J).
    pub pendulum_energy_j: f64,
    /// The energy the controller regulates to, from the model in use (J).
    pub target_energy_j: f64,
    /// The plant's true pendulum energy (J).
    pub true_pendulum_energy_j: f64,
    /// The plant's true upright energy `E*` (J).
    pub true_target_energy_j: f64,
    /// Energy gain `k_E` in use.
    pub energy_gain: f64,
    /// Control periods since the last reset.
    pub steps: u64,
    /// The run stopped on a fault ([`Lab::fault`] says which); cleared by a reset.
    pub faulted: bool,
}

/// The lab session.
#[derive(Clone, Debug)]
pub struct Lab {
    setup: Setup,
    plant: Plant,
    controller: SafeController,
    nominal: AnalyticModel,
    learned: [Learned; 2],
    ghost: Option<Ghost>,
    initial: State<2>,
    running: bool,
    speed: f64,
    backlog_s: f64,
    steps: u64,
    last: Last,
    history: Histories,
    dataset: Option<Dataset<2>>,
    recorder: Option<Explorer>,
    trials: Option<crate::eval::batch::TrialBatch>,
    /// Why the run stopped on its own (a model turned non-finite), until the next reset.
    fault: Option<String>,
    /// A message the lab raised on its own, until the shell takes it ([`Lab::take_notice`]).
    notice: Option<String>,
}

impl Default for Lab {
    fn default() -> Self {
        Self::new()
    }
}

/// The initial state of a system: at rest, just off hanging.
pub fn initial_state() -> State<2> {
    State::new([0.0, core::f64::consts::PI - 0.05], [0.0, 0.0])
}

impl Lab {
    /// Most control periods one [`advance`](Self::advance) call simulates (bounds the work per frame
    /// after a stall, e.g. a background tab).
    pub const MAX_STEPS_PER_ADVANCE: u32 = 2_000;

    /// The default lab: the simulated Furuta pendulum, running.
    pub fn new() -> Self {
        Self::with_setup(Setup::default()).expect("the default setup is valid")
    }

    /// A lab with a setup (checked).
    pub fn with_setup(setup: Setup) -> Result<Self, SetupError> {
        setup.validate()?;
        let initial = initial_state();
        let plant = Plant::new(setup.plant, initial, setup.seed)
            .map_err(|e| setup_err(&format!("plant.{}", e.field), e.message))?;
        let controller = SafeController::new(setup.plant.model.motor(), setup.gains);
        let mut lab = Self {
            nominal: AnalyticModel::default_for(setup.system),
            setup,
            plant,
            controller,
            learned: [Learned::default(), Learned::default()],
            ghost: None,
            initial,
            running: true,
            speed: 1.0,
            backlog_s: 0.0,
            steps: 0,
            last: Last::default(),
            history: Histories::new(HISTORY_S, ORBIT_HISTORY_S, CONTROL_PERIOD_S, HISTORY_DECIMATION),
            dataset: None,
            recorder: None,
            trials: None,
            fault: None,
            notice: None,
        };
        if lab.model_exists(lab.setup.model).is_err() {
            lab.setup.model = ModelKind::Analytic;
        }
        lab.rebuild_ghost();
        lab.refresh_last();
        Ok(lab)
    }
}
