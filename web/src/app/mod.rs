//! The running lab in the page: the core session, the renderer, the plots, the panel and the jobs.
//!
//! [`App`] is driven by `requestAnimationFrame` ([`App::frame`]) and by DOM events (see `wiring`).
//! Every frame it advances the session by the elapsed wall time, gives the exploration recorder a
//! few milliseconds, handles the workers' messages, draws the 3D view and the plots, and mirrors the
//! state on `<body data-*>` for tests.
//!
//! One file per concern, each an `impl App` block:
//!
//! * `elements`: the page's elements and the panel's slider groups (and the rig plant's effect
//!   toggles) the app updates.
//! * `pointer`: what a pointer on the 3D view is doing.
//! * `notice`: messages to the user (the notice, the error of an action, the storage warning).
//! * `setup`: the panel, the link and the model choices following the session's setup.
//! * `dataset`: recording in per-frame chunks; the data set shown and kept for the next visit.
//! * `training`, `learn_flow`, `sysid`, `trials`: the jobs in workers and their messages.
//! * `view`: the canvas, the camera framing, the 3D view and the plots, dynamic resolution.
//! * `status`: the HUD, the readouts, the status line and `<body data-*>`.

mod dataset;
mod elements;
mod learn_flow;
mod notice;
mod pointer;
mod setup;
mod status;
mod sysid;
mod training;
mod trials;
mod view;

pub use dataset::stripped_csv;
pub use elements::{Elements, Panels};
pub use learn_flow::LearnFlow;
pub use pointer::Pointer;
pub use training::Training;
pub use trials::trials_table;

use crate::controls::{SliderGroup, BALANCE, PLANT, SAFETY, SWINGUP};
use crate::dom;
use crate::render::Renderer;
use crate::scene::{Geometry, OrbitCamera};
use crate::views::Plots;
use crate::worker_client::WorkerClient;
use lab_core::eval::batch::TrialsProgress;
use lab_core::lab::{Lab, Setup};
use lab_core::systems::System;

/// The running lab.
pub struct App {
    /// The core session.
    pub lab: Lab,
    /// The GPU side.
    pub renderer: Renderer,
    /// Page elements.
    pub el: Elements,
    /// Slider groups.
    pub panels: Panels,
    /// The plots.
    pub plots: Plots,
    /// The 3D camera.
    pub camera: OrbitCamera,
    /// The user has turned or zoomed the camera: keep it until they reset the view.
    pub camera_user: bool,
    /// The view aspect and system the automatic framing was computed for.
    framed_for: Option<(u32, System)>,
    /// Touches (pointer id, CSS px position) on the 3D view.
    pub touches: Vec<(i32, f32, f32)>,
    /// What the 3D view draws.
    pub geometry: Geometry,
    /// Pointer interaction on the view.
    pub pointer: Pointer,
    /// DeLaN training.
    pub training: Training,
    /// The SysID worker, while it fits.
    pub sysid_worker: Option<WorkerClient>,
    /// The system the running SysID fit is of (the user may switch before it ends).
    pub sysid_system: System,
    /// The Table I worker, while it runs.
    pub trials_worker: Option<WorkerClient>,
    /// Last Table I progress.
    pub trials: Option<TrialsProgress>,
    /// A PNG of the next frame is wanted.
    pub capture_png: bool,
    /// The one-click flow, while it runs.
    pub learn_flow: Option<LearnFlow>,
    /// The Rig tab: the real rig over Web Serial.
    pub rig: crate::rig_panel::RigPanel,
    /// Draw the view and refresh the visible readouts every this many animation frames (1: every
    /// frame; the page's `draw-every` query parameter). The lab steps, handles its workers and updates
    /// `<body data-*>` every frame regardless.
    pub draw_every: u32,
    frames_since_draw: u32,
    last_frame_ms: Option<f64>,
    frame_ms: f64,
    notice_until_ms: f64,
    setup_shown: Option<Setup>,
    dataset_len_shown: Option<usize>,
    /// The system whose stored data set the page should restore (after a switch of system; the
    /// animation loop, which holds the shared handle, starts the load).
    pub restore_dataset: Option<System>,
    storage_warned: bool,
    fault_shown: bool,
}

impl App {
    /// Assemble the app around a session.
    pub fn new(lab: Lab, renderer: Renderer) -> Result<Self, String> {
        let el = Elements::find()?;
        let panels = Panels {
            swingup: SliderGroup::build("controls-swingup", SWINGUP)?,
            balance: SliderGroup::build("controls-balance", BALANCE)?,
            safety: SliderGroup::build("controls-safety", SAFETY)?,
            plant: SliderGroup::build("controls-plant", PLANT)?,
            rig: crate::rig_toggles::RigToggles::build("rig-effects", "rig-toggles")?,
        };
        let plots = Plots::find(&dom::document())?;
        let geometry = Geometry::of(&lab.setup().plant.model);
        Ok(Self {
            camera: geometry.default_camera(),
            camera_user: false,
            framed_for: None,
            touches: Vec::new(),
            geometry,
            lab,
            renderer,
            el,
            panels,
            plots,
            pointer: Pointer::Idle,
            training: Training::default(),
            sysid_worker: None,
            sysid_system: System::Furuta,
            trials_worker: None,
            trials: None,
            capture_png: false,
            learn_flow: None,
            rig: Default::default(),
            draw_every: 1,
            frames_since_draw: 0,
            last_frame_ms: None,
            frame_ms: 0.0,
            notice_until_ms: 0.0,
            setup_shown: None,
            dataset_len_shown: None,
            restore_dataset: None,
            storage_warned: false,
            fault_shown: false,
        })
    }

    /// One animation frame.
    pub fn frame(&mut self, now: f64) {
        // At most 0.1 s per frame: a background tab or a debugger pause does not fast-forward the lab.
        let dt_s = self.last_frame_ms.map_or(0.0, |last| ((now - last) / 1000.0).clamp(0.0, 0.1));
        if let Some(last) = self.last_frame_ms {
            self.frame_ms = 0.9 * self.frame_ms + 0.1 * (now - last);
        }
        self.last_frame_ms = Some(now);
        let work_start = now_ms();
        if !matches!(self.pointer, Pointer::Pendulum { dragged: true, .. }) {
            self.lab.advance(dt_s);
        }
        self.record_chunk();
        self.handle_workers();
        self.frames_since_draw += 1;
        let drawn = self.capture_png || self.frames_since_draw >= self.draw_every;
        if drawn {
            self.frames_since_draw = 0;
            self.draw();
        }
        self.publish(now_ms() - work_start, drawn);
        self.adapt_resolution();
        self.expire_notice();
    }

    /// The workers' messages since the last frame: training, SysID, Table I, the rig, in that order.
    fn handle_workers(&mut self) {
        self.handle_training();
        self.handle_sysid();
        self.handle_trials();
        self.handle_rig();
    }
}

/// Milliseconds from the page's performance clock.
pub fn now_ms() -> f64 {
    web_sys::window().and_then(|w| w.performance()).map_or(0.0, |p| p.now())
}
