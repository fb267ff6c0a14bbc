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
