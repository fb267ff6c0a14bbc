//! Load: a batch of 50 trials with `--jobs` at the core count (`cargo bench --bench
//! load`). Every report must be whole and equal to the same trial run alone, and the
//! peak memory of any process of the batch must stay that of one trial.
//!
//! The 50 rows are the two bundled clips, 25 times each, at their gait's frequency,
//! with `--gait` (so every trial also runs the gait model) and pressures 0.5 to 2.9
//! bar. Peak memory is `getrusage(RUSAGE_CHILDREN)`'s `ru_maxrss`: the largest
//! resident set of any finished descendant (the batch and its trials).
#![allow(clippy::print_stdout)]

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use nix::sys::resource::{getrusage, UsageWho};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

const TRIALS: usize = 50;

fn peak_rss_mib() -> Result<f64> {
    // ru_maxrss is in KiB on Linux.
    Ok(getrusage(UsageWho::RUSAGE_CHILDREN)?.max_rss() as f64 / 1024.0)
}

fn summary(path: &Path) -> Result<serde_json::Value> {
    Ok(serde_json::from_str(&std::fs::read_to_string(path)?)?)
}

fn main() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let exe = env!("CARGO_BIN_EXE_srs-track");
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let dir = tempfile::tempdir()?;
    let clips = [("sidewinding", 1.0), ("helical-rolling", 0.5)];

    // Each clip alone: the reference report and one trial's peak memory.
    let mut single_s = Vec::new();
    for (gait, freq) in clips {
        let d = root.join("samples").join(gait);
        let start = Instant::now();
        let out = Command::new(exe)
            .arg(d.join("video.mp4"))
            .arg("--calib")
            .arg(d.join("floor.toml"))
            .arg("--robot")
            .arg(d.join("robot.toml"))
            .args(["--gait", gait, "--freq", &freq.to_string(), "--quiet"])
            .args(["--label", "alone", "--pressure", "1"])
            .arg("--out")
            .arg(dir.path().join(format!("alone-{gait}")))
            .output()?;
        if !out.status.success() {
            return Err(format!("{gait}: {}", String::from_utf8_lossy(&out.stderr)).into());
        }
        single_s.push(start.elapsed().as_secs_f64());
    }
    let one_trial_mib = peak_rss_mib()?;

    let manifest = dir.path().join("trials.csv");
    let mut text = String::from("video,calib,robot,gait,freq_hz,pressure_bar,label\n");
    for k in 0..TRIALS {
        let (gait, freq) = clips[k % 2];
        let d = root.join("samples").join(gait);
        text.push_str(&format!(
            "{},{},{},{gait},{freq},{:.1},{gait}-{k:02}\n",
            d.join("video.mp4").display(),
            d.join("floor.toml").display(),
            d.join("robot.toml").display(),
            0.5 + 0.1 * (k / 2) as f64
        ));
    }
    std::fs::write(&manifest, text)?;
    let out = dir.path().join("batch");
    let start = Instant::now();
    let run = Command::new(exe)
        .arg("batch")
        .arg(&manifest)
        .arg("--out")
        .arg(&out)
        .args(["--jobs", &jobs.to_string(), "--quiet"])
        .output()?;
    let batch_s = start.elapsed().as_secs_f64();
    if !run.status.success() {
        return Err(format!("batch failed: {}", String::from_utf8_lossy(&run.stderr)).into());
    }
    let batch_mib = peak_rss_mib()?;

    // Every report whole, and its numbers those of the trial run alone.
    let mut checked = 0;
    for k in 0..TRIALS {
        let (gait, _) = clips[k % 2];
        let folder = out.join(format!("{gait}-{k:02}"));
        for name in srs_track::report::track::TRACK_FILES {
            if name != "overlay.mp4" && !folder.join(name).is_file() {
                return Err(format!("{}: {name} missing", folder.display()).into());
            }
        }
        let got = summary(&folder.join("summary.json"))?;
        let alone = summary(&dir.path().join(format!("alone-{gait}/summary.json")))?;
        for key in ["velocity", "displacement", "contacts", "tracking"] {
            if got[key] != alone[key] {
                return Err(format!("{gait}-{k:02}: {key} differs from the trial alone").into());
            }
        }
        checked += 1;
    }
    let table = std::fs::read_to_string(out.join("table.md"))?;
    // The n column of the by-gait table.
    let rows_n: usize = table
        .lines()
        .filter_map(|l| l.split('|').nth(5))
        .filter_map(|c| c.trim().parse::<usize>().ok())
        .sum();
    println!(
        "load: {TRIALS} trials, --jobs {jobs}: {batch_s:.1} s ({:.2} s a trial; alone {:.1} s and {:.1} s); {checked} reports whole and equal to the trial alone; table.md's n adds up to {rows_n}",
        batch_s / TRIALS as f64,
        single_s[0],
        single_s[1],
    );
    println!(
        "peak memory: one trial {one_trial_mib:.0} MiB, any process of the 50-trial batch {batch_mib:.0} MiB (ratio {:.2})",
        batch_mib / one_trial_mib
    );
    if rows_n != TRIALS {
        return Err(format!("table.md counts {rows_n} trials, not {TRIALS}").into());
    }
    if batch_mib > 1.1 * one_trial_mib {
        return Err("the batch's peak memory grew beyond one trial's".into());
    }
    Ok(())
}
