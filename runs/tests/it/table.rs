//! End to end: the paper's table on the default config.

use crate::util;
use serde_json::Value;
use std::path::PathBuf;
use std::sync::OnceLock;

fn out_dir(name: &str) -> PathBuf {
    util::tmp(&format!("table-{name}"))
}

/// Run the default table once for all tests of this file.
fn default_table() -> &'static (PathBuf, Value) {
    static T: OnceLock<(PathBuf, Value)> = OnceLock::new();
    T.get_or_init(|| {
        let d = out_dir("default");
        let code = util::run(&["table", "--quiet", "--out", d.to_str().unwrap()]);
        assert_eq!(code, 0);
        let v: Value = serde_json::from_str(&std::fs::read_to_string(d.join("table.json")).unwrap()).unwrap();
        (d, v)
    })
}

#[test]
fn table_json_has_four_agents_with_100_trials_each() {
    let (_, v) = default_table();
    let trials = v["trials"].as_array().unwrap();
    for agent in ["MC", "BE", "B8", "HP"] {
        let mine: Vec<&Value> = trials.iter().filter(|t| t["agent"] == agent).collect();
        assert_eq!(mine.len(), 100, "{agent}");
        // 10 poses x 10 starts, each pair once.
        let mut pairs: Vec<(u64, u64)> = mine
            .iter()
            .map(|t| (t["pose_index"].as_u64().unwrap(), t["start_index"].as_u64().unwrap()))
            .collect();
        pairs.sort_unstable();
        pairs.dedup();
        assert_eq!(pairs.len(), 100);
        for t in &mine {
            let ok = t["success"].as_bool().unwrap();
            assert_eq!(ok, t["failure_reason"].is_null(), "{t}");
            if !ok {
                let r = t["failure_reason"].as_str().unwrap();
                assert!(["mine", "budget", "no-action"].contains(&r), "{r}");
            }
            assert!(t["actions"].as_u64().unwrap() <= 100);
        }
    }
    let rows: Vec<&str> =
        v["rows"].as_array().unwrap().iter().map(|r| r["agent"].as_str().unwrap()).collect();
    assert_eq!(rows, ["MC", "BE", "B8", "HP", "info-gain", "oracle"]);
}

#[test]
fn every_agent_plays_the_same_trials() {
    let (_, v) = default_table();
    let trials = v["trials"].as_array().unwrap();
    let key = |t: &Value| {
        (t["pose_index"].clone(), t["start_index"].clone(), t["pose"].clone(), t["start"].clone())
    };
    let mc: Vec<_> = trials.iter().filter(|t| t["agent"] == "MC").map(key).collect();
    for agent in ["BE", "B8", "HP", "info-gain", "oracle"] {
        let other: Vec<_> = trials.iter().filter(|t| t["agent"] == agent).map(key).collect();
        assert_eq!(mc, other, "{agent}");
    }
}

#[test]
fn mc_succeeds_in_at_least_90_of_100() {
    let (_, v) = default_table();
    let mc = v["rows"].as_array().unwrap().iter().find(|r| r["agent"] == "MC").unwrap();
    let wins = mc["successes"].as_u64().unwrap();
    assert!(wins >= 90, "MC won {wins}/100");
    // The summary agrees with the trials.
    let trials = v["trials"].as_array().unwrap();
    let counted = trials.iter().filter(|t| t["agent"] == "MC" && t["success"] == true).count() as u64;
    assert_eq!(wins, counted);
}

#[test]
fn oracle_never_opens_a_mine_on_the_protocol() {
    let (_, v) = default_table();
    let trials = v["trials"].as_array().unwrap();
    assert!(trials.iter().filter(|t| t["agent"] == "oracle").all(|t| t["failure_reason"] != "mine"));
}

#[test]
fn same_config_gives_the_same_bytes() {
    let (first, _) = default_table();
    let d = out_dir("again");
    assert_eq!(util::run(&["table", "--quiet", "--out", d.to_str().unwrap()]), 0);
    for f in ["table.json", "table.csv", "table.md", "models/MC.json", "models/BE.json", "models/B8.json"] {
        assert_eq!(std::fs::read(first.join(f)).unwrap(), std::fs::read(d.join(f)).unwrap(), "{f} differs");
    }
    let md = std::fs::read_to_string(d.join("table.md")).unwrap();
    assert!(md.contains("| **MC** |") && md.contains("Success (95% CI)"));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn saved_models_load_and_decide_like_the_run() {
    use hypodagger::Model;
    let (dir, _) = default_table();
    let m = hypodagger_policies::SvmModel::from_json(
        &std::fs::read_to_string(dir.join("models/MC.json")).unwrap(),
    )
    .unwrap();
    assert_eq!((m.n_classes(), m.dim()), (8, 9));
    // Refit from the same config: the same model, bit for bit.
    let cfg = hypodagger_runs::envs::minesweeper::config::RunConfig::default_config();
    let demos = hypodagger_runs::envs::minesweeper::task::demonstrations(&cfg, |_| {}).unwrap();
    let f = hypodagger_runs::envs::minesweeper::task::fit(&cfg, &demos, hypodagger_policies::DecoderKind::Mc)
        .unwrap();
    assert_eq!(f.model, m);
}
