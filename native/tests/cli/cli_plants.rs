//! `lab-native params` and `simulate` end to end: the binary's output parses, simulated rows satisfy
//! the inverse-dynamics identity, and bad arguments give a clear message and exit code 2.
use lab_core::dataset::{columns, Dataset};
use lab_core::model::StateTerms;
use lab_core::sim::PlantConfig;
use lab_core::systems::System;
use std::path::PathBuf;
use std::process::{Command, Output};

fn lab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lab-native")).args(args).output().expect("run lab-native")
}

fn tmp(name: &str) -> PathBuf {
    let dir = crate::scratch_root().join("plants");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read(path: &PathBuf) -> Dataset<2> {
    Dataset::<2>::from_csv(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn params_json_parses_into_the_default_plant_config() {
    for system in System::ALL {
        for plant in ["ideal", "realistic"] {
            let o = lab(&["params", "--system", system.id(), "--plant", plant, "--json"]);
            assert!(o.status.success(), "{}", stderr(&o));
            let text = String::from_utf8(o.stdout).unwrap();
            let parsed: PlantConfig = serde_json::from_str(&text).unwrap();
            let mode = lab_core::sim::PlantMode::from_id(plant).unwrap();
            assert_eq!(parsed, PlantConfig::new(system, mode));
        }
        let o = lab(&["params", "--system", system.id()]);
        assert!(o.status.success());
        let text = String::from_utf8(o.stdout).unwrap();
        assert!(text.contains("upright_energy_j"), "{text}");
    }
}

#[test]
fn simulate_writes_rows_that_satisfy_the_inverse_dynamics_identity() {
    for (system, controller, extra) in [
        (System::Furuta, "swingup", vec![]),
        (System::Cartpole, "swingup", vec![]),
        (System::Furuta, "none", vec!["--voltage", "-1.5", "--init", "0.1,-2.5,0.5,-1"]),
        (System::Cartpole, "none", vec!["--voltage", "2"]),
    ] {
        let out = tmp(&format!("{}-{controller}.csv", system.id()));
        let mut args = vec!["simulate", "--system", system.id(), "--controller", controller, "--duration", "3"];
        args.extend(&extra);
        let out_s = out.to_str().unwrap().to_string();
        args.extend(["--out", out_s.as_str()]);
        let o = lab(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let d = read(&out);
        assert_eq!(d.len(), 1501);
        assert!(d.comments.iter().any(|c| c == &format!("system={}", system.id())));
        let model = PlantConfig::ideal(system).model;
        let motor = model.motor();
        let volts = d.extra(columns::VOLTAGE_APPLIED).unwrap();
        for (k, s) in d.samples.iter().enumerate() {
            assert_eq!(s.t, k as f64 * 0.002);
            let tau = StateTerms::evaluate(&model, &s.q, &s.dq).inverse(&s.ddq);
            let scale =
                tau[0].abs() + d.extra("true_inertial0").unwrap()[k].abs() + d.extra("true_gravity1").unwrap()[k].abs();
            assert!((tau[0] - s.tau[0]).abs() <= 1e-10 * scale + 1e-15, "row {k}: {} vs {}", tau[0], s.tau[0]);
            assert!(tau[1].abs() <= 1e-10 * scale + 1e-15, "row {k}: passive {}", tau[1]);
            assert_eq!(s.tau[1], 0.0);
            assert!((s.tau[0] - motor.force(volts[k], s.dq[0])).abs() <= 1e-12 * (1.0 + s.tau[0].abs()));
            // The decomposition columns add up.
            let g = |n: &str| d.extra(n).unwrap()[k];
            for i in 0..2 {
                let tau_i = if i == 0 { s.tau[0] } else { 0.0 };
                let lhs = tau_i + g(&format!("true_friction{i}")) + g(&format!("true_external{i}"));
                let rhs =
                    g(&format!("true_inertial{i}")) + g(&format!("true_coriolis{i}")) + g(&format!("true_gravity{i}"));
                assert!((lhs - rhs).abs() <= 1e-10 * scale + 1e-15, "row {k} joint {i}: {lhs} vs {rhs}");
            }
        }
        if let Some(v) = extra.iter().position(|a| *a == "--voltage") {
            let want: f64 = extra[v + 1].parse().unwrap();
            assert!(volts.iter().all(|&x| x == want));
        }
    }
}

#[test]
fn simulate_sensor_columns_hold_the_pipeline_and_the_truth_moves_to_true_columns() {
    for filter in ["online", "zero-phase"] {
        let out = tmp(&format!("sensor-{filter}.csv"));
        let o = lab(&[
            "simulate",
            "--system",
            "furuta",
            "--plant",
            "realistic",
            "--controller",
            "swingup",
            "--sensor",
            "--filter",
            filter,
            "--seed",
            "7",
            "--duration",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let d = read(&out);
        let res = PlantConfig::realistic(System::Furuta).sensor.encoder_resolution[0];
        let tq = d.extra("true_q0").unwrap();
        let tdq = d.extra("true_dq1").unwrap();
        let mut vel_err = 0.0_f64;
        for (k, s) in d.samples.iter().enumerate() {
            let c = s.q[0] / res;
            assert!((c - c.round()).abs() < 1e-6, "encoder grid");
            assert!((s.q[0] - tq[k]).abs() <= 0.5 * res * (1.0 + 1e-9));
            if k > 100 {
                vel_err = vel_err.max((s.dq[1] - tdq[k]).abs());
            }
        }
        // Measured velocities track the truth (both filters) but are not it.
        let peak = tdq.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        assert!(vel_err > 0.0 && vel_err < 0.5 * peak, "{filter}: velocity error {vel_err} of peak {peak}");
    }
}

#[test]
fn simulate_is_deterministic_for_a_seed() {
    let run = |seed: &str, name: &str| {
        let out = tmp(name);
        let o = lab(&[
            "simulate",
            "--system",
            "cartpole",
            "--plant",
            "realistic",
            "--controller",
            "swingup",
            "--seed",
            seed,
            "--duration",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(out).unwrap()
    };
    assert_eq!(run("5", "det-a.csv"), run("5", "det-b.csv"));
    assert_ne!(run("5", "det-a.csv"), run("6", "det-c.csv"));
}

#[test]
fn simulate_reads_partial_params_files() {
    let params = tmp("heavy.json");
    std::fs::write(&params, r#"{"model": {"params": {"pendulum_mass_kg": 0.05}}}"#).unwrap();
    let out = tmp("heavy.csv");
    let o = lab(&[
        "simulate",
        "--system",
        "furuta",
        "--params",
        params.to_str().unwrap(),
        "--duration",
        "0.5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let d = read(&out);
    let mut cfg = PlantConfig::ideal(System::Furuta);
    if let lab_core::systems::AnalyticModel::Furuta(m) = &mut cfg.model {
        m.params.pendulum_mass_kg = 0.05;
    }
    let s = &d.samples[100];
    let tau = StateTerms::evaluate(&cfg.model, &s.q, &s.dq).inverse(&s.ddq);
    assert!(tau[1].abs() < 1e-12, "the file's pendulum mass is used: passive residual {}", tau[1]);
}

#[test]
fn bad_arguments_give_a_clear_error_and_exit_code_2() {
    let out = tmp("never.csv");
    let out = out.to_str().unwrap();
    let bad_params = tmp("bad.json");
    std::fs::write(&bad_params, r#"{"model": {"params": {"arm_mas_kg": 0.1}}}"#).unwrap();
    let bad_params = bad_params.to_str().unwrap().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["simulate", "--system", "furuta", "--init", "0,1,x,0", "--out", out], "dq0"),
        (vec!["simulate", "--system", "furuta", "--init", "0,1,2", "--out", out], "q0,q1,dq0,dq1"),
        (vec!["simulate", "--system", "pendulum", "--out", out], "unknown system"),
        (vec!["simulate", "--system", "furuta", "--plant", "real", "--out", out], "unknown plant"),
        (vec!["simulate", "--system", "furuta", "--duration", "-1", "--out", out], "--duration"),
        (
            vec!["simulate", "--system", "furuta", "--controller", "swingup", "--voltage", "2", "--out", out],
            "--voltage",
        ),
        (
            vec!["simulate", "--system", "furuta", "--plant", "realistic", "--init", "3,3,0,0", "--out", out],
            "hard stop",
        ),
        (vec!["simulate", "--system", "furuta", "--params", &bad_params, "--out", out], "model.params.arm_mas_kg"),
        (vec!["simulate", "--system", "cartpole", "--params", &bad_params, "--out", out], "model.params.arm_mas_kg"),
        (vec!["simulate", "--system", "furuta"], "--out"),
        (vec!["params"], "--system"),
        (vec!["params", "--system", "cartpole", "--plant", "x"], "unknown plant"),
    ];
    for (args, needle) in cases {
        let o = lab(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: message does not name `{needle}`:\n{err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(!std::path::Path::new(out).exists(), "no output file on a usage error");
}

#[test]
fn collect_writes_exploration_data_that_reads_back() {
    let dir = crate::scratch_root().join("collect");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("explore.csv");
    let status = Command::new(env!("CARGO_BIN_EXE_lab-native"))
        .args(["collect", "--system", "cartpole", "--duration", "6", "--seed", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let data = Dataset::<2>::from_csv(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(data.len(), 3000);
    assert!(data.comments.iter().any(|c| c == "system=cartpole"));
    assert!(data.extra("true_q1").is_some() && data.extra("mode").is_some());
    let bad = Command::new(env!("CARGO_BIN_EXE_lab-native"))
        .args(["collect", "--duration", "-3", "--out"])
        .arg(dir.join("x.csv"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("duration_s"), "{}", String::from_utf8_lossy(&bad.stderr));
    std::fs::remove_dir_all(&dir).ok();
}
