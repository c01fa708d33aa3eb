//! What both Gymnasium cores keep beside their Rust env: whether an episode
//! runs, the actions that did nothing (each spends one of the budget, so
//! every action of the space is valid, as Gymnasium's checker requires) and
//! the reward's terms.

use crate::value_error;
use hypodagger::{FailureReason, Outcome, Step};
use pyo3::prelude::*;
use pyo3::types::PyDict;

pub(crate) struct Episode {
    started: bool,
    /// Actions that did nothing this episode.
    idle: usize,
    /// The budget ran out on idle actions.
    cut: bool,
    action_cost: f64,
    failure_penalty: f64,
}

impl Episode {
    /// The reward's terms, checked: finite and at least 0.
    pub fn new(action_cost: f64, failure_penalty: f64) -> PyResult<Episode> {
        for (name, v) in [("action_cost", action_cost), ("failure_penalty", failure_penalty)] {
            if !v.is_finite() || v < 0.0 {
                return Err(value_error(format!("{name} = {v}: must be finite and at least 0")));
            }
        }
        Ok(Episode { started: false, idle: 0, cut: false, action_cost, failure_penalty })
    }

    pub fn start(&mut self) {
        (self.started, self.idle, self.cut) = (true, 0, false);
    }

    /// How the episode ended, the env's `outcome` or the budget spent idle.
    pub fn outcome(&self, env: Option<Outcome>) -> Option<Outcome> {
        if self.cut {
            return Some(Outcome::Failure(FailureReason::Budget));
        }
        env
    }

    /// An error unless an episode is running.
    pub fn check_running(&self, what: &str, env: Option<Outcome>) -> PyResult<()> {
        if !self.started {
            return Err(value_error(format!("{what} before reset: call reset() first")));
        }
        if self.outcome(env).is_some() {
            return Err(value_error(format!("{what}: the episode is over: call reset()")));
        }
        Ok(())
    }

    /// Actions taken, the idle ones included.
    pub fn actions(&self, taken: usize) -> usize {
        taken + self.idle
    }

    /// After the env stepped (`taken` actions so far, of `budget`):
    /// (terminated, truncated).
    pub fn acted(&mut self, st: Step, taken: usize, budget: usize) -> (bool, bool) {
        self.cut = st.outcome.is_none() && taken + self.idle >= budget;
        (st.terminated, st.truncated || self.cut)
    }

    /// After an action that did nothing: (terminated, truncated).
    pub fn idled(&mut self, taken: usize, budget: usize) -> (bool, bool) {
        self.idle += 1;
        self.cut = taken + self.idle >= budget;
        (false, self.cut)
    }

    /// 1 on success, else 0, less the action's cost and the failure's penalty.
    pub fn reward(&self, outcome: Option<Outcome>) -> f64 {
        let mut r = 0.0 - self.action_cost;
        match outcome {
            Some(Outcome::Success) => r += 1.0,
            Some(Outcome::Failure(_)) => r -= self.failure_penalty,
            None => {}
        }
        r
    }

    /// `info`'s `actions`, `outcome` (`success` / `failure` / None) and
    /// `failure` (the reason) into `d`.
    pub fn fill_info(&self, d: &Bound<'_, PyDict>, taken: usize, env: Option<Outcome>) -> PyResult<()> {
        d.set_item("actions", self.actions(taken))?;
        let (outcome, failure) = match self.outcome(env) {
            None => (None, None),
            Some(Outcome::Success) => (Some("success"), None),
            Some(Outcome::Failure(why)) => (Some("failure"), Some(why.as_str())),
        };
        d.set_item("outcome", outcome)?;
        d.set_item("failure", failure)
    }
}
