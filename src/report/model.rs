//! The `model` report folder: `joints.csv`, `shape.csv`, `contacts.csv`,
//! `summary.json`, `joints.png|svg`, `shapes.png|svg`, and the `joints.csv` reader
//! for `srs-track model --joints`.
//!
//! Lengths are written in the robot file's units (mm for the paper's robot); the cost
//! F stays in SI, as the paper defines it. Joint values are written with Rust's
//! shortest round-trip formatting, so reading a `joints.csv` back gives the same
//! numbers, and `l_i3` is written as `-(l_i1 + l_i2)` of those numbers, so every row
//! sums to zero exactly.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::plots::{render, JointsChart, ShapesChart};
use super::{create_out_dir, write_atomic};
use crate::config::RobotSpec;
use crate::error::{Error, Result};
use crate::model::gaits::Gait;
use crate::model::kinematics::SectionJoints;
use crate::model::predict::{self, REPORTED_TOLERANCES_M};
use crate::model::{JointRow, ModelResult};

/// Size of the PNG/SVG plots in pixels.
const PLOT_SIZE: (u32, u32) = (1200, 800);
/// Largest |l1 + l2 + l3| accepted in an input row, relative to the row's largest value.
const CONSTRAINT_TOLERANCE: f64 = 1e-6;

/// The files of a model report, in writing order.
pub const MODEL_FILES: [&str; 8] = [
    "joints.csv",
    "shape.csv",
    "contacts.csv",
    "summary.json",
    "joints.png",
    "joints.svg",
    "shapes.png",
    "shapes.svg",
];

/// Writes the whole report into `out`.
pub fn write(result: &ModelResult, robot: &RobotSpec, source: &str, out: &Path) -> Result<()> {
    create_out_dir(out)?;
    let scale = 1.0 / robot.units.metres();
    write_atomic(&out.join("joints.csv"), |w| write_joints(w, result, scale))?;
    write_atomic(&out.join("shape.csv"), |w| write_shape(w, result, scale))?;
    write_atomic(&out.join("contacts.csv"), |w| write_contacts(w, result))?;
    let summary = Summary::new(result, robot, source);
    let json = serde_json::to_string_pretty(&summary).map_err(|e| super::write_error(out, e))?;
    write_atomic(&out.join("summary.json"), |w| writeln!(w, "{json}"))?;
    let what = match result.gait {
        Some(g) => format!("{} ({} steps)", g.name(), result.steps.len()),
        None => format!("given joints ({source})"),
    };
    let units = robot.units.symbol();
    render(
        &JointsChart {
            result,
            scale,
            units,
            title: format!("{}: actuator length changes, {what}", robot.name),
        },
        out,
        "joints",
        PLOT_SIZE,
    )?;
    render(
        &ShapesChart {
            result,
            scale,
            units,
            title: format!(
                "{}: fitted shapes (colour: t/T, blue to red) and targets (grey), {what}",
                robot.name
            ),
        },
        out,
        "shapes",
        PLOT_SIZE,
    )
}

fn joint_header(sections: usize) -> String {
    let mut header = String::from("step,phase");
    for i in 1..=sections {
        for j in 1..=3 {
            header.push_str(&format!(",l{i}{j}"));
        }
    }
    header
}

fn write_joints(w: &mut dyn Write, result: &ModelResult, scale: f64) -> std::io::Result<()> {
    writeln!(w, "{}", joint_header(result.geometry.sections))?;
    for st in &result.steps {
        write!(w, "{},{}", st.step, st.phase)?;
        for q in &st.joints {
            let (l1, l2) = (q.l1 * scale, q.l2 * scale);
            write!(w, ",{l1},{l2},{}", -(l1 + l2))?;
        }
        writeln!(w)?;
    }
    Ok(())
}

fn write_shape(w: &mut dyn Write, result: &ModelResult, scale: f64) -> std::io::Result<()> {
    writeln!(w, "step,kind,point,x,y,z")?;
    for st in &result.steps {
        let kinds = [("fit", Some(&st.fit)), ("target", st.targets.as_ref())];
        for (kind, points) in kinds {
            for (k, p) in points.into_iter().flatten().enumerate() {
                writeln!(
                    w,
                    "{},{kind},{k},{:.6},{:.6},{:.6}",
                    st.step,
                    p.x * scale,
                    p.y * scale,
                    p.z * scale
                )?;
            }
        }
    }
    Ok(())
}

fn write_contacts(w: &mut dyn Write, result: &ModelResult) -> std::io::Result<()> {
    writeln!(w, "step,phase,contacts")?;
    for st in &result.steps {
        writeln!(w, "{},{},{}", st.step, st.phase, st.contacts.count)?;
    }
    Ok(())
}

/// `summary.json` of a model run.
#[derive(Debug, Serialize)]
pub struct Summary {
    /// The robot: name, units, file.
    pub robot: RobotInfo,
    /// `gait` or `joints`.
    pub input: &'static str,
    /// Where the joints came from, for `--joints`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joints_file: Option<String>,
    /// The gait and its parameters.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gait: Option<GaitInfo>,
    /// Instants in the period (rows of the input for `--joints`).
    pub steps: usize,
    /// The most frequent predicted contact count (ties to the smaller).
    pub predicted_mode: Option<usize>,
    /// The contact prediction.
    pub contacts: ContactsInfo,
    /// The fit error, for a gait.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit: Option<FitInfo>,
    /// Per instant.
    pub per_step: Vec<StepInfo>,
}

/// Robot identification in a summary.
#[derive(Debug, Serialize)]
pub struct RobotInfo {
    /// Name from the file.
    pub name: String,
    /// Output length units.
    pub units: &'static str,
    /// The file, or the built-in default.
    pub file: String,
    /// Actuator radius r used (robot units).
    pub actuator_radius: f64,
}

/// The gait in a summary.
#[derive(Debug, Serialize)]
pub struct GaitInfo {
    /// `sidewinding` or `helical-rolling`.
    pub name: &'static str,
    /// Its parameters (SI: m, 1/m, rad).
    pub parameters: serde_json::Value,
}

/// The contact prediction in a summary.
#[derive(Debug, Serialize)]
pub struct ContactsInfo {
    /// How "up" is chosen.
    pub rule: String,
    /// Tolerance used for `predicted_mode` and `histogram` (mm).
    pub tolerance_mm: f64,
    /// Count → number of instants.
    pub histogram: BTreeMap<usize, usize>,
    /// The same at every reported tolerance.
    pub by_tolerance: Vec<ToleranceInfo>,
}

/// The contact histogram at one tolerance.
#[derive(Debug, Serialize)]
pub struct ToleranceInfo {
    /// Tolerance (mm).
    pub tolerance_mm: f64,
    /// Most frequent count.
    pub mode: Option<usize>,
    /// Count → number of instants.
    pub histogram: BTreeMap<usize, usize>,
}

/// The IK fit error in a summary.
#[derive(Debug, Serialize)]
pub struct FitInfo {
    /// The paper's cost F at t = 0 (SI).
    pub cost_t0: f64,
    /// Mean F over the period (SI).
    pub cost_mean: f64,
    /// Largest F over the period (SI).
    pub cost_max: f64,
    /// RMS distance between fitted and target points over the period (robot units).
    pub point_error_rms: f64,
    /// Largest such distance (robot units).
    pub point_error_max: f64,
}

/// One instant in a summary.
#[derive(Debug, Serialize)]
pub struct StepInfo {
    /// Step number.
    pub step: usize,
    /// t/T.
    pub phase: f64,
    /// F (SI), for a gait.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cost: Option<f64>,
    /// Largest fitted-to-target distance (robot units), for a gait.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point_error_max: Option<f64>,
    /// Bending angle φ of each section (rad).
    pub phi_rad: Vec<f64>,
    /// Bending direction θ of each section (rad).
    pub theta_rad: Vec<f64>,
    /// Predicted contacts.
    pub contacts: usize,
}

impl Summary {
    /// The summary of `result`.
    pub fn new(result: &ModelResult, robot: &RobotSpec, source: &str) -> Summary {
        let scale = 1.0 / robot.units.metres();
        let r = result.geometry.actuator_radius;
        let per_step: Vec<StepInfo> = result
            .steps
            .iter()
            .map(|st| {
                let errors = st.point_errors();
                let (phi, theta): (Vec<f64>, Vec<f64>) =
                    st.joints.iter().map(|q| q.bend(r)).unzip();
                StepInfo {
                    step: st.step,
                    phase: st.phase,
                    cost: st.cost,
                    point_error_max: (!errors.is_empty())
                        .then(|| errors.iter().copied().fold(0.0, f64::max) * scale),
                    phi_rad: phi,
                    theta_rad: theta,
                    contacts: st.contacts.count,
                }
            })
            .collect();
        let fit = result.gait.map(|_| {
            let costs: Vec<f64> = result.steps.iter().filter_map(|s| s.cost).collect();
            let errors: Vec<f64> = result.steps.iter().flat_map(|s| s.point_errors()).collect();
            let rms =
                (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt();
            FitInfo {
                cost_t0: costs.first().copied().unwrap_or(f64::NAN),
                cost_mean: costs.iter().sum::<f64>() / costs.len().max(1) as f64,
                cost_max: costs.iter().copied().fold(0.0, f64::max),
                point_error_rms: rms * scale,
                point_error_max: errors.iter().copied().fold(0.0, f64::max) * scale,
            }
        });
        let by_tolerance = REPORTED_TOLERANCES_M
            .iter()
            .enumerate()
            .map(|(k, &tol)| {
                let counts: Vec<usize> = result
                    .steps
                    .iter()
                    .map(|s| s.contacts.by_tolerance[k].1)
                    .collect();
                ToleranceInfo {
                    tolerance_mm: tol * 1e3,
                    mode: predict::mode(&counts),
                    histogram: predict::histogram(&counts),
                }
            })
            .collect();
        let gait = result.gait.map(|g| GaitInfo {
            name: g.name(),
            parameters: match g {
                Gait::Sidewinding(p) => serde_json::to_value(p),
                Gait::HelicalRolling(p) => serde_json::to_value(p),
            }
            .unwrap_or(serde_json::Value::Null),
        });
        Summary {
            robot: RobotInfo {
                name: robot.name.clone(),
                units: robot.units.symbol(),
                file: source.to_string(),
                actuator_radius: robot.actuator_radius,
            },
            input: if result.gait.is_some() {
                "gait"
            } else {
                "joints"
            },
            joints_file: result.gait.is_none().then(|| source.to_string()),
            gait,
            steps: result.steps.len(),
            predicted_mode: result.predicted_mode(),
            contacts: ContactsInfo {
                rule: result.options.rest.describe().to_string(),
                tolerance_mm: result.options.tolerance_m * 1e3,
                histogram: predict::histogram(&result.contact_counts()),
                by_tolerance,
            },
            fit,
            per_step,
        }
    }
}

/// The short table printed on stdout after a model run.
pub fn stdout_table(result: &ModelResult) -> String {
    let r = result.geometry.actuator_radius;
    let mut out = String::new();
    let phi_header: String = (1..=result.geometry.sections)
        .map(|i| format!("  φ{i}(rad)"))
        .collect();
    out.push_str(&format!("step   t/T         F{phi_header}  contacts\n"));
    for st in &result.steps {
        let cost = st
            .cost
            .map_or("        -".to_string(), |c| format!("{c:9.6}"));
        let phis: String = st
            .joints
            .iter()
            .map(|q| format!("  {:7.3}", q.bend(r).0))
            .collect();
        out.push_str(&format!(
            "{:4}  {:.3} {cost}{phis}  {:8}\n",
            st.step, st.phase, st.contacts.count
        ));
    }
    let hist = predict::histogram(&result.contact_counts());
    let hist: Vec<String> = hist.iter().map(|(k, v)| format!("{k}: {v}")).collect();
    let mode = result
        .predicted_mode()
        .map_or("-".into(), |m| m.to_string());
    out.push_str(&format!(
        "predicted contact mode {mode} (rule {:?}, tol {} mm; counts {})\n",
        result.options.rest,
        result.options.tolerance_m * 1e3,
        hist.join(", ")
    ));
    out
}

/// Reads a `joints.csv` (`step,phase,l11,l12[,l13],…`; `step` and `phase` optional,
/// every `l_i3` optional but, if given, equal to `-(l_i1 + l_i2)`), in the robot's
/// units, into joints in metres.
pub fn read_joints(path: &Path, robot: &RobotSpec) -> Result<Vec<JointRow>> {
    let text = crate::config::read_text(path)?;
    let table_error = |line: usize, message: String| Error::InputTable {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let headers = reader
        .headers()
        .map_err(|e| table_error(1, e.to_string()))?
        .clone();
    let column = |name: &str| headers.iter().position(|h| h == name);
    let sections = robot.sections;
    let mut columns = Vec::with_capacity(sections);
    for i in 1..=sections {
        let find = |j: usize| column(&format!("l{i}{j}"));
        let (Some(c1), Some(c2)) = (find(1), find(2)) else {
            return Err(table_error(
                1,
                format!("needs columns l{i}1 and l{i}2 ({sections} sections in the robot file); found {headers:?}"),
            ));
        };
        columns.push((c1, c2, find(3)));
    }
    let step_col = column("step");
    let phase_col = column("phase");
    let metres = robot.units.metres();
    let mut rows = Vec::new();
    for (index, record) in reader.records().enumerate() {
        let line = index + 2;
        let record = record.map_err(|e| table_error(line, e.to_string()))?;
        let number = |c: usize, name: &str| -> Result<f64> {
            let cell = record.get(c).unwrap_or("");
            cell.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    table_error(line, format!("{name} = `{cell}` is not a finite number"))
                })
        };
        let mut joints = Vec::with_capacity(sections);
        for (i, &(c1, c2, c3)) in columns.iter().enumerate() {
            let l1 = number(c1, &format!("l{}1", i + 1))?;
            let l2 = number(c2, &format!("l{}2", i + 1))?;
            if let Some(c3) = c3 {
                let l3 = number(c3, &format!("l{}3", i + 1))?;
                let scale = l1.abs().max(l2.abs()).max(l3.abs()).max(1.0);
                if (l1 + l2 + l3).abs() > CONSTRAINT_TOLERANCE * scale {
                    return Err(table_error(
                        line,
                        format!(
                            "l{n}1 + l{n}2 + l{n}3 = {} but must be 0 (constant curvature); drop l{n}3 or fix it",
                            l1 + l2 + l3,
                            n = i + 1
                        ),
                    ));
                }
            }
            joints.push(SectionJoints {
                l1: l1 * metres,
                l2: l2 * metres,
            });
        }
        let step = match step_col {
            Some(c) => {
                let cell = record.get(c).unwrap_or("");
                cell.parse::<usize>().map_err(|_| {
                    table_error(line, format!("step = `{cell}` is not a whole number"))
                })?
            }
            None => index,
        };
        let phase = match phase_col {
            Some(c) => number(c, "phase")?,
            None => f64::NAN,
        };
        rows.push(JointRow {
            step,
            phase,
            joints,
        });
    }
    if rows.is_empty() {
        return Err(table_error(2, "has no rows of joints".into()));
    }
    // Without a phase column, rows are taken as equally spaced over one period.
    let n = rows.len();
    for (k, row) in rows.iter_mut().enumerate() {
        if row.phase.is_nan() {
            row.phase = k as f64 / n as f64;
        }
    }
    Ok(rows)
}
