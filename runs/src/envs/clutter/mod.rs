//! The dual-arm robot searching a cluttered table: everything it
//! contributes to the commands, and its registry entry ([`ENTRY`]).
//! [`task`] holds its DAgger and table tasks; [`config`] its table config; [`trace`] its
//! episode traces;
//! [`render`] Figures 3-4; [`vision`] the classifier and its confusion.

pub mod config;
pub mod dagger;
pub mod render;
pub mod task;
pub mod trace;
pub mod vision;

use crate::engine::dagger::{Jobs, Plugged};
use crate::engine::entry::EnvEntry;
use config::ClutterRunConfig;
use hypodagger_envs::clutter::actions::ClutterActions;
use task::ClutterTask;

/// The clutter env in the registry.
pub const ENTRY: EnvEntry = EnvEntry {
    name: "clutter",
    table_toml: config::DEFAULT_TOML,
    parse_table: |text, origin, dir| Ok(Box::new(ClutterRunConfig::parse_in(text, origin, dir)?)),
    dagger_toml: dagger::DEFAULT_TOML,
    dagger_keys: dagger::KEYS,
    dagger_section: dagger::ClutterSection::parse,
    dagger: |cfg, engine| {
        let plugged: Vec<Plugged<ClutterActions>> = cfg
            .learners
            .iter()
            .map(|l| Plugged::from_clutter_entry(cfg, l))
            .collect::<anyhow::Result<_>>()?;
        let (runs, stopped) = engine.run(&ClutterTask::new(cfg), cfg, &plugged)?;
        Ok(Jobs { runs, stopped, test_board: None })
    },
    person: None,
    episode: |config, agent, seed| trace::trace(&load(config)?, agent, seed),
    render: Some(|config, agent, seed, out, _| {
        // The oracle by default: on the default heaps it finds the target.
        let agent = agent.unwrap_or(if config.is_none() { "oracle" } else { "info-gain" });
        let n = render::run(&load(config)?, agent, seed, out)?;
        println!(
            "wrote {}/clutter_step_000..{:03}.png and clutter.png (the last frame)",
            out.display(),
            n - 1
        );
        Ok(())
    }),
};

/// The clutter table config at `path`, or the embedded default.
pub fn load(path: Option<&std::path::Path>) -> Result<ClutterRunConfig, crate::UsageError> {
    match path {
        None => Ok(ClutterRunConfig::default_config()),
        Some(p) => ClutterRunConfig::load(p).map_err(|e| crate::UsageError(e.0)),
    }
}
