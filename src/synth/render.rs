//! What the camera sees: a textured floor with its blocks, and the robot as a shaded
//! tube with coloured bands, through the pinhole camera of [`crate::camera`].
//!
//! - **Floor** (rendered once; the camera does not move): every pixel is back-projected
//!   onto z = 0, 3 × 3 samples per pixel. A carpet of value noise, the blocks (solid
//!   squares, or ArUco markers on a white paper margin), and a smooth illumination
//!   fall-off towards the image corners (uneven lighting).
//! - **Robot** (every frame): the skin tessellated into rings (every 5 mm and at every
//!   band edge, 24 points around), projected through the distorting camera and
//!   rasterised with a depth buffer at 2 × 2 samples per pixel, so the far side of the
//!   tube is hidden. Lambert shading from a light above the floor.
//! - **Sensor**: a global illumination flicker per frame, Gaussian noise per pixel and
//!   channel, optional motion blur (the robot rendered at several instants of the
//!   exposure and averaged). Everything random is seeded by `(seed, frame)`.

use nalgebra::{Point2, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use crate::camera::Camera;
use crate::model::kinematics::RobotPose;

/// Floor samples per pixel along each axis.
const FLOOR_SUPERSAMPLE: usize = 3;
/// Robot samples per pixel along each axis.
const ROBOT_SUPERSAMPLE: usize = 2;
/// Ring spacing of the tessellated skin (m).
const RING_SPACING_M: f64 = 0.005;
/// Points around each ring.
const RING_POINTS: usize = 24;
/// Direction towards the light (normalised at use).
const LIGHT: [f64; 3] = [0.3, -0.4, 1.0];
/// Ambient share of the robot's shading.
const AMBIENT: f64 = 0.35;
/// Colour of the skin between bands (sRGB).
const SKIN: [f64; 3] = [58.0, 58.0, 64.0];
/// Carpet base colour (sRGB).
const CARPET: [f64; 3] = [150.0, 138.0, 122.0];

/// What a block looks like from above.
#[derive(Debug, Clone, PartialEq)]
pub enum BlockLook {
    /// A solid square of one sRGB colour.
    Solid([u8; 3]),
    /// An ArUco marker: `cells × cells` bits (true = white), border included.
    Marker {
        /// Bits row by row from the marker's top edge (+Y side) to the bottom.
        bits: Vec<bool>,
        /// Cells per side, border included.
        cells: usize,
    },
}

/// A block on the floor, in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockShape {
    /// Centre on the floor.
    pub centre: Point2<f64>,
    /// Side of the square (for markers: the outer black square).
    pub size: f64,
    /// Rotation about +Z, counter-clockwise from +X (rad).
    pub angle: f64,
    /// Its look.
    pub look: BlockLook,
}

impl BlockShape {
    /// Corners in the floor plane, counter-clockwise from the (-,-) corner, rotated.
    pub fn corners(&self) -> [Point2<f64>; 4] {
        let h = self.size / 2.0;
        let (s, c) = self.angle.sin_cos();
        [(-h, -h), (h, -h), (h, h), (-h, h)]
            .map(|(x, y)| Point2::new(self.centre.x + c * x - s * y, self.centre.y + s * x + c * y))
    }

    /// Colour at a floor point, if the point is on the block (or its paper margin).
    fn colour_at(&self, p: &Point2<f64>) -> Option<[f64; 3]> {
        let (s, c) = self.angle.sin_cos();
        let d = p - self.centre;
        // Block-local coordinates: x along the block's +X edge, y along its +Y edge.
        let (x, y) = (c * d.x + s * d.y, -s * d.x + c * d.y);
        let h = self.size / 2.0;
        match &self.look {
            BlockLook::Solid(rgb) => (x.abs() <= h && y.abs() <= h).then(|| rgb.map(f64::from)),
            BlockLook::Marker { bits, cells } => {
                let cell = self.size / *cells as f64;
                let margin = h + cell;
                if x.abs() > margin || y.abs() > margin {
                    return None;
                }
                if x.abs() > h || y.abs() > h {
                    return Some([235.0; 3]);
                }
                let col = (((x + h) / cell).floor() as usize).min(cells - 1);
                let row = (((h - y) / cell).floor() as usize).min(cells - 1);
                Some(if bits[row * cells + col] {
                    [235.0; 3]
                } else {
                    [20.0; 3]
                })
            }
        }
    }
}

/// The robot's colours: the skin between bands, and each band `(s_from, s_to, rgb)` (m).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotLook {
    /// Bands along the body.
    pub bands: Vec<(f64, f64, [u8; 3])>,
}

/// Sensor and lighting settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorOptions {
    /// Standard deviation of the pixel noise (8-bit levels).
    pub noise_sigma: f64,
    /// Amplitude of the illumination flicker (fraction of the light).
    pub flicker: f64,
    /// Instants averaged for motion blur (1: none).
    pub blur_samples: usize,
    /// Contrast of the carpet texture (0: uniform floor).
    pub carpet_contrast: f64,
    /// Light fall-off at the image corners (0: even lighting).
    pub vignetting: f64,
    /// Seed of everything random.
    pub seed: u64,
}

/// Renders frames of one trial.
pub struct Renderer {
    camera: Camera,
    look: RobotLook,
    sensor: SensorOptions,
    /// The floor as seen by the camera, linear in sRGB levels, RGB, row-major.
    background: Vec<f32>,
    /// Illumination gain of each pixel (vignetting).
    light: Vec<f32>,
}

impl Renderer {
    /// Renders the floor once and keeps it.
    pub fn new(
        camera: Camera,
        blocks: &[BlockShape],
        look: RobotLook,
        sensor: SensorOptions,
    ) -> Renderer {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut background = vec![0f32; w * h * 3];
        let mut light = vec![1f32; w * h];
        let n = FLOOR_SUPERSAMPLE;
        let centre = Point2::new((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
        let half_diagonal = centre.coords.norm();
        for v in 0..h {
            for u in 0..w {
                let mut sum = [0.0f64; 3];
                for j in 0..n {
                    for i in 0..n {
                        let px = Point2::new(
                            u as f64 - 0.5 + (i as f64 + 0.5) / n as f64,
                            v as f64 - 0.5 + (j as f64 + 0.5) / n as f64,
                        );
                        let colour = match camera.pixel_to_plane(&px, 0.0) {
                            Some(p) => floor_colour(
                                &Point2::new(p.x, p.y),
                                blocks,
                                sensor.carpet_contrast,
                                sensor.seed,
                            ),
                            None => [90.0, 90.0, 95.0],
                        };
                        for c in 0..3 {
                            sum[c] += colour[c];
                        }
                    }
                }
                let k = (v * w + u) * 3;
                for c in 0..3 {
                    background[k + c] = (sum[c] / (n * n) as f64) as f32;
                }
                let r = (Point2::new(u as f64, v as f64) - centre).norm() / half_diagonal;
                light[v * w + u] = (1.0 - sensor.vignetting * r * r) as f32;
            }
        }
        Renderer {
            camera,
            look,
            sensor,
            background,
            light,
        }
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Renders frame `index`: the robot at each of `poses` (one per motion-blur instant,
    /// averaged), on the floor, with flicker and noise. Returns BGR bytes, row-major.
    pub fn render(&self, poses: &[RobotPose], index: u64) -> Vec<u8> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let mut linear = vec![0f32; w * h * 3];
        if poses.is_empty() {
            linear.copy_from_slice(&self.background);
        }
        for pose in poses {
            let layer = self.robot_layer(pose);
            for (acc, v) in linear.iter_mut().zip(&layer) {
                *acc += v / poses.len() as f32;
            }
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
            self.sensor.seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let flicker = 1.0
            + self.sensor.flicker
                * (0.7 * (index as f64 * 0.37).sin() + 0.3 * rng.gen_range(-1.0..1.0));
        let noise = Normal::new(0.0, self.sensor.noise_sigma.max(0.0))
            .unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero noise"));
        let mut out = vec![0u8; w * h * 3];
        for p in 0..w * h {
            let gain = flicker as f32 * self.light[p];
            for c in 0..3 {
                let mut value = linear[p * 3 + c] * gain;
                if self.sensor.noise_sigma > 0.0 {
                    value += noise.sample(&mut rng) as f32;
                }
                // RGB → BGR for OpenCV.
                out[p * 3 + (2 - c)] = value.round().clamp(0.0, 255.0) as u8;
            }
        }
        out
    }

    /// The floor with the robot drawn on it, RGB levels (no flicker, no noise).
    fn robot_layer(&self, pose: &RobotPose) -> Vec<f32> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let s = ROBOT_SUPERSAMPLE;
        let (sw, sh) = (w * s, h * s);
        let mesh = self.tessellate(pose);
        let mut depth = vec![f32::INFINITY; sw * sh];
        let mut colour = vec![[0f32; 3]; sw * sh];
        let scale = s as f64;
        for tri in &mesh {
            // Supersampled pixel coordinates: sample (i, j) sits at ((i + 0.5)/s - 0.5).
            let p: [Point2<f64>; 3] = tri
                .pixels
                .map(|q| Point2::new((q.x + 0.5) * scale - 0.5, (q.y + 0.5) * scale - 0.5));
            let area = edge(&p[0], &p[1], &p[2]);
            if area.abs() < 1e-12 {
                continue;
            }
            let (lo, hi) = bounds(&p);
            if hi.x < 0.0 || hi.y < 0.0 {
                continue;
            }
            let (min_x, min_y) = (
                lo.x.floor().max(0.0) as usize,
                lo.y.floor().max(0.0) as usize,
            );
            let max_x = hi.x.ceil().min(sw as f64 - 1.0);
            let max_y = hi.y.ceil().min(sh as f64 - 1.0);
            for y in min_y..=max_y as usize {
                for x in min_x..=max_x as usize {
                    let q = Point2::new(x as f64, y as f64);
                    let w0 = edge(&p[1], &p[2], &q) / area;
                    let w1 = edge(&p[2], &p[0], &q) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                        continue;
                    }
                    let z = (w0 * tri.depth[0] + w1 * tri.depth[1] + w2 * tri.depth[2]) as f32;
                    let k = y * sw + x;
                    if z < depth[k] {
                        depth[k] = z;
                        let shade =
                            (w0 * tri.shade[0] + w1 * tri.shade[1] + w2 * tri.shade[2]) as f32;
                        colour[k] = tri.albedo.map(|a| a as f32 * shade);
                    }
                }
            }
        }
        let mut out = self.background.clone();
        for v in 0..h {
            for u in 0..w {
                let mut sum = [0f32; 3];
                let mut covered = 0;
                for j in 0..s {
                    for i in 0..s {
                        let k = (v * s + j) * sw + u * s + i;
                        if depth[k].is_finite() {
                            covered += 1;
                            for c in 0..3 {
                                sum[c] += colour[k][c];
                            }
                        }
                    }
                }
                if covered > 0 {
                    let n = (s * s) as f32;
                    let b = (v * w + u) * 3;
                    for c in 0..3 {
                        out[b + c] = (sum[c] + out[b + c] * (n - covered as f32)) / n;
                    }
                }
            }
        }
        out
    }

    fn tessellate(&self, pose: &RobotPose) -> Vec<Triangle> {
        let length = pose.geometry().total_length();
        let radius = pose.geometry().radius;
        let mut rings: Vec<f64> = (0..=((length / RING_SPACING_M).ceil() as usize))
            .map(|k| (k as f64 * RING_SPACING_M).min(length))
            .collect();
        for &(a, b, _) in &self.look.bands {
            rings.push(a.clamp(0.0, length));
            rings.push(b.clamp(0.0, length));
        }
        rings.sort_by(f64::total_cmp);
        rings.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        let light = Vector3::from(LIGHT).normalize();
        let vertex = |p: Point3<f64>, n: Vector3<f64>| -> Option<Vertex> {
            let cam = self.camera.to_camera(&p);
            let pixel = self.camera.project_camera(&cam)?;
            Some(Vertex {
                pixel,
                depth: cam.z,
                shade: AMBIENT + (1.0 - AMBIENT) * n.dot(&light).max(0.0),
            })
        };
        let ring_vertices: Vec<Vec<Option<Vertex>>> = rings
            .iter()
            .map(|&s| {
                let f = pose.frame_at_arc_length(s);
                let (e1, e2) = (f.rotation * Vector3::x(), f.rotation * Vector3::y());
                let c = f * Point3::origin();
                (0..RING_POINTS)
                    .map(|j| {
                        let sigma = std::f64::consts::TAU * j as f64 / RING_POINTS as f64;
                        let n = sigma.cos() * e1 + sigma.sin() * e2;
                        vertex(c + n * radius, n)
                    })
                    .collect()
            })
            .collect();
        let mut tris = Vec::with_capacity(rings.len() * RING_POINTS * 2 + 2 * RING_POINTS);
        for (r, pair) in ring_vertices.windows(2).enumerate() {
            let albedo = self.albedo_at((rings[r] + rings[r + 1]) / 2.0);
            for j in 0..RING_POINTS {
                let k = (j + 1) % RING_POINTS;
                let quad = [&pair[0][j], &pair[0][k], &pair[1][k], &pair[1][j]];
                if let [Some(a), Some(b), Some(c), Some(d)] = quad {
                    tris.push(Triangle::new([a, b, c], albedo));
                    tris.push(Triangle::new([a, c, d], albedo));
                }
            }
        }
        // End caps.
        for (&s, ring, sign) in [
            (&rings[0], &ring_vertices[0], -1.0),
            (
                &rings[rings.len() - 1],
                &ring_vertices[rings.len() - 1],
                1.0,
            ),
        ] {
            let f = pose.frame_at_arc_length(s);
            let axis = f.rotation * Vector3::z() * sign;
            let Some(centre) = vertex(f * Point3::origin(), axis) else {
                continue;
            };
            let albedo = self.albedo_at(s);
            for j in 0..RING_POINTS {
                if let (Some(a), Some(b)) = (&ring[j], &ring[(j + 1) % RING_POINTS]) {
                    let cap = Vertex {
                        shade: centre.shade,
                        ..*a
                    };
                    let cap_b = Vertex {
                        shade: centre.shade,
                        ..*b
                    };
                    tris.push(Triangle::new([&centre, &cap, &cap_b], albedo));
                }
            }
        }
        tris
    }

    fn albedo_at(&self, s: f64) -> [f64; 3] {
        self.look
            .bands
            .iter()
            .find(|(a, b, _)| s >= *a && s <= *b)
            .map(|(_, _, rgb)| rgb.map(f64::from))
            .unwrap_or(SKIN)
    }
}

#[derive(Debug, Clone, Copy)]
struct Vertex {
    pixel: Point2<f64>,
    depth: f64,
    shade: f64,
}

struct Triangle {
    pixels: [Point2<f64>; 3],
    depth: [f64; 3],
    shade: [f64; 3],
    albedo: [f64; 3],
}

impl Triangle {
    fn new(v: [&Vertex; 3], albedo: [f64; 3]) -> Triangle {
        Triangle {
            pixels: v.map(|x| x.pixel),
            depth: v.map(|x| x.depth),
            shade: v.map(|x| x.shade),
            albedo,
        }
    }
}

/// Corner-wise minimum and maximum of some points.
fn bounds(points: &[Point2<f64>]) -> (Point2<f64>, Point2<f64>) {
    points.iter().fold(
        (
            Point2::new(f64::INFINITY, f64::INFINITY),
            Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        ),
        |(lo, hi), q| {
            (
                Point2::new(lo.x.min(q.x), lo.y.min(q.y)),
                Point2::new(hi.x.max(q.x), hi.y.max(q.y)),
            )
        },
    )
}

fn edge(a: &Point2<f64>, b: &Point2<f64>, c: &Point2<f64>) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// Colour of the floor at a point: the topmost block there, else the carpet.
fn floor_colour(p: &Point2<f64>, blocks: &[BlockShape], contrast: f64, seed: u64) -> [f64; 3] {
    if let Some(c) = blocks.iter().rev().find_map(|b| b.colour_at(p)) {
        return c;
    }
    let coarse = value_noise(p.x / 0.04, p.y / 0.04, seed);
    let fine = value_noise(p.x / 0.006, p.y / 0.006, seed.wrapping_add(1));
    let gain = 1.0 + contrast * (0.6 * (coarse - 0.5) + 0.4 * (fine - 0.5));
    CARPET.map(|c| c * gain)
}

/// Smooth value noise in [0, 1] on the unit lattice.
fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (xi, yi) = (x.floor(), y.floor());
    let (fx, fy) = (x - xi, y - yi);
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (smooth(fx), smooth(fy));
    let corner =
        |dx: f64, dy: f64| lattice_hash(xi as i64 + dx as i64, yi as i64 + dy as i64, seed);
    let top = corner(0.0, 0.0) * (1.0 - sx) + corner(1.0, 0.0) * sx;
    let bottom = corner(0.0, 1.0) * (1.0 - sx) + corner(1.0, 1.0) * sx;
    top * (1.0 - sy) + bottom * sy
}

fn lattice_hash(x: i64, y: i64, seed: u64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed;
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
#[allow(clippy::print_stderr)] // the tests report their figures (`--nocapture`)
mod tests {
    //! The renderer against its own camera: projected truth lands on what is drawn.
    use super::*;
    use crate::camera::CameraPlacement;
    use crate::model::kinematics::{base_frame, RobotGeometry, SectionJoints};

    fn camera() -> Camera {
        let placement = CameraPlacement {
            tilt: 30f64.to_radians(),
            yaw: 0.2,
            fov_horizontal: 50f64.to_radians(),
            target: Point3::origin(),
            distance: 2.0,
        };
        Camera::new(640, 360, &placement, [-0.05, 0.01, 0.0, 0.0, 0.0])
    }

    fn clean(seed: u64) -> SensorOptions {
        SensorOptions {
            noise_sigma: 0.0,
            flicker: 0.0,
            blur_samples: 1,
            carpet_contrast: 0.0,
            vignetting: 0.0,
            seed,
        }
    }

    fn blocks() -> Vec<BlockShape> {
        [
            (-0.5, 0.3, 0.2),
            (0.45, -0.25, 0.9),
            (0.1, 0.5, 0.0),
            (-0.3, -0.4, 1.3),
        ]
        .iter()
        .map(|&(x, y, a)| BlockShape {
            centre: Point2::new(x, y),
            size: 0.1,
            angle: a,
            look: BlockLook::Solid([30, 75, 210]),
        })
        .collect()
    }

    fn bands() -> RobotLook {
        RobotLook {
            bands: (0..13)
                .map(|k| {
                    (
                        k as f64 * 0.0925 - 0.01,
                        k as f64 * 0.0925 + 0.01,
                        [242, 194, 0],
                    )
                })
                .collect(),
        }
    }

    fn lying_robot() -> RobotPose {
        // Straight, along +X, resting on the floor (axis at z = ρ).
        let g = RobotGeometry::srs4();
        RobotPose::new(
            g,
            &[SectionJoints::default(); 4],
            base_frame([-0.55, 0.05, g.radius, 0.0, std::f64::consts::FRAC_PI_2, 0.0]),
        )
    }

    /// Centroid of `weight(pixel)` over a window.
    fn centroid(
        width: usize,
        window: (usize, usize, usize, usize),
        weight: impl Fn(usize) -> f64,
    ) -> Point2<f64> {
        let (x0, y0, x1, y1) = window;
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let w = weight((y * width + x) * 3).max(0.0);
                sx += w * x as f64;
                sy += w * y as f64;
                sw += w;
            }
        }
        Point2::new(sx / sw, sy / sw)
    }

    fn polygon_centroid(p: &[Point2<f64>]) -> Point2<f64> {
        let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
        for i in 0..p.len() {
            let (q, r) = (p[i], p[(i + 1) % p.len()]);
            let cross = q.x * r.y - r.x * q.y;
            a += cross;
            cx += (q.x + r.x) * cross;
            cy += (q.y + r.y) * cross;
        }
        Point2::new(cx / (3.0 * a), cy / (3.0 * a))
    }

    #[test]
    fn blocks_land_where_the_camera_projects_them() {
        let cam = camera();
        let renderer = Renderer::new(cam.clone(), &blocks(), bands(), clean(1));
        let img = renderer.render(&[], 0);
        let carpet = CARPET;
        let block = [30.0, 75.0, 210.0];
        let diff: Vec<f64> = (0..3).map(|c| block[c] - carpet[c]).collect();
        let norm2: f64 = diff.iter().map(|d| d * d).sum();
        let mut worst: f64 = 0.0;
        for b in blocks() {
            let corners: Vec<Point2<f64>> = b
                .corners()
                .iter()
                .map(|c| cam.project(&Point3::new(c.x, c.y, 0.0)).expect("visible"))
                .collect();
            let expected = polygon_centroid(&corners);
            let (lo, hi) = bounds(&corners);
            let window = (
                lo.x.floor() as usize - 2,
                lo.y.floor() as usize - 2,
                hi.x.ceil() as usize + 2,
                hi.y.ceil() as usize + 2,
            );
            let got = centroid(640, window, |k| {
                // BGR bytes → coverage of the block colour over the carpet.
                let rgb = [img[k + 2] as f64, img[k + 1] as f64, img[k] as f64];
                (0..3).map(|c| (rgb[c] - carpet[c]) * diff[c]).sum::<f64>() / norm2
            });
            worst = worst.max((got - expected).norm());
        }
        // Distortion bends the edges slightly, so the drawn area's centroid is not
        // exactly the straight quad's: a few hundredths of a pixel here.
        eprintln!("block centroid vs projected quad: {worst:.3} px");
        assert!(worst < 0.1, "block centres off by {worst} px");
    }

    #[test]
    fn bands_land_on_the_projected_body() {
        let cam = camera();
        let pose = lying_robot();
        let with = Renderer::new(cam.clone(), &[], bands(), clean(1))
            .render(std::slice::from_ref(&pose), 0);
        let mut worst: f64 = 0.0;
        for k in [1usize, 6, 11] {
            let mut look = bands();
            look.bands.remove(k);
            let without = Renderer::new(cam.clone(), &[], look, clean(1))
                .render(std::slice::from_ref(&pose), 0);
            let s = k as f64 * 0.0925;
            let axis = pose.frame_at_arc_length(s) * Point3::origin();
            let expected = cam.project(&axis).expect("visible");
            let (cx, cy) = (expected.x as usize, expected.y as usize);
            let got = centroid(640, (cx - 15, cy - 15, cx + 15, cy + 15), |i| {
                (0..3)
                    .map(|c| (with[i + c] as f64 - without[i + c] as f64).abs())
                    .sum()
            });
            worst = worst.max((got - expected).norm());
        }
        // The camera sees the near half of the tube, so a band's drawn centre sits
        // above its axis point by up to the projected radius (about 5 px here).
        let rho_px = cam.k[(0, 0)] * 0.02 / 2.0;
        assert!(
            worst < rho_px,
            "band centres {worst} px from their axis points (radius {rho_px} px)"
        );
        eprintln!(
            "band centroid vs projected axis point: {worst:.2} px (tube radius {rho_px:.1} px)"
        );
    }

    #[test]
    fn same_seed_same_frame_other_seed_other_noise() {
        let cam = camera();
        let noisy = |seed| SensorOptions {
            noise_sigma: 2.0,
            flicker: 0.02,
            ..clean(seed)
        };
        let pose = lying_robot();
        let a = Renderer::new(cam.clone(), &blocks(), bands(), noisy(7));
        let b = Renderer::new(cam.clone(), &blocks(), bands(), noisy(7));
        let c = Renderer::new(cam, &blocks(), bands(), noisy(8));
        let frame_a = a.render(std::slice::from_ref(&pose), 3);
        assert_eq!(frame_a, b.render(std::slice::from_ref(&pose), 3));
        assert_ne!(frame_a, c.render(std::slice::from_ref(&pose), 3));
        assert_ne!(
            frame_a,
            a.render(std::slice::from_ref(&pose), 4),
            "each frame has its own noise"
        );
    }
}
