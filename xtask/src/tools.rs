//! Pinned tools and how to get them: each [`Need`] is checked first and installed only if missing or
//! at the wrong version.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The `wasm-bindgen` crate is pinned to exactly this version in `Cargo.toml`; the CLI must match.
pub const WASM_BINDGEN_VERSION: &str = "0.2.130";
/// `wasm-pack` for `wasm-pack test --node`.
pub const WASM_PACK_VERSION: &str = "0.15.1";
/// Trunk for the web build (0.22 needs a newer rustc).
pub const TRUNK_VERSION: &str = "0.21.14";
/// Lowest Node.js major version the browser tests run on.
pub const NODE_MIN_MAJOR: u32 = 18;

/// Something a command needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Need {
    /// The `wasm32-unknown-unknown` rustup target.
    WasmTarget,
    /// The RP2040's target `thumbv6m-none-eabi`: the bridge firmware and the bare-metal no-std proof.
    FirmwareTarget,
    /// `wasm-bindgen` and `wasm-bindgen-test-runner` at [`WASM_BINDGEN_VERSION`].
    WasmBindgen,
    /// `wasm-pack` at [`WASM_PACK_VERSION`].
    WasmPack,
    /// `trunk` at [`TRUNK_VERSION`].
    Trunk,
    /// Debian's `chromium`.
    Chromium,
    /// Node.js and npm.
    Node,
    /// `playwright-core` in `tests/e2e/node_modules`, as locked in `tests/e2e/package-lock.json`.
    Playwright,
}

impl Need {
    /// Everything, in install order.
    pub fn all() -> Vec<Need> {
        use Need::*;
        vec![WasmTarget, FirmwareTarget, WasmBindgen, WasmPack, Trunk, Node, Chromium, Playwright]
    }
}

/// Make `cargo` compile its workspace members through `clippy-driver` with `-D warnings` (how
/// `cargo clippy -- -D warnings` passes its arguments to the driver), in a real build: the build
/// lints what it compiles, so the dependencies are not compiled once more in check mode for `cargo
/// clippy` (issue 16, item 7). Cargo counts the wrapper in its fingerprints: every later cargo command
/// that should reuse the build must go through here too.
pub fn with_clippy(cargo: &mut Command) {
    cargo
        .env("RUSTC_WORKSPACE_WRAPPER", "clippy-driver")
        .env("CLIPPY_ARGS", "-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__");
}

/// The workspace root (the parent of this crate's directory).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask lives in the workspace").to_path_buf()
}

/// Where cargo installs binaries.
fn cargo_bin_dir() -> PathBuf {
    if let Some(home) = std::env::var_os("CARGO_HOME") {
        return PathBuf::from(home).join("bin");
    }
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("."));
    home.join(".cargo").join("bin")
}

/// Tool state and an install log for the summary.
pub struct Toolbox {
    path_env: std::ffi::OsString,
    /// `(what, seconds)` of every install that ran.
    pub installs: Vec<(String, f64)>,
    /// Optional things that could not be had (with the reason).
    pub missing_optional: Vec<String>,
}

impl Toolbox {
    /// A toolbox whose child processes see cargo's bin directory on `PATH`.
    pub fn new() -> Result<Self, String> {
        let mut paths = vec![cargo_bin_dir()];
        if let Some(p) = std::env::var_os("PATH") {
            paths.extend(std::env::split_paths(&p));
        }
        let path_env = std::env::join_paths(paths).map_err(|e| format!("bad PATH: {e}"))?;
        Ok(Self { path_env, installs: Vec::new(), missing_optional: Vec::new() })
    }

    /// A command with the toolbox's `PATH`.
    pub fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("PATH", &self.path_env);
        c
    }

    fn output_of(&self, program: &str, args: &[&str]) -> Option<String> {
        let out = self.command(program).args(args).output().ok()?;
        if !out.status.success() {
            return None;
        }
        let mut s = String::from_utf8_lossy(&out.stdout).into_owned();
        s.push_str(&String::from_utf8_lossy(&out.stderr));
        Some(s)
    }

    fn run_install(&mut self, what: &str, program: &str, args: &[&str], cwd: Option<&Path>) -> Result<(), String> {
        println!("==> installing {what}: {program} {}", args.join(" "));
        let t = Instant::now();
        let mut c = self.command(program);
        c.args(args);
        if let Some(d) = cwd {
            c.current_dir(d);
        }
        let status = c.status().map_err(|e| format!("cannot run {program}: {e}"))?;
        if !status.success() {
            return Err(format!("installing {what} failed ({program} exited with {status})"));
        }
        let secs = t.elapsed().as_secs_f64();
        println!("    installed {what} in {secs:.0} s");
        self.installs.push((what.to_string(), secs));
        Ok(())
    }

    /// Install a crate's binaries: a prebuilt release through `cargo binstall` when the user has it
    /// (seconds, where the machine can reach the release downloads), else `cargo install` from source.
    fn cargo_tool(&mut self, what: &str, krate: &str, version: &str, locked: bool) -> Result<(), String> {
        if self.output_of("cargo-binstall", &["-V"]).is_some() {
            let spec = format!("{krate}@{version}");
            let args = ["binstall", "--no-confirm", "--force", "--disable-strategies", "compile", spec.as_str()];
            match self.run_install(&format!("{what}, prebuilt (cargo binstall)"), "cargo", &args, None) {
                Ok(()) => return Ok(()),
                Err(e) => println!("    {e}; building from source instead"),
            }
        }
        let mut args = vec!["install"];
        if locked {
            args.push("--locked");
        }
        args.extend(["--force", krate, "--version", version]);
        self.run_install(&format!("{what}, from source"), "cargo", &args, None)
    }

    fn has_version(&self, program: &str, version: &str) -> bool {
        self.output_of(program, &["--version"]).is_some_and(|s| s.split_whitespace().any(|w| w == version))
    }

    /// Make sure every need is met, installing what is missing.
    pub fn ensure(&mut self, needs: &[Need]) -> Result<&mut Self, String> {
        for need in needs {
            self.ensure_one(*need)?;
        }
        Ok(self)
    }

    fn installed_targets(&self) -> String {
        self.output_of("rustup", &["target", "list", "--installed"]).unwrap_or_default()
    }

    fn ensure_one(&mut self, need: Need) -> Result<(), String> {
        match need {
            Need::WasmTarget => {
                if !self.installed_targets().lines().any(|l| l.trim() == "wasm32-unknown-unknown") {
                    self.run_install(
                        "the wasm32 target",
                        "rustup",
                        &["target", "add", "wasm32-unknown-unknown"],
                        None,
                    )?;
                } else {
                    println!("    ok: rustup target wasm32-unknown-unknown");
                }
            }
            Need::FirmwareTarget => {
                if self.installed_targets().lines().any(|l| l.trim() == "thumbv6m-none-eabi") {
                    println!("    ok: rustup target thumbv6m-none-eabi");
                } else {
                    self.run_install(
                        "the thumbv6m-none-eabi target (RP2040)",
                        "rustup",
                        &["target", "add", "thumbv6m-none-eabi"],
                        None,
                    )?;
                }
            }
            Need::WasmBindgen => {
                if self.has_version("wasm-bindgen", WASM_BINDGEN_VERSION)
                    && self.has_version("wasm-bindgen-test-runner", WASM_BINDGEN_VERSION)
                {
                    println!("    ok: wasm-bindgen-cli {WASM_BINDGEN_VERSION}");
                } else {
                    // Not --locked: the CLI's own lock file pins a crate version the registry no longer has.
                    self.cargo_tool(
                        &format!("wasm-bindgen-cli {WASM_BINDGEN_VERSION} (about 4 min from source)"),
                        "wasm-bindgen-cli",
                        WASM_BINDGEN_VERSION,
                        false,
                    )?;
                }
            }
            Need::WasmPack => {
                if self.has_version("wasm-pack", WASM_PACK_VERSION) {
                    println!("    ok: wasm-pack {WASM_PACK_VERSION}");
                } else {
                    self.cargo_tool(
                        &format!("wasm-pack {WASM_PACK_VERSION} (about 3 min from source)"),
                        "wasm-pack",
                        WASM_PACK_VERSION,
                        true,
                    )?;
                }
            }
            Need::Trunk => {
                if self.has_version("trunk", TRUNK_VERSION) {
                    println!("    ok: trunk {TRUNK_VERSION}");
                } else {
                    self.cargo_tool(
                        &format!("trunk {TRUNK_VERSION} (about 10 min from source)"),
                        "trunk",
                        TRUNK_VERSION,
                        true,
                    )?;
                }
            }
            Need::Node => {
                let major = self.output_of("node", &["--version"]).and_then(|v| {
                    v.trim().trim_start_matches('v').split('.').next().and_then(|m| m.parse::<u32>().ok())
                });
                match major {
                    Some(m) if m >= NODE_MIN_MAJOR && self.output_of("npm", &["--version"]).is_some() => {
                        println!("    ok: node v{m} and npm");
                    }
                    _ => {
                        self.apt_install(&["nodejs", "npm"])?;
                    }
                }
            }
            Need::Chromium => {
                if Path::new(&chromium_path()).exists() {
                    println!("    ok: chromium at {}", chromium_path());
                } else {
                    self.apt_install(&["chromium"])?;
                }
            }
            Need::Playwright => {
                let e2e = workspace_root().join("tests").join("e2e");
                let want = locked_playwright_version(&e2e)?;
                let have = std::fs::read_to_string(e2e.join("node_modules/playwright-core/package.json"))
                    .ok()
                    .and_then(|s| json_string_field(&s, "version"));
                if have.as_deref() == Some(want.as_str()) {
                    println!("    ok: playwright-core {want}");
                } else {
                    self.run_install(
                        &format!("playwright-core {want} (npm ci, no browser download)"),
                        "npm",
                        &["ci", "--no-audit", "--no-fund"],
                        Some(&e2e),
                    )?;
                }
            }
        }
        Ok(())
    }

    fn apt_install(&mut self, packages: &[&str]) -> Result<(), String> {
        let is_root = self.output_of("id", &["-u"]).is_some_and(|s| s.trim() == "0");
        let (prog, pre): (&str, Vec<&str>) =
            if is_root { ("apt-get", vec![]) } else { ("sudo", vec!["-n", "apt-get"]) };
        let mut update = pre.clone();
        update.push("update");
        let mut install = pre;
        install.extend(["install", "-y", "--no-install-recommends"]);
        install.extend(packages);
        let what = format!("Debian packages {}", packages.join(" "));
        self.run_install(&format!("{what} (apt-get update)"), prog, &update, None)
            .and_then(|()| self.run_install(&what, prog, &install, None))
            .map_err(|e| format!("{e}\n    (install them yourself: sudo apt-get install {})", packages.join(" ")))
    }

    /// Print what was installed and how long it took.
    pub fn report(&self) {
        if self.installs.is_empty() {
            println!("==> tools: everything was already installed");
        } else {
            let total: f64 = self.installs.iter().map(|(_, s)| s).sum();
            println!("==> tools installed in {total:.0} s:");
            for (what, s) in &self.installs {
                println!("    {s:>6.0} s  {what}");
            }
        }
    }
}

/// The Chromium binary the browser tests drive (`$CHROMIUM` or Debian's `/usr/bin/chromium`).
pub fn chromium_path() -> String {
    std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".to_string())
}

fn locked_playwright_version(e2e: &Path) -> Result<String, String> {
    let lock_path = e2e.join("package-lock.json");
    let lock = std::fs::read_to_string(&lock_path).map_err(|e| format!("{}: {e}", lock_path.display()))?;
    let at = lock
        .find("\"node_modules/playwright-core\"")
        .ok_or_else(|| format!("{}: no node_modules/playwright-core entry", lock_path.display()))?;
    json_string_field(&lock[at..], "version")
        .ok_or_else(|| format!("{}: playwright-core has no version", lock_path.display()))
}

/// The first `"field": "value"` string in `text` (enough for package.json / package-lock.json).
pub fn json_string_field(text: &str, field: &str) -> Option<String> {
    let key = format!("\"{field}\"");
    let at = text.find(&key)? + key.len();
    let rest = text[at..].trim_start().strip_prefix(':')?.trim_start().strip_prefix('"')?;
    Some(rest[..rest.find('"')?].to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_field_is_found() {
        assert_eq!(
            json_string_field("{ \"name\": \"x\", \"version\" : \"1.2.3\" }", "version").as_deref(),
            Some("1.2.3")
        );
        assert_eq!(json_string_field("{}", "version"), None);
    }

    #[test]
    fn pinned_wasm_bindgen_matches_the_workspace_and_the_lock_file() {
        let root = workspace_root();
        let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
        assert!(
            manifest.contains(&format!("wasm-bindgen = \"={WASM_BINDGEN_VERSION}\"")),
            "Cargo.toml must pin wasm-bindgen to ={WASM_BINDGEN_VERSION}"
        );
        let lock = std::fs::read_to_string(root.join("Cargo.lock")).unwrap();
        assert!(
            lock.contains(&format!("name = \"wasm-bindgen\"\nversion = \"{WASM_BINDGEN_VERSION}\"")),
            "Cargo.lock must resolve wasm-bindgen {WASM_BINDGEN_VERSION}"
        );
        let trunk = std::fs::read_to_string(root.join("Trunk.toml")).unwrap();
        assert!(trunk.contains(&format!("wasm_bindgen = \"{WASM_BINDGEN_VERSION}\"")));
        assert!(trunk.contains(&format!("trunk-version = \"{TRUNK_VERSION}\"")));
    }
}
