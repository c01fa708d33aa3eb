//! Features read locally from maps computed on the hypothesis set.
//!
//! [`FeatureMaps`] turns a belief into grids (the inverse distance transform
//! of the set's support and, optionally, the per-cell probability);
//! [`TemplateFeaturizer`] reads a k x k patch of every channel around a cell,
//! padding off-grid cells with a fixed value. The paper's feature is the 3 x 3
//! inverse-distance template.

use crate::edt::DistanceTransform;
use crate::grid::{Cell, Grid};
use crate::hypothesis::HypothesisSet;
use serde::{Deserialize, Serialize};

/// Grids computed once per decision from the belief.
#[derive(Clone, Debug)]
pub struct FeatureMaps {
    /// `1 / (1 + d)`, `d` the distance to the nearest cell any hypothesis covers.
    pub idt: Grid<f64>,
    /// Share of hypotheses covering each cell (kept only when asked for).
    pub probability: Grid<f64>,
    /// What the agent has observed where, filled by the env's action space
    /// (minesweeper: 1 on opened cells) when the `opened` channel is on.
    pub observed: Grid<f64>,
    support: Grid<bool>,
    dt: DistanceTransform,
}

impl FeatureMaps {
    pub fn new(rows: usize, cols: usize) -> Self {
        FeatureMaps {
            idt: Grid::filled(rows, cols, 0.0),
            probability: Grid::filled(rows, cols, 0.0),
            observed: Grid::filled(rows, cols, 0.0),
            support: Grid::filled(rows, cols, false),
            dt: DistanceTransform::new(),
        }
    }

    /// Recompute the maps from `h`; the probability map only if `with_probability`.
    pub fn update<H: HypothesisSet>(&mut self, h: &H, with_probability: bool) {
        h.support(&mut self.support);
        self.dt.inverse(&self.support, &mut self.idt);
        if with_probability {
            h.probability(&mut self.probability);
        }
    }
}

/// k x k templates around a cell, one block per channel (inverse distance,
/// then the optional probability and observed channels), row-major within a
/// block: a CNN reads the vector as `channels x size x size`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TemplateFeaturizer {
    /// Template side, odd (the paper: 3).
    pub size: usize,
    /// Value of off-grid cells.
    pub padding: f64,
    /// Add the probability channel after the inverse distance channel.
    pub mine_probability: bool,
    /// Add the observed-cells channel (1 where opened) last.
    pub opened: bool,
}

impl Default for TemplateFeaturizer {
    fn default() -> Self {
        TemplateFeaturizer { size: 3, padding: 0.0, mine_probability: false, opened: false }
    }
}

impl TemplateFeaturizer {
    /// Check the settings; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.size == 0 || self.size.is_multiple_of(2) {
            return Err(format!(
                "features.size = {}: the template side must be odd and positive (1, 3, 5, …)",
                self.size
            ));
        }
        crate::check::count("features.size", self.size, 1, crate::check::limits::TEMPLATE)?;
        if !self.padding.is_finite() {
            return Err(format!("features.padding = {}: must be a finite number", self.padding));
        }
        Ok(())
    }

    pub fn channels(&self) -> usize {
        1 + usize::from(self.mine_probability) + usize::from(self.opened)
    }

    /// Length of one feature vector.
    pub fn dim(&self) -> usize {
        self.size * self.size * self.channels()
    }

    /// Append the template around `at` to `out`.
    pub fn extract(&self, maps: &FeatureMaps, at: Cell, out: &mut Vec<f64>) {
        read_patch(&maps.idt, at, self.size, self.padding, out);
        if self.mine_probability {
            read_patch(&maps.probability, at, self.size, self.padding, out);
        }
        if self.opened {
            read_patch(&maps.observed, at, self.size, self.padding, out);
        }
    }
}

/// Append the `k x k` patch of `map` centred on `at` (row-major), off-grid
/// cells as `pad`.
pub fn read_patch(map: &Grid<f64>, at: Cell, k: usize, pad: f64, out: &mut Vec<f64>) {
    let h = (k / 2) as isize;
    for dr in -h..=h {
        for dc in -h..=h {
            out.push(map.offset(at, dr, dc).map_or(pad, |c| map[c]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patch_pads_off_grid() {
        let g = Grid::from_vec(2, 2, vec![1.0, 2.0, 3.0, 4.0]).unwrap();
        let mut out = Vec::new();
        read_patch(&g, Cell::new(0, 0), 3, -1.0, &mut out);
        assert_eq!(out, vec![-1.0, -1.0, -1.0, -1.0, 1.0, 2.0, -1.0, 3.0, 4.0]);
    }

    #[test]
    fn validation_names_the_field() {
        let f = TemplateFeaturizer { size: 4, ..Default::default() };
        assert!(f.validate().unwrap_err().contains("features.size = 4"));
        assert_eq!(TemplateFeaturizer { mine_probability: true, ..Default::default() }.dim(), 18);
    }
}
