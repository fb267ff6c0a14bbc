//! A pinhole camera with OpenCV's lens distortion model, looking at the floor.
//!
//! Conventions are OpenCV's: the camera frame has x right, y down and z forward; pixel
//! centres are at integer coordinates; the distortion coefficients are
//! `(k1, k2, p1, p2, k3)`. `rotation` and `translation` map world points into the
//! camera frame: `p_cam = R·p_world + t`. World lengths are metres here; reports
//! convert them to the floor file's units.

use nalgebra::{Matrix3, Point2, Point3, Rotation3, Vector3};

/// Iterations of the fixed-point undistortion (converges far below 1e-6 px for the
/// moderate distortion of a lab camera).
const UNDISTORT_ITERATIONS: usize = 20;

/// Where the camera is and how it is pointed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPlacement {
    /// Angle of the optical axis from straight down (rad): 0 looks vertically down.
    pub tilt: f64,
    /// Direction the camera faces, about +Z (rad): 0 faces +Y, with image right = +X.
    pub yaw: f64,
    /// Horizontal field of view (rad).
    pub fov_horizontal: f64,
    /// The floor point the optical axis passes through.
    pub target: Point3<f64>,
    /// Distance from the camera centre to the target along the optical axis.
    pub distance: f64,
}

/// A calibrated camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Intrinsics `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`.
    pub k: Matrix3<f64>,
    /// Distortion `(k1, k2, p1, p2, k3)`.
    pub distortion: [f64; 5],
    /// World → camera rotation.
    pub rotation: Rotation3<f64>,
    /// World → camera translation (metres).
    pub translation: Vector3<f64>,
}

impl Camera {
    /// A camera of `width × height` pixels placed by `placement`.
    pub fn new(
        width: u32,
        height: u32,
        placement: &CameraPlacement,
        distortion: [f64; 5],
    ) -> Camera {
        let fx = (width as f64 / 2.0) / (placement.fov_horizontal / 2.0).tan();
        let k = Matrix3::new(
            fx,
            0.0,
            (width as f64 - 1.0) / 2.0,
            0.0,
            fx,
            (height as f64 - 1.0) / 2.0,
            0.0,
            0.0,
            1.0,
        );
        let (st, ct) = placement.tilt.sin_cos();
        let (sy, cy) = placement.yaw.sin_cos();
        let forward = Vector3::new(-st * sy, st * cy, -ct);
        let right = Vector3::new(cy, sy, 0.0);
        let down = forward.cross(&right);
        let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[
            right.transpose(),
            down.transpose(),
            forward.transpose(),
        ]));
        let centre = placement.target - forward * placement.distance;
        let translation = -(rotation * centre.coords);
        Camera {
            width,
            height,
            k,
            distortion,
            rotation,
            translation,
        }
    }

    /// The camera centre in the world.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(-(self.rotation.inverse() * self.translation))
    }

    /// Height of the camera centre above the floor.
    pub fn height_above_floor(&self) -> f64 {
        self.centre().z
    }

    /// A world point in the camera frame.
    pub fn to_camera(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.rotation * p.coords + self.translation
    }

    /// Applies the distortion to normalised coordinates.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Removes the distortion from normalised coordinates (fixed-point iteration, as
    /// OpenCV's `undistortPoints`).
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        if self.distortion.iter().all(|&c| c == 0.0) {
            return (xd, yd);
        }
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..UNDISTORT_ITERATIONS {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            x = (xd - dx) / radial;
            y = (yd - dy) / radial;
        }
        (x, y)
    }

    /// Projects a point in the camera frame to pixels; `None` behind the camera.
    pub fn project_camera(&self, p: &Vector3<f64>) -> Option<Point2<f64>> {
        if p.z <= 1e-9 {
            return None;
        }
        let (x, y) = self.distort(p.x / p.z, p.y / p.z);
        Some(Point2::new(
            self.k[(0, 0)] * x + self.k[(0, 2)],
            self.k[(1, 1)] * y + self.k[(1, 2)],
        ))
    }

    /// Projects a world point to pixels; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        self.project_camera(&self.to_camera(p))
    }

    /// The unit ray through a pixel, in world coordinates (from [`Camera::centre`]).
    pub fn ray(&self, pixel: &Point2<f64>) -> Vector3<f64> {
        let xd = (pixel.x - self.k[(0, 2)]) / self.k[(0, 0)];
        let yd = (pixel.y - self.k[(1, 2)]) / self.k[(1, 1)];
        let (x, y) = self.undistort(xd, yd);
        (self.rotation.inverse() * Vector3::new(x, y, 1.0)).normalize()
    }

    /// Where the ray through `pixel` meets the plane z = h; `None` if it never does.
    pub fn pixel_to_plane(&self, pixel: &Point2<f64>, h: f64) -> Option<Point3<f64>> {
        let c = self.centre();
        let d = self.ray(pixel);
        if d.z.abs() < 1e-12 {
            return None;
        }
        let s = (h - c.z) / d.z;
        (s > 0.0).then(|| c + d * s)
    }

    /// The homography from floor points (z = 0, in `metres_per_unit` units) to
    /// undistorted pixels: `K·[r1 r2 t]` with the unit scale folded in.
    pub fn image_from_floor(&self, metres_per_unit: f64) -> Matrix3<f64> {
        let r = self.rotation.matrix();
        let m = Matrix3::from_columns(&[
            r.column(0) * metres_per_unit,
            r.column(1) * metres_per_unit,
            self.translation,
        ]);
        let h = self.k * m;
        h / h[(2, 2)]
    }
}

/// The distance at which a camera placed by `placement` (with any distance) sees all
/// of `points` with `margin` pixels to spare; found by bisection.
pub fn fit_distance(
    width: u32,
    height: u32,
    placement: &CameraPlacement,
    points: &[Point3<f64>],
    margin: f64,
) -> f64 {
    let fits = |distance: f64| {
        let camera = Camera::new(
            width,
            height,
            &CameraPlacement {
                distance,
                ..*placement
            },
            [0.0; 5],
        );
        points.iter().all(|p| {
            camera.project(p).is_some_and(|q| {
                q.x >= margin
                    && q.y >= margin
                    && q.x <= width as f64 - 1.0 - margin
                    && q.y <= height as f64 - 1.0 - margin
            })
        })
    };
    let (mut lo, mut hi) = (0.1, 0.2);
    while !fits(hi) && hi < 1e4 {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = (lo + hi) / 2.0;
        if fits(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(tilt_deg: f64, distortion: [f64; 5]) -> Camera {
        let placement = CameraPlacement {
            tilt: tilt_deg.to_radians(),
            yaw: 0.3,
            fov_horizontal: 60f64.to_radians(),
            target: Point3::new(0.1, -0.2, 0.0),
            distance: 3.0,
        };
        Camera::new(1280, 720, &placement, distortion)
    }

    #[test]
    fn target_projects_to_the_image_centre() {
        let cam = camera(35.0, [0.0; 5]);
        let p = cam.project(&Point3::new(0.1, -0.2, 0.0)).expect("in front");
        assert!(
            (p.x - 639.5).abs() < 1e-9 && (p.y - 359.5).abs() < 1e-9,
            "{p:?}"
        );
        assert!((cam.height_above_floor() - 3.0 * 35f64.to_radians().cos()).abs() < 1e-12);
    }

    #[test]
    fn rays_invert_projection_with_distortion() {
        let cam = camera(40.0, [-0.12, 0.03, 0.001, -0.0005, 0.0]);
        for p in [
            Point3::new(0.5, 0.4, 0.0),
            Point3::new(-1.0, 0.2, 0.04),
            Point3::new(0.0, 1.0, 0.3),
        ] {
            let pixel = cam.project(&p).expect("in front");
            let back = cam.pixel_to_plane(&pixel, p.z).expect("hits the plane");
            assert!((back - p).norm() < 1e-9, "{p:?} -> {pixel:?} -> {back:?}");
        }
    }

    #[test]
    fn homography_matches_projection_without_distortion() {
        let cam = camera(25.0, [0.0; 5]);
        let h = cam.image_from_floor(0.01); // floor in cm
        let p = Point3::new(0.73, -0.41, 0.0);
        let q = cam.project(&p).expect("in front");
        let v = h * Vector3::new(73.0, -41.0, 1.0);
        assert!((v.x / v.z - q.x).abs() < 1e-9 && (v.y / v.z - q.y).abs() < 1e-9);
    }

    #[test]
    fn straight_down_camera_sees_plus_y_up() {
        let placement = CameraPlacement {
            tilt: 0.0,
            yaw: 0.0,
            fov_horizontal: 1.0,
            target: Point3::origin(),
            distance: 2.0,
        };
        let cam = Camera::new(100, 100, &placement, [0.0; 5]);
        let a = cam.project(&Point3::new(0.1, 0.0, 0.0)).expect("visible");
        let b = cam.project(&Point3::new(0.0, 0.1, 0.0)).expect("visible");
        assert!(
            a.x > 49.5 && (a.y - 49.5).abs() < 1e-9,
            "+X is to the right"
        );
        assert!(
            b.y < 49.5 && (b.x - 49.5).abs() < 1e-9,
            "+Y is up in the image"
        );
    }
}
