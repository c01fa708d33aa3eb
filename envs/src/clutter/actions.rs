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
//!
//! Three options: `aligned` (on by default) reads a push's template turned
//! into the push's own frame (what lies ahead of the push is one feature
//! whichever way it goes, as the push-grasping literature turns its height
//! maps), with the primitive marked pick or push only; `memory` (on) adds
//! whether the candidate acts on the object the last push moved and
//! whether it pushes it straight back; `grasp_channel` (off) adds a sixth
//! channel, 1 at the cells of detections a pick is feasible on; `centre`
//! adds how near the candidate's object is to the centre of everything seen
//! on the table (the heap's middle, where a heap's hidden target tends to
//! lie: a context the 3 x 3 template cannot see); `lookahead` (off) adds
//! what the look-ahead's heap model ([`super::lookahead::HeapModel`])
//! predicts the candidate would uncover.

use super::belief::PlaneMaps;
use super::env::{ClutterAction, ClutterState};
use super::lookahead::HeapModel;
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
    /// Read a push's templates in the push's own frame (rotated so it
    /// pushes along +x: "ahead" is the same feature whatever the
    /// direction), and mark the primitive pick or push only; `false`: the
    /// table's frame and a one-hot of the five primitives.
    pub aligned: bool,
    /// A sixth channel: where the detections are that a grasp is planned on
    /// and an arm reaches (1 at their cells, 0 elsewhere), from the same
    /// perception the picks are made feasible on.
    pub grasp_channel: bool,
    /// Two features of what the last action did: whether the candidate acts
    /// on the object the last push moved (the detection within
    /// [`MEMORY_RADIUS`] of where that push should have left it), and
    /// whether it pushes that object straight back.
    pub memory: bool,
    /// One feature: how near the candidate's object is to the centroid of
    /// the table cells seen occupied, `1 / (1 + d / cell)` at distance d
    /// (0 when nothing is seen occupied).
    pub centre: bool,
    /// Two features of the view the heap model
    /// ([`super::lookahead::HeapModel`]) predicts after the candidate: the
    /// look-ahead's score over the best score among the candidates (1 for
    /// the `lookahead` expert's choice, 0 for all when none uncovers a
    /// pose), and the share of the hypothesis set it would see past.
    pub lookahead: bool,
}

impl Default for ClutterFeatures {
    fn default() -> Self {
        ClutterFeatures {
            cell: 0.05,
            size: 3,
            local_radius: 0.15,
            aligned: true,
            grasp_channel: false,
            memory: true,
            centre: false,
            lookahead: false,
        }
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

    /// Channels of a template: hypothesis mass, inverse distance,
    /// occupancy, height, edge (and graspable, with `grasp_channel`).
    pub fn channels(&self) -> usize {
        CHANNELS + usize::from(self.grasp_channel)
    }

    /// Primitive features after the template: the five primitives one-hot,
    /// or (aligned) pick and push.
    fn primitive_dim(&self) -> usize {
        if self.aligned {
            2
        } else {
            Primitive::ALL.len()
        }
    }
}

/// `memory`: the pushed object is looked for this near where the push should have left it, metres.
pub const MEMORY_RADIUS: f32 = 0.06;

/// Channels of the paper's template: hypothesis mass, inverse distance, occupancy, height, edge
/// ([`ClutterFeatures::channels`] counts the optional one).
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
    /// 1 where a detection a pick is feasible on has its centre (`grasp_channel`).
    pub graspable: Option<Grid<f64>>,
    /// The centroid (x, z) of the fine cells seen occupied, metres; `None`
    /// if none is or without `centre` (the only feature that reads it).
    pub centroid: Option<(f64, f64)>,
}

/// The coarse cell of table point (x, z) on maps of `rows` x `cols` cells
/// of side `cell` (points off the table read the nearest edge cell).
fn coarse_cell(x: f32, z: f32, cell: f32, rows: usize, cols: usize) -> Cell {
    Cell::new(((z / cell).max(0.0) as usize).min(rows - 1), ((x / cell).max(0.0) as usize).min(cols - 1))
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
    let centroid = if f.centre { occupied_centroid(occupancy, f64::from(g.cfg.cell)) } else { None };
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
    let graspable = f.grasp_channel.then(|| {
        let mut m = Grid::filled(rows, cols, 0.0);
        for a in s.feasible.iter().filter(|a| a.primitive == Primitive::Pick) {
            let d = &s.percept.detections[a.detection];
            m[coarse_cell(d.x, d.z, f.cell, rows, cols)] = 1.0;
        }
        m
    });
    CoarseMaps { hypotheses: hyp, idt, occupancy: occ, height: hgt, edge, graspable, centroid }
}

/// The centroid (x, z) of the cells of `occupancy` (side `cell`) seen occupied, metres; `None` if none is.
fn occupied_centroid(occupancy: &Grid<f64>, cell: f64) -> Option<(f64, f64)> {
    let (mut seen, mut sx, mut sz) = (0usize, 0.0f64, 0.0f64);
    for r in 0..occupancy.rows() {
        for c in 0..occupancy.cols() {
            if occupancy[Cell::new(r, c)] == 1.0 {
                seen += 1;
                sx += c as f64 + 0.5;
                sz += r as f64 + 0.5;
            }
        }
    }
    (seen > 0).then(|| (sx / seen as f64 * cell, sz / seen as f64 * cell))
}

/// `centre`: `1 / (1 + d / cell)` at distance d of (x, z) from the maps'
/// centroid of occupied cells; 0 without one.
pub fn centre_nearness(m: &CoarseMaps, x: f32, z: f32, cell: f32) -> f64 {
    m.centroid.map_or(0.0, |(cx, cz)| {
        let d = (f64::from(x) - cx).hypot(f64::from(z) - cz);
        1.0 / (1.0 + d / f64::from(cell))
    })
}

/// The clutter action space.
#[derive(Clone, Debug)]
pub struct ClutterActions {
    pub features: ClutterFeatures,
    /// What the `lookahead` features read.
    model: HeapModel,
}

impl ClutterActions {
    /// The features `features` of the robot and camera `model` is of.
    pub fn new(features: ClutterFeatures, model: HeapModel) -> Self {
        ClutterActions { features, model }
    }

    /// The `lookahead` features of `actions` in `s`, two per action: the
    /// heap model's score over the best among them, and the share of the
    /// hypothesis set seen past. An action's twin by the other arm does the
    /// same to the heap, so each (object, primitive) is predicted once.
    pub fn lookahead(&self, s: &ClutterState, actions: &[ClutterAction]) -> Vec<[f64; 2]> {
        use hypodagger::HypothesisSet;
        let tried = self.model.seen_past(s, actions);
        let best = tried.iter().map(|(a, n)| super::lookahead::weighted(a, *n)).fold(0.0, f64::max);
        let poses = s.hypotheses.len().max(1) as f64;
        actions
            .iter()
            .map(|a| {
                let (t, seen) = tried
                    .iter()
                    .find(|(t, _)| t.detection == a.detection && t.primitive == a.primitive)
                    .expect("one_arm keeps one of each object and primitive");
                let score = super::lookahead::weighted(t, *seen);
                [if best > 0.0 { score / best } else { 0.0 }, *seen as f64 / poses]
            })
            .collect()
    }

    /// The coarse maps are cheap (a few thousand cells), so they are
    /// recomputed for every decision rather than cached.
    fn with_maps<R>(&self, s: &ClutterState, f: impl FnOnce(&CoarseMaps) -> R) -> R {
        f(&coarse_maps(s, &self.features))
    }

    /// The channels' `size x size` templates around table point (x, z),
    /// appended to `out` (hypothesis mass, inverse distance, occupancy,
    /// height, edge, graspable if on; beyond the table every channel reads 0
    /// but the edge, 1), in the table's frame.
    pub fn template(&self, m: &CoarseMaps, x: f32, z: f32, out: &mut Vec<f64>) {
        self.template_facing(m, x, z, 0, out);
    }

    /// [`ClutterActions::template`] turned so that table direction `facing`
    /// (a push's: 0 +x, 1 +z, 2 −x, 3 −z) reads as +x: offset (f, s) of the
    /// turned template (f ahead, s to the side) is table offset (x, z) =
    /// (f, s), (−s, f), (−f, −s), (s, −f) — rotations, never a mirror.
    pub fn template_facing(&self, m: &CoarseMaps, x: f32, z: f32, facing: u8, out: &mut Vec<f64>) {
        let at = coarse_cell(x, z, self.features.cell, m.idt.rows(), m.idt.cols());
        let k = self.features.size;
        let h = (k / 2) as isize;
        let mut patch = Vec::new();
        let mut read = |map: &Grid<f64>, pad: f64, out: &mut Vec<f64>| {
            if facing.is_multiple_of(4) {
                // The table's own frame: the patch as it is read.
                read_patch(map, at, k, pad, out);
                return;
            }
            patch.clear();
            read_patch(map, at, k, pad, &mut patch);
            // Row s (side), column f (ahead) of the turned template, from the patch's (z, x) offsets.
            for s in -h..=h {
                for f in -h..=h {
                    let (dx, dz) = match facing % 4 {
                        0 => (f, s),
                        1 => (-s, f),
                        2 => (-f, -s),
                        _ => (s, -f),
                    };
                    out.push(patch[((dz + h) * k as isize + dx + h) as usize]);
                }
            }
        };
        for map in [&m.hypotheses, &m.idt, &m.occupancy, &m.height] {
            read(map, 0.0, out);
        }
        read(&m.edge, 1.0, out);
        if let Some(g) = &m.graspable {
            read(g, 0.0, out);
        }
    }

    /// The name of every candidate feature, in
    /// [`LocalActionSpace::candidates`]' order ([`LocalActionSpace::candidate_dim`]
    /// of them): each template cell as `channel[row,col]`, the offsets from
    /// the object's cell (for a pick, and for every primitive unless
    /// `aligned`, the table's z and x; for an aligned push, side and
    /// ahead), then the primitive's, the arm's and the optional features.
    pub fn candidate_names(&self) -> Vec<String> {
        let f = &self.features;
        let h = (f.size / 2) as isize;
        let mut channels = vec!["hypotheses", "inverse-distance", "occupancy", "height", "edge"];
        if f.grasp_channel {
            channels.push("graspable");
        }
        let mut names = Vec::with_capacity(self.candidate_dim());
        for c in channels {
            for r in -h..=h {
                names.extend((-h..=h).map(|k| format!("{c}[{r},{k}]")));
            }
        }
        if f.aligned {
            names.extend(["pick".to_string(), "push".to_string()]);
        } else {
            names.extend(Primitive::ALL.iter().map(|p| p.name()));
        }
        names.push("arm".into());
        if f.memory {
            names.extend(["pushed-again".to_string(), "pushed-back".to_string()]);
        }
        if f.centre {
            names.push("centre".into());
        }
        if f.lookahead {
            names.extend(["lookahead-score".to_string(), "lookahead-seen".to_string()]);
        }
        names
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

    /// The object the last push moved: the detection nearest where that
    /// push should have left it, within [`MEMORY_RADIUS`], and the push's
    /// direction.
    pub fn pushed(s: &ClutterState) -> Option<(usize, u8)> {
        let (x, z, k) = s.last_push?;
        let ds = &s.percept.detections;
        let d2 = |i: usize| (ds[i].x - x).powi(2) + (ds[i].z - z).powi(2);
        let moved = (0..ds.len()).min_by(|&i, &j| d2(i).total_cmp(&d2(j)))?;
        (d2(moved).sqrt() <= MEMORY_RADIUS).then_some((moved, k))
    }

    /// Whether `a` acts on the object the last push moved ([`Self::pushed`]),
    /// and whether it pushes it straight back.
    pub fn after_push(pushed: Option<(usize, u8)>, a: &ClutterAction) -> (bool, bool) {
        match pushed {
            Some((d, k)) if d == a.detection => (true, a.primitive == Primitive::Push((k + 2) % 4)),
            _ => (false, false),
        }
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
        self.features.channels() * self.features.size * self.features.size
    }
    fn candidate_dim(&self) -> usize {
        self.state_dim()
            + self.features.primitive_dim()
            + 1
            + 2 * usize::from(self.features.memory)
            + usize::from(self.features.centre)
            + 2 * usize::from(self.features.lookahead)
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
        let pushed = Self::pushed(s);
        let ahead = if self.features.lookahead { self.lookahead(s, actions) } else { Vec::new() };
        self.with_maps(s, |m| {
            for (j, a) in actions.iter().enumerate() {
                let d = &s.percept.detections[a.detection];
                if self.features.aligned {
                    let facing = match a.primitive {
                        Primitive::Push(k) => k,
                        Primitive::Pick => 0,
                    };
                    self.template_facing(m, d.x, d.z, facing, feats);
                    feats.push(f64::from(u8::from(a.primitive == Primitive::Pick)));
                    feats.push(f64::from(u8::from(a.primitive != Primitive::Pick)));
                } else {
                    self.template(m, d.x, d.z, feats);
                    for p in Primitive::ALL {
                        feats.push(f64::from(u8::from(p == a.primitive)));
                    }
                }
                feats.push(f64::from(a.arm));
                if self.features.memory {
                    let (again, back) = Self::after_push(pushed, a);
                    feats.push(f64::from(u8::from(again)));
                    feats.push(f64::from(u8::from(back)));
                }
                if self.features.centre {
                    feats.push(centre_nearness(m, d.x, d.z, self.features.cell));
                }
                if let Some(v) = ahead.get(j) {
                    feats.extend_from_slice(v);
                }
            }
        });
    }
}
