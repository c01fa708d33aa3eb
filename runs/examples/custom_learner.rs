//! A learner written outside the crates — k-nearest neighbours — plugged into
//! the DAgger loop. `cargo run --release --example custom_learner`
use hypodagger::{Dataset, LearnError, Learner, Model};
use hypodagger_envs::minesweeper::MineActions;
use hypodagger_policies::DecoderKind;
use hypodagger_runs::engine::dagger::{Plugged, RunResult};
use hypodagger_runs::envs::minesweeper::task::run_plugged;

/// Scores each class by its share of the k nearest training samples.
#[derive(Clone)]
#[rustfmt::skip]
struct Knn { k: usize, data: Dataset }

#[rustfmt::skip]
impl Model for Knn {
    fn describe(&self) -> String { format!("knn(k={})", self.k) }
    fn n_classes(&self) -> usize { self.data.n_classes() }
    fn dim(&self) -> usize { self.data.dim() }
    fn scores(&self, x: &[f64], out: &mut [f64]) {
        let d2 = |i: usize| self.data.row(i).iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum::<f64>();
        let mut idx: Vec<(f64, usize)> = (0..self.data.len()).map(|i| (d2(i), i)).collect();
        idx.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        out.iter_mut().for_each(|o| *o = 0.0);
        for &(_, i) in idx.iter().take(self.k) { out[self.data.label(i)] += 1.0 / self.k as f64; }
    }
    fn probabilities(&self, x: &[f64], out: &mut [f64]) { self.scores(x, out) }
    fn to_bytes(&self) -> Result<Vec<u8>, LearnError> { Ok(self.data.to_bytes()) }
    fn clone_box(&self) -> Box<dyn Model> { Box::new(self.clone()) }
    fn as_any(&self) -> &dyn std::any::Any { self }
}

struct KnnLearner {
    k: usize,
}

#[rustfmt::skip]
impl Learner for KnnLearner {
    fn describe(&self) -> String { format!("knn(k={})", self.k) }
    /// Called by the loop before round 0: a bad k fails before any roll-in.
    fn validate(&self) -> Result<(), LearnError> {
        Ok(hypodagger::check::count("knn.k", self.k, 1, 1000)?)
    }
    fn fit(&self, data: &Dataset, _seed: u64) -> Result<Box<dyn Model>, LearnError> {
        if data.is_empty() { return Err(LearnError::Empty); }
        Ok(Box::new(Knn { k: self.k, data: data.clone() }))
    }
}

/// DAgger with the kNN learner on the MC decoder, for `seeds` seeds and `rounds` rounds.
fn knn_curves(seeds: usize, rounds: usize, k: usize) -> anyhow::Result<Vec<RunResult>> {
    let mut cfg = hypodagger_runs::envs::default_dagger();
    cfg.seeds.truncate(seeds);
    cfg.dagger.rounds = rounds;
    let learner = Box::new(KnnLearner { k });
    let space = MineActions::new(hypodagger_runs::envs::minesweeper::dagger::MineSection::of(&cfg).features);
    let knn = Plugged {
        name: "MC-kNN".into(),
        decoder: DecoderKind::Mc,
        model_type: "knn".into(),
        space,
        learner,
        query: None,
    };
    run_plugged(&cfg, &[knn], 2)
}

fn main() -> anyhow::Result<()> {
    for r in knn_curves(2, 4, 5)? {
        let c: Vec<String> = r.curve.iter().map(|m| format!("{:.2}", m.eval.success_rate)).collect();
        println!("{} seed {} {}: success by round {}", r.learner, r.seed, r.method.as_str(), c.join(" "));
    }
    Ok(())
}

#[test]
fn knn_runs_through_the_loop() {
    let runs = knn_curves(1, 2, 5).unwrap();
    assert_eq!(runs.len(), 2, "DAgger and its BC baseline");
    assert!(runs.iter().all(|r| r.curve.len() == 2 && r.curve[1].labels_total > r.curve[0].labels_total));
}

#[test]
fn a_plugged_learner_is_validated_before_round_0() {
    let e = knn_curves(1, 2, 0).err().expect("k = 0 is refused").to_string();
    assert!(e.contains("learner MC-kNN") && e.contains("knn.k = 0: must be at least 1"), "{e}");
}
