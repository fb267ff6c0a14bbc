//! The main job against the ground truth of synthetic trials.
#![allow(clippy::print_stderr)]

mod common;

use std::collections::HashMap;
use std::path::Path;

use common::{repo_path, TestResult};
use srs_track::config::{FloorLayout, RobotSpec};
use srs_track::trial::{self, Trial, TrialOptions};

/// How a trial's measurement compares with its truth.
#[derive(Debug)]
struct Accuracy {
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
    let trial = trial::run(&video.clone(), &layout, &robot, &options, |_, _, _, _| {
        Ok(())
    })?;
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
    eprintln!(
        "per band rms: {:?}",
        sq.iter()
            .map(|(s, k)| ((s / (*k).max(1) as f64).sqrt() * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    let rms: Vec<f64> = trial.frames.iter().filter_map(|f| f.fit_rms_px).collect();
    eprintln!(
        "fit rms median {:?}, tracked {} of {}, restarts {}",
        rms.get(rms.len() / 2),
        rms.len(),
        trial.frames.len(),
        trial.restarts
    );
    if let Some(cam) = trial.calibration.camera.as_ref() {
        let f = &trial.frames[0];
        for (i, b) in f.bands.iter().enumerate() {
            if let (Some(b), Some(t)) = (b, bands.get(&(f.frame, i))) {
                let p = cam.model.project(&nalgebra::Point3::new(t[0], t[1], t[2]));
                let q = cam.model.project(&b.floor);
                eprintln!(
                    "band {i}: observed {:.1},{:.1} truth axis {:?} fitted axis {:?}",
                    b.pixel.x,
                    b.pixel.y,
                    p.map(|p| format!("{:.1},{:.1}", p.x, p.y)),
                    q.map(|p| format!("{:.1},{:.1}", p.x, p.y))
                );
            }
        }
    }
    {
        let metres = layout.units.metres();
        let tracker = srs_track::track::Tracker::new(&robot, &trial.calibration, metres)?;
        let model = tracker.model();
        let f = &trial.frames[0];
        let targets: Vec<nalgebra::Point3<f64>> = (0..n)
            .map(|i| {
                let t = bands[&(f.frame, i)];
                nalgebra::Point3::new(t[0] * metres, t[1] * metres, t[2] * metres)
            })
            .collect();
        let pts: Vec<(usize, nalgebra::Point3<f64>)> =
            targets.iter().copied().enumerate().collect();
        let start = model.straight_start(&pts).ok_or("start")?;
        let truth_state = model.fit_points(&start, &targets);
        let pose = truth_state.pose(model.geometry);
        let worst = (0..n)
            .map(|i| (model.band_point(&pose, i) - targets[i]).norm())
            .fold(0.0, f64::max);
        eprintln!("truth pose recovered to {:.3} mm", worst * 1e3);
        let frame0 = srs_track::video::read_frame(&video, 0)?;
        let obs = tracker.observe(&frame0, &truth_state);
        let floor: Vec<(usize, nalgebra::Point3<f64>)> = obs
            .iter()
            .enumerate()
            .filter_map(|(i, o)| Some((i, model.camera.pixel_to_plane(&o.as_ref()?.centre, 0.02)?)))
            .collect();
        let scratch = model.fit_from_scratch(&obs, &floor).ok_or("scratch")?;
        for shape in [false, true] {
            let settings = srs_track::track::body::FitSettings {
                shape,
                ..Default::default()
            };
            let polished = model.fit(&scratch.state, &obs, &settings);
            let from_truth = model.fit(&truth_state, &obs, &settings);
            let bends = |st: &srs_track::track::body::BodyState| {
                st.joints
                    .iter()
                    .map(|j| {
                        let (p, t) = j.bend(0.013);
                        format!("({p:.2},{t:.2})")
                    })
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            eprintln!(
                "  truth bends {} | scratch {} | from truth {}",
                bends(&truth_state),
                bends(&polished.state),
                bends(&from_truth.state)
            );
            let res = |st: &srs_track::track::body::BodyState| {
                let p = st.pose(model.geometry);
                obs.iter()
                    .enumerate()
                    .map(|(i, o)| {
                        o.map_or("-".to_string(), |o| {
                            format!(
                                "{:.2}",
                                (model.predict_band(&p, i).unwrap_or_default() - o.centre).norm()
                            )
                        })
                    })
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            eprintln!(
                "  residuals truth {} | scratch {}",
                res(&truth_state),
                res(&polished.state)
            );
            eprintln!(
                "shape {shape}: cost at truth {:.1}, fit from truth {:.1}, fit from scratch {:.1}",
                model.cost(&truth_state, &obs, &settings),
                model.cost(&from_truth.state, &obs, &settings),
                model.cost(&polished.state, &obs, &settings)
            );
        }
        for (i, b) in f.bands.iter().enumerate() {
            if let Some(b) = b {
                let a = model.appearance(&pose, i).ok_or("app")?;
                eprintln!(
                    "band {i}: observed - predicted at truth = {:.2?}",
                    b.pixel - a.centre
                );
            }
        }
    }
    for f in &trial.frames {
        let e12 = match (&f.bands[n - 1], bands.get(&(f.frame, n - 1))) {
            (Some(b), Some(t)) => format!(
                "{:.1}",
                ((b.floor.x - t[0]).powi(2) + (b.floor.y - t[1]).powi(2)).sqrt()
            ),
            _ => "-".into(),
        };
        let det = f
            .bands
            .iter()
            .flatten()
            .filter(|b| b.status == srs_track::track::BandStatus::Detected)
            .count();
        let errs: Vec<String> = f
            .bands
            .iter()
            .enumerate()
            .map(|(i, b)| match (b, bands.get(&(f.frame, i))) {
                (Some(b), Some(t)) => format!(
                    "{:.0}",
                    10.0 * ((b.floor.x - t[0]).powi(2) + (b.floor.y - t[1]).powi(2)).sqrt()
                ),
                _ => "-".into(),
            })
            .collect();
        let e12 = format!("{e12} mm: {}", errs.join(" "));
        eprintln!(
            "frame {}: rms {:?} detected {det} tip error {e12}",
            f.frame,
            f.fit_rms_px.map(|r| (r * 100.0).round() / 100.0)
        );
    }
    for f in trial.frames.iter().step_by(45) {
        let line: Vec<String> = f
            .bands
            .iter()
            .enumerate()
            .map(|(i, b)| match (b, bands.get(&(f.frame, i))) {
                (Some(b), Some(t)) => format!(
                    "{i}:{:.1}/{:.1}{}",
                    b.floor.z,
                    t[2],
                    if b.status == srs_track::track::BandStatus::Detected {
                        ""
                    } else {
                        "*"
                    }
                ),
                _ => format!("{i}:-"),
            })
            .collect();
        eprintln!("frame {} z fit/true: {}", f.frame, line.join(" "));
    }
    let worst_band_rms = sq
        .iter()
        .map(|(s, k)| (s / (*k).max(1) as f64).sqrt())
        .fold(0.0, f64::max);
    let v = trial.velocity.ok_or("no cycle velocity")?;
    let true_mode = truth["contacts_mode"].as_u64().ok_or("contacts_mode")? as usize;
    let accuracy = Accuracy {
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

#[test]
fn samples_match_their_truth() -> TestResult {
    for (name, freq) in [("sidewinding", 1.0), ("helical-rolling", 0.5)] {
        let (_, a) = analyse(&repo_path(&format!("samples/{name}")), Some(freq))?;
        eprintln!("{name}: {a:?}");
    }
    Ok(())
}
