//! A folder of the gait model's predicted contacts, so that the trials of a sweep
//! that share a robot and a gait run its inverse kinematics once (`batch` gives its
//! trials `--model-cache DIR/.model-cache`).
//!
//! An entry is `contacts-HASH.csv`: a first line `# KEY` naming everything the
//! prediction depends on (this version of srs-track and a fingerprint of its model's
//! source, `build.rs`: a build of the same version from other code is another key;
//! the robot's dimensions, the gait's parameters, the model's settings, all printed
//! exactly), then
//! `step,contacts`, one row per step at phase step/N. An entry is used only when its
//! key line equals the run's, so a hash collision or an entry of another version is a
//! miss, never a wrong answer. Entries are written whole (temporary file, rename).

use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::model::gaits::Gait;
use crate::model::kinematics::RobotGeometry;
use crate::model::{self, ModelInput, ModelOptions};
use crate::report::{create_out_dir, write_atomic};

/// The key of a prediction: every input, printed exactly (`{:?}` of an `f64` reads
/// back to the same number).
pub fn key(geometry: &RobotGeometry, gait: &Gait, options: &ModelOptions) -> String {
    format!(
        "srs-track {} model {} | {geometry:?} | {gait:?} | {options:?}",
        env!("CARGO_PKG_VERSION"),
        env!("SRS_MODEL_SOURCE")
    )
    .replace(['\n', '\r'], " ")
}

/// FNV-1a, 64 bits: a file name that does not depend on the Rust release.
fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn entry_path(dir: &Path, key: &str) -> PathBuf {
    dir.join(format!("contacts-{:016x}.csv", fnv1a(key)))
}

/// The counts stored under `key` in `dir`, if any (a damaged entry is a miss).
pub fn load(dir: &Path, key: &str) -> Option<Vec<usize>> {
    let text = std::fs::read_to_string(entry_path(dir, key)).ok()?;
    let mut lines = text.lines();
    if lines.next()? != format!("# {key}") || lines.next()? != "step,contacts" {
        return None;
    }
    let mut counts = Vec::new();
    for (k, line) in lines.enumerate() {
        let (step, count) = line.split_once(',')?;
        if step.parse::<usize>().ok()? != k {
            return None;
        }
        counts.push(count.parse().ok()?);
    }
    (!counts.is_empty()).then_some(counts)
}

/// Stores `counts` under `key` in `dir`.
pub fn store(dir: &Path, key: &str, counts: &[usize]) -> Result<()> {
    create_out_dir(dir)?;
    write_atomic(&entry_path(dir, key), |w| {
        writeln!(w, "# {key}")?;
        writeln!(w, "step,contacts")?;
        for (k, c) in counts.iter().enumerate() {
            writeln!(w, "{k},{c}")?;
        }
        Ok(())
    })
}

/// The predicted contact counts of `gait` on `geometry` with the default settings:
/// from `cache` when it holds them, else from the model (stored in `cache`).
pub fn predicted_contacts(
    geometry: RobotGeometry,
    gait: Gait,
    cache: Option<&Path>,
) -> Result<Vec<usize>> {
    let options = ModelOptions::default();
    let key = key(&geometry, &gait, &options);
    if let Some(counts) = cache.and_then(|dir| load(dir, &key)) {
        return Ok(counts);
    }
    let counts = model::run(geometry, &ModelInput::Gait(gait), &options)?.contact_counts();
    if let Some(dir) = cache {
        store(dir, &key, &counts)?;
    }
    Ok(counts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::gaits::RollingParams;

    #[test]
    fn an_entry_reads_back_only_under_its_own_key() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| crate::report::write_error(Path::new("t"), e))?;
        let g = crate::config::RobotSpec::builtin()?.geometry();
        let gait = Gait::HelicalRolling(RollingParams::default());
        let k = key(&g, &gait, &ModelOptions::default());
        // The key names this build's model source, not only the version.
        let fingerprint = env!("SRS_MODEL_SOURCE");
        assert_eq!(fingerprint.len(), 16);
        assert!(k.contains(&format!("model {fingerprint}")), "{k}");
        assert_eq!(load(dir.path(), &k), None);
        store(dir.path(), &k, &[2, 2, 1, 3])?;
        assert_eq!(load(dir.path(), &k), Some(vec![2, 2, 1, 3]));
        // Another robot: another key, a miss (even if its hash named the same file).
        let mut other = g;
        other.radius *= 1.0 + 1e-12;
        let k2 = key(&other, &gait, &ModelOptions::default());
        assert_ne!(k, k2);
        assert_eq!(load(dir.path(), &k2), None);
        std::fs::write(
            entry_path(dir.path(), &k2),
            format!("# {k}\nstep,contacts\n0,2\n"),
        )
        .map_err(|e| crate::report::write_error(Path::new("t"), e))?;
        assert_eq!(load(dir.path(), &k2), None);
        // A damaged entry is a miss.
        std::fs::write(
            entry_path(dir.path(), &k),
            format!("# {k}\nstep,contacts\n0,x\n"),
        )
        .map_err(|e| crate::report::write_error(Path::new("t"), e))?;
        assert_eq!(load(dir.path(), &k), None);
        Ok(())
    }
}
