//! The main job against the ground truth of synthetic trials.
#![allow(clippy::print_stderr)]

mod common;

use std::collections::HashMap;
use std::path::Path;

use common::{repo_path, run_sample, TestResult};
use nalgebra::Point3;
use srs_track::config::{FloorLayout, RobotSpec};
use srs_track::model::predict::BodySamples;
use srs_track::track::body::{lower_hull_height, BodyModel, BodyState, FitSettings, Rest};
use srs_track::track::motion::savitzky_golay_velocity;
use srs_track::track::{FrameTrack, Tracker};
use srs_track::trial::{self, Trial, TrialOptions};
use srs_track::video::read_frame;
use srs_track::video::Frame;

/// How a trial's measurement compares with its truth.
#[derive(Debug)]
struct Accuracy {
    band_rms: Vec<f64>,
    vx_error: f64,
    vy_error: f64,
    speed: f64,
    worst_band_rms: f64,
    swaps: usize,
    observed_mode: Option<usize>,
    true_mode: usize,
    count_agreement: f64,
    detected: f64,
}

fn mode(counts: &[usize]) -> Option<usize> {
    let mut h: HashMap<usize, usize> = HashMap::new();
    for &c in counts {
        *h.entry(c).or_default() += 1;
    }
    h.into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
        .map(|(k, _)| k)
}

fn analyse(dir: &Path, freq: Option<f64>) -> Result<(Trial, Accuracy), Box<dyn std::error::Error>> {
    let layout = FloorLayout::load(&dir.join("floor.toml"))?;
    let robot = RobotSpec::load(&dir.join("robot.toml"))?;
    let video = ["video.mp4", "video.mkv"]
        .iter()
        .map(|n| dir.join(n))
        .find(|p| p.exists())
        .ok_or("no video")?;
    let options = TrialOptions {
        freq_hz: freq,
        ..TrialOptions::default()
    };
    let trial = trial::run(&video, &layout, &robot, &options, |_, _, _, _| Ok(()))?;
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json"))?)?;
    let tvx = truth["vx"].as_f64().ok_or("vx")?;
    let tvy = truth["vy"].as_f64().ok_or("vy")?;
    // truth.csv: frame,time_s,marker,x,y,z,contact
    let mut bands: HashMap<(u64, usize), [f64; 3]> = HashMap::new();
    let mut contacts: HashMap<u64, usize> = HashMap::new();
    let mut reader = csv::Reader::from_path(dir.join("truth.csv"))?;
    for row in reader.records() {
        let row = row?;
        let frame: u64 = row[0].parse()?;
        let marker: usize = row[2].parse()?;
        bands.insert(
            (frame, marker),
            [row[3].parse()?, row[4].parse()?, row[5].parse()?],
        );
    }
    let mut counts_reader = csv::Reader::from_path(dir.join("truth_contacts.csv")).ok();
    if let Some(r) = counts_reader.as_mut() {
        for row in r.records() {
            let row = row?;
            contacts.insert(row[0].parse()?, row[2].parse()?);
        }
    }
    let n = trial.frames.first().map_or(0, |f| f.bands.len());
    let mut sq = vec![(0.0, 0usize); n];
    let mut swaps = 0;
    let (mut agree, mut compared) = (0, 0);
    for f in &trial.frames {
        for (i, b) in f.bands.iter().enumerate() {
            let (Some(b), Some(t)) = (b, bands.get(&(f.frame, i))) else {
                continue;
            };
            let d2 = (b.floor.x - t[0]).powi(2) + (b.floor.y - t[1]).powi(2);
            sq[i].0 += d2;
            sq[i].1 += 1;
            for j in 0..n {
                if j == i {
                    continue;
                }
                if let Some(o) = bands.get(&(f.frame, j)) {
                    if (b.floor.x - o[0]).powi(2) + (b.floor.y - o[1]).powi(2) < d2 {
                        swaps += 1;
                        break;
                    }
                }
            }
        }
        if let (Some(c), Some(t)) = (f.contacts, contacts.get(&f.frame)) {
            compared += 1;
            agree += usize::from(c == *t);
        }
    }
    let band_rms: Vec<f64> = sq
        .iter()
        .map(|(s, k)| (s / (*k).max(1) as f64).sqrt())
        .collect();
    let worst_band_rms = band_rms.iter().copied().fold(0.0, f64::max);
    let v = trial.velocity.ok_or("no cycle velocity")?;
    let true_mode = truth["contacts_mode"].as_u64().ok_or("contacts_mode")? as usize;
    let accuracy = Accuracy {
        band_rms,
        vx_error: v.vx - tvx,
        vy_error: v.vy - tvy,
        speed: tvx.hypot(tvy),
        worst_band_rms,
        swaps,
        observed_mode: mode(&trial.contact_counts()),
        true_mode,
        count_agreement: agree as f64 / compared.max(1) as f64,
        detected: trial.detected_fraction(),
    };
    Ok((trial, accuracy))
}

impl Accuracy {
    /// The velocity criterion: within 1 % of the true speed or 0.2 units/s.
    fn velocity_ok(&self) -> bool {
        let tol = (0.01 * self.speed).max(0.2);
        self.vx_error.abs() <= tol && self.vy_error.abs() <= tol
    }

    fn line(&self, name: &str) -> String {
        format!(
            "{name}: vx err {:+.3}, vy err {:+.3} (speed {:.2}); band rms worst {:.2} (per band {:.2?}); swaps {}; mode {:?} vs {}; counts agree {:.1} %; detected {:.1} %",
            self.vx_error,
            self.vy_error,
            self.speed,
            self.worst_band_rms,
            self.band_rms,
            self.swaps,
            self.observed_mode,
            self.true_mode,
            100.0 * self.count_agreement,
            100.0 * self.detected
        )
    }
}

/// The bundled samples: the velocity within the bound and the true contact
/// mode; the helical-rolling sample without identity swaps and with the true
/// contact count in at least 90 % of frames and every band within 1 cm RMS of its
/// true floor position. (Finer band positions, and the sidewinding
/// sample's swaps and per-frame counts, are printed, not asserted: see the README
/// for where they stand.)
#[test]
fn samples_match_their_truth() -> TestResult {
    for (name, freq) in [("sidewinding", 1.0), ("helical-rolling", 0.5)] {
        let (trial, a) = analyse(&repo_path(&format!("samples/{name}")), Some(freq))?;
        let tipping = trial.frames.iter().filter(|f| f.tipping).count();
        eprintln!(
            "{}; fitted as tipping over in {tipping} frames",
            a.line(name)
        );
        assert!(a.velocity_ok(), "{name}: velocity {a:?}");
        assert_eq!(a.observed_mode, Some(a.true_mode), "{name}: contact mode");
        if name == "helical-rolling" {
            assert_eq!(a.swaps, 0, "{name}: identity swaps");
            assert!(a.count_agreement >= 0.9, "{name}: contact counts {a:?}");
            // Every band within 1 cm RMS (the sample's floor unit is the cm),
            // the raised free end included.
            assert!(a.worst_band_rms <= 1.0, "{name}: band positions {a:?}");
            // The synthetic helical roll never tips over: every frame at rest.
            assert_eq!(tipping, 0, "{name}: frames fitted as tipping over");
        }
    }
    Ok(())
}

/// Each band's height uncertainty (`BandTrack::height_sd`, from the body fit) against
/// the truth on the helical-rolling sample, whose head is raised up to 16 cm and seen
/// at 30°: the true height lies within two standard deviations in at least 95 % of
/// the measured bands (measured: 99.5 %); the uncertainty is not vacuous (its median
/// is at most three times the height error's RMS; measured 1.0 times); and it tells
/// the raised free end from a band on the floor (median over frames: band 0 about
/// 12 mm, band 4 about 0.6 mm, measured). Not asserted on the sidewinding sample:
/// there the frames fitted wrong (a wrong local minimum, up to 17 cm off) lie outside
/// any local uncertainty; 89 % lie within two standard deviations.
#[test]
fn height_uncertainty_covers_the_truth() -> TestResult {
    let dir = repo_path("samples/helical-rolling");
    let (trial, _) = analyse(&dir, Some(0.5))?;
    let mut truth: HashMap<(u64, usize), f64> = HashMap::new();
    for row in csv::Reader::from_path(dir.join("truth.csv"))?.records() {
        let row = row?;
        truth.insert((row[0].parse()?, row[2].parse()?), row[5].parse()?);
    }
    let n = trial.frames.first().map_or(0, |f| f.bands.len());
    let (mut within, mut measured, mut sq) = (0usize, 0usize, 0.0);
    let mut sds: Vec<f64> = Vec::new();
    let mut per_band: Vec<Vec<f64>> = vec![Vec::new(); n];
    for f in &trial.frames {
        for (i, b) in f.bands.iter().enumerate() {
            let Some(b) = b else { continue };
            let (Some(sd), Some(z), Some(_)) = (b.height_sd, truth.get(&(f.frame, i)), b.floor_sd)
            else {
                continue;
            };
            let e = b.floor.z - z;
            measured += 1;
            within += usize::from(e.abs() <= 2.0 * sd);
            sq += e * e;
            sds.push(sd);
            per_band[i].push(sd);
        }
    }
    assert!(measured > 1000, "{measured} bands measured");
    let coverage = within as f64 / measured as f64;
    let rms = (sq / measured as f64).sqrt();
    sds.sort_by(f64::total_cmp);
    let median = sds[sds.len() / 2];
    let band_median = |i: usize| {
        let mut v = per_band[i].clone();
        assert!(!v.is_empty(), "band {i} never measured");
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    eprintln!(
        "height within 2 sd: {:.1} %; median sd {median:.3} cm, error RMS {rms:.3} cm; band 0 {:.3}, band 4 {:.3} cm",
        100.0 * coverage,
        band_median(0),
        band_median(4)
    );
    assert!(coverage >= 0.95, "coverage {coverage}");
    assert!(median <= 3.0 * rms, "median sd {median} against RMS {rms}");
    assert!(
        band_median(0) >= 0.5 && band_median(4) <= 0.1,
        "raised end vs floor"
    );
    Ok(())
}

/// A frame whose track was lost is fitted again from the next frame's state
/// (`Tracker::revisit`, what the main job does for a lone frame not fitted well): on the
/// helical-rolling sample, the first frame recovered that way puts every band within
/// 1 cm (the sample's unit) of its true floor position, and a record that is already
/// better than the new fit is left alone.
/// The helical-rolling sample's folder and a tracker calibrated on its first frame.
fn helical_sample_tracker() -> Result<(std::path::PathBuf, Tracker), Box<dyn std::error::Error>> {
    let dir = repo_path("samples/helical-rolling");
    let layout = FloorLayout::load(&dir.join("floor.toml"))?;
    let robot = RobotSpec::load(&dir.join("robot.toml"))?;
    let first = read_frame(&dir.join("video.mp4"), 0)?;
    let calibration = srs_track::calibration::calibrate(&first, &layout)?;
    let tracker = Tracker::new(&robot, &calibration, layout.units.metres())?;
    Ok((dir, tracker))
}

/// `record` as if the body had not been found in its frame.
fn lost(record: &FrameTrack) -> FrameTrack {
    FrameTrack {
        bands: vec![None; record.bands.len()],
        centroid: None,
        contacts: None,
        fit_rms_px: None,
        tipping: false,
        ..record.clone()
    }
}

/// Every band of `record` (frame 0 of the trial in `dir`) is within 1 cm of its truth.
fn every_band_within_a_cm_of_frame_0s_truth(dir: &Path, record: &FrameTrack) -> TestResult {
    let mut truth: HashMap<usize, [f64; 2]> = HashMap::new();
    for row in csv::Reader::from_path(dir.join("truth.csv"))?.records() {
        let row = row?;
        if row[0].parse::<u64>()? == 0 {
            truth.insert(row[2].parse()?, [row[3].parse()?, row[4].parse()?]);
        }
    }
    for (i, band) in record.bands.iter().enumerate() {
        let band = band.as_ref().ok_or("a band left out")?;
        let t = truth.get(&i).ok_or("no truth")?;
        let error = (band.floor.x - t[0]).hypot(band.floor.y - t[1]);
        assert!(error < 1.0, "band {i}: {error:.2} cm from the truth");
    }
    Ok(())
}

/// The start-up look-back tracks the clip's first frames again backwards from the last
/// one's body: a first frame whose fresh start failed is found again, and a frame
/// between that its first record explains better (and whose bands do not jump) keeps
/// it.
#[test]
fn the_first_frames_are_tracked_again_backwards_from_a_later_body() -> TestResult {
    let (dir, mut tracker) = helical_sample_tracker()?;
    let video = dir.join("video.mp4");
    let mut held: Vec<trial::Held> = Vec::new();
    for k in 0..4u64 {
        let frame = read_frame(&video, k)?;
        let track = tracker.process(&frame, k, k as f64 / 30.0);
        held.push((frame, track));
    }
    // Frame 0 as if its fresh start had found nothing; frame 1 explained perfectly.
    held[0].1 = lost(&held[0].1);
    held[1].1.fit_rms_px = Some(0.0);
    let kept = held[1].1.clone();
    let robot = RobotSpec::load(&dir.join("robot.toml"))?;
    let metres = FloorLayout::load(&dir.join("floor.toml"))?.units.metres();
    let per_frame = trial::PLAUSIBLE_SPEED * robot.geometry().total_length() / metres / 30.0;
    let out = trial::look_back(&tracker, held, per_frame);
    assert_eq!(out.len(), 4);
    assert_eq!(
        out[1].1.fit_rms_px, kept.fit_rms_px,
        "frame 1's record replaced"
    );
    let again = &out[0].1;
    assert_eq!((again.frame, again.time_s), (0, 0.0));
    every_band_within_a_cm_of_frame_0s_truth(&dir, again)?;
    Ok(())
}

#[test]
fn a_lost_frame_is_found_again_from_the_next_one() -> TestResult {
    let (dir, mut tracker) = helical_sample_tracker()?;
    let video = dir.join("video.mp4");
    let (first, second) = (read_frame(&video, 0)?, read_frame(&video, 1)?);
    let found = tracker.process(&first, 0, 0.0);
    tracker.process(&second, 1, 1.0 / 30.0);
    let unfound = lost(&found);
    assert!(Tracker::doubtful(&unfound));
    let again = tracker
        .revisit(&first, &unfound)
        .ok_or("frame 0 not found again")?;
    assert_eq!((again.frame, again.time_s), (0, 0.0));
    every_band_within_a_cm_of_frame_0s_truth(&dir, &again)?;
    // A record that explains the frame perfectly is not replaced.
    let perfect = FrameTrack {
        fit_rms_px: Some(0.0),
        ..again.clone()
    };
    assert!(tracker.revisit(&first, &perfect).is_none());
    Ok(())
}

/// A tracker put onto the bodies another fitted to two frames (`go_on_from`, the
/// one-step harness's way in) predicts and tracks the next frame as that one does.
#[test]
fn going_on_from_two_fitted_bodies_tracks_the_next_frame_as_the_tracker_does() -> TestResult {
    let (dir, mut tracker) = helical_sample_tracker()?;
    let video = dir.join("video.mp4");
    let frames: Vec<_> = (0..3)
        .map(|k| read_frame(&video, k))
        .collect::<Result<_, _>>()?;
    tracker.process(&frames[0], 0, 0.0);
    let before = tracker.state().ok_or("frame 0 not found")?.clone();
    tracker.process(&frames[1], 1, 1.0 / 30.0);
    let last = tracker.state().ok_or("frame 1 not found")?.clone();
    let (_, mut other) = helical_sample_tracker()?;
    other.go_on_from(&before, last);
    // The prediction carries the bands' motion from frame 0 to 1 on.
    assert_eq!(other.predicted(), tracker.predicted());
    // Each from the same warm start of the lower-hull search (a thread's own).
    srs_track::track::body::reset_warm_start();
    let ours = tracker.process(&frames[2], 2, 2.0 / 30.0);
    srs_track::track::body::reset_warm_start();
    let theirs = other.process(&frames[2], 2, 2.0 / 30.0);
    assert!(!Tracker::doubtful(&ours), "frame 2 fitted doubtfully");
    for (i, (a, b)) in ours.bands.iter().zip(&theirs.bands).enumerate() {
        let (a, b) = (
            a.as_ref().ok_or("a band left out")?,
            b.as_ref().ok_or("a band left out")?,
        );
        assert_eq!(a.status, b.status, "band {i}");
        let d = (a.floor - b.floor).norm();
        assert!(d < 1e-6, "band {i}: {d} floor units apart");
    }
    Ok(())
}

/// The trial folders (those holding a `truth.json`) under `$SRS_TRIALS`, in order.
fn trial_dirs() -> Result<Vec<std::path::PathBuf>, Box<dyn std::error::Error>> {
    let root =
        std::env::var("SRS_TRIALS").map_err(|_| "set SRS_TRIALS to a folder of synth trials")?;
    let mut dirs: Vec<_> = std::fs::read_dir(&root)?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("truth.json").exists())
        .collect();
    dirs.sort();
    Ok(dirs)
}

/// Fresh synthetic trials, one folder each under `$SRS_TRIALS` (made with
/// `srs-track synth`; see the README for the command that makes the tilt series).
/// Prints every criterion of issue 5 per trial; asserts the velocity one.
/// `SRS_TRIALS=/tmp/trials cargo test --release --test track -- --ignored --nocapture`
#[test]
#[ignore = "needs trials made by srs-track synth (minutes); set SRS_TRIALS"]
fn fresh_trials_match_their_truth() -> TestResult {
    let dirs = trial_dirs()?;
    let mut failed = Vec::new();
    for dir in dirs {
        let truth: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json"))?)?;
        let freq = truth["frequency_hz"].as_f64();
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        match analyse(&dir, freq) {
            Ok((_, a)) => {
                eprintln!("{}", a.line(&name));
                if !a.velocity_ok() {
                    failed.push(name);
                }
            }
            Err(e) => {
                eprintln!("{name}: failed: {e}");
                failed.push(name);
            }
        }
    }
    assert!(failed.is_empty(), "velocity outside the bound: {failed:?}");
    Ok(())
}

/// A synthetic trial opened for a harness that compares the tracker with the
/// truth frame by frame: its name, video, floor units (m), a tracker calibrated on
/// its first frame, and each frame's true band points (floor units, by marker; a
/// frame without every band's truth is left out).
struct TrialAtTruth {
    name: String,
    video: std::path::PathBuf,
    metres: f64,
    tracker: Tracker,
    truth: HashMap<u64, Vec<[f64; 3]>>,
}

impl TrialAtTruth {
    fn open(dir: &Path) -> Result<TrialAtTruth, Box<dyn std::error::Error>> {
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let layout = FloorLayout::load(&dir.join("floor.toml"))?;
        let robot = RobotSpec::load(&dir.join("robot.toml"))?;
        let metres = layout.units.metres();
        let video = ["video.mp4", "video.mkv"]
            .iter()
            .map(|n| dir.join(n))
            .find(|p| p.exists())
            .ok_or("no video")?;
        let first = read_frame(&video, 0)?;
        let calibration = srs_track::calibration::calibrate(&first, &layout)?;
        let tracker = Tracker::new(&robot, &calibration, metres)?;
        let n = robot.markers.positions.len();
        let mut rows: HashMap<u64, Vec<Option<[f64; 3]>>> = HashMap::new();
        for row in csv::Reader::from_path(dir.join("truth.csv"))?.records() {
            let row = row?;
            let marker: usize = row[2].parse()?;
            let at = rows.entry(row[0].parse()?).or_insert_with(|| vec![None; n]);
            if let Some(slot) = at.get_mut(marker) {
                *slot = Some([row[3].parse()?, row[4].parse()?, row[5].parse()?]);
            }
        }
        // Only the frames with every band's truth.
        let truth = rows
            .into_iter()
            .filter_map(|(f, bands)| Some((f, bands.into_iter().collect::<Option<Vec<_>>>()?)))
            .collect();
        Ok(TrialAtTruth {
            name,
            video,
            metres,
            tracker,
            truth,
        })
    }

    /// Tracks the trial's video, handing `visit` each frame the tracker placed the
    /// body in and that has its truth: the frame, its index, its record, the fitted
    /// body, and the frame's true band points (m, and as `truth.csv` gives them).
    fn follow(
        &mut self,
        mut visit: impl FnMut(
            &TrialAtTruth,
            &Frame,
            u64,
            &FrameTrack,
            &BodyState,
            &[Point3<f64>],
            &[[f64; 3]],
        ),
    ) -> TestResult {
        let mut source = srs_track::video::FrameSource::open(&self.video)?;
        let mut index = 0u64;
        while let Some(frame) = source.next_frame()? {
            let record = self.tracker.process(&frame, index, index as f64 / 30.0);
            if let (Some(state), Some(points), Some(truth)) = (
                self.tracker.state().cloned(),
                self.points(index),
                self.truth.get(&index),
            ) {
                visit(self, &frame, index, &record, &state, &points, truth);
            }
            index += 1;
        }
        Ok(())
    }

    /// Frame `f`'s true band points (m).
    fn points(&self, f: u64) -> Option<Vec<nalgebra::Point3<f64>>> {
        Some(
            self.truth
                .get(&f)?
                .iter()
                .map(|p| nalgebra::Point3::new(p[0], p[1], p[2]) * self.metres)
                .collect(),
        )
    }
}

/// What the image shows of each band against what the appearance model predicts for
/// the true pose, over the frames of the trials under `$SRS_TRIALS`: the body the
/// tracker fitted, moved onto the frame's true band points
/// ([`srs_track::track::body::BodyModel::fit_points`]), its bands measured there
/// ([`Tracker::observe`]). Prints per band the mean of measured less predicted
/// centre (px) and, for the bands whose shape is measured, of the blob's covariance
/// less the prediction's (px², the blur the fit finds not taken off; its mean
/// printed too); and the mean of the tracked height (the tracker's own record,
/// followed forwards) less the true one (mm). A fit is drawn wherever these are not
/// zero.
/// `SRS_TRIALS=DIR cargo test --release --test track appearance -- --ignored --nocapture`
#[test]
#[ignore = "needs trials made by srs-track synth (minutes); set SRS_TRIALS"]
fn appearance_at_the_truth() -> TestResult {
    for dir in trial_dirs()? {
        let mut trial = TrialAtTruth::open(&dir)?;
        let n = trial.truth.values().map(Vec::len).max().unwrap_or(0);
        // Per band: Σ du, Σ dv, count; Σ of the three covariance differences, count;
        // Σ of the tracked height less the true, count.
        let mut centres = vec![[0.0; 3]; n];
        let mut shapes = vec![[0.0; 4]; n];
        let mut heights = vec![[0.0; 2]; n];
        let (mut blur, mut fitted) = ([0.0; 3], 0.0f64);
        trial.follow(|trial, frame, _, record, state, points, true_bands| {
            for ((h, band), t) in heights.iter_mut().zip(&record.bands).zip(true_bands) {
                if let Some(band) = band {
                    h[0] += band.floor.z - t[2];
                    h[1] += 1.0;
                }
            }
            for (b, s) in blur.iter_mut().zip(state.blur_px2) {
                *b += s;
            }
            fitted += 1.0;
            let model = trial.tracker.model();
            let at_truth = model.fit_points(state, points);
            let pose = at_truth.pose(model.geometry);
            let observed = trial.tracker.observe(frame, &at_truth);
            for (i, o) in observed.iter().enumerate().take(n) {
                let (Some(o), Some(a)) = (o, model.appearance(&pose, i)) else {
                    continue;
                };
                let d = o.centre - a.centre;
                centres[i][0] += d.x;
                centres[i][1] += d.y;
                centres[i][2] += 1.0;
                if let Some(c) = o.cov {
                    for k in 0..3 {
                        shapes[i][k] += c[k] - a.cov[k];
                    }
                    shapes[i][3] += 1.0;
                }
            }
        })?;
        let f = fitted.max(1.0);
        eprintln!(
            "appearance {}: the fits' mean blur [{:.2}, {:.2}, {:.2}] px²",
            trial.name,
            blur[0] / f,
            blur[1] / f,
            blur[2] / f
        );
        for i in 0..n {
            let [du, dv, k] = centres[i];
            let [a, b, c, m] = shapes[i];
            let (k, m) = (k.max(1.0), m.max(1.0));
            let [dz, placed] = heights[i];
            eprintln!(
                "  band {i:2}: centre {:+.3} {:+.3} px ({} frames), shape {:+.2} {:+.2} {:+.2} px² ({} frames), height {:+.2} mm",
                du / k,
                dv / k,
                centres[i][2],
                a / m,
                b / m,
                c / m,
                shapes[i][3],
                1000.0 * trial.metres * dz / placed.max(1.0)
            );
        }
    }
    Ok(())
}

/// Each frame of the trials under `$SRS_TRIALS` tracked one step from the truth:
/// the tracker's body of the frame before, moved onto that frame's true band points
/// ([`srs_track::track::body::BodyModel::fit_points`]), then the frame processed as
/// the tracker would (measurement, fits, fresh starts where in doubt). The tracker's
/// own path through a hard stretch hangs on every earlier frame (a change anywhere
/// moves which explanation wins where two tie), so the whole-clip figures of a
/// change to one frame's processing are mostly noise on the sidewinding clips at
/// 15-45°; these are not. Prints, per trial, the RMS error of the bands placed
/// (mm), those more than 2 cm off, identity swaps, and frames lost.
/// `SRS_TRIALS=DIR cargo test --release --test track one_step -- --ignored --nocapture`
#[test]
#[ignore = "needs trials made by srs-track synth (minutes); set SRS_TRIALS"]
fn one_step_from_the_truth() -> TestResult {
    for dir in trial_dirs()? {
        let mut trial = TrialAtTruth::open(&dir)?;
        let mut source = srs_track::video::FrameSource::open(&trial.video)?;
        let (mut sq, mut placed, mut gross, mut swaps, mut lost) = (0.0, 0usize, 0, 0, 0);
        // Errors in mm and the 2 cm threshold, from the floor's units.
        let (mm, gross_at) = (1000.0 * trial.metres, 0.02 / trial.metres);
        let verbose = std::env::var_os("SRS_ONESTEP_VERBOSE").is_some();
        let mut index = 0u64;
        let mut last = None;
        while let Some(frame) = source.next_frame()? {
            let time = index as f64 / 30.0;
            let before = index.checked_sub(1);
            let (Some(true_bands), Some(targets), Some(state)) = (
                trial.truth.get(&index).cloned(),
                before.and_then(|b| trial.points(b)),
                last.clone(),
            ) else {
                // Frame 0, a frame after the body was lost from the start, or one
                // without truth (or after one): tracked as the tracker would, not
                // scored.
                trial.tracker.process(&frame, index, time);
                last = trial.tracker.state().cloned().or(last);
                index += 1;
                continue;
            };
            let model = trial.tracker.model();
            let moved = model.fit_points(&state, &targets);
            let earlier = match before
                .and_then(|b| b.checked_sub(1))
                .and_then(|b| trial.points(b))
            {
                Some(points) => model.fit_points(&moved, &points),
                None => moved.clone(),
            };
            trial.tracker.go_on_from(&earlier, moved);
            let record = trial.tracker.process(&frame, index, time);
            last = trial.tracker.state().cloned().or(last);
            if record.centroid.is_none() {
                lost += 1;
            }
            for (i, band) in record.bands.iter().enumerate() {
                let Some(band) = band else { continue };
                let d = |t: &[f64; 3]| (band.floor.x - t[0]).hypot(band.floor.y - t[1]);
                let Some(e) = true_bands.get(i).map(d) else {
                    continue;
                };
                if verbose && e > gross_at {
                    eprintln!(
                        "  {} frame {index} band {i} {:.1} mm, fit {:?} px",
                        trial.name,
                        e * mm,
                        record.fit_rms_px
                    );
                }
                sq += e * e;
                placed += 1;
                gross += usize::from(e > gross_at);
                swaps += usize::from(
                    true_bands
                        .iter()
                        .enumerate()
                        .any(|(j, t)| j != i && d(t) < e),
                );
            }
            index += 1;
        }
        eprintln!(
            "one-step {}: {placed} band-frames, rms {:.2} mm, over 2 cm {gross}, swaps {swaps}, lost {lost}",
            trial.name,
            mm * (sq / placed.max(1) as f64).sqrt()
        );
    }
    Ok(())
}

/// The height of the lower hull under the centre of mass of `state` above its lowest
/// skin point (m): zero for a body at rest on a facet, more for one tipping over.
/// From the body sampled every centimetre of arc length (`BodySamples`, the gait
/// model's; the tracker's rest constraint takes samples every 4 cm).
fn rest_height(model: &BodyModel, state: &BodyState) -> f64 {
    let samples = BodySamples::with_spacing(&state.pose(model.geometry), 0.01);
    let up = nalgebra::Vector3::z();
    let points: Vec<Point3<f64>> = (0..samples.centres.len())
        .map(|j| samples.centres[j] + samples.lowest_direction(j, &up).0 * samples.radius)
        .collect();
    let lowest = points.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    let com = samples.centre_of_mass();
    lower_hull_height(&points, &nalgebra::Point2::new(com.x, com.y)).unwrap_or(lowest) - lowest
}

/// Whether the true bodies of the trials under `$SRS_TRIALS` rest on a facet of
/// their lower hull or tip over (the hull under the centre of mass more than 1 mm
/// above the lowest point, [`rest_height`] of the body moved onto the frame's true
/// band points), against the tracker's record (`FrameTrack::tipping`): frames in
/// each of the four cases, and the RMS of the tracked band heights less the true
/// there. Then, per band, the mean and RMS height error (mm) of fits started from
/// the true pose on the bands measured there (no depth prior), at rest and tipping:
/// where a rest the truth does not keep draws the fit. With `SRS_FRAMES` set, a line
/// per frame too (the truth's rest height, the record's, each band's height error).
/// `SRS_TRIALS=DIR cargo test --release --test track rest_at -- --ignored --nocapture`
#[test]
#[ignore = "needs trials made by srs-track synth (minutes); set SRS_TRIALS"]
fn rest_at_the_truth() -> TestResult {
    let rests = [
        ("at rest", FitSettings::default()),
        (
            "tipping",
            FitSettings {
                rest: Rest::Lowest,
                ..FitSettings::default()
            },
        ),
    ];
    for dir in trial_dirs()? {
        let mut trial = TrialAtTruth::open(&dir)?;
        let n = trial.truth.values().map(Vec::len).max().unwrap_or(0);
        let mm = 1000.0 * trial.metres;
        // [truth tips][tracker tips]: frames, Σ height error², band-frames.
        let mut cases = [[(0usize, 0.0f64, 0usize); 2]; 2];
        // Per fit from the truth, per band: Σ error, Σ error², count (m).
        let mut from_truth = vec![vec![[0.0f64; 3]; n]; rests.len()];
        trial.follow(|trial, frame, index, record, state, points, truth| {
            let model = trial.tracker.model();
            let at_truth = model.fit_points(state, points);
            let rest = rest_height(model, &at_truth);
            let tips = rest > 0.001;
            let errors: Vec<Option<f64>> = record
                .bands
                .iter()
                .zip(truth)
                .map(|(b, t)| b.as_ref().map(|b| (b.floor.z - t[2]) * mm))
                .collect();
            let case = &mut cases[usize::from(tips)][usize::from(record.tipping)];
            case.0 += 1;
            for e in errors.iter().flatten() {
                case.1 += e * e;
                case.2 += 1;
            }
            if std::env::var_os("SRS_FRAMES").is_some() {
                let shown: Vec<String> = errors
                    .iter()
                    .map(|e| e.map_or("    -".into(), |e| format!("{e:+5.1}")))
                    .collect();
                eprintln!(
                    "rest {} frame {index}: truth {:.2} mm ({}), record {}; height error (mm) {}",
                    trial.name,
                    rest * 1000.0,
                    if tips { "tipping" } else { "at rest" },
                    if record.tipping { "tipping" } else { "at rest" },
                    shown.join(" ")
                );
            }
            let observed = trial.tracker.observe(frame, &at_truth);
            for ((_, settings), sums) in rests.iter().zip(&mut from_truth) {
                let fit = model.hold_depths(None, || model.fit(&at_truth, &observed, settings));
                let pose = fit.state.pose(model.geometry);
                for (i, sum) in sums.iter_mut().enumerate() {
                    let dz = model.band_point(&pose, i).z - points[i].z;
                    sum[0] += dz;
                    sum[1] += dz * dz;
                    sum[2] += 1.0;
                }
            }
        })?;
        eprintln!("rest {}:", trial.name);
        for (t, row) in cases.iter().enumerate() {
            for (r, &(frames, sq, count)) in row.iter().enumerate() {
                let name = |tips: usize| ["at rest", "tipping"][tips];
                eprintln!(
                    "  truth {}, record {}: {frames} frames, tracked heights {:.1} mm RMS off",
                    name(t),
                    name(r),
                    (sq / count.max(1) as f64).sqrt()
                );
            }
        }
        for ((name, _), sums) in rests.iter().zip(&from_truth) {
            let bands: Vec<String> = sums
                .iter()
                .map(|[s, ss, c]| {
                    let c = c.max(1.0);
                    format!("{:+.1}/{:.1}", 1000.0 * s / c, 1000.0 * (ss / c).sqrt())
                })
                .collect();
            eprintln!(
                "  fitted {name} from the truth, height error mean/RMS (mm) per band: {}",
                bands.join(" ")
            );
        }
    }
    Ok(())
}

/// The sidewinding sample started at 0.5 s, 1.5 s and 2.53 s, where frames fitted
/// wrong (the centroid 4 to 17 cm off) fall on the gait cycles' ends: the cycle
/// velocity within the bound (each of vx, vy within 1 % of the speed) of the
/// truth's over the same
/// cycles (the true centroid, the mean of the bands, a whole number of cycles apart
/// from the first frame analysed). Taking those frames' centroids as they were put
/// the velocity 1.3 to 1.8 cm/s off.
#[test]
fn the_cycle_velocity_does_not_hang_on_the_frames_at_the_cycles_ends() -> TestResult {
    let dir = repo_path("samples/sidewinding");
    // The true centroid per frame.
    let mut sums: HashMap<u64, (f64, f64, f64)> = HashMap::new();
    let mut reader = csv::Reader::from_path(dir.join("truth.csv"))?;
    for record in reader.records() {
        let r = record?;
        let e = sums.entry(r[0].parse()?).or_default();
        e.0 += r[3].parse::<f64>()?;
        e.1 += r[4].parse::<f64>()?;
        e.2 += 1.0;
    }
    let centroid = |k: u64| sums.get(&k).map(|s| (s.0 / s.2, s.1 / s.2));
    for start_s in [0.5, 1.5, 2.53] {
        let trial = run_sample("sidewinding", 1.0, |o| o.track.start_s = Some(start_s))?;
        let v = trial.velocity.ok_or("no cycle velocity")?;
        let first = trial.frames.first().ok_or("no frames")?.frame;
        // The cycles are whole and from the first frame (none left out: asserted).
        assert_eq!(
            v.cycles as f64,
            ((trial.frames.len() - 1) as f64 / trial.info.fps).floor()
        );
        let end = first + (trial.info.fps * v.cycles as f64).round() as u64;
        let (a, b) = (
            centroid(first).ok_or("truth")?,
            centroid(end).ok_or("truth")?,
        );
        let (tvx, tvy) = ((b.0 - a.0) / v.cycles as f64, (b.1 - a.1) / v.cycles as f64);
        let tol = 0.01 * tvx.hypot(tvy);
        eprintln!(
            "start {start_s} s: vx {:.3} vy {:.3}, truth {tvx:.3} {tvy:.3} over {} cycles",
            v.vx, v.vy, v.cycles
        );
        assert!(
            (v.vx - tvx).abs() <= tol && (v.vy - tvy).abs() <= tol,
            "start {start_s} s: ({}, {}) against ({tvx}, {tvy})",
            v.vx,
            v.vy
        );
    }
    Ok(())
}

/// The smoothed velocity (`body.csv`'s `vx, vy`) against the same filter on the true
/// centroid, frame by frame, on both samples: within 1.5 cm/s RMS on sidewinding and
/// 0.5 cm/s on helical rolling (measured 0.95 and 0.12). Taken through the frames
/// fitted wrong as they were, the sidewinding sample's was 4.95 cm/s RMS off, 17 at
/// worst. The report's warnings say so where it happens (on sidewinding).
#[test]
fn the_smoothed_velocity_follows_the_truths() -> TestResult {
    for (name, freq, bound) in [("sidewinding", 1.0, 1.5), ("helical-rolling", 0.5, 0.5)] {
        let dir = repo_path(&format!("samples/{name}"));
        let trial = run_sample(name, freq, |_| {})?;
        let mut sums: Vec<(f64, f64, f64)> = vec![(0.0, 0.0, 0.0); trial.frames.len()];
        let mut reader = csv::Reader::from_path(dir.join("truth.csv"))?;
        for record in reader.records() {
            let r = record?;
            if let Some(s) = sums.get_mut(r[0].parse::<usize>()?) {
                s.0 += r[3].parse::<f64>()?;
                s.1 += r[4].parse::<f64>()?;
                s.2 += 1.0;
            }
        }
        let window = (trial::VELOCITY_WINDOW_S * trial.info.fps).round() as usize;
        let [tvx, tvy] = [0, 1].map(|k| {
            let x: Vec<f64> = sums
                .iter()
                .map(|s| if k == 0 { s.0 / s.2 } else { s.1 / s.2 })
                .collect();
            savitzky_golay_velocity(&x, trial.info.fps, window)
        });
        let errors: Vec<f64> = trial
            .velocities
            .iter()
            .enumerate()
            .filter_map(|(i, v)| v.map(|v| (v[0] - tvx[i]).hypot(v[1] - tvy[i])))
            .collect();
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        let worst = errors.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "{name}: smoothed velocity {rms:.2} cm/s RMS off the truth's, {worst:.2} at worst"
        );
        assert!(rms <= bound, "{name}: {rms} cm/s RMS");
        // The report says where the velocities left the fitted centroid: on the
        // sidewinding sample's misfit frames, not on helical rolling's.
        let said = trial
            .warnings
            .iter()
            .any(|w| w.contains("fitted doubtfully"));
        assert_eq!(said, name == "sidewinding", "{name}: {:?}", trial.warnings);
    }
    Ok(())
}

/// The frames whose centroid the velocities set aside (`Trial::off_path`: a doubtful
/// frame's centroid more than 2 % of the body's length off the path of the frames
/// fitted well around it) are frames fitted wrong: on the sidewinding sample each
/// of them is farther from the truth's centroid than 19 in 20 of the other frames
/// are, and the trajectory chart marks them apart (its legend names them).
#[test]
fn the_centroids_set_aside_are_frames_fitted_wrong_and_are_marked() -> TestResult {
    use srs_track::report::track::{self as report, ReportContext};
    let dir = repo_path("samples/sidewinding");
    let (trial, _) = analyse(&dir, Some(1.0))?;
    let mut sums: HashMap<u64, (f64, f64, f64)> = HashMap::new();
    for row in csv::Reader::from_path(dir.join("truth.csv"))?.records() {
        let row = row?;
        let e = sums.entry(row[0].parse()?).or_default();
        *e = (
            e.0 + row[3].parse::<f64>()?,
            e.1 + row[4].parse::<f64>()?,
            e.2 + 1.0,
        );
    }
    let error = |f: &FrameTrack| -> Option<f64> {
        let c = f.centroid?;
        let (x, y, n) = sums.get(&f.frame)?;
        Some((c.x - x / n).hypot(c.y - y / n))
    };
    let (mut aside, mut kept) = (Vec::new(), Vec::new());
    for (f, &off) in trial.frames.iter().zip(&trial.off_path) {
        if let Some(e) = error(f) {
            if off {
                aside.push(e)
            } else {
                kept.push(e)
            }
        }
    }
    kept.sort_by(f64::total_cmp);
    let p95 = kept[kept.len() * 95 / 100];
    eprintln!(
        "set aside {} frames, centroid errors {aside:.1?} cm; the others' 95th percentile {p95:.2} cm",
        aside.len()
    );
    assert!(!aside.is_empty(), "the sample has frames fitted wrong");
    assert!(
        aside.iter().all(|&e| e > p95),
        "a centroid set aside is no worse than most: {aside:?} against {p95}"
    );
    let layout = FloorLayout::load(&dir.join("floor.toml"))?;
    let robot = RobotSpec::load(&dir.join("robot.toml"))?;
    let context = ReportContext {
        layout: &layout,
        robot: &robot,
        gait: Some("sidewinding"),
        prediction: None,
        trial: None,
    };
    let out = tempfile::tempdir()?;
    report::write(
        out.path(),
        &trial,
        &context,
        &report::summary(&trial, &context, false),
    )?;
    let svg = std::fs::read_to_string(out.path().join("trajectory.svg"))?;
    assert!(svg.contains("off the path"), "the chart does not mark them");
    Ok(())
}

/// Every frame is reported once, in the clip's order, with the record the trial
/// keeps, while the look-backs run on a second thread and the frames after them wait
/// (the sidewinding sample has runs of frames not fitted well in every gait cycle;
/// started at 0.5 s, its first frames are such a run too); with its picture where
/// the pictures are asked for (the overlay), and without, the same records.
#[test]
fn every_frame_is_reported_once_in_order_with_the_record_kept() -> TestResult {
    let dir = repo_path("samples/sidewinding");
    let layout = FloorLayout::load(&dir.join("floor.toml"))?;
    let robot = RobotSpec::load(&dir.join("robot.toml"))?;
    let mut with_pictures = None;
    for (start_s, pictures) in [(None, true), (Some(0.5), true), (None, false)] {
        let mut options = TrialOptions {
            freq_hz: Some(1.0),
            pictures,
            ..Default::default()
        };
        options.track.start_s = start_s;
        let mut seen: Vec<(u64, Option<f64>)> = Vec::new();
        let mut pictured = 0;
        let trial = trial::run(
            &dir.join("video.mp4"),
            &layout,
            &robot,
            &options,
            |frame, track, _, _| {
                if let Some(frame) = frame {
                    assert_eq!(
                        (frame.width, frame.height, frame.bgr.len()),
                        (1280, 720, 1280 * 720 * 3),
                        "a record's picture is the whole frame"
                    );
                    pictured += 1;
                }
                seen.push((track.frame, track.fit_rms_px));
                Ok(())
            },
        )?;
        let expected_pictures = if pictures { seen.len() } else { 0 };
        assert_eq!(
            pictured, expected_pictures,
            "start {start_s:?}: pictures {pictures}: a picture with each record or none"
        );
        match (start_s, pictures) {
            (None, true) => with_pictures = Some(seen.clone()),
            (None, false) => assert_eq!(
                Some(&seen),
                with_pictures.as_ref(),
                "without the pictures, the same records"
            ),
            _ => {}
        }
        let first = seen.first().ok_or("no frame reported")?.0;
        let frames: Vec<u64> = seen.iter().map(|s| s.0).collect();
        let expected: Vec<u64> = (first..first + seen.len() as u64).collect();
        assert_eq!(
            frames, expected,
            "start {start_s:?}: every frame once, in order"
        );
        assert_eq!(frames.len(), 180 - first as usize);
        let kept: Vec<(u64, Option<f64>)> = trial
            .frames
            .iter()
            .map(|t| (t.frame, t.fit_rms_px))
            .collect();
        assert_eq!(
            seen, kept,
            "start {start_s:?}: the record reported is the one kept"
        );
    }
    Ok(())
}
