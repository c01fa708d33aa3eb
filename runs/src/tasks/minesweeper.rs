//! The minesweeper tasks: the DAgger loop's ([`MineTask`]) and the table's
//! ([`MineTable`]).

use super::{Protocols, Task};
use crate::config::RunConfig;
use crate::dagger::{DaggerConfig, LearnerEntry, Plugged};
use crate::mine::{self, MineProtocol};
use hypodagger::seed::derive;
use hypodagger::task::{DynDecode, Player, TableLayout, TableProtocol, TableTask, TrialKey};
use hypodagger::{Env, EnvError, Expert};
use hypodagger_envs::minesweeper::{MineActions, Minesweeper};
use hypodagger_experts::minesweeper as experts;
use hypodagger_policies::{DecoderKind, Decoding};

/// Refuse a board the `optimal` expert cannot solve within its state bound.
fn optimal_preflight(
    env: &Minesweeper,
    cfg: &hypodagger_experts::optimal::OptimalConfig,
) -> Result<(), EnvError> {
    hypodagger_experts::optimal::preflight(env, cfg).map(|_| ()).map_err(|e| {
        let b = env.config();
        EnvError::Config(format!("expert \"optimal\" on the {} x {} board: {e}", b.rows, b.cols))
    })
}

/// The minesweeper task of a DAgger config.
pub struct MineTask<'a>(pub &'a DaggerConfig);

impl Task for MineTask<'_> {
    type E = Minesweeper;
    type Space = MineActions;
    /// The env with both protocols' (pose, start) pairs reserved, so every
    /// roll-in and held-out episode is disjoint from them.
    /// (With an evaluation board of another size, its test trials cannot be
    /// roll-in episodes, so only the validation trials are reserved.)
    fn make_env(&self) -> Result<Minesweeper, EnvError> {
        let mut env = Minesweeper::new(self.0.board.clone())?;
        if self.0.expert == "optimal" {
            optimal_preflight(&env, &self.0.optimal)?;
        }
        let (test, validation) = self.trials(&env)?;
        let test = if self.same_board(&env) { test } else { Vec::new() };
        env.reserve(test.iter().chain(&validation).map(|t| (t.pose_id, t.start)))?;
        Ok(env)
    }
    fn make_eval_env(&self) -> Result<Option<Minesweeper>, EnvError> {
        self.eval_board().map(Minesweeper::new).transpose()
    }
    fn make_expert(&self, _env: &Minesweeper, seed: u64) -> Box<dyn Expert<Minesweeper> + Send> {
        experts::by_name_with(&self.0.expert, seed, &self.0.optimal).expect("validated expert")
    }
    fn protocols(&self, env: &mut Minesweeper) -> Result<Protocols<Minesweeper>, EnvError> {
        let (test, validation) = self.trials(env)?;
        Ok((Box::new(MineProtocol(test)), Box::new(MineProtocol(validation))))
    }
}

/// The minesweeper task with a person as the expert (`expert = "human"`):
/// everything as [`MineTask`], but every job's expert asks `person`.
pub struct HumanTask<'a> {
    pub task: MineTask<'a>,
    pub person: crate::human::SharedPerson,
}

impl Task for HumanTask<'_> {
    type E = Minesweeper;
    type Space = MineActions;
    fn make_env(&self) -> Result<Minesweeper, EnvError> {
        self.task.make_env()
    }
    fn make_eval_env(&self) -> Result<Option<Minesweeper>, EnvError> {
        self.task.make_eval_env()
    }
    fn make_expert(&self, _env: &Minesweeper, _seed: u64) -> Box<dyn Expert<Minesweeper> + Send> {
        Box::new(crate::human::HumanExpert::new(self.person.clone()))
    }
    fn protocols(&self, env: &mut Minesweeper) -> Result<Protocols<Minesweeper>, EnvError> {
        self.task.protocols(env)
    }
}

impl MineTask<'_> {
    /// The evaluation board of `[protocol] boards`, with its budget.
    pub fn eval_board(&self) -> Option<hypodagger_envs::minesweeper::MinesweeperConfig> {
        let p = &self.0.protocol;
        (!p.boards.is_empty()).then(|| p.eval_board(&self.0.board, 0))
    }

    /// Whether the test trials are on a board of `env`'s size.
    fn same_board(&self, env: &Minesweeper) -> bool {
        self.eval_board().is_none_or(|b| (b.rows, b.cols) == (env.config().rows, env.config().cols))
    }

    /// The test trials (drawn on the evaluation board where there is one),
    /// and the validation trials, on the training board `env`, drawn
    /// disjoint from the test trials.
    pub fn trials(
        &self,
        env: &Minesweeper,
    ) -> Result<(Vec<mine::TrialSpec>, Vec<mine::TrialSpec>), EnvError> {
        let c = self.0;
        let board = self.eval_board();
        let other = board.map(Minesweeper::new).transpose()?;
        let test_env = other.as_ref().unwrap_or(env);
        let test =
            mine::trials(test_env, c.seed, c.protocol.poses, c.protocol.starts, "eval", &Default::default());
        // On a board of the training size the two protocols share the pose table.
        let taken = if self.same_board(env) {
            test.iter().map(|t| (t.pose_id, t.start)).collect()
        } else {
            Default::default()
        };
        let validation =
            mine::trials(env, c.seed, c.validation.poses, c.validation.starts, "validation", &taken);
        Ok((test, validation))
    }
}

/// The minesweeper task of a table config: the paper's Table 1.
pub struct MineTable<'a>(pub &'a RunConfig);

impl TableTask for MineTable<'_> {
    type E = Minesweeper;
    fn seed(&self) -> u64 {
        self.0.seed
    }
    /// The env with the test protocol's (pose, start) pairs reserved.
    fn make_env(&self) -> Result<Minesweeper, EnvError> {
        let env = mine::env(self.0)?;
        let c = self.0;
        if c.demos.expert == "optimal" || c.table.experts.iter().any(|e| e == "optimal") {
            optimal_preflight(&env, &c.optimal)?;
        }
        Ok(env)
    }
    fn demonstrator(&self, _env: &Minesweeper) -> (String, Box<dyn Expert<Minesweeper> + Send>) {
        let c = self.0;
        if !c.demos.file.is_empty() {
            let rec = &c.demos.recorded;
            let seeds = (0..rec.len()).map(|i| derive(c.seed, "train", i as u64));
            let left = match c.demos.left_out {
                0 => String::new(),
                k => format!("; {k} left out: they start on a test trial"),
            };
            let name = format!("recorded ({} episodes from {}{left})", rec.len(), c.demos.file.join(", "));
            return (name, Box::new(crate::human::Replay::new(rec, seeds)));
        }
        let e = experts::by_name_with(&c.demos.expert, derive(c.seed, "demo-expert", 0), &c.optimal)
            .expect("validated expert");
        (c.demos.expert.clone(), e)
    }
    fn demo_episodes(&self) -> usize {
        if self.0.demos.file.is_empty() {
            self.0.demos.episodes
        } else {
            self.0.demos.recorded.len()
        }
    }
    /// A recorded episode restarts at its own pose and start (checked, when
    /// the config loaded, to replay exactly as recorded).
    fn start_demo(&self, env: &mut Minesweeper, i: usize) -> Result<u64, EnvError> {
        if let Some(r) = (!self.0.demos.file.is_empty()).then(|| &self.0.demos.recorded[i]) {
            env.reset_to(r.pose_id, r.start)?;
            return Ok(((r.pose_id as u64) << 32) | (r.start.row as u64) << 16 | r.start.col as u64);
        }
        let seed = derive(self.0.seed, "train", i as u64);
        env.reset(seed);
        let (pose, start) = env.draw(seed);
        Ok(((pose as u64) << 32) | (start.row as u64) << 16 | start.col as u64)
    }
    fn decoders(&self) -> Vec<(String, DynDecode<Minesweeper>)> {
        super::paper_decoders::<Minesweeper, _>(
            [DecoderKind::Mc, DecoderKind::Be, DecoderKind::B8],
            || MineActions::new(self.0.features.clone()),
            self.0.demos.be_negatives,
        )
    }
    fn rows(&self) -> (Vec<String>, Vec<String>) {
        (self.0.table.agents.clone(), self.0.table.experts.clone())
    }
    fn player(&self, _env: &Minesweeper, name: &str) -> Option<Player<Minesweeper>> {
        let c = self.0;
        if let Some(p) = super::svm_player(name, &c.svm, c.seed) {
            return Some(p);
        }
        let expert = if name == "HP" { "heuristic" } else { name };
        experts::by_name_with(expert, derive(c.seed, "heuristic", 0), &c.optimal).map(Player::Expert)
    }
    fn agent_names(&self) -> Vec<String> {
        mine::ALL_AGENT_NAMES.iter().map(|s| s.to_string()).collect()
    }
    fn action_set(&self, name: &str) -> &'static str {
        if name == "BE" {
            "global"
        } else {
            "local"
        }
    }
    /// The `optimal` expert's price of opening a mine, for every failure.
    fn failure_cost(&self) -> Option<f64> {
        Some(self.0.optimal.mine_cost)
    }
    fn test_protocol(&self, env: &mut Minesweeper) -> Result<TableProtocol<Minesweeper>, EnvError> {
        let specs = mine::protocol(self.0, env);
        let keys = specs
            .iter()
            .map(|s| TrialKey {
                column: s.pose_index,
                row: s.start_index,
                detail: serde_json::json!({ "pose": env.table().pose(s.pose_id), "start": s.start })
                    .as_object()
                    .expect("an object")
                    .clone(),
            })
            .collect();
        let n_poses = specs.iter().map(|s| s.pose_index + 1).max().unwrap_or(0);
        let columns = (0..n_poses)
            .map(|p| {
                let id = specs.iter().find(|s| s.pose_index == p).expect("every pose has trials").pose_id;
                let pose = env.table().pose(id);
                format!("Pose {} ({},{},{}°)", p + 1, pose.row, pose.col, pose.rotation)
            })
            .collect();
        let layout = TableLayout {
            env: "modified minesweeper".into(),
            column_name: "pose".into(),
            row_name: "start".into(),
            columns,
        };
        Ok(TableProtocol { protocol: Box::new(MineProtocol(specs)), trials: keys, layout })
    }
    /// One per `[protocol] boards` entry: the training board's shape at
    /// that size with the protocol's budget.
    fn transfer_boards(&self) -> Vec<String> {
        let c = self.0;
        (0..c.protocol.boards.len()).map(|i| Self::board_label(&c.protocol.eval_board(&c.board, i))).collect()
    }
    /// Nothing is reserved there: no demonstration is drawn on it (on a
    /// board of the training size the trials are the training env's test
    /// trials, which that env reserves).
    fn transfer_env(&self, i: usize) -> Result<Minesweeper, EnvError> {
        let c = self.0;
        let env = Minesweeper::new(c.protocol.eval_board(&c.board, i))?;
        if c.table.experts.iter().any(|e| e == "optimal") {
            optimal_preflight(&env, &c.optimal)?;
        }
        Ok(env)
    }
    fn transfer_reference(&self) -> Option<String> {
        let (agents, experts) = self.rows();
        ["info-gain".to_string()]
            .into_iter()
            .chain(experts)
            .find(|r| self.0.table.experts.contains(r) || agents.contains(r))
    }
}

impl MineTable<'_> {
    /// The label of an evaluation board: `20 x 20 (budget 400)`.
    pub fn board_label(b: &hypodagger_envs::minesweeper::MinesweeperConfig) -> String {
        format!("{} x {} (budget {})", b.rows, b.cols, b.max_actions)
    }

    /// The decoding of a learned agent of kind `kind`.
    pub fn decoding(&self, kind: DecoderKind) -> Decoding<MineActions> {
        super::paper_decoding(MineActions::new(self.0.features.clone()), kind, self.0.demos.be_negatives)
    }
}

/// The minesweeper in the registry.
pub const ENTRY: super::EnvEntry = super::EnvEntry {
    name: "minesweeper",
    table_toml: crate::config::DEFAULT_TOML,
    parse_table: |text, origin, dir| {
        Ok(Box::new(RunConfig::parse(text, origin)?.with_recorded(dir, origin)?))
    },
    dagger: |cfg, engine| {
        let plugged: Vec<Plugged<MineActions>> =
            cfg.learners.iter().map(|l| Plugged::from_entry(cfg, l)).collect::<anyhow::Result<_>>()?;
        match (&engine.person, cfg.expert == crate::dagger::config::HUMAN) {
            (Some(p), true) => {
                engine.run(&HumanTask { task: MineTask(cfg), person: p.clone() }, cfg, &plugged)
            }
            _ => engine.run(&MineTask(cfg), cfg, &plugged),
        }
    },
};

impl Plugged<MineActions> {
    /// The minesweeper learner of config entry `l`.
    pub fn from_entry(cfg: &DaggerConfig, l: &LearnerEntry) -> anyhow::Result<Plugged<MineActions>> {
        let features = cfg.featurizer(l).clone();
        Ok(Plugged {
            name: l.name.clone(),
            decoder: l.decoder_kind()?,
            model_type: l.model.type_name().into(),
            learner: Box::new(hypodagger_policies::memo::MemoLearner(l.model.build(&features)?)),
            space: MineActions::new(features),
            query: l.query.clone(),
        })
    }
}

impl super::TableRun for RunConfig {
    fn name(&self) -> &str {
        &self.name
    }
    fn size(&self) -> (usize, usize) {
        let trials = if self.protocol.exhaustive {
            Minesweeper::new(self.board.clone()).map_or(0, |e| mine::exhaustive_half(&e, self.seed).len())
        } else {
            self.protocol.poses * self.protocol.starts
        };
        (self.table.agents.len() + self.table.experts.len(), trials)
    }
    fn to_toml(&self) -> String {
        RunConfig::to_toml(self)
    }
    fn run(&self, progress: &crate::progress::Progress) -> anyhow::Result<crate::table::TableResult> {
        crate::table::run(&MineTable(self), &self.name, progress)
    }
    fn transfer_boards(&self) -> Vec<String> {
        TableTask::transfer_boards(&MineTable(self))
    }
}
