//! Reports: files a paper can use and pictures a person can check.
//!
//! Every file is written whole or not at all: it is written under a temporary name in
//! the destination folder and renamed over the final name once complete
//! ([`write_atomic`]).

pub mod calibration;
pub mod model;
pub mod plots;
pub mod table;
pub mod track;

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Creates the output folder (and its parents).
pub fn create_out_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| write_error(dir, e))?;
    if !dir.is_dir() {
        return Err(Error::Write {
            path: dir.to_path_buf(),
            message: "is not a folder".into(),
        });
    }
    Ok(())
}

/// The temporary name `path` is written under before it is renamed.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // Keep the extension last: image encoders choose the format from it.
    path.with_file_name(format!(".tmp-{}-{name}", std::process::id()))
}

/// Writes `path` whole or not at all: `fill` writes into a temporary file in the same
/// folder, which is synced and renamed over `path` only if everything succeeded.
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let tmp = temporary_path(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut writer = std::io::BufWriter::new(file);
        fill(&mut writer)?;
        let file = writer.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        write_error(path, e)
    })
}

/// Renames a finished temporary file over its final name.
pub fn commit_temporary(tmp: &Path, path: &Path) -> Result<()> {
    std::fs::rename(tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(tmp);
        write_error(path, e)
    })
}

/// Moves every file of the staging folder `staging` into `dir` (replacing files of
/// the same name) and removes `staging`.
pub fn commit_dir(staging: &Path, dir: &Path) -> Result<()> {
    let entries = std::fs::read_dir(staging).map_err(|e| write_error(staging, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| write_error(staging, e))?;
        let target = dir.join(entry.file_name());
        std::fs::rename(entry.path(), &target).map_err(|e| write_error(&target, e))?;
    }
    std::fs::remove_dir(staging).map_err(|e| write_error(staging, e))
}

/// An output error for `path`.
pub fn write_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_leaves_old_file_on_failure() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| write_error(Path::new("tmp"), e))?;
        let path = dir.path().join("a.csv");
        write_atomic(&path, |w| w.write_all(b"old"))?;
        let failed = write_atomic(&path, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read(&path).ok(), Some(b"old".to_vec()));
        let leftovers = std::fs::read_dir(dir.path())
            .map(|d| d.count())
            .unwrap_or(0);
        assert_eq!(leftovers, 1, "the temporary file is removed");
        Ok(())
    }
}
