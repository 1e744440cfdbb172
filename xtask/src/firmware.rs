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

/// Check the firmware's formatting and lints (its own workspace, outside the lab's `fmt`/`clippy` steps).
pub fn lint(tb: &Toolbox, out: &Out) -> Result<(), String> {
    let dir = tools::workspace_root().join("firmware/qube-bridge");
    for args in [&["fmt", "--check"][..], &["clippy", "--release", "--locked", "--", "-D", "warnings"][..]] {
        let mut c = tb.command("cargo");
        c.args(args).current_dir(&dir);
        out.run(c)?;
    }
    Ok(())
}

/// Build the firmware and write its UF2; returns the UF2's path.
pub fn build(tb: &Toolbox, out: &Out) -> Result<PathBuf, String> {
    let dir = tools::workspace_root().join("firmware/qube-bridge");
    // The firmware's own `.cargo/config.toml` (target, linker scripts) applies from its directory.
    let mut c = tb.command("cargo");
    c.args(["build", "--release", "--locked"]).current_dir(&dir);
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
