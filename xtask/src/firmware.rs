//! `cargo xtask firmware`: build `firmware/qube-bridge` for the RP2040 (`thumbv6m-none-eabi`), write
//! its UF2 next to the ELF and print how much flash and RAM it uses. Also the `firmware` step of
//! `cargo xtask test`.

use crate::schedule::Out;
use crate::tools::{self, Toolbox};
use crate::uf2;
use std::path::PathBuf;

/// The Pico's flash (2 MiB) and the RP2040's SRAM (264 KiB).
const FLASH_BYTES: u64 = 2048 * 1024;
const RAM_BYTES: u64 = 264 * 1024;
const RAM_START: u32 = 0x2000_0000;

/// The firmware's formatting, then its build with clippy's lints as errors — one compilation: cargo
/// runs `clippy-driver` in place of rustc for the firmware crate (`RUSTC_WORKSPACE_WRAPPER`, the
/// mechanism `cargo clippy` itself uses, here for a real build), so the dependencies are compiled once
/// for the UF2 rather than once more in check mode for `cargo clippy` (issue 16, item 7). Writes the
/// UF2 as [`build`] does.
pub fn lint_and_build(tb: &Toolbox, out: &Out) -> Result<PathBuf, String> {
    let dir = tools::workspace_root().join("firmware/qube-bridge");
    let mut fmt = tb.command("cargo");
    fmt.args(["fmt", "--check"]).current_dir(&dir);
    out.run(fmt)?;
    // The firmware's build compiles lab-core as a dependency, whose warnings cargo shows but does not
    // deny: lint lab-core itself for the RP2040's target (code used only by the SIMD kernels, dead
    // there, went unseen once). A target directory of its own: no wait on the workspace's build lock.
    out.line("    clippy -D warnings on lab-core for thumbv6m-none-eabi (no std, the firmware's features):");
    let mut core = tb.command("cargo");
    core.args([
        "clippy",
        "-p",
        "lab-core",
        "--target",
        "thumbv6m-none-eabi",
        "--no-default-features",
        "--features",
        "libm",
        "--locked",
        "--",
        "-D",
        "warnings",
    ])
    .current_dir(tools::workspace_root())
    .env("CARGO_TARGET_DIR", dir.join("target/lab-core-lint"));
    out.run(core)?;
    out.line("    clippy -D warnings through RUSTC_WORKSPACE_WRAPPER=clippy-driver in the release build:");
    build_with(tb, out, tools::with_clippy)
}

/// Build the firmware and write its UF2; returns the UF2's path.
pub fn build(tb: &Toolbox, out: &Out) -> Result<PathBuf, String> {
    build_with(tb, out, |_| {})
}

fn build_with(tb: &Toolbox, out: &Out, setup: impl FnOnce(&mut std::process::Command)) -> Result<PathBuf, String> {
    let dir = tools::workspace_root().join("firmware/qube-bridge");
    // The firmware's own `.cargo/config.toml` (target, linker scripts) applies from its directory.
    let mut c = tb.command("cargo");
    c.args(["build", "--release", "--locked"]).current_dir(&dir);
    setup(&mut c);
    out.run(c)?;
    let elf_path = dir.join("target/thumbv6m-none-eabi/release/qube-bridge");
    let elf = std::fs::read(&elf_path).map_err(|e| format!("{}: {e}", elf_path.display()))?;
    let segments = uf2::load_segments(&elf).map_err(|e| format!("{}: {e}", elf_path.display()))?;
    let image = uf2::to_uf2(&segments, uf2::RP2040_FAMILY_ID).map_err(|e| format!("{}: {e}", elf_path.display()))?;
    let uf2_path = elf_path.with_extension("uf2");
    std::fs::write(&uf2_path, &image).map_err(|e| format!("{}: {e}", uf2_path.display()))?;
    let (flash, ram) = uf2::usage(&segments, RAM_START);
    out.line(format!(
        "    firmware: flash {:.1} KiB of {} KiB ({:.1} %), static RAM {:.1} KiB of {} KiB (+ stack)",
        flash as f64 / 1024.0,
        FLASH_BYTES / 1024,
        100.0 * flash as f64 / FLASH_BYTES as f64,
        ram as f64 / 1024.0,
        RAM_BYTES / 1024
    ));
    out.line(format!(
        "    UF2: {} ({} blocks) — hold BOOTSEL, plug the Pico in, copy it onto RPI-RP2 (docs/rig-setup.md)",
        uf2_path.display(),
        image.len() / 512
    ));
    Ok(uf2_path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The wrapper lints for real: a one-function crate with a clippy warning fails to build, and
    /// builds once the warning is fixed.
    #[test]
    fn the_clippy_wrapper_fails_a_build_with_a_planted_lint() {
        let probe = tools::workspace_root().join("target/xtask-lint-probe");
        std::fs::create_dir_all(probe.join("src")).unwrap();
        std::fs::write(
            probe.join("Cargo.toml"),
            "[package]\nname = \"lint-probe\"\nversion = \"0.0.0\"\nedition = \"2021\"\npublish = false\n\n[workspace]\n",
        )
        .unwrap();
        let build = |body: &str| {
            std::fs::write(
                probe.join("src/lib.rs"),
                format!("//! Probe.\n\n/// Probe.\npub fn probe(v: &[u8]) -> bool {{\n    {body}\n}}\n"),
            )
            .unwrap();
            let mut c = std::process::Command::new(env!("CARGO"));
            c.args(["build", "--offline", "--quiet"]).current_dir(&probe).env("CARGO_TARGET_DIR", probe.join("target"));
            tools::with_clippy(&mut c);
            c.output().unwrap()
        };
        let bad = build("v.len() == 0");
        assert!(!bad.status.success(), "the planted lint passed");
        assert!(
            String::from_utf8_lossy(&bad.stderr).contains("length comparison to zero"),
            "{}",
            String::from_utf8_lossy(&bad.stderr)
        );
        let good = build("v.is_empty()");
        assert!(good.status.success(), "{}", String::from_utf8_lossy(&good.stderr));
    }
}
