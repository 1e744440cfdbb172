//! Running the suite's steps: one at a time with live output, or as lanes side by side.
//!
//! A *lane* is a sequence of steps that share one build (a cargo target directory or a browser); the
//! lanes run at the same time, each step waiting for the steps it names in `after`. On two cores this
//! fills what one lane leaves idle — a link step, a crate that builds on one core, a browser test that
//! waits on real time — which the one-at-a-time suite spent idle (issue 16, item 7; BENCHMARKS.md
//! "The test suite on a fresh clone"). A step in a lane writes its output to
//! `target/xtask-test/<step>.log`, which is printed whole when the step ends, so the logs of steps
//! running at the same time never interleave.
//!
//! Each step runs at its own CPU priority ([`Job::priority`]): background work (lints, docs, the wasm
//! tests, the firmware) under Linux's `SCHED_IDLE` policy fills the time the other steps leave idle,
//! so the builds the tests wait for and the tests that run in real time get the cores when they need
//! them.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

/// What the steps of a run share: whether the run was cancelled, and the children now running (so a
/// failed step can stop the others, with everything they started).
#[derive(Default)]
pub struct Control {
    cancelled: AtomicBool,
    running: Mutex<Vec<u32>>,
}

/// Wait for `child` and return its exit status with the CPU seconds (user + system) it and the
/// descendants it waited for used — `wait4(2)`'s resource usage, which std's `Child::wait` drops.
fn wait_with_cpu(child: &Child) -> std::io::Result<(std::process::ExitStatus, f64)> {
    use std::os::unix::process::ExitStatusExt;
    let pid = libc::pid_t::try_from(child.id()).map_err(std::io::Error::other)?;
    let mut status: libc::c_int = 0;
    // SAFETY: `rusage` is plain data (integers and timevals), valid when zeroed.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        // SAFETY: `pid` is our own unreaped child (std has not waited for it); both pointers are
        // to live locals of the right types for the duration of the call.
        let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
        if r == pid {
            break;
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Ok((std::process::ExitStatus::from_raw(status), secs(usage.ru_utime) + secs(usage.ru_stime)))
}

impl Control {
    /// Stop every running child and its descendants; no new command starts after this.
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::SeqCst);
        let pids: Vec<u32> = self.running.lock().map(|r| r.clone()).unwrap_or_default();
        let mut all = Vec::new();
        for pid in pids {
            descendants(pid, &mut all);
            all.push(pid);
        }
        if !all.is_empty() {
            let _ =
                Command::new("kill").arg("-TERM").args(all.iter().map(u32::to_string)).stderr(Stdio::null()).status();
        }
    }

    fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::SeqCst)
    }
}

/// Every descendant of `pid`, from `/proc/<pid>/task/*/children` (Linux), deepest last.
fn descendants(pid: u32, out: &mut Vec<u32>) {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return };
    for task in tasks.flatten() {
        let Ok(children) = std::fs::read_to_string(task.path().join("children")) else { continue };
        for child in children.split_whitespace().filter_map(|c| c.parse::<u32>().ok()) {
            out.push(child);
            descendants(child, out);
        }
    }
}

/// Where a step's output goes.
enum Sink {
    /// The terminal, live (one step at a time).
    Terminal,
    /// A log file, printed when the step ends.
    File(Mutex<File>),
}

/// A step's output and the commands it runs.
pub struct Out {
    sink: Sink,
    control: Arc<Control>,
    /// The priority its commands run at.
    priority: Priority,
    /// CPU seconds used so far by the commands this step ran ([`wait_with_cpu`]).
    cpu_secs: Mutex<f64>,
}

impl Out {
    /// Live output on the terminal, normal priority.
    pub fn terminal() -> Self {
        Self {
            sink: Sink::Terminal,
            control: Arc::new(Control::default()),
            priority: Priority::Nice(0),
            cpu_secs: Mutex::new(0.0),
        }
    }

    fn to_file(path: &Path, control: Arc<Control>, priority: Priority) -> Result<Self, String> {
        let file = File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(Self { sink: Sink::File(Mutex::new(file)), control, priority, cpu_secs: Mutex::new(0.0) })
    }

    /// One line of the step's own output.
    pub fn line(&self, text: impl AsRef<str>) {
        match &self.sink {
            Sink::Terminal => println!("{}", text.as_ref()),
            Sink::File(f) => {
                if let Ok(mut f) = f.lock() {
                    let _ = writeln!(f, "{}", text.as_ref());
                }
            }
        }
    }

    /// Run `cmd` to the end with its output in this step's output; an error unless it exits with 0.
    pub fn run(&self, cmd: Command) -> Result<(), String> {
        let shown = shown(&cmd);
        let dir = cmd.get_current_dir().map(|d| format!(" (in {})", d.display())).unwrap_or_default();
        self.line(format!("    $ {shown}{dir}"));
        let child = self.spawn(cmd)?;
        let waited = wait_with_cpu(&child).map_err(|e| format!("cannot wait for {shown}: {e}"));
        // The child has exited: forget it (its pid may be reused).
        if let Ok(mut running) = self.control.running.lock() {
            running.retain(|pid| *pid != child.id());
        }
        let (status, cpu) = waited?;
        if let Ok(mut total) = self.cpu_secs.lock() {
            *total += cpu;
        }
        if status.success() {
            Ok(())
        } else if self.control.is_cancelled() {
            Err(format!("{shown} was stopped (another step failed)"))
        } else {
            Err(format!("{shown} exited with {status}"))
        }
    }

    fn spawn(&self, cmd: Command) -> Result<Child, String> {
        if self.control.is_cancelled() {
            return Err("cancelled: another step failed".into());
        }
        let shown = shown(&cmd);
        let mut cmd = match self.priority {
            Priority::Nice(0) => cmd,
            Priority::Nice(n) => niced(&cmd, n),
            Priority::Idle => idle(cmd),
        };
        if let Sink::File(f) = &self.sink {
            let f = f.lock().map_err(|_| "log file lock poisoned".to_string())?;
            let out = f.try_clone().map_err(|e| format!("log file: {e}"))?;
            let err = f.try_clone().map_err(|e| format!("log file: {e}"))?;
            cmd.stdout(out).stderr(err).stdin(Stdio::null());
        }
        let child = cmd.spawn().map_err(|e| format!("cannot run {shown}: {e}"))?;
        if let Ok(mut r) = self.control.running.lock() {
            r.push(child.id());
        }
        Ok(child)
    }
}

/// `nice -n <nice> <cmd>`, with `cmd`'s arguments, environment changes and directory.
fn niced(cmd: &Command, nice: u8) -> Command {
    let mut c = Command::new("nice");
    c.arg("-n").arg(nice.to_string()).arg(cmd.get_program()).args(cmd.get_args());
    for (k, v) in cmd.get_envs() {
        match v {
            Some(v) => c.env(k, v),
            None => c.env_remove(k),
        };
    }
    if let Some(d) = cmd.get_current_dir() {
        c.current_dir(d);
    }
    c
}

/// `cmd` under the `SCHED_IDLE` policy (Linux; its children inherit it): it runs only on a core that
/// no task of normal policy wants, and a task that wakes up takes the core from it — where `nice -n 19`
/// still gave it a share and a slice (beside builds at nice 19 the Rig tab's real-time browser tests
/// once failed, run 13 in BENCHMARKS.md). Elsewhere, `nice -n 19`.
fn idle(cmd: Command) -> Command {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        let mut cmd = cmd;
        // SAFETY: between fork and exec the closure only calls sched_setscheduler(2), which is
        // async-signal-safe, on the child itself (pid 0), with a valid parameter block.
        unsafe {
            cmd.pre_exec(|| {
                let param = libc::sched_param { sched_priority: 0 };
                if libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) == 0 {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            });
        }
        cmd
    }
    #[cfg(not(target_os = "linux"))]
    {
        niced(&cmd, 19)
    }
}

/// A command as a shell line, for the log.
pub fn shown(cmd: &Command) -> String {
    std::iter::once(cmd.get_program())
        .chain(cmd.get_args())
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ")
}

/// One step to schedule.
pub struct Job {
    /// The step's name.
    pub name: &'static str,
    /// What it checks (printed in its header).
    pub what: &'static str,
    /// Its lane: the steps of one lane run one after another, in order.
    pub lane: &'static str,
    /// Steps (of other lanes) that must have passed first, where they are part of the run.
    pub after: &'static [&'static str],
    /// The priority its commands run at.
    pub priority: Priority,
}

/// A step's CPU priority.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Priority {
    /// `nice -n N` (0: normal priority).
    Nice(u8),
    /// Background: Linux's `SCHED_IDLE` policy ([`idle`]).
    Idle,
}

/// A finished step: its name, wall seconds, CPU seconds (its commands', descendants included), passed.
pub type Timing = (&'static str, f64, f64, bool);

impl Out {
    /// CPU seconds the commands this step ran have used.
    pub fn cpu_secs(&self) -> f64 {
        self.cpu_secs.lock().map(|s| *s).unwrap_or(0.0)
    }
}

/// Run `jobs` in order, one at a time, with live output; stops at the first failure.
pub fn serial(jobs: &[Job], run: impl Fn(&str, &Out) -> Result<(), String>) -> (Vec<Timing>, Result<(), String>) {
    let mut timings = Vec::new();
    for job in jobs {
        println!("\n==> [{}] {}", job.name, job.what);
        let t = Instant::now();
        let out = Out::terminal();
        let r = run(job.name, &out);
        timings.push((job.name, t.elapsed().as_secs_f64(), out.cpu_secs(), r.is_ok()));
        if let Err(e) = r {
            return (timings, Err(format!("step `{}` failed: {e}", job.name)));
        }
    }
    (timings, Ok(()))
}

/// Run `jobs` lane by lane, the lanes side by side, each step's output into `logs/<name>.log` and
/// printed when it ends. The first failure stops every running step and starts no more.
pub fn lanes(
    jobs: &[Job],
    logs: &Path,
    run: impl Fn(&str, &Out) -> Result<(), String> + Sync,
) -> (Vec<Timing>, Result<(), String>) {
    if let Err(e) = std::fs::create_dir_all(logs) {
        return (Vec::new(), Err(format!("{}: {e}", logs.display())));
    }
    let control = Arc::new(Control::default());
    let t0 = Instant::now();
    let mut state: Vec<Phase> = jobs.iter().map(|_| Phase::Waiting).collect();
    let mut timings = Vec::new();
    let mut failure: Option<String> = None;
    let run = &run;
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<(usize, f64, f64, Result<(), String>)>();
        loop {
            if failure.is_none() {
                for i in 0..jobs.len() {
                    if state[i] != Phase::Waiting || !ready(jobs, &state, i) {
                        continue;
                    }
                    let job = &jobs[i];
                    let log = logs.join(format!("{}.log", job.name));
                    let out = match Out::to_file(&log, control.clone(), job.priority) {
                        Ok(o) => o,
                        Err(e) => {
                            failure = Some(e);
                            break;
                        }
                    };
                    state[i] = Phase::Running(Instant::now());
                    println!(
                        "==> [{}] started at {:.0} s ({} lane): {}",
                        job.name,
                        t0.elapsed().as_secs_f64(),
                        job.lane,
                        job.what
                    );
                    let tx = tx.clone();
                    scope.spawn(move || {
                        let t = Instant::now();
                        let r = run(job.name, &out);
                        let _ = tx.send((i, t.elapsed().as_secs_f64(), out.cpu_secs(), r));
                    });
                }
            }
            if !state.iter().any(|s| matches!(s, Phase::Running(_))) {
                break;
            }
            match rx.recv_timeout(Duration::from_secs(120)) {
                Ok((i, secs, cpu, r)) => {
                    let job = &jobs[i];
                    let ok = r.is_ok();
                    state[i] = if ok { Phase::Passed } else { Phase::Failed };
                    timings.push((job.name, secs, cpu, ok));
                    let log = logs.join(format!("{}.log", job.name));
                    println!(
                        "\n==> [{}] {} in {secs:.1} s, {cpu:.0} s of CPU (at {:.0} s) — {}",
                        job.name,
                        if ok { "ok" } else { "FAILED" },
                        t0.elapsed().as_secs_f64(),
                        job.what
                    );
                    print_log(&log);
                    if let Err(e) = r {
                        if failure.is_none() {
                            failure = Some(format!("step `{}` failed: {e}", job.name));
                            control.cancel();
                        }
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    let now: Vec<String> = jobs
                        .iter()
                        .zip(&state)
                        .filter_map(|(j, s)| match s {
                            Phase::Running(t) => Some(format!("{} ({:.0} s)", j.name, t.elapsed().as_secs_f64())),
                            _ => None,
                        })
                        .collect();
                    println!("    … at {:.0} s, running: {}", t0.elapsed().as_secs_f64(), now.join(", "));
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
        }
    });
    if failure.is_none() {
        // A step that never became ready (a dependency cycle would be a bug in the step table).
        if let Some((j, _)) = jobs.iter().zip(&state).find(|(_, s)| **s == Phase::Waiting) {
            failure = Some(format!("step `{}` never became ready", j.name));
        }
    }
    (timings, failure.map_or(Ok(()), Err))
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Phase {
    Waiting,
    Running(Instant),
    Passed,
    Failed,
}

/// Step `i` may start: its lane is free and its predecessors in the lane and its `after` steps passed.
fn ready(jobs: &[Job], state: &[Phase], i: usize) -> bool {
    let job = &jobs[i];
    let lane_done = jobs[..i].iter().zip(state).all(|(j, s)| j.lane != job.lane || *s == Phase::Passed);
    let after_done =
        job.after.iter().all(|name| jobs.iter().zip(state).all(|(j, s)| j.name != *name || *s == Phase::Passed));
    lane_done && after_done
}

fn print_log(path: &PathBuf) {
    match std::fs::read_to_string(path) {
        Ok(text) => {
            for line in text.lines() {
                println!("{line}");
            }
        }
        Err(e) => println!("    (no log: {}: {e})", path.display()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(name: &'static str, lane: &'static str, after: &'static [&'static str]) -> Job {
        Job { name, what: "", lane, after, priority: Priority::Nice(0) }
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn background_commands_and_their_children_run_under_sched_idle() {
        // Field 41 of /proc/<pid>/stat is the scheduling policy (SCHED_IDLE = 5); `cut` is a child of
        // the shell that `idle` started, so this also shows the policy is inherited.
        let out = idle({
            let mut c = Command::new("sh");
            c.args(["-c", "cut -d' ' -f41 /proc/self/stat"]);
            c
        })
        .output()
        .expect("sh runs");
        assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), libc::SCHED_IDLE.to_string());
        let normal = Command::new("sh").args(["-c", "cut -d' ' -f41 /proc/self/stat"]).output().unwrap();
        assert_eq!(String::from_utf8_lossy(&normal.stdout).trim(), libc::SCHED_OTHER.to_string());
    }

    #[test]
    fn lanes_run_side_by_side_and_wait_for_their_dependencies() {
        let jobs = [job("a1", "a", &[]), job("a2", "a", &[]), job("b1", "b", &[]), job("c1", "c", &["a1", "b1"])];
        let logs = crate::tools::workspace_root().join("target/xtask-schedule-test");
        let order = Mutex::new(Vec::new());
        let (timings, r) = lanes(&jobs, &logs, |name, out| {
            out.line(format!("hello from {name}"));
            order.lock().unwrap().push(format!("{name}<"));
            std::thread::sleep(Duration::from_millis(if name == "b1" { 300 } else { 50 }));
            order.lock().unwrap().push(format!("{name}>"));
            Ok(())
        });
        r.unwrap();
        assert_eq!(timings.len(), 4);
        let order = order.into_inner().unwrap();
        let at = |s: &str| order.iter().position(|o| o == s).unwrap();
        // a and b overlap; a2 follows a1; c1 waits for both a1 and b1.
        assert!(at("b1<") < at("a1>") && at("a1>") < at("a2<"), "{order:?}");
        assert!(at("c1<") > at("b1>") && at("c1<") > at("a1>"), "{order:?}");
        assert_eq!(std::fs::read_to_string(logs.join("c1.log")).unwrap(), "hello from c1\n");
    }

    #[test]
    fn a_step_reports_the_cpu_time_of_its_commands_and_their_children() {
        let jobs = [job("busy", "a", &[]), job("idle", "b", &[])];
        let logs = crate::tools::workspace_root().join("target/xtask-schedule-test-cpu");
        let (timings, r) = lanes(&jobs, &logs, |name, out| {
            let mut c = Command::new("sh");
            // `busy`: a grandchild counts to 300 000 in the shell (≈ 0.7 s of CPU on the Zen 3 EPYC,
            // 0.2 s on the Zen 5 one, however loaded the machine); `idle`: sleeps half a second.
            let script =
                if name == "busy" { "sh -c 'i=0; while [ $i -lt 300000 ]; do i=$((i+1)); done'" } else { "sleep 0.5" };
            c.args(["-c", script]);
            out.run(c)
        });
        r.unwrap();
        let cpu = |n: &str| timings.iter().find(|t| t.0 == n).unwrap().2;
        // The grandchild's CPU time is counted (a machine-independent margin: the count took 0.2 s on
        // the fastest machine yet, the sleeping step's shell a few ms).
        assert!(cpu("busy") > 0.05 && cpu("busy") > 20.0 * cpu("idle"), "{timings:?}");
        assert!(cpu("idle") < 0.1, "{timings:?}");
    }

    #[test]
    fn a_failure_stops_the_running_steps_and_starts_no_more() {
        let jobs = [job("slow", "a", &[]), job("bad", "b", &[]), job("never", "a", &[])];
        let logs = crate::tools::workspace_root().join("target/xtask-schedule-test-fail");
        let t = Instant::now();
        let (timings, r) = lanes(&jobs, &logs, |name, out| match name {
            "slow" => {
                let mut c = Command::new("sleep");
                c.arg("30");
                out.run(c)
            }
            "bad" => {
                std::thread::sleep(Duration::from_millis(200));
                Err("planted".into())
            }
            _ => Ok(()),
        });
        let e = r.unwrap_err();
        assert!(e.contains("`bad`") && e.contains("planted"), "{e}");
        assert!(t.elapsed() < Duration::from_secs(10), "the running `sleep 30` was stopped");
        assert!(timings.iter().all(|(n, ..)| *n != "never"), "{timings:?}");
        assert!(timings.iter().any(|(n, _, _, ok)| *n == "slow" && !ok), "{timings:?}");
    }
}
