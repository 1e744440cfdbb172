//! Exploration data for learning, as in the paper (§5.A): "a smooth exploration policy, i.e. the
//! energy controller using the analytic model, interacts for T seconds with the system" — 120 s on
//! the Furuta pendulum, 240 s on the Cartpole.
//!
//! The policy is the lab's one exploration policy, [`ExplorationPolicy`] (module
//! [`crate::control::explore`]: the swing-up law with the **analytic** model and balance disabled,
//! the desired energy stepping through `energy_levels` in a seeded random order, white noise of
//! `voltage_noise_v` on every command) — the same that drives the real rig in
//! `lab-native record --policy excite`. The plant's sensor pipeline measures the motion; by default
//! velocities and accelerations are then recomputed offline by a zero-phase filter at
//! `derivative_cutoff_rad_s` (the causal online estimates lag and are too noisy to learn
//! accelerations from — DESIGN §4 allows the offline filter for data sets), and the motor force from
//! the applied voltage and those velocities.
//!
//! [`Explorer`] runs in chunks (the browser records "faster than real time, with progress"); [`collect`]
//! runs it to the end.

use crate::control::explore::{ExplorationPolicy, ExplorationSettings};
use crate::control::ControlGains;
use crate::dataset::{columns, Dataset, ExtraColumn};
use crate::eval::preprocess::apply_zero_phase;
use crate::sim::plant::{Columns, ConfigError, Plant, PlantConfig, PlantSample};
use crate::sim::CONTROL_PERIOD_S;
use crate::systems::System;
use crate::{math, model::State};
use alloc::string::String;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

pub use crate::control::explore::EXPLORE_STREAM;

/// How to explore.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplorationConfig {
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Seed of the plant noise, the command noise and the level order.
    pub seed: u64,
    /// Desired energies as fractions of `E*`.
    pub energy_levels: Vec<f64>,
    /// Time spent at each level (s).
    pub level_duration_s: f64,
    /// Standard deviation of the white noise added to each command (V).
    pub voltage_noise_v: f64,
    /// Cut-off of the offline zero-phase derivative filter (rad/s); `None` keeps the online estimates.
    pub derivative_cutoff_rad_s: Option<f64>,
}

impl Default for ExplorationConfig {
    fn default() -> Self {
        Self::for_system(System::Furuta)
    }
}

impl ExplorationConfig {
    /// The paper's durations (120 s Furuta, 240 s Cartpole) and the lab's noise and level settings.
    /// The policy's settings are [`ExplorationSettings::for_system`].
    pub fn for_system(system: System) -> Self {
        let duration_s = match system {
            System::Furuta => 120.0,
            System::Cartpole => 240.0,
        };
        let p = ExplorationSettings::for_system(system);
        Self {
            duration_s,
            seed: p.seed,
            energy_levels: p.energy_levels,
            level_duration_s: p.level_duration_s,
            voltage_noise_v: p.voltage_noise_v,
            derivative_cutoff_rad_s: Some(200.0),
        }
    }

    /// The exploration policy's part of the configuration.
    pub fn policy_settings(&self) -> ExplorationSettings {
        ExplorationSettings {
            seed: self.seed,
            energy_levels: self.energy_levels.clone(),
            level_duration_s: self.level_duration_s,
            voltage_noise_v: self.voltage_noise_v,
        }
    }

    /// Check the numbers; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field: &str, message: String| Err(ConfigError { field: field.into(), message });
        // At least ten control periods: a shorter recording rounded to no period at all and was
        // written as a header without data.
        let min_s = 10.0 * CONTROL_PERIOD_S;
        if !(self.duration_s.is_finite() && self.duration_s >= min_s && self.duration_s <= 3600.0) {
            return bad("duration_s", alloc::format!("must be in [{min_s}, 3600] s, got {}", self.duration_s));
        }
        self.policy_settings().validate()?;
        if let Some(c) = self.derivative_cutoff_rad_s {
            if !(c.is_finite() && c > 0.0 && c < core::f64::consts::PI / CONTROL_PERIOD_S) {
                return bad("derivative_cutoff_rad_s", alloc::format!("must be in (0, π/T) rad/s, got {c}"));
            }
        }
        Ok(())
    }
}

/// How far an [`Explorer`] has come.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExploreProgress {
    /// Simulated time recorded so far (s).
    pub t_s: f64,
    /// Total to record (s).
    pub duration_s: f64,
    /// Samples recorded.
    pub samples: usize,
    /// Fraction done, 0..1.
    pub fraction: f64,
    /// All recorded.
    pub done: bool,
}

/// The exploration policy on a simulated plant, run in chunks.
#[derive(Clone, Debug)]
pub struct Explorer {
    plant: Plant,
    policy: ExplorationPolicy,
    config: ExplorationConfig,
    periods: u64,
    total: u64,
    samples: Vec<PlantSample>,
    modes: Vec<f64>,
}

impl Explorer {
    /// An explorer on a plant configuration (ideal or realistic), starting just off hanging at rest.
    pub fn new(plant_config: &PlantConfig, config: ExplorationConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let system = plant_config.system();
        let initial = State::new([0.0, core::f64::consts::PI - 0.05], [0.0, 0.0]);
        let plant = Plant::new(*plant_config, initial, config.seed)?;
        let mut gains = ControlGains::for_system(system);
        gains.safety = crate::control::safety::SafetyConfig::for_model(&plant_config.model);
        gains.feedback = crate::eval::trials::feedback_settings(plant_config);
        let policy =
            ExplorationPolicy::new(config.policy_settings(), plant_config.model.motor(), gains, CONTROL_PERIOD_S)?;
        let total = math::round(config.duration_s / CONTROL_PERIOD_S) as u64;
        Ok(Self {
            plant,
            policy,
            config,
            periods: 0,
            total,
            samples: Vec::with_capacity(total as usize),
            modes: Vec::with_capacity(total as usize),
        })
    }

    /// The current desired energy as a fraction of `E*`.
    pub fn energy_level(&self) -> f64 {
        self.policy.energy_level()
    }

    /// Run at most `max_periods` control periods.
    pub fn run(&mut self, max_periods: u64) -> ExploreProgress {
        let analytic = self.plant.config().model;
        let end = (self.periods.saturating_add(max_periods)).min(self.total);
        while self.periods < end {
            let t_s = self.periods as f64 * CONTROL_PERIOD_S;
            let step = self.policy.step(&analytic, &self.plant.feedback_state(), t_s);
            let sample = self.plant.step(step.voltage_v);
            self.samples.push(sample);
            self.modes.push(step.mode_code);
            self.periods += 1;
        }
        self.progress()
    }

    /// Progress so far.
    pub fn progress(&self) -> ExploreProgress {
        ExploreProgress {
            t_s: self.periods as f64 * CONTROL_PERIOD_S,
            duration_s: self.total as f64 * CONTROL_PERIOD_S,
            samples: self.samples.len(),
            fraction: if self.total == 0 { 1.0 } else { self.periods as f64 / self.total as f64 },
            done: self.periods >= self.total,
        }
    }

    /// The data set recorded so far (sensor columns, zero-phase derivatives if configured, truth in
    /// the extra columns, plus `mode` and provenance comments).
    pub fn dataset(&self) -> Dataset<2> {
        let mut names = PlantSample::extra_column_names(Columns::Sensor);
        names.push(columns::MODE.into());
        let mut extras: Vec<ExtraColumn> = names
            .into_iter()
            .map(|name| ExtraColumn { name, values: Vec::with_capacity(self.samples.len()) })
            .collect();
        let mut samples = Vec::with_capacity(self.samples.len());
        for (s, mode) in self.samples.iter().zip(&self.modes) {
            let (row, mut ex) = s.to_dataset(Columns::Sensor);
            ex.push(*mode);
            for (col, v) in extras.iter_mut().zip(ex) {
                col.values.push(v);
            }
            samples.push(row);
        }
        let system = self.plant.config().system();
        let mut data = Dataset {
            samples,
            extras,
            comments: alloc::vec![
                alloc::format!("system={}", system.id()),
                alloc::format!("plant={}", if self.plant.config().is_realistic() { "realistic" } else { "ideal" }),
                alloc::format!("source=exploration (energy controller, analytic model), seed={}", self.config.seed),
                alloc::format!(
                    "energy_levels={:?} level_duration_s={} voltage_noise_v={}",
                    self.config.energy_levels,
                    self.config.level_duration_s,
                    self.config.voltage_noise_v
                ),
            ],
        };
        if let Some(cutoff) = self.config.derivative_cutoff_rad_s {
            if apply_zero_phase(&mut data, &self.plant.config().model.motor(), cutoff).is_ok() {
                data.comments.push(alloc::format!("derivatives=zero-phase cutoff_rad_s={cutoff}"));
            }
        } else {
            data.comments.push("derivatives=online".into());
        }
        data
    }
}

/// Record a whole exploration run.
pub fn collect(plant_config: &PlantConfig, config: ExplorationConfig) -> Result<Dataset<2>, ConfigError> {
    let mut e = Explorer::new(plant_config, config)?;
    e.run(u64::MAX);
    Ok(e.dataset())
}
