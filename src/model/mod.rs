//! The paper's kinematic gait model: forward kinematics, gait targets, IK by
//! optimisation and predicted ground contacts.
//!
//! Entry point: [`run`], from a [`ModelInput`] (a gait to fit, or given joints) to a
//! [`ModelResult`] with one [`ModelStep`] per instant of the period.

pub mod gaits;
pub mod ik;
pub mod kinematics;
pub mod predict;

use nalgebra::{IsometryMatrix3, Point3};

use crate::error::{Error, Result};
use gaits::{fit_points, Gait};
use ik::IkOptions;
use kinematics::{RobotGeometry, RobotPose, SectionJoints};
use predict::{ContactPrediction, RestRule};

/// What the model runs on.
#[derive(Debug, Clone)]
pub enum ModelInput {
    /// Fit a gait over one period with IK.
    Gait(Gait),
    /// Forward kinematics only, for given joints: `(step, phase, joints)` per row.
    Joints(Vec<JointRow>),
}

/// One row of given joints (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct JointRow {
    /// The row's step number.
    pub step: usize,
    /// Its phase t/T.
    pub phase: f64,
    /// One entry per section.
    pub joints: Vec<SectionJoints>,
}

/// Settings of a model run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelOptions {
    /// Instants per period (gait input).
    pub steps: usize,
    /// How the resting pose is chosen for the contact count.
    pub rest: RestRule,
    /// Contact tolerance (m).
    pub tolerance_m: f64,
    /// IK solver settings.
    pub ik: IkOptions,
}

impl Default for ModelOptions {
    fn default() -> Self {
        ModelOptions {
            steps: 20,
            rest: RestRule::C,
            tolerance_m: predict::DEFAULT_TOLERANCE_M,
            ik: IkOptions::default(),
        }
    }
}

/// One instant of the model.
#[derive(Debug, Clone)]
pub struct ModelStep {
    /// Step number.
    pub step: usize,
    /// t/T.
    pub phase: f64,
    /// The joints (fitted, or given).
    pub joints: Vec<SectionJoints>,
    /// The fitted body at the fit points, in {O_b} (m).
    pub fit: Vec<Point3<f64>>,
    /// The gait's target points, in {O_b} (m); none for given joints.
    pub targets: Option<Vec<Point3<f64>>>,
    /// The paper's cost F (SI) of the fit; none for given joints.
    pub cost: Option<f64>,
    /// The predicted contacts.
    pub contacts: ContactPrediction,
}

impl ModelStep {
    /// Distances between fitted and target points (m); empty for given joints.
    pub fn point_errors(&self) -> Vec<f64> {
        match &self.targets {
            Some(targets) => self.fit.iter().zip(targets).map(|(p, f)| (p - f).norm()).collect(),
            None => Vec::new(),
        }
    }
}

/// The whole period.
#[derive(Debug, Clone)]
pub struct ModelResult {
    /// The robot's dimensions (m).
    pub geometry: RobotGeometry,
    /// The gait, if one was fitted.
    pub gait: Option<Gait>,
    /// Settings used.
    pub options: ModelOptions,
    /// One per instant.
    pub steps: Vec<ModelStep>,
}

impl ModelResult {
    /// Contact counts per step.
    pub fn contact_counts(&self) -> Vec<usize> {
        self.steps.iter().map(|s| s.contacts.count).collect()
    }

    /// The most frequent contact count (ties to the smaller).
    pub fn predicted_mode(&self) -> Option<usize> {
        predict::mode(&self.contact_counts())
    }
}

/// Runs the model.
pub fn run(geometry: RobotGeometry, input: &ModelInput, options: &ModelOptions) -> Result<ModelResult> {
    if !(options.tolerance_m.is_finite() && options.tolerance_m >= 0.0) {
        return Err(Error::InvalidArgument {
            flag: "--tol-mm".into(),
            message: "must be a finite length, zero or more".into(),
        });
    }
    let xi = fit_points(&geometry);
    let steps = match input {
        ModelInput::Gait(gait) => {
            gait.validate()?;
            if options.steps == 0 {
                return Err(Error::InvalidArgument {
                    flag: "--steps".into(),
                    message: "must be at least 1".into(),
                });
            }
            if options.rest.needs_base_frame() && !matches!(gait, Gait::Sidewinding(_)) {
                return Err(rest_rule_error(options.rest, "helical rolling plans no base frame"));
            }
            fit_gait(&geometry, gait, &xi, options)?
        }
        ModelInput::Joints(rows) => {
            if options.rest.needs_base_frame() {
                return Err(rest_rule_error(options.rest, "given joints have no planned base frame"));
            }
            rows.iter()
                .map(|row| {
                    let pose = RobotPose::in_base_frame(geometry, &row.joints);
                    Ok(ModelStep {
                        step: row.step,
                        phase: row.phase,
                        joints: row.joints.clone(),
                        fit: xi.iter().map(|&x| pose.point_at(x)).collect(),
                        targets: None,
                        cost: None,
                        contacts: predict::predict_contacts(&pose, options.rest, options.tolerance_m)?,
                    })
                })
                .collect::<Result<Vec<_>>>()?
        }
    };
    Ok(ModelResult {
        geometry,
        gait: match input {
            ModelInput::Gait(g) => Some(*g),
            ModelInput::Joints(_) => None,
        },
        options: *options,
        steps,
    })
}

fn rest_rule_error(rule: RestRule, why: &str) -> Error {
    Error::InvalidArgument {
        flag: "--rest".into(),
        message: format!("rule {rule:?} needs the body's planned base frame, and {why}; use C or D"),
    }
}

fn fit_gait(geometry: &RobotGeometry, gait: &Gait, xi: &[f64], options: &ModelOptions) -> Result<Vec<ModelStep>> {
    let n = options.steps;
    let instants: Vec<_> = (0..n)
        .map(|k| gait.instant(geometry, k as f64 / n as f64))
        .collect();
    let targets: Vec<Vec<Point3<f64>>> = instants.iter().map(|i| i.targets.clone()).collect();
    let solutions = ik::solve_period(geometry, xi, &targets, &options.ik);
    instants
        .into_iter()
        .zip(solutions)
        .enumerate()
        .map(|(step, (instant, solution))| {
            let pose = RobotPose::in_base_frame(*geometry, &solution.joints);
            let placed = RobotPose::new(
                *geometry,
                &solution.joints,
                instant.base.unwrap_or_else(IsometryMatrix3::identity),
            );
            Ok(ModelStep {
                step,
                phase: instant.phase,
                fit: xi.iter().map(|&x| pose.point_at(x)).collect(),
                targets: Some(instant.targets),
                cost: Some(solution.cost),
                contacts: predict::predict_contacts(&placed, options.rest, options.tolerance_m)?,
                joints: solution.joints,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaits::{RollingParams, SidewindingParams};
    use std::collections::BTreeMap;

    fn histogram_for(gait: Gait, rest: RestRule) -> Result<BTreeMap<usize, usize>> {
        let options = ModelOptions { rest, ..Default::default() };
        let result = run(RobotGeometry::srs4(), &ModelInput::Gait(gait), &options)?;
        Ok(predict::histogram(&result.contact_counts()))
    }

    fn hist(pairs: &[(usize, usize)]) -> BTreeMap<usize, usize> {
        pairs.iter().copied().collect()
    }

    #[test]
    fn dbg_table() -> Result<()> {
        let half = SidewindingParams { ay: 0.1, az: 0.025, ..Default::default() };
        for (name, gait) in [("paper", Gait::Sidewinding(SidewindingParams::default())), ("half", Gait::Sidewinding(half))] {
            for rule in [RestRule::A, RestRule::B, RestRule::C, RestRule::D] {
                eprintln!("{name} {rule:?} {:?}", histogram_for(gait, rule)?);
            }
        }
        let _ = hist(&[]);
        let planar = RollingParams { phase_shift: 0.0, ..Default::default() };
        for (name, gait) in [("helical", Gait::HelicalRolling(RollingParams::default())), ("planar", Gait::HelicalRolling(planar))] {
            for rule in [RestRule::C, RestRule::D] {
                eprintln!("{name} {rule:?} {:?}", histogram_for(gait, rule)?);
            }
        }
        Ok(())
    }
}
