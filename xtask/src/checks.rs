//! `cargo xtask test`: every check of the project, in the order CI runs them.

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
}

const STEPS: &[Step] = &[
    Step { name: "fmt", what: "cargo fmt --check", needs: &[] },
    Step { name: "clippy", what: "clippy -D warnings, native, all targets", needs: &[] },
    Step { name: "clippy-wasm", what: "clippy -D warnings for wasm32 (lab-core, lab-web, lab-web-view, lab-web-rig)", needs: &[Need::WasmTarget] },
    Step {
        name: "core-deps",
        what: "lab-core's dependency tree has no web-sys/js-sys/wasm-bindgen/wgpu/serialport",
        needs: &[],
    },
    Step {
        name: "layers",
        what: "lab-core's imports only point down ARCHITECTURE.md's layer table (a planted upward import must fail first)",
        needs: &[],
    },
    Step {
        name: "doc",
        what: "cargo doc --no-deps -D warnings: the workspace, and lab-core/lab-web/worker/view/rig-worker for wasm32 (a planted broken link must fail first)",
        needs: &[Need::WasmTarget],
    },
    Step {
        name: "no-std",
        what: "lab-core builds without std for wasm32 (for bare metal, thumbv6m, the `firmware` step builds it)",
        needs: &[Need::WasmTarget],
    },
    Step {
        name: "firmware",
        what: "the QUBE bridge firmware builds for the RP2040 (UF2 written, size printed), fmt + clippy",
        needs: &[Need::FirmwareTarget],
    },
    Step { name: "test", what: "native tests (cargo test --workspace)", needs: &[] },
    Step {
        name: "wasm-test",
        what: "wasm-pack test --node core and web/view (the page's view geometry, without wgpu)",
        needs: &[Need::WasmTarget, Need::WasmBindgen, Need::WasmPack],
    },
    Step {
        name: "web-build",
        what: "trunk build --release",
        needs: &[Need::WasmTarget, Need::WasmBindgen, Need::Trunk],
    },
    Step {
        name: "e2e",
        what: "browser end-to-end tests (playwright-core + headless chromium)",
        needs: &[Need::Node, Need::Chromium, Need::Playwright],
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
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--only" => only = Some(parse_list(it.next())?),
            "--skip" => skip = parse_list(it.next())?,
            "--list" => {
                for s in STEPS {
                    println!("{:<12} {}", s.name, s.what);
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

    let mut timings = Vec::new();
    for step in &selected {
        println!("\n==> [{}] {}", step.name, step.what);
        let t = Instant::now();
        let r = run_step(&tb, step.name);
        let secs = t.elapsed().as_secs_f64();
        timings.push((step.name, secs, r.is_ok()));
        if let Err(e) = r {
            print_summary(&tb, &timings, t_all.elapsed().as_secs_f64());
            return Err(format!("step `{}` failed: {e}", step.name));
        }
    }
    print_summary(&tb, &timings, t_all.elapsed().as_secs_f64());
    Ok(())
}

fn print_summary(tb: &Toolbox, timings: &[(&str, f64, bool)], total: f64) {
    println!("\n==> summary");
    let installs: f64 = tb.installs.iter().map(|(_, s)| s).sum();
    if installs > 0.0 {
        println!("    {installs:>7.1} s  installing tools");
    }
    for (name, secs, ok) in timings {
        println!("    {secs:>7.1} s  {name:<12} {}", if *ok { "ok" } else { "FAILED" });
    }
    for m in &tb.missing_optional {
        println!("    skipped: {m}");
    }
    println!("    {total:>7.1} s  total");
}

fn check(mut cmd: Command) -> Result<(), String> {
    cmd.current_dir(tools::workspace_root());
    let shown = std::iter::once(cmd.get_program())
        .chain(cmd.get_args())
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ");
    println!("    $ {shown}");
    let status = cmd.status().map_err(|e| format!("cannot run {shown}: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("{shown} exited with {status}"))
    }
}

fn cargo(tb: &Toolbox, args: &[&str]) -> Command {
    let mut c = tb.command("cargo");
    c.args(args);
    c
}

fn run_step(tb: &Toolbox, name: &str) -> Result<(), String> {
    match name {
        "fmt" => check(cargo(tb, &["fmt", "--all", "--", "--check"])),
        "clippy" => check(cargo(tb, &["clippy", "--workspace", "--all-targets", "--locked", "--", "-D", "warnings"])),
        "clippy-wasm" => check(cargo(
            tb,
            &[
                "clippy",
                "-p",
                "lab-core",
                "-p",
                "lab-web",
                "-p",
                "lab-web-view",
                "-p",
                "lab-web-rig",
                "--target",
                "wasm32-unknown-unknown",
                "--all-targets",
                "--locked",
                "--",
                "-D",
                "warnings",
            ],
        )),
        "core-deps" => core_deps(tb),
        "layers" => layers(),
        "doc" => doc(tb),
        // Bare metal without std (thumbv6m, the RP2040) is the `firmware` step's proof: the bridge
        // firmware depends on lab-core with `default-features = false, features = ["libm"]`, the same
        // feature set as here, and builds it for thumbv6m-none-eabi (issue 16, item 7).
        "no-std" => check(cargo(
            tb,
            &[
                "build",
                "-p",
                "lab-core",
                "--lib",
                "--target",
                "wasm32-unknown-unknown",
                "--no-default-features",
                "--features",
                "libm",
                "--locked",
            ],
        )),
        "firmware" => {
            crate::firmware::build(tb)?;
            crate::firmware::lint(tb)
        }
        "test" => check(cargo(tb, &["test", "--workspace", "--locked"])),
        "wasm-test" => {
            for krate in ["core", "web/view"] {
                let mut c = tb.command("wasm-pack");
                c.args(["test", "--node", krate]);
                check(c)?;
            }
            Ok(())
        }
        "web-build" => {
            let mut c = tb.command("trunk");
            c.args(["build", "--release", "--locked"]);
            check(c)
        }
        "e2e" => {
            let root = tools::workspace_root();
            let mut c = tb.command("node");
            c.arg(root.join("tests/e2e/run.mjs"))
                .arg("--dist")
                .arg(root.join("dist"))
                .arg("--out")
                .arg(root.join("target/e2e"))
                .arg("--lab-native")
                .arg(root.join("target/debug/lab-native"))
                .env("CHROMIUM", tools::chromium_path());
            check(c)?;
            println!("    screenshots: {}", root.join("target/e2e").display());
            Ok(())
        }
        other => Err(format!("no such step {other}")),
    }
}

fn core_deps(tb: &Toolbox) -> Result<(), String> {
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
        println!("    ok: {n} crates in lab-core's tree for target {target}, none platform-specific");
    }
    Ok(())
}

/// ARCHITECTURE.md's layer table against every `crate::` path in `core/src/` ([`crate::layers`]).
fn layers() -> Result<(), String> {
    crate::layers::planted_violation_is_caught()?;
    println!("    ok: the checker fails a planted upward import (a `low` floor importing `high`)");
    let root = tools::workspace_root();
    let md = std::fs::read_to_string(root.join("ARCHITECTURE.md")).map_err(|e| format!("ARCHITECTURE.md: {e}"))?;
    let (table, summary) = crate::layers::check_tree(&md, &root.join("core/src"))?;
    for line in table.describe() {
        println!("    {line}");
    }
    println!(
        "    ok: {} files, {} imports across modules, none up a floor ({} floors)",
        summary.files,
        summary.cross,
        table.floors.len()
    );
    Ok(())
}

/// The flags the `doc` step documents with: every rustdoc warning (broken or private intra-doc links,
/// redundant link targets, bad code-block attributes…) is an error. They replace any `RUSTDOCFLAGS`
/// of the environment (and `CARGO_ENCODED_RUSTDOCFLAGS`, which would take precedence).
const RUSTDOCFLAGS: &str = "-D warnings";

/// `cargo doc --no-deps --workspace` with [`RUSTDOCFLAGS`], then the wasm32 crates again for
/// `wasm32-unknown-unknown` (lab-web's page modules exist only there), after proving on a one-line
/// crate that the same command and flags fail on a broken intra-doc link.
///
/// Not covered: `firmware/qube-bridge` and `core/fuzz` are their own workspaces, not members of this
/// one (a bare-metal binary linted by the `firmware` step; a nightly libFuzzer target).
fn doc(tb: &Toolbox) -> Result<(), String> {
    let root = tools::workspace_root();
    planted_broken_link_fails(tb.command("cargo"), &root.join("target/xtask-doc-probe"))?;
    println!("    ok: a planted broken intra-doc link fails `cargo doc` with RUSTDOCFLAGS=\"{RUSTDOCFLAGS}\"");
    println!("    RUSTDOCFLAGS=\"{RUSTDOCFLAGS}\"");
    let mut host = cargo(tb, &["doc", "--no-deps", "--workspace", "--locked"]);
    host.env("RUSTDOCFLAGS", RUSTDOCFLAGS).env_remove("CARGO_ENCODED_RUSTDOCFLAGS");
    check(host)?;
    let mut wasm = cargo(
        tb,
        &[
            "doc",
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
            "--target",
            "wasm32-unknown-unknown",
            "--locked",
        ],
    );
    wasm.env("RUSTDOCFLAGS", RUSTDOCFLAGS).env_remove("CARGO_ENCODED_RUSTDOCFLAGS");
    check(wasm)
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
