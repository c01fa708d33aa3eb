//! End to end: the clutter table on its default config with a smaller
//! protocol (5 target placements x 4 heaps, 16 demonstrations: the default
//! 10 x 10 with 40 takes about 9 minutes on one core), and the hypothesis set
//! and the oracle on the default scenes.

use crate::util;
use std::sync::OnceLock;

const TRIALS: u64 = 20;

/// The clutter table, run once for this file.
fn table() -> &'static serde_json::Value {
    static T: OnceLock<serde_json::Value> = OnceLock::new();
    T.get_or_init(|| {
        let dir = util::tmp("e2e-clutter");
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/clutter.toml"))
            .unwrap()
            .replace("placements = 10\nlayouts = 10", "placements = 5\nlayouts = 4")
            .replace("episodes = 40", "episodes = 16");
        let v = util::table_json(&dir, &text, &["--env", "clutter"]);
        std::fs::remove_dir_all(dir).unwrap();
        v
    })
}

#[test]
fn clutter_table_oracle_beats_the_heuristic_and_rows_add_up() {
    let v = table();
    let row = |a: &str| v["rows"].as_array().unwrap().iter().find(|r| r["agent"] == a).unwrap().clone();
    let (oracle, hp) = (row("oracle"), row("HP"));
    assert_eq!(oracle["trials"], TRIALS);
    // The clairvoyant oracle finds more targets than the heuristic on the same scenes, and
    // every trial that did not succeed has a failure reason; a row's events are its trials'.
    let wins = oracle["successes"].as_u64().unwrap();
    assert!(wins > hp["successes"].as_u64().unwrap(), "oracle {wins}/100 vs HP {}", hp["successes"]);
    for r in v["rows"].as_array().unwrap() {
        let fails: u64 =
            r["failures_by_reason"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
        assert_eq!(fails + r["successes"].as_u64().unwrap(), r["trials"].as_u64().unwrap(), "{}", r["agent"]);
        let event = |k: &str| r["events"][k].as_u64().unwrap_or(0);
        assert!(event("grasps-failed") <= event("grasps"), "{}", r["agent"]);
        for k in ["grasps", "off-table"] {
            let from_trials: u64 = v["trials"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|t| t["agent"] == r["agent"])
                .map(|t| t["events"][k].as_u64().unwrap_or(0))
                .sum();
            assert_eq!(from_trials, event(k), "{} {k}", r["agent"]);
        }
    }
    // Every trial is one of the scenes, the same for every agent.
    let trials = v["trials"].as_array().unwrap();
    for a in ["BE", "B8", "HP", "oracle", "info-gain"] {
        let mut keys: Vec<(u64, u64)> = trials
            .iter()
            .filter(|t| t["agent"] == a)
            .map(|t| (t["placement_seed"].as_u64().unwrap(), t["layout_seed"].as_u64().unwrap()))
            .collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len() as u64, TRIALS, "{a}");
    }
}

/// DAgger on clutter, small: two rounds on one seed. Whether it beats BC or
/// the heuristic is a question for many seeds (`runs/sweeps/dagger-clutter.toml`);
/// here: the loop runs in the physics env, BC is matched on labels, the
/// curves are consistent and the selected round is chosen on validation.
#[test]
fn dagger_on_clutter_runs_matched_against_bc() {
    let dir = util::tmp("e2e-dagger-clutter");
    let mut text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/dagger-clutter.toml")).unwrap();
    // Each setting must be found, or the test would silently run the full config.
    for (from, to) in [
        ("rounds = 4", "rounds = 2"),
        ("episodes_per_round = 12", "episodes_per_round = 4"),
        ("poses = 5\nstarts = 10", "poses = 3\nstarts = 2"),
        ("poses = 4\nstarts = 3", "poses = 2\nstarts = 2"),
    ] {
        assert!(text.contains(from), "dagger-clutter.toml no longer says {from:?}");
        text = text.replacen(from, to, 1);
    }
    assert!(text.contains("\nseeds = [1]\n"), "one run per config");
    let cfg = dir.join("cfg.toml");
    std::fs::write(&cfg, &text).unwrap();
    let out = dir.join("run");
    let code =
        util::run(&["dagger", "--quiet", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("curve.json")).unwrap()).unwrap();
    assert_eq!(json["splits"]["test_trials"], 6);
    let runs = json["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4, "2 learners x DAgger and BC");
    for learner in ["BE-SVM", "B8-SVM"] {
        let curve = |m: &str| {
            runs.iter().find(|r| r["learner"] == learner && r["method"] == m).unwrap()["curve"]
                .as_array()
                .unwrap()
                .clone()
        };
        let (d, b) = (curve("dagger"), curve("bc"));
        assert_eq!((d.len(), b.len()), (2, 2), "{learner}");
        for (x, y) in d.iter().zip(&b) {
            assert_eq!(x["labels_total"], y["labels_total"], "{learner}: BC matched on labels");
            for r in [x, y] {
                let e = &r["eval"];
                assert_eq!(e["trials"], 6);
                let fails: u64 =
                    e["failures"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
                assert_eq!(fails + e["successes"].as_u64().unwrap(), 6);
            }
        }
        assert!(d[1]["labels_total"].as_u64() > d[0]["labels_total"].as_u64(), "round 1 adds labels");
    }
    for f in ["curve.csv", "curve.svg", "curve.png", "models/BE-SVM-seed1.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Over 200 random scenes, each with the target fully hidden (the env keeps
/// only such layouts): unless perception declared a target (wrongly), the
/// true pose, snapped to the grid, is among the hypotheses it leaves.
#[test]
fn the_true_pose_survives_every_fully_hidden_start() {
    use hypodagger::{Env, HypothesisSet};
    use hypodagger_envs::clutter::{Clutter, ClutterConfig};
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    let mut declared = 0;
    for seed in 0..200u64 {
        env.reset(seed);
        assert_eq!(env.truth().target_pixels, 0, "seed {seed}: the target is hidden");
        let p = env.true_pose().expect("the target is on the table");
        let s = env.state();
        if s.hypotheses.recognised {
            // A fragment of something else taken for the target with confidence: the
            // episode ends in `wrong-target` at once (the set is that one estimate).
            declared += 1;
            continue;
        }
        assert!(s.hypotheses.contains(p), "seed {seed}: true pose {p:?} dropped");
        assert!(s.hypotheses.len() > 1, "seed {seed}");
    }
    // The check is not vacuous: most hidden starts leave the set open.
    assert!(declared <= 20, "{declared} of 200 hidden starts declared a target");
}

/// With the target in plain view (four objects spread apart, no hiding), the oracle
/// ends the episode in success within one action — unless the classifier names
/// the keys something else, which perception cannot overrule: measured 25 of 27
/// such scenes declared at the start on seeds 0..60; the test asks for 80%.
#[test]
fn a_target_in_plain_view_is_found_within_one_step() {
    use hypodagger::Env;
    use hypodagger_envs::clutter::env::Success;
    use hypodagger_envs::clutter::{Clutter, ClutterConfig};
    let mut cfg = ClutterConfig::default();
    cfg.scene.require_hidden = false;
    cfg.scene.layout = hypodagger_envs::clutter::scene::Layout::Spread;
    cfg.scene.objects = hypodagger_envs::clutter::scene::Count::Exactly(4);
    // The scenes a reset shows (the same in both modes; a retrieval at the
    // reset would carry the keys off before the count, so it is made without).
    cfg.success = Success::Declare;
    let mut screen = Clutter::new(cfg.clone()).unwrap();
    // Retrieved (grasped and carried out of the bin), or, the weaker option, declared.
    for success in [Success::Retrieve, Success::Declare] {
        cfg.success = success;
        let mut env = Clutter::new(cfg.clone()).unwrap();
        let mut oracle = hypodagger_experts::clutter::by_name("oracle", &env).unwrap();
        let (mut tried, mut found) = (0, 0);
        for seed in 0..60u64 {
            screen.reset(seed);
            // In plain view: at least 30 of the keys' pixels show (about half of
            // the 60 an unoccluded view gives at these distances; with fewer, the
            // 8 mm or so above the table's band leaves the classifier a dozen
            // points).
            if screen.truth().target_pixels < 30 {
                continue;
            }
            env.reset(seed);
            tried += 1;
            let mut steps = 0;
            while env.outcome().is_none() && steps < 1 {
                let hypodagger::Decision::Act(a) = hypodagger::policy::query(oracle.as_mut(), &env) else {
                    break;
                };
                env.step(a).unwrap();
                steps += 1;
            }
            found += usize::from(env.outcome() == Some(hypodagger::Outcome::Success));
        }
        assert!(tried >= 10, "{success:?}: only {tried} scenes had the target in plain view");
        assert!(
            found * 5 >= tried * 4,
            "{success:?}: found within one step in {found} of {tried} plain-view scenes"
        );
    }
}

/// The oracle's prices (what graded BE and B8 samples read) say what its
/// look-ahead saw: its own choice is the cheapest, and stepping the env with
/// a priced action that does not reach the target's recognition shows the
/// target's pixels the price promised (the env's physics is the oracle's).
/// The belief-only look-ahead's model: a pick's predicted image differs
/// from the image only on the picked cluster's pixels, none of them nearer.
/// A push makes no pixel outside every cluster farther (it only draws
/// objects there), and the only other clusters it clears lie ahead of the
/// pushed one. Its choice is its best score, and some action uncovers poses.
#[test]
fn the_lookahead_predicts_from_what_the_camera_sees() {
    use hypodagger::Env;
    use hypodagger_envs::clutter::{Clutter, ClutterAction, ClutterConfig};
    use hypodagger_experts::clutter::Lookahead;
    use std::cmp::Ordering::{Greater, Less};
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    let look = Lookahead::new(&env);
    let (mut swept, mut uncovering) = (0, 0);
    for seed in 0..3u64 {
        env.reset(seed);
        let s = env.state();
        let p = &s.percept;
        let mut cluster = vec![usize::MAX; s.depth.len()];
        for (c, pts) in p.clusters.iter().enumerate() {
            for &i in pts {
                cluster[p.points[i].pixel] = c;
            }
        }
        let scores = look.scores(s);
        for &(a, _) in &scores {
            let after = look.predict(s, &a);
            for (pix, (&now, &then)) in s.depth.iter().zip(&after).enumerate() {
                let c = cluster[pix];
                match a.primitive.direction() {
                    None if c == a.detection => {
                        assert!(then.partial_cmp(&now) != Some(Less), "seed {seed}: a pick drew pixel {pix}")
                    }
                    None => {
                        assert!(then.to_bits() == now.to_bits(), "seed {seed}: a pick changed pixel {pix}")
                    }
                    Some(_) if c == usize::MAX => {
                        assert!(
                            then.partial_cmp(&now) != Some(Greater),
                            "seed {seed}: {a:?} cleared pixel {pix}"
                        )
                    }
                    Some((ux, uz)) if c != a.detection && then.partial_cmp(&now) == Some(Greater) => {
                        let front = |k: usize| {
                            let along = |&i: &usize| p.points[i].p.x * ux + p.points[i].p.z * uz;
                            p.clusters[k].iter().map(along).fold(f32::NEG_INFINITY, f32::max)
                        };
                        let (ahead, lead) = (front(c), front(a.detection));
                        assert!(ahead >= lead, "seed {seed}: {a:?} cleared detection {c}, behind it");
                        swept += 1;
                    }
                    Some(_) => {}
                }
            }
        }
        let best = scores.iter().map(|c| c.1).fold(f64::NEG_INFINITY, f64::max);
        let chosen: ClutterAction = look.choose(s).unwrap();
        assert_eq!(scores.iter().find(|c| c.0 == chosen).map(|c| c.1), Some(best), "seed {seed}");
        uncovering += usize::from(best > 0.0);
    }
    assert!(swept >= 1, "no push carried another object along in 3 scenes");
    assert!(uncovering >= 1, "no action uncovered a pose in 3 scenes");
}

/// The `lookahead` features are the look-ahead expert's scores as a learner
/// reads them: they only append to the other features (which stay the
/// same); the first reads 1 on the expert's choice and its score over the
/// best on every candidate, so at most 1; the second is a share of the
/// hypothesis set, and an action and its other arm's twin read the same.
#[test]
fn the_lookahead_features_are_the_experts_scores() {
    use hypodagger::{Env, HypothesisSet, LocalActionSpace, Scope};
    use hypodagger_envs::clutter::actions::{ClutterActions, ClutterFeatures};
    use hypodagger_envs::clutter::lookahead::HeapModel;
    use hypodagger_envs::clutter::{Clutter, ClutterConfig};
    use hypodagger_experts::clutter::Lookahead;
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    let look = Lookahead::new(&env);
    let model = HeapModel::new(&env.cfg).unwrap();
    let off = ClutterActions::new(ClutterFeatures::default(), model.clone());
    let on = ClutterActions::new(ClutterFeatures { lookahead: true, ..ClutterFeatures::default() }, model);
    assert_eq!(on.candidate_dim(), off.candidate_dim() + 2);
    let (d0, d1) = (off.candidate_dim(), on.candidate_dim());
    let mut uncovering = 0;
    for seed in 0..3u64 {
        env.reset(seed);
        let s = env.state();
        let (mut a0, mut f0, mut a1, mut f1) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        off.candidates(s, Scope::Global, &mut a0, &mut f0);
        on.candidates(s, Scope::Global, &mut a1, &mut f1);
        assert_eq!(a0, a1, "seed {seed}");
        let scores = look.scores(s);
        let best = scores.iter().map(|c| c.1).fold(0.0, f64::max);
        let chosen = look.choose(s).unwrap();
        for (j, a) in a1.iter().enumerate() {
            let (old, new) = (&f0[j * d0..(j + 1) * d0], &f1[j * d1..(j + 1) * d1]);
            assert_eq!(old, &new[..d0], "seed {seed}: {a:?}'s other features changed");
            let (rel, share) = (new[d0], new[d0 + 1]);
            // The expert scores one arm's of each; its twin's is the same.
            let score = scores.iter().find(|c| c.0.detection == a.detection && c.0.primitive == a.primitive);
            let score = score.expect("the expert scores every object and primitive").1;
            let want = if best > 0.0 { score / best } else { 0.0 };
            assert!((rel - want).abs() < 1e-12, "seed {seed}: {a:?} reads {rel}, the expert {want}");
            assert!((0.0..=1.0).contains(&rel) && (0.0..=1.0).contains(&share), "seed {seed}: {a:?}");
            assert!(share * s.hypotheses.len() as f64 >= score - 1e-9, "seed {seed}: {a:?}'s share");
            if *a == chosen && best > 0.0 {
                assert_eq!(rel, 1.0, "seed {seed}: the expert's choice");
            }
        }
        uncovering += usize::from(best > 0.0);
    }
    assert!(uncovering >= 1, "no action uncovered a pose in 3 scenes: the test compared zeros");
}

/// The target-blind reference reads the clutter's truth but not the
/// target's: moving the target's true pose (to a far corner, off the heap)
/// leaves every score it gives the same, where the oracle's change. Its
/// choice is its best score, and some action uncovers poses.
#[test]
fn the_target_blind_reference_never_reads_where_the_target_is() {
    use hypodagger::Env;
    use hypodagger_envs::clutter::{Clutter, ClutterConfig};
    use hypodagger_experts::clutter::{Oracle, TargetBlind};
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    let (blind, oracle) = (TargetBlind::new(&env), Oracle::new(&env));
    let (mut oracle_moved, mut uncovering) = (0, 0);
    for seed in 0..3u64 {
        env.reset(seed);
        let (s, truth) = (env.state(), env.truth());
        let mut elsewhere = truth.clone();
        let t = elsewhere.snapshot.target;
        elsewhere.snapshot.objects[t].translation = [0.05, 0.01, 0.55];
        let scores = blind.scores(s, truth);
        assert_eq!(scores, blind.scores(s, &elsewhere), "seed {seed}: the target's pose changed a score");
        oracle_moved += usize::from(oracle.scores(s, truth) != oracle.scores(s, &elsewhere));
        let best = scores.iter().map(|c| c.1).max().unwrap();
        let chosen = blind.choose(s, truth).unwrap();
        let of = |a| scores.iter().find(|c| c.0 == a).map(|c| c.1);
        assert_eq!(of(chosen), Some(best), "seed {seed}: the choice is the best score");
        uncovering += usize::from(best > 0);
    }
    assert!(oracle_moved >= 1, "the oracle never read the target's pose: the test moved nothing");
    assert!(uncovering >= 1, "no action uncovered a pose in 3 scenes");
}

#[test]
fn the_oracles_prices_are_its_choice_and_what_the_camera_then_sees() {
    use hypodagger::policy::{query, query_costs, query_intervene_priced, query_priced};
    use hypodagger::{Decision, Env};
    use hypodagger_envs::clutter::ClutterAction;
    use hypodagger_envs::clutter::{Clutter, ClutterConfig};
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    let mut oracle = hypodagger_experts::clutter::by_name("oracle", &env).unwrap();
    let (mut states, mut checked, mut revealing) = (0, 0, 0);
    for seed in 0..6u64 {
        env.reset(seed);
        for _ in 0..3 {
            if env.outcome().is_some() {
                break;
            }
            let costs = query_costs(oracle.as_mut(), &env).expect("the oracle prices actions");
            let Decision::Act(chosen) = query(oracle.as_mut(), &env) else { break };
            states += 1;
            // Asked as one query (graded labels, AggreVaTe), the oracle
            // searches once and answers what the two queries answer.
            if states <= 2 {
                let (d, priced) = query_priced(oracle.as_mut(), &env, true);
                assert_eq!((d, priced.as_deref()), (Decision::Act(chosen), Some(&costs[..])), "seed {seed}");
                assert_eq!(query_priced(oracle.as_mut(), &env, false), (Decision::Act(chosen), None));
                // So does a takeover (HG-DAgger): let through where the learner
                // proposes the oracle's own action, else its action and prices.
                let other = env.state().feasible.iter().copied().find(|&a| a != chosen);
                let with = |p: Option<ClutterAction>| p.map_or(Decision::NoAction, Decision::Act);
                assert_eq!(query_intervene_priced(oracle.as_mut(), &env, &Decision::Act(chosen), true), None);
                let taken = query_intervene_priced(oracle.as_mut(), &env, &with(other), true);
                assert_eq!(taken, Some((Decision::Act(chosen), Some(costs.clone()))), "seed {seed}");
            }
            let best = costs.iter().map(|c| c.1).fold(f64::INFINITY, f64::min);
            let first = costs.iter().find(|c| c.1 == best).unwrap().0;
            assert_eq!(first, chosen, "seed {seed}: the choice is the cheapest price");
            let (a, q) = costs[(seed as usize) % costs.len()];
            let now = env.truth().target_pixels as f64;
            env.step(a).unwrap();
            // Below a million pixels: the target is then not recognised, so
            // nothing was retrieved, and the price is the pixels alone.
            if q > -500_000.0 {
                let seen = env.truth().target_pixels as f64;
                assert!((now - seen - q).abs() < 1e-3, "seed {seed}: priced {q}, saw {seen} after {now}");
                checked += 1;
                revealing += usize::from(seen > now);
            }
        }
    }
    assert!(states >= 10 && checked >= 5, "{states} states, {checked} prices checked");
    assert!(revealing >= 1, "no priced action revealed anything in {checked}");
}
