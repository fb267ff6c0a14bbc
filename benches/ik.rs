#![allow(missing_docs)] // criterion_group! generates undocumented items
//! Benchmarks of the gait model: one IK period (20 instants, multi-start) of each
//! gait, and the contact prediction of one body shape (hull of 40 000 skin points).
//!
//! Run with `cargo bench --bench ik`.

use criterion::{criterion_group, criterion_main, Criterion};
use srs_track::model::gaits::{fit_points, Gait, RollingParams, SidewindingParams};
use srs_track::model::ik::{solve_period, IkOptions};
use srs_track::model::kinematics::{RobotGeometry, RobotPose};
use srs_track::model::predict::{predict_contacts, RestRule, DEFAULT_TOLERANCE_M};

fn targets(gait: Gait, geometry: &RobotGeometry) -> Vec<Vec<nalgebra::Point3<f64>>> {
    (0..20)
        .map(|k| gait.instant(geometry, k as f64 / 20.0).targets)
        .collect()
}

fn ik_period(c: &mut Criterion) {
    let g = RobotGeometry::srs4();
    let xi = fit_points(&g);
    let mut group = c.benchmark_group("ik_period");
    group.sample_size(10);
    for gait in [
        Gait::Sidewinding(SidewindingParams::default()),
        Gait::HelicalRolling(RollingParams::default()),
    ] {
        let t = targets(gait, &g);
        group.bench_function(gait.name(), |b| {
            b.iter(|| solve_period(&g, &xi, &t, &IkOptions::default(), &mut |_| ()))
        });
    }
    group.finish();
}

fn contacts(c: &mut Criterion) {
    let g = RobotGeometry::srs4();
    let xi = fit_points(&g);
    let gait = Gait::Sidewinding(SidewindingParams::default());
    let t = targets(gait, &g);
    let solution = solve_period(&g, &xi, &t[..1], &IkOptions::default(), &mut |_| ()).remove(0);
    let pose = RobotPose::in_base_frame(g, &solution.joints);
    c.bench_function("contacts_rule_c", |b| {
        b.iter(|| predict_contacts(&pose, RestRule::C, DEFAULT_TOLERANCE_M))
    });
}

criterion_group!(benches, ik_period, contacts);
criterion_main!(benches);
