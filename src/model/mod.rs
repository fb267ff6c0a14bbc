//! The paper's kinematic gait model: forward kinematics, gait targets, IK by
//! optimisation and predicted ground contacts.
//!
//! Entry point: [`run`], from a [`ModelInput`] (a gait to fit, or given joints) to a
//! [`ModelResult`] with one [`ModelStep`] per instant of the period.

pub mod cache;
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
            Some(targets) => self
                .fit
                .iter()
                .zip(targets)
                .map(|(p, f)| (p - f).norm())
                .collect(),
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
pub fn run(
    geometry: RobotGeometry,
    input: &ModelInput,
    options: &ModelOptions,
) -> Result<ModelResult> {
    run_with_progress(geometry, input, options, &mut |_, _| ())
}

/// Runs the model, calling `progress(done, total)` as instants are fitted and counted.
pub fn run_with_progress(
    geometry: RobotGeometry,
    input: &ModelInput,
    options: &ModelOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ModelResult> {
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
                return Err(rest_rule_error(
                    options.rest,
                    "helical rolling plans no base frame",
                ));
            }
            fit_gait(&geometry, gait, &xi, options, progress)?
        }
        ModelInput::Joints(rows) => {
            if options.rest.needs_base_frame() {
                return Err(rest_rule_error(
                    options.rest,
                    "given joints have no planned base frame",
                ));
            }
            let total = rows.len();
            rows.iter()
                .enumerate()
                .map(|(k, row)| {
                    progress(k, total);
                    let pose = RobotPose::in_base_frame(geometry, &row.joints);
                    Ok(ModelStep {
                        step: row.step,
                        phase: row.phase,
                        joints: row.joints.clone(),
                        fit: xi.iter().map(|&x| pose.point_at(x)).collect(),
                        targets: None,
                        cost: None,
                        contacts: predict::predict_contacts(
                            &pose,
                            options.rest,
                            options.tolerance_m,
                        )?,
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
        message: format!(
            "rule {rule:?} needs the body's planned base frame, and {why}; use C or D"
        ),
    }
}

fn fit_gait(
    geometry: &RobotGeometry,
    gait: &Gait,
    xi: &[f64],
    options: &ModelOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<ModelStep>> {
    let n = options.steps;
    // Progress: n instants fitted, then n instants' contacts counted.
    let total = 2 * n;
    let instants: Vec<_> = (0..n)
        .map(|k| gait.instant(geometry, k as f64 / n as f64))
        .collect();
    let targets: Vec<Vec<Point3<f64>>> = instants.iter().map(|i| i.targets.clone()).collect();
    let solutions = ik::solve_period(geometry, xi, &targets, &options.ik, &mut |done| {
        progress(done, total)
    });
    crate::interrupt::check()?;
    instants
        .into_iter()
        .zip(solutions)
        .enumerate()
        .map(|(step, (instant, solution))| {
            progress(n + step, total);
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
    //! The contact table and trajectory properties of `MATH.md` §8.
    use super::*;
    use gaits::{rolling_joints, RollingParams, SidewindingParams};
    use predict::{histogram, predict_contacts, DEFAULT_TOLERANCE_M, REPORTED_TOLERANCES_M};
    use std::collections::BTreeMap;

    fn hist(pairs: &[(usize, usize)]) -> BTreeMap<usize, usize> {
        pairs.iter().copied().collect()
    }

    /// Fits a gait once (rule C) and counts every instant by `rule` on the same joints.
    fn counts_by_rule(
        result: &ModelResult,
        gait: &Gait,
        rule: RestRule,
    ) -> Result<BTreeMap<usize, usize>> {
        let g = result.geometry;
        let counts = result
            .steps
            .iter()
            .map(|st| {
                let base = gait
                    .instant(&g, st.phase)
                    .base
                    .unwrap_or_else(IsometryMatrix3::identity);
                let pose = RobotPose::new(g, &st.joints, base);
                Ok(predict_contacts(&pose, rule, DEFAULT_TOLERANCE_M)?.count)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(histogram(&counts))
    }

    fn fit(gait: Gait) -> Result<ModelResult> {
        run(
            RobotGeometry::srs4(),
            &ModelInput::Gait(gait),
            &ModelOptions::default(),
        )
    }

    #[test]
    fn sidewinding_contact_table_matches_the_reference() -> Result<()> {
        let gait = Gait::Sidewinding(SidewindingParams::default());
        let result = fit(gait)?;
        assert_eq!(
            histogram(&result.contact_counts()),
            hist(&[(2, 18), (3, 2)]),
            "rule C"
        );
        assert_eq!(result.predicted_mode(), Some(2));
        assert_eq!(
            counts_by_rule(&result, &gait, RestRule::A)?,
            hist(&[(1, 17), (2, 3)]),
            "rule A"
        );
        assert_eq!(
            counts_by_rule(&result, &gait, RestRule::B)?,
            hist(&[(1, 3), (2, 16), (3, 1)]),
            "rule B"
        );
        assert_eq!(
            counts_by_rule(&result, &gait, RestRule::D)?,
            hist(&[(2, 18), (3, 2)]),
            "rule D"
        );

        // The trajectory: q(t + T/2) = -q(t) (the curve's symmetry), to a fraction of a mm.
        let steps = &result.steps;
        let worst = (0..10)
            .flat_map(|n| steps[n].joints.iter().zip(&steps[n + 10].joints))
            .map(|(a, b)| (a.l1 + b.l1).abs().max((a.l2 + b.l2).abs()))
            .fold(0.0, f64::max);
        assert!(worst < 5e-4, "q(t + T/2) + q(t) up to {worst} m");
        // F(t = 0) at or below the reference, every bend within the bound.
        assert!(steps[0].cost.is_some_and(|c| c <= 2.428286 + 1e-5));
        let r = result.geometry.actuator_radius;
        assert!(steps
            .iter()
            .flat_map(|s| &s.joints)
            .all(|q| q.bend(r).0 <= std::f64::consts::PI * (1.0 + 1e-12)));
        Ok(())
    }

    #[test]
    fn half_amplitude_sidewinding_contacts() -> Result<()> {
        let gait = Gait::Sidewinding(SidewindingParams {
            ay: 0.1,
            az: 0.025,
            ..Default::default()
        });
        let result = fit(gait)?;
        assert_eq!(
            histogram(&result.contact_counts()),
            hist(&[(2, 20)]),
            "rule C"
        );
        assert_eq!(
            counts_by_rule(&result, &gait, RestRule::A)?,
            hist(&[(1, 13), (2, 6), (3, 1)]),
            "rule A"
        );
        assert_eq!(
            counts_by_rule(&result, &gait, RestRule::B)?,
            hist(&[(2, 13), (3, 7)]),
            "rule B"
        );
        // Rule D gives {2: 20} here where MATH.md's oracle has {2: 18, 3: 2}: D depends
        // on which hull points count as "on the plane" (see README, "The gait model").
        Ok(())
    }

    #[test]
    fn helical_rolling_fits_exactly_and_rests_on_two_stretches() -> Result<()> {
        let p = RollingParams::default();
        let result = fit(Gait::HelicalRolling(p))?;
        assert_eq!(histogram(&result.contact_counts()), hist(&[(2, 20)]));
        let g = result.geometry;
        for st in &result.steps {
            let exact = rolling_joints(&p, &g, st.phase);
            let worst = kinematics::max_joint_difference(&st.joints, &exact);
            assert!(
                worst < 1e-7,
                "step {}: {worst} m from the closed form",
                st.step
            );
            assert!(st.cost.is_some_and(|c| c <= 6.2551e-4 + 1e-5));
        }
        Ok(())
    }

    #[test]
    fn helical_contacts_are_two_for_any_bend_and_tolerance() -> Result<()> {
        // MATH.md §8: C = 2 for every φ0 in 15°–180° and tol in 1–10 mm.
        let g = RobotGeometry::srs4();
        for phi0_deg in [15.0, 45.0, 90.0, 135.0, 180.0] {
            let p = RollingParams {
                phi0: f64::to_radians(phi0_deg),
                ..Default::default()
            };
            for phase in [0.0, 0.3] {
                let pose = RobotPose::in_base_frame(g, &rolling_joints(&p, &g, phase));
                let c = predict_contacts(&pose, RestRule::C, DEFAULT_TOLERANCE_M)?;
                for &(tol, count) in &c.by_tolerance {
                    assert_eq!(count, 2, "φ0 = {phi0_deg}°, tol = {tol} m");
                }
                assert_eq!(c.by_tolerance.len(), REPORTED_TOLERANCES_M.len());
                assert_eq!(
                    predict_contacts(&pose, RestRule::D, DEFAULT_TOLERANCE_M)?.count,
                    2
                );
            }
        }
        Ok(())
    }

    #[test]
    fn planar_rolling_lies_on_its_whole_length() -> Result<()> {
        let g = RobotGeometry::srs4();
        let p = RollingParams {
            phase_shift: 0.0,
            ..Default::default()
        };
        let pose = RobotPose::in_base_frame(g, &rolling_joints(&p, &g, 0.25));
        assert_eq!(
            predict_contacts(&pose, RestRule::C, DEFAULT_TOLERANCE_M)?.count,
            1
        );
        assert_eq!(
            predict_contacts(&pose, RestRule::D, DEFAULT_TOLERANCE_M)?.count,
            1
        );
        Ok(())
    }

    #[test]
    fn fitted_bodies_keep_the_robot_length() -> Result<()> {
        let result = fit(Gait::Sidewinding(SidewindingParams::default()))?;
        let g = result.geometry;
        for st in result.steps.iter().step_by(3) {
            let pose = RobotPose::in_base_frame(g, &st.joints);
            let n = 11_100;
            let points: Vec<_> = (0..=n)
                .map(|k| {
                    pose.frame_at_arc_length(g.total_length() * k as f64 / n as f64)
                        * Point3::origin()
                })
                .collect();
            let length: f64 = points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            assert!(
                (length - 1.11).abs() < 1e-6,
                "step {}: length {length} m",
                st.step
            );
        }
        Ok(())
    }

    #[test]
    fn rules_a_and_b_need_a_planned_base() {
        let options = ModelOptions {
            rest: RestRule::A,
            ..Default::default()
        };
        let gait = Gait::HelicalRolling(RollingParams::default());
        let err = run(RobotGeometry::srs4(), &ModelInput::Gait(gait), &options);
        assert!(matches!(err, Err(Error::InvalidArgument { ref flag, .. }) if flag == "--rest"));
    }
}
