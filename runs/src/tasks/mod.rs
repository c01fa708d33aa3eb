//! The envs the commands run on, one file per env, and the registry that
//! names them ([`ENVS`]).
//!
//! An env's file implements [`Task`] (the DAgger loop's side: env, expert,
//! protocols, action space) and [`hypodagger::task::TableTask`] (the
//! table's: demonstrations, decoders, agents, test protocol), and gives an
//! [`EnvEntry`]: how to load its table config and how to run the DAgger loop
//! on it. `table`, `dagger` and `sweep` look envs up here by name, so a new
//! env is a new file and one line in [`ENVS`]; none of those commands
//! changes. What stays per env outside this folder: its section of the
//! DAgger config (`[board]`, `[clutter]`, checked in `dagger/config.rs`),
//! and `episode` and `render`, whose traces and pictures are the env's own
//! (they refuse an env they have no format for).

mod clutter;
mod minesweeper;

pub use clutter::{scenes, ClutterProtocol, ClutterTable, ClutterTask, Scene};
pub use hypodagger::task::{Proto, Protocols, Task};
pub use minesweeper::{MineTable, MineTask};

use crate::config::ConfigError;
use crate::dagger::{DaggerConfig, Engine, RunResult};
use crate::progress::Progress;
use crate::table::TableResult;
use crate::UsageError;
use std::path::Path;

/// The paper's decoders (`kinds`, in the order datasets are labelled) over
/// an env's action space, BE with `be_negatives` extra negatives.
pub fn paper_decoders<E, Sp>(
    kinds: [hypodagger_policies::DecoderKind; 3],
    space: impl Fn() -> Sp,
    be_negatives: usize,
) -> Vec<(String, hypodagger::task::DynDecode<E>)>
where
    E: hypodagger::Env,
    Sp: hypodagger::LocalActionSpace<E::State, Action = E::Action> + Send + Sync + 'static,
{
    kinds
        .into_iter()
        .map(|k| {
            let d: hypodagger::task::DynDecode<E> = Box::new(paper_decoding(space(), k, be_negatives));
            (k.as_str().to_string(), d)
        })
        .collect()
}

/// One of the paper's decoders over `space`.
pub fn paper_decoding<Sp>(
    space: Sp,
    kind: hypodagger_policies::DecoderKind,
    be_negatives: usize,
) -> hypodagger_policies::Decoding<Sp> {
    let extra_negatives = if kind == hypodagger_policies::DecoderKind::Be { be_negatives } else { 0 };
    hypodagger_policies::Decoding { space, decoder: hypodagger_policies::Decoder { kind, extra_negatives } }
}

/// The learned player of a table row named after a decoder (`MC`, `BE`,
/// `B8`): the config's SVM, fitted with the `fit` stream of `seed`.
pub fn svm_player<E: hypodagger::Env>(
    name: &str,
    svm: &hypodagger_policies::SvmConfig,
    seed: u64,
) -> Option<hypodagger::task::Player<E>> {
    let k = hypodagger_policies::DecoderKind::parse(name)?;
    Some(hypodagger::task::Player::Learned {
        decoder: k.as_str().into(),
        learner: Box::new(hypodagger_policies::SvmLearner::new(svm.clone())),
        fit_seed: hypodagger::seed::derive(seed, "fit", k as u64),
    })
}

/// A table run of some env: its config, loaded and validated.
pub trait TableRun: Send + Sync {
    /// The config's name (the default output folder).
    fn name(&self) -> &str;
    /// Rows and trials of the table.
    fn size(&self) -> (usize, usize);
    /// The resolved config as TOML (written beside a sweep job's results).
    fn to_toml(&self) -> String;
    /// Train, play and tabulate.
    fn run(&self, progress: &Progress) -> anyhow::Result<TableResult>;
    /// The transfer protocol's further boards, by label (none by default).
    fn transfer_boards(&self) -> Vec<String> {
        Vec::new()
    }
}

/// Parses and validates a table config: the text, where it came from (for
/// messages) and the folder files it names are relative to.
pub type ParseTable = fn(text: &str, origin: &str, dir: &Path) -> Result<Box<dyn TableRun>, ConfigError>;

/// Runs the DAgger jobs of a config; the runs, and whether a test hook stopped them.
pub type RunDagger = fn(&DaggerConfig, &Engine) -> anyhow::Result<(Vec<RunResult>, bool)>;

/// What the commands know about an env.
pub struct EnvEntry {
    /// The name configs, specs and `--env` use.
    pub name: &'static str,
    /// The embedded default table config (TOML).
    pub table_toml: &'static str,
    /// Parse and validate a table config; files it names are read relative
    /// to the folder given.
    pub parse_table: ParseTable,
    /// Run the DAgger jobs of a config whose `env` is this one.
    pub dagger: RunDagger,
}

/// Every env, the default first.
pub const ENVS: [EnvEntry; 2] = [minesweeper::ENTRY, clutter::ENTRY];

/// The names of [`ENVS`].
pub fn env_names() -> Vec<&'static str> {
    ENVS.iter().map(|e| e.name).collect()
}

/// The env called `name`.
pub fn env_entry(name: &str) -> Result<&'static EnvEntry, UsageError> {
    ENVS.iter().find(|e| e.name == name).ok_or_else(|| {
        UsageError(format!("env {name:?} is not an environment; known: {}", env_names().join(", ")))
    })
}

impl EnvEntry {
    /// The table config at `path`, or the embedded default.
    pub fn load_table(&self, path: Option<&Path>) -> Result<Box<dyn TableRun>, UsageError> {
        let r = match path {
            None => (self.parse_table)(self.table_toml, "the embedded default config", Path::new(".")),
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| UsageError(format!("cannot read config {}: {e}", p.display())))?;
                let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
                (self.parse_table)(&text, &format!("config {}", p.display()), dir)
            }
        };
        r.map_err(|e| UsageError(e.0))
    }
}
