//! End to end: a scripted "person" plays through the session's input path,
//! the finished episodes are recorded in the trace schema, and the table's
//! agents train on the recording (`[demos] file`).

use crate::util;
use hypodagger::grid::DIRECTIONS;
use hypodagger_experts::minesweeper::InfoGain;
use hypodagger_runs::envs::minesweeper::config::RunConfig;
use hypodagger_runs::envs::minesweeper::human::{self, Input, Key};
use serde_json::Value;
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

/// Keys pushed by the test as it watches the board.
struct Watched(Rc<RefCell<VecDeque<Key>>>);

impl Input for Watched {
    fn next_key(&mut self) -> Option<Key> {
        self.0.borrow_mut().pop_front()
    }
}

const BOARD: &str = "name = \"human\"\nseed = 5\n[board]\nrows = 8\ncols = 8\nmax_actions = 64\n[protocol]\nposes = 3\nstarts = 3\n";

/// `hypodagger table --quiet --config CFG --out OUT`; its exit code.
fn table(cfg: &std::path::Path, out: &std::path::Path) -> i32 {
    let (cfg, out) = (cfg.to_str().unwrap(), out.to_str().unwrap());
    util::run(&["table", "--quiet", "--config", cfg, "--out", out])
}

#[test]
fn a_scripted_person_records_and_the_table_trains_on_it() {
    let d = util::tmp("human-record");
    let cfg = RunConfig::parse(BOARD, "test").unwrap();
    let file = d.join("me.jsonl");
    // The "person" presses the key of info-gain's move after every change,
    // and a key off the board once (ignored).
    let keys = Rc::new(RefCell::new(VecDeque::from([Key::Help])));
    let mut expert = InfoGain::default();
    let mut input = Watched(keys.clone());
    let r = human::session(&cfg, &mut input, 4, Some(&file), None, |f| {
        let env = f.env;
        if hypodagger::Env::outcome(env).is_none() {
            let s = hypodagger::Env::state(env);
            let to = expert.choose(s);
            let d = (to.row as isize - s.current().row as isize, to.col as isize - s.current().col as isize);
            keys.borrow_mut().push_back(Key::Move(DIRECTIONS.iter().position(|&x| x == d).unwrap()));
        }
        true
    })
    .unwrap();
    assert_eq!(r.finished, 4);
    let text = std::fs::read_to_string(&file).unwrap();
    let lines: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.iter().filter(|l| l["type"] == "header").count(), 4);
    assert_eq!(lines.iter().filter(|l| l["type"] == "outcome").count(), 4);
    let actions = lines.iter().filter(|l| l["type"] == "action").count();

    // The table trains on the recording: 4 episodes, one MC sample per
    // recorded action, B8's 8-neighbourhood samples (fewer at the edges).
    let cfg_path = d.join("c.toml");
    std::fs::write(&cfg_path, format!("{BOARD}[demos]\nfile = \"me.jsonl\"\n")).unwrap();
    let out = d.join("out");
    assert_eq!(table(&cfg_path, &out), 0);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let demos = &v["demonstrations"];
    assert!(demos["expert"].as_str().unwrap().starts_with("recorded (4 episodes from me.jsonl"), "{demos}");
    assert_eq!(demos["episodes"], 4);
    assert_eq!(demos["states"], actions);
    assert_eq!(demos["samples"]["MC"], actions);
    let b8 = demos["samples"]["B8"].as_u64().unwrap() as usize;
    assert!(b8 >= 3 * actions && b8 <= 8 * actions, "B8 samples {b8} for {actions} states");
    let fits: Vec<&str> =
        v["fits"].as_array().unwrap().iter().map(|f| f["agent"].as_str().unwrap()).collect();
    assert_eq!(fits, ["MC", "BE", "B8"]);
    // The table says what the agents learned from, and that it is little.
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(
        md.contains("The agents learned from recorded (4 episodes from me.jsonl: 4 distinct, 0 repeated)"),
        "{md}"
    );
    assert!(md.contains("Warning: the agents learn from only 4 recorded episodes"), "{md}");
    // The same file twice: every episode repeats a board, and the table says so.
    std::fs::write(&cfg_path, format!("{BOARD}[demos]\nfile = [\"me.jsonl\", \"me.jsonl\"]\n")).unwrap();
    let twice = d.join("twice");
    assert_eq!(table(&cfg_path, &twice), 0);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(twice.join("table.json")).unwrap()).unwrap();
    assert!(
        v["demonstrations"]["expert"]
            .as_str()
            .unwrap()
            .contains("8 episodes from me.jsonl, me.jsonl: 4 distinct, 4 repeated"),
        "{v}"
    );
    let warnings = v["demonstrations"]["warnings"].as_array().unwrap();
    assert!(
        warnings.iter().any(|w| w.as_str().unwrap().contains("4 episodes of the recording repeat")),
        "{warnings:?}"
    );

    // A recording from another board is refused, naming both boards.
    let other = format!(
        "{}[demos]\nfile = \"me.jsonl\"\n",
        BOARD.replace("rows = 8\ncols = 8", "rows = 9\ncols = 9")
    );
    std::fs::write(&cfg_path, other).unwrap();
    let never = d.join("never");
    assert_eq!(table(&cfg_path, &never), 2);
    assert!(!never.exists());
    let e = hypodagger_runs::envs::minesweeper::load(Some(&cfg_path)).unwrap_err().0;
    assert!(e.contains("recorded on a 8 x 8 board") && e.contains("9 x 9"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}

// ---- a person in the DAgger loop: HG-DAgger -------------------------------------

use hypodagger::Env;
use hypodagger_envs::minesweeper::Minesweeper;
use hypodagger_runs::envs::minesweeper::human::{Ask, Person, Prompt};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

#[derive(Default)]
struct Counts {
    /// Moves the person gave (round 0's play and every takeover).
    labels: AtomicUsize,
    /// Moves given while watching: the learner was about to open a mine.
    takeovers: AtomicUsize,
    /// Proposals let through.
    accepted: AtomicUsize,
    /// Episode ends shown.
    ended: AtomicUsize,
}

/// A scripted "person" who knows where the mines are (a replica of the
/// run's env, started from the episode seed the screen shows) and takes
/// over whenever the learner's next move opens a mine; their own move is
/// info-gain's, or the first safe neighbour when that one is a mine.
struct MineWatcher {
    replica: Minesweeper,
    seed: Option<u64>,
    expert: InfoGain,
    next: Option<Key>,
    counts: Arc<Counts>,
}

impl Input for MineWatcher {
    fn next_key(&mut self) -> Option<Key> {
        self.next.take()
    }
}

impl Person for MineWatcher {
    fn show(&mut self, p: &Prompt, _key: Option<Key>) {
        if let Ask::Ended(_) = p.ask {
            self.counts.ended.fetch_add(1, Ordering::SeqCst);
            return;
        }
        if self.seed != Some(p.episode_seed) {
            self.replica.reset(p.episode_seed);
            self.seed = Some(p.episode_seed);
            assert_eq!(
                self.replica.state().current(),
                p.state.current(),
                "the replica starts where the run does"
            );
        }
        let mines = &self.replica.truth().mines;
        let s = p.state;
        let key_to = |to: hypodagger::grid::Cell| {
            let d = (to.row as isize - s.current().row as isize, to.col as isize - s.current().col as isize);
            Key::Move(DIRECTIONS.iter().position(|&x| x == d).expect("a neighbour"))
        };
        let own = self.expert.choose(s);
        let safe = if mines[own] {
            DIRECTIONS
                .iter()
                .filter_map(|&(dr, dc)| s.opened().offset(s.current(), dr, dc))
                .find(|&c| !mines[c])
                .expect("a safe neighbour")
        } else {
            own
        };
        self.next = Some(match p.ask {
            Ask::Watch { proposed: Some(c) } if !mines[c] => {
                self.counts.accepted.fetch_add(1, Ordering::SeqCst);
                Key::Accept
            }
            ask => {
                if matches!(ask, Ask::Watch { .. }) {
                    self.counts.takeovers.fetch_add(1, Ordering::SeqCst);
                }
                self.counts.labels.fetch_add(1, Ordering::SeqCst);
                key_to(safe)
            }
        });
    }
}

/// `dagger::run` with `person` as the expert, into a fresh temp folder's `out/`.
fn run_with(
    cfg: &hypodagger_runs::engine::dagger::DaggerConfig,
    person: impl Person + Send + 'static,
    name: &str,
) -> (hypodagger_runs::engine::dagger::Outcome, std::path::PathBuf) {
    let d = util::tmp(&format!("human-{name}"));
    let opts = hypodagger_runs::engine::dagger::Options {
        out: d.join("out"),
        resume: false,
        threads: 2,
        halt: Default::default(),
        person: Some(std::sync::Arc::new(human::share(person))),
    };
    let o = hypodagger_runs::envs::run_dagger(
        cfg,
        &opts,
        &hypodagger_runs::engine::progress::Progress::new(true),
    )
    .unwrap();
    (o, d)
}

#[test]
fn hg_dagger_with_a_person_who_takes_over_before_a_mine() {
    let text = "name = \"hg\"\nseeds = [1]\nexpert = \"human\"\nheldout_episodes = 0\n\
                [dagger]\nrounds = 4\nepisodes_per_round = 6\nbaseline = false\nquery = { kind = \"takeover\" }\n\
                [protocol]\nposes = 4\nstarts = 4\n[validation]\nposes = 4\nstarts = 4\n\
                [[learners]]\nname = \"MC-SVM\"\ndecoder = \"MC\"\n\
                model = { type = \"svm\", c = 1.0, gamma = 2.0, class_weight = \"balanced\" }\n";
    let cfg = hypodagger_runs::envs::parse_dagger(text, "test").unwrap();
    let counts = Arc::new(Counts::default());
    let replica =
        hypodagger::task::Task::make_env(&hypodagger_runs::envs::minesweeper::task::MineTask::new(&cfg))
            .unwrap();
    let person =
        MineWatcher { replica, seed: None, expert: InfoGain::default(), next: None, counts: counts.clone() };
    let (o, d) = run_with(&cfg, person, "hg");
    assert!(!o.stopped);
    let curve: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/curve.json")).unwrap()).unwrap();
    let runs = curve["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1, "DAgger only (no BC baseline)");
    assert_eq!(runs[0]["query"]["kind"], "takeover");
    let rounds = runs[0]["curve"].as_array().unwrap();
    assert_eq!(rounds.len(), 4);
    let n = |m: &Value, k: &str| m[k].as_u64().unwrap() as usize;
    // Round 0 is the person's play: every state labelled.
    assert_eq!(n(&rounds[0], "labels"), n(&rounds[0], "steps"));
    // Later rounds: exactly the takeover steps are labelled.
    let later: usize = rounds[1..].iter().map(|m| n(m, "labels")).sum();
    let takeovers = counts.takeovers.load(Ordering::SeqCst);
    assert_eq!(later, takeovers, "labels after round 0 = takeover steps");
    assert!(takeovers > 0, "the learner did head for a mine at least once");
    assert!(counts.accepted.load(Ordering::SeqCst) > 0, "and moved on its own elsewhere");
    // Every roll-in episode ends with an outcome here (no learner without a
    // move: MC always has one), and each end is shown.
    let episodes: usize = rounds.iter().map(|m| n(m, "episodes")).sum();
    assert_eq!(counts.ended.load(Ordering::SeqCst), episodes, "each episode's end is shown");
    assert_eq!(n(rounds.last().unwrap(), "labels_total"), counts.labels.load(Ordering::SeqCst));
    for m in rounds {
        assert!(m["person_seconds"].as_f64().unwrap() >= 0.0, "the person's time is recorded");
    }
    let csv = std::fs::read_to_string(d.join("out/curve.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "person_seconds_per_label").unwrap();
    for line in csv.lines().skip(1) {
        let v: f64 = line.split(',').nth(col).unwrap().parse().expect("seconds per label");
        assert!(v >= 0.0);
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn dagger_relabels_with_a_scripted_person_and_stops_when_they_quit() {
    let d = util::tmp("human-relabel");
    let cfg = d.join("c.toml");
    std::fs::write(
        &cfg,
        "name = \"relabel\"\nseeds = [1]\nexpert = \"human\"\nheldout_episodes = 0\n\
         [board]\nmax_actions = 10\n\
         [dagger]\nrounds = 2\nepisodes_per_round = 1\nbaseline = false\n\
         [protocol]\nposes = 2\nstarts = 2\n[validation]\nposes = 2\nstarts = 2\n\
         [[learners]]\nname = \"MC-SVM\"\ndecoder = \"MC\"\n\
         model = { type = \"svm\", c = 1.0, gamma = 2.0, class_weight = \"balanced\" }\n",
    )
    .unwrap();
    let run = |out: &str, script: &str| {
        let out = d.join(out);
        let code = util::run(&[
            "dagger",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--script",
            script,
        ]);
        (code, out)
    };
    // Enough keys for both rounds: every state of the roll-ins is shown and labelled.
    // Every direction in turn: from any cell, some are on the board.
    let (code, out) = run("full", &"kulnjbhy".repeat(30));
    assert_eq!(code, 0);
    let csv = std::fs::read_to_string(out.join("curve.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let at = |line: &str, k: &str| {
        line.split(',').nth(header.iter().position(|h| *h == k).unwrap()).unwrap().to_string()
    };
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert_eq!(at(r, "labels"), at(r, "steps"), "relabelling: every visited state");
        assert!(at(r, "person_seconds_per_label").parse::<f64>().is_ok());
    }
    // One key: the script ends (the person quits) in round 0; nothing
    // finished, nothing at --out, exit 130 (as an interrupt).
    let (code, out) = run("quit", "l");
    assert_eq!(code, 130);
    assert!(!out.exists(), "an unfinished run does not take the place of --out");
    // A program does not read keys.
    let other = d.join("prog.toml");
    std::fs::write(&other, "name = \"p\"\n").unwrap();
    let code = util::run(&["dagger", "--config", other.to_str().unwrap(), "--script", "l"]);
    assert_eq!(code, 2);
    std::fs::remove_dir_all(&d).unwrap();
}

/// Keys from a script, counting the prompts shown.
struct Counting {
    keys: human::Scripted,
    shown: Arc<AtomicUsize>,
}

impl Input for Counting {
    fn next_key(&mut self) -> Option<Key> {
        self.keys.next_key()
    }
}

impl Person for Counting {
    fn show(&mut self, p: &Prompt, _key: Option<Key>) {
        if !matches!(p.ask, Ask::Ended(_)) {
            self.shown.fetch_add(1, Ordering::SeqCst);
        }
    }
}

#[test]
fn after_the_person_quits_no_later_job_asks_them() {
    let text = "name = \"q\"\nseeds = [1, 2]\nexpert = \"human\"\nheldout_episodes = 0\n\
                [dagger]\nrounds = 2\nepisodes_per_round = 2\nbaseline = false\n\
                [protocol]\nposes = 2\nstarts = 2\n[validation]\nposes = 2\nstarts = 2\n\
                [[learners]]\nname = \"MC-SVM\"\ndecoder = \"MC\"\nmodel = { type = \"svm\" }\n\
                [[learners]]\nname = \"MC-LR\"\ndecoder = \"MC\"\nmodel = { type = \"logistic\" }\n";
    let cfg = hypodagger_runs::envs::parse_dagger(text, "test").unwrap();
    let shown = Arc::new(AtomicUsize::new(0));
    // One move, then q; the keys after it would answer the other three jobs.
    let keys = human::Scripted::new(&format!("l q {}", "kulnjbhy".repeat(20))).unwrap();
    let (o, d) = run_with(&cfg, Counting { keys, shown: shown.clone() }, "quit");
    assert!(o.stopped);
    assert_eq!(shown.load(Ordering::SeqCst), 2, "two prompts: the move and the quit");
    assert!(!d.join("out").exists());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_scripted_person_labels_a_whole_hg_dagger_run_with_watch_mode() {
    let d = util::tmp("human-watch");
    let cfg = d.join("c.toml");
    std::fs::write(
        &cfg,
        "name = \"watch\"\nseeds = [1]\nexpert = \"human\"\nheldout_episodes = 0\n\
         [board]\nmax_actions = 6\n\
         [dagger]\nrounds = 2\nepisodes_per_round = 3\nbaseline = false\nquery = { kind = \"takeover\" }\n\
         [protocol]\nposes = 2\nstarts = 2\n[validation]\nposes = 2\nstarts = 2\n\
         [[learners]]\nname = \"MC-SVM\"\ndecoder = \"MC\"\n\
         model = { type = \"svm\", c = 1.0, gamma = 2.0, class_weight = \"balanced\" }\n",
    )
    .unwrap();
    // Each chunk: w (watch), two ticks with no key (the learner moves
    // twice), then a move key (a takeover). In round 0 there is no learner
    // to watch: w and the ticks do nothing and the move is the label.
    let script: String = "kulnjbhy".chars().cycle().take(300).map(|k| format!("w__{k} ")).collect();
    let out = d.join("out");
    let code = util::run(&[
        "dagger",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--script",
        &script,
    ]);
    assert_eq!(code, 0, "the whole run is answered");
    let answers: Vec<Value> = std::fs::read_to_string(out.join("person.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let count = |round: u64, what: &[&str]| {
        answers
            .iter()
            .filter(|a| a["round"] == round && what.contains(&a["answer"].as_str().unwrap()))
            .count()
    };
    let curve: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("curve.json")).unwrap()).unwrap();
    let rounds = curve["runs"][0]["curve"].as_array().unwrap();
    assert_eq!(rounds.len(), 2);
    let labels = |r: usize| rounds[r]["labels"].as_u64().unwrap() as usize;
    // Round 0: every state labelled, all by the person.
    assert_eq!(labels(0), count(0, &["label"]));
    assert_eq!(labels(0), rounds[0]["steps"].as_u64().unwrap() as usize);
    // Round 1: the labels are exactly the takeovers; the learner moved by
    // itself in watch mode in between.
    assert!(count(1, &["takeover"]) > 0 && count(1, &["watched"]) > 0, "{answers:?}");
    assert_eq!(labels(1), count(1, &["takeover", "control"]), "labels = takeovers");
    assert_eq!(count(1, &["label", "let", "quit"]), 0);
    assert_eq!(rounds[1]["labels_total"].as_u64().unwrap() as usize, labels(0) + labels(1));
    std::fs::remove_dir_all(&d).unwrap();
}
