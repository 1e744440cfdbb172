//! `cargo xtask test`: every check of the project, in the order CI runs them.

use crate::schedule::{self, Out, Priority};
use crate::tools::{self, Need, Toolbox};
use std::process::Command;
use std::time::Instant;

/// Crates that must never appear in `lab-core`'s normal dependency tree (core is platform-free).
pub const FORBIDDEN_IN_CORE: &[&str] = &["web-sys", "js-sys", "wasm-bindgen", "wgpu", "serialport"];

/// One step of the suite.
struct Step {
    name: &'static str,
    what: &'static str,
    needs: &'static [Need],
    /// The build it shares ([`schedule`]): `native` (`target/`), `web` ([`WEB_TARGET_DIR`]),
    /// `wasm-test` ([`WASM_TEST_TARGET_DIR`]), `firmware` (its own workspace), or a browser
    /// ([`BROWSER_LANE`]).
    lane: &'static str,
    /// Steps of other lanes it needs (the browser tests need the page and `lab-native`).
    after: &'static [&'static str],
    /// Its CPU priority ([`FOREGROUND`], [`BROWSER`] or [`BACKGROUND`]).
    priority: Priority,
}

/// Normal priority: the builds the tests wait for, the native tests, and the tests in real time.
const FOREGROUND: Priority = Priority::Nice(0);
/// The page's browser tests: they check behaviour, not timing, and run beside what is left of the
/// background builds, which take only what they leave.
const BROWSER: Priority = Priority::Nice(10);
/// Lints, docs, the wasm tests and the firmware: `SCHED_IDLE`, filling what the others leave idle —
/// the Rig tab's browser tests in real time included, which leave a core idle most of the time.
const BACKGROUND: Priority = Priority::Idle;

/// The web lane's cargo target directory (relative to the workspace root): its wasm32 builds run at
/// the same time as the native lane's, and cargo locks a target directory for one build at a time.
pub const WEB_TARGET_DIR: &str = "target/web-lane";

/// The wasm tests' lane's target directory: its test-profile wasm32 builds share nothing with the
/// web lane's check and release builds but the proc macros, so it runs beside that lane.
pub const WASM_TEST_TARGET_DIR: &str = "target/wasm-test-lane";

const NATIVE: &str = "native";
/// The browsers' lane, one Chromium at a time: once lab-native's real-time rig tests (`test-rig`,
/// native lane) are done, the Rig tab's tests, in real time at normal priority, beside nothing but
/// the background builds (`SCHED_IDLE`); then the page's tests (niced), beside what is left of them.
/// Beside the page's tests in a second Chromium, even niced, the Rig tab's path through the test
/// relay lost nearly every command (run 11 in BENCHMARKS.md); beside builds at `nice -n 19` it once
/// stopped on its own (run 13). lab-native's rig tests failed once beside the page's browser (run 12)
/// and held beside niced builds.
const BROWSER_LANE: &str = "browser";
/// [`AFTER_THE_FOREGROUND_BUILDS`] and lab-native's real-time rig tests: one real-time test at a time
/// (the HIL tests run `cargo build`, which waits for the native target directory's lock, so they are
/// in the native lane, before doc).
const AFTER_THE_NATIVE_RIG_TESTS: &[&str] = &["build", "web-build", "test", "test-rig"];
/// The steps at normal priority that the tests in real time (and the page's tests) wait for: the
/// builds they use and the native tests, whose learning tests load both cores. Beside any of them,
/// the real-time path missed its deadlines on two cores (BENCHMARKS.md, "The test suite on a fresh clone").
const AFTER_THE_FOREGROUND_BUILDS: &[&str] = &["build", "web-build", "test"];
const WEB: &str = "web";
const WASM_TEST: &str = "wasm-test";

const STEPS: &[Step] = &[
    Step { name: "fmt", what: "cargo fmt --check", needs: &[], lane: NATIVE, after: &[], priority: FOREGROUND },
    Step {
        name: "core-deps",
        what: "lab-core's dependency tree has no web-sys/js-sys/wasm-bindgen/wgpu/serialport",
        needs: &[],
        lane: NATIVE,
        after: &[],
        priority: FOREGROUND,
    },
    Step {
        name: "layers",
        what:
            "lab-core's imports only point down ARCHITECTURE.md's layer table (a planted upward import must fail first)",
        needs: &[],
        lane: NATIVE,
        after: &[],
        priority: FOREGROUND,
    },
    Step {
        name: "build",
        what: "the native test binaries and lab-native, linted as they compile (cargo test --workspace --no-run through clippy-driver, -D warnings: the lints of cargo clippy --all-targets)",
        needs: &[],
        lane: NATIVE,
        after: &[],
        priority: FOREGROUND,
    },
    Step {
        name: "test",
        what: "native tests but the real-time rig's (cargo nextest run --workspace + the doc tests; cargo test --workspace, all of them, without nextest)",
        needs: &[],
        lane: NATIVE,
        after: &[],
        priority: FOREGROUND,
    },
    Step {
        name: "test-rig",
        what: "lab-native's real-time rig tests (emulator, host and HIL double over ptys at 500 Hz), one at a time",
        needs: &[],
        lane: NATIVE,
        after: AFTER_THE_FOREGROUND_BUILDS,
        priority: FOREGROUND,
    },
    Step {
        name: "doc",
        what: "cargo doc --no-deps -D warnings for the workspace (a planted broken link must fail first)",
        needs: &[],
        lane: NATIVE,
        after: &[],
        priority: BACKGROUND,
    },
    Step {
        name: "web-build",
        what: "trunk build --release (the page, for the browser tests)",
        needs: &[Need::WasmTarget, Need::WasmBindgen, Need::Trunk],
        lane: WEB,
        after: &[],
        priority: FOREGROUND,
    },
    Step {
        name: "clippy-wasm",
        what: "clippy -D warnings for wasm32 (release profile, sharing web-build's host artefacts): the page, its workers and lab-wasm-bench, all targets, and the workspace's crates they use (lab-core, lab-web-view, the worker protocol)",
        needs: &[Need::WasmTarget],
        lane: WEB,
        after: &[],
        priority: BACKGROUND,
    },
    Step {
        name: "doc-wasm",
        what: "cargo doc --no-deps -D warnings for wasm32: lab-core, lab-web, worker, view, rig-worker, wasm-bench",
        needs: &[Need::WasmTarget],
        lane: WEB,
        after: &[],
        priority: BACKGROUND,
    },
    Step {
        name: "wasm-test",
        what: "wasm-pack test --node: lab-core for wasm32 without std (--no-default-features --features libm: the no-std proof) and its tests, then web/view (the page's view geometry, without wgpu); built through clippy-driver, -D warnings",
        needs: &[Need::WasmTarget, Need::WasmBindgen, Need::WasmPack],
        lane: WASM_TEST,
        after: &[],
        priority: BACKGROUND,
    },
    Step {
        name: "firmware",
        what: "the QUBE bridge firmware builds for the RP2040 (UF2 written, size printed), fmt + clippy, and lab-core lints clean for that target",
        needs: &[Need::FirmwareTarget],
        lane: "firmware",
        after: &[],
        priority: BACKGROUND,
    },
    Step {
        name: "e2e-rig",
        what: "browser end-to-end tests of the Rig tab against the emulated rig, in real time",
        needs: &[Need::Node, Need::Chromium, Need::Playwright],
        lane: BROWSER_LANE,
        after: AFTER_THE_NATIVE_RIG_TESTS,
        priority: FOREGROUND,
    },
    Step {
        name: "e2e",
        what: "browser end-to-end tests of the page, its layout and camera (playwright-core + headless chromium)",
        needs: &[Need::Node, Need::Chromium, Need::Playwright],
        lane: BROWSER_LANE,
        after: AFTER_THE_NATIVE_RIG_TESTS,
        priority: BROWSER,
    },
];

fn parse_list(v: Option<&String>) -> Result<Vec<String>, String> {
    let v = v.ok_or("expected a comma-separated list of step names")?;
    let names: Vec<String> = v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
    for n in &names {
        if !STEPS.iter().any(|s| s.name == n) {
            let known: Vec<&str> = STEPS.iter().map(|s| s.name).collect();
            return Err(format!("unknown step `{n}` (steps: {})", known.join(", ")));
        }
    }
    Ok(names)
}

/// Run the suite with the given arguments.
pub fn run(args: &[String]) -> Result<(), String> {
    let mut only: Option<Vec<String>> = None;
    let mut skip: Vec<String> = Vec::new();
    let mut one_at_a_time = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--only" => only = Some(parse_list(it.next())?),
            "--skip" => skip = parse_list(it.next())?,
            "--serial" => one_at_a_time = true,
            "--list" => {
                for s in STEPS {
                    let after =
                        if s.after.is_empty() { String::new() } else { format!(", after {}", s.after.join(", ")) };
                    println!("{:<12} [{}{after}] {}", s.name, s.lane, s.what);
                }
                return Ok(());
            }
            other => return Err(format!("test: unknown argument `{other}`")),
        }
    }
    let selected: Vec<&Step> = STEPS
        .iter()
        .filter(|s| only.as_ref().is_none_or(|o| o.iter().any(|n| n == s.name)) && !skip.iter().any(|n| n == s.name))
        .collect();

    let t_all = Instant::now();
    let machine_at_start = MachineCpu::now();
    println!("==> checking tools");
    let mut tb = Toolbox::new()?;
    let mut needs: Vec<Need> = Vec::new();
    for s in &selected {
        for n in s.needs {
            if !needs.contains(n) {
                needs.push(*n);
            }
        }
    }
    tb.ensure(&needs)?;
    tb.report();

    let jobs: Vec<schedule::Job> = selected
        .iter()
        .map(|s| schedule::Job { name: s.name, what: s.what, lane: s.lane, after: s.after, priority: s.priority })
        .collect();
    let run_one = |name: &str, out: &Out| run_step(&tb, name, out);
    let (timings, result) = if one_at_a_time || jobs.len() == 1 {
        schedule::serial(&jobs, run_one)
    } else {
        let logs = tools::workspace_root().join("target/xtask-test");
        println!(
            "\n==> {} steps in lanes side by side; each step's log is printed when it ends (also in {})",
            jobs.len(),
            logs.display()
        );
        schedule::lanes(&jobs, &logs, run_one)
    };
    print_summary(&tb, &timings, t_all.elapsed().as_secs_f64());
    if let (Some(a), Some(b)) = (machine_at_start, MachineCpu::now()) {
        println!(
            "    machine: {:.0} s of CPU busy during the run (every process, the browsers' renderers too), {:.0} s stolen by the VM's other tenants",
            b.busy_secs - a.busy_secs,
            b.steal_secs - a.steal_secs
        );
    }
    result
}

/// The whole machine's CPU time so far, from `/proc/stat` (Linux): what the steps' own accounting
/// misses (processes their commands do not wait for, such as Chromium's renderers).
struct MachineCpu {
    /// user + nice + system + irq + softirq, seconds over all cores.
    busy_secs: f64,
    /// Time the hypervisor gave to other guests while this one wanted to run.
    steal_secs: f64,
}

impl MachineCpu {
    fn now() -> Option<Self> {
        let stat = std::fs::read_to_string("/proc/stat").ok()?;
        let ticks: Vec<f64> =
            stat.lines().next()?.split_whitespace().skip(1).map(|t| t.parse().unwrap_or(0.0)).collect();
        // USER_HZ is 100 on every Linux architecture the project runs on.
        let field = |i: usize| ticks.get(i).copied().unwrap_or(0.0) / 100.0;
        Some(Self { busy_secs: field(0) + field(1) + field(2) + field(5) + field(6), steal_secs: field(7) })
    }
}

fn print_summary(tb: &Toolbox, timings: &[schedule::Timing], total: f64) {
    println!("\n==> summary (each step's own wall time and CPU time; steps of different lanes overlap)");
    let installs: f64 = tb.installs.iter().map(|(_, s)| s).sum();
    if installs > 0.0 {
        println!("    {installs:>7.1} s  installing tools");
    }
    println!("       wall      CPU  step");
    for (name, secs, cpu, ok) in timings {
        println!("    {secs:>7.1} s {cpu:>6.0} s  {name:<12} {}", if *ok { "ok" } else { "FAILED" });
    }
    for m in &tb.missing_optional {
        println!("    skipped: {m}");
    }
    let cpu: f64 = timings.iter().map(|(_, _, c, _)| c).sum();
    println!(
        "    {total:>7.1} s {cpu:>6.0} s  total (wall; CPU of the steps' commands, user + system, on {} cores)",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
}

fn cargo(tb: &Toolbox, args: &[&str]) -> Command {
    let mut c = tb.command("cargo");
    c.args(args).current_dir(tools::workspace_root());
    c
}

/// A build or test command of the native lane: through clippy-driver ([`tools::with_clippy`]), as the
/// `build` step compiled the workspace, so `test` and `test-rig` (and the HIL tests' own `cargo build`
/// of the test double, which inherits the environment) reuse its artefacts instead of compiling the
/// workspace's crates again.
fn native(mut c: Command) -> Command {
    tools::with_clippy(&mut c);
    c
}

/// A command of the web lane: cargo's target directory is [`WEB_TARGET_DIR`].
fn web(mut c: Command) -> Command {
    c.env("CARGO_TARGET_DIR", tools::workspace_root().join(WEB_TARGET_DIR)).current_dir(tools::workspace_root());
    c
}

/// A command of the wasm-test lane: cargo's target directory is [`WASM_TEST_TARGET_DIR`], and the
/// workspace's own crates (lab-core, its tests, lab-testkit, lab-web-view) are compiled at
/// `opt-level = 1` without debug info — the dependencies keep the dev profile's `opt-level = 2`. The
/// wasm tests check results, not speed (they ran in 16 s either way), and a result that changed
/// with the optimisation level would fail their goldens; the build took 111 s of CPU so against
/// 145 s with the dev profile's settings (issue 16 item 7; BENCHMARKS.md). A panic still names its
/// file and line (those are data in the module, not debug info).
///
/// Its builds go through clippy-driver ([`tools::with_clippy`]): they lint lab-core's and
/// lab-web-view's test targets for wasm32 (the `clippy-wasm` step lints the page's crates).
fn wasm_test(mut c: Command) -> Command {
    tools::with_clippy(&mut c);
    c.env("CARGO_TARGET_DIR", tools::workspace_root().join(WASM_TEST_TARGET_DIR))
        .env("CARGO_PROFILE_DEV_OPT_LEVEL", "1")
        .env("CARGO_PROFILE_DEV_DEBUG", "false")
        .current_dir(tools::workspace_root());
    c
}

/// Whether `cargo nextest` runs here (the machines' image has it; a bare rustup install does not).
fn has_nextest(tb: &Toolbox) -> bool {
    tb.command("cargo")
        .args(["nextest", "--version"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// lab-native's tests that run the emulated rig in real time (nextest's filter).
const RIG_TESTS: &str = "binary_id(lab-native::rig)";

fn run_step(tb: &Toolbox, name: &str, out: &Out) -> Result<(), String> {
    match name {
        "fmt" => out.run(cargo(tb, &["fmt", "--all", "--", "--check"])),
        // The page's crates and everything of the workspace they depend on (cargo clippy lints the
        // workspace's crates it compiles as dependencies too: lab-core, lab-web-view and the worker
        // protocol, in the features the page builds them with). lab-core's and lab-web-view's own
        // test targets for wasm32 are linted where they are compiled, in the wasm tests' builds
        // (`wasm-test`), not checked here a second time. In the release profile, after `web-build`
        // in the same lane: the proc macros and build scripts (host code, ≈ 57 s of CPU in the dev
        // profile) are the release build's, so only the wasm32 crates are checked (123 → 67 s of CPU;
        // BENCHMARKS.md); the lints are the same but for code under `cfg(debug_assertions)`, which
        // the page's crates do not have.
        "clippy-wasm" => out.run(web(cargo(
            tb,
            &[
                "clippy",
                "--release",
                "-p",
                "lab-web",
                "-p",
                "lab-web-worker",
                "-p",
                "lab-web-rig",
                "-p",
                "lab-wasm-bench",
                "--target",
                "wasm32-unknown-unknown",
                "--all-targets",
                "--locked",
                "--",
                "-D",
                "warnings",
            ],
        ))),
        "core-deps" => core_deps(tb, out),
        "layers" => layers(out),
        "doc" => doc(tb, out),
        "doc-wasm" => doc_wasm(tb, out),
        "firmware" => crate::firmware::lint_and_build(tb, out).map(|_| ()),
        // clippy's lints in the test build itself (the native `clippy` step compiled every dependency
        // once more in check mode: 81 s of CPU, BENCHMARKS.md). `cargo test` builds every target
        // `cargo clippy --all-targets` lints but benches, and the workspace has none (`--all-targets`
        // here made nextest compile the cdylib crates once more).
        "build" => {
            out.line("    clippy -D warnings through RUSTC_WORKSPACE_WRAPPER=clippy-driver in the test build:");
            out.run(native(cargo(tb, &["test", "--workspace", "--no-run", "--locked"])))
        }
        "test" => {
            if has_nextest(tb) {
                // Every test of every binary in one queue over both cores (`cargo test` runs the
                // binaries one after another, so one long test held a core idle), but lab-native's
                // real-time rig tests (step `test-rig`); doc tests apart.
                out.run(native(cargo(
                    tb,
                    &["nextest", "run", "--workspace", "--locked", "--no-fail-fast", "-E", &format!("not {RIG_TESTS}")],
                )))?;
                out.run(native(cargo(tb, &["test", "--workspace", "--doc", "--locked"])))
            } else {
                out.line("    (no cargo-nextest here: cargo test, one test binary after another, the rig's too)");
                out.run(native(cargo(tb, &["test", "--workspace", "--locked"])))
            }
        }
        // lab-native's real-time rig tests alone, one at a time (`.config/nextest.toml`), as `cargo
        // test` runs them: beside the learning tests they missed their 20 ms deadlines.
        "test-rig" => {
            if has_nextest(tb) {
                out.run(native(cargo(
                    tb,
                    &["nextest", "run", "--workspace", "--locked", "--no-fail-fast", "-E", RIG_TESTS],
                )))
            } else {
                out.line("    (no cargo-nextest here: the `test` step ran them with the rest)");
                Ok(())
            }
        }
        // lab-core's features here are the ones lab-web-view asks for (`libm`, not `default`, which
        // names the same code but is a different feature set to cargo): web/view's tests reuse the
        // wasm32 lab-core built for core's, and that build, without `std`, is the proof that lab-core
        // builds as `no_std` (a build of `-p lab-core` alone resolved the proc macros' features
        // differently and compiled serde and lab-core a third time, issue 16 item 7). Bare metal
        // (thumbv6m, the RP2040) is the `firmware` step's proof: the bridge firmware depends on
        // lab-core with the same `default-features = false, features = ["libm"]`.
        "wasm-test" => {
            out.line("    clippy -D warnings through RUSTC_WORKSPACE_WRAPPER=clippy-driver in the wasm test builds (lab-core without std and its tests, lab-testkit, lab-web-view and its tests, for wasm32):");
            let mut core = tb.command("wasm-pack");
            core.args(["test", "--node", "core", "--no-default-features", "--features", "libm"]);
            out.run(wasm_test(core))?;
            let mut view = tb.command("wasm-pack");
            view.args(["test", "--node", "web/view"]);
            out.run(wasm_test(view))
        }
        "web-build" => {
            let mut c = tb.command("trunk");
            c.args(["build", "--release", "--locked"]);
            out.run(web(c))
        }
        "e2e" | "e2e-rig" => {
            let root = tools::workspace_root();
            // One browser at a time: the rig's at normal priority beside the background builds only,
            // then the page's (niced) ([`BROWSER_LANE`]; BENCHMARKS.md, "The test suite on a fresh clone").
            let (group, dir) = if name == "e2e" { ("page,layout", "target/e2e") } else { ("rig", "target/e2e-rig") };
            let mut c = tb.command("node");
            c.arg(root.join("tests/e2e/run.mjs"))
                .arg("--dist")
                .arg(root.join("dist"))
                .arg("--out")
                .arg(root.join(dir))
                .arg("--lab-native")
                .arg(root.join("target/debug/lab-native"))
                .arg("--group")
                .arg(group)
                .env("CHROMIUM", tools::chromium_path());
            out.run(c)?;
            out.line(format!("    screenshots: {}", root.join(dir).display()));
            Ok(())
        }
        other => Err(format!("no such step {other}")),
    }
}

fn core_deps(tb: &Toolbox, log: &Out) -> Result<(), String> {
    for target in ["wasm32-unknown-unknown", "all"] {
        let out = tb
            .command("cargo")
            .args(["tree", "-p", "lab-core", "-e", "normal", "--prefix", "none", "--format", "{p}", "--locked"])
            .args(["--target", target])
            .current_dir(tools::workspace_root())
            .output()
            .map_err(|e| format!("cannot run cargo tree: {e}"))?;
        if !out.status.success() {
            return Err(format!("cargo tree failed: {}", String::from_utf8_lossy(&out.stderr)));
        }
        let tree = String::from_utf8_lossy(&out.stdout);
        let bad = forbidden_crates(&tree);
        if !bad.is_empty() {
            return Err(format!(
                "lab-core must stay platform-free, but its normal dependencies (target {target}) include: {}",
                bad.join(", ")
            ));
        }
        let n = tree.lines().filter(|l| !l.trim().is_empty()).count();
        log.line(format!("    ok: {n} crates in lab-core's tree for target {target}, none platform-specific"));
    }
    Ok(())
}

/// ARCHITECTURE.md's layer table against every `crate::` path in `core/src/` ([`crate::layers`]).
fn layers(out: &Out) -> Result<(), String> {
    crate::layers::planted_violation_is_caught()?;
    out.line("    ok: the checker fails a planted upward import (a `low` floor importing `high`)");
    let root = tools::workspace_root();
    let md = std::fs::read_to_string(root.join("ARCHITECTURE.md")).map_err(|e| format!("ARCHITECTURE.md: {e}"))?;
    let (table, summary) = crate::layers::check_tree(&md, &root.join("core/src"))?;
    for line in table.describe() {
        out.line(format!("    {line}"));
    }
    out.line(format!(
        "    ok: {} files, {} imports across modules, none up a floor ({} floors)",
        summary.files,
        summary.cross,
        table.floors.len()
    ));
    Ok(())
}

/// The flags the `doc` step documents with: every rustdoc warning (broken or private intra-doc links,
/// redundant link targets, bad code-block attributes…) is an error. They replace any `RUSTDOCFLAGS`
/// of the environment (and `CARGO_ENCODED_RUSTDOCFLAGS`, which would take precedence).
const RUSTDOCFLAGS: &str = "-D warnings";

/// `cargo doc --no-deps --workspace` with [`RUSTDOCFLAGS`], after proving on a one-line crate that
/// the same command and flags fail on a broken intra-doc link ([`doc_wasm`] documents the wasm32
/// crates, whose page modules exist only there).
///
/// Not covered: `firmware/qube-bridge` and `core/fuzz` are their own workspaces, not members of this
/// one (a bare-metal binary linted by the `firmware` step; a nightly libFuzzer target).
fn doc(tb: &Toolbox, out: &Out) -> Result<(), String> {
    let root = tools::workspace_root();
    planted_broken_link_fails(tb.command("cargo"), &root.join("target/xtask-doc-probe"))?;
    out.line(format!("    ok: a planted broken intra-doc link fails `cargo doc` with RUSTDOCFLAGS=\"{RUSTDOCFLAGS}\""));
    out.line(format!("    RUSTDOCFLAGS=\"{RUSTDOCFLAGS}\""));
    let mut host = cargo(tb, &["doc", "--no-deps", "--workspace", "--locked"]);
    host.env("RUSTDOCFLAGS", RUSTDOCFLAGS).env_remove("CARGO_ENCODED_RUSTDOCFLAGS");
    out.run(host)
}

/// The wasm32 crates documented for `wasm32-unknown-unknown` with [`RUSTDOCFLAGS`], in the web lane.
fn doc_wasm(tb: &Toolbox, out: &Out) -> Result<(), String> {
    out.line(format!("    RUSTDOCFLAGS=\"{RUSTDOCFLAGS}\""));
    let mut wasm = web(cargo(
        tb,
        &[
            "doc",
            // The release profile, as `clippy-wasm` before it: its check-mode dependencies serve.
            "--release",
            "--no-deps",
            "-p",
            "lab-core",
            "-p",
            "lab-web",
            "-p",
            "lab-web-worker",
            "-p",
            "lab-web-view",
            "-p",
            "lab-web-rig",
            "-p",
            "lab-wasm-bench",
            "--target",
            "wasm32-unknown-unknown",
            "--locked",
        ],
    ));
    wasm.env("RUSTDOCFLAGS", RUSTDOCFLAGS).env_remove("CARGO_ENCODED_RUSTDOCFLAGS");
    out.run(wasm)
}

/// Write a one-function crate whose doc links to the missing `NoSuchThing` into `probe` and document
/// it with `cargo` (a cargo command without arguments) and [`RUSTDOCFLAGS`]: it must fail, on that link.
fn planted_broken_link_fails(mut cargo: Command, probe: &std::path::Path) -> Result<(), String> {
    std::fs::create_dir_all(probe.join("src")).map_err(|e| format!("{}: {e}", probe.display()))?;
    let write = |rel: &str, text: &str| {
        std::fs::write(probe.join(rel), text).map_err(|e| format!("{}: {e}", probe.join(rel).display()))
    };
    write(
        "Cargo.toml",
        "[package]\nname = \"doc-probe\"\nversion = \"0.0.0\"\nedition = \"2021\"\npublish = false\n\n[workspace]\n",
    )?;
    write("src/lib.rs", "//! The `doc` step's planted violation.\n\n/// Points at [`NoSuchThing`], which does not exist.\npub fn probe() {}\n")?;
    let out = cargo
        .args(["doc", "--no-deps", "--offline", "--quiet"])
        .current_dir(probe)
        .env("RUSTDOCFLAGS", RUSTDOCFLAGS)
        .env_remove("CARGO_ENCODED_RUSTDOCFLAGS")
        .env("CARGO_TARGET_DIR", probe.join("target"))
        .output()
        .map_err(|e| format!("cannot run cargo doc on the probe: {e}"))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.success() || !stderr.contains("unresolved link to `NoSuchThing`") {
        return Err(format!(
            "RUSTDOCFLAGS=\"{RUSTDOCFLAGS}\" did not fail the planted broken link in {} ({}):\n{stderr}",
            probe.display(),
            out.status
        ));
    }
    Ok(())
}

/// Forbidden crate names found in `cargo tree --prefix none --format {p}` output.
pub fn forbidden_crates(tree: &str) -> Vec<String> {
    let mut bad: Vec<String> = tree
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|name| FORBIDDEN_IN_CORE.contains(name))
        .map(str::to_string)
        .collect();
    bad.sort();
    bad.dedup();
    bad
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leak_check_flags_platform_crates_and_passes_clean_trees() {
        let clean = "lab-core v0.1.0 (/w/core)\nlibm v0.2.16\nserde v1.0.228\nserde_json v1.0.145\n";
        assert!(forbidden_crates(clean).is_empty());
        let dirty =
            "lab-core v0.1.0 (/w/core)\nwgpu v30.0.2\nweb-sys v0.3.80\nwasm-bindgen v0.2.130\nwgpu v30.0.2 (*)\n";
        assert_eq!(forbidden_crates(dirty), vec!["wasm-bindgen", "web-sys", "wgpu"]);
        // A crate whose name merely contains a forbidden one is fine.
        assert!(forbidden_crates("wasm-bindgen-shared-utils v1.0\nserialport-helpers v1\n").is_empty());
    }

    #[test]
    fn beside_the_tests_in_real_time_only_background_steps_run() {
        // The Rig tab's browser tests and lab-native's rig tests run in real time: every step that can
        // run beside them must be SCHED_IDLE background work. `after` lists are written out by hand,
        // so a new step at another priority, or without the wait, would fail here.
        let trivial = ["fmt", "core-deps", "layers"]; // done before `build` starts, in the same lane
        for rt in ["test-rig", "e2e-rig"] {
            let step = STEPS.iter().find(|s| s.name == rt).unwrap();
            for other in STEPS.iter().filter(|s| s.name != rt && !trivial.contains(&s.name)) {
                let before = step.after.contains(&other.name);
                let after = other.after.contains(&rt);
                let in_order_in_its_lane = other.lane == step.lane; // a lane runs one step at a time
                assert!(
                    before || after || in_order_in_its_lane || other.priority == BACKGROUND,
                    "`{}` ({:?}) could run beside `{rt}`",
                    other.name,
                    other.priority
                );
            }
        }
        // The browser lane runs the Rig tab's tests before the page's (a second browser beside them
        // lost the rig's commands, run 11).
        let order: Vec<&str> = STEPS.iter().filter(|s| s.lane == BROWSER_LANE).map(|s| s.name).collect();
        assert_eq!(order, ["e2e-rig", "e2e"]);
    }

    #[test]
    fn the_doc_flags_fail_a_planted_broken_link() {
        let probe = tools::workspace_root().join("target/xtask-doc-probe-test");
        planted_broken_link_fails(Command::new(env!("CARGO")), &probe).unwrap();
    }

    #[test]
    fn the_actual_core_tree_is_clean() {
        let out = Command::new(env!("CARGO"))
            .args(["tree", "-p", "lab-core", "-e", "normal", "--prefix", "none", "--format", "{p}", "--target", "all"])
            .current_dir(tools::workspace_root())
            .output()
            .expect("cargo tree runs");
        assert!(out.status.success());
        let tree = String::from_utf8_lossy(&out.stdout);
        assert!(tree.contains("lab-core"), "{tree}");
        assert_eq!(forbidden_crates(&tree), Vec::<String>::new());
    }
}
