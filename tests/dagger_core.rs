//! The core DAgger loop checks the learner before round 0: a learner whose
//! `validate` fails costs no roll-in, no label and no fit.

use hypodagger::dagger::{
    Dagger, DaggerError, DaggerSettings, DaggerState, Decode, Schedule, SeedProtocol, Selection,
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

#[test]
fn an_invalid_learner_fails_before_round_0_does_anything() {
    let mut env = Minesweeper::new(MinesweeperConfig::default()).unwrap();
    let mut expert = hypodagger_experts::minesweeper::by_name("info-gain", 1).unwrap();
    let decode = Decoding {
        space: MineActions::new(Default::default()),
        decoder: Decoder { kind: DecoderKind::Mc, extra_negatives: 0 },
    };
    let learner = Bad { fits: AtomicUsize::new(0) };
    let settings = DaggerSettings {
        rounds: 3,
        episodes_per_round: 2,
        label_budget: None,
        warm_start: false,
        selection: Selection::Last,
        seed: 1,
    };
    let protocol = SeedProtocol(vec![1, 2]);
    let mut dagger = Dagger {
        env: &mut env,
        expert: expert.as_mut(),
        decode: &decode,
        learner: &learner,
        schedule: &Schedule::Indicator,
        settings: &settings,
        eval: &protocol,
        eval_env: None,
        validation: &protocol,
        heldout: &[],
        label_targets: None,
        stream: "dagger",
    };
    let mut state = DaggerState::new(decode.empty_dataset());
    let e = dagger.round(&mut state).expect_err("refused");
    assert!(matches!(e, DaggerError::Learner(_)), "{e}");
    assert!(e.to_string().contains("bad.k = 0"), "{e}");
    assert_eq!((state.next_round, state.labels_total, state.data.len()), (0, 0, 0), "no roll-in");
    assert_eq!(learner.fits.load(Ordering::SeqCst), 0, "no fit");
}
