//! `lab-native table1 --quick` end to end: one JSON object with Table I and the nMSE for every
//! system, plant and model, the analytic model balancing every trial on the ideal plant, the figure
//! files (CSV and PNG) and model files written with `--out-dir`, the model files giving the same
//! trials through `lab-native swingup`, and usage errors.
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const SYSTEMS: [&str; 2] = ["cartpole", "furuta"];
const PLANTS: [&str; 2] = ["ideal", "realistic"];
const MODELS: [&str; 3] = ["analytic", "sysid", "delan"];

fn lab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lab-native")).args(args).output().expect("run lab-native")
}

fn tmp(name: &str) -> PathBuf {
    let dir = crate::scratch_root().join("table1");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path).is_ok_and(|b| b.len() > 10_000 && b.starts_with(b"\x89PNG\r\n\x1a\n"))
}

fn csv_rows(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().filter(|l| !l.starts_with('#')).map(String::from).collect()
}

#[test]
fn quick_table1_reports_every_cell_and_writes_the_figures() {
    let dir = tmp("out");
    let o = lab(&["table1", "--quick", "--json", "--seed", "3", "--out-dir", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_slice(&o.stdout).expect("stdout is one JSON object");
    assert!(v.is_object());
    assert_eq!(v["seed"], 3);
    assert_eq!(v["trials"], 2);
    assert_eq!(v["quick"], true);
    for system in SYSTEMS {
        for plant in PLANTS {
            let cell = &v["cells"][system][plant];
            for model in MODELS {
                let rate =
                    v["table1"][system][plant][model].as_f64().unwrap_or_else(|| panic!("{system} {plant} {model}"));
                assert!((0.0..=1.0).contains(&rate));
                let m = &cell["models"][model];
                assert_eq!(m["success_rate"].as_f64(), Some(rate));
                assert_eq!(m["successes"].as_f64().unwrap() / 2.0, rate);
                for dir in ["forward", "inverse"] {
                    let e = v["nmse"][system][plant][model][dir].as_array().unwrap();
                    assert_eq!(e.len(), 2, "{system} {plant} {model} {dir}");
                    assert!(e.iter().all(|x| x.as_f64().is_some_and(|x| x.is_finite() && x >= 0.0)));
                }
                assert!(m["energy"]["orbit_error_mean"].is_number());
                let paper = &v["paper"]["table1"][system][plant][model];
                assert!(paper.is_number());
            }
            // The simulator's own model balances every trial on its ideal plant.
            if plant == "ideal" {
                assert_eq!(v["table1"][system][plant]["analytic"], 1.0, "{system}: {}", cell["models"]["analytic"]);
            }
            let s = &cell["sysid"];
            let rank = s["full_rank"].as_array().unwrap();
            assert_eq!(rank[1], 23);
            assert!(s["base_condition_number"].is_number());
            assert!(s["flags"].as_array().unwrap().iter().any(|f| f[0] == "standard_parameters_not_identifiable"));
            assert_eq!(s["options"]["parallel_filter_rad_s"], 50.0);
            assert_eq!(cell["delan"]["steps"], 300);
            assert_eq!(cell["delan"]["preprocessing"]["filter_torque"], true);
            let samples = if system == "cartpole" { 12_000 } else { 6_000 };
            assert_eq!(cell["exploration"]["samples"], samples);
            for stage in ["exploration", "sysid", "training", "trials"] {
                assert!(v["timings_s"]["cells"][system][plant][stage].is_number(), "{system} {plant} {stage}");
            }
        }
    }
    assert!(v["timings_s"]["total"].as_f64().unwrap() > 0.0);

    // The figures and tables.
    for name in ["table1.json", "table1.md", "fig4-nmse.csv"] {
        assert!(dir.join(name).is_file(), "{name}");
    }
    assert!(is_png(&dir.join("fig4-nmse.png")));
    let saved: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("table1.json")).unwrap()).unwrap();
    assert_eq!(saved["table1"], v["table1"]);
    // 4 cells × 3 models × 2 directions × 2 joints.
    assert_eq!(csv_rows(&dir.join("fig4-nmse.csv")).len(), 1 + 48);
    for system in SYSTEMS {
        for plant in PLANTS {
            let tag = format!("{system}-{plant}");
            for fig in ["fig3", "fig5"] {
                assert!(is_png(&dir.join(format!("{fig}-{tag}.png"))), "{fig}-{tag}.png");
            }
            let fig3 = csv_rows(&dir.join(format!("fig3-{tag}.csv")));
            let header: Vec<&str> = fig3[0].split(',').collect();
            for col in ["t", "true_motor0", "analytic_gravity1", "sysid_coriolis0", "delan_friction1", "delan_kinetic"]
            {
                assert!(header.contains(&col), "fig3-{tag}.csv lacks {col}");
            }
            let test_samples = v["cells"][system][plant]["test"]["samples"].as_u64().unwrap() as usize;
            assert_eq!(fig3.len(), 1 + test_samples);
            let fig5 = csv_rows(&dir.join(format!("fig5-{tag}.csv")));
            for model in MODELS {
                for kind in [format!("{model},orbit,0,"), format!("{model},orbit,1,"), format!("{model},e_star,")] {
                    assert!(fig5.iter().any(|r| r.starts_with(&kind)), "fig5-{tag}.csv lacks {kind}");
                }
            }
            for model in ["sysid", "delan"] {
                assert!(dir.join("models").join(format!("{tag}-{model}.json")).is_file());
            }
        }
    }

    // The model files replay the same trials through `swingup` (same plant, gains, seed).
    for (system, plant, model) in [("furuta", "realistic", "delan"), ("cartpole", "ideal", "sysid")] {
        let file = dir.join("models").join(format!("{system}-{plant}-{model}.json"));
        let o = lab(&[
            "swingup",
            "--system",
            system,
            "--plant",
            plant,
            "--model",
            file.to_str().unwrap(),
            "--trials",
            "2",
            "--seed",
            "3",
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let s: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(s["success_rate"], v["table1"][system][plant][model], "{system} {plant} {model}");
    }
}

#[test]
fn table1_prints_the_markdown_table_and_rejects_bad_arguments() {
    let o = lab(&["table1", "--quick", "--trials", "1", "--steps", "20"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("| Model | Cartpole Sim (ideal) | Cartpole Real (realistic) | Furuta Sim (ideal) | Furuta Real (realistic) |"), "{out}");
    for row in ["| Analytic Model |", "| System Identification |", "| DeLaN |", "nMSE"] {
        assert!(out.contains(row), "{row}: {out}");
    }
    for (args, needle) in [
        (vec!["table1", "--trials", "0"], "trials"),
        (vec!["table1", "--quick", "--delan-cutoff", "-3"], "derivative_cutoff"),
        (vec!["table1", "--quick", "--trials", "1", "--out-dir", "/tmp/x"], "--out-dir"),
    ] {
        let o = lab(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn table1_seeds_pools_each_cell_into_a_rate_with_its_wilson_interval() {
    let o =
        lab(&["table1", "--quick", "--seeds", "2", "--plant", "rig", "--system", "furuta", "--trials", "3", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(v["seeds"], 2);
    assert_eq!(v["balancer"], "lqr");
    let cell = &v["table"]["furuta"]["rig"];
    for model in ["analytic", "sysid_paper", "sysid", "delan"] {
        let m = &cell[model];
        let (s, n) = (m["successes"].as_u64().unwrap(), m["trials"].as_u64().unwrap());
        assert_eq!(n, 6, "{model}: 2 seeds × 3 trials");
        let per: Vec<&Value> = m["per_seed"].as_array().unwrap().iter().collect();
        assert_eq!(per.len(), 2);
        assert_eq!(per.iter().map(|p| p["successes"].as_u64().unwrap()).sum::<u64>(), s);
        let (rate, lo, hi) =
            (m["rate"].as_f64().unwrap(), m["ci_low"].as_f64().unwrap(), m["ci_high"].as_f64().unwrap());
        assert!(
            (rate - s as f64 / 6.0).abs() < 1e-12 && lo <= rate && rate <= hi && (0.0..=1.0).contains(&lo) && hi <= 1.0,
            "{m}"
        );
        assert!(hi - lo > 0.2, "six trials cannot pin a rate: {m}");
    }
    let pd = lab(&[
        "table1",
        "--quick",
        "--seeds",
        "1",
        "--plant",
        "rig",
        "--system",
        "cartpole",
        "--trials",
        "1",
        "--balancer",
        "pd",
        "--json",
    ]);
    assert!(pd.status.success(), "{}", stderr(&pd));
    let v: Value = serde_json::from_slice(&pd.stdout).expect("one JSON object");
    assert_eq!(v["balancer"], "pd");
    let bad = lab(&["table1", "--balancer", "p"]);
    assert!(!bad.status.success() && stderr(&bad).contains("expected lqr or pd"), "{}", stderr(&bad));
    let bad = lab(&["table1", "--seeds", "0"]);
    assert!(!bad.status.success() && stderr(&bad).contains("--seeds"), "{}", stderr(&bad));
}
