//! `srs-track`: measure a soft robotic snake's gait from video and check it against
//! the robot's kinematic gait model.
//!
//! # Pipeline
//!
//! ```text
//! video ──► calibration ──► tracking ──► motion ──► contacts ──► report
//! ```
//!
//! [`calibration`] finds the floor's blocks and the camera, [`track`] follows the bands
//! and fits the robot's body to them frame by frame, [`trial`] turns the tracks into
//! motion and contacts, [`model`] is the paper's gait model (kinematics, IK, predicted
//! contacts), [`synth`] renders trials with exact ground truth, [`batch`] runs many
//! trials, and [`report`] writes every output whole or not at all.
//!
//! # Conventions
//!
//! - **Model frames:** the robot's base frame {O_b}; the backbone leaves every frame
//!   along its +z; right-handed. Internally every model length is in metres; reports
//!   use the robot file's `units`.
//! - **World frame:** on the floor, X and Y as the floor file's block coordinates, Z up.
//! - **Image:** pixels, u right, v down, pixel centres at integer coordinates.
//! - **Time:** `t = frame / fps`; in the model, the phase `t/T` of one gait period.
//! - **Robot:** arc length `s` from the base end (ξ = 0, section 1) to the tip (ξ = n).

pub mod batch;
pub mod calibration;
pub mod camera;
pub mod config;
pub mod error;
pub mod interrupt;
pub mod model;
pub mod report;
pub mod synth;
pub mod track;
pub mod trial;
pub mod video;

pub use error::{Error, Result};
