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
    /// any work is done. A `dir` that is a symbolic link is resolved: the report
    /// replaces the folder it points to.
    pub fn begin(dir: &Path, own: &[&str]) -> Result<ReportDir> {
        let linked = std::fs::symlink_metadata(dir).is_ok_and(|m| m.file_type().is_symlink());
        let dir = if linked {
            dir.canonicalize().map_err(|e| write_error(dir, e))?
        } else {
            dir.to_path_buf()
        };
        let dir = dir.as_path();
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
        if !dir.exists() {
            // A run killed between the two renames of the fallback swap left the old
            // report aside: put it back.
            restore_aside(&parent, &name, dir);
        }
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
                if !is_dir {
                    continue;
                }
                // Staging folders of earlier versions (`.tmp-PID-report`) of killed runs.
                let file_name = entry.file_name().to_string_lossy().into_owned();
                if let Some(pid) = file_name
                    .strip_prefix(".tmp-")
                    .and_then(|r| r.strip_suffix("-report"))
                    .and_then(|p| p.parse::<u32>().ok())
                {
                    if process_gone(pid) {
                        let _ = std::fs::remove_dir_all(entry.path());
                        continue;
                    }
                }
                return Err(Error::InvalidArgument {
                    flag: "--out".into(),
                    message: format!(
                        "{} holds folders ({file_name:?}); a report folder is replaced whole, so give it a folder of its own",
                        dir.display(),
                    ),
                });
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
        std::fs::create_dir(&staging).map_err(|e| write_error(dir, e))?;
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

    /// The names its staged files will have once committed, for errors: see
    /// [`PublicNames`].
    pub fn public_names(&self) -> PublicNames {
        PublicNames {
            staging: self.staging.clone(),
            dir: self.dir.clone(),
        }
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
        if let Ok(d) = std::fs::File::open(&self.staging) {
            let _ = d.sync_all();
        }
        let mut moved: Vec<std::ffi::OsString> = Vec::new();
        if self.dir.exists() {
            let old = std::fs::read_dir(&self.dir).map_err(|e| write_error(&self.dir, e))?;
            for entry in old.flatten() {
                let file_name = entry.file_name();
                let name = file_name.to_string_lossy();
                let ours =
                    self.own.iter().any(|o| *o == name) || name.starts_with(".srs-track-probe-");
                let target = self.staging.join(&file_name);
                if ours || target.exists() {
                    moved.push(file_name.clone());
                    continue;
                }
                // A link where the file system has them, a copy where it has not.
                std::fs::hard_link(entry.path(), &target)
                    .or_else(|_| std::fs::copy(entry.path(), &target).map(|_| ()))
                    .map_err(|e| write_error(&entry.path(), e))?;
                moved.push(file_name.clone());
            }
            crate::interrupt::check()?;
            swap_dirs(&self.staging, &self.dir)?;
            // `staging` now holds the old report: remove what we know of, and the
            // folder only if nothing else appeared in it meanwhile.
            for name in &moved {
                let _ = std::fs::remove_file(self.staging.join(name));
            }
            let _ = std::fs::remove_dir(&self.staging);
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

/// Maps a [`ReportDir`]'s staging folder to its report folder, so that an error
/// names the file the user asked for (`report/tracks.csv`), not the hidden folder
/// or temporary name it was being written under (`.report.tmp-PID/.tmp-PID-overlay.mp4`),
/// which is gone by the time the error is read.
#[derive(Debug, Clone)]
pub struct PublicNames {
    staging: PathBuf,
    dir: PathBuf,
}

impl PublicNames {
    /// `path` as the report folder will name it: a path in the staging folder moves
    /// into the report folder, less this process's temporary-name prefix
    /// ([`temporary_path`]); any other path is returned as it is.
    pub fn path(&self, path: &Path) -> PathBuf {
        let Ok(inside) = path.strip_prefix(&self.staging) else {
            return path.to_path_buf();
        };
        if inside.as_os_str().is_empty() {
            return self.dir.clone();
        }
        let mut public = self.dir.join(inside);
        let prefix = format!(".tmp-{}-", std::process::id());
        let name = public
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix(&prefix))
            .map(str::to_owned);
        if let Some(name) = name {
            public.set_file_name(name);
        }
        public
    }

    /// `e` with a [`Error::Write`]'s path, and that path where its message quotes
    /// it (an encoder's own words, say), as the report folder names it.
    pub fn error(&self, e: Error) -> Error {
        match e {
            Error::Write { path, message } => {
                let public = self.path(&path);
                if public == path {
                    return Error::Write { path, message };
                }
                // Every name the message quotes in the staging folder, as [`Self::path`]
                // maps it: the folder, then the temporary prefix.
                let message = message
                    .replace(
                        &self.staging.display().to_string(),
                        &self.dir.display().to_string(),
                    )
                    .replace(&format!("/.tmp-{}-", std::process::id()), "/");
                Error::Write {
                    path: public,
                    message,
                }
            }
            other => other,
        }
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
    // Two renames: between them there is no report at `b`, never a torn one; a run
    // killed there leaves the old one at `a.old`, which the next run puts back.
    let aside = aside_path(a);
    std::fs::rename(b, &aside).map_err(|e| write_error(b, e))?;
    if let Err(e) = std::fs::rename(a, b) {
        let _ = std::fs::rename(&aside, b);
        return Err(write_error(b, e));
    }
    std::fs::rename(&aside, a).map_err(|e| write_error(a, e))
}

/// Where the two-rename swap puts the old folder meanwhile.
fn aside_path(staging: &Path) -> PathBuf {
    let mut aside = staging.as_os_str().to_owned();
    aside.push(".old");
    PathBuf::from(aside)
}

/// Whether process `pid` has ended; `false` where `/proc` cannot tell (not Linux).
fn process_gone(pid: u32) -> bool {
    pid != std::process::id()
        && Path::new("/proc/self").exists()
        && !Path::new(&format!("/proc/{pid}")).exists()
}

/// Puts back an old report set aside (`.NAME.tmp-PID.old`) by a run that was killed
/// between the two renames of [`swap_dirs`]'s fallback.
fn restore_aside(parent: &Path, name: &str, dir: &Path) {
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = file_name
            .strip_prefix(&prefix)
            .and_then(|r| r.strip_suffix(".old"))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if process_gone(pid) && std::fs::rename(entry.path(), dir).is_ok() {
            return;
        }
    }
}

/// Removes staging folders `.NAME.tmp-PID` in `parent` left by runs that were killed
/// (their process is gone). Set-aside old reports (`.old`) are left for
/// [`restore_aside`].
fn remove_stale_staging(parent: &Path, name: &str) {
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = file_name
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if process_gone(pid) {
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

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }

    fn io(e: impl std::fmt::Display) -> Error {
        write_error(Path::new("test"), e)
    }

    #[test]
    fn a_report_folder_is_replaced_whole_keeping_foreign_files() -> Result<()> {
        let root = tempfile::tempdir().map_err(io)?;
        let dir = root.path().join("trial");
        std::fs::create_dir(&dir).map_err(io)?;
        for (name, text) in [
            ("a.csv", "old a"),
            ("b.csv", "old b"),
            ("notes.txt", "mine"),
        ] {
            std::fs::write(dir.join(name), text).map_err(io)?;
        }
        let report = ReportDir::begin(&dir, &["a.csv", "b.csv"])?;
        std::fs::write(report.staging().join("a.csv"), "new a").map_err(io)?;
        report.commit()?;
        // b.csv, ours but not written this time, is gone; notes.txt is kept.
        assert_eq!(names(&dir), vec!["a.csv", "notes.txt"]);
        assert_eq!(
            std::fs::read_to_string(dir.join("a.csv")).map_err(io)?,
            "new a"
        );
        assert_eq!(
            std::fs::read_to_string(dir.join("notes.txt")).map_err(io)?,
            "mine"
        );
        assert_eq!(names(root.path()), vec!["trial"], "no staging left");
        Ok(())
    }

    #[test]
    fn a_failed_report_leaves_the_old_folder_and_no_staging() -> Result<()> {
        let root = tempfile::tempdir().map_err(io)?;
        let dir = root.path().join("trial");
        std::fs::create_dir(&dir).map_err(io)?;
        std::fs::write(dir.join("a.csv"), "old").map_err(io)?;
        {
            let report = ReportDir::begin(&dir, &["a.csv"])?;
            std::fs::write(report.staging().join("a.csv"), "half").map_err(io)?;
            // Dropped without a commit: the run failed.
        }
        assert_eq!(
            std::fs::read_to_string(dir.join("a.csv")).map_err(io)?,
            "old"
        );
        assert_eq!(names(root.path()), vec!["trial"]);
        Ok(())
    }

    #[test]
    fn errors_name_the_report_folder_not_its_staging() -> Result<()> {
        let root = tempfile::tempdir().map_err(io)?;
        let dir = root.path().join("trial");
        let report = ReportDir::begin(&dir, &["a.csv", "overlay.mp4"])?;
        let names = report.public_names();
        let staged = report.staging().join("a.csv");
        match names.error(write_error(&staged, "disk full")) {
            Error::Write { path, message } => {
                assert_eq!(path, dir.join("a.csv"));
                assert_eq!(message, "disk full");
            }
            other => panic!("{other:?}"),
        }
        // A temporary name loses its prefix, in the path and where the message quotes it.
        let tmp = temporary_path(&report.staging().join("overlay.mp4"));
        let said = format!("Error closing file {}: No space left", tmp.display());
        let shown = names.error(write_error(&tmp, said)).to_string();
        let public = dir.join("overlay.mp4").display().to_string();
        assert_eq!(
            shown,
            format!("cannot write {public}: Error closing file {public}: No space left; choose another --out folder")
        );
        assert!(!shown.contains(".tmp-"), "{shown}");
        // The staging folder itself is the report folder; paths elsewhere and other
        // errors are left as they are.
        let inside = format!("cannot sync {}", tmp.display());
        match names.error(write_error(report.staging(), inside)) {
            Error::Write { path, message } => {
                assert_eq!(path, dir);
                assert_eq!(message, format!("cannot sync {public}"));
            }
            other => panic!("{other:?}"),
        }
        let elsewhere = root.path().join("b.csv");
        match names.error(write_error(&elsewhere, "x")) {
            Error::Write { path, .. } => assert_eq!(path, elsewhere),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            names.error(Error::Interrupted),
            Error::Interrupted
        ));
        Ok(())
    }

    #[test]
    fn a_symlinked_report_folder_is_replaced_where_it_points() -> Result<()> {
        let root = tempfile::tempdir().map_err(io)?;
        let real = root.path().join("real");
        std::fs::create_dir(&real).map_err(io)?;
        std::fs::write(real.join("a.csv"), "old").map_err(io)?;
        let link = root.path().join("link");
        std::os::unix::fs::symlink(&real, &link).map_err(io)?;
        let report = ReportDir::begin(&link, &["a.csv"])?;
        std::fs::write(report.staging().join("a.csv"), "new").map_err(io)?;
        report.commit()?;
        assert!(std::fs::symlink_metadata(&link)
            .map_err(io)?
            .file_type()
            .is_symlink());
        assert_eq!(
            std::fs::read_to_string(real.join("a.csv")).map_err(io)?,
            "new"
        );
        Ok(())
    }

    #[test]
    fn leftovers_of_killed_runs_are_cleaned_or_put_back() -> Result<()> {
        let root = tempfile::tempdir().map_err(io)?;
        let dir = root.path().join("trial");
        // A pid that cannot be running: above the kernel's maximum.
        let dead = 4_194_999_u32;
        let staging = root.path().join(format!(".trial.tmp-{dead}"));
        std::fs::create_dir(&staging).map_err(io)?;
        std::fs::write(staging.join("a.csv"), "half").map_err(io)?;
        // Killed between the fallback's two renames: the old report is aside.
        let aside = root.path().join(format!(".trial.tmp-{dead}.old"));
        std::fs::create_dir(&aside).map_err(io)?;
        std::fs::write(aside.join("a.csv"), "old").map_err(io)?;
        let report = ReportDir::begin(&dir, &["a.csv"])?;
        assert_eq!(
            std::fs::read_to_string(dir.join("a.csv")).map_err(io)?,
            "old"
        );
        drop(report);
        assert_eq!(names(root.path()), vec!["trial"]);
        // A folder inside is refused, but an old version's dead staging folder goes.
        std::fs::create_dir(dir.join(format!(".tmp-{dead}-report"))).map_err(io)?;
        drop(ReportDir::begin(&dir, &["a.csv"])?);
        assert_eq!(names(&dir), vec!["a.csv"]);
        std::fs::create_dir(dir.join("sub")).map_err(io)?;
        assert!(matches!(
            ReportDir::begin(&dir, &["a.csv"]),
            Err(Error::InvalidArgument { .. })
        ));
        Ok(())
    }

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
