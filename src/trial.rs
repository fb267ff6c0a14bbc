//! The main job: calibrate on one frame, track every frame, measure the motion and
//! the contacts, and compare them with the gait model.

use std::path::{Path, PathBuf};

use nalgebra::Point2;

use crate::calibration::{self, FloorCalibration};
use crate::config::{FloorLayout, RobotSpec};
use crate::error::{Error, Result};
use crate::track::motion;
use crate::track::{self, FrameTrack, TrackOptions, Tracker, VideoInfo};
use crate::video::{self, Frame};

/// Settings of the main job.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrialOptions {
    /// Frame rate, start and end.
    pub track: TrackOptions,
    /// The gait frequency, if known (Hz).
    pub freq_hz: Option<f64>,
    /// Hand each frame's picture to `run`'s `on_frame` (for the overlay). Without
    /// it, `on_frame` gets none, and a tracked frame's picture is let go as soon as
    /// no look-back can need it: the frames waiting behind a look-back hold only
    /// their records.
    pub pictures: bool,
}

/// Where the gait frequency came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrequencySource {
    /// `--freq`.
    Given,
    /// Estimated from the body's shape over time.
    Estimated,
}

impl FrequencySource {
    /// The name in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            FrequencySource::Given => "given",
            FrequencySource::Estimated => "estimated",
        }
    }
}

/// The travelling velocity over whole gait cycles (floor units per second).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleVelocity {
    /// Mean over cycles.
    pub vx: f64,
    /// Mean over cycles.
    pub vy: f64,
    /// Standard deviation across cycles.
    pub vx_std: f64,
    /// Standard deviation across cycles.
    pub vy_std: f64,
    /// Whole cycles in the clip.
    pub cycles: usize,
}

/// Everything the main job measured.
#[derive(Debug, Clone)]
pub struct Trial {
    /// The video.
    pub video: PathBuf,
    /// What was decoded.
    pub info: VideoInfo,
    /// The calibration.
    pub calibration: FloorCalibration,
    /// Frame index the calibration used.
    pub calibration_frame: u64,
    /// One entry per processed frame.
    pub frames: Vec<FrameTrack>,
    /// Smoothed centroid velocity per frame (floor units/s); `None` before tracking.
    pub velocities: Vec<Option<[f64; 2]>>,
    /// The gait frequency and where it came from.
    pub frequency: Option<(f64, FrequencySource)>,
    /// Travelling velocity over whole cycles.
    pub velocity: Option<CycleVelocity>,
    /// Centroid displacement from the first to the last tracked frame (floor units).
    pub displacement: Option<[f64; 2]>,
    /// Per frame, whether its fitted centroid lies off the path of the frames fitted
    /// well around it by more than [`MISFIT_SHARE`] of the body's length (a doubtful
    /// frame fitted wrong; the velocities take the path's at every doubtful frame).
    pub off_path: Vec<bool>,
    /// Times the tracker started over from nothing.
    pub restarts: usize,
    /// Per band, the window (frames) its floor path was smoothed over in its longest
    /// run of frames ([`smooth_paths`]; 1: as measured).
    pub path_windows: Vec<usize>,
    /// Whether the clip ended early (truncated or undecodable).
    pub partial: bool,
    /// Things a reader should know.
    pub warnings: Vec<String>,
}

/// Window of the Savitzky–Golay velocity filter (s).
pub const VELOCITY_WINDOW_S: f64 = 0.5;

/// How far (as a share of the body's length) a doubtful frame's centroid (or a lost
/// frame's, bridged) may lie off the path of the frames fitted well around it before
/// the smoothed velocity takes the path's instead ([`motion::trusted_path`]; the
/// frame is then marked as set aside: `Trial::off_path`, the trajectory chart, a
/// warning): 2 %, 2.2 cm on the paper's robot. On the sidewinding sample, doubtful
/// frames fitted right lie up to about 1 cm off it, and frames fitted wrong 3 to 17
/// cm. The cycle velocity takes the path's centroid at every doubtful frame, near or
/// far: it hangs on the two frames at the cycles' ends, where a frame fitted right
/// but a centimetre off moves it by 0.1 cm/s over 5 cycles; on the 15 sidewinding
/// clips of the study set, each taken from every frame of its first cycle on, the
/// path's centroid was nearer the truth than a doubtful frame's own on average
/// (1.52 against 1.57 cm). The smoothed velocity keeps a doubtful frame's own where
/// it is near: taken from the path at every one, the sidewinding sample's was 1.05
/// cm/s RMS off the truth's against 0.90.
pub const MISFIT_SHARE: f64 = 0.02;

/// The fewest frames the main job analyses: the smoothed velocity needs three.
pub const MIN_FRAMES: usize = 3;

/// Most bytes of pictures the clip's first frames may hold while they wait for the
/// start-up look-back ([`look_back`]): 34 frames of 1280 × 720.
pub const STARTUP_BYTES: usize = 96 << 20;

/// A frame held back and its record.
pub type Held = (Frame, FrameTrack);

/// Each band's floor path smoothed where it is smooth within its noise: over each run
/// of consecutive frames the band is placed in, its floor points' x and y by a local
/// quadratic ([`motion::quadratic_smooth`]) over the widest window
/// [`motion::path_window`] finds the path a quadratic across within the points'
/// standard errors (`BandTrack::position_sd`); a run with any point of unknown error,
/// or under 9 frames (2w − 1 for the narrowest window, w = 5), is left as
/// measured. Each frame's centroid moves by
/// its bands' share of the change (it is the mean over all the body's bands).
/// Returns, per band, the window of its longest run (1: as measured).
///
/// Why: through the video's colour a band's floor point jitters from frame to frame
/// by about a millimetre, two at a raised head or a tail seen as a sliver, while a
/// helical-rolling body moves a few millimetres a frame, smoothly. A sidewinding
/// band starts and stops several times a cycle, and its residuals are then many
/// times its noise at every window: it is left as measured. Measured against the
/// truth of the study set (README, Accuracy).
pub fn smooth_paths(frames: &mut [FrameTrack]) -> Vec<usize> {
    let n = frames.iter().map(|f| f.bands.len()).max().unwrap_or(0);
    let mut moved = vec![nalgebra::Vector2::<f64>::zeros(); frames.len()];
    let mut windows = vec![1; n];
    for (band, window) in windows.iter_mut().enumerate() {
        let placed: Vec<bool> = frames
            .iter()
            .map(|f| f.bands.get(band).is_some_and(Option::is_some))
            .collect();
        let mut longest = 0;
        let mut k = 0;
        while k < frames.len() {
            if !placed[k] {
                k += 1;
                continue;
            }
            let mut end = k + 1;
            while end < frames.len()
                && placed[end]
                && frames[end].frame == frames[end - 1].frame + 1
            {
                end += 1;
            }
            let points: Vec<(f64, f64, f64)> = frames[k..end]
                .iter()
                .filter_map(|f| {
                    let b = f.bands[band].as_ref()?;
                    Some((b.floor.x, b.floor.y, b.position_sd.unwrap_or(f64::NAN)))
                })
                .collect();
            let xs: Vec<f64> = points.iter().map(|p| p.0).collect();
            let ys: Vec<f64> = points.iter().map(|p| p.1).collect();
            let sds: Vec<f64> = points.iter().map(|p| p.2).collect();
            let w = if sds.iter().all(|s| s.is_finite()) {
                motion::path_window(&xs, &ys, &sds)
            } else {
                1
            };
            if end - k > longest {
                longest = end - k;
                *window = w;
            }
            if w > 1 {
                let (sx, sy) = (
                    motion::quadratic_smooth(&xs, w),
                    motion::quadratic_smooth(&ys, w),
                );
                for (j, (x, y)) in (k..end).zip(sx.into_iter().zip(sy)) {
                    if let Some(b) = frames[j].bands[band].as_mut() {
                        moved[j] += nalgebra::Vector2::new(x - b.floor.x, y - b.floor.y);
                        b.floor.x = x;
                        b.floor.y = y;
                    }
                }
            }
            k = end;
        }
    }
    for (f, d) in frames.iter_mut().zip(moved) {
        let count = f.bands.len().max(1) as f64;
        if let Some(c) = f.centroid.as_mut() {
            *c += d / count;
        }
    }
    windows
}

/// The start-up look-back: the clip's first frames, `held`, tracked again backwards
/// from the body of the last of them, the `tracker`'s now (a copy of the tracker
/// going back in time, fresh starts and all); the frames then take their forward or
/// backward records as [`least_cost_records`] picks them, a backward record's score
/// lowered by [`track::LOOK_BACK_MARGIN`] (of two explanations as good, the one
/// continuous with the audited frame). The first frame's
/// fresh start has no history to go by and can land in the wrong one of two shapes
/// that look alike, or lose a fast tip; the track then follows that until an audit
/// (a fresh start every [`track::AUDIT_INTERVAL`] frames) finds the right one, and
/// the first gait cycle starts on the first frame. Run only where the tracker started
/// over after the first frame (without that, the last frame's body is the first
/// one's, followed).
pub fn look_back(tracker: &Tracker, mut held: Vec<Held>, per_frame: f64) -> Vec<Held> {
    let Some(n) = held.len().checked_sub(1).filter(|&n| n > 0) else {
        return held;
    };
    let Some(backward) = backwards(tracker, &held[..n]) else {
        return held;
    };
    let (run, last) = held.split_at_mut(n);
    let others = backward
        .into_iter()
        .map(|b| vec![(b, -track::LOOK_BACK_MARGIN)])
        .collect();
    take_least_cost(run, others, None, Some(&last[0].1), per_frame);
    held
}

/// The records of `held` tracked again backwards, from the body the `tracker` has
/// now, by a copy of it going back in time (fresh starts and all); `None` while the
/// tracker has no body.
fn backwards(tracker: &Tracker, held: &[Held]) -> Option<Vec<FrameTrack>> {
    let mut back = tracker.clone();
    back.resume_from(tracker.state()?.clone());
    let mut records: Vec<FrameTrack> = held
        .iter()
        .rev()
        .map(|(frame, track)| back.process(frame, track.frame, track.time_s))
        .collect();
    records.reverse();
    Some(records)
}

/// Gives each frame of `run` the record, of its own and its `others` (each with an
/// offset to its score), that [`least_cost_records`] picks.
fn take_least_cost(
    run: &mut [Held],
    mut others: Vec<Vec<(FrameTrack, f64)>>,
    before: Option<&FrameTrack>,
    after: Option<&FrameTrack>,
    per_frame: f64,
) {
    let candidates: Vec<Vec<(&FrameTrack, f64)>> = run
        .iter()
        .zip(&others)
        .map(|((_, t), o)| {
            std::iter::once((t, 0.0))
                .chain(o.iter().map(|(r, offset)| (r, *offset)))
                .collect()
        })
        .collect();
    let take = least_cost_records(&candidates, before, after, per_frame);
    for ((held, others), take) in run.iter_mut().zip(&mut others).zip(take) {
        if take > 0 {
            held.1 = others.swap_remove(take - 1).0;
        }
    }
}

/// Most frames not fitted well ([`Tracker::trusted`]) in a row held back for
/// [`retrack_back`] (their pictures kept: 33 MB at 1280 × 720); a longer run is
/// fitted again from the frame after its first this many.
pub const MAX_HELD_UNTRUSTED: usize = 12;

/// Speed (body lengths per second) that a band's motion from one frame to the next
/// is measured against when [`retrack_back`] picks between two records of a frame:
/// bands moving this fast between two frames cost as much as a frame with none of
/// its bands explained (4 px², [`track::record_score`]'s units). The choice hardly
/// depends on it: the records it tells apart jump by a tenth of the body or more.
/// On the 29-clip study set, 0.25, 0.5 and 1 gave the same worst bands within
/// 0.6 mm on every clip.
pub const PLAUSIBLE_SPEED: f64 = 0.5;

/// What a frame whose body was not found costs in [`retrack_back`]'s choice: more
/// than a fit leaving every band unexplained (4 px²).
const LOST_COST: f64 = 8.0;

/// How far the bands moved from record `a` to record `b`: the RMS over the bands
/// both place of their floor points' displacement (floor units); `None` where they
/// share none.
fn band_motion(a: &FrameTrack, b: &FrameTrack) -> Option<f64> {
    let (sum, count) = a
        .bands
        .iter()
        .zip(&b.bands)
        .filter_map(|(x, y)| Some((x.as_ref()?.floor - y.as_ref()?.floor).norm_squared()))
        .fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
    (count > 0).then(|| (sum / count as f64).sqrt())
}

/// A run of frames not fitted well (doubtful, or more than two bands unseen:
/// not [`Tracker::trusted`]), `held`, fitted again backwards from the body the
/// `tracker` has now (that of the frame just after them, `after`; a copy of the
/// tracker going back in time, fresh starts and all; a single frame is fitted again
/// from that state alone, [`Tracker::revisit`]). Each frame then has two records,
/// the one followed forwards and the one followed backwards, and a third where its
/// fit had one (`alternatives`: the fit its fresh start or its track did not keep,
/// [`Tracker::take_alternative`]); the run takes the sequence of them that costs
/// least ([`least_cost_records`]): each record's [`track::record_score`] plus,
/// between consecutive records (from `before`, the frame before the run, to
/// `after`), the bands' motion measured against [`PLAUSIBLE_SPEED`] (`per_frame`:
/// that speed's share of a frame, in floor units), squared, times 4 px². A body lost
/// over a few frames (a raised tail swept across the body, the mirror-image shape
/// taken) is often found again a few frames later, and followed back through them
/// from there; where both directions explain a frame about as well, the one whose
/// bands do not jump is the body's.
pub fn retrack_back(
    tracker: &Tracker,
    before: Option<&FrameTrack>,
    after: &FrameTrack,
    per_frame: f64,
    mut held: Vec<Held>,
    alternatives: Vec<Option<FrameTrack>>,
) -> Vec<Held> {
    let backward: Vec<Option<FrameTrack>> = match held.as_slice() {
        [(frame, track)] => vec![tracker.revisit(frame, track)],
        _ => backwards(tracker, &held)
            .map(|b| b.into_iter().map(Some).collect())
            .unwrap_or_default(),
    };
    let others = (0..held.len())
        .map(|k| {
            let of = |r: &Option<FrameTrack>| r.clone().map(|r| (r, 0.0));
            of(backward.get(k).unwrap_or(&None))
                .into_iter()
                .chain(of(alternatives.get(k).unwrap_or(&None)))
                .collect()
        })
        .collect();
    take_least_cost(&mut held, others, before, Some(after), per_frame);
    held
}

/// Most bytes of pictures that the frames reported after a look-back may hold while
/// they wait behind it ([`Outbox`]) before the tracker's thread waits for it: 36
/// frames of 1280 × 720. Without [`TrialOptions::pictures`] they hold none, and
/// the tracker's thread never waits for a look-back on their account.
pub const WAITING_BYTES: usize = 96 << 20;

/// A look-back ([`look_back`], [`retrack_back`]) to run beside the tracker.
type Work = Box<dyn FnOnce() -> Vec<Held> + Send>;

/// Records on their way to be reported, in the clip's order. A look-back (the
/// start-up one, or that of a run of two or more frames not fitted well) runs on a
/// second thread, from a copy of the tracker, while the tracker goes on forwards:
/// the forward track never depends on which records a look-back takes. The frames
/// after it wait behind it, up to [`WAITING_BYTES`] of pictures. The thread starts
/// from the tracker's thread's warm start ([`track::body::WarmStart`]), so the
/// look-back finds the records the tracker's thread would have.
struct Outbox {
    job: Option<std::thread::JoinHandle<Vec<Held>>>,
    waiting: Vec<Held>,
    /// Whether the frames queued keep their pictures ([`TrialOptions::pictures`]).
    pictures: bool,
}

impl Outbox {
    /// An empty outbox whose frames keep their pictures only with `pictures`.
    fn new(pictures: bool) -> Outbox {
        Outbox {
            job: None,
            waiting: Vec::new(),
            pictures,
        }
    }

    /// Starts `work` on a second thread (here, where no thread can be started), and
    /// returns what was queued before it, to be reported now (the look-back in
    /// flight, if any, waited for first).
    #[must_use = "the frames queued before the work are to be reported"]
    fn spawn(&mut self, work: impl FnOnce() -> Vec<Held> + Send + 'static) -> Vec<Held> {
        let done = self.finish();
        let warm = track::body::WarmStart::here();
        let work: Work = Box::new(move || {
            warm.install();
            work()
        });
        // The work goes to the thread once it runs: a thread that cannot be started
        // hands it back to be done here.
        let (give, take) = std::sync::mpsc::channel::<Work>();
        let spawned = std::thread::Builder::new()
            .name("look-back".into())
            .spawn(move || take.recv().map(|work| work()).unwrap_or_default());
        let work = match spawned {
            Ok(job) => match give.send(work) {
                Ok(()) => {
                    self.job = Some(job);
                    None
                }
                Err(std::sync::mpsc::SendError(work)) => Some(work),
            },
            Err(_) => Some(work),
        };
        if let Some(work) = work {
            let warm = track::body::WarmStart::here();
            self.waiting = work();
            warm.install();
        }
        done
    }

    /// Queues `held` to be reported after everything before it (its picture let
    /// go, unless the outbox keeps pictures: no look-back reads a frame queued here).
    fn push(&mut self, mut held: Held) {
        if !self.pictures {
            held.0.bgr = Vec::new();
        }
        self.waiting.push(held);
    }

    /// What can be reported now, in order: everything queued, unless a look-back is
    /// in flight that has not finished and the frames behind it leave room within
    /// [`WAITING_BYTES`] for one more like the last.
    fn ready(&mut self) -> Vec<Held> {
        let bytes: usize = self.waiting.iter().map(|(f, _)| f.bgr.len()).sum();
        // Room for one more frame like the last?
        let next = self.waiting.last().map_or(0, |(f, _)| f.bgr.len());
        match &self.job {
            Some(job) if bytes + next <= WAITING_BYTES && !job.is_finished() => Vec::new(),
            _ => self.finish(),
        }
    }

    /// Everything queued, in order, the look-back in flight waited for.
    fn finish(&mut self) -> Vec<Held> {
        let mut out = match self.job.take() {
            Some(job) => job
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
            None => Vec::new(),
        };
        out.append(&mut self.waiting);
        out
    }
}

impl Drop for Outbox {
    /// A look-back still in flight when the job stops early (an error, Ctrl-C) is
    /// waited for, so that no thread outlives the job; what it found is dropped.
    fn drop(&mut self) {
        if let Some(job) = self.job.take() {
            let _ = job.join();
        }
    }
}

/// Reports each of `held`, in order, by `on_frame`, and adds its record to `frames`.
fn report(
    held: Vec<Held>,
    frames: &mut Vec<FrameTrack>,
    pictures: bool,
    mut on_frame: impl FnMut(Option<&Frame>, &FrameTrack) -> Result<()>,
) -> Result<()> {
    for (frame, track) in held {
        on_frame(pictures.then_some(&frame), &track)?;
        frames.push(track);
    }
    Ok(())
}

/// For each frame of a run, which of its `candidates` (records, each with an offset
/// to its score) the run takes so that it costs least: each record's
/// [`track::record_score`] ([`LOST_COST`] for a frame lost) plus its offset plus,
/// between consecutive records (`before` the run to its first, its last to `after`),
/// 4 px² times the square of the bands' motion ([`band_motion`]) over `per_frame`. A
/// record that lost the body is taken only where every candidate of its frame did.
fn least_cost_records(
    candidates: &[Vec<(&FrameTrack, f64)>],
    before: Option<&FrameTrack>,
    after: Option<&FrameTrack>,
    per_frame: f64,
) -> Vec<usize> {
    let n = candidates.len();
    // A lost record is no candidate where another record of its frame found the
    // body: it would pass for free between records whose bands jump.
    let usable: Vec<Vec<bool>> = candidates
        .iter()
        .map(|c| {
            let any = c.iter().any(|(r, _)| r.fit_rms_px.is_some());
            c.iter()
                .map(|(r, _)| r.fit_rms_px.is_some() || !any)
                .collect()
        })
        .collect();
    let cost = |r: &FrameTrack| track::record_score(r).unwrap_or(LOST_COST);
    let jump = |a: &FrameTrack, b: &FrameTrack| {
        band_motion(a, b).map_or(0.0, |d| 4.0 * (d / per_frame.max(1e-12)).powi(2))
    };
    // Least cost of the run up to frame k ending in its candidate c, and which
    // candidate of frame k - 1 that came from.
    let mut best: Vec<Vec<(f64, usize)>> = Vec::with_capacity(n);
    for k in 0..n {
        let here: Vec<(f64, usize)> = candidates[k]
            .iter()
            .enumerate()
            .map(|(c, &(r, offset))| {
                if !usable[k][c] {
                    return (f64::INFINITY, 0);
                }
                let own = cost(r) + offset;
                match k.checked_sub(1) {
                    None => (own + before.map_or(0.0, |b| jump(b, r)), 0),
                    Some(j) => candidates[j]
                        .iter()
                        .enumerate()
                        .filter(|&(p, _)| best[j][p].0.is_finite())
                        .map(|(p, &(prev, _))| (best[j][p].0 + own + jump(prev, r), p))
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                        .unwrap_or((f64::INFINITY, 0)),
                }
            })
            .collect();
        best.push(here);
    }
    let mut take = vec![0; n];
    let Some(last) = best.last() else {
        return take;
    };
    let mut c = (0..last.len())
        .filter(|&c| last[c].0.is_finite())
        .min_by(|&a, &b| {
            let end = |c: usize| last[c].0 + after.map_or(0.0, |a| jump(candidates[n - 1][c].0, a));
            end(a).total_cmp(&end(b))
        })
        .unwrap_or(0);
    for k in (0..n).rev() {
        take[k] = c;
        c = best[k][c].1;
    }
    take
}

impl Trial {
    /// Share of band positions that were detected (not interpolated, not missing).
    pub fn detected_fraction(&self) -> f64 {
        let total: usize = self.frames.iter().map(|f| f.bands.len()).sum();
        let detected = self
            .frames
            .iter()
            .flat_map(|f| f.bands.iter().flatten())
            .filter(|b| b.status == track::BandStatus::Detected)
            .count();
        detected as f64 / total.max(1) as f64
    }

    /// First and last frame times (s); a span of at least 1 µs.
    pub fn time_span(&self) -> (f64, f64) {
        let t0 = self.frames.first().map_or(0.0, |f| f.time_s);
        let t1 = self.frames.last().map_or(1.0, |f| f.time_s).max(t0 + 1e-6);
        (t0, t1)
    }

    /// Observed contact counts of the frames whose fit succeeded.
    pub fn contact_counts(&self) -> Vec<usize> {
        self.frames.iter().filter_map(|f| f.contacts).collect()
    }
}

/// Runs the main job on `video`; `on_frame` sees every processed frame's track, in
/// the clip's order, with its picture where [`TrialOptions::pictures`] asks for it
/// (for the overlay and the progress bar).
pub fn run(
    video_path: &Path,
    layout: &FloorLayout,
    robot: &RobotSpec,
    options: &TrialOptions,
    mut on_frame: impl FnMut(Option<&Frame>, &FrameTrack, &VideoInfo, &FloorCalibration) -> Result<()>,
) -> Result<Trial> {
    if let Some(f) = options.freq_hz {
        if !(f.is_finite() && f > 0.0 && f <= 100.0) {
            return Err(Error::InvalidArgument {
                flag: "--freq".into(),
                message: format!("must be a frequency in (0, 100] Hz, got {f}"),
            });
        }
    }
    let calibration_frame = layout.camera.as_ref().and_then(|c| c.frame).unwrap_or(0);
    let metres = layout.units.metres();
    // Calibrate on the stream's own first frame when that is the calibration frame
    // (no second decoder); otherwise read the calibration frame first.
    let mut calibrated: Option<(FloorCalibration, Tracker)> = None;
    let setup = |frame: &Frame| -> Result<(FloorCalibration, Tracker)> {
        let calibration = calibration::calibrate(frame, layout)?;
        let tracker = Tracker::new(robot, &calibration, metres)?;
        Ok((calibration, tracker))
    };
    let streamed = calibration_frame == 0 && options.track.start_s.is_none_or(|s| s <= 0.0);
    if !streamed {
        let frame = video::read_frame(video_path, calibration_frame)?;
        calibrated = Some(setup(&frame)?);
    }
    let mut frames = Vec::new();
    // The clip's first frames wait for the start-up look-back (up to the first audit,
    // or STARTUP_BYTES of pictures); after them, a run of frames not fitted well
    // waits (its pictures kept) to be fitted again backwards from the frame after
    // it ([`retrack_back`]) before it is reported.
    let mut startup: Option<Vec<Held>> = Some(Vec::new());
    // The tracker's restarts after the first frame: without one in the start-up
    // frames, the last of them follows the first one's shape, and fitting them again
    // from it would find the same.
    let mut restarts_at_first: Option<usize> = None;
    // PLAUSIBLE_SPEED's share of a frame (floor units), once the frame rate is known.
    let body_length = robot.geometry().total_length() / metres;
    let release = |tracker: &Tracker, held: Vec<Held>, first: Option<usize>, fps: f64| {
        if first.is_some_and(|first| tracker.restarts > first) {
            look_back(tracker, held, PLAUSIBLE_SPEED * body_length / fps)
        } else {
            held
        }
    };
    let mut pending: Vec<Held> = Vec::new();
    let pictures = options.pictures;
    let mut outbox = Outbox::new(pictures);
    // The other explanation of each frame in `pending`, where its fit had one.
    let mut alternatives: Vec<Option<FrameTrack>> = Vec::new();
    let info = track::stream_frames(video_path, &options.track, |index, t, frame, info| {
        if calibrated.is_none() {
            calibrated = Some(setup(&frame)?);
        }
        let Some((calibration, tracker)) = calibrated.as_mut() else {
            return Ok(());
        };
        if frame.width != calibration.image_size[0] || frame.height != calibration.image_size[1] {
            return Err(Error::Video {
                path: video_path.to_path_buf(),
                message: format!(
                    "frame {index} is {}×{}, the calibration frame {}×{}",
                    frame.width, frame.height, calibration.image_size[0], calibration.image_size[1]
                ),
            });
        }
        let tracked = tracker.process(&frame, index, t);
        if let Some(held) = startup.as_mut() {
            restarts_at_first.get_or_insert(tracker.restarts);
            let bytes = frame.bgr.len();
            held.push((frame, tracked));
            let audited = held.len() > 1 && index % track::AUDIT_INTERVAL == 0;
            if audited || (held.len() + 1) * bytes > STARTUP_BYTES {
                let held = startup.take().unwrap_or_default();
                if restarts_at_first.is_some_and(|first| tracker.restarts > first) {
                    let (copy, per_frame) =
                        (tracker.clone(), PLAUSIBLE_SPEED * body_length / info.fps);
                    let ready = outbox.spawn(move || look_back(&copy, held, per_frame));
                    report(ready, &mut frames, pictures, |f, t| {
                        on_frame(f, t, info, calibration)
                    })?;
                } else {
                    held.into_iter().for_each(|h| outbox.push(h));
                }
                let ready = outbox.ready();
                report(ready, &mut frames, pictures, |f, t| {
                    on_frame(f, t, info, calibration)
                })?;
            }
            return Ok(());
        }
        let untrusted = !Tracker::trusted(&tracked);
        let per_frame = PLAUSIBLE_SPEED * body_length / info.fps;
        if !pending.is_empty() && (!untrusted || pending.len() >= MAX_HELD_UNTRUSTED) {
            // One look-back at a time, each measured against the record reported just
            // before its run.
            let ready = outbox.finish();
            report(ready, &mut frames, pictures, |f, t| {
                on_frame(f, t, info, calibration)
            })?;
            let run = std::mem::take(&mut pending);
            let alts = std::mem::take(&mut alternatives);
            let before = frames.last();
            if run.len() == 1 {
                let records = retrack_back(tracker, before, &tracked, per_frame, run, alts);
                report(records, &mut frames, pictures, |f, t| {
                    on_frame(f, t, info, calibration)
                })?;
            } else {
                let (copy, before, after) = (tracker.clone(), before.cloned(), tracked.clone());
                // Empty: the outbox was emptied just before.
                let earlier = outbox.spawn(move || {
                    retrack_back(&copy, before.as_ref(), &after, per_frame, run, alts)
                });
                report(earlier, &mut frames, pictures, |f, t| {
                    on_frame(f, t, info, calibration)
                })?;
            }
        }
        if untrusted {
            alternatives.push(tracker.take_alternative(&frame));
            pending.push((frame, tracked));
        } else {
            outbox.push((frame, tracked));
        }
        let ready = outbox.ready();
        report(ready, &mut frames, pictures, |f, t| {
            on_frame(f, t, info, calibration)
        })
    })?;
    if let (Some(held), Some((calibration, tracker))) = (startup, calibrated.as_ref()) {
        // (The outbox is empty: the start-up frames never reached it.)
        let released = release(tracker, held, restarts_at_first, info.fps);
        report(released, &mut frames, pictures, |f, t| {
            on_frame(f, t, &info, calibration)
        })?;
    }
    if let Some((calibration, _)) = calibrated.as_ref() {
        // A run of frames not fitted well at the clip's end has no frame after it to
        // be tracked back from: each frame takes its own record or the other fit's,
        // as they follow on from the frame before the run least jumpily.
        let others = alternatives
            .into_iter()
            .map(|a| a.map(|r| (r, 0.0)).into_iter().collect())
            .collect();
        let per_frame = PLAUSIBLE_SPEED * body_length / info.fps;
        // The look-back in flight, and the frames behind it, come first.
        report(outbox.finish(), &mut frames, pictures, |f, t| {
            on_frame(f, t, &info, calibration)
        })?;
        take_least_cost(&mut pending, others, frames.last(), None, per_frame);
        report(pending, &mut frames, pictures, |f, t| {
            on_frame(f, t, &info, calibration)
        })?;
    }
    let Some((calibration, tracker)) = calibrated else {
        return Err(Error::Video {
            path: video_path.to_path_buf(),
            message: "no frame decodes; is it a video file FFmpeg reads?".into(),
        });
    };
    let mut warnings = calibration.warnings.clone();
    let mut partial = false;
    if let Some(e) = &info.decode_error {
        partial = true;
        warnings.push(format!(
            "decoding stopped after {} frames: {e}",
            info.decoded
        ));
    } else if info.container_frames > 0
        && info.decoded + 1 < info.container_frames
        && options.track.end_s.is_none()
    {
        partial = true;
        warnings.push(format!(
            "the video ended after {} of the {} frames its container announces: truncated? (the frames that decoded are analysed)",
            info.decoded, info.container_frames
        ));
    }
    if frames.len() < MIN_FRAMES {
        return Err(Error::Video {
            path: video_path.to_path_buf(),
            message: format!(
                "{} to analyse; a velocity needs at least {MIN_FRAMES} (and whole gait cycles): check the clip and --start/--end",
                match frames.len() {
                    0 => "no frames".to_string(),
                    1 => "only 1 frame".to_string(),
                    n => format!("only {n} frames"),
                }
            ),
        });
    }
    let path_windows = smooth_paths(&mut frames);
    let tracked = frames.iter().filter(|f| f.centroid.is_some()).count();
    if tracked == 0 {
        return Err(Error::Tracking(format!(
            "no bands of the robot's colours ({}{}) were found in any frame; check [markers] in robot.toml",
            robot.markers.color,
            robot
                .markers
                .first_color
                .as_deref()
                .map_or(String::new(), |c| format!(", the first band {c}"))
        )));
    }
    if tracked < frames.len() {
        warnings.push(format!(
            "the body was not found in {} of {} frames (left out of tracks.csv; short gaps are bridged, gait cycles through longer ones are left out of the velocity)",
            frames.len() - tracked,
            frames.len()
        ));
    }
    let gaps = band_gaps(&frames);
    if gaps > 0 {
        warnings.push(format!(
            "{gaps} band gaps not bridged (longer than {} frames, at an end of the clip, or beyond the last band seen along the body; left out of tracks.csv)",
            track::MAX_BRIDGE_FRAMES
        ));
    }
    let fps = info.fps;
    let centroids: Vec<Option<Point2<f64>>> = frames.iter().map(|f| f.centroid).collect();
    let filled = motion::fill_gaps(&centroids, |a, b, f| {
        Point2::from(a.coords.lerp(&b.coords, f))
    })
    .unwrap_or_default();
    let frequency = match options.freq_hz {
        Some(f) => Some((f, FrequencySource::Given)),
        None => {
            // The body's shape on the floor (each band's floor point where it was
            // placed), which a gait repeats once per cycle.
            let shapes: Vec<Vec<Option<Point2<f64>>>> = frames
                .iter()
                .map(|f| {
                    f.bands
                        .iter()
                        .map(|b| b.as_ref().map(|b| Point2::new(b.floor.x, b.floor.y)))
                        .collect()
                })
                .collect();
            let estimated = motion::estimate_frequency_on_floor(&shapes, fps);
            if estimated.is_none() {
                warnings.push(
                    "no gait period found in the body's shape on the floor (give --freq): no cycle velocity"
                        .into(),
                );
            }
            estimated.map(|f| (f, FrequencySource::Estimated))
        }
    };
    let tracked_frames: Vec<bool> = centroids.iter().map(Option::is_some).collect();
    let covered = motion::covered_frames(&tracked_frames, crate::track::MAX_BRIDGE_FRAMES);
    // Frames fitted well (not doubtful, at most two bands unseen), as the tracker
    // judges a track it need not start over.
    let trusted: Vec<bool> = frames.iter().map(Tracker::trusted).collect();
    // The velocities from the centroid's path with a doubtful frame's centroid far
    // off the path the frames fitted well around it trace taken from them
    // ([`motion::trusted_path`]); the cycle velocity, which hangs on the centroid at
    // the cycles' ends alone, takes it at every doubtful frame (see MISFIT_SHARE).
    let period = frequency.map(|(f, _)| (fps / f).round() as usize);
    let path = motion::trusted_path(&filled, &trusted, period, MISFIT_SHARE * body_length);
    let cycle_path = motion::trusted_path(&filled, &trusted, period, 0.0);
    let off_path: Vec<bool> = (0..frames.len())
        .map(|i| centroids[i].is_some() && path[i] != filled[i])
        .collect();
    let repaired = off_path.iter().filter(|&&off| off).count();
    if repaired > 0 {
        warnings.push(format!(
            "{repaired} frames fitted doubtfully have their centroid more than {:.0} % of the body's length off the path of the frames fitted well around them: the velocities take the path's there, and the cycle velocity at every frame fitted doubtfully (body.csv's x, y and tracks.csv keep the fitted body's, its band paths smoothed where smooth)",
            100.0 * MISFIT_SHARE
        ));
    }
    // The smoothed velocity too: one frame fitted wrong, its centroid 17 cm off, threw
    // the Savitzky–Golay derivative up to 17 cm/s off over the half second around it.
    let window = (VELOCITY_WINDOW_S * fps).round() as usize;
    let vx =
        motion::savitzky_golay_velocity(&path.iter().map(|p| p.x).collect::<Vec<_>>(), fps, window);
    let vy =
        motion::savitzky_golay_velocity(&path.iter().map(|p| p.y).collect::<Vec<_>>(), fps, window);
    let velocities = frames
        .iter()
        .enumerate()
        .map(|(i, f)| f.centroid.map(|_| [vx[i], vy[i]]))
        .collect();
    let mut whole_cycles = 0;
    let velocity = frequency.and_then(|(f, _)| {
        let (v, std, cycles, whole) =
            motion::cycle_velocity_covered(&cycle_path, &covered, fps, f)?;
        whole_cycles = whole;
        Some(CycleVelocity {
            vx: v.x,
            vy: v.y,
            vx_std: std.x,
            vy_std: std.y,
            cycles,
        })
    });
    match (&frequency, &velocity) {
        (Some((f, _)), None) => {
            let whole = ((frames.len().saturating_sub(1)) as f64 / fps * f + 1e-9).floor();
            warnings.push(if whole < 1.0 {
                "the clip is shorter than one gait cycle: no cycle velocity".into()
            } else {
                "the body was lost in every gait cycle of the clip: no cycle velocity".into()
            });
        }
        (Some(_), Some(v)) if v.cycles < whole_cycles => warnings.push(format!(
            "{} of the clip's {whole_cycles} gait cycles left out of the velocity: the body was lost in them",
            whole_cycles - v.cycles
        )),
        _ => {}
    }
    let first = centroids.iter().flatten().next();
    let last = centroids.iter().flatten().last();
    let displacement = first.zip(last).map(|(a, b)| [b.x - a.x, b.y - a.y]);
    Ok(Trial {
        video: video_path.to_path_buf(),
        info,
        calibration,
        calibration_frame,
        frames,
        velocities,
        frequency,
        velocity,
        displacement,
        off_path,
        restarts: tracker.restarts,
        path_windows,
        partial,
        warnings,
    })
}

/// Runs of more than [`track::MAX_BRIDGE_FRAMES`] frames in which a band is missing.
fn band_gaps(frames: &[FrameTrack]) -> usize {
    let n = frames.first().map_or(0, |f| f.bands.len());
    (0..n)
        .map(|i| {
            crate::model::predict::count_runs(
                frames
                    .iter()
                    .filter(|f| f.centroid.is_some())
                    .map(|f| f.bands[i].is_none()),
            )
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    /// For each frame of a run, whether its `backward` record (where it has one) is
    /// taken over its `forward` one by [`least_cost_records`], a backward record's
    /// score lowered by `bias`: the choice [`look_back`] and [`retrack_back`] make.
    fn least_jumping(
        forward: &[&FrameTrack],
        backward: &[Option<FrameTrack>],
        before: Option<&FrameTrack>,
        after: &FrameTrack,
        per_frame: f64,
        bias: f64,
    ) -> Vec<bool> {
        let candidates: Vec<Vec<(&FrameTrack, f64)>> = forward
            .iter()
            .zip(backward)
            .map(|(f, b)| {
                std::iter::once((*f, 0.0))
                    .chain(b.as_ref().map(|b| (b, -bias)))
                    .collect()
            })
            .collect();
        least_cost_records(&candidates, before, Some(after), per_frame)
            .into_iter()
            .map(|c| c == 1)
            .collect()
    }

    /// A record of frame `frame`: three bands along x from `x` (floor units), fitted
    /// to `rms` px with every band detected (`None`: the body not found).
    fn record(frame: u64, x: f64, rms: Option<f64>) -> FrameTrack {
        let band = |i: usize| track::BandTrack {
            pixel: Point2::new(0.0, 0.0),
            floor: Point3::new(x + i as f64, 0.0, 0.0),
            status: track::BandStatus::Detected,
            contact: true,
            height_sd: None,
            floor_sd: None,
            position_sd: None,
        };
        FrameTrack {
            frame,
            time_s: frame as f64 / 30.0,
            bands: (0..3).map(|i| rms.map(|_| band(i))).collect(),
            centroid: rms.map(|_| Point2::new(x + 1.0, 0.0)),
            contacts: rms.map(|_| 1),
            fit_rms_px: rms,
            tipping: false,
        }
    }

    #[test]
    fn band_paths_are_smoothed_where_smooth_and_the_centroid_moves_with_them() {
        // 90 frames, a body moving at 0.5 units a frame; band 1 jitters about its path
        // (uniform in ±0.17 across and along: sd 0.1), its error known; band 2 jitters
        // the same with no known error; band 0 is exact. Frame 40 is lost (two runs).
        let mut frames: Vec<FrameTrack> = (0..90u64)
            .map(|f| record(f, 0.5 * f as f64, (f != 40).then_some(0.3)))
            .collect();
        let mut state = 12345u64;
        let mut noise = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * 0.17
        };
        for f in &mut frames {
            let (jx, jy) = (noise(), noise());
            for i in [1, 2] {
                if let Some(b) = f.bands[i].as_mut() {
                    b.floor.x += jx;
                    b.floor.y += jy;
                    b.position_sd = (i == 1).then_some(0.1);
                }
            }
            if let Some(b) = f.bands[0].as_mut() {
                b.position_sd = Some(0.1);
            }
            if let Some(c) = f.centroid.as_mut() {
                c.x += 2.0 * jx / 3.0;
                c.y += 2.0 * jy / 3.0;
            }
        }
        let before = frames.clone();
        let windows = smooth_paths(&mut frames);
        assert_eq!(windows, [15, 15, 1]);
        let error = |frames: &[FrameTrack]| {
            let e: Vec<f64> = frames
                .iter()
                .filter_map(|f| {
                    let b = f.bands[1].as_ref()?;
                    Some((b.floor.x - 0.5 * f.frame as f64 - 1.0).powi(2) + b.floor.y.powi(2))
                })
                .collect();
            (e.iter().sum::<f64>() / e.len() as f64).sqrt()
        };
        assert!(
            error(&frames) < 0.6 * error(&before),
            "{} -> {}",
            error(&before),
            error(&frames)
        );
        for (f, b) in frames.iter().zip(&before) {
            let (Some(band), Some(was)) = (&f.bands[1], &b.bands[1]) else {
                assert!(f.centroid.is_none());
                continue;
            };
            // Band 2 as it was; band 0, exact, still exact.
            assert_eq!(f.bands[2], b.bands[2]);
            let exact = f.bands[0].as_ref().map_or(f64::NAN, |b| b.floor.x);
            assert!(
                (exact - 0.5 * f.frame as f64).abs() < 1e-9,
                "frame {}: {exact}",
                f.frame
            );
            // The centroid moved by band 1's share of its change.
            let (c, cb) = (
                f.centroid.unwrap_or_default(),
                b.centroid.unwrap_or_default(),
            );
            let moved = band.floor.coords.xy() - was.floor.coords.xy();
            assert!(((c - cb) * 3.0 - moved).norm() < 1e-9, "frame {}", f.frame);
        }
    }

    #[test]
    fn a_record_whose_bands_jump_gives_way_to_one_that_explains_its_frame_a_little_worse() {
        let before = record(0, 0.0, Some(0.3));
        let after = record(4, 0.4, Some(0.3));
        // Forwards, frame 2 was fitted 30 units off (a tail taken the mirror way) and
        // explains its bands better than the backward record, which follows on.
        let forward = [
            record(1, 0.1, Some(0.9)),
            record(2, 30.0, Some(0.5)),
            record(3, 0.3, Some(0.9)),
        ];
        let backward = [None, Some(record(2, 0.2, Some(0.9))), None];
        let refs: Vec<&FrameTrack> = forward.iter().collect();
        assert_eq!(
            least_jumping(&refs, &backward, Some(&before), &after, 1.0, 0.0),
            [false, true, false]
        );
        // Where neither jumps, the better explanation is kept, whichever way it came.
        let backward = [
            Some(record(1, 0.1, Some(0.5))),
            Some(record(2, 0.2, Some(0.9))),
            Some(record(3, 0.3, Some(0.95))),
        ];
        let forward = [
            record(1, 0.1, Some(0.9)),
            record(2, 0.2, Some(0.5)),
            record(3, 0.3, Some(0.9)),
        ];
        let refs: Vec<&FrameTrack> = forward.iter().collect();
        assert_eq!(
            least_jumping(&refs, &backward, Some(&before), &after, 1.0, 0.0),
            [true, false, false]
        );
    }

    #[test]
    fn a_record_that_lost_the_body_is_taken_only_where_the_other_lost_it_too() {
        let before = record(0, 0.0, Some(0.3));
        let after = record(3, 0.3, Some(0.3));
        let forward = [record(1, 0.1, None), record(2, 0.2, Some(1.0))];
        let refs: Vec<&FrameTrack> = forward.iter().collect();
        let backward = [Some(record(1, 0.1, Some(1.2))), None];
        assert_eq!(
            least_jumping(&refs, &backward, Some(&before), &after, 1.0, 0.0),
            [true, false]
        );
        assert_eq!(
            least_jumping(&refs, &[None, None], None, &after, 1.0, 0.0),
            [false, false]
        );
        // A frame lost backwards is not taken, however far the bands jump forwards.
        let forward = [record(1, 30.0, Some(0.5)), record(2, 0.2, Some(0.5))];
        let refs: Vec<&FrameTrack> = forward.iter().collect();
        let backward = [Some(record(1, 0.0, None)), None];
        assert_eq!(
            least_jumping(&refs, &backward, Some(&before), &after, 1.0, 0.0),
            [false, false]
        );
        // And a frame lost forwards takes its backward record however far that jumps.
        let forward = [record(1, 0.1, None), record(2, 0.2, Some(0.5))];
        let refs: Vec<&FrameTrack> = forward.iter().collect();
        let backward = [Some(record(1, 30.0, Some(1.0))), None];
        assert_eq!(
            least_jumping(&refs, &backward, Some(&before), &after, 1.0, 0.0),
            [true, false]
        );
        assert!(least_jumping(&[], &[], None, &after, 1.0, 0.0).is_empty());
    }

    #[test]
    fn of_three_explanations_of_a_frame_the_run_takes_the_one_that_does_not_jump() {
        let before = record(0, 0.0, Some(0.3));
        let after = record(3, 0.3, Some(0.3));
        // Frame 1 fitted forwards 30 units off, backwards 20 units off the other way,
        // and by the fit its fresh start or track set aside where the body is.
        let (f1, b1, a1) = (
            record(1, 30.0, Some(0.4)),
            record(1, -20.0, Some(0.4)),
            record(1, 0.1, Some(0.9)),
        );
        let f2 = record(2, 0.2, Some(0.5));
        let candidates = vec![vec![(&f1, 0.0), (&b1, 0.0), (&a1, 0.0)], vec![(&f2, 0.0)]];
        assert_eq!(
            least_cost_records(&candidates, Some(&before), Some(&after), 1.0),
            [2, 0]
        );
        // An offset tips a tie: two records alike but for it.
        let (x, y) = (record(1, 0.1, Some(0.5)), record(1, 0.1, Some(0.5)));
        let candidates = vec![vec![(&x, 0.0), (&y, -0.01)]];
        assert_eq!(
            least_cost_records(&candidates, Some(&before), Some(&after), 1.0),
            [1]
        );
    }

    #[test]
    fn band_motion_is_the_rms_displacement_of_the_bands_both_records_place() {
        let a = record(0, 0.0, Some(0.3));
        let mut b = record(1, 3.0, Some(0.3));
        assert!((band_motion(&a, &b).unwrap() - 3.0).abs() < 1e-12);
        b.bands[0] = None;
        b.bands[1] = None;
        b.bands[2].as_mut().unwrap().floor.y = 4.0;
        assert!((band_motion(&a, &b).unwrap() - 5.0).abs() < 1e-12);
        assert_eq!(band_motion(&a, &record(1, 0.0, None)), None);
    }

    #[test]
    fn a_run_at_the_clips_end_takes_the_records_that_follow_on_from_the_frame_before() {
        // No frame after the run: only the jumps from the frame before it count.
        let before = record(0, 0.0, Some(0.2));
        let (f1, a1) = (record(1, 30.0, Some(0.9)), record(1, 0.2, Some(1.0)));
        let (f2, a2) = (record(2, 30.1, Some(0.9)), record(2, 0.4, Some(1.0)));
        let candidates = vec![vec![(&f1, 0.0), (&a1, 0.0)], vec![(&f2, 0.0), (&a2, 0.0)]];
        assert_eq!(
            least_cost_records(&candidates, Some(&before), None, 1.0),
            [1, 1]
        );
        // Nothing before it either: the better scores.
        assert_eq!(least_cost_records(&candidates, None, None, 1.0), [0, 0]);
    }

    fn held(frame: u64, bytes: usize) -> Held {
        let picture = Frame {
            width: 1,
            height: 1,
            bgr: vec![0; bytes],
        };
        (picture, record(frame, frame as f64, Some(0.3)))
    }

    fn order(held: &[Held]) -> Vec<u64> {
        held.iter().map(|(_, t)| t.frame).collect()
    }

    #[test]
    fn frames_after_a_look_back_in_flight_wait_behind_it_in_the_clips_order() {
        let mut outbox = Outbox::new(true);
        outbox.push(held(0, 3));
        let (go, wait) = std::sync::mpsc::channel::<()>();
        let before = outbox.spawn(move || {
            // Not done until the test lets it go (or, should the outbox wait for it
            // wrongly, a while later: the test then fails instead of hanging).
            let _ = wait.recv_timeout(std::time::Duration::from_secs(10));
            vec![held(1, 3), held(2, 3)]
        });
        // What was queued before the look-back is handed back to be reported now.
        assert_eq!(order(&before), [0]);
        outbox.push(held(3, 3));
        outbox.push(held(4, 3));
        assert!(outbox.ready().is_empty(), "frames 3-4 wait behind 1-2");
        go.send(()).expect("the look-back waits for it");
        assert_eq!(order(&outbox.finish()), [1, 2, 3, 4]);
        assert!(outbox.finish().is_empty());
        // Without one in flight, a frame is ready at once.
        outbox.push(held(5, 3));
        assert_eq!(order(&outbox.ready()), [5]);
    }

    #[test]
    fn a_look_back_in_flight_is_waited_for_once_the_frames_behind_it_fill_their_bytes() {
        let mut outbox = Outbox::new(true);
        let (go, wait) = std::sync::mpsc::channel::<()>();
        let none = outbox.spawn(move || {
            let _ = wait.recv_timeout(std::time::Duration::from_secs(10));
            vec![held(0, 3)]
        });
        assert!(none.is_empty());
        outbox.push(held(1, WAITING_BYTES / 2));
        assert!(outbox.ready().is_empty());
        outbox.push(held(2, WAITING_BYTES / 2));
        // Full: the tracker's thread waits for the look-back.
        let waiter = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(20));
            go.send(())
        });
        assert_eq!(order(&outbox.ready()), [0, 1, 2]);
        assert!(waiter.join().is_ok());
        // A second look-back waits for the first: one at a time, in order.
        assert!(outbox.spawn(|| vec![held(3, 3)]).is_empty());
        outbox.push(held(4, 3));
        assert_eq!(order(&outbox.spawn(|| vec![held(5, 3)])), [3, 4]);
        assert_eq!(order(&outbox.finish()), [5]);
    }

    #[test]
    fn without_pictures_the_frames_behind_a_look_back_let_theirs_go_and_never_fill() {
        let mut outbox = Outbox::new(false);
        let (go, wait) = std::sync::mpsc::channel::<()>();
        let none = outbox.spawn(move || {
            let _ = wait.recv_timeout(std::time::Duration::from_secs(10));
            vec![held(0, 3)]
        });
        assert!(none.is_empty());
        for f in 1..=4 {
            outbox.push(held(f, WAITING_BYTES / 2));
            // With pictures, the second of these would have made the tracker wait.
            assert!(
                outbox.ready().is_empty(),
                "frame {f} waits, holding no picture"
            );
        }
        go.send(()).expect("the look-back waits for it");
        let out = outbox.finish();
        assert_eq!(order(&out), [0, 1, 2, 3, 4]);
        assert!(out[1..].iter().all(|(f, _)| f.bgr.is_empty()));
    }

    #[test]
    fn a_look_back_starts_from_the_tracker_threads_warm_start() {
        // What the second thread computes depends on the hull's warm start in its last
        // bits; it is the tracker's thread's, not a fresh thread's.
        use crate::track::body;
        let points: Vec<Point3<f64>> = [
            (0.0, 0.0, 1.0),
            (1.0, 0.0, 2.0),
            (0.0, 1.0, 3.0),
            (1.0, 1.0, 1.5),
        ]
        .iter()
        .map(|&(x, y, z)| Point3::new(x, y, z))
        .collect();
        body::reset_warm_start();
        let at = Point2::new(0.6, 0.3);
        body::lower_hull_height(&points, &at);
        let here = format!("{:?}", body::WarmStart::here());
        let mut outbox = Outbox::new(true);
        let (tell, heard) = std::sync::mpsc::channel();
        let none = outbox.spawn(move || {
            let _ = tell.send(format!("{:?}", body::WarmStart::here()));
            Vec::new()
        });
        assert!(none.is_empty() && outbox.finish().is_empty());
        assert_eq!(heard.recv().ok(), Some(here.clone()));
        assert_ne!(
            here,
            format!("{:?}", {
                body::reset_warm_start();
                body::WarmStart::here()
            })
        );
    }
}
