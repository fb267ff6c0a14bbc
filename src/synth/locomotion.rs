//! How the simulated robot moves over the floor: the gait model's shapes, resting on
//! the floor, pushed along by skin contacts that do not slip.
//!
//! Per simulation step (a few per video frame):
//! 1. **Shape.** The joints at the step's phase, interpolated (periodic Catmull–Rom)
//!    from the IK-fitted trajectory of the gait model: the fitted robot, not the raw
//!    target curve.
//! 2. **Rest.** The body rests on a facet of its skin's convex hull with the centre of
//!    mass above it (`MATH.md` §7). The first step takes the lowest-energy facet
//!    (rule C); every later step the stable facet whose "up" is nearest the previous
//!    step's, so the pose changes continuously and the body tips over only when its
//!    facet stops being stable; it turns towards the new facet at most at
//!    [`MAX_TIP_RATE`] (it falls, it does not jump), pivoting on its lowest point
//!    meanwhile. The lowest skin points touch z = 0; none is below.
//! 3. **No slip.** The skin points in contact at the previous step (within
//!    [`ANCHOR_TOLERANCE_M`] of the floor, weighted towards the lowest) are material
//!    points `(s, σ)`. The planar rigid motion (rotation about Z and translation) of
//!    the whole body that best keeps them where they were is found in closed form
//!    (weighted 2D Procrustes). With slip fraction X the applied motion is
//!    `(1 − X)·no-slip + X·free`, where "free" keeps the whole body's samples in place
//!    (no friction): X = 0 does not slip, X = 1 makes no headway.
//!
//! The velocity is not prescribed anywhere: it comes out of the gait, as in the paper's
//! experiments.

use std::f64::consts::TAU;

use nalgebra::{IsometryMatrix3, Point2, Point3, Rotation3, Translation3, Vector2, Vector3};

use crate::error::{Error, Result};
use crate::model::gaits::Gait;
use crate::model::kinematics::{RobotGeometry, RobotPose, SectionJoints};
use crate::model::predict::{self, hull_facets, lowest_energy_facet, BodySamples};
use crate::model::{self as gait_model, ModelInput, ModelOptions};

/// Skin points this close to the floor anchor the body (m).
pub const ANCHOR_TOLERANCE_M: f64 = 0.001;
/// Arc-length spacing of the body samples used for resting and anchoring (m).
pub const SIM_SPACING_M: f64 = 0.002;
/// Fastest a body tips from one resting facet towards another (rad/s): a fall, not a
/// jump between frames.
pub const MAX_TIP_RATE: f64 = 3.0;

/// Settings of the locomotion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocomotionOptions {
    /// Gait frequency (Hz).
    pub freq_hz: f64,
    /// Video frame rate (frames/s).
    pub fps: f64,
    /// Number of video frames.
    pub frames: usize,
    /// Simulation steps per video frame.
    pub substeps: usize,
    /// Slip fraction in [0, 1].
    pub slip: f64,
    /// IK instants per period for the joint trajectory.
    pub model_steps: usize,
}

/// The periodic joint trajectory of one gait period.
#[derive(Debug, Clone)]
pub struct JointTrajectory {
    samples: Vec<Vec<SectionJoints>>,
}

impl JointTrajectory {
    /// Fits the gait with the IK at `steps` instants.
    pub fn fit(geometry: RobotGeometry, gait: Gait, steps: usize) -> Result<JointTrajectory> {
        let options = ModelOptions {
            steps,
            ..ModelOptions::default()
        };
        let result = gait_model::run(geometry, &ModelInput::Gait(gait), &options)?;
        Ok(JointTrajectory {
            samples: result.steps.into_iter().map(|s| s.joints).collect(),
        })
    }

    /// A trajectory from given samples at phases k/N; `None` if there are none or
    /// they differ in their number of sections.
    pub fn from_samples(samples: Vec<Vec<SectionJoints>>) -> Option<JointTrajectory> {
        let sections = samples.first()?.len();
        samples
            .iter()
            .all(|s| s.len() == sections)
            .then_some(JointTrajectory { samples })
    }

    /// The joints at phase t/T (any real number; the trajectory repeats).
    pub fn at(&self, phase: f64) -> Vec<SectionJoints> {
        let n = self.samples.len();
        let x = phase.rem_euclid(1.0) * n as f64;
        let i = (x.floor() as usize).min(n - 1);
        let f = x - i as f64;
        let at = |k: isize| &self.samples[(k.rem_euclid(n as isize)) as usize];
        let (p0, p1, p2, p3) = (
            at(i as isize - 1),
            at(i as isize),
            at(i as isize + 1),
            at(i as isize + 2),
        );
        let cr = |a: f64, b: f64, c: f64, d: f64| {
            0.5 * ((2.0 * b)
                + (-a + c) * f
                + (2.0 * a - 5.0 * b + 4.0 * c - d) * f * f
                + (-a + 3.0 * b - 3.0 * c + d) * f * f * f)
        };
        (0..p1.len())
            .map(|s| SectionJoints {
                l1: cr(p0[s].l1, p1[s].l1, p2[s].l1, p3[s].l1),
                l2: cr(p0[s].l2, p1[s].l2, p2[s].l2, p3[s].l2),
            })
            .collect()
    }
}

/// The body at one video frame.
#[derive(Debug, Clone)]
pub struct BodyFrame {
    /// t = frame / fps.
    pub time_s: f64,
    /// Gait phase t·f (not wrapped).
    pub phase: f64,
    /// The joints.
    pub joints: Vec<SectionJoints>,
    /// Body frame {O_b} → world.
    pub placement: IsometryMatrix3<f64>,
    /// Median slip since the previous step of the skin points that held the body (m).
    pub contact_slip_m: f64,
    /// The same for the contact stretch that held best (m).
    pub best_stretch_slip_m: f64,
}

impl BodyFrame {
    /// The robot in the world.
    pub fn pose(&self, geometry: RobotGeometry) -> RobotPose {
        RobotPose::new(geometry, &self.joints, self.placement)
    }
}

/// A material skin point in contact: sample index, skin angle, world position, weight.
#[derive(Debug, Clone, Copy)]
struct Anchor {
    sample: usize,
    sigma: f64,
    world: Point2<f64>,
    weight: f64,
}

/// Simulates the trial.
pub fn simulate(
    geometry: RobotGeometry,
    trajectory: &JointTrajectory,
    options: &LocomotionOptions,
) -> Result<Vec<BodyFrame>> {
    let substeps = options.substeps.max(1);
    let steps = options.frames.saturating_sub(1) * substeps + 1;
    let dt = 1.0 / (options.fps * substeps as f64);
    let mut frames = Vec::with_capacity(options.frames);
    let mut prev_up: Option<Vector3<f64>> = None;
    let mut anchors: Vec<Anchor> = Vec::new();
    let mut prev_centres: Vec<Point2<f64>> = Vec::new();
    // Planar placement of the rested body: heading ψ and translation.
    let mut heading = 0.0;
    let mut offset = Vector2::zeros();
    for step in 0..steps {
        let time = step as f64 * dt;
        let phase = time * options.freq_hz;
        let joints = trajectory.at(phase);
        let shape = RobotPose::in_base_frame(geometry, &joints);
        let samples = BodySamples::with_spacing(&shape, SIM_SPACING_M);
        let facets = hull_facets(&samples)?;
        let chosen = match prev_up {
            None => lowest_energy_facet(&facets),
            Some(up) => facets
                .iter()
                .filter(|f| f.stable)
                .max_by(|a, b| a.inward.dot(&up).total_cmp(&b.inward.dot(&up))),
        }
        .ok_or_else(|| Error::Model(format!("no stable resting pose at t = {time:.3} s")))?;
        // A body does not jump from one resting facet to another: it tips over at
        // most at MAX_TIP_RATE, pivoting on its lowest point meanwhile.
        let up = match prev_up {
            None => chosen.inward,
            Some(previous) => {
                let angle = previous.dot(&chosen.inward).clamp(-1.0, 1.0).acos();
                let max = MAX_TIP_RATE * dt;
                if angle <= max {
                    chosen.inward
                } else {
                    let axis = previous.cross(&chosen.inward);
                    match nalgebra::Unit::try_new(axis, 1e-12) {
                        Some(axis) => Rotation3::from_axis_angle(&axis, max) * previous,
                        None => chosen.inward,
                    }
                }
            }
        };
        // Rest: up → +Z, lowest skin point at z = 0.
        let tilt = Rotation3::rotation_between(&up, &Vector3::z()).unwrap_or_else(|| {
            Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let heights = samples.lowest_heights(&up);
        // The floor from the finer sampling of the model's contact rule, so that no
        // 1 mm sample of the body is below z = 0.
        let floor = BodySamples::of(&shape)
            .lowest_heights(&up)
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        let rested = |p: &Point3<f64>| -> Point3<f64> { tilt * p + Vector3::new(0.0, 0.0, -floor) };
        let flat = |p: &Point3<f64>| Point2::new(p.x, p.y);

        if !anchors.is_empty() {
            // The same material points on the new shape, rested but not yet placed;
            // only those still touching the floor hold the body (a body that tips
            // over pivots on the points it keeps).
            let still: Vec<&Anchor> = anchors
                .iter()
                .filter(|a| heights[a.sample] - floor <= ANCHOR_TOLERANCE_M)
                .collect();
            let holding: Vec<&Anchor> = if still.is_empty() {
                anchors.iter().collect()
            } else {
                still
            };
            let moved: Vec<(Point2<f64>, Point2<f64>, f64)> = holding
                .iter()
                .map(|a| {
                    let (e1, e2) = samples.skin_axes[a.sample];
                    let skin = samples.centres[a.sample]
                        + samples.radius * (a.sigma.cos() * e1 + a.sigma.sin() * e2);
                    (flat(&rested(&skin)), a.world, a.weight)
                })
                .collect();
            let (psi_fixed, t_fixed) = least_slip_motion(&moved);
            let all: Vec<(Point2<f64>, Point2<f64>, f64)> = samples
                .centres
                .iter()
                .zip(&prev_centres)
                .map(|(c, old)| (flat(&rested(c)), *old, 1.0))
                .collect();
            let (psi_free, t_free) = procrustes_2d(&all);
            let x = options.slip;
            heading = (1.0 - x) * psi_fixed + x * unwrap_near(psi_free, psi_fixed);
            offset = (1.0 - x) * t_fixed + x * t_free;
        }
        let placement = Translation3::new(offset.x, offset.y, 0.0)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), heading)
            * Translation3::new(0.0, 0.0, -floor)
            * tilt;
        let place = |p: &Point3<f64>| -> Point2<f64> {
            let w = placement * p;
            Point2::new(w.x, w.y)
        };
        // Slip of the material points that held the body: over all of them, and of the
        // best-held contact stretch (consecutive samples).
        let held: Vec<(usize, f64)> = anchors
            .iter()
            .filter(|a| heights[a.sample] - floor <= ANCHOR_TOLERANCE_M)
            .map(|a| {
                let (e1, e2) = samples.skin_axes[a.sample];
                let skin = samples.centres[a.sample]
                    + samples.radius * (a.sigma.cos() * e1 + a.sigma.sin() * e2);
                (a.sample, (place(&skin) - a.world).norm())
            })
            .collect();
        let contact_slip_m = median(held.iter().map(|h| h.1).collect());
        let mut best_stretch_slip_m = f64::INFINITY;
        let mut start = 0;
        for k in 1..=held.len() {
            if k == held.len() || held[k].0 != held[k - 1].0 + 1 {
                best_stretch_slip_m =
                    best_stretch_slip_m.min(median(held[start..k].iter().map(|h| h.1).collect()));
                start = k;
            }
        }
        if held.is_empty() {
            best_stretch_slip_m = 0.0;
        }
        // This step's contacts become the next step's anchors.
        anchors = heights
            .iter()
            .enumerate()
            .filter(|(_, h)| **h - floor <= ANCHOR_TOLERANCE_M)
            .map(|(j, h)| {
                let (d, sigma) = samples.lowest_direction(j, &up);
                let skin = samples.centres[j] + samples.radius * d;
                Anchor {
                    sample: j,
                    sigma,
                    world: place(&skin),
                    weight: 1.0 - (h - floor) / ANCHOR_TOLERANCE_M * 0.9,
                }
            })
            .collect();
        prev_centres = samples.centres.iter().map(place).collect();
        prev_up = Some(up);

        if step % substeps == 0 {
            frames.push(BodyFrame {
                time_s: time,
                phase,
                joints,
                placement,
                contact_slip_m,
                best_stretch_slip_m,
            });
        }
    }
    Ok(frames)
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(0.0)
}

/// `angle` shifted by whole turns to lie within π of `reference`.
fn unwrap_near(angle: f64, reference: f64) -> f64 {
    angle - ((angle - reference) / TAU).round() * TAU
}

/// The planar rigid motion (ψ, t) minimising the frictional work Σ w‖Rz(ψ)·a + t − b‖
/// (Coulomb friction with load w per point: the quasi-static body moves the way that
/// dissipates least). Solved by reweighted [`procrustes_2d`]; where the contacts
/// disagree, the best-held stretch sticks exactly and the others slide.
pub fn least_slip_motion(pairs: &[(Point2<f64>, Point2<f64>, f64)]) -> (f64, Vector2<f64>) {
    let mut motion = procrustes_2d(pairs);
    let mut weighted: Vec<(Point2<f64>, Point2<f64>, f64)> = pairs.to_vec();
    for _ in 0..LEAST_SLIP_ITERATIONS {
        let rot = nalgebra::Rotation2::new(motion.0);
        for (w, p) in weighted.iter_mut().zip(pairs) {
            let slip = (rot * p.0.coords + motion.1 - p.1.coords).norm();
            w.2 = p.2 / slip.max(LEAST_SLIP_FLOOR_M);
        }
        motion = procrustes_2d(&weighted);
    }
    motion
}

/// Reweighting iterations of [`least_slip_motion`].
const LEAST_SLIP_ITERATIONS: usize = 30;
/// Slips below this count as this (m): keeps the weights finite.
const LEAST_SLIP_FLOOR_M: f64 = 1e-6;

/// The planar rigid motion (ψ, t) minimising Σ w‖Rz(ψ)·a + t − b‖² over pairs (a, b, w).
pub fn procrustes_2d(pairs: &[(Point2<f64>, Point2<f64>, f64)]) -> (f64, Vector2<f64>) {
    let total: f64 = pairs.iter().map(|p| p.2).sum();
    if pairs.is_empty() || total <= 0.0 {
        return (0.0, Vector2::zeros());
    }
    let ca = pairs
        .iter()
        .fold(Vector2::zeros(), |acc, p| acc + p.0.coords * p.2)
        / total;
    let cb = pairs
        .iter()
        .fold(Vector2::zeros(), |acc, p| acc + p.1.coords * p.2)
        / total;
    let (mut dot, mut cross) = (0.0, 0.0);
    for (a, b, w) in pairs {
        let (a, b) = (a.coords - ca, b.coords - cb);
        dot += w * a.dot(&b);
        cross += w * (a.x * b.y - a.y * b.x);
    }
    let psi = if dot == 0.0 && cross == 0.0 {
        0.0
    } else {
        cross.atan2(dot)
    };
    let rot = nalgebra::Rotation2::new(psi);
    (psi, cb - rot * ca)
}

/// Per-frame truth derived from the simulated bodies.
#[derive(Debug, Clone)]
pub struct FrameTruth {
    /// Neutral-axis position of each band (world, m).
    pub bands: Vec<Point3<f64>>,
    /// Whether each band's sample is in contact (within the model's tolerance).
    pub band_contact: Vec<bool>,
    /// Contact stretches along the body (the model's rule: runs within tolerance).
    pub contacts: usize,
    /// Body centroid: mean of the bands' (x, y).
    pub centroid: Point2<f64>,
}

/// The truth of one frame: bands at arc lengths `band_s` (m), contacts within `tol`.
pub fn frame_truth(
    geometry: RobotGeometry,
    frame: &BodyFrame,
    band_s: &[f64],
    tol: f64,
) -> FrameTruth {
    let pose = frame.pose(geometry);
    let samples = BodySamples::of(&pose);
    let heights = samples.lowest_heights(&Vector3::z());
    let floor = heights.iter().copied().fold(f64::INFINITY, f64::min);
    let contacts = predict::contacts_within(&heights, tol);
    let bands: Vec<Point3<f64>> = band_s
        .iter()
        .map(|&s| pose.frame_at_arc_length(s) * Point3::origin())
        .collect();
    let band_contact = band_s
        .iter()
        .map(|&s| {
            let j = ((s / predict::SAMPLE_SPACING_M).round() as usize).min(heights.len() - 1);
            heights[j] - floor <= tol
        })
        .collect();
    let sum = bands
        .iter()
        .fold(Vector2::zeros(), |acc, p| acc + Vector2::new(p.x, p.y));
    FrameTruth {
        centroid: Point2::from(sum / bands.len().max(1) as f64),
        bands,
        band_contact,
        contacts,
    }
}

pub use crate::track::motion::cycle_velocity;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn procrustes_recovers_a_rigid_motion() {
        let psi = 0.3;
        let t = Vector2::new(0.1, -0.2);
        let rot = nalgebra::Rotation2::new(psi);
        let pairs: Vec<_> = [(0.0, 0.0), (1.0, 0.0), (0.3, 0.8), (-0.5, 0.2)]
            .iter()
            .map(|&(x, y)| {
                let a = Point2::new(x, y);
                (a, Point2::from(rot * a.coords + t), 1.0)
            })
            .collect();
        let (p, tt) = procrustes_2d(&pairs);
        assert!((p - psi).abs() < 1e-12 && (tt - t).norm() < 1e-12);
    }

    #[test]
    fn catmull_rom_passes_through_samples_and_repeats() {
        let samples: Vec<Vec<SectionJoints>> = (0..8)
            .map(|k| {
                vec![SectionJoints {
                    l1: (TAU * k as f64 / 8.0).sin(),
                    l2: k as f64,
                }]
            })
            .collect();
        let traj = JointTrajectory::from_samples(samples).expect("8 samples");
        assert!((traj.at(3.0 / 8.0)[0].l1 - (TAU * 3.0 / 8.0).sin()).abs() < 1e-12);
        assert!((traj.at(1.0 + 3.0 / 8.0)[0].l1 - traj.at(3.0 / 8.0)[0].l1).abs() < 1e-12);
        // Between samples, close to the sine (a smooth interpolant).
        assert!((traj.at(0.1)[0].l1 - (TAU * 0.1).sin()).abs() < 0.02);
    }

    #[test]
    fn cycle_velocity_of_constant_motion() {
        let c: Vec<Point2<f64>> = (0..=95)
            .map(|k| Point2::new(0.01 * k as f64, -0.005 * k as f64))
            .collect();
        let (v, std, cycles) = cycle_velocity(&c, 30.0, 1.0).expect("3 cycles");
        assert_eq!(cycles, 3);
        assert!((v.x - 0.3).abs() < 1e-12 && (v.y + 0.15).abs() < 1e-12);
        assert!(std.norm() < 1e-12);
    }
}

#[cfg(test)]
#[allow(clippy::print_stderr)] // the tests report their figures (`--nocapture`)
mod trial_tests {
    //! Issue #3's locomotion criteria, on one second of each gait without slip.
    use super::*;
    use crate::model::gaits::{RollingParams, SidewindingParams};

    struct Measured {
        contact_slip_p90_m: f64,
        best_stretch_slip_p90_m: f64,
        best_stretch_slip_p50_m: f64,
        band_move_median_m: f64,
        lowest_m: f64,
        speed: f64,
    }

    fn measure(gait: Gait, freq_hz: f64) -> Result<Measured> {
        let g = RobotGeometry::srs4();
        let trajectory = JointTrajectory::fit(g, gait, 20)?;
        let options = LocomotionOptions {
            freq_hz,
            fps: 30.0,
            frames: 31,
            substeps: 2,
            slip: 0.0,
            model_steps: 20,
        };
        let frames = simulate(g, &trajectory, &options)?;
        let band_s: Vec<f64> = (0..13).map(|k| k as f64 * 0.0925).collect();
        let truth: Vec<FrameTruth> = frames
            .iter()
            .map(|f| frame_truth(g, f, &band_s, 0.005))
            .collect();
        let mut slips: Vec<f64> = frames.iter().skip(1).map(|f| f.contact_slip_m).collect();
        slips.sort_by(f64::total_cmp);
        let mut best: Vec<f64> = frames
            .iter()
            .skip(1)
            .map(|f| f.best_stretch_slip_m)
            .collect();
        best.sort_by(f64::total_cmp);
        let mut moves = Vec::new();
        for k in 1..truth.len() {
            for b in 0..band_s.len() {
                if truth[k].band_contact[b] && truth[k - 1].band_contact[b] {
                    moves.push((truth[k].bands[b] - truth[k - 1].bands[b]).norm());
                }
            }
        }
        moves.sort_by(f64::total_cmp);
        let lowest = frames
            .iter()
            .map(|f| {
                BodySamples::of(&f.pose(g))
                    .lowest_heights(&Vector3::z())
                    .into_iter()
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(f64::INFINITY, f64::min);
        let centroids: Vec<Point2<f64>> = truth.iter().map(|t| t.centroid).collect();
        let speed = cycle_velocity(&centroids, 30.0, freq_hz).map_or(0.0, |v| v.0.norm());
        Ok(Measured {
            contact_slip_p90_m: slips[slips.len() * 9 / 10],
            best_stretch_slip_p90_m: best[best.len() * 9 / 10],
            best_stretch_slip_p50_m: best[best.len() / 2],
            band_move_median_m: moves.get(moves.len() / 2).copied().unwrap_or(0.0),
            lowest_m: lowest,
            speed,
        })
    }

    #[test]
    fn sidewinding_rests_on_the_floor_and_holds_its_contacts() -> Result<()> {
        let m = measure(Gait::Sidewinding(SidewindingParams::default()), 1.0)?;
        eprintln!(
            "sidewinding: contact slip p90 {:.3} mm, best stretch p90 {:.3} mm p50 {:.3} mm, contact band move median {:.2} mm/frame, lowest {:.2e} m, speed {:.3} m/s",
            m.contact_slip_p90_m * 1e3,
            m.best_stretch_slip_p90_m * 1e3,
            m.best_stretch_slip_p50_m * 1e3,
            m.band_move_median_m * 1e3,
            m.lowest_m,
            m.speed
        );
        assert!(
            m.lowest_m.abs() < 1e-9,
            "the body touches z = 0 and goes no lower: {}",
            m.lowest_m
        );
        // The gait's contact stretches do not move as one rigid body, so not all of them
        // can hold: in most steps the best-held one does (least frictional work) and the
        // others slide. Measured: median 0.27 mm per step, 90th percentile 1.8 mm
        // (README, "Synthetic trials").
        assert!(
            m.best_stretch_slip_p50_m < 1e-3,
            "best-held stretch slips {} m",
            m.best_stretch_slip_p50_m
        );
        assert!(m.speed > 0.05, "the gait moves the body: {} m/s", m.speed);
        Ok(())
    }

    #[test]
    fn helical_rolling_rolls_without_slipping() -> Result<()> {
        let m = measure(Gait::HelicalRolling(RollingParams::default()), 0.5)?;
        eprintln!(
            "helical: contact slip p90 {:.3} mm, contact band move median {:.2} mm/frame, lowest {:.2e} m",
            m.contact_slip_p90_m * 1e3,
            m.band_move_median_m * 1e3,
            m.lowest_m
        );
        assert!(m.lowest_m.abs() < 1e-9);
        assert!(
            m.contact_slip_p90_m < 1e-3,
            "contact points slip {} m",
            m.contact_slip_p90_m
        );
        // Rolling: the axis of a band on the floor moves ρ·dα per frame (2πρ per cycle
        // at 0.5 Hz and 30 fps: 2.1 mm), while its skin contact point stays put.
        assert!(
            (m.band_move_median_m - 0.0021).abs() < 0.0005,
            "{}",
            m.band_move_median_m
        );
        Ok(())
    }
}
