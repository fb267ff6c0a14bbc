//! Forward kinematics of the snake: constant-curvature sections driven by three
//! actuators, straight backbone offsets between them, a floating base, and points on
//! the neutral axis and on the skin.
//!
//! Equations: the paper's (1)-(2) in the singularity-free form of `MATH.md` §2-3.
//! A section's shape depends on its actuator length changes `q_i = [l_i1, l_i2]`
//! (`l_i3 = -l_i1 - l_i2`) through the curvature vector
//! `u = -l1/r`, `v = -(l1 + 2 l2)/(√3 r)`, whose norm is the bending angle φ and
//! whose direction is the bending direction θ. The rotation and position along the
//! section are written with the entire functions `C(w) = cos√w`, `S(w) = sin√w/√w`
//! and `V(w) = (1 - cos√w)/w`, evaluated by their Taylor series near `w = 0`, so a
//! straight section is exact and nothing divides by φ.
//!
//! Every length here is in metres; [`crate::config::RobotSpec::geometry`] converts.

use nalgebra::{IsometryMatrix3, Matrix3, Point3, Rotation3, Translation3, Vector3};

/// Actuator angles ψ_j about the local z axis, from local x (authors' code).
pub const ACTUATOR_ANGLES: [f64; 3] = [
    0.0,
    2.0 * std::f64::consts::FRAC_PI_3,
    4.0 * std::f64::consts::FRAC_PI_3,
];

/// Below this value of `w = (ξφ)²` the Taylor series replace the closed forms.
const SERIES_THRESHOLD: f64 = 1e-4;

/// The robot's dimensions, in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotGeometry {
    /// Number of bending sections.
    pub sections: usize,
    /// Backbone length L of one bending section.
    pub section_length: f64,
    /// Straight backbone offset d between adjacent sections.
    pub section_gap: f64,
    /// Skin radius ρ.
    pub radius: f64,
    /// Actuator distance r from the neutral axis.
    pub actuator_radius: f64,
}

impl RobotGeometry {
    /// The paper's robot: 4 × 240 mm sections, 50 mm offsets, ρ = 20 mm, r = 13 mm.
    pub fn srs4() -> RobotGeometry {
        RobotGeometry {
            sections: 4,
            section_length: 0.240,
            section_gap: 0.050,
            radius: 0.020,
            actuator_radius: 0.013,
        }
    }

    /// Backbone length from base to tip: nL + (n-1)d.
    pub fn total_length(&self) -> f64 {
        self.sections as f64 * self.section_length
            + self.sections.saturating_sub(1) as f64 * self.section_gap
    }

    /// Arc length s(ξ) of the point selected by ξ ∈ [0, n] (`MATH.md` §3).
    pub fn arc_length(&self, xi: f64) -> f64 {
        let (i, local) = self.split_xi(xi);
        i as f64 * (self.section_length + self.section_gap) + local * self.section_length
    }

    /// Splits ξ into a 0-based section index and ξ within that section (0, 1];
    /// ξ = 0 is the base of section 0.
    pub fn split_xi(&self, xi: f64) -> (usize, f64) {
        let n = self.sections;
        let xi = xi.clamp(0.0, n as f64);
        if xi <= 0.0 {
            return (0, 0.0);
        }
        let i = (xi.ceil() as usize).clamp(1, n) - 1;
        (i, xi - i as f64)
    }
}

/// Actuator length changes of one section: `[l1, l2]`, with `l3 = -(l1 + l2)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SectionJoints {
    /// Length change of actuator 1 (ψ = 0).
    pub l1: f64,
    /// Length change of actuator 2 (ψ = 2π/3).
    pub l2: f64,
}

impl SectionJoints {
    /// The third actuator's length change, fixed by the constraint l1 + l2 + l3 = 0.
    pub fn l3(&self) -> f64 {
        -(self.l1 + self.l2)
    }

    /// All three length changes.
    pub fn lengths(&self) -> [f64; 3] {
        [self.l1, self.l2, self.l3()]
    }

    /// The curvature vector (u, v) = (φ cos θ, φ sin θ) for actuator radius `r`.
    pub fn curvature(&self, r: f64) -> (f64, f64) {
        let u = -self.l1 / r;
        let v = -(self.l1 + 2.0 * self.l2) / (3f64.sqrt() * r);
        (u, v)
    }

    /// Bending angle φ ∈ [0, ∞) and direction θ ∈ (-π, π].
    pub fn bend(&self, r: f64) -> (f64, f64) {
        let (u, v) = self.curvature(r);
        (u.hypot(v), v.atan2(u))
    }

    /// The joints that give the curvature vector (u, v): `l_j = -r φ cos(θ - ψ_j)`.
    pub fn from_curvature(u: f64, v: f64, r: f64) -> SectionJoints {
        let l1 = -r * u;
        let l2 = r * (u - 3f64.sqrt() * v) / 2.0;
        SectionJoints { l1, l2 }
    }

    /// The joints that bend by φ in direction θ.
    pub fn from_bend(phi: f64, theta: f64, r: f64) -> SectionJoints {
        SectionJoints::from_curvature(phi * theta.cos(), phi * theta.sin(), r)
    }
}

/// Largest difference of any actuator length change between two joint vectors (m).
pub fn max_joint_difference(a: &[SectionJoints], b: &[SectionJoints]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p.l1 - q.l1).abs().max((p.l2 - q.l2).abs()))
        .fold(0.0, f64::max)
}

/// `(S(w), V(w), C(w)) = (sin√w / √w, (1 − cos√w) / w, cos√w)`, from one
/// `sin_cos` of the half angle √w/2 (sin√w = 2·sin·cos, 1 − cos√w = 2·sin²), or
/// their series where w is tiny.
fn scv(w: f64) -> (f64, f64, f64) {
    if w < SERIES_THRESHOLD {
        (series(w, 1), series(w, 2), series(w, 0))
    } else {
        let x = w.sqrt();
        let (sh, ch) = (x / 2.0).sin_cos();
        (2.0 * sh * ch / x, 2.0 * sh * sh / w, 1.0 - 2.0 * sh * sh)
    }
}

/// Σ_k (-w)^k / (2k + offset)!, six terms (exact to rounding for w < 1e-4).
fn series(w: f64, offset: u32) -> f64 {
    let mut sum = 0.0;
    let mut term = 1.0 / factorial(offset);
    for k in 0..6u32 {
        sum += term;
        let a = (2 * k + offset + 1) as f64;
        let b = (2 * k + offset + 2) as f64;
        term *= -w / (a * b);
    }
    sum
}

fn factorial(n: u32) -> f64 {
    (1..=n).map(f64::from).product()
}

/// Pose of the point ξ ∈ [0, 1] along one section, relative to the section's base.
pub fn section_frame(joints: SectionJoints, xi: f64, length: f64, r: f64) -> IsometryMatrix3<f64> {
    let (u, v) = joints.curvature(r);
    let w = xi * xi * (u * u + v * v);
    let (sw, vw, cw) = scv(w);
    let s = xi * sw;
    let c = xi * xi * vw;
    let rot = Matrix3::new(
        1.0 - c * u * u,
        -c * u * v,
        s * u,
        -c * u * v,
        1.0 - c * v * v,
        s * v,
        -s * u,
        -s * v,
        cw,
    );
    let pos = Vector3::new(c * u, c * v, s) * length;
    IsometryMatrix3::from_parts(
        Translation3::from(pos),
        Rotation3::from_matrix_unchecked(rot),
    )
}

/// The floating base `T_b(q_b) = Trans(x, y, z)·Rz(γ)·Ry(β)·Rx(α)`.
pub fn base_frame(qb: [f64; 6]) -> IsometryMatrix3<f64> {
    let [x, y, z, alpha, beta, gamma] = qb;
    let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), gamma)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), beta)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), alpha);
    IsometryMatrix3::from_parts(Translation3::new(x, y, z), rot)
}

/// One configuration of the whole robot: its joints, its base, and the frames at
/// the base of every section, computed once so that any point costs one section.
#[derive(Debug, Clone)]
pub struct RobotPose {
    geometry: RobotGeometry,
    joints: Vec<SectionJoints>,
    /// Frame at the base of each section, in the world (base frame applied).
    section_bases: Vec<IsometryMatrix3<f64>>,
}

impl RobotPose {
    /// The robot with `joints` (one per section) on the base `base`.
    ///
    /// # Panics
    /// If `joints.len()` differs from the number of sections (a programming error:
    /// inputs are checked where they are read).
    pub fn new(
        geometry: RobotGeometry,
        joints: &[SectionJoints],
        base: IsometryMatrix3<f64>,
    ) -> Self {
        assert_eq!(
            joints.len(),
            geometry.sections,
            "one SectionJoints per section"
        );
        let gap = Translation3::new(0.0, 0.0, geometry.section_gap);
        let mut section_bases = Vec::with_capacity(joints.len());
        let mut frame = base;
        for (i, &q) in joints.iter().enumerate() {
            section_bases.push(frame);
            if i + 1 < joints.len() {
                let tip = section_frame(q, 1.0, geometry.section_length, geometry.actuator_radius);
                frame = frame * tip * gap;
            }
        }
        RobotPose {
            geometry,
            joints: joints.to_vec(),
            section_bases,
        }
    }

    /// The robot with its base at the origin of {O_b} (q_b = 0).
    pub fn in_base_frame(geometry: RobotGeometry, joints: &[SectionJoints]) -> Self {
        RobotPose::new(geometry, joints, IsometryMatrix3::identity())
    }

    /// The robot's dimensions.
    pub fn geometry(&self) -> &RobotGeometry {
        &self.geometry
    }

    /// The joints, one entry per section.
    pub fn joints(&self) -> &[SectionJoints] {
        &self.joints
    }

    /// Pose of the neutral axis at ξ ∈ [0, n] (`MATH.md` §3).
    pub fn frame_at(&self, xi: f64) -> IsometryMatrix3<f64> {
        let (i, local) = self.geometry.split_xi(xi);
        let g = &self.geometry;
        self.section_bases[i]
            * section_frame(self.joints[i], local, g.section_length, g.actuator_radius)
    }

    /// Neutral-axis point at ξ ∈ [0, n].
    pub fn point_at(&self, xi: f64) -> Point3<f64> {
        self.frame_at(xi) * Point3::origin()
    }

    /// Skin point at ξ, angle σ about the local z axis, at distance `radius` from the
    /// neutral axis (the paper's `T(ξ)·Rz(σ)·p_x(r)`).
    pub fn skin_point(&self, xi: f64, sigma: f64, radius: f64) -> Point3<f64> {
        self.frame_at(xi) * Point3::new(radius * sigma.cos(), radius * sigma.sin(), 0.0)
    }

    /// Pose of the neutral axis at arc length `s` from the base, gaps included:
    /// inside a gap the backbone runs straight along the previous section's tip axis.
    pub fn frame_at_arc_length(&self, s: f64) -> IsometryMatrix3<f64> {
        let g = &self.geometry;
        let r = g.actuator_radius;
        match Station::at(g, s) {
            Station::Inside { section, xi } => {
                self.section_bases[section]
                    * section_frame(self.joints[section], xi, g.section_length, r)
            }
            Station::Gap { section, past_tip } => {
                let tip = section_frame(self.joints[section], 1.0, g.section_length, r);
                self.section_bases[section] * tip * Translation3::new(0.0, 0.0, past_tip)
            }
        }
    }
}

/// Where an arc length falls on the body: within a section (at ξ ∈ [0, 1] of it), or
/// in the straight gap after one (this far past its tip).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Station {
    Inside { section: usize, xi: f64 },
    Gap { section: usize, past_tip: f64 },
}

impl Station {
    /// The station of arc length `s` (clamped to the body).
    fn at(g: &RobotGeometry, s: f64) -> Station {
        let pitch = g.section_length + g.section_gap;
        let s = s.clamp(0.0, g.total_length());
        let section = ((s / pitch).floor() as usize).min(g.sections - 1);
        let along = s - section as f64 * pitch;
        if along <= g.section_length {
            Station::Inside {
                section,
                xi: along / g.section_length,
            }
        } else {
            Station::Gap {
                section,
                past_tip: along - g.section_length,
            }
        }
    }
}

/// A point of the neutral axis and the axis's unit tangent there (the frame's local
/// z axis).
pub type AxisPoint = (Point3<f64>, Vector3<f64>);

/// A fixed list of arc lengths at which bodies are evaluated again and again (a fit's
/// residuals, once per parameter differenced): the axis points and tangents there,
/// computed with each section's own frames kept from the last call while its joints
/// are the same. A fit differences one parameter at a time, so most calls change one
/// section or only the base. They are those of [`RobotPose::frame_at_arc_length`],
/// to the bit.
#[derive(Debug, Clone)]
pub struct AxisStations {
    geometry: RobotGeometry,
    count: usize,
    /// Per section: its stations inside it `(index, ξ)` and in the gap after it
    /// `(index, distance past its tip)`.
    inside: Vec<Vec<(usize, f64)>>,
    gaps: Vec<Vec<(usize, f64)>>,
    /// Per section: the joints its frames were last computed for, its tip frame, and
    /// the section-relative axis points of its stations inside it (in `inside`'s order).
    kept: Vec<Option<KeptSection>>,
}

/// A section's joints, its tip frame and its stations' section-relative axis points.
type KeptSection = (
    SectionJoints,
    IsometryMatrix3<f64>,
    Vec<(Vector3<f64>, Vector3<f64>)>,
);

impl AxisStations {
    /// Stations at arc lengths `s` (m) along a body of `geometry`.
    pub fn new(geometry: RobotGeometry, s: &[f64]) -> Self {
        let mut inside = vec![Vec::new(); geometry.sections];
        let mut gaps = vec![Vec::new(); geometry.sections];
        for (j, &s) in s.iter().enumerate() {
            match Station::at(&geometry, s) {
                Station::Inside { section, xi } => inside[section].push((j, xi)),
                Station::Gap { section, past_tip } => gaps[section].push((j, past_tip)),
            }
        }
        AxisStations {
            geometry,
            count: s.len(),
            inside,
            gaps,
            kept: vec![None; geometry.sections],
        }
    }

    /// The axis points and tangents, in the order of the arc lengths given to
    /// [`AxisStations::new`], of the body with `joints` on `base`, written into `out`.
    ///
    /// # Panics
    /// If `joints.len()` differs from the number of sections.
    pub fn points(
        &mut self,
        joints: &[SectionJoints],
        base: IsometryMatrix3<f64>,
        out: &mut Vec<AxisPoint>,
    ) {
        let g = self.geometry;
        assert_eq!(joints.len(), g.sections, "one SectionJoints per section");
        let (length, r) = (g.section_length, g.actuator_radius);
        let gap = Translation3::new(0.0, 0.0, g.section_gap);
        // Every entry is written below: only a new or resized `out` needs filling.
        out.resize(self.count, (Point3::origin(), Vector3::zeros()));
        let mut frame = base;
        for (k, &q) in joints.iter().enumerate() {
            let kept = match &mut self.kept[k] {
                Some(kept) if kept.0 == q => kept,
                slot => slot.insert((
                    q,
                    section_frame(q, 1.0, length, r),
                    self.inside[k]
                        .iter()
                        .map(|&(_, xi)| {
                            let f = section_frame(q, xi, length, r);
                            (f.translation.vector, f.rotation.matrix().column(2).into())
                        })
                        .collect(),
                )),
            };
            let rotation = frame.rotation.matrix();
            for (&(j, _), (at, along)) in self.inside[k].iter().zip(&kept.2) {
                out[j] = (
                    Point3::from(rotation * at + frame.translation.vector),
                    rotation * along,
                );
            }
            if !self.gaps[k].is_empty() {
                let tip = frame * kept.1;
                let (rotation, axis) = (tip.rotation.matrix(), tip.rotation.matrix().column(2));
                for &(j, past_tip) in &self.gaps[k] {
                    let at = Vector3::new(0.0, 0.0, past_tip);
                    out[j] = (
                        Point3::from(rotation * at + tip.translation.vector),
                        axis.into(),
                    );
                }
            }
            if k + 1 < g.sections {
                frame = frame * kept.1 * gap;
            }
        }
    }

    /// How the stations' axis points and tangents move with the body's parameters:
    /// first each section's two joints (`l1`, `l2`), then the rigid motions
    /// `base_twists` of the whole body, each `(v, w)` moving a point `p` by
    /// `v + w × p` and a tangent `t` by `w × t`. Written station by station into
    /// `out`: entry `j·K + k` is `(∂p_j/∂θ_k, ∂t_j/∂θ_k)`, `K = 2·sections +
    /// base_twists.len()`. `points` are [`AxisStations::points`] of the same
    /// `joints` and `base`, called just before (its kept frames are used).
    ///
    /// A joint moves its own section's stations by the section's shape (differenced
    /// at [`JOINT_STEP_M`]) and everything beyond its tip rigidly, by the twist of
    /// the tip frame.
    ///
    /// # Panics
    /// If `joints.len()` differs from the number of sections, or `points` is not
    /// one entry per station.
    pub fn derivatives(
        &self,
        joints: &[SectionJoints],
        base: IsometryMatrix3<f64>,
        base_twists: &[(Vector3<f64>, Vector3<f64>)],
        points: &[AxisPoint],
        out: &mut Vec<AxisPoint>,
    ) {
        let g = self.geometry;
        assert_eq!(joints.len(), g.sections, "one SectionJoints per section");
        assert_eq!(points.len(), self.count, "one axis point per station");
        let (length, r) = (g.section_length, g.actuator_radius);
        let gap = Translation3::new(0.0, 0.0, g.section_gap);
        let columns = 2 * g.sections + base_twists.len();
        out.clear();
        out.resize(self.count * columns, (Point3::origin(), Vector3::zeros()));
        let rigid =
            |out: &mut Vec<AxisPoint>, j: usize, k: usize, (v, w): (Vector3<f64>, Vector3<f64>)| {
                let (p, t) = points[j];
                out[j * columns + k] = (Point3::from(v + w.cross(&p.coords)), w.cross(&t));
            };
        for (b, &twist) in base_twists.iter().enumerate() {
            for j in 0..self.count {
                rigid(out, j, 2 * g.sections + b, twist);
            }
        }
        let h = JOINT_STEP_M;
        let mut frame = base;
        for (k, &q) in joints.iter().enumerate() {
            let fresh;
            let (tip, local) = match &self.kept[k] {
                Some(kept) if kept.0 == q => (kept.1, &kept.2),
                _ => {
                    fresh = self.inside[k]
                        .iter()
                        .map(|&(_, xi)| {
                            let f = section_frame(q, xi, length, r);
                            (f.translation.vector, f.rotation.matrix().column(2).into())
                        })
                        .collect::<Vec<_>>();
                    (section_frame(q, 1.0, length, r), &fresh)
                }
            };
            let rotation = *frame.rotation.matrix();
            for l in 0..2 {
                let mut moved = q;
                if l == 0 {
                    moved.l1 += h;
                } else {
                    moved.l2 += h;
                }
                let column = 2 * k + l;
                for (&(j, xi), (at, along)) in self.inside[k].iter().zip(local) {
                    let f = section_frame(moved, xi, length, r);
                    let dp = (f.translation.vector - at) / h;
                    let dt = (f.rotation.matrix().column(2) - along) / h;
                    out[j * columns + column] = (Point3::from(rotation * dp), rotation * dt);
                }
                // The tip's twist, in the world: beyond the tip the body moves rigidly.
                let moved_tip = section_frame(moved, 1.0, length, r);
                let spin = (moved_tip.rotation.matrix() - tip.rotation.matrix()) / h
                    * tip.rotation.matrix().transpose();
                let w_local = Vector3::new(
                    (spin[(2, 1)] - spin[(1, 2)]) / 2.0,
                    (spin[(0, 2)] - spin[(2, 0)]) / 2.0,
                    (spin[(1, 0)] - spin[(0, 1)]) / 2.0,
                );
                let dt_local = (moved_tip.translation.vector - tip.translation.vector) / h;
                let w = rotation * w_local;
                let origin = frame * Point3::from(tip.translation.vector);
                let v = rotation * dt_local - w.cross(&origin.coords);
                for &(j, _) in &self.gaps[k] {
                    rigid(out, j, column, (v, w));
                }
                for later in k + 1..g.sections {
                    for &(j, _) in self.inside[later].iter().chain(&self.gaps[later]) {
                        rigid(out, j, column, (v, w));
                    }
                }
            }
            if k + 1 < g.sections {
                frame = frame * tip * gap;
            }
        }
    }
}

/// The step (m of actuator length) by which [`AxisStations::derivatives`] differences
/// a section's shape.
pub const JOINT_STEP_M: f64 = 1e-7;

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    const TOL: f64 = 1e-6;

    fn joints(values: &[f64]) -> Vec<SectionJoints> {
        values
            .chunks(2)
            .map(|c| SectionJoints { l1: c[0], l2: c[1] })
            .collect()
    }

    fn q_a() -> Vec<SectionJoints> {
        joints(&[0.010, -0.005, -0.008, 0.012, 0.0, 0.015, -0.012, -0.004])
    }

    fn assert_point(p: Point3<f64>, expected: [f64; 3]) {
        for k in 0..3 {
            assert!(
                (p[k] - expected[k]).abs() < TOL,
                "got {p:?}, expected {expected:?}"
            );
        }
    }

    #[test]
    fn straight_robot_is_a_line_of_the_robot_length() {
        let g = RobotGeometry::srs4();
        let pose = RobotPose::in_base_frame(g, &joints(&[0.0; 8]));
        assert_point(pose.point_at(4.0), [0.0, 0.0, 1.11]);
        assert_point(pose.point_at(1.0), [0.0, 0.0, 0.24]);
        assert_point(pose.point_at(1.5), [0.0, 0.0, 0.29 + 0.12]);
        assert_point(
            pose.frame_at_arc_length(0.265) * Point3::origin(),
            [0.0, 0.0, 0.265],
        );
    }

    #[test]
    fn single_bend_matches_the_closed_form_arc() {
        // A section bent by φ in direction θ is an arc of radius L/φ.
        let g = RobotGeometry::srs4();
        for &(phi, theta) in &[
            (FRAC_PI_2, 0.0),
            (1.0, 0.7),
            (PI, -2.0),
            (1e-5, 1.0),
            (2e-3, 3.0),
        ] {
            let q = SectionJoints::from_bend(phi, theta, g.actuator_radius);
            let (phi2, theta2) = q.bend(g.actuator_radius);
            assert!((phi2 - phi).abs() < 1e-12 && (theta2 - theta).abs() < 1e-9);
            let tip = section_frame(q, 1.0, g.section_length, g.actuator_radius);
            let rad = g.section_length / phi;
            let expected = [
                rad * (1.0 - phi.cos()) * theta.cos(),
                rad * (1.0 - phi.cos()) * theta.sin(),
                rad * phi.sin(),
            ];
            assert_point(tip * Point3::origin(), expected);
            // The tip's axis is turned by φ from the base's.
            let axis = tip.rotation * Vector3::z();
            assert!((axis.z - phi.cos()).abs() < 1e-12);
        }
    }

    #[test]
    fn section_rotation_is_orthonormal_at_and_near_zero() {
        for &phi in &[0.0, 1e-9, 9e-3, 1.1e-2, 1.0, PI] {
            let q = SectionJoints::from_bend(phi, 0.4, 0.013);
            let t = section_frame(q, 0.7, 0.24, 0.013);
            let m = t.rotation.matrix();
            let err = (m.transpose() * m - Matrix3::identity()).abs().max();
            assert!(err < 1e-12, "φ = {phi}: |RᵀR - I| = {err}");
        }
    }

    #[test]
    fn reference_q90() {
        let g = RobotGeometry::srs4();
        // MATH.md prints q90 rounded to 1e-6 m; its points are those of φ1 = π/2 exactly.
        let mut q = joints(&[0.0; 8]);
        q[0] = SectionJoints::from_bend(FRAC_PI_2, 0.0, g.actuator_radius);
        assert!((q[0].l1 + 0.020420).abs() < 1e-6 && (q[0].l2 - 0.010210).abs() < 1e-6);
        let pose = RobotPose::in_base_frame(g, &q);
        assert_point(pose.point_at(1.0), [0.152789, 0.0, 0.152789]);
        assert_point(pose.point_at(4.0), [1.022789, 0.0, 0.152789]);
    }

    #[test]
    fn reference_qa() {
        let g = RobotGeometry::srs4();
        let q = q_a();
        let expected = [
            (0.769231, PI),
            (0.940016, -0.857072),
            (1.332347, -FRAC_PI_2),
            (1.281025, 0.766163),
        ];
        for (qi, (phi, theta)) in q.iter().zip(expected) {
            let (p, t) = qi.bend(g.actuator_radius);
            // θ = π and θ = -π are the same direction.
            let dt = (t - theta).rem_euclid(std::f64::consts::TAU);
            assert!(
                (p - phi).abs() < 1e-6 && dt.min(std::f64::consts::TAU - dt) < 1e-6,
                "{p} {t}"
            );
        }
        let pose = RobotPose::in_base_frame(g, &q);
        assert_point(pose.point_at(1.0), [-0.087845, 0.0, 0.217022]);
        assert_point(pose.point_at(2.5), [-0.210950, -0.207138, 0.554117]);
        assert_point(pose.point_at(4.0), [-0.041033, -0.544427, 0.563416]);
        let axis = pose.frame_at(4.0).rotation * Vector3::z();
        assert_point(Point3::from(axis), [0.674788, -0.387580, 0.628047]);
        assert_point(
            pose.skin_point(2.5, FRAC_PI_2, 0.020),
            [-0.215710, -0.202646, 0.573016],
        );

        let based = RobotPose::new(g, &q, base_frame([0.1, -0.2, 0.05, 0.3, -0.2, 0.5]));
        assert_point(based.point_at(4.0), [0.328095, -0.857781, 0.411688]);

        let wide = RobotGeometry {
            actuator_radius: 0.020,
            ..g
        };
        assert_point(
            RobotPose::in_base_frame(wide, &q).point_at(4.0),
            [-0.080004, -0.485722, 0.826144],
        );
    }

    #[test]
    fn arc_length_and_frames_agree() {
        let g = RobotGeometry::srs4();
        let pose = RobotPose::in_base_frame(g, &q_a());
        for &xi in &[0.0, 0.3, 1.0, 1.2, 2.5, 3.999, 4.0] {
            let a = pose.frame_at(xi) * Point3::origin();
            let b = pose.frame_at_arc_length(g.arc_length(xi)) * Point3::origin();
            assert!((a - b).norm() < 1e-12, "ξ = {xi}");
        }
        assert!((g.arc_length(4.0) - 1.11).abs() < 1e-12);
        assert!((g.arc_length(1.0) - 0.24).abs() < 1e-12);
    }

    #[test]
    fn axis_stations_are_the_poses_points_and_tangents_to_the_bit() {
        let g = RobotGeometry::srs4();
        let s: Vec<f64> = (0..=60)
            .map(|k| g.total_length() * k as f64 / 60.0)
            .chain([-0.1, 0.24, 0.29, 0.2650001, 5.0])
            .collect();
        let mut stations = AxisStations::new(g, &s);
        let mut out = Vec::new();
        let base = base_frame([0.1, -0.2, 0.02, 0.1, -0.05, 1.2]);
        let mut joints = q_a();
        // The same body twice, then one section changed, then the base moved: each
        // call agrees with a pose built from nothing.
        for change in 0..4 {
            match change {
                2 => joints[2].l1 += 1e-7,
                3 => joints[0].l2 -= 0.003,
                _ => {}
            }
            let base = if change == 3 {
                base_frame([0.3, 0.0, 0.02, 0.0, 0.0, -0.4])
            } else {
                base
            };
            stations.points(&joints, base, &mut out);
            let pose = RobotPose::new(g, &joints, base);
            for (&(at, along), &s) in out.iter().zip(&s) {
                let f = pose.frame_at_arc_length(s);
                let expected = (f * Point3::origin(), f.rotation * Vector3::z());
                assert_eq!((at, along), expected, "s = {s}, call {change}");
            }
        }
    }

    #[test]
    fn bent_body_keeps_its_length() {
        // Sum of chord lengths over a fine sampling converges to the backbone length.
        let g = RobotGeometry::srs4();
        let pose = RobotPose::in_base_frame(g, &q_a());
        let n = 20_000;
        let mut length = 0.0;
        let mut prev = pose.frame_at_arc_length(0.0) * Point3::origin();
        for k in 1..=n {
            let p =
                pose.frame_at_arc_length(g.total_length() * k as f64 / n as f64) * Point3::origin();
            length += (p - prev).norm();
            prev = p;
        }
        assert!((length - 1.11).abs() < 1e-7, "length {length}");
    }
}
