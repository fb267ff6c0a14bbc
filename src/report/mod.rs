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

/// A report folder replaced whole or not at all.
///
/// Everything is written into a hidden staging folder beside the report folder
/// (`.NAME.tmp-PID`), and [`ReportDir::commit`] swaps it in with one atomic rename
/// (Linux `renameat2(RENAME_EXCHANGE)` when the folder exists; two renames, with a
/// moment of no folder at all, where the file system lacks it). A run that fails, is
/// interrupted or killed before that rename leaves the old report untouched (or none);
/// its staging folder is removed on drop or by the next run into the same folder.
/// Files in the old folder that this command does not write (a calibration's pictures
/// beside a tracking report, say) are carried into the new one as hard links.
#[derive(Debug)]
pub struct ReportDir {
    dir: PathBuf,
    staging: PathBuf,
    own: Vec<String>,
    committed: bool,
}

impl ReportDir {
    /// Starts a report for `dir`, whose files named `own` this command writes.
    /// Checks that `dir` can be replaced (not a file, no sub-folders, writable) before
    /// any work is done.
    pub fn begin(dir: &Path, own: &[&str]) -> Result<ReportDir> {
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .filter(|n| n != "." && n != "..")
            .ok_or_else(|| Error::InvalidArgument {
                flag: "--out".into(),
                message: format!("{} does not name a folder; give one", dir.display()),
            })?;
        let parent = match dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if dir.exists() {
            if !dir.is_dir() {
                return Err(Error::Write {
                    path: dir.to_path_buf(),
                    message: "is not a folder".into(),
                });
            }
            let entries = std::fs::read_dir(dir).map_err(|e| write_error(dir, e))?;
            for entry in entries.flatten() {
                let is_dir = entry.file_type().map(|t| t.is_dir()).unwrap_or(false);
                if is_dir {
                    return Err(Error::InvalidArgument {
                        flag: "--out".into(),
                        message: format!(
                            "{} holds folders ({:?}); a report folder is replaced whole, so give it a folder of its own",
                            dir.display(),
                            entry.file_name()
                        ),
                    });
                }
            }
            // The old folder's entries move with the swap: it must be writable.
            let probe = dir.join(format!(".srs-track-probe-{}", std::process::id()));
            std::fs::write(&probe, b"").map_err(|e| write_error(dir, e))?;
            let _ = std::fs::remove_file(&probe);
        } else {
            std::fs::create_dir_all(&parent).map_err(|e| write_error(&parent, e))?;
        }
        remove_stale_staging(&parent, &name);
        let staging = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        if staging.exists() {
            let _ = std::fs::remove_dir_all(&staging);
        }
        std::fs::create_dir(&staging).map_err(|e| write_error(&staging, e))?;
        Ok(ReportDir {
            dir: dir.to_path_buf(),
            staging,
            own: own.iter().map(|s| s.to_string()).collect(),
            committed: false,
        })
    }

    /// The staging folder: write the report's files here.
    pub fn staging(&self) -> &Path {
        &self.staging
    }

    /// The report folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Puts the staged report in place of the old one, in one rename.
    pub fn commit(mut self) -> Result<()> {
        crate::interrupt::check()?;
        let staged = std::fs::read_dir(&self.staging).map_err(|e| write_error(&self.staging, e))?;
        for entry in staged.flatten() {
            // Whole on disk before it becomes visible.
            if let Ok(f) = std::fs::File::open(entry.path()) {
                f.sync_all().map_err(|e| write_error(&entry.path(), e))?;
            }
        }
        if self.dir.exists() {
            let old = std::fs::read_dir(&self.dir).map_err(|e| write_error(&self.dir, e))?;
            for entry in old.flatten() {
                let file_name = entry.file_name();
                let name = file_name.to_string_lossy();
                let ours = self.own.iter().any(|o| *o == name)
                    || name.starts_with(".tmp-")
                    || name.starts_with(".srs-track-probe-");
                let target = self.staging.join(&file_name);
                if ours || target.exists() {
                    continue;
                }
                std::fs::hard_link(entry.path(), &target)
                    .map_err(|e| write_error(&entry.path(), e))?;
            }
            crate::interrupt::check()?;
            swap_dirs(&self.staging, &self.dir)?;
            // `staging` now holds the old report.
            let _ = std::fs::remove_dir_all(&self.staging);
        } else {
            crate::interrupt::check()?;
            std::fs::rename(&self.staging, &self.dir).map_err(|e| write_error(&self.dir, e))?;
        }
        self.committed = true;
        if let Some(parent) = self.dir.parent() {
            let parent = if parent.as_os_str().is_empty() {
                Path::new(".")
            } else {
                parent
            };
            if let Ok(d) = std::fs::File::open(parent) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }
}

impl Drop for ReportDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// Exchanges two folders' names in one step where the system can.
fn swap_dirs(a: &Path, b: &Path) -> Result<()> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        use nix::fcntl::{renameat2, RenameFlags, AT_FDCWD};
        if renameat2(AT_FDCWD, a, AT_FDCWD, b, RenameFlags::RENAME_EXCHANGE).is_ok() {
            return Ok(());
        }
    }
    // Two renames: between them there is no report at `b`, never a torn one.
    let mut aside = a.as_os_str().to_owned();
    aside.push(".old");
    let aside = PathBuf::from(aside);
    std::fs::rename(b, &aside).map_err(|e| write_error(b, e))?;
    if let Err(e) = std::fs::rename(a, b) {
        let _ = std::fs::rename(&aside, b);
        return Err(write_error(b, e));
    }
    std::fs::rename(&aside, a).map_err(|e| write_error(a, e))
}

/// Removes staging folders `.NAME.tmp-PID[.old]` in `parent` left by runs that were
/// killed (their process is gone).
fn remove_stale_staging(parent: &Path, name: &str) {
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = file_name.strip_prefix(&prefix) else {
            continue;
        };
        let pid = rest.trim_end_matches(".old");
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        // Only where /proc tells which processes live (Linux).
        let gone = pid != std::process::id()
            && Path::new("/proc/self").exists()
            && !Path::new(&format!("/proc/{pid}")).exists();
        if gone {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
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
