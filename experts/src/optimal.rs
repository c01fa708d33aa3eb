//! The exact optimum of the modified minesweeper with local moves.
//!
//! The policy that minimises `E[actions] + F · P(opening a mine)` over the
//! state (the agent's cell, the set `S` of poses consistent so far), with
//! every pose in `S` equally likely (the env draws the pose uniformly and the
//! start uniformly among the safe cells; every footprint has as many cells,
//! so a safe start leaves the consistent poses equally likely).
//!
//! A cell is *determined* under `S` when every pose in `S` gives it the same
//! number: opening it tells nothing, so the agent may walk through it (the
//! opened cells are such cells). From `(c, S)` the agent walks a shortest
//! path over determined cells (one action per step) and opens an adjacent
//! undetermined cell `t`: with probability `|S_mine| / |S|` it is a mine
//! (cost `F`, the episode ends); else it reveals `k` and the state becomes
//! `(t, S_k)`. The episode ends when one pose is left. So
//!
//! `V(c, S) = 0` if `|S| = 1`, else
//! `min_t [ d(c, t) + Σ_k |S_k|/|S| · V(t, S_k) + |S_mine|/|S| · F ]`,
//!
//! with `d(c, t)` the actions to reach and open `t`. Sets are bitsets over
//! the pose table; values are memoised by `(cell, S)`. The action budget is
//! ignored (the optimum's episodes are far shorter than `max_actions`).
//!
//! In the env's own terms (a local action enters a neighbour), the value is
//! the minimum over the neighbours `n` of `Q*(s, n)`: `1 + V(n, S)` for a
//! determined `n`, `1 + F` for a known mine, and `1 + Σ_k |S_k|/|S| · V(n,
//! S_k) + |S_mine|/|S| · F` otherwise ([`Solver::q_values`]).

use hypodagger::grid::Cell;
use hypodagger::policy::query;
use hypodagger::seed::derive;
use hypodagger::{Decision, Env, Expert, FailureReason, Outcome};
use hypodagger_envs::minesweeper::{MineState, MineTruth, Minesweeper, PoseTable, Shape, MINE_OUTCOME};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// Settings of the optimal expert (`[optimal]` in a run config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimalConfig {
    /// `F`: what opening a mine costs, in actions.
    pub mine_cost: f64,
    /// Refuse to go on past this many solved states (about 100 bytes each on
    /// a 10 x 10 board).
    pub max_states: usize,
}

impl Default for OptimalConfig {
    fn default() -> Self {
        OptimalConfig { mine_cost: 100.0, max_states: 20_000_000 }
    }
}

impl OptimalConfig {
    /// Check the settings; the message names the field and its value.
    pub fn validate(&self) -> Result<(), String> {
        if !self.mine_cost.is_finite() || self.mine_cost < 0.0 {
            return Err(format!("optimal.mine_cost = {}: must be finite and at least 0", self.mine_cost));
        }
        if self.max_states == 0 {
            return Err("optimal.max_states = 0: must be at least 1".into());
        }
        Ok(())
    }
}

/// The optimal policy's value of a state, split into its parts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Value {
    /// `actions + F · p_mine`.
    pub cost: f64,
    /// Probability of opening a mine before one pose is left.
    pub p_mine: f64,
    /// Expected actions (the one that opens a mine included).
    pub actions: f64,
}

/// The solver ran past [`OptimalConfig::max_states`], or would have
/// (`estimate`: refused before solving, see [`estimate_states`]).
#[derive(Clone, Debug, PartialEq)]
pub struct TooManyStates {
    pub limit: usize,
    pub estimate: Option<StateEstimate>,
}

impl TooManyStates {
    fn past(limit: usize) -> TooManyStates {
        TooManyStates { limit, estimate: None }
    }
}

impl std::fmt::Display for TooManyStates {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.estimate {
            None => {
                write!(f, "the exact solution needs more than optimal.max_states = {} states", self.limit)?
            }
            Some(e) => write!(
                f,
                "the exact solution would need about {:.1e} states, more than optimal.max_states = {} ({e})",
                e.states, self.limit
            )?,
        }
        write!(f, "; use a smaller board or raise the bound (about 100 bytes per state)")
    }
}

/// How many states [`Solver::solve_all`] would solve on a board, found
/// before solving it: the same shape and rotations (and the same mine cost,
/// so the same cut) solved exactly on smaller boards `(rows - k) x (cols -
/// k)`, `k` falling while each fits in [`PROBE_STATES`] (a board predicted
/// past 4 times that is not tried), and the growth of the last two extrapolated to the
/// board, log-linearly in the number of poses. An estimate, not a bound:
/// the growth per pose drifts with the board (ln states per pose, H at
/// 0/90 degrees: 0.075, 0.066, 0.082, 0.088, 0.090 from 6 x 6 to 11 x 11);
/// it is tested within a factor of 4 where the truth can be solved. When
/// the board itself fits in the probe the count is exact.
#[derive(Clone, Debug, PartialEq)]
pub struct StateEstimate {
    pub states: f64,
    /// The boards solved for it (rows, cols, poses, states), the largest
    /// two; one, the board itself, when exact.
    pub from: Vec<(usize, usize, usize, usize)>,
}

impl std::fmt::Display for StateEstimate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.from.as_slice() {
            [a, b] => write!(
                f,
                "extrapolated from the same shape solved exactly on {} x {} ({} poses, {} states) and {} x {} ({} poses, {} states)",
                a.0, a.1, a.2, a.3, b.0, b.1, b.2, b.3
            ),
            _ => write!(f, "counted exactly"),
        }
    }
}

/// The most states one board of [`estimate_states`] may take (about 0.5 s
/// on two cores).
pub const PROBE_STATES: usize = 150_000;

/// The fewest states a smaller board of [`estimate_states`] must take to
/// be extrapolated from.
const MIN_PROBE_STATES: usize = 100;

/// Estimate the states of solving a `rows x cols` board of `shape` and
/// `rotations` under `cfg` (see [`StateEstimate`]); `None` when fewer than
/// two smaller boards with poses could be solved (nothing to extrapolate).
pub fn estimate_states(
    rows: usize,
    cols: usize,
    shape: &Shape,
    rotations: &[u32],
    cfg: &OptimalConfig,
) -> Option<StateEstimate> {
    estimate_within(rows, cols, shape, rotations, cfg, PROBE_STATES)
}

/// [`estimate_states`] with `probe` states the most per board.
fn estimate_within(
    rows: usize,
    cols: usize,
    shape: &Shape,
    rotations: &[u32],
    cfg: &OptimalConfig,
    probe_states: usize,
) -> Option<StateEstimate> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let probe = OptimalConfig { max_states: probe_states, ..cfg.clone() };
    let mut solved: Vec<(usize, usize, usize, usize)> = Vec::new();
    for k in (0..rows.min(cols)).rev() {
        let (r, c) = (rows - k, cols - k);
        let table = Arc::new(PoseTable::new(r, c, shape, rotations));
        if table.len() < 2 {
            continue;
        }
        // A board the last two put far past the probe is not tried (one
        // that is tried and is past it costs the probe's states).
        if let [.., a, b] = solved.as_slice() {
            if extrapolate(a, b, table.len()) > 4.0 * probe_states as f64 {
                break;
            }
        }
        let solver = Solver::new(table.clone(), probe.clone());
        if solver.solve_all(threads).is_err() {
            break;
        }
        if k == 0 {
            return Some(StateEstimate {
                states: solver.states() as f64,
                from: vec![(r, c, table.len(), solver.states())],
            });
        }
        // Boards of a few states say nothing of the growth (one whose
        // every start names the pose has none).
        if solver.states() >= MIN_PROBE_STATES {
            solved.push((r, c, table.len(), solver.states()));
        }
    }
    let [.., a, b] = solved.as_slice() else { return None };
    let states = extrapolate(a, b, PoseTable::new(rows, cols, shape, rotations).len());
    Some(StateEstimate { states, from: vec![*a, *b] })
}

/// The states at `poses`, log-linear in the poses through the solved
/// boards `a` and `b` (rows, cols, poses, states), never falling.
fn extrapolate(a: &(usize, usize, usize, usize), b: &(usize, usize, usize, usize), poses: usize) -> f64 {
    let (la, lb) = ((a.3.max(1) as f64).ln(), (b.3.max(1) as f64).ln());
    let slope = if b.2 > a.2 { ((lb - la) / (b.2 - a.2) as f64).max(0.0) } else { 0.0 };
    (lb + slope * poses.saturating_sub(b.2) as f64).exp()
}

impl std::error::Error for TooManyStates {}

/// The memo's hash of its bitset keys.
type Fx = hypodagger::io::FxHasher;

/// Keys of up to this many words (the cell and a bitset of up to 448 poses)
/// are built on the stack.
const INLINE: usize = 8;

/// A thread's scratch for the walk over determined cells in
/// [`Solver::value_within`]: a cell's entry is valid when its stamp is the
/// current epoch, so nothing is cleared between states. The walk ends before
/// the recursion starts, so one per thread suffices.
#[derive(Default)]
struct Walk {
    stamp: Vec<u32>,
    epoch: u32,
    dist: Vec<u32>,
    queue: Vec<u32>,
}

thread_local! {
    static WALK: std::cell::RefCell<Walk> = std::cell::RefCell::new(Walk::default());
}

/// The lowest pose id in the bitset `s` (`None` when empty).
fn first_pose(s: &[u64]) -> Option<usize> {
    s.iter().enumerate().find(|(_, w)| **w != 0).map(|(i, w)| i * 64 + w.trailing_zeros() as usize)
}

fn count(s: &[u64]) -> u32 {
    s.iter().map(|w| w.count_ones()).sum()
}

/// The memo, in shards so that threads rarely wait on each other.
const SHARDS: usize = 64;

type Memo = HashMap<Box<[u64]>, Value, BuildHasherDefault<Fx>>;

/// The exact solver for one board (a pose table), memoising what it solved.
/// It may be shared by threads (`&self` methods; the memo is sharded behind
/// locks): every state's value is computed the same way whoever computes it,
/// so results do not depend on the thread count.
pub struct Solver {
    table: Arc<PoseTable>,
    cfg: OptimalConfig,
    words: usize,
    /// `bits[(cell * 10 + outcome) * words..][..words]`: the poses that give
    /// `outcome` (a number, or [`MINE_OUTCOME`]) at `cell`.
    bits: Vec<u64>,
    /// `outcome[cell * poses + pose]`.
    outcome: Vec<u8>,
    /// 8-neighbours of every cell.
    neighbours: Vec<Vec<u32>>,
    /// Key: the cell, then the bitset.
    memo: Vec<Mutex<Memo>>,
    states: AtomicUsize,
}

/// The memo shard of a key: bits of its own finalised hash that neither
/// hashbrown's bucket index (low bits) nor its tag (top 7 bits) uses.
fn shard_of(key: &[u64]) -> usize {
    let mut h = Fx::default();
    for &w in key {
        h.write_u64(w);
    }
    (h.finish() >> 40) as usize % SHARDS
}

impl Solver {
    pub fn new(table: Arc<PoseTable>, cfg: OptimalConfig) -> Solver {
        let (rows, cols) = (table.rows(), table.cols());
        let n = rows * cols;
        let words = table.len().div_ceil(64).max(1);
        let mut bits = vec![0u64; n * 10 * words];
        let mut outcome = vec![0u8; n * table.len()];
        for i in 0..n {
            let c = Cell::new(i / cols, i % cols);
            for p in 0..table.len() {
                let o = table.outcome(p, c);
                bits[(i * 10 + o) * words + p / 64] |= 1 << (p % 64);
                outcome[i * table.len() + p] = o as u8;
            }
        }
        let neighbours = (0..n)
            .map(|i| {
                let (r, c) = ((i / cols) as i64, (i % cols) as i64);
                let mut v = Vec::new();
                for dr in -1..=1 {
                    for dc in -1..=1 {
                        let (rr, cc) = (r + dr, c + dc);
                        if (dr, dc) != (0, 0) && rr >= 0 && cc >= 0 && rr < rows as i64 && cc < cols as i64 {
                            v.push((rr * cols as i64 + cc) as u32);
                        }
                    }
                }
                v
            })
            .collect();
        Solver {
            table,
            cfg,
            words,
            bits,
            outcome,
            neighbours,
            memo: (0..SHARDS).map(|_| Mutex::new(Memo::default())).collect(),
            states: AtomicUsize::new(0),
        }
    }

    pub fn table(&self) -> &Arc<PoseTable> {
        &self.table
    }
    pub fn config(&self) -> &OptimalConfig {
        &self.cfg
    }
    /// States solved so far.
    pub fn states(&self) -> usize {
        self.states.load(Ordering::Relaxed)
    }

    fn outcome_set(&self, cell: usize, outcome: usize) -> &[u64] {
        let at = (cell * 10 + outcome) * self.words;
        &self.bits[at..at + self.words]
    }

    /// The bitset of a list of pose ids.
    pub fn set_of(&self, ids: impl IntoIterator<Item = u32>) -> Vec<u64> {
        let mut s = vec![0u64; self.words];
        for id in ids {
            s[id as usize / 64] |= 1 << (id % 64);
        }
        s
    }

    /// Whether every pose of `s` (`first` one of them) gives cell `t` the same number.
    fn determined(&self, t: usize, s: &[u64], first: usize) -> bool {
        let k = self.outcome[t * self.table.len() + first] as usize;
        k != MINE_OUTCOME && s.iter().zip(self.outcome_set(t, k)).all(|(a, b)| a & !b == 0)
    }

    /// How many poses of `s` give each outcome at `t`.
    fn counts(&self, t: usize, s: &[u64]) -> [u32; 10] {
        let mut h = [0u32; 10];
        for (k, slot) in h.iter_mut().enumerate() {
            *slot = self.outcome_set(t, k).iter().zip(s).map(|(a, b)| (a & b).count_ones()).sum();
        }
        h
    }

    /// The value of opening `t` in set `s` (the opening action not counted),
    /// solving at most up to `bound` states.
    fn open(&self, t: usize, s: &[u64], bound: usize) -> Result<Value, TooManyStates> {
        let h = self.counts(t, s);
        let size = f64::from(h.iter().sum::<u32>());
        let p9 = f64::from(h[MINE_OUTCOME]) / size;
        let mut v = Value { cost: p9 * self.cfg.mine_cost, p_mine: p9, actions: 0.0 };
        let (mut inline, mut heap);
        let child: &mut [u64] = if self.words <= INLINE {
            inline = [0u64; INLINE];
            &mut inline[..self.words]
        } else {
            heap = vec![0u64; self.words];
            &mut heap
        };
        for k in (0..MINE_OUTCOME).filter(|&k| h[k] > 0) {
            for (w, (a, b)) in child.iter_mut().zip(self.outcome_set(t, k).iter().zip(s)) {
                *w = a & b;
            }
            let p = f64::from(h[k]) / size;
            let c = self.value_within(t, child, bound)?;
            v.cost += p * c.cost;
            v.p_mine += p * c.p_mine;
            v.actions += p * c.actions;
        }
        Ok(v)
    }

    /// `V(c, S)`: the optimal value of standing on `c` with poses `s` left
    /// (no state bound: queries in states a learner visits may grow the memo
    /// past `max_states`, which only [`Solver::solve_all`] applies).
    pub fn value(&self, c: usize, s: &[u64]) -> Value {
        self.value_within(c, s, usize::MAX).expect("no bound")
    }

    /// Shortest walks from `c` over cells determined under `s` (`first`
    /// one of its poses); the undetermined cells next to them are the
    /// targets, each with the actions to reach and open it.
    fn walk(&self, w: &mut Walk, c: usize, s: &[u64], first: usize) -> Vec<(u32, usize)> {
        let n = self.neighbours.len();
        if w.stamp.len() != n {
            *w = Walk { stamp: vec![0; n], epoch: 0, dist: vec![0; n], queue: Vec::new() };
        }
        w.epoch = w.epoch.wrapping_add(1);
        if w.epoch == 0 {
            w.stamp.fill(0);
            w.epoch = 1;
        }
        let e = w.epoch;
        w.stamp[c] = e;
        w.dist[c] = 0;
        w.queue.clear();
        w.queue.push(c as u32);
        let mut targets = Vec::new();
        let mut head = 0;
        while let Some(&i) = w.queue.get(head) {
            head += 1;
            let i = i as usize;
            for &j in &self.neighbours[i] {
                let j = j as usize;
                if w.stamp[j] != e {
                    w.stamp[j] = e;
                    if self.determined(j, s, first) {
                        w.dist[j] = w.dist[i] + 1;
                        w.queue.push(j as u32);
                    } else {
                        // Breadth first: the first visit is the nearest.
                        targets.push((w.dist[i] + 1, j));
                    }
                }
            }
        }
        targets
    }

    /// [`Solver::value`], failing once the memo holds `bound` states.
    fn value_within(&self, c: usize, s: &[u64], bound: usize) -> Result<Value, TooManyStates> {
        if count(s) <= 1 {
            return Ok(Value::default());
        }
        let (mut inline, heap);
        let key: &[u64] = if self.words < INLINE {
            inline = [0u64; INLINE];
            inline[0] = c as u64;
            inline[1..=self.words].copy_from_slice(s);
            &inline[..=self.words]
        } else {
            heap = [&[c as u64], s].concat();
            &heap
        };
        let shard = shard_of(key);
        if let Some(v) = self.memo[shard].lock().unwrap_or_else(|e| e.into_inner()).get(key) {
            return Ok(*v);
        }
        let first = first_pose(s).expect("two or more poses");
        let mut targets = WALK.with(|w| self.walk(&mut w.borrow_mut(), c, s, first));
        // Nearest first (then the lowest cell), so the bound prunes more.
        targets.sort_unstable();
        let size = f64::from(count(s));
        let mut best: Option<Value> = None;
        for (d, t) in targets {
            let d = f64::from(d);
            let mines: u32 =
                self.outcome_set(t, MINE_OUTCOME).iter().zip(s).map(|(a, b)| (a & b).count_ones()).sum();
            let p9 = f64::from(mines) / size;
            // Every later action costs at least 0: d + p9 F bounds this choice from below.
            if best.is_some_and(|b| d + p9 * self.cfg.mine_cost >= b.cost) {
                continue;
            }
            let o = self.open(t, s, bound)?;
            let v = Value { cost: d + o.cost, p_mine: o.p_mine, actions: d + o.actions };
            if best.is_none_or(|b| v.cost < b.cost - 1e-12) {
                best = Some(v);
            }
        }
        let v = best.expect("a cell with two poses left has an undetermined cell somewhere reachable");
        let mut memo = self.memo[shard].lock().unwrap_or_else(|e| e.into_inner());
        // Another thread may have stored this state meanwhile: that is no
        // new state, so it never counts against the bound (with threads, a
        // board of exactly `bound` states would otherwise fail by chance).
        if memo.contains_key(key) {
            return Ok(v);
        }
        if self.states() >= bound {
            return Err(TooManyStates::past(self.cfg.max_states));
        }
        memo.insert(Box::from(key), v);
        self.states.fetch_add(1, Ordering::Relaxed);
        Ok(v)
    }

    /// `Q*(s, a)` of every local action of the state `(c, s)`: each
    /// neighbour of `c` and the value of entering it (see the module docs).
    pub fn q_values(&self, c: usize, s: &[u64]) -> Vec<(usize, Value)> {
        let first = first_pose(s);
        let mut out = Vec::with_capacity(self.neighbours[c].len());
        for &n in &self.neighbours[c] {
            let n = n as usize;
            let v = match first {
                None => Value::default(),
                Some(f) if self.determined(n, s, f) => self.value(n, s),
                Some(_) => self.open(n, s, usize::MAX).expect("no bound"),
            };
            out.push((n, Value { cost: 1.0 + v.cost, p_mine: v.p_mine, actions: 1.0 + v.actions }));
        }
        out
    }

    /// The exact average over every (pose, safe start) pair of the optimal
    /// value after the free opening of the start, on `threads` threads.
    pub fn solve_all(&self, threads: usize) -> Result<Value, TooManyStates> {
        let n = self.neighbours.len();
        let all = self.set_of(0..self.table.len() as u32);
        let tasks: Vec<(usize, Vec<u64>)> = (0..n)
            .flat_map(|c| (0..MINE_OUTCOME).map(move |k| (c, k)))
            .map(|(c, k)| {
                (c, self.outcome_set(c, k).iter().zip(&all).map(|(a, b)| a & b).collect::<Vec<u64>>())
            })
            .filter(|(_, s)| count(s) > 0)
            .collect();
        // Thread `t` of `k` starts at the `t`-th of `k` equal blocks of the
        // tasks (ordered by cell) and goes round from there, claiming each
        // task once: threads start far apart on the board, where their
        // subproblems overlap least, instead of solving the same states side
        // by side. The sums are taken in task order afterwards.
        let threads = threads.clamp(1, tasks.len().max(1));
        let claimed: Vec<std::sync::atomic::AtomicBool> =
            (0..tasks.len()).map(|_| std::sync::atomic::AtomicBool::new(false)).collect();
        let failed = std::sync::atomic::AtomicBool::new(false);
        let values: Vec<Mutex<Option<Result<Value, TooManyStates>>>> =
            (0..tasks.len()).map(|_| Mutex::new(None)).collect();
        std::thread::scope(|scope| {
            for t in 0..threads {
                let (claimed, failed, values, tasks) = (&claimed, &failed, &values, &tasks);
                scope.spawn(move || {
                    let start = t * tasks.len() / threads;
                    for i in (start..tasks.len()).chain(0..start) {
                        if failed.load(Ordering::Relaxed) {
                            break;
                        }
                        if claimed[i].swap(true, Ordering::Relaxed) {
                            continue;
                        }
                        let (c, s) = &tasks[i];
                        let r = self.value_within(*c, s, self.cfg.max_states);
                        if r.is_err() {
                            failed.store(true, Ordering::Relaxed);
                        }
                        *values[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
                    }
                });
            }
        });
        let (mut total, mut pairs) = (Value::default(), 0u64);
        for ((_, s), v) in tasks.iter().zip(values) {
            let Some(v) = v.into_inner().unwrap_or_else(|e| e.into_inner()) else {
                return Err(TooManyStates::past(self.cfg.max_states));
            };
            let v = v?;
            let w = f64::from(count(s));
            total.cost += w * v.cost;
            total.p_mine += w * v.p_mine;
            total.actions += w * v.actions;
            pairs += u64::from(count(s));
        }
        let p = pairs.max(1) as f64;
        Ok(Value { cost: total.cost / p, p_mine: total.p_mine / p, actions: total.actions / p })
    }
}

impl Solver {
    /// The solver of `table` and `cfg` shared by this process: every
    /// [`Optimal`] expert of the same board and settings reads one memo.
    pub fn shared(table: &Arc<PoseTable>, cfg: &OptimalConfig) -> Arc<Solver> {
        static SOLVERS: Mutex<Vec<(u64, Arc<Solver>)>> = Mutex::new(Vec::new());
        let mut text =
            format!("{} {} {:?} {} |", table.rows(), table.cols(), cfg.mine_cost.to_bits(), cfg.max_states);
        for p in 0..table.len() {
            text.push_str(&format!("{:?}", table.footprint(p)));
        }
        let key = hypodagger::io::fnv1a(text.as_bytes());
        let mut all = SOLVERS.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, s)) = all.iter().find(|(k, _)| *k == key) {
            return s.clone();
        }
        let s = Arc::new(Solver::new(table.clone(), cfg.clone()));
        // A few boards at a time: the oldest goes first.
        if all.len() >= 4 {
            all.remove(0);
        }
        all.push((key, s.clone()));
        s
    }
}

/// Refuse a board whose [`estimate_states`] is past `cfg.max_states`,
/// before solving it (within a second, where solving would take minutes).
pub fn check_size(
    rows: usize,
    cols: usize,
    shape: &Shape,
    rotations: &[u32],
    cfg: &OptimalConfig,
) -> Result<(), TooManyStates> {
    match estimate_states(rows, cols, shape, rotations, cfg) {
        Some(e) if e.states > cfg.max_states as f64 => {
            Err(TooManyStates { limit: cfg.max_states, estimate: Some(e) })
        }
        _ => Ok(()),
    }
}

/// Check that the board of `env` can be solved within `cfg.max_states`
/// ([`check_size`], then solving it into the shared memo): a config naming
/// the `optimal` expert is refused before any run starts if not.
pub fn preflight(env: &Minesweeper, cfg: &OptimalConfig) -> Result<Value, TooManyStates> {
    let b = env.config();
    check_size(b.rows, b.cols, env.shape(), &b.rotations, cfg)?;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    Solver::shared(env.table(), cfg).solve_all(threads)
}

/// The optimal expert: in any state, the local action of least `Q*`
/// (the lowest cell index among equals). Belief only: it reads the
/// hypothesis set and the current cell.
pub struct Optimal {
    cfg: OptimalConfig,
    solver: Option<Arc<Solver>>,
}

impl Optimal {
    pub fn new(cfg: OptimalConfig) -> Optimal {
        Optimal { cfg, solver: None }
    }

    /// The solver for the state's board (built on first use, kept while the board stays).
    pub fn solver(&mut self, s: &MineState) -> &Solver {
        let table = s.hypotheses().table();
        if !self.solver.as_ref().is_some_and(|x| Arc::ptr_eq(x.table(), table)) {
            self.solver = Some(Solver::shared(table, &self.cfg));
        }
        self.solver.as_ref().expect("just built")
    }

    /// `Q*` of every local action in `s`, by cell.
    pub fn q_values(&mut self, s: &MineState) -> Vec<(Cell, Value)> {
        let cols = s.cols();
        let c = s.current().row * cols + s.current().col;
        let solver = self.solver(s);
        let set = solver.set_of(s.hypotheses().alive().iter().copied());
        solver.q_values(c, &set).into_iter().map(|(i, v)| (Cell::new(i / cols, i % cols), v)).collect()
    }

    /// The optimal action in `s`.
    pub fn choose(&mut self, s: &MineState) -> Cell {
        best_of(&self.q_values(s), s.cols())
    }
}

/// The action of least `Q*` in `q` (the lowest cell index among equals).
fn best_of(q: &[(Cell, Value)], cols: usize) -> Cell {
    q.iter()
        .min_by(|a, b| {
            a.1.cost.total_cmp(&b.1.cost).then((a.0.row * cols + a.0.col).cmp(&(b.0.row * cols + b.0.col)))
        })
        .expect("every cell of a board of two or more cells has a neighbour")
        .0
}

impl Expert<Minesweeper> for Optimal {
    fn name(&self) -> String {
        "optimal".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    /// Queries are unbounded (only [`Solver::solve_all`] applies the state
    /// bound; runs naming this expert check it first, see [`preflight`]).
    fn label(&mut self, s: &MineState, _truth: Option<&MineTruth>) -> Decision<Cell> {
        Decision::Act(self.choose(s))
    }
    /// The exact `Q*(s, a)` of every local action (its expected cost,
    /// E[actions] + F · P(mine), acting optimally afterwards).
    fn cost_to_go(&mut self, s: &MineState, _truth: Option<&MineTruth>) -> Option<Vec<(Cell, f64)>> {
        Some(self.q_values(s).into_iter().map(|(c, v)| (c, v.cost)).collect())
    }
    /// The label is the least of the prices: one look-up of `Q*` answers both.
    fn label_priced(
        &mut self,
        s: &MineState,
        _truth: Option<&MineTruth>,
        priced: bool,
    ) -> hypodagger::policy::Priced<Cell> {
        let q = self.q_values(s);
        let label = Decision::Act(best_of(&q, s.cols()));
        (label, priced.then(|| q.into_iter().map(|(c, v)| (c, v.cost)).collect()))
    }
}

/// A policy played out over every (pose, safe start) pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Played {
    pub name: String,
    /// Whether it reads the hidden truth (then the optimum does not bound it).
    pub reads_truth: bool,
    pub expected_cost: f64,
    /// Share of pairs that failed, for any reason (a mine, the budget, no action).
    pub p_failure: f64,
    pub expected_actions: f64,
    /// Episodes cut off by `board.max_actions` (their actions count as
    /// taken, and they count as failures).
    pub budget: u64,
}

/// Play `x` from every (pose, safe start) pair of `env`'s board, reseeding
/// it per pair from `seed`: the exact mean of `actions + F [failure]`. A
/// failure is any episode that did not end with the pose known (a mine, the
/// budget, the policy declining to act), priced as a mine: the optimum, which
/// never runs out of budget or declines, is then a lower bound for every
/// belief-only policy.
pub fn play_all(env: &mut Minesweeper, x: &mut dyn Expert<Minesweeper>, f: f64, seed: u64) -> Played {
    let t = env.table().clone();
    let (rows, cols) = (t.rows(), t.cols());
    let (mut actions, mut failed, mut budget, mut pairs) = (0u64, 0u64, 0u64, 0u64);
    for p in 0..t.len() {
        for i in (0..rows * cols).filter(|&i| !t.covers(p, i as u32)) {
            env.reset_to(p, Cell::new(i / cols, i % cols)).expect("a safe start");
            x.reset(derive(seed, "pair", pairs));
            while env.outcome().is_none() {
                let a = match query(x, env) {
                    Decision::Act(a) => a,
                    Decision::NoAction => break,
                };
                if env.step(a).is_err() {
                    break;
                }
            }
            actions += env.actions_taken() as u64;
            if env.outcome() != Some(Outcome::Success) {
                failed += 1;
            }
            if env.outcome() == Some(Outcome::Failure(FailureReason::Budget)) {
                budget += 1;
            }
            pairs += 1;
        }
    }
    let n = pairs.max(1) as f64;
    let (a, m) = (actions as f64 / n, failed as f64 / n);
    Played {
        name: x.name(),
        reads_truth: x.reads_truth(),
        expected_cost: a + f * m,
        p_failure: m,
        expected_actions: a,
        budget,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hypodagger_envs::minesweeper::{MinesweeperConfig, Shape};
    use std::collections::HashMap;

    fn table(rows: usize, cols: usize, shape: &[&str], rotations: &[u32]) -> Arc<PoseTable> {
        let s = Shape::parse(&shape.iter().map(|r| r.to_string()).collect::<Vec<_>>()).unwrap();
        Arc::new(PoseTable::new(rows, cols, &s, rotations))
    }

    /// An independent recursion in the env's own terms: from (cell, opened
    /// cells, poses) enter any neighbour (an opened one costs an action and
    /// tells nothing; an unopened one is opened), up to `depth` actions; no
    /// notion of determined cells or walks. Boards of at most 64 cells and
    /// 64 poses.
    struct Brute {
        t: Arc<PoseTable>,
        f: f64,
        memo: HashMap<(usize, u64, u64, usize), f64>,
    }

    impl Brute {
        fn v(&mut self, c: usize, opened: u64, s: u64, depth: usize) -> f64 {
            if s.count_ones() <= 1 {
                return 0.0;
            }
            if depth == 0 {
                return f64::INFINITY;
            }
            if let Some(&v) = self.memo.get(&(c, opened, s, depth)) {
                return v;
            }
            let cols = self.t.cols();
            let (r, cc) = ((c / cols) as i64, (c % cols) as i64);
            let mut best = f64::INFINITY;
            for dr in -1..=1i64 {
                for dc in -1..=1i64 {
                    let (rr, c2) = (r + dr, cc + dc);
                    if (dr, dc) == (0, 0)
                        || rr < 0
                        || c2 < 0
                        || rr >= self.t.rows() as i64
                        || c2 >= cols as i64
                    {
                        continue;
                    }
                    let n = (rr as usize) * cols + c2 as usize;
                    let q = if opened >> n & 1 == 1 {
                        1.0 + self.v(n, opened, s, depth - 1)
                    } else {
                        let mut by: HashMap<usize, u64> = HashMap::new();
                        for p in (0..64).filter(|p| s >> p & 1 == 1) {
                            *by.entry(self.t.outcome(p, Cell::new(rr as usize, c2 as usize))).or_insert(0) |=
                                1 << p;
                        }
                        let size = f64::from(s.count_ones());
                        let mut q = 1.0;
                        for (o, sub) in by {
                            let p = f64::from(sub.count_ones()) / size;
                            q += p * if o == MINE_OUTCOME {
                                self.f
                            } else {
                                self.v(n, opened | 1 << n, sub, depth - 1)
                            };
                        }
                        q
                    };
                    best = best.min(q);
                }
            }
            self.memo.insert((c, opened, s, depth), best);
            best
        }
    }

    fn check_against_brute(t: Arc<PoseTable>, f: f64, depth: usize) {
        let solver = Solver::new(t.clone(), OptimalConfig { mine_cost: f, ..Default::default() });
        let mut brute = Brute { t: t.clone(), f, memo: HashMap::new() };
        let n = t.rows() * t.cols();
        let all: u64 = if t.len() == 64 { u64::MAX } else { (1 << t.len()) - 1 };
        for c in 0..n {
            let cell = Cell::new(c / t.cols(), c % t.cols());
            for k in 0..MINE_OUTCOME {
                let s: u64 = (0..t.len()).filter(|&p| t.outcome(p, cell) == k).fold(0, |m, p| m | 1 << p);
                if s == 0 {
                    continue;
                }
                let v = solver.value(c, &[s & all]);
                let b = brute.v(c, 1 << c, s & all, depth);
                assert!(
                    (v.cost - b).abs() < 1e-9,
                    "start {c}, number {k}: solver {} vs brute force {b}",
                    v.cost
                );
                assert!((v.cost - (v.actions + f * v.p_mine)).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn matches_an_independent_brute_force_recursion() {
        check_against_brute(table(3, 4, &["##"], &[0, 90]), 100.0, 14);
        check_against_brute(table(3, 4, &["##"], &[0, 90]), 2.0, 14);
        check_against_brute(table(4, 4, &["#.", "##"], &[0, 90, 180, 270]), 10.0, 12);
        // A long strip with one mine: walks of several steps matter.
        check_against_brute(table(1, 9, &["#"], &[0]), 100.0, 20);
        check_against_brute(table(2, 7, &["#"], &[0]), 20.0, 20);
    }

    /// Play the optimal expert on a 6 x 6 board with the paper's H from
    /// each of `seeds`, calling `at` in every state it visits before it acts.
    fn each_visited_state(seeds: u64, mut at: impl FnMut(&mut Optimal, &MineState)) {
        let cfg = MinesweeperConfig { rows: 6, cols: 6, ..Default::default() };
        let mut env = Minesweeper::new(cfg).unwrap();
        let mut x = Optimal::new(OptimalConfig::default());
        for seed in 0..seeds {
            env.reset(seed);
            while env.outcome().is_none() {
                at(&mut x, env.state());
                let a = x.choose(env.state());
                env.step(a).unwrap();
            }
        }
    }

    /// `Q*` of the best local action is the state's value, in every state the
    /// expert visits on a 6 x 6 board with the paper's H.
    #[test]
    fn q_of_the_chosen_action_is_the_value() {
        each_visited_state(20, |x, s| {
            let q = x.q_values(s);
            let a = x.choose(s);
            let c = s.current().row * s.cols() + s.current().col;
            let solver = x.solver(s);
            let set = solver.set_of(s.hypotheses().alive().iter().copied());
            let v = solver.value(c, &set);
            let qa = q.iter().find(|(n, _)| *n == a).unwrap().1;
            assert!((qa.cost - v.cost).abs() < 1e-9, "Q*(s, a) = {} but V(s) = {}", qa.cost, v.cost);
            assert!(q.iter().all(|(_, w)| w.cost >= v.cost - 1e-9));
        });
    }

    /// The priced query is the label and the prices asked apart, bit for
    /// bit, in every state the expert visits; unpriced it carries no prices.
    #[test]
    fn the_priced_label_is_the_label_and_the_prices_asked_apart() {
        each_visited_state(10, |x, s| {
            let apart = (x.label(s, None), x.cost_to_go(s, None));
            assert_eq!(x.label_priced(s, None, true), apart);
            assert_eq!(x.label_priced(s, None, false), (apart.0, None));
        });
    }

    /// Played out in the env over every pair, the optimal expert's mean cost
    /// is the solver's value (the solver models the env exactly), and no
    /// belief-only expert does better (the oracle reads the truth: no bound).
    #[test]
    fn the_env_confirms_the_value_and_no_expert_beats_it() {
        for (rows, f) in [(6, 100.0), (6, 5.0), (7, 100.0)] {
            let cfg = MinesweeperConfig { rows, cols: 6, ..Default::default() };
            let mut env = Minesweeper::new(cfg).unwrap();
            let ocfg = OptimalConfig { mine_cost: f, ..Default::default() };
            let v = Solver::new(env.table().clone(), ocfg.clone()).solve_all(2).unwrap();
            let played = play_all(&mut env, &mut Optimal::new(ocfg), f, 1);
            assert_eq!(played.budget, 0);
            let p = played.expected_cost;
            assert!((p - v.cost).abs() < 1e-9, "{rows} x 6, F = {f}: played {p} vs solved {}", v.cost);
            for name in ["info-gain", "heuristic"] {
                let mut x = crate::minesweeper::by_name(name, 7).unwrap();
                let c = play_all(&mut env, x.as_mut(), f, 1).expected_cost;
                assert!(c >= v.cost - 1e-9, "{name} on {rows} x 6, F = {f}: {c} < the optimum {}", v.cost);
            }
        }
    }

    #[test]
    fn threads_change_neither_the_value_nor_the_states() {
        let t = table(7, 7, &["#.#", "###", "#.."], &[0, 90, 180, 270]);
        let solve = |threads| {
            let s = Solver::new(t.clone(), OptimalConfig::default());
            let v = s.solve_all(threads).unwrap();
            (v.cost.to_bits(), v.p_mine.to_bits(), v.actions.to_bits(), s.states())
        };
        let one = solve(1);
        assert_eq!(solve(2), one);
        assert_eq!(solve(5), one);
    }

    #[test]
    fn the_state_estimate_is_exact_within_the_probe_and_near_past_it() {
        let shape =
            |rows: &[&str]| Shape::parse(&rows.iter().map(|r| r.to_string()).collect::<Vec<_>>()).unwrap();
        let cfg = OptimalConfig::default();
        let h = ["#.#", "###", "#.#"];
        let asym = ["#.#", "###", "#.."];
        for (n, rows, rotations, probe) in [
            (9, &h, &[0, 90][..], 5_000),
            (9, &h, &[0, 90][..], 20_000),
            (8, &asym, &[0, 90, 180, 270][..], 5_000),
        ] {
            let s = shape(rows);
            let solver = Solver::new(table(n, n, rows, rotations), cfg.clone());
            solver.solve_all(2).unwrap();
            let truth = solver.states() as f64;
            // Within the probe: the board itself is solved, so exact.
            let e = estimate_within(n, n, &s, rotations, &cfg, solver.states()).unwrap();
            assert_eq!((e.states, e.from.len()), (truth, 1), "{n} x {n}");
            // Past it: extrapolated from two smaller boards, within a factor
            // of 4 (what the docs claim of it).
            let e = estimate_within(n, n, &s, rotations, &cfg, probe).unwrap();
            assert_eq!(e.from.len(), 2, "{e:?}");
            assert!(e.from.iter().all(|b| b.3 <= probe && b.0 < n), "{e:?}");
            assert!(e.states >= truth / 4.0 && e.states <= truth * 4.0, "{n} x {n}: {e:?} vs {truth}");
        }
        // A board refused on the estimate says so, naming the boards.
        let e = check_size(14, 14, &shape(&h), &[0, 90], &cfg).unwrap_err();
        assert!(e.estimate.is_some() && e.to_string().contains("9 x 9"), "{e}");
        assert!(check_size(8, 8, &shape(&h), &[0, 90], &cfg).is_ok());
        // Fewer than two boards with two or more poses: nothing to extrapolate.
        assert_eq!(estimate_within(4, 4, &shape(&h), &[0], &cfg, 1), None);
    }

    #[test]
    fn refuses_past_the_state_bound() {
        let solver = Solver::new(
            table(6, 6, &["#.#", "###", "#.#"], &[0, 90]),
            OptimalConfig { max_states: 5, ..Default::default() },
        );
        let e = solver.solve_all(2).unwrap_err();
        assert!(e.to_string().contains("optimal.max_states = 5"), "{e}");
    }
}
