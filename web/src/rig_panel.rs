//! The Rig tab: the real rig from the page over Web Serial (issue 18).
//!
//! *Connect rig* asks the browser for the bridge's port (`navigator.serial.requestPort` filtered to
//! its USB ids, on the user's click); a confirm step names the voltage limit, and only *Drive* starts
//! the rig worker (`web/rig-worker`), which opens the granted port itself, handshakes, calibrates and
//! runs the chosen mode with the page's model and gains. The worker posts its status, state batches
//! (the 3D view follows the rig) and, at the end, the recording (into the page's data set) and why it
//! stopped. Stop, `Space`, a hidden tab, closing the page and a worker error all stop the run: the
//! first four by a message (the worker writes 0 V, amplifier off, and Stop at once), a dead worker by
//! the bridge's watchdog.
//!
//! The Control tab's swing-up, balance and capture gains stay live during a run: a change goes to
//! the worker on the next frame (`RigRequest::Gains`); the run's safety limits stay those it started
//! with, the voltage limit the user confirmed.
//!
//! `?rig-relay=ws://127.0.0.1:PORT` (the browser tests only) replaces Web Serial with a WebSocket
//! relay to `lab-native emulate`.

use crate::app::App;
use crate::dom::{self, set_data, set_text};
use crate::worker_protocol::rig::{
    RigRequest, RigResponse, RigStatus, RigTransport, BRIDGE_USB_PRODUCT_ID, BRIDGE_USB_VENDOR_ID,
};
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{Element, HtmlElement, HtmlInputElement, HtmlSelectElement, MessageEvent, Worker};

/// The rig worker's shim (Trunk builds `lab-web-rig.js` beside the page).
pub const RIG_WORKER_URL: &str = "./rig-worker-loader.js";

type Shared = Rc<RefCell<App>>;

/// What the page knows of the rig.
#[derive(Default)]
pub struct RigPanel {
    client: Option<RigClient>,
    /// The last status.
    status: Option<RigStatus>,
    /// The rig's latest positions, for the 3D view.
    q: Option<[f64; 2]>,
    /// A run is in progress (started, not yet stopped).
    running: bool,
    /// The gains the run has from the page (live gains: a change is sent on the next frame).
    sent_gains: Option<lab_core::control::ControlGains>,
}

impl RigPanel {
    /// The positions the 3D view shows while the rig runs (None: the simulation's).
    pub fn view_q(&self) -> Option<[f64; 2]> {
        if self.running || self.client.is_some() {
            self.q
        } else {
            None
        }
    }

    /// A run is in progress.
    pub fn is_running(&self) -> bool {
        self.running
    }
}

/// The rig worker and its inbox.
struct RigClient {
    worker: Worker,
    inbox: Rc<RefCell<VecDeque<RigResponse>>>,
    _on_message: Closure<dyn FnMut(MessageEvent)>,
    _on_error: Closure<dyn FnMut(web_sys::ErrorEvent)>,
}

impl RigClient {
    fn spawn() -> Result<Self, String> {
        let worker = Worker::new(RIG_WORKER_URL).map_err(|e| format!("cannot start the rig worker: {e:?}"))?;
        let inbox = Rc::new(RefCell::new(VecDeque::new()));
        let q = Rc::clone(&inbox);
        let on_message = Closure::<dyn FnMut(MessageEvent)>::new(move |e: MessageEvent| {
            let r = serde_wasm_bindgen::from_value::<RigResponse>(e.data()).unwrap_or_else(|err| RigResponse::Error {
                message: format!("unreadable message from the rig worker: {err}"),
            });
            q.borrow_mut().push_back(r);
        });
        worker.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        let q = Rc::clone(&inbox);
        let on_error = Closure::<dyn FnMut(web_sys::ErrorEvent)>::new(move |e: web_sys::ErrorEvent| {
            q.borrow_mut().push_back(RigResponse::Error { message: format!("the rig worker failed: {}", e.message()) });
        });
        worker.set_onerror(Some(on_error.as_ref().unchecked_ref()));
        Ok(Self { worker, inbox, _on_message: on_message, _on_error: on_error })
    }

    fn send(&self, r: &RigRequest) -> Result<(), String> {
        let v = serde_wasm_bindgen::to_value(r).map_err(|e| format!("cannot encode the request: {e}"))?;
        self.worker.post_message(&v).map_err(|e| format!("cannot post to the rig worker: {e:?}"))
    }
}

impl Drop for RigClient {
    fn drop(&mut self) {
        self.worker.set_onmessage(None);
        self.worker.set_onerror(None);
        self.worker.terminate();
    }
}

/// A query parameter of the page, decoded.
fn query(name: &str) -> Option<String> {
    let search = web_sys::window()?.location().search().ok()?;
    let prefix = format!("{name}=");
    let v = search.trim_start_matches('?').split('&').find_map(|kv| kv.strip_prefix(prefix.as_str()))?;
    js_sys::decode_uri_component(v).ok()?.as_string()
}

/// `?rig-relay=ws://…`: the tests' relay (only a `ws://127.0.0.1` or `ws://localhost` URL).
/// With it, `?rig-state-timeout-ms=MS` raises the link's state timeout (a loaded test machine) and
/// `?rig-test-hook=nan@S|panic@S` provokes a fault (as `lab-native --test-hook`).
fn relay_url() -> Option<String> {
    let v = query("rig-relay")?;
    (v.starts_with("ws://127.0.0.1:") || v.starts_with("ws://localhost:")).then_some(v)
}

/// Why the page cannot use Web Serial here, if it cannot.
fn serial_unavailable() -> Option<&'static str> {
    let window = web_sys::window()?;
    if !window.is_secure_context() {
        return Some("Web Serial needs a secure context: open the lab over https or from localhost.");
    }
    let serial = js_sys::Reflect::get(&window.navigator(), &JsValue::from_str("serial")).ok();
    if serial.is_none_or(|s| s.is_undefined() || s.is_null()) {
        return Some("This browser has no Web Serial: use Chromium, Chrome or Edge (desktop).");
    }
    None
}

fn el<T: JsCast>(id: &str) -> Option<T> {
    dom::by_id::<T>(id).ok()
}

fn say(id: &str, text: &str) {
    if let Some(e) = el::<Element>(id) {
        set_text(&e, text);
    }
}

fn enable(id: &str, on: bool) {
    if let Some(b) = el::<HtmlElement>(id) {
        if on {
            let _ = b.remove_attribute("disabled");
        } else {
            let _ = b.set_attribute("disabled", "");
        }
    }
}

fn limit_v() -> Result<f64, String> {
    let v = el::<HtmlInputElement>("inp-realrig-limit").map_or(f64::NAN, |i| i.value_as_number());
    if v.is_finite() && v > 0.0 && v <= 10.0 {
        Ok(v)
    } else {
        Err("the voltage limit must be in (0, 10] V".into())
    }
}

fn show_confirm(on: bool) {
    if let Some(c) = el::<HtmlElement>("realrig-confirm") {
        dom::set_hidden(&c, !on);
    }
    if on {
        let v = limit_v();
        let text = match &v {
            Ok(v) => format!(
                "The motor will be driven with up to {v:.1} V (the safety layer's clamp; the bridge clamps too). \
                 Keep hands clear of the arm; Stop or Space stops it at once."
            ),
            Err(e) => e.clone(),
        };
        say("txt-realrig-confirm", &text);
        if let Ok(v) = v {
            say("btn-realrig-start", &format!("Drive up to {v:.1} V"));
        }
        enable("btn-realrig-start", v.is_ok());
    }
    set_data("realRigConfirm", if on { "1" } else { "" });
}

impl App {
    /// The rig worker's messages since the last frame.
    pub(crate) fn handle_rig(&mut self) {
        self.send_live_gains();
        let msgs = match &self.rig.client {
            Some(c) => c.inbox.borrow_mut().drain(..).collect::<Vec<_>>(),
            None => return,
        };
        for m in msgs {
            // The first stop ends the run; what follows it (a dead worker's own error event after its
            // panic hook's message) must not replace the reason on screen.
            let ends = matches!(m, RigResponse::Stopped { .. } | RigResponse::Error { .. });
            match m {
                RigResponse::Opened { what } => {
                    say("realrig-phase", &format!("opened {what}; handshake…"));
                    set_data("realRigPhase", "handshake");
                }
                RigResponse::Connected { firmware, tick_hz, watchdog_periods, max_voltage_v } => {
                    say(
                        "realrig-connected",
                        &format!(
                            "bridge `{firmware}`, {tick_hz} Hz, watchdog {watchdog_periods} ticks, clamp {max_voltage_v:.1} V"
                        ),
                    );
                    set_data("realRigConnected", "1");
                }
                RigResponse::Status(s) => self.show_rig_status(&s),
                RigResponse::States { rows } => {
                    if let Some(r) = rows.chunks_exact(6).last() {
                        self.rig.q = Some([r[1], r[2]]);
                    }
                }
                RigResponse::Recording { csv, rows } => match self.lab.import_dataset(&csv) {
                    Ok(_) => {
                        self.dataset_changed(true);
                        say("realrig-recorded", &format!("{rows} samples recorded into the data set"));
                        set_data("realRigRecorded", &rows.to_string());
                    }
                    Err(e) => say("realrig-recorded", &format!("the recording could not be used: {e}")),
                },
                RigResponse::Stopped { code, reason, sent, confirmed, status } => {
                    self.show_rig_status(&status);
                    let how = match (sent, confirmed) {
                        (_, true) => "0 V, amplifier off, stop confirmed by the bridge",
                        (true, false) => {
                            "0 V, amplifier off sent; the bridge did not confirm (its watchdog is the backstop)"
                        }
                        (false, _) => "nothing could be sent: the bridge's watchdog switched the amplifier off",
                    };
                    self.rig_stopped(&code, &format!("Stopped: {reason} ({how})."));
                    set_data("realRigConfirmed", if confirmed { "1" } else { "0" });
                }
                RigResponse::Notice { message } => say("realrig-reason", &message),
                RigResponse::Error { message } => {
                    let was = self.rig.running;
                    // The rows live in the worker until its run ends normally; a worker that failed
                    // mid-run takes them with it — say so rather than leave the data set silently unchanged.
                    let lost = self.rig.status.as_ref().map_or(0, |s| s.recorded);
                    if was && lost > 0 {
                        say(
                            "realrig-recorded",
                            &format!("the recording of {lost} samples was lost with the rig worker (the data set is unchanged)"),
                        );
                    }
                    self.rig_stopped(
                        "error",
                        &format!(
                            "Stopped: {message}{}",
                            if was {
                                " (the bridge's watchdog is the backstop: no command, amplifier off)"
                            } else {
                                ""
                            }
                        ),
                    );
                }
            }
            if ends {
                break;
            }
        }
    }

    /// Live gains: the Control tab's swing-up, balance and capture gains, changed during a run, go to
    /// the rig worker (the run's safety limits stay the confirmed ones).
    fn send_live_gains(&mut self) {
        let gains = self.lab.setup().gains;
        let (Some(c), true) = (&self.rig.client, self.rig.running) else { return };
        if self.rig.sent_gains == Some(gains) {
            return;
        }
        let Ok(json) = serde_json::to_string(&gains) else { return };
        if c.send(&RigRequest::Gains { gains: json }).is_ok() {
            self.rig.sent_gains = Some(gains);
        }
    }

    fn show_rig_status(&mut self, s: &RigStatus) {
        let phase = match s.phase.as_str() {
            "calibrating" => format!("calibrating, step {} of 4: {}", s.calibration_step, s.mode),
            "running" => {
                let e = s.energy_j.map_or(String::new(), |[e, t]| format!(", E {:.1} / {:.1} mJ", 1e3 * e, 1e3 * t));
                format!("{} at {:.1} s, α {:.2} rad, θ {:.2}, {:.2} V{e}", s.mode, s.t_s, s.q[1], s.q[0], s.voltage_v)
            }
            other => other.to_string(),
        };
        say("realrig-phase", &phase);
        if let Some(p) = el::<HtmlElement>("prog-realrig-cal") {
            let v = if s.phase == "calibrating" {
                f64::from(s.calibration_step) - 0.5
            } else if s.phase == "handshake" {
                0.0
            } else {
                4.0
            };
            let _ = p.set_attribute("value", &format!("{v}"));
        }
        say(
            "realrig-latency",
            &format!(
                "{:.0} / {:.0} µs (max {:.0}; {} late)",
                s.latency_p50_us, s.latency_p99_us, s.latency_max_us, s.deadline_misses
            ),
        );
        say("realrig-bridge", &format!("{} / {}", s.cmd_missing, s.cmd_late));
        say("realrig-link", &format!("{} / {} / {}", s.states, s.missed_periods, s.decode_errors));
        if s.phase == "running" {
            self.rig.q = Some(s.q);
        }
        for (k, v) in [
            ("realRigPhase", s.phase.clone()),
            ("realRigCalStep", s.calibration_step.to_string()),
            ("realRigMode", s.mode.clone()),
            ("realRigT", format!("{:.3}", s.t_s)),
            ("realRigAlpha", format!("{:.4}", s.q[1])),
            ("realRigBalancing", if s.balancing { "1".into() } else { "0".into() }),
            ("realRigBalanceS", format!("{:.2}", s.balance_s)),
            ("realRigLatencyP50", format!("{:.0}", s.latency_p50_us)),
            ("realRigLatencyP99", format!("{:.0}", s.latency_p99_us)),
            ("realRigLatencyMax", format!("{:.0}", s.latency_max_us)),
            ("realRigMisses", s.deadline_misses.to_string()),
            ("realRigCmdMissing", s.cmd_missing.to_string()),
            ("realRigCmdLate", s.cmd_late.to_string()),
            ("realRigStates", s.states.to_string()),
            ("realRigLost", s.missed_periods.to_string()),
            ("realRigBadFrames", s.decode_errors.to_string()),
            ("realRigRows", s.recorded.to_string()),
            ("realRigGains", s.gains_updates.to_string()),
        ] {
            set_data(k, &v);
        }
        self.rig.status = Some(s.clone());
    }

    fn rig_stopped(&mut self, code: &str, text: &str) {
        self.rig.running = false;
        self.rig.client = None;
        say("realrig-reason", text);
        set_data("realRigStop", code);
        set_data("realRigRunning", "");
        set_data("realRigPhase", "stopped");
        enable("btn-realrig-connect", serial_unavailable().is_none() || relay_url().is_some());
        enable("btn-realrig-stop", false);
    }

    /// Stop the run now (the stop button, `Space`, a hidden tab, closing the page).
    pub fn stop_rig(&mut self, reason: &str) {
        if let Some(c) = &self.rig.client {
            if self.rig.running {
                let _ = c.send(&RigRequest::Stop { reason: reason.to_string() });
                say("realrig-reason", &format!("stopping ({reason})…"));
            }
        }
    }

    fn start_rig(&mut self) -> Result<(), String> {
        let voltage_limit_v = limit_v()?;
        let setup = self.lab.setup().clone();
        let kind = setup.model;
        let model = match kind {
            lab_core::any_model::ModelKind::Analytic => None,
            k => Some(
                self.lab
                    .model_file(k)
                    .ok_or(format!("no {} model yet: train or import one", k.display_name()))?
                    .to_string(),
            ),
        };
        let policy = el::<HtmlSelectElement>("sel-realrig-policy").map_or("swingup".to_string(), |s| s.value());
        let record = el::<HtmlInputElement>("chk-realrig-record").is_some_and(|c| c.checked());
        let calibrate = el::<HtmlInputElement>("chk-realrig-calibrate").is_none_or(|c| c.checked());
        let duration = el::<HtmlInputElement>("inp-realrig-duration").map_or(f64::NAN, |i| i.value_as_number());
        let duration_s = (duration.is_finite() && duration > 0.0).then_some(duration);
        let transport = match relay_url() {
            Some(url) => RigTransport::Relay { url },
            None => RigTransport::Serial,
        };
        let gains = serde_json::to_string(&setup.gains).map_err(|e| e.to_string())?;
        let request = RigRequest::Start {
            transport,
            system: setup.system.id().to_string(),
            model,
            model_name: kind.display_name().to_string(),
            gains,
            voltage_limit_v,
            policy,
            calibrate,
            duration_s,
            record,
            seed: setup.seed,
            state_timeout_ms: relay_url().and(query("rig-state-timeout-ms")).and_then(|v| v.parse::<f64>().ok()),
            test_hook: relay_url().and(query("rig-test-hook")),
        };
        let client = RigClient::spawn()?;
        client.send(&request)?;
        self.rig.client = Some(client);
        self.rig.running = true;
        self.rig.sent_gains = Some(setup.gains);
        self.rig.status = None;
        self.rig.q = None;
        // The simulation pauses while the rig runs; the 3D view shows the rig.
        self.lab.set_running(false);
        say("realrig-reason", "");
        say("realrig-recorded", "");
        say("realrig-phase", "opening the port…");
        for (k, v) in [
            ("realRigRunning", "1"),
            ("realRigStop", ""),
            ("realRigPhase", "opening"),
            ("realRigConnected", ""),
            ("realRigModel", kind.id()),
        ] {
            set_data(k, v);
        }
        enable("btn-realrig-connect", false);
        enable("btn-realrig-stop", true);
        Ok(())
    }
}

/// Attach the Rig tab's listeners and the page-wide stop triggers.
pub fn wire(app: &Shared) -> Result<(), String> {
    let relay = relay_url();
    let unavailable = if relay.is_some() { None } else { serial_unavailable() };
    say(
        "realrig-support",
        &match (&relay, unavailable) {
            (Some(url), _) => format!("test relay: {url} (Web Serial replaced, for the browser tests)"),
            (None, Some(why)) => why.to_string(),
            (None, None) => format!(
                "Web Serial is available. Connect rig asks for the bridge's port (USB {BRIDGE_USB_VENDOR_ID:04x}:{BRIDGE_USB_PRODUCT_ID:04x})."
            ),
        },
    );
    set_data(
        "realRigSupport",
        if unavailable.is_some() {
            "none"
        } else if relay.is_some() {
            "relay"
        } else {
            "serial"
        },
    );
    enable("btn-realrig-connect", unavailable.is_none());
    enable("btn-realrig-stop", false);

    dom::listen_id("btn-realrig-connect", "click", move |_e: web_sys::Event| {
        if relay_url().is_some() {
            show_confirm(true);
            return;
        }
        // The permission prompt: the user picks the bridge (only ports with its USB ids are listed).
        let Some(window) = web_sys::window() else { return };
        let Ok(serial) = js_sys::Reflect::get(&window.navigator(), &JsValue::from_str("serial")) else { return };
        let filter = js_sys::Object::new();
        let _ = js_sys::Reflect::set(&filter, &"usbVendorId".into(), &JsValue::from(BRIDGE_USB_VENDOR_ID));
        let _ = js_sys::Reflect::set(&filter, &"usbProductId".into(), &JsValue::from(BRIDGE_USB_PRODUCT_ID));
        let options = js_sys::Object::new();
        let _ = js_sys::Reflect::set(&options, &"filters".into(), &js_sys::Array::of1(&filter));
        let request = js_sys::Reflect::get(&serial, &"requestPort".into())
            .ok()
            .and_then(|f| f.dyn_into::<js_sys::Function>().ok())
            .and_then(|f| f.call1(&serial, &options).ok())
            .and_then(|p| p.dyn_into::<js_sys::Promise>().ok());
        let Some(request) = request else {
            say("realrig-reason", "navigator.serial.requestPort is not available");
            return;
        };
        wasm_bindgen_futures::spawn_local(async move {
            match wasm_bindgen_futures::JsFuture::from(request).await {
                Ok(_) => show_confirm(true),
                Err(_) => {
                    say("realrig-reason", "No port chosen: plug the bridge in and choose it in the browser's prompt.")
                }
            }
        });
    })?;
    dom::listen_id("inp-realrig-limit", "input", move |_e: web_sys::Event| {
        if el::<HtmlElement>("realrig-confirm").is_some_and(|c| !c.hidden()) {
            show_confirm(true);
        }
    })?;
    dom::listen_id("btn-realrig-cancel", "click", move |_e: web_sys::Event| show_confirm(false))?;
    let a = Rc::clone(app);
    dom::listen_id("btn-realrig-start", "click", move |_e: web_sys::Event| {
        show_confirm(false);
        let mut app = a.borrow_mut();
        if let Err(e) = app.start_rig() {
            say("realrig-reason", &format!("Not started: {e}"));
        }
    })?;
    let a = Rc::clone(app);
    dom::listen_id("btn-realrig-stop", "click", move |_e: web_sys::Event| a.borrow_mut().stop_rig("the stop button"))?;
    let a = Rc::clone(app);
    let doc: web_sys::EventTarget = dom::document().into();
    dom::listen(&doc, "visibilitychange", move |_e: web_sys::Event| {
        if dom::document().hidden() {
            if let Ok(mut app) = a.try_borrow_mut() {
                app.stop_rig("the tab was hidden");
            }
        }
    })?;
    let window: web_sys::EventTarget = web_sys::window().ok_or("no window")?.into();
    for event in ["pagehide", "beforeunload"] {
        let a = Rc::clone(app);
        dom::listen(&window, event, move |_e: web_sys::Event| {
            if let Ok(mut app) = a.try_borrow_mut() {
                app.stop_rig("the page was closed or reloaded");
            }
        })?;
    }
    Ok(())
}
