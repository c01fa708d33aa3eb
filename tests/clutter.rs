//! End to end: the clutter table on its default config (10 target placements
//! x 10 clutter layouts).

use std::sync::OnceLock;

/// The default clutter table, run once for this file.
fn table() -> &'static serde_json::Value {
    static T: OnceLock<serde_json::Value> = OnceLock::new();
    T.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("hd-e2e-clutter-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let code = hypodagger_runs::run([
            "hypodagger",
            "table",
            "--env",
            "clutter",
            "--quiet",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0);
        let v = serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap();
        std::fs::remove_dir_all(dir).unwrap();
        v
    })
}

#[test]
fn clutter_table_oracle_succeeds_and_the_heuristic_needs_more_actions() {
    let v = table();
    let row = |a: &str| v["rows"].as_array().unwrap().iter().find(|r| r["agent"] == a).unwrap().clone();
    let (oracle, hp) = (row("oracle"), row("HP"));
    assert_eq!(oracle["trials"], 100);
    let wins = oracle["successes"].as_u64().unwrap();
    assert!(wins >= 90, "oracle {wins}/100");
    let (o, h) = (oracle["mean_actions"].as_f64().unwrap(), hp["mean_actions"].as_f64().unwrap());
    assert!(h > o, "heuristic {h} actions vs oracle {o}");
    // Every trial is one of the 100 scenes, the same for every agent.
    let trials = v["trials"].as_array().unwrap();
    for a in ["BE", "B8", "HP", "oracle", "info-gain"] {
        let mut keys: Vec<(u64, u64)> = trials
            .iter()
            .filter(|t| t["agent"] == a)
            .map(|t| (t["placement_seed"].as_u64().unwrap(), t["layout_seed"].as_u64().unwrap()))
            .collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), 100, "{a}");
    }
}

#[test]
fn dagger_on_clutter_learns_a_be_policy_that_beats_the_heuristic() {
    let dir = std::env::temp_dir().join(format!("hd-e2e-dagger-clutter-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = concat!(env!("CARGO_MANIFEST_DIR"), "/runs/configs/dagger-clutter.toml");
    let code = hypodagger_runs::run([
        "hypodagger",
        "dagger",
        "--quiet",
        "--config",
        cfg,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("curve.json")).unwrap()).unwrap();
    let be = json["summary"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["learner"] == "BE-SVM" && s["method"] == "dagger")
        .unwrap();
    let (be_rate, be_actions) = (be["success_rate"].as_f64().unwrap(), be["mean_actions"].as_f64().unwrap());
    // The heuristic on the same 100 scenes (the table and the DAgger protocol share their seeds).
    let hp = table()["rows"].as_array().unwrap().iter().find(|r| r["agent"] == "HP").unwrap();
    let (hp_rate, hp_actions) = (hp["success_rate"].as_f64().unwrap(), hp["mean_actions"].as_f64().unwrap());
    assert!(
        be_rate > hp_rate || be_actions < hp_actions,
        "BE {be_rate} / {be_actions} vs HP {hp_rate} / {hp_actions}"
    );
    for f in ["curve.csv", "curve.svg", "curve.png"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}
