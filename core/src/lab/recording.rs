//! Data in the lab: recording exploration data on a copy of the plant (the paper's policy, in
//! chunks beside the running simulation), importing a CSV data set, and the data prepared for training.

use super::*;

impl Lab {
    /// Start recording `duration_s` of exploration data (the paper's policy, `eval::explore`) on a copy
    /// of the current plant, beside the running simulation.
    pub fn start_recording(&mut self, duration_s: f64) -> Result<(), LabError> {
        if self.recorder.is_some() {
            return Err(LabError::Busy("a recording"));
        }
        let config =
            ExplorationConfig { duration_s, seed: self.setup.seed, ..ExplorationConfig::for_system(self.setup.system) };
        let e = Explorer::new(&self.setup.plant, config).map_err(|e| LabError::BadInput(e.to_string()))?;
        self.recorder = Some(e);
        Ok(())
    }

    /// Record up to `max_periods` more periods; when done the data set becomes [`dataset`](Self::dataset).
    pub fn run_recording(&mut self, max_periods: u64) -> Option<ExploreProgress> {
        let rec = self.recorder.as_mut()?;
        let p = rec.run(max_periods);
        if p.done {
            self.dataset = Some(rec.dataset());
            self.recorder = None;
        }
        Some(p)
    }

    /// Progress of the recording, if one runs.
    pub fn recording_progress(&self) -> Option<ExploreProgress> {
        self.recorder.as_ref().map(Explorer::progress)
    }

    /// The last recorded or imported data set.
    pub fn dataset(&self) -> Option<&Dataset<2>> {
        self.dataset.as_ref()
    }

    /// The data set prepared for DeLaN training the way every shell prepares it
    /// ([`learning::prepare_or_keep`](crate::eval::learning::prepare_or_keep): zero-phase derivatives
    /// and the matched torque low-pass where the data carry `voltage_applied`).
    pub fn training_dataset(&self) -> Option<Dataset<2>> {
        let data = self.dataset.as_ref()?;
        Some(crate::eval::learning::prepare_or_keep(data, &self.setup.plant.model.motor()).0)
    }

    /// Import a data set (CSV text in the dataset format); the error names line and column. A data set
    /// that says it is of the other system (its `# system=` comment) is refused: its motor, energy
    /// target and joints are not this system's (a data set without the comment is taken as this
    /// system's).
    pub fn import_dataset(&mut self, csv: &str) -> Result<usize, LabError> {
        let data = Dataset::<2>::from_csv(csv).map_err(|e| LabError::BadInput(e.to_string()))?;
        if let Some(other) = dataset_system(&data).filter(|s| *s != self.setup.system) {
            return Err(LabError::BadInput(format!(
                "the data set is of the {} (its `# system={}` comment), not the {}: switch the system first",
                other.display_name(),
                other.id(),
                self.setup.system.display_name()
            )));
        }
        if data.len() < 10 {
            return Err(LabError::BadInput(format!("the data set has {} samples; at least 10 are needed", data.len())));
        }
        let n = data.len();
        self.dataset = Some(data);
        Ok(n)
    }
}

/// The system a data set says it is of (its `# system=furuta|cartpole` comment), if it says.
pub(super) fn dataset_system(data: &Dataset<2>) -> Option<System> {
    data.comment("system").and_then(System::from_id)
}
