//! Project automation for DeLaN Lab — the README's two commands and their helpers.
//!
//! * `cargo xtask serve [--port 8080]` — build the browser lab and serve it at `http://127.0.0.1:8080`.
//! * `cargo xtask test [--only a,b] [--skip a,b] [--serial] [--list]` — every check CI runs: lanes of
//!   steps side by side ([`schedule`]), or one step at a time with `--serial`.
//! * `cargo xtask install` — only install the pinned tools the other commands need.
//! * `cargo xtask firmware` — build `firmware/qube-bridge` for the RP2040 and write its UF2.
//! * `cargo xtask bench [--quick]` — every benchmark, side by side with the JAX anchor (not a test).
//! * `cargo xtask reproduce [--seed N]` — the paper's Table I and Figs. 3–5 (`lab-native table1`), with
//!   the figures copied into `docs/img/table1/` for `docs/reproduction.md`.
//!
//! Each command first installs what it lacks, at pinned versions (see [`tools`]), skipping what is
//! already there, and says what it is doing. Only `std` is used so this crate builds in seconds.

mod bench;
mod checks;
mod firmware;
mod layers;
mod schedule;
mod tools;
mod uf2;

use std::process::ExitCode;
use std::time::Instant;

fn usage() -> &'static str {
    "usage: cargo xtask <command>\n\n\
     commands:\n  \
     serve [--port N]              build the lab and serve it at http://127.0.0.1:N (default 8080)\n  \
     dist [--out DIR]              a static folder for any static host (default target/dist)\n  \
     test [--only S,..] [--skip S,..] [--serial] [--list]\n                                run every check (the README's test command; .ci/run calls it)\n  \
     install                       install the pinned tools only\n  \
     firmware                      build the QUBE bridge firmware (RP2040) and write its UF2\n  \
     bench [--quick]               every benchmark, beside the JAX anchor, into target/bench/summary.json\n  \
     reproduce [--seed N]          the paper's Table I and Figs. 3-5 into target/table1 and docs/img/table1\n"
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(cmd) = args.first() else {
        eprint!("{}", usage());
        return ExitCode::from(2);
    };
    let rest = &args[1..];
    let result = match cmd.as_str() {
        "serve" => serve(rest),
        "dist" => dist(rest),
        "test" => checks::run(rest),
        "install" => install(),
        "bench" => bench::run(rest),
        "firmware" => firmware_cmd(rest),
        "reproduce" => reproduce(rest),
        "-h" | "--help" | "help" => {
            print!("{}", usage());
            Ok(())
        }
        other => Err(format!("unknown command `{other}`\n\n{}", usage())),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn firmware_cmd(args: &[String]) -> Result<(), String> {
    if let Some(a) = args.first() {
        return Err(format!("firmware: unknown argument `{a}`"));
    }
    let mut tb = tools::Toolbox::new()?;
    tb.ensure(&[tools::Need::FirmwareTarget])?;
    tb.report();
    firmware::build(&tb, &schedule::Out::terminal()).map(|_| ())
}

fn install() -> Result<(), String> {
    let mut tb = tools::Toolbox::new()?;
    tb.ensure(&tools::Need::all())?;
    tb.report();
    Ok(())
}

fn serve(args: &[String]) -> Result<(), String> {
    let mut port = "8080".to_string();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--port" => port = it.next().ok_or("--port needs a value")?.clone(),
            other => return Err(format!("serve: unknown argument `{other}`")),
        }
    }
    let started = Instant::now();
    let mut tb = tools::Toolbox::new()?;
    tb.ensure(&[tools::Need::WasmTarget, tools::Need::WasmBindgen, tools::Need::Trunk])?;
    tb.report();
    println!("==> building and serving the lab at http://127.0.0.1:{port}/ (Ctrl-C to stop; first build takes a few minutes)");
    println!("    prepared in {:.0} s", started.elapsed().as_secs_f64());
    let status = tb
        .command("trunk")
        .args(["serve", "--release", "--locked", "--address", "127.0.0.1", "--port", &port])
        .current_dir(tools::workspace_root())
        .status()
        .map_err(|e| format!("cannot run trunk: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("trunk serve exited with {status}"))
    }
}

/// `cargo xtask dist [--out DIR]`: a static folder any static host serves as it is (relative paths,
/// no server logic): the release build with `--public-url ./`, plus a `README.txt` for the host.
fn dist(args: &[String]) -> Result<(), String> {
    let root = tools::workspace_root();
    let mut out = root.join("target/dist");
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = std::path::PathBuf::from(it.next().ok_or("--out needs a folder")?),
            other => return Err(format!("dist: unknown argument `{other}`")),
        }
    }
    let mut tb = tools::Toolbox::new()?;
    tb.ensure(&[tools::Need::WasmTarget, tools::Need::WasmBindgen, tools::Need::Trunk])?;
    tb.report();
    let status = tb
        .command("trunk")
        .args(["build", "--release", "--locked", "--public-url", "./", "--dist"])
        .arg(&out)
        .current_dir(&root)
        .status()
        .map_err(|e| format!("cannot run trunk: {e}"))?;
    if !status.success() {
        return Err(format!("trunk build exited with {status}"));
    }
    let readme = "DeLaN Lab, static build (cargo xtask dist).\n\n\
        Copy this folder as it is to any static web host (a university web server, GitHub Pages, an S3 bucket):\n\
        every path is relative and there is no server logic. Serve the .wasm files as application/wasm\n\
        (every current web server does). Training runs in two Web Workers that exchange gradients by\n\
        messages: no special headers (COOP/COEP) are needed.\n\
        To try it locally: python3 -m http.server -d . 8080, then open http://127.0.0.1:8080/\n";
    std::fs::write(out.join("README.txt"), readme).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut bytes = 0u64;
    for e in std::fs::read_dir(&out).map_err(|e| e.to_string())?.flatten() {
        bytes += e.metadata().map(|m| m.len()).unwrap_or(0);
    }
    println!("==> {} ({:.1} MB): copy it to any static host", out.display(), bytes as f64 / 1e6);
    Ok(())
}

/// `lab-native table1 --out-dir target/table1` in release, then the PNGs and the markdown tables
/// into `docs/img/table1/` (the CSVs, tens of MB, stay in `target/`).
fn reproduce(args: &[String]) -> Result<(), String> {
    let mut seed = "0".to_string();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--seed" => seed = it.next().ok_or("--seed needs a value")?.clone(),
            other => return Err(format!("reproduce: unknown argument `{other}`")),
        }
    }
    let root = tools::workspace_root();
    let out = root.join("target").join("table1");
    let docs = root.join("docs").join("img").join("table1");
    println!(
        "==> lab-native table1 --seed {seed} --out-dir {} (about 1.5 min on 2 cores after the build)",
        out.display()
    );
    let status = std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["run", "--release", "--locked", "-p", "lab-native", "--", "table1", "--seed", &seed, "--out-dir"])
        .arg(&out)
        .current_dir(&root)
        .status()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if !status.success() {
        return Err(format!("lab-native table1 exited with {status}"));
    }
    std::fs::create_dir_all(&docs).map_err(|e| format!("cannot create {}: {e}", docs.display()))?;
    let entries = std::fs::read_dir(&out).map_err(|e| format!("cannot read {}: {e}", out.display()))?;
    let mut copied = 0;
    for entry in entries.flatten() {
        let path = entry.path();
        let keep = matches!(path.extension().and_then(|e| e.to_str()), Some("png" | "md"));
        if keep {
            let to = docs.join(entry.file_name());
            std::fs::copy(&path, &to)
                .map_err(|e| format!("cannot copy {} to {}: {e}", path.display(), to.display()))?;
            copied += 1;
        }
    }
    println!("==> copied {copied} figures and tables to {}", docs.display());
    Ok(())
}
