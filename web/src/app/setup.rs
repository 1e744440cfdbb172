//! The session's setup mirrored on the page: the panel's sliders and selectors, the link (URL
//! fragment), the 3D geometry, and which model choices exist.

use super::App;
use crate::dom::{self, set_data};
use crate::scene::Geometry;
use lab_core::any_model::ModelKind;
use web_sys::{Element, HtmlInputElement};

impl App {
    /// The setup changed (from the panel, a preset, a link): refresh what depends on it.
    pub fn setup_changed(&mut self) {
        let setup = self.lab.setup().clone();
        let geometry = Geometry::of(&setup.plant.model);
        let system_changed = self.setup_shown.as_ref().is_none_or(|s| s.system != setup.system);
        self.geometry = geometry;
        if system_changed {
            if self.setup_shown.is_some() {
                // After a switch (not at start, where the page restores it itself): the new system's
                // stored data set, if the lab has none of it.
                self.restore_dataset = Some(setup.system);
            }
            self.reset_view();
            if let Ok(v) = dom::by_id::<Element>("slot-view") {
                let _ =
                    v.set_attribute("aria-label", &format!("3D view of the simulated {}", setup.system.display_name()));
            }
        }
        self.panels.swingup.refresh(&setup);
        self.panels.balance.refresh(&setup);
        self.panels.safety.refresh(&setup);
        self.panels.plant.refresh(&setup);
        self.panels.rig.refresh(&setup);
        self.el.system.set_value(setup.system.id());
        self.el.model.set_value(setup.model.id());
        self.el.ghost.set_value(setup.ghost.map_or("none", ModelKind::id));
        if self.el.seed.value() != setup.seed.to_string() {
            self.el.seed.set_value(&setup.seed.to_string());
        }
        let mode = setup.plant.mode.id();
        if let Ok(list) = dom::document().query_selector_all("input[name=plant-mode]") {
            for i in 0..list.length() {
                if let Some(r) = list.get(i).and_then(|n| wasm_bindgen::JsCast::dyn_into::<HtmlInputElement>(n).ok()) {
                    r.set_checked(r.value() == mode);
                }
            }
        }
        self.refresh_model_options();
        crate::wiring::write_hash(&setup);
        set_data("system", setup.system.id());
        set_data("plant", mode);
        set_data("fragment", &setup.to_fragment());
        self.setup_shown = Some(setup);
    }

    /// Enable the model choices that exist.
    pub fn refresh_model_options(&self) {
        let available = self.lab.available_models();
        for sel in [&self.el.model, &self.el.ghost] {
            let opts = sel.options();
            for i in 0..opts.length() {
                if let Some(o) =
                    opts.item(i).and_then(|n| wasm_bindgen::JsCast::dyn_into::<web_sys::HtmlOptionElement>(n).ok())
                {
                    let enabled =
                        o.value() == "none" || ModelKind::from_id(&o.value()).is_some_and(|k| available.contains(&k));
                    o.set_disabled(!enabled);
                }
            }
        }
        set_data("models", &available.iter().map(|k| k.id()).collect::<Vec<_>>().join(","));
    }
}
