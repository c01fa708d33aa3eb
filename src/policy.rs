//! Policies (belief -> action) and experts (demonstrators that can be asked
//! for a label in any state the learner visits, as DAgger needs).

use crate::env::Env;

/// What a policy decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision<A> {
    Act(A),
    /// The policy declines to act; the episode fails with reason `no-action`.
    NoAction,
}

/// Maps the agent-visible state to an action.
pub trait Policy<E: Env> {
    fn name(&self) -> String;
    /// Called at the start of every episode; stochastic policies reseed here.
    fn reset(&mut self, episode_seed: u64) {
        let _ = episode_seed;
    }
    fn decide(&mut self, state: &E::State) -> Decision<E::Action>;
}

/// A demonstrator. Belief-only experts see exactly what a policy sees;
/// clairvoyant ones declare it with [`Expert::reads_truth`] and are then
/// handed the hidden truth too.
pub trait Expert<E: Env> {
    fn name(&self) -> String;
    /// Whether this expert reads the hidden truth.
    fn reads_truth(&self) -> bool;
    /// Called at the start of every episode.
    fn reset(&mut self, episode_seed: u64) {
        let _ = episode_seed;
    }
    /// The expert's action in `state`. `truth` is `Some` exactly when
    /// [`Expert::reads_truth`] is true.
    fn label(&mut self, state: &E::State, truth: Option<&E::Truth>) -> Decision<E::Action>;
    /// The cost-to-go `Q(s, a)` of every action the expert can price in
    /// `state` (acting by it and following the expert afterwards), for
    /// AggreVaTe; `None` (the default) for an expert that prices nothing.
    fn cost_to_go(&mut self, state: &E::State, truth: Option<&E::Truth>) -> Option<Vec<(E::Action, f64)>> {
        let _ = (state, truth);
        None
    }
}

/// Ask `expert` for its action in the env's current state, handing it the
/// truth only if it declared that it reads it.
pub fn query<E: Env, X: Expert<E> + ?Sized>(expert: &mut X, env: &E) -> Decision<E::Action> {
    let truth = expert.reads_truth().then(|| env.truth());
    expert.label(env.state(), truth)
}

/// Ask `expert` for the cost-to-go of every action in the env's current
/// state ([`Expert::cost_to_go`]), on the same terms as [`query`].
pub fn query_costs<E: Env, X: Expert<E> + ?Sized>(expert: &mut X, env: &E) -> Option<Vec<(E::Action, f64)>> {
    let truth = expert.reads_truth().then(|| env.truth());
    expert.cost_to_go(env.state(), truth)
}
