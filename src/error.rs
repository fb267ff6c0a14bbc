//! The library's error type: one group of variants per stage.
//!
//! Every error says what failed and, for configuration files, the file, the field and
//! the line. [`Error::exit_code`] maps each variant onto the command line's contract:
//! 2 for bad input (a file we cannot read, a config that does not validate, a flag
//! value that makes no sense), 1 for an analysis that could not be completed.

use std::path::{Path, PathBuf};

/// Everything that can go wrong in `srs-track`'s library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    // --- configuration -------------------------------------------------------------
    /// A configuration file that does not parse or does not validate.
    #[error("{path}: {location}{field}{message}", location = line_prefix(*line), field = field_prefix(field), path = path.display())]
    Config {
        /// The file.
        path: PathBuf,
        /// Dotted path of the offending field (`markers.width`), or empty for what
        /// belongs to no field (a syntax error, a file that is not text).
        field: String,
        /// 1-based line of the field in the file, when it is known.
        line: Option<usize>,
        /// What is wrong and what to do about it.
        message: String,
    },

    // --- input files and flags -------------------------------------------------------
    /// A flag or argument whose value cannot be used.
    #[error("{flag}: {message}")]
    InvalidArgument {
        /// The flag, e.g. `--steps`.
        flag: String,
        /// Why the value is refused.
        message: String,
    },
    /// An input table (CSV) that is malformed.
    #[error("{path}: line {line}: {message}", path = path.display())]
    InputTable {
        /// The file.
        path: PathBuf,
        /// 1-based line in the file.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A file that cannot be read.
    #[error("cannot read {path}: {source}", path = path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },

    /// A video that cannot be opened or decoded.
    #[error("{path}: {message}", path = path.display())]
    Video {
        /// The file.
        path: PathBuf,
        /// What failed and what to do.
        message: String,
    },

    // --- outputs --------------------------------------------------------------------
    /// An output that cannot be written (folder not writable, disk full, ...).
    #[error("cannot write {path}: {message}; choose another --out folder", path = path.display())]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// The cause, as text (several libraries report it).
        message: String,
    },

    // --- analysis -------------------------------------------------------------------
    /// The floor could not be calibrated from the frame (too few blocks found, ...).
    #[error("calibration: {0}")]
    Calibration(String),

    /// The bands could not be tracked (none found, too few, ...).
    #[error("tracking: {0}")]
    Tracking(String),

    /// Some trials of a batch failed (each is reported with its reason).
    #[error("batch: {0}")]
    Batch(String),

    /// The gait model could not produce a result (e.g. a degenerate body shape).
    #[error("gait model: {0}")]
    Model(String),

    /// The run was stopped by Ctrl-C or a termination signal; nothing was written.
    #[error("interrupted: stopped before the report was complete; nothing was written and an earlier report in the output folder is untouched")]
    Interrupted,

    /// A stage that a later issue implements.
    #[error("`{0}` is not implemented yet in this version of srs-track")]
    NotImplemented(&'static str),
}

fn field_prefix(field: &str) -> String {
    if field.is_empty() {
        String::new()
    } else {
        format!("{field}: ")
    }
}

fn line_prefix(line: Option<usize>) -> String {
    match line {
        Some(line) => format!("line {line}: "),
        None => String::new(),
    }
}

impl Error {
    /// The error with the generic names `floor.toml` and `robot.toml` in a
    /// calibration or tracking message, or in a flag's advice (the library does not
    /// know the paths), replaced by the files the user gave, whose names may differ;
    /// `robot` is `None` for the built-in robot. One pass: a path that itself holds
    /// one of the names is not rewritten.
    pub fn naming_files(self, floor: &Path, robot: Option<&Path>) -> Error {
        let name = |message: String| naming_files(&message, floor, robot);
        match self {
            Error::Calibration(m) => Error::Calibration(name(m)),
            Error::Tracking(m) => Error::Tracking(name(m)),
            Error::InvalidArgument { flag, message } => Error::InvalidArgument {
                flag,
                message: name(message),
            },
            e => e,
        }
    }

    /// The process exit status for this error: 2 for bad input, 1 for failed analysis,
    /// 130 for a run stopped by Ctrl-C or SIGTERM.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Config { .. }
            | Error::InvalidArgument { .. }
            | Error::InputTable { .. }
            | Error::Read { .. }
            | Error::Video { .. }
            | Error::Write { .. }
            | Error::NotImplemented(_) => 2,
            Error::Model(_) | Error::Calibration(_) | Error::Tracking(_) | Error::Batch(_) => 1,
            Error::Interrupted => i32::from(crate::interrupt::EXIT_CODE),
        }
    }
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// `message` with the generic names `floor.toml` and `robot.toml` replaced by the
/// files the user gave ([`Error::naming_files`]; also for warnings), in one pass.
pub fn naming_files(message: &str, floor: &Path, robot: Option<&Path>) -> String {
    let (floor, robot) = (
        floor.display().to_string(),
        robot.map(|r| r.display().to_string()),
    );
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    loop {
        let at_floor = rest.find("floor.toml");
        let at_robot = robot.as_ref().and(rest.find("robot.toml"));
        let (at, with) = match (at_floor, at_robot) {
            (Some(f), Some(r)) if r < f => (r, robot.as_deref().unwrap_or_default()),
            (Some(f), _) => (f, floor.as_str()),
            (None, Some(r)) => (r, robot.as_deref().unwrap_or_default()),
            (None, None) => break,
        };
        out.push_str(&rest[..at]);
        out.push_str(with);
        // Both names are ten bytes long.
        rest = &rest[at + "floor.toml".len()..];
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_generic_file_names_become_the_users_once() {
        let e = Error::Calibration(
            "check blocks.color in floor.toml; see robot.toml and floor.toml's units".into(),
        );
        let named = e.naming_files(
            Path::new("lab/robot.toml.d/floor.toml"),
            Some(Path::new("srs5.toml")),
        );
        assert_eq!(
            named.to_string(),
            "calibration: check blocks.color in lab/robot.toml.d/floor.toml; see srs5.toml and lab/robot.toml.d/floor.toml's units"
        );
        // The built-in robot has no file: its name stays.
        let e = Error::Tracking("check [markers] in robot.toml".into());
        assert_eq!(
            e.naming_files(Path::new("f.toml"), None).to_string(),
            "tracking: check [markers] in robot.toml"
        );
        // Advice in a flag's error too; other errors are left as they are.
        let e = Error::InvalidArgument {
            flag: "--calib".into(),
            message: "give [camera] focal_px in floor.toml".into(),
        };
        assert!(e
            .naming_files(Path::new("x/lab.toml"), None)
            .to_string()
            .ends_with("in x/lab.toml"));
        let e = Error::Batch("floor.toml".into());
        assert_eq!(
            e.naming_files(Path::new("x"), None).to_string(),
            Error::Batch("floor.toml".into()).to_string()
        );
    }
}
