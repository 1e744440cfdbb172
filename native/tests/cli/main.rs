//! `lab-native`'s command line end to end, one test binary (issue 16: one binary per theme, each
//! module a former `native/tests/*.rs` file): every test runs the built binary
//! (`CARGO_BIN_EXE_lab-native`) on scratch files — `params`/`simulate`/`collect`, `swingup`, the DeLaN
//! subcommands, `table1 --quick`, and the regression tests of hostile command lines.

mod bad_input_cli;
mod cli_plants;
mod cli_swingup;
mod delan_cli;
mod table1;

/// This run's scratch directory, `$TMPDIR/lab-native-cli-tests-{pid}`: every module's files go below it.
/// The tests share it while they run (so no test can remove it), and the first call of a later run
/// removes the directories of runs that ended more than an hour ago — the leftovers stay bounded.
fn scratch_root() -> std::path::PathBuf {
    static CLEANED: std::sync::Once = std::sync::Once::new();
    const PREFIX: &str = "lab-native-cli-tests-";
    let tmp = std::env::temp_dir();
    CLEANED.call_once(|| {
        let Ok(entries) = std::fs::read_dir(&tmp) else { return };
        for e in entries.flatten() {
            let stale = e.file_name().to_string_lossy().starts_with(PREFIX)
                && e.metadata()
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| t.elapsed().ok())
                    .is_some_and(|age| age > std::time::Duration::from_secs(3600));
            if stale {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    });
    let root = tmp.join(format!("{PREFIX}{}", std::process::id()));
    std::fs::create_dir_all(&root).expect("create the tests' scratch directory");
    root
}
