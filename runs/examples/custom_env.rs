//! An env written outside the crates — a corridor with one hidden target —
//! run through the same `table` code as the minesweeper and the clutter
//! scene, by implementing [`TableTask`]: its demonstrator, its decoder, its
//! agents and its test protocol. Nothing in the commands changes.
//! `cargo run --release --example custom_env`
use hypodagger::dagger::{Decode, Protocol};
use hypodagger::seed::derive;
use hypodagger::task::{DynDecode, Player, TableLayout, TableProtocol, TableTask, TrialKey};
use hypodagger::{Dataset, Decision, Env, EnvError, Expert, FailureReason, Model, Outcome, Step};
use hypodagger_policies::{SvmConfig, SvmLearner};
use hypodagger_runs::engine::progress::Progress;
use hypodagger_runs::engine::table::{self, TableResult};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::collections::HashSet;

/// What the agent sees: where it is and the opened interval `lo..=hi` (it
/// moves one cell at a time, so what it opened is always an interval). The
/// hypotheses are the unopened cells.
#[derive(Clone, Copy, Debug)]
struct Seen {
    n: usize,
    pos: usize,
    lo: usize,
    hi: usize,
}

/// Left (0) or right (1).
type Dir = usize;

struct Corridor {
    seen: Seen,
    target: usize,
    actions: usize,
    outcome: Option<Outcome>,
    /// Test (target, start) pairs: demonstrations never start on one.
    reserved: HashSet<(usize, usize)>,
}

impl Corridor {
    fn new(n: usize) -> Corridor {
        let seen = Seen { n, pos: 0, lo: 0, hi: 0 };
        Corridor { seen, target: 1, actions: 0, outcome: None, reserved: HashSet::new() }
    }
    fn draw(&self, rng: &mut StdRng) -> (usize, usize) {
        loop {
            let (t, s) = (rng.random_range(0..self.seen.n), rng.random_range(0..self.seen.n));
            if t != s && !self.reserved.contains(&(t, s)) {
                return (t, s);
            }
        }
    }
    fn reset_to(&mut self, target: usize, start: usize) {
        self.seen = Seen { n: self.seen.n, pos: start, lo: start, hi: start };
        (self.target, self.actions, self.outcome) = (target, 0, None);
    }
}

impl Env for Corridor {
    type Action = Dir;
    type State = Seen;
    type Truth = usize;
    fn reset(&mut self, seed: u64) {
        let (t, s) = self.draw(&mut StdRng::seed_from_u64(seed));
        self.reset_to(t, s);
    }
    fn state(&self) -> &Seen {
        &self.seen
    }
    fn truth(&self) -> &usize {
        &self.target
    }
    fn legal_actions(&self, out: &mut Vec<Dir>) {
        out.clear();
        out.extend([0, 1].into_iter().filter(|&d| step_to(&self.seen, d).is_some()));
    }
    fn step(&mut self, d: Dir) -> Result<Step, EnvError> {
        if self.outcome.is_some() {
            return Err(EnvError::EpisodeOver);
        }
        let to = step_to(&self.seen, d)
            .ok_or_else(|| EnvError::IllegalAction { action: format!("{d}"), why: "a wall".into() })?;
        let s = &mut self.seen;
        (s.pos, s.lo, s.hi) = (to, s.lo.min(to), s.hi.max(to));
        self.actions += 1;
        if to == self.target {
            self.outcome = Some(Outcome::Success);
        } else if self.actions >= 3 * s.n {
            self.outcome = Some(Outcome::Failure(FailureReason::Budget));
        }
        let truncated = self.outcome == Some(Outcome::Failure(FailureReason::Budget));
        Ok(Step { terminated: self.outcome.is_some() && !truncated, truncated, outcome: self.outcome })
    }
    fn actions_taken(&self) -> usize {
        self.actions
    }
    fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }
}

fn step_to(s: &Seen, d: Dir) -> Option<usize> {
    match d {
        0 => s.pos.checked_sub(1),
        _ => (s.pos + 1 < s.n).then_some(s.pos + 1),
    }
}

/// Unopened cells on the left and on the right.
fn unopened(s: &Seen) -> (usize, usize) {
    (s.lo, s.n - 1 - s.hi)
}

/// The belief-only expert: clear the side holding fewer hypotheses first,
/// then the other (at most 1.5 n actions).
struct Sweep;
impl Expert<Corridor> for Sweep {
    fn name(&self) -> String {
        "sweep".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    fn label(&mut self, s: &Seen, _: Option<&usize>) -> Decision<Dir> {
        let (l, r) = unopened(s);
        Decision::Act(usize::from(l == 0 || (r > 0 && r < l)))
    }
}

/// The clairvoyant expert: walk straight to the target.
struct Oracle;
impl Expert<Corridor> for Oracle {
    fn name(&self) -> String {
        "oracle".into()
    }
    fn reads_truth(&self) -> bool {
        true
    }
    fn label(&mut self, s: &Seen, target: Option<&usize>) -> Decision<Dir> {
        Decision::Act(usize::from(*target.expect("declared") > s.pos))
    }
}

/// A two-class decoder: features are the shares of hypotheses on each side
/// and the distances to the opened interval's ends.
struct TwoWay;
impl Decode<Seen, Dir> for TwoWay {
    fn empty_dataset(&self) -> Dataset {
        Dataset::new(4, 2)
    }
    fn add_samples(&self, s: &Seen, d: Dir, _: &mut StdRng, data: &mut Dataset) -> usize {
        data.push(&features(s), d);
        1
    }
    fn decide(&self, model: &dyn Model, s: &Seen) -> Decision<Dir> {
        let mut p = [0.0; 2];
        model.scores(&features(s), &mut p);
        let best = usize::from(p[1] > p[0]);
        Decision::Act(if step_to(s, best).is_some() { best } else { 1 - best })
    }
}

fn features(s: &Seen) -> [f64; 4] {
    let (l, r) = unopened(s);
    let n = s.n as f64;
    [l as f64 / n, r as f64 / n, (s.pos - s.lo) as f64 / n, (s.hi - s.pos) as f64 / n]
}

/// `columns` targets x `rows` starts.
struct Trials(Vec<(usize, usize)>);
impl Protocol<Corridor> for Trials {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn start(&self, env: &mut Corridor, i: usize) {
        env.reset_to(self.0[i].0, self.0[i].1);
    }
}

/// The corridor's table: `MC` imitates `sweep`; `sweep` and `oracle` are the reference rows.
struct CorridorTable {
    n: usize,
    seed: u64,
    demos: usize,
}

impl CorridorTable {
    fn trials(&self) -> Vec<(usize, usize)> {
        let mut rng = StdRng::seed_from_u64(derive(self.seed, "eval", 0));
        let env = Corridor::new(self.n);
        let targets: Vec<usize> = (0..3).map(|_| env.draw(&mut rng).0).collect();
        let mut v = Vec::new();
        for &t in &targets {
            for k in 0..4 {
                v.push((t, (t + 1 + (k * (self.n - 1)) / 4) % self.n));
            }
        }
        v
    }
}

impl TableTask for CorridorTable {
    type E = Corridor;
    fn seed(&self) -> u64 {
        self.seed
    }
    fn make_env(&self) -> Result<Corridor, EnvError> {
        let mut env = Corridor::new(self.n);
        env.reserved = self.trials().into_iter().collect();
        Ok(env)
    }
    fn demonstrator(&self, _: &Corridor) -> (String, Box<dyn Expert<Corridor> + Send>) {
        ("sweep".into(), Box::new(Sweep))
    }
    fn demo_episodes(&self) -> usize {
        self.demos
    }
    fn start_demo(&self, env: &mut Corridor, i: usize) -> Result<u64, EnvError> {
        env.reset(derive(self.seed, "train", i as u64));
        Ok((env.target * self.n + env.seen.pos) as u64)
    }
    fn decoders(&self) -> Vec<(String, DynDecode<Corridor>)> {
        vec![("MC".into(), Box::new(TwoWay))]
    }
    fn rows(&self) -> (Vec<String>, Vec<String>) {
        (vec!["MC".into()], vec!["sweep".into(), "oracle".into()])
    }
    fn player(&self, _: &Corridor, name: &str) -> Option<Player<Corridor>> {
        match name {
            "MC" => Some(Player::Learned {
                decoder: "MC".into(),
                learner: Box::new(SvmLearner::new(SvmConfig::default())),
                fit_seed: derive(self.seed, "fit", 0),
            }),
            "sweep" => Some(Player::Expert(Box::new(Sweep))),
            "oracle" => Some(Player::Expert(Box::new(Oracle))),
            _ => None,
        }
    }
    fn agent_names(&self) -> Vec<String> {
        ["MC", "sweep", "oracle"].map(String::from).to_vec()
    }
    fn action_set(&self, _: &str) -> &'static str {
        "local"
    }
    fn test_protocol(&self, _: &mut Corridor) -> Result<TableProtocol<Corridor>, EnvError> {
        let v = self.trials();
        let trials = (0..v.len())
            .map(|i| TrialKey {
                column: i / 4,
                row: i % 4,
                detail: serde_json::json!({ "target": v[i].0, "start": v[i].1 }).as_object().unwrap().clone(),
            })
            .collect();
        let columns = (0..3).map(|c| format!("Target {}", v[c * 4].0)).collect();
        let layout = TableLayout {
            env: "corridor".into(),
            column_name: "target".into(),
            row_name: "start".into(),
            columns,
        };
        Ok(TableProtocol { protocol: Box::new(Trials(v)), trials, layout })
    }
}

fn corridor_table(n: usize, demos: usize) -> anyhow::Result<TableResult> {
    table::run(&CorridorTable { n, seed: 7, demos }, "corridor", &Progress::new(true))
}

fn main() -> anyhow::Result<()> {
    print!("{}", table::markdown(&corridor_table(30, 40)?));
    Ok(())
}

#[test]
fn a_custom_env_runs_through_the_table() {
    let n = 30;
    let t = corridor_table(n, 40).unwrap();
    assert_eq!(t.rows.iter().map(|r| r.agent.as_str()).collect::<Vec<_>>(), ["MC", "sweep", "oracle"]);
    assert!(t.rows.iter().all(|r| r.trials == 12 && r.per_pose.len() == 3));
    // Invariants of the env, read back through the table: the oracle walks
    // straight to the target; the sweep turns at most once.
    for tr in &t.trials {
        let (target, start) = (tr.detail["target"].as_u64().unwrap(), tr.detail["start"].as_u64().unwrap());
        match tr.agent.as_str() {
            "oracle" => assert!(tr.success && tr.actions as u64 == target.abs_diff(start), "{tr:?}"),
            "sweep" => assert!(tr.success && tr.actions < 2 * n, "{tr:?}"),
            _ => {}
        }
    }
    // One MC sample per demonstrated state.
    assert_eq!(t.fits.len(), 1);
    assert_eq!(t.fits[0].samples as u64, t.demonstrations["states"].as_u64().unwrap());
    assert_eq!(t.demonstrations["episodes"], 40);
}
