//! `srs-track batch`: every trial of a manifest, then the combined tables and plots.
//!
//! The manifest (`TRIALS.csv`) has the columns `video,calib,robot,gait,freq_hz,
//! pressure_bar,label` (`robot`, `freq_hz`, `pressure_bar` may be empty; `gait` too,
//! then no contacts are predicted); relative paths are relative to the manifest.
//! Each trial runs as its own `srs-track` process (a crash or a bad clip stays in its
//! trial), `jobs` at a time, into `DIR/<label>/`. A trial whose `summary.json` is newer
//! than its video, floor and robot files is skipped unless `force`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::SystemTime;

use crate::error::{Error, Result};

/// The manifest's columns, in any order.
pub const COLUMNS: [&str; 7] = [
    "video",
    "calib",
    "robot",
    "gait",
    "freq_hz",
    "pressure_bar",
    "label",
];

/// One valid row of the manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialRow {
    /// Line in the manifest.
    pub line: usize,
    /// The video.
    pub video: PathBuf,
    /// The floor layout.
    pub calib: PathBuf,
    /// The robot, if not the built-in one.
    pub robot: Option<PathBuf>,
    /// The gait, if given.
    pub gait: Option<String>,
    /// The gait frequency, if given.
    pub freq_hz: Option<f64>,
    /// The pressure, if given.
    pub pressure_bar: Option<f64>,
    /// The label: the trial's folder name.
    pub label: String,
}

/// A row that cannot run, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct BadRow {
    /// Line in the manifest.
    pub line: usize,
    /// Its label, if it has one.
    pub label: Option<String>,
    /// Why.
    pub reason: String,
}

/// Reads a manifest: its valid rows and its bad ones. Missing columns or an
/// unreadable file are an error for the whole manifest.
pub fn read_manifest(path: &Path) -> Result<(Vec<TrialRow>, Vec<BadRow>)> {
    let bytes = std::fs::read(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_manifest(&bytes, path)
}

/// [`read_manifest`] of a manifest's bytes; `path` names it in errors and resolves
/// its relative paths.
pub fn parse_manifest(bytes: &[u8], path: &Path) -> Result<(Vec<TrialRow>, Vec<BadRow>)> {
    let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let table_error = |line: usize, message: String| Error::InputTable {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut reader = csv::ReaderBuilder::new()
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let headers = reader
        .headers()
        .map_err(|e| table_error(1, e.to_string()))?
        .clone();
    let index: HashMap<&str, usize> = headers.iter().enumerate().map(|(i, h)| (h, i)).collect();
    let missing: Vec<&str> = COLUMNS
        .iter()
        .copied()
        .filter(|c| !index.contains_key(c))
        .collect();
    if !missing.is_empty() {
        return Err(table_error(
            1,
            format!(
                "missing column(s) {}; a manifest has the columns {}",
                missing.join(", "),
                COLUMNS.join(",")
            ),
        ));
    }
    let resolve = |p: &str| {
        let p = PathBuf::from(p);
        if p.is_absolute() {
            p
        } else {
            base.join(p)
        }
    };
    let mut rows = Vec::new();
    let mut bad = Vec::new();
    let mut seen: HashMap<String, usize> = HashMap::new();
    for (k, record) in reader.records().enumerate() {
        let line = k + 2;
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                bad.push(BadRow {
                    line,
                    label: None,
                    reason: format!("unreadable row: {e}"),
                });
                continue;
            }
        };
        let get = |c: &str| record.get(index[c]).unwrap_or("").to_string();
        let label = get("label");
        let fail = |reason: String| BadRow {
            line,
            label: (!label.is_empty()).then(|| label.clone()),
            reason,
        };
        let number = |c: &str| -> std::result::Result<Option<f64>, String> {
            let v = get(c);
            if v.is_empty() {
                return Ok(None);
            }
            match v.parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => Ok(Some(x)),
                _ => Err(format!("{c} must be a positive number or empty, got {v:?}")),
            }
        };
        if label.is_empty() {
            bad.push(fail("label is empty".into()));
            continue;
        }
        if label.contains(['/', '\\']) || label == "." || label == ".." {
            bad.push(fail(format!("label {label:?} is not a folder name")));
            continue;
        }
        if let Some(first) = seen.get(&label) {
            bad.push(fail(format!(
                "duplicate label {label:?} (first on line {first}); labels name the report folders"
            )));
            continue;
        }
        seen.insert(label.clone(), line);
        let (video, calib) = (get("video"), get("calib"));
        if video.is_empty() || calib.is_empty() {
            bad.push(fail("video and calib must be given".into()));
            continue;
        }
        let gait = get("gait");
        if !gait.is_empty() && gait != "sidewinding" && gait != "helical-rolling" {
            bad.push(fail(format!(
                "gait must be sidewinding, helical-rolling or empty, got {gait:?}"
            )));
            continue;
        }
        let (freq_hz, pressure_bar) = match (number("freq_hz"), number("pressure_bar")) {
            (Ok(f), Ok(p)) => (f, p),
            (Err(e), _) | (_, Err(e)) => {
                bad.push(fail(e));
                continue;
            }
        };
        let robot = get("robot");
        rows.push(TrialRow {
            line,
            video: resolve(&video),
            calib: resolve(&calib),
            robot: (!robot.is_empty()).then(|| resolve(&robot)),
            gait: (!gait.is_empty()).then_some(gait),
            freq_hz,
            pressure_bar,
            label,
        });
    }
    Ok((rows, bad))
}

/// How a trial ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Ran and wrote its report.
    Done,
    /// Its report was newer than its inputs.
    Skipped,
    /// Failed, with the reason.
    Failed(String),
}

fn modified(p: &Path) -> Option<SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

/// Whether `row`'s report in `dir` is newer than every input it was made from.
pub fn up_to_date(row: &TrialRow, dir: &Path) -> bool {
    let Some(report) = modified(&dir.join("summary.json")) else {
        return false;
    };
    [Some(&row.video), Some(&row.calib), row.robot.as_ref()]
        .into_iter()
        .flatten()
        .all(|p| modified(p).is_some_and(|t| t < report))
}

/// The arguments of the main job for `row`, writing into `dir`.
pub fn main_job_args(row: &TrialRow, dir: &Path) -> Vec<std::ffi::OsString> {
    let mut args: Vec<std::ffi::OsString> = vec![
        row.video.clone().into(),
        "--calib".into(),
        row.calib.clone().into(),
    ];
    if let Some(r) = &row.robot {
        args.extend(["--robot".into(), r.clone().into()]);
    }
    if let Some(g) = &row.gait {
        args.extend(["--gait".into(), g.into()]);
        // Trials of one robot and gait share the model's prediction.
        if let Some(out) = dir.parent() {
            args.extend(["--model-cache".into(), out.join(".model-cache").into()]);
        }
    }
    if let Some(f) = row.freq_hz {
        args.extend(["--freq".into(), f.to_string().into()]);
    }
    if let Some(p) = row.pressure_bar {
        args.extend(["--pressure".into(), p.to_string().into()]);
    }
    args.extend([
        "--label".into(),
        row.label.clone().into(),
        "--out".into(),
        dir.to_path_buf().into(),
        "--quiet".into(),
    ]);
    args
}

/// Stops a trial: SIGTERM (it removes its staging folder and exits), SIGKILL if it
/// has not ended within five seconds.
fn stop(child: &mut std::process::Child) {
    #[cfg(unix)]
    {
        use nix::sys::signal::{kill, Signal};
        use nix::unistd::Pid;
        if let Ok(pid) = i32::try_from(child.id()) {
            let _ = kill(Pid::from_raw(pid), Signal::SIGTERM);
        }
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while std::time::Instant::now() < deadline {
            if matches!(child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// Runs one trial as a child process; a stop request ([`crate::interrupt`]) kills it
/// (its report folder keeps the old report or none).
fn run_trial(exe: &Path, row: &TrialRow, dir: &Path) -> Outcome {
    use std::io::Read;
    use std::process::Stdio;
    if crate::interrupt::requested() {
        return Outcome::Failed("interrupted".into());
    }
    let child = std::process::Command::new(exe)
        .args(main_job_args(row, dir))
        .env(crate::interrupt::PARENT_ENV, std::process::id().to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(e) => return Outcome::Failed(format!("cannot run {}: {e}", exe.display())),
    };
    let reader = child.stderr.take().map(|mut pipe| {
        std::thread::spawn(move || {
            let mut text = String::new();
            let _ = pipe.read_to_string(&mut text);
            text
        })
    });
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break Ok(status),
            Ok(None) if crate::interrupt::requested() => {
                stop(&mut child);
                return Outcome::Failed("interrupted".into());
            }
            Ok(None) => std::thread::sleep(std::time::Duration::from_millis(20)),
            Err(e) => {
                stop(&mut child);
                break Err(e);
            }
        }
    };
    let stderr = reader.and_then(|r| r.join().ok()).unwrap_or_default();
    match status {
        Ok(s) if s.success() => Outcome::Done,
        Ok(s) => {
            let reason = stderr
                .lines()
                .rev()
                .find(|l| l.starts_with("error:"))
                .map(|l| l.trim_start_matches("error:").trim().to_string())
                .unwrap_or_else(|| format!("exited with {s}"));
            Outcome::Failed(reason)
        }
        Err(e) => Outcome::Failed(format!("cannot wait for {}: {e}", exe.display())),
    }
}

/// Runs `rows` with `exe` (the `srs-track` binary), `jobs` at a time, into
/// `out/<label>/`; `done()` is called after each trial.
pub fn run(
    exe: &Path,
    rows: &[TrialRow],
    out: &Path,
    jobs: usize,
    force: bool,
    done: &(dyn Fn() + Sync),
) -> Vec<Outcome> {
    let next = AtomicUsize::new(0);
    let outcomes: Mutex<Vec<Option<Outcome>>> = Mutex::new(vec![None; rows.len()]);
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1).min(rows.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(row) = rows.get(i) else { break };
                let dir = out.join(&row.label);
                let outcome = if !force && up_to_date(row, &dir) {
                    Outcome::Skipped
                } else {
                    run_trial(exe, row, &dir)
                };
                if let Ok(mut all) = outcomes.lock() {
                    all[i] = Some(outcome);
                }
                done();
            });
        }
    });
    outcomes
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .map(|o| o.unwrap_or(Outcome::Failed("not run".into())))
        .collect()
}
