//! What the process-level rig tests share.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

/// One real-time run at a time across the whole `rig` binary (emulator, host and HIL double pace
/// themselves in real time, and the tests share two cores with everything else).
static SERIAL: Mutex<()> = Mutex::new(());

/// Hold while a test runs an emulator, a host or the HIL double (a failed test does not poison it).
pub fn lock() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A scratch directory under the system's temporary directory, removed when the test ends.
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// `$TMPDIR/{kind}-{name}-{pid}`, empty.
    pub fn new(kind: &str, name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("{kind}-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    /// A path inside it.
    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
