//! `hypodagger dagger`: the DAgger loop over one or more learners and seeds,
//! against behaviour cloning on the same number of expert labels, with
//! per-round checkpoints, `--resume`, learning curves (CSV, JSON, SVG, PNG)
//! and the selected models.
//!
//! Run folder:
//!
//! | file | what |
//! |---|---|
//! | `config.toml` | the resolved config (`--resume` checks it) |
//! | `curve.csv`, `curve.json` | one row per learner, method (`dagger`/`bc`), seed and round; byte-reproducible |
//! | `curve.svg`, `curve.png` | success rate and mean actions against round and against expert labels |
//! | `timing.csv` | fit seconds per round (wall time, so not reproducible) |
//! | `models/` | the selected model of each learner and seed |
//! | `checkpoints/` | one file per learner, seed and method, rewritten atomically each round |

use crate::config::{ConfigError, ProtocolConfig};
use crate::mine::{self, MineProtocol};
use crate::plot::{self, Figure, Panel, Series};
use crate::progress::Progress;
use crate::UsageError;
use hypodagger::dagger::Protocol;
use hypodagger::dagger::{
    expert_states, Dagger, DaggerSettings, DaggerState, RoundMetrics, Schedule, Selection,
};
use hypodagger::features::TemplateFeaturizer;
use hypodagger::io::write_atomic;
use hypodagger::seed::derive;
use hypodagger::stats::mean_ci;
use hypodagger::{Dataset, Learner, Model};
use hypodagger::{Env, Expert, LocalActionSpace};
use hypodagger_envs::clutter::actions::{ClutterActions, ClutterFeatures};
use hypodagger_envs::clutter::Clutter;
use hypodagger_envs::minesweeper::{MineActions, Minesweeper, MinesweeperConfig};
use hypodagger_experts::minesweeper as experts;
use hypodagger_policies::{load_model, Decoder, DecoderKind, Decoding, LearnerSpec};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// The embedded default (`runs/configs/dagger.toml`).
pub const DEFAULT_TOML: &str = include_str!("../configs/dagger.toml");

/// The `[dagger]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    pub rounds: usize,
    pub episodes_per_round: usize,
    pub schedule: Schedule,
    pub label_budget: Option<usize>,
    pub warm_start: bool,
    pub selection: Selection,
    pub baseline: bool,
    pub be_negatives: usize,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            rounds: 10,
            episodes_per_round: 10,
            schedule: Schedule::Exponential { p: 0.5 },
            label_budget: None,
            warm_start: false,
            selection: Selection::BestValidation,
            baseline: true,
            be_negatives: 8,
        }
    }
}

/// One learner of a run: a name, a decoder, a model and optionally its own features.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerEntry {
    pub name: String,
    /// MC, BE or B8.
    pub decoder: String,
    pub model: LearnerSpec,
    /// Features for this learner (default: the run's `[features]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub features: Option<TemplateFeaturizer>,
}

/// A DAgger run config. Every field left out takes the value of the
/// embedded `runs/configs/dagger.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaggerConfig {
    pub name: String,
    pub env: String,
    pub seed: u64,
    pub seeds: Vec<u64>,
    pub expert: String,
    pub heldout_episodes: usize,
    pub board: MinesweeperConfig,
    pub features: TemplateFeaturizer,
    pub dagger: LoopConfig,
    pub protocol: ProtocolConfig,
    pub validation: ProtocolConfig,
    /// The clutter env and its features (with `env = "clutter"`; the
    /// protocols then read `poses` as target placements and `starts` as
    /// clutter layouts).
    pub clutter: ClutterSection,
    pub learners: Vec<LearnerEntry>,
}

/// The `[clutter]` table of a DAgger config.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterSection {
    pub env: hypodagger_envs::clutter::ClutterConfig,
    pub features: ClutterFeatures,
}

impl Default for DaggerConfig {
    /// The same values as `runs/configs/dagger.toml` (a test checks it).
    fn default() -> Self {
        let svm = || {
            LearnerSpec::Svm(hypodagger_policies::SvmConfig {
                c: 1.0,
                gamma: 2.0,
                class_weight: hypodagger_policies::svm::ClassWeight::Balanced,
                ..Default::default()
            })
        };
        let entry = |name: &str, decoder: &str, model| LearnerEntry {
            name: name.into(),
            decoder: decoder.into(),
            model,
            features: None,
        };
        DaggerConfig {
            name: "dagger".into(),
            env: "minesweeper".into(),
            seed: 2015,
            seeds: vec![1, 2, 3, 4, 5],
            expert: "info-gain".into(),
            heldout_episodes: 50,
            board: MinesweeperConfig::default(),
            features: TemplateFeaturizer::default(),
            dagger: LoopConfig::default(),
            protocol: ProtocolConfig { poses: 10, starts: 10 },
            validation: ProtocolConfig { poses: 20, starts: 10 },
            clutter: ClutterSection::default(),
            learners: vec![
                entry("MC-SVM", "MC", svm()),
                entry("B8-SVM", "B8", svm()),
                entry(
                    "MC-MLP",
                    "MC",
                    LearnerSpec::Mlp(hypodagger_policies::registry::MlpSpec {
                        hidden: vec![64, 64],
                        epochs: 200,
                        batch_size: 64,
                        learning_rate: 0.003,
                        weight_decay: 0.0001,
                    }),
                ),
            ],
        }
    }
}

impl DaggerConfig {
    pub fn default_config() -> DaggerConfig {
        DaggerConfig::parse(DEFAULT_TOML, "the embedded default DAgger config")
            .expect("the embedded default is valid")
    }

    pub fn parse(text: &str, origin: &str) -> Result<DaggerConfig, ConfigError> {
        let cfg: DaggerConfig = crate::config::from_toml(text, origin)?;
        cfg.validate().map_err(|m| ConfigError(format!("{origin}: {m}")))?;
        Ok(cfg)
    }

    pub fn load(path: &Path) -> Result<DaggerConfig, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("cannot read config {}: {e}", path.display())))?;
        DaggerConfig::parse(&text, &format!("config {}", path.display()))
    }

    pub fn validate(&self) -> Result<(), String> {
        use hypodagger::check::{self, limits};
        check::file_name("name", &self.name)?;
        let names: &[&str] = match self.env.as_str() {
            "minesweeper" => {
                if self.clutter != ClutterSection::default() {
                    return Err(
                        "[clutter] is set but env = \"minesweeper\": set env = \"clutter\" or remove it"
                            .into(),
                    );
                }
                self.board.validate()?;
                self.features.validate()?;
                &experts::EXPERT_NAMES
            }
            "clutter" => {
                if self.board != MinesweeperConfig::default()
                    || self.features != TemplateFeaturizer::default()
                {
                    return Err(
                        "[board] or [features] is set but env = \"clutter\": clutter runs read [clutter.env] and [clutter.features]".into(),
                    );
                }
                self.clutter.features.validate_as("clutter.features")?;
                if let Some(i) = self.learners.iter().position(|l| l.features.is_some()) {
                    return Err(format!("learners[{i}].features: clutter learners read [clutter.features]"));
                }
                if let Some(i) = self.learners.iter().position(|l| l.model.type_name() == "cnn") {
                    return Err(format!(
                        "learners[{i}].model: the cnn reads minesweeper windows; use svm, logistic or mlp"
                    ));
                }
                &hypodagger_experts::clutter::EXPERT_NAMES
            }
            other => {
                return Err(format!("env = {other:?}: unknown environment; known: minesweeper, clutter"))
            }
        };
        if !names.contains(&self.expert.as_str()) {
            return Err(format!(
                "expert = {:?} is not a {} expert; known: {}",
                self.expert,
                self.env,
                names.join(", ")
            ));
        }
        if self.seeds.is_empty() {
            return Err("seeds = []: give at least one seed".into());
        }
        check::count("seeds: number of seeds", self.seeds.len(), 1, limits::RUNS)?;
        check::count("heldout_episodes", self.heldout_episodes, 0, limits::EPISODES)?;
        let mut s = self.seeds.clone();
        s.sort_unstable();
        s.dedup();
        if s.len() != self.seeds.len() {
            return Err(format!("seeds = {:?}: repeated seeds", self.seeds));
        }
        let d = &self.dagger;
        if d.rounds == 0 {
            return Err("dagger.rounds = 0: run at least one round".into());
        }
        if d.episodes_per_round == 0 {
            return Err("dagger.episodes_per_round = 0: roll in at least one episode per round".into());
        }
        if d.label_budget == Some(0) {
            return Err("dagger.label_budget = 0: allow at least one label (or leave it out)".into());
        }
        check::count("dagger.rounds", d.rounds, 1, limits::ROUNDS)?;
        check::count("dagger.episodes_per_round", d.episodes_per_round, 1, limits::EPISODES)?;
        check::count("dagger.be_negatives", d.be_negatives, 0, 10_000)?;
        d.schedule.validate().map_err(|e| format!("dagger.{e}"))?;
        for (what, p) in [("protocol", &self.protocol), ("validation", &self.validation)] {
            if p.poses == 0 || p.starts == 0 {
                return Err(format!(
                    "{what}.poses x {what}.starts = {} x {}: needs at least one trial",
                    p.poses, p.starts
                ));
            }
            let what = format!("{what}.poses x {what}.starts");
            check::product(&what, &[p.poses, p.starts], limits::EPISODES)?;
        }
        if self.learners.is_empty() {
            return Err("learners is empty: add at least one [[learners]] entry".into());
        }
        check::count("learners: number of entries", self.learners.len(), 1, 100)?;
        for (i, l) in self.learners.iter().enumerate() {
            check::file_name(&format!("learners[{i}].name"), &l.name)?;
            if self.learners[..i].iter().any(|o| o.name == l.name) {
                return Err(format!("learners[{i}].name = {:?} is used twice", l.name));
            }
            if DecoderKind::parse(&l.decoder).is_none() {
                return Err(format!(
                    "learners[{i}].decoder = {:?}: not a decoder; known: MC, BE, B8",
                    l.decoder
                ));
            }
            if let Some(f) = &l.features {
                f.validate().map_err(|e| format!("learners[{i}].{e}"))?;
            }
            l.model.build(self.featurizer(l)).map_err(|e| format!("learners[{i}].model: {e}"))?;
        }
        if self.env == "clutter" {
            // Last: builds the env and draws its first scene.
            Clutter::new(self.clutter.env.clone()).map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    pub fn featurizer<'a>(&'a self, l: &'a LearnerEntry) -> &'a TemplateFeaturizer {
        l.features.as_ref().unwrap_or(&self.features)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("configs serialise")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_equals_default() {
        assert_eq!(DaggerConfig::default_config(), DaggerConfig::default());
        let small = DaggerConfig::parse("name = \"x\"\n[dagger]\nrounds = 2", "t").unwrap();
        assert_eq!((small.dagger.rounds, small.learners.len()), (2, 3));
    }
}

/// Which roll-in a curve row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Dagger,
    /// Behaviour cloning on the same number of labels.
    Bc,
}

impl Method {
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Dagger => "dagger",
            Method::Bc => "bc",
        }
    }
}

/// One learner's run on one seed with one method.
#[derive(Serialize)]
pub struct RunResult {
    pub learner: String,
    pub decoder: String,
    pub model: String,
    pub method: Method,
    pub seed: u64,
    pub curve: Vec<RoundMetrics>,
    pub selected_round: usize,
    #[serde(skip)]
    pub fit_seconds: Vec<f64>,
    #[serde(skip)]
    pub selected_model: Option<Box<dyn Model>>,
}

/// A learner plugged into the loop: from a config entry, or written outside
/// the crates (see `examples/custom_learner.rs`).
pub struct Plugged<Sp = MineActions> {
    pub name: String,
    pub decoder: DecoderKind,
    /// What the curve files call the model (`svm`, `mlp`, `knn`, …).
    pub model_type: String,
    /// The env's action space with its features.
    pub space: Sp,
    pub learner: Box<dyn Learner>,
}

impl Plugged<MineActions> {
    /// The minesweeper learner of config entry `l`.
    pub fn from_entry(cfg: &DaggerConfig, l: &LearnerEntry) -> anyhow::Result<Plugged<MineActions>> {
        let features = cfg.featurizer(l).clone();
        Ok(Plugged {
            name: l.name.clone(),
            decoder: DecoderKind::parse(&l.decoder)
                .ok_or_else(|| UsageError(format!("decoder {:?}", l.decoder)))?,
            model_type: l.model.type_name().into(),
            learner: l.model.build(&features)?,
            space: MineActions::new(features),
        })
    }
}

impl Plugged<ClutterActions> {
    /// The clutter learner of config entry `l`.
    pub fn from_clutter_entry(
        cfg: &DaggerConfig,
        l: &LearnerEntry,
    ) -> anyhow::Result<Plugged<ClutterActions>> {
        Ok(Plugged {
            name: l.name.clone(),
            decoder: DecoderKind::parse(&l.decoder)
                .ok_or_else(|| UsageError(format!("decoder {:?}", l.decoder)))?,
            model_type: l.model.type_name().into(),
            learner: l.model.build(&cfg.features)?,
            space: ClutterActions::new(cfg.clutter.features.clone()),
        })
    }
}

/// What the loop needs from an environment: the env itself, experts, and
/// the evaluation and validation protocols. One implementation per env.
pub trait Kit: Sync {
    type E: Env;
    type Space: LocalActionSpace<<Self::E as Env>::State, Action = <Self::E as Env>::Action> + Clone + Sync;
    fn make_env(&self) -> anyhow::Result<Self::E>;
    fn make_expert(&self, env: &Self::E, seed: u64) -> Box<dyn Expert<Self::E> + Send>;
    /// The evaluation and the validation protocol.
    fn protocols(&self, env: &mut Self::E) -> anyhow::Result<Protocols<Self::E>>;
}

/// The evaluation and the validation protocol of a kit.
pub type Protocols<E> = (Proto<E>, Proto<E>);

/// A protocol shared by the worker threads.
pub type Proto<E> = Box<dyn Protocol<E> + Sync>;

/// The minesweeper kit.
pub struct MineKit<'a>(pub &'a DaggerConfig);

impl Kit for MineKit<'_> {
    type E = Minesweeper;
    type Space = MineActions;
    /// The env with both protocols' (pose, start) pairs reserved, so every
    /// roll-in and held-out episode is disjoint from them.
    fn make_env(&self) -> anyhow::Result<Minesweeper> {
        let mut env = Minesweeper::new(self.0.board.clone())?;
        let (test, validation) = self.trials(&env);
        env.reserve(test.iter().chain(&validation).map(|t| (t.pose_id, t.start)))?;
        Ok(env)
    }
    fn make_expert(&self, _env: &Minesweeper, seed: u64) -> Box<dyn Expert<Minesweeper> + Send> {
        experts::by_name(&self.0.expert, seed).expect("validated expert")
    }
    fn protocols(&self, env: &mut Minesweeper) -> anyhow::Result<Protocols<Minesweeper>> {
        let (test, validation) = self.trials(env);
        Ok((Box::new(MineProtocol(test)), Box::new(MineProtocol(validation))))
    }
}

impl MineKit<'_> {
    /// The test trials, and the validation trials drawn disjoint from them.
    pub fn trials(&self, env: &Minesweeper) -> (Vec<mine::TrialSpec>, Vec<mine::TrialSpec>) {
        let c = self.0;
        let test =
            mine::trials(env, c.seed, c.protocol.poses, c.protocol.starts, "eval", &Default::default());
        let taken = test.iter().map(|t| (t.pose_id, t.start)).collect();
        let validation =
            mine::trials(env, c.seed, c.validation.poses, c.validation.starts, "validation", &taken);
        (test, validation)
    }
}

/// Clutter scenes (placement seed, layout seed) as a protocol.
pub struct ClutterProtocol(pub Vec<(u64, u64)>);

impl Protocol<Clutter> for ClutterProtocol {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn start(&self, env: &mut Clutter, i: usize) {
        let (p, l) = self.0[i];
        env.try_reset_with(p, l).expect("protocol scenes are checked when the protocol is made");
    }
}

/// The clutter kit.
pub struct ClutterKit<'a>(pub &'a DaggerConfig);

impl Kit for ClutterKit<'_> {
    type E = Clutter;
    type Space = ClutterActions;
    fn make_env(&self) -> anyhow::Result<Clutter> {
        Ok(Clutter::new(self.0.clutter.env.clone())?)
    }
    fn make_expert(&self, env: &Clutter, _seed: u64) -> Box<dyn Expert<Clutter> + Send> {
        hypodagger_experts::clutter::by_name(&self.0.expert, env).expect("validated expert")
    }
    fn protocols(&self, env: &mut Clutter) -> anyhow::Result<Protocols<Clutter>> {
        let c = self.0;
        let mut make = |stream: &str, p: &ProtocolConfig| -> anyhow::Result<ClutterProtocol> {
            let mut v = Vec::new();
            for i in 0..p.poses {
                for j in 0..p.starts {
                    let pair = (
                        derive(c.seed, &format!("{stream}-placement"), i as u64),
                        derive(c.seed, &format!("{stream}-layout"), j as u64),
                    );
                    env.try_reset_with(pair.0, pair.1)?;
                    v.push(pair);
                }
            }
            Ok(ClutterProtocol(v))
        };
        Ok((Box::new(make("eval", &c.protocol)?), Box::new(make("validation", &c.validation)?)))
    }
}

/// Shared, precomputed pieces.
struct Shared<E: Env> {
    eval: Proto<E>,
    validation: Proto<E>,
    heldout: Vec<(E::State, E::Action)>,
}

// ---- checkpoints -----------------------------------------------------------

const MAGIC: &[u8] = b"HYPODAGGER-CHECKPOINT 1\n";

#[derive(Serialize, Deserialize)]
struct CkptHeader {
    config_digest: u64,
    learner: String,
    method: Method,
    seed: u64,
    next_round: usize,
    labels_total: usize,
    exhausted: bool,
    curve: Vec<RoundMetrics>,
    fit_seconds: Vec<f64>,
    best_round: Option<usize>,
    data_len: usize,
    model_len: usize,
    best_len: usize,
    checksum: u64,
}

fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn ckpt_path(dir: &Path, learner: &str, seed: u64, method: Method) -> PathBuf {
    dir.join("checkpoints").join(learner).join(format!("seed{seed}-{}.ckpt", method.as_str()))
}

fn save_ckpt(
    path: &Path,
    digest: u64,
    learner: &str,
    method: Method,
    seed: u64,
    st: &DaggerState,
    fits: &[f64],
) -> anyhow::Result<()> {
    let data = st.data.to_bytes();
    let model = st.model.as_ref().map(|m| m.to_bytes()).transpose()?.unwrap_or_default();
    let best = st.best.as_ref().map(|(_, m)| m.to_bytes()).transpose()?.unwrap_or_default();
    let mut body = Vec::with_capacity(data.len() + model.len() + best.len());
    body.extend_from_slice(&data);
    body.extend_from_slice(&model);
    body.extend_from_slice(&best);
    let h = CkptHeader {
        config_digest: digest,
        learner: learner.into(),
        method,
        seed,
        next_round: st.next_round,
        labels_total: st.labels_total,
        exhausted: st.exhausted,
        curve: st.curve.clone(),
        fit_seconds: fits.to_vec(),
        best_round: st.best.as_ref().map(|b| b.0),
        data_len: data.len(),
        model_len: model.len(),
        best_len: best.len(),
        checksum: fnv(&body),
    };
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(serde_json::to_string(&h)?.as_bytes());
    out.push(b'\n');
    out.extend_from_slice(&body);
    write_atomic(path, &out)?;
    Ok(())
}

fn load_ckpt(path: &Path, digest: u64) -> Result<Option<(DaggerState, Vec<f64>)>, UsageError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(UsageError(format!("cannot read checkpoint {}: {e}", path.display()))),
    };
    let bad = |why: &str| {
        UsageError(format!(
            "checkpoint {} is corrupt or truncated ({why}); delete it to redo that run",
            path.display()
        ))
    };
    let rest = bytes.strip_prefix(MAGIC).ok_or_else(|| bad("not a hypodagger checkpoint"))?;
    let nl = rest.iter().position(|&b| b == b'\n').ok_or_else(|| bad("no header"))?;
    let h: CkptHeader = serde_json::from_slice(&rest[..nl]).map_err(|e| bad(&format!("header: {e}")))?;
    let body = &rest[nl + 1..];
    if body.len() != h.data_len + h.model_len + h.best_len || fnv(body) != h.checksum {
        return Err(bad("length or checksum mismatch"));
    }
    if h.config_digest != digest {
        return Err(UsageError(format!("checkpoint {} was written by a different config", path.display())));
    }
    let data = Dataset::from_bytes(&body[..h.data_len]).ok_or_else(|| bad("dataset"))?;
    let load = |b: &[u8]| -> Result<Option<Box<dyn Model>>, UsageError> {
        if b.is_empty() {
            Ok(None)
        } else {
            load_model(b).map(Some).map_err(|e| bad(&format!("model: {e}")))
        }
    };
    let model = load(&body[h.data_len..h.data_len + h.model_len])?;
    let best = load(&body[h.data_len + h.model_len..])?;
    let best = match (h.best_round, best) {
        (Some(r), Some(m)) => Some((r, m)),
        (None, None) => None,
        _ => return Err(bad("selected model")),
    };
    if h.curve.len() != h.next_round || h.fit_seconds.len() != h.next_round {
        return Err(bad("curve length"));
    }
    let st = DaggerState {
        next_round: h.next_round,
        data,
        model,
        best,
        curve: h.curve,
        labels_total: h.labels_total,
        exhausted: h.exhausted,
    };
    Ok(Some((st, h.fit_seconds)))
}

// ---- one job -----------------------------------------------------------------

struct JobCtx<'a, K: Kit> {
    kit: &'a K,
    cfg: &'a DaggerConfig,
    plugged: &'a [Plugged<K::Space>],
    shared: &'a Shared<K::E>,
    /// Where checkpoints go; `None`: no checkpoints.
    dir: Option<&'a Path>,
    digest: u64,
    halt: Halt,
}

/// A job's result: its runs, `None` if stopped early, or the error.
type JobOutcome = anyhow::Result<Option<Vec<RunResult>>>;

/// Run (or resume) one learner on one seed: DAgger, then the BC baseline.
/// Returns `None` if it stopped early (`--stop-after`).
/// `on_round` gets a status line after every round, `warn` a warning.
fn run_job<K: Kit>(
    ctx: &JobCtx<K>,
    li: usize,
    seed: u64,
    on_round: &dyn Fn(&str),
    warn: &dyn Fn(&str),
) -> JobOutcome {
    let cfg = ctx.cfg;
    let entry = &ctx.plugged[li];
    let kind = entry.decoder;
    let decoding = Decoding {
        space: entry.space.clone(),
        decoder: Decoder {
            kind,
            extra_negatives: if kind == DecoderKind::Be { cfg.dagger.be_negatives } else { 0 },
        },
    };
    let learner = entry.learner.as_ref();
    let run_seed = derive(cfg.seed, "dagger-seed", seed);
    let mut env = ctx.kit.make_env()?;
    let mut expert = ctx.kit.make_expert(&env, derive(run_seed, "expert", 0));
    let mut out = Vec::new();
    let mut targets: Vec<usize> = Vec::new();
    let methods: &[Method] =
        if cfg.dagger.baseline { &[Method::Dagger, Method::Bc] } else { &[Method::Dagger] };
    for &method in methods {
        let bc_schedule = Schedule::Constant { beta: 1.0 };
        let schedule = if method == Method::Bc { &bc_schedule } else { &cfg.dagger.schedule };
        let settings = DaggerSettings {
            rounds: if method == Method::Bc { targets.len() } else { cfg.dagger.rounds },
            episodes_per_round: cfg.dagger.episodes_per_round,
            label_budget: cfg.dagger.label_budget,
            warm_start: cfg.dagger.warm_start && learner.supports_warm_start(),
            selection: cfg.dagger.selection,
            seed: run_seed,
        };
        let path = ctx.dir.map(|d| ckpt_path(d, &entry.name, seed, method));
        let loaded = match &path {
            Some(p) => load_ckpt(p, ctx.digest)?,
            None => None,
        };
        let (mut state, mut fits) = loaded.unwrap_or_else(|| {
            (DaggerState::new(hypodagger::dagger::Decode::empty_dataset(&decoding)), Vec::new())
        });
        let mut dagger = Dagger {
            env: &mut env,
            expert: expert.as_mut(),
            decode: &decoding,
            learner,
            schedule,
            settings: &settings,
            eval: ctx.shared.eval.as_ref(),
            validation: ctx.shared.validation.as_ref(),
            heldout: &ctx.shared.heldout,
            label_targets: if method == Method::Bc { Some(&targets) } else { None },
            stream: method.as_str(),
        };
        while !dagger.done(&state) {
            if ctx.halt.stop_after.is_some_and(|k| state.next_round > k) {
                return Ok(None);
            }
            if let Some(k) = ctx.halt.fail_after.filter(|&k| state.next_round > k) {
                anyhow::bail!("{} seed {seed}: simulated failure after round {k} (--fail-after)", entry.name);
            }
            let m = dagger.round(&mut state)?;
            fits.push(m.fit_seconds);
            for u in &m.unconverged {
                warn(&format!(
                    "{} seed {seed} {} round {}: the solver stopped at its iteration cap before converging ({u}); raise the cap or loosen the tolerance",
                    entry.name,
                    method.as_str(),
                    m.round
                ));
            }
            if let Some(p) = &path {
                save_ckpt(p, ctx.digest, &entry.name, method, seed, &state, &fits)?;
            }
            on_round(&format!(
                "{} seed {seed} {} round {}/{}: success {:.2}, labels {}, {} samples, fit {:.2}s",
                entry.name,
                method.as_str(),
                m.round + 1,
                settings.rounds,
                m.eval.success_rate,
                m.labels_total,
                m.dataset_size,
                m.fit_seconds
            ));
        }
        if method == Method::Dagger {
            targets = state.curve.iter().map(|m| m.labels_total).collect();
        }
        let (selected_round, selected_model) = match state.best.take() {
            Some((r, m)) => (r, Some(m)),
            None => (0, None),
        };
        out.push(RunResult {
            learner: entry.name.clone(),
            decoder: entry.decoder.as_str().into(),
            model: entry.model_type.clone(),
            method,
            seed,
            curve: state.curve,
            selected_round,
            fit_seconds: fits,
            selected_model,
        });
    }
    Ok(Some(out))
}

// ---- outputs ---------------------------------------------------------------

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:.6}"))
}

/// `curve.csv`: one row per learner, method, seed and round.
pub fn curve_csv(runs: &[RunResult]) -> String {
    let mut s = String::from(
        "learner,decoder,model,method,seed,round,beta,labels,labels_total,episodes,dataset_size,success_rate,successes,trials,mean_actions,fail_mine,fail_budget,fail_no_action,agreement,val_success_rate,selected\n",
    );
    for r in runs {
        for m in &r.curve {
            let f = |k: &str| m.eval.failures.get(k).copied().unwrap_or(0);
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{:.6},{},{},{},{},{:.6},{},{},{},{},{},{},{:.6},{:.6},{}",
                r.learner,
                r.decoder,
                r.model,
                r.method.as_str(),
                r.seed,
                m.round,
                m.beta,
                m.labels,
                m.labels_total,
                m.episodes,
                m.dataset_size,
                m.eval.success_rate,
                m.eval.successes,
                m.eval.trials,
                opt(m.eval.mean_actions),
                f("mine"),
                f("budget"),
                f("no-action"),
                m.agreement,
                m.validation.success_rate,
                m.round == r.selected_round
            );
        }
    }
    s
}

/// The learner names of `runs`, in order of first appearance.
pub fn learner_names(runs: &[RunResult]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for r in runs {
        if !v.contains(&r.learner) {
            v.push(r.learner.clone());
        }
    }
    v
}

/// Mean and 95% interval over seeds, per round, of `value`.
fn band(
    runs: &[&RunResult],
    x: impl Fn(&RoundMetrics) -> f64,
    value: impl Fn(&RoundMetrics) -> Option<f64>,
) -> Vec<(f64, f64, f64, f64)> {
    let rounds = runs.iter().map(|r| r.curve.len()).min().unwrap_or(0);
    (0..rounds)
        .map(|i| {
            let xs: Vec<f64> = runs.iter().map(|r| x(&r.curve[i])).collect();
            let vs: Vec<f64> = runs.iter().filter_map(|r| value(&r.curve[i])).collect();
            let m = mean_ci(&vs);
            let xm = xs.iter().sum::<f64>() / xs.len() as f64;
            (xm, m.mean, m.mean - m.half_width, m.mean + m.half_width)
        })
        .collect()
}

/// The learning-curve figure.
pub fn figure(cfg: &DaggerConfig, runs: &[RunResult]) -> Figure {
    let mut panels = Vec::new();
    type Metric = fn(&RoundMetrics) -> Option<f64>;
    let metrics: [(&str, &str, Metric); 2] = [
        ("success rate", "success rate", |m| Some(m.eval.success_rate)),
        ("mean actions (successes)", "actions", |m| m.eval.mean_actions),
    ];
    type Axis = fn(&RoundMetrics) -> f64;
    let axes: [(&str, Axis); 2] =
        [("round", |m| m.round as f64), ("expert labels", |m| m.labels_total as f64)];
    for (title, ylab, metric) in metrics {
        for (xlab, axis) in axes {
            let mut series = Vec::new();
            for (li, name) in learner_names(runs).iter().enumerate() {
                for method in [Method::Dagger, Method::Bc] {
                    let rs: Vec<&RunResult> =
                        runs.iter().filter(|r| &r.learner == name && r.method == method).collect();
                    if rs.is_empty() {
                        continue;
                    }
                    series.push(Series {
                        name: format!(
                            "{} {}",
                            name,
                            if method == Method::Dagger { "DAgger" } else { "BC (same labels)" }
                        ),
                        color: plot::palette(li),
                        dashed: method == Method::Bc,
                        points: band(&rs, axis, metric),
                    });
                }
            }
            panels.push(Panel {
                title: format!("{title} vs {xlab}"),
                x_label: xlab.into(),
                y_label: ylab.into(),
                series,
            });
        }
    }
    Figure {
        title: format!("{}: {} on {} seeds (mean, 95% CI)", cfg.name, cfg.env, cfg.seeds.len()),
        columns: 2,
        panels,
    }
}

/// Per learner and method: the selected rounds' evaluation over seeds.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub learner: String,
    pub method: Method,
    pub seeds: usize,
    pub success_rate: f64,
    pub success_ci95: f64,
    pub mean_actions: Option<f64>,
    /// Mean expert labels of the selected rounds.
    pub labels_total: f64,
}

pub fn summaries(runs: &[RunResult]) -> Vec<Summary> {
    let mut v = Vec::new();
    for name in learner_names(runs) {
        for method in [Method::Dagger, Method::Bc] {
            let rs: Vec<&RunResult> =
                runs.iter().filter(|r| r.learner == name && r.method == method).collect();
            if rs.is_empty() {
                continue;
            }
            let sel: Vec<&RoundMetrics> = rs.iter().map(|r| &r.curve[r.selected_round]).collect();
            let sr = mean_ci(&sel.iter().map(|m| m.eval.success_rate).collect::<Vec<_>>());
            let acts: Vec<f64> = sel.iter().filter_map(|m| m.eval.mean_actions).collect();
            v.push(Summary {
                learner: name.clone(),
                method,
                seeds: rs.len(),
                success_rate: sr.mean,
                success_ci95: sr.half_width,
                mean_actions: (!acts.is_empty()).then(|| acts.iter().sum::<f64>() / acts.len() as f64),
                labels_total: sel.iter().map(|m| m.labels_total as f64).sum::<f64>() / sel.len() as f64,
            });
        }
    }
    v
}

// ---- the command -----------------------------------------------------------

/// Options of `hypodagger dagger`.
pub struct Options {
    pub out: PathBuf,
    pub resume: bool,
    pub threads: usize,
    /// Test hooks: end every run early.
    pub halt: Halt,
}

/// Test hooks that end every run after a round: as if interrupted
/// (`stop_after`, resumable) or as if that round had failed (`fail_after`).
#[derive(Clone, Copy, Debug, Default)]
pub struct Halt {
    pub stop_after: Option<usize>,
    pub fail_after: Option<usize>,
}

/// What a finished run wrote.
pub struct Outcome {
    pub summaries: Vec<Summary>,
    pub dir: PathBuf,
    pub stopped: bool,
    /// `--resume` found the run in `dir` finished (same config): nothing ran.
    pub already_finished: bool,
}

fn first_difference(a: &str, b: &str) -> String {
    for (i, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            return format!("line {}: `{}` there, `{}` here", i + 1, x.trim(), y.trim());
        }
    }
    "their lengths differ".into()
}

/// Run (or with `opts.resume` continue) the config's DAgger runs. The run is
/// built in `DIR.partial/` and replaces `opts.out` only once it has finished
/// ([`crate::outdir`]); `--resume` continues `DIR.partial/` and deletes nothing.
pub fn run(cfg: &DaggerConfig, opts: &Options, progress: &Progress) -> anyhow::Result<Outcome> {
    let dir = &opts.out;
    let toml_text = cfg.to_toml();
    let digest = fnv(toml_text.as_bytes());
    let same_config = |saved: &Path, whose: &str| -> Result<(), UsageError> {
        let old = std::fs::read_to_string(saved).map_err(|e| {
            UsageError(format!(
                "--resume {}: no run to resume there ({}: {e})",
                dir.display(),
                saved.display()
            ))
        })?;
        if old != toml_text {
            return Err(UsageError(format!(
                "--resume {}: the {whose} there was made by a different config ({}); resume with the same config or use another --out",
                dir.display(),
                first_difference(&old, &toml_text)
            )));
        }
        Ok(())
    };
    let staged = if opts.resume {
        match crate::outdir::Staged::unfinished(dir)? {
            Some(st) => {
                same_config(&st.path().join("config.toml"), "unfinished run")?;
                // Check every checkpoint before any run continues, so a corrupt
                // one stops the resume before anything is written.
                for l in &cfg.learners {
                    for &seed in &cfg.seeds {
                        for m in [Method::Dagger, Method::Bc] {
                            load_ckpt(&ckpt_path(st.path(), &l.name, seed, m), digest)?;
                        }
                    }
                }
                st
            }
            None => {
                same_config(&dir.join("config.toml"), "run")?;
                return Ok(Outcome {
                    summaries: Vec::new(),
                    dir: dir.clone(),
                    stopped: false,
                    already_finished: true,
                });
            }
        }
    } else {
        let st = crate::outdir::Staged::fresh(dir, &crate::outdir::note)?;
        write_atomic(&st.path().join("config.toml"), toml_text.as_bytes())?;
        st
    };
    let (d, stop, threads) = (Some(staged.path()), opts.halt, opts.threads);
    let (runs, stopped) = if cfg.env == "clutter" {
        let plugged: Vec<Plugged<ClutterActions>> = cfg
            .learners
            .iter()
            .map(|l| Plugged::from_clutter_entry(cfg, l))
            .collect::<anyhow::Result<_>>()?;
        engine(&ClutterKit(cfg), cfg, &plugged, d, digest, stop, threads, progress)?
    } else {
        let plugged: Vec<Plugged> =
            cfg.learners.iter().map(|l| Plugged::from_entry(cfg, l)).collect::<anyhow::Result<_>>()?;
        engine(&MineKit(cfg), cfg, &plugged, d, digest, stop, threads, progress)?
    };
    if stopped {
        return Ok(Outcome {
            summaries: Vec::new(),
            dir: dir.clone(),
            stopped: true,
            already_finished: false,
        });
    }
    write_outputs(cfg, &runs, staged.path())?;
    staged.commit("dagger")?;
    Ok(Outcome { summaries: summaries(&runs), dir: dir.clone(), stopped: false, already_finished: false })
}

/// Run DAgger (and the BC baseline if the config asks) for learners that
/// need not come from a config — the loop a custom learner plugs into. No
/// checkpoints; returns every run, in the order learners x seeds.
pub fn run_plugged(
    cfg: &DaggerConfig,
    plugged: &[Plugged],
    threads: usize,
) -> anyhow::Result<Vec<RunResult>> {
    Ok(engine(&MineKit(cfg), cfg, plugged, None, 0, Halt::default(), threads, &Progress::new(true))?.0)
}

/// The jobs (learner x seed) on `threads` worker threads; results in job order.
#[allow(clippy::too_many_arguments)]
fn engine<K: Kit>(
    kit: &K,
    cfg: &DaggerConfig,
    plugged: &[Plugged<K::Space>],
    dir: Option<&Path>,
    digest: u64,
    halt: Halt,
    threads: usize,
    progress: &Progress,
) -> anyhow::Result<(Vec<RunResult>, bool)>
where
    <K::E as Env>::State: Clone + Sync,
    <K::E as Env>::Action: Sync,
{
    // Every learner's hyper-parameters, before any work (a plugged-in
    // learner's too; config learners were checked when the config loaded).
    for p in plugged {
        p.learner.validate().map_err(|e| UsageError(format!("learner {}: {e}", p.name)))?;
    }
    let mut env = kit.make_env()?;
    let mut expert = kit.make_expert(&env, derive(cfg.seed, "heldout-expert", 0));
    let heldout_seeds: Vec<u64> =
        (0..cfg.heldout_episodes as u64).map(|i| derive(cfg.seed, "heldout", i)).collect();
    let (eval, validation) = kit.protocols(&mut env)?;
    let heldout = expert_states(&mut env, expert.as_mut(), &heldout_seeds);
    let shared = Shared { eval, validation, heldout };
    let jobs: Vec<(usize, u64)> =
        (0..plugged.len()).flat_map(|li| cfg.seeds.iter().map(move |&s| (li, s))).collect();
    let ctx = JobCtx { kit, cfg, plugged, shared: &shared, dir, digest, halt };
    let results: Mutex<Vec<Option<JobOutcome>>> = Mutex::new((0..jobs.len()).map(|_| None).collect());
    let next = AtomicUsize::new(0);
    // After a job fails, the workers start no new ones (its error is reported).
    let failed = std::sync::atomic::AtomicBool::new(false);
    let per_job = (cfg.dagger.rounds * if cfg.dagger.baseline { 2 } else { 1 }) as u64;
    let items: Vec<(u64, String)> =
        plugged.iter().map(|p| (per_job * cfg.seeds.len() as u64, p.name.clone())).collect();
    let bars = progress.bars(&items);
    std::thread::scope(|sc| {
        for _ in 0..threads.clamp(1, jobs.len().max(1)) {
            sc.spawn(|| loop {
                let j = next.fetch_add(1, Ordering::SeqCst);
                if j >= jobs.len() || failed.load(Ordering::SeqCst) {
                    break;
                }
                let (li, seed) = jobs[j];
                let bar = &bars.bars[li];
                let on_round = |msg: &str| {
                    bar.inc();
                    bar.message(msg);
                };
                let r = run_job(&ctx, li, seed, &on_round, &|msg| bar.warn(msg));
                if r.is_err() {
                    failed.store(true, Ordering::SeqCst);
                }
                results.lock().expect("no poisoned lock")[j] = Some(r);
            });
        }
    });
    bars.bars.iter().for_each(|b| b.finish());
    let mut runs = Vec::new();
    let mut stopped = false;
    let results = results.into_inner().expect("no poisoned lock");
    // The first failed job's error, in job order; without one every job ran.
    for r in results.into_iter().flatten() {
        match r {
            Ok(Some(v)) => runs.extend(v),
            Ok(None) => stopped = true,
            Err(e) => return Err(e),
        }
    }
    Ok((runs, stopped))
}

fn write_outputs(cfg: &DaggerConfig, runs: &[RunResult], dir: &Path) -> anyhow::Result<()> {
    write_atomic(&dir.join("curve.csv"), curve_csv(runs).as_bytes())?;
    let json = serde_json::json!({
        "name": cfg.name,
        "env": cfg.env,
        "expert": cfg.expert,
        "seeds": cfg.seeds,
        "runs": runs,
        "summary": summaries(runs),
    });
    write_atomic(&dir.join("curve.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    let fig = figure(cfg, runs);
    write_atomic(&dir.join("curve.svg"), plot::svg(&fig).as_bytes())?;
    plot::png(&fig).save_png(&dir.join("curve.png"))?;
    let mut t = String::from("learner,method,seed,round,fit_seconds\n");
    for r in runs {
        for (i, s) in r.fit_seconds.iter().enumerate() {
            let _ = writeln!(t, "{},{},{},{},{:.4}", r.learner, r.method.as_str(), r.seed, i, s);
        }
    }
    write_atomic(&dir.join("timing.csv"), t.as_bytes())?;
    for r in runs.iter().filter(|r| r.method == Method::Dagger) {
        if let Some(m) = &r.selected_model {
            let p = dir.join("models").join(format!("{}-seed{}.{}", r.learner, r.seed, m.file_extension()));
            write_atomic(&p, &m.to_bytes()?)?;
        }
    }
    Ok(())
}

/// A short table of the summaries, for stdout.
pub fn summary_text(o: &Outcome) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<12} {:<7} {:>6} {:>22} {:>13} {:>18}",
        "learner", "method", "seeds", "success (selected round)", "mean actions", "labels (selected)"
    );
    for x in &o.summaries {
        let _ = writeln!(
            s,
            "{:<12} {:<7} {:>6} {:>15.3} ± {:<5.3} {:>13} {:>18.0}",
            x.learner,
            x.method.as_str(),
            x.seeds,
            x.success_rate,
            x.success_ci95,
            x.mean_actions.map_or("–".into(), |v| format!("{v:.2}")),
            x.labels_total
        );
    }
    let d = o.dir.display();
    let _ =
        writeln!(s, "curves: {d}/curve.csv, {d}/curve.json (timing: {d}/timing.csv, models: {d}/models/)");
    let _ = writeln!(s, "plots:  {d}/curve.png, {d}/curve.svg");
    s
}
