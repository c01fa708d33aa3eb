use super::*;
use proptest::prelude::*;

fn env(rows: usize, cols: usize, rotations: Vec<u32>) -> Minesweeper {
    Minesweeper::new(MinesweeperConfig { rows, cols, rotations, ..Default::default() }).unwrap()
}

/// Every pose of the table consistent with every opened cell, enumerated from scratch.
fn brute_force(env: &Minesweeper) -> Vec<u32> {
    let t = env.table();
    let s = env.state();
    (0..t.len() as u32)
        .filter(|&id| {
            (0..s.opened().len()).all(|i| match s.opened().as_slice()[i] {
                None => true,
                Some(n) => t.outcome(id as usize, s.opened().cell(i)) == n as usize,
            })
        })
        .collect()
}

#[test]
fn reset_opens_a_safe_start() {
    let mut e = env(10, 10, vec![0, 90]);
    for seed in 0..50 {
        e.reset(seed);
        let s = e.state();
        assert!(s.is_open(s.current()));
        assert!(!e.truth().mines[s.current()]);
        assert_eq!(e.actions_taken(), 0);
    }
}

#[test]
fn off_board_and_open_far_cells_are_errors() {
    let mut e = env(10, 10, vec![0]);
    e.reset_to(0, Cell::new(9, 9)).unwrap();
    assert!(matches!(e.step(Cell::new(10, 9)), Err(EnvError::IllegalAction { .. })));
    assert!(e.step(Cell::new(9, 9)).is_err(), "the current cell is open and not a neighbour");
    let mut legal = Vec::new();
    e.legal_actions(&mut legal);
    assert!(legal.iter().all(|&c| e.state().is_legal(c)));
    assert_eq!(legal.iter().filter(|&&c| e.state().is_local(c)).count(), 3);
}

#[test]
fn mine_ends_the_episode() {
    let mut e = env(10, 10, vec![0]);
    // H at (3,3): its centre (4,4) is a mine; open it through the global set.
    let id = e.table().id_of(Pose { row: 3, col: 3, rotation: 0 }, e.shape()).unwrap();
    e.reset_to(id, Cell::new(0, 0)).unwrap();
    let s = e.step(Cell::new(4, 4)).unwrap();
    assert!(s.terminated);
    assert_eq!(s.outcome, Some(Outcome::Failure(FailureReason::Mine)));
    assert_eq!(e.step(Cell::new(0, 1)), Err(EnvError::EpisodeOver));
    assert!(e.reset_to(id, Cell::new(4, 4)).is_err(), "a mine is no start");
}

#[test]
fn re_entering_costs_an_action_and_reveals_nothing() {
    let mut e = env(10, 10, vec![0, 90]);
    e.reset_to(e.table().len() - 1, Cell::new(0, 0)).unwrap();
    let n0 = e.state().hypotheses().len();
    e.step(Cell::new(0, 1)).unwrap();
    let n1 = e.state().hypotheses().len();
    e.step(Cell::new(0, 0)).unwrap();
    assert_eq!(e.actions_taken(), 2);
    assert!(e.last_opened().is_none());
    assert_eq!(e.state().hypotheses().len(), n1);
    assert!(n1 <= n0);
}

#[test]
fn budget_truncates() {
    let mut e = Minesweeper::new(MinesweeperConfig { max_actions: 3, ..Default::default() }).unwrap();
    e.reset_to(e.table().len() - 1, Cell::new(0, 0)).unwrap();
    let mut last = None;
    for a in [Cell::new(0, 1), Cell::new(0, 0), Cell::new(0, 1)] {
        last = Some(e.step(a).unwrap());
    }
    let last = last.unwrap();
    if e.state().hypotheses().len() > 1 {
        assert!(last.truncated);
        assert_eq!(last.outcome, Some(Outcome::Failure(FailureReason::Budget)));
    }
}

#[test]
fn config_errors_name_the_field() {
    let bad = |f: fn(&mut MinesweeperConfig)| {
        let mut c = MinesweeperConfig::default();
        f(&mut c);
        c.validate().unwrap_err()
    };
    assert!(bad(|c| c.rows = 2).contains("smaller than the shape"));
    assert!(bad(|c| c.shape = vec![]).contains("board.shape is empty"));
    assert!(bad(|c| c.shape = vec!["##".into(), "#".into()]).contains("ragged"));
    assert!(bad(|c| c.rotations = vec![45]).contains("45"));
    assert!(bad(|c| c.max_actions = 0).contains("max_actions"));
}

fn random_history(e: &mut Minesweeper, seed: u64, choices: &[u16], global: bool) -> Vec<usize> {
    e.reset(seed);
    play(e, choices, global)
}

/// Play on from where the episode is; the set's sizes along the way.
fn play(e: &mut Minesweeper, choices: &[u16], global: bool) -> Vec<usize> {
    let mut sizes = vec![e.state().hypotheses().len()];
    let mut legal = Vec::new();
    for &ch in choices {
        if e.outcome().is_some() {
            break;
        }
        legal.clear();
        if global {
            e.legal_actions(&mut legal);
        } else {
            legal.extend(e.state().local_actions().map(|(_, c)| c));
        }
        let a = legal[ch as usize % legal.len()];
        e.step(a).unwrap();
        sizes.push(e.state().hypotheses().len());
    }
    sizes
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn true_pose_kept_set_shrinks_and_equals_brute_force(
        seed in any::<u64>(),
        n in 6usize..14,
        rot in prop_oneof![Just(vec![0u32]), Just(vec![0, 90]), Just(vec![0, 90, 180, 270])],
        global in any::<bool>(),
        choices in proptest::collection::vec(any::<u16>(), 1..40),
    ) {
        let mut e = env(n, n, rot);
        // A first episode on the same env, so the second starts from a reset
        // set (stale stamps of every kind) rather than a fresh one; the
        // pyramid kept from the start of it or from its middle.
        let (first, then) = choices.split_at(choices.len() / 2);
        e.keep_pyramid(seed % 2 == 0);
        random_history(&mut e, seed ^ 1, first, !global);
        e.keep_pyramid(true);
        play(&mut e, then, !global);
        let sizes = random_history(&mut e, seed, &choices, global);
        prop_assert!(sizes.windows(2).all(|w| w[1] <= w[0]), "set grew: {sizes:?}");
        let h = e.state().hypotheses();
        if e.outcome() != Some(Outcome::Failure(FailureReason::Mine)) {
            prop_assert!(h.contains(e.truth().pose_id), "true pose removed");
            let brute = brute_force(&e);
            prop_assert_eq!(h.alive(), brute.as_slice());
        } else {
            prop_assert!(h.contains(e.truth().pose_id));
        }
        // Coverage equals the footprints of the alive poses.
        let mut cov = vec![0u32; n * n];
        for &id in h.alive() {
            for &f in h.table().footprint(id as usize) { cov[f as usize] += 1; }
        }
        prop_assert_eq!(h.coverage().as_slice(), cov.as_slice());
        // The pyramid kept incrementally through both episodes equals one
        // rebuilt from scratch from those footprints, at every level and
        // above the top one.
        let rebuilt = hypodagger::features::build_pyramid(&Grid::from_vec(n, n, cov.clone()).unwrap(), 6);
        for (l, level) in rebuilt.iter().enumerate() {
            for i in 0..level.len() {
                let (br, bc) = (i / level.cols(), i % level.cols());
                prop_assert_eq!(h.block_cover(l as u32 + 1, br, bc), level.as_slice()[i], "level {} block {:?}", l + 1, (br, bc));
            }
        }
        prop_assert!(h.keeps_pyramid());
        prop_assert_eq!(h.cover_total(), cov.iter().map(|&c| u64::from(c)).sum::<u64>());
        // The memory: every action and the start is one visit.
        let visits: u32 = (0..n * n).map(|i| e.state().visits(Cell::new(i / n, i % n))).sum();
        prop_assert_eq!(visits as usize, e.actions_taken() + 1);
        prop_assert!(e.state().since_shrink() <= e.actions_taken());
        // The per-cell histograms read from the poses near each cell equal
        // the whole-board pass over the set.
        let mut hist = Vec::new();
        h.outcome_histograms(&mut hist);
        for (i, want) in hist.iter().enumerate() {
            prop_assert_eq!(&h.outcome_histogram(Cell::new(i / n, i % n)), want, "cell {}", i);
        }
        // Local templates equal the whole-board maps', bit for bit, for every
        // channel.
        let f = hypodagger::features::TemplateFeaturizer {
            size: 3,
            padding: 0.25,
            mine_probability: true,
            opened: true,
            distance_delta: true,
            log_distance: true,
            pyramid: 5,
            visits: true,
            since_shrink: true,
        };
        let acts = MineActions::new(f.clone());
        for i in 0..n * n {
            let at = Cell::new(i / n, i % n);
            let (mut local, mut whole) = (Vec::new(), Vec::new());
            acts.local_template(e.state(), at, &mut local);
            acts.with_maps(e.state(), |m| f.extract(m, at, at, &mut whole));
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&local), bits(&whole), "cell {:?}", at);
        }
    }
}
