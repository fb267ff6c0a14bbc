//! Inverse kinematics by optimisation (paper eq. (3), `MATH.md` §6).
//!
//! At each instant the joints minimise
//! `F(q) = Σ_k ‖p(q, ξ_k) − f_k‖ + Σ_ij l_ij²` (SI units, norms not squared) over the
//! 61 fit points, subject to φ_i ≤ π in every section (which also bounds
//! |l_i1|, |l_i2| ≤ πr).
//!
//! Method: iteratively reweighted least squares, each step solved by
//! Levenberg–Marquardt (the `levenberg-marquardt` crate, a port of MINPACK's `lmder`).
//! A norm is majorised by `‖e‖ ≤ ‖e‖²/(2w⁻¹) + w⁻¹/2` with `w = 1/√(‖e₀‖² + ε)` at the
//! current point e₀ (ε = 1e-12 m², the smoothing the reference implementation uses),
//! so minimising `Σ w_k‖e_k‖²/2 + Σ l²` (smooth least squares, which LM solves well)
//! never raises F; repeating until F stops falling converges to F's minimum. Plain LM
//! on `√‖e_k‖` residuals does not: its Gauss–Newton model of a norm overshoots. The bound is built into the parameters: section i is
//! described by a free vector `a_i ∈ ℝ²` mapped to its curvature vector
//! `(u, v) = a_i · π tanh(|a_i|/π)/|a_i|`, whose norm φ is below π for every `a_i`.
//! The Jacobian is central differences of the (smooth) forward kinematics.
//!
//! Starts (the best unsmoothed F wins, earlier starts on ties): the previous instant
//! (warm start, for smooth trajectories), the negated joints half a period earlier
//! (sidewinding's symmetry q(t + T/2) = −q(t)), the straight robot, and seeded random
//! bends. A second sweep restarts every instant from its neighbour, wrapping round the
//! period, so that the trajectory closes on itself.

use std::f64::consts::PI;

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn, Point3};
use rand::{Rng, SeedableRng};

use super::kinematics::{RobotGeometry, RobotPose, SectionJoints};

/// Smoothing of each point-error norm, √(e² + ε), in m².
pub const NORM_SMOOTHING_M2: f64 = 1e-12;
/// Central-difference step in the free parameters (radians of bend).
const FD_STEP: f64 = 1e-6;
/// Outer (reweighting) iterations at most, per start.
const MAX_OUTER_ITERATIONS: usize = 200;
/// Relative fall of F below which the outer iterations stop.
const OUTER_TOLERANCE: f64 = 1e-13;
/// Largest bend a start may be mapped from: just under π, where the map is singular.
const MAX_START_PHI: f64 = PI * (1.0 - 1e-9);

/// Settings of the IK solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Random starts per instant, on top of the warm, symmetric and straight ones.
    pub random_starts: usize,
    /// Random starts at the first instant, which has no warm start.
    pub first_random_starts: usize,
    /// Seed of the random starts: the same seed gives the same trajectory.
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            random_starts: 2,
            first_random_starts: 8,
            seed: 1,
        }
    }
}

/// The IK result at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// The joints, one per section (metres).
    pub joints: Vec<SectionJoints>,
    /// F without smoothing (SI).
    pub cost: f64,
}

/// The paper's cost F(q) for `joints` against `targets` at fit points `xi`.
pub fn cost(
    geometry: &RobotGeometry,
    xi: &[f64],
    targets: &[Point3<f64>],
    joints: &[SectionJoints],
) -> f64 {
    let pose = RobotPose::in_base_frame(*geometry, joints);
    let fit: f64 = xi
        .iter()
        .zip(targets)
        .map(|(&x, f)| (pose.point_at(x) - f).norm())
        .sum();
    let reg: f64 = joints.iter().flat_map(|q| q.lengths()).map(|l| l * l).sum();
    fit + reg
}

/// Free parameters of one section from its curvature vector (inverse of [`to_curvature`]).
fn from_curvature(u: f64, v: f64) -> (f64, f64) {
    let phi = u.hypot(v);
    if phi < 1e-300 {
        return (0.0, 0.0);
    }
    let phi_c = phi.min(MAX_START_PHI);
    let rho = PI * (phi_c / PI).atanh();
    (u / phi * rho, v / phi * rho)
}

/// Curvature vector of one section from its free parameters; |(u, v)| < π always.
fn to_curvature(a: f64, b: f64) -> (f64, f64) {
    let rho = a.hypot(b);
    let gain = if rho < 1e-8 {
        1.0 - rho * rho / (3.0 * PI * PI)
    } else {
        PI * (rho / PI).tanh() / rho
    };
    (a * gain, b * gain)
}

fn params_from_joints(joints: &[SectionJoints], r: f64) -> DVector<f64> {
    let mut p = DVector::zeros(2 * joints.len());
    for (i, q) in joints.iter().enumerate() {
        let (u, v) = q.curvature(r);
        let (a, b) = from_curvature(u, v);
        p[2 * i] = a;
        p[2 * i + 1] = b;
    }
    p
}

fn joints_from_params(p: &DVector<f64>, r: f64) -> Vec<SectionJoints> {
    (0..p.len() / 2)
        .map(|i| {
            let (u, v) = to_curvature(p[2 * i], p[2 * i + 1]);
            SectionJoints::from_curvature(u, v, r)
        })
        .collect()
}

/// One instant's least-squares problem for the LM solver.
struct IkProblem<'a> {
    geometry: RobotGeometry,
    xi: &'a [f64],
    targets: &'a [Point3<f64>],
    /// IRLS weights 1/√(‖e_k‖² + ε) of the current outer iteration.
    weights: Vec<f64>,
    params: DVector<f64>,
    points: Vec<Point3<f64>>,
    lengths: Vec<f64>,
}

impl IkProblem<'_> {
    fn evaluate(&self, p: &DVector<f64>) -> (Vec<Point3<f64>>, Vec<f64>) {
        let joints = joints_from_params(p, self.geometry.actuator_radius);
        let pose = RobotPose::in_base_frame(self.geometry, &joints);
        let points = self.xi.iter().map(|&x| pose.point_at(x)).collect();
        let lengths = joints.iter().flat_map(|q| q.lengths()).collect();
        (points, lengths)
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for IkProblem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, p: &DVector<f64>) {
        self.params.copy_from(p);
        (self.points, self.lengths) = self.evaluate(p);
    }

    fn params(&self) -> DVector<f64> {
        self.params.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let mut values = Vec::with_capacity(3 * self.points.len() + self.lengths.len());
        for ((p, f), w) in self.points.iter().zip(self.targets).zip(&self.weights) {
            let e = (p - f) * w.sqrt();
            values.extend_from_slice(e.as_slice());
        }
        values.extend(self.lengths.iter().map(|l| l * std::f64::consts::SQRT_2));
        values
            .iter()
            .all(|v| v.is_finite())
            .then(|| DVector::from_vec(values))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let n = self.params.len();
        let k = self.points.len();
        let mut jac = DMatrix::zeros(3 * k + self.lengths.len(), n);
        for j in 0..n {
            let mut plus = self.params.clone();
            let mut minus = self.params.clone();
            plus[j] += FD_STEP;
            minus[j] -= FD_STEP;
            let (pp, lp) = self.evaluate(&plus);
            let (pm, lm) = self.evaluate(&minus);
            for row in 0..k {
                let dp = (pp[row] - pm[row]) * (self.weights[row].sqrt() / (2.0 * FD_STEP));
                for c in 0..3 {
                    jac[(3 * row + c, j)] = dp[c];
                }
            }
            for (m, (a, b)) in lp.iter().zip(&lm).enumerate() {
                jac[(3 * k + m, j)] = (a - b) * (std::f64::consts::SQRT_2 / (2.0 * FD_STEP));
            }
        }
        jac.iter().all(|v| v.is_finite()).then_some(jac)
    }
}

/// IRLS weights for the current point errors.
fn irls_weights(points: &[Point3<f64>], targets: &[Point3<f64>]) -> Vec<f64> {
    points
        .iter()
        .zip(targets)
        .map(|(p, f)| 1.0 / ((p - f).norm_squared() + NORM_SMOOTHING_M2).sqrt())
        .collect()
}

/// Minimises F from one start.
pub fn solve_from(
    geometry: &RobotGeometry,
    xi: &[f64],
    targets: &[Point3<f64>],
    start: &[SectionJoints],
) -> IkSolution {
    let r = geometry.actuator_radius;
    let mut params = params_from_joints(start, r);
    let mut best = IkSolution {
        joints: start.to_vec(),
        cost: cost(geometry, xi, targets, start),
    };
    let lm = LevenbergMarquardt::new().with_patience(20);
    for _ in 0..MAX_OUTER_ITERATIONS {
        let mut problem = IkProblem {
            geometry: *geometry,
            xi,
            targets,
            weights: Vec::new(),
            params: params.clone(),
            points: Vec::new(),
            lengths: Vec::new(),
        };
        problem.set_params(&params);
        problem.weights = irls_weights(&problem.points, targets);
        let (solved, _report) = lm.minimize(problem);
        let joints = joints_from_params(&solved.params, r);
        let value = cost(geometry, xi, targets, &joints);
        // Each outer step minimises a majoriser of F, so F cannot rise; stop when it
        // no longer falls (or if a step failed numerically).
        if !(value.is_finite() && value < best.cost) {
            break;
        }
        let gain = best.cost - value;
        params = solved.params;
        best = IkSolution {
            joints,
            cost: value,
        };
        if gain <= OUTER_TOLERANCE * value.max(1e-9) {
            break;
        }
    }
    best
}

/// Best of several starts.
pub fn solve_multistart(
    geometry: &RobotGeometry,
    xi: &[f64],
    targets: &[Point3<f64>],
    starts: &[Vec<SectionJoints>],
) -> IkSolution {
    let mut best: Option<IkSolution> = None;
    for start in starts {
        let sol = solve_from(geometry, xi, targets, start);
        if best.as_ref().is_none_or(|b| sol.cost < b.cost - 1e-12) {
            best = Some(sol);
        }
    }
    best.unwrap_or_else(|| IkSolution {
        joints: vec![SectionJoints::default(); geometry.sections],
        cost: cost(
            geometry,
            xi,
            targets,
            &vec![SectionJoints::default(); geometry.sections],
        ),
    })
}

/// Solves every instant of one period (`targets[n]` at phase n/N). After a stop request
/// ([`crate::interrupt`]) it returns the instants solved so far.
pub fn solve_period(
    geometry: &RobotGeometry,
    xi: &[f64],
    targets: &[Vec<Point3<f64>>],
    options: &IkOptions,
    on_instant: &mut dyn FnMut(usize),
) -> Vec<IkSolution> {
    let steps = targets.len();
    let sections = geometry.sections;
    let r = geometry.actuator_radius;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(options.seed);
    let straight = vec![SectionJoints::default(); sections];
    let mut solutions: Vec<IkSolution> = Vec::with_capacity(steps);
    for (n, target) in targets.iter().enumerate() {
        // A stop request ends the period early; callers check `interrupt`.
        if crate::interrupt::requested() {
            break;
        }
        let mut starts = Vec::new();
        if let Some(prev) = solutions.last() {
            starts.push(prev.joints.clone());
        }
        if steps % 2 == 0 && n >= steps / 2 {
            let opposite = &solutions[n - steps / 2].joints;
            starts.push(
                opposite
                    .iter()
                    .map(|q| SectionJoints {
                        l1: -q.l1,
                        l2: -q.l2,
                    })
                    .collect(),
            );
        }
        starts.push(straight.clone());
        let random = if n == 0 {
            options.first_random_starts
        } else {
            options.random_starts
        };
        for _ in 0..random {
            starts.push(
                (0..sections)
                    .map(|_| {
                        let phi = rng.gen_range(0.0..0.9 * PI);
                        let theta = rng.gen_range(-PI..PI);
                        SectionJoints::from_bend(phi, theta, r)
                    })
                    .collect(),
            );
        }
        solutions.push(solve_multistart(geometry, xi, target, &starts));
        on_instant(n + 1);
    }
    // Close the period: restart each instant from its neighbours, both ways round.
    let forward = (0..steps).map(|n| (n, (n + steps - 1) % steps));
    let backward = (0..steps).rev().map(|n| (n, (n + 1) % steps));
    for (n, neighbour) in forward.chain(backward) {
        if neighbour == n {
            continue;
        }
        let start = solutions[neighbour].joints.clone();
        let sol = solve_from(geometry, xi, &targets[n], &start);
        if sol.cost < solutions[n].cost - 1e-9 {
            solutions[n] = sol;
        }
    }
    solutions
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::gaits::{fit_points, rolling_joints, Gait, RollingParams, SidewindingParams};
    use crate::model::kinematics;

    #[test]
    fn parameter_map_round_trips_and_respects_the_bound() {
        for &(u, v) in &[
            (0.0, 0.0),
            (1e-9, -2e-9),
            (1.2, -0.3),
            (-2.9, 0.8),
            (0.0, 3.1),
        ] {
            let (a, b) = from_curvature(u, v);
            let (u2, v2) = to_curvature(a, b);
            assert!((u - u2).abs() < 1e-9 && (v - v2).abs() < 1e-9, "({u}, {v})");
        }
        for &(a, b) in &[(100.0, 0.0), (-1e3, 1e3), (5.0, 5.0)] {
            let (u, v) = to_curvature(a, b);
            // φ = π·tanh(|a|/π) saturates at π, give or take the last bit of rounding.
            assert!(u.hypot(v) <= PI * (1.0 + 1e-15));
        }
    }

    #[test]
    fn sidewinding_t0_reaches_the_reference_cost() {
        let g = RobotGeometry::srs4();
        let xi = fit_points(&g);
        let inst = Gait::Sidewinding(SidewindingParams::default()).instant(&g, 0.0);
        let sol =
            solve_period(&g, &xi, &[inst.targets], &IkOptions::default(), &mut |_| ()).remove(0);
        // MATH.md §8: F = 2.428286 at the optimum; a correct solver reaches it ± 1e-5 or lower.
        assert!(sol.cost <= 2.428286 + 1e-5, "F = {}", sol.cost);
        let phis: Vec<f64> = sol
            .joints
            .iter()
            .map(|q| q.bend(g.actuator_radius).0)
            .collect();
        for (phi, expected) in phis.iter().zip([1.21, 2.03, 2.98, 0.54]) {
            assert!((phi - expected).abs() < 0.01, "φ = {phis:?}");
        }
    }

    #[test]
    fn half_amplitude_sidewinding_reaches_its_reference() {
        let g = RobotGeometry::srs4();
        let xi = fit_points(&g);
        let p = SidewindingParams {
            ay: 0.1,
            az: 0.025,
            ..Default::default()
        };
        let inst = Gait::Sidewinding(p).instant(&g, 0.0);
        let sol =
            solve_period(&g, &xi, &[inst.targets], &IkOptions::default(), &mut |_| ()).remove(0);
        assert!(sol.cost <= 2.338415 + 1e-5, "F = {}", sol.cost);
    }

    #[test]
    fn rolling_is_recovered_exactly() {
        let g = RobotGeometry::srs4();
        let xi = fit_points(&g);
        let p = RollingParams::default();
        let inst = Gait::HelicalRolling(p).instant(&g, 0.0);
        let sol = solve_period(
            &g,
            &xi,
            std::slice::from_ref(&inst.targets),
            &IkOptions::default(),
            &mut |_| (),
        )
        .remove(0);
        // MATH.md §8: F = Σl² = 6.2551e-4 at the exact joints.
        assert!(sol.cost <= 6.2551e-4 + 1e-5, "F = {}", sol.cost);
        let exact = rolling_joints(&p, &g, 0.0);
        let worst = kinematics::max_joint_difference(&sol.joints, &exact);
        assert!(
            worst < 1e-7,
            "joints differ from the closed form by {worst} m"
        );
    }
}
