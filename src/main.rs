//! The `srs-track` command line: flags → checked options → a command's `run()` → exit
//! code. Everything else lives in the library.

#![allow(clippy::print_stdout, clippy::print_stderr)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use srs_track::calibration;
use srs_track::config::{BlockType, FloorLayout};
use srs_track::config::{RobotSpec, BUILTIN_ROBOT_PATH};
use srs_track::model::gaits::{Gait, RollingParams, SidewindingParams};
use srs_track::model::ik::IkOptions;
use srs_track::model::predict::RestRule;
use srs_track::model::{self, ModelInput, ModelOptions};
use srs_track::report;
use srs_track::synth::{self, SynthOptions};
use srs_track::video;
use srs_track::video::Codec;
use srs_track::Error;

/// Measure a soft robotic snake's gait from video, and check it against the
/// robot's kinematic gait model.
#[derive(Debug, Parser)]
#[command(name = "srs-track", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    main: MainArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum GaitName {
    Sidewinding,
    HelicalRolling,
}

/// The main job: calibrate, track, measure, compare contacts, write the report.
#[derive(Debug, Args)]
struct MainArgs {
    /// The trial's video.
    video: Option<PathBuf>,
    /// The floor layout (`floor.toml`).
    #[arg(long)]
    calib: Option<PathBuf>,
    /// The robot (`robot.toml`); default: the paper's robot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// The gait, for the predicted contacts.
    #[arg(long, value_enum)]
    gait: Option<GaitName>,
    /// Gait frequency (Hz); estimated from the motion if left out.
    #[arg(long)]
    freq: Option<f64>,
    /// Output folder; default `reports/<video stem>/`.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also write `overlay.mp4`.
    #[arg(long)]
    overlay: bool,
    /// Frame rate to use instead of the container's (s⁻¹).
    #[arg(long)]
    fps: Option<f64>,
    /// Start of the part to analyse (s).
    #[arg(long)]
    start: Option<f64>,
    /// End of the part to analyse (s).
    #[arg(long)]
    end: Option<f64>,
    /// A label for the trial (in `summary.json`, for tables).
    #[arg(long)]
    label: Option<String>,
    /// The actuation pressure (bar), for tables.
    #[arg(long)]
    pressure: Option<f64>,
    /// A folder where the gait model's predicted contacts are kept and reused by trials
    /// with the same robot and gait (`batch` uses OUT/.model-cache).
    #[arg(long, value_name = "DIR")]
    model_cache: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The gait model alone: IK, jointspace trajectories, predicted contacts.
    #[command(allow_negative_numbers = true)]
    Model(ModelArgs),
    /// Calibration alone, with its pictures and errors.
    Calibrate {
        /// An image or a video of the floor with its blocks.
        image_or_video: PathBuf,
        /// The floor layout (`floor.toml`).
        #[arg(long)]
        calib: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Render a synthetic trial with exact ground truth.
    #[command(allow_negative_numbers = true)]
    Synth(SynthArgs),
    /// The paper's velocity table from many trials.
    Table {
        /// Trial summaries (`summary.json`), or report folders holding one.
        #[arg(required = true)]
        summaries: Vec<PathBuf>,
        /// Rows: gait (like the paper's Table I), trial, or gait,pressure,freq.
        #[arg(long, default_value = "gait")]
        by: String,
        /// Output format: md, tex or csv.
        #[arg(long, default_value = "md")]
        format: String,
    },
    /// Every trial of a manifest, then the combined table and sweep plots.
    Batch {
        /// The manifest (`TRIALS.csv`: video,calib,robot,gait,freq_hz,pressure_bar,label).
        trials: PathBuf,
        /// Output folder; default `reports/<manifest stem>/`.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Trials run at once; default the number of cores.
        #[arg(long)]
        jobs: Option<usize>,
        /// Redo trials whose report is newer than their inputs.
        #[arg(long)]
        force: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
}

/// `srs-track synth`.
#[derive(Debug, Args)]
struct SynthArgs {
    /// The gait to simulate.
    #[arg(long, value_enum)]
    gait: GaitName,
    /// Gait frequency (Hz); default 1 for sidewinding, 0.5 for helical rolling.
    #[arg(long)]
    freq: Option<f64>,
    /// Clip length (s).
    #[arg(long, default_value_t = 12.0)]
    duration: f64,
    /// Seed of the layout, the noise and the IK starts: the same seed gives the same frames.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frame width (px, even).
    #[arg(long, default_value_t = 1280)]
    width: u32,
    /// Frame height (px, even).
    #[arg(long, default_value_t = 720)]
    height: u32,
    /// Frame rate (frames/s).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Camera tilt from straight down (degrees).
    #[arg(long, default_value_t = 30.0)]
    tilt_deg: f64,
    /// Camera heading about +Z (degrees).
    #[arg(long, default_value_t = 0.0)]
    yaw_deg: f64,
    /// Horizontal field of view (degrees).
    #[arg(long, default_value_t = 60.0)]
    fov_deg: f64,
    /// Camera height above the floor (m); default: as low as sees the whole 3 m × 2 m floor.
    #[arg(long)]
    camera_height: Option<f64>,
    /// Radial lens distortion k1.
    #[arg(long, default_value_t = 0.0)]
    k1: f64,
    /// Radial lens distortion k2.
    #[arg(long, default_value_t = 0.0)]
    k2: f64,
    /// Pixel noise σ (8-bit levels).
    #[arg(long, default_value_t = 2.0)]
    noise: f64,
    /// Illumination flicker amplitude (fraction of the light).
    #[arg(long, default_value_t = 0.02)]
    flicker: f64,
    /// Motion blur: instants averaged per frame (1: none).
    #[arg(long, default_value_t = 1)]
    blur: usize,
    /// Slip fraction: 0 no slip, 1 no headway; default 0.78 for sidewinding (the
    /// paper's speed), 0 for helical rolling.
    #[arg(long)]
    slip: Option<f64>,
    /// Block kind.
    #[arg(long, value_enum, default_value_t = BlockArg::Color)]
    blocks: BlockArg,
    /// Number of blocks.
    #[arg(long, default_value_t = 10)]
    block_count: usize,
    /// Video codec: avc1 (H.264, .mp4), mp4v (.mp4), ffv1 (lossless, .mkv).
    #[arg(long, value_enum, default_value_t = Codec::Avc1)]
    codec: Codec,
    /// The robot (`robot.toml`); default: the paper's robot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BlockArg {
    Color,
    Aruco,
}

/// `srs-track model`.
#[derive(Debug, Args)]
struct ModelArgs {
    /// The gait to fit over one period.
    #[arg(
        long,
        value_enum,
        required_unless_present = "joints",
        conflicts_with = "joints"
    )]
    gait: Option<GaitName>,
    /// Forward kinematics only: actuator length changes in the `joints.csv` format
    /// (robot units; `l_i3` optional).
    #[arg(long, value_name = "JOINTS.csv")]
    joints: Option<PathBuf>,
    /// The robot (`robot.toml`); default: the paper's robot (calib/srs4.toml).
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Output folder; default `reports/model-<gait>/` or `reports/model-<joints stem>/`.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Instants per period.
    #[arg(long, default_value_t = 20)]
    steps: usize,
    /// Sidewinding: lateral amplitude A_y (m).
    #[arg(long, default_value_t = SidewindingParams::default().ay)]
    ay: f64,
    /// Sidewinding: vertical amplitude A_z (m).
    #[arg(long, default_value_t = SidewindingParams::default().az)]
    az: f64,
    /// Sidewinding: lateral frequency f_y (cycles per metre of the curve).
    #[arg(long, default_value_t = SidewindingParams::default().fy)]
    fy: f64,
    /// Sidewinding: vertical frequency f_z (cycles per metre of the curve).
    #[arg(long, default_value_t = SidewindingParams::default().fz)]
    fz: f64,
    /// Sidewinding: phase shift β between the two (rad).
    #[arg(long, default_value_t = SidewindingParams::default().beta)]
    beta: f64,
    /// Rolling: bending angle φ0 of every section (degrees).
    #[arg(long, default_value_t = 45.0)]
    phi0_deg: f64,
    /// Rolling: phase shift ϑ between adjacent sections (degrees); 0 is planar rolling.
    #[arg(long, default_value_t = 60.0)]
    phase_shift_deg: f64,
    /// How the resting pose is chosen for the contact count (MATH.md §7).
    #[arg(long, value_enum, default_value_t = RestRule::C)]
    rest: RestRule,
    /// Contact tolerance (mm).
    #[arg(long, default_value_t = 5.0)]
    tol_mm: f64,
    /// Seed of the IK's random starts.
    #[arg(long, default_value_t = IkOptions::default().seed)]
    seed: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn main() -> ExitCode {
    // FFmpeg's own log lines would break the one-line error contract: OpenCV reads
    // this before it first opens a video (AV_LOG_QUIET). Set before any thread starts.
    if std::env::var_os("OPENCV_FFMPEG_LOGLEVEL").is_none() {
        std::env::set_var("OPENCV_FFMPEG_LOGLEVEL", "-8");
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help and --version.
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("{}", one_line(&e.render().to_string()));
            return ExitCode::from(2);
        }
    };
    srs_track::interrupt::install();
    match srs_track::interrupt::follow_parent().and_then(|()| run(cli)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line, whatever a library below put in its message.
            let message = e
                .to_string()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ");
            eprintln!("error: {message}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

/// A clap error on one `error:` line: everything clap says before its usage line.
fn one_line(rendered: &str) -> String {
    let said: Vec<&str> = rendered
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .filter(|l| !l.is_empty())
        .collect();
    let line = if said.is_empty() {
        "error: invalid arguments".to_string()
    } else {
        said.join(" ")
    };
    format!("{line}; see `srs-track --help`")
}

fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Some(Command::Model(args)) => run_model(args),
        Some(Command::Calibrate {
            image_or_video,
            calib,
            out,
        }) => run_calibrate(&image_or_video, &calib, out),
        Some(Command::Synth(args)) => run_synth(args),
        Some(Command::Table {
            summaries,
            by,
            format,
        }) => run_table(&summaries, &by, &format),
        Some(Command::Batch {
            trials,
            out,
            jobs,
            force,
            quiet,
        }) => run_batch(&trials, out, jobs, force, quiet),
        None => match cli.main.video.clone() {
            Some(video) => run_main(&video, cli.main),
            None => Err(Error::InvalidArgument {
                flag: "VIDEO".into(),
                message:
                    "give a video and --calib FLOOR.toml, or a command; see `srs-track --help`"
                        .into(),
            }),
        },
    }
}

/// Files `batch` writes into its folder.
const BATCH_FILES: [&str; 8] = [
    "batch.md",
    "table.md",
    "table.tex",
    "table.csv",
    "sweep.md",
    "sweep.csv",
    "sweep.png",
    "sweep.svg",
];

fn run_batch(
    manifest: &Path,
    out: Option<PathBuf>,
    jobs: Option<usize>,
    force: bool,
    quiet: bool,
) -> Result<(), Error> {
    use srs_track::batch::{self, Outcome};
    use srs_track::report::table;
    let (rows, bad) = batch::read_manifest(manifest)?;
    let stem = manifest
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let out = out.unwrap_or_else(|| Path::new("reports").join(stem));
    for name in BATCH_FILES {
        refuse_overwriting(manifest, &out.join(name))?;
    }
    if jobs == Some(0) {
        return Err(Error::InvalidArgument {
            flag: "--jobs".into(),
            message: "must be at least 1".into(),
        });
    }
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    report::create_out_dir(&out)?;
    let exe = std::env::current_exe().map_err(|e| Error::Read {
        path: PathBuf::from("srs-track"),
        source: e,
    })?;
    let bar = progress_bar(quiet);
    bar.set_style(
        ProgressStyle::with_template(
            "{msg:>8} [{bar:30}] {pos}/{len} trials, {elapsed} elapsed, {eta} left",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message("batch");
    bar.set_length(rows.len() as u64);
    let outcomes = batch::run(&exe, &rows, &out, jobs, force, &|| bar.inc(1));
    bar.finish_and_clear();
    // Stopped: finished trials' folders are whole, the rest keep their old reports.
    srs_track::interrupt::check()?;
    // The status of every row, good and bad.
    let mut lines: Vec<(usize, String, String)> = Vec::new();
    let mut failed = bad.len();
    let mut summaries = Vec::new();
    for (row, outcome) in rows.iter().zip(&outcomes) {
        let mut status = match outcome {
            Outcome::Done => "done".to_string(),
            Outcome::Skipped => "skipped (report newer than its inputs)".to_string(),
            Outcome::Failed(reason) => {
                failed += 1;
                eprintln!(
                    "warning: trial {} (line {}) failed: {reason}",
                    row.label, row.line
                );
                format!("failed: {reason}")
            }
        };
        if !matches!(outcome, Outcome::Failed(_)) {
            let path = out.join(&row.label).join("summary.json");
            match table::read_summary(&path) {
                Ok(s) => {
                    if s.velocity.is_none() {
                        eprintln!("warning: {}", no_velocity(&format!("trial {}", row.label)));
                        status.push_str(if row.freq_hz.is_some() {
                            ", no cycle velocity (no whole gait cycle tracked)"
                        } else {
                            ", no cycle velocity (give its freq_hz)"
                        });
                    }
                    summaries.push((path, row.label.clone(), s))
                }
                Err(e) => eprintln!("warning: trial {}: {e}", row.label),
            }
        }
        lines.push((row.line, row.label.clone(), status));
    }
    for b in &bad {
        eprintln!(
            "warning: line {} ({}) not run: {}",
            b.line,
            b.label.as_deref().unwrap_or("no label"),
            b.reason
        );
        lines.push((
            b.line,
            b.label.clone().unwrap_or_else(|| "–".into()),
            format!("not run: {}", b.reason),
        ));
    }
    lines.sort();
    let mut md = format!(
        "# srs-track batch: {}

| line | trial | status |
|---|---|---|
",
        manifest.display()
    );
    for (line, label, status) in &lines {
        md.push_str(&format!(
            "| {line} | {label} | {} |
",
            status.replace('|', "/")
        ));
    }
    report::write_atomic(&out.join("batch.md"), |w| w.write_all(md.as_bytes()))?;
    if !summaries.is_empty() {
        let pairs: Vec<(PathBuf, table::TrialSummary)> = summaries
            .iter()
            .map(|(p, _, s)| (p.clone(), s.clone()))
            .collect();
        let by_gait = table::build(&pairs, table::GroupBy::Gait)?;
        let sweep = table::build(&pairs, table::GroupBy::GaitPressureFreq)?;
        for (name, text) in [
            ("table.md", table::render(&by_gait, table::Format::Markdown)),
            ("table.tex", table::render(&by_gait, table::Format::Latex)),
            ("table.csv", table::render(&by_gait, table::Format::Csv)),
            ("sweep.md", table::render(&sweep, table::Format::Markdown)),
            ("sweep.csv", table::render(&sweep, table::Format::Csv)),
        ] {
            report::write_atomic(&out.join(name), |w| w.write_all(text.as_bytes()))?;
        }
        let labelled: Vec<(String, table::TrialSummary)> = summaries
            .iter()
            .map(|(_, l, s)| (l.clone(), s.clone()))
            .collect();
        report::plots::render(
            &table::SweepChart { trials: &labelled },
            &out,
            "sweep",
            (1200, 900),
        )?;
        print!("{}", table::render(&by_gait, table::Format::Markdown));
    }
    println!(
        "{} trials: {} done, {} skipped, {failed} failed or not run; wrote {}",
        rows.len() + bad.len(),
        outcomes.iter().filter(|o| **o == Outcome::Done).count(),
        outcomes.iter().filter(|o| **o == Outcome::Skipped).count(),
        out.display()
    );
    if failed > 0 {
        return Err(Error::Batch(format!(
            "{failed} of {} trials failed or could not run; reasons in {}",
            rows.len() + bad.len(),
            out.join("batch.md").display()
        )));
    }
    Ok(())
}

/// What a table says of a trial without a cycle velocity (it does not count in n).
fn no_velocity(trial: &str) -> String {
    format!(
        "{trial} has no cycle velocity (see its warnings: no gait frequency, give --freq; or no whole cycle tracked); its row counts it in neither n nor Vx, Vy"
    )
}

fn run_table(paths: &[PathBuf], by: &str, format: &str) -> Result<(), Error> {
    use srs_track::report::table;
    let by = table::GroupBy::parse(by).ok_or_else(|| Error::InvalidArgument {
        flag: "--by".into(),
        message: format!("must be gait, trial or gait,pressure,freq, got {by:?}"),
    })?;
    let format = table::Format::parse(format).ok_or_else(|| Error::InvalidArgument {
        flag: "--format".into(),
        message: format!("must be md, tex or csv, got {format:?}"),
    })?;
    let mut summaries = Vec::new();
    for p in paths {
        let file = if p.is_dir() {
            p.join("summary.json")
        } else {
            p.clone()
        };
        summaries.push((file.clone(), table::read_summary(&file)?));
    }
    for (file, summary) in &summaries {
        if summary.velocity.is_none() {
            eprintln!("warning: {}", no_velocity(&file.display().to_string()));
        }
    }
    print!("{}", table::render(&table::build(&summaries, by)?, format));
    Ok(())
}

fn run_main(video: &Path, args: MainArgs) -> Result<(), Error> {
    let calib = args
        .calib
        .as_deref()
        .ok_or_else(|| Error::InvalidArgument {
            flag: "--calib".into(),
            message: "the main job needs the floor layout: --calib FLOOR.toml".into(),
        })?;
    let layout = FloorLayout::load(calib)?;
    let (robot, _) = load_robot(args.robot.as_deref())?;
    if let Some((field, message)) = srs_track::track::colour_clash(&robot, &layout) {
        let path = args
            .robot
            .clone()
            .unwrap_or_else(|| PathBuf::from(BUILTIN_ROBOT_PATH));
        let text = match &args.robot {
            Some(p) => std::fs::read_to_string(p).unwrap_or_default(),
            None => srs_track::config::BUILTIN_ROBOT_TOML.to_string(),
        };
        return Err(srs_track::config::field_error(&text, &path, field, message));
    }
    for (flag, value) in [
        ("--fps", args.fps),
        ("--start", args.start),
        ("--end", args.end),
    ] {
        if let Some(v) = value {
            let ok = v.is_finite()
                && if flag == "--fps" {
                    v > 0.0 && v <= 10_000.0
                } else {
                    v >= 0.0
                };
            if !ok {
                return Err(Error::InvalidArgument {
                    flag: flag.into(),
                    message: format!(
                        "must be a finite {}, got {v}",
                        match flag {
                            "--fps" => "frame rate in (0, 10000]",
                            "--pressure" => "pressure ≥ 0 bar",
                            _ => "time ≥ 0 s",
                        }
                    ),
                });
            }
        }
    }
    if let (Some(a), Some(b)) = (args.start, args.end) {
        if b <= a {
            return Err(Error::InvalidArgument {
                flag: "--end".into(),
                message: format!("must be after --start ({a} s), got {b} s"),
            });
        }
    }
    let stem = video
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("reports").join(stem));
    let mut inputs: Vec<&Path> = vec![video, calib];
    inputs.extend(args.robot.as_deref());
    for input in inputs {
        refuse_input_folder(input, &out)?;
        for name in report::track::TRACK_FILES {
            refuse_overwriting(input, &out.join(name))?;
        }
    }
    let (gait, gait_name) = match args.gait {
        Some(GaitName::Sidewinding) => (
            Some(Gait::Sidewinding(SidewindingParams::default())),
            Some("sidewinding"),
        ),
        Some(GaitName::HelicalRolling) => (
            Some(Gait::HelicalRolling(RollingParams::default())),
            Some("helical-rolling"),
        ),
        None => (None, None),
    };
    // The output folder must be replaceable before minutes are spent on the video;
    // everything is staged beside it and swapped in whole (old report or none).
    let report_dir = report::ReportDir::begin(&out, &report::track::TRACK_FILES)?;
    let staging = report_dir.staging().to_path_buf();
    let names = report_dir.public_names();
    // The gait model runs beside the tracking (or comes from --model-cache).
    let geometry = robot.geometry();
    let cache = args.model_cache.clone();
    let prediction = gait.map(|g| {
        std::thread::spawn(move || model::cache::predicted_contacts(geometry, g, cache.as_deref()))
    });
    let options = srs_track::trial::TrialOptions {
        track: srs_track::track::TrackOptions {
            fps: args.fps,
            start_s: args.start,
            end_s: args.end,
        },
        freq_hz: args.freq,
        pictures: args.overlay,
    };
    let bar = progress_bar(args.quiet);
    bar.set_style(
        ProgressStyle::with_template(
            "{msg:>8} [{bar:30}] {pos}/{len} frames, {per_sec}, {eta} left",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message("tracking");
    let mut overlay: Option<report::track::Overlay> = None;
    let overlay_path = staging.join("overlay.mp4");
    let result = srs_track::trial::run(
        video,
        &layout,
        &robot,
        &options,
        |frame, track, info, calibration| {
            if bar.length() == Some(0) && info.container_frames > 0 {
                bar.set_length(info.container_frames);
            }
            bar.inc(1);
            // The pictures come only with --overlay (`TrialOptions::pictures`).
            if let Some(frame) = frame {
                if overlay.is_none() {
                    overlay = Some(report::track::Overlay::create(
                        &overlay_path,
                        info.fps,
                        calibration,
                    )?);
                }
                if let Some(o) = overlay.as_mut() {
                    o.add(frame, track)?;
                }
            }
            Ok(())
        },
    );
    bar.finish_and_clear();
    let mut trial = match result {
        Ok(t) => t,
        Err(e) => {
            if let Some(o) = overlay {
                o.abandon();
            }
            return Err(names.error(e.naming_files(calib, args.robot.as_deref())));
        }
    };
    for w in &mut trial.warnings {
        *w = srs_track::error::naming_files(w, calib, args.robot.as_deref());
    }
    let prediction = match prediction {
        Some(handle) => match handle.join() {
            Ok(Ok(p)) => Some(p),
            Ok(Err(e)) => {
                if let Some(o) = overlay {
                    o.abandon();
                }
                return Err(e);
            }
            Err(_) => {
                if let Some(o) = overlay {
                    o.abandon();
                }
                return Err(Error::Model("the gait model's thread failed".into()));
            }
        },
        None => None,
    };
    let trial_info =
        (args.label.is_some() || args.pressure.is_some()).then(|| report::track::TrialSummary {
            label: args.label.clone(),
            pressure_bar: args.pressure,
        });
    let context = report::track::ReportContext {
        layout: &layout,
        robot: &robot,
        gait: gait_name,
        prediction: prediction.as_deref(),
        trial: trial_info.as_ref(),
    };
    let summary = report::track::summary(&trial, &context, args.fps.is_some());
    // The overlay first: its encoder has been filling the disk all along.
    let written = overlay
        .map_or(Ok(()), |o| o.finish())
        .and_then(|()| report::track::write(&staging, &trial, &context, &summary))
        .and_then(|()| report_dir.commit());
    written.map_err(|e| names.error(e))?;
    for w in &summary.warnings {
        eprintln!("warning: {w}");
    }
    print!("{}", report::track::stdout_table(&summary));
    println!("wrote {}", out.display());
    Ok(())
}

fn load_robot(path: Option<&Path>) -> Result<(RobotSpec, String), Error> {
    match path {
        Some(p) => Ok((RobotSpec::load(p)?, p.display().to_string())),
        None => Ok((RobotSpec::builtin()?, BUILTIN_ROBOT_PATH.to_string())),
    }
}

fn run_model(args: ModelArgs) -> Result<(), Error> {
    let (robot, robot_source) = load_robot(args.robot.as_deref())?;
    let geometry = robot.geometry();
    let (input, source, default_out) = match (&args.joints, args.gait) {
        (Some(path), _) => {
            let rows = report::model::read_joints(path, &robot)?;
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (
                ModelInput::Joints(rows),
                path.display().to_string(),
                format!("model-{stem}"),
            )
        }
        (None, Some(GaitName::Sidewinding)) => {
            let p = SidewindingParams {
                ay: args.ay,
                az: args.az,
                fy: args.fy,
                fz: args.fz,
                beta: args.beta,
            };
            (
                ModelInput::Gait(Gait::Sidewinding(p)),
                robot_source.clone(),
                "model-sidewinding".into(),
            )
        }
        (None, Some(GaitName::HelicalRolling)) => {
            let p = RollingParams {
                phi0: args.phi0_deg.to_radians(),
                phase_shift: args.phase_shift_deg.to_radians(),
            };
            (
                ModelInput::Gait(Gait::HelicalRolling(p)),
                robot_source.clone(),
                "model-helical-rolling".into(),
            )
        }
        (None, None) => {
            return Err(Error::InvalidArgument {
                flag: "--gait".into(),
                message: "give --gait G or --joints FILE.csv".into(),
            })
        }
    };
    let out = args
        .out
        .unwrap_or_else(|| Path::new("reports").join(default_out));
    if let Some(joints) = &args.joints {
        refuse_overwriting_input(joints, &out)?;
    }
    let options = ModelOptions {
        steps: args.steps,
        rest: args.rest,
        tolerance_m: args.tol_mm * 1e-3,
        ik: IkOptions {
            seed: args.seed,
            ..IkOptions::default()
        },
    };
    let report_dir = report::ReportDir::begin(&out, &report::model::MODEL_FILES)?;
    let bar = progress_bar(args.quiet);
    let result = model::run_with_progress(geometry, &input, &options, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    let result = result?;
    let names = report_dir.public_names();
    report::model::write(&result, &robot, &source, report_dir.staging())
        .and_then(|()| report_dir.commit())
        .map_err(|e| names.error(e))?;
    print!("{}", report::model::stdout_table(&result));
    println!("wrote {}", out.display());
    Ok(())
}

fn run_calibrate(input: &Path, calib: &Path, out: Option<PathBuf>) -> Result<(), Error> {
    let layout = FloorLayout::load(calib)?;
    let stem = input
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let out = out.unwrap_or_else(|| Path::new("reports").join(stem));
    refuse_input_folder(input, &out)?;
    refuse_input_folder(calib, &out)?;
    for name in report::calibration::CALIBRATION_FILES {
        refuse_overwriting(input, &out.join(name))?;
    }
    let report_dir = report::ReportDir::begin(&out, &report::calibration::CALIBRATION_FILES)?;
    let frame_index = layout.camera.as_ref().and_then(|c| c.frame).unwrap_or(0);
    let frame = video::read_frame(input, frame_index)?;
    let mut calibration =
        calibration::calibrate(&frame, &layout).map_err(|e| e.naming_files(calib, None))?;
    // The warnings name the user's floor file, in calibration.json as on stdout.
    for w in &mut calibration.warnings {
        *w = srs_track::error::naming_files(w, calib, None);
    }
    let names = report_dir.public_names();
    report::calibration::write(
        &calibration,
        &layout,
        &frame,
        &input.display().to_string(),
        report_dir.staging(),
    )
    .and_then(|()| report_dir.commit())
    .map_err(|e| names.error(e))?;
    println!(
        "{} blocks ({} corners), reprojection RMS {:.3} px{}",
        calibration.blocks,
        calibration.points,
        calibration.reprojection_rms_px,
        calibration
            .camera
            .as_ref()
            .map_or(String::new(), |c| format!(
                "; camera {:.1} {} above the floor (focal {:?})",
                c.height, calibration.units, c.focal_source
            ))
    );
    for w in &calibration.warnings {
        println!("note: {w}");
    }
    println!("wrote {}", out.display());
    Ok(())
}

/// Refuses an output folder that is an input file or the folder an input lives in: a
/// report folder is replaced whole.
fn refuse_input_folder(input: &Path, out: &Path) -> Result<(), Error> {
    let Ok(out) = out.canonicalize() else {
        return Ok(());
    };
    let Ok(input) = input.canonicalize() else {
        return Ok(());
    };
    if input == out || input.parent() == Some(out.as_path()) {
        return Err(Error::InvalidArgument {
            flag: "--out".into(),
            message: format!(
                "{} holds the input {}; a report folder is replaced whole, so choose a folder of its own",
                out.display(),
                input.display()
            ),
        });
    }
    Ok(())
}

/// Refuses to write `output` when it is the input file.
fn refuse_overwriting(input: &Path, output: &Path) -> Result<(), Error> {
    let (Ok(a), Ok(b)) = (input.canonicalize(), output.canonicalize()) else {
        return Ok(());
    };
    if a == b {
        return Err(Error::InvalidArgument {
            flag: "--out".into(),
            message: format!(
                "{} would overwrite the input; choose another folder",
                b.display()
            ),
        });
    }
    Ok(())
}

/// Files `synth` writes into its folder.
const SYNTH_FILES: [&str; 7] = [
    "robot.toml",
    "floor.toml",
    "truth.csv",
    "truth_contacts.csv",
    "truth.json",
    "video.mp4",
    "video.mkv",
];

fn run_synth(args: SynthArgs) -> Result<(), Error> {
    let (robot, _) = load_robot(args.robot.as_deref())?;
    if let Some(input) = &args.robot {
        refuse_input_folder(input, &args.out)?;
        for name in SYNTH_FILES {
            refuse_overwriting(input, &args.out.join(name))?;
        }
    }
    let gait = match args.gait {
        GaitName::Sidewinding => Gait::Sidewinding(SidewindingParams::default()),
        GaitName::HelicalRolling => Gait::HelicalRolling(RollingParams::default()),
    };
    let mut options = SynthOptions::new(gait);
    options.freq_hz = args.freq.unwrap_or(options.freq_hz);
    options.duration_s = args.duration;
    options.seed = args.seed;
    options.width = args.width;
    options.height = args.height;
    options.fps = args.fps;
    options.tilt_deg = args.tilt_deg;
    options.yaw_deg = args.yaw_deg;
    options.fov_deg = args.fov_deg;
    options.camera_height_m = args.camera_height;
    options.distortion = [args.k1, args.k2];
    options.noise = args.noise;
    options.flicker = args.flicker;
    options.blur = args.blur;
    options.slip = args.slip.unwrap_or(options.slip);
    options.blocks = match args.blocks {
        BlockArg::Color => BlockType::Color,
        BlockArg::Aruco => BlockType::Aruco,
    };
    options.block_count = args.block_count;
    options.codec = args.codec;
    options.validate()?;
    let bar = progress_bar(args.quiet);
    bar.set_message("synth");
    let report_dir = report::ReportDir::begin(&args.out, &SYNTH_FILES)?;
    let truth = synth::run(
        &robot,
        &options,
        report_dir.staging(),
        &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    );
    bar.finish_and_clear();
    let names = report_dir.public_names();
    let truth = truth
        .and_then(|t| report_dir.commit().map(|()| t))
        .map_err(|e| names.error(e))?;
    println!(
        "{} at {} Hz: {} frames, true vx {:.2} vy {:.2} {u}/s (speed {:.2} {u}/s over {} cycles), contact mode {}",
        truth.gait,
        truth.frequency_hz,
        truth.frames,
        truth.vx,
        truth.vy,
        truth.speed,
        truth.cycles,
        truth.contacts_mode.map_or("-".into(), |m| m.to_string()),
        u = truth.units
    );
    println!("wrote {}", args.out.display());
    Ok(())
}

/// `--out` must not be the folder an input lives in under a name we write.
fn refuse_overwriting_input(input: &Path, out: &Path) -> Result<(), Error> {
    let (Ok(input), Ok(out)) = (input.canonicalize(), out.canonicalize()) else {
        return Ok(());
    };
    let clash = report::model::MODEL_FILES
        .iter()
        .any(|name| out.join(name) == input);
    if clash {
        return Err(Error::InvalidArgument {
            flag: "--out".into(),
            message: format!(
                "{} would overwrite the input {}; choose another folder",
                out.display(),
                input.display()
            ),
        });
    }
    Ok(())
}

fn progress_bar(quiet: bool) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
    if quiet {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template(
            "{msg:>8} [{bar:30}] {pos}/{len} steps, {per_sec}, {eta} left",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message("model");
    bar
}
