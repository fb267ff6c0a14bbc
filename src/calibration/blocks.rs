//! Finding the blocks in a frame (OpenCV): colour squares or ArUco markers.
//!
//! - **Colour**: a pixel belongs to a block when its chromaticity (r, g, b)/(r + g + b)
//!   is within [`CHROMA_TOLERANCE`] of the blocks' colour and its brightness within a
//!   factor of 3 of it, which ignores the uneven lighting and flicker that scale all
//!   channels alike. The mask's outer contours that simplify to convex quadrilaterals
//!   of a block's size are blocks.
//! - **ArUco**: OpenCV's `detectMarkers` with sub-pixel corner refinement.
//!
//! Then both kinds get the same refinement ([`refine_quad`]): each side's edge found
//! to sub-pixel across its length, a line fitted to it, corners where lines meet.
//!
//! Results leave this module as nalgebra points (pixels, OpenCV convention).

use nalgebra::Point2;
use opencv::core::{Mat, Point, Point2f, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgproc};

use crate::config::Rgb;
use crate::error::{Error, Result};
use crate::video::Frame;

/// Largest chromaticity distance of a block pixel from the blocks' colour.
pub const CHROMA_TOLERANCE: f64 = 0.07;
/// A colour that covers more than this share of the frame is not a block colour.
const MAX_COLOUR_SHARE: f64 = 0.25;
/// Smallest block area in pixels.
const MIN_BLOCK_AREA_PX: f64 = 30.0;

/// One block found in the image.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Marker id (ArUco); none for colour blocks.
    pub id: Option<u32>,
    /// Corners in pixels. ArUco: OpenCV's order (the marker's top-left, top-right,
    /// bottom-right, bottom-left); colour: counter-clockwise in the image.
    pub corners: [Point2<f64>; 4],
}

impl Detection {
    /// Mean of the corners.
    pub fn centre(&self) -> Point2<f64> {
        Point2::from(
            self.corners
                .iter()
                .fold(nalgebra::Vector2::zeros(), |a, c| a + c.coords)
                / 4.0,
        )
    }
}

fn cv(e: opencv::Error) -> Error {
    Error::Calibration(format!("OpenCV: {e}"))
}

/// The frame as an OpenCV BGR image.
pub fn frame_to_mat(frame: &Frame) -> Result<Mat> {
    let mut mat = Mat::new_rows_cols_with_default(
        frame.height as i32,
        frame.width as i32,
        opencv::core::CV_8UC3,
        opencv::core::Scalar::all(0.0),
    )
    .map_err(cv)?;
    mat.data_bytes_mut()
        .map_err(cv)?
        .copy_from_slice(&frame.bgr);
    Ok(mat)
}

/// Finds solid squares of `colour`.
pub fn detect_colour_blocks(frame: &Frame, colour: Rgb) -> Result<Vec<Detection>> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let [tr, tg, tb] = colour.0.map(f64::from);
    let t_sum = (tr + tg + tb).max(1.0);
    let target = [tr / t_sum, tg / t_sum, tb / t_sum];
    // The edge signal: the colour's component along the blocks' departure from grey,
    // linear in RGB, so a pixel half covered by a block reads half-way.
    let grey = (tr + tg + tb) / 3.0;
    let axis = nalgebra::Vector3::new(tr - grey, tg - grey, tb - grey);
    let axis = if axis.norm() > 1e-9 {
        axis.normalize()
    } else {
        nalgebra::Vector3::new(1.0, 1.0, 1.0) / 3f64.sqrt()
    };
    let mut soft = vec![0f32; w * h];
    let luma: Vec<f32> = frame
        .bgr
        .chunks_exact(3)
        .map(|p| 0.114 * p[0] as f32 + 0.587 * p[1] as f32 + 0.299 * p[2] as f32)
        .collect();
    let mut hard = vec![0u8; w * h];
    let mut count = 0usize;
    for (p, px) in frame.bgr.chunks_exact(3).enumerate() {
        let (b, g, r) = (px[0] as f64, px[1] as f64, px[2] as f64);
        let sum = r + g + b;
        if sum < 1.0 {
            continue;
        }
        let d = ((r / sum - target[0]).powi(2)
            + (g / sum - target[1]).powi(2)
            + (b / sum - target[2]).powi(2))
        .sqrt();
        let ratio = sum / t_sum;
        soft[p] = (r * axis.x + g * axis.y + b * axis.z) as f32;
        if (1.0 / 3.0..=3.0).contains(&ratio) && d < CHROMA_TOLERANCE {
            hard[p] = 255;
            count += 1;
        }
    }
    if count as f64 > MAX_COLOUR_SHARE * (w * h) as f64 {
        return Err(Error::InvalidArgument {
            flag: "blocks.color".into(),
            message: format!(
                "the block colour matches {:.0} % of the frame; choose the blocks' real colour (or blocks that stand out from the floor)",
                100.0 * count as f64 / (w * h) as f64
            ),
        });
    }
    let mask = Mat::new_rows_cols_with_data(h as i32, w as i32, &hard).map_err(cv)?;
    let mut contours: Vector<Vector<Point>> = Vector::new();
    imgproc::find_contours_def(
        &mask,
        &mut contours,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_NONE,
    )
    .map_err(cv)?;
    let max_area = 0.05 * (w * h) as f64;
    let mut found = Vec::new();
    for contour in contours.iter() {
        let area = imgproc::contour_area_def(&contour).map_err(cv)?;
        if !(MIN_BLOCK_AREA_PX..=max_area).contains(&area) {
            continue;
        }
        let perimeter = imgproc::arc_length(&contour, true).map_err(cv)?;
        let mut quad: Vector<Point> = Vector::new();
        imgproc::approx_poly_dp(&contour, &mut quad, 0.05 * perimeter, true).map_err(cv)?;
        if quad.len() != 4 || !imgproc::is_contour_convex(&quad).map_err(cv)? {
            continue;
        }
        // A square seen in perspective: its area fills most of its bounding quad.
        let quad_area = imgproc::contour_area_def(&quad).map_err(cv)?;
        if area < 0.7 * quad_area {
            continue;
        }
        let mut pts: Vec<Point2<f64>> = quad
            .iter()
            .map(|p| Point2::new(p.x as f64, p.y as f64))
            .collect();
        order_counter_clockwise(&mut pts);
        let rough = [pts[0], pts[1], pts[2], pts[3]];
        // Edges from luma where the block differs from its surroundings in brightness
        // (full resolution even in 4:2:0 video), else from the colour signal.
        let signal = if luma_contrast(&luma, w, h, &rough) >= LUMA_CONTRAST {
            &luma
        } else {
            &soft
        };
        let refined = refine_quad(signal, w, h, &rough).unwrap_or(rough);
        let pts = refined;
        found.push(Detection {
            id: None,
            corners: [pts[0], pts[1], pts[2], pts[3]],
        });
    }
    Ok(found)
}

/// Brightness difference (8-bit levels) between a block and its surroundings above
/// which its edges are found in luma.
const LUMA_CONTRAST: f64 = 25.0;

/// Luma difference between a quad's centre and points just outside its sides.
fn luma_contrast(luma: &[f32], w: usize, h: usize, quad: &[Point2<f64>; 4]) -> f64 {
    let centre = Point2::from(
        quad.iter()
            .fold(nalgebra::Vector2::zeros(), |a, p| a + p.coords)
            / 4.0,
    );
    let Some(inside) = sample(luma, w, h, centre) else {
        return 0.0;
    };
    let outside: Vec<f64> = (0..4)
        .filter_map(|k| {
            let mid = Point2::from((quad[k].coords + quad[(k + 1) % 4].coords) / 2.0);
            let out = mid + (mid - centre).normalize() * 3.0;
            sample(luma, w, h, out)
        })
        .collect();
    if outside.is_empty() {
        return 0.0;
    }
    (outside.iter().sum::<f64>() / outside.len() as f64 - inside).abs()
}

/// Half-length of the intensity profile across an edge (px).
const EDGE_REACH_PX: f64 = 3.0;
/// Step along the profile (px).
const EDGE_STEP_PX: f64 = 0.1;
/// Share of each side, at either end, left out near the corners.
const EDGE_TRIM: f64 = 0.18;

/// Bilinear sample of a row-major image.
fn sample(img: &[f32], w: usize, h: usize, p: Point2<f64>) -> Option<f64> {
    if p.x < 0.0 || p.y < 0.0 || p.x > (w - 1) as f64 || p.y > (h - 1) as f64 {
        return None;
    }
    let (x0, y0) = (p.x.floor() as usize, p.y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (p.x - x0 as f64, p.y - y0 as f64);
    let at = |x: usize, y: usize| img[y * w + x] as f64;
    Some(
        (at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx) * (1.0 - fy)
            + (at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx) * fy,
    )
}

/// Refines a quadrilateral's corners to sub-pixel: along each side, the profile across
/// the edge is sampled (bilinear) and the point where it crosses halfway between its
/// two ends is the edge; a line is fitted to those points (total least squares) and
/// adjacent lines are intersected. With anti-aliased edges the half-way crossing is
/// where the edge covers half a pixel, which is unbiased.
pub fn refine_quad(
    img: &[f32],
    w: usize,
    h: usize,
    quad: &[Point2<f64>; 4],
) -> Option<[Point2<f64>; 4]> {
    let mut lines = Vec::with_capacity(4);
    for k in 0..4 {
        let (a, b) = (quad[k], quad[(k + 1) % 4]);
        let along = b - a;
        let length = along.norm();
        if length < 4.0 {
            return None;
        }
        let dir = along / length;
        let normal = nalgebra::Vector2::new(-dir.y, dir.x);
        let count = ((length * (1.0 - 2.0 * EDGE_TRIM)).round() as usize).max(4);
        let mut edge = Vec::with_capacity(count);
        for i in 0..count {
            let t = EDGE_TRIM + (1.0 - 2.0 * EDGE_TRIM) * (i as f64 + 0.5) / count as f64;
            let base = a + along * t;
            let steps = (2.0 * EDGE_REACH_PX / EDGE_STEP_PX) as usize;
            let profile: Option<Vec<f64>> = (0..=steps)
                .map(|j| {
                    sample(
                        img,
                        w,
                        h,
                        base + normal * (-EDGE_REACH_PX + j as f64 * EDGE_STEP_PX),
                    )
                })
                .collect();
            let Some(profile) = profile else { continue };
            let ends = 5;
            let start: f64 = profile[..ends].iter().sum::<f64>() / ends as f64;
            let end: f64 = profile[profile.len() - ends..].iter().sum::<f64>() / ends as f64;
            if (end - start).abs() < 20.0 {
                continue;
            }
            let mid = (start + end) / 2.0;
            // The crossing nearest the middle of the profile.
            let crossing = profile
                .windows(2)
                .enumerate()
                .filter(|(_, v)| (v[0] - mid) * (v[1] - mid) <= 0.0 && v[0] != v[1])
                .map(|(j, v)| j as f64 + (mid - v[0]) / (v[1] - v[0]))
                .min_by(|x, y| {
                    (x - steps as f64 / 2.0)
                        .abs()
                        .total_cmp(&(y - steps as f64 / 2.0).abs())
                });
            if let Some(j) = crossing {
                edge.push(base + normal * (-EDGE_REACH_PX + j * EDGE_STEP_PX));
            }
        }
        if edge.len() < 3 {
            return None;
        }
        lines.push(fit_line(&edge)?);
    }
    let shortest = (0..4)
        .map(|k| (quad[(k + 1) % 4] - quad[k]).norm())
        .fold(f64::INFINITY, f64::min);
    let mut out = [Point2::origin(); 4];
    for k in 0..4 {
        // Corner k joins side k-1 (into it) and side k (out of it).
        out[k] = intersect(&lines[(k + 3) % 4], &lines[k])?;
        // The rough corner (a polygon fit) may cut the corner, but not by a third of a side.
        if (out[k] - quad[k]).norm() > (shortest / 3.0).max(3.0) {
            return None;
        }
    }
    Some(out)
}

/// A line `(point, unit direction)` through points, by total least squares.
fn fit_line(points: &[Point2<f64>]) -> Option<(Point2<f64>, nalgebra::Vector2<f64>)> {
    let n = points.len() as f64;
    let c = points
        .iter()
        .fold(nalgebra::Vector2::zeros(), |a, p| a + p.coords)
        / n;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in points {
        let d = p.coords - c;
        sxx += d.x * d.x;
        syy += d.y * d.y;
        sxy += d.x * d.y;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some((
        Point2::from(c),
        nalgebra::Vector2::new(angle.cos(), angle.sin()),
    ))
}

fn intersect(
    a: &(Point2<f64>, nalgebra::Vector2<f64>),
    b: &(Point2<f64>, nalgebra::Vector2<f64>),
) -> Option<Point2<f64>> {
    let cross = a.1.x * b.1.y - a.1.y * b.1.x;
    if cross.abs() < 1e-9 {
        return None;
    }
    let d = b.0 - a.0;
    let t = (d.x * b.1.y - d.y * b.1.x) / cross;
    Some(a.0 + a.1 * t)
}

/// Sorts four corners by angle around their mean (counter-clockwise in the image,
/// which is clockwise on screen since v points down).
fn order_counter_clockwise(pts: &mut [Point2<f64>]) {
    let c = pts
        .iter()
        .fold(nalgebra::Vector2::zeros(), |a, p| a + p.coords)
        / pts.len() as f64;
    pts.sort_by(|a, b| {
        let ta = (a.y - c.y).atan2(a.x - c.x);
        let tb = (b.y - c.y).atan2(b.x - c.x);
        ta.total_cmp(&tb)
    });
}

/// Finds the markers of the dictionary `name`.
pub fn detect_aruco_blocks(frame: &Frame, name: &str) -> Result<Vec<Detection>> {
    let dictionary = crate::calibration::aruco::dictionary(name)?;
    let image = frame_to_mat(frame)?;
    let mut gray = Mat::default();
    imgproc::cvt_color_def(&image, &mut gray, imgproc::COLOR_BGR2GRAY).map_err(cv)?;
    let mut params = aruco::DetectorParameters::create().map_err(cv)?;
    params.set_corner_refinement_method(aruco::CORNER_REFINE_SUBPIX);
    let mut corners: Vector<Vector<Point2f>> = Vector::new();
    let mut ids: Vector<i32> = Vector::new();
    let mut rejected: Vector<Vector<Point2f>> = Vector::new();
    aruco::detect_markers(
        &gray,
        &dictionary,
        &mut corners,
        &mut ids,
        &params,
        &mut rejected,
    )
    .map_err(cv)?;
    let (w, h) = (frame.width as usize, frame.height as usize);
    let intensity: Vec<f32> = frame
        .bgr
        .chunks_exact(3)
        .map(|p| 0.114 * p[0] as f32 + 0.587 * p[1] as f32 + 0.299 * p[2] as f32)
        .collect();
    let mut found = Vec::new();
    for (quad, id) in corners.iter().zip(ids.iter()) {
        if quad.len() != 4 || id < 0 {
            continue;
        }
        let p: Vec<Point2<f64>> = quad
            .iter()
            .map(|c| Point2::new(c.x as f64, c.y as f64))
            .collect();
        let rough = [p[0], p[1], p[2], p[3]];
        found.push(Detection {
            id: Some(id as u32),
            corners: refine_quad(&intensity, w, h, &rough).unwrap_or(rough),
        });
    }
    Ok(found)
}
