//! What an env gives the commands: an [`EnvEntry`] (its name, its table
//! config, its DAgger jobs), the [`TableRun`] a table config loads into,
//! and the paper's decoders and SVM players over any env's action space.
//! The registry of entries is `crate::envs`; nothing here names an env.

use crate::engine::config::ConfigError;
use crate::engine::progress::Progress;
use crate::engine::table::TableResult;
use crate::UsageError;
use std::path::Path;

/// The paper's decoders (`kinds`, in the order datasets are labelled) over
/// an env's action space, BE with `be_negatives` extra negatives.
pub fn paper_decoders<E, Sp>(
    kinds: [hypodagger_policies::DecoderKind; 3],
    space: impl Fn() -> Sp,
    be_negatives: usize,
    b8_declines: bool,
) -> Vec<(String, hypodagger::task::DynDecode<E>)>
where
    E: hypodagger::Env,
    Sp: hypodagger::LocalActionSpace<E::State, Action = E::Action> + Send + Sync + 'static,
{
    kinds
        .into_iter()
        .map(|k| {
            let d: hypodagger::task::DynDecode<E> =
                Box::new(paper_decoding(space(), k, be_negatives, b8_declines));
            (k.as_str().to_string(), d)
        })
        .collect()
}

/// One of the paper's decoders over `space`.
pub fn paper_decoding<Sp>(
    space: Sp,
    kind: hypodagger_policies::DecoderKind,
    be_negatives: usize,
    b8_declines: bool,
) -> hypodagger_policies::Decoding<Sp> {
    let extra_negatives = if kind == hypodagger_policies::DecoderKind::Be { be_negatives } else { 0 };
    let decoder = hypodagger_policies::Decoder { kind, extra_negatives, declines: b8_declines, graded: None };
    hypodagger_policies::Decoding { space, decoder }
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

pub use crate::engine::dagger::RunDagger;

/// What the commands know about an env.
pub struct EnvEntry {
    /// The name configs, specs and `--env` use.
    pub name: &'static str,
    /// The embedded default table config (TOML).
    pub table_toml: &'static str,
    /// Parse and validate a table config; files it names are read relative
    /// to the folder given.
    pub parse_table: ParseTable,
    /// The embedded default DAgger config (TOML) of this env.
    pub dagger_toml: &'static str,
    /// The top-level tables this env adds to a DAgger config.
    pub dagger_keys: &'static [&'static str],
    /// Parse this env's tables from a DAgger config's text and check them
    /// (and the rest of the config, the generic part already checked, by
    /// this env's rules); the tables, every field filled in.
    pub dagger_section: DaggerSection,
    /// Run the DAgger jobs of a config whose `env` is this one.
    pub dagger: RunDagger,
    /// A person as the expert (`expert = "human"`), from the terminal or a
    /// key script; `None`: this env cannot ask one.
    pub person: Option<MakePerson>,
    /// `episode`: one episode as JSON lines.
    pub episode: Episode,
    /// `render`: the env's pictures of one episode (`None`: it has none).
    pub render: Option<Render>,
}

/// See [`EnvEntry::dagger_section`].
pub type DaggerSection = fn(
    text: &str,
    origin: &str,
    cfg: &crate::engine::dagger::DaggerConfig,
) -> Result<toml::Table, ConfigError>;

/// The person of a DAgger config with `expert = "human"`: the terminal, or
/// the keys of `script`.
pub type MakePerson = fn(
    cfg: &crate::engine::dagger::DaggerConfig,
    script: Option<&str>,
) -> anyhow::Result<crate::engine::dagger::Person>;

/// The trace of the episode drawn from `seed` with agent `agent` (any name
/// the env's table knows), on the env's table config at `config` or its
/// default, as JSON lines: a header, one line per action, the outcome.
pub type Episode = fn(config: Option<&Path>, agent: &str, seed: u64) -> anyhow::Result<String>;

/// Draw the episode drawn from `seed` with `agent` (`None`: the env's
/// default player) into the folder `out`, replaced as a whole when done.
pub type Render = fn(
    config: Option<&Path>,
    agent: Option<&str>,
    seed: u64,
    out: &Path,
    progress: &Progress,
) -> anyhow::Result<()>;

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
