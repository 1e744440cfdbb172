//! # lab-web — DeLaN Lab in the browser
//!
//! A thin shell over `lab-core`: it turns DOM events into calls on the core's lab session
//! (`lab_core::lab::Lab`) and draws the session's state with wgpu (WebGPU where the browser has
//! it, WebGL2 otherwise). Training and fitting run in a Web Worker (`web/worker`). No mechanics,
//! learning or control lives here.
//!
//! * [`plots`] and [`scene`]: pure geometry (no DOM, no GPU), re-exported from `lab-web-view`, where
//!   they are built and tested on every target without wgpu.
//! * [`worker_protocol`]: the messages between the page and its workers.
//!
//! The rest builds for `wasm32` only (so the host's docs do not list it):
//!
//! * `render`: the wgpu device, surface and pipelines (`shaders/`).
//! * `app`, `wiring`, `controls`, `rig_toggles`, `views`, `overlay`, `dom`: the page.
//! * `rig_panel`: the Rig tab — the real rig over Web Serial, its loop in the rig worker (`web/rig-worker`).
//! * `worker_client`: the page's side of the workers. `storage`, `files`: persistence, import/export.

pub use lab_web_view::{plots, scene};
pub use lab_worker_protocol as worker_protocol;

#[cfg(target_arch = "wasm32")]
pub mod app;
#[cfg(target_arch = "wasm32")]
pub mod controls;
#[cfg(target_arch = "wasm32")]
pub mod dom;
#[cfg(target_arch = "wasm32")]
pub mod files;
#[cfg(target_arch = "wasm32")]
pub mod overlay;
#[cfg(target_arch = "wasm32")]
pub mod render;
#[cfg(target_arch = "wasm32")]
pub mod rig_panel;
#[cfg(target_arch = "wasm32")]
pub mod rig_toggles;
#[cfg(target_arch = "wasm32")]
pub mod storage;
#[cfg(target_arch = "wasm32")]
pub mod views;
#[cfg(target_arch = "wasm32")]
pub mod wiring;
#[cfg(target_arch = "wasm32")]
pub mod worker_client;

/// Entry point, run by wasm-bindgen when the module loads (not in test builds, which run in node).
#[cfg(target_arch = "wasm32")]
#[cfg_attr(not(test), wasm_bindgen::prelude::wasm_bindgen(start))]
pub fn start() {
    std::panic::set_hook(Box::new(|info| {
        console_error_panic_hook::hook(info);
        dom::show_error(&format!("The lab stopped: {info}"));
    }));
    wasm_bindgen_futures::spawn_local(async {
        if let Err(e) = run().await {
            dom::show_error(&format!("The lab could not start: {e}"));
        }
    });
}

#[cfg(target_arch = "wasm32")]
async fn run() -> Result<(), String> {
    use lab_core::any_model::ModelKind;
    use lab_core::lab::{Lab, Setup};
    use lab_core::systems::System;
    use std::cell::RefCell;
    use std::rc::Rc;

    let t0 = app::now_ms();
    // The setup asked for by the link (a malformed or hostile one falls back to the defaults, with a notice).
    let (setup, link_notice) = match wiring::setup_from_location() {
        Ok(Some(s)) => (s, None),
        Ok(None) => (Setup::default(), None),
        Err(msg) => (Setup::default(), Some(msg)),
    };
    let mut lab = Lab::new();
    // Models trained or fitted in an earlier visit, for both systems.
    let mut restored = Vec::new();
    for system in [System::Furuta, System::Cartpole] {
        lab.set_system(system).map_err(|e| e.to_string())?;
        for kind in [ModelKind::Sysid, ModelKind::Delan] {
            let key = format!("model/{}/{}", system.id(), kind.id());
            if let Some(text) = storage::load_text(&key) {
                match lab.install_model_file(&text) {
                    Ok(_) => restored.push(format!("{} ({})", kind.display_name(), system.id())),
                    Err(e) => {
                        web_sys::console::warn_1(&format!("dropping the stored {key}: {e}").into());
                        storage::remove_text(&key);
                    }
                }
            }
        }
    }
    lab.set_system(setup.system).map_err(|e| e.to_string())?;
    let notice = lab.apply_setup(setup).map_err(|e| e.to_string())?;
    let canvas: web_sys::HtmlCanvasElement = dom::by_id("scene")?;
    let mut renderer = render::Renderer::new(canvas).await?;
    // `?render-scale=0.4` fixes the scene's resolution scale (dynamic resolution off): for
    // comparing, and for the tests that check that the plots do not follow it.
    if let Some(scale) = query_param("render-scale").and_then(|v| v.parse::<f64>().ok()).filter(|v| v.is_finite()) {
        renderer.fix_scale(scale);
    }
    let app = Rc::new(RefCell::new(app::App::new(lab, renderer)?));
    // `?draw-every=6` draws the view every sixth animation frame (10 a second): for the tests that do
    // not look at it, whose software-rendered frames otherwise took both cores of a small machine.
    if let Some(n) = query_param("draw-every").and_then(|v| v.parse::<u32>().ok()).filter(|n| *n >= 1) {
        app.borrow_mut().draw_every = n;
    }
    wiring::wire(&app)?;
    {
        let mut a = app.borrow_mut();
        a.setup_changed();
        dom::set_data("backend", a.renderer.backend());
        dom::set_data("restored", &restored.join(", "));
        if let Some(msg) = link_notice.or(notice) {
            a.notify(&msg);
            dom::set_data("linkError", &msg);
        }
    }
    wiring::start_animation(Rc::clone(&app));
    dom::set_data("initMs", &format!("{:.1}", app::now_ms() - t0));
    // The last data set, restored in the background (it may be megabytes).
    let system = app.borrow().lab.setup().system;
    restore_dataset(&app, system).await;
    Ok(())
}

/// The data set stored for `system` (the last one recorded or imported for it), into the lab if the
/// page still shows that system and has no data set.
#[cfg(target_arch = "wasm32")]
pub(crate) async fn restore_dataset(
    app: &std::rc::Rc<std::cell::RefCell<app::App>>,
    system: lab_core::systems::System,
) {
    if let Ok(Some(csv)) = storage::load_big(&format!("dataset/{}", system.id())).await {
        let mut a = app.borrow_mut();
        if a.lab.setup().system == system && a.lab.dataset().is_none() && a.lab.import_dataset(&csv).is_ok() {
            a.dataset_changed(false);
            dom::set_data("restoredDataset", "1");
        }
    }
}

/// A parameter of the page's query string (`?name=value`), if present.
#[cfg(target_arch = "wasm32")]
fn query_param(name: &str) -> Option<String> {
    let search = web_sys::window()?.location().search().ok()?;
    search.trim_start_matches('?').split('&').find_map(|kv| {
        let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
        (k == name).then(|| v.to_string())
    })
}
