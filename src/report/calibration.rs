//! The `calibrate` report: `calibration.json`, `detections.png` (the frame with every
//! block found, its index and residual) and `rectified.png` (the floor seen from
//! straight above through the fitted homography, the layout drawn over it).

use std::path::Path;

use nalgebra::{Matrix3, Point2};
use opencv::core::{Mat, Point, Scalar, Size, Vector};
use opencv::imgproc;

use super::{create_out_dir, write_atomic, write_error};
use crate::calibration::{blocks::frame_to_mat, homography, layout_corners, FloorCalibration};
use crate::config::FloorLayout;
use crate::error::{Error, Result};
use crate::video::Frame;

/// Width of `rectified.png` in pixels.
const RECTIFIED_WIDTH: f64 = 1200.0;

pub(crate) fn cv(path: &Path) -> impl Fn(opencv::Error) -> Error + '_ {
    move |e| write_error(path, e)
}

pub(crate) fn pt(p: Point2<f64>) -> Point {
    Point::new(p.x.round() as i32, p.y.round() as i32)
}

/// Text with a dark outline, readable on any floor.
pub(crate) fn outlined_text(
    img: &mut Mat,
    text: &str,
    at: Point,
    scale: f64,
    colour: Scalar,
    path: &Path,
) -> Result<()> {
    for (c, thickness) in [(Scalar::all(0.0), 3), (colour, 1)] {
        imgproc::put_text(
            img,
            text,
            at,
            imgproc::FONT_HERSHEY_SIMPLEX,
            scale,
            c,
            thickness,
            imgproc::LINE_AA,
            false,
        )
        .map_err(cv(path))?;
    }
    Ok(())
}

pub(crate) fn encode_png(path: &Path, image: &Mat) -> Result<()> {
    let mut buf: Vector<u8> = Vector::new();
    opencv::imgcodecs::imencode_def(".png", image, &mut buf).map_err(cv(path))?;
    write_atomic(path, |w| w.write_all(buf.as_slice()))
}

/// Files `calibrate` writes into its folder.
pub const CALIBRATION_FILES: [&str; 3] = ["calibration.json", "detections.png", "rectified.png"];

/// Writes the calibration's files into `out`.
pub fn write(
    calibration: &FloorCalibration,
    layout: &FloorLayout,
    frame: &Frame,
    source: &str,
    out: &Path,
) -> Result<()> {
    create_out_dir(out)?;
    let json_path = out.join("calibration.json");
    let mut value = serde_json::to_value(calibration).map_err(|e| write_error(&json_path, e))?;
    value["source"] = serde_json::Value::String(source.to_string());
    let json = serde_json::to_string_pretty(&value).map_err(|e| write_error(&json_path, e))?;
    write_atomic(&json_path, |w| writeln!(w, "{json}"))?;
    let detections = out.join("detections.png");
    encode_png(
        &detections,
        &draw_detections(calibration, layout, frame, &detections)?,
    )?;
    let rectified = out.join("rectified.png");
    encode_png(
        &rectified,
        &draw_rectified(calibration, layout, frame, &rectified)?,
    )
}

fn draw_detections(
    cal: &FloorCalibration,
    layout: &FloorLayout,
    frame: &Frame,
    path: &Path,
) -> Result<Mat> {
    let mut img = frame_to_mat(frame)?;
    let green = Scalar::new(60.0, 220.0, 60.0, 0.0);
    let red = Scalar::new(40.0, 40.0, 230.0, 0.0);
    let orange = Scalar::new(0.0, 160.0, 255.0, 0.0);
    let h = cal.image_from_floor();
    let scale = (frame.width as f64 / 1280.0).max(0.4);
    for fit in &cal.block_fits {
        let colour = if fit.used { green } else { red };
        let corners: Vector<Point> = fit
            .corners_px
            .iter()
            .map(|c| pt(Point2::new(c[0], c[1])))
            .collect();
        let mut polys: Vector<Vector<Point>> = Vector::new();
        polys.push(corners);
        imgproc::polylines(&mut img, &polys, true, colour, 2, imgproc::LINE_AA, 0)
            .map_err(cv(path))?;
        // Where the fit puts the layout's corners.
        for c in layout_corners(layout, fit.index) {
            let q = homography::apply(&h, &c);
            imgproc::circle(
                &mut img,
                pt(q),
                2,
                Scalar::new(255.0, 255.0, 255.0, 0.0),
                -1,
                imgproc::LINE_AA,
                0,
            )
            .map_err(cv(path))?;
        }
        let label = match fit.id {
            Some(id) => format!("#{} id {id} {:.2}px", fit.index, fit.residual_px),
            None => format!("#{} {:.2}px", fit.index, fit.residual_px),
        };
        let at = Point2::new(fit.centre_px[0] + 12.0, fit.centre_px[1] - 12.0);
        outlined_text(&mut img, &label, pt(at), 0.5 * scale, colour, path)?;
    }
    for c in &cal.unmatched_detections {
        imgproc::circle(
            &mut img,
            pt(Point2::new(c[0], c[1])),
            10,
            orange,
            2,
            imgproc::LINE_AA,
            0,
        )
        .map_err(cv(path))?;
    }
    let title = format!(
        "{} blocks, {} corners, RMS {:.3} px{}",
        cal.blocks,
        cal.points,
        cal.reprojection_rms_px,
        cal.camera.as_ref().map_or(String::new(), |c| format!(
            ", camera {:.1} {} above the floor",
            c.height, cal.units
        ))
    );
    outlined_text(
        &mut img,
        &title,
        Point::new(12, 28),
        0.7 * scale,
        Scalar::all(255.0),
        path,
    )?;
    Ok(img)
}

fn draw_rectified(
    cal: &FloorCalibration,
    layout: &FloorLayout,
    frame: &Frame,
    path: &Path,
) -> Result<Mat> {
    // The view: the layout's extent with a margin of its size / 4, +Y up.
    let corners: Vec<Point2<f64>> = (0..layout.block.len())
        .flat_map(|i| layout_corners(layout, i))
        .collect();
    let (mut lo, mut hi) = (
        Point2::new(f64::INFINITY, f64::INFINITY),
        Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for c in &corners {
        lo = Point2::new(lo.x.min(c.x), lo.y.min(c.y));
        hi = Point2::new(hi.x.max(c.x), hi.y.max(c.y));
    }
    let margin = ((hi.x - lo.x).max(hi.y - lo.y) / 4.0).max(layout.blocks.size);
    let (lo, hi) = (
        lo - nalgebra::Vector2::repeat(margin),
        hi + nalgebra::Vector2::repeat(margin),
    );
    let s = RECTIFIED_WIDTH / (hi.x - lo.x);
    let size = Size::new(RECTIFIED_WIDTH as i32, ((hi.y - lo.y) * s).round() as i32);
    let view_from_floor = Matrix3::new(s, 0.0, -s * lo.x, 0.0, -s, s * hi.y, 0.0, 0.0, 1.0);
    let m = view_from_floor * cal.floor_from_image();
    let m_cv = Mat::from_slice_2d(&[
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ])
    .map_err(cv(path))?;
    let src = frame_to_mat(frame)?;
    let mut view = Mat::default();
    imgproc::warp_perspective(
        &src,
        &mut view,
        &m_cv,
        size,
        imgproc::INTER_LINEAR,
        opencv::core::BORDER_CONSTANT,
        Scalar::all(40.0),
    )
    .map_err(cv(path))?;
    let green = Scalar::new(60.0, 220.0, 60.0, 0.0);
    for i in 0..layout.block.len() {
        let quad: Vector<Point> = layout_corners(layout, i)
            .iter()
            .map(|c| pt(homography::apply(&view_from_floor, c)))
            .collect();
        let mut polys: Vector<Vector<Point>> = Vector::new();
        polys.push(quad);
        imgproc::polylines(&mut view, &polys, true, green, 1, imgproc::LINE_AA, 0)
            .map_err(cv(path))?;
        let c = homography::apply(
            &view_from_floor,
            &Point2::new(layout.block[i].center[0], layout.block[i].center[1]),
        );
        outlined_text(
            &mut view,
            &format!("#{i}"),
            pt(c + nalgebra::Vector2::new(8.0, -8.0)),
            0.5,
            green,
            path,
        )?;
    }
    let title = format!(
        "floor from above, {} per pixel: {:.3}; layout in green",
        cal.units,
        1.0 / s
    );
    outlined_text(
        &mut view,
        &title,
        Point::new(12, 24),
        0.6,
        Scalar::all(255.0),
        path,
    )?;
    Ok(view)
}
