//! Run configs (TOML). The default is embedded in the binary; every field is
//! validated before any work starts, with a message naming the field.

use hypodagger::features::TemplateFeaturizer;
use hypodagger_envs::minesweeper::MinesweeperConfig;
use hypodagger_policies::SvmConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The embedded default config (`runs/configs/default.toml`).
pub const DEFAULT_TOML: &str = include_str!("../configs/default.toml");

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
    /// The episodes of `file`, read and checked when the config is loaded.
    #[serde(skip)]
    pub recorded: std::sync::Arc<Vec<crate::human::Recorded>>,
    /// Recorded episodes left out because they start on a test trial.
    #[serde(skip)]
    pub left_out: usize,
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

/// The evaluation protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolConfig {
    pub poses: usize,
    pub starts: usize,
    /// Play every (pose, safe start) pair of a seeded half of them instead of
    /// `poses` x `starts` random ones; demonstrations start only in the
    /// other half (tables only; see [`crate::mine::protocol`]).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub exhaustive: bool,
    /// The transfer protocol: boards `[rows, cols]` the table's rows are
    /// also played on after training on `[board]` (`poses x starts` trials
    /// drawn on each, with the same seed streams), e.g. `[[10, 10], [20, 20],
    /// [40, 40], [80, 80]]`. Empty (the default): the training board only.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub boards: Vec<[usize; 2]>,
    /// The budget on an evaluation board of `boards`: this many actions per
    /// cell, rounded up (`board.max_actions / cells` keeps the training
    /// board's ratio). Give this or `budget_per_side`, not both.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub budget_per_cell: Option<f64>,
    /// The budget on an evaluation board: this many actions per cell of its
    /// longer side, rounded up (a walk across the board costs a side).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub budget_per_side: Option<f64>,
}

impl ProtocolConfig {
    /// The action budget on a `rows x cols` evaluation board of `boards`.
    pub fn budget(&self, rows: usize, cols: usize) -> usize {
        let b = match (self.budget_per_cell, self.budget_per_side) {
            (Some(k), _) => k * (rows * cols) as f64,
            (None, Some(k)) => k * rows.max(cols) as f64,
            (None, None) => 0.0,
        };
        (b.ceil() as usize).max(1)
    }

    /// The `[board]` of evaluation board `i` of `boards`: the training
    /// board's shape and rotations at that size, with its budget.
    pub fn eval_board(&self, board: &MinesweeperConfig, i: usize) -> MinesweeperConfig {
        let [rows, cols] = self.boards[i];
        MinesweeperConfig { rows, cols, max_actions: self.budget(rows, cols), ..board.clone() }
    }

    /// Check `boards` and the budgets against the training board.
    pub(crate) fn validate(&self, board: &MinesweeperConfig) -> Result<(), String> {
        use hypodagger::check::limits;
        if self.boards.is_empty() {
            if self.budget_per_cell.is_some() || self.budget_per_side.is_some() {
                return Err(
                    "protocol.budget_per_cell / budget_per_side are set but protocol.boards is empty: \
                     the budgets apply to evaluation boards only"
                        .into(),
                );
            }
            return Ok(());
        }
        if self.exhaustive {
            return Err("protocol.exhaustive = true with protocol.boards: the exhaustive protocol is \
                 the training board's (for the optimum); drop one of them"
                .into());
        }
        for (name, v) in
            [("budget_per_cell", self.budget_per_cell), ("budget_per_side", self.budget_per_side)]
        {
            if let Some(k) = v {
                if !(k.is_finite() && k > 0.0) {
                    return Err(format!("protocol.{name} = {k}: must be a positive number of actions"));
                }
            }
        }
        match (self.budget_per_cell, self.budget_per_side) {
            (None, None) => {
                return Err("protocol.boards is set without a budget: give protocol.budget_per_cell or \
                     protocol.budget_per_side (actions per cell, or per cell of the longer side)"
                    .into())
            }
            (Some(_), Some(_)) => {
                return Err(
                    "protocol.budget_per_cell and protocol.budget_per_side are both set: give one".into()
                )
            }
            _ => {}
        }
        if self.boards.len() > 16 {
            return Err(format!("protocol.boards has {} boards: at most 16", self.boards.len()));
        }
        for (i, &[rows, cols]) in self.boards.iter().enumerate() {
            if self.boards[..i].contains(&[rows, cols]) {
                return Err(format!("protocol.boards lists [{rows}, {cols}] twice"));
            }
            let b = (self.budget_per_cell.unwrap_or(0.0) * (rows * cols) as f64)
                .max(self.budget_per_side.unwrap_or(0.0) * rows.max(cols) as f64);
            if b > limits::ACTIONS as f64 {
                return Err(format!(
                    "protocol.boards [{rows}, {cols}]: the budget is {b:.0} actions, above the limit of {}",
                    limits::ACTIONS
                ));
            }
            self.eval_board(board, i)
                .validate()
                .map_err(|e| format!("protocol.boards [{rows}, {cols}]: {}", e.replace("board.", "")))?;
        }
        Ok(())
    }
}

/// Which rows the table has.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableConfig {
    pub agents: Vec<String>,
    pub experts: Vec<String>,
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
            recorded: Default::default(),
            left_out: 0,
        }
    }
}

impl Default for ProtocolConfig {
    fn default() -> Self {
        ProtocolConfig {
            poses: 10,
            starts: 10,
            exhaustive: false,
            boards: Vec::new(),
            budget_per_cell: None,
            budget_per_side: None,
        }
    }
}

impl Default for TableConfig {
    fn default() -> Self {
        TableConfig {
            agents: AGENT_NAMES.iter().map(|s| s.to_string()).collect(),
            experts: vec!["info-gain".into(), "oracle".into()],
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

/// Deserialize TOML, with one-line errors naming the line, column and text.
pub fn from_toml<T: serde::de::DeserializeOwned>(text: &str, origin: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let at = e.span().map_or(String::new(), |s| {
            let before = &text[..s.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            let src = text.lines().nth(line - 1).unwrap_or("").trim();
            format!(" at line {line}, column {col} (`{src}`)")
        });
        ConfigError(format!("{origin}: TOML error{at}: {}", e.message().trim_end().replace('\n', " ")))
    })
}

/// The agent names a table may list.
pub const AGENT_NAMES: [&str; 4] = ["MC", "BE", "B8", "HP"];

/// A config problem: one message naming what was wrong.
#[derive(Debug)]
pub struct ConfigError(pub String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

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

    /// Read, parse and validate a config file (recorded demonstrations
    /// relative to its folder).
    pub fn load(path: &Path) -> Result<RunConfig, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("cannot read config {}: {e}", path.display())))?;
        let origin = format!("config {}", path.display());
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        RunConfig::parse(&text, &origin)?.with_recorded(dir, &origin)
    }

    /// Read and check the recorded demonstrations of `demos.file`, relative
    /// to `dir`.
    pub fn with_recorded(mut self, dir: &Path, origin: &str) -> Result<RunConfig, ConfigError> {
        if self.demos.file.is_empty() {
            return Ok(self);
        }
        let files: Vec<std::path::PathBuf> = self.demos.file.iter().map(|f| dir.join(f)).collect();
        let rec = crate::human::load(&self, &files).map_err(|e| ConfigError(format!("{origin}: {e}")))?;
        // Train and test stay disjoint: an episode recorded elsewhere (another
        // seed) that starts on one of this config's test trials is left out.
        let env = crate::mine::env(&self).map_err(|e| ConfigError(format!("{origin}: {e}")))?;
        let (kept, dropped): (Vec<_>, Vec<_>) =
            rec.into_iter().partition(|r| !env.reserved().contains(&(r.pose_id, r.start)));
        if kept.is_empty() {
            return Err(ConfigError(format!(
                "{origin}: demos.file: every recorded episode starts on a test trial of this config"
            )));
        }
        self.demos.left_out = dropped.len();
        self.demos.recorded = std::sync::Arc::new(kept);
        Ok(self)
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
        self.protocol.validate(&self.board)?;
        if self.table.agents.is_empty() && self.table.experts.is_empty() {
            return Err("table.agents and table.experts are both empty: nothing to evaluate".into());
        }
        Ok(())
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
    }
}
