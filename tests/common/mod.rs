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

/// The ChArUco board's layout (`tests/data/charuco/floor.toml`) with its Y mirrored,
/// written to `dir/board-mirrored.toml`: a left-handed layout, which puts the camera
/// below the floor.
pub fn mirrored_board_layout(dir: &std::path::Path) -> std::io::Result<PathBuf> {
    let board = std::fs::read_to_string(repo_path("tests/data/charuco/floor.toml"))?;
    let mirrored: String = board
        .lines()
        .map(|line| match line.strip_prefix("center = [") {
            Some(rest) => {
                let (x, y) = rest
                    .trim_end_matches(']')
                    .split_once(", ")
                    .unwrap_or(("", ""));
                let y: f64 = y.parse().unwrap_or(f64::NAN);
                format!("center = [{x}, {}]\n", -y)
            }
            None => format!("{line}\n"),
        })
        .collect();
    let layout = dir.join("board-mirrored.toml");
    std::fs::write(&layout, mirrored)?;
    Ok(layout)
}

/// The main job on the bundled sample `name` (`samples/NAME`) at `freq_hz`, with the
/// other options `options` sets.
pub fn run_sample(
    name: &str,
    freq_hz: f64,
    options: impl FnOnce(&mut srs_track::trial::TrialOptions),
) -> Result<srs_track::trial::Trial, Box<dyn std::error::Error>> {
    let dir = repo_path(&format!("samples/{name}"));
    let layout = srs_track::config::FloorLayout::load(&dir.join("floor.toml"))?;
    let robot = srs_track::config::RobotSpec::load(&dir.join("robot.toml"))?;
    let mut o = srs_track::trial::TrialOptions {
        freq_hz: Some(freq_hz),
        ..Default::default()
    };
    options(&mut o);
    Ok(srs_track::trial::run(
        &dir.join("video.mp4"),
        &layout,
        &robot,
        &o,
        |_, _, _, _| Ok(()),
    )?)
}
