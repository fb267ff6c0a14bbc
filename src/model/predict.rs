//! Predicted ground contacts of a body shape (`MATH.md` §7).
//!
//! The body (gaps included) is sampled every 1 mm of arc length: a centre `c`, a unit
//! tangent `t` and the skin disc of radius ρ normal to `t`. For a unit "up" `n`, a
//! disc's lowest skin point is at height `h = c·n − ρ√(1 − (t·n)²)`. The floor is put at
//! `min h`; samples with `h − min h ≤ tol` touch it, and the contact count is the number
//! of maximal runs of touching samples along the body.
//!
//! How "up" is chosen ([`RestRule`]):
//! - **A**: the body placed by its planned base frame, `n = e_z` (sidewinding only).
//! - **B**: the stable facet of the skin's convex hull (the centre of mass projects
//!   inside it) whose inward normal is closest to `e_z` (needs a planned base frame).
//! - **C** (default): the hull facet nearest the centre of mass: the resting pose of
//!   lowest potential energy. The nearest facet plane of a convex body is always a
//!   stable one.
//! - **D**: C's plane, counting clusters (gaps > 2 cm along s) of distinct hull
//!   vertices that lie on it, instead of runs within a tolerance.
//!
//! The hull is Qhull's (the `qhull` crate), over 36 skin points per disc; the centre of
//! mass is the mean of the disc centres (uniform mass per length).

use nalgebra::{Point3, Vector2, Vector3};

use super::kinematics::RobotPose;
use crate::error::{Error, Result};

/// Arc-length spacing of the body samples (m).
pub const SAMPLE_SPACING_M: f64 = 0.001;
/// Skin points per disc in the convex hull.
pub const DISC_POINTS: usize = 36;
/// Rule D: hull vertices further apart than this along s are separate contacts (m).
pub const CLUSTER_GAP_M: f64 = 0.02;
/// Default contact tolerance (m).
pub const DEFAULT_TOLERANCE_M: f64 = 0.005;
/// Tolerances reported beside the chosen one (m).
pub const REPORTED_TOLERANCES_M: [f64; 4] = [0.001, 0.002, 0.005, 0.010];
/// Rule D: a skin point this close to C's plane lies on it (m): far below the 2.5 µm
/// that a neighbouring 1 mm sample of a gently curved body sits above it, far above
/// rounding.
const ON_PLANE_M: f64 = 1e-9;

/// How the body's resting "up" direction is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
pub enum RestRule {
    /// The planned base frame, up = e_z.
    A,
    /// The stable hull facet whose inward normal is closest to e_z.
    B,
    /// The hull facet nearest the centre of mass (lowest potential energy).
    C,
    /// C's plane; clusters of hull vertices on it.
    D,
}

impl RestRule {
    /// Whether the rule needs the body placed in the world by a planned base frame.
    pub fn needs_base_frame(self) -> bool {
        matches!(self, RestRule::A | RestRule::B)
    }

    /// One-line description for reports.
    pub fn describe(self) -> &'static str {
        match self {
            RestRule::A => "A: planned base frame, up = +Z",
            RestRule::B => "B: stable hull facet with inward normal closest to +Z",
            RestRule::C => "C: hull facet nearest the centre of mass (global rest)",
            RestRule::D => "D: hull vertices on C's plane, clustered with gaps > 2 cm",
        }
    }
}

/// The body sampled along its arc length.
#[derive(Debug, Clone)]
pub struct BodySamples {
    /// Arc length of each sample from the base (m).
    pub s: Vec<f64>,
    /// Neutral-axis point of each sample.
    pub centres: Vec<Point3<f64>>,
    /// Unit tangent of each sample (the frame's local z).
    pub tangents: Vec<Vector3<f64>>,
    /// The frame's local x and y at each sample: σ = 0 and σ = π/2 on the skin.
    pub skin_axes: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Skin radius ρ (m).
    pub radius: f64,
}

impl BodySamples {
    /// Samples `pose` every [`SAMPLE_SPACING_M`], both ends included.
    pub fn of(pose: &RobotPose) -> BodySamples {
        BodySamples::with_spacing(pose, SAMPLE_SPACING_M)
    }

    /// Samples `pose` about every `spacing` metres of arc length, both ends included.
    pub fn with_spacing(pose: &RobotPose, spacing: f64) -> BodySamples {
        let length = pose.geometry().total_length();
        let count = (length / spacing).round().max(1.0) as usize + 1;
        let step = length / (count - 1) as f64;
        let mut samples = BodySamples {
            s: Vec::with_capacity(count),
            centres: Vec::with_capacity(count),
            tangents: Vec::with_capacity(count),
            skin_axes: Vec::with_capacity(count),
            radius: pose.geometry().radius,
        };
        for k in 0..count {
            let s = (k as f64 * step).min(length);
            let frame = pose.frame_at_arc_length(s);
            samples.s.push(s);
            samples.centres.push(frame * Point3::origin());
            samples.tangents.push(frame.rotation * Vector3::z());
            samples
                .skin_axes
                .push((frame.rotation * Vector3::x(), frame.rotation * Vector3::y()));
        }
        samples
    }

    /// Centre of mass (uniform mass per length).
    pub fn centre_of_mass(&self) -> Point3<f64> {
        let sum = self
            .centres
            .iter()
            .fold(Vector3::zeros(), |acc, c| acc + c.coords);
        Point3::from(sum / self.centres.len() as f64)
    }

    /// Unit direction, from the neutral axis, of sample `j`'s lowest skin point along
    /// `up`, and its skin angle σ in the sample's frame.
    pub fn lowest_direction(&self, j: usize, up: &Vector3<f64>) -> (Vector3<f64>, f64) {
        let t = self.tangents[j];
        let across = up - t * t.dot(up);
        let (e1, e2) = self.skin_axes[j];
        let d = if across.norm() < 1e-12 {
            -e1
        } else {
            -across.normalize()
        };
        (d, d.dot(&e2).atan2(d.dot(&e1)))
    }

    /// Height of each disc's lowest skin point along `up`.
    pub fn lowest_heights(&self, up: &Vector3<f64>) -> Vec<f64> {
        self.centres
            .iter()
            .zip(&self.tangents)
            .map(|(c, t)| {
                let along = t.dot(up).clamp(-1.0, 1.0);
                c.coords.dot(up) - self.radius * (1.0 - along * along).sqrt()
            })
            .collect()
    }

    /// The skin points of every disc, `DISC_POINTS` per disc in order of s.
    pub fn skin_cloud(&self) -> Vec<[f64; 3]> {
        let mut cloud = Vec::with_capacity(self.centres.len() * DISC_POINTS);
        // The paper's skin points T(ξ)·Rz(σ)·[ρ, 0, 0]ᵀ, σ = 2πj/36.
        for (c, (e1, e2)) in self.centres.iter().zip(&self.skin_axes) {
            for j in 0..DISC_POINTS {
                let sigma = std::f64::consts::TAU * j as f64 / DISC_POINTS as f64;
                let p = c + self.radius * (sigma.cos() * e1 + sigma.sin() * e2);
                cloud.push([p.x, p.y, p.z]);
            }
        }
        cloud
    }
}

/// Number of maximal runs of `true` in `flags`.
pub fn count_runs(flags: impl IntoIterator<Item = bool>) -> usize {
    let mut runs = 0;
    let mut previous = false;
    for flag in flags {
        if flag && !previous {
            runs += 1;
        }
        previous = flag;
    }
    runs
}

/// Contact runs of `heights` within `tol` of their minimum.
pub fn contacts_within(heights: &[f64], tol: f64) -> usize {
    let floor = heights.iter().copied().fold(f64::INFINITY, f64::min);
    count_runs(heights.iter().map(|h| h - floor <= tol))
}

/// The predicted contacts of one body shape.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactPrediction {
    /// Contact count by the chosen rule and tolerance.
    pub count: usize,
    /// The resting "up" direction used.
    pub up: Vector3<f64>,
    /// Counts at each of [`REPORTED_TOLERANCES_M`] (rule D: the same D count).
    pub by_tolerance: Vec<(f64, usize)>,
}

/// A supporting plane of the body's convex hull (a facet), seen from the body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestFacet {
    /// Inward unit normal: "up" when the body rests on this facet.
    pub inward: Vector3<f64>,
    /// Height of the centre of mass above the facet's plane.
    pub com_height: f64,
    /// Whether the centre of mass projects inside the facet (the body can rest on it).
    pub stable: bool,
}

impl RestFacet {
    /// Offset of the facet's plane along `inward`: points on it have `inward·p = offset`.
    pub fn plane_offset(&self, com: &Point3<f64>) -> f64 {
        self.inward.dot(&com.coords) - self.com_height
    }
}

/// The facets of the convex hull of the body's skin (36 points per disc).
pub fn hull_facets(samples: &BodySamples) -> Result<Vec<RestFacet>> {
    let com = samples.centre_of_mass();
    let cloud = samples.skin_cloud();
    let qh = qhull::Qh::builder()
        .compute(true)
        .build_from_iter(cloud.iter().map(|p| p.iter().copied()))
        .map_err(|e| Error::Model(format!("convex hull of the body failed: {e:?}")))?;
    let mut facets = Vec::new();
    for facet in qh.facets() {
        let Some(normal) = facet.normal() else {
            continue;
        };
        let outward = Vector3::new(normal[0], normal[1], normal[2]);
        // Qhull's plane: outward·x + offset = 0, negative inside.
        let com_height = -(outward.dot(&com.coords) + facet.offset());
        let vertices: Vec<Point3<f64>> = facet
            .vertices()
            .map(|set| {
                set.iter()
                    .filter_map(|v| v.point().map(|p| Point3::new(p[0], p[1], p[2])))
                    .collect()
            })
            .unwrap_or_default();
        let foot = com + outward * com_height;
        facets.push(RestFacet {
            inward: -outward,
            com_height,
            stable: point_in_convex_facet(&foot, &vertices, &outward),
        });
    }
    Ok(facets)
}

/// The facet nearest the centre of mass (rule C): the resting pose of lowest energy.
pub fn lowest_energy_facet(facets: &[RestFacet]) -> Option<&RestFacet> {
    facets
        .iter()
        .min_by(|a, b| a.com_height.total_cmp(&b.com_height))
}

/// Predicts the contacts of `pose` by `rule` within `tol` (m). Rules A and B read the
/// pose's world placement, so `pose` must carry the planned base frame.
pub fn predict_contacts(pose: &RobotPose, rule: RestRule, tol: f64) -> Result<ContactPrediction> {
    let samples = BodySamples::of(pose);
    let counts_for = |up: &Vector3<f64>| {
        let heights = samples.lowest_heights(up);
        let by_tolerance = REPORTED_TOLERANCES_M
            .iter()
            .map(|&t| (t, contacts_within(&heights, t)))
            .collect();
        (contacts_within(&heights, tol), by_tolerance)
    };
    if rule == RestRule::A {
        let up = Vector3::z();
        let (count, by_tolerance) = counts_for(&up);
        return Ok(ContactPrediction {
            count,
            up,
            by_tolerance,
        });
    }
    let facets = hull_facets(&samples)?;
    let chosen = match rule {
        RestRule::B => facets
            .iter()
            .filter(|f| f.stable)
            .max_by(|a, b| a.inward.z.total_cmp(&b.inward.z)),
        _ => facets
            .iter()
            .min_by(|a, b| a.com_height.total_cmp(&b.com_height)),
    }
    .ok_or_else(|| Error::Model("the body's convex hull has no stable facet".into()))?;
    let up = chosen.inward;
    let (count, by_tolerance) = counts_for(&up);
    if rule != RestRule::D {
        return Ok(ContactPrediction {
            count,
            up,
            by_tolerance,
        });
    }

    // Rule D: distinct skin points on the chosen plane (hull vertices, and the points
    // Qhull merges away along straight, coplanar stretches), clustered along s.
    let plane_offset = chosen.plane_offset(&samples.centre_of_mass());
    let mut on_plane: Vec<f64> = samples
        .skin_cloud()
        .iter()
        .enumerate()
        .filter_map(|(index, p)| {
            let height = up.dot(&Vector3::new(p[0], p[1], p[2])) - plane_offset;
            (height.abs() < ON_PLANE_M).then(|| samples.s[index / DISC_POINTS])
        })
        .collect();
    on_plane.sort_by(f64::total_cmp);
    let clusters = if on_plane.is_empty() {
        0
    } else {
        1 + on_plane
            .windows(2)
            .filter(|w| w[1] - w[0] > CLUSTER_GAP_M)
            .count()
    };
    let by_tolerance = REPORTED_TOLERANCES_M
        .iter()
        .map(|&t| (t, clusters))
        .collect();
    Ok(ContactPrediction {
        count: clusters,
        up,
        by_tolerance,
    })
}

/// Whether `point` (on the facet's plane) lies inside the convex polygon of `vertices`.
fn point_in_convex_facet(
    point: &Point3<f64>,
    vertices: &[Point3<f64>],
    normal: &Vector3<f64>,
) -> bool {
    if vertices.len() < 3 {
        return false;
    }
    let helper = if normal.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = normal.cross(&helper).normalize();
    let e2 = normal.cross(&e1);
    let flat = |p: &Point3<f64>| Vector2::new(p.coords.dot(&e1), p.coords.dot(&e2));
    let centre = vertices.iter().map(flat).sum::<Vector2<f64>>() / vertices.len() as f64;
    let mut ring: Vec<Vector2<f64>> = vertices.iter().map(flat).collect();
    ring.sort_by(|a, b| {
        let ta = (a.y - centre.y).atan2(a.x - centre.x);
        let tb = (b.y - centre.y).atan2(b.x - centre.x);
        ta.total_cmp(&tb)
    });
    let q = flat(point);
    (0..ring.len()).all(|i| {
        let a = ring[i];
        let b = ring[(i + 1) % ring.len()];
        let edge = b - a;
        let to = q - a;
        edge.x * to.y - edge.y * to.x >= -1e-12
    })
}

/// Most frequent count in a histogram; ties go to the smaller count.
pub fn mode(counts: &[usize]) -> Option<usize> {
    let hist = histogram(counts);
    hist.iter()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
        .map(|(&k, _)| k)
}

/// The runner-up to [`mode`]: the next most frequent count and by how many fewer
/// than the mode's they are, as a share of all `counts`; `None` with fewer than two
/// distinct counts.
pub fn runner_up(counts: &[usize]) -> Option<(usize, f64)> {
    let top = mode(counts)?;
    let hist = histogram(counts);
    let (&second, &n) = hist
        .iter()
        .filter(|(&k, _)| k != top)
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))?;
    Some((second, (hist[&top] - n) as f64 / counts.len() as f64))
}

/// Histogram of counts, keyed by count.
pub fn histogram(counts: &[usize]) -> std::collections::BTreeMap<usize, usize> {
    let mut hist = std::collections::BTreeMap::new();
    for &c in counts {
        *hist.entry(c).or_insert(0) += 1;
    }
    hist
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::kinematics::{RobotGeometry, SectionJoints};

    #[test]
    fn the_runner_up_and_its_margin() {
        // 86 of one, 88 of two, 6 of three: two leads one by 2 of 180 frames.
        let counts: Vec<usize> = [(1, 86), (2, 88), (3, 6)]
            .iter()
            .flat_map(|&(c, n)| std::iter::repeat_n(c, n))
            .collect();
        assert_eq!(mode(&counts), Some(2));
        let (second, margin) = runner_up(&counts).expect("a runner-up");
        assert_eq!(second, 1);
        assert!((margin - 2.0 / 180.0).abs() < 1e-12, "{margin}");
        // A tie goes to the smaller count, as the mode does; its margin is zero.
        assert_eq!(runner_up(&[1, 2, 2, 1]), Some((2, 0.0)));
        assert_eq!(mode(&[1, 2, 2, 1]), Some(1));
        assert_eq!(runner_up(&[2, 2, 2]), None);
        assert_eq!(runner_up(&[]), None);
    }

    #[test]
    fn runs_are_counted() {
        assert_eq!(count_runs([false, true, true, false, true]), 2);
        assert_eq!(count_runs([true, true, true]), 1);
        assert_eq!(count_runs([false; 4]), 0);
        assert_eq!(
            contacts_within(&[0.0, 0.001, 0.02, 0.004, 0.03, 0.0], 0.005),
            3
        );
    }

    #[test]
    fn straight_body_touches_along_its_whole_length() -> Result<()> {
        let g = RobotGeometry::srs4();
        let pose = RobotPose::in_base_frame(g, &[SectionJoints::default(); 4]);
        let c = predict_contacts(&pose, RestRule::C, DEFAULT_TOLERANCE_M)?;
        assert_eq!(c.count, 1);
        // Up is perpendicular to the body.
        assert!(c.up.z.abs() < 1e-9);
        Ok(())
    }

    /// A planar arch: section 1 straight, then bends of 1, 2 and 1 rad that bring the
    /// tip back level and parallel with the base.
    fn arch() -> RobotPose {
        let g = RobotGeometry::srs4();
        let r = g.actuator_radius;
        let up = std::f64::consts::PI;
        let q = [
            SectionJoints::default(),
            SectionJoints::from_bend(1.0, up, r),
            SectionJoints::from_bend(2.0, 0.0, r),
            SectionJoints::from_bend(1.0, up, r),
        ];
        // Body along +X, local x pointing down, so bending towards -x arches upwards.
        let base = crate::model::kinematics::base_frame([
            0.0,
            0.0,
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            0.0,
        ]);
        RobotPose::new(g, &q, base)
    }

    #[test]
    fn an_arch_standing_up_touches_at_both_ends() -> Result<()> {
        let c = predict_contacts(&arch(), RestRule::A, DEFAULT_TOLERANCE_M)?;
        assert_eq!(c.count, 2);
        Ok(())
    }

    #[test]
    fn a_planar_arch_falls_on_its_side() -> Result<()> {
        // Lying on its side puts the CoM at ρ above the floor, far below standing up.
        let c = predict_contacts(&arch(), RestRule::C, DEFAULT_TOLERANCE_M)?;
        assert_eq!(c.count, 1, "up = {:?}", c.up);
        assert!(
            c.up.y.abs() > 1.0 - 1e-9,
            "the arch's plane is XZ, so up is ±Y: {:?}",
            c.up
        );
        Ok(())
    }

    #[test]
    fn mode_breaks_ties_low() {
        assert_eq!(mode(&[2, 3, 3, 2]), Some(2));
        assert_eq!(mode(&[3, 3, 2]), Some(3));
        assert_eq!(mode(&[]), None);
    }
}
