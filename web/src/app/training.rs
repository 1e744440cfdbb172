//! DeLaN training in a worker (one, or two data-parallel replicas): starting it, its progress,
//! snapshots and final model, the loss history for the plot, the buttons.

use super::App;
use crate::dom::{set_data, set_text};
use crate::views::LossPoint;
use crate::worker_client::WorkerClient;
use crate::worker_protocol::{self, Request, Response};
use lab_core::systems::System;
use web_sys::HtmlElement;

/// The state of the DeLaN training job as the page shows it.
#[derive(Default)]
pub struct Training {
    /// The worker, while it trains.
    pub worker: Option<WorkerClient>,
    /// Paused.
    pub paused: bool,
    /// Loss history for the plot.
    pub losses: Vec<LossPoint>,
    /// Last progress line.
    pub status: String,
    /// The system being trained.
    pub system: Option<System>,
    /// The second replica of data-parallel training (its errors are shown; the leader reports).
    pub helper: Option<WorkerClient>,
}

impl App {
    /// Start training a DeLaN on the current data set in a worker.
    pub fn start_training(&mut self, settings_json: &str) -> Result<(), String> {
        // One run at a time: a second would terminate the first's workers unasked, and its final model
        // would finish the one-click flow as if it were the flow's.
        if self.training.worker.is_some() {
            return Err("a training run is going: stop it first".into());
        }
        if self.learn_flow.is_some_and(|f| !f.training) {
            return Err("Learn is recording: its training starts when the recording is done".into());
        }
        let data = self.lab.training_dataset().ok_or("record or import a data set first")?;
        let system = self.lab.setup().system;
        let rows = worker_protocol::rows_from_dataset(&data);
        let want_two = crate::wiring::train_workers() >= 2;
        let worker = WorkerClient::spawn()?;
        let mut helper = None;
        let mut replicas = 1;
        if want_two {
            // Two replicas, one per core, swapping shard gradients over a MessageChannel; one worker
            // where a second cannot be had.
            match (web_sys::MessageChannel::new(), WorkerClient::spawn()) {
                (Ok(channel), Ok(second)) => {
                    let request = |index| Request::Train {
                        system: system.id().into(),
                        config: settings_json.into(),
                        replica: Some(worker_protocol::Replica { index, count: 2 }),
                    };
                    worker.send_with_port(&request(0), rows.clone(), &channel.port1())?;
                    second.send_with_port(&request(1), rows.clone(), &channel.port2())?;
                    helper = Some(second);
                    replicas = 2;
                }
                _ => web_sys::console::warn_1(&"two-worker training unavailable; training in one worker".into()),
            }
        }
        if helper.is_none() {
            worker.send(
                &Request::Train { system: system.id().into(), config: settings_json.into(), replica: None },
                Some(rows),
            )?;
        }
        set_data("trainWorkers", &replicas.to_string());
        self.training = Training {
            worker: Some(worker),
            paused: false,
            losses: Vec::new(),
            status: String::new(),
            system: Some(system),
            helper,
        };
        set_text(&self.el.txt_train, "starting the worker…");
        self.set_training_buttons(true);
        set_data("trainDone", "");
        Ok(())
    }

    /// Enable the training buttons for a running (or not) job.
    pub fn set_training_buttons(&self, running: bool) {
        let set = |el: &HtmlElement, disabled: bool| {
            if disabled {
                let _ = el.set_attribute("disabled", "");
            } else {
                let _ = el.remove_attribute("disabled");
            }
        };
        set(&self.el.btn_train, running);
        set(&self.el.btn_pause, !running);
        set(&self.el.btn_stop, !running);
        self.el.btn_pause.set_text_content(Some(if self.training.paused { "Resume" } else { "Pause" }));
    }

    /// The training workers' messages since the last frame (the leader's, and the helper's errors).
    pub(super) fn handle_training(&mut self) {
        let mut responses: Vec<Response> = self.training.worker.as_ref().map(WorkerClient::drain).unwrap_or_default();
        if let Some(h) = &self.training.helper {
            // The second replica only reports failures; the leader reports everything else.
            responses.extend(h.drain().into_iter().filter(|r| matches!(r, Response::Error { .. })));
        }
        for r in responses {
            self.on_training(r);
            if self.training.worker.is_none() {
                // The run ended (its model, or an error): what came after it in the same batch — a
                // worker's "no training is running" to a late pause or learning rate — is not news.
                break;
            }
        }
    }

    /// One message of the training job.
    fn on_training(&mut self, r: Response) {
        match r {
            Response::Ready => {}
            Response::Progress {
                step,
                steps,
                learning_rate,
                loss,
                steps_per_s,
                samples_per_s,
                paused,
                gate,
                recoveries,
            } => {
                self.training.losses.push(LossPoint {
                    step: step as f64,
                    terms: [loss.inverse, loss.forward, loss.energy_conservation, loss.energy_coherence, loss.total],
                });
                if self.training.losses.len() > 4000 {
                    // Keep the plot light: drop every other old point.
                    let kept: Vec<LossPoint> = self.training.losses.iter().step_by(2).copied().collect();
                    self.training.losses = kept;
                }
                let _ = self.el.prog_train.set_attribute("value", &format!("{:.4}", step as f64 / steps.max(1) as f64));
                self.training.status = format!(
                    "step {step} / {steps}{} · {:.0} steps/s ({:.0}k samples/s) · lr {learning_rate:.1e}\n\
                     loss {:.3e}: inverse {:.2e}, forward {:.2e}, energy cons. {:.2e}, coh. {:.2e}",
                    if paused { " (paused)" } else { "" },
                    steps_per_s,
                    samples_per_s / 1000.0,
                    loss.total,
                    loss.inverse,
                    loss.forward,
                    loss.energy_conservation,
                    loss.energy_coherence
                );
                if recoveries > 0 {
                    self.training.status.push_str(&format!(
                        "\nrecovered from {recoveries} divergence(s): restored the last good weights, lower learning rate"
                    ));
                }
                if let Some(g) = &gate {
                    self.training.status.push_str(&format!("\nquality check: {g}"));
                }
                set_text(&self.el.txt_train, &self.training.status);
                let left = steps.saturating_sub(step) as f64 / steps_per_s.max(1.0);
                self.learn_flow_progress(step as f64 / steps.max(1) as f64, left, gate.as_deref());
                set_data("trainStep", &step.to_string());
                set_data("trainStepsPerS", &format!("{steps_per_s:.0}"));
            }
            Response::Model { json, done, step, wall_s, gate } => {
                let system = self.training.system.unwrap_or(self.lab.setup().system);
                let here = system == self.lab.setup().system;
                if !here {
                    self.notify(&format!("training finished for the {}; switch back to use it", system.display_name()));
                }
                if let Some(g) = gate.as_ref().filter(|g| !g.is_ready()) {
                    // The quality gate rejected the final model: never swap it in.
                    self.training.worker = None;
                    self.training.helper = None;
                    self.training.paused = false;
                    set_text(
                        &self.el.txt_train,
                        &format!(
                            "{}\ntrained {step} steps in {wall_s:.1} s — not installed: {}",
                            self.training.status, g.message
                        ),
                    );
                    self.set_training_buttons(false);
                    set_data("trainGate", "rejected");
                    set_data("trainDone", &format!("{wall_s:.2}"));
                    self.learn_flow_finished(false, &g.message);
                    return;
                }
                // Into the slots of the system it was trained for, which the user may have left.
                match self.lab.install_model_file_for(system, &json) {
                    Ok(_) => {
                        self.store(&format!("model/{}/delan", system.id()), &json);
                        if here {
                            set_data("delan", if done { "trained" } else { "snapshot" });
                            self.refresh_model_options();
                        }
                        if done {
                            self.training.worker = None;
                            self.training.helper = None;
                            self.training.paused = false;
                            // The last progress line already carries the verdict of an accepted check.
                            let verdict = gate
                                .as_ref()
                                .filter(|g| !self.training.status.contains(&g.message))
                                .map_or(String::new(), |g| format!("\n{}", g.message));
                            let next = if self.learn_flow.is_some() { "" } else { "\nchoose “DeLaN” as the model" };
                            set_text(
                                &self.el.txt_train,
                                &format!(
                                    "{}\ntrained {step} steps in {wall_s:.1} s{verdict}{next}",
                                    self.training.status
                                ),
                            );
                            self.set_training_buttons(false);
                            set_data("trainGate", if gate.is_some() { "ready" } else { "" });
                            set_data("trainDone", &format!("{wall_s:.2}"));
                            let why = gate.as_ref().map_or(String::new(), |g| g.message.clone());
                            if here {
                                self.learn_flow_finished(true, &why);
                            } else {
                                let kept = format!(
                                    "trained for the {} and kept for it (switch back to use it); {why}",
                                    system.display_name()
                                );
                                self.learn_flow_finished(false, &kept);
                            }
                        }
                    }
                    Err(e) => {
                        set_text(&self.el.txt_train, &format!("the trained model could not be used: {e}"));
                        if done {
                            self.training.worker = None;
                            self.training.helper = None;
                            self.set_training_buttons(false);
                            self.learn_flow_finished(false, &e.to_string());
                        }
                    }
                }
            }
            Response::Error { message } => {
                set_text(&self.el.txt_train, &format!("training stopped: {message}"));
                self.training.worker = None;
                self.training.helper = None;
                self.set_training_buttons(false);
                set_data("trainError", &message);
                self.learn_flow_finished(false, &message);
            }
            Response::Sysid { .. } | Response::Trials { .. } => {}
        }
    }
}
