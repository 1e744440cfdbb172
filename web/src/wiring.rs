//! DOM events → calls on the app and its session: selects, buttons, sliders, tabs, keyboard
//! shortcuts, pointer interaction on the 3D view, files, the URL fragment, the animation loop.

use crate::app::{now_ms, App, Pointer};
use crate::controls::Target;
use crate::dom::{self, listen, listen_id, set_data};
use crate::scene;
use lab_core::any_model::ModelKind;
use lab_core::lab::Setup;
use lab_core::sim::PlantMode;
use lab_core::systems::System;
use std::cell::RefCell;
use std::rc::Rc;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{Element, HtmlElement, HtmlInputElement, HtmlSelectElement, KeyboardEvent, PointerEvent, WheelEvent};

type Shared = Rc<RefCell<App>>;

/// Write the setup into the URL fragment without adding a history entry.
pub fn write_hash(setup: &Setup) {
    let Some(w) = web_sys::window() else { return };
    let frag = format!("#{}", setup.to_fragment());
    if w.location().hash().ok().as_deref() == Some(frag.as_str()) {
        return;
    }
    if let Ok(h) = w.history() {
        let _ = h.replace_state_with_url(&JsValue::NULL, "", Some(&frag));
    }
}

/// The setup a URL fragment asks for: `Ok(None)` when there is none, an error message when it is
/// malformed or hostile (the lab then keeps its defaults and shows the message).
pub fn setup_from_location() -> Result<Option<Setup>, String> {
    let hash = web_sys::window().and_then(|w| w.location().hash().ok()).unwrap_or_default();
    let frag = hash.trim_start_matches('#');
    if frag.is_empty() {
        return Ok(None);
    }
    Setup::from_fragment(frag)
        .map(Some)
        .map_err(|e| format!("The link's setup was not used ({e}); showing the defaults."))
}

fn select_value(id: &str) -> String {
    dom::by_id::<HtmlSelectElement>(id).map(|s| s.value()).unwrap_or_default()
}

fn input_value(id: &str) -> String {
    dom::by_id::<HtmlInputElement>(id).map(|s| s.value()).unwrap_or_default()
}

/// Apply a setup from a preset or a link; report what could not be honoured.
pub fn apply_setup(app: &mut App, setup: Setup) {
    match app.lab.apply_setup(setup) {
        Ok(Some(notice)) => app.notify(&notice),
        Ok(None) => {}
        Err(e) => app.notify(&format!("setup refused: {e}")),
    }
    app.setup_changed();
}

/// Attach every listener.
pub fn wire(app: &Shared) -> Result<(), String> {
    wire_header(app)?;
    wire_panel(app)?;
    wire_learning(app)?;
    wire_files(app)?;
    wire_view(app)?;
    wire_keys(app)?;
    crate::rig_panel::wire(app)?;
    let a = Rc::clone(app);
    let window: web_sys::EventTarget = web_sys::window().ok_or("no window")?.into();
    listen(&window, "hashchange", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        match setup_from_location() {
            Ok(Some(s)) if &s != app.lab.setup() => apply_setup(&mut app, s),
            Ok(_) => {}
            Err(msg) => {
                app.notify(&msg);
                let s = app.lab.setup().clone();
                write_hash(&s);
            }
        }
    })?;
    Ok(())
}

fn wire_header(app: &Shared) -> Result<(), String> {
    let a = Rc::clone(app);
    listen_id("sel-system", "change", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        if let Some(s) = System::from_id(&select_value("sel-system")) {
            let r = app.lab.set_system(s);
            app.report(r);
            app.setup_changed();
        }
    })?;
    let a = Rc::clone(app);
    listen_id("sel-model", "change", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        if let Some(k) = ModelKind::from_id(&select_value("sel-model")) {
            if let Err(e) = app.lab.set_model(k) {
                app.notify(&e.to_string());
            }
            app.setup_changed();
        }
    })?;
    let a = Rc::clone(app);
    listen_id("sel-ghost", "change", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        let kind = ModelKind::from_id(&select_value("sel-ghost"));
        if let Err(e) = app.lab.set_ghost(kind) {
            app.notify(&e.to_string());
        }
        app.setup_changed();
    })?;
    let a = Rc::clone(app);
    listen_id("sel-speed", "change", move |_e: web_sys::Event| {
        if let Ok(v) = select_value("sel-speed").parse::<f64>() {
            a.borrow_mut().lab.set_speed(v);
        }
    })?;
    let a = Rc::clone(app);
    listen_id("btn-play", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        let r = !app.lab.is_running();
        app.lab.set_running(r);
    })?;
    let a = Rc::clone(app);
    listen_id("btn-step", "click", move |_e: web_sys::Event| step_once(&mut a.borrow_mut()))?;
    let a = Rc::clone(app);
    listen_id("reset", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        let r = app.lab.reset();
        app.report(r);
    })?;
    let a = Rc::clone(app);
    listen_id("sel-preset", "change", move |_e: web_sys::Event| {
        let v = select_value("sel-preset");
        let setup = match v.as_str() {
            "paper-furuta" => Some(Setup::paper_furuta()),
            "paper-cartpole" => Some(Setup::paper_cartpole()),
            "default" => Some(Setup::default()),
            _ => None,
        };
        if let Some(s) = setup {
            let mut app = a.borrow_mut();
            apply_setup(&mut app, s);
            app.notify(&format!("preset: {}", v.replace('-', " ")));
        }
        if let Ok(sel) = dom::by_id::<HtmlSelectElement>("sel-preset") {
            sel.set_value("");
        }
    })?;
    let a = Rc::clone(app);
    listen_id("btn-share", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        let setup = app.lab.setup().clone();
        write_hash(&setup);
        let url = web_sys::window().and_then(|w| w.location().href().ok()).unwrap_or_default();
        if let Some(clip) = web_sys::window().map(|w| w.navigator().clipboard()) {
            let _ = clip.write_text(&url);
        }
        set_data("shared", &url);
        app.notify(&format!("link to this setup (copied): {url}"));
    })?;
    let help: HtmlElement = dom::by_id("help")?;
    let h = help.clone();
    listen_id("btn-help", "click", move |_e: web_sys::Event| toggle_help(&h, true))?;
    let h = help.clone();
    listen_id("btn-help-close", "click", move |_e: web_sys::Event| toggle_help(&h, false))?;
    let h = help;
    let target: web_sys::EventTarget = dom::by_id::<Element>("help")?.into();
    listen(&target, "click", move |e: web_sys::MouseEvent| {
        if e.target().and_then(|t| t.dyn_into::<Element>().ok()).is_some_and(|t| t.id() == "help") {
            toggle_help(&h, false);
        }
    })?;
    Ok(())
}

thread_local! {
    /// The element that had the focus when the help overlay opened: it gets the focus back on close.
    static HELP_OPENER: RefCell<Option<HtmlElement>> = const { RefCell::new(None) };
}

/// Open or close the keyboard-shortcut overlay. Opening moves the focus to its close button; closing
/// gives the focus back to the element that had it before, so the next key (Space, `.`) goes to the
/// lab and not to a hidden button (the browser moves the focus off a hidden element only at its next
/// rendering update).
fn toggle_help(help: &HtmlElement, open: bool) {
    let active = dom::document().active_element().and_then(|e| e.dyn_into::<HtmlElement>().ok());
    let inside = |e: &HtmlElement| help.contains(Some(e));
    if open && !help.hidden() {
        return;
    }
    help.set_hidden(!open);
    set_data("help", if open { "open" } else { "closed" });
    if open {
        HELP_OPENER.with(|o| *o.borrow_mut() = active.filter(|e| !inside(e)));
        if let Ok(b) = dom::by_id::<HtmlElement>("btn-help-close") {
            let _ = b.focus();
        }
    } else if let Some(a) = active.filter(|e| inside(e)) {
        match HELP_OPENER.with(|o| o.borrow_mut().take()).filter(|o| o.is_connected()) {
            Some(opener) => {
                let _ = opener.focus();
            }
            None => {
                let _ = a.blur();
            }
        }
    }
}

fn step_once(app: &mut App) {
    app.lab.set_running(false);
    app.lab.step();
}

fn wire_panel(app: &Shared) -> Result<(), String> {
    // Tabs (arrow keys move between them, as the ARIA tabs pattern says).
    let tabs = ["control", "plant", "learn", "files", "rig"];
    for (i, name) in tabs.iter().enumerate() {
        listen_id(&format!("tab-{name}"), "click", move |_e: web_sys::Event| select_tab(tabs[i]))?;
        listen_id(&format!("tab-{name}"), "keydown", move |e: KeyboardEvent| {
            let next = match e.key().as_str() {
                "ArrowRight" => Some((i + 1) % tabs.len()),
                "ArrowLeft" => Some((i + tabs.len() - 1) % tabs.len()),
                _ => None,
            };
            if let Some(n) = next {
                e.prevent_default();
                select_tab(tabs[n]);
            }
        })?;
    }
    // Sliders: each edits one field of the setup, applied live.
    let groups: Vec<(&'static [crate::controls::Slider], Vec<HtmlInputElement>)> = {
        let app = app.borrow();
        let p = &app.panels;
        [&p.swingup, &p.balance, &p.safety, &p.plant]
            .iter()
            .map(|g| (g.specs(), g.inputs().map(|(_, i)| i.clone()).collect()))
            .collect()
    };
    for (specs, inputs) in groups {
        for (spec, input) in specs.iter().zip(inputs) {
            let a = Rc::clone(app);
            let spec = *spec;
            let inp = input.clone();
            let target: web_sys::EventTarget = input.into();
            listen(&target, "input", move |_e: web_sys::Event| {
                let Ok(shown) = inp.value().parse::<f64>() else { return };
                let mut app = a.borrow_mut();
                let mut setup = app.lab.setup().clone();
                (spec.set)(&mut setup, shown / spec.scale);
                let r = match spec.target {
                    Target::Gains => app.lab.set_gains(setup.gains),
                    Target::Plant => app.lab.set_plant(setup.plant),
                };
                if let Err(e) = r {
                    app.notify(&format!("{}: {e}", crate::controls::plain_label(&spec)));
                }
                app.setup_changed();
            })?;
        }
    }
    for mode in ["ideal", "realistic", "rig"] {
        let a = Rc::clone(app);
        let el: web_sys::EventTarget = dom::document()
            .query_selector(&format!("input[name=plant-mode][value={mode}]"))
            .ok()
            .flatten()
            .ok_or("no plant-mode radio")?
            .into();
        listen(&el, "change", move |_e: web_sys::Event| {
            let mut app = a.borrow_mut();
            if let Err(e) = app.lab.set_plant_mode(PlantMode::from_id(mode).unwrap_or_default()) {
                app.notify(&e.to_string());
            }
            app.setup_changed();
        })?;
    }
    // The rig plant's effects: each checkbox switches one, live; the buttons switch them all.
    let boxes: Vec<_> = app.borrow().panels.rig.inputs().map(|(e, i)| (e, i.clone())).collect();
    for (effect, input) in boxes {
        let a = Rc::clone(app);
        let inp = input.clone();
        let target: web_sys::EventTarget = input.into();
        listen(&target, "change", move |_e: web_sys::Event| {
            let mut app = a.borrow_mut();
            let on = inp.checked();
            match app.lab.set_rig_effect(effect, on) {
                // Said in the panel too (a tooltip does not show on a touch screen).
                Ok(()) => say_rig(&format!(
                    "{} {}: {}",
                    effect.display_name(),
                    if on { "on" } else { "off" },
                    crate::rig_toggles::tooltip(effect, app.lab.setup().system)
                )),
                Err(e) => app.notify(&format!("{}: {e}", effect.display_name())),
            }
            app.setup_changed();
        })?;
    }
    for (id, on) in [("btn-rig-all-on", true), ("btn-rig-all-off", false)] {
        let a = Rc::clone(app);
        listen_id(id, "click", move |_e: web_sys::Event| {
            let mut app = a.borrow_mut();
            match app.lab.set_all_rig_effects(on) {
                Ok(()) => say_rig(if on {
                    "all effects on: the committed rig (docs/rig-plant.md)"
                } else {
                    "all effects off: the realistic plant"
                }),
                Err(e) => app.notify(&e.to_string()),
            }
            app.setup_changed();
        })?;
    }
    let a = Rc::clone(app);
    listen_id("inp-seed", "change", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        match input_value("inp-seed").trim().parse::<u64>() {
            Ok(seed) => {
                let r = app.lab.set_seed(seed);
                app.report(r);
            }
            Err(_) => app.notify("the seed must be a whole number ≥ 0"),
        }
        app.setup_changed();
    })?;
    Ok(())
}

/// The Plant tab's line under the rig toggles: what the last toggle did.
fn say_rig(text: &str) {
    if let Ok(el) = dom::by_id::<Element>("txt-rig") {
        dom::set_text(&el, text);
    }
}

fn select_tab(name: &str) {
    for t in ["control", "plant", "learn", "files", "rig"] {
        let on = t == name;
        if let Ok(tab) = dom::by_id::<HtmlElement>(&format!("tab-{t}")) {
            let _ = tab.set_attribute("aria-selected", if on { "true" } else { "false" });
            let _ = tab.set_attribute("tabindex", if on { "0" } else { "-1" });
            if on {
                let _ = tab.focus();
            }
        }
        if let Ok(p) = dom::by_id::<HtmlElement>(&format!("pane-{t}")) {
            p.set_hidden(!on);
        }
    }
}

/// Workers the Learn pane asks for (`sel-workers`): 2 = two data-parallel replicas, 1 = one worker,
/// `auto` = two where the device has at least three cores (one stays free for the page's own thread,
/// which simulates and renders), else one. Measured on the project's 2-core machine in headless
/// Chromium (software rendering on the main thread): two replicas trained no faster than one
/// (BENCHMARKS.md, "The browser lab").
pub(crate) fn train_workers() -> u32 {
    match select_value("sel-workers").as_str() {
        "1" => 1,
        "2" => 2,
        _ => {
            let cores = web_sys::window().map_or(1.0, |w| w.navigator().hardware_concurrency());
            if cores >= 3.0 {
                2
            } else {
                1
            }
        }
    }
}

/// A whole number in `lo..=hi` typed into a number field, or what is wrong with it (a typed `1e5`,
/// `2.5` or `-3` is refused with the field's name, not replaced by a default).
pub(crate) fn whole_number_in(field: &str, text: &str, lo: u64, hi: u64) -> Result<u64, String> {
    match text.trim().parse::<u64>() {
        Ok(n) if (lo..=hi).contains(&n) => Ok(n),
        _ => Err(format!("{field} must be a whole number from {lo} to {hi}, found `{}`", text.trim())),
    }
}

/// The training settings of the Learn pane as a partial configuration (JSON), or what is wrong with them.
pub(crate) fn train_settings_json() -> Result<String, String> {
    let width: usize = select_value("sel-width").parse().unwrap_or(64);
    let depth: usize = select_value("sel-depth").parse().unwrap_or(2).clamp(1, 4);
    let act = select_value("sel-act");
    let steps = whole_number_in("steps", &input_value("inp-steps"), 10, 200_000)?;
    let hidden = vec![width; depth];
    Ok(serde_json::json!({
        "architecture": { "hidden": hidden, "activation": if act == "tanh" { "tanh" } else { "softplus" } },
        "steps": steps,
    })
    .to_string())
}

fn wire_learning(app: &Shared) -> Result<(), String> {
    let a = Rc::clone(app);
    listen_id("btn-record", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        if app.learn_flow.is_some() {
            // Its data set would replace the one Learn records or trains on.
            app.notify("Learn is running: record once it has finished");
            return;
        }
        let secs: f64 = input_value("inp-record-s").parse().unwrap_or(120.0);
        match app.lab.start_recording(secs) {
            Ok(()) => set_data("recording", "0"),
            Err(e) => app.notify(&e.to_string()),
        }
    })?;
    let a = Rc::clone(app);
    listen_id("btn-learn", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        let secs: f64 = input_value("inp-record-s").parse().unwrap_or(120.0);
        if let Err(e) = app.start_learn_flow(secs) {
            app.notify(&e);
        }
    })?;
    let a = Rc::clone(app);
    listen_id("btn-sysid", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        if let Err(e) = app.start_sysid() {
            app.notify(&e);
        }
    })?;
    let a = Rc::clone(app);
    listen_id("btn-train", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        if let Err(e) = train_settings_json().and_then(|settings| app.start_training(&settings)) {
            app.notify(&e);
        }
    })?;
    let a = Rc::clone(app);
    listen_id("btn-train-pause", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        let paused = !app.training.paused;
        let req = if paused { crate::worker_protocol::Request::Pause } else { crate::worker_protocol::Request::Resume };
        if let Some(w) = &app.training.worker {
            let _ = w.send(&req, None);
        }
        app.training.paused = paused;
        app.set_training_buttons(app.training.worker.is_some());
        set_data("trainPaused", if paused { "1" } else { "0" });
    })?;
    let a = Rc::clone(app);
    listen_id("btn-train-stop", "click", move |_e: web_sys::Event| {
        let app = a.borrow_mut();
        if let Some(w) = &app.training.worker {
            let _ = w.send(&crate::worker_protocol::Request::Stop, None);
        }
    })?;
    // Learning rate and loss weights, changeable while training runs.
    let controls: Element = dom::by_id("controls-train")?;
    controls.set_inner_html(
        "<div class=\"control\"><label for=\"t-lr\"><span>learning rate</span><span class=\"value\" id=\"t-lr-value\">3.0e-3</span></label>\
         <input type=\"range\" id=\"t-lr\" min=\"-5\" max=\"-1.5\" step=\"0.05\" value=\"-2.52\" aria-describedby=\"t-lr-value\" /></div>\
         <div class=\"control\"><label for=\"t-wcons\"><span>energy-conservation weight</span><span class=\"value\" id=\"t-wcons-value\">1</span></label>\
         <input type=\"range\" id=\"t-wcons\" min=\"0\" max=\"2\" step=\"0.05\" value=\"1\" aria-describedby=\"t-wcons-value\" /></div>\
         <div class=\"control\"><label for=\"t-wfwd\"><span>forward-model weight</span><span class=\"value\" id=\"t-wfwd-value\">1</span></label>\
         <input type=\"range\" id=\"t-wfwd\" min=\"0\" max=\"2\" step=\"0.05\" value=\"1\" aria-describedby=\"t-wfwd-value\" /></div>",
    );
    let a = Rc::clone(app);
    listen_id("t-lr", "input", move |_e: web_sys::Event| {
        let lr = 10f64.powf(input_value("t-lr").parse().unwrap_or(-2.52));
        if let Ok(v) = dom::by_id::<Element>("t-lr-value") {
            v.set_text_content(Some(&format!("{lr:.1e}")));
        }
        let app = a.borrow();
        if let Some(w) = &app.training.worker {
            let _ = w.send(&crate::worker_protocol::Request::SetLearningRate { learning_rate: lr }, None);
        }
    })?;
    for id in ["t-wcons", "t-wfwd"] {
        let a = Rc::clone(app);
        listen_id(id, "input", move |_e: web_sys::Event| {
            let cons: f64 = input_value("t-wcons").parse().unwrap_or(1.0);
            let fwd: f64 = input_value("t-wfwd").parse().unwrap_or(1.0);
            for (k, v) in [("t-wcons-value", cons), ("t-wfwd-value", fwd)] {
                if let Ok(el) = dom::by_id::<Element>(k) {
                    el.set_text_content(Some(&format!("{v:.2}")));
                }
            }
            let app = a.borrow();
            if let Some(w) = &app.training.worker {
                let _ = w.send(
                    &crate::worker_protocol::Request::SetLossWeights {
                        inverse: 1.0,
                        forward: fwd,
                        energy_conservation: cons,
                        energy_coherence: 1e-3,
                    },
                    None,
                );
            }
        })?;
    }
    let a = Rc::clone(app);
    listen_id("btn-trials", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        let n = whole_number_in("trials", &input_value("inp-trials"), 1, 100);
        if let Err(e) = n.and_then(|n| app.start_trials(n as u32)) {
            app.notify(&e);
        }
    })?;
    Ok(())
}

/// Call `handle` with the name and text of every file picked in the `<input type="file">` `id`
/// (read asynchronously); a read error becomes a notice.
fn on_file_picked(app: &Shared, id: &str, handle: fn(&mut App, &str, String)) -> Result<(), String> {
    let a = Rc::clone(app);
    let input: HtmlInputElement = dom::by_id(id)?;
    let inp = input.clone();
    listen(&input.into(), "change", move |_e: web_sys::Event| {
        let a = Rc::clone(&a);
        let inp = inp.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let picked = crate::files::read_picked(&inp).await;
            let mut app = a.borrow_mut();
            match picked {
                Ok(Some((name, text))) => handle(&mut app, &name, text),
                Ok(None) => {}
                Err(e) => app.notify(&e),
            }
        });
    })
}

fn wire_files(app: &Shared) -> Result<(), String> {
    on_file_picked(app, "file-csv", |app, name, text| match app.lab.import_dataset(&text) {
        Ok(n) => {
            dom::set_text(&app.el.txt_files, &format!("imported {n} samples from {name}"));
            set_data("imported", &n.to_string());
            app.dataset_changed(true);
        }
        Err(e) => {
            let msg = format!("{name}: {e}");
            dom::set_text(&app.el.txt_files, &msg);
            set_data("importError", &msg);
            app.notify(&msg);
        }
    })?;
    on_file_picked(app, "file-model", |app, name, text| match app.lab.install_model_file(&text) {
        Ok(kind) => {
            let key = format!("model/{}/{}", app.lab.setup().system.id(), kind.id());
            app.store(&key, &text);
            dom::set_text(&app.el.txt_files, &format!("imported a {} model from {name}", kind.display_name()));
            app.refresh_model_options();
        }
        Err(e) => {
            let msg = format!("{name}: {e}");
            dom::set_text(&app.el.txt_files, &msg);
            app.notify(&msg);
        }
    })?;
    let a = Rc::clone(app);
    listen_id("btn-export-csv", "click", move |_e: web_sys::Event| {
        let mut app = a.borrow_mut();
        match app.lab.dataset() {
            Some(d) => {
                let name = format!("{}-exploration.csv", app.lab.setup().system.id());
                let _ = crate::files::download_text(&name, "text/csv", &d.to_csv());
            }
            None => app.notify("no data set yet: record or import one"),
        }
    })?;
    for (id, kind) in [("btn-export-delan", ModelKind::Delan), ("btn-export-sysid", ModelKind::Sysid)] {
        let a = Rc::clone(app);
        listen_id(id, "click", move |_e: web_sys::Event| {
            let mut app = a.borrow_mut();
            match app.lab.model_file(kind).map(str::to_string) {
                Some(json) => {
                    let name = format!("{}-{}.json", app.lab.setup().system.id(), kind.id());
                    let _ = crate::files::download_text(&name, "application/json", &json);
                    set_data("exported", &json);
                }
                None => {
                    let msg = lab_core::lab::LabError::ModelMissing(kind).to_string();
                    app.notify(&msg);
                }
            }
        })?;
    }
    let a = Rc::clone(app);
    listen_id("btn-export-plots", "click", move |_e: web_sys::Event| {
        let app = a.borrow();
        let csv = crate::views::history_csv(&app.lab);
        let _ = crate::files::download_text("delan-lab-plots.csv", "text/csv", &csv);
    })?;
    let a = Rc::clone(app);
    listen_id("btn-export-png", "click", move |_e: web_sys::Event| a.borrow_mut().capture_png = true)?;
    Ok(())
}

/// Screen points (CSS px in the view): pivot, free end, free end at α = 0, free end at α = π/2.
type PendulumOnScreen = ([f32; 2], [f32; 2], [f32; 2], [f32; 2]);

/// The pendulum on screen, for picking and dragging.
fn pendulum_on_screen(app: &App) -> Option<PendulumOnScreen> {
    let r = app.el.view.get_bounding_client_rect();
    let (w, h) = (r.width() as f32, r.height() as f32);
    let q = app.lab.state().q;
    let (pivot, end) = app.geometry.pendulum_segment(q);
    let (_, up) = app.geometry.pendulum_segment([q[0], 0.0]);
    let (_, quarter) = app.geometry.pendulum_segment([q[0], core::f64::consts::FRAC_PI_2]);
    let p = |v| app.camera.project(v, w, h);
    Some((p(pivot)?, p(end)?, p(up)?, p(quarter)?))
}

fn local_xy(app: &App, e: &web_sys::MouseEvent) -> [f32; 2] {
    let r = app.el.view.get_bounding_client_rect();
    [(f64::from(e.client_x()) - r.left()) as f32, (f64::from(e.client_y()) - r.top()) as f32]
}

fn wire_view(app: &Shared) -> Result<(), String> {
    let view: web_sys::EventTarget = app.borrow().el.view.clone().into();
    let a = Rc::clone(app);
    listen(&view, "pointerdown", move |e: PointerEvent| {
        let mut app = a.borrow_mut();
        let xy = local_xy(&app, &e);
        app.touches.retain(|t| t.0 != e.pointer_id());
        app.touches.push((e.pointer_id(), xy[0], xy[1]));
        let _ = app.el.view.set_pointer_capture(e.pointer_id());
        if let [(_, x0, y0), (_, x1, y1)] = app.touches[..] {
            // A second finger: pinch to zoom (whatever the first one was doing stops).
            if let Pointer::Pendulum { was_running, .. } = app.pointer {
                app.lab.set_running(was_running);
            }
            app.pointer = Pointer::Pinch { spread: (x1 - x0).hypot(y1 - y0) };
            return;
        }
        if app.touches.len() > 2 {
            return;
        }
        let on_pendulum = pendulum_on_screen(&app)
            .is_some_and(|(pivot, end, _, _)| scene::distance_to_segment(xy, pivot, end) < 16.0);
        app.pointer = if on_pendulum {
            let was_running = app.lab.is_running();
            Pointer::Pendulum { id: e.pointer_id(), x0: xy[0], y0: xy[1], dragged: false, was_running }
        } else {
            Pointer::Orbit { id: e.pointer_id(), x: e.client_x() as f32, y: e.client_y() as f32 }
        };
        let _ = app.el.view.class_list().add_1("dragging");
    })?;
    let a = Rc::clone(app);
    listen(&view, "pointermove", move |e: PointerEvent| {
        let mut app = a.borrow_mut();
        let xy = local_xy(&app, &e);
        if let Some(t) = app.touches.iter_mut().find(|t| t.0 == e.pointer_id()) {
            (t.1, t.2) = (xy[0], xy[1]);
        }
        match app.pointer {
            Pointer::Pinch { spread } => {
                if let [(_, x0, y0), (_, x1, y1)] = app.touches[..] {
                    let now = (x1 - x0).hypot(y1 - y0);
                    if spread > 8.0 && now > 8.0 {
                        app.camera.zoom_by_factor(spread / now);
                        app.camera_user = true;
                    }
                    app.pointer = Pointer::Pinch { spread: now };
                }
            }
            Pointer::Orbit { id, x, y } if id == e.pointer_id() => {
                let (nx, ny) = (e.client_x() as f32, e.client_y() as f32);
                app.camera.orbit_by_pixels(nx - x, ny - y);
                if nx != x || ny != y {
                    app.camera_user = true;
                }
                app.pointer = Pointer::Orbit { id, x: nx, y: ny };
            }
            Pointer::Pendulum { id, x0, y0, dragged, was_running } if id == e.pointer_id() => {
                let xy = local_xy(&app, &e);
                let moved = dragged || (xy[0] - x0).hypot(xy[1] - y0) > 4.0;
                if moved {
                    if let Some((pivot, _, up, quarter)) = pendulum_on_screen(&app) {
                        if let Some(alpha) = scene::angle_towards(xy, pivot, up, quarter) {
                            let r = app.lab.place_pendulum(alpha);
                            app.report(r);
                            set_data("placed", &format!("{alpha:.4}"));
                        }
                    }
                }
                app.pointer = Pointer::Pendulum { id, x0, y0, dragged: moved, was_running };
            }
            Pointer::Idle => {
                let xy = local_xy(&app, &e);
                let over = pendulum_on_screen(&app)
                    .is_some_and(|(pivot, end, _, _)| scene::distance_to_segment(xy, pivot, end) < 16.0);
                let cl = app.el.view.class_list();
                let _ = if over { cl.add_1("over-pendulum") } else { cl.remove_1("over-pendulum") };
            }
            _ => {}
        }
    })?;
    for ev in ["pointerup", "pointercancel"] {
        let a = Rc::clone(app);
        listen(&view, ev, move |e: PointerEvent| {
            let mut app = a.borrow_mut();
            app.touches.retain(|t| t.0 != e.pointer_id());
            if matches!(app.pointer, Pointer::Pinch { .. }) {
                if app.touches.is_empty() {
                    app.pointer = Pointer::Idle;
                    let _ = app.el.view.class_list().remove_1("dragging");
                }
                return;
            }
            if let Pointer::Pendulum { dragged, was_running, .. } = app.pointer {
                if !dragged && e.type_() == "pointerup" {
                    // A click pushes the pendulum away from the side it was clicked on.
                    let xy = local_xy(&app, &e);
                    let sign = pendulum_on_screen(&app)
                        .and_then(|(pivot, _, up, quarter)| scene::angle_towards(xy, pivot, up, quarter))
                        .map_or(1.0, |clicked| {
                            if lab_core::math::wrap_angle(clicked - app.lab.state().q[1]) > 0.0 {
                                -1.0
                            } else {
                                1.0
                            }
                        });
                    let r = app.lab.push(sign * 3.0);
                    app.report(r);
                    set_data("pushed", &format!("{}", sign * 3.0));
                }
                app.lab.set_running(was_running);
            }
            app.pointer = Pointer::Idle;
            let _ = app.el.view.class_list().remove_1("dragging");
        })?;
    }
    let a = Rc::clone(app);
    listen(&view, "wheel", move |e: WheelEvent| {
        e.prevent_default();
        let mut app = a.borrow_mut();
        app.camera.zoom_by(e.delta_y() as f32);
        app.camera_user = true;
    })?;
    let a = Rc::clone(app);
    listen_id("btn-view-reset", "click", move |_e: web_sys::Event| a.borrow_mut().reset_view())?;
    // On a touch screen the hint speaks of fingers.
    let coarse =
        web_sys::window().and_then(|w| w.match_media("(pointer: coarse)").ok().flatten()).is_some_and(|m| m.matches());
    if coarse {
        if let Ok(h) = dom::by_id::<Element>("view-hint") {
            h.set_text_content(Some(
                "drag the pendulum to place it · tap it to push · drag elsewhere to turn · pinch to zoom",
            ));
        }
    }
    Ok(())
}

fn wire_keys(app: &Shared) -> Result<(), String> {
    let a = Rc::clone(app);
    let doc: web_sys::EventTarget = dom::document().into();
    listen(&doc, "keydown", move |e: KeyboardEvent| {
        let key = e.key();
        // While the rig runs, Space stops it (wherever the focus is).
        if key == " " {
            if let Ok(mut app) = a.try_borrow_mut() {
                if app.rig.is_running() {
                    e.prevent_default();
                    app.stop_rig("Space");
                    return;
                }
            }
        }
        let help: Option<HtmlElement> = dom::by_id("help").ok();
        if key == "Escape" {
            if let Some(h) = &help {
                toggle_help(h, false);
            }
            return;
        }
        // Leave typing in fields and slider keys alone.
        let in_field = e
            .target()
            .and_then(|t| t.dyn_into::<Element>().ok())
            .is_some_and(|t| matches!(t.tag_name().as_str(), "INPUT" | "SELECT" | "TEXTAREA" | "BUTTON") && key != "?");
        if in_field || e.ctrl_key() || e.meta_key() || e.alt_key() {
            return;
        }
        let mut app = a.borrow_mut();
        let handled = match key.as_str() {
            "?" => {
                if let Some(h) = &help {
                    toggle_help(h, h.hidden());
                }
                true
            }
            " " => {
                let r = !app.lab.is_running();
                app.lab.set_running(r);
                true
            }
            "." => {
                step_once(&mut app);
                true
            }
            "r" | "R" => {
                let r = app.lab.reset();
                app.report(r);
                true
            }
            "[" | "]" => {
                let speeds = [0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0];
                let cur = app.lab.snapshot().speed;
                let i = speeds.iter().position(|s| (s - cur).abs() < 1e-9).unwrap_or(3);
                let j = if key == "[" { i.saturating_sub(1) } else { (i + 1).min(speeds.len() - 1) };
                app.lab.set_speed(speeds[j]);
                app.el.speed.set_value(&speeds[j].to_string());
                true
            }
            "1" | "2" => {
                let r = app.lab.set_system(if key == "1" { System::Furuta } else { System::Cartpole });
                app.report(r);
                app.setup_changed();
                true
            }
            "m" | "M" => {
                let avail = app.lab.available_models();
                let cur = app.lab.setup().model;
                let i = avail.iter().position(|k| *k == cur).unwrap_or(0);
                let next = avail[(i + 1) % avail.len()];
                let _ = app.lab.set_model(next);
                app.setup_changed();
                app.notify(&format!("model: {}", next.display_name()));
                true
            }
            "g" | "G" => {
                let next = if app.lab.setup().ghost.is_some() { None } else { Some(ModelKind::Analytic) };
                let _ = app.lab.set_ghost(next);
                app.setup_changed();
                true
            }
            "p" | "P" => {
                let r = app.lab.push(3.0);
                app.report(r);
                true
            }
            "v" | "V" => {
                app.reset_view();
                true
            }
            _ => false,
        };
        if handled {
            e.prevent_default();
        }
    })?;
    let a = Rc::clone(app);
    listen(&doc, "visibilitychange", move |_e: web_sys::Event| {
        // A hidden tab gets no animation frames; forget the gap so it resumes where it paused.
        let mut app = a.borrow_mut();
        let running = app.lab.is_running();
        app.lab.set_running(running);
        set_data("visible", if dom::document().hidden() { "0" } else { "1" });
    })?;
    Ok(())
}

/// Run the animation loop: every animation frame, simulate the elapsed wall time and draw.
pub fn start_animation(app: Shared) {
    type Callback = Closure<dyn FnMut(f64)>;
    let cell: Rc<RefCell<Option<Callback>>> = Rc::new(RefCell::new(None));
    let cell2 = Rc::clone(&cell);
    *cell.borrow_mut() = Some(Closure::new(move |now: f64| {
        app.borrow_mut().frame(now);
        let restore = app.borrow_mut().restore_dataset.take();
        if let Some(system) = restore {
            let app = Rc::clone(&app);
            wasm_bindgen_futures::spawn_local(async move { crate::restore_dataset(&app, system).await });
        }
        if let Some(cb) = cell2.borrow().as_ref() {
            request_frame(cb);
        }
    }));
    let first = cell.borrow();
    if let Some(cb) = first.as_ref() {
        request_frame(cb);
    }
    set_data("started", &format!("{:.1}", now_ms()));
}

fn request_frame(cb: &Closure<dyn FnMut(f64)>) {
    if let Some(w) = web_sys::window() {
        let _ = w.request_animation_frame(cb.as_ref().unchecked_ref());
    }
}
