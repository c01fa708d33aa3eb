//! Features read locally from maps computed on the hypothesis set.
//!
//! [`FeatureMaps`] turns a belief into grids (the inverse distance transform
//! of the set's support and, optionally, the per-cell probability);
//! [`TemplateFeaturizer`] reads a k x k patch of every channel around a cell,
//! padding off-grid cells with a fixed value. The paper's feature is the 3 x 3
//! inverse-distance template.
//!
//! Local agents do not need the whole-board maps: [`inverse_distance_at`]
//! finds the nearest covered cell by a search outward from the cell, exact as
//! the whole-board EDT is, and [`TemplateFeaturizer::extract_local`] reads a
//! template that way, so its cost is what the neighbourhood costs.
//!
//! Far from the structure every inverse-distance template is the same
//! constant; the optional channels keep saying something there: the
//! distance delta and log distance, the coverage pyramid (the share of the
//! hypotheses' cover in the aligned blocks of `2^l` cells around the agent's
//! block at levels `l = 1..=pyramid`, read through
//! [`HypothesisSet::block_cover`]), and the agent's memory of its own
//! episode ([`Memory`]: visits of each cell, actions since the set last
//! shrank).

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
    /// How many times the agent stood on each cell, filled by the env when
    /// the `visits` channel is on.
    pub visits: Grid<f64>,
    /// Actions since the hypothesis set last shrank, set by the env when
    /// the `since_shrink` channel is on.
    pub since_shrink: usize,
    /// The coverage pyramid rebuilt from scratch ([`FeatureMaps::update_pyramid`]):
    /// entry `l - 1` sums the coverage over blocks of `2^l x 2^l` cells.
    pub pyramid: Vec<Grid<u64>>,
    /// The coverage summed over the board, with the pyramid.
    pub cover_total: u64,
    support: Grid<bool>,
    dt: DistanceTransform,
}

impl FeatureMaps {
    pub fn new(rows: usize, cols: usize) -> Self {
        FeatureMaps {
            idt: Grid::filled(rows, cols, 0.0),
            probability: Grid::filled(rows, cols, 0.0),
            observed: Grid::filled(rows, cols, 0.0),
            visits: Grid::filled(rows, cols, 0.0),
            since_shrink: 0,
            pyramid: Vec::new(),
            cover_total: 0,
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

    /// Rebuild the coverage pyramid's `levels` levels from `h`'s whole-board
    /// coverage map, each level summing 2 x 2 blocks of the one below.
    pub fn update_pyramid<H: HypothesisSet + ?Sized>(&mut self, h: &H, levels: usize) {
        let cov = h.coverage();
        self.cover_total = cov.as_slice().iter().map(|&c| u64::from(c)).sum();
        self.pyramid = build_pyramid(cov, levels);
    }
}

/// The coverage summed over aligned `2^l x 2^l` blocks for `l = 1..=levels`
/// (entry `l - 1`; a block at the board's edge sums its on-grid part), each
/// level from 2 x 2 blocks of the one below.
pub fn build_pyramid(coverage: &Grid<u32>, levels: usize) -> Vec<Grid<u64>> {
    let cells = Grid::from_vec(
        coverage.rows(),
        coverage.cols(),
        coverage.as_slice().iter().map(|&c| u64::from(c)).collect(),
    )
    .expect("rows x cols values");
    let mut out: Vec<Grid<u64>> = Vec::with_capacity(levels);
    for _ in 0..levels {
        let below = out.last().unwrap_or(&cells);
        let mut g = Grid::filled(below.rows().div_ceil(2), below.cols().div_ceil(2), 0u64);
        for r in 0..below.rows() {
            for c in 0..below.cols() {
                g[Cell::new(r / 2, c / 2)] += below[Cell::new(r, c)];
            }
        }
        out.push(g);
    }
    out
}

/// What the agent remembers of its own episode (never the hidden state),
/// read by the `opened`, `visits` and `since_shrink` channels. A closure
/// `Fn(Cell) -> f64` is a memory of observations alone.
pub trait Memory {
    /// What the agent observed at `c` (minesweeper: 1 where opened).
    fn observed(&self, c: Cell) -> f64;
    /// How many times the agent stood on `c`.
    fn visits(&self, _c: Cell) -> u32 {
        0
    }
    /// Actions since the hypothesis set last shrank.
    fn since_shrink(&self) -> usize {
        0
    }
}

impl<F: Fn(Cell) -> f64> Memory for F {
    fn observed(&self, c: Cell) -> f64 {
        self(c)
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
    /// Add the observed-cells channel (1 where opened).
    pub opened: bool,
    /// Add a distance-delta channel: how much nearer the nearest covered
    /// cell is from each template cell than from the agent's cell,
    /// `(d(agent) - d(cell)) / R` clipped to [-1, 1] (`R` =
    /// [`TemplateFeaturizer::delta_range`]). It keeps its size far from the
    /// structure, where the inverse distance's differences vanish.
    pub distance_delta: bool,
    /// Add a log-distance channel: `ln(1 + d(cell)) / ln(1 + 1024)`, at most
    /// 1 (how far the structure is, on a scale that does not saturate).
    pub log_distance: bool,
    /// Levels of the coverage pyramid to read (0: none). Level `l` is a
    /// `size x size` template of aligned `2^l x 2^l` blocks around the
    /// block holding the cell, each the share of the hypotheses' cover
    /// that falls in it, rounded to sixteenths (off-grid blocks: the
    /// padding). It points towards the hypothesis mass from any distance at
    /// a constant cost.
    #[serde(skip_serializing_if = "is_zero")]
    pub pyramid: usize,
    /// Add a visits channel: how often the agent stood on each template
    /// cell, `ln(1 + v) / ln(1 + 64)`, at most 1 (memory against loops).
    #[serde(skip_serializing_if = "is_false")]
    pub visits: bool,
    /// Add a since-shrink channel: the actions since the hypothesis set
    /// last shrank, `ln(1 + a) / ln(1 + 1024)`, at most 1, the same in every
    /// entry of its template (a number, not a map).
    #[serde(skip_serializing_if = "is_false")]
    pub since_shrink: bool,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

fn is_false(v: &bool) -> bool {
    !*v
}

impl Default for TemplateFeaturizer {
    fn default() -> Self {
        TemplateFeaturizer {
            size: 3,
            padding: 0.0,
            mine_probability: false,
            opened: false,
            distance_delta: false,
            log_distance: false,
            pyramid: 0,
            visits: false,
            since_shrink: false,
        }
    }
}

/// The distance an inverse-distance value `1 / (1 + d)` stands for (0 where
/// no cell is covered, where the map is 0). Read from the same bits in the
/// local and the whole-board paths, so both give the same value.
fn distance_of(idt: f64) -> f64 {
    if idt > 0.0 {
        1.0 / idt - 1.0
    } else {
        0.0
    }
}

/// The distance at which the log-distance channel reaches 1.
const LOG_DISTANCE_SCALE: f64 = 1024.0;
/// The visit count at which the visits channel reaches 1.
const VISITS_SCALE: f64 = 64.0;
/// The actions without a shrink at which the since-shrink channel reaches 1.
const SINCE_SHRINK_SCALE: f64 = 1024.0;
/// The pyramid's shares are rounded to multiples of 1 / this.
const PYRAMID_STEPS: f64 = 16.0;
/// The most pyramid levels (blocks of 2^16 cells a side).
pub const MAX_PYRAMID: usize = 16;

fn log_scaled(v: f64, scale: f64) -> f64 {
    (v.ln_1p() / scale.ln_1p()).min(1.0)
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
        crate::check::count("features.pyramid", self.pyramid, 0, MAX_PYRAMID)?;
        if !self.padding.is_finite() {
            return Err(format!("features.padding = {}: must be a finite number", self.padding));
        }
        Ok(())
    }

    /// Channels in order: inverse distance, then those switched on of
    /// probability, opened, distance delta, log distance, visits, since
    /// shrink, then the pyramid's levels (finest first).
    pub fn channels(&self) -> usize {
        1 + usize::from(self.mine_probability)
            + usize::from(self.opened)
            + usize::from(self.distance_delta)
            + usize::from(self.log_distance)
            + self.pyramid
            + usize::from(self.visits)
            + usize::from(self.since_shrink)
    }

    /// The distance difference the delta channel scales to 1: the farthest a
    /// cell of a template around a neighbour of the agent can be from the
    /// agent (distances are 1-Lipschitz, so such cells never clip).
    pub fn delta_range(&self) -> f64 {
        std::f64::consts::SQRT_2 * (self.size / 2 + 1) as f64
    }

    fn delta(&self, origin_idt: f64, idt: f64) -> f64 {
        let r = self.delta_range();
        ((distance_of(origin_idt) - distance_of(idt)).clamp(-r, r)) / r
    }

    fn log_distance_value(idt: f64) -> f64 {
        log_scaled(distance_of(idt), LOG_DISTANCE_SCALE)
    }

    /// A block's share of the cover, rounded to 1/[`PYRAMID_STEPS`]: a few
    /// distinct values, as the other channels take, so equal templates
    /// repeat (the learners merge and memoise them) and noise in the last
    /// digits is not a feature.
    fn share_value(block: u64, total: u64) -> f64 {
        (block as f64 / total as f64 * PYRAMID_STEPS).round() / PYRAMID_STEPS
    }

    fn visits_value(v: u32) -> f64 {
        log_scaled(f64::from(v), VISITS_SCALE)
    }

    fn since_shrink_value(a: usize) -> f64 {
        log_scaled(a as f64, SINCE_SHRINK_SCALE)
    }

    /// The pyramid's templates around `at` on a `rows x cols` board, block
    /// cover read by `block(level, br, bc)` and shared out of `total`.
    fn pyramid_patches(
        &self,
        rows: usize,
        cols: usize,
        at: Cell,
        total: u64,
        block: impl Fn(u32, usize, usize) -> u64,
        out: &mut Vec<f64>,
    ) {
        let h = (self.size / 2) as isize;
        for l in 1..=self.pyramid as u32 {
            let (brows, bcols) = (rows.div_ceil(1 << l) as isize, cols.div_ceil(1 << l) as isize);
            let (br, bc) = ((at.row >> l) as isize, (at.col >> l) as isize);
            for dr in -h..=h {
                for dc in -h..=h {
                    let (r, c) = (br + dr, bc + dc);
                    out.push(if r < 0 || c < 0 || r >= brows || c >= bcols {
                        self.padding
                    } else if total == 0 {
                        0.0
                    } else {
                        Self::share_value(block(l, r as usize, c as usize), total)
                    });
                }
            }
        }
    }

    /// Length of one feature vector.
    pub fn dim(&self) -> usize {
        self.size * self.size * self.channels()
    }

    /// Append the template around `at` to `out`, read from the belief
    /// directly: the inverse distance by [`inverse_distance_at`], the
    /// probability as the cell's cover over the set's size, the pyramid by
    /// [`HypothesisSet::block_cover`], and the memory channels from
    /// `memory` (read only at on-grid cells); the agent is at `at`. The
    /// same values as [`TemplateFeaturizer::extract`] on maps updated from
    /// `h` and the same memory.
    pub fn extract_local<H: HypothesisSet + ?Sized, M: Memory + ?Sized>(
        &self,
        h: &H,
        at: Cell,
        memory: &M,
        out: &mut Vec<f64>,
    ) {
        self.extract_local_many(h, at, &[at], memory, out);
    }

    /// [`TemplateFeaturizer::extract_local`] for several centres in turn
    /// (B8's 8 neighbours), the agent at `origin` (what the distance delta
    /// is measured from): the inverse distance is searched once per cell of
    /// the window the templates share, not once per template cell.
    pub fn extract_local_many<H: HypothesisSet + ?Sized, M: Memory + ?Sized>(
        &self,
        h: &H,
        origin: Cell,
        centres: &[Cell],
        memory: &M,
        out: &mut Vec<f64>,
    ) {
        let Some(first) = centres.first() else { return };
        let (rows, cols) = h.dims();
        let half = self.size / 2;
        let (mut lo, mut hi) = (*first, *first);
        for c in centres {
            lo = Cell::new(lo.row.min(c.row), lo.col.min(c.col));
            hi = Cell::new(hi.row.max(c.row), hi.col.max(c.col));
        }
        let (r0, c0) = (lo.row.saturating_sub(half), lo.col.saturating_sub(half));
        let (r1, c1) = ((hi.row + half).min(rows - 1), (hi.col + half).min(cols - 1));
        let w = c1 - c0 + 1;
        let mut idt = Vec::with_capacity((r1 - r0 + 1) * w);
        for r in r0..=r1 {
            for c in c0..=c1 {
                idt.push(inverse_distance_at(h, Cell::new(r, c)));
            }
        }
        let n = h.len().max(1) as f64;
        let origin_idt = if self.distance_delta { inverse_distance_at(h, origin) } else { 0.0 };
        let total = if self.pyramid > 0 { h.cover_total() } else { 0 };
        let since = Self::since_shrink_value(if self.since_shrink { memory.since_shrink() } else { 0 });
        let half = half as isize;
        for &at in centres {
            let on_grid = |dr: isize, dc: isize| {
                let (r, c) = (at.row as isize + dr, at.col as isize + dc);
                (r >= 0 && c >= 0 && (r as usize) < rows && (c as usize) < cols)
                    .then(|| Cell::new(r as usize, c as usize))
            };
            let mut patch = |value: &dyn Fn(Cell) -> f64| {
                for dr in -half..=half {
                    for dc in -half..=half {
                        out.push(on_grid(dr, dc).map_or(self.padding, value));
                    }
                }
            };
            let idt_at = |c: Cell| idt[(c.row - r0) * w + c.col - c0];
            patch(&idt_at);
            if self.mine_probability {
                patch(&|c| f64::from(h.cover(c.row * cols + c.col)) / n);
            }
            if self.opened {
                patch(&|c| memory.observed(c));
            }
            if self.distance_delta {
                patch(&|c| self.delta(origin_idt, idt_at(c)));
            }
            if self.log_distance {
                patch(&|c| Self::log_distance_value(idt_at(c)));
            }
            if self.visits {
                patch(&|c| Self::visits_value(memory.visits(c)));
            }
            if self.since_shrink {
                out.extend(std::iter::repeat_n(since, self.size * self.size));
            }
            self.pyramid_patches(rows, cols, at, total, |l, r, c| h.block_cover(l, r, c), out);
        }
    }

    /// Append the template around `at` to `out`, the agent at `origin`.
    pub fn extract(&self, maps: &FeatureMaps, origin: Cell, at: Cell, out: &mut Vec<f64>) {
        read_patch(&maps.idt, at, self.size, self.padding, out);
        if self.mine_probability {
            read_patch(&maps.probability, at, self.size, self.padding, out);
        }
        if self.opened {
            read_patch(&maps.observed, at, self.size, self.padding, out);
        }
        let h = (self.size / 2) as isize;
        let mut derived = |value: &dyn Fn(f64) -> f64| {
            for dr in -h..=h {
                for dc in -h..=h {
                    out.push(maps.idt.offset(at, dr, dc).map_or(self.padding, |c| value(maps.idt[c])));
                }
            }
        };
        if self.distance_delta {
            let o = maps.idt[origin];
            derived(&|v| self.delta(o, v));
        }
        if self.log_distance {
            derived(&Self::log_distance_value);
        }
        if self.visits {
            for dr in -h..=h {
                for dc in -h..=h {
                    out.push(
                        maps.visits
                            .offset(at, dr, dc)
                            .map_or(self.padding, |c| Self::visits_value(maps.visits[c] as u32)),
                    );
                }
            }
        }
        if self.since_shrink {
            out.extend(std::iter::repeat_n(
                Self::since_shrink_value(maps.since_shrink),
                self.size * self.size,
            ));
        }
        let (rows, cols) = (maps.idt.rows(), maps.idt.cols());
        let levels = &maps.pyramid;
        assert!(
            levels.len() >= self.pyramid,
            "the maps hold {} pyramid levels, the features read {}",
            levels.len(),
            self.pyramid
        );
        self.pyramid_patches(
            rows,
            cols,
            at,
            maps.cover_total,
            |l, r, c| levels[l as usize - 1][Cell::new(r, c)],
            out,
        );
    }
}

/// Squared Euclidean distance from `at` to the nearest cell of a `rows x
/// cols` grid where `site(index)` holds; `None` when there is none.
///
/// The search walks square rings of growing Chebyshev radius `ρ` around `at`.
/// Every cell of ring `ρ` lies at least `ρ` away, so once `ρ²` reaches the
/// best squared distance found no later ring can beat it and the search
/// stops: exact, and it reads `O(d²)` cells for a nearest site at distance `d`.
pub fn nearest_site_sq(rows: usize, cols: usize, at: Cell, site: impl Fn(usize) -> bool) -> Option<usize> {
    let (r0, c0) = (at.row, at.col);
    let reach = r0.max(rows - 1 - r0).max(c0).max(cols - 1 - c0);
    let mut best: Option<usize> = None;
    let visit = |r: usize, c: usize, best: &mut Option<usize>| {
        if site(r * cols + c) {
            let d = r.abs_diff(r0).pow(2) + c.abs_diff(c0).pow(2);
            if best.is_none_or(|b| d < b) {
                *best = Some(d);
            }
        }
    };
    for rho in 0..=reach {
        if best.is_some_and(|b| rho * rho >= b) {
            break;
        }
        let (c_lo, c_hi) = (c0.saturating_sub(rho), (c0 + rho).min(cols - 1));
        // Top and bottom rows of the ring, full width.
        if rho <= r0 {
            for c in c_lo..=c_hi {
                visit(r0 - rho, c, &mut best);
            }
        }
        if rho > 0 && r0 + rho < rows {
            for c in c_lo..=c_hi {
                visit(r0 + rho, c, &mut best);
            }
        }
        // Left and right columns, without the corners.
        if rho > 0 {
            let (r_lo, r_hi) = (r0.saturating_sub(rho - 1), (r0 + rho - 1).min(rows - 1));
            for r in r_lo..=r_hi {
                if rho <= c0 {
                    visit(r, c0 - rho, &mut best);
                }
                if c0 + rho < cols {
                    visit(r, c0 + rho, &mut best);
                }
            }
        }
    }
    best
}

/// The inverse distance `1 / (1 + d)` at `at`, `d` the distance to the
/// nearest cell any hypothesis of `h` covers (0 when none does): the value
/// the whole-board map [`FeatureMaps::idt`] holds there, bit for bit, read
/// through [`HypothesisSet::nearest_covered_sq`].
pub fn inverse_distance_at<H: HypothesisSet + ?Sized>(h: &H, at: Cell) -> f64 {
    h.nearest_covered_sq(at).map_or(0.0, |d| 1.0 / (1.0 + (d as f64).sqrt()))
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
    use proptest::prelude::*;

    /// A set given by its coverage map alone.
    struct Cover(Grid<u32>, usize);
    impl HypothesisSet for Cover {
        fn len(&self) -> usize {
            self.1
        }
        fn coverage(&self) -> &Grid<u32> {
            &self.0
        }
    }

    /// A memory made up from the cell's coordinates.
    struct Recalled {
        since: usize,
    }
    impl Memory for Recalled {
        fn observed(&self, c: Cell) -> f64 {
            ((c.row * 7 + c.col) % 3) as f64
        }
        fn visits(&self, c: Cell) -> u32 {
            ((c.row * 5 + c.col * 3) % 90) as u32
        }
        fn since_shrink(&self) -> usize {
            self.since
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// The local search reads the same template, bit for bit, as the
        /// whole-board EDT maps, sparse or dense sites, empty included.
        #[test]
        fn local_templates_equal_the_whole_board_maps(
            rows in 1usize..24,
            cols in 1usize..24,
            density in prop_oneof![Just(0u32), 1u32..4, 4u32..100],
            seed in any::<u64>(),
            size in prop_oneof![Just(1usize), Just(3), Just(5)],
            flags in any::<(bool, bool, bool, bool)>(),
            memory in any::<(bool, bool)>(),
            pyramid in 0usize..7,
            since in 0usize..3000,
        ) {
            use rand::{RngExt, SeedableRng};
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let cov: Vec<u32> = (0..rows * cols)
                .map(|_| if rng.random_range(0..100u32) < density { rng.random_range(1..5u32) } else { 0 })
                .collect();
            let h = Cover(Grid::from_vec(rows, cols, cov).unwrap(), 1 + rng.random_range(0..9usize));
            let observed = Recalled { since };
            let f = TemplateFeaturizer {
                size,
                padding: -0.5,
                mine_probability: flags.0,
                opened: flags.1,
                distance_delta: flags.2,
                log_distance: flags.3,
                pyramid,
                visits: memory.0,
                since_shrink: memory.1,
            };
            let mut maps = FeatureMaps::new(rows, cols);
            maps.update(&h, f.mine_probability);
            maps.update_pyramid(&h, pyramid);
            maps.since_shrink = since;
            for (i, (o, v)) in maps.observed.as_mut_slice().iter_mut().zip(maps.visits.as_mut_slice()).enumerate() {
                *o = observed.observed(Cell::new(i / cols, i % cols));
                *v = f64::from(observed.visits(Cell::new(i / cols, i % cols)));
            }
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for i in 0..rows * cols {
                let at = Cell::new(i / cols, i % cols);
                let (mut whole, mut local) = (Vec::new(), Vec::new());
                f.extract(&maps, at, at, &mut whole);
                f.extract_local(&h, at, &observed, &mut local);
                prop_assert_eq!(local.len(), f.dim());
                prop_assert_eq!(bits(&whole), bits(&local), "cell {:?}", at);
                // Several centres at once (a cell's neighbours, as B8 reads them).
                let centres: Vec<Cell> = maps.idt.neighbours(at).map(|(_, c)| c).collect();
                let (mut whole, mut local) = (Vec::new(), Vec::new());
                for &c in &centres {
                    f.extract(&maps, at, c, &mut whole);
                }
                f.extract_local_many(&h, at, &centres, &observed, &mut local);
                prop_assert_eq!(bits(&whole), bits(&local), "neighbours of {:?}", at);
            }
        }
    }

    /// The pyramid's sums against a direct count, and its shares: the
    /// agent's level-`l` block and its neighbours, normalised by the total.
    #[test]
    fn pyramid_sums_blocks_and_shares_the_total() {
        let cov = Grid::from_vec(3, 5, (0..15u32).collect()).unwrap();
        let p = build_pyramid(&cov, 2);
        assert_eq!((p[0].rows(), p[0].cols(), p[1].rows(), p[1].cols()), (2, 3, 1, 2));
        // Level 1: blocks of 2 x 2 (rows 0-1, cols 0-1: 0 + 1 + 5 + 6).
        assert_eq!(p[0].as_slice(), &[12, 20, 13, 21, 25, 14]);
        assert_eq!(p[1].as_slice(), &[12 + 20 + 21 + 25, 13 + 14]);
        let h = Cover(cov, 1);
        assert_eq!(h.block_cover(2, 0, 1), 27);
        assert_eq!(h.cover_total(), 105);
        let f = TemplateFeaturizer { size: 3, padding: -1.0, pyramid: 2, ..Default::default() };
        let mut out = Vec::new();
        f.extract_local(&h, Cell::new(2, 4), &|_: Cell| 0.0, &mut out);
        assert_eq!(out.len(), f.dim());
        let level2 = &out[18..27];
        // Shares in sixteenths: 78 / 105 = 11.9 / 16, 27 / 105 = 4.1 / 16.
        assert_eq!(level2, &[-1.0, -1.0, -1.0, 12.0 / 16.0, 4.0 / 16.0, -1.0, -1.0, -1.0, -1.0]);
    }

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
        let f = TemplateFeaturizer { pyramid: MAX_PYRAMID + 1, ..Default::default() };
        assert!(f.validate().unwrap_err().contains("features.pyramid = 17"));
        assert_eq!(TemplateFeaturizer { mine_probability: true, ..Default::default() }.dim(), 18);
    }
}
