//! An env written outside the crates — a corridor with one hidden target —
//! registered from outside (`hypodagger_runs::envs::register`) and run by
//! the same commands as the minesweeper and the clutter scene: `table`,
//! `dagger`, `sweep`, `report` and `episode`. It implements [`TableTask`]
//! (its demonstrator, decoder, agents and test protocol), [`Task`] (its
//! DAgger side) and a [`LocalActionSpace`], and gives an [`EnvEntry`];
//! nothing outside this file changes.
//! `cargo run --release --example custom_env` prints its table;
//! `cargo run --release --example custom_env -- table --env corridor` (or
//! any other command line) runs the commands with the corridor registered.
use hypodagger::dagger::{Decode, Protocol};
use hypodagger::seed::derive;
use hypodagger::task::{DynDecode, Player, Protocols, TableLayout, TableProtocol, TableTask, Task, TrialKey};
use hypodagger::{
    Dataset, Decision, Env, EnvError, Expert, FailureReason, LocalActionSpace, Model, Outcome, Scope, Step,
};
use hypodagger_policies::{DecoderKind, SvmConfig, SvmLearner};
use hypodagger_runs::engine::config::{from_toml, ConfigError};
use hypodagger_runs::engine::dagger::{DaggerConfig, Jobs, Plugged};
use hypodagger_runs::engine::entry::{EnvEntry, TableRun};
use hypodagger_runs::engine::progress::Progress;
use hypodagger_runs::engine::table::{self, TableResult};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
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

/// The corridor's table config (TOML): `name`, `seed`, `n` cells, `demos`
/// demonstrations.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct CorridorConfig {
    name: String,
    seed: u64,
    n: usize,
    demos: usize,
}

impl Default for CorridorConfig {
    fn default() -> Self {
        CorridorConfig { name: "corridor".into(), seed: 7, n: 30, demos: 40 }
    }
}

impl CorridorConfig {
    fn parse(text: &str, origin: &str) -> Result<CorridorConfig, ConfigError> {
        let c: CorridorConfig = from_toml(text, origin)?;
        check_n(c.n).map_err(|m| ConfigError(format!("{origin}: {m}")))?;
        if c.demos == 0 {
            return Err(ConfigError(format!("{origin}: demos = 0: give at least one demonstration")));
        }
        Ok(c)
    }
    fn table(&self) -> CorridorTable {
        CorridorTable { n: self.n, seed: self.seed, demos: self.demos }
    }
}

fn check_n(n: usize) -> Result<(), String> {
    if (8..=10_000).contains(&n) {
        Ok(())
    } else {
        Err(format!("n = {n}: a corridor has 8 to 10000 cells"))
    }
}

impl TableRun for CorridorConfig {
    fn name(&self) -> &str {
        &self.name
    }
    fn size(&self) -> (usize, usize) {
        (3, 12)
    }
    fn to_toml(&self) -> String {
        toml::to_string(self).expect("configs serialise")
    }
    fn run(&self, progress: &Progress) -> anyhow::Result<TableResult> {
        table::run(&self.table(), &self.name, progress)
    }
}

/// MC over the corridor: the two moves are the classes, the features those
/// of [`TwoWay`]; the binary decoders see each legal move with them.
#[derive(Clone)]
struct CorridorActions;
impl LocalActionSpace<Seen> for CorridorActions {
    type Action = Dir;
    fn n_classes(&self) -> usize {
        2
    }
    fn state_dim(&self) -> usize {
        4
    }
    fn candidate_dim(&self) -> usize {
        5
    }
    fn class_action(&self, s: &Seen, k: usize) -> Option<Dir> {
        step_to(s, k).map(|_| k)
    }
    fn action_class(&self, _: &Seen, a: Dir) -> Option<usize> {
        Some(a)
    }
    fn state_features(&self, s: &Seen, out: &mut Vec<f64>) {
        out.extend(features(s));
    }
    fn candidates(&self, s: &Seen, _: Scope, actions: &mut Vec<Dir>, feats: &mut Vec<f64>) {
        for d in [0, 1].into_iter().filter(|&d| step_to(s, d).is_some()) {
            actions.push(d);
            feats.extend(features(s));
            feats.push(d as f64);
        }
    }
}

/// The `[corridor]` table of a DAgger config.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct CorridorSection {
    n: usize,
}

impl Default for CorridorSection {
    fn default() -> Self {
        CorridorSection { n: 30 }
    }
}

#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(default)]
struct Tables {
    corridor: CorridorSection,
}

/// A (target, start) pair.
type Pair = (usize, usize);

/// The corridor's DAgger side: the env with both protocols reserved, its
/// expert, and disjoint test and validation trials.
struct CorridorTask {
    cfg: DaggerConfig,
    n: usize,
}

impl CorridorTask {
    fn new(cfg: &DaggerConfig) -> CorridorTask {
        let t: Tables = cfg.section.clone().try_into().expect("checked when the config loaded");
        CorridorTask { cfg: cfg.clone(), n: t.corridor.n }
    }
    /// The test and the validation (target, start) pairs, disjoint.
    fn trials(&self) -> (Vec<Pair>, Vec<Pair>) {
        let table = CorridorTable { n: self.n, seed: self.cfg.seed, demos: 1 };
        let test = table.trials();
        let mut rng = StdRng::seed_from_u64(derive(self.cfg.seed, "validation", 0));
        let env = Corridor::new(self.n);
        let mut validation: Vec<Pair> = Vec::new();
        while validation.len() < 12 {
            let p = env.draw(&mut rng);
            if !test.contains(&p) && !validation.contains(&p) {
                validation.push(p);
            }
        }
        (test, validation)
    }
}

impl Task for CorridorTask {
    type E = Corridor;
    type Space = CorridorActions;
    fn make_env(&self) -> Result<Corridor, EnvError> {
        let (test, validation) = self.trials();
        let mut env = Corridor::new(self.n);
        env.reserved = test.into_iter().chain(validation).collect();
        Ok(env)
    }
    fn make_expert(&self, _: &Corridor, _: u64) -> Box<dyn Expert<Corridor> + Send> {
        match self.cfg.expert.as_str() {
            "oracle" => Box::new(Oracle),
            _ => Box::new(Sweep),
        }
    }
    fn protocols(&self, _: &mut Corridor) -> Result<Protocols<Corridor>, EnvError> {
        let (test, validation) = self.trials();
        Ok((Box::new(Trials(test)), Box::new(Trials(validation))))
    }
}

/// The corridor's embedded DAgger config.
const DAGGER_TOML: &str = r#"
name = "corridor-dagger"
env = "corridor"
expert = "sweep"
seeds = [1, 2]
heldout_episodes = 5
[corridor]
n = 30
[dagger]
rounds = 3
episodes_per_round = 4
[protocol]
poses = 3
starts = 4
[validation]
poses = 3
starts = 4
[[learners]]
name = "MC-SVM"
decoder = "MC"
model = { type = "svm", class_weight = "balanced" }
"#;

/// The corridor's entry: all the commands need to know of it.
static CORRIDOR: EnvEntry = EnvEntry {
    name: "corridor",
    table_toml: "name = \"corridor\"\n",
    parse_table: |text, origin, _| Ok(Box::new(CorridorConfig::parse(text, origin)?)),
    dagger_toml: DAGGER_TOML,
    dagger_keys: &["corridor"],
    dagger_section: |text, origin, cfg| {
        let t: Tables = from_toml(text, origin)?;
        let bad = |m: String| ConfigError(format!("{origin}: {m}"));
        check_n(t.corridor.n).map_err(|m| bad(format!("corridor.{m}")))?;
        if !["sweep", "oracle"].contains(&cfg.expert.as_str()) {
            return Err(bad(format!(
                "expert = {:?}: the corridor's experts are sweep and oracle",
                cfg.expert
            )));
        }
        if let Some(i) = cfg.learners.iter().position(|l| l.decoder != "MC") {
            return Err(bad(format!("learners[{i}].decoder: the corridor has MC only")));
        }
        Ok(toml::Table::try_from(&t).expect("sections serialise"))
    },
    dagger: |cfg, engine| {
        let plugged = cfg
            .learners
            .iter()
            .map(|l| {
                Ok(Plugged {
                    name: l.name.clone(),
                    decoder: DecoderKind::Mc,
                    model_type: l.model.type_name().into(),
                    space: CorridorActions,
                    learner: l.model.build(&Default::default())?,
                    query: l.query.clone(),
                })
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let (runs, stopped) = engine.run(&CorridorTask::new(cfg), cfg, &plugged)?;
        Ok(Jobs { runs, stopped, test_board: None })
    },
    person: None,
    episode: |config, agent, seed| {
        let cfg = match config {
            None => CorridorConfig::default(),
            Some(p) => CorridorConfig::parse(&std::fs::read_to_string(p)?, &p.display().to_string())?,
        };
        let table = cfg.table();
        let mut a = hypodagger_runs::engine::agents::by_name(&table, agent)?;
        let mut env = table.make_env()?;
        env.reset(seed);
        let mut out = serde_json::json!({ "type": "header", "env": "corridor", "agent": agent, "seed": seed,
            "n": cfg.n, "target": env.target, "start": env.seen.pos })
        .to_string();
        out.push('\n');
        let r = a.play(&mut env, seed, |e, d, _| {
            out.push_str(&serde_json::json!({ "type": "action", "move": d, "at": e.seen.pos }).to_string());
            out.push('\n');
        })?;
        let result = if r.outcome == Outcome::Success { "success" } else { "failure" };
        out.push_str(
            &serde_json::json!({ "type": "outcome", "result": result, "actions": r.actions }).to_string(),
        );
        out.push('\n');
        Ok(out)
    },
    render: None,
};

fn corridor_table(n: usize, demos: usize) -> anyhow::Result<TableResult> {
    table::run(&CorridorTable { n, seed: 7, demos }, "corridor", &Progress::new(true))
}

/// Any `hypodagger` command line with the corridor registered, e.g.
/// `cargo run --release --example custom_env -- table --env corridor`;
/// with no arguments, the corridor's table as markdown.
fn main() -> anyhow::Result<()> {
    hypodagger_runs::envs::register(&CORRIDOR)?;
    if std::env::args().len() > 1 {
        std::process::exit(hypodagger_runs::run(std::env::args()));
    }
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

/// The registered corridor through the command line, as a user runs it:
/// `table`, `dagger`, `sweep` + `report` and `episode`, each from its own
/// config, into a fresh folder.
#[test]
fn the_registered_corridor_runs_through_every_command() {
    hypodagger_runs::envs::register(&CORRIDOR).unwrap();
    assert!(hypodagger_runs::envs::register(&CORRIDOR).is_err(), "a name is registered once");
    let d = std::env::temp_dir().join(format!("hd-corridor-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let run = |args: &[&str]| hypodagger_runs::run(std::iter::once("hypodagger").chain(args.iter().copied()));
    let path = |f: &str| d.join(f).to_str().unwrap().to_string();

    // table
    assert_eq!(run(&["table", "--env", "corridor", "--quiet", "--out", &path("table")]), 0);
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("table/table.json")).unwrap()).unwrap();
    assert_eq!(t["trials"].as_array().unwrap().len(), 3 * 12);

    // dagger: DAgger and BC for one learner on two seeds, three rounds each
    std::fs::write(d.join("dagger.toml"), DAGGER_TOML).unwrap();
    assert_eq!(run(&["dagger", "--quiet", "--config", &path("dagger.toml"), "--out", &path("dagger")]), 0);
    let csv = std::fs::read_to_string(d.join("dagger/curve.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 2 * 3, "{csv}");
    assert!(csv.lines().skip(1).all(|l| l.starts_with("MC-SVM,MC,svm,")), "{csv}");
    // A minesweeper table in a corridor config is refused, naming the env it belongs to.
    std::fs::write(d.join("bad.toml"), format!("{DAGGER_TOML}[board]\nrows = 8\n")).unwrap();
    assert_eq!(run(&["dagger", "--quiet", "--config", &path("bad.toml"), "--out", &path("never")]), 2);
    assert!(!d.join("never").exists());

    // sweep + report: the table on two seeds
    let spec = "name = \"corridor-seeds\"\ncommand = \"table\"\nenv = \"corridor\"\nseeds = [1, 2]\n[report]\nreps = 200\n";
    std::fs::write(d.join("spec.toml"), spec).unwrap();
    assert_eq!(run(&["sweep", &path("spec.toml"), "--quiet", "--workers", "2", "--out", &path("sweep")]), 0);
    assert_eq!(run(&["report", &path("sweep")]), 0);
    let report = std::fs::read_to_string(d.join("sweep/report.md")).unwrap();
    assert!(report.contains("| MC |") && report.contains("| *sweep* (expert) |"), "{report}");

    // episode: the oracle walks straight to the target
    assert_eq!(
        run(&[
            "episode",
            "--env",
            "corridor",
            "--agent",
            "oracle",
            "--seed",
            "3",
            "--trace",
            &path("t.jsonl")
        ]),
        0
    );
    let trace = std::fs::read_to_string(d.join("t.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = trace.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let (target, start) = (lines[0]["target"].as_u64().unwrap(), lines[0]["start"].as_u64().unwrap());
    assert_eq!(lines.last().unwrap()["result"], "success");
    assert_eq!(lines.len() as u64 - 2, target.abs_diff(start));
    // and render says the corridor has no pictures
    assert_eq!(run(&["render", "--env", "corridor", "--out", &path("render")]), 2);
    std::fs::remove_dir_all(&d).unwrap();
}
