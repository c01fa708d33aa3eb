//! Structure poses and the exact hypothesis set over them.

use super::shape::Shape;
use hypodagger::grid::{Cell, Grid};
use hypodagger::{HypothesisSet, Observe};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::sync::{Arc, OnceLock};

/// A placement of the structure: the top-left of the rotated shape's
/// bounding box, and the rotation in degrees (clockwise).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Pose {
    pub row: usize,
    pub col: usize,
    pub rotation: u32,
}

/// Outcome index of opening a mine in [`MineHypotheses::outcome_histograms`].
pub const MINE_OUTCOME: usize = 9;

/// Every distinct pose of a shape on a board, with its footprint.
/// Poses whose footprints coincide (the H under 180 degrees) are kept once.
#[derive(Clone, Debug)]
pub struct PoseTable {
    rows: usize,
    cols: usize,
    k: usize,
    poses: Vec<Pose>,
    /// `k` cell indices per pose, sorted.
    cells: Vec<u32>,
    /// Bounding box per pose: (row0, col0, row1, col1), inclusive.
    bbox: Vec<[u32; 4]>,
    /// Per cell, the poses covering it (the inverted index), ascending.
    covering: CellLists,
    /// Per cell, the poses with a non-zero outcome there (a footprint cell
    /// in its 3 x 3 neighbourhood), ascending: the only poses an opening of
    /// the cell can tell apart from "0".
    near: CellLists,
}

/// One ascending list of pose ids per cell, stored flat.
#[derive(Clone, Debug, Default)]
struct CellLists {
    start: Vec<u32>,
    ids: Vec<u32>,
}

impl CellLists {
    /// Lists from `(cell, pose)` pairs produced in ascending pose order.
    fn build(cells: usize, each: impl Fn(&mut dyn FnMut(usize, u32))) -> CellLists {
        let mut count = vec![0u32; cells + 1];
        each(&mut |cell, _| count[cell + 1] += 1);
        for i in 0..cells {
            count[i + 1] += count[i];
        }
        let mut ids = vec![0u32; count[cells] as usize];
        let mut next = count.clone();
        each(&mut |cell, id| {
            ids[next[cell] as usize] = id;
            next[cell] += 1;
        });
        CellLists { start: count, ids }
    }

    #[inline]
    fn of(&self, cell: usize) -> &[u32] {
        &self.ids[self.start[cell] as usize..self.start[cell + 1] as usize]
    }
}

impl PoseTable {
    /// Enumerate the poses of `shape` under each of `rotations` on a
    /// `rows x cols` board.
    pub fn new(rows: usize, cols: usize, shape: &Shape, rotations: &[u32]) -> PoseTable {
        let mut seen = HashSet::new();
        let mut t = PoseTable {
            rows,
            cols,
            k: shape.len(),
            poses: Vec::new(),
            cells: Vec::new(),
            bbox: Vec::new(),
            covering: CellLists::default(),
            near: CellLists::default(),
        };
        for &rot in rotations {
            let s = shape.rotated(rot);
            if s.height() > rows || s.width() > cols {
                continue;
            }
            for r in 0..=rows - s.height() {
                for c in 0..=cols - s.width() {
                    let mut fp: Vec<u32> =
                        s.cells().iter().map(|&(dr, dc)| ((r + dr) * cols + c + dc) as u32).collect();
                    fp.sort_unstable();
                    if !seen.insert(fp.clone()) {
                        continue;
                    }
                    t.poses.push(Pose { row: r, col: c, rotation: rot });
                    t.cells.extend_from_slice(&fp);
                    t.bbox.push([
                        r as u32,
                        c as u32,
                        (r + s.height() - 1) as u32,
                        (c + s.width() - 1) as u32,
                    ]);
                }
            }
        }
        let n = rows * cols;
        t.covering = CellLists::build(n, |put| {
            for id in 0..t.len() {
                for &f in t.footprint(id) {
                    put(f as usize, id as u32);
                }
            }
        });
        t.near = CellLists::build(n, |put| {
            for id in 0..t.len() {
                let [r0, c0, r1, c1] = t.bbox[id];
                for r in r0.saturating_sub(1) as usize..=(r1 as usize + 1).min(rows - 1) {
                    for c in c0.saturating_sub(1) as usize..=(c1 as usize + 1).min(cols - 1) {
                        if t.outcome(id, Cell::new(r, c)) != 0 {
                            put(r * cols + c, id as u32);
                        }
                    }
                }
            }
        });
        t
    }

    /// The poses covering cell index `i`, ascending.
    pub fn covering(&self, i: usize) -> &[u32] {
        self.covering.of(i)
    }

    /// The poses whose outcome at cell index `i` is not 0 (a mine or a
    /// non-zero number), ascending.
    pub fn near(&self, i: usize) -> &[u32] {
        self.near.of(i)
    }

    pub fn len(&self) -> usize {
        self.poses.len()
    }
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }
    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// Cells per footprint.
    pub fn shape_len(&self) -> usize {
        self.k
    }
    pub fn pose(&self, id: usize) -> Pose {
        self.poses[id]
    }
    /// The id of a pose, if it is in the table (a duplicate footprint maps to
    /// the id of the first pose with that footprint).
    pub fn id_of(&self, pose: Pose, shape: &Shape) -> Option<usize> {
        let s = shape.rotated(pose.rotation);
        let mut fp: Vec<u32> =
            s.cells().iter().map(|&(dr, dc)| ((pose.row + dr) * self.cols + pose.col + dc) as u32).collect();
        fp.sort_unstable();
        (0..self.len()).find(|&i| self.footprint(i) == fp.as_slice())
    }
    /// Footprint cell indices of pose `id`, sorted.
    #[inline]
    pub fn footprint(&self, id: usize) -> &[u32] {
        &self.cells[id * self.k..(id + 1) * self.k]
    }
    /// Whether pose `id` covers cell index `i`.
    #[inline]
    pub fn covers(&self, id: usize, i: u32) -> bool {
        self.footprint(id).binary_search(&i).is_ok()
    }
    /// What opening `cell` would reveal if the structure were at pose `id`:
    /// [`MINE_OUTCOME`], or the number of footprint cells in its 8-neighbourhood.
    #[inline]
    pub fn outcome(&self, id: usize, cell: Cell) -> usize {
        let [r0, c0, r1, c1] = self.bbox[id];
        let (r, c) = (cell.row as u32, cell.col as u32);
        if r + 1 < r0 || r > r1 + 1 || c + 1 < c0 || c > c1 + 1 {
            return 0;
        }
        let mut n = 0;
        for &f in self.footprint(id) {
            let (fr, fc) = (f / self.cols as u32, f % self.cols as u32);
            if fr == r && fc == c {
                return MINE_OUTCOME;
            }
            if fr.abs_diff(r) <= 1 && fc.abs_diff(c) <= 1 {
                n += 1;
            }
        }
        n
    }
}

/// What the agent learns from opening a cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Reveal {
    /// A safe cell and the number of mines in its 8-neighbourhood.
    Number(u8),
    /// The cell was a mine.
    Mine,
}

/// One observation: a cell and what opening it revealed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Opened {
    pub cell: Cell,
    pub reveal: Reveal,
}

/// The exact set of poses consistent with every opened cell, updated at the
/// cost of the opened cell's neighbourhood, not of the board.
///
/// Two representations, both exact:
/// * *every pose but the removed ones* — the start of an episode. Opening a
///   cell that shows 0 removes the poses of [`PoseTable::near`] for it (each
///   pose is stamped removed and its footprint's coverage decremented);
/// * *a list* — the first opening that shows a non-zero number (or a mine)
///   keeps only poses near (covering) that cell, so the set is rebuilt from
///   that short list and never filtered pose by pose.
///
/// Stamps are compared with an epoch that a reset or a rebuild advances, so
/// nothing is cleared cell by cell: a cell's coverage is its stamped value,
/// else the full table's (first form) or 0 (list). The whole-board coverage
/// map and the ascending list of alive ids are built only when asked for
/// ([`HypothesisSet::coverage`], [`MineHypotheses::alive`]), and kept until
/// the next observation.
///
/// The coverage pyramid (the cover summed over aligned `2^l x 2^l` blocks,
/// [`HypothesisSet::block_cover`]) is kept, once asked for
/// ([`MineHypotheses::keep_pyramid`]), the same way as the coverage: every
/// footprint change updates one block per level, stamped per epoch, so a
/// query costs O(1) whatever the board's size. It is off by default (it
/// costs each footprint change one write per level); off, a query sums
/// the block's cells.
#[derive(Clone, Debug)]
pub struct MineHypotheses {
    table: Arc<PoseTable>,
    len: usize,
    listed: bool,
    /// The set, ascending, when `listed`.
    list: Vec<u32>,
    epoch: u32,
    /// Per pose: `== epoch` marks a removed pose (first form) or an alive one (list).
    mark: Vec<u32>,
    /// Per cell: the coverage where `cov_mark == epoch`.
    cov: Vec<u32>,
    cov_mark: Vec<u32>,
    /// Full coverage of the table (every pose), shared.
    full_cov: Arc<Vec<u32>>,
    alive_ids: OnceLock<Vec<u32>>,
    coverage_map: OnceLock<Grid<u32>>,
    /// The covered cells, ascending, while `listed` (built on first use).
    support_cells: OnceLock<Vec<u32>>,
    /// Whether the pyramid is kept.
    pyr_on: bool,
    /// Where each level's blocks start in the flat pyramid, and its columns.
    pyr_layout: Arc<Vec<(usize, usize)>>,
    /// Per block: the block's cover where `pyr_mark == epoch`.
    pyr: Vec<u32>,
    pyr_mark: Vec<u32>,
    /// The full table's block cover, shared.
    pyr_full: Arc<Vec<u32>>,
}

/// The flat index of the level `l + 1` block holding cell `(r, c)`, by the
/// pyramid's layout (each level's start and columns).
#[inline]
fn pyramid_block(layout: &[(usize, usize)], l: usize, r: usize, c: usize) -> usize {
    let (start, bcols) = layout[l];
    start + (r >> (l + 1)) * bcols + (c >> (l + 1))
}

/// Levels of the pyramid a `rows x cols` board keeps: up to the first whose
/// one block covers the board.
fn pyramid_levels(rows: usize, cols: usize) -> usize {
    let side = rows.max(cols);
    (1..).find(|&l| (1usize << l) >= side).expect("a level covers any board")
}

impl MineHypotheses {
    /// Every pose of the table.
    pub fn full(table: Arc<PoseTable>) -> Self {
        let n = table.rows * table.cols;
        let full_cov: Arc<Vec<u32>> = Arc::new((0..n).map(|i| table.covering(i).len() as u32).collect());
        let mut layout = Vec::new();
        let mut blocks = 0;
        for l in 1..=pyramid_levels(table.rows, table.cols) {
            let bcols = table.cols.div_ceil(1 << l);
            layout.push((blocks, bcols));
            blocks += table.rows.div_ceil(1 << l) * bcols;
        }
        let mut pyr_full = vec![0u32; blocks];
        for (i, &c) in full_cov.iter().enumerate() {
            let (r, col) = (i / table.cols, i % table.cols);
            for l in 0..layout.len() {
                pyr_full[pyramid_block(&layout, l, r, col)] += c;
            }
        }
        MineHypotheses {
            len: table.len(),
            listed: false,
            list: Vec::new(),
            epoch: 1,
            mark: vec![0; table.len()],
            cov: vec![0; n],
            cov_mark: vec![0; n],
            full_cov,
            alive_ids: OnceLock::new(),
            coverage_map: OnceLock::new(),
            support_cells: OnceLock::new(),
            pyr_on: false,
            pyr_layout: Arc::new(layout),
            pyr: vec![0; blocks],
            pyr_mark: vec![0; blocks],
            pyr_full: Arc::new(pyr_full),
            table,
        }
    }

    /// Back to every pose of the table, in constant time.
    pub fn reset(&mut self) {
        self.advance();
        self.listed = false;
        self.list.clear();
        self.len = self.table.len();
    }

    /// A new epoch: every stamp goes stale.
    fn advance(&mut self) {
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.mark.fill(0);
            self.cov_mark.fill(0);
            self.pyr_mark.fill(0);
            self.epoch = 1;
        }
        self.forget();
    }

    /// Drop what was built from the set (it changed).
    fn forget(&mut self) {
        self.alive_ids.take();
        self.coverage_map.take();
        self.support_cells.take();
    }

    pub fn table(&self) -> &Arc<PoseTable> {
        &self.table
    }

    /// Keep the coverage pyramid from now on (rebuilt here from the current
    /// coverage), or stop keeping it. The multi-scale features turn it on.
    pub fn keep_pyramid(&mut self, on: bool) {
        if on && !self.pyr_on {
            let cols = self.table.cols;
            let layout = self.pyr_layout.clone();
            for (l, &(start, _)) in layout.iter().enumerate() {
                let end = layout.get(l + 1).map_or(self.pyr.len(), |n| n.0);
                self.pyr[start..end].fill(0);
                self.pyr_mark[start..end].fill(self.epoch);
            }
            for i in 0..self.table.rows * cols {
                let v = self.cover_at(i);
                let (r, c) = (i / cols, i % cols);
                for l in 0..layout.len() {
                    self.pyr[pyramid_block(&layout, l, r, c)] += v;
                }
            }
        }
        self.pyr_on = on;
    }

    /// Whether the coverage pyramid is kept.
    pub fn keeps_pyramid(&self) -> bool {
        self.pyr_on
    }

    /// Ids of the poses still consistent, ascending (built on first call
    /// after an observation while the set is in its first form).
    pub fn alive(&self) -> &[u32] {
        if self.listed {
            return &self.list;
        }
        self.alive_ids
            .get_or_init(|| (0..self.table.len() as u32).filter(|&p| self.contains(p as usize)).collect())
    }

    pub fn contains(&self, id: usize) -> bool {
        (self.mark[id] == self.epoch) == self.listed
    }

    /// How many poses cover cell index `i`, in constant time.
    #[inline]
    pub fn cover_at(&self, i: usize) -> u32 {
        if self.cov_mark[i] == self.epoch {
            self.cov[i]
        } else if self.listed {
            0
        } else {
            self.full_cov[i]
        }
    }

    /// The cover of flat pyramid block `b`, in constant time.
    #[inline]
    fn pyramid_at(&self, b: usize) -> u32 {
        if self.pyr_mark[b] == self.epoch {
            self.pyr[b]
        } else if self.listed {
            0
        } else {
            self.pyr_full[b]
        }
    }

    fn add_footprint(&mut self, id: usize, up: bool) {
        for &f in self.table.footprint(id) {
            let f = f as usize;
            let v = self.cover_at(f);
            self.cov[f] = if up { v + 1 } else { v - 1 };
            self.cov_mark[f] = self.epoch;
        }
        if self.pyr_on {
            self.add_footprint_blocks(id, up);
        }
    }

    /// The pyramid's side of [`MineHypotheses::add_footprint`].
    fn add_footprint_blocks(&mut self, id: usize, up: bool) {
        let cols = self.table.cols;
        let layout = self.pyr_layout.clone();
        for &f in self.table.footprint(id) {
            let f = f as usize;
            let (r, c) = (f / cols, f % cols);
            for l in 0..layout.len() {
                let b = pyramid_block(&layout, l, r, c);
                let v = self.pyramid_at(b);
                self.pyr[b] = if up { v + 1 } else { v - 1 };
                self.pyr_mark[b] = self.epoch;
            }
        }
    }

    /// The histogram over the set of what opening cell `cell` would reveal
    /// (index 0..=8 a number, [`MINE_OUTCOME`] a mine), from the poses near
    /// the cell only (or the list, when shorter).
    pub fn outcome_histogram(&self, cell: Cell) -> [u32; 10] {
        let t = &*self.table;
        let i = cell.row * t.cols + cell.col;
        let mut h = [0u32; 10];
        h[0] = self.len as u32;
        let mut count = |id: usize| {
            let o = t.outcome(id, cell);
            if o != 0 {
                h[0] -= 1;
                h[o] += 1;
            }
        };
        let near = t.near(i);
        if self.listed && self.list.len() < near.len() {
            self.list.iter().for_each(|&id| count(id as usize));
        } else {
            near.iter().filter(|&&id| self.contains(id as usize)).for_each(|&id| count(id as usize));
        }
        h
    }

    /// Per cell, the histogram over the hypothesis set of what opening it
    /// would reveal: index 0..=8 a number, [`MINE_OUTCOME`] a mine.
    /// One pass over the set, touching only each pose's neighbourhood.
    pub fn outcome_histograms(&self, out: &mut Vec<[u32; 10]>) {
        let t = &*self.table;
        let n = self.len as u32;
        out.clear();
        out.resize(t.rows * t.cols, [0; 10]);
        for h in out.iter_mut() {
            h[0] = n;
        }
        for &id in self.alive() {
            let id = id as usize;
            let [r0, c0, r1, c1] = t.bbox[id];
            let rr0 = r0.saturating_sub(1) as usize;
            let cc0 = c0.saturating_sub(1) as usize;
            let rr1 = (r1 as usize + 1).min(t.rows - 1);
            let cc1 = (c1 as usize + 1).min(t.cols - 1);
            for r in rr0..=rr1 {
                for c in cc0..=cc1 {
                    let o = t.outcome(id, Cell::new(r, c));
                    if o != 0 {
                        let h = &mut out[r * t.cols + c];
                        h[0] -= 1;
                        h[o] += 1;
                    }
                }
            }
        }
    }
}

fn consistent(t: &PoseTable, id: usize, obs: &Opened) -> bool {
    let o = t.outcome(id, obs.cell);
    match obs.reveal {
        Reveal::Mine => o == MINE_OUTCOME,
        Reveal::Number(k) => o == k as usize,
    }
}

impl HypothesisSet for MineHypotheses {
    fn len(&self) -> usize {
        self.len
    }

    fn coverage(&self) -> &Grid<u32> {
        self.coverage_map.get_or_init(|| {
            let (rows, cols) = (self.table.rows, self.table.cols);
            Grid::from_vec(rows, cols, (0..rows * cols).map(|i| self.cover_at(i)).collect())
                .expect("rows x cols values")
        })
    }

    fn dims(&self) -> (usize, usize) {
        (self.table.rows, self.table.cols)
    }

    fn cover(&self, i: usize) -> u32 {
        self.cover_at(i)
    }

    /// From the pyramid kept with the coverage (summed cell by cell when it
    /// is not kept); above its top level the one block holds the board.
    fn block_cover(&self, level: u32, br: usize, bc: usize) -> u64 {
        let (rows, cols) = (self.table.rows, self.table.cols);
        if !self.pyr_on {
            return hypodagger::hypothesis::summed_block_cover(self, level, br, bc);
        }
        if level == 0 {
            return u64::from(self.cover_at(br * cols + bc));
        }
        let l = level as usize;
        if l > self.pyr_layout.len() {
            return if br == 0 && bc == 0 { self.cover_total() } else { 0 };
        }
        debug_assert!(br < rows.div_ceil(1 << l) && bc < cols.div_ceil(1 << l));
        let (start, bcols) = self.pyr_layout[l - 1];
        u64::from(self.pyramid_at(start + br * bcols + bc))
    }

    /// Every pose covers as many cells as the shape has mines.
    fn cover_total(&self) -> u64 {
        (self.len * self.table.shape_len()) as u64
    }

    /// In the list form the support is a few footprints: scan its cells
    /// (a bound independent of how far `at` is from them); in the first form
    /// the covered cells are dense and the outward ring search stops early.
    fn nearest_covered_sq(&self, at: Cell) -> Option<usize> {
        let cols = self.table.cols;
        if !self.listed {
            return hypodagger::features::nearest_site_sq(self.table.rows, cols, at, |i| {
                self.cover_at(i) > 0
            });
        }
        let cells = self.support_cells.get_or_init(|| {
            let mut v: Vec<u32> =
                self.list.iter().flat_map(|&id| self.table.footprint(id as usize).iter().copied()).collect();
            v.sort_unstable();
            v.dedup();
            v
        });
        cells
            .iter()
            .map(|&i| {
                let (r, c) = (i as usize / cols, i as usize % cols);
                r.abs_diff(at.row).pow(2) + c.abs_diff(at.col).pow(2)
            })
            .min()
    }
}

impl Observe<Opened> for MineHypotheses {
    fn observe(&mut self, obs: &Opened) -> usize {
        let before = self.len;
        let table = self.table.clone();
        let t = &*table;
        let i = obs.cell.row * t.cols + obs.cell.col;
        if self.listed {
            let mut list = std::mem::take(&mut self.list);
            list.retain(|&id| {
                let keep = consistent(t, id as usize, obs);
                if !keep {
                    self.mark[id as usize] = 0;
                    self.add_footprint(id as usize, false);
                }
                keep
            });
            self.len = list.len();
            self.list = list;
        } else if obs.reveal == Reveal::Number(0) {
            // Exactly the poses near the cell disagree with a 0.
            for &id in t.near(i) {
                if self.mark[id as usize] != self.epoch {
                    self.mark[id as usize] = self.epoch;
                    self.add_footprint(id as usize, false);
                    self.len -= 1;
                }
            }
        } else {
            // A number or a mine: only poses near (covering) the cell agree.
            let from = if obs.reveal == Reveal::Mine { t.covering(i) } else { t.near(i) };
            let mut list = std::mem::take(&mut self.list);
            list.clear();
            list.extend(
                from.iter()
                    .copied()
                    .filter(|&id| self.contains(id as usize) && consistent(t, id as usize, obs)),
            );
            self.advance();
            self.listed = true;
            for &id in &list {
                self.mark[id as usize] = self.epoch;
                self.add_footprint(id as usize, true);
            }
            self.len = list.len();
            self.list = list;
        }
        if self.len != before {
            self.forget();
        }
        before - self.len
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(n: usize) -> Arc<PoseTable> {
        let s = Shape::parse(&["#.#".into(), "###".into(), "#.#".into()]).unwrap();
        Arc::new(PoseTable::new(n, n, &s, &[0, 90]))
    }

    #[test]
    fn pose_count_10x10() {
        // 8 x 8 anchors for each of the two distinct rotations.
        assert_eq!(table(10).len(), 128);
        let s = Shape::parse(&["#.#".into(), "###".into(), "#.#".into()]).unwrap();
        // 180 degrees coincides with 0: no new footprints.
        assert_eq!(PoseTable::new(10, 10, &s, &[0, 90, 180, 270]).len(), 128);
    }

    #[test]
    fn outcome_counts_neighbours() {
        let t = table(10);
        let id = t
            .id_of(
                Pose { row: 2, col: 2, rotation: 0 },
                &Shape::parse(&["#.#".into(), "###".into(), "#.#".into()]).unwrap(),
            )
            .unwrap();
        assert_eq!(t.outcome(id, Cell::new(2, 3)), 5); // the notch above the bar
        assert_eq!(t.outcome(id, Cell::new(3, 3)), MINE_OUTCOME);
        assert_eq!(t.outcome(id, Cell::new(0, 0)), 0);
        assert_eq!(t.outcome(id, Cell::new(1, 1)), 1);
    }

    #[test]
    fn histograms_match_direct_counts() {
        let h = MineHypotheses::full(table(8));
        let mut hist = Vec::new();
        h.outcome_histograms(&mut hist);
        for (i, got) in hist.iter().enumerate() {
            let cell = Cell::new(i / 8, i % 8);
            let mut direct = [0u32; 10];
            for &id in h.alive() {
                direct[h.table().outcome(id as usize, cell)] += 1;
            }
            assert_eq!(*got, direct, "cell {cell:?}");
        }
    }
}
