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

/// The number after `"key":` in a flat JSON object printed by one of the benchmarks (none of them nests
/// the keys read here).
fn number(json: Option<&str>, key: &str) -> Option<f64> {
    let json = json?;
    let at = json.find(&format!("\"{key}\":"))? + key.len() + 3;
    let rest = json[at..].trim_start();
    let end =
        rest.find(|c: char| !(c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E'))).unwrap_or(rest.len());
    rest[..end].parse().ok()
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
    // `max_isa`: XLA's instruction-set cap (`AVX2`: what an AVX2-only machine runs; XLA uses 256-bit
    // vectors on AVX-512 machines too, BENCHMARKS.md, eighth stop).
    let jax = |tb: &Toolbox, max_isa: Option<&str>| -> Option<String> {
        if !anchor.exists() {
            println!("\n==> JAX anchor: {} not found, skipped", anchor.display());
            return None;
        }
        let has_jax = tb.command("python3").args(["-c", "import jax"]).status().is_ok_and(|s| s.success());
        if !has_jax {
            println!("\n==> installing {JAX_PIN} from PyPI for the anchor");
            let _ = tb.command("python3").args(["-m", "pip", "install", "--quiet", JAX_PIN]).status();
        }
        let mut c = cmd(tb, "python3", &[&anchor.to_string_lossy()]);
        let what = match max_isa {
            Some(isa) => {
                c.env("XLA_FLAGS", format!("--xla_cpu_max_isa={isa}"));
                format!("JAX anchor with XLA capped at {isa}")
            }
            None => "JAX anchor (training step + single-state evaluation)".to_string(),
        };
        run_json(tb, &what, c)
    };
    results.push(("jax_before", jax(&tb, None)));
    results.push((
        "delan_native",
        run_json(&tb, "DeLaN native (lab-native bench)", cmd(&tb, &native, &["bench", "--json"])),
    ));
    // The AVX2-only machine kind by proxy (on an AVX-512 machine; elsewhere the same as the above): the
    // AVX2 kernels against JAX capped at AVX2.
    if cfg!(target_arch = "x86_64") {
        results.push(("jax_avx2", jax(&tb, Some("AVX2"))));
        results.push((
            "delan_native_avx2",
            run_json(&tb, "DeLaN native, AVX2 kernels", cmd(&tb, &native, &["bench", "--json", "--isa", "avx2"])),
        ));
    }
    results.push((
        "delan_native_recording",
        run_json(
            &tb,
            "DeLaN native, batches from a 120 s recording's 60 000 samples",
            cmd(&tb, &native, &["bench", "--json", "--samples", "60000"]),
        ),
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
    results.push(("jax_after", jax(&tb, None)));

    // Issue 11's throughput goals, from this run's figures (JAX: the mean of its two runs).
    let get =
        |name: &str, key: &str| number(results.iter().find(|(n, _)| *n == name).and_then(|(_, j)| j.as_deref()), key);
    let sps = "train_samples_per_s";
    let jax_sps = match (get("jax_before", sps), get("jax_after", sps)) {
        (Some(a), Some(b)) => Some((a + b) / 2.0),
        (a, b) => a.or(b),
    };
    let ratio = |x: Option<f64>, y: Option<f64>| x.zip(y).map(|(x, y)| x / y);
    let goals = [
        ("native_two_threads_x_jax", ratio(get("delan_native", sps), jax_sps), 10.0, "≥ 10× JAX on two threads"),
        (
            "avx2_x_jax_avx2",
            ratio(get("delan_native_avx2", sps), get("jax_avx2", sps)),
            10.0,
            "the AVX2 kernels ≥ 10× JAX capped at AVX2 (the AVX2-only kind by proxy)",
        ),
        ("wasm_x_jax", ratio(get("delan_wasm", sps), jax_sps), 1.5, "≥ 1.5× JAX per wasm worker"),
    ];
    println!("\n==> throughput against the goals (this run; benchmarks, not tests)");
    let mut ratios = String::from("{");
    for (i, (key, value, goal, what)) in goals.iter().enumerate() {
        match value {
            Some(v) => {
                println!("    {v:6.2}×  {what}: {}", if v >= goal { "met in this run" } else { "not met in this run" })
            }
            None => println!("       –    {what}: not measured"),
        }
        let v = value.map_or("null".to_string(), |v| format!("{v:.3}"));
        ratios.push_str(&format!("{}\"{key}\": {v}", if i > 0 { ", " } else { "" }));
    }
    if let Some(us) = get("delan_native", "eval_us_per_state") {
        println!(
            "    {us:6.3} µs per single-state evaluation (goal ≤ 1 µs): {}",
            if us <= 1.0 { "met in this run" } else { "not met in this run" }
        );
    }
    ratios.push('}');
    results.push(("ratios", Some(ratios)));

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

#[cfg(test)]
mod tests {
    use super::number;

    #[test]
    fn number_reads_a_flat_json_field_as_each_benchmark_prints_it() {
        // `lab-native bench --json` (serde_json, no spaces) and the JAX anchor (Python's json.dumps).
        let native =
            r#"{"train_samples_per_s":4212345.0,"train_samples_per_s_1thread":2300000.0,"eval_us_per_state":0.34}"#;
        let jax = r#"{"jax": "0.10.2", "train_samples_per_s": 401234, "eval_us_per_state": 25.7}"#;
        assert_eq!(number(Some(native), "train_samples_per_s"), Some(4_212_345.0));
        assert_eq!(number(Some(native), "train_samples_per_s_1thread"), Some(2_300_000.0));
        assert_eq!(number(Some(jax), "train_samples_per_s"), Some(401_234.0));
        assert_eq!(number(Some(jax), "eval_us_per_state"), Some(25.7));
        assert_eq!(number(Some(r#"{"fma_peak_gflops":null}"#), "fma_peak_gflops"), None);
        assert_eq!(number(Some(native), "missing"), None);
        assert_eq!(number(None, "train_samples_per_s"), None);
    }
}
