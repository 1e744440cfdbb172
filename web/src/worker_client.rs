//! The page's side of the Web Workers: spawn one per job (training, SysID fit, Table I), send
//! requests, queue the responses for the app to handle on its next frame.

use crate::worker_protocol::{Request, Response};
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{MessageEvent, Worker};

/// The script Trunk builds for the worker crate (`web/worker`), loaded by its shim.
pub const WORKER_URL: &str = "./worker-loader.js";

/// One worker and its message queue.
pub struct WorkerClient {
    worker: Worker,
    inbox: Rc<RefCell<VecDeque<Response>>>,
    _on_message: Closure<dyn FnMut(MessageEvent)>,
    _on_error: Closure<dyn FnMut(web_sys::ErrorEvent)>,
}

impl WorkerClient {
    /// Start a worker.
    pub fn spawn() -> Result<Self, String> {
        let worker = Worker::new(WORKER_URL).map_err(|e| format!("cannot start the worker {WORKER_URL}: {e:?}"))?;
        let inbox = Rc::new(RefCell::new(VecDeque::new()));
        let q = Rc::clone(&inbox);
        let on_message = Closure::<dyn FnMut(MessageEvent)>::new(move |e: MessageEvent| {
            let r = serde_wasm_bindgen::from_value::<Response>(e.data()).unwrap_or_else(|err| Response::Error {
                message: format!("unreadable message from the worker: {err}"),
            });
            q.borrow_mut().push_back(r);
        });
        worker.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        let q = Rc::clone(&inbox);
        let on_error = Closure::<dyn FnMut(web_sys::ErrorEvent)>::new(move |e: web_sys::ErrorEvent| {
            q.borrow_mut().push_back(Response::Error { message: format!("the worker failed: {}", e.message()) });
        });
        worker.set_onerror(Some(on_error.as_ref().unchecked_ref()));
        Ok(Self { worker, inbox, _on_message: on_message, _on_error: on_error })
    }

    /// Send a request, optionally with a `data` array (transferred, not copied). The message is
    /// `{request, data}`.
    pub fn send(&self, request: &Request, data: Option<Vec<f64>>) -> Result<(), String> {
        let req = serde_wasm_bindgen::to_value(request).map_err(|e| format!("cannot encode the request: {e}"))?;
        let msg = js_sys::Object::new();
        js_sys::Reflect::set(&msg, &JsValue::from_str("request"), &req).map_err(|_| "cannot build the message")?;
        match data {
            Some(d) => {
                let arr = js_sys::Float64Array::from(d.as_slice());
                js_sys::Reflect::set(&msg, &JsValue::from_str("data"), &arr).map_err(|_| "cannot attach the data")?;
                let transfer = js_sys::Array::of1(&arr.buffer());
                self.worker.post_message_with_transfer(&msg, &transfer).map_err(|e| format!("cannot post: {e:?}"))
            }
            None => self.worker.post_message(&msg).map_err(|e| format!("cannot post: {e:?}")),
        }
    }

    /// Send a request with a `data` array and a `port` (a `MessagePort`, both transferred): the
    /// message is `{request, data, port}`.
    pub fn send_with_port(&self, request: &Request, data: Vec<f64>, port: &web_sys::MessagePort) -> Result<(), String> {
        let req = serde_wasm_bindgen::to_value(request).map_err(|e| format!("cannot encode the request: {e}"))?;
        let msg = js_sys::Object::new();
        let arr = js_sys::Float64Array::from(data.as_slice());
        for (k, v) in [("request", &req), ("data", &JsValue::from(&arr)), ("port", &JsValue::from(port))] {
            js_sys::Reflect::set(&msg, &JsValue::from_str(k), v).map_err(|_| "cannot build the message")?;
        }
        let transfer = js_sys::Array::of2(&arr.buffer(), port);
        self.worker.post_message_with_transfer(&msg, &transfer).map_err(|e| format!("cannot post: {e:?}"))
    }

    /// Take the responses received since the last call.
    pub fn drain(&self) -> Vec<Response> {
        self.inbox.borrow_mut().drain(..).collect()
    }

    /// Stop the worker now.
    pub fn terminate(&self) {
        self.worker.terminate();
    }
}

impl Drop for WorkerClient {
    fn drop(&mut self) {
        // Events already queued must not reach the closures dropped with this client.
        self.worker.set_onmessage(None);
        self.worker.set_onerror(None);
        self.worker.terminate();
    }
}
