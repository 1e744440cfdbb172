//! The data set: exploration recorded a few milliseconds per frame, then shown and kept for the
//! next visit (required columns only).

use super::{now_ms, App};
use crate::dom::{set_data, set_text};

/// Milliseconds of recording work per animation frame (the rest of the frame stays free).
const RECORD_BUDGET_MS: f64 = 6.0;

impl App {
    /// Give the recording its share of this frame (`RECORD_BUDGET_MS`); when it is done, show the
    /// data set and, in the one-click flow, start training.
    pub(super) fn record_chunk(&mut self) {
        if self.lab.recording_progress().is_none() {
            return;
        }
        let t0 = now_ms();
        let mut p = None;
        while now_ms() - t0 < RECORD_BUDGET_MS {
            p = self.lab.run_recording(250);
            if p.is_none_or(|p| p.done) {
                break;
            }
        }
        if let Some(p) = p {
            let _ = self.el.prog_record.set_attribute("value", &format!("{:.4}", p.fraction));
            set_text(&self.el.txt_dataset, &format!("recording… {:.0} / {:.0} s simulated", p.t_s, p.duration_s));
            set_data("recording", &format!("{:.3}", p.fraction));
            // The flow's own recording (a Record click is refused while the flow runs).
            let mut flow_trains = false;
            if let Some(flow) = self.learn_flow.as_mut().filter(|f| !f.training) {
                let _ = self.el.prog_learn.set_attribute("value", &format!("{:.4}", 0.1 * p.fraction));
                set_text(&self.el.txt_learn, &format!("recording… {:.0} / {:.0} s simulated", p.t_s, p.duration_s));
                if p.done {
                    flow.training = true;
                    flow_trains = true;
                }
            }
            if p.done {
                set_data("recording", "done");
                self.dataset_changed(true);
                if flow_trains {
                    let started = crate::wiring::train_settings_json().and_then(|s| self.start_training(&s));
                    if let Err(e) = started {
                        self.learn_flow_finished(false, &e);
                    }
                }
            }
        }
    }

    /// The data set changed (recorded or imported): show it and keep it for the next visit.
    pub fn dataset_changed(&mut self, store: bool) {
        let Some(d) = self.lab.dataset() else {
            // None any more: the system changed (a data set belongs to its system).
            set_text(&self.el.txt_dataset, "No data yet.");
            set_data("dataset", "");
            self.dataset_len_shown = None;
            return;
        };
        let n = d.len();
        let span = d.samples.last().map_or(0.0, |s| s.t) - d.samples.first().map_or(0.0, |s| s.t);
        let system = d.comment("system").unwrap_or("?").to_string();
        set_text(&self.el.txt_dataset, &format!("{n} samples, {span:.1} s of {system} data"));
        set_data("dataset", &n.to_string());
        self.dataset_len_shown = Some(n);
        if store {
            let csv = stripped_csv(d);
            let key = format!("dataset/{}", self.lab.setup().system.id());
            wasm_bindgen_futures::spawn_local(async move {
                if let Err(e) = crate::storage::save_big(&key, &csv).await {
                    // Said on the page, beside the data set, not only in the console.
                    if let Ok(el) = crate::dom::by_id::<web_sys::Element>("txt-dataset") {
                        let shown = el.text_content().unwrap_or_default();
                        set_text(&el, &format!("{shown} — not kept for the next visit: {e}"));
                    }
                    web_sys::console::warn_1(&format!("the data set will not survive a reload: {e}").into());
                }
            });
        }
    }
}

/// The data set with its required columns and comments only (what reload storage keeps).
pub fn stripped_csv(d: &lab_core::dataset::Dataset<2>) -> String {
    lab_core::dataset::Dataset { samples: d.samples.clone(), extras: Vec::new(), comments: d.comments.clone() }.to_csv()
}
