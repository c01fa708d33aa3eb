//! The paper's modified minesweeper: everything it contributes to the
//! commands, and its registry entry ([`ENTRY`]). [`task`] holds its DAgger
//! and table tasks; [`config`] its table config; [`dagger`] its tables of a
//! DAgger config; [`boards`] the transfer protocol's boards; [`board`] the
//! env of a config, its protocols and one trial played with a trace; [`trace`] `episode`'s
//! format; [`render`] Figure 1; [`demos`] the exported training sets;
//! [`optimal`] the exact optimum; [`recording`] recorded episodes as
//! demonstrations; [`human`] and [`tui`] a person at the keys
//! (`play`, `expert = "human"`).

pub mod board;
pub mod boards;
pub mod config;
pub mod dagger;
pub mod demos;
pub mod human;
pub mod optimal;
pub mod recording;
pub mod render;
pub mod task;
pub mod trace;
pub mod tui;

use crate::engine::dagger::{Jobs, Plugged};
use crate::engine::entry::EnvEntry;
use config::RunConfig;
use hypodagger_envs::minesweeper::MineActions;
use task::MineTask;

/// The minesweeper in the registry.
pub const ENTRY: EnvEntry = EnvEntry {
    name: "minesweeper",
    table_toml: config::DEFAULT_TOML,
    parse_table: |text, origin, dir| {
        Ok(Box::new(recording::with_recorded(RunConfig::parse(text, origin)?, dir, origin)?))
    },
    dagger_toml: dagger::DEFAULT_TOML,
    dagger_keys: dagger::KEYS,
    dagger_section: dagger::MineSection::parse,
    dagger: |cfg, engine| {
        let plugged: Vec<Plugged<MineActions>> =
            cfg.learners.iter().map(|l| Plugged::from_entry(cfg, l)).collect::<anyhow::Result<_>>()?;
        let task = MineTask::new(cfg);
        let test_board = task.test_board();
        let (runs, stopped) = match (&engine.person, cfg.expert == crate::engine::dagger::config::HUMAN) {
            (Some(p), true) => {
                let person = p
                    .downcast_ref::<human::SharedPerson>()
                    .ok_or_else(|| {
                        anyhow::anyhow!("expert = \"human\": the person is not a minesweeper player")
                    })?
                    .clone();
                let log = engine.dir.map(|d| d.join("person.jsonl"));
                engine.run(&human::HumanTask { task, person, log }, cfg, &plugged)?
            }
            _ => engine.run(&task, cfg, &plugged)?,
        };
        Ok(Jobs { runs, stopped, test_board })
    },
    person: Some(|cfg, script| {
        let person = match script {
            Some(s) => human::share(human::Scripted::new(s).map_err(crate::UsageError)?),
            None => {
                use std::io::IsTerminal;
                if !std::io::stdin().is_terminal() || !std::io::stdout().is_terminal() {
                    return Err(crate::UsageError(
                        "expert = \"human\": stdin and stdout must be a terminal (or give --script KEYS)"
                            .into(),
                    )
                    .into());
                }
                let b = dagger::MineSection::of(cfg).board;
                human::share(tui::TerminalPerson::new(b.rows, b.cols)?)
            }
        };
        Ok(std::sync::Arc::new(person))
    }),
    episode: |config, agent, seed| trace::trace(&load(config)?, agent, seed),
    render: Some(|config, agent, seed, out, progress| {
        render::run(&load(config)?, agent.unwrap_or("info-gain"), seed, out, *progress)
    }),
};

/// The table config at `path` with its recorded demonstrations read (or the
/// embedded default), as the commands that train or play load it.
pub fn load(path: Option<&std::path::Path>) -> Result<RunConfig, crate::UsageError> {
    let Some(p) = path else { return Ok(RunConfig::default_config()) };
    let origin = format!("config {}", p.display());
    let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    RunConfig::load(p)
        .and_then(|c| recording::with_recorded(c, dir, &origin))
        .map_err(|e| crate::UsageError(e.0))
}
