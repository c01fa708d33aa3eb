//! Run configs (TOML). The default is embedded in the binary; every field is
//! validated before any work starts, with a message naming the field.

use super::boards::Boards;
use crate::engine::config::{from_toml, ConfigError, ProtocolConfig};
use hypodagger::features::TemplateFeaturizer;
use hypodagger_envs::minesweeper::MinesweeperConfig;
use hypodagger_policies::SvmConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The embedded default config (`runs/configs/default.toml`).
pub const DEFAULT_TOML: &str = include_str!("../../../configs/default.toml");

/// Demonstration settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemosConfig {
    pub expert: String,
    pub episodes: usize,
    pub be_negatives: usize,
    /// Recorded episodes (`hypodagger play --record`, or `episode` traces)
    /// to train on instead of `expert`'s: one file or several, relative to
    /// the config's folder. Every episode in them is used (`episodes` and
    /// `expert` are then not); a file from another board or shape is refused.
    #[serde(default, skip_serializing_if = "Vec::is_empty", deserialize_with = "one_or_many")]
    pub file: Vec<String>,
    /// A mixture of board sizes, `[rows, cols]` each: every episode is
    /// drawn on `[board]` or one of these, uniformly (the `demo-board`
    /// stream), with `[board]`'s shape and its budget per cell. Each board
    /// keeps the protocol's trials it would have as a test board reserved.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub boards: Vec<[usize; 2]>,
    /// The episodes of `file`, read and checked when the config is loaded.
    #[serde(skip)]
    pub recorded: std::sync::Arc<Vec<Recorded>>,
    /// Recorded episodes left out because they start on a test trial.
    #[serde(skip)]
    pub left_out: usize,
    /// Recorded episodes (of those kept) whose board — pose and start — an
    /// earlier one of the recording already had.
    #[serde(skip)]
    pub repeated: usize,
}

/// Fewer recorded episodes than this draw a warning from `table`.
pub const FEW_RECORDED: usize = 20;

/// One recorded episode, checked against the config's board by replaying it.
#[derive(Clone, Debug, PartialEq)]
pub struct Recorded {
    /// The file and the line of its header, for messages.
    pub origin: String,
    pub pose_id: usize,
    pub start: hypodagger::grid::Cell,
    pub actions: Vec<hypodagger::grid::Cell>,
}

/// A string or a list of strings.
fn one_or_many<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(String),
        Many(Vec<String>),
    }
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(s) => vec![s],
        OneOrMany::Many(v) => v,
    })
}

/// Which rows the table has.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableConfig {
    pub agents: Vec<String>,
    pub experts: Vec<String>,
    /// B8 declines (fails `no-action`) when it calls no neighbour
    /// actionable, as in the paper (`true`); `false`: it takes the
    /// best-scoring neighbour anyway.
    #[serde(skip_serializing_if = "crate::engine::config::is_true")]
    pub b8_declines: bool,
}

/// A whole run config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    pub name: String,
    pub seed: u64,
    pub board: MinesweeperConfig,
    pub features: TemplateFeaturizer,
    pub demos: DemosConfig,
    pub svm: SvmConfig,
    pub protocol: ProtocolConfig,
    pub table: TableConfig,
    /// The `optimal` expert's settings (F, the state bound).
    pub optimal: hypodagger_experts::optimal::OptimalConfig,
}

impl Default for DemosConfig {
    fn default() -> Self {
        DemosConfig {
            expert: "info-gain".into(),
            episodes: 200,
            be_negatives: 8,
            file: Vec::new(),
            boards: Vec::new(),
            recorded: Default::default(),
            left_out: 0,
            repeated: 0,
        }
    }
}

impl Default for TableConfig {
    fn default() -> Self {
        TableConfig {
            agents: AGENT_NAMES.iter().map(|s| s.to_string()).collect(),
            experts: vec!["info-gain".into(), "oracle".into()],
            b8_declines: true,
        }
    }
}

impl Default for RunConfig {
    /// The same values as the embedded `default.toml` (a test checks it).
    fn default() -> Self {
        RunConfig {
            name: "default".into(),
            seed: 2015,
            board: MinesweeperConfig::default(),
            features: TemplateFeaturizer::default(),
            demos: DemosConfig::default(),
            svm: SvmConfig::default(),
            protocol: ProtocolConfig::default(),
            table: TableConfig::default(),
            optimal: Default::default(),
        }
    }
}

/// The agent names a table may list.
pub const AGENT_NAMES: [&str; 4] = ["MC", "BE", "B8", "HP"];

impl RunConfig {
    /// The embedded default.
    pub fn default_config() -> RunConfig {
        RunConfig::parse(DEFAULT_TOML, "the embedded default config")
            .expect("the embedded default config is valid")
    }

    /// Parse and validate TOML text; `origin` names the source in messages.
    pub fn parse(text: &str, origin: &str) -> Result<RunConfig, ConfigError> {
        let cfg: RunConfig = from_toml(text, origin)?;
        cfg.validate().map_err(|m| ConfigError(format!("{origin}: {m}")))?;
        Ok(cfg)
    }

    /// Read, parse and validate a config file. Loading builds nothing: the
    /// recordings of `demos.file` are read by
    /// [`super::recording::with_recorded`], which the commands that train call.
    pub fn load(path: &Path) -> Result<RunConfig, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("cannot read config {}: {e}", path.display())))?;
        RunConfig::parse(&text, &format!("config {}", path.display()))
    }

    /// Check every field.
    pub fn validate(&self) -> Result<(), String> {
        use hypodagger::check::{self, limits};
        check::file_name("name", &self.name)?;
        self.board.validate()?;
        self.features.validate()?;
        self.svm.validate().map_err(|e| e.to_string())?;
        self.optimal.validate()?;
        check::count("demos.episodes", self.demos.episodes, 1, limits::EPISODES)?;
        check::count("demos.be_negatives", self.demos.be_negatives, 0, limits::CELLS)?;
        check::product(
            "protocol.poses x protocol.starts",
            &[self.protocol.poses, self.protocol.starts],
            limits::EPISODES,
        )?;
        if !hypodagger_experts::minesweeper::EXPERT_NAMES.contains(&self.demos.expert.as_str()) {
            return Err(format!(
                "demos.expert = {:?} is not an expert; known: {}",
                self.demos.expert,
                hypodagger_experts::minesweeper::EXPERT_NAMES.join(", ")
            ));
        }
        if self.demos.episodes == 0 {
            return Err("demos.episodes = 0: the agents need at least one demonstration".into());
        }
        if self.protocol.poses == 0 {
            return Err("protocol.poses = 0: the protocol needs at least one trial".into());
        }
        if self.protocol.starts == 0 {
            return Err("protocol.starts = 0: the protocol needs at least one trial".into());
        }
        if self.protocol.exhaustive && !self.protocol.split.is_test() {
            return Err("protocol.split = \"validation\" with protocol.exhaustive = true: the exhaustive \
                 protocol's other half is the training's, so there is no validation half; drop one of them"
                .into());
        }
        for a in &self.table.agents {
            if !AGENT_NAMES.contains(&a.as_str()) {
                return Err(format!(
                    "table.agents contains {a:?}: not an agent; known: {}",
                    AGENT_NAMES.join(", ")
                ));
            }
        }
        for e in &self.table.experts {
            if !hypodagger_experts::minesweeper::EXPERT_NAMES.contains(&e.as_str()) {
                return Err(format!(
                    "table.experts contains {e:?}: not an expert; known: {}",
                    hypodagger_experts::minesweeper::EXPERT_NAMES.join(", ")
                ));
            }
        }
        self.protocol.validate_boards(&self.board)?;
        self.validate_demo_boards()?;
        if self.table.agents.is_empty() && self.table.experts.is_empty() {
            return Err("table.agents and table.experts are both empty: nothing to evaluate".into());
        }
        Ok(())
    }

    /// `demos.boards`: each a valid board of `[board]`'s shape, none twice
    /// nor `[board]`'s own size, not with a recording.
    fn validate_demo_boards(&self) -> Result<(), String> {
        let b = &self.demos.boards;
        if b.is_empty() {
            return Ok(());
        }
        if !self.demos.file.is_empty() {
            return Err(format!(
                "demos.boards = {b:?} with demos.file: a recording has its own board; drop one of them"
            ));
        }
        for (i, &[rows, cols]) in b.iter().enumerate() {
            if (rows, cols) == (self.board.rows, self.board.cols) {
                return Err(format!(
                    "demos.boards contains [{rows}, {cols}], the size of [board]: it is in the mixture already"
                ));
            }
            if b[..i].contains(&[rows, cols]) {
                return Err(format!("demos.boards contains [{rows}, {cols}] twice"));
            }
            self.demo_board(i).validate().map_err(|e| format!("demos.boards entry [{rows}, {cols}]: {e}"))?;
        }
        Ok(())
    }

    /// Board `i` of `demos.boards`: `[board]` at that size with its budget
    /// per cell (rounded up).
    pub fn demo_board(&self, i: usize) -> MinesweeperConfig {
        let [rows, cols] = self.demos.boards[i];
        let (r0, c0) = (self.board.rows, self.board.cols);
        MinesweeperConfig {
            rows,
            cols,
            max_actions: (self.board.max_actions * rows * cols).div_ceil(r0 * c0),
            ..self.board.clone()
        }
    }

    /// The config as TOML (for the run folder).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("configs serialise")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_parses_and_roundtrips() {
        let c = RunConfig::default_config();
        assert_eq!(c, RunConfig::default(), "default.toml and RunConfig::default agree");
        assert_eq!(RunConfig::parse("name = \"small\"\n[board]\nrows = 6", "x").unwrap().board.cols, 10);
        assert_eq!(RunConfig::parse(&c.to_toml(), "x").unwrap(), c);
    }

    #[test]
    fn unknown_field_is_named() {
        let t = DEFAULT_TOML.replace("[protocol]", "[protocol]\ntrials = 3");
        let e = RunConfig::parse(&t, "cfg").unwrap_err().0;
        assert!(e.contains("trials"), "{e}");
    }

    #[test]
    fn demo_boards_are_checked_and_budgeted() {
        // The default config names demos.boards (empty); replace that line.
        assert_eq!(DEFAULT_TOML.matches("\nboards = []\n").count(), 1);
        let with = |extra: &str| DEFAULT_TOML.replace("\nboards = []\n", &format!("\n{extra}\n"));
        let e = |extra: &str| RunConfig::parse(&with(extra), "cfg").unwrap_err().0;
        let c = RunConfig::parse(&with("boards = [[15, 15], [20, 30]]"), "x").unwrap();
        assert_eq!(c.demo_board(1).max_actions, 600);
        assert_eq!(c.demo_board(0).max_actions, 225);
        assert_eq!(c.demo_board(0).shape, c.board.shape);
        assert_eq!(RunConfig::parse(&c.to_toml(), "x").unwrap(), c);
        assert!(!RunConfig::default().to_toml().contains("boards"));
        assert!(e("boards = [[10, 10]]").contains("the size of [board]"));
        assert!(e("boards = [[12, 12], [12, 12]]").contains("twice"));
        assert!(e("boards = [[2, 12]]").contains("[2, 12]"));
        assert!(e("boards = [[12, 12]]\nfile = \"x.jsonl\"").contains("demos.file"));
    }

    #[test]
    fn transfer_boards_are_checked_and_budgeted() {
        let with = |extra: &str| DEFAULT_TOML.replace("[protocol]", &format!("[protocol]\n{extra}"));
        let e = |extra: &str| RunConfig::parse(&with(extra), "cfg").unwrap_err().0;
        let c = RunConfig::parse(&with("boards = [[20, 20], [40, 30]]\nbudget_per_cell = 0.5"), "x").unwrap();
        assert_eq!(c.protocol.eval_board(&c.board, 1).max_actions, 600);
        assert_eq!(c.protocol.eval_board(&c.board, 0).shape, c.board.shape);
        let c = RunConfig::parse(&with("boards = [[20, 20]]\nbudget_per_side = 2.5"), "x").unwrap();
        assert_eq!(c.protocol.budget(20, 31), 78);
        assert_eq!(RunConfig::parse(&c.to_toml(), "x").unwrap(), c);
        assert!(e("boards = [[20, 20]]").contains("without a budget"));
        assert!(e("budget_per_cell = 1.0").contains("protocol.boards is empty"));
        assert!(e("boards = [[20, 20]]\nbudget_per_cell = 1\nbudget_per_side = 1").contains("both set"));
        assert!(e("boards = [[20, 20]]\nbudget_per_cell = -1").contains("budget_per_cell = -1"));
        assert!(e("boards = [[2, 20]]\nbudget_per_cell = 1").contains("[2, 20]"));
        assert!(e("boards = [[8, 8], [8, 8]]\nbudget_per_cell = 1").contains("twice"));
        assert!(e("boards = [[8, 8]]\nbudget_per_cell = 1\nexhaustive = true").contains("exhaustive"));
        // The default config names the split; replace it.
        let split = |line: &str| {
            let text = DEFAULT_TOML.replace("split = \"test\"", line);
            assert_ne!(text, DEFAULT_TOML, "the default config names protocol.split");
            RunConfig::parse(&text, "cfg").unwrap_err().0
        };
        assert!(split("exhaustive = true\nsplit = \"validation\"").contains("protocol.split"));
        assert!(split("split = \"train\"").contains("split"));
    }
}
