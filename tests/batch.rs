//! `srs-track batch` and `srs-track table`: a manifest of six trials (the two bundled
//! clips, each at three stated gait frequencies and two pressures, so that the test
//! stays within CI's time; `make sweep` makes a real frequency sweep), bad rows, reruns.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{assert_one_error_line, failure, repo_path, srs_track, TestResult};

fn row(gait: &str, freq: f64, pressure: f64, label: &str) -> String {
    let dir = repo_path(&format!("samples/{gait}"));
    format!(
        "{},{},{},{gait},{freq},{pressure},{label}\n",
        dir.join("video.mp4").display(),
        dir.join("floor.toml").display(),
        dir.join("robot.toml").display()
    )
}

/// vx, vy and speed of each trial of a group.
type Velocities = (Vec<f64>, Vec<f64>, Vec<f64>);

const HEADER: &str = "video,calib,robot,gait,freq_hz,pressure_bar,label\n";

fn six_trials(manifest: &Path) -> std::io::Result<()> {
    let mut text = HEADER.to_string();
    for (gait, freqs) in [
        ("sidewinding", [0.5, 1.0, 1.5]),
        ("helical-rolling", [0.25, 0.5, 1.0]),
    ] {
        for (k, f) in freqs.iter().enumerate() {
            let pressure = if k == 1 { 3.5 } else { 3.0 };
            text.push_str(&row(gait, *f, pressure, &format!("{gait}-{f}")));
        }
    }
    std::fs::write(manifest, text)
}

/// `srs-track batch` on [`six_trials`] in `dir`, two at a time, started and left
/// running; its report folder.
fn six_trials_running(
    dir: &Path,
    stderr: std::process::Stdio,
) -> std::io::Result<(std::process::Child, std::path::PathBuf)> {
    let manifest = dir.join("trials.csv");
    six_trials(&manifest)?;
    let out = dir.join("out");
    let child = std::process::Command::new(assert_cmd::cargo::cargo_bin("srs-track"))
        .arg("batch")
        .arg(&manifest)
        .arg("--out")
        .arg(&out)
        .args(["--jobs", "2", "--quiet"])
        .stdout(std::process::Stdio::null())
        .stderr(stderr)
        .spawn()?;
    Ok((child, out))
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    (m, s)
}

#[test]
fn a_batch_writes_every_report_and_tables_that_equal_the_summaries() -> TestResult {
    let dir = tempfile::tempdir()?;
    let manifest = dir.path().join("trials.csv");
    six_trials(&manifest)?;
    let out = dir.path().join("out");
    let output = srs_track()
        .arg("batch")
        .arg(&manifest)
        .arg("--out")
        .arg(&out)
        .args(["--jobs", "2", "--quiet"])
        .output()?;
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for name in [
        "batch.md",
        "table.md",
        "table.tex",
        "table.csv",
        "sweep.csv",
        "sweep.png",
        "sweep.svg",
    ] {
        assert!(out.join(name).is_file(), "{name}");
    }
    // Recompute Table I from the six summaries.
    let mut by_gait: BTreeMap<String, Velocities> = BTreeMap::new();
    for entry in std::fs::read_dir(&out)?.flatten() {
        let summary = entry.path().join("summary.json");
        if !summary.is_file() {
            continue;
        }
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary)?)?;
        let gait = s["gait"]["name"].as_str().ok_or("gait")?.to_string();
        let (vx, vy) = (
            s["velocity"]["vx"].as_f64().ok_or("vx")?,
            s["velocity"]["vy"].as_f64().ok_or("vy")?,
        );
        let e = by_gait.entry(gait).or_default();
        e.0.push(vx);
        e.1.push(vy);
        e.2.push(vx.hypot(vy));
        assert!(s["trial"]["label"].is_string() && s["trial"]["pressure_bar"].is_number());
    }
    assert_eq!(by_gait.values().map(|v| v.0.len()).sum::<usize>(), 6);
    let mut reader = csv::Reader::from_path(out.join("table.csv"))?;
    let headers = reader.headers()?.clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or(format!("column {name}"))
    };
    let mut rows = 0;
    for record in reader.records() {
        let record = record?;
        rows += 1;
        let gait = &record[col("gait")?];
        let (vx, vy, speed) = &by_gait[gait];
        for (values, mean, std) in [
            (vx, "vx_cm_s", "vx_std_cm_s"),
            (vy, "vy_cm_s", "vy_std_cm_s"),
            (speed, "speed_cm_s", "speed_std_cm_s"),
        ] {
            let (m, s) = mean_std(values);
            let got_m: f64 = record[col(mean)?].parse()?;
            let got_s: f64 = record[col(std)?].parse()?;
            assert!((got_m - m).abs() < 1e-5, "{gait} {mean}: {got_m} vs {m}");
            assert!((got_s - s).abs() < 1e-5, "{gait} {std}: {got_s} vs {s}");
        }
        assert_eq!(&record[col("n")?], "3");
    }
    assert_eq!(rows, 2);
    // The LaTeX: a booktabs tabular with one row per gait, as many cells as columns.
    let tex = std::fs::read_to_string(out.join("table.tex"))?;
    for part in [
        "\\begin{tabular}{lrrrrrc}",
        "\\toprule",
        "\\midrule",
        "\\bottomrule",
        "\\end{tabular}",
    ] {
        assert!(tex.contains(part), "{part} in {tex}");
    }
    let body: Vec<&str> = tex.lines().filter(|l| l.ends_with("\\\\")).collect();
    assert_eq!(body.len(), 3, "header and two rows: {tex}");
    assert!(body.iter().all(|l| l.matches(" & ").count() == 6), "{tex}");
    assert!(!std::fs::read_to_string(out.join("table.csv"))?.contains('±'));
    // `table` on the reports gives the same Markdown as the batch.
    let folders: Vec<_> = std::fs::read_dir(&out)?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("summary.json").is_file())
        .collect();
    let table = srs_track().arg("table").args(&folders).output()?;
    assert!(table.status.success());
    assert_eq!(
        String::from_utf8(table.stdout)?,
        std::fs::read_to_string(out.join("table.md"))?
    );
    // A rerun skips every trial; --force redoes them.
    let stamp = std::fs::metadata(out.join("sidewinding-1").join("summary.json"))?.modified()?;
    let again = srs_track()
        .arg("batch")
        .arg(&manifest)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()?;
    assert!(again.status.success());
    assert!(String::from_utf8_lossy(&again.stdout).contains("0 done, 6 skipped"));
    assert_eq!(
        std::fs::metadata(out.join("sidewinding-1").join("summary.json"))?.modified()?,
        stamp
    );
    Ok(())
}

#[test]
fn bad_rows_are_named_and_the_good_trials_finish() -> TestResult {
    let dir = tempfile::tempdir()?;
    let manifest = dir.path().join("trials.csv");
    let mut text = HEADER.to_string();
    text.push_str(&row("helical-rolling", 0.5, 3.0, "good"));
    let floor = repo_path("samples/helical-rolling/floor.toml");
    text.push_str(&format!(
        "missing.mp4,{},,helical-rolling,0.5,3,missing\n",
        floor.display()
    ));
    text.push_str(
        &row("helical-rolling", 0.5, 3.0, "good")
            .replace(",0.5,", ",fast,")
            .replace(",good", ",bad-row"),
    );
    text.push_str(&row("helical-rolling", 0.5, 3.0, "good"));
    // No frequency given, and helical rolling's is not found from its motion: the
    // trial is done, and its status says it has no velocity for the tables.
    text.push_str(
        &row("helical-rolling", 0.5, 3.0, "good")
            .replace(",0.5,", ",,")
            .replace(",good", ",no-freq"),
    );
    std::fs::write(&manifest, text)?;
    let out = dir.path().join("out");
    let output = srs_track()
        .arg("batch")
        .arg(&manifest)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()?;
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        stderr.lines().filter(|l| l.starts_with("error:")).count(),
        1,
        "{stderr}"
    );
    assert!(out.join("good").join("summary.json").is_file());
    let report = std::fs::read_to_string(out.join("batch.md"))?;
    assert!(report.contains("| good | done |"), "{report}");
    assert!(
        report.contains("| no-freq | done, no cycle velocity (give its freq_hz) |"),
        "{report}"
    );
    assert!(
        stderr.contains("trial no-freq has no cycle velocity"),
        "{stderr}"
    );
    assert!(
        report.contains("missing") && report.contains("no such file"),
        "{report}"
    );
    assert!(
        report.contains("freq_hz must be a positive number"),
        "{report}"
    );
    assert!(report.contains("duplicate label \"good\""), "{report}");
    assert!(!out.join("missing").join("summary.json").exists());
    Ok(())
}

#[test]
fn a_manifest_without_its_columns_is_refused() -> TestResult {
    let dir = tempfile::tempdir()?;
    let manifest = dir.path().join("trials.csv");
    std::fs::write(&manifest, "video,calib,label\na.mp4,floor.toml,a\n")?;
    let (code, stderr) = failure(
        srs_track()
            .arg("batch")
            .arg(&manifest)
            .arg("--out")
            .arg(dir.path().join("out")),
    );
    assert_eq!(code, 2);
    assert_one_error_line(&stderr);
    assert!(
        stderr.contains("missing column(s) robot, gait, freq_hz, pressure_bar"),
        "{stderr}"
    );
    let (code, stderr) = failure(
        srs_track()
            .args(["table", "--format", "pdf"])
            .arg(&manifest),
    );
    assert_eq!(code, 2);
    assert_one_error_line(&stderr);
    Ok(())
}

#[test]
fn a_stopped_batch_stops_its_trials_and_leaves_no_torn_report() -> TestResult {
    let dir = tempfile::tempdir()?;
    let (mut child, out) = six_trials_running(dir.path(), std::process::Stdio::piped())?;
    // Stop it once it runs a trial, not after a fixed time: on a loaded machine the
    // batch may not have set up its handler yet (a TERM then ends it by default).
    wait_for_a_trial(&out, child.id());
    std::process::Command::new("kill")
        .args(["-s", "TERM", &child.id().to_string()])
        .status()?;
    let status = child.wait()?;
    let mut stderr = String::new();
    if let Some(mut pipe) = child.stderr.take() {
        std::io::Read::read_to_string(&mut pipe, &mut stderr)?;
    }
    assert_eq!(status.code(), Some(130), "{status} {stderr}");
    assert!(stderr.contains("error: interrupted"), "{stderr}");
    // No tables for a stopped batch; each trial folder is whole or absent, and the
    // stopped trials removed their staging folders.
    assert!(!out.join("table.md").exists());
    for entry in std::fs::read_dir(&out)?.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name == ".model-cache" {
            continue;
        }
        assert!(!name.starts_with('.'), "left {name}");
        let summary = entry.path().join("summary.json");
        assert!(summary.is_file(), "{name} is not a whole report");
    }
    Ok(())
}

/// Waits (up to a minute, then fails) until a process other than `batch` names `out`
/// on its command line: a trial the batch started (or is starting), so the batch is
/// past its set-up. Off Linux, a fixed wait.
fn wait_for_a_trial(out: &Path, batch: u32) {
    let needle = out.to_string_lossy().into_owned();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::time::Instant::now() < deadline {
        if !cfg!(target_os = "linux") {
            std::thread::sleep(std::time::Duration::from_millis(1500));
            return;
        }
        if processes_naming(&needle).iter().any(|&pid| pid != batch) {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    panic!("the batch started no trial within a minute");
}

/// Processes whose command line mentions `needle`.
fn processes_naming(needle: &str) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| {
            let pid: u32 = e.file_name().to_str()?.parse().ok()?;
            let cmdline = std::fs::read(e.path().join("cmdline")).ok()?;
            String::from_utf8_lossy(&cmdline)
                .contains(needle)
                .then_some(pid)
        })
        .collect()
}

#[cfg(target_os = "linux")]
#[test]
fn a_killed_batch_takes_its_running_trials_with_it() -> TestResult {
    let dir = tempfile::tempdir()?;
    let (mut batch, out) = six_trials_running(dir.path(), std::process::Stdio::null())?;
    // Wait for a trial to run, then kill the batch the way nothing can catch.
    let needle = out.to_string_lossy().into_owned();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while processes_naming(&needle).len() < 2 && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let trials: Vec<u32> = processes_naming(&needle)
        .into_iter()
        .filter(|&pid| pid != batch.id())
        .collect();
    assert!(!trials.is_empty(), "no trial started");
    batch.kill()?;
    batch.wait()?;
    // Its trials stop too (they are asked to, and stop as Ctrl-C stops them).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    let alive = |pid: &u32| {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .is_ok_and(|stat| !stat.contains(") Z "))
    };
    while trials.iter().any(alive) && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let left: Vec<&u32> = trials.iter().filter(|pid| alive(pid)).collect();
    assert!(
        left.is_empty(),
        "trials {left:?} ran on after their batch was killed"
    );
    // Stopped, not finished: the trials it was running left no report (a trial takes
    // seconds; the batch was killed as they began).
    for entry in std::fs::read_dir(&out)?.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        assert!(
            !entry.path().join("summary.json").exists(),
            "{name} was finished after its batch was killed"
        );
    }
    Ok(())
}
