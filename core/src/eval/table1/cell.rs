//! One cell of the table (a system on a plant) while it runs: its settings, the stage it is at
//! ([`CellStage`], carrying the stage's own state) and what the stages have produced so far.

use super::Table1Run;
use super::{CellResult, DataSummary, DelanSummary, EnergyDiagnostic, Stage, SysidSummary, Table1Config, Table1Error};
use crate::any_model::ModelKind;
use crate::collect::Explorer;
use crate::control::safety::SafetyConfig;
use crate::control::ControlGains;
use crate::dataset::Dataset;
use crate::delan::file::DelanFile;
use crate::delan::metrics::Evaluation;
use crate::delan::train::Trainer;
use crate::delan::DelanModel;
use crate::eval::trials::{feedback_settings, TrialConfig, TrialResult};
use crate::model::LagrangianModel;
use crate::sim::{PlantConfig, PlantMode};
use crate::sysid::fit::SysidFit;
use crate::systems::System;
use alloc::boxed::Box;
use alloc::vec::Vec;

/// The work of a cell, stage by stage.
#[derive(Clone, Debug)]
pub(super) enum CellStage {
    Exploration(Box<Explorer>),
    TestTrajectory(Box<Explorer>),
    Sysid,
    DelanSetup,
    Training,
    Evaluation,
    Trials { model: usize, next: u32 },
    Done,
}

impl CellStage {
    /// The public name of the stage.
    pub(super) fn stage(&self) -> Stage {
        match self {
            Self::Exploration(_) => Stage::Exploration,
            Self::TestTrajectory(_) => Stage::TestTrajectory,
            Self::Sysid => Stage::Sysid,
            Self::DelanSetup => Stage::DelanSetup,
            Self::Training => Stage::Training,
            Self::Evaluation => Stage::Evaluation,
            Self::Trials { .. } => Stage::Trials,
            Self::Done => Stage::Done,
        }
    }
}

/// A cell's settings and everything its stages have produced.
#[derive(Clone, Debug)]
pub(super) struct Cell {
    pub(super) system: System,
    pub(super) plant: PlantMode,
    pub(super) plant_config: PlantConfig,
    pub(super) gains: ControlGains,
    pub(super) trial_config: TrialConfig,
    pub(super) stage: CellStage,
    pub(super) exploration: Option<Dataset<2>>,
    pub(super) exploration_summary: Option<DataSummary>,
    pub(super) test: Option<Dataset<2>>,
    pub(super) test_summary: Option<DataSummary>,
    pub(super) sysid: Option<SysidFit>,
    pub(super) sysid_summary: Option<SysidSummary>,
    pub(super) trainer: Option<Box<Trainer<f32, 2>>>,
    pub(super) delan: Option<DelanModel<2>>,
    pub(super) delan_file: Option<DelanFile>,
    pub(super) delan_summary: Option<DelanSummary>,
    pub(super) evaluations: [Option<Evaluation>; 3],
    pub(super) energy: [Option<EnergyDiagnostic>; 3],
    pub(super) trials: [Vec<TrialResult>; 3],
    pub(super) orbits: [Vec<TrialResult>; 3],
    pub(super) result: Option<CellResult>,
}

impl Cell {
    /// The cell of `system` on `plant` under `config`, at the start of its exploration.
    pub(super) fn new(config: &Table1Config, system: System, plant: PlantMode) -> Result<Self, Table1Error> {
        let plant_config = config.plant_config(system, plant);
        let mut gains = ControlGains::for_system(system);
        gains.balance = config.balancer.gains(system);
        gains.safety = SafetyConfig::for_model(&plant_config.model);
        gains.feedback = feedback_settings(&plant_config);
        let trial_config = TrialConfig {
            trials: config.trials,
            seed: config.seed,
            orbit_stride: 0,
            ..TrialConfig::for_system(system)
        };
        let explorer = Explorer::new(&plant_config, Table1Run::exploration_config(config, system))
            .map_err(|e| super::config::stage_error(system, plant, Stage::Exploration, e))?;
        Ok(Self {
            system,
            plant,
            plant_config,
            gains,
            trial_config,
            stage: CellStage::Exploration(Box::new(explorer)),
            exploration: None,
            exploration_summary: None,
            test: None,
            test_summary: None,
            sysid: None,
            sysid_summary: None,
            trainer: None,
            delan: None,
            delan_file: None,
            delan_summary: None,
            evaluations: [None, None, None],
            energy: [None, None, None],
            trials: [Vec::new(), Vec::new(), Vec::new()],
            orbits: [Vec::new(), Vec::new(), Vec::new()],
            result: None,
        })
    }

    /// The model of `kind`, if the cell has it (yet).
    pub(super) fn model(&self, kind: ModelKind) -> Option<&dyn LagrangianModel<2>> {
        match kind {
            ModelKind::Analytic => Some(&self.plant_config.model),
            ModelKind::Sysid => self.sysid.as_ref().map(|f| &f.model as &dyn LagrangianModel<2>),
            ModelKind::Delan => self.delan.as_ref().map(|m| m as &dyn LagrangianModel<2>),
        }
    }
}
