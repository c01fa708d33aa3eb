//! A dense row-major grid and the cell arithmetic every grid world shares.

use serde::{Deserialize, Serialize};

/// A cell of a grid, by row and column.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    pub row: usize,
    pub col: usize,
}

impl Cell {
    pub const fn new(row: usize, col: usize) -> Self {
        Cell { row, col }
    }
}

/// The 8-neighbourhood offsets (dr, dc), clockwise from north:
/// N, NE, E, SE, S, SW, W, NW. Class `k` of a direction-valued decoder is
/// `DIRECTIONS[k]`.
pub const DIRECTIONS: [(isize, isize); 8] =
    [(-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1)];

/// Short names of [`DIRECTIONS`], for traces and tables.
pub const DIRECTION_NAMES: [&str; 8] = ["N", "NE", "E", "SE", "S", "SW", "W", "NW"];

/// A dense grid of `T`, row-major.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grid<T> {
    rows: usize,
    cols: usize,
    data: Vec<T>,
}

impl<T: Clone> Grid<T> {
    /// A `rows x cols` grid filled with `value`.
    pub fn filled(rows: usize, cols: usize, value: T) -> Self {
        Grid { rows, cols, data: vec![value; rows * cols] }
    }

    /// Set every cell to `value`, keeping the allocation.
    pub fn fill(&mut self, value: T) {
        self.data.iter_mut().for_each(|v| *v = value.clone());
    }
}

impl<T> Grid<T> {
    /// Wrap row-major `data`; `None` if the length is not `rows * cols`.
    pub fn from_vec(rows: usize, cols: usize, data: Vec<T>) -> Option<Self> {
        (data.len() == rows * cols).then_some(Grid { rows, cols, data })
    }
    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn len(&self) -> usize {
        self.data.len()
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }
    /// Row-major index of a cell.
    #[inline]
    pub fn index(&self, c: Cell) -> usize {
        c.row * self.cols + c.col
    }
    /// The cell of a row-major index.
    #[inline]
    pub fn cell(&self, i: usize) -> Cell {
        Cell::new(i / self.cols, i % self.cols)
    }
    #[inline]
    pub fn get(&self, c: Cell) -> &T {
        &self.data[c.row * self.cols + c.col]
    }
    #[inline]
    pub fn get_mut(&mut self, c: Cell) -> &mut T {
        &mut self.data[c.row * self.cols + c.col]
    }
    /// The cell at signed offset `(dr, dc)` from `c`, if on the grid.
    #[inline]
    pub fn offset(&self, c: Cell, dr: isize, dc: isize) -> Option<Cell> {
        let r = c.row as isize + dr;
        let k = c.col as isize + dc;
        (r >= 0 && k >= 0 && (r as usize) < self.rows && (k as usize) < self.cols)
            .then(|| Cell::new(r as usize, k as usize))
    }
    /// The on-grid 8-neighbours of `c` with their direction index.
    pub fn neighbours(&self, c: Cell) -> impl Iterator<Item = (usize, Cell)> + '_ {
        DIRECTIONS.iter().enumerate().filter_map(move |(k, &(dr, dc))| self.offset(c, dr, dc).map(|n| (k, n)))
    }
}

impl<T> std::ops::Index<Cell> for Grid<T> {
    type Output = T;
    fn index(&self, c: Cell) -> &T {
        self.get(c)
    }
}

impl<T> std::ops::IndexMut<Cell> for Grid<T> {
    fn index_mut(&mut self, c: Cell) -> &mut T {
        self.get_mut(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours_clip_at_edges() {
        let g = Grid::filled(3, 4, 0u8);
        assert_eq!(g.neighbours(Cell::new(0, 0)).count(), 3);
        assert_eq!(g.neighbours(Cell::new(1, 1)).count(), 8);
        assert_eq!(g.neighbours(Cell::new(2, 3)).count(), 3);
        let dirs: Vec<usize> = g.neighbours(Cell::new(0, 0)).map(|(k, _)| k).collect();
        assert_eq!(dirs, vec![2, 3, 4]);
    }
}
