//! Golden files: the main job on the bundled samples against `tests/golden/`.
//!
//! After a deliberate change to the tracking, regenerate them with
//! `REGENERATE_GOLDEN=1 cargo test --release --test golden` and commit the diff
//! (review it: it is the change's effect on every number a user sees).
//!
//! Tolerances: velocities and their spreads 0.02 floor units/s; every frame's
//! centroid 0.05 floor units (0.5 mm for the samples' cm) and smoothed velocity 0.05
//! floor units/s; detected fraction 0.01;
//! per-frame contact counts equal in at least 97 % of frames. They absorb floating
//! point differences between machines, not changes of method.
#![allow(clippy::print_stderr)]

mod common;

use common::{repo_path, run_sample, TestResult};
use serde_json::{json, Value};

const SAMPLES: [(&str, f64); 2] = [("sidewinding", 1.0), ("helical-rolling", 0.5)];

fn measure(name: &str, freq: f64) -> Result<Value, Box<dyn std::error::Error>> {
    let t = run_sample(name, freq, |_| {})?;
    let v = t.velocity.ok_or("no cycle velocity")?;
    let centroids: Vec<Value> = t
        .frames
        .iter()
        .map(|f| f.centroid.map_or(Value::Null, |c| json!([c.x, c.y])))
        .collect();
    let contacts: Vec<Value> = t.frames.iter().map(|f| json!(f.contacts)).collect();
    let velocities: Vec<Value> = t.velocities.iter().map(|v| json!(v)).collect();
    Ok(json!({
        "vx": v.vx, "vy": v.vy, "vx_std": v.vx_std, "vy_std": v.vy_std, "cycles": v.cycles,
        "detected_fraction": t.detected_fraction(),
        "centroids": centroids,
        "velocities": velocities,
        "contacts": contacts,
    }))
}

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or(f64::NAN)
}

#[test]
fn samples_match_the_golden_files() -> TestResult {
    let regenerate = std::env::var_os("REGENERATE_GOLDEN").is_some();
    for (name, freq) in SAMPLES {
        let now = measure(name, freq)?;
        let path = repo_path(&format!("tests/golden/{name}.json"));
        if regenerate {
            std::fs::write(&path, serde_json::to_string(&now)? + "\n")?;
            eprintln!("regenerated {}", path.display());
            continue;
        }
        let golden: Value =
            serde_json::from_str(&std::fs::read_to_string(&path).map_err(|e| {
                format!(
                    "{}: {e} (REGENERATE_GOLDEN=1 cargo test --release --test golden writes it)",
                    path.display()
                )
            })?)?;
        for key in ["vx", "vy", "vx_std", "vy_std"] {
            let (a, b) = (num(&now, key), num(&golden, key));
            assert!((a - b).abs() <= 0.02, "{name} {key}: {a} vs golden {b}");
        }
        assert_eq!(now["cycles"], golden["cycles"], "{name} cycles");
        let (a, b) = (
            num(&now, "detected_fraction"),
            num(&golden, "detected_fraction"),
        );
        assert!(
            (a - b).abs() <= 0.01,
            "{name} detected fraction {a} vs golden {b}"
        );
        let (c, g) = (
            now["centroids"].as_array().ok_or("centroids")?,
            golden["centroids"].as_array().ok_or("golden centroids")?,
        );
        assert_eq!(c.len(), g.len(), "{name}: frames");
        for (k, (p, q)) in c.iter().zip(g).enumerate() {
            match (p.as_array(), q.as_array()) {
                (Some(p), Some(q)) => {
                    let d = (p[0].as_f64().unwrap_or(f64::NAN) - q[0].as_f64().unwrap_or(f64::NAN))
                        .hypot(
                            p[1].as_f64().unwrap_or(f64::NAN) - q[1].as_f64().unwrap_or(f64::NAN),
                        );
                    assert!(d <= 0.05, "{name} frame {k}: centroid {d} from golden");
                }
                (None, None) => {}
                _ => panic!(
                    "{name} frame {k}: tracked now {} vs golden {}",
                    p.is_array(),
                    q.is_array()
                ),
            }
        }
        let (c, g) = (
            now["velocities"].as_array().ok_or("velocities")?,
            golden["velocities"].as_array().ok_or("golden velocities")?,
        );
        assert_eq!(c.len(), g.len(), "{name}: frames");
        for (k, (p, q)) in c.iter().zip(g).enumerate() {
            let at = |v: &Value, i: usize| v[i].as_f64().unwrap_or(f64::NAN);
            let d = if p.is_null() && q.is_null() {
                0.0
            } else {
                (at(p, 0) - at(q, 0)).hypot(at(p, 1) - at(q, 1))
            };
            assert!(
                d <= 0.05,
                "{name} frame {k}: smoothed velocity {d} from golden"
            );
        }
        let (c, g) = (
            now["contacts"].as_array().ok_or("contacts")?,
            golden["contacts"].as_array().ok_or("golden contacts")?,
        );
        let equal = c.iter().zip(g).filter(|(a, b)| a == b).count();
        assert!(
            equal as f64 >= 0.97 * g.len() as f64,
            "{name}: contact counts equal in {equal} of {} frames",
            g.len()
        );
    }
    Ok(())
}
