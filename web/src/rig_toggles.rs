//! The `rig` plant's effects as checkboxes on the Plant tab: one per [`RigEffect`] (its name; its
//! tooltip says what it does and the system's committed magnitude, both from the core), shown on the
//! `rig` plant only. Each one calls `Lab::set_rig_effect`; the state is mirrored on the boxes
//! (`data-on`) and on `<body>` (`data-rig-on`, `data-rig`: the effects in use as JSON).

use crate::dom::{self, escape, set_data};
use lab_core::lab::Setup;
use lab_core::sim::rig::{RigEffect, RigEffects};
use lab_core::systems::System;
use web_sys::{Element, HtmlElement, HtmlInputElement};

/// The checkboxes and the section that holds them.
pub struct RigToggles {
    section: HtmlElement,
    boxes: Vec<(RigEffect, HtmlInputElement, Element)>,
    /// The system the tooltips were written for.
    titled_for: Option<System>,
}

/// DOM id of an effect's checkbox.
pub fn checkbox_id(effect: RigEffect) -> String {
    format!("rig-{}", effect.id())
}

/// The tooltip of an effect on a system: what it does and its committed magnitude, or why the system's
/// rig does not have it.
pub fn tooltip(effect: RigEffect, system: System) -> String {
    if let Some(why) = effect.absent_because(system) {
        return why.to_string();
    }
    match RigEffects::for_system(system).magnitude(effect, system) {
        Some(m) => format!("{}: {m}", effect.what()),
        None => effect.what().to_string(),
    }
}

impl RigToggles {
    /// Build one checkbox per effect into `#container`, inside the section `#section`.
    pub fn build(section: &str, container: &str) -> Result<Self, String> {
        let root: Element = dom::by_id(container)?;
        let mut html = String::new();
        for e in RigEffect::ALL {
            html.push_str(&format!(
                "<label class=\"check\" data-effect=\"{id}\"><input type=\"checkbox\" id=\"{cid}\" data-effect=\"{id}\" checked /> <span>{name}</span></label>",
                id = e.id(),
                cid = checkbox_id(e),
                name = escape(e.display_name()),
            ));
        }
        root.set_inner_html(&html);
        let mut boxes = Vec::new();
        for e in RigEffect::ALL {
            let input: HtmlInputElement = dom::by_id(&checkbox_id(e))?;
            let label = root
                .query_selector(&format!("label[data-effect=\"{}\"]", e.id()))
                .ok()
                .flatten()
                .ok_or("rig effect label missing")?;
            boxes.push((e, input, label));
        }
        Ok(Self { section: dom::by_id(section)?, boxes, titled_for: None })
    }

    /// The checkboxes (to attach listeners).
    pub fn inputs(&self) -> impl Iterator<Item = (RigEffect, &HtmlInputElement)> {
        self.boxes.iter().map(|(e, i, _)| (*e, i))
    }

    /// Show the effects of `setup` (hidden off the `rig` plant).
    pub fn refresh(&mut self, setup: &Setup) {
        let rig = setup.plant.rig_effects();
        dom::set_hidden(&self.section, rig.is_none());
        let on: Vec<&str> =
            rig.map_or_else(Vec::new, |r| RigEffect::ALL.iter().filter(|e| r.is_on(**e)).map(|e| e.id()).collect());
        set_data("rigOn", &on.join(","));
        set_data("rig", &rig.and_then(|r| serde_json::to_string(r).ok()).unwrap_or_default());
        let Some(rig) = rig else { return };
        let system_changed = self.titled_for != Some(setup.system);
        for (e, input, label) in &self.boxes {
            let is_on = rig.is_on(*e);
            if input.checked() != is_on {
                input.set_checked(is_on);
            }
            let _ = label.set_attribute("data-on", if is_on { "1" } else { "0" });
            if system_changed {
                let absent = e.absent_because(setup.system).is_some();
                input.set_disabled(absent);
                let _ = label.class_list().toggle_with_force("absent", absent);
                let tip = tooltip(*e, setup.system);
                let _ = label.set_attribute("title", &tip);
                let _ = input.set_attribute("title", &tip);
            }
        }
        self.titled_for = Some(setup.system);
    }
}
