//! `hypodagger optimal` and the `optimal` expert from the command line.

use crate::util::{self, bin};
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    util::tmp(&format!("optimal-{name}"))
}

const DEFAULT: &str = include_str!("../../configs/default.toml");

/// The default config on a `rows x cols` board, with `edits` (from, to) made.
fn config(d: &std::path::Path, rows: usize, cols: usize, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = DEFAULT.replace("rows = 10\ncols = 10", &format!("rows = {rows}\ncols = {cols}"));
    for (from, to) in edits {
        assert!(text.contains(from), "the default config lacks {from:?}");
        text = text.replace(from, to);
    }
    let p = d.join("cfg.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn solves_a_small_board_and_writes_its_report() {
    let d = tmp("solve");
    let cfg = config(&d, 6, 6, &[("mine_cost = 100.0", "mine_cost = 50.0")]);
    let out = d.join("out");
    let o = bin().args(["optimal", "--quiet", "--config"]).arg(&cfg).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("optimal.json")).unwrap()).unwrap();
    // 6 x 6 with the H at 0 and 90 degrees: 2 x 16 poses, 29 safe starts each.
    assert_eq!(r["poses"], 32);
    assert_eq!(r["pairs"], 32 * 29);
    let (c, p, a) = (
        r["expected_cost"].as_f64().unwrap(),
        r["p_failure"].as_f64().unwrap(),
        r["expected_actions"].as_f64().unwrap(),
    );
    assert!((0.0..=1.0).contains(&p) && a >= 0.0);
    assert!((c - (a + 50.0 * p)).abs() < 1e-9, "cost {c} = actions {a} + 50 x {p}");
    assert!(r["states"].as_u64().unwrap() > 0);
    // The belief-only experts, played over the same pairs, do no better.
    let played = r["experts"].as_array().unwrap();
    assert_eq!(played.len(), 3);
    for x in played.iter().filter(|x| x["reads_truth"] == false) {
        let xc = x["expected_cost"].as_f64().unwrap();
        assert!(xc >= c - 1e-9, "{} costs {xc} < the optimum {c}", x["name"]);
    }
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn refuses_a_board_past_the_state_bound() {
    let d = tmp("bound");
    let bound = ("max_states = 20000000", "max_states = 100");
    let cfg = config(&d, 8, 8, &[bound]);
    let out = d.join("out");
    let o = bin().args(["optimal", "--quiet", "--config"]).arg(&cfg).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("8 x 8 board") && err.contains("optimal.max_states = 100"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!out.exists(), "nothing written");
    // A table naming the expert is refused before it starts, the same way.
    let cfg =
        config(&d, 8, 8, &[bound, ("experts = [\"info-gain\", \"oracle\"]", "experts = [\"optimal\"]")]);
    let o = bin().args(["table", "--quiet", "--config"]).arg(&cfg).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("expert \"optimal\"") && err.contains("optimal.max_states = 100"), "{err}");
    assert!(!out.exists(), "nothing written");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_board_far_past_the_bound_is_refused_before_solving() {
    let d = tmp("estimate");
    let cfg = config(&d, 14, 14, &[]);
    let out = d.join("out");
    let t = std::time::Instant::now();
    let o = bin().args(["optimal", "--quiet", "--config"]).arg(&cfg).arg("--out").arg(&out).output().unwrap();
    let seconds = t.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("14 x 14 board") && err.contains("optimal.max_states = 20000000"), "{err}");
    // The estimate is named, with the smaller boards it came from; each of
    // them took at most the probe's states, so the work is bounded whatever
    // the machine (solving 14 x 14 runs for minutes).
    let about: f64 = err.split("about ").nth(1).and_then(|r| r.split(' ').next()).unwrap().parse().unwrap();
    assert!(about > 2e7, "{err}");
    let probe = hypodagger_experts::optimal::PROBE_STATES;
    let solved: Vec<usize> =
        err.split(" states)").filter_map(|p| p.rsplit(' ').next().and_then(|n| n.parse().ok())).collect();
    assert_eq!(solved.len(), 2, "{err}");
    assert!(solved.iter().all(|&n| n <= probe), "{err}");
    assert!(seconds < 10.0, "refused after {seconds:.1} s");
    assert!(!out.exists(), "nothing written");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn bad_settings_are_named() {
    let d = tmp("bad");
    let cfg = config(&d, 6, 6, &[("mine_cost = 100.0", "mine_cost = -1.0")]);
    let o = bin().args(["optimal", "--quiet", "--config"]).arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("optimal.mine_cost = -1"), "{err}");
    std::fs::remove_dir_all(d).unwrap();
}

/// The exhaustive protocol on a 6 x 6 board: every learned agent that moves
/// locally, the heuristic player and the belief-only experts, played over the
/// same half of the (pose, start) pairs as the `optimal` expert, cost no less
/// than it (E[actions] + F x P(failure) with local moves is what it
/// minimises, exactly, pair by pair). BE opens any cell in one action, so the
/// local optimum does not bound it.
#[test]
fn no_agent_beats_the_optimum_on_the_exhaustive_protocol() {
    let d = tmp("exhaustive");
    let cfg = config(
        &d,
        6,
        6,
        &[
            ("max_actions = 100", "max_actions = 36"),
            ("episodes = 200", "episodes = 60"),
            ("starts = 10", "starts = 10\nexhaustive = true"),
            (
                "experts = [\"info-gain\", \"oracle\"]",
                "experts = [\"optimal\", \"info-gain\", \"heuristic\", \"oracle\"]",
            ),
        ],
    );
    let out = d.join("out");
    let o = bin().args(["table", "--quiet", "--config"]).arg(&cfg).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("table.json")).unwrap()).unwrap();
    assert_eq!(t["failure_cost"], 100.0);
    let rows = t["rows"].as_array().unwrap();
    // Half (rounded down) of the 32 x 29 pairs, every agent on the same ones.
    for r in rows {
        assert_eq!(r["trials"], 32 * 29 / 2, "{}", r["agent"]);
        let (c, a, p) = (
            r["expected_cost"].as_f64().unwrap(),
            r["expected_actions"].as_f64().unwrap(),
            r["failure_rate"].as_f64().unwrap(),
        );
        assert!((c - (a + 100.0 * p)).abs() < 1e-9, "{}: cost {c} = {a} + 100 x {p}", r["agent"]);
    }
    let cost = |name: &str| {
        rows.iter().find(|r| r["agent"] == name).unwrap_or_else(|| panic!("no row {name}"))["expected_cost"]
            .as_f64()
            .unwrap()
    };
    let best = cost("optimal");
    let local: Vec<&str> = rows
        .iter()
        .filter(|r| r["action_set"] == "local" && r["agent"] != "oracle")
        .map(|r| r["agent"].as_str().unwrap())
        .collect();
    assert_eq!(local, ["MC", "B8", "HP", "optimal", "info-gain", "heuristic"]);
    for name in local {
        assert!(cost(name) >= best - 1e-9, "{name} costs {} < the optimum {best}", cost(name));
    }
    // The same trials: the trial lists of two agents name the same pairs.
    let trials = t["trials"].as_array().unwrap();
    let pairs = |name: &str| -> Vec<String> {
        trials.iter().filter(|x| x["agent"] == name).map(|x| format!("{}{}", x["pose"], x["start"])).collect()
    };
    assert_eq!(pairs("MC"), pairs("optimal"));
    let mut distinct = pairs("optimal");
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), 32 * 29 / 2, "test pairs are distinct");
    std::fs::remove_dir_all(d).unwrap();
}

/// The distance report through the sweep engine: per task, the gap of each
/// agent that moves locally is its cost minus the optimum's on the same
/// trials, paired per seed, so it is never negative, and its point is the
/// difference of the two mean costs.
#[test]
fn the_sweep_report_gives_each_agents_gap_to_the_optimum() {
    let d = tmp("distance-sweep");
    let cfg = config(
        &d,
        6,
        6,
        &[
            ("max_actions = 100", "max_actions = 36"),
            ("episodes = 200", "episodes = 40"),
            ("starts = 10", "starts = 10\nexhaustive = true"),
            ("experts = [\"info-gain\", \"oracle\"]", "experts = [\"optimal\", \"oracle\"]"),
        ],
    );
    let spec = d.join("spec.toml");
    std::fs::write(
        &spec,
        format!(
            "name = \"d\"\ncommand = \"table\"\nconfig = {:?}\nseeds = \"1..3\"\n[grid]\n\"optimal.mine_cost\" = [50.0, 100.0]\n[report]\nreps = 500\n",
            cfg.display().to_string()
        ),
    )
    .unwrap();
    let out = d.join("sweep");
    let o = bin().args(["sweep", "--quiet", "--out"]).arg(&out).arg(&spec).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = bin().args(["report"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let rows = r["expected_cost"].as_array().unwrap();
    // 6 rows (MC, BE, B8, HP, optimal, oracle) x 2 tasks.
    assert_eq!(rows.len(), 12);
    let get = |a: &str, t: u64| rows.iter().find(|x| x["agent"] == a && x["task"] == t).unwrap().clone();
    for t in 0..2 {
        let best = get("optimal", t)["expected_cost"]["point"].as_f64().unwrap();
        assert!(get("optimal", t)["gap_to_optimal"].is_null());
        for a in ["MC", "B8", "HP"] {
            let x = get(a, t);
            let gap = &x["gap_to_optimal"];
            let cost = x["expected_cost"]["point"].as_f64().unwrap();
            assert!(gap["low"].as_f64().unwrap() >= -1e-9, "{a} task {t}: {gap}");
            assert!((gap["point"].as_f64().unwrap() - (cost - best)).abs() < 1e-9, "{a} task {t}");
        }
        assert_eq!(get("BE", t)["global_moves"], true);
    }
    // A dearer mine makes the optimum dearer.
    let c = |t| get("optimal", t)["expected_cost"]["point"].as_f64().unwrap();
    assert!(c(1) > c(0));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("gap to optimal") && md.contains("BE (opens any cell)"), "{md}");
    std::fs::remove_dir_all(d).unwrap();
}
