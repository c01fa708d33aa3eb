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
        DemosConfig { expert: "info-gain".into(), episodes: 200, be_negatives: 8 }
    }
}

impl Default for ProtocolConfig {
    fn default() -> Self {
        ProtocolConfig { poses: 10, starts: 10, exhaustive: false }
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

    /// Read, parse and validate a config file.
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
}
