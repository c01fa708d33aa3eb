//! Structure poses and the exact hypothesis set over them.

use super::shape::Shape;
use hypodagger::grid::{Cell, Grid};
use hypodagger::{HypothesisSet, Observe};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::sync::Arc;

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
}

impl PoseTable {
    /// Enumerate the poses of `shape` under each of `rotations` on a
    /// `rows x cols` board.
    pub fn new(rows: usize, cols: usize, shape: &Shape, rotations: &[u32]) -> PoseTable {
        let mut seen = HashSet::new();
        let mut t =
            PoseTable { rows, cols, k: shape.len(), poses: Vec::new(), cells: Vec::new(), bbox: Vec::new() };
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
        t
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

/// The exact set of poses consistent with every opened cell, updated
/// incrementally: each observation filters the current set, never the full
/// table, and per-cell coverage is decremented for every removed pose.
#[derive(Clone, Debug)]
pub struct MineHypotheses {
    table: Arc<PoseTable>,
    alive: Vec<u32>,
    coverage: Grid<u32>,
}

impl MineHypotheses {
    /// Every pose of the table.
    pub fn full(table: Arc<PoseTable>) -> Self {
        let mut coverage = Grid::filled(table.rows, table.cols, 0u32);
        for id in 0..table.len() {
            for &f in table.footprint(id) {
                coverage.as_mut_slice()[f as usize] += 1;
            }
        }
        MineHypotheses { alive: (0..table.len() as u32).collect(), table, coverage }
    }

    pub fn table(&self) -> &Arc<PoseTable> {
        &self.table
    }
    /// Ids of the poses still consistent, ascending.
    pub fn alive(&self) -> &[u32] {
        &self.alive
    }
    pub fn contains(&self, id: usize) -> bool {
        self.alive.binary_search(&(id as u32)).is_ok()
    }

    /// Per cell, the histogram over the hypothesis set of what opening it
    /// would reveal: index 0..=8 a number, [`MINE_OUTCOME`] a mine.
    /// One pass over the set, touching only each pose's neighbourhood.
    pub fn outcome_histograms(&self, out: &mut Vec<[u32; 10]>) {
        let t = &*self.table;
        let n = self.alive.len() as u32;
        out.clear();
        out.resize(t.rows * t.cols, [0; 10]);
        for h in out.iter_mut() {
            h[0] = n;
        }
        for &id in &self.alive {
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
        self.alive.len()
    }

    fn coverage(&self) -> &Grid<u32> {
        &self.coverage
    }
}

impl Observe<Opened> for MineHypotheses {
    fn observe(&mut self, obs: &Opened) -> usize {
        let before = self.alive.len();
        let t = &*self.table;
        let cov = self.coverage.as_mut_slice();
        self.alive.retain(|&id| {
            let keep = consistent(t, id as usize, obs);
            if !keep {
                for &f in t.footprint(id as usize) {
                    cov[f as usize] -= 1;
                }
            }
            keep
        });
        before - self.alive.len()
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
