//! The floor-to-image homography and the camera behind it (pure Rust, nalgebra).
//!
//! - [`dlt`]: the direct linear transform with Hartley's normalisation (both point sets
//!   moved to their centroid and scaled to mean distance √2), as `cv2.findHomography`
//!   does before its refinement, then de-normalised.
//! - [`refine`]: Levenberg–Marquardt (the `levenberg-marquardt` crate) on the
//!   reprojection error in pixels, the quantity the reported RMS measures.
//! - [`camera_from_homography`]: intrinsics (given, or a focal length from the two
//!   constraints a homography puts on `K⁻ᵀK⁻¹` with the principal point known, as in
//!   Zhang's calibration) and the pose `H ∝ K·[r1 r2 t]`.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn, Matrix3, Point2, Rotation3, Vector3, U9};

use crate::camera::Camera;

/// `H·p` for a point of the plane.
pub fn apply(h: &Matrix3<f64>, p: &Point2<f64>) -> Point2<f64> {
    let v = h * Vector3::new(p.x, p.y, 1.0);
    Point2::new(v.x / v.z, v.y / v.z)
}

fn normaliser(points: &[Point2<f64>]) -> Matrix3<f64> {
    let n = points.len() as f64;
    let c = points
        .iter()
        .fold(nalgebra::Vector2::zeros(), |a, p| a + p.coords)
        / n;
    let mean = points.iter().map(|p| (p.coords - c).norm()).sum::<f64>() / n;
    let s = if mean > 0.0 {
        std::f64::consts::SQRT_2 / mean
    } else {
        1.0
    };
    Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
}

/// The homography taking `src` to `dst` (at least 4 pairs, not degenerate).
pub fn dlt(src: &[Point2<f64>], dst: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    if src.len() < 4 || src.len() != dst.len() {
        return None;
    }
    let (ts, td) = (normaliser(src), normaliser(dst));
    let mut a = DMatrix::<f64>::zeros(2 * src.len(), 9);
    for (i, (p, q)) in src.iter().zip(dst).enumerate() {
        let p = apply(&ts, p);
        let q = apply(&td, q);
        let r = 2 * i;
        a.row_mut(r)
            .copy_from_slice(&[-p.x, -p.y, -1.0, 0.0, 0.0, 0.0, q.x * p.x, q.x * p.y, q.x]);
        a.row_mut(r + 1).copy_from_slice(&[
            0.0,
            0.0,
            0.0,
            -p.x,
            -p.y,
            -1.0,
            q.y * p.x,
            q.y * p.y,
            q.y,
        ]);
    }
    // The null vector of A: the eigenvector of AᵀA with the smallest eigenvalue.
    let ata = a.transpose() * &a;
    let eig = nalgebra::SymmetricEigen::new(ata);
    let (k, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let v = eig.eigenvectors.column(k);
    let hn = Matrix3::from_row_slice(v.as_slice());
    let h = td.try_inverse()? * hn * ts;
    (h[(2, 2)].abs() > 1e-300)
        .then(|| h / h[(2, 2)])
        .filter(|h| h.iter().all(|x| x.is_finite()))
}

struct Reprojection<'a> {
    src: &'a [Point2<f64>],
    dst: &'a [Point2<f64>],
    h: nalgebra::OVector<f64, U9>,
}

impl Reprojection<'_> {
    fn matrix(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(self.h.as_slice())
    }
}

impl LeastSquaresProblem<f64, Dyn, U9> for Reprojection<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U9>;
    type ParameterStorage = Owned<f64, U9>;

    fn set_params(&mut self, p: &nalgebra::OVector<f64, U9>) {
        self.h.copy_from(p);
    }

    fn params(&self) -> nalgebra::OVector<f64, U9> {
        self.h
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let h = self.matrix();
        let mut r = DVector::zeros(2 * self.src.len());
        for (i, (p, q)) in self.src.iter().zip(self.dst).enumerate() {
            let m = apply(&h, p);
            r[2 * i] = m.x - q.x;
            r[2 * i + 1] = m.y - q.y;
        }
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<nalgebra::OMatrix<f64, Dyn, U9>> {
        let h = self.matrix();
        let mut j = nalgebra::OMatrix::<f64, Dyn, U9>::zeros(2 * self.src.len());
        for (i, p) in self.src.iter().enumerate() {
            let x = Vector3::new(p.x, p.y, 1.0);
            let v = h * x;
            let (u, w, z) = (v.x, v.y, v.z);
            for k in 0..3 {
                j[(2 * i, k)] = x[k] / z;
                j[(2 * i, 6 + k)] = -u * x[k] / (z * z);
                j[(2 * i + 1, 3 + k)] = x[k] / z;
                j[(2 * i + 1, 6 + k)] = -w * x[k] / (z * z);
            }
        }
        Some(j)
    }
}

/// Refines `h` (src → dst) by least squares on the distances in `dst`.
pub fn refine(h: &Matrix3<f64>, src: &[Point2<f64>], dst: &[Point2<f64>]) -> Matrix3<f64> {
    let scaled = h / h.norm();
    let problem = Reprojection {
        src,
        dst,
        h: nalgebra::OVector::<f64, U9>::from_row_slice(scaled.transpose().as_slice()),
    };
    let (solved, report) = LevenbergMarquardt::new().minimize(problem);
    let m = solved.matrix();
    if report.termination.was_usage_issue()
        || !m.iter().all(|v| v.is_finite())
        || m[(2, 2)].abs() < 1e-300
    {
        return *h;
    }
    m / m[(2, 2)]
}

/// Distances between `h·src` and `dst`.
pub fn residuals(h: &Matrix3<f64>, src: &[Point2<f64>], dst: &[Point2<f64>]) -> Vec<f64> {
    src.iter()
        .zip(dst)
        .map(|(p, q)| (apply(h, p) - q).norm())
        .collect()
}

/// Where the intrinsics came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FocalSource {
    /// `[camera] focal_px` in `floor.toml`.
    Given,
    /// Estimated from the homography (principal point assumed known).
    Estimated,
}

/// The focal length in pixels implied by `image_from_floor` with square pixels and the
/// principal point `c`, in a frame of `size` (px); `None` when the view is too close
/// to frontal to tell.
pub fn estimate_focal(
    image_from_floor: &Matrix3<f64>,
    c: Point2<f64>,
    size: (u32, u32),
) -> Option<f64> {
    let shift = Matrix3::new(1.0, 0.0, -c.x, 0.0, 1.0, -c.y, 0.0, 0.0, 1.0);
    let h = shift * image_from_floor;
    let h = h / h.norm();
    let (h1, h2) = (h.column(0), h.column(1));
    // With ω = diag(1/f², 1/f², 1): h1ᵀωh2 = 0 and h1ᵀωh1 = h2ᵀωh2, each a·(1/f²) + b = 0.
    let rows = [
        (h1.x * h2.x + h1.y * h2.y, h1.z * h2.z),
        (
            h1.x * h1.x + h1.y * h1.y - h2.x * h2.x - h2.y * h2.y,
            h1.z * h1.z - h2.z * h2.z,
        ),
    ];
    let (num, den) = rows
        .iter()
        .fold((0.0, 0.0), |(n, d), (a, b)| (n - a * b, d + a * a));
    let perspective = (h1.z * h1.z + h2.z * h2.z).sqrt() / (h1.xy().norm() + h2.xy().norm());
    // The perspective in units of half the frame's larger side, so the test does not
    // depend on the resolution: 0.064, i.e. 1e-4 px⁻¹ at 1280 px wide (about 10° of
    // tilt).
    let half_frame = (f64::from(size.0.max(size.1)) / 2.0).max(1.0);
    if den <= 0.0 || perspective * half_frame < 0.064 {
        return None;
    }
    let inv_f2 = num / den;
    (inv_f2 > 0.0).then(|| 1.0 / inv_f2.sqrt())
}

/// The camera of a homography: `H ∝ K·[r1 r2 t]` (floor units in `t`); the sign of
/// the scale is the one that puts `floor_points` (the fitted corners) in front of it.
pub fn camera_from_homography(
    image_from_floor: &Matrix3<f64>,
    k: Matrix3<f64>,
    distortion: [f64; 5],
    size: (u32, u32),
    floor_points: &[Point2<f64>],
) -> Option<Camera> {
    let b = k.try_inverse()? * image_from_floor;
    let (b1, b2, b3) = (
        b.column(0).into_owned(),
        b.column(1).into_owned(),
        b.column(2).into_owned(),
    );
    let mut lambda = 2.0 / (b1.norm() + b2.norm());
    let depth: f64 = floor_points
        .iter()
        .map(|p| (b1 * p.x + b2 * p.y + b3).z)
        .sum();
    if depth * lambda < 0.0 {
        lambda = -lambda;
    }
    let r1 = b1 * lambda;
    let r2 = b2 * lambda;
    let r3 = r1.cross(&r2);
    let m = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        r = -r;
    }
    Some(Camera {
        width: size.0,
        height: size.1,
        k,
        distortion,
        rotation: Rotation3::from_matrix_unchecked(r),
        translation: b3 * lambda,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraPlacement;
    use nalgebra::Point3;

    fn truth() -> Camera {
        let placement = CameraPlacement {
            tilt: 35f64.to_radians(),
            yaw: 0.4,
            fov_horizontal: 60f64.to_radians(),
            target: Point3::new(20.0, -10.0, 0.0),
            distance: 350.0,
        };
        Camera::new(1280, 720, &placement, [0.0; 5])
    }

    fn grid() -> Vec<Point2<f64>> {
        (0..5)
            .flat_map(|i| {
                (0..4).map(move |j| Point2::new(-120.0 + 60.0 * i as f64, -80.0 + 50.0 * j as f64))
            })
            .collect()
    }

    #[test]
    fn dlt_recovers_a_known_homography() {
        let cam = truth();
        let h = cam.image_from_floor(1.0);
        let src = grid();
        let dst: Vec<_> = src.iter().map(|p| apply(&h, p)).collect();
        let est = dlt(&src, &dst).expect("fits");
        let worst = residuals(&est, &src, &dst).into_iter().fold(0.0, f64::max);
        assert!(worst < 1e-6, "{worst} px");
    }

    #[test]
    fn refinement_reaches_the_noise_floor_and_the_camera_comes_back() {
        let cam = truth();
        let h = cam.image_from_floor(1.0);
        let src = grid();
        // Deterministic ±0.3 px perturbations.
        let dst: Vec<_> = src
            .iter()
            .enumerate()
            .map(|(i, p)| {
                apply(&h, p)
                    + nalgebra::Vector2::new(
                        0.3 * (i as f64 * 1.7).sin(),
                        0.3 * (i as f64 * 2.3).cos(),
                    )
            })
            .collect();
        let est = refine(&dlt(&src, &dst).expect("fits"), &src, &dst);
        let rms = (residuals(&est, &src, &dst)
            .iter()
            .map(|r| r * r)
            .sum::<f64>()
            / src.len() as f64)
            .sqrt();
        assert!(rms < 0.3, "RMS {rms} px");
        let exact =
            camera_from_homography(&h, cam.k, [0.0; 5], (1280, 720), &src).expect("a camera");
        assert!((exact.height_above_floor() - cam.height_above_floor()).abs() < 1e-6);
        let f = estimate_focal(&h, Point2::new(cam.k[(0, 2)], cam.k[(1, 2)]), (1280, 720))
            .expect("tilted view");
        assert!(
            (f - cam.k[(0, 0)]).abs() < 1e-6 * f,
            "focal {f} vs {}",
            cam.k[(0, 0)]
        );
    }
}
