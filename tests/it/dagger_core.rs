//! The core DAgger loop checks the learner before round 0 (a learner whose
//! `validate` fails costs no roll-in, no label and no fit), and labels the
//! states its `Query` says: all of them, the gated ones, or the takeovers.

use hypodagger::dagger::{
    BetaSchedule, Dagger, DaggerError, DaggerSettings, DaggerState, Decode, Query, RoundMetrics, Schedule,
    SeedProtocol, Selection,
};
use hypodagger::{Dataset, LearnError, Learner, Model};
use hypodagger_envs::minesweeper::{MineActions, Minesweeper, MinesweeperConfig};
use hypodagger_policies::{Decoder, DecoderKind, Decoding};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A learner with a bad hyper-parameter that counts its fits.
struct Bad {
    fits: AtomicUsize,
}

impl Learner for Bad {
    fn describe(&self) -> String {
        "bad".into()
    }
    fn validate(&self) -> Result<(), LearnError> {
        Err(LearnError::HyperParameter("bad.k = 0: must be at least 1".into()))
    }
    fn fit(&self, _: &Dataset, _: u64) -> Result<Box<dyn Model>, LearnError> {
        self.fits.fetch_add(1, Ordering::SeqCst);
        Err(LearnError::Empty)
    }
}

/// Three rounds of `episodes` roll-ins each on the default board (MC
/// decoder; seeds 1 and 2 as both protocols), stopping at the first error.
fn drive(
    expert: &mut dyn Expert<Minesweeper>,
    learner: &dyn Learner,
    schedule: &dyn BetaSchedule,
    episodes: usize,
    seed: u64,
    query: Query,
) -> (DaggerState, Result<(), DaggerError>) {
    let mut env = Minesweeper::new(MinesweeperConfig::default()).unwrap();
    let decode =
        Decoding { space: MineActions::new(Default::default()), decoder: Decoder::new(DecoderKind::Mc) };
    let settings = DaggerSettings {
        rounds: 3,
        episodes_per_round: episodes,
        label_budget: None,
        warm_start: false,
        selection: Selection::Last,
        seed,
        query,
    };
    let protocol = SeedProtocol(vec![1, 2]);
    let mut dagger = Dagger {
        env: &mut env,
        expert,
        decode: &decode,
        learner,
        schedule,
        settings: &settings,
        eval: &protocol,
        eval_env: None,
        validation: &protocol,
        heldout: &[],
        label_targets: None,
        stream: "dagger",
    };
    let mut state = DaggerState::new(decode.empty_dataset());
    while !dagger.done(&state) {
        if let Err(e) = dagger.round(&mut state) {
            return (state, Err(e));
        }
    }
    (state, Ok(()))
}

#[test]
fn an_invalid_learner_fails_before_round_0_does_anything() {
    let mut expert = hypodagger_experts::minesweeper::by_name("info-gain", 1).unwrap();
    let learner = Bad { fits: AtomicUsize::new(0) };
    let (state, r) = drive(expert.as_mut(), &learner, &Schedule::Indicator, 2, 1, Query::All);
    let e = r.expect_err("refused");
    assert!(matches!(e, DaggerError::Learner(_)), "{e}");
    assert!(e.to_string().contains("bad.k = 0"), "{e}");
    assert_eq!((state.next_round, state.labels_total, state.data.len()), (0, 0, 0), "no roll-in");
    assert_eq!(learner.fits.load(Ordering::SeqCst), 0, "no fit");
}

// ---- which states are labelled (Query) ------------------------------------------

use hypodagger::{Decision, Expert};
use hypodagger_envs::minesweeper::{MineState, MineTruth};
use hypodagger_policies::{svm::ClassWeight, SvmConfig, SvmLearner};

/// info-gain, counting how often a learner's proposal differed from its own move.
struct Watching {
    inner: Box<dyn Expert<Minesweeper> + Send>,
    disagreed: usize,
}

impl Expert<Minesweeper> for Watching {
    fn name(&self) -> String {
        "watching info-gain".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    fn reset(&mut self, seed: u64) {
        self.inner.reset(seed);
    }
    fn label(&mut self, s: &MineState, t: Option<&MineTruth>) -> Decision<hypodagger::grid::Cell> {
        self.inner.label(s, t)
    }
    fn intervene(
        &mut self,
        s: &MineState,
        t: Option<&MineTruth>,
        proposed: &Decision<hypodagger::grid::Cell>,
    ) -> Option<Decision<hypodagger::grid::Cell>> {
        let own = self.inner.label(s, t);
        self.disagreed += usize::from(own != *proposed);
        (own != *proposed).then_some(own)
    }
}

/// Three rounds of `query` with `schedule`: the curve, the final data, and
/// how often the (watching) expert disagreed with a proposal.
fn run(query: Query, schedule: Schedule) -> (Vec<RoundMetrics>, Dataset, usize) {
    let mut expert =
        Watching { inner: hypodagger_experts::minesweeper::by_name("info-gain", 1).unwrap(), disagreed: 0 };
    let learner = SvmLearner::new(SvmConfig {
        c: 1.0,
        gamma: 2.0,
        class_weight: ClassWeight::Balanced,
        ..Default::default()
    });
    let (state, r) = drive(&mut expert, &learner, &schedule, 4, 7, query);
    r.unwrap();
    (state.curve, state.data, expert.disagreed)
}

#[test]
fn plain_dagger_labels_every_visited_state() {
    let (curve, _, _) = run(Query::All, Schedule::Exponential { p: 0.5 });
    for m in &curve {
        assert_eq!(m.labels, m.steps, "round {}", m.round);
        assert!(m.steps > 0);
    }
}

#[test]
fn a_gate_that_always_asks_is_behaviour_cloning_and_one_that_never_asks_labels_round_0_only() {
    // Margins are finite and >= 0, so a huge threshold asks everywhere and the
    // expert acts everywhere: the same roll-ins and data as beta = 1.
    let (always, data_always, _) = run(Query::Margin { threshold: 1e300 }, Schedule::Indicator);
    let (bc, data_bc, _) = run(Query::All, Schedule::Constant { beta: 1.0 });
    assert_eq!(data_always, data_bc);
    assert_eq!(
        always.iter().map(|m| (m.labels, m.steps)).collect::<Vec<_>>(),
        bc.iter().map(|m| (m.labels, m.steps)).collect::<Vec<_>>()
    );
    // Threshold 0: an MC learner always has an action with a margin >= 0, so it never asks.
    let (never, _, _) = run(Query::Margin { threshold: 0.0 }, Schedule::Indicator);
    assert_eq!(never[0].labels, never[0].steps, "round 0 is behaviour cloning");
    for m in &never[1..] {
        assert_eq!(m.labels, 0, "round {}", m.round);
        assert!(m.steps > 0);
        assert_eq!(m.beta, 0.0);
    }
}

#[test]
fn the_ensemble_gate_asks_for_a_part_of_the_states_and_replays_exactly() {
    let q = Query::Ensemble { members: 3, threshold: 0.0 };
    let (a, da, _) = run(q.clone(), Schedule::Indicator);
    let (b, db, _) = run(q, Schedule::Indicator);
    assert_eq!(da, db, "the same seeds give the same data");
    assert_eq!(
        a.iter().map(|m| m.labels).collect::<Vec<_>>(),
        b.iter().map(|m| m.labels).collect::<Vec<_>>()
    );
    for m in &a[1..] {
        assert!(m.labels <= m.steps, "round {}: {} labels of {} states", m.round, m.labels, m.steps);
    }
}

#[test]
fn takeover_labels_exactly_the_states_the_expert_took_over() {
    let (curve, data, disagreed) = run(Query::Takeover, Schedule::Indicator);
    let after_bc: usize = curve[1..].iter().map(|m| m.labels).sum();
    assert_eq!(after_bc, disagreed, "one label per takeover");
    assert_eq!(curve.last().unwrap().labels_total, curve[0].steps + disagreed);
    // MC: one sample per labelled state.
    assert_eq!(data.len(), curve.last().unwrap().labels_total);
}

#[test]
fn query_parameters_are_checked() {
    assert!(Query::Margin { threshold: -1.0 }.validate().unwrap_err().contains("query.threshold = -1"));
    assert!(Query::Ensemble { members: 1, threshold: 0.0 }
        .validate()
        .unwrap_err()
        .contains("query.members = 1"));
    assert!(Query::Ensemble { members: 5, threshold: 1.0 }
        .validate()
        .unwrap_err()
        .contains("query.threshold = 1"));
    assert!(Query::Takeover.validate().is_ok());
}
