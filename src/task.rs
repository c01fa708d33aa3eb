//! What an environment contributes to an experiment, behind two traits:
//! [`Task`] for the DAgger loop (env, expert, evaluation and validation
//! protocols, action space) and [`TableTask`] for the paper's Table 1
//! (demonstrations, decoders, the agents and experts compared, the test
//! protocol and how the table names its cells). The `table`, `dagger` and
//! `sweep` commands of the `hypodagger` binary are generic over them; each
//! env's implementations live above the crates they need
//! (`runs/src/envs/<env>/`, one folder per env), so adding an env adds one
//! folder and one line in the registry there, and touches no command.

use crate::dagger::{Decode, Protocol};
use crate::env::{Env, EnvError};
use crate::learn::Learner;
use crate::local::LocalActionSpace;
use crate::policy::Expert;

/// The evaluation (test) and the validation protocol of a task.
pub type Protocols<E> = (Proto<E>, Proto<E>);

/// A protocol shared by worker threads.
pub type Proto<E> = Box<dyn Protocol<E> + Sync>;

/// An env's side of an experiment.
pub trait Task: Sync {
    type E: Env;
    /// The env's action space with its features, for the decoders.
    type Space: LocalActionSpace<<Self::E as Env>::State, Action = <Self::E as Env>::Action> + Clone + Sync;
    /// A fresh env. Training episodes (`reset(seed)`) must never be a
    /// protocol's trials: the env reserves them, or they are disjoint by
    /// construction.
    fn make_env(&self) -> Result<Self::E, EnvError>;
    /// The configured expert, seeded.
    fn make_expert(&self, env: &Self::E, seed: u64) -> Box<dyn Expert<Self::E> + Send>;
    /// The test and the validation protocol, disjoint. The test protocol
    /// is played on [`Task::make_eval_env`]'s env where there is one.
    fn protocols(&self, env: &mut Self::E) -> Result<Protocols<Self::E>, EnvError>;
    /// An env other than the training one (a larger board) that every
    /// round's test protocol is played on; `None` (the default): the
    /// training env.
    fn make_eval_env(&self) -> Result<Option<Self::E>, EnvError> {
        Ok(None)
    }
}

/// A decoder as the table holds it: labels become samples, scores actions.
pub type DynDecode<E> = Box<dyn Decode<<E as Env>::State, <E as Env>::Action> + Send + Sync>;

/// Where one test trial goes in a table, and what defines it in the env.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialKey {
    /// The column (a pose, a placement).
    pub column: usize,
    /// The row within the column (a start, a layout).
    pub row: usize,
    /// What the env needs to replay the trial (a pose and start cell; seeds).
    pub detail: serde_json::Map<String, serde_json::Value>,
}

/// What a table of an env calls itself, its columns and its rows.
#[derive(Clone, Debug, PartialEq)]
pub struct TableLayout {
    pub env: String,
    pub column_name: String,
    pub row_name: String,
    /// One label per column.
    pub columns: Vec<String>,
}

/// A table's test protocol: the trials to play, where each goes in the
/// table, and the table's names.
pub struct TableProtocol<E: Env> {
    pub protocol: Proto<E>,
    /// One per trial of `protocol`, in its order.
    pub trials: Vec<TrialKey>,
    pub layout: TableLayout,
}

/// How an agent of a table plays.
pub enum Player<E: Env> {
    /// Fitted by `learner` on the demonstrations labelled for decoder
    /// `decoder` (a name in [`TableTask::decoders`]), with seed `fit_seed`.
    Learned { decoder: String, learner: Box<dyn Learner>, fit_seed: u64 },
    /// A programmed player (an expert, the heuristic player), seeded.
    Expert(Box<dyn Expert<E> + Send>),
}

/// An env's side of the paper's Table 1: demonstrations from an expert, the
/// agents trained on them, and the test protocol they are compared on. The
/// `table` command and the sweep engine are generic over it.
pub trait TableTask {
    type E: Env;
    /// The experiment's base seed; every stream of the table derives from it.
    fn seed(&self) -> u64;
    /// A fresh env whose training episodes ([`TableTask::start_demo`]) are
    /// never test trials (reserved, or disjoint by construction).
    fn make_env(&self) -> Result<Self::E, EnvError>;
    /// The demonstrator's name and the expert, seeded.
    fn demonstrator(&self, env: &Self::E) -> (String, Box<dyn Expert<Self::E> + Send>);
    /// How many demonstration episodes.
    fn demo_episodes(&self) -> usize;
    /// Start demonstration episode `i`; returns a key of its initial
    /// situation (a pose and start), so distinct ones can be counted.
    fn start_demo(&self, env: &mut Self::E, i: usize) -> Result<u64, EnvError>;
    /// A mixture of boards for the demonstrations: how many envs besides
    /// [`TableTask::make_env`]'s the episodes are drawn on. Default: none.
    fn demo_boards(&self) -> usize {
        0
    }
    /// A fresh env of extra demonstration board `k` (`k <` [`TableTask::demo_boards`]),
    /// its episodes never test trials, as [`TableTask::make_env`]'s.
    fn make_demo_env(&self, k: usize) -> Result<Self::E, EnvError> {
        Err(EnvError::Config(format!("no demonstration board {k}")))
    }
    /// Which env demonstration episode `i` plays on: `None` the one of
    /// [`TableTask::make_env`], `Some(k)` extra board `k`. A function of
    /// `i` alone, so the datasets do not depend on the threads.
    fn demo_board(&self, _i: usize) -> Option<usize> {
        None
    }
    /// Every decoder demonstrations are labelled for, in a fixed order, by
    /// name (`MC`, `BE`, `B8`).
    fn decoders(&self) -> Vec<(String, DynDecode<Self::E>)>;
    /// The table's rows: the agents compared, then the reference experts.
    fn rows(&self) -> (Vec<String>, Vec<String>);
    /// The agent `name` (a row, or any name `episode --agent` takes);
    /// `None` for a name the task does not know.
    fn player(&self, env: &Self::E, name: &str) -> Option<Player<Self::E>>;
    /// Every agent name [`TableTask::player`] knows, for messages.
    fn agent_names(&self) -> Vec<String>;
    /// `local` (a neighbour of the agent) or `global`: where agent `name` acts.
    fn action_set(&self, name: &str) -> &'static str;
    /// Warnings about the demonstrations (too few, say) that the table
    /// prints and writes beside its results. Default: none.
    fn demo_warnings(&self) -> Vec<String> {
        Vec::new()
    }
    /// What a failed trial costs in the table's `expected_cost` column
    /// (E[actions] + F · P(failure)); `None` (the default): no such column.
    fn failure_cost(&self) -> Option<f64> {
        None
    }
    /// The test protocol, each trial's place in the table, and the table's names.
    fn test_protocol(&self, env: &mut Self::E) -> Result<TableProtocol<Self::E>, EnvError>;
    /// The transfer protocol: labels of further envs (larger boards) every
    /// row is also played on after training, each with its own
    /// [`TableTask::test_protocol`]. Default: none.
    fn transfer_boards(&self) -> Vec<String> {
        Vec::new()
    }
    /// A fresh env of transfer board `i` of [`TableTask::transfer_boards`].
    fn transfer_env(&self, i: usize) -> Result<Self::E, EnvError> {
        Err(EnvError::Config(format!("no transfer board {i}")))
    }
    /// The reference row the transfer table divides each agent's actions
    /// by (the minesweeper: `info-gain`); `None`: no ratio column.
    fn transfer_reference(&self) -> Option<String> {
        None
    }
}
