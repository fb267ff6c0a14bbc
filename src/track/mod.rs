//! Tracking: the skin bands in every frame, the body in 3D, its motion and contacts.

pub mod body;
pub mod colour;
pub mod motion;

use std::path::Path;
use std::sync::mpsc;

use nalgebra::{Matrix3, Point2, Point3, Vector2, Vector3};

use crate::calibration::FloorCalibration;
use crate::camera::Camera;
use crate::config::{FloorLayout, Rgb, RobotSpec};
use crate::error::{Error, Result};
use crate::model::predict::{self, BodySamples};
use crate::video::{Frame, FrameSource};

use body::{BandObservation, BodyFit, BodyModel, BodyState, FitSettings, Rest, Search};
use colour::ColourTable;

/// Frames a band may go unseen and still be reported (its position from the body
/// fit, status `interpolated`); longer gaps are left out and reported.
pub const MAX_BRIDGE_FRAMES: usize = 15;
/// A band whose centre is further than this from the fitted body is dropped (px).
pub const OUTLIER_PX: f64 = 3.0;
/// A frame's fit with a larger RMS residual is not used (px).
pub const MAX_FIT_RMS_PX: f64 = 1.5;
/// A frame whose fit is worse than this (px RMS), or misses more than two bands, is
/// also tried from scratch; the better of the two is kept.
pub const RESTART_RMS_PX: f64 = 0.8;
/// A frame's fit at rest with a larger RMS residual (px) is also tried as a body
/// tipping over ([`Rest::Lowest`], kept only where an F test asks for it).
pub const TIPPING_TEST_RMS_PX: f64 = 0.4;
/// Every this many frames a fresh start is tried even on a good-looking track.
pub const AUDIT_INTERVAL: u64 = 30;
/// Frames between fresh starts tried on a doubtful (not lost) track.
pub const RESTART_INTERVAL: u64 = 15;
/// Fewest bands seen to fit the body in a frame.
pub const MIN_BANDS: usize = 6;
/// Contact tolerance: skin within this of the floor touches it (m), as the model.
pub const CONTACT_TOLERANCE_M: f64 = predict::DEFAULT_TOLERANCE_M;

/// Settings of a tracking run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackOptions {
    /// Frame rate to use instead of the container's.
    pub fps: Option<f64>,
    /// First time to process (s).
    pub start_s: Option<f64>,
    /// Last time to process (s).
    pub end_s: Option<f64>,
}

/// How a band's position in a frame was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BandStatus {
    /// Seen in this frame.
    Detected,
    /// Not seen; placed by the body fitted to the other bands.
    Interpolated,
}

impl BandStatus {
    /// The name in `tracks.csv`.
    pub fn name(self) -> &'static str {
        match self {
            BandStatus::Detected => "detected",
            BandStatus::Interpolated => "interpolated",
        }
    }
}

/// One band in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandTrack {
    /// Its centre in the image: measured, or (interpolated) predicted by the fit.
    pub pixel: Point2<f64>,
    /// Its neutral-axis point in the floor frame (floor units); in a finished trial,
    /// x and y smoothed along its path where that is smooth (`trial::smooth_paths`).
    pub floor: Point3<f64>,
    /// How it was obtained.
    pub status: BandStatus,
    /// Whether its skin touches the floor.
    pub contact: bool,
    /// Standard deviation of its fitted neutral-axis height (floor units), from the
    /// body fit ([`BodyModel::band_covariances`]): one view pins a band's height worst
    /// where the body runs across the line of sight. `None` where the fit's normal
    /// matrix cannot be inverted.
    pub height_sd: Option<f64>,
    /// Standard deviation (floor units) that `height_sd` alone gives the band's
    /// measured point, which slides along its camera ray with the height (the point
    /// before it is weighed against the fit's, [`Tracker::fused`]). `None` for a band
    /// the fit placed (interpolated).
    pub floor_sd: Option<f64>,
    /// Standard deviation (floor units, RMS of the two horizontal directions) of the
    /// point as weighed in its frame, before `trial::smooth_paths`
    /// ([`Tracker::fused`]: the measurement's spread and the fit's, each the inverse
    /// of its weight), or the fit's alone where the band was placed by it. `None`
    /// where the fit gives no spread, or one that is not a number.
    pub position_sd: Option<f64>,
}

/// Everything measured in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTrack {
    /// Frame index in the video.
    pub frame: u64,
    /// `frame / fps` (s).
    pub time_s: f64,
    /// One entry per band; `None` for a band not seen for too long, or a frame whose
    /// fit failed.
    pub bands: Vec<Option<BandTrack>>,
    /// Mean of all bands' (x, y) (floor units), from the fitted body where a band is
    /// unseen; `None` if the fit failed.
    pub centroid: Option<Point2<f64>>,
    /// Number of separate stretches of skin on the floor; `None` if the fit failed.
    pub contacts: Option<usize>,
    /// RMS image residual of the body fit (px).
    pub fit_rms_px: Option<f64>,
    /// Whether the body was fitted as tipping over (on its lowest point only)
    /// rather than at rest on its hull's facet; `false` if the fit failed.
    pub tipping: bool,
}

/// Follows the bands from frame to frame.
#[derive(Clone)]
pub struct Tracker {
    model: BodyModel,
    table: ColourTable,
    classes: Vec<u8>,
    units_per_metre: f64,
    state: Option<BodyState>,
    /// The image blur of the last frame fitted (a fresh start's first guess).
    blur_px2: [f64; 3],
    predicted: Vec<Option<Point2<f64>>>,
    previous: Vec<Option<Point2<f64>>>,
    unseen: Vec<usize>,
    focal_px: f64,
    band_area_m2: f64,
    /// Frames the tracker had to start over.
    pub restarts: usize,
    last_attempt: Option<u64>,
    /// The last frame's other explanation ([`Tracker::take_alternative`]).
    alternative: Option<Alternative>,
}

/// The fit of a doubtful frame that its fresh start or its track did not keep, with
/// what its record needs: the bands bridged, the frame's index and time.
#[derive(Clone)]
struct Alternative {
    fit: BodyFit,
    observed: Vec<Option<BandObservation>>,
    kept: Vec<bool>,
    index: u64,
    time_s: f64,
}

impl std::fmt::Debug for Tracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("restarts", &self.restarts)
            .finish_non_exhaustive()
    }
}

/// How much worse (in [`record_score`] units: squared RMS px, plus 4/13 per band left
/// unexplained) a start-up frame's record from the backward track may explain that
/// frame and still replace its first record (the start-up look-back in `trial.rs`):
/// 0.02 is an RMS of 0.30 px against 0.33 px, no band more left out. Two shapes a
/// single view cannot tell apart explain a frame within this of each other; the one
/// continuous with a later, audited frame is then the better guess than the one the
/// first frame's fresh start fell into.
pub const LOOK_BACK_MARGIN: f64 = 0.02;

/// How much better (in [`record_score`] units) an audit's fresh start must explain a
/// frame to replace a good-looking track: the look-back's margin, for the same
/// reason. On a helical trial at 30° (seed 16) an audit's fresh start took a raised
/// head 5 cm off (score 0.0377 against the track's 0.0398) and kept it for 60 frames.
pub const AUDIT_MARGIN: f64 = LOOK_BACK_MARGIN;

/// A fit of a body tipping over: only its lowest point on the floor.
const TIPPING_FIT: FitSettings = FitSettings {
    rest: Rest::Lowest,
    ..body::DEFAULT_FIT
};

/// F ratio a tipping body must reach over one at rest.
const TIPPING_F: f64 = 3.9;

/// Sum of the squared band-centre residuals of a fit (px²).
fn squared_residuals(fit: &BodyFit) -> f64 {
    fit.residuals_px.iter().flatten().map(|e| e * e).sum()
}

/// How well a fit explains a frame: mean squared residual (px²) plus a penalty of
/// 4/n px² for each of the n bands it leaves unexplained (4 px² for all of them).
fn score((fit, observed): &(BodyFit, Vec<Option<BandObservation>>)) -> f64 {
    let used = observed.iter().flatten().count();
    score_of(fit.rms_px, observed.len() - used, observed.len())
}

/// The band a fit explains worst, and its residual (px).
fn worst_residual(fit: &BodyFit) -> Option<(usize, f64)> {
    fit.residuals_px
        .iter()
        .enumerate()
        .filter_map(|(i, e)| e.map(|e| (i, e)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// Whether the band centres demand a body tipping over (`tipping`) rather than
/// the one at rest (`at_rest`), fitted to the same `observed` bands: an F test of
/// their residuals, two more free parameters (2 and 2·bands − 14 degrees).
fn tipping_demanded(
    at_rest: &BodyFit,
    tipping: &BodyFit,
    observed: &[Option<BandObservation>],
) -> bool {
    let used = observed.iter().flatten().count();
    let dof = (2 * used).saturating_sub(14).max(1) as f64;
    let (rest, tipped) = (squared_residuals(at_rest), squared_residuals(tipping));
    (rest - tipped) / 2.0 > TIPPING_F * tipped / dof
}

/// [`score`] of a fit of `rms_px` that leaves `missing` of `bands` unexplained.
fn score_of(rms_px: f64, missing: usize, bands: usize) -> f64 {
    rms_px * rms_px + 4.0 * missing as f64 / bands.max(1) as f64
}

/// How well a frame's record explains its frame: the mean squared band residual
/// (px²) plus 4/n px² for each of its n bands it leaves unexplained, here each
/// band not detected; lower is better. `None` for a frame where the body was not found.
pub fn record_score(record: &FrameTrack) -> Option<f64> {
    let n = record.bands.len();
    record
        .fit_rms_px
        .map(|rms| score_of(rms, n - detected(record), n))
}

/// The bands `record` detected (not interpolated, not left out).
fn detected(record: &FrameTrack) -> usize {
    record
        .bands
        .iter()
        .flatten()
        .filter(|b| b.status == BandStatus::Detected)
        .count()
}

/// The bands' colours of `robot`: `(band colour, first colour)`.
pub fn band_colours(robot: &RobotSpec) -> (Rgb, Option<Rgb>) {
    let parse = |s: &str| Rgb::parse(s).unwrap_or(Rgb([255, 255, 255]));
    (
        parse(&robot.markers.color),
        robot.markers.first_color.as_deref().map(parse),
    )
}

/// How likely a blob `d` (m, on the floor plane) from the last band of a chain is
/// the next band along the body, `spacing` (m) further in arc length: `None` out of
/// reach, else lower for nearer blobs and straighter turns (`turn(d)`: 1 − cos of the
/// turn from the chain's heading). The next band is the nearest: a chord is never
/// longer than its arc, and a stretch rising towards the camera looks shorter still,
/// while the band after it lies further on (a rule that wants `d` near `spacing`
/// skipped a foreshortened band there and shifted every later band's identity).
fn next_band_cost(d: f64, spacing: f64, turn: impl Fn(f64) -> f64) -> Option<f64> {
    (NEXT_BAND_REACH.0 * spacing..=NEXT_BAND_REACH.1 * spacing)
        .contains(&d)
        .then(|| d / spacing + 0.5 * turn(d))
}

/// The range of floor distances (in band spacings) where a chain looks for its next
/// band: the upper end allows for perspective and band heights.
const NEXT_BAND_REACH: (f64, f64) = (0.2, 1.35);

/// The smallest frame side the tracker works on (px).
pub const MIN_FRAME_SIDE: u32 = 64;
/// The largest frame side the tracker works on (px): 4K UHD and DCI 4K. Its pixel
/// thresholds (outlier and restart limits, blob gaps) hold up to that size.
pub const MAX_FRAME_SIDE: u32 = 4096;

/// Refuses frames too small to hold a robot or larger than the tracker handles.
pub fn check_frame_size(width: u32, height: u32) -> std::result::Result<(), String> {
    if width < MIN_FRAME_SIDE || height < MIN_FRAME_SIDE {
        return Err(format!(
            "frames are {width}×{height} px, too small to track a robot in (at least {MIN_FRAME_SIDE}×{MIN_FRAME_SIDE})"
        ));
    }
    if width > MAX_FRAME_SIDE || height > MAX_FRAME_SIDE {
        return Err(format!(
            "frames are {width}×{height} px; srs-track tracks up to {MAX_FRAME_SIDE} px a side: downscale the clip first, e.g. `ffmpeg -i IN -vf scale=iw/2:-2 OUT.mp4` (and scale floor.toml's [camera] focal_px and principal_point, if given)"
        ));
    }
    Ok(())
}

/// Refuses band colours the colour table would take the floor's colour blocks for:
/// the tracker could not tell the bands from the blocks. Returns the offending
/// `markers` field and a message.
pub fn colour_clash(robot: &RobotSpec, layout: &FloorLayout) -> Option<(&'static str, String)> {
    if layout.blocks.kind != crate::config::BlockType::Color {
        return None;
    }
    let block = layout.blocks.color.as_deref().and_then(Rgb::parse)?;
    let (colour, first) = band_colours(robot);
    let bgr = [block.0[2], block.0[1], block.0[0]];
    for (field, band) in [
        ("markers.color", Some(colour)),
        ("markers.first_color", first),
    ] {
        let Some(band) = band else { continue };
        if ColourTable::new(&[band]).class_bgr(&bgr) != colour::NONE {
            return Some((
                field,
                format!(
                    "{} is too close to the floor's block colour {}: bands and blocks could not be told apart; use a band colour unlike the blocks'",
                    band.hex(),
                    block.hex()
                ),
            ));
        }
    }
    None
}

/// The calibrated camera with lengths in metres.
pub fn camera_in_metres(camera: &Camera, metres_per_unit: f64) -> Camera {
    Camera {
        translation: camera.translation * metres_per_unit,
        ..camera.clone()
    }
}

impl Tracker {
    /// A tracker for `robot` seen by the calibrated camera.
    pub fn new(
        robot: &RobotSpec,
        calibration: &FloorCalibration,
        metres_per_unit: f64,
    ) -> Result<Self> {
        let camera = calibration.camera.as_ref().ok_or_else(|| {
            Error::InvalidArgument {
                flag: "--calib".into(),
                message: "the calibration found no camera pose (the view is too close to straight down to estimate the focal length); give [camera] focal_px in floor.toml so bands above the floor can be placed".into(),
            }
        })?;
        if camera.height <= 0.0 {
            // Bands above the floor would be placed below it, and the body fitted
            // upside down: nothing tracked from here could be trusted.
            return Err(Error::Calibration(format!(
                "the camera comes out below the floor, so the bands cannot be placed: {}",
                crate::calibration::LEFT_HANDED_HINT
            )));
        }
        let camera = camera_in_metres(&camera.model, metres_per_unit);
        let m = robot.units.metres();
        let band_s: Vec<f64> = robot.markers.positions.iter().map(|s| s * m).collect();
        let width = robot.markers.width * m;
        let (colour, first) = band_colours(robot);
        let mut palette = vec![colour];
        palette.extend(first);
        let table = ColourTable::new(&palette);
        let classes = (0..band_s.len())
            .map(|i| if i == 0 && first.is_some() { 2 } else { 1 })
            .collect();
        let n = band_s.len();
        let geometry = robot.geometry();
        let band_area_m2 = 2.0 * geometry.radius * width;
        let focal_px = camera.k[(0, 0)];
        body::reset_warm_start();
        Ok(Tracker {
            model: BodyModel::new(geometry, band_s, width, camera),
            table,
            classes,
            units_per_metre: 1.0 / metres_per_unit,
            state: None,
            blur_px2: [0.0; 3],
            predicted: vec![None; n],
            previous: vec![None; n],
            unseen: vec![usize::MAX / 2; n],
            focal_px,
            band_area_m2,
            restarts: 0,
            alternative: None,
            last_attempt: None,
        })
    }

    /// The body model (metres).
    pub fn model(&self) -> &BodyModel {
        &self.model
    }

    /// The colour table.
    pub fn table(&self) -> &ColourTable {
        &self.table
    }

    /// Pixels per metre at a floor point seen at `pixel`.
    fn scale_at(&self, pixel: &Point2<f64>) -> f64 {
        let cam = &self.model.camera();
        match cam.pixel_to_plane(pixel, self.model.geometry.radius) {
            Some(p) => self.focal_px / (p - cam.centre()).norm().max(1e-6),
            None => self.focal_px / cam.height_above_floor().max(1e-6),
        }
    }

    /// Ordered band candidates for a fresh start: the first-colour blob, then the
    /// nearest blobs one band spacing apart along the body.
    fn chain(&self, frame: &Frame) -> Vec<(usize, Point2<f64>)> {
        let centre = Point2::new(frame.width as f64 / 2.0, frame.height as f64 / 2.0);
        let scale = self.scale_at(&centre);
        let area = self.band_area_m2 * scale * scale;
        let cands = colour::find_candidates(frame, &self.table, (0.08 * area).max(4.0), 6.0 * area);
        let r = self.model.geometry.radius;
        let cam = &self.model.camera();
        let floor: Vec<Option<Point3<f64>>> = cands
            .iter()
            .map(|c| cam.pixel_to_plane(&c.centre, r))
            .collect();
        let first_class = self.classes[0];
        let start = (0..cands.len())
            .filter(|&k| cands[k].class == first_class && floor[k].is_some())
            .max_by(|&a, &b| cands[a].area_px.total_cmp(&cands[b].area_px));
        let Some(start) = start else {
            return Vec::new();
        };
        let mut used = vec![false; cands.len()];
        used[start] = true;
        let mut chain = vec![(0, cands[start].centre)];
        let mut last = start;
        let mut heading: Option<Vector3<f64>> = None;
        let s = &self.model.band_s;
        for i in 1..s.len() {
            let spacing = s[i] - s[i - 1];
            let Some(p) = floor[last] else { break };
            let best = (0..cands.len())
                .filter(|&k| !used[k] && cands[k].class == self.classes[i])
                .filter_map(|k| {
                    let q = floor[k]?;
                    let turn = |d: f64| heading.map_or(0.0, |h| 1.0 - h.dot(&((q - p) / d)));
                    next_band_cost((q - p).norm(), spacing, turn).map(|c| (k, c))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let Some((k, _)) = best else { break };
            used[k] = true;
            heading = floor[k].map(|q| (q - p).normalize());
            chain.push((i, cands[k].centre));
            last = k;
        }
        chain
    }

    /// Starts from nothing on `frame`: `None` if the bands are not found.
    fn start(&self, frame: &Frame, search: Search) -> Option<BodyState> {
        let chain = self.chain(frame);
        let n = self.model.band_s.len();
        if chain.len() < MIN_BANDS.min(n).max(3) {
            return None;
        }
        let mut observed = vec![None; n];
        for &(i, pixel) in &chain {
            let scale = self.scale_at(&pixel);
            let radius = (0.3 * self.model.band_s.get(1).copied().unwrap_or(0.1) * scale).max(4.0);
            let refined = self
                .refine(frame, self.classes[i], pixel, radius, 3)
                .map_or(pixel, |f| f.centre);
            observed[i] = Some(BandObservation {
                centre: refined,
                cov: None,
            });
        }
        let fit = self
            .model
            .fit_from_scratch_with(&observed, search, self.blur_px2)?;
        (fit.rms_px < 3.0 * MAX_FIT_RMS_PX).then_some(fit.state)
    }

    /// A band of class `class` found within `radius` of `start` (at least
    /// `min_pixels` of its pixels): [`colour::refine_centre`], then
    /// [`colour::soften`] for the centre and shape the fit takes.
    fn refine(
        &self,
        frame: &Frame,
        class: u8,
        start: Point2<f64>,
        radius: f64,
        min_pixels: usize,
    ) -> Option<colour::Refined> {
        colour::refine_centre(frame, &self.table, class, start, radius, min_pixels)
            .map(|found| colour::soften(frame, &self.table, class, found, radius))
    }

    /// The bands of `frame` found near where `state` puts them.
    pub fn observe(&self, frame: &Frame, state: &BodyState) -> Vec<Option<BandObservation>> {
        self.measure(frame, &self.predicted_bands(state))
    }

    /// Where `state` puts each band's centre in the image.
    fn predicted_bands(&self, state: &BodyState) -> Vec<Option<Point2<f64>>> {
        let pose = state.pose(self.model.geometry);
        (0..self.model.band_s.len())
            .map(|i| self.model.predict_band(&pose, i))
            .collect()
    }

    /// The radius (px) of the window band `i` is measured in about its place in
    /// `predicted`: a little under halfway to the nearer neighbour's, at most two
    /// band widths, at least 4 px.
    fn window_radius(&self, predicted: &[Option<Point2<f64>>], i: usize) -> f64 {
        let n = predicted.len();
        let Some(p) = predicted[i] else {
            return 4.0;
        };
        let neighbour = [i.checked_sub(1), (i + 1 < n).then_some(i + 1)]
            .into_iter()
            .flatten()
            .filter_map(|j| predicted[j].map(|q| (q - p).norm()))
            .fold(f64::INFINITY, f64::min);
        let band_px = (self.band_area_m2.sqrt() * self.scale_at(&p)).max(2.0);
        (0.45 * neighbour).min(2.0 * band_px).max(4.0)
    }

    /// Finds the bands near where the body predicts them.
    fn measure(
        &self,
        frame: &Frame,
        predicted: &[Option<Point2<f64>>],
    ) -> Vec<Option<BandObservation>> {
        let n = predicted.len();
        let mut found: Vec<Option<BandObservation>> = (0..n)
            .map(|i| {
                let p = predicted[i]?;
                let scale = self.scale_at(&p);
                let radius = self.window_radius(predicted, i);
                let min_pixels = ((0.1 * self.band_area_m2 * scale * scale) as usize).max(3);
                let r = self.refine(frame, self.classes[i], p, radius, min_pixels)?;
                // The covariance is trusted when the window holds the whole blob.
                let spread = r.cov[0].max(r.cov[2]).max(0.0).sqrt();
                ((r.centre - p).norm() <= radius).then_some(BandObservation {
                    centre: r.centre,
                    cov: (radius >= 2.5 * spread).then_some(r.cov),
                })
            })
            .collect();
        // Two bands on one blob: neither is trusted.
        for i in 0..n {
            for j in i + 1..n {
                if let (Some(a), Some(b)) = (found[i], found[j]) {
                    if (a.centre - b.centre).norm() < 2.0 {
                        found[i] = None;
                        found[j] = None;
                    }
                }
            }
        }
        found
    }

    fn fit_checked(
        &self,
        start: &BodyState,
        observed: &mut [Option<BandObservation>],
    ) -> Option<BodyFit> {
        let all = observed.to_vec();
        let first = self.model.fit(start, observed, &FitSettings::default());
        let at_rest = self
            .without_outliers(first.clone(), observed, &FitSettings::default())
            .map(|fit| {
                // A body at rest, or one tipping over (pivoting on its lowest
                // point, two more degrees of freedom)? Tipping only where the bands
                // demand it.
                if fit.rms_px <= TIPPING_TEST_RMS_PX {
                    return fit;
                }
                // Tipping from where the fit at rest put the body, and from `start`
                // (when following, the last frame's body): a body already tipping
                // there is pulled back onto a facet by the fit at rest, and from
                // there the tipping fit can stop short of it, or reach its bands
                // with the body a little off (the prior pulls towards the start).
                let [here, last] =
                    [&fit.state, start].map(|from| self.model.fit(from, observed, &TIPPING_FIT));
                let tipping = if last.rms_px < here.rms_px {
                    last
                } else {
                    here
                };
                if tipping_demanded(&fit, &tipping, observed) {
                    tipping
                } else {
                    fit
                }
            })
            .filter(|fit| fit.rms_px <= MAX_FIT_RMS_PX);
        let used = |o: &[Option<BandObservation>]| o.iter().flatten().count();
        if used(observed) == used(&all) {
            return at_rest;
        }
        // Bands left out that a body tipping over may reach where the body at rest
        // cannot (an end raised high as the body rolls onto its next facet): kept
        // where they are explained better so.
        let mut again = all;
        let tipping = self.model.fit(&first.state, &again, &TIPPING_FIT);
        let tipping = self
            .without_outliers(tipping, &mut again, &TIPPING_FIT)
            .filter(|fit| fit.rms_px <= MAX_FIT_RMS_PX);
        let better = |t: &BodyFit, a: &BodyFit| {
            used(&again) > used(observed)
                && score_of(t.rms_px, again.len() - used(&again), again.len())
                    < score_of(a.rms_px, observed.len() - used(observed), observed.len())
        };
        match (at_rest, tipping) {
            (a, Some(t)) if a.as_ref().is_none_or(|a| better(&t, a)) => {
                observed.copy_from_slice(&again);
                Some(t)
            }
            (a, _) => a,
        }
    }

    /// `fit` refitted with up to three bands it explains worst left out of
    /// `observed`, one at a time, while one is off by more than [`OUTLIER_PX`];
    /// `None` once fewer than [`MIN_BANDS`] are left.
    fn without_outliers(
        &self,
        mut fit: BodyFit,
        observed: &mut [Option<BandObservation>],
        settings: &FitSettings,
    ) -> Option<BodyFit> {
        for _ in 0..3 {
            match worst_residual(&fit) {
                Some((i, e)) if e > OUTLIER_PX => {
                    observed[i] = None;
                    if observed.iter().flatten().count() < MIN_BANDS {
                        return None;
                    }
                    fit = self.model.fit(&fit.state, observed, settings);
                }
                _ => break,
            }
        }
        Some(fit)
    }

    /// Measures and fits one frame from the body's last state: the bands near their
    /// predicted positions; then, if some were missed, again near where the fit to
    /// the others puts them; then, for any still missing, the nearest unclaimed
    /// band-coloured blob of the whole frame within reach.
    fn follow(
        &self,
        frame: &Frame,
        start: &BodyState,
    ) -> Option<(BodyFit, Vec<Option<BandObservation>>)> {
        self.model.hold_depths(Some(start), || {
            self.follow_from(frame, start, &self.predicted)
        })
    }

    fn follow_from(
        &self,
        frame: &Frame,
        start: &BodyState,
        first_guess: &[Option<Point2<f64>>],
    ) -> Option<(BodyFit, Vec<Option<BandObservation>>)> {
        let n = self.model.band_s.len();
        let mut observed = self.measure(frame, first_guess);
        let enough = |o: &[Option<BandObservation>]| o.iter().flatten().count() >= MIN_BANDS.min(n);
        let mut fit = if enough(&observed) {
            self.fit_checked(start, &mut observed)
        } else {
            None
        };
        if observed.iter().flatten().count() == n && fit.is_some() {
            return fit.map(|f| (f, observed));
        }
        // Second pass: predictions from this frame's fit (or, without one, the
        // whole-frame blobs assigned to the predictions).
        let predicted: Vec<Option<Point2<f64>>> = match &fit {
            Some(f) => self.predicted_bands(&f.state),
            None => first_guess.to_vec(),
        };
        let mut again = self.measure(frame, &predicted);
        let missing = again.iter().filter(|o| o.is_none()).count();
        if missing > 0 {
            self.claim_blobs(frame, &predicted, &mut again);
        }
        if enough(&again) {
            let from = fit.as_ref().map_or(start, |f| &f.state).clone();
            let claimed = again.clone();
            let mut second = self.fit_checked(&from, &mut again).map(|f| (f, again));
            // Bands found again that the body, bent as it was, cannot reach (a tip
            // that swung across, a stretch folded the wrong way): bend it into place
            // anew along all the bands found, as a fresh start does, and keep the
            // better explanation.
            let reached = second
                .as_ref()
                .map_or(0, |(_, o)| o.iter().flatten().count());
            if reached < claimed.iter().flatten().count() {
                let regrown = self
                    .model
                    .fit_from_scratch_with(&claimed, Search::Quick, from.blur_px2)
                    .and_then(|seed| {
                        let mut o = claimed.clone();
                        self.fit_checked(&seed.state, &mut o).map(|f| (f, o))
                    });
                second = match (second, regrown) {
                    (Some(a), Some(b)) => Some(if score(&b) < score(&a) { b } else { a }),
                    (a, b) => a.or(b),
                };
            }
            if let Some((better, again)) = second {
                if fit.is_none()
                    || again.iter().flatten().count() > observed.iter().flatten().count()
                {
                    fit = Some(better);
                    observed = again;
                }
            }
        }
        fit.map(|f| (f, observed))
    }

    /// Gives bands still missing in `observed` a band-coloured blob of the frame:
    /// first by walking the chain outwards from the bands found (the next band is a
    /// band spacing further along the body, on the floor, turning little: a fast
    /// tip that left its predicted place is found again this way), then, for any
    /// still missing, the nearest unclaimed blob within four band widths of its
    /// predicted position.
    fn claim_blobs(
        &self,
        frame: &Frame,
        predicted: &[Option<Point2<f64>>],
        observed: &mut [Option<BandObservation>],
    ) {
        let n = observed.len();
        if observed.iter().all(|o| o.is_some()) {
            return;
        }
        let centre = Point2::new(frame.width as f64 / 2.0, frame.height as f64 / 2.0);
        let scale = self.scale_at(&centre);
        let area = self.band_area_m2 * scale * scale;
        let reach = 4.0 * self.band_area_m2.sqrt() * scale;
        let spacing_m = self
            .model
            .band_s
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(0.0, f64::max);
        // Far enough to walk the longest run of missing bands: a tip folded onto the
        // body in the prediction may lie several band spacings from every band found.
        let run = observed
            .iter()
            .fold((0usize, 0usize), |(longest, current), o| {
                let current = if o.is_none() { current + 1 } else { 0 };
                (longest.max(current), current)
            })
            .0;
        let margin = (0.5 + run as f64) * spacing_m * scale + reach;
        let points = predicted
            .iter()
            .flatten()
            .copied()
            .chain(observed.iter().flatten().map(|o| o.centre));
        let roi = points.fold(
            (
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ),
            |(a, b, c, d), p| {
                (
                    a.min(p.x - margin),
                    b.min(p.y - margin),
                    c.max(p.x + margin),
                    d.max(p.y + margin),
                )
            },
        );
        if !roi.0.is_finite() {
            return;
        }
        let blobs = colour::find_candidates_in(
            frame,
            &self.table,
            (0.08 * area).max(4.0),
            6.0 * area,
            Some(roi),
        );
        let radius = (0.5 * self.band_area_m2.sqrt() * scale).max(4.0);
        let r = self.model.geometry.radius;
        let cam = &self.model.camera();
        let on_floor = |p: &Point2<f64>| cam.pixel_to_plane(p, r);
        let taken = |c: &Point2<f64>, obs: &[Option<BandObservation>]| {
            obs.iter()
                .flatten()
                .any(|o| (o.centre - c).norm() < 0.5 * reach)
        };
        let claim = |b: &colour::Candidate| {
            self.refine(frame, b.class, b.centre, radius, 3)
                .map(|r| BandObservation {
                    centre: r.centre,
                    cov: None,
                })
        };
        // Walk the chain: forwards (from i - 1 to i), then backwards (from i + 1 to i).
        for forwards in [true, false] {
            let order: Vec<usize> = if forwards {
                (1..n).collect()
            } else {
                (0..n.saturating_sub(1)).rev().collect()
            };
            for i in order {
                let (prev, before) = if forwards {
                    (i - 1, i.checked_sub(2))
                } else {
                    (i + 1, (i + 2 < n).then_some(i + 2))
                };
                if observed[i].is_some() {
                    continue;
                }
                let Some(from) = observed[prev].and_then(|o| on_floor(&o.centre)) else {
                    continue;
                };
                let spacing = (self.model.band_s[i] - self.model.band_s[prev]).abs();
                let heading = before
                    .and_then(|k| observed[k])
                    .and_then(|o| on_floor(&o.centre))
                    .map(|q| (from - q).normalize());
                let best = blobs
                    .iter()
                    .filter(|b| b.class == self.classes[i] && !taken(&b.centre, observed))
                    .filter_map(|b| {
                        let q = on_floor(&b.centre)?;
                        let turn = |d: f64| heading.map_or(0.0, |h| 1.0 - h.dot(&((q - from) / d)));
                        let near =
                            predicted[i].map_or(0.0, |p| (b.centre - p).norm() / (spacing * scale));
                        next_band_cost((q - from).norm(), spacing, turn)
                            .map(|c| (b, c + 0.3 * near))
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((b, _)) = best {
                    observed[i] = claim(b);
                }
            }
        }
        for i in 0..n {
            if observed[i].is_some() {
                continue;
            }
            let Some(p) = predicted[i] else { continue };
            let best = blobs
                .iter()
                .filter(|b| b.class == self.classes[i] && !taken(&b.centre, observed))
                .map(|b| (b, (b.centre - p).norm()))
                .filter(|(_, d)| *d < reach)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((b, _)) = best {
                observed[i] = claim(b);
            }
        }
    }

    /// Tracks one frame.
    pub fn process(&mut self, frame: &Frame, index: u64, time_s: f64) -> FrameTrack {
        let n = self.model.band_s.len();
        self.alternative = None;
        let mut lost = FrameTrack {
            frame: index,
            time_s,
            bands: vec![None; n],
            centroid: None,
            contacts: None,
            fit_rms_px: None,
            tipping: false,
        };
        let tracked = self
            .state
            .clone()
            .and_then(|start| self.follow(frame, &start));
        // Also audit a good-looking track now and then: a body slid by one band along
        // its chain, or bent the mirror way, can fit the image about as well.
        let audit = index % AUDIT_INTERVAL == 0;
        let bad = tracked.as_ref().is_none_or(|(fit, observed)| {
            fit.rms_px > RESTART_RMS_PX || observed.iter().flatten().count() + 2 < n
        });
        let doubtful = audit || bad;
        // A fresh start costs as much as dozens of tracked frames: when merely in
        // doubt (not lost), try one at most every RESTART_INTERVAL frames.
        let due = tracked.is_none()
            || self
                .last_attempt
                .is_none_or(|last| index >= last + RESTART_INTERVAL);
        let mut set_aside = None;
        let tracked = if doubtful {
            // Lost, never found, or in doubt: start over on this frame too, and keep
            // whichever explains more bands better.
            // A doubtful or lost track gets the full search when one is due, a
            // quick one between; an audit of a good-looking track tries the free
            // ends raised or curled down (the explanations that look alike).
            let search = if due && (!audit || bad) {
                Search::Full
            } else if audit {
                Search::Ends
            } else {
                Search::Quick
            };
            if due {
                self.last_attempt = Some(index);
            }
            // An audit's fresh start is held to the good-looking track's depths as
            // the track itself is (else the track's fit, held, loses to a fresh start
            // that is not: on a helical trial at 30° one took the raised head 8 cm
            // down and kept it); a lost or bad track's is free.
            let held = if bad { None } else { self.state.as_ref() };
            let fresh = self.model.hold_depths(held, || {
                self.start(frame, search)
                    .and_then(|s| self.follow_from(frame, &s, &self.predicted_bands(&s)))
            });
            // A good-looking track (here for an audit, not bad) is kept against a
            // fresh start that explains the frame no better than by a margin.
            let margin = if bad { 0.0 } else { AUDIT_MARGIN };
            match (tracked, fresh) {
                (Some(a), Some(b)) => {
                    let (kept, other) = if score(&b) < score(&a) - margin {
                        self.restarts += 1;
                        (b, a)
                    } else {
                        (a, b)
                    };
                    set_aside = Some(other);
                    Some(kept)
                }
                (None, Some(b)) => {
                    self.restarts += 1;
                    Some(b)
                }
                (a, None) => a,
            }
        } else {
            tracked
        };
        let Some((fit, observed)) = tracked else {
            self.state = None;
            self.previous = vec![None; n];
            self.unseen.iter_mut().for_each(|u| *u += 1);
            lost.bands = vec![None; n];
            return lost;
        };
        let fitted_px = self.predicted_bands(&fit.state);
        for i in 0..n {
            if observed[i].is_some() && fitted_px[i].is_some() {
                self.unseen[i] = 0;
            } else {
                self.unseen[i] += 1;
            }
        }
        let kept: Vec<bool> = self
            .unseen
            .iter()
            .map(|&u| u <= MAX_BRIDGE_FRAMES)
            .collect();
        let track = self.frame_track(frame, &fit, &observed, &fitted_px, &kept, index, time_s);
        self.alternative = set_aside.map(|(fit, observed)| Alternative {
            fit,
            observed,
            kept,
            index,
            time_s,
        });
        self.predict_from(fitted_px);
        self.blur_px2 = fit.state.blur_px2;
        self.state = Some(fit.state.clone());
        track
    }

    /// Predicts the next frame: the fitted band positions `fitted_px` moved as much
    /// as from the last frame's (`previous`), where that is under 50 px (else where
    /// they are). Measured one step from the truth
    /// (`one_step_from_the_truth` in `tests/track.rs`), this motion taken at half
    /// or none of it put 1.3 and 2.5 times as many sidewinding band-frames more
    /// than 2 cm off: a raised tail near the camera moves 20-40 px a frame.
    fn predict_from(&mut self, fitted_px: Vec<Option<Point2<f64>>>) {
        self.predicted = fitted_px
            .iter()
            .zip(&self.previous)
            .map(|(now, before)| {
                let now = (*now)?;
                Some(match before {
                    Some(before) if (now - before).norm() < 50.0 => now + (now - before),
                    _ => now,
                })
            })
            .collect();
        self.previous = fitted_px;
    }

    /// Goes on from `state`, fitted to the last frame, as [`Tracker::process`]
    /// would have after fitting `before` to the frame before it and `state` to the
    /// last (the bands' motion between the two predicts the next frame; every band
    /// counted as just seen); the fresh starts' schedule is kept. For a harness
    /// that follows a clip one frame at a time from known bodies, measuring each
    /// frame's processing apart from the frames before it.
    pub fn go_on_from(&mut self, before: &BodyState, state: BodyState) {
        self.previous = self.predicted_bands(before);
        self.predict_from(self.predicted_bands(&state));
        self.unseen.iter_mut().for_each(|u| *u = 0);
        self.blur_px2 = state.blur_px2;
        self.state = Some(state);
    }

    /// The frame's record from its fit: every band's floor point (measured ones
    /// mapped onto the plane of their fitted height, the others from the fitted body
    /// and marked interpolated; only the bands `kept`, and of those unseen only the
    /// ones between two bands seen along the body), the centroid, the contacts.
    ///
    /// An unseen band beyond the last one seen towards its end of the body is left
    /// out: nothing pins it there (the last section's bend is free), and on the
    /// synthetic trials the fitted body put such bands a median 8 to 30 cm from
    /// where they were. The centroid still counts it where the fitted body puts it.
    #[allow(clippy::too_many_arguments)]
    fn frame_track(
        &self,
        frame: &Frame,
        fit: &BodyFit,
        observed: &[Option<BandObservation>],
        fitted_px: &[Option<Point2<f64>>],
        kept: &[bool],
        index: u64,
        time_s: f64,
    ) -> FrameTrack {
        let n = self.model.band_s.len();
        let pose = fit.state.pose(self.model.geometry);
        let samples = BodySamples::of(&pose);
        let heights = samples.lowest_heights(&Vector3::z());
        let lowest = heights.iter().copied().fold(f64::INFINITY, f64::min);
        let contacts = predict::contacts_within(&heights, CONTACT_TOLERANCE_M);
        let cam = &self.model.camera();
        let settings = match fit.rest {
            Rest::Lowest => TIPPING_FIT,
            Rest::Facet => body::DEFAULT_FIT,
        };
        let covariances = self.model.band_covariances(&fit.state, observed, &settings);
        let seen = |i: &usize| observed[*i].is_some() && fitted_px[*i].is_some();
        let between = (0..n).find(seen).zip((0..n).rev().find(seen));
        let placed = |i: usize| kept[i] && between.is_some_and(|(a, b)| a <= i && i <= b);
        let mut sum = nalgebra::Vector2::zeros();
        let mut bands = Vec::with_capacity(n);
        for i in 0..n {
            let axis = self.model.band_point(&pose, i);
            let fitted = fitted_px[i];
            let j = ((self.model.band_s[i] / predict::SAMPLE_SPACING_M).round() as usize)
                .min(heights.len() - 1);
            let contact = heights[j] - lowest <= CONTACT_TOLERANCE_M;
            let covariance = covariances.as_ref().map(|c| c[i]);
            let height_sd = covariance
                .map(|c| c[(2, 2)])
                .filter(|v| v.is_finite() && *v >= 0.0)
                .map(f64::sqrt);
            let fit_var = covariance.map(|c| (c[(0, 0)] + c[(1, 1)]) / 2.0);
            let (floor, status, pixel, floor_sd, position_var) =
                match (observed[i].map(|o| o.centre), fitted) {
                    (Some(obs), Some(pred)) => {
                        // The measured centre (by coverage: a band lit from one side is
                        // not placed towards its lit edge), less the fit's offset of a
                        // band's visible centre from its axis, back onto the plane of its
                        // fitted height.
                        let radius = self.window_radius(fitted_px, i);
                        let obs = colour::covered_centre(
                            frame,
                            &self.table,
                            self.classes[i],
                            obs,
                            radius,
                        );
                        let bias = pred - cam.project(&axis).unwrap_or(pred);
                        let at = cam.pixel_to_plane(&(obs - bias), axis.z).unwrap_or(axis);
                        // Along the ray, the measured point moves this far per unit of height.
                        let ray = at - cam.centre();
                        let slide = ray.xy().norm() / ray.z.abs().max(1e-9);
                        let (floor, var) = covariance.map_or((at, None), |c| {
                            self.fused_with_variance(&(obs - bias), &at, &axis, &c)
                        });
                        (
                            floor,
                            BandStatus::Detected,
                            obs,
                            height_sd.map(|h| h * slide),
                            var,
                        )
                    }
                    _ => (
                        axis,
                        BandStatus::Interpolated,
                        fitted.unwrap_or_default(),
                        None,
                        fit_var,
                    ),
                };
            sum += floor.coords.xy();
            bands.push(placed(i).then(|| {
                BandTrack {
                    pixel,
                    floor: Point3::from(floor.coords * self.units_per_metre),
                    status,
                    contact,
                    height_sd: height_sd.map(|h| h * self.units_per_metre),
                    floor_sd: floor_sd.map(|h| h * self.units_per_metre),
                    position_sd: position_var
                        .filter(|v| v.is_finite() && *v >= 0.0)
                        .map(|v| v.sqrt() * self.units_per_metre),
                }
            }));
        }
        FrameTrack {
            frame: index,
            time_s,
            bands,
            centroid: Some(Point2::from(sum * self.units_per_metre / n as f64)),
            contacts: Some(contacts),
            fit_rms_px: Some(fit.rms_px),
            tipping: fit.rest == Rest::Lowest,
        }
    }

    /// A measured band's floor point, from the `pixel` it is measured at (less the
    /// fit's offset of a visible centre from its axis), that pixel's point `measured`
    /// on the plane of the fitted height, and the fitted body's `axis` point with its
    /// `covariance` ([`BodyModel::band_covariances`]): the two points each weighted by
    /// the inverse of its variance on that plane. The measurement's is
    /// [`body::PIXEL_SIGMA`] in each image direction carried through the camera onto
    /// the plane; the fit's is the horizontal part of `covariance`. An empirical
    /// choice as much as a derived one: the fit already holds this band's
    /// measurement, so the two are not independent, and both sit at the fitted
    /// height, whose error slides both along the line of sight. Measured on the
    /// synthetic trials, it damps a band's own noise mid-body and leaves the raised
    /// ends much as measured; the fit's variance given the height (`Σxy −
    /// Σxz·Σzx/Σzz`, which leaves out that shared slide) damped the mid-body more and
    /// made the raised head worse (README, step 4).
    #[cfg(test)]
    fn fused(
        &self,
        pixel: &Point2<f64>,
        measured: &Point3<f64>,
        axis: &Point3<f64>,
        covariance: &Matrix3<f64>,
    ) -> Point3<f64> {
        self.fused_with_variance(pixel, measured, axis, covariance)
            .0
    }

    /// [`Tracker::fused`], with the weighed point's variance (m², per horizontal
    /// direction: `v_m · v_f / (v_m + v_f)` of the two points' variances, each the
    /// mean of its two directions'; the two taken as independent, which they are not
    /// quite, so it errs low); `None` where it is left the measured point for a
    /// spread that is not a number, or where a pixel's step misses the plane.
    fn fused_with_variance(
        &self,
        pixel: &Point2<f64>,
        measured: &Point3<f64>,
        axis: &Point3<f64>,
        covariance: &Matrix3<f64>,
    ) -> (Point3<f64>, Option<f64>) {
        let cam = self.model.camera();
        let (var_measured, steps) = [Vector2::x(), Vector2::y()]
            .iter()
            .filter_map(|d| cam.pixel_to_plane(&(pixel + d * body::PIXEL_SIGMA), axis.z))
            .fold((0.0, 0), |(sum, count), p| {
                (sum + (p - *measured).xy().norm_squared(), count + 1)
            });
        let var_fit = covariance[(0, 0)] + covariance[(1, 1)];
        let total = var_fit.max(0.0) + var_measured;
        // A spread that is not a number leaves the measured point (`f64::max` would
        // take a NaN for 0, the fit's point).
        if !var_fit.is_finite() || !total.is_finite() || total <= 0.0 {
            return (*measured, None);
        }
        let var_fit = var_fit.max(0.0);
        let w = (var_fit / total).clamp(0.0, 1.0);
        // The variance only where both of the pixel's steps reach the plane (else
        // the measurement's spread is not known whole).
        let variance = (steps == 2).then(|| var_fit * var_measured / total / 2.0);
        (axis + (measured - axis) * w, variance)
    }

    /// Whether `track` was fitted well: within [`RESTART_RMS_PX`], with at most two
    /// bands not seen (interpolated or left out) — a track [`Tracker::process`] does
    /// not start over from nothing.
    pub fn trusted(track: &FrameTrack) -> bool {
        !Tracker::doubtful(track) && detected(track) + 2 >= track.bands.len()
    }

    /// Whether `track` is worth fitting again from a later frame's state
    /// ([`Tracker::revisit`]): its frame was lost, or fitted doubtfully.
    pub fn doubtful(track: &FrameTrack) -> bool {
        track.fit_rms_px.is_none_or(|rms| rms > RESTART_RMS_PX)
    }

    /// `earlier`, the record of the frame just before the last one processed, fitted
    /// again from the body's state in that last frame: a track that was lost, or
    /// doubtful, on a frame (the first, or after a lost stretch, where a fresh start
    /// could land in the wrong one of several explanations) is often found again
    /// on the next one, and its state is a good start a frame away. The new fit is
    /// returned where it explains the frame better ([`record_score`]: bands left
    /// unexplained count against it); the tracker's own state is not changed.
    pub fn revisit(&self, frame: &Frame, earlier: &FrameTrack) -> Option<FrameTrack> {
        let n = self.model.band_s.len();
        let state = self.state.as_ref()?;
        let again = self.follow_from(frame, state, &self.predicted_bands(state))?;
        if record_score(earlier).is_some_and(|b| score(&again) >= b) {
            return None;
        }
        // Bands bridged as before: those the earlier record kept, or found now.
        let kept: Vec<bool> = (0..n)
            .map(|i| {
                again.1[i].is_some() || earlier.bands[i].is_some() || earlier.centroid.is_none()
            })
            .collect();
        Some(self.frame_track(
            frame,
            &again.0,
            &again.1,
            &self.predicted_bands(&again.0.state),
            &kept,
            earlier.frame,
            earlier.time_s,
        ))
    }

    /// The record of the last frame processed, `frame`, by the fit its fresh start
    /// or its track did not keep (a doubtful frame's other explanation), if any;
    /// made only when asked for.
    pub fn take_alternative(&mut self, frame: &Frame) -> Option<FrameTrack> {
        let a = self.alternative.take()?;
        let px = self.predicted_bands(&a.fit.state);
        Some(self.frame_track(frame, &a.fit, &a.observed, &px, &a.kept, a.index, a.time_s))
    }

    /// Where each band's centre is expected in the next frame (px; `None` for a
    /// band the last fit did not place in the image): from the last frame fitted,
    /// so after a lost frame still the prediction made before it.
    pub fn predicted(&self) -> &[Option<Point2<f64>>] {
        &self.predicted
    }

    /// The body fitted to the last frame processed (`None` while lost).
    pub fn state(&self) -> Option<&BodyState> {
        self.state.as_ref()
    }

    /// Goes on from `state` as if it had just been fitted to a frame with every band
    /// seen (to track a stretch of frames again from a known body, e.g. backwards).
    pub fn resume_from(&mut self, state: BodyState) {
        let n = self.model.band_s.len();
        self.predicted = self.predicted_bands(&state);
        self.previous = vec![None; n];
        self.unseen = vec![0; n];
        self.last_attempt = None;
        self.blur_px2 = state.blur_px2;
        self.state = Some(state);
    }
}

/// What the frame reader found about the video.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    /// Frame rate used (s⁻¹).
    pub fps: f64,
    /// Frame rate in the container.
    pub container_fps: f64,
    /// Frame count in the container (may be an estimate; 0 if unknown).
    pub container_frames: u64,
    /// Frames decoded.
    pub decoded: u64,
    /// Why decoding stopped early, if it did.
    pub decode_error: Option<String>,
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
}

enum Message {
    Open { fps: f64, frames: u64 },
    Frame(u64, Frame),
    Failed(String),
}

/// Most bytes of decoded pictures that may wait for the tracker ([`stream_frames`]):
/// 18 frames of 1280 × 720, 1 of 4096 × 2160 (at least one frame always may). A
/// fresh start takes as long as decoding a dozen frames; with a queue of 4 frames
/// the decoder stood still meanwhile (helical sample: the job at 0.69–0.70 of the
/// decoding's frame rate with 4 frames, 0.71–0.72 with this bound, two runs each).
pub const QUEUE_BYTES: usize = 48 << 20;

/// How many bytes of pictures wait in the queue, and whether its reader has left.
#[derive(Default)]
struct Queue {
    state: std::sync::Mutex<(usize, bool)>,
    changed: std::sync::Condvar,
}

impl Queue {
    /// Waits until `bytes` more fit in [`QUEUE_BYTES`] (or nothing waits) and counts
    /// them in; `false` if the reader has left.
    fn enter(&self, bytes: usize) -> bool {
        let Ok(mut state) = self.state.lock() else {
            return false;
        };
        while !state.1 && state.0 > 0 && state.0 + bytes > QUEUE_BYTES {
            state = match self.changed.wait(state) {
                Ok(s) => s,
                Err(_) => return false,
            };
        }
        state.0 += bytes;
        !state.1
    }

    /// Counts `bytes` out (a frame taken off the queue).
    fn leave(&self, bytes: usize) {
        if let Ok(mut state) = self.state.lock() {
            state.0 = state.0.saturating_sub(bytes);
        }
        self.changed.notify_all();
    }

    /// The reader has left: the decoder stops waiting.
    fn close(&self) {
        if let Ok(mut state) = self.state.lock() {
            state.1 = true;
        }
        self.changed.notify_all();
    }
}

/// Decodes `path` on its own thread, so decoding and tracking overlap; frames come
/// through a queue of at most [`QUEUE_BYTES`] (memory stays bounded whatever the
/// clip's length).
/// Calls `on_frame(index, time_s, frame)` for each frame in `[start, end]`, handing
/// the frame over (a caller that keeps it moves it, no copy).
pub fn stream_frames(
    path: &Path,
    options: &TrackOptions,
    mut on_frame: impl FnMut(u64, f64, Frame, &VideoInfo) -> Result<()>,
) -> Result<VideoInfo> {
    let (tx, rx) = mpsc::channel::<Message>();
    let queue = std::sync::Arc::new(Queue::default());
    let decoder_queue = std::sync::Arc::clone(&queue);
    let owned = path.to_path_buf();
    let reader = std::thread::spawn(move || -> Result<()> {
        let queue = decoder_queue;
        let mut source = FrameSource::open(&owned)?;
        if tx
            .send(Message::Open {
                fps: source.fps(),
                frames: source.frame_count(),
            })
            .is_err()
        {
            return Ok(());
        }
        let mut index = 0u64;
        loop {
            match source.next_frame() {
                Ok(Some(frame)) => {
                    if !queue.enter(frame.bgr.len())
                        || tx.send(Message::Frame(index, frame)).is_err()
                    {
                        return Ok(());
                    }
                    index += 1;
                }
                Ok(None) => return Ok(()),
                Err(e) => {
                    let _ = tx.send(Message::Failed(e.to_string()));
                    return Ok(());
                }
            }
        }
    });
    let mut info = VideoInfo {
        fps: 0.0,
        container_fps: 0.0,
        container_frames: 0,
        decoded: 0,
        decode_error: None,
        width: 0,
        height: 0,
    };
    let mut result = Ok(());
    for message in rx.iter() {
        match message {
            Message::Open { fps, frames } => {
                info.container_fps = fps;
                info.container_frames = frames;
                info.fps = options.fps.unwrap_or(fps);
                if !(info.fps.is_finite() && info.fps > 0.0 && info.fps <= 10_000.0) {
                    result = Err(Error::Video {
                        path: path.to_path_buf(),
                        message: format!(
                            "the container's frame rate is {fps}; give the real one with --fps"
                        ),
                    });
                    break;
                }
            }
            Message::Frame(index, frame) => {
                queue.leave(frame.bgr.len());
                // Also while frames before --start are skipped.
                if let Err(e) = crate::interrupt::check() {
                    result = Err(e);
                    break;
                }
                info.decoded += 1;
                info.width = frame.width;
                info.height = frame.height;
                if info.decoded == 1 {
                    if let Err(message) = check_frame_size(frame.width, frame.height) {
                        result = Err(Error::Video {
                            path: path.to_path_buf(),
                            message,
                        });
                        break;
                    }
                }
                let t = index as f64 / info.fps;
                if options.start_s.is_some_and(|s| t < s - 1e-9) {
                    continue;
                }
                if options.end_s.is_some_and(|e| t > e + 1e-9) {
                    break;
                }
                if let Err(e) = on_frame(index, t, frame, &info) {
                    result = Err(e);
                    break;
                }
            }
            Message::Failed(message) => info.decode_error = Some(message),
        }
    }
    queue.close();
    drop(rx);
    match reader.join() {
        Ok(Err(e)) => return Err(e),
        Ok(Ok(())) => {}
        Err(_) => {
            return Err(Error::Video {
                path: path.to_path_buf(),
                message: "the decoder thread failed".into(),
            })
        }
    }
    result.map(|()| info)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::render::{Renderer, RobotLook, SensorOptions};

    /// The observation model against the renderer: band centres found in a clean
    /// render of a lifted, curved body land where `predict_band` puts them.
    #[test]
    fn the_frame_queue_holds_the_decoder_at_its_byte_limit_and_lets_it_go() {
        use std::sync::Arc;
        use std::time::Duration;
        let queue = Arc::new(Queue::default());
        // One frame always enters, however large; a second that would pass the
        // limit waits until the first leaves.
        assert!(queue.enter(QUEUE_BYTES + 1));
        let (tx, rx) = mpsc::channel();
        let decoder = {
            let queue = Arc::clone(&queue);
            std::thread::spawn(move || {
                let entered = queue.enter(1);
                tx.send(entered).ok();
                // Full again: waits until the reader leaves.
                let entered = queue.enter(QUEUE_BYTES);
                tx.send(entered).ok();
            })
        };
        assert!(
            rx.recv_timeout(Duration::from_millis(200)).is_err(),
            "entered past the limit"
        );
        queue.leave(QUEUE_BYTES + 1);
        assert_eq!(rx.recv_timeout(Duration::from_secs(5)), Ok(true));
        assert!(
            rx.recv_timeout(Duration::from_millis(200)).is_err(),
            "entered past the limit"
        );
        queue.close();
        assert_eq!(rx.recv_timeout(Duration::from_secs(5)), Ok(false));
        decoder.join().expect("decoder thread");
    }

    /// A tracker around `model`, with nothing tracked yet.
    fn tracker_for(model: BodyModel) -> Tracker {
        let n = model.band_s.len();
        let focal_px = model.camera().k[(0, 0)];
        Tracker {
            band_area_m2: 2.0 * model.geometry.radius * 0.02,
            model,
            table: ColourTable::new(&[Rgb([242, 194, 0]), Rgb([216, 30, 30])]),
            classes: (0..n).map(|i| if i == 0 { 2 } else { 1 }).collect(),
            units_per_metre: 1.0,
            state: None,
            blur_px2: [0.0; 3],
            predicted: vec![None; n],
            previous: vec![None; n],
            unseen: vec![0; n],
            focal_px,
            restarts: 0,
            alternative: None,
            last_attempt: None,
        }
    }

    /// A measured band's floor point ([`Tracker::fused`]) lies on the segment from the
    /// fitted axis point to the measured one, nearer the one whose variance is the
    /// smaller: the measurement's where the fit is loose, the fit's where it is tight,
    /// halfway where the two are alike.
    #[test]
    fn a_floor_point_weighs_the_fit_against_the_measurement() {
        // Straight down, a pixel's error of σ moves its point on the plane at height z
        // by σ·(H − z)/f, the same in both directions: the measurement's variance
        // there, worked out apart from `fused`.
        let tracker = tracker_for(body::tests::model(0.0));
        let cam = tracker.model.camera();
        let z = 0.02;
        let pixel = Point2::new(cam.k[(0, 2)], cam.k[(1, 2)]);
        let measured = cam.pixel_to_plane(&pixel, z).expect("on the plane");
        let metres = body::PIXEL_SIGMA * (cam.centre().z - z) / cam.k[(0, 0)];
        let var_measured = 2.0 * metres * metres;
        let axis = measured + Vector3::new(-0.004, 0.003, 0.0);
        let share = |var_fit: f64| {
            let c = Matrix3::from_diagonal(&Vector3::new(var_fit / 2.0, var_fit / 2.0, 1e-6));
            let p = tracker.fused(&pixel, &measured, &axis, &c);
            assert!((p.z - z).abs() < 1e-12, "stays at the fitted height");
            // On the segment: the same share of the way along x and y.
            let (wx, wy) = ((p.x - axis.x) / 0.004, (p.y - axis.y) / -0.003);
            assert!((wx - wy).abs() < 1e-6, "{wx} {wy}");
            wx
        };
        assert!(
            (share(var_measured) - 0.5).abs() < 1e-6,
            "{}",
            share(var_measured)
        );
        assert!(share(1e4 * var_measured) > 0.999);
        assert!(share(1e-4 * var_measured) < 0.001);
        // A fit with no spread leaves the fitted point; one whose spread is not a
        // number leaves the measured point.
        assert!(share(0.0).abs() < 1e-12);
        let unknown = Matrix3::from_element(f64::NAN);
        assert_eq!(tracker.fused(&pixel, &measured, &axis, &unknown), measured);
    }

    /// Every band of `pose` as the image shows it, without noise.
    fn exact_bands(
        model: &BodyModel,
        pose: &crate::model::kinematics::RobotPose,
    ) -> Vec<Option<BandObservation>> {
        (0..model.band_s.len())
            .map(|i| {
                model.appearance(pose, i).map(|a| BandObservation {
                    centre: a.centre,
                    cov: Some(a.cov),
                })
            })
            .collect()
    }

    /// A body tipping over, its tail raised high, fitted from where the same body
    /// rests: at rest the fit cannot reach the raised bands (they come out as
    /// outliers); they are kept, the body fitted tipping.
    #[test]
    fn bands_only_a_tipping_body_reaches_are_kept_not_left_out() {
        // (camera tilt °, tail raised by, body turned by (rad)). Turned by 0.5 rad
        // instead of 0.6, the first body at rest reaches every band since the fit's
        // Jacobian is exact.
        for (tilt, phi, angle) in [(30.0, 0.8, 0.6), (30.0, 0.0, 0.6)] {
            let model = body::tests::model(tilt);
            let truth = tipped(&model, phi, angle);
            let pose = truth.pose(model.geometry);
            let all = exact_bands(&model, &pose);
            let tracker = tracker_for(model);
            // From the last frame's body (here the truth itself), the body at rest
            // alone leaves bands out as outliers.
            let mut at_rest = all.clone();
            let first = tracker.model.fit(&truth, &at_rest, &FitSettings::default());
            let rested = tracker.without_outliers(first, &mut at_rest, &FitSettings::default());
            let seen = all.iter().flatten().count();
            let left_out = seen - at_rest.iter().flatten().count();
            assert!(
                left_out > 0,
                "tilt {tilt}: the body at rest reached every band"
            );
            let mut observed = all.clone();
            let fit = tracker.fit_checked(&truth, &mut observed).expect("a fit");
            #[allow(clippy::print_stderr)]
            {
                eprintln!(
                    "tilt {tilt}: at rest {left_out} of {seen} bands left out (rms {:?} px); kept: {:?}, {} bands, rms {:.3} px",
                    rested.as_ref().map(|f| f.rms_px),
                    fit.rest,
                    observed.iter().flatten().count(),
                    fit.rms_px
                );
            }
            // At rest the frame is lost (no fit within MAX_FIT_RMS_PX) or bands are
            // left out; tipping, it is explained with fewer left out (an outlier
            // test on the way in may still drop one).
            let kept_out = seen - observed.iter().flatten().count();
            let rest_fails = rested.is_none_or(|f| f.rms_px > MAX_FIT_RMS_PX);
            assert!(rest_fails || kept_out < left_out, "tilt {tilt}");
            assert!(kept_out <= 1, "tilt {tilt}: {kept_out} bands left out");
            assert_eq!(fit.rest, Rest::Lowest, "tilt {tilt}");
            assert!(fit.rms_px < 0.5, "tilt {tilt}: rms {}", fit.rms_px);
        }
    }

    /// Unseen bands are placed by the fitted body only between two bands seen along
    /// it; beyond the last one seen at either end nothing pins them, and the frame's
    /// record leaves them out.
    #[test]
    fn only_unseen_bands_between_seen_ones_are_interpolated() {
        let model = body::tests::model(15.0);
        let truth = body::tests::truth_state(&model);
        let pose = truth.pose(model.geometry);
        let n = model.band_s.len();
        let unseen = [0, 5, n - 2, n - 1];
        let mut observed = exact_bands(&model, &pose);
        unseen.iter().for_each(|&i| observed[i] = None);
        let tracker = tracker_for(model);
        let fit = tracker
            .model
            .fit(&truth, &observed, &FitSettings::default());
        let fitted_px = tracker.predicted_bands(&fit.state);
        // No image behind the bands: their centres stand as measured.
        let cam = tracker.model.camera();
        let blank = Frame {
            width: cam.width,
            height: cam.height,
            bgr: vec![0; (cam.width * cam.height * 3) as usize],
        };
        let kept = vec![true; n];
        let record = tracker.frame_track(&blank, &fit, &observed, &fitted_px, &kept, 7, 0.25);
        let status: Vec<Option<BandStatus>> = record
            .bands
            .iter()
            .map(|b| b.as_ref().map(|b| b.status))
            .collect();
        for (i, s) in status.iter().enumerate() {
            let expected = match i {
                0 => None,
                5 => Some(BandStatus::Interpolated),
                i if i >= n - 2 => None,
                _ => Some(BandStatus::Detected),
            };
            assert_eq!(*s, expected, "band {i}: {status:?}");
        }
        // The interpolated band is where the body puts it: between its neighbours.
        let floor = |i: usize| record.bands[i].as_ref().map(|b| b.floor.xy());
        let (a, b, c) = (floor(4).unwrap(), floor(5).unwrap(), floor(6).unwrap());
        let truth5 = tracker.model.band_point(&pose, 5).xy();
        assert!((b - truth5).norm() < 0.002, "band 5 {b} vs truth {truth5}");
        assert!((b - a).norm() < (c - a).norm() && (c - b).norm() < (c - a).norm());
        // The centroid still counts every band (the unplaced ones from the body).
        assert!(record.centroid.is_some());
    }

    /// A body tipping over, followed from the last frame's body (here the truth
    /// itself, already tipping): the fit at rest pulls it back onto a facet; the
    /// tipping fit started from there reaches the bands (< 0.05 px) but, measured,
    /// with band 7 2.5 mm off at 15° of tilt (with the Broyden-updated Jacobian of
    /// before it stopped short of them); the tipping fit started from the last
    /// frame's body finds the body within 2 mm.
    #[test]
    fn a_body_already_tipping_is_followed_tipping() {
        // (camera tilt °, tail raised by, body turned by (rad)).
        for (tilt, phi, angle) in [(15.0, 0.6, 0.3), (30.0, 0.6, 0.3)] {
            let model = body::tests::model(tilt);
            let truth = tipped(&model, phi, angle);
            let pose = truth.pose(model.geometry);
            let all = exact_bands(&model, &pose);
            let tracker = tracker_for(model);
            let rest = tracker.model.fit(&truth, &all, &FitSettings::default());
            let from_rest = tracker.model.fit(&rest.state, &all, &TIPPING_FIT);
            assert!(
                rest.rms_px > TIPPING_TEST_RMS_PX,
                "tilt {tilt}: {}",
                rest.rms_px
            );
            assert!(
                tipping_demanded(&rest, &from_rest, &all) && from_rest.rms_px < 0.05,
                "tilt {tilt}: tipping from rest stopped at {} px",
                from_rest.rms_px
            );
            let mut observed = all.clone();
            let fit = tracker.fit_checked(&truth, &mut observed).expect("a fit");
            assert_eq!(fit.rest, Rest::Lowest, "tilt {tilt}");
            assert!(fit.rms_px < 0.05, "tilt {tilt}: rms {}", fit.rms_px);
            assert_eq!(observed, all, "tilt {tilt}: bands left out");
            let fitted = fit.state.pose(tracker.model.geometry);
            for i in 0..tracker.model.band_s.len() {
                let miss =
                    tracker.model.band_point(&fitted, i) - tracker.model.band_point(&pose, i);
                assert!(
                    miss.norm() < 0.002,
                    "tilt {tilt}: band {i} {:.1} mm off",
                    miss.norm() * 1e3
                );
            }
        }
    }

    /// `truth_state` with its last section raised by `phi` and the whole body
    /// turned by `angle` (rad) about a horizontal axis through its lowest point.
    fn tipped(model: &BodyModel, phi: f64, angle: f64) -> BodyState {
        let mut state = model.lift_section(&body::tests::truth_state(model), 3, phi);
        let lowest = |s: &BodyState| {
            let heights = BodySamples::of(&s.pose(model.geometry)).lowest_heights(&Vector3::z());
            heights.iter().copied().fold(f64::INFINITY, f64::min)
        };
        let turn = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), angle);
        state.rotation = turn * state.rotation;
        state.position = turn * state.position;
        state.position.z -= lowest(&state);
        state
    }

    #[test]
    fn a_chain_takes_the_nearest_band_not_the_one_a_spacing_away() {
        let straight = |_: f64| 0.0;
        // A foreshortened next band (the stretch rises towards the camera) beats the
        // band after it, a full spacing away on the floor.
        let near = next_band_cost(0.04, 0.09, straight).unwrap_or(f64::INFINITY);
        let skip = next_band_cost(0.09, 0.09, straight).unwrap_or(f64::INFINITY);
        assert!(near < skip, "{near} vs {skip}");
        // Out of reach either way: a blob on top of the last band, or two spacings on.
        assert_eq!(next_band_cost(0.01, 0.09, straight), None);
        assert_eq!(next_band_cost(0.18, 0.09, straight), None);
        // At equal distances, the straighter way on wins.
        let turned = next_band_cost(0.08, 0.09, |_| 1.0).unwrap_or(f64::INFINITY);
        let ahead = next_band_cost(0.08, 0.09, |_| 0.0).unwrap_or(f64::INFINITY);
        assert!(ahead < turned);
    }

    #[test]
    #[allow(clippy::print_stderr)]
    fn band_centres_match_the_observation_model() {
        for tilt in [0.0, 30.0, 45.0] {
            let model = body::tests::model(tilt);
            let truth = body::tests::truth_state(&model);
            let pose = truth.pose(model.geometry);
            let look = RobotLook {
                bands: model
                    .band_s
                    .iter()
                    .enumerate()
                    .map(|(i, &s)| {
                        let rgb = if i == 0 { [216, 30, 30] } else { [242, 194, 0] };
                        (s - 0.01, s + 0.01, rgb)
                    })
                    .collect(),
            };
            let sensor = SensorOptions {
                noise_sigma: 0.0,
                flicker: 0.0,
                blur_samples: 1,
                carpet_contrast: 0.0,
                vignetting: 0.0,
                seed: 1,
            };
            let renderer = Renderer::new(model.camera().clone(), &[], look, sensor);
            let frame = Frame {
                width: model.camera().width,
                height: model.camera().height,
                bgr: renderer.render(std::slice::from_ref(&pose), 0),
            };
            // Measured as the tracker measures a frame: each band's window from its
            // predicted place (`Tracker::observe`).
            let tracker = tracker_for(model.clone());
            let observed = tracker.observe(&frame, &truth);
            let mut errors = Vec::new();
            for (i, found) in observed.iter().enumerate() {
                let predicted = model.predict_band(&pose, i).expect("in view");
                let found = found.expect("band found");
                errors.push((found.centre - predicted).norm());
                // The blob's spread as the model has it (edge pixels that fail the
                // colour test make it up to a fifth smaller).
                let app = model.appearance(&pose, i).expect("visible");
                let scale = app.cov[0].max(app.cov[2]);
                let cov = found.cov.expect("the window holds the whole blob");
                for k in 0..3 {
                    assert!(
                        (cov[k] - app.cov[k]).abs() <= 0.3 * scale,
                        "tilt {tilt} band {i}: covariance {cov:?} vs model {:?}",
                        app.cov
                    );
                }
            }
            #[allow(clippy::print_stderr)]
            {
                eprintln!("tilt {tilt}: band centre vs model (px): {errors:.2?}");
            }
            let scratch = model.fit_from_scratch(&observed).expect("fit");
            for shape in [false, true] {
                let settings = FitSettings {
                    shape,
                    ..FitSettings::default()
                };
                let fit = model.fit(&scratch.state, &observed, &settings);
                let fitted = fit.state.pose(model.geometry);
                let e: Vec<f64> = (0..13)
                    .map(|i| {
                        (model.band_point(&fitted, i) - model.band_point(&pose, i)).norm() * 1e3
                    })
                    .collect();
                eprintln!(
                    "tilt {tilt} shape {shape}: 3D errors (mm) {e:.1?}, rms {:.2}",
                    fit.rms_px
                );
            }
            // The model against the renderer, no noise: a median 0.12-0.22 px, worst
            // 0.73 px (the tail's end band with its cap, at 0°). Not quantisation: a
            // window of 8 px, which cut these 16-row blobs, gave up to 0.84 px (band 10
            // at 30°; 0.35 px in the tracker's own window). Centres this good still
            // leave a free raised end 12-28 mm off in 3D (printed above): a view's
            // weakest direction.
            let worst = errors.iter().copied().fold(0.0, f64::max);
            let mut sorted = errors.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            assert!(worst < 0.8, "tilt {tilt}: worst {worst} px");
            assert!(median < 0.25, "tilt {tilt}: median {median} px");
        }
    }
}
