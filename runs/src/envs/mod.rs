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

use crate::engine::config::ConfigError;
use crate::engine::dagger::config::KEYS;
use crate::engine::dagger::{DaggerConfig, Options, Outcome};
use crate::engine::progress::Progress;
use crate::UsageError;
use std::path::Path;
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

/// Parse and check a DAgger config: its generic part (the engine's), then
/// its env's tables (the env's entry). A top-level key neither knows is
/// refused, naming the env it belongs to where another env has it.
pub fn parse_dagger(text: &str, origin: &str) -> Result<DaggerConfig, ConfigError> {
    let mut cfg = DaggerConfig::parse_generic(text, origin)?;
    if cfg.env.is_empty() {
        cfg.env = DEFAULT_ENV.into();
    }
    let entry =
        env_entry(&cfg.env).map_err(|e| ConfigError(format!("{origin}: env = {:?}: {}", cfg.env, e.0)))?;
    let table: toml::Table = crate::engine::config::from_toml(text, origin)?;
    for key in table.keys() {
        if KEYS.contains(&key.as_str()) || entry.dagger_keys.contains(&key.as_str()) {
            continue;
        }
        let msg = match entries().into_iter().find(|e| e.dagger_keys.contains(&key.as_str())) {
            Some(owner) => {
                format!("[{key}] is set but env = {:?}: set env = {:?} or remove it", cfg.env, owner.name)
            }
            None => format!(
                "unknown field `{key}`: a {} DAgger config has {}",
                cfg.env,
                KEYS.iter().chain(entry.dagger_keys).copied().collect::<Vec<_>>().join(", ")
            ),
        };
        return Err(ConfigError(format!("{origin}: {msg}")));
    }
    cfg.validate().map_err(|m| ConfigError(format!("{origin}: {m}")))?;
    cfg.section = (entry.dagger_section)(text, origin, &cfg)?;
    Ok(cfg)
}

/// Read, parse and check the DAgger config at `path`.
pub fn load_dagger(path: &Path) -> Result<DaggerConfig, ConfigError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ConfigError(format!("cannot read config {}: {e}", path.display())))?;
    parse_dagger(&text, &format!("config {}", path.display()))
}

/// The embedded default DAgger config of the default env.
pub fn default_dagger() -> DaggerConfig {
    let e = env_entry(DEFAULT_ENV).expect("the default env is built in");
    parse_dagger(e.dagger_toml, "the embedded default DAgger config").expect("the embedded default is valid")
}
