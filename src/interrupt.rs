//! Ctrl-C and termination requests (SIGINT, SIGTERM, SIGHUP).
//!
//! The first request sets a flag that long loops poll ([`check`]); they stop, remove
//! what they staged, and the command exits with [`EXIT_CODE`] after one `error:` line.
//! Nothing half-written is ever moved into place (see [`crate::report::ReportDir`]). A
//! second request ends the process at once; what it leaves behind is a hidden staging
//! folder, which the next run into the same folder removes.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::{Error, Result};

/// Exit status of a run stopped by a request (128 + SIGINT, as shells report it).
pub const EXIT_CODE: u8 = 130;

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Installs the handler, once per process. Errors (a handler already installed by
/// someone else) leave the default behaviour: the signal ends the process, which the
/// staged outputs survive too.
pub fn install() {
    let _ = ctrlc::set_handler(|| {
        if REQUESTED.swap(true, Ordering::SeqCst) {
            std::process::exit(i32::from(EXIT_CODE));
        }
    });
}

/// Whether a stop was requested.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// `Err(Error::Interrupted)` once a stop was requested.
pub fn check() -> Result<()> {
    if requested() {
        Err(Error::Interrupted)
    } else {
        Ok(())
    }
}

/// The environment variable by which `srs-track batch` tells a trial it runs which
/// process started it ([`follow_parent`]).
pub const PARENT_ENV: &str = "SRS_TRACK_BATCH_PARENT";

/// In a trial that `srs-track batch` started (its pid in [`PARENT_ENV`]): asks the
/// kernel for a termination request (SIGTERM) when that parent dies, however it dies
/// (a batch killed with SIGKILL cannot stop its trials itself), so no trial runs on
/// alone; `Err(Error::Interrupted)` if the parent is already gone. Elsewhere, and off
/// Linux, nothing.
pub fn follow_parent() -> Result<()> {
    let Some(parent) = std::env::var(PARENT_ENV)
        .ok()
        .and_then(|v| v.parse::<i32>().ok())
    else {
        return Ok(());
    };
    #[cfg(target_os = "linux")]
    {
        use nix::sys::signal::Signal;
        // Set first, then look: a parent that died in between is seen as gone.
        if nix::sys::prctl::set_pdeathsig(Signal::SIGTERM).is_ok()
            && nix::unistd::getppid().as_raw() != parent
        {
            REQUESTED.store(true, Ordering::SeqCst);
            return Err(Error::Interrupted);
        }
    }
    let _ = parent;
    Ok(())
}
