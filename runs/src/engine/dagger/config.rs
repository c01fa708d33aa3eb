//! DAgger run configs (TOML): the `[dagger]` loop, the seeds, the learners
//! and the protocols, checked here; the env's own tables (the
//! minesweeper's `[board]`, `[features]`, `[optimal]`; the clutter env's
//! `[clutter]`) are parsed and checked by the env's entry, which keeps them
//! in [`DaggerConfig::section`]. Loading a config builds nothing.

use crate::engine::config::{ConfigError, ProtocolConfig};
use crate::UsageError;
use hypodagger::dagger::{Query, Schedule, Selection};
use hypodagger::features::TemplateFeaturizer;
use hypodagger_policies::{DecoderKind, LearnerSpec};
use serde::{Deserialize, Serialize};

/// The expert name of a person at the terminal (an env that can ask one
/// says so in its entry).
pub const HUMAN: &str = "human";

/// The top-level keys every DAgger config has; an env adds its own tables.
pub const KEYS: [&str; 10] = [
    "name",
    "env",
    "seed",
    "seeds",
    "expert",
    "heldout_episodes",
    "dagger",
    "protocol",
    "validation",
    "learners",
];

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
    /// B8 declines when it calls no neighbour actionable, as in the paper
    /// (`true`); `false`: it takes the best-scoring neighbour anyway.
    #[serde(skip_serializing_if = "crate::engine::config::is_true")]
    pub b8_declines: bool,
    /// Which visited states are labelled (default: all, plain DAgger);
    /// a learner's own `query` overrides it.
    #[serde(skip_serializing_if = "is_all")]
    pub query: Query,
    /// BE and B8: label every candidate the expert prices within this slack
    /// of its best as a positive (0: the best, 1: any progress), not only its
    /// choice; unset (the default): its choice. Needs an expert that prices
    /// actions (clutter's oracle).
    pub graded: Option<f64>,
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
            b8_declines: true,
            query: Query::All,
            graded: None,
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

/// A DAgger run config. Every field left out takes its default (the
/// values of the embedded `runs/configs/dagger.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DaggerConfig {
    pub name: String,
    /// The env's registry name (`""` until the registry fills in its default).
    pub env: String,
    pub seed: u64,
    pub seeds: Vec<u64>,
    pub expert: String,
    pub heldout_episodes: usize,
    /// The env's own tables, as its entry checked and completed them (its
    /// tasks read them back with their own types).
    #[serde(skip)]
    pub section: toml::Table,
    pub dagger: LoopConfig,
    pub protocol: ProtocolConfig,
    pub validation: ProtocolConfig,
    pub learners: Vec<LearnerEntry>,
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
            env: String::new(),
            seed: 2015,
            seeds: vec![1, 2, 3, 4, 5],
            expert: "info-gain".into(),
            heldout_episodes: 50,
            section: toml::Table::new(),
            dagger: LoopConfig::default(),
            protocol: ProtocolConfig { poses: 10, starts: 10, ..Default::default() },
            validation: ProtocolConfig { poses: 20, starts: 10, ..Default::default() },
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
    /// The generic part of `text` (types checked with line and column):
    /// every key but the env's tables, which stay in the text for its entry.
    pub fn parse_generic(text: &str, origin: &str) -> Result<DaggerConfig, ConfigError> {
        crate::engine::config::from_toml(text, origin)
    }

    /// Check every generic field (the env's entry checks the rest).
    pub fn validate(&self) -> Result<(), String> {
        use hypodagger::check::{self, limits};
        check::file_name("name", &self.name)?;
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
        if let Some(g) = d.graded {
            check::within("dagger.graded", g, 0.0, 1.0)?;
        }
        d.schedule.validate().map_err(|e| format!("dagger.{e}"))?;
        d.query.validate().map_err(|e| format!("dagger.{e}"))?;
        for (i, l) in self.learners.iter().enumerate() {
            if let Some(q) = &l.query {
                q.validate().map_err(|e| format!("learners[{i}].{e}"))?;
            }
        }
        if self.expert == HUMAN {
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
            if !p.split.is_test() {
                return Err(format!(
                    "{what}.split = \"validation\": a DAgger run plays its test protocol in [protocol] and its \
                     validation protocol in [validation]; split is for `table` configs"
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
        if self.protocol.boards.len() > 1 {
            return Err(format!(
                "protocol.boards lists {} boards: a DAgger run evaluates its rounds on one board \
                 (a table config takes several)",
                self.protocol.boards.len()
            ));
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
        }
        Ok(())
    }

    /// The config as TOML: the generic keys, then the env's tables in the
    /// place the embedded configs give them (after `heldout_episodes`).
    pub fn to_toml(&self) -> String {
        #[derive(Serialize)]
        struct Head<'a> {
            name: &'a str,
            env: &'a str,
            seed: u64,
            seeds: &'a [u64],
            expert: &'a str,
            heldout_episodes: usize,
        }
        #[derive(Serialize)]
        struct Tail<'a> {
            dagger: &'a LoopConfig,
            protocol: &'a ProtocolConfig,
            validation: &'a ProtocolConfig,
            learners: &'a [LearnerEntry],
        }
        let head = Head {
            name: &self.name,
            env: &self.env,
            seed: self.seed,
            seeds: &self.seeds,
            expert: &self.expert,
            heldout_episodes: self.heldout_episodes,
        };
        let tail = Tail {
            dagger: &self.dagger,
            protocol: &self.protocol,
            validation: &self.validation,
            learners: &self.learners,
        };
        let mut s = toml::to_string(&head).expect("configs serialise");
        for part in [toml::to_string(&self.section), toml::to_string(&tail)] {
            s.push('\n');
            s.push_str(&part.expect("configs serialise"));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<DaggerConfig, String> {
        let c = DaggerConfig::parse_generic(text, "t").map_err(|e| e.0)?;
        c.validate()?;
        Ok(c)
    }

    #[test]
    fn generic_settings_are_checked() {
        let e = |extra: &str| parse(&format!("name = \"x\"\n{extra}")).unwrap_err();
        let small = parse("name = \"x\"\n[dagger]\nrounds = 2").unwrap();
        assert_eq!((small.dagger.rounds, small.learners.len()), (2, 3));
        let human = "expert = \"human\"\nheldout_episodes = 0\n";
        assert!(e(&format!("{human}[dagger]\nbaseline = true")).contains("baseline = false"));
        assert!(e("expert = \"human\"\n[dagger]\nbaseline = false").contains("heldout_episodes = 50"));
        assert!(e("[dagger]\nquery = { kind = \"margin\", threshold = -0.5 }")
            .contains("dagger.query.threshold = -0.5"));
        assert!(e("[[learners]]\nname = \"a\"\ndecoder = \"MC\"\nmodel = { type = \"svm\" }\nquery = { kind = \"ensemble\", members = 1, threshold = 0.0 }")
            .contains("learners[0].query.members = 1"));
        assert!(e("[dagger]\nquery = { kind = \"sometimes\" }").contains("sometimes"));
        assert!(e("[protocol]\nboards = [[20, 20], [30, 30]]\nbudget_per_cell = 1").contains("one board"));
        assert!(e("[validation]\nboards = [[20, 20]]\nbudget_per_cell = 1").contains("validation.boards"));
        assert!(e("[protocol]\nsplit = \"validation\"").contains("protocol.split"));
        assert!(e("[validation]\nsplit = \"validation\"").contains("validation.split"));
        let b8 = parse("name = \"x\"\n[dagger]\nb8_declines = false").unwrap();
        assert!(!b8.dagger.b8_declines && b8.to_toml().contains("b8_declines = false"));
        assert!(!DaggerConfig::default().to_toml().contains("b8_declines"));
        // The default query is not written out (old configs keep their bytes).
        assert!(!DaggerConfig::default().to_toml().contains("query"));
    }

    #[test]
    fn the_env_tables_go_after_the_generic_keys() {
        let mut c = DaggerConfig { env: "e".into(), ..Default::default() };
        c.section.insert(
            "board".into(),
            toml::Value::Table(toml::Table::from_iter([("rows".to_string(), 7.into())])),
        );
        let t = c.to_toml();
        let (b, d) = (t.find("[board]").unwrap(), t.find("[dagger]").unwrap());
        assert!(t.find("heldout_episodes").unwrap() < b && b < d, "{t}");
        let back = DaggerConfig::parse_generic(&t, "t").unwrap();
        assert_eq!(back, DaggerConfig { section: toml::Table::new(), ..c });
    }
}
