//! Calibration on real photos: the ChArUco board of OpenCV's tutorials
//! (`tests/data/charuco/`, Apache-2.0), whose chessboard corners are not markers and
//! so check the marker calibration independently.
//!
//! Method: calibrate on the 17 ArUco markers (`floor.toml`), project each of the 24
//! inner chessboard corners into the image with our homography, refine it there with
//! OpenCV's `cornerSubPix` (the corner as the image shows it), map it back onto the
//! board with our `floor_from_image`, and compare with its layout position. Reference:
//! OpenCV's plain `detectMarkers` + `findHomography` gives 0.57–0.79 mm mean on these
//! photos (nominal print scale); the issue asks for at most 0.8 mm on every photo.

#![allow(clippy::print_stderr)]

mod common;

use common::{repo_path, TestResult};
use nalgebra::Point2;
use opencv::core::{Mat, Point2f, Size, TermCriteria, Vector};
use opencv::imgproc;
use srs_track::calibration::{self, blocks::frame_to_mat, homography};
use srs_track::config::FloorLayout;
use srs_track::video::read_image;

const PHOTOS: [&str; 5] = [
    "img_00.jpg",
    "img_02.jpg",
    "img_03.jpg",
    "choriginal.jpg",
    "chocclusion_original.jpg",
];

fn chessboard_corners() -> Result<Vec<Point2<f64>>, Box<dyn std::error::Error>> {
    let board: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(repo_path(
        "tests/data/charuco/board.json",
    ))?)?;
    let corners = board["chessboard_inner_corners_mm"]
        .as_array()
        .ok_or("no corners")?;
    corners
        .iter()
        .map(|c| {
            Ok(Point2::new(
                c[0].as_f64().ok_or("x")?,
                c[1].as_f64().ok_or("y")?,
            ))
        })
        .collect()
}

#[test]
fn charuco_photos_calibrate_within_0_8_mm() -> TestResult {
    let layout = FloorLayout::load(&repo_path("tests/data/charuco/floor.toml"))?;
    let truth = chessboard_corners()?;
    assert_eq!(truth.len(), 24);
    for photo in PHOTOS {
        let frame = read_image(&repo_path(&format!("tests/data/charuco/{photo}")))?;
        let cal = calibration::calibrate(&frame, &layout)?;
        let h = cal.image_from_floor();
        let mut gray = Mat::default();
        imgproc::cvt_color_def(&frame_to_mat(&frame)?, &mut gray, imgproc::COLOR_BGR2GRAY)?;
        let mut seeds: Vector<Point2f> = truth
            .iter()
            .map(|p| {
                let q = homography::apply(&h, p);
                Point2f::new(q.x as f32, q.y as f32)
            })
            .collect();
        imgproc::corner_sub_pix(
            &gray,
            &mut seeds,
            Size::new(5, 5),
            Size::new(-1, -1),
            TermCriteria::new(
                opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS,
                40,
                1e-3,
            )?,
        )?;
        let errors: Vec<f64> = seeds
            .iter()
            .zip(&truth)
            .map(|(px, p)| (cal.point_in_floor(&Point2::new(px.x as f64, px.y as f64)) - p).norm())
            .collect();
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let max = errors.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "{photo}: {} markers, RMS {:.3} px, chessboard corners {:.3} mm mean, {:.3} mm max",
            cal.blocks, cal.reprojection_rms_px, mean, max
        );
        assert!(mean <= 0.8, "{photo}: {mean} mm mean");
    }
    Ok(())
}

/// A floor.toml of four colour blocks with `blocks` replaced by `blocks_toml`.
fn floor_toml(blocks_toml: &str, centres: &[(f64, f64)]) -> String {
    let mut text = format!("units = \"cm\"\n\n[blocks]\n{blocks_toml}\nsize = 10.0\n");
    for (i, (x, y)) in centres.iter().enumerate() {
        text.push_str(&format!("\n[[block]]\ncenter = [{x}, {y}]\nid = {i}\n"));
    }
    text
}

const SPREAD: [(f64, f64); 4] = [(0.0, 0.0), (100.0, 0.0), (80.0, 90.0), (-20.0, 60.0)];

fn blank_png(path: &std::path::Path, bgr: [f64; 3]) -> TestResult {
    let img = Mat::new_rows_cols_with_default(
        120,
        160,
        opencv::core::CV_8UC3,
        opencv::core::Scalar::new(bgr[0], bgr[1], bgr[2], 0.0),
    )?;
    assert!(opencv::imgcodecs::imwrite_def(
        path.to_str().ok_or("path")?,
        &img
    )?);
    Ok(())
}

fn calibrate_fails(image: &std::path::Path, floor: &str) -> (i32, String) {
    let dir = image.parent().expect("in a folder");
    let toml = dir.join("floor.toml");
    std::fs::write(&toml, floor).expect("writes");
    common::failure(
        common::srs_track()
            .arg("calibrate")
            .arg(image)
            .arg("--calib")
            .arg(&toml)
            .arg("--out")
            .arg(dir.join("out")),
    )
}

#[test]
fn bad_calibration_inputs_get_one_clear_error() -> TestResult {
    let dir = tempfile::tempdir()?;
    let carpet = dir.path().join("carpet.png");
    blank_png(&carpet, [122.0, 138.0, 150.0])?;
    let colour = "kind = \"color\"\ncolor = \"#1e4bd2\"";
    let cases: Vec<(&str, String, i32, &str)> = vec![
        (
            "no blocks in the frame",
            floor_toml(colour, &SPREAD),
            1,
            "found 0 block",
        ),
        (
            "fewer than 4 blocks",
            floor_toml(colour, &SPREAD[..3]),
            2,
            "at least 4 blocks",
        ),
        (
            "collinear blocks",
            floor_toml(
                colour,
                &[(0.0, 0.0), (50.0, 0.0), (100.0, 0.0), (150.0, 0.0)],
            ),
            2,
            "one line",
        ),
        (
            "coincident blocks",
            floor_toml(
                colour,
                &[(0.0, 0.0), (3.0, 0.0), (100.0, 0.0), (50.0, 80.0)],
            ),
            2,
            "overlaps",
        ),
        (
            "unknown dictionary",
            floor_toml("kind = \"aruco\"\ndictionary = \"DICT_9X9_1\"", &SPREAD),
            2,
            "unknown ArUco dictionary",
        ),
        (
            "colour of half the frame",
            floor_toml("kind = \"color\"\ncolor = \"#968a7a\"", &SPREAD),
            2,
            "matches 100 % of the frame",
        ),
    ];
    for (what, floor, code, says) in cases {
        let (got, stderr) = calibrate_fails(&carpet, &floor);
        assert_eq!(got, code, "{what}: {stderr}");
        common::assert_one_error_line(&stderr);
        assert!(stderr.contains(says), "{what}: {stderr}");
    }
    // Config errors name the file, field and line.
    let (_, stderr) = calibrate_fails(
        &carpet,
        &floor_toml(colour, &SPREAD).replace("size = 10.0", "size = -10.0"),
    );
    assert!(
        stderr.contains("floor.toml: line 6: blocks.size"),
        "{stderr}"
    );

    let text = dir.path().join("frame.png");
    std::fs::write(&text, "this is not an image")?;
    let (got, stderr) = calibrate_fails(&text, &floor_toml(colour, &SPREAD));
    assert_eq!(got, 2, "{stderr}");
    common::assert_one_error_line(&stderr);
    assert!(stderr.contains("cannot be read as an image"), "{stderr}");
    Ok(())
}

#[test]
fn calibrate_writes_its_report_for_a_sample_clip() -> TestResult {
    let dir = tempfile::tempdir()?;
    let assert = common::srs_track()
        .arg("calibrate")
        .arg(repo_path("samples/helical-rolling/video.mp4"))
        .arg("--calib")
        .arg(repo_path("samples/helical-rolling/floor.toml"))
        .arg("--out")
        .arg(dir.path())
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&assert.get_output().stdout).into_owned();
    assert!(stdout.contains("10 blocks (40 corners)"), "{stdout}");
    for name in ["calibration.json", "detections.png", "rectified.png"] {
        assert!(
            std::fs::metadata(dir.path().join(name))?.len() > 1000,
            "{name}"
        );
    }
    let cal: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(
        dir.path().join("calibration.json"),
    )?)?;
    let truth: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(repo_path(
        "samples/helical-rolling/truth.json",
    ))?)?;
    let rms = cal["reprojection_rms_px"].as_f64().ok_or("rms")?;
    assert!(rms <= 0.3, "RMS {rms} px on the H.264 sample");
    let height = cal["camera"]["height"].as_f64().ok_or("height")?;
    let true_height = truth["camera"]["height"].as_f64().ok_or("true height")?;
    assert!(
        ((height - true_height) / true_height).abs() < 0.01,
        "height {height} vs {true_height}"
    );
    Ok(())
}

#[test]
fn blocks_off_the_layout_and_layout_blocks_out_of_view_are_reported() -> TestResult {
    // The board's floor.toml without marker 16, plus a marker 40 that is not on it.
    let text = std::fs::read_to_string(repo_path("tests/data/charuco/floor.toml"))?;
    let without_16 = text.replace("[[block]]\ncenter = [140.0, -260.0]\nid = 16\n", "");
    assert_ne!(without_16, text, "marker 16 is in the file");
    let edited = format!("{without_16}\n[[block]]\ncenter = [400.0, 400.0]\nid = 40\n");
    let layout = FloorLayout::from_toml(&edited, std::path::Path::new("edited.toml"))?;
    let frame = read_image(&repo_path("tests/data/charuco/img_00.jpg"))?;
    let cal = calibration::calibrate(&frame, &layout)?;
    assert_eq!(cal.blocks, 16, "the fit goes on with the other markers");
    assert_eq!(
        cal.unseen_blocks,
        vec![16],
        "block[16] (id 40) is not in the photo"
    );
    assert_eq!(
        cal.unmatched_detections.len(),
        1,
        "marker 16 is seen but not in the layout"
    );
    assert_eq!(cal.warnings.len(), 2, "{:?}", cal.warnings);
    Ok(())
}

/// A left-handed layout (the board's Y mirrored) puts the camera below the floor; the
/// warning that says so names the user's layout file, on stdout and in
/// `calibration.json` alike.
#[test]
fn the_below_the_floor_warning_names_the_users_layout_file() -> TestResult {
    let dir = tempfile::tempdir()?;
    let layout = common::mirrored_board_layout(dir.path())?;
    let out = dir.path().join("report");
    let assert = common::srs_track()
        .arg("calibrate")
        .arg(repo_path("tests/data/charuco/img_00.jpg"))
        .arg("--calib")
        .arg(&layout)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&assert.get_output().stdout).into_owned();
    let named = format!("are {}'s X and Y left-handed", layout.display());
    assert!(stdout.contains(&named), "{stdout}");
    let cal: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json"))?)?;
    let warnings = cal["warnings"].as_array().ok_or("warnings")?;
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().is_some_and(|w| w.contains(&named))),
        "{warnings:?}"
    );
    assert!(
        !warnings
            .iter()
            .any(|w| w.as_str().is_some_and(|w| w.contains("floor.toml"))),
        "{warnings:?}"
    );
    Ok(())
}

/// A floor fit that misses the block corners by more than an outlier block would
/// says so (here a left-handed layout: each marker's corners mirrored); the same
/// photo with its right layout gets no such warning.
#[test]
fn a_floor_fit_that_misses_its_corners_is_reported() -> TestResult {
    let dir = tempfile::tempdir()?;
    let frame = read_image(&repo_path("tests/data/charuco/img_00.jpg"))?;
    let miss = "misses the block corners";
    let mirrored = FloorLayout::load(&common::mirrored_board_layout(dir.path())?)?;
    let cal = calibration::calibrate(&frame, &mirrored)?;
    assert!(
        cal.reprojection_rms_px > calibration::HIGH_RMS_PX,
        "RMS {} px",
        cal.reprojection_rms_px
    );
    let warned: Vec<&String> = cal.warnings.iter().filter(|w| w.contains(miss)).collect();
    assert_eq!(warned.len(), 1, "{:?}", cal.warnings);
    assert!(
        warned[0].contains(&format!("{:.1} px", cal.reprojection_rms_px)),
        "{warned:?}"
    );
    let right = FloorLayout::load(&repo_path("tests/data/charuco/floor.toml"))?;
    let cal = calibration::calibrate(&frame, &right)?;
    assert!(
        cal.reprojection_rms_px < 1.0,
        "RMS {}",
        cal.reprojection_rms_px
    );
    assert!(
        cal.warnings.iter().all(|w| !w.contains(miss)),
        "{:?}",
        cal.warnings
    );
    Ok(())
}
