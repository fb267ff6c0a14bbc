//! Floor calibration from the blocks: detections → layout assignment → homography
//! from every corner → camera.
//!
//! Entry point: [`calibrate`], from a frame and a [`FloorLayout`] to a
//! [`FloorCalibration`].
//!
//! 1. Find the blocks ([`blocks`]): colour squares or ArUco markers. With lens
//!    distortion in `[camera]`, their corners are undistorted first (everything after
//!    works in undistorted pixels).
//! 2. Assign them to the layout ([`matching`]; ArUco blocks by id).
//! 3. Fit `image_from_floor` to all corners ([`homography`]): DLT, Levenberg–Marquardt
//!    on the reprojection error, and blocks whose residual stands out (over
//!    [`OUTLIER_PX`] and 4 × the median) dropped one at a time and the fit redone.
//! 4. The camera: the given intrinsics or an estimated focal length, and the pose, from
//!    which any image point maps onto any plane z = h.

pub mod aruco;
pub mod blocks;
pub mod homography;
pub mod matching;

use nalgebra::{Matrix3, Point2, Point3};
use serde::Serialize;

use crate::camera::Camera;
use crate::config::{BlockType, FloorLayout, Rgb};
use crate::error::{Error, Result};
use crate::video::Frame;
use blocks::Detection;
use homography::FocalSource;

/// A block whose residual exceeds this (px), and 4 × the median, is an outlier.
pub const OUTLIER_PX: f64 = 2.0;

/// A floor fit whose corners' RMS reprojection error exceeds this (px) is reported
/// as doubtful: as far off as an outlier block, on average.
pub const HIGH_RMS_PX: f64 = OUTLIER_PX;

/// One layout block in the fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BlockFit {
    /// Index in `floor.toml`'s `[[block]]` list.
    pub index: usize,
    /// Marker id (ArUco).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<u32>,
    /// Centre in the image (px, undistorted).
    pub centre_px: [f64; 2],
    /// Corners in the image (px, undistorted), matched to the layout's corners.
    pub corners_px: [[f64; 2]; 4],
    /// RMS reprojection error of its corners (px).
    pub residual_px: f64,
    /// Whether the fit used it (false: rejected as an outlier).
    pub used: bool,
}

/// The calibration of one frame.
#[derive(Debug, Clone, Serialize)]
pub struct FloorCalibration {
    /// Floor units.
    pub units: &'static str,
    /// Frame size.
    pub image_size: [u32; 2],
    /// Blocks used by the fit.
    pub blocks: usize,
    /// Corners used by the fit.
    pub points: usize,
    /// RMS reprojection error over the used corners (px).
    pub reprojection_rms_px: f64,
    /// Undistorted image → floor.
    pub floor_from_image: [[f64; 3]; 3],
    /// Floor → undistorted image.
    pub image_from_floor: [[f64; 3]; 3],
    /// Every matched block.
    pub block_fits: Vec<BlockFit>,
    /// Layout blocks that were not found (indices).
    pub unseen_blocks: Vec<usize>,
    /// Detections that belong to no layout block (centres, px).
    pub unmatched_detections: Vec<[f64; 2]>,
    /// The camera, when its intrinsics are known or could be estimated.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraFit>,
    /// Things a user should know.
    pub warnings: Vec<String>,
}

/// The recovered camera.
#[derive(Debug, Clone, Serialize)]
pub struct CameraFit {
    /// Intrinsics.
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    /// Where the focal length came from.
    pub focal_source: FocalSource,
    /// `(k1, k2, p1, p2, k3)`.
    pub distortion: [f64; 5],
    /// Floor → camera rotation.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Floor → camera translation (floor units).
    pub t: [f64; 3],
    /// Camera centre above the floor (floor units).
    pub height: f64,
    /// The model, for mapping (not serialised).
    #[serde(skip)]
    pub model: Camera,
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[(r, c)]))
}

impl FloorCalibration {
    /// `image_from_floor` as a matrix.
    pub fn image_from_floor(&self) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| self.image_from_floor[r][c])
    }

    /// `floor_from_image` as a matrix.
    pub fn floor_from_image(&self) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| self.floor_from_image[r][c])
    }

    /// An (undistorted) image point on the floor, z = 0.
    pub fn point_in_floor(&self, pixel: &Point2<f64>) -> Point2<f64> {
        homography::apply(&self.floor_from_image(), pixel)
    }

    /// An image point (distorted, as in the frame) on the plane z = `height` (floor
    /// units) through the calibrated camera: no parallax for points above the floor.
    pub fn point_on_plane(&self, pixel: &Point2<f64>, height: f64) -> Option<Point3<f64>> {
        self.camera.as_ref()?.model.pixel_to_plane(pixel, height)
    }
}

/// A block's corners on the floor, in the order its detection reports them:
/// ArUco (OpenCV): top-left, top-right, bottom-right, bottom-left of the marker, whose
/// top edge faces +Y before the block's rotation; colour: counter-clockwise.
pub fn layout_corners(layout: &FloorLayout, i: usize) -> [Point2<f64>; 4] {
    let b = &layout.block[i];
    let h = layout.block_size(i) / 2.0;
    let (s, c) = b.angle_deg.unwrap_or(0.0).to_radians().sin_cos();
    let local = match layout.blocks.kind {
        BlockType::Aruco => [(-h, h), (h, h), (h, -h), (-h, -h)],
        BlockType::Color => [(-h, -h), (h, -h), (h, h), (-h, h)],
    };
    local.map(|(x, y)| Point2::new(b.center[0] + c * x - s * y, b.center[1] + s * x + c * y))
}

fn calibration_error(message: String) -> Error {
    Error::Calibration(message)
}

/// What a camera calibrated below the floor most likely means (the warning here, the
/// main job's error in [`crate::track::Tracker::new`]).
pub const LEFT_HANDED_HINT: &str =
    "are floor.toml's X and Y left-handed (Y must be 90° counter-clockwise from X seen from above)?";

/// Calibrates the floor on one frame.
pub fn calibrate(frame: &Frame, layout: &FloorLayout) -> Result<FloorCalibration> {
    if frame.width == 0
        || frame.height == 0
        || frame.bgr.len() != frame.width as usize * frame.height as usize * 3
    {
        return Err(calibration_error(format!(
            "the frame is not {} × {} BGR pixels",
            frame.width, frame.height
        )));
    }
    let camera_spec = layout.camera.clone().unwrap_or_default();
    let principal = camera_spec
        .principal_point
        .map(|p| Point2::new(p[0], p[1]))
        .unwrap_or_else(|| {
            Point2::new(
                (frame.width as f64 - 1.0) / 2.0,
                (frame.height as f64 - 1.0) / 2.0,
            )
        });
    let mut distortion = [0.0; 5];
    if let Some(d) = &camera_spec.distortion {
        for (slot, k) in distortion.iter_mut().zip(d) {
            *slot = *k;
        }
    }
    let distorted = distortion.iter().any(|&k| k != 0.0);
    if distorted && camera_spec.focal_px.is_none() {
        return Err(Error::InvalidArgument {
            flag: "camera.distortion".into(),
            message: "lens distortion needs the intrinsics too: give camera.focal_px".into(),
        });
    }
    let k_given = camera_spec
        .focal_px
        .map(|f| Matrix3::new(f, 0.0, principal.x, 0.0, f, principal.y, 0.0, 0.0, 1.0));
    let undistorter = k_given.map(|k| Camera {
        width: frame.width,
        height: frame.height,
        k,
        distortion,
        rotation: nalgebra::Rotation3::identity(),
        translation: nalgebra::Vector3::zeros(),
    });
    let undistort = |p: Point2<f64>| -> Point2<f64> {
        match &undistorter {
            Some(cam) if distorted => {
                let (x, y) = cam.undistort(
                    (p.x - cam.k[(0, 2)]) / cam.k[(0, 0)],
                    (p.y - cam.k[(1, 2)]) / cam.k[(1, 1)],
                );
                Point2::new(
                    cam.k[(0, 0)] * x + cam.k[(0, 2)],
                    cam.k[(1, 1)] * y + cam.k[(1, 2)],
                )
            }
            _ => p,
        }
    };

    // 1. Detect.
    let mut detections: Vec<Detection> = match layout.blocks.kind {
        BlockType::Color => {
            let colour = layout
                .blocks
                .color
                .as_deref()
                .and_then(Rgb::parse)
                .ok_or_else(|| Error::InvalidArgument {
                    flag: "blocks.color".into(),
                    message: "needs a #rrggbb colour".into(),
                })?;
            blocks::detect_colour_blocks(frame, colour)?
        }
        BlockType::Aruco => blocks::detect_aruco_blocks(
            frame,
            layout.blocks.dictionary.as_deref().unwrap_or("DICT_4X4_50"),
        )?,
    };
    for d in &mut detections {
        d.corners = d.corners.map(undistort);
    }
    if detections.len() < 4 {
        return Err(calibration_error(format!(
            "found {} block(s) in the frame, need at least 4; check blocks.{} in floor.toml and that the blocks are in view",
            detections.len(),
            if layout.blocks.kind == BlockType::Color { "color" } else { "dictionary" }
        )));
    }

    // 2. Assign detections to the layout: (detection, layout block, corner order).
    let mut warnings = Vec::new();
    let mut pairs: Vec<(usize, usize, [usize; 4])> = Vec::new();
    match layout.blocks.kind {
        BlockType::Aruco => {
            for (l, b) in layout.block.iter().enumerate() {
                let same: Vec<usize> = (0..detections.len())
                    .filter(|&d| detections[d].id == b.id)
                    .collect();
                match same.as_slice() {
                    [d] => pairs.push((*d, l, [0, 1, 2, 3])),
                    [] => {}
                    _ => warnings.push(format!(
                        "marker id {:?} seen {} times; not used",
                        b.id,
                        same.len()
                    )),
                }
            }
        }
        BlockType::Color => {
            let centres: Vec<Point2<f64>> = detections.iter().map(Detection::centre).collect();
            let layout_centres: Vec<Point2<f64>> = layout
                .block
                .iter()
                .map(|b| Point2::new(b.center[0], b.center[1]))
                .collect();
            let hints: Vec<(usize, Point2<f64>)> = layout
                .block
                .iter()
                .enumerate()
                .filter_map(|(i, b)| b.pixel.map(|p| (i, undistort(Point2::new(p[0], p[1])))))
                .collect();
            // A typical block's diagonal: the median, so a stray blob cannot widen it.
            let mut diagonals: Vec<f64> = detections
                .iter()
                .map(|d| (d.corners[0] - d.corners[2]).norm())
                .collect();
            diagonals.sort_by(f64::total_cmp);
            let block_px = diagonals[diagonals.len() / 2];
            let assignment = matching::assign(&centres, &layout_centres, &hints, block_px).map_err(|e| match e {
                matching::MatchError::TooFew => calibration_error("fewer than 4 blocks to match".into()),
                matching::MatchError::Ambiguous => Error::InvalidArgument {
                    flag: "block".into(),
                    message: "the layout looks the same after a rotation or mirroring of the floor, so the blocks cannot be told apart; give one block a `pixel = [u, v]` hint".into(),
                },
                matching::MatchError::NoFit => calibration_error(
                    "the blocks found fit no placement of the layout; check floor.toml's centres and units, or add `pixel` hints".into(),
                ),
            })?;
            // Corners: each layout corner takes the nearest detected corner.
            let src: Vec<Point2<f64>> = assignment
                .pairs
                .iter()
                .map(|&(_, l)| layout_centres[l])
                .collect();
            let dst: Vec<Point2<f64>> = assignment.pairs.iter().map(|&(d, _)| centres[d]).collect();
            let h0 = homography::dlt(&src, &dst).ok_or_else(|| {
                calibration_error("the matched blocks are degenerate (collinear?)".into())
            })?;
            for &(d, l) in &assignment.pairs {
                let projected = layout_corners(layout, l).map(|c| homography::apply(&h0, &c));
                // The detected corners run round the block one way: of the 4 cyclic
                // shifts, both ways round, the one nearest the projected layout corners.
                let cost = |order: &[usize; 4]| -> f64 {
                    (0..4)
                        .map(|c| (detections[d].corners[order[c]] - projected[c]).norm_squared())
                        .sum()
                };
                let order = (0..4)
                    .flat_map(|r| {
                        [
                            [r, (r + 1) % 4, (r + 2) % 4, (r + 3) % 4],
                            [r, (r + 3) % 4, (r + 2) % 4, (r + 1) % 4],
                        ]
                    })
                    .min_by(|a, b| cost(a).total_cmp(&cost(b)))
                    .unwrap_or([0, 1, 2, 3]);
                pairs.push((d, l, order));
            }
        }
    }
    let matched: Vec<usize> = pairs.iter().map(|p| p.0).collect();
    let unmatched_detections: Vec<[f64; 2]> = (0..detections.len())
        .filter(|d| !matched.contains(d))
        .map(|d| {
            let c = detections[d].centre();
            [c.x, c.y]
        })
        .collect();
    let unseen_blocks: Vec<usize> = (0..layout.block.len())
        .filter(|l| !pairs.iter().any(|p| p.1 == *l))
        .collect();
    if !unseen_blocks.is_empty() {
        warnings.push(format!(
            "layout blocks not found in the frame: {unseen_blocks:?}"
        ));
    }
    if !unmatched_detections.is_empty() {
        warnings.push(format!(
            "{} block(s) found that are not in the layout",
            unmatched_detections.len()
        ));
    }
    if pairs.len() < 4 {
        return Err(calibration_error(format!(
            "only {} of the layout's blocks were found; at least 4 are needed",
            pairs.len()
        )));
    }

    // 3. Fit, dropping outlier blocks.
    let mut used = vec![true; pairs.len()];
    let corner_pairs = |used: &[bool]| -> (Vec<Point2<f64>>, Vec<Point2<f64>>) {
        let mut src = Vec::new();
        let mut dst = Vec::new();
        for (k, &(d, l, order)) in pairs.iter().enumerate() {
            if used[k] {
                let lc = layout_corners(layout, l);
                for c in 0..4 {
                    src.push(lc[c]);
                    dst.push(detections[d].corners[order[c]]);
                }
            }
        }
        (src, dst)
    };
    let fit = |used: &[bool]| -> Result<Matrix3<f64>> {
        let (src, dst) = corner_pairs(used);
        let h = homography::dlt(&src, &dst).ok_or_else(|| {
            calibration_error("the block corners are degenerate (collinear blocks?); spread the blocks over the floor".into())
        })?;
        Ok(homography::refine(&h, &src, &dst))
    };
    let block_residual = |h: &Matrix3<f64>, k: usize| -> f64 {
        let (d, l, order) = pairs[k];
        let lc = layout_corners(layout, l);
        let sq: f64 = (0..4)
            .map(|c| {
                (homography::apply(h, &lc[c]) - detections[d].corners[order[c]]).norm_squared()
            })
            .sum();
        (sq / 4.0).sqrt()
    };
    let mut h = fit(&used)?;
    loop {
        let mut residuals: Vec<(usize, f64)> = (0..pairs.len())
            .filter(|&k| used[k])
            .map(|k| (k, block_residual(&h, k)))
            .collect();
        if residuals.len() <= 4 {
            break;
        }
        residuals.sort_by(|a, b| a.1.total_cmp(&b.1));
        let median = residuals[residuals.len() / 2].1;
        let (worst, r) = residuals[residuals.len() - 1];
        if r > OUTLIER_PX && r > 4.0 * median {
            used[worst] = false;
            warnings.push(format!(
                "block[{}] rejected as an outlier ({r:.2} px)",
                pairs[worst].1
            ));
            h = fit(&used)?;
        } else {
            break;
        }
    }
    let (src, dst) = corner_pairs(&used);
    let res = homography::residuals(&h, &src, &dst);
    let rms = (res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64).sqrt();
    if rms > HIGH_RMS_PX {
        warnings.push(format!(
            "the floor fit misses the block corners by {rms:.1} px RMS (a good one is well under 1 px): check the blocks' positions and sizes in the layout (`srs-track calibrate` draws what it matched in detections.png)"
        ));
    }
    let floor_from_image = h
        .try_inverse()
        .map(|m| m / m[(2, 2)])
        .ok_or_else(|| calibration_error("the homography is singular".into()))?;

    // 4. Camera.
    let (k, source) = match k_given {
        Some(k) => (Some(k), FocalSource::Given),
        None => (
            homography::estimate_focal(&h, principal, (frame.width, frame.height))
                .map(|f| Matrix3::new(f, 0.0, principal.x, 0.0, f, principal.y, 0.0, 0.0, 1.0)),
            FocalSource::Estimated,
        ),
    };
    if k.is_none() {
        warnings.push("the view is too close to straight down to estimate the focal length; give camera.focal_px to map points above the floor".into());
    }
    let camera = k
        .and_then(|k| {
            homography::camera_from_homography(&h, k, distortion, (frame.width, frame.height), &src)
        })
        .map(|model| CameraFit {
            k: rows(&model.k),
            focal_source: source,
            distortion,
            r: rows(model.rotation.matrix()),
            t: [
                model.translation.x,
                model.translation.y,
                model.translation.z,
            ],
            height: model.height_above_floor(),
            model,
        });
    if camera.as_ref().is_some_and(|c| c.height <= 0.0) {
        warnings.push(format!(
            "the camera comes out below the floor: {LEFT_HANDED_HINT}"
        ));
    }
    let block_fits = pairs
        .iter()
        .enumerate()
        .map(|(k, &(d, l, order))| {
            let det = &detections[d];
            let c = det.centre();
            BlockFit {
                index: l,
                id: det.id,
                centre_px: [c.x, c.y],
                corners_px: order.map(|o| [det.corners[o].x, det.corners[o].y]),
                residual_px: block_residual(&h, k),
                used: used[k],
            }
        })
        .collect();
    Ok(FloorCalibration {
        units: layout.units.symbol(),
        image_size: [frame.width, frame.height],
        blocks: used.iter().filter(|&&u| u).count(),
        points: src.len(),
        reprojection_rms_px: rms,
        floor_from_image: rows(&floor_from_image),
        image_from_floor: rows(&h),
        block_fits,
        unseen_blocks,
        unmatched_detections,
        camera,
        warnings,
    })
}

/// Mean and largest distance between floor points and their images mapped back.
pub fn floor_error(
    calibration: &FloorCalibration,
    truth: &[(Point2<f64>, Point2<f64>)],
) -> (f64, f64) {
    let d: Vec<f64> = truth
        .iter()
        .map(|(px, floor)| (calibration.point_in_floor(px) - floor).norm())
        .collect();
    let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
    (mean, d.iter().copied().fold(0.0, f64::max))
}

#[cfg(test)]
#[allow(clippy::print_stderr)] // the tests report their figures (`--nocapture`)
mod tests {
    //! Issue #4's synthetic criteria: renders with a known camera, noise on, 1280 × 720.
    use super::*;
    use crate::camera::{fit_distance, CameraPlacement};
    use crate::config::{BlockKind, BlockSpec, CameraSpec, Units};
    use crate::synth::render::{BlockLook, BlockShape, Renderer, RobotLook, SensorOptions};
    use rand::{Rng, SeedableRng};

    struct Scene {
        frame: Frame,
        layout: FloorLayout,
        camera: Camera,
    }

    fn scene(kind: BlockType, tilt_deg: f64, seed: u64, focal_given: bool) -> Result<Scene> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let size_m = if kind == BlockType::Aruco { 0.15 } else { 0.10 };
        let mut centres: Vec<(f64, f64, f64)> = Vec::new();
        while centres.len() < 10 {
            let c = (
                rng.gen_range(-1.35..1.35),
                rng.gen_range(-0.85..0.85),
                rng.gen_range(0.0..90.0),
            );
            if centres
                .iter()
                .all(|o| ((o.0 - c.0).powi(2) + (o.1 - c.1).powi(2)).sqrt() > 0.4)
            {
                centres.push(c);
            }
        }
        let mut shapes = Vec::new();
        for (i, &(x, y, a)) in centres.iter().enumerate() {
            let look = match kind {
                BlockType::Color => BlockLook::Solid([30, 75, 210]),
                BlockType::Aruco => {
                    let (bits, cells) = aruco::marker_bits("DICT_4X4_50", i as u32)?;
                    BlockLook::Marker { bits, cells }
                }
            };
            shapes.push(BlockShape {
                centre: Point2::new(x, y),
                size: size_m,
                angle: a.to_radians(),
                look,
            });
        }
        let mut placement = CameraPlacement {
            tilt: tilt_deg.to_radians(),
            yaw: 0.3,
            fov_horizontal: 60f64.to_radians(),
            target: Point3::origin(),
            distance: 1.0,
        };
        let corners: Vec<Point3<f64>> = [(-1.5, -1.0), (1.5, -1.0), (1.5, 1.0), (-1.5, 1.0)]
            .iter()
            .map(|&(x, y)| Point3::new(x, y, 0.0))
            .collect();
        placement.distance = fit_distance(1280, 720, &placement, &corners, 25.0);
        let camera = Camera::new(1280, 720, &placement, [0.0; 5]);
        let sensor = SensorOptions {
            noise_sigma: 2.0,
            flicker: 0.02,
            blur_samples: 1,
            carpet_contrast: 0.35,
            vignetting: 0.25,
            seed,
        };
        let renderer = Renderer::new(camera.clone(), &shapes, RobotLook { bands: vec![] }, sensor);
        let frame = Frame {
            width: 1280,
            height: 720,
            bgr: renderer.render(&[], 0),
        };
        let layout = FloorLayout {
            units: Units::Cm,
            blocks: BlockKind {
                kind,
                color: (kind == BlockType::Color).then(|| "#1e4bd2".into()),
                dictionary: (kind == BlockType::Aruco).then(|| "DICT_4X4_50".into()),
                size: size_m * 100.0,
            },
            block: centres
                .iter()
                .enumerate()
                .map(|(i, &(x, y, a))| BlockSpec {
                    center: [x * 100.0, y * 100.0],
                    id: (kind == BlockType::Aruco).then_some(i as u32),
                    size: None,
                    angle_deg: Some(a),
                    pixel: None,
                })
                .collect(),
            camera: focal_given.then(|| CameraSpec {
                focal_px: Some(camera.k[(0, 0)]),
                ..CameraSpec::default()
            }),
        };
        Ok(Scene {
            frame,
            layout,
            camera,
        })
    }

    /// Floor points that are not block corners, seen by the true camera.
    fn held_out(camera: &Camera) -> Vec<(Point2<f64>, Point2<f64>)> {
        let mut out = Vec::new();
        for i in 0..15 {
            for j in 0..10 {
                let p = Point3::new(
                    -1.4 + 0.2 * i as f64 + 0.013,
                    -0.9 + 0.2 * j as f64 + 0.007,
                    0.0,
                );
                if let Some(px) = camera.project(&p) {
                    out.push((px, Point2::new(p.x * 100.0, p.y * 100.0)));
                }
            }
        }
        out
    }

    fn check(kind: BlockType, tilt: f64) -> Result<()> {
        let s = scene(kind, tilt, 11 + tilt as u64, true)?;
        let cal = calibrate(&s.frame, &s.layout)?;
        let (mean_cm, max_cm) = floor_error(&cal, &held_out(&s.camera));
        let height = cal.camera.as_ref().map(|c| c.height).unwrap_or(f64::NAN);
        let true_height = s.camera.height_above_floor() * 100.0;
        eprintln!(
            "{kind:?} tilt {tilt}°: {} blocks, RMS {:.3} px, held-out floor error mean {:.3} mm max {:.3} mm, height {:.2} cm (true {:.2}, {:+.3} %)",
            cal.blocks,
            cal.reprojection_rms_px,
            mean_cm * 10.0,
            max_cm * 10.0,
            height,
            true_height,
            100.0 * (height - true_height) / true_height
        );
        assert_eq!(
            cal.blocks, 10,
            "every block found and used: {:?}",
            cal.warnings
        );
        assert!(
            cal.reprojection_rms_px <= 0.3,
            "RMS {} px",
            cal.reprojection_rms_px
        );
        assert!(
            max_cm <= 0.1,
            "held-out floor error up to {} mm",
            max_cm * 10.0
        );
        assert!(
            ((height - true_height) / true_height).abs() <= 0.01,
            "height {height} vs {true_height}"
        );
        Ok(())
    }

    #[test]
    fn colour_blocks_calibrate_at_every_tilt() -> Result<()> {
        for tilt in [0.0, 25.0, 50.0] {
            check(BlockType::Color, tilt)?;
        }
        Ok(())
    }

    #[test]
    fn aruco_blocks_calibrate_at_every_tilt() -> Result<()> {
        for tilt in [0.0, 25.0, 50.0] {
            check(BlockType::Aruco, tilt)?;
        }
        Ok(())
    }

    #[test]
    fn focal_length_is_estimated_from_a_tilted_view() -> Result<()> {
        let s = scene(BlockType::Aruco, 40.0, 5, false)?;
        let cal = calibrate(&s.frame, &s.layout)?;
        let cam = cal.camera.as_ref().expect("estimated");
        assert_eq!(cam.focal_source, FocalSource::Estimated);
        let f = cam.k[0][0];
        let truth = s.camera.k[(0, 0)];
        eprintln!(
            "estimated focal {f:.1} px (true {truth:.1}), height {:.2} cm (true {:.2})",
            cam.height,
            s.camera.height_above_floor() * 100.0
        );
        assert!(((f - truth) / truth).abs() < 0.03, "focal {f} vs {truth}");
        Ok(())
    }
}
