//! The hostile-input corpus (`tests/corpus/README.md`): every case gets its exit code
//! and one clear `error:` line (or, where the input can be analysed, a report that
//! says what is missing), never a panic and never a partial report.
//!
//! Config and manifest cases are files in `tests/corpus/`; the video cases are made
//! here from the helical-rolling sample (ffmpeg, byte patches, `srs-track synth`), so
//! the corpus stays a few kilobytes.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command as StdCommand;

use common::{assert_one_error_line, repo_path, srs_track, TestResult};

const SAMPLE: &str = "samples/helical-rolling";

fn sample(name: &str) -> String {
    repo_path(&format!("{SAMPLE}/{name}")).display().to_string()
}

fn corpus(name: &str) -> String {
    repo_path(&format!("tests/corpus/{name}"))
        .display()
        .to_string()
}

/// What a run printed and how it ended.
struct Run {
    code: i32,
    stdout: String,
    stderr: String,
}

fn run(args: &[&str]) -> Run {
    let output = srs_track().args(args).output().expect("srs-track runs");
    Run {
        code: output.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
    }
}

/// A refusal: exit `code`, one `error:` line containing `message`, no report folder.
fn assert_refused(case: &str, r: &Run, code: i32, message: &str, out: &Path) {
    assert!(
        !r.stderr.contains("panicked"),
        "{case}: a panic: {}",
        r.stderr
    );
    assert_eq!(r.code, code, "{case}: {}", r.stderr);
    assert_one_error_line(&r.stderr);
    assert!(
        r.stderr.contains(message),
        "{case}: expected {message:?} in {}",
        r.stderr
    );
    assert!(
        !out.exists(),
        "{case}: a report was left at {}",
        out.display()
    );
    let parent = out.parent().unwrap_or(Path::new("."));
    let hidden: Vec<_> = std::fs::read_dir(parent)
        .map(|d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
                .map(|e| e.path())
                .collect()
        })
        .unwrap_or_default();
    assert!(hidden.is_empty(), "{case}: left {hidden:?}");
}

/// The main job on `video` with the sample's floor (or `calib`) and `extra` flags.
fn main_job(video: &str, calib: &str, extra: &[&str], out: &Path) -> Run {
    let out = out.display().to_string();
    let mut args = vec![video, "--calib", calib, "--quiet", "--out", &out];
    args.extend_from_slice(extra);
    run(&args)
}

fn ffmpeg(args: &[&str]) -> TestResult {
    let status = StdCommand::new("ffmpeg")
        .args(["-v", "error", "-y"])
        .args(args)
        .status()?;
    assert!(status.success(), "ffmpeg {args:?}");
    Ok(())
}

/// Six frames of the sample as an MJPEG AVI at `path`; returns its bytes.
fn mjpeg_avi(path: &Path) -> Result<Vec<u8>, Box<dyn std::error::Error>> {
    let sample = sample("video.mp4");
    let target = path.display().to_string();
    ffmpeg(&[
        "-i",
        &sample,
        "-frames:v",
        "6",
        "-c:v",
        "mjpeg",
        "-q:v",
        "10",
        &target,
    ])?;
    Ok(std::fs::read(path)?)
}

/// Patches a little-endian u32 at `offset` after the first `tag` in `bytes`.
fn patch_u32(bytes: &mut [u8], tag: &[u8], offset: usize, value: u32) {
    let at = bytes
        .windows(tag.len())
        .position(|w| w == tag)
        .expect("tag in the file")
        + offset;
    bytes[at..at + 4].copy_from_slice(&value.to_le_bytes());
}

#[test]
fn bad_videos_get_their_exit_code_and_message() -> TestResult {
    let dir = tempfile::tempdir()?;
    let path = |name: &str| dir.path().join(name).display().to_string();
    let floor = sample("floor.toml");
    let out = dir.path().join("report");

    std::fs::write(path("zero-byte.mp4"), b"")?;
    std::fs::write(path("text.mp4"), "this is a text file, not a video\n")?;
    let whole = std::fs::read(sample("video.mp4"))?;
    // The sample's index (moov) is at its end: cut in half, nothing can be read.
    std::fs::write(path("truncated.mp4"), &whole[..whole.len() / 2])?;
    ffmpeg(&[
        "-i",
        &sample("video.mp4"),
        "-frames:v",
        "1",
        &path("one-frame.mp4"),
    ])?;
    ffmpeg(&[
        "-f",
        "lavfi",
        "-i",
        "color=c=gray:s=2x2:d=0.2:r=30",
        "-vf",
        "scale=1:1",
        "-c:v",
        "ffv1",
        &path("one-pixel.mkv"),
    ])?;
    ffmpeg(&[
        "-i",
        &sample("video.mp4"),
        "-frames:v",
        "3",
        "-vf",
        "scale=7680:4320",
        "-c:v",
        "libx264",
        "-preset",
        "ultrafast",
        "-crf",
        "35",
        &path("8k.mp4"),
    ])?;
    // An AVI whose header says 1 000 000 frames per second.
    let mut absurd = mjpeg_avi(&dir.path().join("fps-ok.avi"))?;
    patch_u32(&mut absurd, b"strh", 28, 1); // dwScale
    patch_u32(&mut absurd, b"strh", 32, 1_000_000); // dwRate
    patch_u32(&mut absurd, b"avih", 8, 1); // µs per frame
    std::fs::write(path("fps-absurd.avi"), absurd)?;

    let cases: [(&str, &[&str], i32, &str); 8] = [
        ("zero-byte.mp4", &[], 2, "is empty (0 bytes)"),
        ("text.mp4", &[], 2, "cannot be opened as a video"),
        ("truncated.mp4", &[], 2, "cannot be opened as a video"),
        ("one-frame.mp4", &[], 2, "only 1 frame to analyse"),
        ("one-pixel.mkv", &[], 2, "1×1 px, too small"),
        ("8k.mp4", &[], 2, "up to 4096 px a side"),
        (
            "fps-absurd.avi",
            &[],
            2,
            "frame rate is 1000000; give the real one with --fps",
        ),
        ("missing.mp4", &[], 2, "no such file"),
    ];
    for (name, extra, code, message) in cases {
        let r = main_job(&path(name), &floor, extra, &out);
        assert_refused(name, &r, code, message, &out);
    }
    // The same absurd clip with its real rate given is analysed.
    let r = main_job(&path("fps-absurd.avi"), &floor, &["--fps", "30"], &out);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    assert_eq!(summary["video"]["fps"], 30.0);
    Ok(())
}

#[test]
fn a_zero_frame_rate_in_the_container_is_read_as_ffmpeg_guesses() -> TestResult {
    // An AVI whose header says 0 frames per second: FFmpeg substitutes 25 and says so
    // only in its log, which OpenCV does not pass on. The summary states the rate used
    // and where it came from, so a reader can see it; `--fps` sets the real one.
    let dir = tempfile::tempdir()?;
    let avi = dir.path().join("fps-zero.avi");
    let mut bytes = mjpeg_avi(&avi)?;
    patch_u32(&mut bytes, b"strh", 32, 0); // dwRate
    patch_u32(&mut bytes, b"avih", 8, 0); // µs per frame
    std::fs::write(&avi, bytes)?;
    let out = dir.path().join("report");
    let r = main_job(&avi.display().to_string(), &sample("floor.toml"), &[], &out);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    assert_eq!(summary["video"]["fps"], 25.0, "{summary}");
    assert_eq!(summary["video"]["fps_source"], "container", "{summary}");
    Ok(())
}

#[test]
fn a_robot_that_leaves_the_view_gives_a_report_that_says_so() -> TestResult {
    let dir = tempfile::tempdir()?;
    // From frame 90 on, the robot's part of the floor is painted over: it is gone.
    let video = dir.path().join("leaves.mp4");
    ffmpeg(&[
        "-i",
        &sample("video.mp4"),
        "-vf",
        "drawbox=x=380:y=130:w=540:h=400:color=0x7a7a7a@1:t=fill:enable='gte(n,90)'",
        "-c:v",
        "libx264",
        "-crf",
        "23",
        "-pix_fmt",
        "yuv420p",
        &video.display().to_string(),
    ])?;
    let out = dir.path().join("report");
    let r = main_job(
        &video.display().to_string(),
        &sample("floor.toml"),
        &["--freq", "0.5"],
        &out,
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(!r.stderr.contains("panicked"));
    assert!(
        r.stderr.contains("the body was not found in"),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr.contains("1 of the clip's 2 gait cycles left out"),
        "{}",
        r.stderr
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let fraction = summary["tracking"]["detected_fraction"]
        .as_f64()
        .unwrap_or(1.0);
    assert!(fraction < 0.6, "{summary}");
    assert_eq!(summary["velocity"]["cycles"], 1, "{summary}");
    // The one cycle it saw is measured right (truth 6.48 cm/s).
    let speed = summary["velocity"]["speed"].as_f64().unwrap_or(0.0);
    assert!((speed - 6.48).abs() < 0.3, "speed {speed}");
    assert!(r.stdout.contains("Vx (cm/s)"), "{}", r.stdout);
    Ok(())
}

#[test]
fn bands_the_colour_of_the_blocks_are_refused() -> TestResult {
    let dir = tempfile::tempdir()?;
    let robot = corpus("robot-bands-like-blocks.toml");
    let out = dir.path().join("report");
    // Said in robot.toml: refused before any work.
    let r = main_job(
        &sample("video.mp4"),
        &sample("floor.toml"),
        &["--robot", &robot],
        &out,
    );
    assert_refused("robot says blue bands", &r, 2, "markers.color", &out);
    assert!(r.stderr.contains("too close to the floor's block colour"));
    // Seen only in the video: a clip rendered with blue bands, analysed with the robot
    // file that says yellow, finds no bands.
    let trial = dir.path().join("blue-bands");
    let made = srs_track()
        .args(["synth", "--gait", "helical-rolling", "--seed", "3"])
        .args([
            "--freq",
            "1",
            "--duration",
            "1.1",
            "--width",
            "640",
            "--height",
            "360",
        ])
        .args(["--robot", &robot, "--quiet", "--out"])
        .arg(&trial)
        .output()?;
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let r = main_job(
        &trial.join("video.mp4").display().to_string(),
        &trial.join("floor.toml").display().to_string(),
        &["--robot", &sample("robot.toml")],
        &out,
    );
    assert_refused("video shows blue bands", &r, 1, "no bands", &out);
    Ok(())
}

#[test]
fn bad_configs_name_the_file_field_and_line() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("report");
    let video = sample("video.mp4");
    // (file, as floor or robot, the field and line the message must name, and what
    // else it must say)
    let cases: [(&str, bool, &str, &str); 18] = [
        (
            "floor-syntax.toml",
            true,
            "line 8: not valid TOML",
            "invalid table header",
        ),
        (
            "floor-unknown-key.toml",
            true,
            "line 6: colour",
            "unknown field",
        ),
        (
            "floor-wrong-type.toml",
            true,
            "line 7: blocks.size",
            "invalid type",
        ),
        ("floor-nan.toml", true, "line 7: blocks.size", "got NaN"),
        (
            "floor-infinite.toml",
            true,
            "line 10: block[0].center",
            "finite",
        ),
        (
            "floor-negative-size.toml",
            true,
            "line 7: blocks.size",
            "got -10",
        ),
        (
            "floor-duplicate-ids.toml",
            true,
            "line 18: block[2].id",
            "unique",
        ),
        ("floor-collinear.toml", true, "block", "on one line"),
        (
            "floor-coincident.toml",
            true,
            "line 16: block[2].center",
            "overlaps",
        ),
        (
            "floor-three-blocks.toml",
            true,
            "block",
            "at least 4 blocks",
        ),
        ("floor-no-blocks.toml", true, "blocks", "missing field"),
        (
            "robot-syntax.toml",
            false,
            "line 8: not valid TOML",
            "invalid array",
        ),
        (
            "robot-unknown-key.toml",
            false,
            "line 8: stiffness",
            "unknown field",
        ),
        (
            "robot-wrong-type.toml",
            false,
            "line 4: sections",
            "invalid type",
        ),
        ("robot-nan.toml", false, "line 7: radius", "got NaN"),
        (
            "robot-infinite.toml",
            false,
            "line 5: section_length",
            "got inf",
        ),
        (
            "robot-negative-size.toml",
            false,
            "line 5: section_length",
            "got -240",
        ),
        (
            "robot-bands-like-blocks.toml",
            false,
            "line 11: markers.color",
            "block colour",
        ),
    ];
    for (file, is_floor, field, message) in cases {
        let path = corpus(file);
        let r = if is_floor {
            main_job(&video, &path, &[], &out)
        } else {
            main_job(&video, &sample("floor.toml"), &["--robot", &path], &out)
        };
        assert_refused(file, &r, 2, message, &out);
        assert!(
            r.stderr.contains(&format!("{file}: ")) && r.stderr.contains(field),
            "{file}: expected the file and {field:?} in {}",
            r.stderr
        );
    }
    // The same floor files through `calibrate`.
    for file in ["floor-nan.toml", "floor-three-blocks.toml"] {
        let o = out.display().to_string();
        let r = run(&["calibrate", &video, "--calib", &corpus(file), "--out", &o]);
        assert_refused(file, &r, 2, file, &out);
    }
    Ok(())
}

#[test]
fn bad_numbers_on_the_command_line_are_refused() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("report");
    let video = sample("video.mp4");
    let floor = sample("floor.toml");
    let cases: [(&[&str], &str); 6] = [
        (&["--freq", "0"], "--freq: must be a frequency"),
        (&["--freq", "nan"], "--freq"),
        (&["--fps", "0"], "--fps: must be a finite frame rate"),
        (&["--fps", "inf"], "--fps"),
        (&["--start=-1"], "--start: must be a finite time"),
        (
            &["--start", "2", "--end", "1"],
            "--end: must be after --start",
        ),
    ];
    for (extra, message) in cases {
        let r = main_job(&video, &floor, extra, &out);
        assert_refused(&format!("{extra:?}"), &r, 2, message, &out);
    }
    let o = dir.path().join("synth").display().to_string();
    let r = run(&["synth", "--gait", "sidewinding", "--freq", "0", "--out", &o]);
    assert_refused(
        "synth --freq 0",
        &r,
        2,
        "--freq: must be a gait frequency",
        Path::new(&o),
    );
    Ok(())
}

#[test]
fn bad_manifests_are_refused_or_their_rows_named() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out: PathBuf = dir.path().join("batch");
    let o = out.display().to_string();
    let r = run(&[
        "batch",
        &corpus("manifest-missing-columns.csv"),
        "--out",
        &o,
        "--quiet",
    ]);
    assert_refused("missing columns", &r, 2, "column", &out);
    // A row with a gait frequency of 0 is named, with its line, and not run.
    let manifest = dir.path().join("trials.csv");
    std::fs::write(
        &manifest,
        format!(
            "video,calib,robot,gait,freq_hz,pressure_bar,label\n{},{},,helical-rolling,0,1.0,zero-freq\n",
            sample("video.mp4"),
            sample("floor.toml")
        ),
    )?;
    let r = run(&[
        "batch",
        &manifest.display().to_string(),
        "--out",
        &o,
        "--quiet",
    ]);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(!r.stderr.contains("panicked"));
    let batch_md = std::fs::read_to_string(out.join("batch.md"))?;
    assert!(
        batch_md.contains("| 2 | zero-freq | not run:") && batch_md.contains("freq_hz"),
        "{batch_md}"
    );
    Ok(())
}
