//! The envs the commands run on, one folder each, and the registry that
//! names them (Gymnasium's way in: an env is looked up by its name).
//!
//! An env's folder implements [`hypodagger::task::Task`] (the DAgger loop's
//! side: env, expert, protocols, action space) and
//! [`hypodagger::task::TableTask`] (the table's: demonstrations, decoders,
//! agents, test protocol), and gives an [`EnvEntry`] (its `mod.rs`): its
//! table config, its DAgger jobs, and the commands it has. Every command
//! looks envs up here by name, so a new env is a new folder and one line in
//! [`BUILTIN`] — or, from outside the crate, one call of [`register`].

pub mod clutter;
pub mod minesweeper;

pub use crate::engine::entry::{EnvEntry, TableRun};

use crate::engine::dagger::{DaggerConfig, Options, Outcome};
use crate::engine::progress::Progress;
use crate::UsageError;
use std::sync::RwLock;

/// The env a command runs on when none is named.
pub const DEFAULT_ENV: &str = minesweeper::ENTRY.name;

/// The envs of this crate, the default first.
pub const BUILTIN: [&EnvEntry; 2] = [&minesweeper::ENTRY, &clutter::ENTRY];

/// Envs registered from outside the crate ([`register`]).
static REGISTERED: RwLock<Vec<&'static EnvEntry>> = RwLock::new(Vec::new());

/// Add an env written outside the crate: every command then knows it by
/// its name, as the built-in ones. A name already taken is refused.
pub fn register(entry: &'static EnvEntry) -> Result<(), UsageError> {
    if env_entry(entry.name).is_ok() {
        return Err(UsageError(format!("env {:?} is registered already", entry.name)));
    }
    REGISTERED.write().expect("no poisoned lock").push(entry);
    Ok(())
}

/// Every env: the built-in ones, then the registered ones.
pub fn entries() -> Vec<&'static EnvEntry> {
    let extra = REGISTERED.read().expect("no poisoned lock");
    BUILTIN.iter().copied().chain(extra.iter().copied()).collect()
}

/// The names of [`entries`].
pub fn env_names() -> Vec<&'static str> {
    entries().iter().map(|e| e.name).collect()
}

/// The env called `name`.
pub fn env_entry(name: &str) -> Result<&'static EnvEntry, UsageError> {
    entries().into_iter().find(|e| e.name == name).ok_or_else(|| {
        UsageError(format!("env {name:?} is not an environment; known: {}", env_names().join(", ")))
    })
}

/// Run (or resume) the DAgger jobs of `cfg` on its env: [`crate::engine::dagger::run`]
/// with the env's [`crate::engine::dagger::RunDagger`].
pub fn run_dagger(cfg: &DaggerConfig, opts: &Options, progress: &Progress) -> anyhow::Result<Outcome> {
    crate::engine::dagger::run(cfg, opts, progress, env_entry(&cfg.env)?.dagger)
}
