//! Running one episode: the loop every protocol, table and DAgger round shares.

use crate::env::{Env, EnvError, FailureReason, Outcome, Step};
use crate::policy::Decision;
use serde::{Deserialize, Serialize};

/// How one episode went.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub outcome: Outcome,
    /// Actions taken (the start observation is free).
    pub actions: usize,
}

/// Run the env's current episode to its end. `act` chooses an action from the
/// env (policies read `env.state()`, clairvoyant experts may read
/// `env.truth()`); `observe` sees each action and its step before the next
/// decision. A [`Decision::NoAction`] ends the episode as `no-action`.
pub fn run_episode<E: Env>(
    env: &mut E,
    mut act: impl FnMut(&E) -> Decision<E::Action>,
    mut observe: impl FnMut(&E, E::Action, &Step),
) -> Result<EpisodeResult, EnvError> {
    while env.outcome().is_none() {
        match act(env) {
            Decision::Act(a) => {
                let step = env.step(a)?;
                observe(env, a, &step);
            }
            Decision::NoAction => {
                return Ok(EpisodeResult {
                    outcome: Outcome::Failure(FailureReason::NoAction),
                    actions: env.actions_taken(),
                })
            }
        }
    }
    Ok(EpisodeResult {
        outcome: env.outcome().expect("loop ends with an outcome"),
        actions: env.actions_taken(),
    })
}
