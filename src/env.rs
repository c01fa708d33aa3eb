//! The environment interface, Gymnasium-shaped: seeded `reset`, `step` that
//! says whether the episode `terminated` (success or failure) or was
//! `truncated` (budget), and the legal actions.
//!
//! Hidden truth stays inside the env. Only experts that *declare* themselves
//! clairvoyant ([`crate::Expert::reads_truth`]) are handed [`Env::truth`].

use serde::{Deserialize, Serialize};

/// Why an episode failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureReason {
    /// Opened a mine (minesweeper) or otherwise destroyed the task.
    Mine,
    /// Ran out of actions (`max_actions`): the episode was truncated.
    Budget,
    /// The policy declined to act (the paper's B8 agent when it calls no
    /// neighbour actionable).
    NoAction,
    /// The target was pushed or dragged off the table.
    TargetLost,
    /// The agent declared the target found where it is not.
    WrongTarget,
}

impl FailureReason {
    pub fn as_str(self) -> &'static str {
        match self {
            FailureReason::Mine => "mine",
            FailureReason::Budget => "budget",
            FailureReason::NoAction => "no-action",
            FailureReason::TargetLost => "target-lost",
            FailureReason::WrongTarget => "wrong-target",
        }
    }
}

impl std::fmt::Display for FailureReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "result", content = "reason")]
pub enum Outcome {
    /// The target pose is known: the hypothesis set has one element.
    Success,
    Failure(FailureReason),
}

impl Outcome {
    pub fn is_success(self) -> bool {
        matches!(self, Outcome::Success)
    }
}

/// The result of one [`Env::step`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Step {
    /// The episode ended on its own terms (success, or a failure such as a mine).
    pub terminated: bool,
    /// The episode was cut at the action budget.
    pub truncated: bool,
    /// Set once the episode is over.
    pub outcome: Option<Outcome>,
}

/// Errors of stepping an env.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("illegal action {action}: {why}")]
    IllegalAction { action: String, why: String },
    #[error("the episode is over; call reset first")]
    EpisodeOver,
    #[error("invalid environment setting: {0}")]
    Config(String),
}

/// A partially observable search environment.
///
/// `State` is what an agent may see: the observation history folded into a
/// belief (for the paper, the hypothesis set), plus where the agent is.
/// `Truth` is the hidden part.
pub trait Env {
    type Action: Copy + Eq + std::fmt::Debug;
    type State;
    type Truth;

    /// Start a new episode drawn from `seed`.
    fn reset(&mut self, seed: u64);
    /// The agent-visible state.
    fn state(&self) -> &Self::State;
    /// The hidden truth: for clairvoyant experts and for scoring only.
    fn truth(&self) -> &Self::Truth;
    /// Every action legal now (in every action set the env offers).
    fn legal_actions(&self, out: &mut Vec<Self::Action>);
    /// Apply an action. Illegal actions are an error, never a panic.
    fn step(&mut self, action: Self::Action) -> Result<Step, EnvError>;
    /// Actions taken in this episode (the start observation is not one).
    fn actions_taken(&self) -> usize;
    /// The outcome, once the episode is over.
    fn outcome(&self) -> Option<Outcome>;
    /// Counts of notable events in this episode so far that do not end it
    /// (the clutter env's failed grasps, say); tables report their sums.
    fn events(&self) -> Vec<(&'static str, usize)> {
        Vec::new()
    }
}
