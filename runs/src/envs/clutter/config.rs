//! The clutter table config, its agents, and one clutter episode as a
//! trace (`episode --env clutter`); the table's side of the env is
//! [`ClutterTable`].

use crate::engine::config::{from_toml, ConfigError};
use hypodagger_envs::clutter::actions::ClutterFeatures;
use hypodagger_envs::clutter::{Clutter, ClutterConfig};
use hypodagger_experts::clutter as experts;
use hypodagger_policies::SvmConfig;
use serde::{Deserialize, Serialize};

pub const DEFAULT_TOML: &str = include_str!("../../../configs/clutter.toml");

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemosConfig {
    pub expert: String,
    pub episodes: usize,
    pub be_negatives: usize,
    /// BE and B8: label every candidate they act on (BE all, B8 the local
    /// ones) that the expert prices within this slack of its best (0: the
    /// best, 1: any progress) a positive, rather than only its choice;
    /// unset: its choice. Needs the oracle.
    pub graded: Option<f64>,
}

impl Default for DemosConfig {
    fn default() -> Self {
        DemosConfig { expert: "oracle".into(), episodes: 40, be_negatives: 0, graded: None }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolConfig {
    pub placements: usize,
    pub layouts: usize,
}

impl Default for ProtocolConfig {
    fn default() -> Self {
        ProtocolConfig { placements: 10, layouts: 10 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableConfig {
    pub agents: Vec<String>,
    pub experts: Vec<String>,
}

impl Default for TableConfig {
    fn default() -> Self {
        TableConfig {
            agents: vec!["BE".into(), "B8".into(), "HP".into()],
            experts: vec!["oracle".into(), "info-gain".into()],
        }
    }
}

/// A clutter run config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterRunConfig {
    pub name: String,
    pub seed: u64,
    /// An object database replacing the embedded one (TOML, as
    /// `envs/assets/objects.toml`), relative to the config file.
    pub objects_file: Option<String>,
    pub clutter: ClutterConfig,
    pub features: ClutterFeatures,
    pub demos: DemosConfig,
    pub svm: SvmConfig,
    pub protocol: ProtocolConfig,
    pub table: TableConfig,
}

impl Default for ClutterRunConfig {
    fn default() -> Self {
        ClutterRunConfig {
            name: "clutter".into(),
            seed: 2015,
            objects_file: None,
            clutter: ClutterConfig::default(),
            features: ClutterFeatures::default(),
            demos: DemosConfig::default(),
            svm: SvmConfig { c: 1.0, gamma: 0.5, ..Default::default() },
            protocol: ProtocolConfig::default(),
            table: TableConfig::default(),
        }
    }
}

/// Agent names of the clutter table.
pub const AGENTS: [&str; 4] = ["BE", "B8", "MC", "HP"];

impl ClutterRunConfig {
    pub fn default_config() -> ClutterRunConfig {
        ClutterRunConfig::parse(DEFAULT_TOML, "the embedded clutter config")
            .expect("the embedded clutter config is valid")
    }

    pub fn parse(text: &str, origin: &str) -> Result<ClutterRunConfig, ConfigError> {
        Self::parse_in(text, origin, std::path::Path::new("."))
    }

    /// Parse, reading `objects_file` relative to `dir`.
    pub fn parse_in(
        text: &str,
        origin: &str,
        dir: &std::path::Path,
    ) -> Result<ClutterRunConfig, ConfigError> {
        let mut cfg: ClutterRunConfig = from_toml(text, origin)?;
        if let Some(f) = &cfg.objects_file {
            let p = dir.join(f);
            let db = std::fs::read_to_string(&p)
                .map_err(|e| ConfigError(format!("{origin}: objects_file {}: {e}", p.display())))?;
            cfg.clutter.objects = Some(db);
        }
        cfg.validate().map_err(|m| ConfigError(format!("{origin}: {m}")))?;
        Ok(cfg)
    }

    pub fn load(path: &std::path::Path) -> Result<ClutterRunConfig, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("cannot read config {}: {e}", path.display())))?;
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
        ClutterRunConfig::parse_in(&text, &format!("config {}", path.display()), dir)
    }

    pub fn validate(&self) -> Result<(), String> {
        use hypodagger::check::{self, limits};
        check::file_name("name", &self.name)?;
        self.features.validate_as("features")?;
        self.svm.validate().map_err(|e| e.to_string())?;
        check::count("demos.episodes", self.demos.episodes, 1, limits::EPISODES)?;
        check::count("demos.be_negatives", self.demos.be_negatives, 0, 10_000)?;
        if let Some(g) = self.demos.graded {
            check::within("demos.graded", g, 0.0, 1.0)?;
            if self.demos.expert != "oracle" {
                return Err(format!(
                    "demos.graded = {g}: only the oracle prices actions; demos.expert = {:?}",
                    self.demos.expert
                ));
            }
        }
        check::product(
            "protocol.placements x protocol.layouts",
            &[self.protocol.placements, self.protocol.layouts],
            limits::EPISODES,
        )?;
        if !experts::EXPERT_NAMES.contains(&self.demos.expert.as_str()) {
            return Err(format!(
                "demos.expert = {:?}: known: {}",
                self.demos.expert,
                experts::EXPERT_NAMES.join(", ")
            ));
        }
        if self.demos.episodes == 0 {
            return Err("demos.episodes = 0: the agents need at least one demonstration".into());
        }
        if self.protocol.placements == 0 || self.protocol.layouts == 0 {
            return Err(format!(
                "protocol.placements x protocol.layouts = {} x {}: needs at least one trial",
                self.protocol.placements, self.protocol.layouts
            ));
        }
        for a in &self.table.agents {
            if !AGENTS.contains(&a.as_str()) {
                return Err(format!("table.agents contains {a:?}: known: {}", AGENTS.join(", ")));
            }
        }
        for e in &self.table.experts {
            if !experts::EXPERT_NAMES.contains(&e.as_str()) {
                return Err(format!(
                    "table.experts contains {e:?}: known: {}",
                    experts::EXPERT_NAMES.join(", ")
                ));
            }
        }
        if self.table.agents.is_empty() && self.table.experts.is_empty() {
            return Err("table.agents and table.experts are both empty: nothing to evaluate".into());
        }
        // Last: the env's settings, and its first scene drawn (its classifier
        // and calibration are built when the env is).
        Clutter::check(&self.clutter).map_err(|e| e.to_string())?;
        Ok(())
    }

    pub fn env(&self) -> Clutter {
        Clutter::new(self.clutter.clone()).expect("validated config")
    }
}
