//! `cargo xtask bench`: every benchmark of the project in one go, side by side with the JAX anchor
//! (`../shared/bench/delan_jax.py`) in the same run. Prints each figure as it is measured and writes
//! them all to `target/bench/summary.json`. Benchmarks are never tests: nothing here passes or fails
//! on a timing.

use crate::tools::{self, Need, Toolbox};
use std::process::Command;

fn run_json(_tb: &Toolbox, what: &str, mut cmd: Command) -> Option<String> {
    cmd.current_dir(tools::workspace_root());
    println!("\n==> {what}");
    let shown: Vec<String> =
        std::iter::once(cmd.get_program()).chain(cmd.get_args()).map(|a| a.to_string_lossy().into_owned()).collect();
    println!("    $ {}", shown.join(" "));
    match cmd.output() {
        Ok(out) if out.status.success() => {
            let text = String::from_utf8_lossy(&out.stdout);
            // The JSON object is the last line that starts with '{' (tools may print a table first).
            let json = text.lines().rev().find(|l| l.trim_start().starts_with('{')).map(str::to_string);
            match &json {
                Some(j) => println!("    {j}"),
                None => println!("    (no JSON printed)\n{text}"),
            }
            json
        }
        Ok(out) => {
            println!(
                "    failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")
            );
            None
        }
        Err(e) => {
            println!("    could not run: {e}");
            None
        }
    }
}

fn cmd(tb: &Toolbox, program: &str, args: &[&str]) -> Command {
    let mut c = tb.command(program);
    c.args(args);
    c
}

/// Run the benchmarks.
pub fn run(args: &[String]) -> Result<(), String> {
    let quick = args.iter().any(|a| a == "--quick");
    let root = tools::workspace_root();
    let mut tb = Toolbox::new()?;
    tb.ensure(&[
        Need::WasmTarget,
        Need::WasmBindgen,
        Need::WasmPack,
        Need::Trunk,
        Need::Node,
        Need::Chromium,
        Need::Playwright,
    ])?;
    let status = tb
        .command("cargo")
        .args(["build", "--release", "--locked", "-p", "lab-native"])
        .current_dir(&root)
        .status()
        .map_err(|e| e.to_string())?;
    if !status.success() {
        return Err("building lab-native failed".into());
    }
    let native = root.join("target/release/lab-native");
    let native = native.to_string_lossy().into_owned();
    let mut results: Vec<(&str, Option<String>)> = Vec::new();

    // The JAX anchor first and last, so a change of machine load shows. Pinned: the anchor's figures
    // in BENCHMARKS.md were measured with this version.
    const JAX_PIN: &str = "jax[cpu]==0.10.2";
    let anchor = root.join("../shared/bench/delan_jax.py");
    let jax = |tb: &Toolbox| -> Option<String> {
        if !anchor.exists() {
            println!("\n==> JAX anchor: {} not found, skipped", anchor.display());
            return None;
        }
        let has_jax = tb.command("python3").args(["-c", "import jax"]).status().is_ok_and(|s| s.success());
        if !has_jax {
            println!("\n==> installing {JAX_PIN} from PyPI for the anchor");
            let _ = tb.command("python3").args(["-m", "pip", "install", "--quiet", JAX_PIN]).status();
        }
        run_json(
            tb,
            "JAX anchor (training step + single-state evaluation)",
            cmd(tb, "python3", &[&anchor.to_string_lossy()]),
        )
    };
    results.push(("jax_before", jax(&tb)));
    results.push((
        "delan_native",
        run_json(&tb, "DeLaN native (lab-native bench)", cmd(&tb, &native, &["bench", "--json"])),
    ));
    // The learning loop with the page's defaults over seeds of data and initialisation: the gate's
    // acceptance, steps and wall time to an accepted model, 30 swing-ups per seed.
    let (seeds, trials) = if quick { ("0..2", "5") } else { ("0..10", "30") };
    for (key, system, plant) in [
        ("learn_furuta_ideal", "furuta", "ideal"),
        ("learn_furuta_realistic", "furuta", "realistic"),
        ("learn_cartpole_ideal", "cartpole", "ideal"),
        ("learn_cartpole_realistic", "cartpole", "realistic"),
    ] {
        results.push((
            key,
            run_json(
                &tb,
                &format!("learning loop, {system} / {plant} (seeds {seeds}, {trials} swing-ups each)"),
                cmd(
                    &tb,
                    &native,
                    &["learn", "--system", system, "--plant", plant, "--seeds", seeds, "--trials", trials, "--json"],
                ),
            ),
        ));
    }
    results.push((
        "simulator_native",
        run_json(
            &tb,
            "simulator native",
            cmd(&tb, &native, &["bench-sim", "--json", "--seconds", if quick { "10" } else { "60" }]),
        ),
    ));

    let pkg = root.join("target/wasm-bench-pkg");
    let built = tb
        .command("wasm-pack")
        .args(["build", "--target", "nodejs", "--release", "--out-dir"])
        .arg(&pkg)
        .arg("tests/wasm-bench")
        .current_dir(&root)
        .status()
        .is_ok_and(|s| s.success());
    if built {
        let env_pkg = pkg.join("lab_wasm_bench.js");
        let mut c = cmd(&tb, "node", &["tests/wasm-bench/delan.mjs"]);
        c.env("LAB_WASM_BENCH_PKG", &env_pkg);
        results.push(("delan_wasm", run_json(&tb, "DeLaN wasm (node, SIMD128, 1 thread)", c)));
        let mut c = cmd(&tb, "node", &["tests/wasm-bench/run.mjs", if quick { "10" } else { "60" }, "3"]);
        c.env("LAB_WASM_BENCH_PKG", &env_pkg);
        results.push(("simulator_wasm", run_json(&tb, "simulator wasm (node)", c)));
    } else {
        println!("    building the wasm bench harness failed; wasm figures skipped");
    }

    let web_built = tb
        .command("trunk")
        .args(["build", "--release", "--locked"])
        .current_dir(&root)
        .status()
        .is_ok_and(|s| s.success());
    if web_built {
        let mut c = cmd(&tb, "node", &["tests/e2e/bench.mjs", "--json"]);
        c.env("CHROMIUM", tools::chromium_path());
        results.push(("browser", run_json(&tb, "browser (headless chromium, software WebGL2)", c)));
    }
    let seconds = if quick { "10" } else { "60" };
    results.push((
        "rig_loop",
        run_json(
            &tb,
            "rig loop against the emulator over a pty",
            cmd(&tb, &native, &["bench-rig", "--duration", seconds, "--json"]),
        ),
    ));
    results.push(("jax_after", jax(&tb)));

    let mut summary = String::from("{\n");
    for (i, (name, json)) in results.iter().enumerate() {
        summary.push_str(&format!(
            "  \"{name}\": {}{}\n",
            json.as_deref().unwrap_or("null"),
            if i + 1 < results.len() { "," } else { "" }
        ));
    }
    summary.push_str("}\n");
    let out_dir = root.join("target/bench");
    std::fs::create_dir_all(&out_dir).map_err(|e| e.to_string())?;
    let out = out_dir.join("summary.json");
    std::fs::write(&out, &summary).map_err(|e| format!("{}: {e}", out.display()))?;
    println!("\n==> all figures: {}", out.display());
    Ok(())
}
