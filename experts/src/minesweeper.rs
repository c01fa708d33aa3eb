//! Experts for the modified minesweeper.

use hypodagger::features::inverse_distance_at;
use hypodagger::grid::{Cell, Grid};
use hypodagger::{Decision, Expert, HypothesisSet};
use hypodagger_envs::minesweeper::{MineState, MineTruth, Minesweeper};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// The expert names a config may use.
pub const EXPERT_NAMES: [&str; 4] = ["info-gain", "oracle", "heuristic", "optimal"];

/// The experts that price every action ([`hypodagger::Expert::cost_to_go`]),
/// which cost-sensitive learners (AggreVaTe) need.
pub const COST_EXPERTS: [&str; 1] = ["optimal"];

/// Build an expert by name; `seed` drives the heuristic player's tie-breaks
/// (`optimal` with the default settings: see [`by_name_with`]).
pub fn by_name(name: &str, seed: u64) -> Option<Box<dyn Expert<Minesweeper> + Send>> {
    by_name_with(name, seed, &Default::default())
}

/// [`by_name`] with the `optimal` expert's settings.
pub fn by_name_with(
    name: &str,
    seed: u64,
    optimal: &crate::optimal::OptimalConfig,
) -> Option<Box<dyn Expert<Minesweeper> + Send>> {
    match name {
        "info-gain" => Some(Box::new(InfoGain::default())),
        "oracle" => Some(Box::new(Oracle::default())),
        "heuristic" => Some(Box::new(Heuristic::new(seed))),
        "optimal" => Some(Box::new(crate::optimal::Optimal::new(optimal.clone()))),
        _ => None,
    }
}

/// Shannon entropy (nats) of a histogram.
fn entropy(h: &[u32; 10]) -> f64 {
    let n: u32 = h.iter().sum();
    if n == 0 {
        return 0.0;
    }
    let n = f64::from(n);
    h.iter()
        .filter(|&&k| k > 0)
        .map(|&k| {
            let p = f64::from(k) / n;
            -p * p.ln()
        })
        .sum()
}

/// Breadth-first search over 8-connected cells where `walkable` holds, from
/// a start, expanded one cell at a time on demand so a caller that stops at
/// the first level holding what it looks for pays for those levels only.
/// The scratch is kept between calls and cleared by epoch stamps.
#[derive(Default, Clone)]
struct Bfs {
    epoch: u32,
    seen: Vec<u32>,
    dist: Vec<u32>,
    parent: Vec<u32>,
    /// Every reached cell in BFS order; `queue[..head]` are the expanded ones.
    queue: Vec<u32>,
    head: usize,
}

impl Bfs {
    fn start(&mut self, cells: usize, start: usize) {
        if self.seen.len() != cells {
            *self =
                Bfs { seen: vec![0; cells], dist: vec![0; cells], parent: vec![0; cells], ..Bfs::default() };
        }
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.seen.fill(0);
            self.epoch = 1;
        }
        self.queue.clear();
        self.head = 0;
        self.seen[start] = self.epoch;
        self.dist[start] = 0;
        self.queue.push(start as u32);
    }

    /// Distance from the start; `u32::MAX` for a cell not reached (yet).
    fn dist(&self, i: usize) -> u32 {
        if self.seen[i] == self.epoch {
            self.dist[i]
        } else {
            u32::MAX
        }
    }

    /// The next cell in BFS order (its walkable neighbours are queued).
    fn next(&mut self, grid: &Grid<Option<u8>>, walkable: impl Fn(usize) -> bool) -> Option<usize> {
        let i = *self.queue.get(self.head)? as usize;
        self.head += 1;
        for (_, nb) in grid.neighbours(grid.cell(i)) {
            let j = grid.index(nb);
            if self.seen[j] != self.epoch && walkable(j) {
                self.seen[j] = self.epoch;
                self.dist[j] = self.dist[i] + 1;
                self.parent[j] = i as u32;
                self.queue.push(j as u32);
            }
        }
        Some(i)
    }

    /// The first step from the start on the BFS path to reached cell `t`.
    fn first_step(&self, t: usize) -> usize {
        let mut i = t;
        while self.dist[i] > 1 {
            i = self.parent[i] as usize;
        }
        i
    }
}

/// Per-cell values computed on first use in a decision, cleared by epoch.
#[derive(Default, Clone)]
struct Lazy<T> {
    epoch: u32,
    mark: Vec<u32>,
    value: Vec<T>,
}

impl<T: Copy + Default> Lazy<T> {
    fn start(&mut self, cells: usize) {
        if self.mark.len() != cells {
            *self = Lazy { epoch: 0, mark: vec![0; cells], value: vec![T::default(); cells] };
        }
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.mark.fill(0);
            self.epoch = 1;
        }
    }

    fn get(&mut self, i: usize, f: impl FnOnce() -> T) -> T {
        if self.mark[i] != self.epoch {
            self.mark[i] = self.epoch;
            self.value[i] = f();
        }
        self.value[i]
    }
}

/// The belief-only information-gain expert.
///
/// Among neighbours that no hypothesis marks as a mine, open the one whose
/// revealed number has the highest entropy over the hypothesis set. If none is
/// informative, step along a shortest path over such safe cells towards the
/// nearest safe informative cell (highest entropy among the nearest, then the
/// lowest cell index). If no safe informative cell can be reached, open the
/// reachable informative cell least likely to be a mine (then nearest, then
/// highest entropy); as a last resort the least likely neighbour.
///
/// A decision reads the cells its search reaches: the search stops after the
/// nearest level holding a safe informative cell, and a cell's entropy comes
/// from the poses near it ([`MineHypotheses::outcome_histogram`]).
///
/// [`MineHypotheses::outcome_histogram`]: hypodagger_envs::minesweeper::MineHypotheses::outcome_histogram
#[derive(Default, Clone)]
pub struct InfoGain {
    bfs: Bfs,
    ent: Lazy<f64>,
}

impl InfoGain {
    pub fn choose(&mut self, s: &MineState) -> Cell {
        let h = s.hypotheses();
        let opened = s.opened();
        let cells = opened.len();
        let n_h = h.len() as f64;
        let cov = |i: usize| h.cover(i);
        self.ent.start(cells);
        let ent = &mut self.ent;
        // The entropy of an unopened informative cell; `None` for the others.
        let mut informative = |i: usize| {
            let e = opened.as_slice()[i]
                .is_none()
                .then(|| ent.get(i, || entropy(&h.outcome_histogram(opened.cell(i)))));
            e.filter(|&e| e > 1e-12)
        };

        // Phase 1: nearest safe informative cell over safe cells.
        let bfs = &mut self.bfs;
        bfs.start(cells, opened.index(s.current()));
        let mut best: Option<(u32, f64, usize)> = None;
        while let Some(i) = bfs.next(opened, |j| cov(j) == 0) {
            let d = bfs.dist(i);
            if let Some((bd, _, _)) = best {
                if d > bd {
                    break;
                }
            }
            if let Some(e) = informative(i).filter(|_| d > 0) {
                let better = match best {
                    None => true,
                    Some((_, be, bi)) => e > be + 1e-12 || ((e - be).abs() <= 1e-12 && i < bi),
                };
                if better {
                    best = Some((d, e, i));
                }
            }
        }
        if let Some((_, _, i)) = best {
            return opened.cell(bfs.first_step(i));
        }

        // Phase 2 (the search above ran to the end): informative cells next
        // to the safe region, least likely mine first.
        let mut best2: Option<(f64, u32, f64, usize, usize)> = None; // (p, dist, -ent, idx, via)
        for k in 0..bfs.queue.len() {
            let v = bfs.queue[k] as usize;
            for (_, nb) in opened.neighbours(opened.cell(v)) {
                let u = opened.index(nb);
                let Some(e) = informative(u) else { continue };
                if cov(u) as f64 >= n_h {
                    continue;
                }
                let key = (f64::from(cov(u)) / n_h, bfs.dist(v) + 1, -e, u, v);
                let better = match best2 {
                    None => true,
                    Some(b) => (key.0, key.1, key.2, key.3) < (b.0, b.1, b.2, b.3),
                };
                if better {
                    best2 = Some(key);
                }
            }
        }
        if let Some((_, d, _, u, v)) = best2 {
            return if d == 1 { opened.cell(u) } else { opened.cell(bfs.first_step(v)) };
        }

        // Phase 3: every neighbour may be a mine: the least likely one.
        s.local_actions()
            .min_by(|a, b| {
                let (ia, ib) = (opened.index(a.1), opened.index(b.1));
                cov(ia).cmp(&cov(ib)).then(ia.cmp(&ib))
            })
            .map(|(_, c)| c)
            .expect("a board of at least 2 cells gives every cell a neighbour")
    }
}

impl Expert<Minesweeper> for InfoGain {
    fn name(&self) -> String {
        "info-gain".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    fn label(&mut self, s: &MineState, _truth: Option<&MineTruth>) -> Decision<Cell> {
        Decision::Act(self.choose(s))
    }
}

/// The clairvoyant oracle: never opens a mine; opens the neighbour whose true
/// number eliminates the most hypotheses, else walks (over true safe cells)
/// towards the nearest cell that eliminates any.
#[derive(Default, Clone)]
pub struct Oracle {
    bfs: Bfs,
}

impl Oracle {
    pub fn choose(&mut self, s: &MineState, truth: &MineTruth) -> Cell {
        let h = s.hypotheses();
        let opened = s.opened();
        let n_h = h.len() as u32;
        let mines = truth.mines.as_slice();
        let elim = |i: usize| -> u32 {
            if mines[i] || opened.as_slice()[i].is_some() {
                0
            } else {
                n_h - h.outcome_histogram(opened.cell(i))[truth.numbers.as_slice()[i] as usize]
            }
        };
        let bfs = &mut self.bfs;
        bfs.start(opened.len(), opened.index(s.current()));
        let mut best: Option<(u32, u32, usize)> = None;
        while let Some(i) = bfs.next(opened, |j| !mines[j]) {
            let d = bfs.dist(i);
            if matches!(best, Some((bd, _, _)) if d > bd) {
                break;
            }
            if d == 0 {
                continue;
            }
            let e = elim(i);
            if e > 0 && best.is_none_or(|(_, be, bi)| e > be || (e == be && i < bi)) {
                best = Some((d, e, i));
            }
        }
        if let Some((_, _, i)) = best {
            return opened.cell(bfs.first_step(i));
        }
        // Nothing reachable eliminates a hypothesis (the safe region is walled
        // in by mines): stay safe, preferring unopened neighbours.
        let mut safe: Vec<(usize, Cell)> = s.local_actions().filter(|&(_, c)| !truth.mines[c]).collect();
        safe.sort_by_key(|&(_, c)| (s.is_open(c), opened.index(c)));
        safe.first().map(|&(_, c)| c).unwrap_or_else(|| s.local_actions().next().expect("a neighbour").1)
    }
}

impl Expert<Minesweeper> for Oracle {
    fn name(&self) -> String {
        "oracle".into()
    }
    fn reads_truth(&self) -> bool {
        true
    }
    fn label(&mut self, s: &MineState, truth: Option<&MineTruth>) -> Decision<Cell> {
        let truth = truth.expect("the oracle declares reads_truth, so it is handed the truth");
        Decision::Act(self.choose(s, truth))
    }
}

/// The paper's heuristic player HP (the paper does not define it; this is the
/// issue's definition): among unopened neighbours that no hypothesis marks as
/// a mine, move to the one with the highest inverse-distance value (seeded
/// random tie-break); if there is none, to the unopened (else any) neighbour
/// with the highest inverse-distance value.
pub struct Heuristic {
    seed: u64,
    rng: StdRng,
}

impl Heuristic {
    pub fn new(seed: u64) -> Self {
        Heuristic { seed, rng: StdRng::seed_from_u64(seed) }
    }

    /// Reads the coverage and the inverse distance at the 8 neighbours only
    /// ([`inverse_distance_at`]: the whole-board map's values).
    pub fn choose(&mut self, s: &MineState) -> Cell {
        let h = s.hypotheses();
        let cols = s.cols();
        let covered = |c: Cell| h.cover(c.row * cols + c.col) > 0;
        let nbrs: Vec<Cell> = s.local_actions().map(|(_, c)| c).collect();
        let tiers: [Vec<Cell>; 3] = [
            nbrs.iter().copied().filter(|&c| !s.is_open(c) && !covered(c)).collect(),
            nbrs.iter().copied().filter(|&c| !s.is_open(c)).collect(),
            nbrs,
        ];
        let tier = tiers.iter().find(|t| !t.is_empty()).expect("every cell has a neighbour");
        let idt: Vec<f64> = tier.iter().map(|&c| inverse_distance_at(h, c)).collect();
        let top = idt.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let ties: Vec<Cell> = tier.iter().zip(&idt).filter(|(_, &v)| v == top).map(|(&c, _)| c).collect();
        ties[self.rng.random_range(0..ties.len())]
    }
}

impl Expert<Minesweeper> for Heuristic {
    fn name(&self) -> String {
        "heuristic".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    fn reset(&mut self, episode_seed: u64) {
        self.rng = StdRng::seed_from_u64(hypodagger::seed::derive(self.seed, "heuristic", episode_seed));
    }
    fn label(&mut self, s: &MineState, _truth: Option<&MineTruth>) -> Decision<Cell> {
        Decision::Act(self.choose(s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hypodagger::policy::query;
    use hypodagger::{Env, Outcome};
    use hypodagger_envs::minesweeper::{MinesweeperConfig, MINE_OUTCOME};
    use proptest::prelude::*;

    fn play(env: &mut Minesweeper, ex: &mut dyn Expert<Minesweeper>, seed: u64) -> (Outcome, usize) {
        env.reset(seed);
        ex.reset(seed);
        while env.outcome().is_none() {
            let Decision::Act(a) = query(ex, env) else { panic!("experts always act") };
            assert!(env.state().is_local(a), "experts act in the local set");
            env.step(a).unwrap();
        }
        (env.outcome().unwrap(), env.actions_taken())
    }

    #[test]
    fn info_gain_solves_most_games() {
        let mut env = Minesweeper::new(MinesweeperConfig::default()).unwrap();
        let mut ex = InfoGain::default();
        let wins = (0..100).filter(|&s| play(&mut env, &mut ex, s).0.is_success()).count();
        assert!(wins >= 95, "info-gain won {wins}/100");
    }

    #[test]
    fn entropy_of_uniform_pair() {
        let mut h = [0u32; 10];
        h[0] = 5;
        h[MINE_OUTCOME] = 5;
        assert!((entropy(&h) - 2f64.ln()).abs() < 1e-12);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        #[test]
        fn oracle_never_opens_a_mine(seed in any::<u64>(), n in 5usize..13) {
            let cfg = MinesweeperConfig { rows: n, cols: n, ..Default::default() };
            let mut env = Minesweeper::new(cfg).unwrap();
            let mut ex = Oracle::default();
            let (o, _) = play(&mut env, &mut ex, seed);
            prop_assert_ne!(o, Outcome::Failure(hypodagger::FailureReason::Mine));
        }

        #[test]
        fn info_gain_always_makes_progress(seed in any::<u64>()) {
            // Every informative opening removes a hypothesis and paths are
            // short, so info-gain never runs out of budget on the default board.
            let mut env = Minesweeper::new(MinesweeperConfig::default()).unwrap();
            let mut ex = InfoGain::default();
            let (o, _) = play(&mut env, &mut ex, seed);
            prop_assert_ne!(o, Outcome::Failure(hypodagger::FailureReason::Budget));
        }
    }
}
