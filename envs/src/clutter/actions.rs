//! The clutter env's actions and local features for the paper's decoders.
//!
//! Features are read from coarse table-plane maps (default 5 cm cells): the
//! hypotheses' probability mass (scaled to a peak of 1; see
//! [`super::belief`]), the inverse distance transform of its support,
//! occupancy, height and the workspace's edge (`1 / (1 + d / cell)` at
//! distance d from the nearest edge, 1 beyond it), as a 3 x 3 template
//! around the object an action acts on, followed by the primitive (one-hot)
//! and the arm. BE scores every feasible action; the B8
//! analogue only those on objects near the last manipulated location; MC
//! picks a primitive for the object nearest that location.

use super::belief::PlaneMaps;
use super::env::{ClutterAction, ClutterState};
use super::robot::Primitive;
use hypodagger::edt::DistanceTransform;
use hypodagger::features::read_patch;
use hypodagger::grid::{Cell, Grid};
use hypodagger::{LocalActionSpace, Scope};
use serde::{Deserialize, Serialize};

/// Feature settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterFeatures {
    /// Coarse cell side, metres.
    pub cell: f32,
    /// Template side (odd).
    pub size: usize,
    /// Objects within this of the last manipulated location are local, metres.
    pub local_radius: f32,
}

impl Default for ClutterFeatures {
    fn default() -> Self {
        ClutterFeatures { cell: 0.05, size: 3, local_radius: 0.15 }
    }
}

impl ClutterFeatures {
    /// Check the settings; the message names the field (`PREFIX.FIELD`).
    pub fn validate_as(&self, prefix: &str) -> Result<(), String> {
        use hypodagger::check;
        check::within(&format!("{prefix}.cell"), self.cell, 0.001, 1.0)
            .map_err(|e| format!("{e} (metres)"))?;
        if self.size.is_multiple_of(2) {
            return Err(format!("{prefix}.size = {}: the template side must be odd (1, 3, 5, …)", self.size));
        }
        check::count(&format!("{prefix}.size"), self.size, 1, check::limits::TEMPLATE)?;
        check::within(&format!("{prefix}.local_radius"), self.local_radius, 0.0, 10.0)?;
        Ok(())
    }
}

/// Channels of a template: hypothesis mass, inverse distance, occupancy, height, edge.
pub const CHANNELS: usize = 5;

/// The coarse maps of one state.
#[derive(Clone, Debug)]
pub struct CoarseMaps {
    pub hypotheses: Grid<f64>,
    pub idt: Grid<f64>,
    pub occupancy: Grid<f64>,
    pub height: Grid<f64>,
    /// Nearness to the workspace's edge: `1 / (1 + d / cell)` at distance d of the cell's centre.
    pub edge: Grid<f64>,
}

/// Compute the coarse maps of a state.
pub fn coarse_maps(s: &ClutterState, f: &ClutterFeatures) -> CoarseMaps {
    let g = &s.hypotheses.grid;
    let k = ((f.cell / g.cfg.cell).round() as usize).max(1);
    let (cols, rows) = (g.cols.div_ceil(k), g.rows.div_ceil(k));
    let mut hyp = Grid::filled(rows, cols, 0.0);
    let mut occ = Grid::filled(rows, cols, 0.0);
    let mut hgt = Grid::filled(rows, cols, 0.0f64);
    let mass = s.hypotheses.mass();
    let PlaneMaps { occupancy, height } = &s.hypotheses.maps;
    for r in 0..g.rows {
        for c in 0..g.cols {
            let cc = Cell::new(r / k, c / k);
            let fine = Cell::new(r, c);
            hyp[cc] += mass[fine];
            occ[cc] += occupancy[fine] / (k * k) as f64;
            hgt[cc] = hgt[cc].max(height[fine]);
        }
    }
    let max = hyp.as_slice().iter().copied().fold(0.0, f64::max);
    let max = if max > 0.0 { max } else { 1.0 };
    hyp.as_mut_slice().iter_mut().for_each(|v| *v /= max);
    hgt.as_mut_slice().iter_mut().for_each(|v| *v = (*v / 0.3).min(1.0));
    let support =
        Grid::from_vec(rows, cols, hyp.as_slice().iter().map(|&v| v > 0.0).collect()).expect("same shape");
    let mut idt = Grid::filled(rows, cols, 0.0);
    DistanceTransform::new().inverse(&support, &mut idt);
    let cell = f64::from(f.cell);
    let (w, d) = (f64::from(g.table[0]), f64::from(g.table[1]));
    let mut edge = Grid::filled(rows, cols, 0.0);
    for r in 0..rows {
        for c in 0..cols {
            let (x, z) = ((c as f64 + 0.5) * cell, (r as f64 + 0.5) * cell);
            let dist = x.min(w - x).min(z).min(d - z).max(0.0);
            edge[Cell::new(r, c)] = 1.0 / (1.0 + dist / cell);
        }
    }
    CoarseMaps { hypotheses: hyp, idt, occupancy: occ, height: hgt, edge }
}

/// The clutter action space.
#[derive(Clone, Debug, Default)]
pub struct ClutterActions {
    pub features: ClutterFeatures,
}

impl ClutterActions {
    pub fn new(features: ClutterFeatures) -> Self {
        ClutterActions { features }
    }

    /// The coarse maps are cheap (a few thousand cells), so they are
    /// recomputed for every decision rather than cached.
    fn with_maps<R>(&self, s: &ClutterState, f: impl FnOnce(&CoarseMaps) -> R) -> R {
        f(&coarse_maps(s, &self.features))
    }

    /// The channels' `size x size` templates around table point (x, z),
    /// appended to `out` (hypothesis mass, inverse distance, occupancy,
    /// height, edge; beyond the table every channel reads 0 but the edge, 1).
    pub fn template(&self, m: &CoarseMaps, x: f32, z: f32, out: &mut Vec<f64>) {
        let (rows, cols) = (m.idt.rows(), m.idt.cols());
        let at = Cell::new(
            ((z / self.features.cell).max(0.0) as usize).min(rows - 1),
            ((x / self.features.cell).max(0.0) as usize).min(cols - 1),
        );
        for map in [&m.hypotheses, &m.idt, &m.occupancy, &m.height] {
            read_patch(map, at, self.features.size, 0.0, out);
        }
        read_patch(&m.edge, at, self.features.size, 1.0, out);
    }

    /// The detection nearest the last manipulated location (the first if none).
    pub fn focus(&self, s: &ClutterState) -> Option<usize> {
        let ds = &s.percept.detections;
        if ds.is_empty() {
            return None;
        }
        let (lx, lz) = s.last.unwrap_or((ds[0].x, ds[0].z));
        (0..ds.len()).min_by(|&a, &b| {
            let d = |i: usize| (ds[i].x - lx).powi(2) + (ds[i].z - lz).powi(2);
            d(a).total_cmp(&d(b))
        })
    }

    fn local(&self, s: &ClutterState, a: &ClutterAction) -> bool {
        match s.last {
            None => true,
            Some((x, z)) => {
                let d = &s.percept.detections[a.detection];
                ((d.x - x).powi(2) + (d.z - z).powi(2)).sqrt() <= self.features.local_radius
            }
        }
    }
}

impl LocalActionSpace<ClutterState> for ClutterActions {
    type Action = ClutterAction;

    fn n_classes(&self) -> usize {
        Primitive::ALL.len()
    }
    fn state_dim(&self) -> usize {
        CHANNELS * self.features.size * self.features.size
    }
    fn candidate_dim(&self) -> usize {
        self.state_dim() + Primitive::ALL.len() + 1
    }

    fn class_action(&self, s: &ClutterState, k: usize) -> Option<ClutterAction> {
        let f = self.focus(s)?;
        let p = Primitive::ALL[k];
        s.feasible.iter().find(|a| a.detection == f && a.primitive == p).copied()
    }

    fn action_class(&self, s: &ClutterState, a: ClutterAction) -> Option<usize> {
        (Some(a.detection) == self.focus(s)).then(|| a.primitive.index())
    }

    fn state_features(&self, s: &ClutterState, out: &mut Vec<f64>) {
        let f = self.focus(s);
        self.with_maps(s, |m| match f {
            Some(i) => self.template(m, s.percept.detections[i].x, s.percept.detections[i].z, out),
            None => out.extend(std::iter::repeat_n(0.0, self.state_dim())),
        });
    }

    fn candidates(
        &self,
        s: &ClutterState,
        scope: Scope,
        actions: &mut Vec<ClutterAction>,
        feats: &mut Vec<f64>,
    ) {
        actions.clear();
        feats.clear();
        let local: Vec<ClutterAction> = s.feasible.iter().filter(|a| self.local(s, a)).copied().collect();
        match scope {
            Scope::Global => actions.extend_from_slice(&s.feasible),
            Scope::Local if local.is_empty() => actions.extend_from_slice(&s.feasible),
            Scope::Local => actions.extend(local),
        }
        self.with_maps(s, |m| {
            for a in actions.iter() {
                let d = &s.percept.detections[a.detection];
                self.template(m, d.x, d.z, feats);
                for p in Primitive::ALL {
                    feats.push(f64::from(u8::from(p == a.primitive)));
                }
                feats.push(f64::from(a.arm));
            }
        });
    }
}
