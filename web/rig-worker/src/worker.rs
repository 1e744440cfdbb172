//! The browser shell of the rig worker: messages from the page, the transports, the timer, the
//! panic hook (crate docs).
//!
//! Web Serial's bindings in `web-sys` need `--cfg=web_sys_unstable_apis`; rather than changing the
//! build's flags, the few calls used here (`navigator.serial.getPorts()`, `port.getInfo()`,
//! `port.open()`, the readable's reader and the writable's writer) go through `js_sys::Reflect`.

use crate::protocol::{RigRequest, RigResponse, RigTransport, BRIDGE_USB_PRODUCT_ID, BRIDGE_USB_VENDOR_ID};
use crate::runtime::{self, RigLoop, Transport};
use lab_core::protocol::frame::{Command, Frame};
use std::cell::{Cell, RefCell};
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;
use web_sys::{DedicatedWorkerGlobalScope, MessageEvent, WebSocket};

/// The timer's period (ms): the link's timeouts and the page's messages (the commands themselves are
/// written when the bytes arrive, not on the timer).
const TIMER_MS: i32 = 5;

/// A handle that can write to the port (the transport, or the panic hook's copy of it).
#[derive(Clone)]
enum Port {
    /// The tests' relay.
    Ws(WebSocket),
    /// Web Serial: the port, its writer and its reader.
    Serial { port: JsValue, writer: JsValue, reader: JsValue },
}

impl Transport for Port {
    fn send(&mut self, bytes: &[u8]) -> Result<(), String> {
        match self {
            Self::Ws(ws) => ws.send_with_u8_array(bytes).map_err(|e| format!("{e:?}")),
            Self::Serial { writer, .. } => {
                let arr = js_sys::Uint8Array::from(bytes);
                let p = call1(writer, "write", &arr)?;
                // A failed write shows up as the port's error or close, not here.
                let _ = call1(&p, "catch", &js_sys::Function::new_with_args("e", ""));
                Ok(())
            }
        }
    }

    fn close(&mut self) {
        match self {
            Self::Ws(ws) => {
                ws.set_onmessage(None);
                ws.set_onclose(None);
                let _ = ws.close();
            }
            Self::Serial { port, writer, reader } => {
                let (port, writer, reader) = (port.clone(), writer.clone(), reader.clone());
                wasm_bindgen_futures::spawn_local(async move {
                    // Let the last frames drain, then release the port for the next run.
                    if let Ok(p) = call0(&reader, "cancel") {
                        let _ = JsFuture::from(js_sys::Promise::resolve(&p)).await;
                    }
                    let _ = call0(&reader, "releaseLock");
                    if let Ok(p) = call0(&writer, "close") {
                        let _ = JsFuture::from(js_sys::Promise::resolve(&p)).await;
                    }
                    if let Ok(p) = call0(&port, "close") {
                        let _ = JsFuture::from(js_sys::Promise::resolve(&p)).await;
                    }
                });
            }
        }
    }
}

/// The run in progress and what keeps its callbacks alive.
struct Active {
    lp: RigLoop<Port>,
    timer: i32,
    _tick: Closure<dyn FnMut()>,
    _on_message: Option<Closure<dyn FnMut(MessageEvent)>>,
    _on_close: Option<Closure<dyn FnMut(web_sys::CloseEvent)>>,
}

thread_local! {
    static ACTIVE: RefCell<Option<Active>> = const { RefCell::new(None) };
    /// A copy of the port for the panic hook.
    static PANIC_PORT: RefCell<Option<Port>> = const { RefCell::new(None) };
    /// The latest State frame's `seq`, for the panic hook's safe command.
    static LAST_SEQ: Cell<u32> = const { Cell::new(0) };
    /// A stop the page asked for while the port was still opening.
    static STOP_EARLY: RefCell<Option<String>> = const { RefCell::new(None) };
    /// Live gains the page sent while the port was still opening.
    static GAINS_EARLY: RefCell<Option<String>> = const { RefCell::new(None) };
    /// A run was started in this worker (one per worker).
    static STARTED: Cell<bool> = const { Cell::new(false) };
}

fn scope() -> DedicatedWorkerGlobalScope {
    js_sys::global().unchecked_into()
}

fn now_us() -> u64 {
    let ms = scope().performance().map_or(0.0, |p| p.now());
    (ms * 1000.0) as u64
}

fn post(msgs: &[RigResponse]) {
    for m in msgs {
        match serde_wasm_bindgen::to_value(m) {
            Ok(v) => {
                let _ = scope().post_message(&v);
            }
            Err(e) => web_sys::console::error_1(&format!("cannot post {m:?}: {e}").into()),
        }
    }
}

fn post_error(message: &str) {
    post(&[RigResponse::Error { message: message.to_string() }]);
}

fn get(obj: &JsValue, key: &str) -> Result<JsValue, String> {
    js_sys::Reflect::get(obj, &JsValue::from_str(key)).map_err(|e| format!("{key}: {e:?}"))
}

fn method(obj: &JsValue, name: &str) -> Result<js_sys::Function, String> {
    get(obj, name)?.dyn_into::<js_sys::Function>().map_err(|_| format!("{name} is not a function"))
}

fn call0(obj: &JsValue, name: &str) -> Result<JsValue, String> {
    method(obj, name)?.call0(obj).map_err(|e| format!("{name}(): {e:?}"))
}

fn call1(obj: &JsValue, name: &str, a: &JsValue) -> Result<JsValue, String> {
    method(obj, name)?.call1(obj, a).map_err(|e| format!("{name}(): {e:?}"))
}

async fn await_value(p: JsValue) -> Result<JsValue, String> {
    JsFuture::from(js_sys::Promise::resolve(&p)).await.map_err(|e| format!("{e:?}"))
}

/// Bytes from the port: the loop answers at once.
fn on_bytes(bytes: &[u8]) {
    let arrival = now_us();
    let msgs = ACTIVE.with(|a| {
        let mut a = a.borrow_mut();
        let Some(act) = a.as_mut() else { return (Vec::new(), false) };
        let m = act.lp.on_bytes(bytes, arrival, now_us);
        if let Some(seq) = act.lp.host().last_seq() {
            LAST_SEQ.with(|s| s.set(seq));
        }
        (m, act.lp.panic_due())
    });
    let (msgs, panic_due) = msgs;
    post(&msgs);
    if panic_due {
        // The browser tests' `panic@S` hook (relay only): the panic hook's safe frames, then a dead
        // worker the page must notice.
        panic!("test hook: deliberate panic in the rig worker");
    }
}

fn on_read_failed() {
    let msgs = ACTIVE.with(|a| a.borrow_mut().as_mut().map(|act| act.lp.on_read_failed(now_us())).unwrap_or_default());
    post(&msgs);
    settle();
}

fn on_disconnect() {
    let msgs = ACTIVE.with(|a| a.borrow_mut().as_mut().map(|act| act.lp.on_disconnect(now_us())).unwrap_or_default());
    post(&msgs);
    settle();
}

fn on_tick() {
    let msgs = ACTIVE.with(|a| a.borrow_mut().as_mut().map(|act| act.lp.tick(now_us())).unwrap_or_default());
    post(&msgs);
    settle();
}

/// Once the run is over: the timer stops and the panic hook forgets the port (the closures stay
/// alive with the worker, which the page ends).
fn settle() {
    ACTIVE.with(|a| {
        if let Some(act) = a.borrow().as_ref() {
            if act.lp.is_done() {
                scope().clear_interval_with_handle(act.timer);
                PANIC_PORT.with(|p| p.borrow_mut().take());
            }
        }
    });
}

/// Open the WebSocket relay and wait for it to be open.
async fn open_relay(url: &str) -> Result<WebSocket, String> {
    let ws = WebSocket::new(url).map_err(|e| format!("cannot open the relay {url}: {e:?}"))?;
    ws.set_binary_type(web_sys::BinaryType::Arraybuffer);
    let opened = js_sys::Promise::new(&mut |resolve, reject| {
        ws.set_onopen(Some(&resolve));
        ws.set_onerror(Some(&reject));
    });
    JsFuture::from(opened).await.map_err(|_| format!("the relay {url} did not open"))?;
    ws.set_onopen(None);
    ws.set_onerror(None);
    Ok(ws)
}

/// Find the port the user granted on the page (by the bridge's USB ids) and open it.
async fn open_serial() -> Result<Port, String> {
    let nav = get(&scope().into(), "navigator")?;
    let serial = get(&nav, "serial")?;
    if serial.is_undefined() || serial.is_null() {
        return Err("Web Serial is not available in this worker (Chromium or Edge, in a secure context)".into());
    }
    let ports = await_value(call0(&serial, "getPorts")?).await?;
    let ports: js_sys::Array = ports.dyn_into().map_err(|_| "getPorts() did not return a list")?;
    let mut found = None;
    for p in ports.iter() {
        let info = call0(&p, "getInfo")?;
        let vid = get(&info, "usbVendorId")?.as_f64();
        let pid = get(&info, "usbProductId")?.as_f64();
        if vid == Some(f64::from(BRIDGE_USB_VENDOR_ID)) && pid == Some(f64::from(BRIDGE_USB_PRODUCT_ID)) {
            found = Some(p);
            break;
        }
    }
    let port = found.ok_or(format!(
        "no granted port with the bridge's USB ids {BRIDGE_USB_VENDOR_ID:04x}:{BRIDGE_USB_PRODUCT_ID:04x}: choose it again"
    ))?;
    let options = js_sys::Object::new();
    js_sys::Reflect::set(&options, &"baudRate".into(), &JsValue::from_f64(1_000_000.0)).map_err(|_| "options")?;
    await_value(call1(&port, "open", &options)?).await.map_err(|e| format!("cannot open the port: {e}"))?;
    let writer = call0(&get(&port, "writable")?, "getWriter")?;
    let reader = call0(&get(&port, "readable")?, "getReader")?;
    Ok(Port::Serial { port, writer, reader })
}

/// Read the serial port until it closes or fails.
async fn read_serial(reader: JsValue) {
    loop {
        let chunk = match call0(&reader, "read") {
            Ok(p) => await_value(p).await,
            Err(e) => Err(e),
        };
        let Ok(chunk) = chunk else {
            // A rejected read (an overrun, framing, parity or break error, or the port lost): the safe
            // frames while the writable side may still carry them, then the end of the run.
            let done = ACTIVE.with(|a| a.borrow().as_ref().is_none_or(|act| act.lp.is_done()));
            if !done {
                on_read_failed();
            }
            return;
        };
        if get(&chunk, "done").ok().and_then(|d| d.as_bool()).unwrap_or(true) {
            break;
        }
        if let Ok(v) = get(&chunk, "value") {
            if let Ok(arr) = v.dyn_into::<js_sys::Uint8Array>() {
                on_bytes(&arr.to_vec());
            }
        }
    }
    let done = ACTIVE.with(|a| a.borrow().as_ref().is_none_or(|act| act.lp.is_done()));
    if !done {
        on_disconnect();
    }
}

async fn start(request: RigRequest) -> Result<(), String> {
    let plan = runtime::plan(&request)?;
    let (port, on_message, on_close) = match &plan.transport {
        RigTransport::Relay { url } => {
            let ws = open_relay(url).await?;
            let on_message = Closure::<dyn FnMut(MessageEvent)>::new(move |e: MessageEvent| {
                if let Ok(buf) = e.data().dyn_into::<js_sys::ArrayBuffer>() {
                    on_bytes(&js_sys::Uint8Array::new(&buf).to_vec());
                }
            });
            ws.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
            let on_close =
                Closure::<dyn FnMut(web_sys::CloseEvent)>::new(move |_e: web_sys::CloseEvent| on_disconnect());
            ws.set_onclose(Some(on_close.as_ref().unchecked_ref()));
            post(&[RigResponse::Opened { what: format!("the test relay {url}") }]);
            (Port::Ws(ws), Some(on_message), Some(on_close))
        }
        RigTransport::Serial => {
            let port = open_serial().await?;
            post(&[RigResponse::Opened { what: "the serial port".into() }]);
            (port, None, None)
        }
    };
    PANIC_PORT.with(|p| *p.borrow_mut() = Some(port.clone()));
    let nonce = ((js_sys::Math::random() * 65535.0) as u16) | 1;
    let (lp, msgs) = RigLoop::start(plan, port.clone(), nonce, now_us());
    let tick = Closure::<dyn FnMut()>::new(on_tick);
    let timer = scope()
        .set_interval_with_callback_and_timeout_and_arguments_0(tick.as_ref().unchecked_ref(), TIMER_MS)
        .map_err(|e| format!("cannot start the timer: {e:?}"))?;
    ACTIVE.with(|a| {
        *a.borrow_mut() = Some(Active { lp, timer, _tick: tick, _on_message: on_message, _on_close: on_close })
    });
    post(&msgs);
    if let Port::Serial { reader, .. } = port {
        wasm_bindgen_futures::spawn_local(read_serial(reader));
    }
    if let Some(gains) = GAINS_EARLY.with(|g| g.borrow_mut().take()) {
        set_gains(gains);
    }
    if let Some(reason) = STOP_EARLY.with(|s| s.borrow_mut().take()) {
        stop(&reason);
    }
    Ok(())
}

fn stop(reason: &str) {
    let msgs = ACTIVE.with(|a| a.borrow_mut().as_mut().map(|act| act.lp.stop(reason, now_us())));
    match msgs {
        Some(m) => post(&m),
        None => STOP_EARLY.with(|s| *s.borrow_mut() = Some(reason.to_string())),
    }
    settle();
}

/// Live gains from the page (kept for the run if it is still opening).
fn set_gains(gains: String) {
    let msgs = ACTIVE.with(|a| a.borrow_mut().as_mut().map(|act| act.lp.set_gains(&gains)));
    match msgs {
        Some(m) => post(&m),
        None => GAINS_EARLY.with(|g| *g.borrow_mut() = Some(gains)),
    }
}

/// The panic hook's last act: the safe command and Stop through the port's copy (true if there was
/// a port to write them to).
fn panic_safe_stop() -> bool {
    let seq = LAST_SEQ.with(Cell::get);
    PANIC_PORT.with(|p| {
        let Ok(mut p) = p.try_borrow_mut() else { return false };
        let Some(port) = p.as_mut() else { return false };
        let mut ok = true;
        for f in [Frame::Command(Command::safe(seq, [0; 3])), Frame::Stop] {
            ok &= port.send(f.encode().as_bytes()).is_ok();
        }
        ok
    })
}

/// Entry point: the message handler and the panic hook.
#[wasm_bindgen(start)]
pub fn start_worker() {
    std::panic::set_hook(Box::new(|info| {
        let wrote = panic_safe_stop();
        console_error_panic_hook::hook(info);
        let how = if wrote { "; its panic hook wrote 0 V, amplifier off, and Stop" } else { "" };
        post_error(&format!("the rig worker failed: {info}{how}"));
    }));
    let on_message = Closure::<dyn FnMut(MessageEvent)>::new(|e: MessageEvent| {
        match serde_wasm_bindgen::from_value::<RigRequest>(e.data()) {
            Ok(RigRequest::Stop { reason }) => stop(&reason),
            Ok(RigRequest::Gains { gains }) => set_gains(gains),
            Ok(req @ RigRequest::Start { .. }) => {
                if STARTED.with(|s| s.replace(true)) {
                    post_error("this rig worker already ran; the page starts a new one per run");
                    return;
                }
                wasm_bindgen_futures::spawn_local(async move {
                    if let Err(e) = start(req).await {
                        post_error(&e);
                    }
                });
            }
            Err(e) => post_error(&format!("unreadable request: {e}")),
        }
    });
    scope().set_onmessage(Some(on_message.as_ref().unchecked_ref()));
    on_message.forget();
}
