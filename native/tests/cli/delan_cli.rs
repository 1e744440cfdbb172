//! End-to-end tests of the DeLaN subcommands: `train`, `eval` (nMSE and decomposition errors as
//! JSON), `bench --json`, and errors that name the file and field.

use lab_core::dataset::Dataset;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lab-native"))
}

fn dir(name: &str) -> PathBuf {
    let d = crate::scratch_root().join(format!("delan-{name}"));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("runs");
    assert!(
        out.status.success(),
        "{:?} failed:\n{}\n{}",
        cmd,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A short simulated swing-up (ideal plant: exact accelerations) with the true decomposition columns.
fn data_with_truth(d: &Path) -> PathBuf {
    let path = d.join("data.csv");
    run(bin().args(["simulate", "--controller", "swingup", "--duration", "4", "--out"]).arg(&path));
    let data = Dataset::<2>::from_csv(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for c in ["true_inertial0", "true_coriolis1", "true_gravity1", "true_friction0", "true_kinetic", "true_potential"] {
        assert!(data.extra(c).is_some(), "simulate writes {c}");
    }
    path
}

#[test]
fn delan_cli_train_then_eval_reports_nmse_and_decomposition_as_json() {
    let d = dir("train");
    let data = data_with_truth(&d);
    let model = d.join("model.json");
    let cp = d.join("checkpoint.json");
    run(bin()
        .args(["train", "--steps", "40", "--seed", "3", "--quiet", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&model)
        .arg("--checkpoint")
        .arg(&cp));
    let text = std::fs::read_to_string(&model).unwrap();
    let m = lab_core::delan::file::load_model::<2>(&text).unwrap();
    // `# system=furuta` in the data sets the clamp to the plant's upright energy.
    let e_star = lab_core::systems::furuta::FurutaParams::default().upright_energy_j();
    assert!((m.energy_clamp().energy_j - e_star).abs() < 1e-12);
    // Resume from the checkpoint for a few more steps.
    run(bin()
        .args(["train", "--steps", "5", "--quiet", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&model)
        .arg("--resume")
        .arg(&cp));

    for which in [model.to_str().unwrap(), "analytic"] {
        let out = run(bin().args(["eval", "--json", "--model", which, "--data"]).arg(&data));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let inv = v["nmse"]["inverse"].as_array().unwrap();
        let fwd = v["nmse"]["forward"].as_array().unwrap();
        assert_eq!((inv.len(), fwd.len()), (2, 2), "{v}");
        assert!(inv.iter().chain(fwd).all(|x| x.as_f64().unwrap().is_finite()), "{v}");
        for c in ["inertial", "coriolis", "gravity", "friction"] {
            assert_eq!(v["decomposition"][c]["nmse"].as_array().unwrap().len(), 2, "{c}: {v}");
        }
        assert!(v["decomposition"]["kinetic"]["nmse"].as_f64().is_some());
        if which == "analytic" {
            // The analytic model is the plant: its errors against the plant's own columns vanish.
            assert!(inv[0].as_f64().unwrap() < 1e-20, "{v}");
            assert!(v["decomposition"]["gravity"]["mse"][1].as_f64().unwrap() < 1e-24, "{v}");
        }
    }
}

#[test]
fn delan_cli_bench_prints_the_figures_as_json() {
    let out = run(bin().args(["bench", "--json", "--steps", "3", "--evals", "200"]));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["train_samples_per_s"].as_f64().unwrap() > 0.0, "{v}");
    assert!(v["eval_us_per_state"].as_f64().unwrap() > 0.0, "{v}");
    assert!(v["train_step_us_p5"].as_f64().unwrap() > 0.0 && v["product_flop_per_sample"] == 81408.0, "{v}");
    assert!(v["batch"] == 512 && v["samples"] == 4096, "{v}");
    // Batches from a larger data set; and from one smaller than a batch, whose rate counts the samples
    // a step really trains on (the bench had counted 512 a step whatever the data).
    let out = run(bin().args(["bench", "--json", "--steps", "3", "--evals", "200", "--samples", "60000"]));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["batch"] == 512 && v["samples"] == 60000 && v["train_samples_per_s"].as_f64().unwrap() > 0.0, "{v}");
    let out = run(bin().args(["bench", "--json", "--steps", "3", "--evals", "200", "--samples", "100"]));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // All 99 consecutive pairs of the 100 samples, two samples each.
    assert!(v["batch"] == 198 && v["samples"] == 100, "{v}");
    // Each product of a step alone, at a given number of rows.
    let out = run(bin().args(["bench", "--json", "--products", "12"]));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let products = v["products"].as_array().unwrap();
    assert_eq!(products.len(), 8, "{v}");
    assert!(products.iter().all(|p| p["gflops"].as_f64().unwrap() > 0.0), "{v}");
    // They are every product of a step: their FLOPs for 12 rows (4 samples' three streams) are the
    // roofline's numerator for 4 samples.
    let flops: f64 =
        products.iter().map(|p| 2.0 * ["m", "n", "k"].iter().map(|d| p[*d].as_f64().unwrap()).product::<f64>()).sum();
    assert_eq!(flops, 4.0 * 81408.0, "{v}");
    // And the activation forward pass of the same rows.
    assert!(v["activation_forward"]["ns_per_element"].as_f64().unwrap() > 0.0, "{v}");
}

#[test]
fn delan_cli_errors_name_the_file_and_field() {
    let d = dir("errors");
    let data = data_with_truth(&d);
    let cfg = d.join("config.json");
    std::fs::write(&cfg, "{\n  \"batch_size\": 512,\n  \"optimiser\": {}\n}\n").unwrap();
    let out = bin()
        .args(["train", "--quiet", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(d.join("m.json"))
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("config.json") && err.contains("optimiser") && err.contains("line 3"), "{err}");

    std::fs::write(&cfg, "{\"batch_size\": 7}").unwrap();
    let out = bin()
        .args(["train", "--quiet", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(d.join("m.json"))
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("config.json") && err.contains("batch_size"), "{err}");

    let bad_model = d.join("bad.json");
    std::fs::write(&bad_model, "{\"format\": \"delan-lab-model\", \"version\": 2, \"kind\": \"delan\", \"dof\": 2}")
        .unwrap();
    let out = bin().args(["eval", "--model"]).arg(&bad_model).arg("--data").arg(&data).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json") && err.contains("version"), "{err}");

    let bad_csv = d.join("bad.csv");
    std::fs::write(&bad_csv, "t,q0,q1,dq0,dq1,ddq0,ddq1,tau0,tau1\n0,0,0,0,0,0,0,0,0\n0.002,0,x,0,0,0,0,0,0\n")
        .unwrap();
    let out = bin().args(["eval", "--model", "analytic", "--data"]).arg(&bad_csv).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.csv") && err.contains("line 3") && err.contains("q1"), "{err}");
}

#[test]
fn delan_cli_swingup_refuses_a_model_the_gate_rejected_unless_asked() {
    let d = dir("gate");
    let data = data_with_truth(&d);
    let model = d.join("model.json");
    let out = run(bin().args(["train", "--steps", "30", "--seed", "4", "--data"]).arg(&data).arg("--out").arg(&model));
    // `train` records the verdict it printed.
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    let message = v["training"]["gate"]["message"].as_str().expect("train records the gate's verdict").to_string();
    assert!(String::from_utf8_lossy(&out.stderr).contains(&format!("quality gate: {message}")), "{message}");
    // The same file with a rejecting verdict (as the gate words one).
    v["training"]["gate"] = serde_json::json!({
        "verdict": "energy_scale_off",
        "message": "energy scale off by +4.0 %: train longer or record more",
        "energy_ratio": 1.04,
        "samples": 900
    });
    let rejected = d.join("rejected.json");
    std::fs::write(&rejected, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let swingup = |extra: &[&str]| {
        let mut c = bin();
        c.args(["swingup", "--trials", "1", "--time-limit", "1", "--hold", "0.5", "--model"])
            .arg(&rejected)
            .args(extra);
        c.output().unwrap()
    };
    let refused = swingup(&[]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "a rejected model ran: {err}");
    assert!(
        err.contains("rejected.json")
            && err.contains("quality gate rejected")
            && err.contains("energy scale off by +4.0 %")
            && err.contains("--allow-rejected-model"),
        "{err}"
    );
    let asked = swingup(&["--allow-rejected-model"]);
    let err = String::from_utf8_lossy(&asked.stderr);
    assert!(asked.status.success(), "{err}");
    assert!(err.contains("warning:") && err.contains("running it as asked"), "{err}");
    // Analysis measures any model.
    run(bin().args(["eval", "--json", "--model"]).arg(&rejected).arg("--data").arg(&data));
    let _ = std::fs::remove_dir_all(&d);
}
