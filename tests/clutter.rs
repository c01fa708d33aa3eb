//! End to end: the clutter table on its default config (10 target placements
//! x 10 clutter layouts).

#[test]
fn clutter_table_oracle_succeeds_and_the_heuristic_needs_more_actions() {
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
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap();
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
    std::fs::remove_dir_all(dir).unwrap();
}
