//! The belief: a set of target poses consistent with every observation so far.

use crate::grid::Grid;

/// A hypothesis set over target poses whose footprints live on a grid.
///
/// Implementations keep the set *exact* and update it incrementally from each
/// new observation; the true pose is never removed (a property test in each
/// env checks this).
pub trait HypothesisSet {
    /// Number of poses still consistent.
    fn len(&self) -> usize;
    /// `true` when no pose is left (only possible with inconsistent input).
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Per cell: how many poses cover it (the whole-board map: BE, renders
    /// and CNN features read it).
    fn coverage(&self) -> &Grid<u32>;
    /// Rows and columns of the grid the footprints live on.
    fn dims(&self) -> (usize, usize) {
        let c = self.coverage();
        (c.rows(), c.cols())
    }
    /// How many poses cover cell index `i`. Sets that keep coverage
    /// incrementally answer without building the whole-board map, so the
    /// local features ([`crate::features::inverse_distance_at`]) cost what
    /// the neighbourhood costs.
    fn cover(&self, i: usize) -> u32 {
        self.coverage().as_slice()[i]
    }
    /// Squared Euclidean distance from `at` to the nearest covered cell
    /// (`None` when no cell is covered): by default the outward ring search
    /// of [`crate::features::nearest_site_sq`] over [`HypothesisSet::cover`].
    /// A set that knows its support is small may scan it instead; either
    /// way the answer is exact.
    fn nearest_covered_sq(&self, at: crate::grid::Cell) -> Option<usize> {
        let (rows, cols) = self.dims();
        crate::features::nearest_site_sq(rows, cols, at, |i| self.cover(i) > 0)
    }
    /// The sum of [`HypothesisSet::cover`] over the aligned block of
    /// `2^level x 2^level` cells whose top-left cell is `(br << level,
    /// bc << level)` (its on-grid part; level 0 is the cell): one entry of
    /// the coverage pyramid the multi-scale features read. By default
    /// summed cell by cell, the whole-board reference; a set that keeps the
    /// pyramid as its coverage changes answers in constant time.
    fn block_cover(&self, level: u32, br: usize, bc: usize) -> u64 {
        summed_block_cover(self, level, br, bc)
    }
    /// The sum of [`HypothesisSet::cover`] over the board (each pose counted
    /// once per cell it covers). By default summed cell by cell.
    fn cover_total(&self) -> u64 {
        let (rows, cols) = self.dims();
        (0..rows * cols).map(|i| u64::from(self.cover(i))).sum()
    }
    /// Per cell: the share of poses that cover it (the mine probability in
    /// minesweeper).
    fn probability(&self, out: &mut Grid<f64>) {
        let n = self.len().max(1) as f64;
        let cov = self.coverage();
        if out.rows() != cov.rows() || out.cols() != cov.cols() {
            *out = Grid::filled(cov.rows(), cov.cols(), 0.0);
        }
        for (o, &c) in out.as_mut_slice().iter_mut().zip(cov.as_slice()) {
            *o = f64::from(c) / n;
        }
    }
    /// Cells covered by at least one pose.
    fn support(&self, out: &mut Grid<bool>) {
        let cov = self.coverage();
        if out.rows() != cov.rows() || out.cols() != cov.cols() {
            *out = Grid::filled(cov.rows(), cov.cols(), false);
        }
        for (o, &c) in out.as_mut_slice().iter_mut().zip(cov.as_slice()) {
            *o = c > 0;
        }
    }
}

/// [`HypothesisSet::block_cover`] summed cell by cell (its default, and the
/// reference a kept pyramid is tested against).
pub fn summed_block_cover<H: HypothesisSet + ?Sized>(h: &H, level: u32, br: usize, bc: usize) -> u64 {
    let (rows, cols) = h.dims();
    let (r0, c0) = (br << level, bc << level);
    let (r1, c1) = (((br + 1) << level).min(rows), ((bc + 1) << level).min(cols));
    (r0..r1).flat_map(|r| (c0..c1).map(move |c| r * cols + c)).map(|i| u64::from(h.cover(i))).sum()
}

/// Updating a hypothesis set from an observation of type `O`.
pub trait Observe<O> {
    /// Make the set consistent with `obs`; returns how many poses were removed.
    fn observe(&mut self, obs: &O) -> usize;
}
