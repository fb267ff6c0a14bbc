//! The main job from the command line: its report on a sample, and bad input.

mod common;

use std::path::Path;
use std::process::Command as StdCommand;

use common::{assert_one_error_line, failure, repo_path, srs_track, TestResult};

const SAMPLE: &str = "samples/helical-rolling";

fn sample(name: &str) -> String {
    repo_path(&format!("{SAMPLE}/{name}")).display().to_string()
}

/// Only the named files, no leftovers (temporary files, staging folders).
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

#[test]
fn the_main_job_writes_the_whole_report() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("report");
    let output = srs_track()
        .args([&sample("video.mp4"), "--calib", &sample("floor.toml")])
        .args([
            "--robot",
            &sample("robot.toml"),
            "--freq",
            "0.5",
            "--overlay",
            "--quiet",
        ])
        .arg("--out")
        .arg(&out)
        .output()?;
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("Vx (cm/s)"), "{stdout}");
    let mut expected: Vec<String> = srs_track::report::track::TRACK_FILES
        .iter()
        .map(|s| s.to_string())
        .collect();
    expected.sort();
    assert_eq!(listing(&out), expected);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    assert_eq!(summary["video"]["frames"], 180);
    assert_eq!(summary["gait"]["frequency_source"], "given");
    assert_eq!(summary["partial"], false);
    assert!(summary["velocity"]["cycles"].as_u64() == Some(2));
    assert!(summary["tracking"]["mapping"]
        .as_str()
        .is_some_and(|m| m.contains("not through the z = 0 homography")));
    // One contact count only (helical rolling's two): no runner-up, no tie.
    assert_eq!(summary["contacts"]["observed_histogram"]["2"], 180);
    assert!(summary["contacts"]["observed_mode_margin"].is_null());
    assert_eq!(summary["contacts"]["observed_mode_near_tie"], false);
    let tracks = std::fs::read_to_string(out.join("tracks.csv"))?;
    assert!(tracks.starts_with("frame,time_s,marker,u_px,v_px,x,y,status\n"));
    let body = std::fs::read_to_string(out.join("body.csv"))?;
    assert!(body.starts_with("frame,time_s,x,y,vx,vy\n"));
    let contacts = std::fs::read_to_string(out.join("contacts.csv"))?;
    assert!(contacts.starts_with("frame,time_s,observed,markers\n"));
    // The overlay decodes and has every frame.
    let overlay = srs_track::video::FrameSource::open(&out.join("overlay.mp4"))?;
    assert!(overlay.frame_count() >= 179, "{}", overlay.frame_count());
    Ok(())
}

/// The main job on the trial in `dir` (no `--freq`) into `out`, which must succeed:
/// its stderr and `summary.json`.
fn job_without_freq(
    dir: &Path,
    out: &Path,
) -> Result<(String, serde_json::Value), Box<dyn std::error::Error>> {
    let output = srs_track()
        .arg(dir.join("video.mp4"))
        .arg("--calib")
        .arg(dir.join("floor.toml"))
        .args(["--quiet", "--out"])
        .arg(out)
        .output()?;
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{stderr}");
    let summary = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    Ok((stderr, summary))
}

#[test]
fn without_freq_the_gait_frequency_is_estimated_from_the_motion() -> TestResult {
    // The sidewinding sample (1 Hz): its shape on the floor repeats every cycle.
    let tmp = tempfile::tempdir()?;
    let (_, summary) = job_without_freq(
        &repo_path("samples/sidewinding"),
        &tmp.path().join("report"),
    )?;
    assert_eq!(summary["gait"]["frequency_source"], "estimated");
    let f = summary["gait"]["frequency_hz"]
        .as_f64()
        .expect("a frequency");
    assert!((f - 1.0).abs() < 0.01, "estimated {f} Hz, true 1 Hz");
    assert!(
        summary["velocity"]["cycles"].as_u64() >= Some(4),
        "{}",
        summary["velocity"]
    );
    // The contact mode's lead over the next count, as its histogram has it, and the
    // near tie flagged by it (this gait's truth itself is 90 frames against 84).
    let contacts = &summary["contacts"];
    let mut frames: Vec<u64> = contacts["observed_histogram"]
        .as_object()
        .expect("a histogram")
        .values()
        .filter_map(|v| v.as_u64())
        .collect();
    frames.sort_unstable_by(|a, b| b.cmp(a));
    let total: u64 = frames.iter().sum();
    let margin = (frames[0] - frames[1]) as f64 / total as f64;
    let reported = contacts["observed_mode_margin"].as_f64().expect("a margin");
    assert!((reported - margin).abs() < 1e-12, "{reported} vs {margin}");
    assert_eq!(contacts["observed_mode_near_tie"], margin < 0.1);
    let md = std::fs::read_to_string(tmp.path().join("report").join("summary.md"))?;
    assert_eq!(md.contains("is a near tie"), margin < 0.1, "{md}");
    // Helical rolling's shape on the floor hardly changes over its cycle: no period
    // is claimed, the user is told to give --freq, and no velocity is made up.
    let out = tmp.path().join("helical");
    let (stderr, summary) = job_without_freq(&repo_path(SAMPLE), &out)?;
    assert!(stderr.contains("give --freq"), "{stderr}");
    assert!(summary["velocity"].is_null(), "{}", summary["velocity"]);
    // A table of it says so, rather than leave the trial out silently.
    let table = srs_track().arg("table").arg(&out).output()?;
    assert!(
        table.status.success(),
        "{}",
        String::from_utf8_lossy(&table.stderr)
    );
    let stderr = String::from_utf8_lossy(&table.stderr);
    assert!(stderr.contains("has no cycle velocity"), "{stderr}");
    Ok(())
}

/// Exit code and one error line, and no report folder left behind.
fn refused(args: &[&str], out: &Path) -> (i32, String) {
    let (code, stderr) = failure(srs_track().args(args).arg("--out").arg(out).arg("--quiet"));
    assert_one_error_line(&stderr);
    assert!(
        !out.exists(),
        "{} left behind: {:?}",
        out.display(),
        listing(out)
    );
    (code, stderr)
}

#[test]
fn a_missing_or_unreadable_video_is_refused() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("report");
    let calib = sample("floor.toml");
    let (code, stderr) = refused(&["no-such-video.mp4", "--calib", &calib], &out);
    assert_eq!(code, 2);
    assert!(stderr.contains("no-such-video.mp4"), "{stderr}");
    let text = dir.path().join("notes.mp4");
    std::fs::write(&text, "this is not a video\n")?;
    let (code, stderr) = refused(&[&text.display().to_string(), "--calib", &calib], &out);
    assert_eq!(code, 2, "{stderr}");
    let empty = dir.path().join("empty.mp4");
    std::fs::write(&empty, b"")?;
    let (code, _) = refused(&[&empty.display().to_string(), "--calib", &calib], &out);
    assert_eq!(code, 2);
    Ok(())
}

#[test]
fn bad_flags_are_refused() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("report");
    let (video, calib) = (sample("video.mp4"), sample("floor.toml"));
    for extra in [
        vec!["--freq", "0"],
        vec!["--freq", "nan"],
        vec!["--fps", "-30"],
        vec!["--start", "3", "--end", "2"],
    ] {
        let mut args = vec![video.as_str(), "--calib", calib.as_str()];
        args.extend(extra.iter().copied());
        let (code, stderr) = refused(&args, &out);
        assert_eq!(code, 2, "{extra:?}: {stderr}");
    }
    let (code, stderr) = refused(&[&video], &out);
    assert_eq!(code, 2);
    assert!(stderr.contains("--calib"), "{stderr}");
    Ok(())
}

#[test]
fn no_blocks_or_no_bands_fail_the_analysis() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("report");
    let video = sample("video.mp4");
    // Blocks of a colour the floor does not have.
    let floor = std::fs::read_to_string(sample("floor.toml"))?.replace("#1e4bd2", "#20c020");
    let green = dir.path().join("green-floor.toml");
    std::fs::write(&green, floor)?;
    let (code, stderr) = refused(&[&video, "--calib", &green.display().to_string()], &out);
    assert_eq!(code, 1, "{stderr}");
    // The message names the user's file, not a generic floor.toml.
    assert!(stderr.contains("green-floor.toml"), "{stderr}");
    // Bands of colours the robot does not wear.
    let robot = std::fs::read_to_string(sample("robot.toml"))?
        .replace("#f2c200", "#20c020")
        .replace("#d81e1e", "#c020c0");
    let other = dir.path().join("other-robot.toml");
    std::fs::write(&other, robot)?;
    let (code, stderr) = refused(
        &[
            &video,
            "--calib",
            &sample("floor.toml"),
            "--robot",
            &other.display().to_string(),
        ],
        &out,
    );
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("band"), "{stderr}");
    assert!(stderr.contains("other-robot.toml"), "{stderr}");
    Ok(())
}

/// A left-handed layout puts the camera below the floor: the main job stops there,
/// naming the user's layout file, rather than tracking with a camera upside down.
#[test]
fn a_camera_below_the_floor_fails_the_analysis() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("report");
    let layout = common::mirrored_board_layout(dir.path())?;
    let photo = repo_path("tests/data/charuco/img_00.jpg");
    let (code, stderr) = refused(
        &[
            &photo.display().to_string(),
            "--calib",
            &layout.display().to_string(),
        ],
        &out,
    );
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("below the floor"), "{stderr}");
    assert!(
        stderr.contains(&format!("are {}'s X and Y", layout.display())),
        "{stderr}"
    );
    Ok(())
}

#[test]
fn an_unwritable_output_folder_is_refused_before_the_work() -> TestResult {
    let dir = tempfile::tempdir()?;
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, "x")?;
    let out = blocker.join("report");
    // The sample's main job into `out`, refused as bad input with one error line.
    let refused_out = |out: &Path| {
        let (code, stderr) = failure(
            srs_track()
                .args([
                    &sample("video.mp4"),
                    "--calib",
                    &sample("floor.toml"),
                    "--quiet",
                ])
                .arg("--out")
                .arg(out),
        );
        assert_one_error_line(&stderr);
        assert_eq!(code, 2, "{stderr}");
        stderr
    };
    let stderr = refused_out(&out);
    // It names the folder asked for (here its parent, the file in the way), not a
    // staging folder beside it.
    assert!(
        stderr.contains(&format!("cannot write {}: ", blocker.display())),
        "{stderr}"
    );
    assert!(!stderr.contains(".tmp-"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&blocker)?, "x");
    // A folder that exists but takes no new entries (even for root): the message
    // names the folder asked for, not the staging folder that could not be made.
    if !Path::new("/proc/self").exists() {
        return Ok(()); // not Linux: no such folder to try
    }
    let stderr = refused_out(Path::new("/proc/srs-track-test-report"));
    assert!(
        stderr.contains("cannot write /proc/srs-track-test-report:"),
        "{stderr}"
    );
    Ok(())
}

#[test]
fn the_inputs_are_never_overwritten() -> TestResult {
    let dir = tempfile::tempdir()?;
    // The video itself named like the overlay, in the output folder.
    let video = dir.path().join("overlay.mp4");
    std::fs::copy(sample("video.mp4"), &video)?;
    let before = std::fs::read(&video)?;
    let (code, stderr) = failure(
        srs_track()
            .arg(&video)
            .args(["--calib", &sample("floor.toml"), "--overlay", "--quiet"])
            .arg("--out")
            .arg(dir.path()),
    );
    assert_one_error_line(&stderr);
    assert_eq!(code, 2, "{stderr}");
    assert_eq!(std::fs::read(&video)?, before);
    Ok(())
}

#[test]
fn a_truncated_video_gives_a_partial_report() -> TestResult {
    let dir = tempfile::tempdir()?;
    // A Matroska copy (readable when cut short), cut in the middle.
    let mkv = dir.path().join("trial.mkv");
    let status = StdCommand::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-y",
            "-i",
            &sample("video.mp4"),
            "-c",
            "copy",
        ])
        .arg(&mkv)
        .status()?;
    assert!(status.success(), "ffmpeg remuxes the sample");
    let bytes = std::fs::read(&mkv)?;
    std::fs::write(&mkv, &bytes[..bytes.len() * 55 / 100])?;
    let out = dir.path().join("report");
    let output = srs_track()
        .arg(&mkv)
        .args(["--calib", &sample("floor.toml"), "--freq", "0.5", "--quiet"])
        .arg("--out")
        .arg(&out)
        .output()?;
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(stderr.contains("warning:"), "{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    assert_eq!(summary["partial"], true, "{summary}");
    let frames = summary["video"]["frames"].as_u64().unwrap_or(0);
    assert!((60..175).contains(&frames), "{frames} frames");
    Ok(())
}

#[test]
fn an_output_folder_holding_an_input_is_refused() -> TestResult {
    let dir = tempfile::tempdir()?;
    let video = dir.path().join("video.mp4");
    std::fs::copy(sample("video.mp4"), &video)?;
    let before = std::fs::read(&video)?;
    for overlay in [false, true] {
        let mut cmd = srs_track();
        cmd.arg(&video)
            .args(["--calib", &sample("floor.toml"), "--quiet"])
            .arg("--out")
            .arg(dir.path());
        if overlay {
            cmd.arg("--overlay");
        }
        let (code, stderr) = failure(&mut cmd);
        assert_one_error_line(&stderr);
        assert_eq!(code, 2, "{stderr}");
        assert!(stderr.contains("holds the input"), "{stderr}");
    }
    assert_eq!(std::fs::read(&video)?, before);
    assert_eq!(listing(dir.path()), vec!["video.mp4".to_string()]);
    Ok(())
}

#[test]
fn the_calibration_pictures_beside_a_report_survive_its_replacement() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial");
    let status = srs_track()
        .args([
            "calibrate",
            &sample("video.mp4"),
            "--calib",
            &sample("floor.toml"),
        ])
        .arg("--out")
        .arg(&out)
        .output()?;
    assert!(status.status.success());
    let calibration = std::fs::read(out.join("calibration.json"))?;
    for _ in 0..2 {
        let output = srs_track()
            .args([&sample("video.mp4"), "--calib", &sample("floor.toml")])
            .args(["--freq", "0.5", "--end", "1", "--quiet"])
            .arg("--out")
            .arg(&out)
            .output()?;
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    assert_eq!(std::fs::read(out.join("calibration.json"))?, calibration);
    let names = listing(&out);
    for name in [
        "detections.png",
        "rectified.png",
        "summary.json",
        "tracks.csv",
    ] {
        assert!(names.contains(&name.to_string()), "{names:?}");
    }
    // Nothing hidden is left beside or inside it.
    assert!(!names.iter().any(|n| n.starts_with('.')), "{names:?}");
    assert_eq!(listing(dir.path()), vec!["trial".to_string()]);
    Ok(())
}

#[test]
fn the_model_cache_gives_the_prediction_of_a_fresh_model_run() -> TestResult {
    let dir = tempfile::tempdir()?;
    let cache = dir.path().join("cache");
    let run = |out: &str, cached: bool| -> Result<serde_json::Value, Box<dyn std::error::Error>> {
        let mut cmd = srs_track();
        cmd.args([&sample("video.mp4"), "--calib", &sample("floor.toml")])
            .args([
                "--robot",
                &sample("robot.toml"),
                "--gait",
                "helical-rolling",
            ])
            .args(["--freq", "0.5", "--end", "1", "--quiet", "--out"])
            .arg(dir.path().join(out));
        if cached {
            cmd.arg("--model-cache").arg(&cache);
        }
        let output = cmd.output()?;
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let text = std::fs::read_to_string(dir.path().join(out).join("summary.json"))?;
        Ok(serde_json::from_str(&text)?)
    };
    let fresh = run("fresh", false)?;
    let first = run("first", true)?;
    let entries: Vec<_> = std::fs::read_dir(&cache)?.flatten().collect();
    assert_eq!(entries.len(), 1, "one cache entry");
    let written = entries[0].metadata()?.modified()?;
    let second = run("second", true)?;
    // Read, not written again.
    assert_eq!(entries[0].metadata()?.modified()?, written);
    for s in [&first, &second] {
        assert_eq!(s["contacts"], fresh["contacts"]);
    }
    assert!(fresh["contacts"]["predicted_mode"].is_u64(), "{fresh}");
    Ok(())
}

/// A relative path whose first part holds a colon (`run:1/report`) is a file, not a
/// protocol FFmpeg should look for ("Protocol not found"), read or written, by OpenCV
/// or by the overlay's encoder.
#[test]
fn paths_whose_first_part_holds_a_colon_are_files() -> TestResult {
    let dir = tempfile::tempdir()?;
    std::fs::create_dir(dir.path().join("in:1"))?;
    for name in ["video.mp4", "floor.toml"] {
        std::fs::copy(sample(name), dir.path().join("in:1").join(name))?;
    }
    srs_track()
        .current_dir(dir.path())
        .args(["in:1/video.mp4", "--calib", "in:1/floor.toml"])
        .args(["--freq", "0.5", "--end", "0.5"])
        .args(["--overlay", "--quiet", "--out", "run:1/report"])
        .assert()
        .success();
    let overlay = dir.path().join("run:1/report/overlay.mp4");
    let source = srs_track::video::FrameSource::open(&overlay)?;
    assert!(source.frame_count() >= 15, "{}", source.frame_count());
    // synth's video, through OpenCV's writer.
    srs_track()
        .current_dir(dir.path())
        .args(["synth", "--gait", "sidewinding", "--duration", "1.1"])
        .args(["--width", "320", "--height", "180", "--quiet"])
        .args(["--out", "run:2/synth"])
        .assert()
        .success();
    let video = dir.path().join("run:2/synth/video.mp4");
    assert!(srs_track::video::FrameSource::open(&video)?.frame_count() >= 30);
    Ok(())
}

/// A small tmpfs mounted on a fresh folder, unmounted on drop; `None` where this
/// process may not mount (not root, no capability, not Linux).
struct SmallDisk {
    dir: tempfile::TempDir,
}

impl SmallDisk {
    fn mount(size: &str) -> std::io::Result<Option<SmallDisk>> {
        let dir = tempfile::tempdir()?;
        let mounted = StdCommand::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        Ok(mounted.then_some(SmallDisk { dir }))
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = StdCommand::new("umount").arg(self.dir.path()).status();
    }
}

#[test]
#[allow(clippy::print_stderr)] // says when it cannot run (with --nocapture)
fn a_full_disk_names_the_report_file_and_leaves_nothing() -> TestResult {
    // Room for a few of the report's files; then for less than a second of overlay,
    // the first file finished.
    for (overlay, size) in [(false, "64k"), (true, "16k")] {
        let Some(disk) = SmallDisk::mount(size)? else {
            eprintln!("skipped: cannot mount a tmpfs here (needs root)");
            return Ok(());
        };
        let out = disk.path().join("report");
        let mut cmd = srs_track();
        cmd.arg(sample("video.mp4"))
            .args(["--calib", &sample("floor.toml"), "--freq", "0.5"])
            .args(["--end", "1", "--quiet", "--out"])
            .arg(&out);
        if overlay {
            cmd.arg("--overlay");
        }
        let (code, stderr) = failure(&mut cmd);
        assert_one_error_line(&stderr);
        assert_eq!(code, 2, "{stderr}");
        // The file asked for, as the report folder names it: not the staging folder
        // or a temporary name, which the user never sees.
        let named = format!("cannot write {}/", out.display());
        assert!(stderr.starts_with(&format!("error: {named}")), "{stderr}");
        if overlay {
            assert!(
                stderr.starts_with(&format!("error: {named}overlay.mp4: ")),
                "{stderr}"
            );
        }
        assert!(stderr.contains("No space left on device"), "{stderr}");
        assert!(!stderr.contains(".tmp-"), "{stderr}");
        assert!(
            listing(disk.path()).is_empty(),
            "{:?}",
            listing(disk.path())
        );
    }
    // synth's video, through OpenCV's writer, which says nothing of a failed write:
    // it is read back.
    let Some(disk) = SmallDisk::mount("40k")? else {
        return Ok(());
    };
    let out = disk.path().join("synth");
    let (code, stderr) = failure(
        srs_track()
            .args(["synth", "--gait", "sidewinding", "--duration", "2"])
            .args(["--width", "640", "--height", "360", "--quiet", "--out"])
            .arg(&out),
    );
    assert_one_error_line(&stderr);
    assert_eq!(code, 2, "{stderr}");
    let named = format!("error: cannot write {}: ", out.join("video.mp4").display());
    assert!(stderr.starts_with(&named), "{stderr}");
    assert!(
        listing(disk.path()).is_empty(),
        "{:?}",
        listing(disk.path())
    );
    Ok(())
}
