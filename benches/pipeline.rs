//! The main job's speed against decoding alone, and its memory against clip length.
//!
//! `cargo bench --bench pipeline` (release build). On the bundled 1280×720 H.264
//! sidewinding sample, in one run:
//! - **decode only**: OpenCV's `VideoCapture` reading every frame into our `Frame`;
//! - **whole job**: calibration, tracking, motion, contacts, and the report folder
//!   written (no `--gait` model, whose one-off IK runs beside the tracking);
//!   the ratio of the two frame rates is the figure of merit (≥ 0.7 asked).
//! - **memory**: the job in a child process on the clip and on the clip repeated 10
//!   times (`ffmpeg -f concat -c copy`), each child reporting its own peak resident
//!   memory (`VmHWM`); the ratio long/short (≤ 1.1 asked).
#![allow(clippy::print_stdout, clippy::print_stderr)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use srs_track::config::{FloorLayout, RobotSpec};
use srs_track::report::track::{self as report, ReportContext};
use srs_track::trial::{self, TrialOptions};
use srs_track::video::FrameSource;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn sample_in(trial: &str, name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("samples")
        .join(trial)
        .join(name)
}

fn sample(name: &str) -> PathBuf {
    sample_in("sidewinding", name)
}

fn decode_only(video: &Path) -> Result<(u64, f64)> {
    let start = Instant::now();
    let mut source = FrameSource::open(video)?;
    let mut n = 0;
    while let Some(frame) = source.next_frame()? {
        std::hint::black_box(&frame);
        n += 1;
    }
    Ok((n, start.elapsed().as_secs_f64()))
}

fn whole_job(video: &Path, out: &Path) -> Result<(u64, f64)> {
    let start = Instant::now();
    let dir = video.parent().ok_or("no folder")?;
    let trial_dir = if dir.join("floor.toml").exists() {
        dir.to_path_buf()
    } else {
        sample_in("sidewinding", "")
    };
    let layout = FloorLayout::load(&trial_dir.join("floor.toml"))?;
    let robot = RobotSpec::load(&trial_dir.join("robot.toml"))?;
    let options = TrialOptions {
        freq_hz: Some(if trial_dir.ends_with("helical-rolling") {
            0.5
        } else {
            1.0
        }),
        ..TrialOptions::default()
    };
    let t = trial::run(video, &layout, &robot, &options, |_, _, _, _| Ok(()))?;
    let context = ReportContext {
        layout: &layout,
        robot: &robot,
        gait: Some("sidewinding"),
        prediction: None,
        trial: None,
    };
    let summary = report::summary(&t, &context, false);
    std::fs::create_dir_all(out)?;
    report::write(out, &t, &context, &summary)?;
    Ok((t.frames.len() as u64, start.elapsed().as_secs_f64()))
}

fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn child_peak(video: &Path, out: &Path) -> Result<(u64, u64)> {
    let exe = std::env::current_exe()?;
    let output = Command::new(exe)
        .arg("--memory-child")
        .arg(video)
        .arg(out)
        .output()?;
    let text = String::from_utf8_lossy(&output.stdout);
    let mut it = text.split_whitespace();
    let frames = it.next().ok_or("child said nothing")?.parse()?;
    let kib = it.next().ok_or("child gave no memory")?.parse()?;
    Ok((frames, kib))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--memory-child") {
        let (video, out) = (PathBuf::from(&args[i + 1]), PathBuf::from(&args[i + 2]));
        let (frames, _) = whole_job(&video, &out)?;
        println!("{frames} {}", peak_rss_kib().unwrap_or(0));
        return Ok(());
    }
    let video = sample("video.mp4");
    let dir = tempfile::tempdir()?;
    for trial in ["helical-rolling", "sidewinding"] {
        let video = sample_in(trial, "video.mp4");
        // Warm the file cache and the code once, then measure each three times,
        // interleaved, keeping the fastest of each.
        decode_only(&video)?;
        let mut decode = f64::INFINITY;
        let mut job = f64::INFINITY;
        let mut frames = 0;
        for _ in 0..3 {
            let (n, t) = decode_only(&video)?;
            decode = decode.min(t);
            frames = n;
            let (_, t) = whole_job(&video, &dir.path().join("report"))?;
            job = job.min(t);
        }
        let (decode_fps, job_fps) = (frames as f64 / decode, frames as f64 / job);
        println!(
            "pipeline {trial}: {frames} frames 1280x720 H.264: decode only {decode_fps:.1} fps, whole job {job_fps:.1} fps, ratio {:.2}",
            job_fps / decode_fps
        );
    }

    let list = dir.path().join("list.txt");
    let line = format!("file '{}'\n", video.display());
    std::fs::write(&list, line.repeat(10))?;
    let long = dir.path().join("long.mp4");
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "concat", "-safe", "0", "-i"])
        .arg(&list)
        .args(["-c", "copy"])
        .arg(&long)
        .status()?;
    if !status.success() {
        return Err("ffmpeg could not build the 10x clip".into());
    }
    // Steady state: the 10x clip (its loop seams make the tracker start over).
    let (n, decode) = decode_only(&long)?;
    let (_, job) = whole_job(&long, &dir.path().join("long-report"))?;
    println!(
        "pipeline sidewinding x10: {n} frames: decode only {:.1} fps, whole job {:.1} fps, ratio {:.2}",
        n as f64 / decode,
        n as f64 / job,
        decode / job
    );
    let (n1, short_kib) = child_peak(&video, &dir.path().join("short"))?;
    let (n10, long_kib) = child_peak(&long, &dir.path().join("long"))?;
    println!(
        "memory: peak RSS {} MiB over {n1} frames, {} MiB over {n10} frames, ratio {:.3}",
        short_kib / 1024,
        long_kib / 1024,
        long_kib as f64 / short_kib.max(1) as f64
    );
    Ok(())
}
