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

/// An expert's prices of the actions it can price ([`Expert::cost_to_go`]).
pub type Prices<A> = Vec<(A, f64)>;

/// A label and, when asked for, the prices of the same state ([`Expert::label_priced`]).
pub type Priced<A> = (Decision<A>, Option<Prices<A>>);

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
    /// The label and, when `priced` and the expert acts, its prices
    /// ([`Expert::cost_to_go`]) of the same state, asked as one query. The
    /// default asks [`Expert::label`], then [`Expert::cost_to_go`]; an
    /// expert whose label is the best of its own prices (clutter's oracle)
    /// overrides it to search the state once instead of twice.
    fn label_priced(
        &mut self,
        state: &E::State,
        truth: Option<&E::Truth>,
        priced: bool,
    ) -> Priced<E::Action> {
        let d = self.label(state, truth);
        let costs = match d {
            Decision::Act(_) if priced => self.cost_to_go(state, truth),
            _ => None,
        };
        (d, costs)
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
    /// [`Expert::intervene`] and, where it takes over with an action and
    /// `priced`, its prices of the state ([`Expert::cost_to_go`]), asked as
    /// one query (HG-DAgger with graded labels or a cost-sensitive
    /// learner). The default asks the two in turn; clutter's oracle, whose
    /// takeover is its label and whose label is the best of its prices,
    /// answers both from one search.
    fn intervene_priced(
        &mut self,
        state: &E::State,
        truth: Option<&E::Truth>,
        proposed: &Decision<E::Action>,
        priced: bool,
    ) -> Option<Priced<E::Action>> {
        let d = self.intervene(state, truth, proposed)?;
        let costs = match d {
            Decision::Act(_) if priced => self.cost_to_go(state, truth),
            _ => None,
        };
        Some((d, costs))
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

/// [`query`] and, when `priced` and the expert acts, [`query_costs`] of the
/// same state, as one query ([`Expert::label_priced`]).
pub fn query_priced<E: Env, X: Expert<E> + ?Sized>(
    expert: &mut X,
    env: &E,
    priced: bool,
) -> Priced<E::Action> {
    let truth = expert.reads_truth().then(|| env.truth());
    expert.label_priced(env.state(), truth, priced)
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

/// [`query_intervene`] and, where the expert takes over with an action and
/// `priced`, its prices of the same state, as one query
/// ([`Expert::intervene_priced`]).
pub fn query_intervene_priced<E: Env, X: Expert<E> + ?Sized>(
    expert: &mut X,
    env: &E,
    proposed: &Decision<E::Action>,
    priced: bool,
) -> Option<Priced<E::Action>> {
    let truth = expert.reads_truth().then(|| env.truth());
    expert.intervene_priced(env.state(), truth, proposed, priced)
}

/// Ask `expert` for the cost-to-go of every action in the env's current
/// state ([`Expert::cost_to_go`]), on the same terms as [`query`].
pub fn query_costs<E: Env, X: Expert<E> + ?Sized>(expert: &mut X, env: &E) -> Option<Vec<(E::Action, f64)>> {
    let truth = expert.reads_truth().then(|| env.truth());
    expert.cost_to_go(env.state(), truth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{EnvError, Outcome, Step};

    /// A one-state env whose truth is the action to take (0: none).
    struct Pick(u8);
    impl Env for Pick {
        type Action = u8;
        type State = ();
        type Truth = u8;
        fn reset(&mut self, _: u64) {}
        fn state(&self) -> &() {
            &()
        }
        fn truth(&self) -> &u8 {
            &self.0
        }
        fn legal_actions(&self, out: &mut Vec<u8>) {
            out.clear();
            out.push(self.0);
        }
        fn step(&mut self, _: u8) -> Result<Step, EnvError> {
            Err(EnvError::EpisodeOver)
        }
        fn actions_taken(&self) -> usize {
            0
        }
        fn outcome(&self) -> Option<Outcome> {
            None
        }
    }

    /// Reads the truth, and counts the searches it is asked for.
    #[derive(Default)]
    struct Counting {
        labels: usize,
        prices: usize,
    }
    impl Expert<Pick> for Counting {
        fn name(&self) -> String {
            "counting".into()
        }
        fn reads_truth(&self) -> bool {
            true
        }
        fn label(&mut self, _: &(), truth: Option<&u8>) -> Decision<u8> {
            self.labels += 1;
            match truth.copied() {
                Some(0) | None => Decision::NoAction,
                Some(a) => Decision::Act(a),
            }
        }
        fn cost_to_go(&mut self, _: &(), truth: Option<&u8>) -> Option<Vec<(u8, f64)>> {
            self.prices += 1;
            truth.map(|&a| vec![(a, 0.0)])
        }
    }

    #[test]
    fn a_priced_query_asks_the_prices_only_where_the_expert_acts() {
        let mut x = Counting::default();
        assert_eq!(query_priced(&mut x, &Pick(3), true), (Decision::Act(3), Some(vec![(3, 0.0)])));
        assert_eq!((x.labels, x.prices), (1, 1));
        assert_eq!(query_priced(&mut x, &Pick(3), false), (Decision::Act(3), None));
        assert_eq!((x.labels, x.prices), (2, 1), "unpriced: no prices asked");
        assert_eq!(query_priced(&mut x, &Pick(0), true), (Decision::NoAction, None));
        assert_eq!((x.labels, x.prices), (3, 1), "no action: nothing to price");
    }

    #[test]
    fn a_priced_takeover_asks_the_prices_only_where_the_expert_takes_over_with_an_action() {
        let mut x = Counting::default();
        let took = query_intervene_priced(&mut x, &Pick(3), &Decision::Act(1), true);
        assert_eq!(took, Some((Decision::Act(3), Some(vec![(3, 0.0)]))));
        assert_eq!((x.labels, x.prices), (1, 1));
        assert_eq!(query_intervene_priced(&mut x, &Pick(3), &Decision::Act(3), true), None);
        assert_eq!((x.labels, x.prices), (2, 1), "let through: nothing to price");
        let unpriced = query_intervene_priced(&mut x, &Pick(3), &Decision::Act(1), false);
        assert_eq!(unpriced, Some((Decision::Act(3), None)));
        assert_eq!((x.labels, x.prices), (3, 1), "unpriced: no prices asked");
        let declined = query_intervene_priced(&mut x, &Pick(0), &Decision::Act(1), true);
        assert_eq!(declined, Some((Decision::NoAction, None)));
        assert_eq!((x.labels, x.prices), (4, 1), "taken over to no action: nothing to price");
    }
}
