//! Helpers shared by the command-line tests.
#![allow(dead_code)] // each test file uses a different subset

use std::path::{Path, PathBuf};

use assert_cmd::Command;

/// A test's result: `?` on any error.
pub type TestResult = Result<(), Box<dyn std::error::Error>>;

/// The built `srs-track` binary.
pub fn srs_track() -> Command {
    Command::cargo_bin("srs-track").expect("the srs-track binary is built")
}

/// A path inside the repository.
pub fn repo_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Runs a command that must fail; returns (exit code, stderr).
pub fn failure(cmd: &mut Command) -> (i32, String) {
    let output = cmd.output().expect("the command runs");
    assert!(!output.status.success(), "expected a failure");
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    (output.status.code().unwrap_or(-1), stderr)
}

/// Exactly one non-empty line on stderr, and it starts with `error: `.
pub fn assert_one_error_line(stderr: &str) {
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line on stderr, got {stderr:?}");
    assert!(lines[0].starts_with("error: "), "{stderr:?}");
}
