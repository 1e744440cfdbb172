//! The page's elements the app updates, found once by id, and the panel's slider groups.

use crate::controls::SliderGroup;
use crate::dom;
use web_sys::{Element, HtmlCanvasElement, HtmlElement, HtmlInputElement, HtmlSelectElement};

/// Elements the app updates.
pub struct Elements {
    /// The canvas under the stage.
    pub canvas: HtmlCanvasElement,
    /// The stage (its visible rectangle is where the canvas sits).
    pub stage: HtmlElement,
    /// The 3D view's slot.
    pub view: HtmlElement,
    pub(crate) status: Element,
    pub(crate) hud_mode: Element,
    pub(crate) hud_energy: Element,
    pub(crate) readouts: Vec<Element>,
    pub(crate) play: HtmlElement,
    pub(crate) system: HtmlSelectElement,
    pub(crate) model: HtmlSelectElement,
    pub(crate) ghost: HtmlSelectElement,
    pub(crate) speed: HtmlSelectElement,
    pub(crate) seed: HtmlInputElement,
    pub(crate) notice: HtmlElement,
    pub(crate) prog_record: HtmlElement,
    pub(crate) txt_dataset: Element,
    pub(crate) txt_sysid: Element,
    pub(crate) prog_train: HtmlElement,
    pub(crate) txt_train: Element,
    pub(crate) btn_train: HtmlElement,
    pub(crate) btn_learn: HtmlElement,
    pub(crate) prog_learn: HtmlElement,
    pub(crate) txt_learn: Element,
    pub(crate) btn_pause: HtmlElement,
    pub(crate) btn_stop: HtmlElement,
    pub(crate) prog_trials: HtmlElement,
    pub(crate) table_trials: Element,
    pub(crate) txt_files: Element,
}

impl Elements {
    /// Find the page's elements.
    pub fn find() -> Result<Self, String> {
        Ok(Self {
            canvas: dom::by_id("scene")?,
            stage: dom::by_id("stage")?,
            view: dom::by_id("slot-view")?,
            status: dom::by_id("status")?,
            hud_mode: dom::by_id("hud-mode")?,
            hud_energy: dom::by_id("hud-energy")?,
            readouts: ["ro-t", "ro-alpha", "ro-active", "ro-energy", "ro-voltage", "ro-backend", "ro-frame"]
                .iter()
                .map(|id| dom::by_id(id))
                .collect::<Result<_, _>>()?,
            play: dom::by_id("btn-play")?,
            system: dom::by_id("sel-system")?,
            model: dom::by_id("sel-model")?,
            ghost: dom::by_id("sel-ghost")?,
            speed: dom::by_id("sel-speed")?,
            seed: dom::by_id("inp-seed")?,
            notice: dom::by_id("notice")?,
            prog_record: dom::by_id("prog-record")?,
            txt_dataset: dom::by_id("txt-dataset")?,
            txt_sysid: dom::by_id("txt-sysid")?,
            prog_train: dom::by_id("prog-train")?,
            txt_train: dom::by_id("txt-train")?,
            btn_train: dom::by_id("btn-train")?,
            btn_learn: dom::by_id("btn-learn")?,
            prog_learn: dom::by_id("prog-learn")?,
            txt_learn: dom::by_id("txt-learn")?,
            btn_pause: dom::by_id("btn-train-pause")?,
            btn_stop: dom::by_id("btn-train-stop")?,
            prog_trials: dom::by_id("prog-trials")?,
            table_trials: dom::by_id("table-trials")?,
            txt_files: dom::by_id("txt-files")?,
        })
    }
}

/// The slider groups of the panel.
pub struct Panels {
    /// Swing-up gains.
    pub swingup: SliderGroup,
    /// Balance gains and capture.
    pub balance: SliderGroup,
    /// Safety.
    pub safety: SliderGroup,
    /// Plant parameters.
    pub plant: SliderGroup,
    /// The `rig` plant's effects.
    pub rig: crate::rig_toggles::RigToggles,
}
