//! Gait targets: the shapes the body should take over one period.
//!
//! - **Sidewinding** (paper §III-B, `MATH.md` §4): the world curve
//!   `c(x) = (x, A_y sin 2πf_y x, A_z sin(2πf_z x + β))`; at phase `t/T` the base sits
//!   at `x_b = (t/T)/f_y` (one wavelength per period), the base frame {O_b} has its z
//!   axis along the curve's tangent and its y axis horizontal, and the 61 targets are
//!   the curve points at the fit points' arc lengths, expressed in {O_b}.
//! - **Helical rolling** (paper §III-C, `MATH.md` §5): every section bent by φ0 in the
//!   direction `θ_i = 2πt/T + (i-1)ϑ`; ϑ = π/3 is helical, ϑ = 0 planar rolling. The
//!   targets are the points of that robot, so the IK has an exact answer.

use std::f64::consts::{FRAC_PI_3, FRAC_PI_4, PI, TAU};

use nalgebra::{IsometryMatrix3, Matrix3, Point3, Rotation3, Translation3, Vector3};

use super::kinematics::{RobotGeometry, RobotPose, SectionJoints};
use crate::error::{Error, Result};

/// Fit points per section: ξ_k = k/15, 61 points on the 4-section robot.
pub const POINTS_PER_SECTION: usize = 15;

/// The paper's sidewinding curve parameters (SI: metres and cycles per metre).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SidewindingParams {
    /// Lateral amplitude A_y (m).
    pub ay: f64,
    /// Vertical amplitude A_z (m).
    pub az: f64,
    /// Lateral spatial frequency f_y (1/m).
    pub fy: f64,
    /// Vertical spatial frequency f_z (1/m).
    pub fz: f64,
    /// Phase shift β between the two (rad).
    pub beta: f64,
}

impl Default for SidewindingParams {
    /// The paper's values: A_y = 0.2 m, A_z = 0.05 m, f_y = f_z = 2, β = π/3.
    fn default() -> Self {
        SidewindingParams {
            ay: 0.2,
            az: 0.05,
            fy: 2.0,
            fz: 2.0,
            beta: FRAC_PI_3,
        }
    }
}

/// Helical (or planar) rolling parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RollingParams {
    /// Bending angle φ0 of every section (rad). Assumed π/4 (authors' script).
    pub phi0: f64,
    /// Phase shift ϑ between adjacent sections (rad): π/3 helical, 0 planar.
    pub phase_shift: f64,
}

impl Default for RollingParams {
    fn default() -> Self {
        RollingParams {
            phi0: FRAC_PI_4,
            phase_shift: FRAC_PI_3,
        }
    }
}

/// A gait the model knows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gait {
    /// Sidewinding along the paper's curve.
    Sidewinding(SidewindingParams),
    /// Rolling with a phase shift between sections.
    HelicalRolling(RollingParams),
}

/// The target of one instant of a gait.
#[derive(Debug, Clone)]
pub struct GaitInstant {
    /// t/T in [0, 1).
    pub phase: f64,
    /// The planned base frame {O_b} in the world, where the gait defines one
    /// (sidewinding); rolling is defined relative to the body only.
    pub base: Option<IsometryMatrix3<f64>>,
    /// The target points f_k, in {O_b}, one per fit point.
    pub targets: Vec<Point3<f64>>,
    /// The exact joints, where the gait is defined in joint space (rolling).
    pub exact: Option<Vec<SectionJoints>>,
}

/// ξ of the fit points: k/15, k = 0 … 15n.
pub fn fit_points(geometry: &RobotGeometry) -> Vec<f64> {
    let count = POINTS_PER_SECTION * geometry.sections;
    (0..=count)
        .map(|k| k as f64 / POINTS_PER_SECTION as f64)
        .collect()
}

impl Gait {
    /// The gait's name on the command line and in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Gait::Sidewinding(_) => "sidewinding",
            Gait::HelicalRolling(_) => "helical-rolling",
        }
    }

    /// Checks the parameters; the error names the flag to fix.
    pub fn validate(&self) -> Result<()> {
        let bad = |flag: &str, message: &str| {
            Err(Error::InvalidArgument {
                flag: flag.into(),
                message: message.into(),
            })
        };
        match *self {
            Gait::Sidewinding(p) => {
                for (flag, v) in [("--ay", p.ay), ("--az", p.az), ("--fz", p.fz)] {
                    if !(v.is_finite() && v >= 0.0) {
                        return bad(flag, "must be a finite number, zero or more");
                    }
                }
                if !(p.fy.is_finite() && p.fy > 0.0) {
                    return bad("--fy", "must be a positive number (cycles per metre)");
                }
                if !p.beta.is_finite() {
                    return bad("--beta", "must be a finite angle in radians");
                }
            }
            Gait::HelicalRolling(p) => {
                if !(p.phi0.is_finite() && p.phi0 > 0.0 && p.phi0 <= PI) {
                    return bad("--phi0-deg", "must be in (0, 180] degrees");
                }
                if !p.phase_shift.is_finite() {
                    return bad("--phase-shift-deg", "must be a finite angle");
                }
            }
        }
        Ok(())
    }

    /// The target at phase t/T.
    pub fn instant(&self, geometry: &RobotGeometry, phase: f64) -> GaitInstant {
        match self {
            Gait::Sidewinding(p) => sidewinding_instant(p, geometry, phase),
            Gait::HelicalRolling(p) => rolling_instant(p, geometry, phase),
        }
    }
}

impl SidewindingParams {
    /// The curve point c(x).
    pub fn curve(&self, x: f64) -> Vector3<f64> {
        Vector3::new(
            x,
            self.ay * (TAU * self.fy * x).sin(),
            self.az * (TAU * self.fz * x + self.beta).sin(),
        )
    }

    /// The tangent c'(x).
    pub fn tangent(&self, x: f64) -> Vector3<f64> {
        Vector3::new(
            1.0,
            self.ay * TAU * self.fy * (TAU * self.fy * x).cos(),
            self.az * TAU * self.fz * (TAU * self.fz * x + self.beta).cos(),
        )
    }

    /// The base frame at curve abscissa x: origin c(x), z along c', y = e_z × z.
    pub fn frame(&self, x: f64) -> IsometryMatrix3<f64> {
        let z = self.tangent(x).normalize();
        let y = Vector3::z().cross(&z).normalize();
        let xa = y.cross(&z);
        let rot = Matrix3::from_columns(&[xa, y, z]);
        IsometryMatrix3::from_parts(
            Translation3::from(self.curve(x)),
            Rotation3::from_matrix_unchecked(rot),
        )
    }

    /// Arc length of the curve from a to b (composite 5-point Gauss–Legendre).
    pub fn arc_length(&self, a: f64, b: f64) -> f64 {
        const NODES: [f64; 5] = [
            0.0,
            -0.538_469_310_105_683_1,
            0.538_469_310_105_683_1,
            -0.906_179_845_938_664,
            0.906_179_845_938_664,
        ];
        const WEIGHTS: [f64; 5] = [
            0.568_888_888_888_888_9,
            0.478_628_670_499_366_5,
            0.478_628_670_499_366_5,
            0.236_926_885_056_189_1,
            0.236_926_885_056_189_1,
        ];
        const PANEL: f64 = 0.002;
        let panels = (((b - a).abs() / PANEL).ceil() as usize).max(1);
        let h = (b - a) / panels as f64;
        let mut sum = 0.0;
        for k in 0..panels {
            let mid = a + (k as f64 + 0.5) * h;
            for (node, weight) in NODES.iter().zip(WEIGHTS) {
                sum += weight * self.tangent(mid + node * h / 2.0).norm();
            }
        }
        sum * h / 2.0
    }

    /// The abscissa reached after walking `distance` along the curve from `from`.
    pub fn walk(&self, from: f64, distance: f64) -> f64 {
        let mut x = from + distance / self.tangent(from).norm();
        for _ in 0..50 {
            let err = self.arc_length(from, x) - distance;
            x -= err / self.tangent(x).norm();
            if err.abs() < 1e-14 {
                break;
            }
        }
        x
    }
}

fn sidewinding_instant(p: &SidewindingParams, geometry: &RobotGeometry, phase: f64) -> GaitInstant {
    let x_base = phase / p.fy;
    let base = p.frame(x_base);
    let origin = p.curve(x_base);
    let mut x = x_base;
    let mut walked = 0.0;
    let targets = fit_points(geometry)
        .into_iter()
        .map(|xi| {
            let s = geometry.arc_length(xi);
            x = p.walk(x, s - walked);
            walked = s;
            Point3::from(base.rotation.inverse() * (p.curve(x) - origin))
        })
        .collect();
    GaitInstant {
        phase,
        base: Some(base),
        targets,
        exact: None,
    }
}

/// The rolling gait's joints at phase t/T: section i bent by φ0 towards 2πt/T + iϑ.
pub fn rolling_joints(
    p: &RollingParams,
    geometry: &RobotGeometry,
    phase: f64,
) -> Vec<SectionJoints> {
    (0..geometry.sections)
        .map(|i| {
            let theta = TAU * phase + i as f64 * p.phase_shift;
            SectionJoints::from_bend(p.phi0, theta, geometry.actuator_radius)
        })
        .collect()
}

fn rolling_instant(p: &RollingParams, geometry: &RobotGeometry, phase: f64) -> GaitInstant {
    let joints = rolling_joints(p, geometry, phase);
    let pose = RobotPose::in_base_frame(*geometry, &joints);
    let targets = fit_points(geometry)
        .into_iter()
        .map(|xi| pose.point_at(xi))
        .collect();
    GaitInstant {
        phase,
        base: None,
        targets,
        exact: Some(joints),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_close(a: &[f64], b: &[f64], tol: f64) {
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < tol, "got {a:?}, expected {b:?}");
        }
    }

    #[test]
    fn sidewinding_base_at_t0_is_the_reference() {
        let p = SidewindingParams::default();
        let base = p.frame(0.0);
        // q_b = [0, 0, 0.043301, 0, 1.455170, 1.192113]: Rz(γ)Ry(β).
        let expected =
            crate::model::kinematics::base_frame([0.0, 0.0, 0.043301, 0.0, 1.455170, 1.192113]);
        assert_close(
            base.translation.vector.as_slice(),
            expected.translation.vector.as_slice(),
            1e-6,
        );
        let diff = (base.rotation.matrix() - expected.rotation.matrix())
            .abs()
            .max();
        assert!(diff < 1e-6, "rotation differs by {diff}");
    }

    #[test]
    fn sidewinding_targets_at_t0_are_the_reference() {
        let g = RobotGeometry::srs4();
        let inst = Gait::Sidewinding(SidewindingParams::default()).instant(&g, 0.0);
        assert_eq!(inst.targets.len(), 61);
        assert_close(inst.targets[0].coords.as_slice(), &[0.0; 3], 1e-12);
        assert_close(
            inst.targets[15].coords.as_slice(),
            &[0.040840, -0.035920, 0.225485],
            1e-6,
        );
        assert_close(
            inst.targets[30].coords.as_slice(),
            &[0.097198, -0.250639, 0.062252],
            1e-6,
        );
        assert_close(
            inst.targets[60].coords.as_slice(),
            &[0.026614, -0.466077, 0.287068],
            1e-6,
        );
    }

    #[test]
    fn arc_length_walk_inverts() {
        let p = SidewindingParams::default();
        let x = p.walk(0.1, 0.37);
        assert!((p.arc_length(0.1, x) - 0.37).abs() < 1e-12);
        // A straight curve: arc length is the abscissa.
        let flat = SidewindingParams {
            ay: 0.0,
            az: 0.0,
            ..p
        };
        assert!((flat.walk(0.0, 0.5) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn rolling_t0_section1_is_the_closed_form() {
        let g = RobotGeometry::srs4();
        let q = rolling_joints(&RollingParams::default(), &g, 0.0);
        assert!((q[0].l1 + 0.010210).abs() < 1e-6 && (q[0].l2 - 0.005105).abs() < 1e-6);
        assert!((q[3].bend(g.actuator_radius).1.abs() - PI).abs() < 1e-9);
    }
}
