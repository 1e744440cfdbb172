//! `lab-native swingup` end to end: the paper's Table I analytic row on the simulated rigs (30 trials,
//! ideal and realistic), the JSON report, the orbit CSV and PNG, gains and model files with errors
//! that name the file and field (exit code 2), and `simulate --controller swingup` reaching balance.
use lab_core::control::ControlGains;
use lab_core::dataset::{columns, Dataset};
use lab_core::systems::System;
use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};

fn lab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lab-native")).args(args).output().expect("run lab-native")
}

fn tmp(name: &str) -> PathBuf {
    let dir = crate::scratch_root().join("swingup");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(args: &[&str]) -> Value {
    let o = lab(args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{args:?}: not JSON: {e}"))
}

#[test]
fn thirty_trials_succeed_on_the_ideal_and_realistic_plants_of_both_systems() {
    for system in ["furuta", "cartpole"] {
        for (plant, least) in [("ideal", 1.0), ("realistic", 0.9)] {
            let v = json(&[
                "swingup", "--system", system, "--model", "analytic", "--plant", plant, "--trials", "30", "--json",
            ]);
            assert_eq!(v["system"], system);
            assert_eq!(v["model"], "analytic");
            assert_eq!(v["plant"], plant);
            assert_eq!(v["trials"], 30);
            let rate = v["success_rate"].as_f64().unwrap();
            assert!(rate >= least, "{system} {plant}: success rate {rate}");
            let successes = v["successes"].as_u64().unwrap();
            assert_eq!(successes as f64 / 30.0, rate);
            let times = v["time_to_balance_s"].as_array().unwrap();
            assert_eq!(times.len(), 30);
            assert_eq!(times.iter().filter(|t| t.is_number()).count() as u64, successes);
            let per = v["per_trial"].as_array().unwrap();
            assert_eq!(per.len(), 30);
            assert!(v["max_active_excursion"].as_f64().unwrap() < v["hard_limit"].as_f64().unwrap());
            assert!(v["target_energy_j"].as_f64().unwrap() > 0.0);
        }
    }
}

#[test]
fn failed_trials_report_null_times_and_their_reason() {
    // No energy pumping: every trial times out.
    let gains = tmp("no-pump.json");
    std::fs::write(&gains, r#"{"swing_up": {"energy_gain": 0}}"#).unwrap();
    let v = json(&["swingup", "--trials", "3", "--time-limit", "4", "--gains", gains.to_str().unwrap(), "--json"]);
    assert_eq!(v["successes"], 0);
    assert_eq!(v["success_rate"], 0.0);
    assert!(v["time_to_balance_s"].as_array().unwrap().iter().all(Value::is_null));
    for t in v["per_trial"].as_array().unwrap() {
        assert_eq!(t["failure"], "timeout");
        assert_eq!(t["success"], false);
    }
    assert_eq!(v["gains"]["swing_up"]["energy_gain"], 0.0);
}

#[test]
fn the_same_seed_gives_the_same_report_and_another_seed_other_trials() {
    let a =
        json(&["swingup", "--system", "cartpole", "--plant", "realistic", "--trials", "3", "--seed", "4", "--json"]);
    let b =
        json(&["swingup", "--system", "cartpole", "--plant", "realistic", "--trials", "3", "--seed", "4", "--json"]);
    let c =
        json(&["swingup", "--system", "cartpole", "--plant", "realistic", "--trials", "3", "--seed", "5", "--json"]);
    assert_eq!(a, b);
    assert_ne!(a["per_trial"][0]["initial"], c["per_trial"][0]["initial"]);
}

#[test]
fn orbit_csv_and_png_show_one_trial() {
    for system in System::ALL {
        let csv = tmp(&format!("{}-orbit.csv", system.id()));
        let png = tmp(&format!("{}-orbit.png", system.id()));
        let o = lab(&[
            "swingup",
            "--system",
            system.id(),
            "--trials",
            "2",
            "--orbit-trial",
            "1",
            "--orbit",
            csv.to_str().unwrap(),
            "--orbit-png",
            png.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let text = std::fs::read_to_string(&csv).unwrap();
        let header = text.lines().find(|l| !l.starts_with('#')).unwrap();
        assert_eq!(
            header,
            "t,alpha,alpha_dot,energy,target_energy,mode,active,active_dot,voltage,controller_energy,safety"
        );
        assert!(text.contains("# trial=1"));
        let rows: Vec<Vec<f64>> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .skip(1)
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect();
        assert!(rows.len() > 500);
        // Starts near hanging in swing-up, reaches E*, ends in balance near upright.
        let (first, last) = (&rows[0], rows.last().unwrap());
        assert_eq!(first[5], columns::MODE_SWING_UP);
        assert_eq!(last[5], columns::MODE_BALANCE);
        assert!((first[1] - core::f64::consts::PI).abs() < 0.31);
        assert!(lab_core::math::wrap_angle(last[1]).abs() < 0.05);
        let e_star = first[4];
        assert!(rows.iter().any(|r| r[3] > 0.95 * e_star));
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert!(bytes.len() > 10_000);
    }
}

#[test]
fn print_gains_round_trips_through_gains() {
    let o = lab(&["swingup", "--system", "cartpole", "--plant", "realistic", "--print-gains"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let printed: ControlGains = serde_json::from_slice(&o.stdout).unwrap();
    assert!(printed.feedback.velocity_lag_s > 0.0, "the realistic rig's lag is compensated");
    let mut defaults = ControlGains::for_system(System::Cartpole);
    defaults.feedback = printed.feedback;
    assert_eq!(printed, defaults);
    let file = tmp("printed.json");
    std::fs::write(&file, &o.stdout).unwrap();
    let again = lab(&[
        "swingup",
        "--system",
        "cartpole",
        "--plant",
        "realistic",
        "--gains",
        file.to_str().unwrap(),
        "--print-gains",
    ]);
    assert_eq!(again.stdout, o.stdout);
}

#[test]
fn bad_gains_and_model_files_name_the_file_and_field_with_exit_code_2() {
    let gains = tmp("typo.json");
    std::fs::write(&gains, r#"{"swing_up": {"energy_gian": 3}}"#).unwrap();
    let o = lab(&["swingup", "--gains", gains.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("typo.json") && e.contains("swing_up.energy_gian") && e.contains("unknown field"), "{e}");

    let o = lab(&["swingup", "--gains", "/nonexistent/gains.json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/gains.json"));

    let delan = tmp("net.json");
    std::fs::write(&delan, r#"{"kind": "delan", "layers": []}"#).unwrap();
    let o = lab(&["swingup", "--model", delan.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("net.json") && e.contains("format"), "the DeLaN loader names the missing field: {e}");

    let nokind = tmp("nokind.json");
    std::fs::write(&nokind, r#"{"layers": []}"#).unwrap();
    let o = lab(&["swingup", "--model", nokind.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nokind.json: kind: missing"), "{}", stderr(&o));

    let o = lab(&["swingup", "--model", "/nonexistent/model.json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/model.json"));

    let wrong = tmp("wrong-system.json");
    std::fs::write(&wrong, r#"{"kind": "analytic", "system": "cartpole"}"#).unwrap();
    let o = lab(&["swingup", "--system", "furuta", "--model", wrong.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("system:"), "{}", stderr(&o));

    for bad in [
        vec!["--trials", "0"],
        vec!["--time-limit", "-1"],
        vec!["--orbit-trial", "5", "--trials", "2", "--orbit", "x.csv"],
    ] {
        let mut args = vec!["swingup"];
        args.extend(bad.iter());
        let o = lab(&args);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
    }
}

#[test]
fn a_mismatched_analytic_model_file_plugs_in_through_the_trait() {
    // The controller's model has a 10 % heavier pendulum than the plant: it still runs, and reports
    // its own (larger) E*.
    let file = tmp("heavy.json");
    std::fs::write(&file, r#"{"kind": "analytic", "system": "furuta", "params": {"pendulum_mass_kg": 0.0264}}"#)
        .unwrap();
    let v = json(&["swingup", "--system", "furuta", "--model", file.to_str().unwrap(), "--trials", "3", "--json"]);
    assert_eq!(v["model_kind"], "analytic");
    let analytic = json(&["swingup", "--system", "furuta", "--trials", "1", "--json"]);
    let ratio = v["target_energy_j"].as_f64().unwrap() / analytic["target_energy_j"].as_f64().unwrap();
    assert!((ratio - 1.1).abs() < 1e-9, "E* ratio {ratio}");
}

#[test]
fn simulate_with_the_swingup_controller_reaches_balance() {
    for system in System::ALL {
        let out = tmp(&format!("{}-sim.csv", system.id()));
        let o = lab(&[
            "simulate",
            "--system",
            system.id(),
            "--controller",
            "swingup",
            "--duration",
            "12",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let d = Dataset::<2>::from_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let mode = d.extra(columns::MODE).unwrap();
        assert_eq!(mode[0], columns::MODE_SWING_UP);
        assert_eq!(*mode.last().unwrap(), columns::MODE_BALANCE, "{system:?} not balancing at the end");
        let last = d.samples.last().unwrap();
        assert!(lab_core::math::wrap_angle(last.q[1]).abs() < 0.05, "{system:?}: α = {}", last.q[1]);
    }
}

#[test]
fn a_sysid_model_file_plugs_in_unchanged() {
    // Exploration data from the swing-up controller, a SysID fit on it, and trials with that model:
    // the controller takes it through the same trait and swings up.
    for system in System::ALL {
        let data = tmp(&format!("{}-explore.csv", system.id()));
        let model = tmp(&format!("{}-sysid.json", system.id()));
        let o = lab(&[
            "simulate",
            "--system",
            system.id(),
            "--controller",
            "swingup",
            "--duration",
            "10",
            "--out",
            data.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = lab(&[
            "sysid",
            "--system",
            system.id(),
            "--data",
            data.to_str().unwrap(),
            "--out",
            model.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v =
            json(&["swingup", "--system", system.id(), "--model", model.to_str().unwrap(), "--trials", "5", "--json"]);
        assert_eq!(v["model_kind"], "sysid");
        assert_eq!(v["success_rate"], 1.0, "{system:?}: {}", v["per_trial"]);
        // `eval` takes the same file (regression: it once accepted only DeLaN files); on the data it
        // was fitted to, the exact-structure fit is close to the truth.
        let e = json(&[
            "eval",
            "--system",
            system.id(),
            "--model",
            model.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--json",
        ]);
        let inverse = e["nmse"]["inverse"].as_array().expect("nmse.inverse");
        assert!(inverse[0].as_f64().unwrap() < 0.05, "{system:?}: SysID's inverse nMSE on its own data {e}");
        // A model of the other system is refused, naming the field.
        let other = if system == System::Furuta { "cartpole" } else { "furuta" };
        let o = lab(&["swingup", "--system", other, "--model", model.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains("system"), "{}", stderr(&o));
    }
}
