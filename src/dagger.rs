//! DAgger (Ross, Gordon & Bagnell, *A Reduction of Imitation Learning and
//! Structured Prediction to No-Regret Online Learning*, AISTATS 2011,
//! Algorithm 3.1), generic over the env, the expert, the decoder (how labels
//! become samples and scores become actions) and the learner.
//!
//! Round 0 is behaviour cloning: the expert acts. In round `i` the roll-in is
//! a per-step mixture: with probability `β_i` the expert acts, otherwise the
//! current learned policy. Every visited state is labelled by the expert,
//! whichever acted; the new samples join all earlier rounds' and the learner
//! is refit (from scratch, or warm-started where the learner supports it).
//! With a cost-sensitive learner ([`Learner::wants_costs`]) the loop is
//! AggreVaTe (Ross & Bagnell 2014): the same roll-ins, but every visited
//! state is labelled with the expert's cost-to-go of every action
//! ([`Expert::cost_to_go`]), one expert query per state as in DAgger.
//!
//! Which states are labelled is the run's [`Query`]: every visited state
//! (DAgger, the default); only where the learner is unsure — its margin
//! below a threshold, or a bootstrap ensemble disagreeing with it — with
//! the expert acting there and the learner elsewhere (gated queries, as in
//! EnsembleDAgger); or only where the expert, watching the learner, takes
//! over ([`Expert::intervene`]: HG-DAgger, Kelly et al. 2019). Round 0 is
//! behaviour cloning in every mode.
//!
//! Each round's policy is evaluated on a fixed protocol and on a separate
//! validation protocol; the returned policy is the best round on validation,
//! or the last.
//!
//! The loop is a value ([`DaggerState`]) advanced one round at a time by
//! [`Dagger::round`], so callers can checkpoint between rounds and resume.
//! Every random choice is drawn from streams derived from the base seed and
//! the round and episode indices, so a resumed run replays exactly.

use crate::env::{Env, FailureReason, Outcome};
use crate::learn::{Dataset, LearnError, Learner, Model};
use crate::policy::{
    end_episode, query, query_intervene_priced, query_priced, Decision, Expert, LoopPosition, Priced, Prices,
};
use crate::rollout::run_episode;
use crate::seed::derive;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// The expert's share of control in round `i`.
pub trait BetaSchedule: Send + Sync {
    fn beta(&self, round: usize) -> f64;
}

impl<F: Fn(usize) -> f64 + Send + Sync> BetaSchedule for F {
    fn beta(&self, round: usize) -> f64 {
        self(round)
    }
}

/// The β schedules of the paper and Ross et al.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Schedule {
    /// β = 1 in round 0, then 0 (Ross et al.'s favourite).
    Indicator,
    /// β = p^i.
    Exponential { p: f64 },
    /// β falls linearly from 1 in round 0 to 0 in round `rounds`.
    Linear { rounds: usize },
    /// β fixed (round 0 is still pure expert).
    Constant { beta: f64 },
}

impl Schedule {
    /// Check the parameters; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            Schedule::Exponential { p } if !(0.0..=1.0).contains(&p) => {
                Err(format!("schedule.p = {p}: must lie in [0, 1]"))
            }
            Schedule::Constant { beta } if !(0.0..=1.0).contains(&beta) => {
                Err(format!("schedule.beta = {beta}: must lie in [0, 1]"))
            }
            Schedule::Linear { rounds: 0 } => {
                Err("schedule.rounds = 0: the ramp needs at least one round".into())
            }
            _ => Ok(()),
        }
    }
}

impl BetaSchedule for Schedule {
    fn beta(&self, round: usize) -> f64 {
        match *self {
            Schedule::Indicator => f64::from(u8::from(round == 0)),
            Schedule::Exponential { p } => p.powi(round as i32),
            Schedule::Linear { rounds } => (1.0 - round as f64 / rounds as f64).max(0.0),
            Schedule::Constant { beta } => beta,
        }
    }
}

/// How labels become samples and model scores become actions (the paper's
/// MC, BE and B8 decoders implement this over an env's action space).
pub trait Decode<S, A> {
    /// An empty dataset of the right shape.
    fn empty_dataset(&self) -> Dataset;
    /// Add the samples of state `s` where the expert chose `expert`.
    fn add_samples(&self, s: &S, expert: A, rng: &mut StdRng, data: &mut Dataset) -> usize;
    /// Add the cost-sensitive samples of state `s`, where the expert priced
    /// each action (AggreVaTe); `None`: this decoder has no cost-sensitive form.
    fn add_cost_samples(&self, s: &S, costs: &[(A, f64)], data: &mut Dataset) -> Option<usize> {
        let _ = (s, costs, data);
        None
    }
    /// Whether this decoder labels from the expert's prices of the actions
    /// ([`Decode::add_cost_samples`]) even for a learner that fits classes
    /// (BE and B8 graded: every action priced nearly as well as the best is
    /// a positive); `false` (the default): from the expert's action.
    fn grades(&self) -> bool {
        false
    }
    /// The action of `model` in `s`.
    fn decide(&self, model: &dyn Model, s: &S) -> Decision<A>;
    /// The action and how sure the model is of it: the gap between the
    /// best and the second-best action's score ([`Query::Margin`] asks the
    /// expert below a threshold); `None` (the default): no margin.
    fn decide_with_margin(&self, model: &dyn Model, s: &S) -> (Decision<A>, Option<f64>) {
        (self.decide(model, s), None)
    }
}

/// Which visited states the expert labels, and who acts there. Round 0 is
/// behaviour cloning in every mode (no learner yet: the expert acts and
/// labels every state).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Query {
    /// DAgger: every visited state is labelled; the β-mixture acts.
    #[default]
    All,
    /// Gated by the margin (the learner's best action score minus its
    /// second best, [`Decode::decide_with_margin`]): below `threshold`
    /// the learner asks, the expert labels and acts; elsewhere the learner
    /// acts alone and nothing is labelled. The schedule is not used.
    Margin { threshold: f64 },
    /// Gated by disagreement (EnsembleDAgger, Menda et al. 2019, with a
    /// vote in place of a variance): `members` models fitted each round on
    /// bootstrap resamples of the aggregated data; where more than
    /// `threshold` of them decide otherwise than the learner, it asks (the
    /// expert labels and acts). The schedule is not used.
    Ensemble { members: usize, threshold: f64 },
    /// HG-DAgger (Kelly et al. 2019): the learner acts, the expert watches
    /// and takes over ([`Expert::intervene`]); only the states it controls
    /// are labelled. The schedule is not used.
    Takeover,
}

impl Query {
    /// Check the parameters; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            Query::Margin { threshold } if !(threshold.is_finite() && threshold >= 0.0) => {
                Err(format!("query.threshold = {threshold}: a margin threshold must be finite and >= 0"))
            }
            Query::Ensemble { members, .. } if !(2..=50).contains(&members) => {
                Err(format!("query.members = {members}: an ensemble needs 2 to 50 members"))
            }
            Query::Ensemble { threshold, .. } if !(0.0..1.0).contains(&threshold) => Err(format!(
                "query.threshold = {threshold}: the share of members that disagree must lie in [0, 1)"
            )),
            _ => Ok(()),
        }
    }

    /// Short name for tables and messages.
    pub fn describe(&self) -> String {
        match self {
            Query::All => "all states".into(),
            Query::Margin { threshold } => format!("margin < {threshold}"),
            Query::Ensemble { members, threshold } => {
                format!("{members}-member bootstrap ensemble, disagreement > {threshold}")
            }
            Query::Takeover => "takeover (HG-DAgger)".into(),
        }
    }
}

/// A fixed list of evaluation episodes.
pub trait Protocol<E: Env> {
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Start episode `i` of the protocol in `env`.
    fn start(&self, env: &mut E, i: usize);
}

/// A protocol of `env.reset(seed)` episodes.
pub struct SeedProtocol(pub Vec<u64>);

impl<E: Env> Protocol<E> for SeedProtocol {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn start(&self, env: &mut E, i: usize) {
        env.reset(self.0[i]);
    }
}

/// Which round's policy a run returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Selection {
    /// The best round on the validation protocol (ties: the earliest).
    BestValidation,
    Last,
}

/// Loop settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DaggerSettings {
    pub rounds: usize,
    /// Roll-in episodes per round.
    pub episodes_per_round: usize,
    /// Stop when this many expert labels have been asked for in total.
    pub label_budget: Option<usize>,
    /// Refit from the previous round's model where the learner supports it.
    pub warm_start: bool,
    pub selection: Selection,
    pub seed: u64,
    /// Which states are labelled (default: every visited state).
    #[serde(default)]
    pub query: Query,
}

/// Results of playing a protocol.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub trials: usize,
    pub successes: usize,
    pub success_rate: f64,
    /// Mean actions over the successful trials (`None` without any).
    pub mean_actions: Option<f64>,
    pub failures: BTreeMap<String, usize>,
}

/// One row of a learning curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundMetrics {
    pub round: usize,
    pub beta: f64,
    /// Expert labels asked for in this round's roll-ins.
    pub labels: usize,
    pub labels_total: usize,
    /// States visited in this round's roll-ins (labelled or not).
    #[serde(default)]
    pub steps: usize,
    /// Seconds a person spent answering in this round ([`Expert::seconds_spent`];
    /// absent for a program).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub person_seconds: Option<f64>,
    pub episodes: usize,
    /// Samples in the aggregated dataset.
    pub dataset_size: usize,
    pub eval: Evaluation,
    pub validation: Evaluation,
    /// Share of held-out expert states where the policy picks the expert's action.
    pub agreement: f64,
    /// Solvers of this round's fit that stopped at their iteration cap
    /// ([`Model::unconverged`]); empty when the fit converged.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unconverged: Vec<String>,
    /// Wall time of the fit (not part of any reproducible output).
    #[serde(skip)]
    pub fit_seconds: f64,
}

/// Everything a run carries from one round to the next: what a checkpoint holds.
pub struct DaggerState {
    /// The next round to run.
    pub next_round: usize,
    pub data: Dataset,
    pub model: Option<Box<dyn Model>>,
    /// The selected round and its model so far.
    pub best: Option<(usize, Box<dyn Model>)>,
    pub curve: Vec<RoundMetrics>,
    pub labels_total: usize,
    /// The label budget ran out.
    pub exhausted: bool,
}

impl DaggerState {
    pub fn new(data: Dataset) -> Self {
        DaggerState {
            next_round: 0,
            data,
            model: None,
            best: None,
            curve: Vec::new(),
            labels_total: 0,
            exhausted: false,
        }
    }
}

/// Errors of a round.
#[derive(Debug, thiserror::Error)]
pub enum DaggerError {
    #[error("{0}")]
    Learner(LearnError),
    #[error("fit failed in round {round}: {source}")]
    Fit { round: usize, source: LearnError },
    #[error("environment error in round {round}: {source}")]
    Env { round: usize, source: crate::env::EnvError },
    /// A cost-sensitive learner met an expert or decoder without costs.
    #[error("{0}")]
    Costs(String),
    /// A gated query met a decoder without a margin.
    #[error("{0}")]
    Gate(String),
    /// The expert asked to end the run ([`Expert::stopped`]) during this round.
    #[error("the expert ended the run during round {round}")]
    Stopped { round: usize },
}

/// One DAgger run: the pieces, borrowed.
pub struct Dagger<'a, E: Env, X: ?Sized, D> {
    pub env: &'a mut E,
    pub expert: &'a mut X,
    pub decode: &'a D,
    pub learner: &'a dyn Learner,
    pub schedule: &'a dyn BetaSchedule,
    pub settings: &'a DaggerSettings,
    pub eval: &'a dyn Protocol<E>,
    /// Where `eval` is played when not on `env` (a larger board: the
    /// transfer protocol); roll-ins and validation stay on `env`.
    pub eval_env: Option<&'a mut E>,
    pub validation: &'a dyn Protocol<E>,
    /// Held-out states labelled by the expert, for the agreement metric.
    pub heldout: &'a [(E::State, E::Action)],
    /// Per-round label targets (behaviour cloning on a matched label count):
    /// round `i` rolls in until `targets[i]` labels in total, ignoring
    /// `episodes_per_round`.
    pub label_targets: Option<&'a [usize]>,
    /// Stream name of the roll-in seeds (different runs may share or not).
    pub stream: &'a str,
}

impl<'a, E, X, D> Dagger<'a, E, X, D>
where
    E: Env,
    X: Expert<E> + ?Sized,
    D: Decode<E::State, E::Action>,
{
    /// Whether the run has more rounds to go.
    pub fn done(&self, state: &DaggerState) -> bool {
        state.next_round >= self.settings.rounds || state.exhausted
    }

    /// Run round `state.next_round` and record its metrics.
    /// Before round 0 the learner's hyper-parameters are checked
    /// ([`Learner::validate`]), so a bad value fails before any roll-in.
    pub fn round(&mut self, state: &mut DaggerState) -> Result<RoundMetrics, DaggerError> {
        let round = state.next_round;
        let s = self.settings;
        if round == 0 {
            self.learner.validate().map_err(DaggerError::Learner)?;
        }
        // Gated and takeover rounds have no mixture: the learner acts unless the expert does.
        let beta = match (round, &s.query) {
            (0, _) => 1.0,
            (_, Query::All) => self.schedule.beta(round).clamp(0.0, 1.0),
            _ => 0.0,
        };
        let round_seed = derive(s.seed, self.stream, round as u64);
        let mut labels = 0usize;
        let mut episodes = 0usize;
        let target = self.label_targets.map(|t| t[round.min(t.len() - 1)]);
        let budget = s.label_budget.unwrap_or(usize::MAX);
        let mut steps = 0usize;
        let seconds_before = self.expert.seconds_spent();
        // The gate's ensemble: fitted on bootstrap resamples of the data the
        // current model was fitted on (so a resumed run refits the same members).
        let members = match (&s.query, &state.model) {
            (Query::Ensemble { members, .. }, Some(_)) => self.ensemble(state, round, *members)?,
            _ => Vec::new(),
        };
        loop {
            let enough = match target {
                Some(t) => state.labels_total >= t,
                None => episodes >= s.episodes_per_round,
            };
            if enough || state.labels_total >= budget || episodes >= 1_000_000 {
                break;
            }
            let ep_seed = derive(round_seed, "episode", episodes as u64);
            let mut mix = StdRng::seed_from_u64(derive(ep_seed, "mix", 0));
            let mut sample_rng = StdRng::seed_from_u64(derive(ep_seed, "samples", 0));
            self.env.reset(ep_seed);
            self.expert.reset(ep_seed);
            self.expert.position(&LoopPosition {
                stream: self.stream,
                round,
                rounds: s.rounds,
                episode: episodes,
                episodes: target.is_none().then_some(s.episodes_per_round),
                labels_total: state.labels_total,
                has_learner: state.model.is_some(),
            });
            episodes += 1;
            while self.env.outcome().is_none() {
                if state.labels_total >= budget || target.is_some_and(|t| state.labels_total >= t) {
                    break;
                }
                steps += 1;
                let learner = state.model.as_deref();
                let action = match (&s.query, learner) {
                    (Query::All, _) | (_, None) => {
                        let (Decision::Act(label), costs) = self.ask(round)? else {
                            break;
                        };
                        self.record(state, label, costs, &mut sample_rng)?;
                        labels += 1;
                        let expert_acts = mix.random::<f64>() < beta;
                        match (&state.model, expert_acts) {
                            (Some(m), false) => match self.decode.decide(m.as_ref(), self.env.state()) {
                                Decision::Act(a) => a,
                                Decision::NoAction => break,
                            },
                            _ => label,
                        }
                    }
                    (Query::Takeover, Some(m)) => {
                        let proposed = self.decode.decide(m, self.env.state());
                        let priced = self.priced();
                        let taken = query_intervene_priced(self.expert, self.env, &proposed, priced);
                        if self.expert.stopped() {
                            return Err(DaggerError::Stopped { round });
                        }
                        match (taken, proposed) {
                            (None, Decision::Act(a)) => a,
                            (None, Decision::NoAction) | (Some((Decision::NoAction, _)), _) => break,
                            (Some((Decision::Act(a), costs)), _) => {
                                self.record(state, a, costs, &mut sample_rng)?;
                                labels += 1;
                                a
                            }
                        }
                    }
                    (gate, Some(m)) => {
                        let (own, unsure) = match *gate {
                            Query::Margin { threshold } => {
                                let (d, margin) = self.decode.decide_with_margin(m, self.env.state());
                                let margin = margin.ok_or_else(|| {
                                    DaggerError::Gate("query = margin: this decoder gives no margin".into())
                                })?;
                                (d, margin < threshold)
                            }
                            Query::Ensemble { threshold, .. } => {
                                let d = self.decode.decide(m, self.env.state());
                                let st = self.env.state();
                                let differ = members
                                    .iter()
                                    .filter(|e| self.decode.decide(e.as_ref(), st) != d)
                                    .count();
                                (d, differ as f64 > threshold * members.len() as f64)
                            }
                            Query::All | Query::Takeover => unreachable!("handled above"),
                        };
                        match own {
                            Decision::Act(a) if !unsure => a,
                            // Unsure (or no action of its own): the expert labels and acts.
                            _ => {
                                let (Decision::Act(label), costs) = self.ask(round)? else {
                                    break;
                                };
                                self.record(state, label, costs, &mut sample_rng)?;
                                labels += 1;
                                label
                            }
                        }
                    }
                };
                self.env.step(action).map_err(|source| DaggerError::Env { round, source })?;
            }
            if let Some(outcome) = self.env.outcome() {
                end_episode(self.expert, self.env, outcome);
            }
        }
        let person_seconds = self.expert.seconds_spent().map(|t| t - seconds_before.unwrap_or(0.0));
        if state.labels_total >= budget {
            state.exhausted = true;
        }
        let t = Instant::now();
        let fit_seed = derive(s.seed, "fit", round as u64);
        let prev = if s.warm_start { state.model.as_deref() } else { None };
        let model = self
            .learner
            .fit_from(&state.data, fit_seed, prev)
            .map_err(|source| DaggerError::Fit { round, source })?;
        let fit_seconds = t.elapsed().as_secs_f64();
        let eval = match self.eval_env.as_deref_mut() {
            Some(env) => evaluate(env, self.decode, model.as_ref(), self.eval),
            None => evaluate(self.env, self.decode, model.as_ref(), self.eval),
        };
        let validation = evaluate(self.env, self.decode, model.as_ref(), self.validation);
        let agreement = if self.heldout.is_empty() {
            0.0
        } else {
            let hits = self
                .heldout
                .iter()
                .filter(|(st, a)| self.decode.decide(model.as_ref(), st) == Decision::Act(*a))
                .count();
            hits as f64 / self.heldout.len() as f64
        };
        let metrics = RoundMetrics {
            round,
            beta,
            labels,
            labels_total: state.labels_total,
            steps,
            person_seconds,
            episodes,
            dataset_size: state.data.len(),
            eval,
            validation,
            agreement,
            unconverged: model.unconverged(),
            fit_seconds,
        };
        let better = match (&state.best, s.selection) {
            (None, _) | (_, Selection::Last) => true,
            (Some((r, _)), Selection::BestValidation) => {
                metrics.validation.success_rate > state.curve[*r].validation.success_rate
            }
        };
        if better {
            state.best = Some((round, model.clone_box()));
        }
        state.model = Some(model);
        state.curve.push(metrics.clone());
        state.next_round += 1;
        Ok(metrics)
    }

    /// Whether labels are recorded with the expert's prices: a cost-sensitive
    /// learner (AggreVaTe) or a decoder that grades.
    fn priced(&self) -> bool {
        self.learner.wants_costs() || self.decode.grades()
    }

    /// The expert's label in the env's current state, and its prices there
    /// when labels are recorded with them ([`query_priced`]: one query); a
    /// person quitting ends the round.
    fn ask(&mut self, round: usize) -> Result<Priced<E::Action>, DaggerError> {
        let priced = self.priced();
        let d = query_priced(self.expert, self.env, priced);
        if self.expert.stopped() {
            return Err(DaggerError::Stopped { round });
        }
        Ok(d)
    }

    /// Add the current state's samples, labelled `label` (AggreVaTe: with
    /// `costs`, the expert's cost-to-go of every action there, asked with
    /// the label), and count the label.
    fn record(
        &mut self,
        state: &mut DaggerState,
        label: E::Action,
        costs: Option<Prices<E::Action>>,
        rng: &mut StdRng,
    ) -> Result<(), DaggerError> {
        state.labels_total += 1;
        if self.priced() {
            let costs = costs.ok_or_else(|| {
                DaggerError::Costs(format!(
                    "learner {} is cost-sensitive or its decoder grades, but expert {} prices no action",
                    self.learner.describe(),
                    self.expert.name()
                ))
            })?;
            self.decode.add_cost_samples(self.env.state(), &costs, &mut state.data).ok_or_else(|| {
                DaggerError::Costs("this decoder has no cost-sensitive form (use MC)".into())
            })?;
        } else {
            self.decode.add_samples(self.env.state(), label, rng, &mut state.data);
        }
        Ok(())
    }

    /// `members` models fitted on bootstrap resamples (rows drawn with
    /// replacement, as many as the data holds) of the aggregated data.
    fn ensemble(
        &self,
        state: &DaggerState,
        round: usize,
        members: usize,
    ) -> Result<Vec<Box<dyn Model>>, DaggerError> {
        let n = state.data.len();
        (0..members)
            .map(|k| {
                let seed = derive(derive(self.settings.seed, "ensemble", round as u64), "member", k as u64);
                let mut rng = StdRng::seed_from_u64(derive(seed, "resample", 0));
                let idx: Vec<usize> = (0..n).map(|_| rng.random_range(0..n)).collect();
                self.learner
                    .fit(&state.data.subset(&idx), derive(seed, "fit", 0))
                    .map_err(|source| DaggerError::Fit { round, source })
            })
            .collect()
    }
}

/// Play every episode of `protocol` with the decoded model.
pub fn evaluate<E: Env, D: Decode<E::State, E::Action>>(
    env: &mut E,
    decode: &D,
    model: &dyn Model,
    protocol: &dyn Protocol<E>,
) -> Evaluation {
    let mut ev = Evaluation { trials: protocol.len(), ..Default::default() };
    let mut actions = 0usize;
    for i in 0..protocol.len() {
        protocol.start(env, i);
        let r = run_episode(env, |e| decode.decide(model, e.state()), |_, _, _| {})
            .expect("decoders only choose legal actions");
        match r.outcome {
            Outcome::Success => {
                ev.successes += 1;
                actions += r.actions;
            }
            Outcome::Failure(f) => *ev.failures.entry(f.as_str().to_string()).or_insert(0) += 1,
        }
    }
    ev.success_rate = ev.successes as f64 / ev.trials.max(1) as f64;
    ev.mean_actions = (ev.successes > 0).then(|| actions as f64 / ev.successes as f64);
    ev
}

/// Roll out the expert on `seeds` and keep every visited state with its label.
pub fn expert_states<E, X>(env: &mut E, expert: &mut X, seeds: &[u64]) -> Vec<(E::State, E::Action)>
where
    E: Env,
    E::State: Clone,
    X: Expert<E> + ?Sized,
{
    let mut out = Vec::new();
    for &seed in seeds {
        env.reset(seed);
        expert.reset(seed);
        while env.outcome().is_none() {
            let Decision::Act(a) = query(expert, env) else {
                break;
            };
            out.push((env.state().clone(), a));
            if env.step(a).is_err() {
                break;
            }
        }
    }
    out
}

/// Failure reasons in a fixed order, for tables.
pub const FAILURE_REASONS: [FailureReason; 3] =
    [FailureReason::Mine, FailureReason::Budget, FailureReason::NoAction];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules() {
        assert_eq!(Schedule::Indicator.beta(0), 1.0);
        assert_eq!(Schedule::Indicator.beta(3), 0.0);
        assert_eq!(Schedule::Exponential { p: 0.5 }.beta(2), 0.25);
        assert_eq!(Schedule::Linear { rounds: 4 }.beta(1), 0.75);
        assert_eq!(Schedule::Linear { rounds: 4 }.beta(9), 0.0);
        assert!(Schedule::Constant { beta: 1.5 }.validate().unwrap_err().contains("schedule.beta = 1.5"));
        let f = |r: usize| 1.0 / (1.0 + r as f64);
        assert_eq!(BetaSchedule::beta(&f, 1), 0.5);
    }
}
