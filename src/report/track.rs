//! The main job's report folder: `tracks.csv`, `body.csv`, `contacts.csv`,
//! `summary.json`, `summary.md`, `trajectory`, `velocity` and `contacts` plots
//! (PNG + SVG), and with `--overlay`, `overlay.mp4`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::Point2;
use opencv::core::{Mat, Point, Scalar, Vector};
use opencv::imgproc;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;

use super::calibration::{cv, outlined_text, pt};
use super::plots::{legend_corner, render, segments, Chart, DrawResult};
use super::{commit_temporary, temporary_path, write_atomic};
use crate::calibration::{homography, layout_corners, FloorCalibration};
use crate::config::{FloorLayout, RobotSpec};
use crate::error::Result;
use crate::model::predict;
use crate::track::{self, BandStatus, FrameTrack};
use crate::trial::{Trial, VELOCITY_WINDOW_S};
use crate::video::{Codec, EncoderPipe, Frame, FrameSink};

/// Every file the main job writes (the overlay only with `--overlay`).
pub const TRACK_FILES: [&str; 12] = [
    "tracks.csv",
    "body.csv",
    "contacts.csv",
    "summary.json",
    "summary.md",
    "trajectory.png",
    "trajectory.svg",
    "velocity.png",
    "velocity.svg",
    "contacts.png",
    "contacts.svg",
    "overlay.mp4",
];

/// How the bands are placed on the floor, for the summary.
pub const MAPPING: &str = "each band's centre mapped through the calibrated camera onto the horizontal plane at the height of its neutral axis, that height from the robot's kinematic model fitted to all bands in the frame (at rest on the floor on the facet of its lower convex hull under its centre of mass, or tipping over on its lowest point where the bands demand it (F test), see tracking.tipping_frames; band centres corrected for the visible half of the tube), then weighed against the fitted body's own axis point there by the inverse of their variances on the floor; not through the z = 0 homography";

/// An observed contact mode leading the next count by less than this share of the
/// frames is reported as a near tie. Per-frame counts disagree with the truth in 9–34 %
/// of the frames of the synthetic sidewinding trials (README): a lead of under a tenth
/// of the frames is within what those errors can turn.
pub const NEAR_TIE_SHARE: f64 = 0.1;

/// How contacts are observed, for the summary.
pub const CONTACT_METHOD: &str = "per frame, the robot's kinematic model (robot.toml) fitted to the bands seen through the calibrated camera, at rest on the floor (or tipping over on its lowest point): a body stretch is in contact where its lowest skin point is within 5 mm of the floor (the gait model's rule, MATH.md §7, sampled every 1 mm); stretches are counted as separate runs";

/// What the report needs besides the trial.
#[derive(Debug, Clone, Copy)]
pub struct ReportContext<'a> {
    /// The floor layout (blocks for the trajectory plot).
    pub layout: &'a FloorLayout,
    /// The robot.
    pub robot: &'a RobotSpec,
    /// The gait's name, if given.
    pub gait: Option<&'a str>,
    /// The gait model's predicted contact count at each of its steps (step k at
    /// phase k/N of the gait period), for that gait.
    pub prediction: Option<&'a [usize]>,
    /// The trial's label and pressure, from a batch manifest or `--label/--pressure`.
    pub trial: Option<&'a TrialSummary>,
}

/// `summary.json` → `trial`: what a manifest says of the trial.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TrialSummary {
    /// The trial's label.
    pub label: Option<String>,
    /// Actuation pressure (bar).
    pub pressure_bar: Option<f64>,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The video and what was decoded.
    pub video: VideoSummary,
    /// Floor units of every length; velocities per second.
    pub units: &'static str,
    /// The calibration.
    pub calibration: CalibrationSummary,
    /// The tracking.
    pub tracking: TrackingSummary,
    /// The gait and its frequency.
    pub gait: GaitSummary,
    /// Travelling velocity over whole gait cycles; `null` without one.
    pub velocity: Option<VelocitySummary>,
    /// Centroid displacement from the first to the last tracked frame.
    pub displacement: Option<DisplacementSummary>,
    /// Observed and predicted contacts.
    pub contacts: ContactsSummary,
    /// The trial's label and pressure, if given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trial: Option<TrialSummary>,
    /// True when the clip ended early (truncated or undecodable).
    pub partial: bool,
    /// Things a reader should know.
    pub warnings: Vec<String>,
}

/// `summary.json` → `video`.
#[derive(Debug, Clone, Serialize)]
pub struct VideoSummary {
    /// As given.
    pub path: String,
    /// Frames analysed.
    pub frames: usize,
    /// Frame rate used.
    pub fps: f64,
    /// `container` or `given` (`--fps`).
    pub fps_source: &'static str,
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
    /// Frames decoded (including any before `--start`).
    pub decoded: u64,
    /// Frames the container announces.
    pub container_frames: u64,
}

/// `summary.json` → `calibration`.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationSummary {
    /// Frame it used.
    pub frame: u64,
    /// Blocks fitted.
    pub blocks: usize,
    /// Corner points fitted.
    pub points: usize,
    /// RMS reprojection error of the corners (px).
    pub reprojection_rms_px: f64,
    /// Image → floor homography (z = 0).
    pub floor_from_image: [[f64; 3]; 3],
    /// Camera height above the floor (floor units).
    pub camera_height: Option<f64>,
}

/// `summary.json` → `tracking`.
#[derive(Debug, Clone, Serialize)]
pub struct TrackingSummary {
    /// Bands on the robot.
    pub markers: usize,
    /// Share of band positions detected in their frame.
    pub detected_fraction: f64,
    /// Share placed by the body fit (short occlusions).
    pub interpolated_fraction: f64,
    /// Frames whose body fit succeeded.
    pub tracked_frames: usize,
    /// Frames without a body fit.
    pub lost_frames: usize,
    /// Times tracking started over from the whole frame.
    pub restarts: usize,
    /// Median RMS image residual of the body fits (px).
    pub fit_rms_px_median: Option<f64>,
    /// Frames whose body was fitted as tipping over (resting on its lowest point
    /// only) rather than at rest on the facet of its hull under its centre of mass.
    pub tipping_frames: usize,
    /// Per band, the median over the frames it was measured in of the standard
    /// deviation its fitted height gives its measured floor point (floor units;
    /// `BandTrack::floor_sd`): large where one view pins the height badly, a raised
    /// part of the body running across the line of sight. Image noise is not in it.
    pub floor_sd_from_height_median: Vec<Option<f64>>,
    /// Per band, the window (frames) its floor path in `tracks.csv` is smoothed over
    /// in its longest run of frames: a local quadratic where the path is one within
    /// its points' standard errors, 1 where it is as measured
    /// (`trial::smooth_paths`).
    pub path_window_frames: Vec<usize>,
    /// How image points become floor points.
    pub mapping: &'static str,
}

/// `summary.json` → `gait`.
#[derive(Debug, Clone, Serialize)]
pub struct GaitSummary {
    /// `sidewinding`, `helical-rolling`, or null.
    pub name: Option<String>,
    /// The gait frequency (Hz).
    pub frequency_hz: Option<f64>,
    /// `given` or `estimated`.
    pub frequency_source: Option<&'static str>,
}

/// `summary.json` → `velocity`.
#[derive(Debug, Clone, Serialize)]
pub struct VelocitySummary {
    /// Mean over whole cycles (units/s).
    pub vx: f64,
    /// Mean over whole cycles (units/s).
    pub vy: f64,
    /// |(vx, vy)|.
    pub speed: f64,
    /// Standard deviation across cycles.
    pub vx_std: f64,
    /// Standard deviation across cycles.
    pub vy_std: f64,
    /// Whole cycles.
    pub cycles: usize,
    /// The smoothing of `body.csv`'s velocities.
    pub filter: String,
}

/// `summary.json` → `displacement`.
#[derive(Debug, Clone, Serialize)]
pub struct DisplacementSummary {
    /// Along X.
    pub dx: f64,
    /// Along Y.
    pub dy: f64,
}

/// `summary.json` → `contacts`.
#[derive(Debug, Clone, Serialize)]
pub struct ContactsSummary {
    /// How contacts are observed.
    pub method: &'static str,
    /// Contact tolerance (mm).
    pub tolerance_mm: f64,
    /// Most frequent observed count.
    pub observed_mode: Option<usize>,
    /// The next most frequent observed count (`None` with one count only).
    pub observed_runner_up: Option<usize>,
    /// How many more frames have the observed mode than the runner-up, as a share
    /// of the frames counted (`None` with one count only).
    pub observed_mode_margin: Option<f64>,
    /// Whether that margin is below [`NEAR_TIE_SHARE`]: a mode that miscounted frames
    /// can turn.
    pub observed_mode_near_tie: bool,
    /// Most frequent count the gait model predicts.
    pub predicted_mode: Option<usize>,
    /// Frames per observed count.
    pub observed_histogram: BTreeMap<String, usize>,
    /// Steps per predicted count (over one period).
    pub predicted_histogram: Option<BTreeMap<String, usize>>,
    /// Share of tracked frames whose observed count equals the prediction at their
    /// gait phase (needs the gait and its frequency).
    pub agreement: Option<f64>,
}

impl ContactsSummary {
    /// The observed counts' part, with nothing predicted.
    fn observed(counts: &[usize]) -> ContactsSummary {
        let runner_up = predict::runner_up(counts);
        ContactsSummary {
            method: CONTACT_METHOD,
            tolerance_mm: track::CONTACT_TOLERANCE_M * 1e3,
            observed_mode: predict::mode(counts),
            observed_runner_up: runner_up.map(|(k, _)| k),
            observed_mode_margin: runner_up.map(|(_, m)| m),
            observed_mode_near_tie: runner_up.is_some_and(|(_, m)| m < NEAR_TIE_SHARE),
            predicted_mode: None,
            observed_histogram: string_keys(predict::histogram(counts)),
            predicted_histogram: None,
            agreement: None,
        }
    }
}

fn string_keys(h: BTreeMap<usize, usize>) -> BTreeMap<String, usize> {
    h.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
}

/// The predicted contact count at time `t` (the model step nearest the phase).
fn predicted_at(prediction: &[usize], freq_hz: f64, t: f64) -> Option<usize> {
    if prediction.is_empty() {
        return None;
    }
    let phase = (t * freq_hz).rem_euclid(1.0);
    let k = ((phase * prediction.len() as f64).round() as usize) % prediction.len();
    Some(prediction[k])
}

/// The summary of `trial`.
pub fn summary(trial: &Trial, context: &ReportContext, fps_given: bool) -> Summary {
    let units = context.layout.units.symbol();
    let total: usize = trial
        .frames
        .iter()
        .map(|f| f.bands.len())
        .sum::<usize>()
        .max(1);
    let interpolated = trial
        .frames
        .iter()
        .flat_map(|f| f.bands.iter().flatten())
        .filter(|b| b.status == BandStatus::Interpolated)
        .count();
    let tracked = trial.frames.iter().filter(|f| f.centroid.is_some()).count();
    let counts = trial.contact_counts();
    let freq = trial.frequency.map(|(f, _)| f);
    let agreement = context.prediction.zip(freq).map(|(p, f)| {
        let pairs: Vec<(usize, usize)> = trial
            .frames
            .iter()
            .filter_map(|fr| Some((fr.contacts?, predicted_at(p, f, fr.time_s)?)))
            .collect();
        pairs.iter().filter(|(a, b)| a == b).count() as f64 / pairs.len().max(1) as f64
    });
    Summary {
        video: VideoSummary {
            path: trial.video.display().to_string(),
            frames: trial.frames.len(),
            fps: trial.info.fps,
            fps_source: if fps_given { "given" } else { "container" },
            width: trial.info.width,
            height: trial.info.height,
            decoded: trial.info.decoded,
            container_frames: trial.info.container_frames,
        },
        units,
        calibration: CalibrationSummary {
            frame: trial.calibration_frame,
            blocks: trial.calibration.blocks,
            points: trial.calibration.points,
            reprojection_rms_px: trial.calibration.reprojection_rms_px,
            floor_from_image: trial.calibration.floor_from_image,
            camera_height: trial.calibration.camera.as_ref().map(|c| c.height),
        },
        tracking: TrackingSummary {
            markers: context.robot.markers.positions.len(),
            detected_fraction: trial.detected_fraction(),
            interpolated_fraction: interpolated as f64 / total as f64,
            tracked_frames: tracked,
            lost_frames: trial.frames.len() - tracked,
            restarts: trial.restarts,
            fit_rms_px_median: crate::track::motion::median(trial.frames.iter().filter_map(|f| f.fit_rms_px).collect()),
            tipping_frames: trial.frames.iter().filter(|f| f.tipping).count(),
            floor_sd_from_height_median: (0..context.robot.markers.positions.len())
                .map(|i| {
                    crate::track::motion::median(
                        trial
                            .frames
                            .iter()
                            .filter_map(|f| f.bands.get(i)?.as_ref()?.floor_sd)
                            .collect(),
                    )
                })
                .collect(),
            path_window_frames: trial.path_windows.clone(),
            mapping: MAPPING,
        },
        gait: GaitSummary {
            name: context.gait.map(str::to_string),
            frequency_hz: freq,
            frequency_source: trial.frequency.map(|(_, s)| s.name()),
        },
        velocity: trial.velocity.map(|v| VelocitySummary {
            vx: v.vx,
            vy: v.vy,
            speed: v.vx.hypot(v.vy),
            vx_std: v.vx_std,
            vy_std: v.vy_std,
            cycles: v.cycles,
            filter: format!(
                "Savitzky-Golay, order 2, {VELOCITY_WINDOW_S} s window, on the centroid's path (body.csv's x, y, but for doubtful frames more than {:.0} % of the body's length off the path of the frames fitted well around them, taken from those); vx, vy here are the displacements over whole cycles, divided by the period, of the same path with every doubtful frame's centroid taken from the frames fitted well around it",
                100.0 * crate::trial::MISFIT_SHARE
            ),
        }),
        displacement: trial.displacement.map(|[dx, dy]| DisplacementSummary { dx, dy }),
        contacts: ContactsSummary {
            predicted_mode: context.prediction.and_then(predict::mode),
            predicted_histogram: context
                .prediction
                .map(|p| string_keys(predict::histogram(p))),
            agreement,
            ..ContactsSummary::observed(&counts)
        },
        trial: context.trial.cloned(),
        partial: trial.partial,
        warnings: trial.warnings.clone(),
    }
}

/// Writes the report folder (all but the overlay, which streams during tracking).
pub fn write(dir: &Path, trial: &Trial, context: &ReportContext, summary: &Summary) -> Result<()> {
    let units = context.layout.units.symbol();
    // The trajectory chart, the costliest file, is drawn on a second thread while
    // the tables and the other two charts are written (the decoder is done by now,
    // so the second core is free).
    std::thread::scope(|scope| {
        let trajectory = scope.spawn(|| {
            render(
                &TrajectoryChart {
                    trial,
                    layout: context.layout,
                    units,
                },
                dir,
                "trajectory",
                (1000, 800),
            )
        });
        let rest = write_tables(dir, trial, summary).and_then(|()| {
            render(
                &VelocityChart { trial, units },
                dir,
                "velocity",
                (1000, 500),
            )?;
            render(
                &ContactsChart {
                    trial,
                    prediction: context.prediction,
                },
                dir,
                "contacts",
                (1000, 450),
            )
        });
        let trajectory = trajectory
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        rest.and(trajectory)
    })
}

/// `tracks.csv`, `body.csv`, `contacts.csv`, `summary.json` and `summary.md`.
fn write_tables(dir: &Path, trial: &Trial, summary: &Summary) -> Result<()> {
    write_atomic(&dir.join("tracks.csv"), |w| {
        writeln!(w, "frame,time_s,marker,u_px,v_px,x,y,status")?;
        for f in &trial.frames {
            for (m, b) in f.bands.iter().enumerate() {
                if let Some(b) = b {
                    writeln!(
                        w,
                        "{},{:.6},{m},{:.3},{:.3},{:.4},{:.4},{}",
                        f.frame,
                        f.time_s,
                        b.pixel.x,
                        b.pixel.y,
                        b.floor.x,
                        b.floor.y,
                        b.status.name()
                    )?;
                }
            }
        }
        Ok(())
    })?;
    write_atomic(&dir.join("body.csv"), |w| {
        writeln!(w, "frame,time_s,x,y,vx,vy")?;
        for (f, v) in trial.frames.iter().zip(&trial.velocities) {
            if let (Some(c), Some(v)) = (f.centroid, v) {
                writeln!(
                    w,
                    "{},{:.6},{:.4},{:.4},{:.4},{:.4}",
                    f.frame, f.time_s, c.x, c.y, v[0], v[1]
                )?;
            }
        }
        Ok(())
    })?;
    write_atomic(&dir.join("contacts.csv"), |w| {
        writeln!(w, "frame,time_s,observed,markers")?;
        for f in &trial.frames {
            if let Some(c) = f.contacts {
                let markers: Vec<String> = f
                    .bands
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| b.is_some_and(|b| b.contact))
                    .map(|(m, _)| m.to_string())
                    .collect();
                writeln!(w, "{},{:.6},{c},{}", f.frame, f.time_s, markers.join(" "))?;
            }
        }
        Ok(())
    })?;
    let json =
        serde_json::to_string_pretty(summary).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    write_atomic(&dir.join("summary.json"), |w| writeln!(w, "{json}"))?;
    let md = markdown(summary);
    write_atomic(&dir.join("summary.md"), |w| w.write_all(md.as_bytes()))?;
    Ok(())
}

/// Decimals that show `value` to `figures` significant figures (at least none): a
/// standard deviation of 0.004 m reads "0.0040", one of 7.9 mm "7.9".
fn significant_decimals(value: Option<f64>, figures: i32) -> usize {
    match value {
        Some(v) if v.is_finite() && v > 0.0 => {
            (figures - 1 - v.log10().floor() as i32).max(0) as usize
        }
        _ => 0,
    }
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |v| format!("{v:.digits$}"))
}

/// `summary.md`.
pub fn markdown(s: &Summary) -> String {
    let u = s.units;
    let mut md = String::new();
    md.push_str(&format!("# srs-track report: {}\n\n", s.video.path));
    if s.partial {
        md.push_str("**Partial result: the video ended early (see warnings).**\n\n");
    }
    md.push_str("## Travelling velocity\n\n");
    md.push_str(&format!(
        "| gait | f (Hz) | Vx ({u}/s) | Vy ({u}/s) | speed ({u}/s) | cycles |\n|---|---|---|---|---|---|\n"
    ));
    let gait = s.gait.name.clone().unwrap_or_else(|| "–".into());
    let freq = s.gait.frequency_hz.map_or("–".into(), |f| {
        format!("{f:.3} ({})", s.gait.frequency_source.unwrap_or(""))
    });
    match &s.velocity {
        Some(v) => md.push_str(&format!(
            "| {gait} | {freq} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} | {} |\n\n",
            v.vx, v.vx_std, v.vy, v.vy_std, v.speed, v.cycles
        )),
        None => md.push_str(&format!("| {gait} | {freq} | – | – | – | 0 |\n\n")),
    }
    md.push_str("± is the standard deviation across whole gait cycles.\n\n");
    if let Some(d) = &s.displacement {
        md.push_str(&format!(
            "Displacement: dx = {:.2} {u}, dy = {:.2} {u}.\n\n",
            d.dx, d.dy
        ));
    }
    md.push_str("## Calibration\n\n");
    md.push_str(&format!(
        "{} blocks, {} corners, reprojection RMS {:.3} px (frame {}); camera {} {u} above the floor.\n\n",
        s.calibration.blocks,
        s.calibration.points,
        s.calibration.reprojection_rms_px,
        s.calibration.frame,
        fmt_opt(s.calibration.camera_height, 1)
    ));
    md.push_str("## Tracking\n\n");
    md.push_str(&format!(
        "{} frames at {:.3} fps ({}), {}×{}; {} bands. Detected {:.1} %, interpolated {:.1} %; {} frames tracked, {} lost, {} restarts, {} fitted as tipping over; median body-fit residual {} px.\n\n{}.\n\n",
        s.video.frames,
        s.video.fps,
        s.video.fps_source,
        s.video.width,
        s.video.height,
        s.tracking.markers,
        100.0 * s.tracking.detected_fraction,
        100.0 * s.tracking.interpolated_fraction,
        s.tracking.tracked_frames,
        s.tracking.lost_frames,
        s.tracking.restarts,
        s.tracking.tipping_frames,
        fmt_opt(s.tracking.fit_rms_px_median, 2),
        capitalise(s.tracking.mapping)
    ));
    md.push_str(&format!(
        "Floor-position uncertainty from each band's fitted height (median σ per band, {u}; image noise not included): {}.\n\n",
        s.tracking
            .floor_sd_from_height_median
            .iter()
            .enumerate()
            .map(|(i, sd)| format!("{i}: {}", fmt_opt(*sd, significant_decimals(*sd, 2))))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    md.push_str(&format!(
        "Band paths smoothed (a local quadratic, where the path is one within its noise; window in frames per band, 1 = as measured): {}.\n\n",
        s.tracking
            .path_window_frames
            .iter()
            .enumerate()
            .map(|(i, w)| format!("{i}: {w}"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    md.push_str("## Contacts\n\n");
    md.push_str("| contacts | observed (frames) | predicted (steps) |\n|---|---|---|\n");
    let mut keys: Vec<&String> = s.contacts.observed_histogram.keys().collect();
    if let Some(p) = &s.contacts.predicted_histogram {
        keys.extend(p.keys());
    }
    keys.sort_by_key(|k| k.parse::<usize>().unwrap_or(0));
    keys.dedup();
    for k in keys {
        let o = s.contacts.observed_histogram.get(k).copied().unwrap_or(0);
        let p = s
            .contacts
            .predicted_histogram
            .as_ref()
            .map_or("–".into(), |p| p.get(k).copied().unwrap_or(0).to_string());
        md.push_str(&format!("| {k} | {o} | {p} |\n"));
    }
    let mode = |m: Option<usize>| m.map_or("–".into(), |m| m.to_string());
    md.push_str(&format!(
        "| **mode** | **{}** | **{}** |\n\n",
        mode(s.contacts.observed_mode),
        mode(s.contacts.predicted_mode)
    ));
    if s.contacts.observed_mode_near_tie {
        if let Some(line) = near_tie_line(&s.contacts) {
            md.push_str(&line);
            md.push_str("\n\n");
        }
    }
    if let Some(a) = s.contacts.agreement {
        md.push_str(&format!(
            "Observed equals predicted (at the frame's gait phase) in {:.1} % of tracked frames.\n\n",
            100.0 * a
        ));
    }
    md.push_str(&format!("Method: {}.\n\n", s.contacts.method));
    if !s.warnings.is_empty() {
        md.push_str("## Warnings\n\n");
        for w in &s.warnings {
            md.push_str(&format!("- {w}\n"));
        }
        md.push('\n');
    }
    md
}

/// The warning under the contact table for an observed mode that is a near tie.
fn near_tie_line(c: &ContactsSummary) -> Option<String> {
    let (mode, second) = (c.observed_mode?, c.observed_runner_up?);
    let count = |k: usize| c.observed_histogram.get(&k.to_string()).copied();
    let total: usize = c.observed_histogram.values().sum();
    Some(format!(
        "The observed mode is a near tie: {} frames of {mode} contacts against {} of {second}, a lead of {:.1} % of the {total} frames counted (under {:.0} %: miscounted frames can turn it). Compare the histograms, not the modes alone.",
        count(mode)?,
        count(second)?,
        100.0 * c.observed_mode_margin?,
        100.0 * NEAR_TIE_SHARE
    ))
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}

/// The short velocity table printed on stdout.
pub fn stdout_table(s: &Summary) -> String {
    let u = s.units;
    let mut out = format!(
        "{:<16} {:>8} {:>16} {:>16} {:>12} {:>6}\n",
        "gait",
        "f (Hz)",
        format!("Vx ({u}/s)"),
        format!("Vy ({u}/s)"),
        format!("speed ({u}/s)"),
        "cycles"
    );
    let gait = s.gait.name.clone().unwrap_or_else(|| "–".into());
    let freq = fmt_opt(s.gait.frequency_hz, 3);
    match &s.velocity {
        Some(v) => out.push_str(&format!(
            "{gait:<16} {freq:>8} {:>16} {:>16} {:>12.2} {:>6}\n",
            format!("{:.2} ± {:.2}", v.vx, v.vx_std),
            format!("{:.2} ± {:.2}", v.vy, v.vy_std),
            v.speed,
            v.cycles
        )),
        None => out.push_str(&format!(
            "{gait:<16} {freq:>8} {:>16} {:>16} {:>12} {:>6}\n",
            "–", "–", "–", 0
        )),
    }
    let mode = |m: Option<usize>| m.map_or("–".into(), |m| m.to_string());
    let tie = if s.contacts.observed_mode_near_tie {
        " (a near tie, see summary.md)"
    } else {
        ""
    };
    out.push_str(&format!(
        "contacts: observed mode {}{tie}, predicted mode {}; calibration {:.3} px; {} of {} frames tracked\n",
        mode(s.contacts.observed_mode),
        mode(s.contacts.predicted_mode),
        s.calibration.reprojection_rms_px,
        s.tracking.tracked_frames,
        s.video.frames
    ));
    out
}

struct TrajectoryChart<'a> {
    trial: &'a Trial,
    layout: &'a FloorLayout,
    units: &'a str,
}

impl Chart for TrajectoryChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let blocks: Vec<Vec<(f64, f64)>> = (0..self.layout.block.len())
            .map(|i| {
                layout_corners(self.layout, i)
                    .iter()
                    .map(|p| (p.x, p.y))
                    .collect()
            })
            .collect();
        // The centroid's path through the frames the velocities take it from; a
        // doubtful frame's centroid off that path is marked apart.
        let off = |i: usize| self.trial.off_path.get(i).copied().unwrap_or(false);
        let centroids = || {
            self.trial
                .frames
                .iter()
                .enumerate()
                .filter_map(|(i, f)| f.centroid.map(|c| (i, (c.x, c.y))))
        };
        let path: Vec<(f64, f64)> = centroids()
            .filter(|&(i, _)| !off(i))
            .map(|(_, p)| p)
            .collect();
        let strays: Vec<(f64, f64)> = centroids()
            .filter(|&(i, _)| off(i))
            .map(|(_, p)| p)
            .collect();
        let bodies: Vec<Vec<(f64, f64)>> = self
            .trial
            .frames
            .iter()
            .step_by((self.trial.info.fps.round() as usize).max(1))
            .filter(|f| f.centroid.is_some())
            .map(|f| {
                f.bands
                    .iter()
                    .flatten()
                    .map(|b| (b.floor.x, b.floor.y))
                    .collect()
            })
            .collect();
        let all = blocks
            .iter()
            .flatten()
            .chain(path.iter())
            .chain(strays.iter())
            .chain(bodies.iter().flatten());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in all {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x0 > x1 {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        // Equal scales on both axes.
        let (w, h) = root.dim_in_pixel();
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let aspect = (w as f64 - 80.0).max(1.0) / (h as f64 - 90.0).max(1.0);
        let mut half_w = (x1 - x0) / 2.0 * 1.05;
        let mut half_h = (y1 - y0) / 2.0 * 1.05;
        if half_w / half_h.max(1e-9) < aspect {
            half_w = half_h * aspect;
        } else {
            half_h = half_w / aspect;
        }
        let mut chart = ChartBuilder::on(root)
            .caption("Body path on the floor", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(cx - half_w..cx + half_w, cy - half_h..cy + half_h)?;
        chart
            .configure_mesh()
            .x_desc(format!("X ({})", self.units))
            .y_desc(format!("Y ({})", self.units))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        let block_colour = RGBColor(30, 75, 210);
        for b in &blocks {
            chart.draw_series(std::iter::once(Polygon::new(
                b.clone(),
                block_colour.mix(0.6).filled(),
            )))?;
        }
        chart
            .draw_series(std::iter::once(PathElement::new(
                Vec::<(f64, f64)>::new(),
                block_colour,
            )))?
            .label("blocks")
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 10, y + 5)], block_colour.filled())
            });
        let body_colour = RGBColor(160, 160, 160);
        for (k, b) in bodies.iter().enumerate() {
            let series = chart.draw_series(segments(b, body_colour.stroke_width(2)))?;
            if k == 0 {
                series.label("bands, once a second").legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], body_colour.stroke_width(2))
                });
            }
        }
        let path_colour = RGBColor(214, 39, 40);
        chart
            .draw_series(segments(&path, path_colour.stroke_width(2)))?
            .label("centroid")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], path_colour.stroke_width(2))
            });
        if let Some(&start) = path.first() {
            chart
                .draw_series(std::iter::once(Circle::new(start, 5, path_colour.filled())))?
                .label("centroid at the first frame")
                .legend(move |(x, y)| Circle::new((x + 8, y), 5, path_colour.filled()));
        }
        let stray_colour = RGBColor(90, 90, 90);
        if !strays.is_empty() {
            chart
                .draw_series(
                    strays
                        .iter()
                        .map(|&p| Cross::new(p, 4, stray_colour.stroke_width(2))),
                )?
                .label("doubtful frame's centroid, off the path (not in the velocities)")
                .legend(move |(x, y)| Cross::new((x + 8, y), 4, stray_colour.stroke_width(2)));
        }
        let drawn = blocks
            .iter()
            .flatten()
            .chain(path.iter())
            .chain(strays.iter())
            .chain(bodies.iter().flatten())
            .copied();
        let corner = legend_corner(
            drawn,
            (cx - half_w, cx + half_w),
            (cy - half_h, cy + half_h),
            chart.plotting_area().dim_in_pixel(),
            if strays.is_empty() { 3 } else { 5 },
            if strays.is_empty() { 20 } else { 64 },
        );
        chart
            .configure_series_labels()
            .position(corner)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    }
}

struct VelocityChart<'a> {
    trial: &'a Trial,
    units: &'a str,
}

impl Chart for VelocityChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let series: Vec<(f64, [f64; 2])> = self
            .trial
            .frames
            .iter()
            .zip(&self.trial.velocities)
            .filter_map(|(f, v)| v.map(|v| (f.time_s, v)))
            .collect();
        let (t0, t1) = self.trial.time_span();
        let extent = series
            .iter()
            .flat_map(|(_, v)| v.iter().map(|x| x.abs()))
            .fold(0.0f64, f64::max)
            .max(1e-6)
            * 1.1;
        let mut chart = ChartBuilder::on(root)
            .caption("Centroid velocity", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(t0..t1, -extent..extent)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(format!("velocity ({}/s)", self.units))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        let colours = [RGBColor(31, 119, 180), RGBColor(214, 39, 40)];
        for (k, name) in ["vx", "vy"].iter().enumerate() {
            let c = colours[k];
            chart
                .draw_series(LineSeries::new(
                    series.iter().map(|(t, v)| (*t, v[k])),
                    c.stroke_width(2),
                ))?
                .label(format!("{name} (smoothed)"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
            if let Some(v) = self.trial.velocity {
                let mean = if k == 0 { v.vx } else { v.vy };
                chart
                    .draw_series(LineSeries::new(
                        vec![(t0, mean), (t1, mean)],
                        c.mix(0.6).stroke_width(1),
                    ))?
                    .label(format!("{name} over {} cycles: {mean:.2}", v.cycles))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.mix(0.6)));
            }
        }
        let means = self.trial.velocity.map_or(Vec::new(), |v| vec![v.vx, v.vy]);
        let drawn = series
            .iter()
            .flat_map(|(t, v)| [(*t, v[0]), (*t, v[1])])
            .chain(
                series
                    .iter()
                    .flat_map(|(t, _)| means.iter().map(|m| (*t, *m))),
            );
        let corner = legend_corner(
            drawn,
            (t0, t1),
            (-extent, extent),
            chart.plotting_area().dim_in_pixel(),
            4,
            26,
        );
        chart
            .configure_series_labels()
            .position(corner)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    }
}

struct ContactsChart<'a> {
    trial: &'a Trial,
    prediction: Option<&'a [usize]>,
}

impl Chart for ContactsChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let (t0, t1) = self.trial.time_span();
        let observed: Vec<(f64, usize)> = self
            .trial
            .frames
            .iter()
            .filter_map(|f| f.contacts.map(|c| (f.time_s, c)))
            .collect();
        let freq = self.trial.frequency.map(|(f, _)| f);
        let predicted: Vec<(f64, usize)> = match (self.prediction, freq) {
            (Some(p), Some(f)) => self
                .trial
                .frames
                .iter()
                .filter_map(|fr| predicted_at(p, f, fr.time_s).map(|c| (fr.time_s, c)))
                .collect(),
            _ => Vec::new(),
        };
        let top = observed
            .iter()
            .chain(&predicted)
            .map(|(_, c)| *c)
            .max()
            .unwrap_or(1)
            .max(1) as f64
            + 0.5;
        let mut chart = ChartBuilder::on(root)
            .caption("Ground contacts", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(t0..t1, -0.2..top)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("contact stretches")
            // Counts are whole numbers: one tick each.
            .y_labels(top.ceil() as usize + 1)
            .y_label_formatter(&|v| format!("{v:.0}"))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        // The prediction first, a broad pale line under the observed points: both
        // sit on whole counts, and a dot on the line is where they agree.
        if !predicted.is_empty() {
            let pred_colour = RGBColor(255, 127, 14);
            chart
                .draw_series(LineSeries::new(
                    predicted.iter().map(|&(t, c)| (t, c as f64)),
                    pred_colour.mix(0.5).stroke_width(10),
                ))?
                .label("predicted (gait model, at the frame's phase)")
                .legend(move |(x, y)| {
                    PathElement::new(
                        vec![(x, y), (x + 16, y)],
                        pred_colour.mix(0.5).stroke_width(10),
                    )
                });
        }
        let obs_colour = RGBColor(31, 119, 180);
        chart
            .draw_series(
                observed
                    .iter()
                    .map(|&(t, c)| Circle::new((t, c as f64), 3, obs_colour.filled())),
            )?
            .label("observed")
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, obs_colour.filled()));
        let drawn = observed
            .iter()
            .chain(&predicted)
            .map(|&(t, c)| (t, c as f64));
        let corner = legend_corner(
            drawn,
            (t0, t1),
            (-0.2, top),
            chart.plotting_area().dim_in_pixel(),
            2,
            44,
        );
        chart
            .configure_series_labels()
            .position(corner)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    }
}

/// `overlay.mp4`, written while the frames stream past: the video with the blocks,
/// every band (green: detected, orange: placed by the body fit; filled: touching the
/// floor) and its number, the centroid's path so far, and the frame's contact count.
pub struct Overlay {
    sink: OverlaySink,
    tmp: PathBuf,
    path: PathBuf,
    drawer: Drawer,
}

/// Draws tracks on frames; remembers the centroid's path.
struct Drawer {
    trail: Vec<Point>,
    blocks: Vec<Vector<Point>>,
    image_from_floor: nalgebra::Matrix3<f64>,
}

impl Drawer {
    fn new(calibration: &FloorCalibration) -> Drawer {
        let blocks = calibration
            .block_fits
            .iter()
            .map(|b| {
                b.corners_px
                    .iter()
                    .map(|c| pt(Point2::new(c[0], c[1])))
                    .collect()
            })
            .collect();
        Drawer {
            trail: Vec::new(),
            blocks,
            image_from_floor: calibration.image_from_floor(),
        }
    }

    fn draw(&mut self, frame: &Frame, track: &FrameTrack, path: &Path) -> Result<Mat> {
        let mut img = crate::calibration::blocks::frame_to_mat(frame)?;
        let blue = Scalar::new(255.0, 200.0, 0.0, 0.0);
        for b in &self.blocks {
            let mut one: Vector<Vector<Point>> = Vector::new();
            one.push(b.clone());
            imgproc::polylines(&mut img, &one, true, blue, 2, imgproc::LINE_AA, 0)
                .map_err(cv(path))?;
        }
        if let Some(c) = track.centroid {
            let px = homography::apply(&self.image_from_floor, &c);
            self.trail.push(pt(px));
        }
        if self.trail.len() > 1 {
            let mut one: Vector<Vector<Point>> = Vector::new();
            one.push(self.trail.iter().copied().collect());
            imgproc::polylines(
                &mut img,
                &one,
                false,
                Scalar::new(40.0, 40.0, 230.0, 0.0),
                2,
                imgproc::LINE_AA,
                0,
            )
            .map_err(cv(path))?;
        }
        for (m, b) in track.bands.iter().enumerate() {
            let Some(b) = b else { continue };
            let colour = match b.status {
                BandStatus::Detected => Scalar::new(60.0, 220.0, 60.0, 0.0),
                BandStatus::Interpolated => Scalar::new(0.0, 150.0, 255.0, 0.0),
            };
            let thickness = if b.contact { -1 } else { 1 };
            imgproc::circle(
                &mut img,
                pt(b.pixel),
                4,
                colour,
                thickness,
                imgproc::LINE_AA,
                0,
            )
            .map_err(cv(path))?;
            // The label beside the body, across it from the band, on alternate sides
            // band by band: bands seen end-on crowd together.
            let near = |k: Option<usize>| {
                k.and_then(|k| track.bands.get(k)?.as_ref())
                    .map(|b| b.pixel)
            };
            let along = match (near(m.checked_sub(1)), near(Some(m + 1))) {
                (Some(a), Some(c)) => c - a,
                (Some(a), None) => b.pixel - a,
                (None, Some(c)) => c - b.pixel,
                (None, None) => nalgebra::Vector2::new(1.0, 0.0),
            };
            let across = nalgebra::Vector2::new(-along.y, along.x)
                .try_normalize(1e-9)
                .unwrap_or_else(|| nalgebra::Vector2::new(0.0, -1.0));
            let side = if m % 2 == 0 { 1.0 } else { -1.0 };
            let text = m.to_string();
            // put_text anchors the text's lower left corner: centre it on the spot.
            let half = nalgebra::Vector2::new(3.5 * text.len() as f64, -4.0);
            outlined_text(
                &mut img,
                &text,
                pt(b.pixel + across * (12.0 * side) - half),
                0.4,
                Scalar::all(255.0),
                path,
            )?;
        }
        let status = match track.contacts {
            Some(c) => format!(
                "frame {}  t = {:.2} s  contacts {c}",
                track.frame, track.time_s
            ),
            None => format!(
                "frame {}  t = {:.2} s  body not found",
                track.frame, track.time_s
            ),
        };
        outlined_text(
            &mut img,
            &status,
            Point::new(12, 28),
            0.7,
            Scalar::all(255.0),
            path,
        )?;
        Ok(img)
    }
}

impl std::fmt::Debug for Overlay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Overlay")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

/// Where the overlay's frames go: an `ffmpeg` process (x264 at `veryfast`), or,
/// where there is no `ffmpeg` to run, OpenCV's writer (x264 at its `medium`, or
/// MPEG-4 part 2).
enum OverlaySink {
    Pipe(EncoderPipe),
    OpenCv(FrameSink),
}

impl OverlaySink {
    /// OpenCV's writer: H.264, or MPEG-4 part 2 where it has no H.264 encoder.
    fn opencv(tmp: &Path, fps: f64, w: u32, h: u32) -> Result<OverlaySink> {
        FrameSink::create(tmp, Codec::Avc1, fps, w, h)
            .or_else(|_| FrameSink::create(tmp, Codec::Mp4v, fps, w, h))
            .map(OverlaySink::OpenCv)
    }

    fn write(&mut self, img: &Mat) -> Result<()> {
        match self {
            OverlaySink::Pipe(pipe) => pipe.write_mat(img),
            OverlaySink::OpenCv(sink) => sink.write_mat(img),
        }
    }

    fn finish(self) -> Result<()> {
        match self {
            OverlaySink::Pipe(pipe) => pipe.finish(),
            OverlaySink::OpenCv(sink) => sink.finish(),
        }
    }

    fn abandon(self) {
        match self {
            OverlaySink::Pipe(pipe) => pipe.abandon(),
            OverlaySink::OpenCv(sink) => sink.close(),
        }
    }
}

/// The program [`Overlay`] encodes with.
const ENCODER: &str = "ffmpeg";

impl Overlay {
    /// Starts `path` (written under a temporary name until [`Overlay::finish`]).
    pub fn create(path: &Path, fps: f64, calibration: &FloorCalibration) -> Result<Overlay> {
        Overlay::create_with(ENCODER, path, fps, calibration)
    }

    fn create_with(
        encoder: &str,
        path: &Path,
        fps: f64,
        calibration: &FloorCalibration,
    ) -> Result<Overlay> {
        let tmp = temporary_path(path);
        let [w, h] = calibration.image_size;
        let sink = match EncoderPipe::create(encoder, &tmp, fps, w, h)? {
            Some(pipe) => OverlaySink::Pipe(pipe),
            None => OverlaySink::opencv(&tmp, fps, w, h)?,
        };
        Ok(Overlay {
            sink,
            tmp,
            path: path.to_path_buf(),
            drawer: Drawer::new(calibration),
        })
    }

    /// Draws and appends one frame.
    pub fn add(&mut self, frame: &Frame, track: &FrameTrack) -> Result<()> {
        let img = self.drawer.draw(frame, track, &self.path)?;
        self.sink.write(&img)
    }

    /// Whether the frames go through an `ffmpeg` process (else OpenCV's writer).
    #[cfg(test)]
    fn piped(&self) -> bool {
        matches!(self.sink, OverlaySink::Pipe(_))
    }

    /// Closes the video (read back by its sink: [`crate::video::check_written`]) and
    /// gives it its name.
    pub fn finish(self) -> Result<()> {
        if let Err(e) = self.sink.finish() {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(e);
        }
        commit_temporary(&self.tmp, &self.path)
    }

    /// Closes and removes the unfinished video.
    pub fn abandon(self) {
        self.sink.abandon();
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// Writes `frame` with `track` drawn on it as a PNG (a quick look at one frame).
pub fn snapshot_png(
    path: &Path,
    frame: &Frame,
    track: &FrameTrack,
    calibration: &FloorCalibration,
) -> Result<()> {
    let img = Drawer::new(calibration).draw(frame, track, path)?;
    super::calibration::encode_png(path, &img)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The helical-rolling sample's first frame, its calibration, and a track with
    /// no body found (the overlay draws the blocks and the frame's status).
    fn overlay_inputs() -> Result<(Frame, FloorCalibration, FrameTrack)> {
        let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/helical-rolling");
        let layout = crate::config::FloorLayout::load(&sample.join("floor.toml"))?;
        let frame = crate::video::read_frame(&sample.join("video.mp4"), 0)?;
        let calibration = crate::calibration::calibrate(&frame, &layout)?;
        let lost = FrameTrack {
            frame: 0,
            time_s: 0.0,
            bands: Vec::new(),
            centroid: None,
            contacts: None,
            fit_rms_px: None,
            tipping: false,
        };
        Ok((frame, calibration, lost))
    }

    #[test]
    fn an_overlay_is_written_whole_or_not_at_all_whatever_its_encoder() -> Result<()> {
        let (frame, calibration, lost) = overlay_inputs()?;
        let dir = tempfile::tempdir().map_err(|e| crate::error::Error::Model(e.to_string()))?;
        // `ffmpeg` itself, and one without libx264 (it reads its input, then fails).
        let without_x264 = crate::video::tests::script(
            dir.path(),
            "no-x264",
            "head -c 3000000 >/dev/null; echo \"Unknown encoder 'libx264'\" >&2; exit 1",
        )
        .map_err(|e| crate::error::Error::Model(e.to_string()))?;
        let without_x264 = without_x264.to_string_lossy().into_owned();
        for (encoder, piped) in [("ffmpeg", true), (without_x264.as_str(), false)] {
            let path = dir.path().join(format!("{}.mp4", piped));
            let mut overlay = Overlay::create_with(encoder, &path, 30.0, &calibration)?;
            for _ in 0..5 {
                overlay.add(&frame, &lost)?;
            }
            assert_eq!(overlay.piped(), piped, "{encoder}");
            overlay.finish()?;
            let source = crate::video::FrameSource::open(&path)?;
            assert_eq!(source.frame_count(), 5, "{encoder}");
            assert!(!temporary_path(&path).exists());
        }
        // An encoder that runs out of disk: the error comes back through `add` or
        // `finish`, in its words, and no file is left.
        let full = crate::video::tests::script(
            dir.path(),
            "disk-full",
            "case \"$*\" in *lavfi*) exit 0;; esac\nhead -c 5000000 >/dev/null\necho 'No space left on device' >&2\nexit 1",
        )
        .map_err(|e| crate::error::Error::Model(e.to_string()))?;
        let path = dir.path().join("full.mp4");
        let mut overlay = Overlay::create_with(&full.to_string_lossy(), &path, 30.0, &calibration)?;
        let added = (0..20).try_for_each(|_| overlay.add(&frame, &lost));
        let error = match added {
            Ok(()) => overlay.finish().err(),
            Err(e) => {
                overlay.abandon();
                Some(e)
            }
        };
        let error = error.ok_or_else(|| crate::error::Error::Model("no error".into()))?;
        assert!(
            error.to_string().contains("No space left on device"),
            "{error}"
        );
        assert!(!path.exists() && !temporary_path(&path).exists());
        // Abandoned half-way: no file either, and the encoder stopped.
        let path = dir.path().join("abandoned.mp4");
        let mut overlay = Overlay::create_with("ffmpeg", &path, 30.0, &calibration)?;
        for _ in 0..3 {
            overlay.add(&frame, &lost)?;
        }
        let started = std::time::Instant::now();
        while !temporary_path(&path).exists() && started.elapsed().as_secs() < 5 {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        assert!(
            temporary_path(&path).exists(),
            "the encoder writes its file"
        );
        overlay.abandon();
        assert!(!path.exists() && !temporary_path(&path).exists());
        Ok(())
    }

    /// Encoders that exit 0 on a file they did not write whole (FFmpeg 5.1 does, when
    /// the disk fills as it writes the file's end): the overlay reads its file back.
    #[test]
    fn an_overlay_its_encoder_did_not_write_whole_is_refused() -> Result<()> {
        let (frame, calibration, lost) = overlay_inputs()?;
        let dir = tempfile::tempdir().map_err(|e| crate::error::Error::Model(e.to_string()))?;
        let video = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/helical-rolling/video.mp4");
        // Each passes the probe, reads every frame, then writes its file quietly.
        let head =
            "case \"$*\" in *lavfi*) exit 0;; esac\nfor a; do out=$a; done\ncat >/dev/null\n";
        let cases = [
            (
                "torn",
                format!("head -c 20000 '{}' > \"$out\"", video.display()),
                "does not open as one",
            ),
            (
                "short",
                format!(
                    "ffmpeg -v error -y -i '{}' -frames:v 3 -c copy -f mp4 \"$out\"",
                    video.display()
                ),
                "holds 3 of its 5 frames",
            ),
            (
                "trailer",
                format!(
                    "ffmpeg -v error -y -i '{}' -frames:v 5 -c copy -f mp4 \"$out\"\necho \"Error writing trailer of $out: No space left on device\" >&2",
                    video.display()
                ),
                "the encoder reported an error: Error writing trailer",
            ),
        ];
        for (name, body, said) in cases {
            let encoder = crate::video::tests::script(dir.path(), name, &format!("{head}{body}"))
                .map_err(|e| crate::error::Error::Model(e.to_string()))?;
            let path = dir.path().join(format!("{name}.mp4"));
            let mut overlay =
                Overlay::create_with(&encoder.to_string_lossy(), &path, 30.0, &calibration)?;
            assert!(overlay.piped(), "{name}");
            for _ in 0..5 {
                overlay.add(&frame, &lost)?;
            }
            let error = overlay.finish().err().map(|e| e.to_string());
            assert!(
                error.as_deref().is_some_and(|e| e.contains(said)),
                "{name}: {error:?}"
            );
            assert!(!path.exists() && !temporary_path(&path).exists(), "{name}");
        }
        Ok(())
    }

    #[test]
    fn uncertainties_read_to_two_significant_figures() {
        let show = |v: Option<f64>| fmt_opt(v, significant_decimals(v, 2));
        assert_eq!(show(Some(0.004)), "0.0040");
        assert_eq!(show(Some(7.9)), "7.9");
        assert_eq!(show(Some(0.79)), "0.79");
        assert_eq!(show(Some(12.3)), "12");
        assert_eq!(show(None), "–");
        assert_eq!(show(Some(0.0)), "0");
    }

    fn contacts(histogram: &[(usize, usize)]) -> ContactsSummary {
        let counts: Vec<usize> = histogram
            .iter()
            .flat_map(|&(c, n)| std::iter::repeat_n(c, n))
            .collect();
        ContactsSummary::observed(&counts)
    }

    #[test]
    fn a_near_tie_of_the_observed_mode_is_said() {
        let tie = contacts(&[(1, 86), (2, 88), (3, 6)]);
        assert!(tie.observed_mode_near_tie);
        let line = near_tie_line(&tie).expect("a line");
        assert!(
            line.contains("88 frames of 2 contacts against 86 of 1")
                && line.contains("1.1 % of the 180 frames"),
            "{line}"
        );
        // A lead of 20 of 100 frames is not a tie; one count alone has no runner-up.
        assert!(!contacts(&[(1, 40), (2, 60)]).observed_mode_near_tie);
        let one = contacts(&[(2, 50)]);
        assert!(!one.observed_mode_near_tie && one.observed_mode_margin.is_none());
    }
}
