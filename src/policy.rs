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
    /// An expert that looks only one step ahead may give that step's price
    /// instead and says so (clutter's oracle): graded decoders
    /// ([`crate::dagger::Decode::grades`]) read either, and its env then
    /// refuses cost-sensitive learners.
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
    /// Where the DAgger loop is, told before every roll-in episode (a
    /// person's screen shows it); programs ignore it.
    fn position(&mut self, at: &LoopPosition) {
        let _ = at;
    }
    /// Whether the expert is shown each episode's hidden truth once the
    /// episode is over ([`Expert::episode_end`]'s `answer`): a person is,
    /// to see what they were looking for. Default: no.
    fn shown_answers(&self) -> bool {
        false
    }
    /// The loop's roll-in episode just ended with `outcome` in `state`.
    /// `answer` is the episode's hidden truth, handed over only now, when
    /// every label of the episode is recorded, and only to an expert that
    /// asks for it ([`Expert::shown_answers`]); see [`end_episode`].
    fn episode_end(&mut self, state: &E::State, outcome: crate::env::Outcome, answer: Option<&E::Truth>) {
        let _ = (state, outcome, answer);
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

/// Where the DAgger loop is when a roll-in episode starts ([`Expert::position`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LoopPosition<'a> {
    /// `"dagger"` or `"bc"` (the loop's stream).
    pub stream: &'a str,
    /// This round (0-based) and the run's rounds.
    pub round: usize,
    pub rounds: usize,
    /// This episode of the round (0-based), and the round's episodes
    /// (`None` when the round runs until a label target).
    pub episode: usize,
    pub episodes: Option<usize>,
    /// Labels in the run's dataset before this episode, every earlier round
    /// included (also those of a resumed run).
    pub labels_total: usize,
    /// Whether a learner exists yet (round 0 has none: the expert plays).
    pub has_learner: bool,
}

/// Tell `expert` that the env's episode ended, with the truth if it asked
/// for answers ([`Expert::shown_answers`]).
pub fn end_episode<E: Env, X: Expert<E> + ?Sized>(expert: &mut X, env: &E, outcome: crate::env::Outcome) {
    let answer = expert.shown_answers().then(|| env.truth());
    expert.episode_end(env.state(), outcome, answer);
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
