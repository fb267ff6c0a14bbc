//! Synthetic trials with exact ground truth: `srs-track synth`.
//!
//! A simulated trial filmed the way a lab camera would film it, and everything that
//! happened written down: the robot's bands and contacts per frame (`truth.csv`, and
//! the contact count of every frame in `truth_contacts.csv`), the
//! true velocity and the camera (`truth.json`), and the `floor.toml` / `robot.toml`
//! the tool needs to analyse the clip.
//!
//! - [`locomotion`]: the gait model's shapes resting on the floor, moved by contacts
//!   that do not slip.
//! - [`crate::camera`]: the pinhole camera with lens distortion.
//! - [`render`]: floor, blocks, robot, sensor effects.

pub mod locomotion;
pub mod render;

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::path::Path;

use nalgebra::{Matrix3, Point2, Point3, Translation3};
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::camera::{fit_distance, Camera, CameraPlacement};
use crate::config::{
    BlockKind, BlockSpec, BlockType, CameraSpec, FloorLayout, Rgb, RobotSpec, Units,
};
use crate::error::{Error, Result};
use crate::model::gaits::Gait;
use crate::model::predict::{self, DEFAULT_TOLERANCE_M};
use crate::report::{create_out_dir, temporary_path, write_atomic, write_error};
use crate::video::{Codec, Frame, FrameSink};
use locomotion::{
    cycle_velocity, frame_truth, simulate, FrameTruth, JointTrajectory, LocomotionOptions,
};
use render::{BlockLook, BlockShape, Renderer, RobotLook, SensorOptions};

/// Colour of the colour blocks (sRGB), as PRODUCT.md's example.
pub const BLOCK_COLOUR: &str = "#1e4bd2";
/// The ArUco dictionary of synthetic marker floors.
pub const BLOCK_DICTIONARY: &str = "DICT_4X4_50";
/// Smallest floor area that holds the blocks and is kept in view (m); a longer trial
/// gets a floor that holds its whole path with [`FLOOR_MARGIN_M`] to spare.
pub const FLOOR_SIZE_M: [f64; 2] = [3.0, 2.0];
/// Floor beyond the robot's path on every side (m).
pub const FLOOR_MARGIN_M: f64 = 0.6;
/// Minimum distance between block centres (m).
const BLOCK_SPACING_M: f64 = 0.35;
/// Clearance between a block and the robot's path (m).
const BLOCK_CLEARANCE_M: f64 = 0.05;

/// Everything `srs-track synth` can be told.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    /// The gait.
    pub gait: Gait,
    /// Gait frequency (Hz).
    pub freq_hz: f64,
    /// Clip length (s).
    pub duration_s: f64,
    /// Frame rate (frames/s).
    pub fps: f64,
    /// Seed of the layout, the noise and the IK starts.
    pub seed: u64,
    /// Frame width (px).
    pub width: u32,
    /// Frame height (px).
    pub height: u32,
    /// Camera tilt from straight down (degrees).
    pub tilt_deg: f64,
    /// Camera heading about +Z (degrees).
    pub yaw_deg: f64,
    /// Horizontal field of view (degrees).
    pub fov_deg: f64,
    /// Camera height above the floor (m); default: as low as sees the whole floor.
    pub camera_height_m: Option<f64>,
    /// Radial distortion k1, k2.
    pub distortion: [f64; 2],
    /// Pixel noise σ (8-bit levels).
    pub noise: f64,
    /// Illumination flicker amplitude (fraction).
    pub flicker: f64,
    /// Motion-blur instants per frame (1: none).
    pub blur: usize,
    /// Slip fraction in [0, 1].
    pub slip: f64,
    /// Colour squares or ArUco markers.
    pub blocks: BlockType,
    /// Number of blocks.
    pub block_count: usize,
    /// Units of the written floor file and truth.
    pub floor_units: Units,
    /// Video codec.
    pub codec: Codec,
    /// Simulation steps per frame.
    pub substeps: usize,
    /// IK instants per gait period.
    pub model_steps: usize,
}

impl SynthOptions {
    /// A realistic trial like the paper's for `gait`: 1 Hz sidewinding or 0.5 Hz helical
    /// rolling, 12 s at 30 fps, 1280 × 720, a floor of at least 3 m × 2 m with 10
    /// blocks, and the slip of [`default_slip`].
    pub fn new(gait: Gait) -> SynthOptions {
        SynthOptions {
            gait,
            freq_hz: match gait {
                Gait::Sidewinding(_) => 1.0,
                Gait::HelicalRolling(_) => 0.5,
            },
            duration_s: 12.0,
            fps: 30.0,
            seed: 1,
            width: 1280,
            height: 720,
            tilt_deg: 30.0,
            yaw_deg: 0.0,
            fov_deg: 60.0,
            camera_height_m: None,
            distortion: [0.0, 0.0],
            noise: 2.0,
            flicker: 0.02,
            blur: 1,
            slip: default_slip(gait),
            blocks: BlockType::Color,
            block_count: 10,
            floor_units: Units::Cm,
            codec: Codec::Avc1,
            substeps: 2,
            model_steps: 20,
        }
    }

    /// Checks every setting; the error names the flag.
    pub fn validate(&self) -> Result<()> {
        let bad = |flag: &str, message: String| {
            Err(Error::InvalidArgument {
                flag: flag.into(),
                message,
            })
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.freq_hz) || self.freq_hz > 20.0 {
            return bad(
                "--freq",
                format!(
                    "must be a gait frequency in (0, 20] Hz, got {}",
                    self.freq_hz
                ),
            );
        }
        if !positive(self.duration_s) || self.duration_s > 3600.0 {
            return bad(
                "--duration",
                format!(
                    "must be positive seconds (at most an hour), got {}",
                    self.duration_s
                ),
            );
        }
        if !positive(self.fps) || self.fps > 1000.0 {
            return bad(
                "--fps",
                format!("must be in (0, 1000] frames/s, got {}", self.fps),
            );
        }
        if ((self.frames() as f64 - 1.0) / self.fps) * self.freq_hz < 1.0 - 1e-9 {
            return bad(
                "--duration",
                format!(
                    "must hold at least one gait cycle ({:.2} s at {} Hz) for the true velocity; got {} s",
                    1.0 / self.freq_hz + 1.0 / self.fps,
                    self.freq_hz,
                    self.duration_s
                ),
            );
        }
        if !(16..=7680).contains(&self.width)
            || !(16..=4320).contains(&self.height)
            || self.width % 2 == 1
            || self.height % 2 == 1
        {
            return bad(
                "--width/--height",
                format!(
                    "must be even, 16 to 7680 × 4320 px, got {} × {}",
                    self.width, self.height
                ),
            );
        }
        if !(self.tilt_deg.is_finite() && (0.0..=75.0).contains(&self.tilt_deg)) {
            return bad(
                "--tilt-deg",
                format!("must be 0 to 75 degrees, got {}", self.tilt_deg),
            );
        }
        if !self.yaw_deg.is_finite() {
            return bad("--yaw-deg", "must be a finite angle".into());
        }
        if !(self.fov_deg.is_finite() && (10.0..=150.0).contains(&self.fov_deg)) {
            return bad(
                "--fov-deg",
                format!("must be 10 to 150 degrees, got {}", self.fov_deg),
            );
        }
        if let Some(h) = self.camera_height_m {
            if !positive(h) {
                return bad(
                    "--camera-height",
                    format!("must be a positive height in metres, got {h}"),
                );
            }
        }
        if self
            .distortion
            .iter()
            .any(|k| !k.is_finite() || k.abs() > 1.0)
        {
            return bad(
                "--k1/--k2",
                "radial distortion coefficients must be within ±1".into(),
            );
        }
        if !(self.noise.is_finite() && (0.0..=100.0).contains(&self.noise)) {
            return bad(
                "--noise",
                format!("must be 0 to 100 levels, got {}", self.noise),
            );
        }
        if !(self.flicker.is_finite() && (0.0..0.5).contains(&self.flicker)) {
            return bad(
                "--flicker",
                format!("must be in [0, 0.5), got {}", self.flicker),
            );
        }
        if !(1..=32).contains(&self.blur) {
            return bad(
                "--blur",
                format!("must be 1 to 32 instants, got {}", self.blur),
            );
        }
        if !(self.slip.is_finite() && (0.0..=1.0).contains(&self.slip)) {
            return bad(
                "--slip",
                format!("must be a fraction in [0, 1], got {}", self.slip),
            );
        }
        if !(4..=40).contains(&self.block_count) {
            return bad(
                "--block-count",
                format!("must be 4 to 40, got {}", self.block_count),
            );
        }
        if self.substeps == 0 || self.model_steps < 4 {
            return bad(
                "--substeps",
                "needs at least 1 substep and 4 model steps".into(),
            );
        }
        self.gait.validate()
    }

    fn frames(&self) -> usize {
        (self.duration_s * self.fps).round() as usize
    }
}

/// Below this camera tilt (degrees), `floor.toml` gets `[camera] focal_px`.
pub const FRONTAL_TILT_DEG: f64 = 10.0;

/// The default slip of a gait: what brings the simulated speed near the paper's
/// Table I at its frequency. Without slip the model's sidewinding runs at about
/// 0.9 m/s at 1 Hz (every contact held), four to five times the prototype's 19.5 cm/s;
/// rolling without slip (about 6 cm/s at 0.5 Hz) is already close to its 8.6 cm/s.
pub fn default_slip(gait: Gait) -> f64 {
    match gait {
        Gait::Sidewinding(_) => SIDEWINDING_SLIP,
        Gait::HelicalRolling(_) => 0.0,
    }
}

/// See [`default_slip`].
const SIDEWINDING_SLIP: f64 = 0.78;

/// `truth.json`.
#[derive(Debug, Serialize)]
pub struct TruthSummary {
    /// The gait.
    pub gait: &'static str,
    /// Gait frequency (Hz).
    pub frequency_hz: f64,
    /// Length units of every length here.
    pub units: &'static str,
    /// Frame rate.
    pub fps: f64,
    /// Frames in the clip.
    pub frames: usize,
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
    /// Bands on the robot.
    pub markers: usize,
    /// Mean velocity of the body centroid (mean of the bands' x, y) over whole cycles.
    pub vx: f64,
    /// As `vx`.
    pub vy: f64,
    /// |(vx, vy)|.
    pub speed: f64,
    /// Spread of vx across cycles (sample standard deviation).
    pub vx_std: f64,
    /// Spread of vy across cycles.
    pub vy_std: f64,
    /// Whole gait cycles used.
    pub cycles: usize,
    /// Most frequent contact count (the model's rule, tolerance 5 mm).
    pub contacts_mode: Option<usize>,
    /// Contact count → frames.
    pub contacts_histogram: BTreeMap<usize, usize>,
    /// How contacts are counted.
    pub contacts_rule: String,
    /// Image (undistorted pixels) → floor (z = 0).
    pub floor_from_image: [[f64; 3]; 3],
    /// Floor → image.
    pub image_from_floor: [[f64; 3]; 3],
    /// The camera.
    pub camera: CameraTruth,
    /// Slip fraction of the simulation.
    pub slip: f64,
    /// Seed.
    pub seed: u64,
    /// Video file name in the folder.
    pub video: String,
}

/// The camera in `truth.json` (OpenCV conventions: `p_cam = R·p_floor + t`).
#[derive(Debug, Serialize)]
pub struct CameraTruth {
    /// Intrinsics.
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    /// `(k1, k2, p1, p2, k3)`.
    pub distortion: [f64; 5],
    /// World → camera rotation.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// World → camera translation (floor units).
    pub t: [f64; 3],
    /// Height of the camera centre above the floor (floor units).
    pub height: f64,
    /// Tilt from straight down (degrees).
    pub tilt_deg: f64,
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[(r, c)]))
}

/// Renders a trial into `out`: `video.mp4` (or `.mkv`), `floor.toml`, `robot.toml`,
/// `truth.csv`, `truth.json`. `progress(done, total)` follows the frames.
pub fn run(
    robot: &RobotSpec,
    options: &SynthOptions,
    out: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<TruthSummary> {
    options.validate()?;
    create_out_dir(out)?;
    let geometry = robot.geometry();
    let frames_n = options.frames();
    let trajectory = JointTrajectory::fit(geometry, options.gait, options.model_steps)?;
    let loco = LocomotionOptions {
        freq_hz: options.freq_hz,
        fps: options.fps,
        frames: frames_n,
        substeps: options.substeps,
        slip: options.slip,
        model_steps: options.model_steps,
    };
    let mut bodies = simulate(geometry, &trajectory, &loco)?;
    let band_s: Vec<f64> = robot
        .markers
        .positions
        .iter()
        .map(|s| s * robot.units.metres())
        .collect();

    // Centre the path on the floor: the motion does not depend on where it starts.
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut footprint = Vec::new();
    for body in &bodies {
        let pose = body.pose(geometry);
        for k in 0..=111 {
            let p = pose.frame_at_arc_length(geometry.total_length() * k as f64 / 111.0)
                * Point3::origin();
            lo = [lo[0].min(p.x), lo[1].min(p.y)];
            hi = [hi[0].max(p.x), hi[1].max(p.y)];
            footprint.push(Point2::new(p.x, p.y));
        }
    }
    let shift = Translation3::new(-(lo[0] + hi[0]) / 2.0, -(lo[1] + hi[1]) / 2.0, 0.0);
    for body in &mut bodies {
        body.placement = shift * body.placement;
    }
    for p in &mut footprint {
        *p += shift.vector.xy();
    }
    let floor = [
        FLOOR_SIZE_M[0].max(hi[0] - lo[0] + 2.0 * FLOOR_MARGIN_M),
        FLOOR_SIZE_M[1].max(hi[1] - lo[1] + 2.0 * FLOOR_MARGIN_M),
    ];
    let truths: Vec<FrameTruth> = bodies
        .iter()
        .map(|b| frame_truth(geometry, b, &band_s, DEFAULT_TOLERANCE_M))
        .collect();

    // Layout, camera, renderer.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(options.seed);
    let (shapes, mut layout) = make_layout(
        options,
        floor,
        &footprint,
        robot.radius * robot.units.metres(),
        &mut rng,
    )?;
    let camera = make_camera(options, floor);
    if camera.distortion.iter().any(|&k| k != 0.0) {
        // A distorted clip is only measurable with its intrinsics: write them down.
        layout.camera = Some(CameraSpec {
            frame: None,
            focal_px: Some(camera.k[(0, 0)]),
            principal_point: Some([camera.k[(0, 2)], camera.k[(1, 2)]]),
            distortion: Some(camera.distortion.to_vec()),
        });
    } else if options.tilt_deg < FRONTAL_TILT_DEG {
        // Seen nearly straight down, the blocks cannot tell the focal length (the
        // homography is almost a similarity), and without it nothing above the floor
        // can be placed: a lab filming like this gives its camera's focal length.
        layout.camera = Some(CameraSpec {
            frame: None,
            focal_px: Some(camera.k[(0, 0)]),
            principal_point: None,
            distortion: None,
        });
    }
    let look = RobotLook {
        bands: robot
            .markers
            .positions
            .iter()
            .enumerate()
            .map(|(i, &s)| {
                let m = robot.units.metres();
                let half = robot.markers.width * m / 2.0;
                let colour = match (&robot.markers.first_color, i) {
                    (Some(first), 0) => first,
                    _ => &robot.markers.color,
                };
                (
                    s * m - half,
                    s * m + half,
                    Rgb::parse(colour).map(|c| c.0).unwrap_or([255, 255, 0]),
                )
            })
            .collect(),
    };
    let sensor = SensorOptions {
        noise_sigma: options.noise,
        flicker: options.flicker,
        blur_samples: options.blur,
        carpet_contrast: 0.35,
        vignetting: 0.25,
        seed: options.seed,
    };
    let renderer = Renderer::new(camera.clone(), &shapes, look, sensor);

    // The video, written under a temporary name and renamed when whole.
    let video_name = format!("video.{}", options.codec.extension());
    let video_path = out.join(&video_name);
    let tmp = temporary_path(&video_path);
    let written = (|| -> Result<()> {
        let mut sink = FrameSink::create(
            &tmp,
            options.codec,
            options.fps,
            options.width,
            options.height,
        )?;
        for (k, body) in bodies.iter().enumerate() {
            progress(k, frames_n);
            crate::interrupt::check()?;
            let poses = blur_poses(geometry, &trajectory, body, options);
            let bgr = renderer.render(&poses, k as u64);
            sink.write(&Frame {
                width: options.width,
                height: options.height,
                bgr,
            })?;
        }
        sink.finish()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, &video_path).map_err(|e| write_error(&video_path, e))?;
    progress(frames_n, frames_n);

    // Truth.
    let unit = options.floor_units.metres();
    write_atomic(&out.join("truth.csv"), |w| {
        writeln!(w, "frame,time_s,marker,x,y,z,contact")?;
        for (k, (body, truth)) in bodies.iter().zip(&truths).enumerate() {
            for (m, (p, c)) in truth.bands.iter().zip(&truth.band_contact).enumerate() {
                writeln!(
                    w,
                    "{k},{:.6},{m},{:.5},{:.5},{:.5},{}",
                    body.time_s,
                    p.x / unit,
                    p.y / unit,
                    p.z / unit,
                    u8::from(*c)
                )?;
            }
        }
        Ok(())
    })?;
    write_atomic(&out.join("truth_contacts.csv"), |w| {
        writeln!(w, "frame,time_s,contacts")?;
        for (k, (body, truth)) in bodies.iter().zip(&truths).enumerate() {
            writeln!(w, "{k},{:.6},{}", body.time_s, truth.contacts)?;
        }
        Ok(())
    })?;
    let centroids: Vec<Point2<f64>> = truths.iter().map(|t| t.centroid).collect();
    let (v, v_std, cycles) =
        cycle_velocity(&centroids, options.fps, options.freq_hz).ok_or_else(|| {
            Error::InvalidArgument {
                flag: "--duration".into(),
                message: format!(
                    "shorter than one gait cycle at {} Hz; the true velocity needs at least one",
                    options.freq_hz
                ),
            }
        })?;
    let counts: Vec<usize> = truths.iter().map(|t| t.contacts).collect();
    let image_from_floor = camera.image_from_floor(unit);
    let floor_from_image = image_from_floor
        .try_inverse()
        .map(|m| m / m[(2, 2)])
        .unwrap_or_else(Matrix3::zeros);
    let summary = TruthSummary {
        gait: options.gait.name(),
        frequency_hz: options.freq_hz,
        units: options.floor_units.symbol(),
        fps: options.fps,
        frames: frames_n,
        width: options.width,
        height: options.height,
        markers: band_s.len(),
        vx: v.x / unit,
        vy: v.y / unit,
        speed: v.norm() / unit,
        vx_std: v_std.x / unit,
        vy_std: v_std.y / unit,
        cycles,
        contacts_mode: predict::mode(&counts),
        contacts_histogram: predict::histogram(&counts),
        contacts_rule:
            "runs of skin within 5 mm of the floor (MATH.md §7), body at rest on the floor".into(),
        floor_from_image: rows(&floor_from_image),
        image_from_floor: rows(&image_from_floor),
        camera: CameraTruth {
            k: rows(&camera.k),
            distortion: camera.distortion,
            r: rows(camera.rotation.matrix()),
            t: [0, 1, 2].map(|i| camera.translation[i] / unit),
            height: camera.height_above_floor() / unit,
            tilt_deg: options.tilt_deg,
        },
        slip: options.slip,
        seed: options.seed,
        video: video_name,
    };
    let json = serde_json::to_string_pretty(&summary).map_err(|e| write_error(out, e))?;
    write_atomic(&out.join("truth.json"), |w| writeln!(w, "{json}"))?;
    let floor_text = layout.to_toml(&format!(
        "# Written by `srs-track synth` (seed {}): the blocks of a synthetic {} trial.\n",
        options.seed,
        options.gait.name()
    ))?;
    write_atomic(&out.join("floor.toml"), |w| {
        w.write_all(floor_text.as_bytes())
    })?;
    let robot_text = robot.to_toml("# The robot of this synthetic trial.\n")?;
    write_atomic(&out.join("robot.toml"), |w| {
        w.write_all(robot_text.as_bytes())
    })?;
    Ok(summary)
}

/// The robot poses averaged into one frame: one without blur, else instants spread
/// over the frame interval (the simulated placement held, the shape moving).
fn blur_poses(
    geometry: crate::model::kinematics::RobotGeometry,
    trajectory: &JointTrajectory,
    body: &locomotion::BodyFrame,
    options: &SynthOptions,
) -> Vec<crate::model::kinematics::RobotPose> {
    if options.blur <= 1 {
        return vec![body.pose(geometry)];
    }
    (0..options.blur)
        .map(|i| {
            let dt = (i as f64 / options.blur as f64 - 0.5) / options.fps;
            let joints = trajectory.at(body.phase + dt * options.freq_hz);
            crate::model::kinematics::RobotPose::new(geometry, &joints, body.placement)
        })
        .collect()
}

fn make_camera(options: &SynthOptions, floor: [f64; 2]) -> Camera {
    let mut placement = CameraPlacement {
        tilt: options.tilt_deg.to_radians(),
        yaw: options.yaw_deg.to_radians(),
        fov_horizontal: options.fov_deg.to_radians(),
        target: Point3::origin(),
        distance: 1.0,
    };
    let [w, h] = floor;
    let corners: Vec<Point3<f64>> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .map(|&(x, y)| Point3::new(x * w / 2.0, y * h / 2.0, 0.0))
        .collect();
    placement.distance = match options.camera_height_m {
        Some(height) => height / placement.tilt.cos(),
        None => fit_distance(
            options.width,
            options.height,
            &placement,
            &corners,
            0.02 * options.width as f64,
        ),
    };
    let [k1, k2] = options.distortion;
    Camera::new(
        options.width,
        options.height,
        &placement,
        [k1, k2, 0.0, 0.0, 0.0],
    )
}

/// Places the blocks: seeded, inside the floor, apart from each other and off the
/// robot's path. Returns the shapes (m) and the `floor.toml` layout (floor units).
fn make_layout(
    options: &SynthOptions,
    floor: [f64; 2],
    footprint: &[Point2<f64>],
    radius_m: f64,
    rng: &mut impl Rng,
) -> Result<(Vec<BlockShape>, FloorLayout)> {
    let (size, kind) = match options.blocks {
        BlockType::Color => (0.10, BlockType::Color),
        BlockType::Aruco => (0.15, BlockType::Aruco),
    };
    let reach = size * std::f64::consts::SQRT_2 / 2.0 + radius_m + BLOCK_CLEARANCE_M;
    let margin = size;
    let mut shapes: Vec<BlockShape> = Vec::new();
    let mut tries = 0;
    while shapes.len() < options.block_count {
        tries += 1;
        if tries > 20_000 {
            return Err(Error::InvalidArgument {
                flag: "--block-count".into(),
                message: format!(
                    "cannot place {} blocks off the robot's path; use fewer",
                    options.block_count
                ),
            });
        }
        let c = Point2::new(
            rng.gen_range(-floor[0] / 2.0 + margin..floor[0] / 2.0 - margin),
            rng.gen_range(-floor[1] / 2.0 + margin..floor[1] / 2.0 - margin),
        );
        if shapes
            .iter()
            .any(|b| (b.centre - c).norm() < BLOCK_SPACING_M)
            || footprint.iter().any(|p| (p - c).norm() < reach)
        {
            continue;
        }
        let angle = rng.gen_range(0.0..PI / 2.0);
        let look = match kind {
            BlockType::Color => BlockLook::Solid(
                Rgb::parse(BLOCK_COLOUR)
                    .map(|c| c.0)
                    .unwrap_or([30, 75, 210]),
            ),
            BlockType::Aruco => {
                let (bits, cells) =
                    crate::calibration::aruco::marker_bits(BLOCK_DICTIONARY, shapes.len() as u32)?;
                BlockLook::Marker { bits, cells }
            }
        };
        shapes.push(BlockShape {
            centre: c,
            size,
            angle,
            look,
        });
    }
    let unit = options.floor_units.metres();
    let layout = FloorLayout {
        units: options.floor_units,
        blocks: BlockKind {
            kind,
            color: (kind == BlockType::Color).then(|| BLOCK_COLOUR.to_string()),
            dictionary: (kind == BlockType::Aruco).then(|| BLOCK_DICTIONARY.to_string()),
            size: round6(size / unit),
        },
        block: shapes
            .iter()
            .enumerate()
            .map(|(i, b)| BlockSpec {
                center: [round6(b.centre.x / unit), round6(b.centre.y / unit)],
                id: (kind == BlockType::Aruco).then_some(i as u32),
                size: None,
                angle_deg: Some(round6(b.angle.to_degrees())),
                pixel: None,
            })
            .collect(),
        camera: None,
    };
    // The shapes as the file says them, so the rendered truth is the written truth.
    let shapes = shapes
        .into_iter()
        .zip(&layout.block)
        .map(|(mut b, spec)| {
            b.centre = Point2::new(spec.center[0] * unit, spec.center[1] * unit);
            b.angle = spec.angle_deg.unwrap_or(0.0).to_radians();
            b
        })
        .collect();
    Ok((shapes, layout))
}

fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}
