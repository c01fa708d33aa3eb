//! The paper's modified minesweeper.
//!
//! The mines form one hidden structure (default the 3 x 3 "H", 7 mines) at a
//! pose (row, col, rotation). Reset draws the pose and a safe start cell and
//! opens it. An action opens a cell: one of the 8 neighbours of the current
//! cell (the *local* action set; an open neighbour may be re-entered, which
//! costs an action and reveals nothing) or any unopened cell (the *global* set
//! of the paper's BE agent). The opened cell becomes the current cell. A safe
//! cell reveals the number of mines around it; a mine ends the episode as a
//! failure. The episode succeeds when one pose is left in the hypothesis set,
//! and is truncated at `max_actions`.

mod hypotheses;
mod shape;

pub use hypotheses::{MineHypotheses, Opened, Pose, PoseTable, Reveal, MINE_OUTCOME};
pub use shape::Shape;

use hypodagger::features::{FeatureMaps, Memory, TemplateFeaturizer};
use hypodagger::grid::{Cell, Grid, DIRECTIONS};
use hypodagger::{
    Env, EnvError, FailureReason, HypothesisSet, LocalActionSpace, Observe, Outcome, Scope, Step,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};

/// Board settings (the `[board]` table of a run config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MinesweeperConfig {
    pub rows: usize,
    pub cols: usize,
    /// The structure as ASCII art: `#` a mine, `.` free.
    pub shape: Vec<String>,
    /// Allowed rotations in degrees (0, 90, 180, 270).
    pub rotations: Vec<u32>,
    /// Actions before the episode is truncated (the start opening is free).
    pub max_actions: usize,
}

impl Default for MinesweeperConfig {
    fn default() -> Self {
        MinesweeperConfig {
            rows: 10,
            cols: 10,
            shape: vec!["#.#".into(), "###".into(), "#.#".into()],
            rotations: vec![0, 90],
            max_actions: 100,
        }
    }
}

impl MinesweeperConfig {
    /// Check every field; the message names the field and its value.
    pub fn validate(&self) -> Result<Shape, String> {
        use hypodagger::check::{self, limits};
        check::count("board.rows", self.rows, 1, limits::CELLS)?;
        check::count("board.cols", self.cols, 1, limits::CELLS)?;
        check::product("board.rows x board.cols", &[self.rows, self.cols], limits::CELLS)?;
        let shape = Shape::parse(&self.shape)?;
        if self.rotations.is_empty() {
            return Err("board.rotations is empty: allow at least one of 0, 90, 180, 270".into());
        }
        if let Some(r) = self.rotations.iter().find(|r| ![0, 90, 180, 270].contains(*r)) {
            return Err(format!("board.rotations contains {r}: allowed are 0, 90, 180 and 270"));
        }
        let fits = self.rotations.iter().any(|&r| {
            let s = shape.rotated(r);
            s.height() <= self.rows && s.width() <= self.cols
        });
        if !fits {
            return Err(format!(
                "board.rows x board.cols = {} x {} is smaller than the shape ({} x {}) in every allowed rotation",
                self.rows,
                self.cols,
                shape.height(),
                shape.width()
            ));
        }
        if self.rows * self.cols <= shape.len() {
            return Err(format!(
                "board {} x {} has no safe cell to start on next to a {}-cell shape",
                self.rows,
                self.cols,
                shape.len()
            ));
        }
        check::count("board.max_actions", self.max_actions, 1, limits::ACTIONS)?;
        let mut rotations = self.rotations.clone();
        rotations.sort_unstable();
        rotations.dedup();
        let poses: usize = rotations
            .iter()
            .map(|&r| {
                let s = shape.rotated(r);
                (self.rows + 1).saturating_sub(s.height()) * (self.cols + 1).saturating_sub(s.width())
            })
            .sum();
        check::count(
            "poses of board.shape on the board (before merging equal footprints)",
            poses,
            1,
            limits::POSES,
        )?;
        Ok(shape)
    }
}

/// What an agent sees: the opened cells with their numbers, where it is, and
/// the hypothesis set built from them; and what it remembers of its own
/// episode (how often it stood on each cell, actions since the set shrank).
#[derive(Clone, Debug)]
pub struct MineState {
    opened: Grid<Option<u8>>,
    current: Cell,
    hypotheses: MineHypotheses,
    visits: Grid<u32>,
    since_shrink: usize,
}

impl MineState {
    pub fn rows(&self) -> usize {
        self.opened.rows()
    }
    pub fn cols(&self) -> usize {
        self.opened.cols()
    }
    /// The number revealed at each opened cell; `None` where unopened.
    pub fn opened(&self) -> &Grid<Option<u8>> {
        &self.opened
    }
    pub fn is_open(&self, c: Cell) -> bool {
        self.opened[c].is_some()
    }
    /// The agent's current cell (the last one opened).
    pub fn current(&self) -> Cell {
        self.current
    }
    pub fn hypotheses(&self) -> &MineHypotheses {
        &self.hypotheses
    }
    /// Local actions: the on-board 8-neighbours of the current cell, by direction.
    pub fn local_actions(&self) -> impl Iterator<Item = (usize, Cell)> + '_ {
        self.opened.neighbours(self.current)
    }
    /// Global actions: every unopened cell.
    pub fn global_actions(&self) -> impl Iterator<Item = Cell> + '_ {
        (0..self.opened.len()).filter(|&i| self.opened.as_slice()[i].is_none()).map(|i| self.opened.cell(i))
    }
    /// Whether `a` is a legal local action (a neighbour of the current cell).
    pub fn is_local(&self, a: Cell) -> bool {
        a != self.current && a.row.abs_diff(self.current.row) <= 1 && a.col.abs_diff(self.current.col) <= 1
    }
    /// Whether `a` is legal in either action set.
    pub fn is_legal(&self, a: Cell) -> bool {
        a.row < self.rows() && a.col < self.cols() && (self.is_local(a) || !self.is_open(a))
    }
}

/// The agent's memory for the feature channels: opened cells, how many
/// times the agent stood on each cell this episode (the start counts once),
/// and actions since the hypothesis set last shrank.
impl Memory for MineState {
    fn observed(&self, c: Cell) -> f64 {
        f64::from(u8::from(self.is_open(c)))
    }
    fn visits(&self, c: Cell) -> u32 {
        self.visits[c]
    }
    fn since_shrink(&self) -> usize {
        self.since_shrink
    }
}

/// The hidden part: where the structure really is.
#[derive(Clone, Debug)]
pub struct MineTruth {
    pub pose_id: usize,
    pub pose: Pose,
    pub mines: Grid<bool>,
    /// The number every safe cell would reveal (mines: [`MINE_OUTCOME`]).
    pub numbers: Grid<u8>,
}

/// The modified minesweeper environment.
#[derive(Clone, Debug)]
pub struct Minesweeper {
    cfg: MinesweeperConfig,
    shape: Shape,
    table: Arc<PoseTable>,
    state: MineState,
    truth: MineTruth,
    actions: usize,
    outcome: Option<Outcome>,
    last: Option<Opened>,
    /// (pose, start) pairs [`Minesweeper::draw`] never returns: the
    /// evaluation and validation trials, so training episodes are disjoint
    /// from them by construction.
    reserved: Arc<std::collections::HashSet<(usize, Cell)>>,
}

impl Minesweeper {
    /// Build the env (validating the config) and start an episode from seed 0.
    pub fn new(cfg: MinesweeperConfig) -> Result<Self, EnvError> {
        let shape = cfg.validate().map_err(EnvError::Config)?;
        let table = Arc::new(PoseTable::new(cfg.rows, cfg.cols, &shape, &cfg.rotations));
        let hyp = MineHypotheses::full(table.clone());
        let dummy = MineTruth {
            pose_id: 0,
            pose: table.pose(0),
            mines: Grid::filled(cfg.rows, cfg.cols, false),
            numbers: Grid::filled(cfg.rows, cfg.cols, 0),
        };
        let mut env = Minesweeper {
            state: MineState {
                opened: Grid::filled(cfg.rows, cfg.cols, None),
                current: Cell::new(0, 0),
                hypotheses: hyp,
                visits: Grid::filled(cfg.rows, cfg.cols, 0),
                since_shrink: 0,
            },
            truth: dummy,
            cfg,
            shape,
            table,
            actions: 0,
            outcome: None,
            last: None,
            reserved: Arc::default(),
        };
        env.reset(0);
        Ok(env)
    }

    /// Reserve (pose, start) pairs for evaluation: [`Minesweeper::draw`] and
    /// so `reset(seed)` — every training, roll-in and held-out episode —
    /// never start on them. [`Minesweeper::reset_to`] still does.
    pub fn reserve(&mut self, pairs: impl IntoIterator<Item = (usize, Cell)>) -> Result<(), EnvError> {
        let mut r = (*self.reserved).clone();
        r.extend(pairs);
        let n = self.table.len();
        let total: usize =
            (0..n).map(|p| self.cfg.rows * self.cfg.cols - self.table.footprint(p).len()).sum();
        if r.len() * 2 > total {
            return Err(EnvError::Config(format!(
                "the protocols reserve {} of the board's {total} (pose, start) pairs; keep at least half for training",
                r.len()
            )));
        }
        self.reserved = Arc::new(r);
        Ok(())
    }

    /// The reserved pairs.
    pub fn reserved(&self) -> &std::collections::HashSet<(usize, Cell)> {
        &self.reserved
    }

    pub fn config(&self) -> &MinesweeperConfig {
        &self.cfg
    }
    pub fn shape(&self) -> &Shape {
        &self.shape
    }
    pub fn table(&self) -> &Arc<PoseTable> {
        &self.table
    }
    /// Keep the hypothesis set's coverage pyramid (what the `pyramid`
    /// feature channels read in constant time; see
    /// [`MineHypotheses::keep_pyramid`]).
    pub fn keep_pyramid(&mut self, on: bool) {
        self.state.hypotheses.keep_pyramid(on);
    }
    /// What the last action revealed (`None` after re-entering an open cell).
    pub fn last_opened(&self) -> Option<Opened> {
        self.last
    }

    /// Draw a pose and a safe start cell from `seed` without starting.
    /// Reserved pairs ([`Minesweeper::reserve`]) are redrawn, from the same
    /// generator, so without reservations the draw is as before.
    pub fn draw(&self, seed: u64) -> (usize, Cell) {
        let mut rng = StdRng::seed_from_u64(seed);
        loop {
            let pose_id = rng.random_range(0..self.table.len());
            let fp = self.table.footprint(pose_id);
            let n = self.cfg.rows * self.cfg.cols;
            // The k-th safe cell, k uniform over the safe cells.
            let k = rng.random_range(0..n - fp.len());
            let i = (0..n as u32).filter(|i| fp.binary_search(i).is_err()).nth(k).expect("k < safe cells");
            let start = Cell::new(i as usize / self.cfg.cols, i as usize % self.cfg.cols);
            // At most half the pairs are reserved, so this ends quickly.
            if !self.reserved.contains(&(pose_id, start)) {
                return (pose_id, start);
            }
        }
    }

    /// Start an episode with the structure at pose `pose_id` and the agent at
    /// `start`, which is opened. Errors if `start` is off the board or a mine.
    pub fn reset_to(&mut self, pose_id: usize, start: Cell) -> Result<(), EnvError> {
        if pose_id >= self.table.len() {
            return Err(EnvError::Config(format!("pose id {pose_id} >= {} poses", self.table.len())));
        }
        let (rows, cols) = (self.cfg.rows, self.cfg.cols);
        if start.row >= rows || start.col >= cols {
            return Err(EnvError::Config(format!("start {start:?} is off the {rows} x {cols} board")));
        }
        let mut mines = Grid::filled(rows, cols, false);
        for &f in self.table.footprint(pose_id) {
            mines.as_mut_slice()[f as usize] = true;
        }
        if mines[start] {
            return Err(EnvError::Config(format!("start {start:?} is a mine")));
        }
        let mut numbers = Grid::filled(rows, cols, 0u8);
        for i in 0..rows * cols {
            numbers.as_mut_slice()[i] = self.table.outcome(pose_id, mines.cell(i)) as u8;
        }
        self.truth = MineTruth { pose_id, pose: self.table.pose(pose_id), mines, numbers };
        self.state.opened.fill(None);
        self.state.hypotheses.reset();
        self.state.current = start;
        self.state.visits.fill(0);
        self.state.visits[start] = 1;
        self.state.since_shrink = 0;
        self.actions = 0;
        self.outcome = None;
        self.last = None;
        self.open(start);
        if self.state.hypotheses.len() == 1 {
            self.outcome = Some(Outcome::Success);
        }
        Ok(())
    }

    fn open(&mut self, c: Cell) -> Reveal {
        let reveal = if self.truth.mines[c] {
            Reveal::Mine
        } else {
            let n = self.truth.numbers[c];
            self.state.opened[c] = Some(n);
            Reveal::Number(n)
        };
        let obs = Opened { cell: c, reveal };
        self.state.hypotheses.observe(&obs);
        self.last = Some(obs);
        reveal
    }
}

impl Env for Minesweeper {
    type Action = Cell;
    type State = MineState;
    type Truth = MineTruth;

    fn reset(&mut self, seed: u64) {
        let (pose, start) = self.draw(seed);
        self.reset_to(pose, start).expect("drawn start is safe");
    }

    fn state(&self) -> &MineState {
        &self.state
    }

    fn truth(&self) -> &MineTruth {
        &self.truth
    }

    fn legal_actions(&self, out: &mut Vec<Cell>) {
        out.clear();
        out.extend(self.state.local_actions().map(|(_, c)| c));
        for c in self.state.global_actions() {
            if !self.state.is_local(c) {
                out.push(c);
            }
        }
    }

    fn step(&mut self, a: Cell) -> Result<Step, EnvError> {
        if self.outcome.is_some() {
            return Err(EnvError::EpisodeOver);
        }
        if !self.state.is_legal(a) {
            let why = if a.row >= self.cfg.rows || a.col >= self.cfg.cols {
                format!("off the {} x {} board", self.cfg.rows, self.cfg.cols)
            } else {
                "already open and not a neighbour of the current cell".into()
            };
            return Err(EnvError::IllegalAction { action: format!("open ({}, {})", a.row, a.col), why });
        }
        self.actions += 1;
        self.state.current = a;
        self.state.visits[a] += 1;
        let before = self.state.hypotheses.len();
        if self.state.is_open(a) {
            self.last = None;
        } else if self.open(a) == Reveal::Mine {
            self.outcome = Some(Outcome::Failure(FailureReason::Mine));
            return Ok(Step { terminated: true, truncated: false, outcome: self.outcome });
        }
        self.state.since_shrink =
            if self.state.hypotheses.len() < before { 0 } else { self.state.since_shrink + 1 };
        if self.state.hypotheses.len() == 1 {
            self.outcome = Some(Outcome::Success);
            return Ok(Step { terminated: true, truncated: false, outcome: self.outcome });
        }
        if self.actions >= self.cfg.max_actions {
            self.outcome = Some(Outcome::Failure(FailureReason::Budget));
            return Ok(Step { terminated: false, truncated: true, outcome: self.outcome });
        }
        Ok(Step { terminated: false, truncated: false, outcome: None })
    }

    fn actions_taken(&self) -> usize {
        self.actions
    }

    fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }
}

/// The minesweeper's actions and local features for the paper's decoders:
/// 8 direction classes for MC, the 8 neighbours (local) or every unopened
/// cell (global) as candidates for BE and B8, each read as a template of the
/// inverse distance map around the cell. The state and local templates are
/// read from the belief around the cell; only the global candidates compute
/// the whole-board maps.
pub struct MineActions {
    featurizer: TemplateFeaturizer,
    /// Reused buffers (a clone starts with its own).
    maps: Mutex<Option<FeatureMaps>>,
}

impl MineActions {
    pub fn new(featurizer: TemplateFeaturizer) -> Self {
        MineActions { featurizer, maps: Mutex::new(None) }
    }

    pub fn featurizer(&self) -> &TemplateFeaturizer {
        &self.featurizer
    }

    /// The template around `at`, read locally from the belief
    /// ([`TemplateFeaturizer::extract_local`]: the same values as the
    /// whole-board maps, at the cost of the neighbourhood).
    pub fn local_template(&self, s: &MineState, at: Cell, out: &mut Vec<f64>) {
        self.featurizer.extract_local(s.hypotheses(), at, s, out);
    }

    /// Compute the whole-board feature maps of `s` and run `f` on them (the
    /// global candidates of BE read every unopened cell; renders and tests).
    pub fn with_maps<R>(&self, s: &MineState, f: impl FnOnce(&FeatureMaps) -> R) -> R {
        let mut slot = self.maps.lock().unwrap_or_else(|e| e.into_inner());
        let maps = slot.get_or_insert_with(|| FeatureMaps::new(s.rows(), s.cols()));
        if maps.idt.rows() != s.rows() || maps.idt.cols() != s.cols() {
            *maps = FeatureMaps::new(s.rows(), s.cols());
        }
        maps.update(s.hypotheses(), self.featurizer.mine_probability);
        if self.featurizer.opened {
            for (o, c) in maps.observed.as_mut_slice().iter_mut().zip(s.opened().as_slice()) {
                *o = f64::from(u8::from(c.is_some()));
            }
        }
        if self.featurizer.visits {
            for (o, &v) in maps.visits.as_mut_slice().iter_mut().zip(s.visits.as_slice()) {
                *o = f64::from(v);
            }
        }
        maps.since_shrink = s.since_shrink;
        if self.featurizer.pyramid > 0 {
            maps.update_pyramid(s.hypotheses(), self.featurizer.pyramid);
        }
        f(maps)
    }
}

impl Clone for MineActions {
    fn clone(&self) -> Self {
        MineActions::new(self.featurizer.clone())
    }
}

impl LocalActionSpace<MineState> for MineActions {
    type Action = Cell;

    fn n_classes(&self) -> usize {
        DIRECTIONS.len()
    }
    fn state_dim(&self) -> usize {
        self.featurizer.dim()
    }
    fn candidate_dim(&self) -> usize {
        self.featurizer.dim()
    }

    fn class_action(&self, s: &MineState, k: usize) -> Option<Cell> {
        let (dr, dc) = DIRECTIONS[k];
        s.opened.offset(s.current, dr, dc)
    }

    fn action_class(&self, s: &MineState, a: Cell) -> Option<usize> {
        s.local_actions().find(|&(_, c)| c == a).map(|(k, _)| k)
    }

    fn state_features(&self, s: &MineState, out: &mut Vec<f64>) {
        self.local_template(s, s.current, out);
    }

    fn candidates(&self, s: &MineState, scope: Scope, actions: &mut Vec<Cell>, feats: &mut Vec<f64>) {
        actions.clear();
        feats.clear();
        match scope {
            Scope::Local => {
                actions.extend(s.local_actions().map(|(_, c)| c));
                self.featurizer.extract_local_many(s.hypotheses(), s.current, actions, s, feats);
            }
            Scope::Global => {
                actions.extend(s.global_actions());
                self.with_maps(s, |m| {
                    for &c in actions.iter() {
                        self.featurizer.extract(m, s.current, c, feats);
                    }
                });
            }
        }
    }
}

#[cfg(test)]
mod tests;
