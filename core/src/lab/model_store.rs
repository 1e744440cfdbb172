//! The models the lab's controller can use: the manufacturer's analytic model and, once learned or
//! imported, a SysID fit and a DeLaN per system, each kept with the file it came from; choosing the
//! model in use and the ghost's.

use super::*;

/// A learned or imported model and the file it came from (for export, byte for byte).
#[derive(Clone, Debug)]
pub(super) struct Stored {
    pub(super) model: AnyModel,
    pub(super) file: String,
}

#[derive(Clone, Debug, Default)]
pub(super) struct Learned {
    pub(super) sysid: Option<Stored>,
    pub(super) delan: Option<Stored>,
}

pub(super) fn system_index(s: System) -> usize {
    match s {
        System::Furuta => 0,
        System::Cartpole => 1,
    }
}

/// The model of `kind`, if it exists.
pub(super) fn model_of<'a>(
    kind: ModelKind,
    nominal: &'a AnalyticModel,
    learned: &'a Learned,
) -> Option<&'a dyn LagrangianModel<2>> {
    match kind {
        ModelKind::Analytic => Some(nominal),
        ModelKind::Sysid => learned.sysid.as_ref().map(|s| s.model.as_dyn()),
        ModelKind::Delan => learned.delan.as_ref().map(|s| s.model.as_dyn()),
    }
}

impl Lab {
    pub(super) fn model_exists(&self, kind: ModelKind) -> Result<(), LabError> {
        model_of(kind, &self.nominal, &self.learned[system_index(self.setup.system)])
            .map(|_| ())
            .ok_or(LabError::ModelMissing(kind))
    }

    /// Which kinds of model exist for the current system.
    pub fn available_models(&self) -> Vec<ModelKind> {
        ModelKind::ALL.into_iter().filter(|k| self.model_exists(*k).is_ok()).collect()
    }

    /// Choose the model the controller uses; takes effect at the next period.
    pub fn set_model(&mut self, kind: ModelKind) -> Result<(), LabError> {
        self.model_exists(kind)?;
        self.setup.model = kind;
        Ok(())
    }

    /// Run a ghost with `kind` from the current state, or stop it (`None`).
    pub fn set_ghost(&mut self, kind: Option<ModelKind>) -> Result<(), LabError> {
        if let Some(k) = kind {
            self.model_exists(k)?;
        }
        self.setup.ghost = kind;
        self.rebuild_ghost();
        Ok(())
    }

    pub(super) fn rebuild_ghost(&mut self) {
        self.history.ghost_orbit.clear();
        self.ghost =
            self.setup.ghost.map(|kind| Ghost { kind, plant: self.plant.clone(), controller: self.controller });
    }

    /// Install a model file (SysID or DeLaN JSON, as `lab-native` writes and loads them) for the
    /// current system; returns its kind. An analytic file is refused (the analytic model is fixed), and
    /// so is a DeLaN file whose recorded quality-gate verdict is not ready
    /// ([`recorded_gate`](crate::any_model::recorded_gate)): the lab never swaps in a rejected model.
    pub fn install_model_file(&mut self, text: &str) -> Result<ModelKind, LabError> {
        self.install_model_file_for(self.setup.system, text)
    }

    /// [`install_model_file`](Self::install_model_file) into `system`'s slots, whichever system the lab
    /// shows (a training that finished after the user switched system keeps its model for that system).
    pub fn install_model_file_for(&mut self, system: System, text: &str) -> Result<ModelKind, LabError> {
        let model = crate::any_model::load_model_file(text, system).map_err(|e| LabError::BadInput(e.to_string()))?;
        if let Some(why) = crate::any_model::gate_refusal(
            text,
            "not installed (`lab-native swingup --allow-rejected-model` runs it anyway)",
        ) {
            return Err(LabError::BadInput(why));
        }
        let kind = model.kind();
        self.store(system, kind, Stored { model, file: text.to_string() }).map_err(|_| {
            LabError::BadInput(
                "kind: analytic model files are for lab-native; the lab's analytic model is the manufacturer's".into(),
            )
        })?;
        Ok(kind)
    }

    /// Put `stored` in the `slot` of `system`; the analytic model's slot does not exist.
    fn store(&mut self, system: System, slot: ModelKind, stored: Stored) -> Result<(), LabError> {
        let learned = &mut self.learned[system_index(system)];
        match slot {
            ModelKind::Sysid => learned.sysid = Some(stored),
            ModelKind::Delan => learned.delan = Some(stored),
            ModelKind::Analytic => return Err(LabError::BadInput("slot: the analytic model is fixed".into())),
        }
        Ok(())
    }

    /// Put `model` in the `slot` for the current system *without* the loader's probe
    /// ([`load_model_file`](crate::any_model::load_model_file)) and with no file to export: test
    /// support, for what the lab does when a model that passed loading turns non-finite mid-run.
    /// Everything else installs files through [`install_model_file`](Self::install_model_file).
    #[doc(hidden)]
    pub fn install_unprobed_model(&mut self, slot: ModelKind, model: AnyModel) -> Result<(), LabError> {
        self.store(self.setup.system, slot, Stored { model, file: String::new() })
    }

    /// The file a learned or imported model came from (for export), if it exists.
    pub fn model_file(&self, kind: ModelKind) -> Option<&str> {
        let learned = &self.learned[system_index(self.setup.system)];
        match kind {
            ModelKind::Analytic => None,
            ModelKind::Sysid => learned.sysid.as_ref().map(|s| s.file.as_str()),
            ModelKind::Delan => learned.delan.as_ref().map(|s| s.file.as_str()),
        }
    }
}
