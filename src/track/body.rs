//! The body in 3D from one view: the robot's own kinematic model fitted to the bands
//! seen in a frame.
//!
//! A band's image does not say how high it is. The body does: it is a chain of
//! inextensible constant-curvature sections (`robot.toml`), so its shape has only
//! `2 × sections` joint values and a rigid pose (6) — 14 unknowns for the paper's
//! robot against 26 band coordinates — and it rests on the floor. Each frame we fit
//! those unknowns by Levenberg–Marquardt to:
//!
//! - **the bands' image centres**, σ = [`PIXEL_SIGMA`]. A band is a ring round the
//!   tube; the camera sees its near half, whose pixels' centre lies off the axis, by
//!   `(π/4)·ρ` along the direction across the tube towards the camera (the centroid
//!   of a half cylinder's projected area). The prediction includes that offset, and
//!   the painted part of an end band (half of it lies beyond the body's end);
//! - **the floor**: no skin point below z = 0 (σ = [`FLOOR_SIGMA_M`]) and the lowest
//!   skin point on it (σ = [`REST_SIGMA_M`]): a body under gravity rests on the floor;
//! - **a weak prior** towards the previous frame's fit, which only matters for parts
//!   no band constrains (a band hidden for a few frames keeps its last shape).
//!
//! The pose is updated as `R·exp([ω]ₓ)` about the previous rotation, so the fit has
//! no gimbal lock whatever the body's heading.

use nalgebra::{DMatrix, DVector, IsometryMatrix3, Matrix3, Point2, Point3, Rotation3, Vector3};

use crate::camera::Camera;
use crate::model::kinematics::{AxisPoint, AxisStations, RobotGeometry, RobotPose, SectionJoints};

/// Standard deviation of a band centre in the image (px).
pub const PIXEL_SIGMA: f64 = 0.5;
/// Tolerance of skin below the floor (m).
pub const FLOOR_SIGMA_M: f64 = 0.0005;
/// Tolerance of the lowest skin point's height (m).
pub const REST_SIGMA_M: f64 = 0.001;
/// Most a fitted section bends, φ (rad), held like the skin to the floor. Left free,
/// a stretch with no band seen on it curled into coils of 10–300 rad that still met
/// the bands seen, and made up to 55 contacts in a frame. The paper's sections bend
/// by φ ∈ [0, π]; the bound is a full turn, not π: it rules out the coils and leaves
/// shapes near π unbiased (the synthetic sidewinding's own last section reaches 3.17
/// rad, and a real section can overshoot the model's π).
pub const MAX_BEND_RAD: f64 = std::f64::consts::TAU;
/// Tolerance of a bend beyond [`MAX_BEND_RAD`] (rad).
const BEND_SIGMA_RAD: f64 = 0.01;
/// Spacing of the floor-constraint samples along the body (m).
const FLOOR_SAMPLE_M: f64 = 0.04;
/// Prior scales: joints (m), position (m), rotation (rad).
const PRIOR_SCALES: [f64; 3] = [0.05, 1.0, 2.0];
/// Bends (rad) an end section is given, up and down, as fresh-start candidates.
pub const LIFT_BENDS_RAD: [f64; 2] = [0.7, 1.4];
/// Samples along a band for its appearance.
pub const ALONG_SAMPLES: usize = 16;
/// Samples around the skin for a band's appearance.
pub const AROUND_SAMPLES: usize = 96;
/// Equal-area rings of an end cap.
const CAP_RINGS: usize = 2;
/// Standard deviation of a band's measured image covariance entries (px²).
pub const COV_SIGMA: f64 = 1.0;
/// Standard deviation of the prior on a frame's image blur, step from the start's
/// (px²; see [`BodyState::blur_px2`]).
pub const BLUR_PRIOR_PX2: f64 = 0.3;
/// The same prior for a blur held where it is ([`FitSettings::blur`] off).
const HELD_PX2: f64 = 1e-6;
/// Variance a pixel's footprint adds to a blob's (px²).
const PIXEL_VARIANCE: f64 = 1.0 / 12.0;

/// How far a band's axis point may move along its line of sight from one frame to the
/// next, one standard deviation (m): see [`DepthPrior`].
pub const DEPTH_PRIOR_SIGMA_M: f64 = 0.05;

/// A prior on each band's depth: its axis point's distance along its line of sight
/// from where it was in the last frame, `(d̂ · (p − p_last)) / σ` for every band, seen
/// or not, with `d̂` the unit direction from the camera to `p_last` and σ
/// [`DEPTH_PRIOR_SIGMA_M`].
///
/// A single view fixes a band's place across its line of sight to a fraction of a
/// pixel but along it only through the body's shape and the floor, and a body
/// tipping over (on its lowest point only) or a band left out frees it more: the fit
/// then slides stretches towards or away from the camera by centimetres between
/// frames (README, "How it works", step 3). The prior holds what the image does not,
/// and leaves what it does (the motion across the line of sight) to the image.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthPrior {
    /// Each band's axis point in the last frame (m).
    points: Vec<Point3<f64>>,
    /// Unit direction from the camera to each of them.
    sights: Vec<Vector3<f64>>,
}

/// A band as the camera sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Appearance {
    /// Centre of its visible area (px).
    pub centre: Point2<f64>,
    /// Covariance `[uu, uv, vv]` of its visible area (px²), pixel footprint included.
    pub cov: [f64; 3],
}

/// A band measured in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandObservation {
    /// Centre of its pixels.
    pub centre: Point2<f64>,
    /// Covariance of its pixels `[uu, uv, vv]` (px²), if trusted.
    pub cov: Option<[f64; 3]>,
}

#[derive(Default)]
struct Moments {
    w: f64,
    u: f64,
    v: f64,
    uu: f64,
    uv: f64,
    vv: f64,
}

impl Moments {
    fn add(
        &mut self,
        camera: &Camera,
        p: &Point3<f64>,
        n: &Vector3<f64>,
        eye: &Point3<f64>,
        area: f64,
    ) {
        let view = eye - p;
        let d2 = view.norm_squared();
        let facing = n.dot(&view);
        if facing <= 0.0 {
            return;
        }
        let Some(q) = camera.project(p) else { return };
        let w = area * facing / (d2 * d2.sqrt());
        self.w += w;
        self.u += w * q.x;
        self.v += w * q.y;
        self.uu += w * q.x * q.x;
        self.uv += w * q.x * q.y;
        self.vv += w * q.y * q.y;
    }

    fn finish(&self) -> Option<Appearance> {
        if self.w <= 0.0 {
            return None;
        }
        let (u, v) = (self.u / self.w, self.v / self.w);
        Some(Appearance {
            centre: Point2::new(u, v),
            cov: [
                self.uu / self.w - u * u + PIXEL_VARIANCE,
                self.uv / self.w - u * v,
                self.vv / self.w - v * v + PIXEL_VARIANCE,
            ],
        })
    }
}

/// The robot's shape and pose in the floor frame (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct BodyState {
    /// Joints, one per section.
    pub joints: Vec<SectionJoints>,
    /// Base rotation (floor ← base).
    pub rotation: Rotation3<f64>,
    /// Base position.
    pub position: Vector3<f64>,
    /// Variance the image's blur adds to every band's image beyond its geometry, in
    /// each direction (px²): fitted with the body, from the bands' measured shapes.
    /// Video stores colour at half resolution (4:2:0) and a lens or a moving body
    /// blurs: a band's colour blob is larger than its outline by this much, and a
    /// fit that took it for the outline would bring the band nearer the camera (a
    /// raised end fitted a centimetre too high). Can be negative (a blob's faint edge
    /// pixels that fail the colour test make it smaller).
    pub blur_px2: [f64; 3],
}

impl BodyState {
    /// The robot in this state.
    pub fn pose(&self, geometry: RobotGeometry) -> RobotPose {
        RobotPose::new(
            geometry,
            &self.joints,
            IsometryMatrix3::from_parts(self.position.into(), self.rotation),
        )
    }

    fn params(&self) -> usize {
        2 * self.joints.len() + 9
    }

    /// The state moved by the parameter step `x` (joints, position, rotation vector,
    /// blur).
    fn stepped(&self, x: &DVector<f64>) -> BodyState {
        let n = self.joints.len();
        let joints = self
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| SectionJoints {
                l1: j.l1 + x[2 * i],
                l2: j.l2 + x[2 * i + 1],
            })
            .collect();
        let p = 2 * n;
        let omega = Vector3::new(x[p + 3], x[p + 4], x[p + 5]);
        BodyState {
            joints,
            rotation: self.rotation * Rotation3::new(omega),
            position: self.position + Vector3::new(x[p], x[p + 1], x[p + 2]),
            blur_px2: [
                self.blur_px2[0] + x[p + 6],
                self.blur_px2[1] + x[p + 7],
                self.blur_px2[2] + x[p + 8],
            ],
        }
    }
}

/// How a fit runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitSettings {
    /// Most Levenberg–Marquardt iterations.
    pub iterations: usize,
    /// Whether the floor constraints apply.
    pub floor: bool,
    /// Multiplies the prior's scales (larger: weaker prior).
    pub prior_scale: f64,
    /// Whether the bands' image shapes (covariances) are fitted too.
    pub shape: bool,
    /// If set, band heights are pulled towards the skin radius with this standard
    /// deviation (m): a snake lies mostly on the floor, which picks the right one of
    /// the mirror-image shapes a single view allows when starting from nothing.
    pub height_prior_m: Option<f64>,
    /// How the body rests on the floor.
    pub rest: Rest,
    /// Whether the image blur is fitted too (else held at the start's): a fit from
    /// scratch holds it, since on its way there a blur can stand in for a body not yet
    /// in place.
    pub blur: bool,
}

/// How widely a fresh start looks for other explanations of the same bands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// None: the chain of bands bent into place (between fuller searches).
    Quick,
    /// The free ends lifted or curled down too (an audit of a good-looking track).
    Ends,
    /// Also every mirror image (a lost or doubtful track).
    Full,
}

/// How the fitted body rests on the floor (its skin never below it, either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rest {
    /// At rest under gravity: on the facet of its lower convex hull below its centre
    /// of mass, which lies on the floor (a static body).
    Facet,
    /// Only its lowest point on the floor: a body tipping over, pivoting on it.
    Lowest,
}

impl Default for FitSettings {
    fn default() -> Self {
        DEFAULT_FIT
    }
}

/// [`FitSettings::default`]: a warm start from the previous frame.
pub(crate) const DEFAULT_FIT: FitSettings = FitSettings {
    iterations: 12,
    floor: true,
    prior_scale: 1.0,
    shape: true,
    height_prior_m: None,
    rest: Rest::Facet,
    blur: true,
};

/// The default fit with the image blur held: a fresh start's polish and search.
const HELD: FitSettings = FitSettings {
    blur: false,
    ..DEFAULT_FIT
};

impl FitSettings {
    /// For bending a straight start into place: no floor (a straight start pierces
    /// it), a weak prior, more iterations.
    pub fn from_scratch() -> Self {
        FitSettings {
            iterations: 50,
            floor: false,
            prior_scale: 20.0,
            shape: false,
            height_prior_m: Some(0.03),
            rest: Rest::Facet,
            blur: false,
        }
    }
}

/// The fit of one frame.
#[derive(Debug, Clone)]
pub struct BodyFit {
    /// The fitted state.
    pub state: BodyState,
    /// Image residual of each band used (px); `None` where no band was used.
    pub residuals_px: Vec<Option<f64>>,
    /// RMS of the used bands' residuals (px).
    pub rms_px: f64,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
    /// How the body was taken to rest on the floor.
    pub rest: Rest,
}

thread_local! {
    /// The optimal triangle of the last [`lower_hull_height`] on this thread.
    static LAST_BASIS: std::cell::Cell<Option<[usize; 3]>> = const { std::cell::Cell::new(None) };
}

/// Forgets [`lower_hull_height`]'s last triangle on this thread, so that what a
/// tracker computes does not depend on what ran on the thread before it (the
/// warm start changes results in their last bits, and tracking amplifies them).
pub fn reset_warm_start() {
    LAST_BASIS.with(|last| last.set(None));
}

/// [`lower_hull_height`]'s warm start as it stands on this thread, to be carried to
/// another ([`WarmStart::install`]): work moved there then computes what it would
/// have here.
#[derive(Debug, Clone, Copy)]
pub struct WarmStart(Option<[usize; 3]>);

impl WarmStart {
    /// This thread's warm start now.
    pub fn here() -> WarmStart {
        WarmStart(LAST_BASIS.with(|last| last.get()))
    }

    /// Makes this the warm start of the thread it runs on.
    pub fn install(self) {
        LAST_BASIS.with(|last| last.set(self.0));
    }
}

/// The height at `at` of the lower convex hull of `points` (over the plane z = 0):
/// the lowest `Σ λᵢ zᵢ` over convex weights `λ` with `Σ λᵢ (xᵢ, yᵢ) = at`, by a
/// small simplex method (Bland's rule; from the last call's triangle where it still
/// holds `at`, else a big-M start). `None` if `at` lies outside
/// the points' outline in the plane.
pub fn lower_hull_height(points: &[Point3<f64>], at: &Point2<f64>) -> Option<f64> {
    lower_hull(points, at).map(|hull| hull.height)
}

/// Where [`lower_hull`] found the hull's height: the facet's corners, their weights
/// and the facet's slope.
#[derive(Debug, Clone, Copy)]
struct HullFacet {
    height: f64,
    /// Indices of the facet's corners in the points (`≥ points.len()`: an
    /// artificial corner, weight zero).
    corners: [usize; 3],
    /// The corners' convex weights `λ`.
    weights: Vector3<f64>,
    /// The facet's slope `(∂z/∂x, ∂z/∂y)`.
    slope: nalgebra::Vector2<f64>,
}

impl HullFacet {
    /// How the height moves when the corners move by `moved(i)` and `at` by `at`
    /// (for the facet held): `Σ λᵢ (dzᵢ − slope·(dxyᵢ − d_at))`.
    fn derivative(
        &self,
        n: usize,
        moved: impl Fn(usize) -> Vector3<f64>,
        at: nalgebra::Vector2<f64>,
    ) -> f64 {
        let mut d = 0.0;
        for (&i, &w) in self.corners.iter().zip(self.weights.iter()) {
            if i < n && w != 0.0 {
                let m = moved(i);
                d += w * (m.z - self.slope.dot(&(m.xy() - at)));
            }
        }
        d
    }
}

/// [`lower_hull_height`] with the facet found.
fn lower_hull(points: &[Point3<f64>], at: &Point2<f64>) -> Option<HullFacet> {
    const BIG: f64 = 1e4;
    const EPS: f64 = 1e-12;
    let n = points.len();
    // Columns: the points (1, x − x₀, y − y₀), then three artificial ones.
    let column = |j: usize| -> Vector3<f64> {
        if j < n {
            let p = &points[j];
            Vector3::new(1.0, p.x - at.x, p.y - at.y)
        } else {
            let mut e = Vector3::zeros();
            e[j - n] = 1.0;
            e
        }
    };
    let cost = |j: usize| if j < n { points[j].z } else { BIG };
    let b = Vector3::new(1.0, 0.0, 0.0);
    // Start from the last call's triangle where it still holds the point (a fit
    // calls this for nearly the same body again and again), else from the
    // artificial basis.
    let warm = LAST_BASIS.with(|last| last.get()).and_then(|basis| {
        if basis.iter().any(|&j| j >= n) {
            return None;
        }
        let inverse =
            Matrix3::from_columns(&[column(basis[0]), column(basis[1]), column(basis[2])])
                .try_inverse()?;
        let value = inverse * b;
        value
            .iter()
            .all(|&v| v >= 0.0)
            .then_some((basis, inverse, value))
    });
    let (mut basis, mut inverse, mut value) =
        warm.unwrap_or(([n, n + 1, n + 2], Matrix3::identity(), b));
    for _ in 0..64 * (n + 3) {
        let costs = Vector3::new(cost(basis[0]), cost(basis[1]), cost(basis[2]));
        let duals = inverse.transpose() * costs;
        let Some(entering) = (0..n)
            .filter(|j| !basis.contains(j))
            .find(|&j| cost(j) - duals.dot(&column(j)) < -EPS)
        else {
            if basis
                .iter()
                .zip(value.iter())
                .any(|(&b, &v)| b >= n && v > 1e-9)
            {
                return None;
            }
            LAST_BASIS.with(|last| last.set(Some(basis)));
            return Some(HullFacet {
                height: costs.dot(&value),
                corners: basis,
                weights: value,
                slope: nalgebra::Vector2::new(duals[1], duals[2]),
            });
        };
        let direction = inverse * column(entering);
        let mut leaving: Option<(usize, f64)> = None;
        for i in 0..3 {
            if direction[i] > EPS {
                let ratio = value[i] / direction[i];
                let better = leaving.is_none_or(|(l, best)| {
                    ratio < best - EPS || (ratio <= best + EPS && basis[i] < basis[l])
                });
                if better {
                    leaving = Some((i, ratio));
                }
            }
        }
        // Σ λ = 1 bounds the weights, so some row always limits the step.
        let (row, _) = leaving?;
        let pivot = direction[row];
        let pivot_row = inverse.row(row) / pivot;
        let pivot_value = value[row] / pivot;
        for i in 0..3 {
            if i != row {
                let f = direction[i];
                let updated = inverse.row(i) - pivot_row * f;
                inverse.set_row(i, &updated);
                value[i] -= pivot_value * f;
            }
        }
        inverse.set_row(row, &pivot_row);
        value[row] = pivot_value;
        basis[row] = entering;
    }
    None
}

/// The step by which [`BodyModel::jacobian`] differences a band's appearance in its
/// axis points (m) and tangents.
const APPEARANCE_STEP: f64 = 1e-7;

/// The right Jacobian of the rotation vector `ω`: `exp(ω + δ) ≈ exp(ω)·exp(J_r(ω)·δ)`,
/// `J_r = I − (1 − cos θ)/θ²·[ω]× + (θ − sin θ)/θ³·[ω]×²` (series below θ = 1e-4).
fn right_jacobian(omega: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = omega.norm_squared();
    let k = omega.cross_matrix();
    let (a, b) = if theta2 < 1e-8 {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        let theta = theta2.sqrt();
        (
            (1.0 - theta.cos()) / theta2,
            (theta - theta.sin()) / (theta2 * theta),
        )
    };
    Matrix3::identity() - k * a + k * k * b
}

/// A step that lowers a fit's cost by less than this share of it has converged: a fit
/// crawling along a valley of the floor's piecewise-linear hull took dozens of
/// full-Jacobian steps for a tenth of a percent of its cost.
const NEGLIGIBLE_GAIN: f64 = 1e-4;

/// The prior's standard deviation for parameter `k` of a state of `n` sections
/// (joints, position, rotation, blur), in the parameter's units.
fn prior_sigma(k: usize, n: usize, settings: &FitSettings) -> f64 {
    let scale = if k < 2 * n {
        PRIOR_SCALES[0]
    } else if k < 2 * n + 3 {
        PRIOR_SCALES[1]
    } else if k < 2 * n + 6 {
        PRIOR_SCALES[2]
    } else if settings.blur {
        BLUR_PRIOR_PX2
    } else {
        HELD_PX2
    };
    scale * settings.prior_scale
}

/// The Jacobian of `eval` at `x` (where it is `r`) by forward differences (the last
/// six parameters, a rotation vector and the blur, get a larger step).
fn numeric_jacobian(
    eval: &impl Fn(&DVector<f64>) -> DVector<f64>,
    x: &DVector<f64>,
    r: &DVector<f64>,
) -> DMatrix<f64> {
    let m = x.len();
    let mut jac = DMatrix::zeros(r.len(), m);
    let mut xk = x.clone();
    for k in 0..m {
        let h = if k + 6 < m { 1e-7 } else { 1e-6 };
        xk[k] = x[k] + h;
        let rk = eval(&xk);
        xk[k] = x[k];
        let rows = r.len();
        let column = &mut jac.as_mut_slice()[k * rows..(k + 1) * rows];
        for (d, (a, b)) in column
            .iter_mut()
            .zip(rk.as_slice().iter().zip(r.as_slice()))
        {
            *d = (a - b) / h;
        }
    }
    jac
}

/// Trial steps per Levenberg–Marquardt iteration before it gives up. The damping
/// grows fourfold with each rejected step: sixteen raise it about 10⁹-fold (from its
/// start of 1e-3 to about 1e6, where the step is a millionth of the Gauss–Newton
/// one). Six, a thousandfold, gave up on bodies started tipping off their facet,
/// whose larger steps change the facet under the centre of mass: on the synthetic
/// trials a fit at rest started from such a frame's truth stayed there, at up to 7
/// times the cost it then reaches.
const MAX_TRIAL_STEPS: usize = 16;

/// Levenberg–Marquardt on `eval` from x = 0, with the Jacobian `jacobian(x, r)` at
/// every accepted step (`r = eval(x)`); the solution and the iterations used. It stops
/// when a step gains less than [`NEGLIGIBLE_GAIN`] of the cost, when no damping
/// finds a step that lowers it, or after `max_iterations`.
fn minimise(
    m: usize,
    eval: impl Fn(&DVector<f64>) -> DVector<f64>,
    jacobian: impl Fn(&DVector<f64>, &DVector<f64>) -> DMatrix<f64>,
    max_iterations: usize,
) -> (DVector<f64>, usize) {
    let mut x = DVector::zeros(m);
    let mut r = eval(&x);
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        let jac = jacobian(&x, &r);
        let jt = jac.transpose();
        let a = &jt * &jac;
        let g = &jt * &r;
        let mut step = None;
        for _ in 0..MAX_TRIAL_STEPS {
            let mut damped = a.clone();
            for k in 0..m {
                damped[(k, k)] += lambda * a[(k, k)].max(1e-9);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = chol.solve(&(-&g));
            let x_new = &x + &delta;
            let r_new = eval(&x_new);
            let c_new = r_new.norm_squared();
            if c_new.is_finite() && c_new < cost {
                step = Some((cost - c_new, delta, r_new));
                x = x_new;
                cost = c_new;
                lambda = (lambda / 3.0).max(1e-9);
                break;
            }
            lambda *= 4.0;
        }
        let Some((gain, delta, r_new)) = step else {
            break;
        };
        r = r_new;
        if gain < NEGLIGIBLE_GAIN * cost || cost < 1e-12 || delta.norm() < 1e-10 {
            break;
        }
    }
    (x, iterations)
}

/// What the fit needs: the robot, where its bands are, and the camera (metres).
#[derive(Debug, Clone)]
pub struct BodyModel {
    /// The robot's dimensions (m).
    pub geometry: RobotGeometry,
    /// Arc length of each band's centre (m).
    pub band_s: Vec<f64>,
    /// Each band's painted part `(from, to)` in arc length (m).
    paint: Vec<(f64, f64)>,
    /// The calibrated camera, in metres.
    camera: Camera,
    /// The camera's centre.
    eye: Point3<f64>,
    floor_s: Vec<f64>,
    around: Vec<(f64, f64)>,
    /// The arc lengths [`BodyModel::residuals`] needs, in three groups, each computed
    /// only where used: each band's paint middle and the two ends; `floor_s`; each
    /// band's centre.
    stations: [AxisStations; 3],
    /// The depth prior every fit includes while it is set ([`BodyModel::hold_depths`]).
    depth_prior: std::cell::RefCell<Option<DepthPrior>>,
}

/// What one fit keeps across its evaluations of [`BodyModel::residuals`]: a copy of
/// the model's stations (see [`AxisStations`]) and room for their axis points.
struct Scratch {
    stations: [AxisStations; 3],
    points: [Vec<AxisPoint>; 3],
    /// Room for [`AxisStations::derivatives`].
    moved: Vec<AxisPoint>,
    /// Room for one band's rows of the Jacobian, by column.
    chain: Vec<[f64; 5]>,
}

impl BodyModel {
    /// A model of `geometry` with bands of `width` at `band_s` (m), seen by `camera`
    /// (metres).
    pub fn new(geometry: RobotGeometry, band_s: Vec<f64>, width: f64, camera: Camera) -> Self {
        let length = geometry.total_length();
        let paint: Vec<(f64, f64)> = band_s
            .iter()
            .map(|&s| ((s - width / 2.0).max(0.0), (s + width / 2.0).min(length)))
            .collect();
        let count = (length / FLOOR_SAMPLE_M).ceil() as usize;
        let floor_s: Vec<f64> = (0..=count)
            .map(|k| length * k as f64 / count as f64)
            .collect();
        let bands: Vec<f64> = paint
            .iter()
            .map(|&(a, b)| (a + b) / 2.0)
            .chain([0.0, length])
            .collect();
        BodyModel {
            stations: [&bands, &floor_s, &band_s].map(|s| AxisStations::new(geometry, s)),
            depth_prior: std::cell::RefCell::new(None),
            eye: camera.centre(),
            geometry,
            band_s,
            paint,
            camera,
            floor_s,
            around: (0..AROUND_SAMPLES)
                .map(|j| {
                    let a = std::f64::consts::TAU * (j as f64 + 0.5) / AROUND_SAMPLES as f64;
                    (a.cos(), a.sin())
                })
                .collect(),
        }
    }

    /// Runs `work` with every fit in it held to the band depths of `last` (the last
    /// frame's body) by a [`DepthPrior`]; without one, as it is.
    pub fn hold_depths<T>(&self, last: Option<&BodyState>, work: impl FnOnce() -> T) -> T {
        let prior = last.map(|state| {
            let pose = state.pose(self.geometry);
            let points: Vec<Point3<f64>> = (0..self.band_s.len())
                .map(|i| self.band_point(&pose, i))
                .collect();
            let sights = points.iter().map(|p| (p - self.eye).normalize()).collect();
            DepthPrior { points, sights }
        });
        let before = self.depth_prior.replace(prior);
        let out = work();
        self.depth_prior.replace(before);
        out
    }

    /// The calibrated camera, in metres.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Where band `i`'s centre appears in the image for `pose`.
    pub fn predict_band(&self, pose: &RobotPose, i: usize) -> Option<Point2<f64>> {
        self.appearance(pose, i).map(|a| a.centre)
    }

    /// How band `i` appears for `pose`, in closed form: the visible half ring is a
    /// short cylinder seen from the side, its area as seen from the camera weighted by
    /// `cos ψ` around the tube, so its centre sits `(π/4)·ρ` off the axis towards the
    /// camera, with second moments `L²/12` along the tube, `ρ²(2/3 − π²/16)` towards
    /// the camera and `ρ²/3` across; an end band adds its cap, a disc (`ρ²/4` in its
    /// plane), weighted by its area facing the camera. The mixture's mean is
    /// projected, its covariance carried through the projection's Jacobian.
    pub fn appearance(&self, pose: &RobotPose, i: usize) -> Option<Appearance> {
        let (a, b) = self.paint[i];
        let length = self.geometry.total_length();
        let ends = [0.0, length];
        let axis = |s: f64| {
            let f = pose.frame_at_arc_length(s);
            (f * Point3::origin(), f.rotation * Vector3::z())
        };
        self.appearance_at(i, &axis((a + b) / 2.0), |e| axis(ends[e]))
    }

    /// [`BodyModel::appearance`] of band `i` from the body's axis point and tangent
    /// at the middle of its paint, `mid`, and at its ends (`end(0)` at the base,
    /// `end(1)` at the tip, asked for only for an end band).
    fn appearance_at(
        &self,
        i: usize,
        &(mid, t): &AxisPoint,
        end: impl Fn(usize) -> AxisPoint,
    ) -> Option<Appearance> {
        let (a, b) = self.paint[i];
        let radius = self.geometry.radius;
        let eye = self.eye;
        // At most three parts (the ring and two caps), on the stack: this runs for
        // every band in every residual evaluation.
        let mut store = [(0.0, Vector3::zeros(), Matrix3::zeros()); 3];
        let mut count = 0;
        let mut push = |part: (f64, Vector3<f64>, Matrix3<f64>)| {
            store[count] = part;
            count += 1;
        };
        let c = mid.coords;
        let view = eye.coords - c;
        let dist2 = view.norm_squared();
        let d = view / dist2.sqrt();
        let across = d - t * d.dot(&t);
        let sin = across.norm();
        if sin > 1e-6 {
            let nv = across / sin;
            let bv = t.cross(&nv);
            let len = b - a;
            let r2 = radius * radius;
            let cov = t * t.transpose() * (len * len / 12.0)
                + nv * nv.transpose() * (r2 * (2.0 / 3.0 - std::f64::consts::PI.powi(2) / 16.0))
                + bv * bv.transpose() * (r2 / 3.0);
            push((
                2.0 * radius * len * sin / dist2,
                c + nv * (std::f64::consts::FRAC_PI_4 * radius),
                cov,
            ));
        }
        let length = self.geometry.total_length();
        for (e, (at, outward)) in [(0.0, -1.0), (length, 1.0)].into_iter().enumerate() {
            if (a - at).abs() > 1e-9 && (b - at).abs() > 1e-9 {
                continue;
            }
            let (at, tangent) = end(e);
            let centre = at.coords;
            let n = tangent * outward;
            let view = eye.coords - centre;
            let dist2 = view.norm_squared();
            let facing = n.dot(&view) / dist2.sqrt();
            if facing > 0.0 {
                let cov = (Matrix3::identity() - n * n.transpose()) * (radius * radius / 4.0);
                push((
                    std::f64::consts::PI * radius * radius * facing / dist2,
                    centre,
                    cov,
                ));
            }
        }
        let parts = &store[..count];
        let total: f64 = parts.iter().map(|p| p.0).sum();
        if total <= 0.0 {
            return None;
        }
        let mean = parts
            .iter()
            .fold(Vector3::zeros(), |acc, p| acc + p.1 * p.0)
            / total;
        let cov = parts.iter().fold(Matrix3::zeros(), |acc, p| {
            let dm = p.1 - mean;
            acc + (p.2 + dm * dm.transpose()) * p.0
        }) / total;
        let p = self.camera.to_camera(&Point3::from(mean));
        let centre = self.camera.project_camera(&p)?;
        // The pinhole's Jacobian at the mean (lens distortion left out: it changes a
        // band's few-pixel spread by well under a percent).
        let (fx, fy) = (self.camera.k[(0, 0)], self.camera.k[(1, 1)]);
        let jp = nalgebra::Matrix2x3::new(
            fx / p.z,
            0.0,
            -fx * p.x / (p.z * p.z),
            0.0,
            fy / p.z,
            -fy * p.y / (p.z * p.z),
        );
        let jac = jp * self.camera.rotation.matrix();
        let img = jac * cov * jac.transpose();
        Some(Appearance {
            centre,
            cov: [
                img[(0, 0)] + PIXEL_VARIANCE,
                img[(0, 1)],
                img[(1, 1)] + PIXEL_VARIANCE,
            ],
        })
    }

    /// How band `i` appears for `pose`, by sampling: the centre and covariance of the projected
    /// area of its visible half ring and, for a band at an end of the body, of the end
    /// cap painted with it where the camera sees the cap. The surface is sampled
    /// ([`ALONG_SAMPLES`] × [`AROUND_SAMPLES`], the cap in equal-area rings), each
    /// sample weighted by its area as seen from the camera (`n·v / |v|³`).
    pub fn appearance_sampled(&self, pose: &RobotPose, i: usize) -> Option<Appearance> {
        let (a, b) = self.paint[i];
        let radius = self.geometry.radius;
        let eye = self.camera.centre();
        let mut acc = Moments::default();
        let patch =
            (b - a) / ALONG_SAMPLES as f64 * std::f64::consts::TAU * radius / AROUND_SAMPLES as f64;
        for k in 0..ALONG_SAMPLES {
            let s = a + (b - a) * (k as f64 + 0.5) / ALONG_SAMPLES as f64;
            let f = pose.frame_at_arc_length(s);
            let c = f * Point3::origin();
            let (e1, e2) = (f.rotation * Vector3::x(), f.rotation * Vector3::y());
            for (cos, sin) in &self.around {
                let n = e1 * *cos + e2 * *sin;
                let p = c + n * radius;
                acc.add(&self.camera, &p, &n, &eye, patch);
            }
        }
        let length = self.geometry.total_length();
        for (end, outward) in [(0.0, -1.0), (length, 1.0)] {
            if (a - end).abs() > 1e-9 && (b - end).abs() > 1e-9 {
                continue;
            }
            let f = pose.frame_at_arc_length(end);
            let c = f * Point3::origin();
            let n = f.rotation * Vector3::z() * outward;
            let (e1, e2) = (f.rotation * Vector3::x(), f.rotation * Vector3::y());
            let cell = std::f64::consts::PI * radius * radius / (CAP_RINGS * AROUND_SAMPLES) as f64;
            for ring in 0..CAP_RINGS {
                let rho = radius * ((ring as f64 + 0.5) / CAP_RINGS as f64).sqrt();
                for (cos, sin) in &self.around {
                    let p = c + (e1 * *cos + e2 * *sin) * rho;
                    acc.add(&self.camera, &p, &n, &eye, cell);
                }
            }
        }
        acc.finish()
    }

    /// Band `i`'s neutral-axis point for `pose`.
    pub fn band_point(&self, pose: &RobotPose, i: usize) -> Point3<f64> {
        pose.frame_at_arc_length(self.band_s[i]) * Point3::origin()
    }

    /// The lowest skin point of the cross-section at each of `samples` (the axis
    /// points and tangents of the floor-constraint samples), with the neutral-axis
    /// point there: `(lowest, axis)`.
    fn lowest_points<'a>(
        &self,
        samples: &'a [AxisPoint],
    ) -> impl Iterator<Item = (Point3<f64>, Point3<f64>)> + 'a {
        let radius = self.geometry.radius;
        samples.iter().map(move |&(axis, t)| {
            let tz = t.z.clamp(-1.0, 1.0);
            let across = (1.0 - tz * tz).sqrt();
            // Down across the tube: −(e_z − t_z·t)/|…|, whose horizontal part is
            // t_z·t_xy/|…| (a vertical tangent has no lowest direction: straight down).
            let side = if across > 1e-9 {
                t.xy() * (radius * tz / across)
            } else {
                nalgebra::Vector2::zeros()
            };
            let lowest = Point3::new(axis.x + side.x, axis.y + side.y, axis.z - radius * across);
            (lowest, axis)
        })
    }

    /// Fresh room for one fit's [`BodyModel::residuals`].
    fn scratch(&self) -> Scratch {
        Scratch {
            stations: self.stations.clone(),
            points: Default::default(),
            moved: Vec::new(),
            chain: Vec::new(),
        }
    }

    /// The fit's residuals of `state`, reached by the parameter `step` (for its
    /// prior): band centres and shapes, heights, floor and rest. `scratch` is kept by
    /// the caller across one fit's calls.
    fn residuals(
        &self,
        state: &BodyState,
        step: &DVector<f64>,
        observed: &[Option<BandObservation>],
        settings: &FitSettings,
        scratch: &mut Scratch,
    ) -> DVector<f64> {
        let base = IsometryMatrix3::from_parts(state.position.into(), state.rotation);
        let [bands_at, floor_at, centres_at] = &mut scratch.stations;
        let [bands, floor, centres] = &mut scratch.points;
        bands_at.points(&state.joints, base, bands);
        let nb = self.band_s.len();
        let (mids, ends) = bands.split_at(nb);
        let mut r = Vec::with_capacity(2 * observed.len() + self.floor_s.len() + 1 + step.len());
        for (i, obs) in observed.iter().enumerate() {
            let Some(obs) = obs else { continue };
            let app = self.appearance_at(i, &mids[i], |e| ends[e]);
            match app {
                Some(a) => {
                    r.push((a.centre.x - obs.centre.x) / PIXEL_SIGMA);
                    r.push((a.centre.y - obs.centre.y) / PIXEL_SIGMA);
                }
                None => r.extend([1e3, 1e3]),
            }
            if let Some(c) = obs.cov.filter(|_| settings.shape) {
                match app {
                    Some(a) => {
                        let b = state.blur_px2;
                        r.push((a.cov[0] + b[0] - c[0]) / COV_SIGMA);
                        r.push(std::f64::consts::SQRT_2 * (a.cov[1] + b[1] - c[1]) / COV_SIGMA);
                        r.push((a.cov[2] + b[2] - c[2]) / COV_SIGMA);
                    }
                    None => r.extend([1e3, 1e3, 1e3]),
                }
            }
        }
        let prior = self.depth_prior.borrow();
        if settings.height_prior_m.is_some() || prior.is_some() {
            centres_at.points(&state.joints, base, centres);
        }
        if let Some(sigma) = settings.height_prior_m {
            for i in (0..self.band_s.len()).filter(|&i| observed[i].is_some()) {
                let z = centres[i].0.z;
                r.push((z - self.geometry.radius) / sigma);
            }
        }
        if let Some(prior) = &*prior {
            for ((centre, last), sight) in centres.iter().zip(&prior.points).zip(&prior.sights) {
                r.push(sight.dot(&(centre.0 - last)) / DEPTH_PRIOR_SIGMA_M);
            }
        }
        if settings.floor {
            floor_at.points(&state.joints, base, floor);
            let last = self.floor_s.len().saturating_sub(1);
            let mut support = Vec::with_capacity(self.floor_s.len());
            let (mut com, mut mass) = (nalgebra::Vector2::zeros(), 0.0);
            let mut lowest = f64::INFINITY;
            for (k, (p, axis)) in self.lowest_points(floor).enumerate() {
                r.push(p.z.min(0.0) / FLOOR_SIGMA_M);
                lowest = lowest.min(p.z);
                // Uniform mass per length: the samples are evenly spaced, the two
                // ends stand for half a spacing each.
                let w = if k == 0 || k == last { 0.5 } else { 1.0 };
                com += axis.coords.xy() * w;
                mass += w;
                support.push(p);
            }
            // At rest under gravity the body lies on the facet of its lower hull
            // below its centre of mass, and that facet is the floor: the hull's
            // height under the centre of mass is zero (it is at least the lowest
            // point's, so this also puts the lowest point on the floor). A body
            // tipping over has only its lowest point there.
            let rest = match settings.rest {
                Rest::Facet => {
                    lower_hull_height(&support, &Point2::from(com / mass)).unwrap_or(lowest)
                }
                Rest::Lowest => lowest,
            };
            r.push(rest / REST_SIGMA_M);
        }
        let actuator = self.geometry.actuator_radius;
        for joints in &state.joints {
            let (u, v) = joints.curvature(actuator);
            r.push((u.hypot(v) - MAX_BEND_RAD).max(0.0) / BEND_SIGMA_RAD);
        }
        let n = state.joints.len();
        for (k, x) in step.iter().enumerate() {
            r.push(x / prior_sigma(k, n, settings));
        }
        DVector::from_vec(r)
    }

    /// The Jacobian of [`BodyModel::residuals`] at `state` (reached by `step`), in
    /// closed form but for two small differenced parts: each section's shape
    /// ([`AxisStations::derivatives`]) and each band's appearance as a function of its
    /// axis points and tangents (six inputs, twelve for an end band, stepped by
    /// [`APPEARANCE_STEP`]). The rest is the chain rule: the base moves the body
    /// rigidly (the rotation through the right Jacobian of its rotation vector), the
    /// floor samples' lowest points follow their axis points and tangents, and the
    /// height of the lower hull under the centre of mass moves with the facet it was
    /// found on held (the linear program's sensitivity).
    fn jacobian(
        &self,
        state: &BodyState,
        step: &DVector<f64>,
        observed: &[Option<BandObservation>],
        settings: &FitSettings,
        scratch: &mut Scratch,
        rows: usize,
    ) -> DMatrix<f64> {
        let n = state.joints.len();
        let m = state.params();
        let p0 = 2 * n;
        let base = IsometryMatrix3::from_parts(state.position.into(), state.rotation);
        // The base's six parameters as rigid motions of the body.
        let omega = Vector3::new(step[p0 + 3], step[p0 + 4], step[p0 + 5]);
        let rotation = state.rotation.matrix() * right_jacobian(&omega);
        let mut twists = [(Vector3::zeros(), Vector3::zeros()); 6];
        for c in 0..3 {
            twists[c].0[c] = 1.0;
            let w: Vector3<f64> = rotation.column(c).into();
            twists[3 + c] = (-w.cross(&state.position), w);
        }
        let columns = 2 * n + 6;
        let mut jac = DMatrix::zeros(rows, m);
        let Scratch {
            stations: [bands_at, floor_at, centres_at],
            points: [bands, floor, centres],
            moved,
            chain,
        } = scratch;
        bands_at.points(&state.joints, base, bands);
        bands_at.derivatives(&state.joints, base, &twists, bands, moved);
        let bands: &[AxisPoint] = bands;
        let nb = self.band_s.len();
        let length = self.geometry.total_length();
        let h = APPEARANCE_STEP;
        let scales = [
            1.0 / PIXEL_SIGMA,
            1.0 / PIXEL_SIGMA,
            1.0 / COV_SIGMA,
            std::f64::consts::SQRT_2 / COV_SIGMA,
            1.0 / COV_SIGMA,
        ];
        let mut row = 0;
        for (i, obs) in observed.iter().enumerate() {
            let Some(obs) = obs else { continue };
            // The stations this band's appearance reads: its paint's middle, and the
            // ends it is painted at.
            let (a, b) = self.paint[i];
            let mut inputs = [i; 3];
            let mut count = 1;
            for (e, at) in [0.0, length].into_iter().enumerate() {
                if (a - at).abs() <= 1e-9 || (b - at).abs() <= 1e-9 {
                    inputs[count] = nb + e;
                    count += 1;
                }
            }
            let inputs = &inputs[..count];
            let look = |probe: &[AxisPoint; 3]| -> Option<[f64; 5]> {
                let a = self.appearance_at(i, &probe[0], |e| {
                    inputs[1..]
                        .iter()
                        .position(|&j| j == nb + e)
                        .map_or(bands[nb + e], |k| probe[1 + k])
                })?;
                Some([a.centre.x, a.centre.y, a.cov[0], a.cov[1], a.cov[2]])
            };
            let used = if obs.cov.is_some() && settings.shape {
                5
            } else {
                2
            };
            chain.clear();
            chain.resize(columns, [0.0; 5]);
            let mut probe = [bands[i]; 3];
            for (slot, &j) in inputs.iter().enumerate() {
                probe[slot] = bands[j];
            }
            if let Some(here) = look(&probe) {
                for (slot, &j) in inputs.iter().enumerate() {
                    for c in 0..6 {
                        let saved = probe[slot];
                        if c < 3 {
                            probe[slot].0[c] += h;
                        } else {
                            probe[slot].1[c - 3] += h;
                        }
                        let stepped = look(&probe);
                        probe[slot] = saved;
                        let Some(stepped) = stepped else { continue };
                        let mut g = [0.0; 5];
                        for r in 0..used {
                            g[r] = (stepped[r] - here[r]) / h;
                        }
                        let motion = &moved[j * columns..(j + 1) * columns];
                        for (dk, (dp, dt)) in chain.iter_mut().zip(motion) {
                            let along = if c < 3 { dp[c] } else { dt[c - 3] };
                            for r in 0..used {
                                dk[r] += g[r] * along;
                            }
                        }
                    }
                }
            }
            for r in 0..used {
                for (k, dk) in chain.iter().enumerate() {
                    jac[(row, k)] = dk[r] * scales[r];
                }
                if r >= 2 {
                    // The blur enters its own covariance entry linearly.
                    jac[(row, p0 + 6 + (r - 2))] = scales[r];
                }
                row += 1;
            }
        }
        // The band centres' derivatives, for the height prior and the depth prior.
        let prior = self.depth_prior.borrow();
        if settings.height_prior_m.is_some() || prior.is_some() {
            centres_at.points(&state.joints, base, centres);
            centres_at.derivatives(&state.joints, base, &twists, centres, moved);
        }
        if let Some(sigma) = settings.height_prior_m {
            for i in (0..nb).filter(|&i| observed[i].is_some()) {
                for k in 0..columns {
                    jac[(row, k)] = moved[i * columns + k].0.z / sigma;
                }
                row += 1;
            }
        }
        if let Some(prior) = &*prior {
            for (i, sight) in prior.sights.iter().enumerate() {
                for k in 0..columns {
                    jac[(row, k)] =
                        sight.dot(&moved[i * columns + k].0.coords) / DEPTH_PRIOR_SIGMA_M;
                }
                row += 1;
            }
        }
        if settings.floor {
            floor_at.points(&state.joints, base, floor);
            floor_at.derivatives(&state.joints, base, &twists, floor, moved);
            let radius = self.geometry.radius;
            let last = self.floor_s.len().saturating_sub(1);
            // How the lowest skin point of sample j moves with parameter k: with the
            // tangent's height t_z and across = √(1 − t_z²), it is the axis point
            // plus (t_xy·ρ·t_z/across, −ρ·across).
            let lowest_moved = |j: usize, k: usize| -> Vector3<f64> {
                let (dp, dt) = moved[j * columns + k];
                let t = floor[j].1;
                let tz = t.z.clamp(-1.0, 1.0);
                let across = (1.0 - tz * tz).sqrt();
                let mut dl = dp.coords;
                if across > 1e-9 {
                    let side = dt.xy() * (radius * tz / across)
                        + t.xy() * (radius * dt.z / (across * across * across));
                    dl.x += side.x;
                    dl.y += side.y;
                    dl.z += radius * tz * dt.z / across;
                }
                dl
            };
            let mut support = Vec::with_capacity(floor.len());
            let (mut com, mut mass) = (nalgebra::Vector2::zeros(), 0.0);
            let mut com_moved = vec![nalgebra::Vector2::zeros(); columns];
            let mut lowest = (f64::INFINITY, 0);
            for (j, (p, axis)) in self.lowest_points(floor).enumerate() {
                let w = if j == 0 || j == last { 0.5 } else { 1.0 };
                com += axis.coords.xy() * w;
                mass += w;
                for (dc, (dp, _)) in com_moved
                    .iter_mut()
                    .zip(&moved[j * columns..(j + 1) * columns])
                {
                    *dc += dp.coords.xy() * w;
                }
                if p.z < 0.0 {
                    for k in 0..columns {
                        jac[(row, k)] = lowest_moved(j, k).z / FLOOR_SIGMA_M;
                    }
                }
                if p.z < lowest.0 {
                    lowest = (p.z, j);
                }
                support.push(p);
                row += 1;
            }
            let facet = match settings.rest {
                Rest::Facet => lower_hull(&support, &Point2::from(com / mass)),
                Rest::Lowest => None,
            };
            for (k, dc) in com_moved.iter().enumerate() {
                let d = match facet {
                    Some(f) => f.derivative(support.len(), |i| lowest_moved(i, k), dc / mass),
                    None => lowest_moved(lowest.1, k).z,
                };
                jac[(row, k)] = d / REST_SIGMA_M;
            }
            row += 1;
        }
        // φ = |(u, v)|, u = −l1/ρ, v = −(l1 + 2·l2)/(√3·ρ): beyond its bound, its
        // gradient (u·∂u + v·∂v)/φ.
        let actuator = self.geometry.actuator_radius;
        for (k, joints) in state.joints.iter().enumerate() {
            let (u, v) = joints.curvature(actuator);
            let phi = u.hypot(v);
            if phi > MAX_BEND_RAD {
                let s3 = 3f64.sqrt() * actuator;
                jac[(row, 2 * k)] = (-u / actuator - v / s3) / phi / BEND_SIGMA_RAD;
                jac[(row, 2 * k + 1)] = (-2.0 * v / s3) / phi / BEND_SIGMA_RAD;
            }
            row += 1;
        }
        debug_assert_eq!(row + m, rows, "the Jacobian has the residuals' rows");
        for k in 0..m {
            jac[(row + k, k)] = 1.0 / prior_sigma(k, n, settings);
        }
        jac
    }

    /// Fits the body to `observed` band centres (one entry per band, `None` where not
    /// seen), starting from and regularised towards `start`.
    pub fn fit(
        &self,
        start: &BodyState,
        observed: &[Option<BandObservation>],
        settings: &FitSettings,
    ) -> BodyFit {
        let scratch = std::cell::RefCell::new(self.scratch());
        let eval = |x: &DVector<f64>| {
            let scratch = &mut *scratch.borrow_mut();
            self.residuals(&start.stepped(x), x, observed, settings, scratch)
        };
        let jacobian = |x: &DVector<f64>, r: &DVector<f64>| {
            let scratch = &mut *scratch.borrow_mut();
            self.jacobian(&start.stepped(x), x, observed, settings, scratch, r.len())
        };
        let (x, iterations) = minimise(start.params(), eval, jacobian, settings.iterations);
        let state = start.stepped(&x);
        let pose = state.pose(self.geometry);
        let residuals_px: Vec<Option<f64>> = observed
            .iter()
            .enumerate()
            .map(|(i, obs)| {
                let obs = obs.as_ref()?;
                Some(
                    self.predict_band(&pose, i)
                        .map_or(1e3, |p| (p - obs.centre).norm()),
                )
            })
            .collect();
        let used: Vec<f64> = residuals_px.iter().flatten().copied().collect();
        let rms_px = if used.is_empty() {
            f64::NAN
        } else {
            (used.iter().map(|e| e * e).sum::<f64>() / used.len() as f64).sqrt()
        };
        BodyFit {
            state,
            residuals_px,
            rms_px,
            iterations,
            rest: settings.rest,
        }
    }

    /// Covariance (m²) of each band's fitted neutral-axis point at `state`, fitted to
    /// `observed` with `settings`: the fit's normalised residuals' Jacobian `J` there
    /// gives the parameters' covariance `(JᵀJ)⁻¹` (the bands' errors taken as
    /// [`PIXEL_SIGMA`], their shapes' as [`COV_SIGMA`]), carried to each band's point
    /// through its Jacobian (forward differences). The Jacobian holds the fit's weak
    /// prior towards its start as well ([`FitSettings::prior_scale`]), so a direction
    /// nothing in the image pins is capped at the prior's spread, and the normal
    /// matrix is singular only where something is not a number (then `None`).
    pub fn band_covariances(
        &self,
        state: &BodyState,
        observed: &[Option<BandObservation>],
        settings: &FitSettings,
    ) -> Option<Vec<Matrix3<f64>>> {
        let m = state.params();
        let zero = DVector::zeros(m);
        let mut scratch = self.scratch();
        // Leave the hull's warm start as the tracking left it: this only reports, and
        // the tracking's next fits must not depend on it (see [`reset_warm_start`]).
        let warm = LAST_BASIS.with(|last| last.get());
        let r = self.residuals(state, &zero, observed, settings, &mut scratch);
        let j = self.jacobian(state, &zero, observed, settings, &mut scratch, r.len());
        LAST_BASIS.with(|last| last.set(warm));
        let covariance = (j.transpose() * &j).cholesky()?.inverse();
        let n = self.band_s.len();
        const STEP: f64 = 1e-7;
        let here = state.pose(self.geometry);
        let points: Vec<Point3<f64>> = (0..n).map(|i| self.band_point(&here, i)).collect();
        let mut gradients = vec![DMatrix::<f64>::zeros(3, m); n];
        for k in 0..m {
            let mut x = zero.clone();
            x[k] = STEP;
            let moved = state.stepped(&x).pose(self.geometry);
            for (i, g) in gradients.iter_mut().enumerate() {
                let d = (self.band_point(&moved, i) - points[i]) / STEP;
                g.set_column(k, &d);
            }
        }
        Some(
            gradients
                .iter()
                .map(|g| {
                    let c = g * &covariance * g.transpose();
                    Matrix3::from_fn(|a, b| c[(a, b)])
                })
                .collect(),
        )
    }

    /// The fit's cost (sum of squared normalised residuals, no prior) of `state`.
    pub fn cost(
        &self,
        state: &BodyState,
        observed: &[Option<BandObservation>],
        settings: &FitSettings,
    ) -> f64 {
        self.residuals(
            state,
            &DVector::zeros(state.params()),
            observed,
            settings,
            &mut self.scratch(),
        )
        .norm_squared()
    }

    /// The state whose bands' neutral-axis points are nearest `targets` (m), from
    /// `start` (to recover a known body from its band points).
    pub fn fit_points(&self, start: &BodyState, targets: &[Point3<f64>]) -> BodyState {
        let mut state = start.clone();
        let mut upto = 4.min(targets.len());
        loop {
            let from = state.clone();
            let eval = |x: &DVector<f64>| {
                let pose = from.stepped(x).pose(self.geometry);
                let r: Vec<f64> = targets[..upto]
                    .iter()
                    .enumerate()
                    .flat_map(|(i, t)| {
                        let p = self.band_point(&pose, i);
                        [(p.x - t.x) * 1e3, (p.y - t.y) * 1e3, (p.z - t.z) * 1e3]
                    })
                    .chain(x.iter().map(|v| v * 1e-3))
                    .collect();
                DVector::from_vec(r)
            };
            state = from.stepped(
                &minimise(
                    from.params(),
                    eval,
                    |x, r| numeric_jacobian(&eval, x, r),
                    200,
                )
                .0,
            );
            if upto == targets.len() {
                return state;
            }
            upto = (upto + 3).min(targets.len());
        }
    }

    /// A straight body on the floor through band points seen on the floor: its base at
    /// band `first` extrapolated to s = 0, heading to the next band point.
    pub fn straight_start(&self, points: &[(usize, Point3<f64>)]) -> Option<BodyState> {
        let (&(i0, p0), &(i1, p1)) = (points.first()?, points.get(1)?);
        let mut heading = Vector3::new(p1.x - p0.x, p1.y - p0.y, 0.0);
        if heading.norm() < 1e-9 || i1 <= i0 {
            return None;
        }
        heading.normalize_mut();
        let up = Vector3::z();
        let y = heading.cross(&up);
        let rotation =
            Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[up, y, heading]));
        let base = Point3::new(p0.x, p0.y, self.geometry.radius) - heading * self.band_s[i0];
        Some(BodyState {
            joints: vec![SectionJoints::default(); self.geometry.sections],
            rotation,
            position: base.coords,
            blur_px2: [0.0; 3],
        })
    }

    /// A body lying on the floor along band points seen on the floor: each section
    /// bent in the floor's plane by the turn of the band polyline across it (headings
    /// of the polyline's segments, interpolated in arc length), its base at s = 0.
    pub fn planar_start(&self, points: &[(usize, Point3<f64>)]) -> Option<BodyState> {
        if points.len() < 3 {
            return self.straight_start(points);
        }
        // Heading of each segment, at its mid arc length, unwrapped.
        let mut headings: Vec<(f64, f64)> = Vec::new();
        for pair in points.windows(2) {
            let ((i, p), (j, q)) = (pair[0], pair[1]);
            let d = q - p;
            if d.xy().norm() < 1e-6 || j <= i {
                return self.straight_start(points);
            }
            let mut psi = d.y.atan2(d.x);
            if let Some(&(_, last)) = headings.last() {
                while psi - last > std::f64::consts::PI {
                    psi -= std::f64::consts::TAU;
                }
                while psi - last < -std::f64::consts::PI {
                    psi += std::f64::consts::TAU;
                }
            }
            headings.push(((self.band_s[i] + self.band_s[j]) / 2.0, psi));
        }
        let heading_at = |s: f64| -> f64 {
            let k = headings
                .windows(2)
                .position(|w| s <= w[1].0)
                .unwrap_or(headings.len().saturating_sub(2));
            let (a, b) = (headings[k], headings[(k + 1).min(headings.len() - 1)]);
            if (b.0 - a.0).abs() < 1e-9 {
                return a.1;
            }
            a.1 + (b.1 - a.1) * (s - a.0) / (b.0 - a.0)
        };
        let g = self.geometry;
        let pitch = g.section_length + g.section_gap;
        let joints = (0..g.sections)
            .map(|k| {
                let turn =
                    heading_at(k as f64 * pitch + g.section_length) - heading_at(k as f64 * pitch);
                // Columns (up, heading × up, heading): a left turn bends towards −y.
                SectionJoints::from_curvature(0.0, -turn, g.actuator_radius)
            })
            .collect();
        let psi0 = heading_at(0.0);
        let heading = Vector3::new(psi0.cos(), psi0.sin(), 0.0);
        let up = Vector3::z();
        let rotation = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
            up,
            heading.cross(&up),
            heading,
        ]));
        let mut state = BodyState {
            joints,
            rotation,
            position: Vector3::zeros(),
            blur_px2: [0.0; 3],
        };
        // Place it so that its first seen band lands on that band's floor point.
        let (i0, p0) = points[0];
        let at = self.band_point(&state.pose(g), i0);
        state.position = Vector3::new(p0.x - at.x, p0.y - at.y, g.radius);
        Some(state)
    }

    /// Fits a body to bands seen in one frame with nothing to start from: a straight
    /// body along the first bands, then the bands added a few at a time along the body
    /// (a chain bends into place one section after another).
    pub fn fit_from_scratch(&self, observed: &[Option<BandObservation>]) -> Option<BodyFit> {
        self.fit_from_scratch_with(observed, Search::Full, [0.0; 3])
    }

    /// [`BodyModel::fit_from_scratch`] with as much of the search for other
    /// explanations as `search` asks, from the image blur `blur_px2` (the video's, as
    /// a track has fitted it so far: see [`BodyState::blur_px2`]).
    pub fn fit_from_scratch_with(
        &self,
        observed: &[Option<BandObservation>],
        search: Search,
        blur_px2: [f64; 3],
    ) -> Option<BodyFit> {
        // The bands seen as if on the floor (axis at the skin radius).
        let floor_points: Vec<(usize, Point3<f64>)> = observed
            .iter()
            .enumerate()
            .filter_map(|(i, o)| {
                let p = self
                    .camera
                    .pixel_to_plane(&o.as_ref()?.centre, self.geometry.radius)?;
                Some((i, p))
            })
            .collect();
        let mut state = self.planar_start(&floor_points)?;
        state.blur_px2 = blur_px2;
        let n = observed.len();
        let mut upto = 4;
        loop {
            let subset: Vec<Option<BandObservation>> = observed
                .iter()
                .enumerate()
                .map(|(i, o)| if i < upto { *o } else { None })
                .collect();
            state = self
                .fit(&state, &subset, &FitSettings::from_scratch())
                .state;
            if upto >= n {
                break;
            }
            upto = (upto + 3).min(n);
        }
        // Final polish with everything, restarting the prior from the last fit.
        let fit = self.fit(&state, observed, &HELD);
        let fit = match search {
            Search::Full => {
                let fit = self.best_mirror(fit, observed);
                self.best_lifted(fit, observed)
            }
            Search::Ends => self.best_lifted(fit, observed),
            Search::Quick => fit,
        };
        // A last polish, with more iterations.
        let precise = FitSettings {
            iterations: 30,
            ..HELD
        };
        Some(self.fit(&fit.state, observed, &precise))
    }

    /// `fit` with its cost (default settings), for [`BodyModel::keep_better`].
    fn with_cost(&self, fit: BodyFit, observed: &[Option<BandObservation>]) -> (BodyFit, f64) {
        let cost = self.cost(&fit.state, observed, &FitSettings::default());
        (fit, cost)
    }

    /// Fits from `start` and keeps the result in `best` if it costs less.
    fn keep_better(
        &self,
        best: &mut (BodyFit, f64),
        start: &BodyState,
        observed: &[Option<BandObservation>],
    ) {
        let candidate = self.fit(start, observed, &HELD);
        let cost = self.cost(&candidate.state, observed, &FitSettings::default());
        if cost < best.1 {
            *best = (candidate, cost);
        }
    }

    /// `state` with section `k`'s bend mirrored through the plane of its tangent and
    /// the camera's line of sight: nearly the same image, the bend towards the camera
    /// turned away from it (or back). The first section is mirrored about its tip so
    /// that the rest of the body stays where it is; any other, about its base.
    pub fn mirror_section(&self, state: &BodyState, k: usize) -> BodyState {
        let g = self.geometry;
        let pose = state.pose(g);
        let pitch = g.section_length + g.section_gap;
        let base = pose.frame_at_arc_length(k as f64 * pitch);
        let mid = pose.frame_at_arc_length(k as f64 * pitch + g.section_length / 2.0);
        let t = base.rotation * Vector3::z();
        let d = (self.camera.centre() - mid * Point3::origin()).normalize();
        let across = d - t * d.dot(&t);
        if across.norm() < 1e-9 {
            return state.clone();
        }
        let e = across.normalize();
        let (u, v) = state.joints[k].curvature(g.actuator_radius);
        let bend = base.rotation * Vector3::new(u, v, 0.0);
        let mirrored = base.rotation.inverse() * (bend - e * (2.0 * bend.dot(&e)));
        self.with_bend(state, k, (mirrored.x, mirrored.y))
    }

    /// `state` with section `k` bent by `phi` (rad) in the vertical plane through
    /// its base tangent (towards the floor's "up", or away for a negative `phi`):
    /// from one view a stretch curving sideways and one rising towards the camera
    /// can look alike, and neither is reached from the other by a local fit.
    pub fn lift_section(&self, state: &BodyState, k: usize, phi: f64) -> BodyState {
        let g = self.geometry;
        let base = state
            .pose(g)
            .frame_at_arc_length(k as f64 * (g.section_length + g.section_gap));
        let up = base.rotation.inverse() * Vector3::z();
        let across = up.xy();
        if across.norm() < 1e-9 {
            return state.clone();
        }
        let dir = across.normalize();
        self.with_bend(state, k, (phi * dir.x, phi * dir.y))
    }

    /// `state` with section `k`'s curvature vector set to `(u, v)`; the first
    /// section keeps its tip frame (the rest of the body stays where it is), any
    /// other turns about its base.
    fn with_bend(&self, state: &BodyState, k: usize, (u, v): (f64, f64)) -> BodyState {
        let g = self.geometry;
        let mut out = state.clone();
        out.joints[k] = SectionJoints::from_curvature(u, v, g.actuator_radius);
        if k == 0 {
            // Keep the first section's tip frame: base' = tip · S(q')⁻¹.
            let old = crate::model::kinematics::section_frame(
                state.joints[0],
                1.0,
                g.section_length,
                g.actuator_radius,
            );
            let new = crate::model::kinematics::section_frame(
                out.joints[0],
                1.0,
                g.section_length,
                g.actuator_radius,
            );
            let b = IsometryMatrix3::from_parts(state.position.into(), state.rotation);
            let b_new = b * old * new.inverse();
            out.rotation = b_new.rotation;
            out.position = b_new.translation.vector;
        }
        out
    }

    /// The best of `fit` and the fits from an end section lifted off the floor or
    /// curled towards it ([`BodyModel::lift_section`], [`LIFT_BENDS_RAD`]): the
    /// free ends are what rises. (A middle section bent so would swing the whole
    /// rest of the body.)
    pub fn best_lifted(&self, fit: BodyFit, observed: &[Option<BandObservation>]) -> BodyFit {
        let mut best = self.with_cost(fit, observed);
        let last = self.geometry.sections.saturating_sub(1);
        for k in if last > 0 { vec![0, last] } else { vec![0] } {
            for phi in LIFT_BENDS_RAD.iter().flat_map(|&p| [p, -p]) {
                let state = self.lift_section(&best.0.state, k, phi);
                self.keep_better(&mut best, &state, observed);
            }
        }
        best.0
    }

    /// The best of `fit` and the fits from its mirror images (every subset of
    /// sections mirrored): a single view cannot tell a bend towards the camera from
    /// one away from it except through the bands' shapes and the floor, which the
    /// local fit alone may not reach.
    pub fn best_mirror(&self, fit: BodyFit, observed: &[Option<BandObservation>]) -> BodyFit {
        let n = self.geometry.sections;
        let mut best = self.with_cost(fit, observed);
        for mask in 1u32..(1 << n) {
            let mut state = best.0.state.clone();
            for k in 0..n {
                if mask & (1 << k) != 0 {
                    state = self.mirror_section(&state, k);
                }
            }
            self.keep_better(&mut best, &state, observed);
        }
        best.0
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::camera::CameraPlacement;
    use crate::model::kinematics::base_frame;

    pub fn test_camera(tilt_deg: f64) -> Camera {
        let placement = CameraPlacement {
            tilt: tilt_deg.to_radians(),
            yaw: 0.2,
            fov_horizontal: 60f64.to_radians(),
            target: Point3::new(0.3, 0.2, 0.0),
            distance: 3.0,
        };
        Camera::new(1280, 720, &placement, [0.0; 5])
    }

    pub fn model(tilt_deg: f64) -> BodyModel {
        let g = RobotGeometry::srs4();
        let s: Vec<f64> = (0..13).map(|k| k as f64 * 0.0925).collect();
        BodyModel::new(g, s, 0.02, test_camera(tilt_deg))
    }

    /// A curved, partly lifted body resting on the floor.
    pub fn truth_state(model: &BodyModel) -> BodyState {
        let joints: Vec<SectionJoints> = [(1.2, 1.4), (1.8, -1.6), (0.9, 1.9), (1.5, -1.2)]
            .iter()
            .map(|&(phi, theta)| SectionJoints::from_bend(phi, theta, 0.013))
            .collect();
        let base = base_frame([0.1, -0.2, 0.0, 0.3, 1.5, 0.4]);
        let mut state = BodyState {
            joints,
            rotation: base.rotation,
            position: base.translation.vector,
            blur_px2: [0.0; 3],
        };
        // Put the lowest skin point on the floor.
        let pose = state.pose(model.geometry);
        let heights = crate::model::predict::BodySamples::of(&pose).lowest_heights(&Vector3::z());
        let low = heights.iter().copied().fold(f64::INFINITY, f64::min);
        state.position.z -= low;
        state
    }

    /// The model at `tilt_deg`, its [`truth_state`] laid to rest, and that pose.
    /// The bands of `pose` exactly where the model shows them, those `seen` only,
    /// with their shapes if `shape`.
    fn as_seen(
        model: &BodyModel,
        pose: &RobotPose,
        shape: bool,
        seen: impl Fn(usize) -> bool,
    ) -> Vec<Option<BandObservation>> {
        (0..model.band_s.len())
            .map(|i| {
                let a = model.appearance(pose, i).filter(|_| seen(i))?;
                Some(BandObservation {
                    centre: a.centre,
                    cov: shape.then_some(a.cov),
                })
            })
            .collect()
    }

    fn resting_truth(tilt_deg: f64) -> (BodyModel, BodyState, RobotPose) {
        let model = model(tilt_deg);
        let truth = resting_state(&model, &truth_state(&model));
        let pose = truth.pose(model.geometry);
        (model, truth, pose)
    }

    /// `state` laid to rest on the floor: turned onto the facet of its skin's hull
    /// nearest its centre of mass (rule C), lowest skin point at z = 0.
    pub fn resting_state(model: &BodyModel, state: &BodyState) -> BodyState {
        use crate::model::predict::{hull_facets, lowest_energy_facet, BodySamples};
        let pose = state.pose(model.geometry);
        let facets = hull_facets(&BodySamples::of(&pose)).expect("hull");
        let up = lowest_energy_facet(&facets).expect("a stable facet").inward;
        let tilt = Rotation3::rotation_between(&up, &Vector3::z()).expect("not upside down");
        let mut rested = BodyState {
            joints: state.joints.clone(),
            rotation: tilt * state.rotation,
            position: tilt * state.position,
            blur_px2: state.blur_px2,
        };
        let pose = rested.pose(model.geometry);
        let heights = BodySamples::of(&pose).lowest_heights(&Vector3::z());
        rested.position.z -= heights.iter().copied().fold(f64::INFINITY, f64::min);
        rested
    }

    /// The lower hull's height under a point equals the lowest interpolated height
    /// over all triangles of the points that contain it (brute force).
    #[test]
    fn lower_hull_height_matches_brute_force() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for trial in 0..200 {
            let n = 3 + trial % 25;
            let points: Vec<Point3<f64>> = (0..n)
                .map(|_| {
                    Point3::new(
                        rng.gen_range(-1.0..1.0),
                        rng.gen_range(-1.0..1.0),
                        rng.gen_range(0.0..0.2),
                    )
                })
                .collect();
            let at = Point2::new(rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5));
            let mut best: Option<f64> = None;
            for i in 0..n {
                for j in i + 1..n {
                    for k in j + 1..n {
                        let (a, b, c) = (points[i], points[j], points[k]);
                        let m = nalgebra::Matrix2::new(b.x - a.x, c.x - a.x, b.y - a.y, c.y - a.y);
                        let Some(inv) = m.try_inverse() else { continue };
                        let w = inv * nalgebra::Vector2::new(at.x - a.x, at.y - a.y);
                        let l = [1.0 - w.x - w.y, w.x, w.y];
                        if l.iter().all(|&v| v >= -1e-12) {
                            let z = l[0] * a.z + l[1] * b.z + l[2] * c.z;
                            best = Some(best.map_or(z, |b: f64| b.min(z)));
                        }
                    }
                }
            }
            let got = lower_hull_height(&points, &at);
            match (got, best) {
                (Some(g), Some(b)) => assert!((g - b).abs() < 1e-9, "trial {trial}: {g} vs {b}"),
                (None, None) => {}
                other => panic!("trial {trial}: {other:?}"),
            }
        }
        // Collinear points (a straight body): the height along the line.
        let line: Vec<Point3<f64>> = (0..5)
            .map(|k| Point3::new(k as f64, 0.0, (k as f64 - 2.0).powi(2)))
            .collect();
        let h = lower_hull_height(&line, &Point2::new(2.5, 0.0)).expect("on the line");
        assert!((h - 0.5).abs() < 1e-12, "{h}");
        assert_eq!(lower_hull_height(&line, &Point2::new(2.5, 0.1)), None);
    }

    #[test]
    fn closed_form_appearance_matches_sampling() {
        for tilt in [0.0, 30.0, 60.0] {
            let model = model(tilt);
            let pose = truth_state(&model).pose(model.geometry);
            for i in 0..13 {
                let a = model.appearance(&pose, i).expect("visible");
                let b = model.appearance_sampled(&pose, i).expect("visible");
                // The closed form is a first-order projection of a straight band.
                assert!((a.centre - b.centre).norm() < 0.1, "band {i}: {a:?} {b:?}");
                for k in 0..3 {
                    assert!(
                        (a.cov[k] - b.cov[k]).abs() < 0.06 * b.cov[0].max(b.cov[2]),
                        "band {i}: {a:?} {b:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn levenberg_marquardt_damps_until_a_step_lowers_the_cost() {
        // A residual falling as x grows, but with a kink just ahead: past x = 1e-3 it
        // rises steeply, as a fit's cost does when a step moves the body onto another
        // facet. The Gauss–Newton step (x = 1) and any damped by up to about 900 land
        // past the kink; only the steps damped more lower the cost.
        let kink = 1e-3;
        let eval = |x: &DVector<f64>| {
            let t = x[0];
            DVector::from_element(1, 1.0 - t + 1e4 * (t - kink).max(0.0))
        };
        let jacobian = |x: &DVector<f64>, _: &DVector<f64>| {
            let slope = if x[0] > kink { 1e4 - 1.0 } else { -1.0 };
            DMatrix::from_element(1, 1, slope)
        };
        let (x, _) = minimise(1, eval, jacobian, 5);
        assert!(x[0] > 0.0 && x[0] <= kink * 1.001, "x = {}", x[0]);
        assert!(eval(&x)[0] < 1.0, "no step taken");
    }

    #[test]
    fn a_section_with_no_band_seen_is_not_fitted_coiled() {
        // The last section's bands unseen, the fit started with that section coiled
        // one and a half turns: nothing seen holds it, and the prior is weak, so
        // only the bend's bound uncoils it (measured: without it the coil stays, at
        // 0 px). Uncoiled to the bound, the loop's weight moves the support a little.
        let (model, truth, pose) = resting_truth(30.0);
        let observed = as_seen(&model, &pose, true, |i| i < 10);
        let mut start = truth.clone();
        start.joints[3] = SectionJoints::from_bend(3.0 * std::f64::consts::PI, 0.4, 0.013);
        let settings = FitSettings {
            iterations: 50,
            ..FitSettings::default()
        };
        let fit = model.fit(&start, &observed, &settings);
        let actuator = model.geometry.actuator_radius;
        let (phi, _) = fit.state.joints[3].bend(actuator);
        assert!(
            phi <= MAX_BEND_RAD + 0.05,
            "the last section bent by {phi} rad"
        );
        assert!(
            fit.rms_px < 0.25,
            "the bands seen missed: {} px",
            fit.rms_px
        );
    }

    /// While held, every fit's residuals carry one row per band, seen or not: the
    /// band's move along its line of sight from the held body, over σ; after, none.
    #[test]
    fn held_depths_add_a_row_per_band_and_let_go_after() {
        let (model, truth, pose) = resting_truth(30.0);
        let observed = as_seen(&model, &pose, false, |i| i % 4 != 0);
        let x = DVector::zeros(truth.params());
        let rows = || {
            model
                .residuals(&truth, &x, &observed, &HELD, &mut model.scratch())
                .len()
        };
        let free = rows();
        // Held to the same body moved 3 cm straight up: each band's row is its
        // sight line's share of that move (downwards for the body as it is), over σ.
        let mut above = truth.clone();
        above.position.z += 0.03;
        let r = model.hold_depths(Some(&above), || {
            assert_eq!(rows(), free + 13, "one row per band while held");
            model.residuals(&truth, &x, &observed, &HELD, &mut model.scratch())
        });
        assert_eq!(rows(), free, "no prior rows once let go");
        let eye = model.camera().centre();
        let lifted = above.pose(model.geometry);
        let rows_at = free - x.len() - 4 - model.floor_s.len() - 1;
        for i in 0..13 {
            let last = model.band_point(&lifted, i);
            let sight = (last - eye).normalize();
            let expected = sight.dot(&Vector3::new(0.0, 0.0, -0.03)) / DEPTH_PRIOR_SIGMA_M;
            let got = r[rows_at + i];
            assert!(
                (got - expected).abs() < 1e-9,
                "band {i}: row {got}, expected {expected}"
            );
        }
    }

    #[test]
    fn the_jacobian_is_the_residuals_derivatives() {
        // The Jacobian in closed form against central differences of the residuals
        // themselves, for each kind of fit, away from x = 0 (the rotation vector's
        // right Jacobian) and with the body pressed a little into the floor (the floor
        // constraints active).
        for tilt in [0.0, 30.0] {
            let (model, truth, pose) = resting_truth(tilt);
            let observed: Vec<Option<BandObservation>> = (0..13)
                .map(|i| {
                    let a = model.appearance(&pose, i)?;
                    Some(BandObservation {
                        centre: a.centre + nalgebra::Vector2::new(0.7, -0.4),
                        // One band unseen, one without a trusted shape.
                        cov: (i != 5).then_some(a.cov),
                    })
                    .filter(|_| i != 8)
                })
                .collect();
            let mut start = truth.clone();
            start.position.z -= 0.004;
            // The last section bent beyond its bound (that constraint active too).
            start.joints[3] = SectionJoints::from_bend(MAX_BEND_RAD + 0.3, -1.2, 0.013);
            let m = start.params();
            let mut x = DVector::zeros(m);
            for k in 0..m {
                x[k] = 1e-3 * ((k * 7 % 5) as f64 - 2.0);
            }
            x[m - 6] = 0.2;
            x[m - 5] = -0.1;
            let lowest = FitSettings {
                rest: Rest::Lowest,
                ..FitSettings::default()
            };
            // Free, and held to depths the body is a few centimetres from (the
            // depth prior's rows active).
            let mut held_to = truth.clone();
            held_to.position += Vector3::new(0.01, -0.02, 0.03);
            for held in [None, Some(&held_to)] {
                model.hold_depths(held, || {
                    for settings in [
                        FitSettings::default(),
                        FitSettings::from_scratch(),
                        HELD,
                        lowest,
                    ] {
                        let eval = |x: &DVector<f64>| {
                            model.residuals(
                                &start.stepped(x),
                                x,
                                &observed,
                                &settings,
                                &mut model.scratch(),
                            )
                        };
                        let r0 = eval(&x);
                        let analytic = model.jacobian(
                            &start.stepped(&x),
                            &x,
                            &observed,
                            &settings,
                            &mut model.scratch(),
                            r0.len(),
                        );
                        let floor_active = settings.floor
                            && r0
                                .iter()
                                .skip(r0.len() - m - start.joints.len() - 30)
                                .take(29)
                                .any(|&v| v < 0.0);
                        assert!(r0[r0.len() - m - 1] > 0.0, "the bend's bound not active");
                        assert!(
                            !settings.floor || floor_active,
                            "no floor constraint active"
                        );
                        for k in 0..m {
                            let h = if k + 6 < m { 1e-6 } else { 1e-5 };
                            let (mut up, mut down) = (x.clone(), x.clone());
                            up[k] += h;
                            down[k] -= h;
                            let numeric = (eval(&up) - eval(&down)) / (2.0 * h);
                            let column = analytic.column(k);
                            let scale = numeric.abs().max().max(1.0);
                            let worst = (&numeric - column).abs().max();
                            assert!(
                                worst < 1e-4 * scale,
                                "tilt {tilt}, {settings:?}, held {}, parameter {k}: off by {worst} of {scale}",
                        held.is_some()
                            );
                        }
                    }
                });
            }
        }
    }

    #[test]
    fn fit_finds_the_image_blur_and_keeps_the_body_where_it_is() {
        // The bands' blobs of a known body, each widened by a known blur (more across
        // the image than down it, as 4:2:0 video makes them): fits from the true body
        // with no blur find the blur, and the body stays where it was.
        let blur = [1.0, 0.15, 0.2];
        for tilt in [0.0, 30.0] {
            let (model, truth, pose) = resting_truth(tilt);
            let observed: Vec<Option<BandObservation>> = (0..13)
                .map(|i| {
                    model.appearance(&pose, i).map(|a| BandObservation {
                        centre: a.centre,
                        cov: Some([a.cov[0] + blur[0], a.cov[1] + blur[1], a.cov[2] + blur[2]]),
                    })
                })
                .collect();
            let worst = |state: &BodyState| {
                let fitted = state.pose(model.geometry);
                (0..13)
                    .map(|i| (model.band_point(&fitted, i) - model.band_point(&pose, i)).norm())
                    .fold(0.0, f64::max)
            };
            // Frame after frame of the same image, each fit from the last as the
            // tracker follows a body: the blur's prior lets it move 0.3 px² a frame.
            let mut fit = model.fit(&truth, &observed, &FitSettings::default());
            for _ in 0..15 {
                fit = model.fit(&fit.state, &observed, &FitSettings::default());
            }
            #[allow(clippy::print_stderr)]
            {
                eprintln!(
                    "tilt {tilt}: blur fitted {:.3?} (true {blur:?}), worst band error {:.2} mm",
                    fit.state.blur_px2,
                    worst(&fit.state) * 1e3,
                );
            }
            for (found, truth) in fit.state.blur_px2.iter().zip(blur) {
                assert!(
                    (found - truth).abs() < 0.05,
                    "tilt {tilt}: blur {:?}",
                    fit.state.blur_px2
                );
            }
            assert!(
                worst(&fit.state) < 1e-3,
                "worst band error {} m",
                worst(&fit.state)
            );
        }
    }

    #[test]
    fn fit_recovers_a_lifted_body_from_its_bands() {
        // A body at rest (the default fit), and one tipping over, on its lowest
        // point only (fitted on from the first as the tracker does).
        for (tilt, rest) in [
            (0.0, Rest::Facet),
            (30.0, Rest::Facet),
            (0.0, Rest::Lowest),
            (30.0, Rest::Lowest),
        ] {
            let model = model(tilt);
            let truth = match rest {
                Rest::Facet => resting_state(&model, &truth_state(&model)),
                Rest::Lowest => truth_state(&model),
            };
            let pose = truth.pose(model.geometry);
            let observed: Vec<Option<BandObservation>> = (0..13)
                .map(|i| {
                    model.appearance(&pose, i).map(|a| BandObservation {
                        centre: a.centre,
                        cov: Some(a.cov),
                    })
                })
                .collect();
            let mut fit = model.fit_from_scratch(&observed).expect("fit");
            if rest == Rest::Lowest {
                let settings = FitSettings {
                    rest,
                    iterations: 50,
                    ..FitSettings::default()
                };
                fit = model.fit(&fit.state, &observed, &settings);
            }
            let fitted = fit.state.pose(model.geometry);
            let worst = (0..13)
                .map(|i| (model.band_point(&fitted, i) - model.band_point(&pose, i)).norm())
                .fold(0.0, f64::max);
            let max_z = (0..13)
                .map(|i| model.band_point(&pose, i).z)
                .fold(0.0, f64::max);
            #[allow(clippy::print_stderr)]
            {
                eprintln!(
                    "tilt {tilt}, {rest:?}: rms {:.4} px, worst band error {:.2} mm (highest band {:.0} mm), {} iterations",
                    fit.rms_px,
                    worst * 1e3,
                    max_z * 1e3,
                    fit.iterations
                );
            }
            assert!(fit.rms_px < 0.01, "rms {}", fit.rms_px);
            assert!(worst < 1e-3, "worst band error {worst} m");
        }
    }
}
