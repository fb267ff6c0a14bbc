//! A run killed in the middle (SIGINT, SIGTERM, SIGKILL) leaves the old report or none,
//! never a torn one; Ctrl-C and SIGTERM stop it cleanly with one `error:` line.

#![allow(clippy::print_stderr)] // each run says what it found (with --nocapture)

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{repo_path, TestResult};

const SAMPLE: &str = "samples/helical-rolling";

fn sample(name: &str) -> String {
    repo_path(&format!("{SAMPLE}/{name}")).display().to_string()
}

/// The main job on 2 s of the sample, with its overlay, labelled `label`.
fn main_job(label: &str, out: &Path) -> Command {
    let mut cmd = Command::new(assert_cmd::cargo::cargo_bin("srs-track"));
    cmd.args([&sample("video.mp4"), "--calib", &sample("floor.toml")])
        .args(["--freq", "0.5", "--end", "2", "--overlay", "--quiet"])
        .args(["--label", label])
        .arg("--out")
        .arg(out)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    cmd
}

/// Every file of a folder (name → bytes); `None` when the folder is not there.
fn contents(dir: &Path) -> Option<BTreeMap<String, Vec<u8>>> {
    let entries = std::fs::read_dir(dir).ok()?;
    let mut files = BTreeMap::new();
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        files.insert(name, std::fs::read(e.path()).unwrap_or_default());
    }
    Some(files)
}

/// Hidden staging folders beside `out`.
fn leftovers(parent: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(parent)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with('.'))
                })
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_killed_run_leaves_the_old_report_or_none() -> TestResult {
    let dir = tempfile::tempdir()?;
    // The two whole reports a folder may hold: the old one and the new one.
    let old_dir = dir.path().join("old");
    let new_dir = dir.path().join("new");
    assert!(main_job("old", &old_dir).status()?.success());
    let started = Instant::now();
    assert!(main_job("new", &new_dir).status()?.success());
    let whole_run = started.elapsed();
    let old = contents(&old_dir).ok_or("old report")?;
    let new = contents(&new_dir).ok_or("new report")?;
    assert_ne!(old, new, "the two reports differ (labels)");
    assert!(
        old.contains_key("overlay.mp4") && old.len() == 12,
        "{:?}",
        old.keys()
    );

    let parent = dir.path().join("runs");
    std::fs::create_dir(&parent)?;
    let out = parent.join("report");
    let signals = ["INT", "TERM", "KILL"];
    let mut clean_stops = 0;
    for run in 0..20 {
        let signal = signals[run % 3];
        // Every fourth run starts with no report; the others with the old one.
        let fresh = run % 4 == 3;
        let _ = std::fs::remove_dir_all(&out);
        if !fresh {
            std::fs::create_dir(&out)?;
            for (name, bytes) in &old {
                std::fs::write(out.join(name), bytes)?;
            }
        }
        // Kill times spread over the whole run and past its end (a loaded machine
        // runs slower than the reference run did).
        let delay = whole_run.mul_f64(0.03 + 1.2 * run as f64 / 19.0);
        let mut child = main_job("new", &out).spawn()?;
        let spawned = Instant::now();
        while spawned.elapsed() < delay && child.try_wait()?.is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
        let pid = child.id().to_string();
        let _ = Command::new("kill")
            .args(["-s", signal, &pid])
            .stderr(Stdio::null())
            .status()?;
        let deadline = Instant::now() + Duration::from_secs(60);
        let status = loop {
            if let Some(status) = child.try_wait()? {
                break status;
            }
            assert!(
                Instant::now() < deadline,
                "run {run}: no exit after {signal}"
            );
            std::thread::sleep(Duration::from_millis(10));
        };
        let mut stderr = String::new();
        if let Some(mut pipe) = child.stderr.take() {
            use std::io::Read;
            pipe.read_to_string(&mut stderr)?;
        }
        let found = contents(&out);
        let what = match &found {
            None => "none",
            Some(f) if *f == old => "old",
            Some(f) if *f == new => "new",
            Some(f) => panic!(
                "run {run} ({signal} after {delay:?}): torn report {:?} ({stderr})",
                f.keys()
            ),
        };
        assert!(
            what != "none" || fresh,
            "run {run}: the old report vanished ({signal} after {delay:?})"
        );
        assert!(
            what != "old" || !fresh,
            "run {run}: an old report from nowhere"
        );
        if signal != "KILL" {
            // A clean stop: 130 and one line, or the run had already finished.
            match status.code() {
                Some(0) => assert_eq!(what, "new", "run {run}: exit 0 without the report"),
                Some(130) => {
                    let lines: Vec<&str> = stderr.lines().filter(|l| !l.is_empty()).collect();
                    assert_eq!(lines.len(), 1, "run {run}: {stderr}");
                    assert!(lines[0].starts_with("error: interrupted"), "{stderr}");
                    assert_ne!(what, "new", "run {run}: stopped, yet a new report");
                    clean_stops += 1;
                }
                // Before `main` installs its handler (the first milliseconds, while
                // libraries load) the signal's default action ends the process.
                None if delay < whole_run / 10 => {}
                other => panic!("run {run}: {signal} gave exit {other:?}: {stderr}"),
            }
            assert!(
                leftovers(&parent).is_empty(),
                "run {run}: {signal} left {:?}",
                leftovers(&parent)
            );
        }
        eprintln!("run {run}: {signal} after {delay:?} → {what} ({status})");
    }
    assert!(
        clean_stops >= 5,
        "only {clean_stops} runs stopped with their message"
    );
    // The next run into the folder removes what a SIGKILL left behind.
    let _ = std::fs::remove_dir_all(&out);
    assert!(main_job("new", &out).status()?.success());
    assert_eq!(contents(&out), Some(new));
    assert!(leftovers(&parent).is_empty(), "{:?}", leftovers(&parent));
    Ok(())
}
