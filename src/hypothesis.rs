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
    /// Per cell: how many poses cover it.
    fn coverage(&self) -> &Grid<u32>;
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

/// Updating a hypothesis set from an observation of type `O`.
pub trait Observe<O> {
    /// Make the set consistent with `obs`; returns how many poses were removed.
    fn observe(&mut self, obs: &O) -> usize;
}
