//! A request to stop, from outside the engines (the Python package turns
//! Ctrl-C into one): the DAgger loop stops before its next round — every
//! finished round is checkpointed, the folder is `DIR.partial/` as a killed
//! CLI run leaves it, resumable — and a sweep starts no further job.
//!
//! One flag for the process: [`request`] sets it, [`clear`] resets it before
//! a run, the engines read it with [`requested`].

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Ask every running engine to stop at its next safe point.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Whether a stop was asked for since the last [`clear`].
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// Forget an earlier request (before a new run starts).
pub fn clear() {
    REQUESTED.store(false, Ordering::SeqCst);
}

/// The error a run that stopped on request ends with: its finished work
/// is kept where it was written.
#[derive(Debug)]
pub struct Interrupted(pub String);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Interrupted {}
