//! The paper's agents as decoders over one model's scores.
//!
//! * **MC**: a multiclass model over the features at the agent's location;
//!   each class is an action (minesweeper: a direction); illegal classes are
//!   masked.
//! * **BE**: a binary "actionable or not" model over a candidate's features;
//!   every candidate in the whole world is scored and the best one is taken.
//! * **B8**: the same kind of binary model over the local candidates only; the
//!   best one it calls actionable (score > 0) is taken, and if it calls none
//!   actionable the policy declines ([`Decision::NoAction`]), as in the paper
//!   (or, with [`Decoder::declines`] off, takes the best-scoring one anyway).
//!
//! A decoder also turns an expert's choice in a state into training samples,
//! so the same code labels behaviour-cloning demonstrations and DAgger's
//! relabelled states.

use hypodagger::dagger::Decode;
use hypodagger::learn::argmax;
use hypodagger::{Dataset, Decision, Env, LocalActionSpace, Model, Policy, Scope};
use rand::rngs::StdRng;
use rand::seq::index::sample;
use serde::{Deserialize, Serialize};

/// Which decoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DecoderKind {
    #[serde(rename = "MC")]
    Mc,
    #[serde(rename = "BE")]
    Be,
    #[serde(rename = "B8")]
    B8,
}

impl DecoderKind {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "MC" => Some(DecoderKind::Mc),
            "BE" => Some(DecoderKind::Be),
            "B8" => Some(DecoderKind::B8),
            _ => None,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            DecoderKind::Mc => "MC",
            DecoderKind::Be => "BE",
            DecoderKind::B8 => "B8",
        }
    }
    /// The action scope this decoder acts in.
    pub fn scope(self) -> Scope {
        match self {
            DecoderKind::Be => Scope::Global,
            DecoderKind::Mc | DecoderKind::B8 => Scope::Local,
        }
    }
}

/// A decoder with its sampling settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoder {
    pub kind: DecoderKind,
    /// BE only: extra negatives per state, sampled from the global candidates
    /// that are neither local nor the expert's choice.
    pub extra_negatives: usize,
    /// B8 only: decline ([`Decision::NoAction`]) when no local candidate
    /// scores above zero, as in the paper (`true`, the default); `false`
    /// takes the best-scoring local candidate anyway.
    pub declines: bool,
    /// BE and B8: `Some(slack)` labels from the expert's prices of the
    /// actions ([`Decoder::graded_samples`]) rather than from its one choice.
    pub graded: Option<f64>,
}

impl Decoder {
    pub fn new(kind: DecoderKind) -> Self {
        Decoder { kind, extra_negatives: 0, declines: true, graded: None }
    }

    /// Classes of the model this decoder reads.
    pub fn n_classes<S, Sp: LocalActionSpace<S>>(&self, space: &Sp) -> usize {
        match self.kind {
            DecoderKind::Mc => space.n_classes(),
            DecoderKind::Be | DecoderKind::B8 => 2,
        }
    }

    /// Feature length of the model this decoder reads.
    pub fn dim<S, Sp: LocalActionSpace<S>>(&self, space: &Sp) -> usize {
        match self.kind {
            DecoderKind::Mc => space.state_dim(),
            DecoderKind::Be | DecoderKind::B8 => space.candidate_dim(),
        }
    }

    /// An empty dataset of the right shape.
    pub fn dataset<S, Sp: LocalActionSpace<S>>(&self, space: &Sp) -> Dataset {
        Dataset::new(self.dim(space), self.n_classes(space))
    }

    /// Add the samples of state `s` where the expert chose `expert`:
    /// MC its class; BE and B8 the chosen candidate as positive and the other
    /// local candidates as negatives (BE adds sampled global negatives).
    /// Returns how many samples were added.
    pub fn samples<S, Sp: LocalActionSpace<S>>(
        &self,
        space: &Sp,
        s: &S,
        expert: Sp::Action,
        rng: &mut StdRng,
        data: &mut Dataset,
    ) -> usize {
        let before = data.len();
        match self.kind {
            DecoderKind::Mc => {
                if let Some(k) = space.action_class(s, expert) {
                    let mut f = Vec::with_capacity(space.state_dim());
                    space.state_features(s, &mut f);
                    data.push(&f, k);
                }
            }
            DecoderKind::Be | DecoderKind::B8 => {
                let d = space.candidate_dim();
                let (mut acts, mut feats) = (Vec::new(), Vec::new());
                space.candidates(s, Scope::Local, &mut acts, &mut feats);
                for (i, &a) in acts.iter().enumerate() {
                    data.push(&feats[i * d..(i + 1) * d], usize::from(a == expert));
                }
                if self.kind == DecoderKind::Be && self.extra_negatives > 0 {
                    let local = acts.clone();
                    space.candidates(s, Scope::Global, &mut acts, &mut feats);
                    let pool: Vec<usize> =
                        (0..acts.len()).filter(|&i| acts[i] != expert && !local.contains(&acts[i])).collect();
                    let k = self.extra_negatives.min(pool.len());
                    for j in sample(rng, pool.len(), k).into_vec() {
                        let i = pool[j];
                        data.push(&feats[i * d..(i + 1) * d], 0);
                    }
                }
            }
        }
        data.len() - before
    }

    /// BE and B8 with [`Decoder::graded`] = `Some(slack)`: the candidates
    /// the decoder acts on (BE every candidate, B8 the local ones), each a
    /// positive when the expert priced it within `slack` of its cheapest
    /// action's gain and a negative otherwise. A gain is a negative cost
    /// (`costs` are the expert's, lower is better; a cost below zero is
    /// progress). So slack 0 keeps only the best, and slack 1 every action
    /// that makes progress. Where no action makes progress, the cheapest
    /// (the first of equals) is the one positive, as if the expert had
    /// chosen it. `None` when the decoder does not grade.
    pub fn graded_samples<S, Sp: LocalActionSpace<S>>(
        &self,
        space: &Sp,
        s: &S,
        costs: &[(Sp::Action, f64)],
        data: &mut Dataset,
    ) -> Option<usize> {
        let slack = self.graded.filter(|_| self.kind != DecoderKind::Mc)?;
        let best = costs.iter().map(|c| c.1).filter(|q| q.is_finite()).fold(f64::INFINITY, f64::min);
        let positive = |a: Sp::Action| {
            let q = costs.iter().find(|c| c.0 == a).map_or(f64::NAN, |c| c.1);
            if best < 0.0 {
                q < 0.0 && q <= best * (1.0 - slack)
            } else {
                costs.iter().find(|c| c.1 == best).is_some_and(|c| c.0 == a)
            }
        };
        let d = space.candidate_dim();
        let (mut acts, mut feats) = (Vec::new(), Vec::new());
        // Each decoder labels the candidates it acts on.
        let scope = if self.kind == DecoderKind::Be { Scope::Global } else { Scope::Local };
        space.candidates(s, scope, &mut acts, &mut feats);
        for (i, &a) in acts.iter().enumerate() {
            data.push(&feats[i * d..(i + 1) * d], usize::from(positive(a)));
        }
        Some(acts.len())
    }

    /// MC only: the state's features with the cost of every class (the
    /// expert's price of its action, `NaN` for a class the expert did not
    /// price or that is no action here); `None` for BE and B8, whose samples
    /// are candidates rather than states. Returns how many samples were added.
    pub fn cost_samples<S, Sp: LocalActionSpace<S>>(
        &self,
        space: &Sp,
        s: &S,
        costs: &[(Sp::Action, f64)],
        data: &mut Dataset,
    ) -> Option<usize> {
        if self.kind != DecoderKind::Mc {
            return None;
        }
        let mut c = vec![f64::NAN; space.n_classes()];
        for &(a, q) in costs {
            if let Some(k) = space.action_class(s, a) {
                c[k] = q;
            }
        }
        if c.iter().all(|q| !q.is_finite()) {
            return Some(0);
        }
        let mut f = Vec::with_capacity(space.state_dim());
        space.state_features(s, &mut f);
        data.push_costs(&f, &c);
        Some(1)
    }

    /// The decoder's action in `s` under `model`.
    pub fn decide<S, Sp: LocalActionSpace<S>>(
        &self,
        space: &Sp,
        model: &dyn Model,
        s: &S,
    ) -> Decision<Sp::Action> {
        self.decide_with_margin(space, model, s).0
    }

    /// The decoder's action in `s` and its margin: the best score among
    /// the legal actions minus the second best (MC: one-vs-all class
    /// scores; BE, B8: the binary score of each candidate), `+inf` with
    /// fewer than two candidates. A small margin is an unsure choice (the
    /// gated DAgger loop asks the expert there).
    pub fn decide_with_margin<S, Sp: LocalActionSpace<S>>(
        &self,
        space: &Sp,
        model: &dyn Model,
        s: &S,
    ) -> (Decision<Sp::Action>, f64) {
        let gap = |best: f64, second: f64| if second.is_finite() { best - second } else { f64::INFINITY };
        match self.kind {
            DecoderKind::Mc => {
                let mut f = Vec::with_capacity(space.state_dim());
                space.state_features(s, &mut f);
                let mut scores = vec![0.0; model.n_classes()];
                model.scores(&f, &mut scores);
                for (k, v) in scores.iter_mut().enumerate() {
                    if space.class_action(s, k).is_none() {
                        *v = f64::NEG_INFINITY;
                    }
                }
                let k = argmax(&scores);
                let second = (0..scores.len())
                    .filter(|&j| j != k)
                    .map(|j| scores[j])
                    .fold(f64::NEG_INFINITY, f64::max);
                match space.class_action(s, k) {
                    Some(a) => (Decision::Act(a), gap(scores[k], second)),
                    None => (Decision::NoAction, 0.0),
                }
            }
            DecoderKind::Be | DecoderKind::B8 => {
                let (mut acts, mut feats) = (Vec::new(), Vec::new());
                space.candidates(s, self.kind.scope(), &mut acts, &mut feats);
                let mut best: Option<(f64, Sp::Action)> = None;
                let (mut top, mut second) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
                let mut sc = vec![0.0; 2 * acts.len()];
                model.scores_batch(&feats, acts.len(), &mut sc);
                for (i, &a) in acts.iter().enumerate() {
                    let margin = sc[2 * i + 1];
                    if margin > top {
                        second = top;
                        top = margin;
                    } else if margin > second {
                        second = margin;
                    }
                    if self.kind == DecoderKind::B8 && self.declines && margin <= 0.0 {
                        continue;
                    }
                    if best.is_none_or(|(m, _)| margin > m) {
                        best = Some((margin, a));
                    }
                }
                match best {
                    Some((_, a)) => (Decision::Act(a), gap(top, second)),
                    None => (Decision::NoAction, 0.0),
                }
            }
        }
    }
}

/// A decoder over an action space: what the DAgger loop needs to turn
/// expert labels into samples and a model into actions.
pub struct Decoding<Sp> {
    pub space: Sp,
    pub decoder: Decoder,
}

impl<S, Sp: LocalActionSpace<S>> Decode<S, Sp::Action> for Decoding<Sp> {
    fn empty_dataset(&self) -> Dataset {
        self.decoder.dataset(&self.space)
    }
    fn add_samples(&self, s: &S, expert: Sp::Action, rng: &mut StdRng, data: &mut Dataset) -> usize {
        self.decoder.samples(&self.space, s, expert, rng, data)
    }
    fn add_cost_samples(&self, s: &S, costs: &[(Sp::Action, f64)], data: &mut Dataset) -> Option<usize> {
        if self.decoder.graded.is_some() {
            return self.decoder.graded_samples(&self.space, s, costs, data);
        }
        self.decoder.cost_samples(&self.space, s, costs, data)
    }
    fn grades(&self) -> bool {
        self.decoder.graded.is_some() && self.decoder.kind != DecoderKind::Mc
    }
    fn decide(&self, model: &dyn Model, s: &S) -> Decision<Sp::Action> {
        self.decoder.decide(&self.space, model, s)
    }
    fn decide_with_margin(&self, model: &dyn Model, s: &S) -> (Decision<Sp::Action>, Option<f64>) {
        let (d, m) = self.decoder.decide_with_margin(&self.space, model, s);
        (d, Some(m))
    }
}

/// A learned policy: a decoder over an action space, and a model.
pub struct LearnedPolicy<Sp> {
    pub name: String,
    pub decoding: Decoding<Sp>,
    pub model: Box<dyn Model>,
}

impl<E, Sp> Policy<E> for LearnedPolicy<Sp>
where
    E: Env,
    Sp: LocalActionSpace<E::State, Action = E::Action>,
{
    fn name(&self) -> String {
        self.name.clone()
    }
    fn decide(&mut self, state: &E::State) -> Decision<E::Action> {
        self.decoding.decoder.decide(&self.decoding.space, self.model.as_ref(), state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hypodagger::learn::LearnError;

    /// Three candidates whose one feature is their score; the first
    /// `.1` of them are local.
    struct Line([f64; 3], usize);
    impl LocalActionSpace<()> for Line {
        type Action = usize;
        fn n_classes(&self) -> usize {
            3
        }
        fn state_dim(&self) -> usize {
            1
        }
        fn candidate_dim(&self) -> usize {
            1
        }
        fn class_action(&self, _: &(), k: usize) -> Option<usize> {
            Some(k)
        }
        fn action_class(&self, _: &(), a: usize) -> Option<usize> {
            Some(a)
        }
        fn state_features(&self, _: &(), out: &mut Vec<f64>) {
            out.push(0.0);
        }
        fn candidates(&self, _: &(), scope: Scope, actions: &mut Vec<usize>, feats: &mut Vec<f64>) {
            let n = if scope == Scope::Local { self.1 } else { 3 };
            actions.extend(0..n);
            feats.extend(&self.0[..n]);
        }
    }

    /// A binary model whose score is the feature itself.
    #[derive(Clone)]
    struct Identity;
    impl Model for Identity {
        fn describe(&self) -> String {
            "identity".into()
        }
        fn n_classes(&self) -> usize {
            2
        }
        fn dim(&self) -> usize {
            1
        }
        fn scores(&self, x: &[f64], out: &mut [f64]) {
            out.copy_from_slice(&[-x[0], x[0]]);
        }
        fn probabilities(&self, _: &[f64], out: &mut [f64]) {
            out.fill(0.5);
        }
        fn to_bytes(&self) -> Result<Vec<u8>, LearnError> {
            Ok(Vec::new())
        }
        fn clone_box(&self) -> Box<dyn Model> {
            Box::new(self.clone())
        }
        fn as_any(&self) -> &dyn std::any::Any {
            self
        }
    }

    #[test]
    fn b8_declines_only_when_told_to_and_otherwise_takes_its_best_candidate() {
        let none_positive = Line([-0.5, -0.2, -0.9], 3);
        let paper = Decoder::new(DecoderKind::B8);
        assert_eq!(paper.decide(&none_positive, &Identity, &()), Decision::NoAction);
        let always = Decoder { declines: false, ..paper };
        assert_eq!(always.decide(&none_positive, &Identity, &()), Decision::Act(1));
        // With a positive candidate both take the best one; BE never declines.
        let one_positive = Line([-0.5, 0.3, 0.1], 3);
        assert_eq!(paper.decide(&one_positive, &Identity, &()), Decision::Act(1));
        assert_eq!(always.decide(&one_positive, &Identity, &()), Decision::Act(1));
        assert_eq!(Decoder::new(DecoderKind::Be).decide(&none_positive, &Identity, &()), Decision::Act(1));
    }

    /// The labels graded samples give the three candidates under `costs`.
    fn graded_labels(slack: f64, costs: &[(usize, f64)]) -> Vec<usize> {
        let d = Decoder { graded: Some(slack), ..Decoder::new(DecoderKind::Be) };
        let mut data = Dataset::new(1, 2);
        assert_eq!(d.graded_samples(&Line([0.0, 1.0, 2.0], 3), &(), costs, &mut data), Some(3));
        (0..data.len()).map(|i| data.label(i)).collect()
    }

    #[test]
    fn graded_samples_call_positive_what_the_expert_prices_within_the_slack_of_its_best() {
        // Gains 10, 6 and 0 (candidate 2 makes no progress).
        let costs = [(0, -10.0), (1, -6.0), (2, 0.0)];
        assert_eq!(graded_labels(0.0, &costs), [1, 0, 0], "slack 0: the best alone");
        assert_eq!(graded_labels(0.5, &costs), [1, 1, 0], "6 is within half of 10");
        assert_eq!(graded_labels(0.3, &costs), [1, 0, 0], "6 is not within 30% of 10");
        assert_eq!(graded_labels(1.0, &costs), [1, 1, 0], "slack 1: any progress, never none");
        // An unpriced candidate is a negative.
        assert_eq!(graded_labels(1.0, &[(1, -3.0)]), [0, 1, 0]);
        // No progress anywhere: the cheapest (first of equals) alone, as a choice would be.
        assert_eq!(graded_labels(1.0, &[(0, 0.2), (1, 0.1), (2, 0.1)]), [0, 1, 0]);
        // B8 labels only the local candidates (here the first two), BE all three.
        let near = Line([0.0, 1.0, 2.0], 2);
        for (kind, n) in [(DecoderKind::Be, 3), (DecoderKind::B8, 2)] {
            let d = Decoder { graded: Some(1.0), ..Decoder::new(kind) };
            let mut data = Dataset::new(1, 2);
            assert_eq!(d.graded_samples(&near, &(), &costs, &mut data), Some(n), "{kind:?}");
        }
        // MC and ungraded decoders do not grade.
        let mut data = Dataset::new(1, 2);
        assert_eq!(
            Decoder::new(DecoderKind::Be).graded_samples(&Line([0.0; 3], 3), &(), &costs, &mut data),
            None
        );
        let mc = Decoder { graded: Some(0.5), ..Decoder::new(DecoderKind::Mc) };
        assert_eq!(mc.graded_samples(&Line([0.0; 3], 3), &(), &costs, &mut data), None);
        assert_eq!(data.len(), 0);
    }
}
