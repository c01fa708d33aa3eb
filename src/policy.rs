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
    /// HG-DAgger (Kelly et al. 2019): the learner is about to play
    /// `proposed` in `state`. `None` lets it; `Some(decision)` takes over
    /// (the state is then labelled with the expert's action, which is
    /// played). A program takes over exactly where its own action differs
    /// from the learner's (the default); a person decides by watching.
    fn intervene(
        &mut self,
        state: &E::State,
        truth: Option<&E::Truth>,
        proposed: &Decision<E::Action>,
    ) -> Option<Decision<E::Action>> {
        let own = self.label(state, truth);
        (own != *proposed).then_some(own)
    }
    /// The loop's roll-in episode just ended with `outcome` in `state` (a
    /// person is shown how it ended); programs ignore it.
    fn episode_end(&mut self, state: &E::State, outcome: crate::env::Outcome) {
        let _ = (state, outcome);
    }
    /// Seconds a person has spent answering so far (cumulative); `None`
    /// for a program. The loop reports each round's share per label.
    fn seconds_spent(&self) -> Option<f64> {
        None
    }
    /// Whether the expert asked to end the run (a person quitting); the
    /// loop stops the round with [`crate::dagger::DaggerError::Stopped`].
    fn stopped(&self) -> bool {
        false
    }
}

/// Ask `expert` for its action in the env's current state, handing it the
/// truth only if it declared that it reads it.
pub fn query<E: Env, X: Expert<E> + ?Sized>(expert: &mut X, env: &E) -> Decision<E::Action> {
    let truth = expert.reads_truth().then(|| env.truth());
    expert.label(env.state(), truth)
}

/// Let `expert` watch the learner's `proposed` decision in the env's current
/// state ([`Expert::intervene`]), on the same terms as [`query`].
pub fn query_intervene<E: Env, X: Expert<E> + ?Sized>(
    expert: &mut X,
    env: &E,
    proposed: &Decision<E::Action>,
) -> Option<Decision<E::Action>> {
    let truth = expert.reads_truth().then(|| env.truth());
    expert.intervene(env.state(), truth, proposed)
}

/// Ask `expert` for the cost-to-go of every action in the env's current
/// state ([`Expert::cost_to_go`]), on the same terms as [`query`].
pub fn query_costs<E: Env, X: Expert<E> + ?Sized>(expert: &mut X, env: &E) -> Option<Vec<(E::Action, f64)>> {
    let truth = expert.reads_truth().then(|| env.truth());
    expert.cost_to_go(env.state(), truth)
}
