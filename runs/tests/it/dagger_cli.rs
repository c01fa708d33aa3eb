//! The `dagger` command end to end through the binary: reproducibility across
//! runs and thread counts, interruption and `--resume`, swapping learners by
//! config, the PNG plot, and bad input (exit 2, run folder untouched).

use crate::util::{self, bin};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    util::tmp(&format!("dagger-{name}"))
}

/// A small but complete config: two learners, two seeds, three rounds.
const SMALL: &str = r#"
name = "small"
env = "minesweeper"
seed = 7
seeds = [1, 2]
expert = "info-gain"
heldout_episodes = 10
[dagger]
rounds = 3
episodes_per_round = 4
schedule = { kind = "indicator" }
[protocol]
poses = 4
starts = 3
[validation]
poses = 3
starts = 2
[[learners]]
name = "MC-SVM"
decoder = "MC"
model = { type = "svm", class_weight = "balanced" }
[[learners]]
name = "B8-LR"
decoder = "B8"
model = { type = "logistic" }
"#;

fn run(dir: &Path, cfg: &str, extra: &[&str]) -> std::process::Output {
    let c = dir.join("cfg.toml");
    std::fs::write(&c, cfg).unwrap();
    bin()
        .args(["dagger", "--quiet", "--config"])
        .arg(&c)
        .arg("--out")
        .arg(dir.join("run"))
        .args(extra)
        .output()
        .unwrap()
}

fn ok(o: &std::process::Output) {
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn same_config_same_bytes_on_one_and_two_threads() {
    let a = tmp("t1");
    let b = tmp("t2");
    let c = tmp("t2again");
    ok(&run(&a, SMALL, &["--threads", "1"]));
    ok(&run(&b, SMALL, &["--threads", "2"]));
    ok(&run(&c, SMALL, &["--threads", "2"]));
    for f in ["curve.csv", "curve.json", "curve.svg", "curve.png", "models/MC-SVM-seed1.json"] {
        assert_eq!(read(&a.join("run").join(f)), read(&b.join("run").join(f)), "{f}: 1 vs 2 threads");
        assert_eq!(read(&b.join("run").join(f)), read(&c.join("run").join(f)), "{f}: run twice");
    }
    let csv = String::from_utf8(read(&a.join("run/curve.csv"))).unwrap();
    // 2 learners x 2 seeds x 2 methods x 3 rounds, plus the header.
    assert_eq!(csv.lines().count(), 1 + 2 * 2 * 2 * 3);
    for d in [a, b, c] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn stopped_run_resumes_to_the_same_curve() {
    let full = tmp("full");
    ok(&run(&full, SMALL, &[]));
    let part = tmp("part");
    let o = run(&part, SMALL, &["--stop-after", "0"]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("stopped after round 0"));
    assert!(!part.join("run").exists(), "a stopped run leaves no run folder");
    assert!(part.join("run.partial/checkpoints/MC-SVM/seed1-dagger.ckpt").is_file());
    // Resume in two steps, the second after round 1.
    ok(&run(&part, SMALL, &["--resume", "--stop-after", "1"]));
    ok(&run(&part, SMALL, &["--resume"]));
    assert_eq!(read(&full.join("run/curve.csv")), read(&part.join("run/curve.csv")));
    assert_eq!(read(&full.join("run/curve.json")), read(&part.join("run/curve.json")));
    std::fs::remove_dir_all(full).unwrap();
    std::fs::remove_dir_all(part).unwrap();
}

#[test]
fn killed_run_resumes_to_the_same_curve() {
    let full = tmp("kfull");
    ok(&run(&full, SMALL, &[]));
    let part = tmp("kpart");
    let c = part.join("cfg.toml");
    std::fs::write(&c, SMALL).unwrap();
    let mut child = bin()
        .args(["dagger", "--quiet", "--threads", "1", "--config"])
        .arg(&c)
        .arg("--out")
        .arg(part.join("run"))
        .spawn()
        .unwrap();
    // Kill it as soon as the first checkpoint exists (or whenever it finished).
    let first = part.join("run.partial/checkpoints/MC-SVM/seed1-dagger.ckpt");
    let t = std::time::Instant::now();
    while !first.exists() && t.elapsed().as_secs() < 60 && child.try_wait().unwrap().is_none() {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let _ = child.kill();
    let _ = child.wait();
    ok(&run(&part, SMALL, &["--resume"]));
    assert_eq!(read(&full.join("run/curve.csv")), read(&part.join("run/curve.csv")));
    std::fs::remove_dir_all(full).unwrap();
    std::fs::remove_dir_all(part).unwrap();
}

/// Expect exit 2, `needle` in stderr and the run folder (and its unfinished
/// `run.partial/`) byte-for-byte as before.
fn rejects(dir: &Path, cfg: &str, extra: &[&str], needle: &str) {
    let snapshot = |d: &Path| -> Vec<(PathBuf, Vec<u8>)> {
        let mut v = Vec::new();
        let mut stack = vec![d.to_path_buf()];
        while let Some(p) = stack.pop() {
            if let Ok(rd) = std::fs::read_dir(&p) {
                for e in rd {
                    let e = e.unwrap().path();
                    if e.is_dir() {
                        stack.push(e);
                    } else {
                        v.push((e.clone(), std::fs::read(&e).unwrap()));
                    }
                }
            }
        }
        v.sort();
        v
    };
    let both = |d: &Path| (snapshot(&d.join("run")), snapshot(&d.join("run.partial")));
    let before = both(dir);
    let o = run(dir, cfg, extra);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{needle}: stderr {err}");
    assert!(err.contains(needle), "stderr lacks {needle:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert_eq!(before, both(dir), "{needle}: run folder changed");
}

#[test]
fn bad_input_is_refused_without_touching_the_run() {
    let d = tmp("bad");
    ok(&run(&d, SMALL, &[]));
    let swap = |a: &str, b: &str| {
        assert!(SMALL.contains(a), "{a}");
        SMALL.replace(a, b)
    };
    rejects(&d, &swap(r#"type = "logistic""#, r#"type = "forest""#), &[], "unknown variant `forest`");
    rejects(&d, &swap(r#"decoder = "B8""#, r#"decoder = "B9""#), &[], "learners[1].decoder = \"B9\"");
    rejects(&d, &swap(r#"kind = "indicator""#, r#"kind = "cosine""#), &[], "unknown variant `cosine`");
    rejects(
        &d,
        &swap(r#"{ kind = "indicator" }"#, r#"{ kind = "constant", beta = 1.5 }"#),
        &[],
        "dagger.schedule.beta = 1.5",
    );
    rejects(
        &d,
        &swap(r#"{ kind = "indicator" }"#, r#"{ kind = "exponential", p = -0.5 }"#),
        &[],
        "dagger.schedule.p = -0.5",
    );
    rejects(&d, &swap("rounds = 3", "rounds = 0"), &[], "dagger.rounds = 0");
    rejects(&d, &swap("seeds = [1, 2]", "seeds = []"), &[], "seeds = []");
    rejects(&d, SMALL, &["--threads", "0"], "'0' for '--threads");
    // A resume with another config, and from an empty folder.
    rejects(
        &d,
        &swap("episodes_per_round = 4", "episodes_per_round = 5"),
        &["--resume"],
        "made by a different config",
    );
    let empty = tmp("empty");
    rejects(&empty, SMALL, &["--resume"], "no run to resume");
    // Resuming a finished run changes nothing.
    let o = run(&d, SMALL, &["--resume"]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("nothing to resume"));
    // A truncated checkpoint of an unfinished run (stopped after round 0).
    ok(&run(&empty, SMALL, &["--stop-after", "0"]));
    let ck = empty.join("run.partial/checkpoints/B8-LR/seed2-dagger.ckpt");
    let bytes = read(&ck);
    std::fs::write(&ck, &bytes[..bytes.len() - 7]).unwrap();
    rejects(&empty, SMALL, &["--resume"], "is corrupt or truncated");
    std::fs::write(&ck, b"garbage").unwrap();
    rejects(&empty, SMALL, &["--resume"], "is corrupt or truncated");
    std::fs::remove_dir_all(d).unwrap();
    std::fs::remove_dir_all(empty).unwrap();
}

#[test]
fn learners_swap_by_config_alone() {
    let d = tmp("swap");
    let mut cfg = SMALL.split("[[learners]]").next().unwrap().replace("seeds = [1, 2]", "seeds = [3]");
    cfg.push_str(
        r#"
[[learners]]
name = "MC-CS"
decoder = "MC"
model = { type = "crammer-singer" }
[[learners]]
name = "BE-DCD"
decoder = "BE"
model = { type = "svm", solver = "linear", loss = "squared-hinge" }
[[learners]]
name = "MC-MLP"
decoder = "MC"
model = { type = "mlp", hidden = [16], epochs = 5 }
[[learners]]
name = "MC-CNN"
decoder = "MC"
features = { size = 5, mine_probability = true, opened = true }
model = { type = "cnn", conv = [4], hidden = 8, epochs = 2 }
"#,
    );
    ok(&run(&d, &cfg, &[]));
    let csv = String::from_utf8(read(&d.join("run/curve.csv"))).unwrap();
    for (name, model) in
        [("MC-CS", "crammer-singer"), ("BE-DCD", "svm"), ("MC-MLP", "mlp"), ("MC-CNN", "cnn")]
    {
        assert!(
            csv.lines().any(|l| l.starts_with(&format!("{name},")) && l.contains(&format!(",{model},"))),
            "{name}"
        );
    }
    assert!(d.join("run/models/MC-CNN-seed3.safetensors").is_file());
    assert!(d.join("run/models/MC-CS-seed3.json").is_file());
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn curve_png_renders_its_text() {
    let d = tmp("png");
    ok(&run(&d, SMALL, &[]));
    let png = read(&d.join("run/curve.png"));
    assert_eq!(&png[1..4], b"PNG");
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!(w, 920, "two panels of 460 px");
    assert!(h > 600, "{h}");
    // Decode it and look for the title's ink in the top band, rendered from
    // the bundled font (no fontconfig on CI machines).
    let dec = png::Decoder::new(std::io::Cursor::new(png));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    let dark = (0..info.width as usize)
        .filter(|&x| (6..26).any(|y| buf[(y * info.width as usize + x) * 3] < 90))
        .count();
    assert!(dark > 100, "title ink in {dark} columns");
    let svg = String::from_utf8(read(&d.join("run/curve.svg"))).unwrap();
    assert!(svg.contains("success rate vs expert labels") && svg.contains("MC-SVM BC (same labels)"));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn warm_started_runs_resume_exactly_and_budgets_end_runs() {
    let warm = SMALL.split("[[learners]]").next().unwrap().replace(
        "schedule = { kind = \"indicator\" }",
        "schedule = { kind = \"indicator\" }\nwarm_start = true",
    ) + r#"
[[learners]]
name = "MC-LR"
decoder = "MC"
model = { type = "logistic" }
[[learners]]
name = "MC-MLP"
decoder = "MC"
model = { type = "mlp", hidden = [8], epochs = 3 }
"#;
    let full = tmp("wfull");
    ok(&run(&full, &warm, &[]));
    let part = tmp("wpart");
    ok(&run(&part, &warm, &["--stop-after", "1"]));
    ok(&run(&part, &warm, &["--resume"]));
    assert_eq!(read(&full.join("run/curve.csv")), read(&part.join("run/curve.csv")));

    // A label budget ends each run as soon as it is spent.
    let budget = tmp("budget");
    let cfg = SMALL.replace("episodes_per_round = 4", "episodes_per_round = 4\nlabel_budget = 30");
    ok(&run(&budget, &cfg, &[]));
    let csv = String::from_utf8(read(&budget.join("run/curve.csv"))).unwrap();
    let totals: Vec<u64> =
        csv.lines().skip(1).map(|l| l.split(',').nth(8).unwrap().parse().unwrap()).collect();
    assert!(totals.iter().all(|&t| t <= 30), "{totals:?}");
    assert!(totals.contains(&30), "the budget is spent: {totals:?}");
    assert!(csv.lines().count() - 1 < 2 * 2 * 2 * 3, "runs end early");
    for d in [full, part, budget] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// A clutter config whose perception keeps no cluster leaves the oracle
/// nothing to act on: one clear message, exit 2, and no run folder.
#[test]
fn an_expert_that_never_acts_is_bad_input() {
    let d = tmp("never-acts");
    let cfg = d.join("cfg.toml");
    std::fs::write(
        &cfg,
        "name = \"n\"\nenv = \"clutter\"\nseeds = [1]\nexpert = \"oracle\"\nheldout_episodes = 1\n\
         [dagger]\nrounds = 2\nepisodes_per_round = 1\n[protocol]\nposes = 1\nstarts = 1\n\
         [validation]\nposes = 1\nstarts = 1\n[clutter.env.perception]\nmin_cluster_points = 10000\n\
         [[learners]]\nname = \"BE-SVM\"\ndecoder = \"BE\"\nmodel = { type = \"svm\" }\n",
    )
    .unwrap();
    let o = util::dagger(&cfg, &d.join("run"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("BE-SVM seed 1: no expert labels in round 0: the oracle expert acted in no state"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!d.join("run").exists());
}

/// AggreVaTe: the same loop with a cost-sensitive learner and the exact
/// optimum as the expert, on a 6 x 6 board.
const AGGREVATE: &str = r#"
name = "aggrevate"
env = "minesweeper"
seed = 7
seeds = [1]
expert = "optimal"
heldout_episodes = 5
[board]
rows = 6
cols = 6
max_actions = 36
[dagger]
rounds = 10
episodes_per_round = 4
label_budget = 40
[protocol]
poses = 4
starts = 3
[validation]
poses = 3
starts = 2
[[learners]]
name = "MC-SVM"
decoder = "MC"
model = { type = "svm", class_weight = "balanced" }
[[learners]]
name = "MC-CSOAA"
decoder = "MC"
model = { type = "csoaa", regressor = "kernel" }
[[learners]]
name = "MC-CSOAA-lin"
decoder = "MC"
model = { type = "csoaa", regressor = "linear", relative = true }
"#;

#[test]
fn aggrevate_runs_at_equal_labels_resumes_and_refuses_experts_without_costs() {
    let d = tmp("aggrevate");
    ok(&run(&d, AGGREVATE, &[]));
    let curve: serde_json::Value = serde_json::from_slice(&read(&d.join("run/curve.json"))).unwrap();
    let runs = curve["runs"].as_array().unwrap();
    let last = |learner: &str, method: &str| {
        let r = runs.iter().find(|r| r["learner"] == learner && r["method"] == method).unwrap();
        r["curve"].as_array().unwrap().last().unwrap().clone()
    };
    for learner in ["MC-SVM", "MC-CSOAA", "MC-CSOAA-lin"] {
        let m = last(learner, "dagger");
        // The budget binds for every learner: the same expert queries.
        assert_eq!(m["labels_total"], 40, "{learner}");
        // MC adds one sample per labelled state, priced or not.
        eprintln!("{learner} {m}");
        assert_eq!(m["dataset_size"], 40, "{learner}: {m}");
        let s = m["eval"]["success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&s));
    }
    // A cost-sensitive model file reloads (kernel ridge as JSON).
    let model = read(&d.join("run/models/MC-CSOAA-seed1.json"));
    assert!(hypodagger_policies::load_model(&model).is_ok());
    // Stopped and resumed: the cost labels survive the checkpoint.
    let part = tmp("aggrevate-part");
    ok(&run(&part, AGGREVATE, &["--stop-after", "0"]));
    ok(&run(&part, AGGREVATE, &["--resume"]));
    assert_eq!(read(&d.join("run/curve.csv")), read(&part.join("run/curve.csv")));
    // Refused before any work: an expert that prices nothing, a decoder without a cost-sensitive form.
    let other = tmp("aggrevate-bad");
    let swap = |a: &str, b: &str| {
        assert!(AGGREVATE.contains(a), "{a}");
        AGGREVATE.replace(a, b)
    };
    rejects(
        &other,
        &swap(r#"expert = "optimal""#, r#"expert = "info-gain""#),
        &[],
        "a cost-sensitive model needs an expert with a cost-to-go of every action (optimal on minesweeper); expert = \"info-gain\"",
    );
    rejects(
        &other,
        &swap("name = \"MC-CSOAA\"\ndecoder = \"MC\"", "name = \"MC-CSOAA\"\ndecoder = \"B8\""),
        &[],
        "needs decoder = \"MC\", not \"B8\"",
    );
    rejects(
        &other,
        &swap(r#"regressor = "kernel""#, r#"regressor = "kernel", gamma = 0.0"#),
        &[],
        "csoaa.gamma = 0",
    );
    rejects(
        &other,
        &swap(r#"regressor = "kernel""#, r#"regressor = "kernel", max_rows = 30"#),
        &[],
        "max_rows = 30 but the run may collect 40 labels",
    );
    for x in [d, part, other] {
        std::fs::remove_dir_all(x).unwrap();
    }
}
