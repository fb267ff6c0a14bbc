//! `srs-track synth` end to end, and the bundled sample clips.

mod common;

use std::path::Path;
use std::process::Command as Process;

use common::{assert_one_error_line, repo_path, srs_track, TestResult};
use serde_json::Value;
use srs_track::video::FrameSource;

fn frames_in(path: &Path) -> Result<(usize, u32, u32), Box<dyn std::error::Error>> {
    let mut source = FrameSource::open(path)?;
    let (mut n, mut size) = (0, (0, 0));
    while let Some(frame) = source.next_frame()? {
        n += 1;
        size = (frame.width, frame.height);
    }
    Ok((n, size.0, size.1))
}

#[test]
fn a_small_trial_writes_every_file_and_its_truth() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial");
    srs_track()
        .args([
            "synth",
            "--gait",
            "helical-rolling",
            "--duration",
            "2.4",
            "--fps",
            "10",
        ])
        .args(["--width", "320", "--height", "180", "--quiet", "--out"])
        .arg(&out)
        .assert()
        .success();
    for name in [
        "video.mp4",
        "floor.toml",
        "robot.toml",
        "truth.csv",
        "truth.json",
    ] {
        assert!(std::fs::metadata(out.join(name))?.len() > 0, "{name}");
    }
    assert_eq!(frames_in(&out.join("video.mp4"))?, (24, 320, 180));

    let truth: Value = serde_json::from_str(&std::fs::read_to_string(out.join("truth.json"))?)?;
    for key in [
        "vx",
        "vy",
        "speed",
        "units",
        "fps",
        "frames",
        "markers",
        "frequency_hz",
        "contacts_mode",
        "contacts_histogram",
        "floor_from_image",
        "image_from_floor",
    ] {
        assert!(!truth[key].is_null(), "truth.json lacks {key}");
    }
    for key in ["K", "distortion", "R", "t", "height"] {
        assert!(
            !truth["camera"][key].is_null(),
            "truth.json camera lacks {key}"
        );
    }
    assert_eq!(truth["frames"], 24);
    assert_eq!(truth["contacts_mode"], 2);

    // 13 bands per frame, every axis point above the floor (the library's locomotion
    // tests check that no skin point is below it).
    let mut reader = csv::Reader::from_path(out.join("truth.csv"))?;
    let mut rows = 0;
    for record in reader.records() {
        let r = record?;
        let z: f64 = r[5].parse()?;
        assert!(z > 0.0, "band axis at z = {z} cm");
        rows += 1;
    }
    assert_eq!(rows, 24 * 13);

    // The floor and robot files it wrote are valid inputs.
    srs_track()
        .args([
            "model",
            "--gait",
            "helical-rolling",
            "--steps",
            "2",
            "--quiet",
            "--robot",
        ])
        .arg(out.join("robot.toml"))
        .arg("--out")
        .arg(dir.path().join("model"))
        .assert()
        .success();
    let floor: toml::Value = toml::from_str(&std::fs::read_to_string(out.join("floor.toml"))?)?;
    assert_eq!(floor["block"].as_array().map(|b| b.len()), Some(10));
    Ok(())
}

#[test]
fn aruco_floor_and_lossless_codec() -> TestResult {
    let dir = tempfile::tempdir()?;
    srs_track()
        .args([
            "synth",
            "--gait",
            "helical-rolling",
            "--duration",
            "2.1",
            "--fps",
            "10",
            "--blocks",
            "aruco",
        ])
        .args([
            "--codec", "ffv1", "--width", "320", "--height", "180", "--quiet", "--out",
        ])
        .arg(dir.path())
        .assert()
        .success();
    assert_eq!(frames_in(&dir.path().join("video.mkv"))?.0, 21);
    let floor = std::fs::read_to_string(dir.path().join("floor.toml"))?;
    assert!(
        floor.contains("kind = \"aruco\"")
            && floor.contains("DICT_4X4_50")
            && floor.contains("id = 9"),
        "{floor}"
    );
    Ok(())
}

/// Every decoded frame of a lossless clip.
fn decoded(path: &Path) -> Result<Vec<Vec<u8>>, Box<dyn std::error::Error>> {
    let mut source = FrameSource::open(path)?;
    let mut frames = Vec::new();
    while let Some(frame) = source.next_frame()? {
        frames.push(frame.bgr);
    }
    Ok(frames)
}

#[test]
fn same_seed_same_trial_other_seed_other_noise() -> TestResult {
    let dir = tempfile::tempdir()?;
    let run = |name: &str, seed: &str| {
        srs_track()
            .args([
                "synth",
                "--gait",
                "helical-rolling",
                "--duration",
                "2.1",
                "--fps",
                "10",
                "--codec",
                "ffv1",
            ])
            .args([
                "--width", "160", "--height", "90", "--quiet", "--seed", seed, "--out",
            ])
            .arg(dir.path().join(name))
            .assert()
            .success();
    };
    run("a", "5");
    run("b", "5");
    run("c", "6");
    let read = |name: &str, file: &str| std::fs::read(dir.path().join(name).join(file));
    assert_eq!(read("a", "truth.csv")?, read("b", "truth.csv")?);
    assert_eq!(read("a", "floor.toml")?, read("b", "floor.toml")?);
    let a = decoded(&dir.path().join("a/video.mkv"))?;
    assert_eq!(
        a,
        decoded(&dir.path().join("b/video.mkv"))?,
        "same seed, same pixels"
    );
    let c = decoded(&dir.path().join("c/video.mkv"))?;
    assert_eq!(a.len(), c.len());
    assert!(
        a.iter().zip(&c).all(|(x, y)| x != y),
        "another seed gives other noise in every frame"
    );
    assert_ne!(
        read("a", "floor.toml")?,
        read("c", "floor.toml")?,
        "and another layout"
    );
    Ok(())
}

#[test]
fn bad_arguments_exit_2_with_one_error_line() {
    let cases: [&[&str]; 6] = [
        &["--gait", "sidewinding", "--duration", "-1"],
        &["--gait", "sidewinding", "--fps", "0"],
        &["--gait", "crawling"],
        &["--gait", "sidewinding", "--slip", "1.5"],
        &["--gait", "sidewinding", "--width", "641"],
        &["--gait", "sidewinding", "--freq", "0"],
    ];
    for args in cases {
        let dir = tempfile::tempdir().expect("temp dir");
        let output = srs_track()
            .arg("synth")
            .args(args)
            .arg("--out")
            .arg(dir.path().join("out"))
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert_one_error_line(&stderr);
        assert!(
            !dir.path().join("out").exists(),
            "{args:?}: nothing written"
        );
    }
}

#[test]
fn samples_exist_and_decode_with_opencv_and_ffprobe() -> TestResult {
    for clip in ["sidewinding", "helical-rolling"] {
        let dir = repo_path(&format!("samples/{clip}"));
        for name in [
            "video.mp4",
            "floor.toml",
            "robot.toml",
            "truth.csv",
            "truth.json",
        ] {
            assert!(
                dir.join(name).is_file(),
                "samples/{clip}/{name} is missing: run `make samples`"
            );
        }
        let size = std::fs::metadata(dir.join("video.mp4"))?.len();
        assert!(
            size <= 2 * 1024 * 1024,
            "samples/{clip}/video.mp4 is {size} bytes, over 2 MB"
        );
        let truth: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json"))?)?;
        let (frames, width, height) = frames_in(&dir.join("video.mp4"))?;
        assert_eq!(
            Some(frames as u64),
            truth["frames"].as_u64(),
            "{clip}: OpenCV frame count"
        );
        assert_eq!((width, height), (1280, 720));

        let probe = Process::new("ffprobe")
            .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
            .args([
                "-show_entries",
                "stream=codec_name,nb_read_frames",
                "-of",
                "csv=p=0",
            ])
            .arg(dir.join("video.mp4"))
            .output()?;
        assert!(probe.status.success(), "ffprobe failed on {clip}");
        let text = String::from_utf8_lossy(&probe.stdout);
        assert_eq!(
            text.trim(),
            format!("h264,{frames}"),
            "{clip}: ffprobe says {text}"
        );
    }
    Ok(())
}
