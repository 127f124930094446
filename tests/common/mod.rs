//! Helpers shared by the integration tests that drive the real binary.
#![allow(dead_code)] // each test crate uses a subset

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `sfa-icac` binary (Mesa's device-select layer silenced).
pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sfa-icac"));
    c.env("NODEVICE_SELECT", "1");
    c
}

/// `configs/smoke.toml`.
pub fn smoke_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/smoke.toml")
}

/// Runs `c`, asserts success (printing stdout and stderr otherwise) and returns stdout.
pub fn run_ok(c: &mut Command) -> String {
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "{:?} failed:\nstdout:\n{}\nstderr:\n{}",
        c,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}
