//! The SysID fit in a worker: starting it and installing the fitted model.

use super::App;
use crate::dom::{set_data, set_text};
use crate::worker_client::WorkerClient;
use crate::worker_protocol::{self, Request, Response};

impl App {
    /// Fit SysID on the current data set in a worker, prepared as DeLaN's training data are
    /// ([`Lab::training_dataset`](lab_core::lab::Lab::training_dataset)): one preprocessing for every
    /// learned model (docs/reproduction.md), and the causal estimates a rig records, which make the
    /// fit's mass matrix indefinite, re-derived from the positions.
    pub fn start_sysid(&mut self) -> Result<(), String> {
        let data = self.lab.training_dataset().ok_or("record or import a data set first")?;
        let worker = WorkerClient::spawn()?;
        worker.send(
            &Request::FitSysid { system: self.lab.setup().system.id().into() },
            Some(worker_protocol::rows_from_dataset(&data)),
        )?;
        self.sysid_worker = Some(worker);
        self.sysid_system = self.lab.setup().system;
        set_text(&self.el.txt_sysid, "fitting…");
        Ok(())
    }

    /// The SysID worker's messages since the last frame.
    pub(super) fn handle_sysid(&mut self) {
        let responses: Vec<Response> = self.sysid_worker.as_ref().map(WorkerClient::drain).unwrap_or_default();
        for r in responses {
            match r {
                Response::Sysid { json, summary } => {
                    self.sysid_worker = None;
                    // Into the slots of the system it was fitted for, which the user may have left.
                    let system = self.sysid_system;
                    match self.lab.install_model_file_for(system, &json) {
                        Ok(_) => {
                            self.store(&format!("model/{}/sysid", system.id()), &json);
                            if system == self.lab.setup().system {
                                set_text(&self.el.txt_sysid, &format!("fitted: {summary}"));
                                set_data("sysid", "fitted");
                                self.refresh_model_options();
                            } else {
                                set_text(
                                    &self.el.txt_sysid,
                                    &format!(
                                        "fitted for the {} (switch back to use it): {summary}",
                                        system.display_name()
                                    ),
                                );
                            }
                        }
                        Err(e) => set_text(&self.el.txt_sysid, &format!("the fit could not be used: {e}")),
                    }
                }
                Response::Error { message } => {
                    self.sysid_worker = None;
                    set_text(&self.el.txt_sysid, &format!("SysID failed: {message}"));
                }
                _ => {}
            }
        }
    }
}
