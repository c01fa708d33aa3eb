//! The clutter env's table of a DAgger config (`[clutter]`: the env and its
//! features), parsed from the config's text and checked with the clutter
//! rules for the expert and the learners. The protocols read `poses` as
//! target placements and `starts` as clutter layouts.

use crate::engine::config::{from_toml, ConfigError};
use crate::engine::dagger::config::HUMAN;
use crate::engine::dagger::DaggerConfig;
use hypodagger::features::TemplateFeaturizer;
use hypodagger_envs::clutter::actions::ClutterFeatures;
use hypodagger_envs::clutter::{Clutter, ClutterConfig};
use serde::{Deserialize, Serialize};

/// The embedded clutter DAgger config (`runs/configs/dagger-clutter.toml`).
pub const DEFAULT_TOML: &str = include_str!("../../../configs/dagger-clutter.toml");

/// The top-level table the clutter env adds to a DAgger config.
pub const KEYS: &[&str] = &["clutter"];

/// The `[clutter]` table of a DAgger config.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterSection {
    pub env: ClutterConfig,
    pub features: ClutterFeatures,
}

/// The section as it sits in a config.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
struct Tables {
    clutter: ClutterSection,
}

impl ClutterSection {
    /// The section of a config the registry loaded (checked then).
    pub fn of(cfg: &DaggerConfig) -> ClutterSection {
        let t: Tables =
            cfg.section.clone().try_into().expect("the clutter section was checked when the config loaded");
        t.clutter
    }

    /// Parse the section from the config's `text` and check it against the
    /// generic part `cfg`; the section as a table, every field filled in.
    /// Builds the env last (a scene no layout can be drawn for is refused).
    pub fn parse(text: &str, origin: &str, cfg: &DaggerConfig) -> Result<toml::Table, ConfigError> {
        let t: Tables = from_toml(text, origin)?;
        t.clutter.validate(cfg).map_err(|m| ConfigError(format!("{origin}: {m}")))?;
        Ok(toml::Table::try_from(&t).expect("sections serialise"))
    }

    fn validate(&self, cfg: &DaggerConfig) -> Result<(), String> {
        self.features.validate_as("clutter.features")?;
        if let Some(i) = cfg.learners.iter().position(|l| l.features.is_some()) {
            return Err(format!("learners[{i}].features: clutter learners read [clutter.features]"));
        }
        if let Some(i) = cfg.learners.iter().position(|l| l.model.type_name() == "cnn") {
            return Err(format!(
                "learners[{i}].model: the cnn reads minesweeper windows; use svm, logistic or mlp"
            ));
        }
        let names = &hypodagger_experts::clutter::EXPERT_NAMES;
        if cfg.expert == HUMAN {
            return Err(
                "expert = \"human\": env = \"clutter\" has no terminal view (minesweeper only)".into()
            );
        }
        if !names.contains(&cfg.expert.as_str()) {
            return Err(format!(
                "expert = {:?} is not a clutter expert; known: {}",
                cfg.expert,
                names.join(", ")
            ));
        }
        if !cfg.protocol.boards.is_empty() {
            return Err("protocol.boards: env = \"clutter\" has no boards (minesweeper only)".into());
        }
        if let Some(g) = cfg.dagger.graded {
            if cfg.expert != "oracle" {
                return Err(format!(
                    "dagger.graded = {g}: only the oracle prices actions; expert = {:?}",
                    cfg.expert
                ));
            }
        }
        for (i, l) in cfg.learners.iter().enumerate() {
            let learner = l
                .model
                .build(&TemplateFeaturizer::default())
                .map_err(|e| format!("learners[{i}].model: {e}"))?;
            if learner.wants_costs() {
                return Err(format!(
                    "learners[{i}] ({:?}): a cost-sensitive model needs an expert with a cost-to-go of every action (optimal on minesweeper); on clutter the oracle's prices are one step ahead only (use dagger.graded with BE or B8)",
                    l.name
                ));
            }
        }
        // Last: builds the env and draws its first scene.
        Clutter::new(self.env.clone()).map_err(|e| e.to_string())?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::parse_dagger;

    #[test]
    fn the_clutter_dagger_config_loads_and_refuses_minesweeper_tables() {
        let c = parse_dagger(DEFAULT_TOML, "dagger-clutter.toml").unwrap();
        assert_eq!(c.env, "clutter");
        assert_eq!(parse_dagger(&c.to_toml(), "again").unwrap(), c, "to_toml round-trips");
        let e = |extra: &str| {
            parse_dagger(&format!("name = \"x\"\nenv = \"clutter\"\nexpert = \"oracle\"\n{extra}"), "t")
                .unwrap_err()
                .0
        };
        assert!(e("[board]\nrows = 8").contains("[board] is set but env = \"clutter\""));
        assert!(e("[clutter.features]\nsize = 2").contains("clutter.features.size = 2"));
        assert!(e("[protocol]\nboards = [[20, 20]]\nbudget_per_cell = 1").contains("has no boards"));
        let g =
            parse_dagger("name = \"x\"\nenv = \"clutter\"\nexpert = \"oracle\"\n[dagger]\ngraded = 0.5", "t")
                .unwrap();
        assert_eq!(g.dagger.graded, Some(0.5));
        assert_eq!(parse_dagger(&g.to_toml(), "again").unwrap(), g, "graded round-trips");
        let info = "name = \"x\"\nenv = \"clutter\"\nexpert = \"info-gain\"\n[dagger]\ngraded = 1.0";
        assert!(parse_dagger(info, "t").unwrap_err().0.contains("only the oracle prices actions"));
    }
}
