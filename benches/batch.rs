//! `srs-track batch` with one job against two: `cargo bench --bench batch`.
//!
//! The same six-row manifest as `tests/batch.rs` (the two bundled clips at three
//! stated frequencies each, with `--gait`, so every trial also runs the gait model),
//! run with `--jobs 1` and `--jobs 2`, each into a folder of its own (so that
//! neither finds the other's model cache); the wall times and their ratio are
//! printed.
#![allow(clippy::print_stdout)]

use std::path::Path;
use std::process::Command;
use std::time::Instant;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn main() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let exe = env!("CARGO_BIN_EXE_srs-track");
    let dir = tempfile::tempdir()?;
    let manifest = dir.path().join("trials.csv");
    let mut text = String::from("video,calib,robot,gait,freq_hz,pressure_bar,label\n");
    for (gait, freqs) in [
        ("sidewinding", [0.5, 1.0, 1.5]),
        ("helical-rolling", [0.25, 0.5, 1.0]),
    ] {
        let d = root.join("samples").join(gait);
        for f in freqs {
            text.push_str(&format!(
                "{},{},{},{gait},{f},3.0,{gait}-{f}\n",
                d.join("video.mp4").display(),
                d.join("floor.toml").display(),
                d.join("robot.toml").display()
            ));
        }
    }
    std::fs::write(&manifest, text)?;
    let mut times = Vec::new();
    for jobs in ["1", "2"] {
        // A folder of its own for each run: the gait model's cache (`.model-cache`)
        // of the first would spare the second its inverse kinematics.
        let out = dir.path().join(format!("out-{jobs}"));
        let start = Instant::now();
        let status = Command::new(exe)
            .arg("batch")
            .arg(&manifest)
            .arg("--out")
            .arg(&out)
            .args(["--jobs", jobs, "--force", "--quiet"])
            .output()?;
        if !status.status.success() {
            return Err(
                format!("batch failed: {}", String::from_utf8_lossy(&status.stderr)).into(),
            );
        }
        times.push(start.elapsed().as_secs_f64());
    }
    println!(
        "batch of 6 trials: --jobs 1 {:.1} s, --jobs 2 {:.1} s, ratio {:.2}",
        times[0],
        times[1],
        times[1] / times[0]
    );
    Ok(())
}
