//! Property tests of the three loaders that take outside files — the data set (CSV), the model file
//! (JSON of every kind: `delan`, `sysid`, `analytic`) and the training configuration (JSON): arbitrary
//! bytes, arbitrary JSON trees and valid files with one part replaced by an arbitrary tree never
//! panic, never allocate more than [`ALLOC_BOUND`] beyond a fixed multiple of the input's size, and
//! either load or give an error that says where (a line, or a field path). Native only (proptest
//! does not run under wasm-pack). The allocation count is per thread, so the tests that run beside
//! this one in the same binary do not count.

use crate::delan_common;

use lab_core::any_model::load_model_file;
use lab_core::dataset::Dataset;
use lab_core::delan::config::TrainConfig;
use lab_core::delan::train::Trainer;
use lab_core::systems::System;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use serde_json::Value;
use std::alloc::{GlobalAlloc, Layout, System as Sys};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Counts the heap bytes of the thread inside [`peak_during`] (the test harness runs other tests of
/// this binary on other threads at the same time: their allocations are not this test's).
struct Counting;

/// One thread's count: whether it is measuring, its live bytes since the measurement started
/// (negative when it frees what it held before), and the peak of those.
struct Count {
    on: Cell<bool>,
    live: Cell<isize>,
    peak: Cell<isize>,
}

thread_local! {
    // Const-initialised and without a destructor: reading it never allocates, so the allocator may.
    static COUNT: Count = const { Count { on: Cell::new(false), live: Cell::new(0), peak: Cell::new(0) } };
}

fn count(delta: isize) {
    COUNT.with(|c| {
        if c.on.get() {
            let now = c.live.get() + delta;
            c.live.set(now);
            c.peak.set(c.peak.get().max(now));
        }
    });
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count(l.size() as isize);
        // SAFETY: the caller's layout, forwarded.
        unsafe { Sys.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        count(-(l.size() as isize));
        // SAFETY: forwarded as allocated.
        unsafe { Sys.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Heap the loaders may take beyond 64 bytes per input byte: 64 MiB (a network at the parameter
/// limit, 2 M values, is 16 MiB per copy).
const ALLOC_BOUND: usize = 64 << 20;

/// Run `f` and return the peak heap growth it caused on this thread.
fn peak_during<T>(f: impl FnOnce() -> T) -> (T, usize) {
    COUNT.with(|c| {
        c.live.set(0);
        c.peak.set(0);
        c.on.set(true);
    });
    let out = f();
    let peak = COUNT.with(|c| {
        c.on.set(false);
        c.peak.get()
    });
    (out, peak as usize)
}

/// An error says where: a line, a named field (`field \`x\``), or a field path before the colon.
fn names_where(text: &str) -> bool {
    if text.contains("line ") || text.contains("field `") {
        return true;
    }
    let head = text.split(": ").next().unwrap_or("");
    text.contains(": ") && !head.is_empty() && !head.contains(' ')
}

fn arb_json() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        (-1e6..1e6f64).prop_map(|x| serde_json::json!(x)),
        any::<i64>().prop_map(|x| serde_json::json!(x)),
        Just(serde_json::json!(1e300)),
        Just(serde_json::json!(u64::MAX)),
        "[a-z_]{0,10}".prop_map(Value::String),
        Just(serde_json::json!("delan")),
        Just(serde_json::json!("sysid")),
        Just(serde_json::json!("analytic")),
    ];
    leaf.prop_recursive(4, 48, 6, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            proptest::collection::btree_map(
                prop_oneof![
                    "[a-z_]{1,12}".boxed(),
                    Just("kind".to_string()).boxed(),
                    Just("hidden".to_string()).boxed()
                ],
                inner,
                0..6
            )
            .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

/// Replace the value at a pseudo-random path of `v` (chosen by `pick`) with `new`.
fn replace_somewhere(v: &mut Value, mut pick: u64, new: Value) {
    let mut node = v;
    loop {
        let n = match node {
            Value::Object(m) => m.len(),
            Value::Array(a) => a.len(),
            _ => 0,
        };
        if n == 0 || pick % 4 == 0 {
            *node = new;
            return;
        }
        let i = (pick / 4) as usize % n;
        pick /= 7;
        node = match node {
            Value::Object(m) => m.values_mut().nth(i).expect("in range"),
            Value::Array(a) => &mut a[i],
            _ => unreachable!(),
        };
    }
}

/// Loader calls made (the test checks the properties really ran).
static CALLS: AtomicUsize = AtomicUsize::new(0);

fn check_model(text: &str, system: System) -> Result<(), String> {
    CALLS.fetch_add(1, Ordering::Relaxed);
    let (r, peak) = peak_during(|| load_model_file(text, system).map(|_| ()).map_err(|e| e.to_string()));
    if peak > ALLOC_BOUND + 64 * text.len() {
        return Err(format!("model loader allocated {peak} bytes for {} input bytes", text.len()));
    }
    match r {
        Ok(()) => Ok(()),
        Err(e) if names_where(&e) => Ok(()),
        Err(e) => Err(format!("model error does not say where: {e}")),
    }
}

fn check_csv(text: &str) -> Result<(), String> {
    CALLS.fetch_add(1, Ordering::Relaxed);
    let (r, peak) = peak_during(|| Dataset::<2>::from_csv(text).map(|_| ()).map_err(|e| e.to_string()));
    if peak > ALLOC_BOUND + 64 * text.len() {
        return Err(format!("CSV loader allocated {peak} bytes for {} input bytes", text.len()));
    }
    match r {
        Ok(()) => Ok(()),
        Err(e) if names_where(&e) => Ok(()),
        Err(e) => Err(format!("CSV error does not say where: {e}")),
    }
}

fn check_config(text: &str, data: &Dataset<2>) -> Result<(), String> {
    CALLS.fetch_add(1, Ordering::Relaxed);
    let (r, peak) = peak_during(|| {
        let c: TrainConfig = serde_json::from_str(text).map_err(|e| e.to_string())?;
        // A configuration that parses is also built (the shape bounds act before any allocation).
        Trainer::<f32, 2>::new(&c, data, None).map(|_| ()).map_err(|e| e.to_string())
    });
    if peak > ALLOC_BOUND + 64 * text.len() + 64 * data.len() * 128 {
        return Err(format!("config loader allocated {peak} bytes for {} input bytes", text.len()));
    }
    match r {
        Ok(()) => Ok(()),
        Err(e) if names_where(&e) => Ok(()),
        Err(e) => Err(format!("config error does not say where: {e}")),
    }
}

#[test]
fn loaders_never_panic_stay_within_the_allocation_bound_and_say_where() {
    // The count sees this thread's allocations (else the bound below would hold vacuously).
    let (block, peak) = peak_during(|| vec![1u8; 1 << 20]);
    assert!(peak >= block.len(), "the allocation count saw {peak} bytes of a {} byte block", block.len());
    let data = delan_common::furuta_exploration(0.5, 1, 5e-4);
    let mut cfg = TrainConfig { steps: 10, batch_size: 32, ..TrainConfig::default() };
    cfg.architecture.hidden = vec![8, 8];
    cfg.energy_clamp.energy_j = 0.03;
    let good_delan: Value = serde_json::from_str(
        &Trainer::<f64, 2>::new(&cfg, &data, None).unwrap().model_file(Default::default()).to_json(),
    )
    .unwrap();
    let good_sysid: Value =
        serde_json::json!({"kind": "analytic", "system": "furuta", "params": {"pendulum_mass_kg": 0.03}});
    let good_csv = data.to_csv();
    let good_config = serde_json::to_value(&cfg).unwrap();
    // A fresh runner per property (a runner counts its cases across runs).
    let runner = || TestRunner::new(Config { cases: 160, failure_persistence: None, ..Config::default() });

    // Arbitrary bytes into every loader.
    runner()
        .run(&proptest::collection::vec(any::<u8>(), 0..600), |bytes| {
            let text = String::from_utf8_lossy(&bytes);
            check_model(&text, System::Furuta).map_err(TestCaseError::fail)?;
            check_csv(&text).map_err(TestCaseError::fail)?;
            check_config(&text, &data).map_err(TestCaseError::fail)?;
            Ok(())
        })
        .unwrap();
    // Arbitrary JSON trees.
    runner()
        .run(&arb_json(), |v| {
            let text = v.to_string();
            check_model(&text, System::Furuta).map_err(TestCaseError::fail)?;
            check_model(&text, System::Cartpole).map_err(TestCaseError::fail)?;
            check_config(&text, &data).map_err(TestCaseError::fail)?;
            Ok(())
        })
        .unwrap();
    // Valid files with one part replaced by an arbitrary tree.
    runner()
        .run(&(arb_json(), any::<u64>(), 0usize..3), |(tree, pick, which)| {
            let mut v = [&good_delan, &good_sysid, &good_config][which].clone();
            replace_somewhere(&mut v, pick, tree);
            let text = v.to_string();
            if which == 2 {
                check_config(&text, &data).map_err(TestCaseError::fail)?;
            } else {
                check_model(&text, System::Furuta).map_err(TestCaseError::fail)?;
            }
            Ok(())
        })
        .unwrap();
    // CSV: valid data with one cell or header name replaced by arbitrary text.
    runner()
        .run(&(any::<u64>(), "[ -~]{0,12}"), |(pick, junk)| {
            let mut lines: Vec<String> = good_csv.lines().map(str::to_string).collect();
            let i = pick as usize % lines.len();
            let cells: Vec<&str> = lines[i].split(',').collect();
            let j = (pick / 1000) as usize % cells.len();
            let mut cells: Vec<String> = cells.iter().map(|c| c.to_string()).collect();
            cells[j] = junk;
            lines[i] = cells.join(",");
            check_csv(&lines.join("\n")).map_err(TestCaseError::fail)?;
            Ok(())
        })
        .unwrap();
    let calls = CALLS.load(Ordering::Relaxed);
    assert!(calls >= 160 * 8, "only {calls} loader calls ran");
    println!("{calls} loader calls checked");
}
