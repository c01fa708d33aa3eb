//! DAgger run configs (TOML): the `[dagger]` loop, the learners, the
//! protocols and either env's section, all validated when they load.

use crate::engine::config::{ConfigError, ProtocolConfig};
use crate::UsageError;
use hypodagger::dagger::{Query, Schedule, Selection};
use hypodagger::features::TemplateFeaturizer;
use hypodagger_envs::clutter::actions::ClutterFeatures;
use hypodagger_envs::clutter::Clutter;
use hypodagger_envs::minesweeper::MinesweeperConfig;
use hypodagger_experts::minesweeper as experts;
use hypodagger_policies::{DecoderKind, LearnerSpec};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The expert name of a person at the terminal (`hypodagger dagger` asks
/// them through [`crate::envs::minesweeper::human`]).
pub const HUMAN: &str = "human";

/// The embedded default (`runs/configs/dagger.toml`).
pub const DEFAULT_TOML: &str = include_str!("../../../configs/dagger.toml");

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
    /// Which visited states are labelled (default: all, plain DAgger);
    /// a learner's own `query` overrides it.
    #[serde(skip_serializing_if = "is_all")]
    pub query: Query,
}

fn is_all(q: &Query) -> bool {
    *q == Query::All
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
            query: Query::All,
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
    /// Which states this learner's DAgger run labels (default: `[dagger] query`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub query: Option<Query>,
}

impl LearnerEntry {
    /// The decoder, parsed (validated when the config loads).
    pub fn decoder_kind(&self) -> Result<DecoderKind, UsageError> {
        DecoderKind::parse(&self.decoder)
            .ok_or_else(|| UsageError(format!("learner {}: decoder {:?}", self.name, self.decoder)))
    }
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
    /// The `optimal` expert's settings (minesweeper).
    pub optimal: hypodagger_experts::optimal::OptimalConfig,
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
            query: None,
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
            protocol: ProtocolConfig { poses: 10, starts: 10, ..Default::default() },
            validation: ProtocolConfig { poses: 20, starts: 10, ..Default::default() },
            clutter: ClutterSection::default(),
            optimal: Default::default(),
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
        let cfg: DaggerConfig = crate::engine::config::from_toml(text, origin)?;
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
        let person = self.expert == HUMAN && self.env == "minesweeper";
        if !(names.contains(&self.expert.as_str()) || person) {
            return Err(format!(
                "expert = {:?} is not a {} expert; known: {}{}",
                self.expert,
                self.env,
                names.join(", "),
                if self.env == "minesweeper" { ", human (a person at the terminal)" } else { "" }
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
        d.query.validate().map_err(|e| format!("dagger.{e}"))?;
        for (i, l) in self.learners.iter().enumerate() {
            if let Some(q) = &l.query {
                q.validate().map_err(|e| format!("learners[{i}].{e}"))?;
            }
        }
        if self.expert == HUMAN {
            if self.env != "minesweeper" {
                return Err(format!(
                    "expert = \"human\": env = {:?} has no terminal view (minesweeper only)",
                    self.env
                ));
            }
            if d.baseline {
                return Err("expert = \"human\" with dagger.baseline = true: the BC baseline would ask the person for as many labels again; set baseline = false".into());
            }
            if self.heldout_episodes > 0 {
                return Err(format!(
                    "expert = \"human\" with heldout_episodes = {}: the agreement metric would ask the person to play them first; set heldout_episodes = 0",
                    self.heldout_episodes
                ));
            }
        }
        for (what, p) in [("protocol", &self.protocol), ("validation", &self.validation)] {
            if p.exhaustive {
                return Err(format!(
                    "{what}.exhaustive = true: the exhaustive protocol is for `table` configs; a DAgger run evaluates every round on sampled trials"
                ));
            }
            if p.poses == 0 || p.starts == 0 {
                return Err(format!(
                    "{what}.poses x {what}.starts = {} x {}: needs at least one trial",
                    p.poses, p.starts
                ));
            }
            let what = format!("{what}.poses x {what}.starts");
            check::product(&what, &[p.poses, p.starts], limits::EPISODES)?;
        }
        let v = &self.validation;
        if !v.boards.is_empty() || v.budget_per_cell.is_some() || v.budget_per_side.is_some() {
            return Err(
                "validation.boards / budget_per_*: the validation protocol (which selects the round) \
                 is played on the training board; give an evaluation board in [protocol]"
                    .into(),
            );
        }
        if !self.protocol.boards.is_empty() {
            if self.env != "minesweeper" {
                return Err(format!(
                    "protocol.boards: env = {:?} has no boards (minesweeper only)",
                    self.env
                ));
            }
            if self.protocol.boards.len() > 1 {
                return Err(format!(
                    "protocol.boards lists {} boards: a DAgger run evaluates its rounds on one board \
                     (a table config takes several)",
                    self.protocol.boards.len()
                ));
            }
        }
        self.protocol.validate(&self.board)?;
        if self.learners.is_empty() {
            return Err("learners is empty: add at least one [[learners]] entry".into());
        }
        check::count("learners: number of entries", self.learners.len(), 1, 100)?;
        self.optimal.validate()?;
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
            let learner =
                l.model.build(self.featurizer(l)).map_err(|e| format!("learners[{i}].model: {e}"))?;
            if learner.wants_costs() {
                // AggreVaTe: states are labelled with the expert's cost-to-go of every action.
                if l.decoder != "MC" {
                    return Err(format!(
                        "learners[{i}] ({:?}): a cost-sensitive model (type = {:?}) needs decoder = \"MC\", not {:?}",
                        l.name,
                        l.model.type_name(),
                        l.decoder
                    ));
                }
                // Exact kernel ridge is refused past `max_rows` at fit time: refuse the run now
                // when the labels it may collect (one row each for MC) could exceed it.
                if let hypodagger_policies::LearnerSpec::Csoaa(c) = &l.model {
                    let d = &self.dagger;
                    let rows = d.label_budget.unwrap_or(
                        d.rounds.saturating_mul(d.episodes_per_round).saturating_mul(self.board.max_actions),
                    );
                    if c.regressor == hypodagger_policies::csoaa::Regressor::Kernel && rows > c.max_rows {
                        return Err(format!(
                            "learners[{i}] ({:?}): max_rows = {} but the run may collect {rows} labels (dagger.label_budget, or rounds x episodes_per_round x board.max_actions); raise max_rows or set a label budget",
                            l.name, c.max_rows
                        ));
                    }
                }
                if self.env != "minesweeper"
                    || !hypodagger_experts::minesweeper::COST_EXPERTS.contains(&self.expert.as_str())
                {
                    return Err(format!(
                        "learners[{i}] ({:?}): a cost-sensitive model needs an expert with a cost-to-go of every action ({} on minesweeper); expert = {:?} on {} gives none",
                        l.name,
                        hypodagger_experts::minesweeper::COST_EXPERTS.join(", "),
                        self.expert,
                        self.env
                    ));
                }
            }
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

    #[test]
    fn human_and_query_settings_are_checked() {
        let e = |extra: &str| DaggerConfig::parse(&format!("name = \"x\"\n{extra}"), "t").unwrap_err().0;
        let human = "expert = \"human\"\nheldout_episodes = 0\n";
        assert!(e(&format!("{human}[dagger]\nbaseline = true")).contains("baseline = false"));
        assert!(e("expert = \"human\"\n[dagger]\nbaseline = false").contains("heldout_episodes = 50"));
        let ok =
            DaggerConfig::parse(&format!("name = \"x\"\n{human}[dagger]\nbaseline = false"), "t").unwrap();
        assert_eq!(ok.expert, HUMAN);
        assert!(e("[dagger]\nquery = { kind = \"margin\", threshold = -0.5 }")
            .contains("dagger.query.threshold = -0.5"));
        assert!(e("[[learners]]\nname = \"a\"\ndecoder = \"MC\"\nmodel = { type = \"svm\" }\nquery = { kind = \"ensemble\", members = 1, threshold = 0.0 }")
            .contains("learners[0].query.members = 1"));
        assert!(e("[dagger]\nquery = { kind = \"sometimes\" }").contains("sometimes"));
        // The default query is not written out (old configs keep their bytes).
        assert!(!DaggerConfig::default().to_toml().contains("query"));
    }

    #[test]
    fn evaluation_boards_are_checked() {
        let e = |extra: &str| DaggerConfig::parse(&format!("name = \"x\"\n{extra}"), "t").unwrap_err().0;
        let ok =
            DaggerConfig::parse("name = \"x\"\n[protocol]\nboards = [[20, 20]]\nbudget_per_side = 10", "t");
        assert_eq!(ok.unwrap().protocol.eval_board(&MinesweeperConfig::default(), 0).max_actions, 200);
        assert!(e("[protocol]\nboards = [[20, 20], [30, 30]]\nbudget_per_cell = 1").contains("one board"));
        assert!(e("[protocol]\nbudget_per_cell = 1").contains("protocol.boards is empty"));
        assert!(e("[validation]\nboards = [[20, 20]]\nbudget_per_cell = 1").contains("validation.boards"));
        assert!(e("[protocol]\nboards = [[20, 20]]").contains("without a budget"));
    }
}
