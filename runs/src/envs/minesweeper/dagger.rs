//! The minesweeper's tables of a DAgger config (`[board]`, `[features]`,
//! `[optimal]`): parsed from the config's text and checked with the
//! minesweeper's rules for the expert, the learners and the evaluation
//! board.

use super::boards::Boards;
use crate::engine::config::{from_toml, ConfigError};
use crate::engine::dagger::config::HUMAN;
use crate::engine::dagger::{DaggerConfig, LearnerEntry};
use hypodagger::features::TemplateFeaturizer;
use hypodagger_envs::minesweeper::MinesweeperConfig;
use hypodagger_experts::minesweeper as experts;
use hypodagger_experts::optimal::OptimalConfig;
use serde::{Deserialize, Serialize};

/// The embedded default DAgger config (`runs/configs/dagger.toml`).
pub const DEFAULT_TOML: &str = include_str!("../../../configs/dagger.toml");

/// The top-level tables the minesweeper adds to a DAgger config.
pub const KEYS: &[&str] = &["board", "features", "optimal"];

/// `[board]`, `[features]` (the learners' default features) and
/// `[optimal]` (the `optimal` expert's settings).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MineSection {
    pub board: MinesweeperConfig,
    pub features: TemplateFeaturizer,
    pub optimal: OptimalConfig,
}

impl MineSection {
    /// The section of a config the registry loaded (checked then).
    pub fn of(cfg: &DaggerConfig) -> MineSection {
        cfg.section.clone().try_into().expect("the minesweeper section was checked when the config loaded")
    }

    /// The features of learner `l`: its own, or `[features]`.
    pub fn featurizer<'a>(&'a self, l: &'a LearnerEntry) -> &'a TemplateFeaturizer {
        l.features.as_ref().unwrap_or(&self.features)
    }

    /// Parse the section from the config's `text` and check it against the
    /// generic part `cfg`; the section as a table, every field filled in.
    pub fn parse(text: &str, origin: &str, cfg: &DaggerConfig) -> Result<toml::Table, ConfigError> {
        let sec: MineSection = from_toml(text, origin)?;
        sec.validate(cfg).map_err(|m| ConfigError(format!("{origin}: {m}")))?;
        Ok(toml::Table::try_from(&sec).expect("sections serialise"))
    }

    fn validate(&self, cfg: &DaggerConfig) -> Result<(), String> {
        self.board.validate()?;
        self.features.validate()?;
        if !(experts::EXPERT_NAMES.contains(&cfg.expert.as_str()) || cfg.expert == HUMAN) {
            return Err(format!(
                "expert = {:?} is not a minesweeper expert; known: {}, human (a person at the terminal)",
                cfg.expert,
                experts::EXPERT_NAMES.join(", ")
            ));
        }
        cfg.protocol.validate_boards(&self.board)?;
        self.optimal.validate()?;
        if let Some(g) = cfg.dagger.graded {
            return Err(format!(
                "dagger.graded = {g}: graded labels read one-step prices (clutter's oracle); the optimal expert's cost-to-go is for AggreVaTe (a cost-sensitive MC)"
            ));
        }
        for (i, l) in cfg.learners.iter().enumerate() {
            let learner =
                l.model.build(self.featurizer(l)).map_err(|e| format!("learners[{i}].model: {e}"))?;
            if !learner.wants_costs() {
                continue;
            }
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
                let d = &cfg.dagger;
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
            if !experts::COST_EXPERTS.contains(&cfg.expert.as_str()) {
                return Err(format!(
                    "learners[{i}] ({:?}): a cost-sensitive model needs an expert with a cost-to-go of every action ({} on minesweeper); expert = {:?} on minesweeper gives none",
                    l.name,
                    experts::COST_EXPERTS.join(", "),
                    cfg.expert,
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::parse_dagger;

    #[test]
    fn the_embedded_default_is_the_default() {
        let c = crate::envs::default_dagger();
        assert_eq!(c.env, "minesweeper");
        assert_eq!(MineSection::of(&c), MineSection::default());
        let generic =
            DaggerConfig { env: "minesweeper".into(), section: c.section.clone(), ..Default::default() };
        assert_eq!(c, generic, "dagger.toml and DaggerConfig::default agree");
        assert_eq!(parse_dagger(&c.to_toml(), "again").unwrap(), c, "to_toml round-trips");
        // Left out, env is the default env.
        assert_eq!(parse_dagger("name = \"x\"", "t").unwrap().env, "minesweeper");
    }

    #[test]
    fn board_rules_and_other_envs_tables_are_checked() {
        let e = |extra: &str| parse_dagger(&format!("name = \"x\"\n{extra}"), "t").unwrap_err().0;
        let ok =
            parse_dagger("name = \"x\"\n[protocol]\nboards = [[20, 20]]\nbudget_per_side = 10", "t").unwrap();
        let b = ok.protocol.eval_board(&MineSection::of(&ok).board, 0);
        assert_eq!(b.max_actions, 200);
        assert!(e("[protocol]\nbudget_per_cell = 1").contains("protocol.boards is empty"));
        assert!(e("[protocol]\nboards = [[20, 20]]").contains("without a budget"));
        assert!(e("[board]\nrows = 1").contains("board.rows"));
        assert!(e("expert = \"oracle-ish\"").contains("not a minesweeper expert"));
        assert!(e("[clutter.env]\nmax_actions = 5").contains("[clutter] is set but env = \"minesweeper\""));
        assert!(e("[dagger]\nrounds = 2\n[elsewhere]\nx = 1").contains("unknown field `elsewhere`"));
        assert!(e("[board]\nrows = \"ten\"").contains("line"), "type errors keep their position");
        assert!(
            e("[dagger]\ngraded = 0.5").contains("dagger.graded = 0.5: graded labels read one-step prices")
        );
        assert!(e("[dagger]\ngraded = 1.5").contains("dagger.graded = 1.5"));
    }
}
