//! SIGTERM and SIGINT at the command line's edge (`train`, `campaign run`, `campaign cell`):
//! the first one asks the run to stop after the episode it is in (checkpoints are taken
//! between episodes, so that a resumed run continues bit for bit), write its checkpoint and
//! exit with the conventional status, 128 + the signal (130 for SIGINT, 143 for SIGTERM). A
//! second one ends the process at once, with the same status. Slurm sends SIGTERM at a job's
//! time limit (and ahead of it with `#SBATCH --signal`), then SIGKILL after its grace period.
//!
//! The libraries never see a signal: they get the [`StopSignal::flag`] as an explicit value.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use anyhow::Context;
use signal_hook::consts::{SIGINT, SIGTERM};

/// The handlers of SIGTERM and SIGINT, and what they caught.
pub struct StopSignal {
    stop: Arc<AtomicBool>,
    which: Arc<AtomicUsize>,
}

impl StopSignal {
    /// Installs the handlers (for the rest of the process).
    pub fn install() -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let which = Arc::new(AtomicUsize::new(0));
        for signal in [SIGTERM, SIGINT] {
            // Registered first, so that it sees the flag as the signal before set it: only a
            // second signal ends the process here.
            signal_hook::flag::register_conditional_shutdown(signal, 128 + signal, stop.clone())
                .and_then(|_| {
                    signal_hook::flag::register_usize(signal, which.clone(), signal as usize)
                })
                .and_then(|_| signal_hook::flag::register(signal, stop.clone()))
                .with_context(|| format!("installing the handler of signal {signal}"))?;
        }
        Ok(Self { stop, which })
    }

    /// The flag a signal sets, for the libraries' stop checks.
    pub fn flag(&self) -> &Arc<AtomicBool> {
        &self.stop
    }

    /// The signal caught, if any.
    pub fn caught(&self) -> Option<i32> {
        if !self.stop.load(Ordering::SeqCst) {
            return None;
        }
        match self.which.load(Ordering::SeqCst) {
            0 => Some(SIGTERM),
            s => Some(s as i32),
        }
    }
}

/// The name of `signal` for messages.
pub fn signal_name(signal: i32) -> &'static str {
    match signal {
        SIGTERM => "SIGTERM",
        SIGINT => "SIGINT",
        _ => "a signal",
    }
}

/// A command stopped by a signal after checkpointing: `main` prints the message and exits
/// with `128 + signal`.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", signal_name(*.signal))]
pub struct Interrupted {
    /// The signal caught (`SIGINT` 2, `SIGTERM` 15).
    pub signal: i32,
    /// What was saved, and how to resume.
    pub message: String,
}

impl Interrupted {
    /// The conventional exit status: 128 + the signal.
    pub fn exit_status(&self) -> i32 {
        128 + self.signal
    }
}
