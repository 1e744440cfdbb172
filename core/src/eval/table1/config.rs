//! What a reproduction run is asked to do: [`Table1Config`] (seed, trials, systems and plants,
//! durations, training, preprocessing, work per step as [`ChunkSizes`]), the settings each cell
//! derives from it (exploration, test trajectory, training), and [`Table1Error`], what stops a run.

use super::{Stage, Table1Run};
use crate::collect::ExplorationConfig;
use crate::delan::config::TrainConfig;
use crate::eval::learning::DelanPreprocessing;
use crate::rng::Rng;
use crate::sim::rig::{RigEffect, RigEffects};
use crate::sim::{PlantConfig, PlantMode, CONTROL_PERIOD_S};
use crate::sysid::fit::{Derivatives, FitOptions};
use crate::systems::System;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;
use core::fmt;
use serde::{Deserialize, Serialize};

/// Random-stream id from which the test trajectory's seed is drawn (`Rng::stream(seed, TEST_STREAM)`).
pub const TEST_STREAM: u64 = 0x7465_7374_7472; // ASCII "testtr"

/// `δ` of the nMSE (the paper's "small constant", as `lab-native eval` and SysID use).
pub const NMSE_DELTA: f64 = 1e-3;

/// How much work one [`Table1Run::step`] does.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChunkSizes {
    /// Simulated control periods per exploration chunk.
    pub explore_periods: u64,
    /// Training steps per chunk.
    pub train_steps: u64,
    /// Trials per chunk.
    pub trials: u32,
}

impl Default for ChunkSizes {
    fn default() -> Self {
        Self { explore_periods: 5_000, train_steps: 50, trials: 1 }
    }
}

/// The balance law after the swing-up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Balancer {
    /// The lab's LQR ([`BalanceGains::for_system`](crate::control::balance::BalanceGains::for_system)).
    #[default]
    Lqr,
    /// The paper's kind, a hand-tuned PD ([`BalanceGains::paper_pd`](crate::control::balance::BalanceGains::paper_pd)).
    Pd,
}

impl Balancer {
    /// Identifier on the command line and in files.
    pub const fn id(self) -> &'static str {
        match self {
            Self::Lqr => "lqr",
            Self::Pd => "pd",
        }
    }
    /// Parse [`id`](Self::id).
    pub fn from_id(s: &str) -> Option<Self> {
        [Self::Lqr, Self::Pd].into_iter().find(|b| b.id() == s)
    }
    /// The gains of `system`'s balancer.
    pub const fn gains(self, system: System) -> crate::control::balance::BalanceGains {
        match self {
            Self::Lqr => crate::control::balance::BalanceGains::for_system(system),
            Self::Pd => crate::control::balance::BalanceGains::paper_pd(system),
        }
    }
}

/// Everything about a reproduction run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Table1Config {
    /// Seed of everything: exploration, test trajectory, training, trials.
    pub seed: u64,
    /// Trials per model and cell (the paper: 30).
    pub trials: u32,
    /// Systems, in the table's column order.
    pub systems: Vec<System>,
    /// Plants of each system, in column order.
    pub plants: Vec<PlantMode>,
    /// Exploration duration (s); `None`: the paper's (120 s Furuta, 240 s Cartpole).
    pub exploration_s: Option<f64>,
    /// Test trajectory duration (s); `None`: 10 s Furuta, 20 s Cartpole.
    pub test_s: Option<f64>,
    /// DeLaN training; `energy_clamp.energy_j = 0` is replaced by the plant's `E*` and empty
    /// `architecture.features` by the system's joints (Cartpole: prismatic cart, revolute pendulum).
    pub train: TrainConfig,
    /// DeLaN's data preparation.
    pub delan_data: DelanPreprocessing,
    /// The SysID fit.
    pub sysid: FitOptions,
    /// The balancer every model's controller uses (the paper's PD or the lab's LQR; both designed on
    /// the analytic model and fixed).
    pub balancer: Balancer,
    /// Fit SysID on the very data DeLaN trains on (its [`delan_data`](Self::delan_data) preparation,
    /// the fit then taking the derivatives as recorded, no parallel filter): one preprocessing for
    /// every model, as the `rig` protocol prescribes. Off: SysID prepares the raw exploration data by
    /// [`sysid`](Self::sysid)'s own options.
    pub shared_preprocessing: bool,
    /// On the `rig` plant, switch on only these effects of the committed configuration (the realistic
    /// plant plus these departures; empty: none of them), for the ablation table; `None`: every effect.
    /// Ignored on the other plants.
    pub rig_only: Option<Vec<RigEffect>>,
    /// The two trials whose orbits are kept for Fig. 5.
    pub orbit_trials: [u32; 2],
    /// Keep every this many periods of those orbits.
    pub orbit_stride: u32,
    /// Work per step.
    pub chunks: ChunkSizes,
}

impl Default for Table1Config {
    fn default() -> Self {
        Self::paper(0)
    }
}

impl Table1Config {
    /// The full reproduction: 30 trials, the paper's exploration durations, 30 000 training steps.
    pub fn paper(seed: u64) -> Self {
        let train = TrainConfig { steps: 30_000, seed, ..TrainConfig::default() };
        Self {
            seed,
            trials: 30,
            systems: vec![System::Cartpole, System::Furuta],
            plants: vec![PlantMode::Ideal, PlantMode::Realistic],
            exploration_s: None,
            test_s: None,
            train,
            delan_data: DelanPreprocessing::default(),
            sysid: FitOptions {
                derivatives: Derivatives::ZeroPhase { cutoff_rad_s: 200.0 },
                parallel_filter_rad_s: 50.0,
                ..FitOptions::default()
            },
            balancer: Balancer::Lqr,
            shared_preprocessing: false,
            rig_only: None,
            orbit_trials: [0, 1],
            orbit_stride: 2,
            chunks: ChunkSizes::default(),
        }
    }

    /// A reduced run with the same structure, for tests: 2 trials, 12 s / 24 s of exploration, 4 s / 8 s
    /// test trajectories (scaled per system), 300 training steps.
    pub fn quick(seed: u64) -> Self {
        let mut c = Self::paper(seed);
        c.trials = 2;
        c.exploration_s = Some(12.0);
        c.test_s = Some(4.0);
        c.train.steps = 300;
        c.orbit_stride = 5;
        c
    }

    /// The smallest run that still passes through every stage, for tests of the pipeline and of what
    /// shells make of its result: one cell (`system` on `plant`), 2 trials, 3 s of exploration, a 1 s
    /// test trajectory, 6 training steps of a 2 × 8 network.
    pub fn tiny(system: System, plant: PlantMode, seed: u64) -> Self {
        let mut c = Self::quick(seed);
        c.systems = vec![system];
        c.plants = vec![plant];
        c.trials = 2;
        c.exploration_s = Some(3.0);
        c.test_s = Some(1.0);
        c.train.steps = 6;
        c.train.batch_size = 64;
        c.train.architecture.hidden = vec![8, 8];
        c.chunks.explore_periods = 400;
        c.chunks.train_steps = 4;
        c
    }

    /// Exploration duration for `system` (s).
    pub fn exploration_duration_s(&self, system: System) -> f64 {
        let paper = ExplorationConfig::for_system(system).duration_s;
        match self.exploration_s {
            // The Cartpole explores twice as long as the Furuta pendulum, as in the paper.
            Some(d) => d * paper / ExplorationConfig::for_system(System::Furuta).duration_s,
            None => paper,
        }
    }

    /// The plant a cell of `system` on `plant` runs on: the committed configuration, except on the
    /// `rig` plant, where each seed is another physical unit (docs/reproduction.md, the rig
    /// protocol) and [`rig_only`](Self::rig_only) switches on only the effects it lists.
    pub fn plant_config(&self, system: System, plant: PlantMode) -> PlantConfig {
        let mut plant_config = PlantConfig::new(system, plant);
        if plant == PlantMode::Rig {
            if let Some(effects) = &self.rig_only {
                let full = RigEffects::for_system(system);
                plant_config.rig = RigEffects::none();
                plant_config.rig.ripple_period = full.ripple_period;
                for &effect in effects {
                    plant_config.rig.set(effect, &full);
                }
            }
            plant_config.rig.unit_seed = self.seed;
        }
        plant_config
    }

    /// Test trajectory duration for `system` (s).
    pub fn test_duration_s(&self, system: System) -> f64 {
        let scale = match system {
            System::Furuta => 1.0,
            System::Cartpole => 2.0,
        };
        self.test_s.unwrap_or(10.0) * scale
    }

    /// Check the numbers; the error names the field.
    pub fn validate(&self) -> Result<(), Table1Error> {
        let bad = |field: &str, message: String| Err(config_error(field, message));
        if self.trials == 0 || self.trials > crate::eval::trials::MAX_TRIALS {
            return bad("trials", format!("must be 1…{}, got {}", crate::eval::trials::MAX_TRIALS, self.trials));
        }
        if self.systems.is_empty() {
            return bad("systems", "needs at least one system".into());
        }
        if self.plants.is_empty() {
            return bad("plants", "needs at least one plant".into());
        }
        for (name, v) in [("exploration_s", self.exploration_s), ("test_s", self.test_s)] {
            if let Some(v) = v {
                if !(v.is_finite() && (1.0..=1800.0).contains(&v)) {
                    return bad(name, format!("must be in [1, 1800] s, got {v}"));
                }
            }
        }
        if self.train.steps == 0 {
            return bad("train.steps", "must be at least 1".into());
        }
        let c = self.delan_data.derivative_cutoff_rad_s;
        if !(c.is_finite() && c > 0.0 && c < core::f64::consts::PI / CONTROL_PERIOD_S) {
            return bad("delan_data.derivative_cutoff_rad_s", format!("must be in (0, π/T) rad/s, got {c}"));
        }
        self.sysid.validate().map_err(|e| config_error(&format!("sysid.{}", e.field), e.message))?;
        if self.orbit_stride == 0 {
            return bad("orbit_stride", "must be at least 1".into());
        }
        if self.chunks.explore_periods == 0 || self.chunks.train_steps == 0 || self.chunks.trials == 0 {
            return bad("chunks", "every chunk size must be at least 1".into());
        }
        Ok(())
    }
}

/// Something stopped the run: the field is a configuration field (`trials`) or the cell and stage
/// (`furuta.realistic.exploration`).
pub type Table1Error = crate::error::FieldError;

pub(super) fn config_error(field: &str, message: String) -> Table1Error {
    Table1Error::new(field, message)
}

pub(super) fn stage_error(system: System, plant: PlantMode, stage: Stage, message: impl fmt::Display) -> Table1Error {
    Table1Error::new(format!("{}.{}.{}", system.id(), plant.id(), stage.id()), message.to_string())
}

impl Table1Run {
    /// The exploration settings of `system` under `config`.
    pub fn exploration_config(config: &Table1Config, system: System) -> ExplorationConfig {
        ExplorationConfig {
            duration_s: config.exploration_duration_s(system),
            seed: config.seed,
            ..ExplorationConfig::for_system(system)
        }
    }

    /// The test trajectory's settings: the energy controller aiming at `E*` (one level), the
    /// exploration's command noise, a seed drawn from [`TEST_STREAM`].
    pub fn test_config(config: &Table1Config, system: System) -> ExplorationConfig {
        let duration_s = config.test_duration_s(system);
        ExplorationConfig {
            duration_s,
            seed: Rng::stream(config.seed, TEST_STREAM).next_u64(),
            energy_levels: vec![1.0],
            level_duration_s: duration_s,
            ..ExplorationConfig::for_system(system)
        }
    }

    /// The DeLaN training configuration of a cell.
    pub fn train_config(config: &Table1Config, plant: &PlantConfig) -> TrainConfig {
        // An energy clamp without an energy is one the settings left open.
        let clamp_set = config.train.energy_clamp.energy_j != 0.0;
        crate::eval::learning::complete_train_config(
            config.train.clone(),
            plant.system(),
            plant.model.upright_energy_j(),
            clamp_set,
        )
    }
}
