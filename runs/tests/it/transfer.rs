//! End to end: the transfer protocol (`[protocol] boards`): the table's rows
//! played on other boards after training, the same bytes on any number of
//! threads, and DAgger rounds evaluated on a larger board.

use crate::util;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn dir(name: &str) -> PathBuf {
    util::tmp(&format!("transfer-{name}"))
}

/// A small table: trained on 8 x 8 (budget 64 = one action per cell), played
/// on 8 x 8 and 12 x 12 at one action per cell.
const SMALL: &str = r#"
name = "transfer-small"
seed = 7
[board]
rows = 8
cols = 8
max_actions = 64
[demos]
episodes = 30
[protocol]
poses = 4
starts = 3
boards = [[8, 8], [12, 12]]
budget_per_cell = 1.0
"#;

fn table(d: &Path, text: &str) -> Value {
    util::table_json(d, text, &[])
}

/// What defines a trial's result.
fn results(trials: &Value) -> Vec<(String, u64, u64, bool, u64)> {
    trials
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["agent"].as_str().unwrap().to_string(),
                t["pose_index"].as_u64().unwrap(),
                t["start_index"].as_u64().unwrap(),
                t["success"].as_bool().unwrap(),
                t["actions"].as_u64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn every_row_plays_every_board_and_the_training_size_repeats_the_table() {
    let d = dir("small");
    let v = table(&d, SMALL);
    let boards = v["transfer"].as_array().unwrap();
    let labels: Vec<&str> = boards.iter().map(|b| b["board"].as_str().unwrap()).collect();
    assert_eq!(labels, ["8 x 8 (budget 64)", "12 x 12 (budget 144)"]);
    assert_eq!(v["transfer_reference"], "info-gain");
    let rows: Vec<&Value> = v["rows"].as_array().unwrap().iter().map(|r| &r["agent"]).collect();
    for b in boards {
        let brows: Vec<&Value> = b["rows"].as_array().unwrap().iter().map(|r| &r["agent"]).collect();
        assert_eq!(brows, rows, "every row is played on {}", b["board"]);
        // Every row plays each of the board's 12 trials once, within the budget.
        for r in b["rows"].as_array().unwrap() {
            assert_eq!(r["trials"], 12);
            let paired = r["paired_trials"].as_u64().unwrap();
            assert!(paired <= r["successes"].as_u64().unwrap());
            if r["agent"] == "info-gain" && paired > 0 {
                assert_eq!(r["actions_ratio"].as_f64(), Some(1.0), "the reference against itself");
            }
        }
        let budget = if b["board"].as_str().unwrap().starts_with("12") { 144 } else { 64 };
        assert!(results(&b["trials"]).iter().all(|t| t.4 <= budget));
    }
    // The training board at its own budget is the test protocol again: the
    // same trials, so the same results, trial by trial.
    assert_eq!(results(&boards[0]["trials"]), results(&v["trials"]));
    let csv = std::fs::read_to_string(d.join("out").join("transfer.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * rows.len());
    let md = std::fs::read_to_string(d.join("out").join("table.md")).unwrap();
    assert!(md.contains("## Transfer") && md.contains("12 x 12 (budget 144)"), "{md}");
}

#[test]
fn the_thread_count_changes_no_byte() {
    use std::sync::atomic::Ordering;
    let mut bytes = Vec::new();
    for threads in [1, 2, 3] {
        hypodagger_runs::engine::table::PLAY_THREADS.store(threads, Ordering::Relaxed);
        let d = dir(&format!("threads{threads}"));
        table(&d, SMALL);
        bytes.push(std::fs::read(d.join("out").join("table.json")).unwrap());
    }
    assert!(bytes.windows(2).all(|w| w[0] == w[1]), "table.json differs with the thread count");
    // The clutter table too: its episodes depend on their reset and seed only.
    let clutter =
        "name = \"small-clutter\"\n[demos]\nepisodes = 4\n[protocol]\nplacements = 2\nlayouts = 2\n";
    let mut bytes = Vec::new();
    for threads in [1, 2] {
        hypodagger_runs::engine::table::PLAY_THREADS.store(threads, Ordering::Relaxed);
        let d = dir(&format!("clutter{threads}"));
        util::table_json(&d, clutter, &["--env", "clutter"]);
        bytes.push(std::fs::read(d.join("out/table.json")).unwrap());
    }
    hypodagger_runs::engine::table::PLAY_THREADS.store(0, Ordering::Relaxed);
    assert_eq!(bytes[0], bytes[1], "the clutter table.json differs with the thread count");
}

/// Trained on a mixture of 8 x 8 and 12 x 12 with every size-agnostic
/// channel on: the table names the mixture and its bytes do not depend on
/// the thread count (which board each episode is drawn on: `splits.rs`).
#[test]
fn a_mixture_of_boards_with_the_new_channels_plays_and_repeats() {
    use std::sync::atomic::Ordering;
    let text = SMALL.replace("episodes = 30", "episodes = 30\nboards = [[12, 12]]")
        + "[features]\ndistance_delta = true\npyramid = 3\nvisits = true\nsince_shrink = true\n\
           [table]\nagents = [\"MC\", \"B8\"]\nexperts = [\"info-gain\"]\n";
    let mut bytes = Vec::new();
    for threads in [1, 2] {
        hypodagger_runs::engine::table::PLAY_THREADS.store(threads, Ordering::Relaxed);
        let d = dir(&format!("mixture{threads}"));
        let v = table(&d, &text);
        assert_eq!(v["demonstrations"]["expert"], "info-gain on 8 x 8, 12 x 12, drawn per episode");
        assert_eq!(v["demonstrations"]["episodes"], 30);
        bytes.push(std::fs::read(d.join("out").join("table.json")).unwrap());
    }
    hypodagger_runs::engine::table::PLAY_THREADS.store(0, Ordering::Relaxed);
    assert_eq!(bytes[0], bytes[1], "table.json differs with the thread count");
}

#[test]
fn bad_transfer_settings_are_refused_before_any_file() {
    let d = dir("bad");
    for (edit, needle) in [
        ("budget_per_cell = 1.0", "without a budget"),
        ("boards = [[8, 8], [12, 12]]", "protocol.boards is empty"),
        ("[[8, 8], [12, 12]]", "[2, 2]"),
    ] {
        let text = match edit {
            "[[8, 8], [12, 12]]" => SMALL.replace(edit, "[[2, 2]]"),
            _ => SMALL.replace(edit, ""),
        };
        let cfg = d.join("c.toml");
        std::fs::write(&cfg, &text).unwrap();
        let out = d.join("never");
        let code = util::run(&[
            "table",
            "--quiet",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 2, "{needle}");
        assert!(!out.exists(), "nothing written for a bad config");
        let e = hypodagger_runs::envs::minesweeper::config::RunConfig::parse(&text, "c").unwrap_err().0;
        assert!(e.contains(needle), "{e}");
    }
}

/// A mixture board too small for the protocol's reserve: one line naming
/// the entry, exit 2, nothing written.
#[test]
fn a_mixture_board_the_protocol_would_fill_is_refused_before_any_file() {
    let d = dir("bad-mixture");
    let cfg = d.join("c.toml");
    std::fs::write(&cfg, SMALL.replace("episodes = 30", "episodes = 30\nboards = [[3, 4]]")).unwrap();
    let out = d.join("never");
    let o = util::bin()
        .args(["table", "--quiet", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("demos.boards entry [3, 4]") && err.contains("reserve"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!out.exists(), "nothing written");
}

#[test]
fn dagger_rounds_are_evaluated_on_the_larger_board() {
    let text = r#"
name = "dagger-transfer"
seeds = [1]
heldout_episodes = 5
[board]
rows = 8
cols = 8
max_actions = 64
[dagger]
rounds = 2
episodes_per_round = 3
baseline = false
[protocol]
poses = 3
starts = 3
boards = [[12, 12]]
budget_per_cell = 1.0
[validation]
poses = 3
starts = 3
[[learners]]
name = "MC-SVM"
decoder = "MC"
model = { type = "svm", c = 1.0, gamma = 2.0, class_weight = "balanced" }
"#;
    let cfg = hypodagger_runs::envs::parse_dagger(text, "c").unwrap();
    let task = hypodagger_runs::envs::minesweeper::task::MineTask::new(&cfg);
    let eval = hypodagger::task::Task::make_eval_env(&task).unwrap().expect("an evaluation board");
    assert_eq!((eval.config().rows, eval.config().cols, eval.config().max_actions), (12, 12, 144));
    let mut train = hypodagger::task::Task::make_env(&task).unwrap();
    let (test, validation) = task.trials(&train).unwrap();
    // The test trials are the 12 x 12 board's: each starts there, and at
    // least one lies outside the 8 x 8 training board.
    let mut eval = eval;
    for t in &test {
        eval.reset_to(t.pose_id, t.start).unwrap();
    }
    assert!(test.iter().any(|t| t.start.row >= 8 || t.start.col >= 8 || t.pose_id >= train.table().len()));
    // The validation trials stay on the training board and are reserved there.
    for t in &validation {
        train.reset_to(t.pose_id, t.start).unwrap();
        assert!(train.reserved().contains(&(t.pose_id, t.start)));
    }
    let d = dir("dagger");
    let path = d.join("c.toml");
    std::fs::write(&path, text).unwrap();
    let out = d.join("out");
    let code =
        util::run(&["dagger", "--quiet", "--config", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(out.join("curve.json")).unwrap()).unwrap();
    assert_eq!(v["splits"]["test_board"], "12 x 12 (budget 144)");
    assert_eq!(v["splits"]["test_trials"], 9);
    for m in v["runs"][0]["curve"].as_array().unwrap() {
        assert_eq!(m["eval"]["trials"], 9);
        assert!(m["eval"]["mean_actions"].as_f64().is_none_or(|a| a <= 144.0));
    }
}

/// The trials of a table's board `b` (`None`: the training protocol) as
/// (pose, start) pairs.
fn pairs(v: &Value, b: Option<usize>) -> std::collections::HashSet<String> {
    let trials = match b {
        None => &v["trials"],
        Some(i) => &v["transfer"][i]["trials"],
    };
    trials.as_array().unwrap().iter().map(|t| format!("{} {}", t["pose"], t["start"])).collect()
}

#[test]
fn a_validation_table_plays_other_trials_on_every_board() {
    let test = table(&dir("split-test"), SMALL);
    let text = SMALL.replace("budget_per_cell = 1.0", "budget_per_cell = 1.0\nsplit = \"validation\"");
    let d = dir("split-validation");
    let v = table(&d, &text);
    for b in [None, Some(0), Some(1)] {
        let (t, val) = (pairs(&test, b), pairs(&v, b));
        assert_eq!((t.len(), val.len()), (12, 12), "board {b:?}");
        assert!(t.is_disjoint(&val), "board {b:?}: the validation table replays a test trial");
    }
    let md = std::fs::read_to_string(d.join("out").join("table.md")).unwrap();
    assert!(md.contains("modified minesweeper, validation trials"), "{md}");
}

/// A transfer sweep over a grid reports every task on its own: each row's
/// point is the mean over that task's jobs of their own tables' success
/// on the board (recomputed here from the jobs' table.json).
#[test]
fn a_transfer_sweep_reports_each_task_on_its_own() {
    let d = dir("sweep");
    std::fs::write(d.join("base.toml"), SMALL).unwrap();
    let spec = "name = \"tr\"\ncommand = \"table\"\nconfig = \"base.toml\"\nseeds = \"1..3\"\n\
                [grid]\n\"features.distance_delta\" = [false, true]\n\"table.agents\" = [[\"MC\"]]\n\
                \"table.experts\" = [[\"info-gain\"]]\n[report]\nreps = 1000\n";
    std::fs::write(d.join("spec.toml"), spec).unwrap();
    let out = d.join("out");
    let o = util::bin()
        .args(["sweep", "--quiet"])
        .arg(d.join("spec.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let o = util::bin().arg("report").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let jobs: Value = serde_json::from_str(&std::fs::read_to_string(out.join("jobs.json")).unwrap()).unwrap();
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let rows = report["transfer"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4, "MC and info-gain, each per task");
    for row in rows {
        let (agent, task) = (row["agent"].as_str().unwrap(), row["task"].as_u64().unwrap());
        for (bi, b) in row["boards"].as_array().unwrap().iter().enumerate() {
            let mut v = Vec::new();
            for j in jobs["jobs"].as_array().unwrap().iter().filter(|j| j["task"] == task) {
                let t: Value = serde_json::from_str(
                    &std::fs::read_to_string(out.join(j["dir"].as_str().unwrap()).join("table.json"))
                        .unwrap(),
                )
                .unwrap();
                let r = t["transfer"][bi]["rows"].as_array().unwrap().iter().find(|r| r["agent"] == agent);
                v.push(r.unwrap()["success_rate"].as_f64().unwrap());
            }
            assert_eq!(v.len(), 3);
            let mean = v.iter().sum::<f64>() / 3.0;
            let point = b["success"]["point"].as_f64().unwrap();
            assert!((point - mean).abs() < 1e-12, "{agent} task {task} board {bi}: {point} vs {mean}");
        }
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("| MC | 0 |") && md.contains("| MC | 1 |") && md.contains("failures on 12 x 12"),
        "{md}"
    );
}
