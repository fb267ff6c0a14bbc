//! Property-based tests of the pure parts: homography round trips, contact counting,
//! cycle averaging, gap bridging, and config and manifest parsing on random input
//! (an error, never a panic).

use std::path::Path;

use nalgebra::{Matrix3, Point2};
use proptest::prelude::*;

use srs_track::calibration::homography;
use srs_track::config::{FloorLayout, RobotSpec};
use srs_track::model::predict::{contacts_within, count_runs};
use srs_track::track::motion::{covered_frames, cycle_velocity, cycle_velocity_covered};

const FLOOR: &str = include_str!("../samples/helical-rolling/floor.toml");
const ROBOT: &str = include_str!("../samples/helical-rolling/robot.toml");

/// A camera-like homography: image = H · floor, a tilted view of a 3 m × 2 m floor.
fn camera_homography() -> impl Strategy<Value = Matrix3<f64>> {
    (
        200.0..2000.0f64,
        -0.8..0.8f64,
        -0.8..0.8f64,
        -3.2..3.2f64,
        2.0..6.0f64,
    )
        .prop_map(|(f, tilt_x, tilt_y, yaw, height)| {
            let r = nalgebra::Rotation3::from_euler_angles(tilt_x, tilt_y, yaw);
            let k = Matrix3::new(f, 0.0, 640.0, 0.0, f, 360.0, 0.0, 0.0, 1.0);
            // Camera at `height` above the origin looking down (−Z), tilted.
            let down = nalgebra::Rotation3::from_axis_angle(
                &nalgebra::Vector3::x_axis(),
                std::f64::consts::PI,
            );
            let rot = (r * down).inverse();
            let t = -(rot * nalgebra::Vector3::new(0.0, 0.0, height));
            let m = rot.matrix();
            let rt = Matrix3::from_columns(&[m.column(0).into(), m.column(1).into(), t]);
            k * rt
        })
}

fn floor_points() -> impl Strategy<Value = Vec<Point2<f64>>> {
    prop::collection::vec((-1.5..1.5f64, -1.0..1.0f64), 4..40)
        .prop_map(|v| v.into_iter().map(|(x, y)| Point2::new(x, y)).collect())
}

/// Points spread enough for a homography: no three of the first four near a line.
fn spread(points: &[Point2<f64>]) -> bool {
    let area =
        |a: &Point2<f64>, b: &Point2<f64>, c: &Point2<f64>| ((b - a).perp(&(c - a)) / 2.0).abs();
    points.len() >= 4
        && (0..4).all(|i| {
            let tri: Vec<&Point2<f64>> = (0..4).filter(|&j| j != i).map(|j| &points[j]).collect();
            area(tri[0], tri[1], tri[2]) > 0.05
        })
}

/// A floor point's depth in front of the camera `h` = K·[r1 r2 t] (K's last row is
/// 0 0 1, so the homogeneous scale is the depth, in metres).
fn depth(h: &Matrix3<f64>, p: &Point2<f64>) -> f64 {
    (h * nalgebra::Vector3::new(p.x, p.y, 1.0)).z
}

proptest! {
    #[test]
    fn a_homography_maps_there_and_back(h in camera_homography(), pts in floor_points()) {
        let inv = h.try_inverse().expect("a camera homography is invertible");
        for p in &pts {
            let image = homography::apply(&h, p);
            prop_assume!(image.x.is_finite() && image.y.is_finite());
            let back = homography::apply(&inv, &image);
            prop_assert!((back - p).norm() < 1e-9 * (1.0 + p.coords.norm()), "{p} → {image} → {back}");
        }
    }

    #[test]
    fn the_dlt_recovers_the_homography_of_exact_points(h in camera_homography(), pts in floor_points()) {
        prop_assume!(spread(&pts));
        // Only points a camera sees: in front of it, at least half a metre away. A point
        // near its horizon (depth → 0) maps to millions of pixels, which no image holds.
        prop_assume!(pts.iter().all(|p| depth(&h, p) > 0.5));
        let image: Vec<Point2<f64>> = pts.iter().map(|p| homography::apply(&h, p)).collect();
        let fitted = homography::dlt(&pts, &image).expect("fits");
        for (p, q) in pts.iter().zip(&image) {
            let r = homography::apply(&fitted, p);
            prop_assert!((r - q).norm() < 1e-6 * (1.0 + q.coords.norm()), "{p}: {r} vs {q}");
        }
        let residuals = homography::residuals(&fitted, &pts, &image);
        prop_assert!(residuals.iter().all(|r| *r < 1e-6));
    }

    #[test]
    fn contact_runs_are_the_rising_edges(flags in prop::collection::vec(any::<bool>(), 0..200)) {
        let rising = flags
            .iter()
            .enumerate()
            .filter(|&(i, &f)| f && (i == 0 || !flags[i - 1]))
            .count();
        prop_assert_eq!(count_runs(flags.iter().copied()), rising);
        // Never more runs than half the flags, rounded up.
        prop_assert!(count_runs(flags.iter().copied()) <= flags.len().div_ceil(2));
        // Two copies kept apart by a `false` have twice the runs.
        let mut joined = flags.clone();
        joined.push(false);
        joined.extend(&flags);
        let apart = count_runs(joined.iter().copied());
        prop_assert_eq!(apart, 2 * rising);
    }

    #[test]
    fn contacts_within_counts_the_stretches_near_the_lowest(
        heights in prop::collection::vec(0.0..0.2f64, 1..120),
        tol in 0.0..0.05f64,
    ) {
        let n = contacts_within(&heights, tol);
        // The lowest point always touches.
        prop_assert!(n >= 1);
        // Raising every point by the same amount changes nothing.
        let raised: Vec<f64> = heights.iter().map(|h| h + 0.37).collect();
        prop_assert_eq!(contacts_within(&raised, tol), n);
        // An infinite tolerance makes the whole body one stretch.
        prop_assert_eq!(contacts_within(&heights, f64::INFINITY), 1);
    }

    #[test]
    fn cycle_velocity_of_steady_motion_plus_a_periodic_wiggle_is_exact(
        vx in -0.5..0.5f64, vy in -0.5..0.5f64,
        per in 12usize..150, amp in 0.0..0.2f64,
        fps in prop::sample::select(vec![24.0, 25.0, 30.0, 60.0]),
        cycles in 1usize..6, extra in 0usize..20,
    ) {
        // A whole number of frames per cycle, so each cycle's ends fall on frames.
        let freq = fps / per as f64;
        let n = per * cycles + 1 + extra;
        let centroids: Vec<Point2<f64>> = (0..n)
            .map(|i| {
                let t = i as f64 / fps;
                let w = amp * (2.0 * std::f64::consts::PI * freq * t).sin();
                Point2::new(vx * t + w, vy * t - 0.5 * w)
            })
            .collect();
        let (v, std, used) = cycle_velocity(&centroids, fps, freq).expect("whole cycles");
        prop_assert!(used >= cycles);
        prop_assert!((v.x - vx).abs() < 1e-9 && (v.y - vy).abs() < 1e-9, "{v} vs ({vx}, {vy})");
        prop_assert!(std.x < 1e-9 && std.y < 1e-9);
    }

    #[test]
    fn cycles_through_a_lost_stretch_are_left_out(
        cycles in 2usize..6, lost_cycle in 0usize..6, gap in 1usize..60,
    ) {
        let fps = 30.0;
        let freq = 1.0;
        let n = 30 * cycles + 1;
        let centroids: Vec<Point2<f64>> = (0..n).map(|i| Point2::new(i as f64 / fps, 0.0)).collect();
        let lost_cycle = lost_cycle % cycles;
        let start = 30 * lost_cycle + 5;
        let mut tracked = vec![true; n];
        for t in tracked.iter_mut().skip(start).take(gap) {
            *t = false;
        }
        let covered = covered_frames(&tracked, 15);
        let (v, _, used, whole) = cycle_velocity_covered(&centroids, &covered, fps, freq)
            .unwrap_or((nalgebra::Vector2::zeros(), nalgebra::Vector2::zeros(), 0, cycles));
        prop_assert_eq!(whole, cycles);
        if gap <= 15 && start + gap < n {
            // Bridged: every cycle counts.
            prop_assert_eq!(used, cycles);
        } else {
            prop_assert!(used < cycles);
        }
        if used > 0 {
            prop_assert!((v.x - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn covered_frames_bridge_only_short_interior_gaps(
        tracked in prop::collection::vec(any::<bool>(), 0..100), max_gap in 0usize..20,
    ) {
        let covered = covered_frames(&tracked, max_gap);
        prop_assert_eq!(covered.len(), tracked.len());
        for (i, (&t, &c)) in tracked.iter().zip(&covered).enumerate() {
            prop_assert!(!t || c, "frame {i} tracked but not covered");
        }
        // Untracked frames before the first tracked one are never covered.
        let first = tracked.iter().position(|&t| t).unwrap_or(tracked.len());
        prop_assert!(covered[..first].iter().all(|&c| !c));
    }

    #[test]
    fn random_text_is_never_a_panic(text in "\\PC{0,400}") {
        let _ = FloorLayout::from_toml(&text, Path::new("random.toml"));
        let _ = RobotSpec::from_toml(&text, Path::new("random.toml"));
    }

    #[test]
    fn damaged_config_files_are_errors_with_a_sensible_line(
        floor in any::<bool>(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<char>()), 1..6),
    ) {
        let original = if floor { FLOOR } else { ROBOT };
        let mut chars: Vec<char> = original.chars().collect();
        for (at, c) in &edits {
            let i = at.index(chars.len());
            chars[i] = *c;
        }
        let text: String = chars.into_iter().collect();
        let lines = text.lines().count().max(1);
        let result = if floor {
            FloorLayout::from_toml(&text, Path::new("floor.toml")).map(|_| ())
        } else {
            RobotSpec::from_toml(&text, Path::new("robot.toml")).map(|_| ())
        };
        if let Err(srs_track::Error::Config { line: Some(line), .. }) = &result {
            prop_assert!(*line >= 1 && *line <= lines + 1, "line {line} of {lines}");
        }
    }

    #[test]
    fn random_manifests_are_never_a_panic(
        rows in prop::collection::vec(prop::collection::vec("[a-z0-9.,\"/ -]{0,12}", 0..9), 0..6),
        header in prop::sample::subsequence(
            vec!["video", "calib", "robot", "gait", "freq_hz", "pressure_bar", "label"], 0..7),
    ) {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("trials.csv");
        let mut text = header.join(",");
        text.push('\n');
        for row in &rows {
            text.push_str(&row.join(","));
            text.push('\n');
        }
        std::fs::write(&path, text).expect("written");
        let _ = srs_track::batch::read_manifest(&path);
    }
}
