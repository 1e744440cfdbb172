//! Command-line interface: one module per subcommand.

mod bench;
mod bench_rig;
mod bench_sim;
mod collect;
mod common;
mod delan_io;
mod emulate;
mod eval;
mod learn;
mod model_file;
mod params;
mod ports;
mod probe;
mod record;
mod rig;
mod simulate;
mod swingup;
mod sysid;
mod table1;
mod train;

use crate::error::CliResult;
use clap::{Parser, Subcommand};

/// DeLaN Lab on the desktop and the real rig. Without a subcommand, `--device PATH` runs swing-up and
/// balance on a rig (README: "Running on the real rig").
#[derive(Debug, Parser)]
#[command(name = "lab-native", version, about, long_about = None)]
#[command(args_conflicts_with_subcommands = true, arg_required_else_help = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    rig: rig::Args,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print a system's default plant parameters.
    Params(params::Args),
    /// Simulate a system and write the trajectory in the dataset format.
    Simulate(simulate::Args),
    /// Swing-up-and-balance trials on the simulated rig (success rate, time to balance, orbits).
    Swingup(swingup::Args),
    /// Measure simulator throughput (simulated seconds per wall second).
    #[command(hide = true)]
    BenchSim(bench_sim::Args),
    /// Emulate a bridge on a pseudo-terminal (the device side of docs/serial-protocol.md).
    Emulate(emulate::Args),
    /// List candidate serial ports for a bridge, with permission and ModemManager hints.
    Ports(ports::Args),
    /// Handshake with a bridge and stream with the amplifier off: a bring-up check, never drives.
    Probe(probe::Args),
    /// Collect training data on the rig: calibrate, run a policy (swingup or excite), record every period.
    Record(record::Args),
    /// Time the rig loop against the emulator (BENCHMARKS.md "Rig loop timing").
    #[command(hide = true)]
    BenchRig(bench_rig::Args),
    /// Fit the system-identification baseline (known structure, inertial parameters and friction by least squares).
    Sysid(sysid::Args),
    /// Record exploration data (the energy controller with the analytic model, command noise, the
    /// sensor pipeline) in the dataset format, as the paper's training data.
    Collect(collect::Args),
    /// DeLaN training throughput and single-state evaluation time.
    Bench(bench::Args),
    /// Train a DeLaN model on a data set.
    Train(train::Args),
    /// Evaluate a model (analytic or a model file) on a data set.
    Eval(eval::Args),
    /// The whole learning loop on the simulated rig: record, train, judge with the quality gate,
    /// optionally swing up; `--seeds` gives the spread over seeds.
    Learn(learn::Args),
    /// Reproduce the paper's Table I and Figs. 3–5: data, SysID, DeLaN, nMSE and swing-up trials on
    /// both systems and plants.
    Table1(table1::Args),
}

/// Parse the command line and run the command.
pub fn run() -> CliResult {
    let cli = Cli::parse();
    let Some(command) = cli.command else { return rig::run(cli.rig) };
    if !drives_a_link(&command) {
        die_quietly_on_a_closed_pipe();
    }
    match command {
        Command::Params(a) => params::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Swingup(a) => swingup::run(a),
        Command::BenchSim(a) => bench_sim::run(a),
        Command::Emulate(a) => emulate::run(a),
        Command::Ports(a) => ports::run(a),
        Command::Probe(a) => probe::run(a),
        Command::Record(a) => record::run(a),
        Command::BenchRig(a) => bench_rig::run(a),
        Command::Sysid(a) => sysid::run(a),
        Command::Collect(a) => collect::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Train(a) => train::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Learn(a) => learn::run(a),
        Command::Table1(a) => table1::run(a),
    }
}

/// Whether `command` opens a bridge link (or serves one): those keep Rust's handling of a closed
/// output pipe (`SIGPIPE` ignored: the write fails, and the report says so — `rig::print_json_report`;
/// a signal would end the process before the drop guard or the panic hook could send 0 V).
fn drives_a_link(command: &Command) -> bool {
    matches!(command, Command::Emulate(_) | Command::Probe(_) | Command::Record(_) | Command::BenchRig(_))
}

/// Let `SIGPIPE` end the process, as it does any Unix tool whose reader went away (`lab-native bench
/// --json | head`): no panic message about a broken pipe, the shell sees the signal.
fn die_quietly_on_a_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: `signal` with `SIG_DFL` only resets this signal's disposition; no handler runs, and no
    // other thread exists yet.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
