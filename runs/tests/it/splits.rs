//! Training, validation and test (pose, start) pairs are disjoint by
//! construction: the protocols are drawn first and reserved in the env, and
//! every training, roll-in and held-out episode (`reset(seed)`) redraws a
//! reserved pair.

use hypodagger::task::Task;
use hypodagger::Env;
use hypodagger_runs::envs::clutter::task::ClutterTask;
use hypodagger_runs::envs::minesweeper::config::RunConfig;
use hypodagger_runs::envs::minesweeper::task::MineTask;
use std::collections::HashSet;

#[test]
fn table_demonstrations_never_start_on_a_test_trial() {
    let cfg = RunConfig::default_config();
    let env = hypodagger_runs::envs::minesweeper::board::env(&cfg).unwrap();
    let test: HashSet<_> = hypodagger_runs::envs::minesweeper::board::protocol(&cfg, &env)
        .iter()
        .map(|t| (t.pose_id, t.start))
        .collect();
    assert_eq!(test.len(), cfg.protocol.poses * cfg.protocol.starts, "distinct test pairs");
    assert_eq!(env.reserved(), &test);
    // Many more training seeds than the default 200 demonstrations.
    for i in 0..5000 {
        let pair = env.draw(hypodagger::seed::derive(cfg.seed, "train", i));
        assert!(!test.contains(&pair), "training seed {i} drew test pair {pair:?}");
    }
}

/// A mixture of boards (`demos.boards`): episodes are drawn on every board,
/// by a rule of the episode's index alone, and on a board that is also a
/// transfer board they never start on that board's test trials.
#[test]
fn a_mixture_of_boards_draws_on_each_and_never_on_its_test_trials() {
    use hypodagger::task::TableTask;
    use hypodagger_runs::envs::minesweeper::task::MineTable;
    let mut cfg = RunConfig::default_config();
    cfg.demos.boards = vec![[14, 14], [20, 12]];
    cfg.protocol.boards = vec![[14, 14]];
    cfg.protocol.budget_per_cell = Some(1.0);
    cfg.validate().unwrap();
    let task = MineTable(&cfg);
    assert_eq!(task.demo_boards(), 2);
    let mut transfer = task.transfer_env(0).unwrap();
    let test14: HashSet<_> = task
        .test_protocol(&mut transfer)
        .unwrap()
        .trials
        .iter()
        .map(|k| (k.detail["pose"].to_string(), k.detail["start"].to_string()))
        .collect();
    assert_eq!(test14.len(), 100);
    let mut envs: Vec<_> = (0..2).map(|k| task.make_demo_env(k).unwrap()).collect();
    let ids: HashSet<_> = hypodagger_runs::envs::minesweeper::board::protocol(&cfg, &transfer)
        .iter()
        .map(|t| (t.pose_id, t.start))
        .collect();
    assert_eq!(envs[0].reserved(), &ids, "the 14 x 14 demonstration board reserves its test trials");
    let mut main = task.make_env().unwrap();
    let mut per_board = [0usize; 3];
    for i in 0..3000 {
        let b = task.demo_board(i);
        assert_eq!(b, task.demo_board(i), "a function of the index");
        per_board[b.map_or(0, |k| k + 1)] += 1;
        let env = match b {
            None => &mut main,
            Some(k) => &mut envs[k],
        };
        task.start_demo(env, i).unwrap();
        let s = env.state();
        assert_eq!((s.rows(), s.cols()), [(10, 10), (14, 14), (20, 12)][b.map_or(0, |k| k + 1)]);
        if b == Some(0) {
            let pose = serde_json::to_value(env.table().pose(env.truth().pose_id)).unwrap().to_string();
            let start = serde_json::to_value(s.current()).unwrap().to_string();
            assert!(!test14.contains(&(pose, start)), "demonstration {i} starts on a 14 x 14 test trial");
        }
    }
    // Uniform over three boards: each within 5 standard deviations of 1000.
    for (k, &n) in per_board.iter().enumerate() {
        assert!(n.abs_diff(1000) < 130, "board {k}: {n} of 3000 episodes");
    }
    assert_eq!(envs[1].config().max_actions, 240, "the budget per cell of [board]");
}

#[test]
fn a_validation_table_plays_no_test_trial_and_trains_on_neither() {
    use hypodagger_runs::engine::config::Split;
    use hypodagger_runs::envs::minesweeper::board;
    let mut cfg = RunConfig::default_config();
    let pairs = |c: &RunConfig, env: &hypodagger_envs::minesweeper::Minesweeper| -> HashSet<_> {
        board::protocol(c, env).iter().map(|t| (t.pose_id, t.start)).collect()
    };
    let test = pairs(&cfg, &board::env(&cfg).unwrap());
    cfg.protocol.split = Split::Validation;
    let env = board::env(&cfg).unwrap();
    let validation = pairs(&cfg, &env);
    assert_eq!(validation.len(), cfg.protocol.poses * cfg.protocol.starts, "distinct validation pairs");
    assert!(test.is_disjoint(&validation), "{} shared pairs", test.intersection(&validation).count());
    let both: HashSet<_> = test.union(&validation).copied().collect();
    assert_eq!(env.reserved(), &both, "demonstrations start on neither split");
    for i in 0..5000 {
        let pair = env.draw(hypodagger::seed::derive(cfg.seed, "train", i));
        assert!(!both.contains(&pair), "training seed {i} drew protocol pair {pair:?}");
    }
    // On a transfer board the validation trials avoid that board's test trials.
    let mut big = cfg.clone();
    big.board.rows = 20;
    big.board.cols = 20;
    let benv = hypodagger_envs::minesweeper::Minesweeper::new(big.board.clone()).unwrap();
    let v20 = pairs(&big, &benv);
    big.protocol.split = Split::Test;
    assert!(v20.is_disjoint(&pairs(&big, &benv)));
}

#[test]
fn the_exhaustive_protocol_is_half_the_pairs_and_demonstrations_start_in_the_other() {
    let mut cfg = RunConfig::default_config();
    cfg.board.rows = 7;
    cfg.board.cols = 7;
    cfg.protocol.exhaustive = true;
    let env = hypodagger_runs::envs::minesweeper::board::env(&cfg).unwrap();
    let specs = hypodagger_runs::envs::minesweeper::board::protocol(&cfg, &env);
    let t = env.table();
    let total: usize = (0..t.len()).map(|p| 49 - t.footprint(p).len()).sum();
    let test: HashSet<_> = specs.iter().map(|x| (x.pose_id, x.start)).collect();
    assert_eq!((specs.len(), test.len()), (total / 2, total / 2), "half the pairs, distinct");
    assert_eq!(env.reserved(), &test);
    for x in &specs {
        assert!(!t.covers(x.pose_id, (x.start.row * 7 + x.start.col) as u32), "a safe start");
    }
    // Columns number the poses in order; rows the starts within a pose.
    for w in specs.windows(2) {
        let same = w[0].pose_id == w[1].pose_id;
        assert!(w[0].pose_id <= w[1].pose_id);
        assert_eq!(w[1].pose_index, w[0].pose_index + usize::from(!same));
        assert_eq!(w[1].start_index, if same { w[0].start_index + 1 } else { 0 });
    }
    for i in 0..5000 {
        let pair = env.draw(hypodagger::seed::derive(cfg.seed, "train", i));
        assert!(!test.contains(&pair), "training seed {i} drew test pair {pair:?}");
    }
    // Another base seed splits differently.
    cfg.seed += 1;
    let other: HashSet<_> = hypodagger_runs::envs::minesweeper::board::protocol(&cfg, &env)
        .iter()
        .map(|x| (x.pose_id, x.start))
        .collect();
    assert_ne!(other, test);
}

#[test]
fn dagger_roll_ins_validation_and_test_are_disjoint() {
    let mut cfg = hypodagger_runs::envs::default_dagger();
    cfg.validation.poses = 20;
    cfg.validation.starts = 10;
    let kit = MineTask::new(&cfg);
    let mut env = kit.make_env().unwrap();
    let (test, validation) = kit.trials(&env).unwrap();
    let t: HashSet<_> = test.iter().map(|x| (x.pose_id, x.start)).collect();
    let v: HashSet<_> = validation.iter().map(|x| (x.pose_id, x.start)).collect();
    assert_eq!((t.len(), v.len()), (test.len(), validation.len()), "no repeats within a split");
    assert!(t.is_disjoint(&v), "validation shares {} pairs with test", t.intersection(&v).count());
    for i in 0..5000u64 {
        env.reset(i);
        let s = env.state();
        let pose = env.truth().pose_id;
        assert!(!t.contains(&(pose, s.current())) && !v.contains(&(pose, s.current())), "seed {i}");
    }
}

#[test]
fn a_protocol_too_large_for_the_board_is_bad_input() {
    let text = "name = \"tiny\"\n[board]\nrows = 4\ncols = 4\n[protocol]\nposes = 10\nstarts = 10\n";
    let cfg = RunConfig::parse(text, "t").unwrap();
    let e = hypodagger_runs::envs::minesweeper::board::env(&cfg).unwrap_err().to_string();
    assert!(e.contains("keep at least half for training"), "{e}");
}

#[test]
fn clutter_protocol_scenes_are_never_training_scenes() {
    // Training and roll-in scenes are `reset(s)`: placement and layout from
    // the same seed. Protocol scenes pair seeds of their own streams.
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/dagger-clutter.toml")).unwrap();
    let cfg = hypodagger_runs::envs::parse_dagger(&text, "dagger-clutter").unwrap();
    let (test, validation) = ClutterTask::new(&cfg).pairs();
    assert_eq!(test.len(), cfg.protocol.poses * cfg.protocol.starts);
    let t: HashSet<_> = test.iter().collect();
    let v: HashSet<_> = validation.iter().collect();
    assert_eq!((t.len(), v.len()), (test.len(), validation.len()));
    assert!(t.is_disjoint(&v));
    assert!(test.iter().chain(&validation).all(|(p, l)| p != l), "a protocol scene is a reset(s) scene");
}
