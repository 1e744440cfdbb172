//! The lab's setup: what a user can set and share ([`Setup`]: system, plant, gains, model, ghost,
//! seed), the errors the lab returns, and the [`Lab`] methods that change the setup live.

use super::*;
use crate::sim::rig::{RigEffect, RigEffects};

/// Everything a user can set and share: system, plant, gains, model, ghost, seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Setup {
    /// The system.
    pub system: System,
    /// The simulated rig (parameters, ideal/realistic, noise, sensors).
    pub plant: PlantConfig,
    /// Every controller gain.
    pub gains: ControlGains,
    /// The model the controller uses.
    pub model: ModelKind,
    /// The model the ghost's controller uses, if a ghost runs.
    pub ghost: Option<ModelKind>,
    /// Seed of the plant noise and the recorder.
    pub seed: u64,
}

impl Default for Setup {
    fn default() -> Self {
        Self::for_system(System::Furuta)
    }
}

/// A setup that cannot be used, and why (the field is a dotted path).
pub type SetupError = crate::error::FieldError;

pub(super) fn setup_err(field: &str, message: impl Into<String>) -> SetupError {
    SetupError { field: field.to_string(), message: message.into() }
}

impl Setup {
    /// The defaults of a system: the ideal plant with the published parameters, the documented gains
    /// (safety limits from the plant), the analytic model, no ghost, seed 0.
    pub fn for_system(system: System) -> Self {
        Self::preset(system, PlantMode::Ideal)
    }

    /// A system's defaults on the ideal or the realistic plant.
    pub fn preset(system: System, mode: PlantMode) -> Self {
        let plant = PlantConfig::new(system, mode);
        Self { system, plant, gains: default_gains(&plant), model: ModelKind::Analytic, ghost: None, seed: 0 }
    }

    /// The paper's Furuta experiment: QUBE-Servo 2 on the realistic plant (the stand-in for the real rig).
    pub fn paper_furuta() -> Self {
        Self::preset(System::Furuta, PlantMode::Realistic)
    }

    /// The paper's Cartpole experiment: IP02 on the realistic plant.
    pub fn paper_cartpole() -> Self {
        Self::preset(System::Cartpole, PlantMode::Realistic)
    }

    /// Check the setup; the error names the field.
    pub fn validate(&self) -> Result<(), SetupError> {
        if self.plant.system() != self.system {
            return Err(setup_err(
                "plant.model",
                format!("describes `{}` but the system is `{}`", self.plant.system().id(), self.system.id()),
            ));
        }
        self.plant.validate().map_err(|e| setup_err(&format!("plant.{}", e.field), e.message))?;
        self.gains.validate().map_err(|e| setup_err(&format!("gains.{}", e.field), e.message))?;
        Ok(())
    }

    /// What a fragment is written against and read over: the system's defaults, with the `rig`
    /// plant's committed effects in place (so a link to the `rig` plant names only the toggles that
    /// differ from them, e.g. `plant.rig.deadband_v=0`).
    fn fragment_base(system: System) -> serde_json::Value {
        let mut base = serde_json::to_value(Self::for_system(system)).unwrap_or_default();
        if let (Some(plant), Ok(rig)) = (
            base.get_mut("plant").and_then(|p| p.as_object_mut()),
            serde_json::to_value(RigEffects::for_system(system)),
        ) {
            plant.insert("rig".into(), rig);
        }
        base
    }

    /// The setup as a URL fragment (without `#`): `system=…` and the settings that differ from the
    /// system's defaults. The `rig` plant's effects are written on the `rig` plant only (elsewhere
    /// they are not used).
    pub fn to_fragment(&self) -> String {
        let mut value = serde_json::to_value(self).unwrap_or_default();
        if let Some(plant) = value.get_mut("plant").and_then(|p| p.as_object_mut()) {
            match self.plant.rig_effects().map(serde_json::to_value) {
                Some(Ok(rig)) => {
                    plant.insert("rig".into(), rig);
                }
                _ => {
                    plant.remove("rig");
                }
            }
        }
        let diff = share::to_fragment(&value, &Self::fragment_base(self.system));
        let mut out = format!("system={}", self.system.id());
        for pair in diff.split('&').filter(|p| !p.is_empty() && !p.starts_with("system=")) {
            out.push('&');
            out.push_str(pair);
        }
        out
    }

    /// Read a fragment written by [`to_fragment`](Self::to_fragment) (an untrusted string: every
    /// key, type and range is checked; the error names the setting).
    pub fn from_fragment(fragment: &str) -> Result<Self, SetupError> {
        let f = fragment.strip_prefix('#').unwrap_or(fragment);
        let mut system = System::Furuta;
        for pair in f.split('&') {
            if let Some(v) = pair.strip_prefix("system=") {
                system = System::from_id(v).ok_or_else(|| {
                    setup_err("system", format!("unknown system `{v}` (expected furuta or cartpole)"))
                })?;
            }
        }
        let value: serde_json::Value =
            share::from_fragment(f, &Self::fragment_base(system)).map_err(|e| setup_err(&e.field, e.message))?;
        let mut setup: Setup = serde_json::from_value(value).map_err(|e| setup_err("", format!("{e}")))?;
        setup.validate()?;
        if setup.plant.mode != PlantMode::Rig {
            // Not used off the rig plant (and not written there): the plant's preset value.
            setup.plant.rig = RigEffects::none();
        }
        Ok(setup)
    }
}

fn not_rig() -> LabError {
    setup_err("plant.mode", "the rig effects act on the rig plant only: select it first").into()
}

/// The documented gains of the plant's system with the safety limits from its parameters and the
/// feedback conditioning its sensors need.
pub fn default_gains(plant: &PlantConfig) -> ControlGains {
    let mut gains = ControlGains::for_system(plant.system());
    gains.safety = SafetyConfig::for_model(&plant.model);
    gains.feedback = trials::feedback_settings(plant);
    gains
}

/// What the lab refuses to do, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LabError {
    /// The setup is not usable.
    Setup(SetupError),
    /// The chosen model does not exist yet (not learned or imported).
    ModelMissing(ModelKind),
    /// A model file or data set is wrong.
    BadInput(String),
    /// Another job is already running.
    Busy(&'static str),
}

impl fmt::Display for LabError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Setup(e) => write!(f, "{e}"),
            Self::ModelMissing(k) => write!(
                f,
                "there is no {} model yet: {}",
                k.display_name(),
                match k {
                    ModelKind::Sysid => "record data and fit one, or import a SysID model file",
                    ModelKind::Delan => "record data and train one, or import a DeLaN model file",
                    ModelKind::Analytic => "the analytic model always exists",
                }
            ),
            Self::BadInput(m) => f.write_str(m),
            Self::Busy(what) => write!(f, "{what} is already running"),
        }
    }
}

impl From<SetupError> for LabError {
    fn from(e: SetupError) -> Self {
        Self::Setup(e)
    }
}

impl Lab {
    /// The current setup.
    pub fn setup(&self) -> &Setup {
        &self.setup
    }

    /// Apply a whole setup (e.g. from a shared link). Learned models are kept; a model kind that does
    /// not exist yet falls back to the analytic model (the returned notice says so).
    pub fn apply_setup(&mut self, setup: Setup) -> Result<Option<String>, LabError> {
        setup.validate()?;
        let same_system = setup.system == self.setup.system;
        // A recording runs on its own copy of the plant: it goes on through a change of settings, but
        // not into another system (the page's Learn would wait for it forever).
        if self.recorder.is_some() && !same_system {
            return Err(LabError::BadInput(
                "the system cannot change while a recording runs: wait for it to finish".into(),
            ));
        }
        // Built first, so that a setup it refuses leaves this lab as it was.
        let mut next = Self::with_setup(setup.clone())?;
        next.learned = core::mem::take(&mut self.learned);
        // The data set belongs to its system: another system's motor and energy target would train a
        // wrong model from it (the page keeps one stored data set per system). The same for a batch
        // of trials.
        next.dataset = self.dataset.take().filter(|_| same_system);
        next.recorder = self.recorder.take();
        next.trials = self.trials.take().filter(|_| same_system);
        let (running, speed) = (self.running, self.speed);
        next.running = running;
        next.speed = speed;
        let mut notice = None;
        if next.model_exists(setup.model).is_ok() {
            next.setup.model = setup.model;
        } else {
            notice = Some(format!("{}; using the analytic model", LabError::ModelMissing(setup.model)));
        }
        next.setup.ghost = setup.ghost.filter(|k| next.model_exists(*k).is_ok());
        next.rebuild_ghost();
        *self = next;
        Ok(notice)
    }

    /// Switch system (its defaults; the other system's learned models are kept for later).
    pub fn set_system(&mut self, system: System) -> Result<(), LabError> {
        if system != self.setup.system {
            let mut s = Setup::for_system(system);
            // The same kind of plant (ideal, realistic or rig) for the other system, at its presets.
            s.plant = PlantConfig::new(system, self.setup.plant.mode);
            if let Some(rig) = self.setup.plant.rig_effects() {
                // The toggles carry over: what is off here is off there too.
                s.plant.rig = rig.carried_to(self.setup.system, system);
            }
            s.gains = default_gains(&s.plant);
            s.seed = self.setup.seed;
            self.apply_setup(s)?;
        }
        Ok(())
    }

    /// Change every gain live (validated; the mode is kept).
    pub fn set_gains(&mut self, gains: ControlGains) -> Result<(), LabError> {
        gains.validate().map_err(|e| setup_err(&format!("gains.{}", e.field), e.message))?;
        self.setup.gains = gains;
        self.controller.set_gains(gains);
        if let Some(g) = &mut self.ghost {
            g.controller.set_gains(gains);
        }
        Ok(())
    }

    /// Change the energy gain `k_E` live (an invalid gain, e.g. NaN, is an error and changes nothing).
    pub fn set_energy_gain(&mut self, k_e: f64) -> Result<(), LabError> {
        let mut g = self.setup.gains;
        g.swing_up.energy_gain = k_e;
        self.set_gains(g)
    }

    /// Change the plant live (parameters, ideal/realistic, noise; the system must stay the same). The
    /// feedback conditioning follows the plant's sensors; the state is kept.
    pub fn set_plant(&mut self, plant: PlantConfig) -> Result<(), LabError> {
        if plant.system() != self.setup.system {
            return Err(setup_err("plant.model", "cannot change the system through the plant; switch system").into());
        }
        plant.validate().map_err(|e| setup_err(&format!("plant.{}", e.field), e.message))?;
        self.plant.set_config(plant).map_err(|e| setup_err(&format!("plant.{}", e.field), e.message))?;
        if let Some(g) = &mut self.ghost {
            g.plant.set_config(plant).map_err(|e| setup_err(&format!("plant.{}", e.field), e.message))?;
        }
        self.setup.plant = plant;
        let mut gains = self.setup.gains;
        gains.feedback = trials::feedback_settings(&plant);
        self.set_gains(gains)
    }

    /// Switch the plant between ideal, realistic and rig, live (parameters and state kept). Every plant
    /// but the ideal one has the real bridge's one-period actuation delay. Entering the `rig` plant
    /// with no effects set gives the system's committed configuration ([`RigEffects::for_system`]);
    /// leaving it keeps its toggles (unused) for the next visit.
    pub fn set_plant_mode(&mut self, mode: PlantMode) -> Result<(), LabError> {
        let mut plant = self.setup.plant;
        plant.mode = mode;
        plant.actuation_delay = mode != PlantMode::Ideal;
        if mode == PlantMode::Rig && plant.rig.is_off() {
            plant.rig = RigEffects::for_system(self.setup.system);
        }
        self.set_plant(plant)
    }

    /// The `rig` plant's effects in use (`None` on the other plants).
    pub fn rig_effects(&self) -> Option<&RigEffects> {
        self.setup.plant.rig_effects()
    }

    /// Switch one effect of the `rig` plant on (at the system's committed magnitude,
    /// [`RigEffects::for_system`]) or off, live: the plant's unit is rebuilt with the new effects
    /// (same unit seed), the state is kept. An effect the system's rig does not have
    /// ([`RigEffect::absent_because`]) stays off. Only on the `rig` plant (an error elsewhere).
    pub fn set_rig_effect(&mut self, effect: RigEffect, on: bool) -> Result<(), LabError> {
        let mut rig = *self.rig_effects().ok_or_else(not_rig)?;
        if on {
            rig.set(effect, &RigEffects::for_system(self.setup.system));
        } else {
            rig.clear(effect);
        }
        self.set_rig_effects(rig)
    }

    /// Every effect of the `rig` plant on (the committed configuration) or off, keeping the unit seed;
    /// only on the `rig` plant.
    pub fn set_all_rig_effects(&mut self, on: bool) -> Result<(), LabError> {
        let mut rig = *self.rig_effects().ok_or_else(not_rig)?;
        for e in RigEffect::ALL {
            if on {
                rig.set(e, &RigEffects::for_system(self.setup.system));
            } else {
                rig.clear(e);
            }
        }
        self.set_rig_effects(rig)
    }

    fn set_rig_effects(&mut self, rig: RigEffects) -> Result<(), LabError> {
        let mut plant = self.setup.plant;
        plant.rig = rig;
        self.set_plant(plant)
    }

    /// Change the seed of the plant noise (restarts the run).
    pub fn set_seed(&mut self, seed: u64) -> Result<(), LabError> {
        self.setup.seed = seed;
        self.reset()
    }
}
