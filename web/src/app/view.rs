//! What the canvas shows: the canvas placed on the stage, the camera framing, the 3D view and the
//! plots drawn each frame, the PNG capture, and the dynamic resolution of the scene.

use super::App;
use crate::dom::set_data;
use crate::overlay::element_rect_in_canvas;
use crate::plots::Rect;
use lab_core::control::led::LedPhase;
use lab_core::control::ControlMode;

impl App {
    /// Back to the automatic framing of the whole system (after the user turned or zoomed the view).
    pub fn reset_view(&mut self) {
        self.camera_user = false;
        self.framed_for = None;
        self.camera = self.geometry.default_camera();
    }

    /// Frame the whole system for a view of `aspect`, unless the user has moved the camera.
    fn frame_camera(&mut self, aspect: f32) {
        if self.camera_user {
            return;
        }
        let key = ((aspect * 100.0).round().max(0.0) as u32, self.lab.setup().system);
        if self.framed_for != Some(key) {
            self.camera = self.geometry.framed_camera(&self.geometry.default_camera(), aspect);
            self.framed_for = Some(key);
        }
    }

    /// Draw the frame: the canvas on the stage's visible rectangle, the 3D view and the plots, and
    /// the PNG when one was asked for.
    pub(super) fn draw(&mut self) {
        // The canvas sits on the stage's visible rectangle; slots are positioned relative to it.
        let stage = self.el.stage.get_bounding_client_rect();
        let style = self.el.canvas.style();
        for (k, v) in
            [("left", stage.left()), ("top", stage.top()), ("width", stage.width()), ("height", stage.height())]
        {
            let want = format!("{v:.0}px");
            if style.get_property_value(k).ok().as_deref() != Some(want.as_str()) {
                let _ = style.set_property(k, &want);
            }
        }
        self.renderer.fit_canvas();
        let dpr = self.renderer.pixel_ratio();
        let canvas_rect = self.el.canvas.get_bounding_client_rect();
        let view = element_rect_in_canvas(&self.el.view, &canvas_rect, dpr);
        let s = self.lab.snapshot();
        let led = if s.running { LedPhase::of_run(s.mode == ControlMode::Balance) } else { LedPhase::Idle };
        // While the rig runs, the view shows the rig's state (no ghost).
        let (q, ghost_q) = match self.rig.view_q() {
            Some(q) => (q, None),
            None => (s.q, s.ghost_q),
        };
        let mesh = self.geometry.mesh(q, ghost_q, led.rgb());
        self.plots.build(&self.lab, &self.training.losses, &canvas_rect, dpr);
        let aspect = view.w / view.h.max(1.0);
        self.frame_camera(aspect);
        // Plots scrolled up under the 3D view are clipped at its lower edge.
        let below_view = (view.y + view.h).max(0.0);
        let (cw, ch) = self.renderer.size_px();
        let plot_clip = Rect { x: 0.0, y: below_view, w: cw as f32, h: (ch as f32 - below_view).max(0.0) };
        self.renderer.draw(&mesh, self.camera.clip_from_world(aspect), view, &self.plots.mesh, plot_clip);
        // Where the pendulum's free end is on screen (CSS px in the view) and the pendulum's angle in
        // the frame drawn, for the tests (with `?draw-every=N` the page's `alpha` moves on between
        // drawn frames; this pair stays the drawn frame's).
        let (vw, vh) = (view.w / dpr, view.h / dpr);
        if let Some(p) = self.camera.project(self.geometry.pendulum_segment(q).1, vw, vh) {
            set_data("tip", &format!("{:.1},{:.1},{:.1},{:.1},{:.5}", p[0], p[1], vw, vh, q[1]));
        }
        set_data("cameraDistance", &format!("{:.4}", self.camera.distance_m));
        set_data("cameraUser", if self.camera_user { "1" } else { "0" });
        set_data("pixelRatio", &format!("{dpr:.2}"));
        if self.capture_png {
            self.capture_png = false;
            match self.el.canvas.to_data_url_with_type("image/png") {
                Ok(url) => {
                    let _ = crate::files::download_url("delan-lab-view.png", &url);
                    set_data("png", &url.len().to_string());
                }
                Err(_) => self.notify("the view could not be saved as PNG"),
            }
        }
    }

    /// Every tenth frame (after the first 20), adapt the scene's resolution to the frame time.
    pub(super) fn adapt_resolution(&mut self) {
        if self.renderer.frames() % 10 == 0 && self.renderer.frames() > 20 {
            self.renderer.adapt_resolution(self.frame_ms);
            set_data("renderScale", &format!("{:.2}", self.renderer.scale()));
        }
    }
}
