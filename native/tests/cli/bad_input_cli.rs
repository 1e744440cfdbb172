//! Regression tests for the command line's holes found when the lab was tried as a hostile user
//! would (issue 13): each is named after the defect it pins.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lab-native"))
}

fn dir(name: &str) -> PathBuf {
    let d = crate::scratch_root().join(format!("bad-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("runs");
    assert!(out.status.success(), "{cmd:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    out
}

fn fails(cmd: &mut Command) -> (Option<i32>, String) {
    let out = cmd.output().expect("runs");
    assert!(!out.status.success(), "{cmd:?} should fail");
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// A briefly trained model of `system` (20 steps, a small network) and the data it came from.
fn small_model(d: &Path, system: &str) -> (PathBuf, PathBuf) {
    let data = d.join(format!("{system}.csv"));
    ok(bin().args(["simulate", "--system", system, "--controller", "swingup", "--duration", "3", "--out"]).arg(&data));
    let cfg = d.join("small.json");
    std::fs::write(&cfg, r#"{"architecture": {"hidden": [16, 16]}, "batch_size": 64}"#).unwrap();
    let model = d.join(format!("{system}-model.json"));
    ok(bin()
        .args(["train", "--steps", "20", "--quiet", "--all-steps", "--data"])
        .arg(&data)
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&model));
    (model, data)
}

fn files_in(d: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn regression_a_failed_connection_does_not_delete_an_existing_recording() {
    let d = dir("keep");
    let keep = d.join("keep.csv");
    std::fs::write(&keep, "# my data\nt,q0\n").unwrap();
    // Without --force an existing file is refused before anything is opened.
    let (code, err) =
        fails(bin().args(["record", "--device", "/no/such/port", "--policy", "excite", "--out"]).arg(&keep));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--force"), "{err}");
    // With --force, a run that never connects still leaves it as it was.
    let (code, err) =
        fails(bin().args(["record", "--force", "--device", "/no/such/port", "--policy", "excite", "--out"]).arg(&keep));
    assert_eq!(code, Some(3), "{err}");
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "# my data\nt,q0\n", "record destroyed the file");
    let (code, err) = fails(bin().args(["--device", "/no/such/port", "--force", "--record"]).arg(&keep));
    assert_eq!(code, Some(3), "{err}");
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "# my data\nt,q0\n", "--record destroyed the file");
    assert_eq!(files_in(&d), ["keep.csv"], "no temporary file left behind");
}

#[test]
fn regression_simulate_replaces_its_output_only_when_complete() {
    let d = dir("simulate");
    let out = d.join("run.csv");
    std::fs::write(&out, "old\n").unwrap();
    // A run killed while it works (the old code had truncated the file before the work) leaves the old file.
    let mut child = bin()
        .args(["simulate", "--duration", "3000", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(400));
    assert!(child.try_wait().unwrap().is_none(), "still simulating when killed");
    child.kill().unwrap();
    let _ = child.wait();
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "old\n", "the interrupted run replaced the file");
    for f in files_in(&d) {
        if f != "run.csv" {
            std::fs::remove_file(d.join(f)).unwrap(); // the killed run's partial file
        }
    }
    // A finished run replaces it, and leaves nothing else behind.
    ok(bin().args(["simulate", "--duration", "1", "--out"]).arg(&out));
    assert!(std::fs::read_to_string(&out).unwrap().starts_with('#'), "replaced by the finished run");
    assert_eq!(files_in(&d), ["run.csv"], "no temporary file left behind");
}

#[test]
fn regression_train_refuses_to_overwrite_its_own_input() {
    let d = dir("train-out");
    let data = d.join("data.csv");
    ok(bin().args(["simulate", "--duration", "1", "--out"]).arg(&data));
    let before = std::fs::read_to_string(&data).unwrap();
    let (code, err) = fails(bin().args(["train", "--steps", "5", "--data"]).arg(&data).arg("--out").arg(&data));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--out") && err.contains("--data"), "{err}");
    let (code, err) = fails(
        bin()
            .args(["train", "--steps", "5", "--data"])
            .arg(&data)
            .arg("--out")
            .arg(d.join("m.json"))
            .arg("--checkpoint")
            .arg(&data),
    );
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(std::fs::read_to_string(&data).unwrap(), before);
}

#[test]
fn regression_training_without_a_system_or_an_energy_clamp_is_refused() {
    let d = dir("no-system");
    let data = d.join("data.csv");
    ok(bin().args(["simulate", "--duration", "1", "--out"]).arg(&data));
    let text: String = std::fs::read_to_string(&data)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("# system="))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&data, text).unwrap();
    let (code, err) =
        fails(bin().args(["train", "--steps", "5", "--data"]).arg(&data).arg("--out").arg(d.join("m.json")));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("energy_clamp") && err.contains("# system="), "{err}");
}

#[test]
fn regression_a_model_of_the_other_system_is_refused_by_the_cli() {
    let d = dir("other-system");
    let (model, _) = small_model(&d, "cartpole");
    let (code, err) = fails(bin().args(["swingup", "--system", "furuta", "--trials", "1", "--model"]).arg(&model));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("system") && err.contains("cartpole") && err.contains("furuta"), "{err}");
}

#[test]
fn regression_a_model_file_declaring_a_huge_network_gets_an_error_not_an_abort() {
    let d = dir("bomb");
    let (model, data) = small_model(&d, "furuta");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    v["architecture"]["hidden"] = serde_json::json!(vec![4096; 1000]);
    let bomb = d.join("bomb.json");
    std::fs::write(&bomb, v.to_string()).unwrap();
    let (code, err) = fails(bin().args(["eval", "--model"]).arg(&bomb).arg("--data").arg(&data));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("bomb.json") && err.contains("architecture.hidden"), "{err}");
}

#[test]
fn bench_rejects_a_data_set_too_small_to_train_on() {
    for n in ["0", "1"] {
        let (code, err) = fails(bin().args(["bench", "--samples", n]));
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(&format!("--samples {n}")) && err.contains("two training samples"), "{err}");
    }
    let (code, err) = fails(bin().args(["bench", "--samples", "2000001"]));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--samples 2000001: at most 2000000"), "{err}");
}

/// Counts too large to run ended in a panic ("capacity overflow") or an abort (an allocation of
/// terabytes) before the first step — after a whole recording and training for `learn --trials` — and
/// `emulate --duration 1e20` panicked in `Duration::from_secs_f64`. Each is now a usage error naming its
/// option, before any work.
#[test]
fn regression_oversized_counts_are_usage_errors_not_panics() {
    let cases: [(&[&str], &str); 8] = [
        (&["learn", "--seeds", "0..18446744073709551615"], "at most 10000"),
        (&["learn", "--seeds", "0..1000000000000"], "at most 10000"),
        (&["learn", "--trials", "4294967295"], "--trials must be 0…100000"),
        (&["table1", "--seeds", "18446744073709551615"], "--seeds must be 1…10000"),
        (&["bench", "--steps", "18446744073709551615"], "--steps 18446744073709551615: must be 1…10000000"),
        (&["bench", "--evals", "0"], "--evals 0: must be 1…10000000"),
        (&["bench", "--products", "18446744073709551615"], "ROWS must be 1…100000"),
        (&["emulate", "--system", "furuta", "--duration", "1e20"], "--duration must be a positive number"),
    ];
    for (args, want) in cases {
        let (code, err) = fails(bin().args(args));
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(want) && !err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn regression_threads_are_bounded() {
    let (code, err) = fails(bin().args(["bench", "--threads", "100000"]));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("1..=64"), "{err}");
}

/// `lab-native params … | head` (or any reader that leaves early) ended in a panic, "failed printing
/// to stdout: Broken pipe", exit status 101. A command that drives no link now ends as Unix tools do,
/// by `SIGPIPE`, silently. The reading end is closed before the process starts, so its first write
/// always meets a closed pipe.
#[cfg(unix)]
#[test]
fn regression_a_closed_output_pipe_ends_quietly_not_with_a_panic() {
    use std::os::fd::{FromRawFd, OwnedFd};
    use std::os::unix::process::ExitStatusExt;
    let mut fds = [0; 2];
    // SAFETY: `pipe` fills two new descriptors, which the `OwnedFd`s below then own.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0, "pipe");
    let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    drop(read);
    let out = bin().args(["params", "--system", "furuta"]).stdout(write).output().expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "a panic on the closed pipe:\n{err}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "ended by SIGPIPE ({:?}); stderr:\n{err}", out.status);
}

/// Found by reading the commands as a hostile user would (ninth stop): each input below was taken
/// without a word and gave nonsense, or an error that blamed another file.
#[test]
fn regression_bad_inputs_are_refused_naming_the_file_or_option_they_are_about() {
    let d = dir("ninth");
    let data = d.join("furuta.csv");
    ok(bin()
        .args(["simulate", "--system", "furuta", "--controller", "swingup", "--duration", "1", "--out"])
        .arg(&data));
    let cfg = d.join("cfg.json");
    std::fs::write(&cfg, r#"{"batch_size": 64}"#).unwrap();
    // A data error named the --config file (`cfg.json: data: sample 5 column tau0: …`): now the data file.
    let text = std::fs::read_to_string(&data).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header = lines.iter().position(|l| l.starts_with("t,")).unwrap();
    let cols: Vec<&str> = lines[header].split(',').collect();
    let tau0 = cols.iter().position(|c| *c == "tau0").unwrap();
    let mut cells: Vec<String> = lines[header + 5].split(',').map(str::to_string).collect();
    cells[tau0] = "1e19".into();
    lines[header + 5] = cells.join(",");
    let bad = d.join("bad.csv");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    let model = d.join("m.json");
    let (code, err) = fails(
        bin()
            .args(["train", "--quiet", "--raw", "--data"])
            .arg(&bad)
            .arg("--config")
            .arg(&cfg)
            .arg("--out")
            .arg(&model),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("bad.csv") && err.contains("sample 5 column tau0") && !err.contains("cfg.json"), "{err}");
    // `{"energy_clamp": {}}` counted as an E* for data without a `# system=` comment.
    let anon = d.join("anon.csv");
    std::fs::write(&anon, text.lines().filter(|l| !l.starts_with('#')).collect::<Vec<_>>().join("\n") + "\n").unwrap();
    let empty_clamp = d.join("clamp.json");
    std::fs::write(&empty_clamp, r#"{"energy_clamp": {}}"#).unwrap();
    let (code, err) = fails(
        bin()
            .args(["train", "--quiet", "--data"])
            .arg(&anon)
            .arg("--config")
            .arg(&empty_clamp)
            .arg("--out")
            .arg(&model),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("energy_clamp.energy_j"), "{err}");
    // `sysid --out` the data file overwrote it.
    let (code, err) = fails(bin().args(["sysid", "--system", "furuta", "--data"]).arg(&data).arg("--out").arg(&data));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("is also --data"), "{err}");
    assert!(std::fs::read_to_string(&data).unwrap() == text, "the data are untouched");
    // A recording shorter than a period was a header without data, exit 0.
    let short = d.join("short.csv");
    let (code, err) = fails(bin().args(["collect", "--system", "furuta", "--duration", "0.0009", "--out"]).arg(&short));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("duration_s") && !short.exists(), "{err}");
    // An initial state the plant cannot simulate wrote inf/NaN rows, exit 0.
    let wild = d.join("wild.csv");
    let (code, err) = fails(
        bin().args(["simulate", "--system", "furuta", "--init", "0,0,1e200,0", "--duration", "1", "--out"]).arg(&wild),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--init") && !wild.exists(), "{err}");
}
