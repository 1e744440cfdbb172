//! # lab-web-worker — training off the main thread
//!
//! The page's DeLaN training and SysID fit run here, in a dedicated Web Worker, so the simulation
//! and the plots keep their frame rate. The worker runs the core's stepwise trainer in chunks of
//! about 40 ms, reports progress after each chunk, yields to its event loop so pause / resume /
//! stop / learning-rate messages take effect between chunks, and sends the model file (the format
//! `lab-native` loads) when asked and when training ends. Message shapes: `worker_protocol`.

pub use lab_worker_protocol as protocol;

#[cfg(target_arch = "wasm32")]
mod worker {
    use super::protocol::{self, Losses, Request, Response};
    use lab_core::dataset::Sample;
    use lab_core::delan::config::TrainConfig;
    use lab_core::delan::file::TrainingInfo;
    use lab_core::delan::gate::{self, GateReport, GateThresholds};
    use lab_core::delan::loss::LossTerms;
    use lab_core::delan::train::{Serial, Trainer};
    use lab_core::eval::learning::{self, LearnSettings};
    use lab_core::systems::System;
    use std::cell::RefCell;
    use std::rc::Rc;
    use wasm_bindgen::prelude::*;
    use wasm_bindgen::JsCast;
    use web_sys::{DedicatedWorkerGlobalScope, MessageEvent};

    /// The other replica, for data-parallel training (`protocol::Replica`).
    struct Peer {
        port: web_sys::MessagePort,
        index: usize,
        count: usize,
        inbox: Rc<RefCell<PeerInbox>>,
        _on_message: Closure<dyn FnMut(MessageEvent)>,
    }

    impl Drop for Peer {
        fn drop(&mut self) {
            // The other replica may still send (its next step): no handler may outlive its closure.
            self.port.set_onmessage(None);
            self.port.close();
        }
    }

    /// Messages from the other replica, and the wake-up of a step waiting for one.
    #[derive(Default)]
    struct PeerInbox {
        queue: std::collections::VecDeque<JsValue>,
        wake: Option<js_sys::Function>,
    }

    /// A control change the leader forwards, applied by both replicas after the same step.
    #[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
    struct Control {
        learning_rate: Option<f64>,
        loss_weights: Option<lab_core::delan::config::LossWeights>,
    }

    impl Control {
        fn is_empty(&self) -> bool {
            self.learning_rate.is_none() && self.loss_weights.is_none()
        }
        fn apply(self, t: &mut Trainer<f32, 2>) -> Result<(), String> {
            if let Some(lr) = self.learning_rate {
                t.set_learning_rate(lr).map_err(|e| e.to_string())?;
            }
            if let Some(w) = self.loss_weights {
                t.set_loss_weights(w).map_err(|e| e.to_string())?;
            }
            Ok(())
        }
    }

    struct Job {
        trainer: Trainer<f32, 2>,
        /// The other replica (data-parallel training), or `None` when training alone.
        peer: Option<Peer>,
        /// Control changes not yet forwarded (leader) or not yet applied (both).
        pending: Control,
        /// The held-out samples the quality gate judges on.
        held_out: Vec<Sample<2>>,
        /// The gate's last verdict.
        gate: Option<GateReport>,
        steps: u64,
        paused: bool,
        stop: bool,
        snapshot: bool,
        wall_s: f64,
        generation: u64,
    }

    #[derive(Default)]
    struct State {
        job: Option<Job>,
        generation: u64,
    }

    fn scope() -> DedicatedWorkerGlobalScope {
        js_sys::global().unchecked_into()
    }

    fn send(r: &Response) {
        match serde_wasm_bindgen::to_value(r) {
            Ok(v) => {
                let _ = scope().post_message(&v);
            }
            Err(e) => web_sys::console::error_1(&JsValue::from_str(&format!("worker: cannot send: {e}"))),
        }
    }

    fn error(message: impl Into<String>) {
        send(&Response::Error { message: message.into() });
    }

    fn losses(l: &LossTerms) -> Losses {
        Losses {
            inverse: l.inverse,
            forward: l.forward,
            energy_conservation: l.energy_conservation,
            energy_coherence: l.energy_coherence,
            weight_decay: l.weight_decay,
            total: l.total,
        }
    }

    async fn sleep_ms(ms: i32) {
        let p = js_sys::Promise::new(&mut |resolve, _| {
            let _ = scope().set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, ms);
        });
        let _ = wasm_bindgen_futures::JsFuture::from(p).await;
    }

    /// Judge the current model on the held-out data.
    fn judge(job: &mut Job) -> &GateReport {
        job.gate.insert(gate::assess(&job.trainer.model(), &job.held_out, &GateThresholds::default()))
    }

    fn model_response(job: &Job, done: bool) -> Response {
        let info = TrainingInfo {
            steps: job.trainer.steps_done(),
            seed: job.trainer.config().seed,
            precision: "f32".into(),
            wall_time_s: Some(job.wall_s),
            config: Some(job.trainer.config().clone()),
            data: Some("recorded in the browser lab".into()),
            // The final file records the gate's verdict (a snapshot mid-training is not judged).
            gate: if done { job.gate.as_ref().map(lab_core::delan::file::GateRecord::from) } else { None },
            ..TrainingInfo::default()
        };
        Response::Model {
            json: job.trainer.model_file(info).to_json(),
            done,
            step: job.trainer.steps_done(),
            wall_s: job.wall_s,
            gate: if done { job.gate.clone() } else { None },
        }
    }

    async fn train_loop(state: Rc<RefCell<State>>, generation: u64) {
        let mut chunk: u64 = 4;
        loop {
            // Between chunks: honour pause, stop and snapshot requests.
            let action = {
                let mut st = state.borrow_mut();
                let Some(job) = st.job.as_mut().filter(|j| j.generation == generation) else { return };
                if job.snapshot {
                    job.snapshot = false;
                    send(&model_response(job, false));
                }
                let at_end = job.trainer.steps_done() >= job.steps;
                if job.stop || at_end {
                    // The final model is judged; one accepted at a check is already.
                    if !job.gate.as_ref().is_some_and(GateReport::is_ready) {
                        judge(job);
                    }
                    send(&model_response(job, true));
                    st.job = None;
                    return;
                }
                job.paused
            };
            if action {
                sleep_ms(100).await;
                continue;
            }
            let progress = {
                let mut st = state.borrow_mut();
                let Some(job) = st.job.as_mut().filter(|j| j.generation == generation) else { return };
                let every = LearnSettings::default().check_every.max(1);
                let until_check = every - job.trainer.steps_done() % every;
                let k = chunk.min(job.steps - job.trainer.steps_done()).min(until_check).max(1);
                let t0 = js_sys::Date::now();
                let p = job.trainer.run(k, &mut Serial { shards: 1 });
                let dt = ((js_sys::Date::now() - t0) / 1000.0).max(1e-6);
                job.wall_s += dt;
                // Aim at ~40 ms per chunk so control messages are handled promptly.
                let per_step = dt / k as f64;
                chunk = ((0.04 / per_step) as u64).clamp(1, 2000);
                // The quality gate at every check: training stops at the first model it accepts.
                if job.trainer.steps_done() % every == 0 && judge(job).is_ready() {
                    job.stop = true;
                }
                if p.diverged {
                    error(format!(
                        "training diverged at step {} after {} recoveries; lower the learning rate or the energy weights",
                        p.step, p.recoveries
                    ));
                    st.job = None;
                    return;
                }
                if !p.loss.total.is_finite() && p.recoveries == 0 {
                    error(format!(
                        "training diverged at step {} (loss {}); lower the learning rate or the energy weights",
                        p.step, p.loss.total
                    ));
                    st.job = None;
                    return;
                }
                Response::Progress {
                    step: p.step,
                    steps: job.steps,
                    learning_rate: p.learning_rate,
                    loss: losses(&p.loss),
                    steps_per_s: k as f64 / dt,
                    samples_per_s: (k * job.trainer.config().batch_size as u64) as f64 / dt,
                    paused: job.paused,
                    gate: job.gate.as_ref().map(|g| g.message.clone()),
                    recoveries: p.recoveries,
                }
            };
            send(&progress);
            sleep_ms(0).await;
        }
    }

    /// The next message from the other replica (waits without polling: the port's handler wakes it).
    async fn next_peer_message(inbox: &Rc<RefCell<PeerInbox>>) -> JsValue {
        loop {
            if let Some(m) = inbox.borrow_mut().queue.pop_front() {
                return m;
            }
            let q = Rc::clone(inbox);
            let p = js_sys::Promise::new(&mut |resolve, _| {
                q.borrow_mut().wake = Some(resolve);
            });
            let _ = wasm_bindgen_futures::JsFuture::from(p).await;
        }
    }

    fn field(obj: &JsValue, name: &str) -> JsValue {
        js_sys::Reflect::get(obj, &JsValue::from_str(name)).unwrap_or(JsValue::UNDEFINED)
    }

    fn post_to_peer(peer: &Peer, msg: &js_sys::Object, transfer: &js_sys::Array) {
        if let Err(e) = peer.port.post_message_with_transferable(msg, transfer) {
            error(format!("replica {}: cannot reach the other replica: {e:?}", peer.index));
        }
    }

    fn stop_message() -> js_sys::Object {
        let m = js_sys::Object::new();
        let _ = js_sys::Reflect::set(&m, &JsValue::from_str("kind"), &JsValue::from_str("stop"));
        m
    }

    /// Data-parallel training (`protocol::Replica`): one step at a time, swapping shard gradients.
    async fn replica_loop(state: Rc<RefCell<State>>, generation: u64) {
        let mut window = (js_sys::Date::now(), 0u64);
        loop {
            // Step boundary. The leader honours snapshot, stop and pause; the other replica follows.
            let (inbox, leader, wait) = {
                let mut st = state.borrow_mut();
                let Some(job) = st.job.as_mut().filter(|j| j.generation == generation) else { return };
                let Some(peer) = job.peer.as_ref() else { return };
                let leader = peer.index == 0;
                let inbox = Rc::clone(&peer.inbox);
                if leader {
                    if job.snapshot {
                        job.snapshot = false;
                        send(&model_response(job, false));
                    }
                    if job.stop || job.trainer.steps_done() >= job.steps {
                        post_to_peer(peer, &stop_message(), &js_sys::Array::new());
                        if !job.gate.as_ref().is_some_and(GateReport::is_ready) {
                            judge(job);
                        }
                        send(&model_response(job, true));
                        st.job = None;
                        return;
                    }
                }
                (inbox, leader, leader && job.paused)
            };
            if wait {
                sleep_ms(100).await;
                continue;
            }
            // This replica's shard of the batch, sent to the other.
            let t0 = js_sys::Date::now();
            let (shards, forwarded) = {
                let mut st = state.borrow_mut();
                let Some(job) = st.job.as_mut().filter(|j| j.generation == generation) else { return };
                let Some(peer) = job.peer.as_ref() else { return };
                let (index, count) = (peer.index, peer.count);
                let shards = job.trainer.replica_begin(count);
                let (grad, sums) = job.trainer.replica_shard(index.min(shards - 1), shards);
                let g = js_sys::Float32Array::from(grad);
                let sm = js_sys::Float64Array::from(
                    &[
                        sums.inverse,
                        sums.forward,
                        sums.energy_conservation,
                        sums.energy_coherence,
                        sums.samples as f64,
                        sums.pairs as f64,
                    ][..],
                );
                let m = js_sys::Object::new();
                let _ = js_sys::Reflect::set(&m, &JsValue::from_str("kind"), &JsValue::from_str("step"));
                let _ = js_sys::Reflect::set(&m, &JsValue::from_str("grad"), &g);
                let _ = js_sys::Reflect::set(&m, &JsValue::from_str("sums"), &sm);
                let mut forwarded = Control::default();
                if leader && !job.pending.is_empty() {
                    forwarded = std::mem::take(&mut job.pending);
                    if let Ok(c) = serde_wasm_bindgen::to_value(&forwarded) {
                        let _ = js_sys::Reflect::set(&m, &JsValue::from_str("control"), &c);
                    }
                }
                let peer = job.peer.as_ref().expect("checked above");
                post_to_peer(peer, &m, &js_sys::Array::of2(&g.buffer(), &sm.buffer()));
                (shards, forwarded)
            };
            let reply = next_peer_message(&inbox).await;
            let yield_now = {
                let mut st = state.borrow_mut();
                let Some(job) = st.job.as_mut().filter(|j| j.generation == generation) else { return };
                if field(&reply, "kind").as_string().as_deref() != Some("step") {
                    // The leader ended the run (or the other replica went away): this replica is done.
                    st.job = None;
                    return;
                }
                let grad: Vec<f32> =
                    field(&reply, "grad").dyn_into::<js_sys::Float32Array>().map(|a| a.to_vec()).unwrap_or_default();
                let sums: Vec<f64> =
                    field(&reply, "sums").dyn_into::<js_sys::Float64Array>().map(|a| a.to_vec()).unwrap_or_default();
                let control = if leader {
                    forwarded
                } else {
                    serde_wasm_bindgen::from_value::<Control>(field(&reply, "control")).unwrap_or_default()
                };
                let other = if leader { 1 } else { 0 };
                let sums = lab_core::delan::loss::LossSums {
                    inverse: sums.first().copied().unwrap_or(f64::NAN),
                    forward: sums.get(1).copied().unwrap_or(f64::NAN),
                    energy_conservation: sums.get(2).copied().unwrap_or(f64::NAN),
                    energy_coherence: sums.get(3).copied().unwrap_or(f64::NAN),
                    samples: sums.get(4).copied().unwrap_or(0.0) as u64,
                    pairs: sums.get(5).copied().unwrap_or(0.0) as u64,
                };
                if shards > 1 {
                    if let Err(e) = job.trainer.replica_receive(other.min(shards - 1), &grad, sums) {
                        error(format!("replica: {e}"));
                        st.job = None;
                        return;
                    }
                }
                let p = job.trainer.replica_finish(shards);
                if let Err(e) = control.apply(&mut job.trainer) {
                    error(format!("training settings: {e}"));
                }
                job.wall_s += (js_sys::Date::now() - t0) / 1000.0;
                if !leader {
                    false
                } else {
                    let every = LearnSettings::default().check_every.max(1);
                    if job.trainer.steps_done() % every == 0 && judge(job).is_ready() {
                        job.stop = true;
                    }
                    if p.diverged {
                        if let Some(peer) = job.peer.as_ref() {
                            post_to_peer(peer, &stop_message(), &js_sys::Array::new());
                        }
                        error(format!(
                    "training diverged at step {} after {} recoveries; lower the learning rate or the energy weights",
                    p.step, p.recoveries
                ));
                        st.job = None;
                        return;
                    }
                    window.1 += 1;
                    let now = js_sys::Date::now();
                    if now - window.0 >= 100.0 || job.stop {
                        let dt = ((now - window.0) / 1000.0).max(1e-6);
                        let steps_per_s = window.1 as f64 / dt;
                        send(&Response::Progress {
                            step: p.step,
                            steps: job.steps,
                            learning_rate: p.learning_rate,
                            loss: losses(&p.loss),
                            steps_per_s,
                            samples_per_s: steps_per_s * job.trainer.config().batch_size as f64,
                            paused: job.paused,
                            gate: job.gate.as_ref().map(|g| g.message.clone()),
                            recoveries: p.recoveries,
                        });
                        window = (now, 0);
                        true
                    } else {
                        false
                    }
                }
            };
            if yield_now {
                // Let the page's messages (pause, stop, settings) in.
                sleep_ms(0).await;
            }
        }
    }

    fn system_of(id: &str) -> Result<System, String> {
        System::from_id(id).ok_or_else(|| format!("system: unknown `{id}`"))
    }

    fn handle(state: &Rc<RefCell<State>>, msg: &JsValue) -> Result<(), String> {
        let request = js_sys::Reflect::get(msg, &JsValue::from_str("request")).map_err(|_| "no request")?;
        let req: Request = serde_wasm_bindgen::from_value(request).map_err(|e| format!("bad request: {e}"))?;
        let data = || -> Result<Vec<f64>, String> {
            let d = js_sys::Reflect::get(msg, &JsValue::from_str("data")).map_err(|_| "no data")?;
            let arr: js_sys::Float64Array = d.dyn_into().map_err(|_| "data: expected a Float64Array")?;
            Ok(arr.to_vec())
        };
        match req {
            Request::Train { system, config, replica } => {
                let sys = system_of(&system)?;
                let config: TrainConfig = lab_core::patch::load_over(&lab_core::lab::learn::delan_config(sys), &config)
                    .map_err(|e| format!("training settings: {e}"))?;
                let dataset = protocol::dataset_from_rows(&system, &data()?)?;
                let trainer = Trainer::<f32, 2>::new(&config, &dataset, None).map_err(|e| e.to_string())?;
                let held_out = learning::held_out(&trainer, &dataset);
                let peer = match replica {
                    Some(r) if r.count == 2 && r.index < 2 => {
                        let port: web_sys::MessagePort = js_sys::Reflect::get(msg, &JsValue::from_str("port"))
                            .ok()
                            .and_then(|p| p.dyn_into().ok())
                            .ok_or("replica: the message has no port to the other replica")?;
                        let inbox = Rc::new(RefCell::new(PeerInbox::default()));
                        let q = Rc::clone(&inbox);
                        let on_message = Closure::<dyn FnMut(MessageEvent)>::new(move |e: MessageEvent| {
                            let mut q = q.borrow_mut();
                            q.queue.push_back(e.data());
                            if let Some(wake) = q.wake.take() {
                                let _ = wake.call0(&JsValue::NULL);
                            }
                        });
                        port.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
                        Some(Peer { port, index: r.index as usize, count: 2, inbox, _on_message: on_message })
                    }
                    Some(r) => {
                        return Err(format!("replica: {} of {} is not supported (two replicas)", r.index, r.count))
                    }
                    None => None,
                };
                let replicated = peer.is_some();
                let mut st = state.borrow_mut();
                st.generation += 1;
                let generation = st.generation;
                st.job = Some(Job {
                    trainer,
                    peer,
                    pending: Control::default(),
                    held_out,
                    gate: None,
                    steps: config.steps,
                    paused: false,
                    stop: false,
                    snapshot: false,
                    wall_s: 0.0,
                    generation,
                });
                drop(st);
                if replicated {
                    wasm_bindgen_futures::spawn_local(replica_loop(Rc::clone(state), generation));
                } else {
                    wasm_bindgen_futures::spawn_local(train_loop(Rc::clone(state), generation));
                }
            }
            Request::FitSysid { system } => {
                let sys = system_of(&system)?;
                let dataset = protocol::dataset_from_rows(&system, &data()?)?;
                let (json, report) = lab_core::lab::learn::fit_sysid(&dataset, sys)?;
                let flags: Vec<String> = report.flags.iter().map(|f| f.message.clone()).collect();
                let summary = format!(
                    "{} samples; base regressor rank {} of {}, condition number {}; inverse nMSE [{}]{}",
                    report.samples_used,
                    report.base.rank,
                    report.base.columns,
                    report.base.condition_number.map_or("∞".to_string(), |c| format!("{c:.1}")),
                    report
                        .nmse_inverse
                        .iter()
                        .map(|v| v.map_or("–".to_string(), |x| format!("{x:.3}")))
                        .collect::<Vec<_>>()
                        .join(", "),
                    if flags.is_empty() { String::new() } else { format!("\n{}", flags.join("\n")) }
                );
                send(&Response::Sysid { json, summary });
            }
            Request::Trials { setup, trials, seed, models } => {
                let setup: lab_core::lab::Setup = serde_json::from_str(&setup).map_err(|e| format!("setup: {e}"))?;
                setup.validate().map_err(|e| e.to_string())?;
                let mut all = vec![lab_core::any_model::AnyModel::Analytic(
                    lab_core::systems::AnalyticModel::default_for(setup.system),
                )];
                for m in &models {
                    all.push(lab_core::any_model::load_model_file(m, setup.system).map_err(|e| e.to_string())?);
                }
                let mut batch =
                    lab_core::eval::batch::TrialBatch::new(setup.plant.model, setup.gains, all, trials, seed);
                wasm_bindgen_futures::spawn_local(async move {
                    loop {
                        let p = batch.run(1);
                        let done = p.done;
                        send(&Response::Trials { progress: p });
                        if done {
                            break;
                        }
                        sleep_ms(0).await;
                    }
                });
            }
            Request::Pause | Request::Resume | Request::Stop | Request::Snapshot => {
                let mut st = state.borrow_mut();
                let job = st.job.as_mut().ok_or("no training is running")?;
                match req {
                    Request::Pause => job.paused = true,
                    Request::Resume => job.paused = false,
                    Request::Stop => job.stop = true,
                    _ => job.snapshot = true,
                }
            }
            Request::SetLearningRate { learning_rate } => {
                let mut st = state.borrow_mut();
                let job = st.job.as_mut().ok_or("no training is running")?;
                if job.peer.is_some() {
                    // Forwarded to the other replica and applied by both after the same step.
                    job.pending.learning_rate = Some(learning_rate);
                } else {
                    job.trainer.set_learning_rate(learning_rate).map_err(|e| e.to_string())?;
                }
            }
            Request::SetLossWeights { inverse, forward, energy_conservation, energy_coherence } => {
                let mut st = state.borrow_mut();
                let job = st.job.as_mut().ok_or("no training is running")?;
                let mut w = *job.trainer.loss_weights();
                w.inverse = inverse;
                w.forward = forward;
                w.energy_conservation = energy_conservation;
                w.energy_coherence = energy_coherence;
                if job.peer.is_some() {
                    job.pending.loss_weights = Some(w);
                } else {
                    job.trainer.set_loss_weights(w).map_err(|e| e.to_string())?;
                }
            }
        }
        Ok(())
    }

    /// Worker entry point.
    #[wasm_bindgen(start)]
    pub fn start() {
        std::panic::set_hook(Box::new(|info| {
            console_error_panic_hook::hook(info);
            error(format!("the training worker stopped: {info}"));
        }));
        let state = Rc::new(RefCell::new(State::default()));
        let on_message = Closure::<dyn FnMut(MessageEvent)>::new(move |e: MessageEvent| {
            if let Err(message) = handle(&state, &e.data()) {
                error(message);
            }
        });
        scope().set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        on_message.forget();
        send(&Response::Ready);
    }
}

#[cfg(test)]
mod tests {
    use super::protocol::*;

    #[test]
    fn rows_round_trip_to_a_dataset() {
        let rows: Vec<f64> = (0..27).map(f64::from).collect();
        let d = dataset_from_rows("furuta", &rows).unwrap();
        assert_eq!(d.len(), 3);
        assert_eq!(d.samples[1].tau, [16.0, 17.0]);
        assert_eq!(rows_from_dataset(&d), rows);
        assert!(dataset_from_rows("furuta", &rows[..10]).is_err());
    }

    #[test]
    fn requests_have_the_documented_shape() {
        let r: Request = serde_json::from_str(r#"{"type":"set_learning_rate","learning_rate":0.001}"#).unwrap();
        assert_eq!(r, Request::SetLearningRate { learning_rate: 0.001 });
        let j = serde_json::to_string(&Response::Ready).unwrap();
        assert_eq!(j, r#"{"type":"ready"}"#);
    }
}
