//! The hypothesis set for the target and its projection onto the table plane.
//!
//! Poses are `(x, z)` on a table grid (default 1 cm) times a few yaw bins.
//! A pose is consistent with an observation if the target there (its centre
//! on the table; it may overhang the edge) would not be seen by the camera: every sample point of its
//! top face (its true footprint at the pose's yaw, see [`PoseGrid::samples`])
//! is behind an observed surface or outside the image — on the table, or
//! raised in 2 cm steps up to the lowest surface seen over those points
//! (in a heap the target may rest on other objects). Seen surfaces say
//! nothing of what is below them — the target may lie under an object — so
//! observed height over a pose does not rule it out.
//!
//! Perception's target candidates join the set, weighted by how often a
//! candidate of that score was the target on held-out scenes (its precision
//! `p`, see [`super::calibration`]): the target is either one of the
//! candidates or hidden, each candidate claims it independently, so
//! candidate `i` holds mass `o_i / (1 + Σ o_j)` with odds `o_i = p_i / (1 -
//! p_i)` and the hidden poses share the rest equally (all of it goes to the
//! candidates when no pose is hidden). [`ClutterHypotheses::mass`] is this
//! distribution over the table grid; the agents' hypothesis channel reads it.
//! Once perception is confident it sees the target (its surest candidate's
//! precision reaches `confidence`), the set collapses to the grid pose
//! nearest its estimate.
//!
//! Objects move when the robot acts, so by default the set is rebuilt from
//! the current observation each step (`H_t = φ(Z_t, O)`, as in the paper),
//! not filtered from the previous one. With `memory` it is filtered: the
//! target moves only where something moves it, so a hidden pose now must lie
//! within `drift` of a pose hidden at the last step, or in a region the last
//! action may have moved the target into ([`Disturbed`], from the robot's own
//! plan: the object it acted on and, for a push, its path), `H_t = φ(Z_t, O)
//! ∩ (D(H_{t-1}) ∪ R(a_t))`. A place seen empty stays ruled out after the
//! object that hid it comes back over it. If nothing is left the memory was
//! wrong (the physics moved the target further) and the step falls back to
//! `φ(Z_t, O)` ([`ClutterHypotheses::forgot`]).

use super::camera::{Camera, RgbdImage};
use super::perception::Percept;
use super::scene::V3;
use hypodagger::grid::Grid;
use hypodagger::{HypothesisSet, Observe};
use serde::{Deserialize, Serialize};

/// Elevations tried for a target resting on other objects, metres apart.
pub const ELEVATION_STEP: f32 = 0.02;

/// Hypothesis grid settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BeliefConfig {
    /// Cell side, metres.
    pub cell: f32,
    /// Yaw bins over 180 degrees (the target's box is symmetric under a half turn).
    pub yaw_bins: usize,
    /// A sample point counts as seen when the camera sees this far past it, metres.
    pub visibility_margin: f32,
    /// Declare the target found when the surest candidate is the target with
    /// at least this probability (its score's measured precision, see
    /// [`super::calibration`]).
    pub confidence: f32,
    /// The precision is measured on held-out scenes until this many target
    /// candidates are seen (50 per score bin at 250)...
    pub calibration_candidates: usize,
    /// ...or this many scenes; and their seed.
    pub calibration_scenes: usize,
    pub calibration_seed: u64,
    /// Filter the set over the episode (see the module docs); `false`: rebuild it from each observation alone.
    pub memory: bool,
    /// `memory`: how far the target may drift unseen in one step where no action acted, metres.
    pub drift: f32,
}

impl Default for BeliefConfig {
    fn default() -> Self {
        BeliefConfig {
            cell: 0.01,
            yaw_bins: 4,
            visibility_margin: 0.01,
            confidence: 0.5,
            calibration_candidates: 250,
            calibration_scenes: 1500,
            calibration_seed: 11,
            memory: false,
            drift: 0.02,
        }
    }
}

/// One hypothesis: a grid cell and a yaw bin.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct TargetPose {
    pub col: usize,
    pub row: usize,
    pub yaw_bin: usize,
}

/// The target's box and the grid.
#[derive(Clone, Debug)]
pub struct PoseGrid {
    pub cfg: BeliefConfig,
    pub cols: usize,
    pub rows: usize,
    pub table: [f32; 2],
    /// Target box: width (x), depth, height.
    pub size: [f32; 3],
    /// Per yaw bin, the sample points' offsets (x, z) from a pose's centre
    /// (see [`PoseGrid::samples`]), centre first.
    offsets: Vec<Vec<(f32, f32)>>,
}

impl PoseGrid {
    pub fn new(cfg: BeliefConfig, table: [f32; 2], size: [f32; 3]) -> Result<PoseGrid, String> {
        if cfg.cell.is_nan() || cfg.cell <= 0.0 || cfg.yaw_bins == 0 {
            return Err(format!(
                "belief.cell = {}, belief.yaw_bins = {}: must be positive",
                cfg.cell, cfg.yaw_bins
            ));
        }
        let cols = (table[0] / cfg.cell).round() as usize;
        let rows = (table[1] / cfg.cell).round() as usize;
        let mut g = PoseGrid { cfg, cols, rows, table, size, offsets: Vec::new() };
        g.offsets = (0..g.cfg.yaw_bins).map(|b| g.sample_offsets(b)).collect();
        Ok(g)
    }

    pub fn len(&self) -> usize {
        self.cols * self.rows * self.cfg.yaw_bins
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn pose(&self, id: usize) -> TargetPose {
        let k = self.cfg.yaw_bins;
        TargetPose { col: (id / k) % self.cols, row: id / k / self.cols, yaw_bin: id % k }
    }
    pub fn id(&self, p: TargetPose) -> usize {
        (p.row * self.cols + p.col) * self.cfg.yaw_bins + p.yaw_bin
    }
    /// Centre (x, z) and yaw of a pose.
    pub fn centre(&self, p: TargetPose) -> (f32, f32, f32) {
        let c = self.cfg.cell;
        let yaw = p.yaw_bin as f32 * std::f32::consts::PI / self.cfg.yaw_bins as f32;
        ((p.col as f32 + 0.5) * c, (p.row as f32 + 0.5) * c, yaw)
    }
    /// The grid pose nearest `(x, z, yaw)`.
    pub fn snap(&self, x: f32, z: f32, yaw: f32) -> Option<TargetPose> {
        let c = self.cfg.cell;
        if x < 0.0 || z < 0.0 || x >= self.table[0] || z >= self.table[1] {
            return None;
        }
        let step = std::f32::consts::PI / self.cfg.yaw_bins as f32;
        let y = yaw.rem_euclid(std::f32::consts::PI);
        let yaw_bin = ((y / step).round() as usize) % self.cfg.yaw_bins;
        Some(TargetPose {
            col: ((x / c) as usize).min(self.cols - 1),
            row: ((z / c) as usize).min(self.rows - 1),
            yaw_bin,
        })
    }

    /// Footprint corners of the target's box at `p`, and the sample points
    /// the visibility test uses: points of the top face, on a 5 mm grid over
    /// the footprint at the pose's yaw, that lie inside the real box for
    /// *every* pose this grid pose stands for (centre within half a cell
    /// diagonal, yaw within half a bin: a point at distance r from the
    /// centre moves at most 2 r sin(half bin / 2) under the yaw error). The
    /// test is then conservative: the true pose, snapped, is never dropped
    /// because its discretised box pokes out from behind an occluder. The
    /// centre comes first (most poses fail on it).
    pub fn samples(&self, p: TargetPose) -> (Vec<(f32, f32)>, Vec<V3>) {
        let (x, z, yaw) = self.centre(p);
        let (hw, hd) = (self.size[0] / 2.0, self.size[1] / 2.0);
        let (c, s) = (yaw.cos(), yaw.sin());
        let corners = [(-hw, -hd), (hw, -hd), (hw, hd), (-hw, hd)]
            .iter()
            .map(|&(u, v)| (x + u * c + v * s, z - u * s + v * c))
            .collect();
        let pts =
            self.offsets[p.yaw_bin].iter().map(|&(dx, dz)| V3::new(x + dx, self.size[2], z + dz)).collect();
        (corners, pts)
    }

    /// Whether the point at model coordinates `(u, v)` of a grid pose (along
    /// its box's width and depth, from its centre) lies inside the real box
    /// for every pose the grid pose stands for: the centre error is at most
    /// half a cell diagonal, and the yaw error half a bin moves a point at
    /// radius r by at most 2 r sin(half bin / 2).
    fn surely_inside(&self, u: f32, v: f32) -> bool {
        let (hw, hd) = (self.size[0] / 2.0, self.size[1] / 2.0);
        let half_bin = std::f32::consts::PI / self.cfg.yaw_bins as f32 / 2.0;
        let chord = 2.0 * (half_bin / 2.0).sin();
        let m = u.hypot(v) * chord + self.cfg.cell * std::f32::consts::FRAC_1_SQRT_2;
        u.abs() + m <= hw && v.abs() + m <= hd
    }

    /// The sample offsets of yaw bin `bin`.
    fn sample_offsets(&self, bin: usize) -> Vec<(f32, f32)> {
        let yaw = bin as f32 * std::f32::consts::PI / self.cfg.yaw_bins as f32;
        let (hw, hd) = (self.size[0] / 2.0, self.size[1] / 2.0);
        let (c, s) = (yaw.cos(), yaw.sin());
        let step = 0.005f32;
        let (nu, nv) = ((hw / step) as i32, (hd / step) as i32);
        let mut uv: Vec<(f32, f32)> = Vec::new();
        for i in -nu..=nu {
            for j in -nv..=nv {
                let (u, v) = (i as f32 * step, j as f32 * step);
                if self.surely_inside(u, v) {
                    uv.push((u, v));
                }
            }
        }
        uv.sort_by(|a, b| a.0.hypot(a.1).total_cmp(&b.0.hypot(b.1)));
        // Model x along (cos, -sin) in (x, z) (a rotation about +y), model depth along (sin, cos).
        uv.into_iter().map(|(u, v)| (u * c + v * s, -u * s + v * c)).collect()
    }
}

/// Occupancy of a cell no ray told anything about (occluded, outside the
/// image, or between pixels).
pub const UNKNOWN: f64 = 0.5;

/// The table-plane maps perception gives, on the hypothesis grid.
#[derive(Clone, Debug)]
pub struct PlaneMaps {
    /// 1 where object points stand over the cell; 0 where the camera saw
    /// it free (a ray passed through the space just above it, lower than
    /// any object perception counts, to the table or beyond); [`UNKNOWN`]
    /// elsewhere.
    pub occupancy: Grid<f64>,
    /// Highest observed point over the cell, metres.
    pub height: Grid<f64>,
}

/// The hypothesis set.
#[derive(Clone, Debug)]
pub struct ClutterHypotheses {
    pub grid: PoseGrid,
    alive: Vec<u32>,
    /// Consistent poses per cell (over yaw bins).
    coverage: Grid<u32>,
    /// Probability that the target's centre lies in each cell (sums to 1).
    mass: Grid<f64>,
    /// The candidates' poses and the mass each holds.
    pub candidates: Vec<(u32, f64)>,
    pub maps: PlaneMaps,
    /// The target was recognised (the set is its estimate).
    pub recognised: bool,
    /// The poses consistent as unseen at the last observation (sorted).
    hidden: Vec<u32>,
    /// `memory`: per cell, whether the next observation may keep its hidden
    /// poses ([`ClutterHypotheses::carry`]); `None`: no restriction.
    carried: Option<Grid<bool>>,
    /// The last observation left no hidden pose the memory allowed while
    /// some were consistent, and fell back to the observation alone.
    pub forgot: bool,
}

/// A region of the table plane an action may have moved the target into:
/// the points within `r` of the segment from `a` to `b` (x, z), metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disturbed {
    pub a: (f32, f32),
    pub b: (f32, f32),
    pub r: f32,
}

impl Disturbed {
    pub fn contains(&self, x: f32, z: f32) -> bool {
        let (ux, uz) = (self.b.0 - self.a.0, self.b.1 - self.a.1);
        let (px, pz) = (x - self.a.0, z - self.a.1);
        let len2 = ux * ux + uz * uz;
        let t = if len2 > 0.0 { ((px * ux + pz * uz) / len2).clamp(0.0, 1.0) } else { 0.0 };
        (px - t * ux).hypot(pz - t * uz) <= self.r
    }
}

/// One observation: the depth image and what perception made of it.
pub struct ClutterObservation<'a> {
    pub image: &'a RgbdImage,
    pub camera: &'a Camera,
    pub percept: &'a Percept,
    /// The detection confident enough to declare the target, if any.
    pub declare: Option<usize>,
    /// Target candidates: detection and its measured precision (in `[0, 1]`).
    pub candidates: Vec<(usize, f32)>,
}

impl ClutterHypotheses {
    pub fn new(grid: PoseGrid) -> Self {
        let (c, r) = (grid.cols, grid.rows);
        ClutterHypotheses {
            alive: (0..grid.len() as u32).collect(),
            coverage: Grid::filled(r, c, grid.cfg.yaw_bins as u32),
            mass: Grid::filled(r, c, 1.0 / (r * c).max(1) as f64),
            candidates: Vec::new(),
            maps: PlaneMaps { occupancy: Grid::filled(r, c, 0.0), height: Grid::filled(r, c, 0.0) },
            recognised: false,
            hidden: Vec::new(),
            carried: None,
            forgot: false,
            grid,
        }
    }

    /// Forget the episode so far (a new scene): the next observation stands alone.
    pub fn forget(&mut self) {
        self.hidden.clear();
        self.carried = None;
        self.forgot = false;
    }

    /// Before the observation after an action, say where the action may
    /// have moved the target (`disturbed`). With `memory` the next observation
    /// keeps a hidden pose only if its cell is within `drift` of a cell
    /// hidden now, or in one of `disturbed`. Nothing is restricted after a
    /// step with no hidden pose or with the target recognised (the set was
    /// the candidates' then, and a declaration may be wrong); without
    /// `memory`, nothing ever is.
    pub fn carry(&mut self, disturbed: &[Disturbed]) {
        if !self.grid.cfg.memory || self.recognised || self.hidden.is_empty() {
            self.carried = None;
            return;
        }
        let g = &self.grid;
        let (k, cols, rows, cell) = (g.cfg.yaw_bins, g.cols, g.rows, g.cfg.cell);
        let reach = (g.cfg.drift / cell).floor() as isize;
        let disc: Vec<(isize, isize)> = (-reach..=reach)
            .flat_map(|dr| (-reach..=reach).map(move |dc| (dr, dc)))
            .filter(|&(dr, dc)| ((dr * dr + dc * dc) as f32).sqrt() * cell <= g.cfg.drift + 1e-6)
            .collect();
        let mut keep = Grid::filled(rows, cols, false);
        let mut last = usize::MAX;
        for &id in &self.hidden {
            let at = id as usize / k;
            if at == last {
                continue;
            }
            last = at;
            let (r, c) = ((at / cols) as isize, (at % cols) as isize);
            for &(dr, dc) in &disc {
                let (rr, cc) = (r + dr, c + dc);
                if rr >= 0 && cc >= 0 && (rr as usize) < rows && (cc as usize) < cols {
                    keep.as_mut_slice()[rr as usize * cols + cc as usize] = true;
                }
            }
        }
        for r in 0..rows {
            for c in 0..cols {
                let (x, z) = ((c as f32 + 0.5) * cell, (r as f32 + 0.5) * cell);
                if disturbed.iter().any(|d| d.contains(x, z)) {
                    keep.as_mut_slice()[r * cols + c] = true;
                }
            }
        }
        self.carried = Some(keep);
    }

    pub fn alive(&self) -> &[u32] {
        &self.alive
    }
    /// Per cell, the probability that the target's centre lies there (see the module docs).
    pub fn mass(&self) -> &Grid<f64> {
        &self.mass
    }
    pub fn contains(&self, p: TargetPose) -> bool {
        self.alive.binary_search(&(self.grid.id(p) as u32)).is_ok()
    }

    /// Whether pose `id` is consistent with the observation (ignoring recognition).
    pub fn consistent(&self, id: usize, obs: &ClutterObservation) -> bool {
        self.consistent_in(id, obs, &mut (usize::MAX, None))
    }

    /// How many poses of the set `obs` sees past (those no longer
    /// consistent with it): one pass in order, sharing each cell's centre
    /// as the update does. A look-ahead scores a predicted view with it.
    pub fn seen_past(&self, obs: &ClutterObservation) -> usize {
        let mut centre = (usize::MAX, None);
        self.alive.iter().filter(|&&id| !self.consistent_in(id as usize, obs, &mut centre)).count()
    }

    /// [`ClutterHypotheses::consistent`], with what the poses of one cell
    /// share kept in `centre`: (the cell, whether its centre is seen past
    /// at the box's height). Every yaw bin's samples begin with the centre
    /// (the same point), so a pass over the poses in order tests it once a
    /// cell; the answers are the same either way.
    fn consistent_in(&self, id: usize, obs: &ClutterObservation, centre: &mut (usize, Option<bool>)) -> bool {
        let g = &self.grid;
        let p = g.pose(id);
        // Every grid centre is on the table; the box may overhang its edge, as a real one can.
        let (x, z, _) = g.centre(p);
        let h = g.size[2];
        let offs = &g.offsets[p.yaw_bin];
        // Seen: the camera sees past a sample point (a pixel that returned
        // nothing says nothing). In a heap the target may rest on other
        // objects, as high as the lowest surface seen over its sample points:
        // the pose stands if at one such elevation (2 cm steps) no sample
        // point is seen past.
        // The distance compared is along the pixel's own ray to the plane of
        // the point, not to the point: a pixel (about 1 cm at the table) need
        // not pass through the point that projects into it, and on a tilted
        // view that alone differs by millimetres, which with depth noise
        // exceeded the margin on a target in plain view.
        let seen_past = |q: V3| {
            obs.camera.project(q).is_some_and(|(pix, _)| {
                let d = obs.image.depth[pix];
                let r = obs.camera.ray(pix);
                d.is_finite() && r.y < 0.0 && d > (q.y - obs.camera.origin.y) / r.y + g.cfg.visibility_margin
            })
        };
        let cell = id / g.cfg.yaw_bins;
        if centre.0 != cell {
            *centre = (cell, None);
        }
        let mut lift = 0.0f32;
        let mut top = f32::NAN;
        loop {
            let seen = match offs.split_first() {
                Some((&(dx, dz), rest)) if lift == 0.0 && dx == 0.0 && dz == 0.0 => {
                    *centre.1.get_or_insert_with(|| seen_past(V3::new(x + dx, h, z + dz)))
                        || rest.iter().any(|&(dx, dz)| seen_past(V3::new(x + dx, h, z + dz)))
                }
                _ => offs.iter().any(|&(dx, dz)| seen_past(V3::new(x + dx, h + lift, z + dz))),
            };
            if !seen {
                return true;
            }
            lift += ELEVATION_STEP;
            if top.is_nan() {
                // Most poses seen past stand over the table: one sample that
                // low settles the first comparison (the lowest is no higher).
                if self.some_surface_below(x, z, offs, lift) {
                    return false;
                }
                top = self.surface_under(x, z, offs);
            }
            if lift > top + 1e-6 {
                return false;
            }
        }
    }

    /// The observed object height under each sample point (0 where the
    /// table shows, and off the maps), capped at a metre.
    fn heights_under<'s>(&'s self, x: f32, z: f32, offs: &'s [(f32, f32)]) -> impl Iterator<Item = f32> + 's {
        let g = &self.grid;
        let c = g.cfg.cell;
        offs.iter().map(move |&(dx, dz)| {
            let (qx, qz) = (x + dx, z + dz);
            let (col, row) = ((qx / c) as usize, (qz / c) as usize);
            if qx < 0.0 || qz < 0.0 || col >= g.cols || row >= g.rows {
                0.0
            } else {
                (self.maps.height.as_slice()[row * g.cols + col] as f32).min(1.0)
            }
        })
    }

    /// Whether a surface under one of the sample points is lower than
    /// `lift` (as [`ClutterHypotheses::surface_under`] compares: `lift > h + 1e-6`).
    fn some_surface_below(&self, x: f32, z: f32, offs: &[(f32, f32)], lift: f32) -> bool {
        self.heights_under(x, z, offs).any(|h| lift > h + 1e-6)
    }

    /// The lowest observed object height under the sample points (0 where
    /// the table shows): as high as the target could rest, metres.
    fn surface_under(&self, x: f32, z: f32, offs: &[(f32, f32)]) -> f32 {
        self.heights_under(x, z, offs).fold(f32::MAX, f32::min).min(1.0)
    }

    /// Coverage from `alive`; the mass from `hidden` (the poses consistent
    /// as unseen) and the candidates.
    fn rebuild_coverage(&mut self, hidden: &[u32]) {
        self.coverage.fill(0);
        self.mass.fill(0.0);
        let k = self.grid.cfg.yaw_bins;
        for &id in &self.alive {
            self.coverage.as_mut_slice()[id as usize / k] += 1;
        }
        let in_candidates: f64 = self.candidates.iter().map(|c| c.1).sum();
        let each = (1.0 - in_candidates) / hidden.len().max(1) as f64;
        for &id in hidden {
            self.mass.as_mut_slice()[id as usize / k] += each;
        }
        for &(id, m) in &self.candidates {
            self.mass.as_mut_slice()[id as usize / k] += m;
        }
    }

    /// The candidates' poses and masses (see the module docs); poses off the grid are dropped.
    fn weigh(&self, obs: &ClutterObservation, any_hidden: bool) -> Vec<(u32, f64)> {
        let g = &self.grid;
        let odds: Vec<(u32, f64)> = obs
            .candidates
            .iter()
            .filter_map(|&(d, p)| {
                let d = &obs.percept.detections[d];
                let p = f64::from(p).clamp(1e-6, 1.0 - 1e-6);
                g.snap(d.x, d.z, d.yaw).map(|pose| (g.id(pose) as u32, p / (1.0 - p)))
            })
            .collect();
        let total = odds.iter().map(|o| o.1).sum::<f64>() + f64::from(u8::from(any_hidden));
        odds.into_iter().map(|(id, o)| (id, o / total)).collect()
    }
}

/// Mark free (0) every cell of `occupancy` that a pixel's ray passes
/// through lower than `free` above the table plane before it returns, where
/// `free` is the least height perception takes for an object (1.5 x
/// `plane_threshold`: nothing taller stands there). Walking the rays, not
/// only their end points, covers the far table, where the pixels' end points
/// are sparser than the cells.
fn free_space(obs: &ClutterObservation, g: &PoseGrid, occupancy: &mut Grid<f64>) {
    let [a, b, c] = obs.percept.plane;
    let free = obs.percept.min_height;
    let norm = (a * a + b * b + 1.0).sqrt();
    let above = |p: V3| (p.y - (a * p.x + b * p.z + c)) / norm;
    let eye = obs.camera.origin;
    let h0 = above(eye);
    let cell = g.cfg.cell;
    let step = cell / 2.0;
    let (cols, rows) = (g.cols, g.rows);
    let occ = occupancy.as_mut_slice();
    for (i, &d) in obs.image.depth.iter().enumerate() {
        if !d.is_finite() {
            continue;
        }
        let r = obs.camera.ray(i);
        let end = eye + r * d;
        let (h1, dh) = (above(end), above(eye + r) - h0);
        if dh >= 0.0 {
            continue; // the ray does not descend towards the table
        }
        // The stretch of the ray lower than `free` above the plane, up to
        // where it returned (short of it if it met an object there).
        let t0 = ((free - h0) / dh).max(0.0);
        if h1 > free {
            continue; // it returned from an object before coming that low
        }
        // No further than the plane: past it the ray is under the table
        // (seen past its edge), which says nothing of the top.
        let t1 = d.min(-h0 / dh);
        if t1 <= t0 {
            continue;
        }
        let horizontal = (r.x * r.x + r.z * r.z).sqrt().max(1e-6);
        let n = (((t1 - t0) * horizontal / step).ceil() as usize).max(1);
        for k in 0..=n {
            let p = eye + r * (t0 + (t1 - t0) * k as f32 / n as f32);
            if p.x < 0.0 || p.z < 0.0 {
                continue;
            }
            let (col, row) = ((p.x / cell) as usize, (p.z / cell) as usize);
            if col < cols && row < rows {
                occ[row * cols + col] = 0.0;
            }
        }
    }
}

impl HypothesisSet for ClutterHypotheses {
    fn len(&self) -> usize {
        self.alive.len()
    }

    fn coverage(&self) -> &Grid<u32> {
        &self.coverage
    }
}

/// The table-plane maps of one observation on `g`'s grid: free space from
/// the rays, then the object points (see [`PlaneMaps`]). The belief rebuilds
/// them so each step; what else may act on one image (an expert's
/// look-ahead) gets the same maps.
pub fn plane_maps(g: &PoseGrid, obs: &ClutterObservation) -> PlaneMaps {
    // Table-plane maps: free space from the rays, then the object points.
    let mut maps = PlaneMaps {
        occupancy: Grid::filled(g.rows, g.cols, UNKNOWN),
        height: Grid::filled(g.rows, g.cols, 0.0),
    };
    free_space(obs, g, &mut maps.occupancy);
    // Each object point, and the surface between it and its right and lower
    // neighbours in the image where both are within 2 cm, or 5 cm in one
    // cluster (sampled every half cell): pixel rows are sparser than the cells on the
    // far table, and a surface is not free between its samples.
    let width = obs.image.width;
    let pts = &obs.percept.points;
    let mut of_pixel = vec![usize::MAX; obs.image.depth.len()];
    for (i, q) in pts.iter().enumerate() {
        of_pixel[q.pixel] = i;
    }
    let (cell, cols, rows) = (g.cfg.cell, g.cols, g.rows);
    let mut mark = |p: V3, h: f32| {
        if p.x < 0.0 || p.z < 0.0 {
            return;
        }
        let (col, row) = ((p.x / cell) as usize, (p.z / cell) as usize);
        if col < cols && row < rows {
            let i = row * cols + col;
            maps.occupancy.as_mut_slice()[i] = 1.0;
            let m = &mut maps.height.as_mut_slice()[i];
            *m = m.max(f64::from(h));
        }
    };
    for (i, q) in pts.iter().enumerate() {
        mark(q.p, q.height);
        let cl = obs.percept.cluster_of.get(i).copied().unwrap_or(usize::MAX);
        let (px, py) = (q.pixel % width, q.pixel / width);
        let right = (px + 1 < width).then(|| q.pixel + 1);
        let below = (py + 1 < obs.image.height).then(|| q.pixel + width);
        for j in [right, below].into_iter().flatten().map(|pix| of_pixel[pix]) {
            if j == usize::MAX {
                continue;
            }
            let o = &pts[j];
            let gap = (o.p - q.p).length();
            let one = cl != usize::MAX && obs.percept.cluster_of.get(j) == Some(&cl);
            if gap > if one { 0.05 } else { 0.02 } {
                continue;
            }
            let n = ((gap / (cell / 2.0)).ceil() as usize).max(1);
            for k in 1..n {
                let t = k as f32 / n as f32;
                mark(q.p.lerp(o.p, t), q.height + (o.height - q.height) * t);
            }
        }
    }
    maps
}

impl<'a> Observe<ClutterObservation<'a>> for ClutterHypotheses {
    /// Rebuild the set from one observation (see the module docs); returns
    /// how many poses of the full grid are inconsistent.
    fn observe(&mut self, obs: &ClutterObservation<'a>) -> usize {
        let g = self.grid.clone();
        let g = &g;
        self.maps = plane_maps(g, obs);
        self.recognised = false;
        self.forgot = false;
        let carried = self.carried.take();
        if let Some(d) = obs.declare.map(|t| &obs.percept.detections[t]) {
            if let Some(p) = g.snap(d.x, d.z, d.yaw) {
                let id = g.id(p) as u32;
                self.alive = vec![id];
                self.candidates = vec![(id, 1.0)];
                self.recognised = true;
                self.hidden.clear();
                self.rebuild_coverage(&[]);
                return g.len() - 1;
            }
        }
        let k = g.cfg.yaw_bins;
        let allowed = |id: u32| carried.as_ref().is_none_or(|m| m.as_slice()[id as usize / k]);
        let mut centre = (usize::MAX, None);
        let mut hidden: Vec<u32> = (0..g.len() as u32)
            .filter(|&id| allowed(id) && self.consistent_in(id as usize, obs, &mut centre))
            .collect();
        if hidden.is_empty() && carried.is_some() {
            let mut centre = (usize::MAX, None);
            hidden =
                (0..g.len() as u32).filter(|&id| self.consistent_in(id as usize, obs, &mut centre)).collect();
            self.forgot = !hidden.is_empty();
        }
        // Only the memory reads the last step's hidden poses (`carry`).
        if g.cfg.memory {
            self.hidden.clone_from(&hidden);
        }
        self.candidates = self.weigh(obs, !hidden.is_empty());
        let mut alive = hidden.clone();
        alive.extend(self.candidates.iter().map(|c| c.0));
        alive.sort_unstable();
        alive.dedup();
        self.alive = alive;
        self.rebuild_coverage(&hidden);
        self.grid.len() - self.alive.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clutter::camera::CameraConfig;
    use crate::clutter::perception::Detection;

    fn detection(x: f32, z: f32) -> Detection {
        Detection {
            class: Some(0),
            x,
            z,
            yaw: 0.0,
            axis: 0.0,
            top: 0.02,
            extent: (0.08, 0.04),
            points: 50,
            score: 0.5,
        }
    }

    /// Candidates hold their odds' share and the hidden poses the rest; with
    /// no hidden pose the candidates share everything; a declaration holds it all.
    #[test]
    fn candidate_mass_follows_the_odds() {
        let grid = PoseGrid::new(BeliefConfig::default(), [0.8, 0.6], [0.08, 0.05, 0.02]).unwrap();
        let camera = Camera::new(CameraConfig::default()).unwrap();
        let (w, h) = (camera.cfg.width, camera.cfg.height);
        let percept = Percept {
            min_height: 0.012,
            detections: vec![detection(0.2, 0.3), detection(0.6, 0.3)],
            target: Some(1),
            candidates: vec![1, 0],
            ..Percept::default()
        };
        let mass_at = |h: &ClutterHypotheses, x: f32, z: f32| {
            let p = h.grid.snap(x, z, 0.0).unwrap();
            h.mass().as_slice()[h.grid.id(p) / h.grid.cfg.yaw_bins]
        };
        // Nothing returned: every pose may be hidden. Odds 1 and 3: masses 1/5 and 3/5.
        let blank =
            RgbdImage { width: w, height: h, depth: vec![f32::NAN; w * h], colour: vec![[0.0; 3]; w * h] };
        let obs = |image, declare| ClutterObservation {
            image,
            camera: &camera,
            percept: &percept,
            declare,
            candidates: vec![(1, 0.75), (0, 0.5)],
        };
        let mut hs = ClutterHypotheses::new(grid.clone());
        hs.observe(&obs(&blank, None));
        assert_eq!(hs.len(), grid.len());
        let hidden_share = 0.2 / grid.len() as f64 * grid.cfg.yaw_bins as f64;
        assert!((mass_at(&hs, 0.6, 0.3) - (0.6 + hidden_share)).abs() < 1e-9);
        assert!((mass_at(&hs, 0.2, 0.3) - (0.2 + hidden_share)).abs() < 1e-9);
        assert!((hs.mass().as_slice().iter().sum::<f64>() - 1.0).abs() < 1e-9);
        // Everything seen a metre past every pose: no pose hidden; the candidates share it all.
        let seen =
            RgbdImage { width: w, height: h, depth: vec![100.0; w * h], colour: vec![[0.0; 3]; w * h] };
        hs.observe(&obs(&seen, None));
        assert_eq!(hs.len(), 2, "only the candidates are left");
        assert!((mass_at(&hs, 0.6, 0.3) - 0.75).abs() < 1e-9);
        assert!((mass_at(&hs, 0.2, 0.3) - 0.25).abs() < 1e-9);
        hs.observe(&obs(&seen, Some(1)));
        assert!(hs.recognised && hs.len() == 1);
        assert!((mass_at(&hs, 0.6, 0.3) - 1.0).abs() < 1e-9);
    }

    /// A capsule holds the points within its radius of its segment, and a
    /// pick's (a point segment) a disc.
    #[test]
    fn a_disturbed_region_is_a_capsule() {
        let push = Disturbed { a: (0.2, 0.3), b: (0.3, 0.3), r: 0.05 };
        assert!(push.contains(0.25, 0.349) && push.contains(0.16, 0.3) && push.contains(0.34, 0.3));
        assert!(!push.contains(0.25, 0.351) && !push.contains(0.14, 0.3) && !push.contains(0.36, 0.3));
        assert!(!push.contains(0.34, 0.34), "past the end the region is round");
        let pick = Disturbed { a: (0.2, 0.3), b: (0.2, 0.3), r: 0.05 };
        assert!(pick.contains(0.23, 0.33) && !pick.contains(0.24, 0.34));
    }

    /// With `memory`, a place seen empty stays ruled out when it is hidden
    /// again, but for `drift` around what was hidden and the disturbed
    /// regions; a step whose memory leaves nothing falls back to the
    /// observation alone (`forgot`); without memory each observation stands
    /// alone.
    #[test]
    fn memory_keeps_what_was_seen_empty_ruled_out() {
        let cfg = BeliefConfig { memory: true, ..BeliefConfig::default() };
        let grid = PoseGrid::new(cfg, [0.8, 0.6], [0.08, 0.05, 0.02]).unwrap();
        let camera = Camera::new(CameraConfig::default()).unwrap();
        let (w, h) = (camera.cfg.width, camera.cfg.height);
        let percept = Percept { min_height: 0.012, ..Percept::default() };
        // Seen a metre past the table where the pixel's ray meets it at x < split, nothing elsewhere.
        let image = |seen: &dyn Fn(f32) -> bool| {
            let depth = (0..w * h)
                .map(|i| {
                    let r = camera.ray(i);
                    let t = -camera.origin.y / r.y;
                    if r.y < 0.0 && seen(camera.origin.x + t * r.x) {
                        t + 1.0
                    } else {
                        f32::NAN
                    }
                })
                .collect();
            RgbdImage { width: w, height: h, depth, colour: vec![[0.0; 3]; w * h] }
        };
        let left_seen = image(&|x| x < 0.4);
        let blank = image(&|_| false);
        let obs = |image| ClutterObservation {
            image,
            camera: &camera,
            percept: &percept,
            declare: None,
            candidates: Vec::new(),
        };
        let cols_alive = |hs: &ClutterHypotheses| {
            let mut c: Vec<usize> = hs.alive().iter().map(|&id| hs.grid.pose(id as usize).col).collect();
            c.dedup();
            c.sort_unstable();
            c.dedup();
            c
        };
        let mut hs = ClutterHypotheses::new(grid.clone());
        hs.observe(&obs(&left_seen));
        let right = cols_alive(&hs);
        // The poses whose box stays right of x = 0.4 (plus the conservative sampling's margin).
        assert!(!right.is_empty() && right[0] >= 40 && right[0] <= 44, "{:?}", &right[..3]);
        let stay = hs.len();
        // Nothing moved the target: the left stays ruled out when nothing is seen, but for 2 cm.
        hs.carry(&[]);
        hs.observe(&obs(&blank));
        let cols = cols_alive(&hs);
        assert_eq!(cols[0], right[0] - 2, "drift: two 1 cm cells");
        assert!(hs.len() > stay && !hs.forgot);
        // A push on the left may have moved the target there: its capsule comes back.
        hs.carry(&[Disturbed { a: (0.1, 0.3), b: (0.2, 0.3), r: 0.05 }]);
        hs.observe(&obs(&blank));
        let back: Vec<usize> = hs
            .alive()
            .iter()
            .map(|&id| hs.grid.pose(id as usize))
            .filter(|p| p.col < 30)
            .map(|p| p.col)
            .collect();
        assert!(back.iter().all(|&c| (5..25).contains(&c)) && back.contains(&5) && back.contains(&24));
        // Nothing left where the memory allows: the observation alone, and it says so.
        let mut hs = ClutterHypotheses::new(grid.clone());
        hs.observe(&obs(&left_seen));
        hs.carry(&[]);
        let right_seen = image(&|x| x >= 0.4);
        hs.observe(&obs(&right_seen));
        assert!(hs.forgot && !hs.is_empty());
        assert!(cols_alive(&hs).iter().all(|&c| c < 40));
        // Without memory every observation stands alone.
        let mut plain = ClutterHypotheses::new(
            PoseGrid::new(BeliefConfig::default(), [0.8, 0.6], [0.08, 0.05, 0.02]).unwrap(),
        );
        plain.observe(&obs(&left_seen));
        plain.carry(&[]);
        plain.observe(&obs(&blank));
        assert_eq!(plain.len(), grid.len());
    }

    /// The pass over every pose (a cell's centre tested once for all its
    /// yaw bins, the first comparison settled by one low surface) answers
    /// as the plain test does for each pose alone: no sample point seen
    /// past at the box's height, or at one of the 2 cm steps up to the
    /// lowest surface seen under its samples. On the env's own images of
    /// settled heaps and after actions.
    #[test]
    fn the_pass_over_the_poses_answers_as_each_pose_alone() {
        use crate::clutter::env::{Clutter, ClutterConfig};
        use hypodagger::Env;
        let plain = |hs: &ClutterHypotheses, id: usize, obs: &ClutterObservation| {
            let g = &hs.grid;
            let p = g.pose(id);
            let (x, z, _) = g.centre(p);
            let offs = &g.offsets[p.yaw_bin];
            let seen_past = |q: V3| {
                obs.camera.project(q).is_some_and(|(pix, _)| {
                    let (d, r) = (obs.image.depth[pix], obs.camera.ray(pix));
                    d.is_finite()
                        && r.y < 0.0
                        && d > (q.y - obs.camera.origin.y) / r.y + g.cfg.visibility_margin
                })
            };
            let top = hs.surface_under(x, z, offs);
            let mut lift = 0.0f32;
            loop {
                if !offs.iter().any(|&(dx, dz)| seen_past(V3::new(x + dx, g.size[2] + lift, z + dz))) {
                    return true;
                }
                lift += ELEVATION_STEP;
                if lift > top + 1e-6 {
                    return false;
                }
            }
        };
        let mut env = Clutter::new(ClutterConfig::default()).unwrap();
        let (mut lifted, mut poses) = (0, 0);
        for seed in 0..3 {
            env.reset(seed);
            for step in 0..3 {
                let s = env.state();
                let n = s.depth.len();
                let (width, height) = (env.camera.cfg.width, env.camera.cfg.height);
                let image = RgbdImage { width, height, depth: s.depth.clone(), colour: vec![[0.0; 3]; n] };
                let obs = ClutterObservation {
                    image: &image,
                    camera: &env.camera,
                    percept: &s.percept,
                    declare: None,
                    candidates: Vec::new(),
                };
                let hs = &s.hypotheses;
                let mut centre = (usize::MAX, None);
                for id in 0..hs.grid.len() {
                    let want = plain(hs, id, &obs);
                    assert_eq!(
                        hs.consistent_in(id, &obs, &mut centre),
                        want,
                        "seed {seed}, step {step}, pose {id}"
                    );
                    assert_eq!(hs.consistent(id, &obs), want);
                    poses += usize::from(want);
                    let p = hs.grid.pose(id);
                    let (x, z, _) = hs.grid.centre(p);
                    lifted += usize::from(want && hs.surface_under(x, z, &hs.grid.offsets[p.yaw_bin]) > 0.0);
                }
                let refuted = hs.alive().iter().filter(|&&id| !plain(hs, id as usize, &obs)).count();
                assert_eq!(hs.seen_past(&obs), refuted, "seed {seed}, step {step}: the set's pass");
                let Some(&a) = env.state().feasible.first() else { break };
                if env.step(a).unwrap().terminated {
                    break;
                }
            }
        }
        assert!(poses > 1000 && lifted > 0, "{poses} poses consistent, {lifted} of them over a surface");
    }
}
