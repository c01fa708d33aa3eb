//! The minesweeper tasks: the DAgger loop's ([`MineTask`]) and the table's
//! ([`MineTable`]).

use super::board::MineProtocol;
use super::boards::Boards;
use super::config::RunConfig;
use super::dagger::MineSection;
use crate::engine::agents::{self, Demos};
use crate::engine::config::Split;
use crate::engine::dagger::{DaggerConfig, LearnerEntry, Plugged};
use crate::engine::progress::plural;
use hypodagger::seed::derive;
use hypodagger::task::{DynDecode, Player, TableLayout, TableProtocol, TableTask, TrialKey};
use hypodagger::task::{Protocols, Task};
use hypodagger::{Env, EnvError, Expert};
use hypodagger_envs::minesweeper::{MineActions, Minesweeper};
use hypodagger_experts::minesweeper as experts;
use hypodagger_policies::{DecoderKind, Decoding};
use hypodagger_policies::{SvmLearner, SvmModel};
use std::time::Instant;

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

/// The minesweeper task of a DAgger config: its generic part and its
/// minesweeper tables.
pub struct MineTask<'a> {
    pub cfg: &'a DaggerConfig,
    pub sec: MineSection,
}

impl<'a> MineTask<'a> {
    /// The task of a config the registry loaded (its section checked then).
    pub fn new(cfg: &'a DaggerConfig) -> MineTask<'a> {
        MineTask { cfg, sec: MineSection::of(cfg) }
    }
}

impl Task for MineTask<'_> {
    type E = Minesweeper;
    type Space = MineActions;
    /// The env with both protocols' (pose, start) pairs reserved, so every
    /// roll-in and held-out episode is disjoint from them.
    /// (With an evaluation board of another size, its test trials cannot be
    /// roll-in episodes, so only the validation trials are reserved.)
    fn make_env(&self) -> Result<Minesweeper, EnvError> {
        let mut env = Minesweeper::new(self.sec.board.clone())?;
        env.keep_pyramid(self.reads_pyramid());
        if self.cfg.expert == "optimal" {
            optimal_preflight(&env, &self.sec.optimal)?;
        }
        let (test, validation) = self.trials(&env)?;
        let test = if self.same_board(&env) { test } else { Vec::new() };
        env.reserve(test.iter().chain(&validation).map(|t| (t.pose_id, t.start)))?;
        Ok(env)
    }
    fn make_eval_env(&self) -> Result<Option<Minesweeper>, EnvError> {
        let mut env = self.eval_board().map(Minesweeper::new).transpose()?;
        if let Some(e) = env.as_mut() {
            e.keep_pyramid(self.reads_pyramid());
        }
        Ok(env)
    }
    fn make_expert(&self, _env: &Minesweeper, seed: u64) -> Box<dyn Expert<Minesweeper> + Send> {
        experts::by_name_with(&self.cfg.expert, seed, &self.sec.optimal).expect("validated expert")
    }
    fn protocols(&self, env: &mut Minesweeper) -> Result<Protocols<Minesweeper>, EnvError> {
        let (test, validation) = self.trials(env)?;
        Ok((Box::new(MineProtocol(test)), Box::new(MineProtocol(validation))))
    }
}

impl MineTask<'_> {
    /// Whether some learner's features read the coverage pyramid (its envs
    /// then keep it).
    fn reads_pyramid(&self) -> bool {
        self.cfg.learners.iter().any(|l| self.sec.featurizer(l).pyramid > 0)
    }

    /// The evaluation board of `[protocol] boards`, with its budget.
    pub fn eval_board(&self) -> Option<hypodagger_envs::minesweeper::MinesweeperConfig> {
        let p = &self.cfg.protocol;
        (!p.boards.is_empty()).then(|| p.eval_board(&self.sec.board, 0))
    }

    /// The evaluation board of `[protocol] boards`, as the curves name it.
    pub fn test_board(&self) -> Option<crate::engine::dagger::TestBoard> {
        self.eval_board().map(|b| crate::engine::dagger::TestBoard {
            size: format!("{} x {}", b.rows, b.cols),
            label: MineTable::board_label(&b),
        })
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
    ) -> Result<(Vec<super::board::TrialSpec>, Vec<super::board::TrialSpec>), EnvError> {
        let c = self.cfg;
        let board = self.eval_board();
        let other = board.map(Minesweeper::new).transpose()?;
        let test_env = other.as_ref().unwrap_or(env);
        let test = super::board::trials(
            test_env,
            c.seed,
            c.protocol.poses,
            c.protocol.starts,
            "eval",
            &Default::default(),
        );
        // On a board of the training size the two protocols share the pose table.
        let taken = if self.same_board(env) {
            test.iter().map(|t| (t.pose_id, t.start)).collect()
        } else {
            Default::default()
        };
        let validation =
            super::board::trials(env, c.seed, c.validation.poses, c.validation.starts, "validation", &taken);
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
        let env = super::board::env(self.0)?;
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
                k => format!(
                    "; {} left out: they start on a {} trial",
                    plural(k, "episode"),
                    if c.protocol.split.is_test() { "test" } else { "test or validation" }
                ),
            };
            let name = format!(
                "recorded ({} from {}: {} distinct, {} repeated{left})",
                plural(rec.len(), "episode"),
                c.demos.file.join(", "),
                rec.len() - c.demos.repeated,
                c.demos.repeated
            );
            return (name, Box::new(super::recording::Replay::new(rec, seeds)));
        }
        let e = experts::by_name_with(&c.demos.expert, derive(c.seed, "demo-expert", 0), &c.optimal)
            .expect("validated expert");
        if c.demos.boards.is_empty() {
            return (c.demos.expert.clone(), e);
        }
        let sizes: Vec<String> = std::iter::once([c.board.rows, c.board.cols])
            .chain(c.demos.boards.iter().copied())
            .map(|[r, k]| format!("{r} x {k}"))
            .collect();
        (format!("{} on {}, drawn per episode", c.demos.expert, sizes.join(", ")), e)
    }
    fn demo_boards(&self) -> usize {
        self.0.demos.boards.len()
    }
    fn make_demo_env(&self, k: usize) -> Result<Minesweeper, EnvError> {
        let [rows, cols] = self.0.demos.boards[k];
        super::board::env_of(self.0, self.0.demo_board(k)).map_err(|e| {
            let why = match e {
                EnvError::Config(m) => m,
                e => e.to_string(),
            };
            EnvError::Config(format!("demos.boards entry [{rows}, {cols}]: {why}"))
        })
    }
    /// Uniform over `[board]` and `demos.boards`, from the `demo-board` stream.
    fn demo_board(&self, i: usize) -> Option<usize> {
        let k = self.0.demos.boards.len() as u64;
        (k > 0)
            .then(|| derive(self.0.seed, "demo-board", i as u64) % (k + 1))
            .and_then(|b| b.checked_sub(1))
            .map(|b| b as usize)
    }
    fn demo_warnings(&self) -> Vec<String> {
        let c = self.0;
        let n = c.demos.recorded.len();
        let mut w = Vec::new();
        if !c.demos.file.is_empty() && n < super::config::FEW_RECORDED {
            w.push(format!(
                "the agents learn from only {} ({}); the paper's table uses 200 — record more with hypodagger play --record",
                plural(n, "recorded episode"),
                c.demos.file.join(", ")
            ));
        }
        if c.demos.repeated > 0 {
            w.push(format!(
                "{} of the recording repeat an earlier board (the same pose and start): they count twice",
                plural(c.demos.repeated, "episode")
            ));
        }
        w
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
        crate::engine::entry::paper_decoders::<Minesweeper, _>(
            [DecoderKind::Mc, DecoderKind::Be, DecoderKind::B8],
            || MineActions::new(self.0.features.clone()),
            self.0.demos.be_negatives,
            self.0.table.b8_declines,
        )
    }
    fn rows(&self) -> (Vec<String>, Vec<String>) {
        (self.0.table.agents.clone(), self.0.table.experts.clone())
    }
    fn player(&self, _env: &Minesweeper, name: &str) -> Option<Player<Minesweeper>> {
        let c = self.0;
        if let Some(p) = crate::engine::entry::svm_player(name, &c.svm, c.seed) {
            return Some(p);
        }
        let expert = if name == "HP" { "heuristic" } else { name };
        experts::by_name_with(expert, derive(c.seed, "heuristic", 0), &c.optimal).map(Player::Expert)
    }
    fn agent_names(&self) -> Vec<String> {
        super::board::ALL_AGENT_NAMES.iter().map(|s| s.to_string()).collect()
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
        let specs = super::board::protocol(self.0, env);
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
            env: match self.0.protocol.split {
                Split::Test => "modified minesweeper".into(),
                Split::Validation => "modified minesweeper, validation trials".into(),
            },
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
        let mut env = Minesweeper::new(c.protocol.eval_board(&c.board, i))?;
        env.keep_pyramid(c.features.pyramid > 0);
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
        crate::engine::entry::paper_decoding(
            MineActions::new(self.0.features.clone()),
            kind,
            self.0.demos.be_negatives,
            self.0.table.b8_declines,
        )
    }
}

impl Plugged<MineActions> {
    /// The minesweeper learner of config entry `l`.
    pub fn from_entry(cfg: &DaggerConfig, l: &LearnerEntry) -> anyhow::Result<Plugged<MineActions>> {
        let features = MineSection::of(cfg).featurizer(l).clone();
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

impl crate::engine::entry::TableRun for RunConfig {
    fn name(&self) -> &str {
        &self.name
    }
    fn size(&self) -> (usize, usize) {
        let trials = if self.protocol.exhaustive {
            Minesweeper::new(self.board.clone())
                .map_or(0, |e| super::board::exhaustive_half(&e, self.seed).len())
        } else {
            self.protocol.poses * self.protocol.starts
        };
        (self.table.agents.len() + self.table.experts.len(), trials)
    }
    fn to_toml(&self) -> String {
        RunConfig::to_toml(self)
    }
    fn run(
        &self,
        progress: &crate::engine::progress::Progress,
    ) -> anyhow::Result<crate::engine::table::TableResult> {
        crate::engine::table::run(&MineTable(self), &self.name, progress)
    }
    fn transfer_boards(&self) -> Vec<String> {
        TableTask::transfer_boards(&MineTable(self))
    }
}

/// The demonstrations of the config, labelled for MC, BE and B8 (see
/// [`agents::demonstrations`]).
pub fn demonstrations(
    cfg: &RunConfig,
    progress: impl FnMut(usize) + Send,
) -> Result<Demos, hypodagger::EnvError> {
    let task = MineTable(cfg);
    agents::demonstrations(&task, &mut task.make_env()?, progress)
}

/// A fitted agent model and how long the fit took.
pub struct Fitted {
    pub kind: DecoderKind,
    pub model: SvmModel,
    pub seconds: f64,
    pub samples: usize,
}

/// Fit the SVM of one decoder kind on its demonstrations, as the table does.
pub fn fit(cfg: &RunConfig, demos: &Demos, kind: DecoderKind) -> Result<Fitted, hypodagger::LearnError> {
    let data = demos.get(kind.as_str()).ok_or(hypodagger::LearnError::Empty)?;
    let t = Instant::now();
    let model = SvmLearner::new(cfg.svm.clone()).fit_svm(data, derive(cfg.seed, "fit", kind as u64))?;
    Ok(Fitted { kind, model, seconds: t.elapsed().as_secs_f64(), samples: data.len() })
}

/// A minesweeper agent: a learned policy or an expert.
pub type Agent = agents::Agent<Minesweeper>;

/// Build any agent by name, training it on the config's demonstrations if it
/// is a learned one. Unknown names are a [`crate::UsageError`].
pub fn agent_by_name(cfg: &RunConfig, name: &str) -> anyhow::Result<Agent> {
    agents::by_name(&MineTable(cfg), name)
}

/// Run DAgger (and the BC baseline if the config asks) on the minesweeper
/// for learners that need not come from a config — the loop a custom
/// learner plugs into (`runs/examples/custom_learner.rs`). No checkpoints;
/// returns every run, in the order learners x seeds.
pub fn run_plugged(
    cfg: &DaggerConfig,
    plugged: &[Plugged<MineActions>],
    threads: usize,
) -> anyhow::Result<Vec<crate::engine::dagger::RunResult>> {
    let quiet = crate::engine::progress::Progress::new(true);
    let e = crate::engine::dagger::Engine {
        dir: None,
        digest: 0,
        halt: Default::default(),
        threads,
        progress: &quiet,
        person: None,
    };
    Ok(e.run(&MineTask::new(cfg), cfg, plugged)?.0)
}
