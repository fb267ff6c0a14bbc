//! The command line, end to end: `srs-track model` writes every file of its report,
//! reproduces MATH.md's reference values through `--joints`, and refuses bad input
//! with exit status 2 and one `error:` line.

mod common;

use std::path::Path;

use common::{assert_one_error_line, failure, repo_path, srs_track, TestResult};
use serde_json::Value;

fn read_json(path: &Path) -> Result<Value, Box<dyn std::error::Error>> {
    Ok(serde_json::from_str(&std::fs::read_to_string(path)?)?)
}

/// One `shape.csv` row: step, point, [x, y, z].
type ShapeRow = (usize, usize, [f64; 3]);

/// `shape.csv` rows of kind `fit`.
fn fit_points(path: &Path) -> Result<Vec<ShapeRow>, Box<dyn std::error::Error>> {
    let mut reader = csv::Reader::from_path(path)?;
    let mut out = Vec::new();
    for record in reader.records() {
        let r = record?;
        if &r[1] == "fit" {
            out.push((
                r[0].parse()?,
                r[2].parse()?,
                [r[3].parse()?, r[4].parse()?, r[5].parse()?],
            ));
        }
    }
    Ok(out)
}

const MODEL_FILES: [&str; 8] = [
    "joints.csv",
    "shape.csv",
    "contacts.csv",
    "summary.json",
    "joints.png",
    "joints.svg",
    "shapes.png",
    "shapes.svg",
];

#[test]
fn sidewinding_model_writes_every_file_and_the_reference_figures() -> TestResult {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("sw");
    let assert = srs_track()
        .args(["model", "--gait", "sidewinding", "--quiet", "--out"])
        .arg(&out)
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&assert.get_output().stdout).into_owned();
    assert!(stdout.contains("predicted contact mode 2"), "{stdout}");
    for name in MODEL_FILES {
        let meta = std::fs::metadata(out.join(name))?;
        assert!(meta.len() > 0, "{name} is empty");
    }
    let summary = read_json(&out.join("summary.json"))?;
    assert_eq!(summary["predicted_mode"], 2);
    assert_eq!(summary["contacts"]["histogram"]["2"], 18);
    assert_eq!(summary["contacts"]["histogram"]["3"], 2);
    let cost_t0 = summary["fit"]["cost_t0"].as_f64().ok_or("fit.cost_t0")?;
    assert!(cost_t0 <= 2.428286 + 1e-5, "F(t=0) = {cost_t0}");

    // l_i1 + l_i2 + l_i3 = 0 in every row; 20 rows; 14 columns.
    let mut reader = csv::Reader::from_path(out.join("joints.csv"))?;
    assert_eq!(reader.headers()?.len(), 14);
    let mut rows = 0;
    for record in reader.records() {
        let r = record?;
        let values: Vec<f64> = r
            .iter()
            .skip(2)
            .map(|v| v.parse())
            .collect::<Result<_, _>>()?;
        for section in values.chunks(3) {
            let sum: f64 = section.iter().sum();
            assert!(sum.abs() < 1e-12, "row {rows}: sum {sum}");
        }
        rows += 1;
    }
    assert_eq!(rows, 20);

    // The SVG is a real chart, with the panels' captions in it.
    let svg = std::fs::read_to_string(out.join("joints.svg"))?;
    assert!(
        svg.contains("Section 4") && svg.contains("<polyline"),
        "joints.svg has no chart"
    );
    Ok(())
}

#[test]
fn helical_rolling_predicts_two_contacts() -> TestResult {
    let dir = tempfile::tempdir()?;
    srs_track()
        .args([
            "model",
            "--gait",
            "helical-rolling",
            "--steps",
            "6",
            "--quiet",
            "--out",
        ])
        .arg(dir.path())
        .assert()
        .success();
    let summary = read_json(&dir.path().join("summary.json"))?;
    assert_eq!(summary["predicted_mode"], 2);
    assert_eq!(summary["steps"], 6);
    let cost = summary["fit"]["cost_max"].as_f64().ok_or("fit.cost_max")?;
    assert!(cost <= 6.2551e-4 + 1e-5, "F = {cost}");
    Ok(())
}

#[test]
fn joints_csv_fed_back_reproduces_the_fit() -> TestResult {
    let dir = tempfile::tempdir()?;
    let first = dir.path().join("fit");
    srs_track()
        .args([
            "model",
            "--gait",
            "sidewinding",
            "--steps",
            "5",
            "--quiet",
            "--out",
        ])
        .arg(&first)
        .assert()
        .success();
    let second = dir.path().join("fk");
    srs_track()
        .args(["model", "--quiet", "--joints"])
        .arg(first.join("joints.csv"))
        .arg("--out")
        .arg(&second)
        .assert()
        .success();
    let a = fit_points(&first.join("shape.csv"))?;
    let b = fit_points(&second.join("shape.csv"))?;
    assert_eq!(a.len(), 5 * 61);
    assert_eq!(a.len(), b.len());
    for (p, q) in a.iter().zip(&b) {
        assert_eq!((p.0, p.1), (q.0, q.1));
        for k in 0..3 {
            assert!((p.2[k] - q.2[k]).abs() < 2e-6, "{p:?} vs {q:?}");
        }
    }
    // The same contacts, too.
    let ca = std::fs::read_to_string(first.join("contacts.csv"))?;
    let cb = std::fs::read_to_string(second.join("contacts.csv"))?;
    assert_eq!(ca, cb);
    Ok(())
}

#[test]
fn joints_forward_kinematics_matches_math_md() -> TestResult {
    // qA of MATH.md §8 in mm (the robot file's units), l_i3 left out.
    let dir = tempfile::tempdir()?;
    let joints = dir.path().join("qa.csv");
    std::fs::write(
        &joints,
        "l11,l12,l21,l22,l31,l32,l41,l42\n10,-5,-8,12,0,15,-12,-4\n",
    )?;
    let out = dir.path().join("out");
    srs_track()
        .args(["model", "--quiet", "--joints"])
        .arg(&joints)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let points = fit_points(&out.join("shape.csv"))?;
    let at = |k: usize| {
        points
            .iter()
            .find(|p| p.1 == k)
            .map(|p| p.2)
            .ok_or("missing point")
    };
    // 1e-6 m = 1e-3 mm.
    let close = |p: [f64; 3], e: [f64; 3]| (0..3).all(|k| (p[k] - e[k]).abs() < 1e-3);
    assert!(
        close(at(15)?, [-87.845, 0.0, 217.022]),
        "ξ = 1: {:?}",
        at(15)?
    );
    assert!(
        close(at(60)?, [-41.033, -544.427, 563.416]),
        "tip: {:?}",
        at(60)?
    );
    Ok(())
}

#[test]
fn inconsistent_third_actuator_is_refused() -> TestResult {
    let dir = tempfile::tempdir()?;
    let joints = dir.path().join("bad.csv");
    std::fs::write(
        &joints,
        "step,phase,l11,l12,l13,l21,l22,l23,l31,l32,l33,l41,l42,l43\n0,0,1,2,-3,0,0,0,0,0,0,1,1,1\n",
    )?;
    let (code, stderr) = failure(
        srs_track()
            .args(["model", "--quiet", "--joints"])
            .arg(&joints),
    );
    assert_eq!(code, 2);
    assert_one_error_line(&stderr);
    assert!(
        stderr.contains("line 2") && stderr.contains("l43"),
        "{stderr}"
    );
    Ok(())
}

#[test]
fn bad_robot_file_names_field_and_line() -> TestResult {
    let dir = tempfile::tempdir()?;
    let robot = dir.path().join("robot.toml");
    let text = std::fs::read_to_string(repo_path("calib/srs4.toml"))?
        .replace("radius = 20.0", "radius = -20.0");
    std::fs::write(&robot, text)?;
    let (code, stderr) = failure(
        srs_track()
            .args(["model", "--gait", "sidewinding", "--quiet", "--robot"])
            .arg(&robot)
            .arg("--out")
            .arg(dir.path().join("out")),
    );
    assert_eq!(code, 2);
    assert_one_error_line(&stderr);
    assert!(
        stderr.contains("robot.toml") && stderr.contains("line 11") && stderr.contains("radius"),
        "{stderr}"
    );
    assert!(
        !dir.path().join("out").exists(),
        "nothing is written for a bad input"
    );
    Ok(())
}

#[test]
fn bad_flags_and_missing_files_exit_2() {
    let cases: [&[&str]; 7] = [
        &["model", "--gait", "sidewinding", "--steps", "0"],
        &["model", "--gait", "helical-rolling", "--rest", "a"],
        &["model", "--gait", "sidewinding", "--fy", "0"],
        &["model", "--gait", "sidewinding", "--tol-mm", "-1"],
        &["model", "--joints", "/nonexistent/joints.csv"],
        &[
            "model",
            "--gait",
            "sidewinding",
            "--robot",
            "/nonexistent/robot.toml",
        ],
        &["model", "--gait", "crawling"],
    ];
    for args in cases {
        let (code, stderr) = failure(srs_track().args(args).arg("--quiet"));
        assert_eq!(code, 2, "{args:?}: {stderr}");
        assert!(stderr.starts_with("error:"), "{args:?}: {stderr}");
    }
}

#[test]
fn unwritable_output_folder_is_a_clear_error() -> TestResult {
    let dir = tempfile::tempdir()?;
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "not a folder")?;
    let (code, stderr) = failure(
        srs_track()
            .args([
                "model",
                "--gait",
                "helical-rolling",
                "--steps",
                "2",
                "--quiet",
                "--out",
            ])
            .arg(blocker.join("out")),
    );
    assert_eq!(code, 2);
    assert_one_error_line(&stderr);
    assert!(stderr.contains("--out"), "{stderr}");
    Ok(())
}

#[test]
fn table_and_batch_refuse_missing_files() {
    let cases: [&[&str]; 2] = [&["table", "no-such.json"], &["batch", "no-such.csv"]];
    for args in cases {
        let (code, stderr) = failure(srs_track().args(args));
        assert_eq!(code, 2, "{args:?}");
        assert_one_error_line(&stderr);
        assert!(stderr.contains("no-such"), "{stderr}");
    }
}

#[test]
fn out_folder_never_overwrites_the_input() -> TestResult {
    let dir = tempfile::tempdir()?;
    let joints = dir.path().join("joints.csv");
    let text = "l11,l12,l21,l22,l31,l32,l41,l42\n10,-5,-8,12,0,15,-12,-4\n";
    std::fs::write(&joints, text)?;
    let (code, stderr) = failure(
        srs_track()
            .args(["model", "--quiet", "--joints"])
            .arg(&joints)
            .arg("--out")
            .arg(dir.path()),
    );
    assert_eq!(code, 2);
    assert_one_error_line(&stderr);
    assert_eq!(
        std::fs::read_to_string(&joints)?,
        text,
        "the input is untouched"
    );
    Ok(())
}
