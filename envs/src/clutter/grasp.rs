//! Top grasps planned from perception alone.
//!
//! The planner sees one perceived cluster (its points, back-projected from
//! the depth image) and the agent's own table-plane maps (occupancy and the
//! highest point seen over each cell): a [`GraspView`], built from a
//! [`Percept`] and the belief's [`PlaneMaps`], neither of which can hold
//! simulator state (as [`super::camera::RgbdImage`] holds distances and colours only).
//! It tries closing directions every 15 degrees and three finger lines
//! across each; for each it takes the cluster's points under the finger
//! pads' line (the band), and
//!
//! - the **width** to open: as wide as the gripper opens, or (where the
//!   maps show something in the way) narrower in 1 cm steps down to the
//!   band's extent along the closing direction plus [`CLEARANCE`] on each
//!   side: the object's unseen part may stand out further than its seen one;
//! - the **height**: the fingertips go `grasp_depth` below the lower of
//!   the band's two sides' tops (never into the table), but no lower than
//!   the surfaces seen under the pads allow ([`PAD_CLEARANCE`] above them:
//!   keys lying on a box close with the pads just above the box's top), and
//!   the pads must still overlap the sides by [`MIN_CONTACT`];
//! - the **approach**, checked in the agent's own maps: no cell under a
//!   finger pad may have a surface seen higher than the fingertips, nor any
//!   cell the fingers sweep through as they close (between the pads, the
//!   cluster's own cells left out): what stands there would be closed on
//!   instead, or stop the fingers short of the cluster. Past the table's
//!   edge stands the bin's wall, as high as the robot knows it is;
//! - the **quality**: how antipodal the two contacts are — the contact
//!   faces (the band's points within 8 mm of either end, trimmed of its outermost 2.5%) should run across
//!   the closing direction; a face's direction is its points' principal
//!   axis on the table plane — times how well the band is seen, times the
//!   room the open pads leave beside the seen sides (full at 2 cm), times
//!   how near the finger line passes the cluster's centre (half at a pad's
//!   width off: a grasp off the centre turns the object as the pads close),
//!   times how near the closing runs to the cluster's minor axis (its
//!   points' second moments on the table plane, or for a target candidate
//!   the long side of the model pose perception fitted): across an elongated
//!   cluster is best, along it three quarters, between the two nothing (the
//!   pads meet two corners and turn it out), and a round cluster has no axis.
//!
//! The best collision-free candidate is the plan. Whatever the plan, the
//! physics decides what the fingers meet: a plan made on a cluster whose top
//! is hidden (under another object) comes down short of it or is refused.

use super::belief::PlaneMaps;
use super::perception::{Percept, Point};
use super::robot::RobotConfig;
use super::scene::Workspace;
use serde::{Deserialize, Serialize};

/// Free space left between each finger pad and the object's seen side when open, metres.
pub const CLEARANCE: f32 = 0.005;
/// Closing directions tried over half a turn.
pub const ANGLES: usize = 12;
/// A surface seen this far above the fingertips (or the palm) under them is a collision, metres.
const COLLISION_MARGIN: f32 = 0.005;
/// A contact face: the band's points within this of either end, metres.
const FACE: f32 = 0.008;
/// Openings tried, from the gripper's widest down, this far apart, metres.
const OPENING_STEP: f32 = 0.01;
/// Where a surface is seen under a pad, the tips stop this far above it, metres.
pub const PAD_CLEARANCE: f32 = 0.003;
/// The pads overlap the lower side's seen top by at least this, metres.
pub const MIN_CONTACT: f32 = 0.008;
/// Room between a pad and the seen side for full confidence, metres.
const FULL_ROOM: f32 = 0.02;
/// Band points for full confidence in a candidate.
const FULL_BAND: f32 = 15.0;

/// What the grasp planner is given: one cluster's points, the agent's
/// table-plane maps and the robot's own workspace. Every field is
/// perception's output or the robot's fixed knowledge.
pub struct GraspView<'a> {
    /// The cluster's points (world frame, from the depth image) with their height above the table plane.
    pub points: Vec<&'a Point>,
    /// The agent's occupancy and height maps.
    pub maps: &'a PlaneMaps,
    /// The maps' cell side, metres.
    pub cell: f32,
    /// The table and the bin's walls: past the table's edge a pad meets the
    /// wall's top (or, on a bare table, nothing).
    pub workspace: Workspace,
    /// The object's long axis on the table plane (radians from +x towards
    /// +z) and its spread across that axis over its spread along it, where
    /// perception has fitted a model's pose to the cluster (a target
    /// candidate's); `None`: the planner takes the points' second moments.
    pub axes: Option<(f32, f32)>,
}

impl<'a> GraspView<'a> {
    /// The view of detection `detection` of `percept`, with the agent's `maps`
    /// (cells of `cell`) in `workspace`. A target candidate's axes are those of
    /// the pose perception fitted to it, with the target model's `footprint`
    /// (long side, short side: [`super::objects::ObjectModel::footprint`]).
    pub fn of(
        percept: &'a Percept,
        detection: usize,
        maps: &'a PlaneMaps,
        cell: f32,
        workspace: Workspace,
        footprint: (f32, f32),
    ) -> GraspView<'a> {
        let points = percept
            .points
            .iter()
            .zip(&percept.cluster_of)
            .filter(|(_, &c)| c == detection)
            .map(|(p, _)| p)
            .collect();
        // `ObjState::yaw` turns the model's x axis (its long side) to
        // (cos yaw, -sin yaw) on the table plane.
        let axes = percept.candidates.contains(&detection).then(|| {
            let d = &percept.detections[detection];
            (-d.yaw, (footprint.1 / footprint.0.max(1e-6)).powi(2))
        });
        GraspView { points, maps, cell, workspace, axes }
    }

    /// The map cell of table point (x, z), if on the map.
    fn cell_of(&self, x: f32, z: f32) -> Option<usize> {
        let (rows, cols) = (self.maps.height.rows(), self.maps.height.cols());
        if x < 0.0 || z < 0.0 {
            return None;
        }
        let (c, r) = ((x / self.cell) as usize, (z / self.cell) as usize);
        (c < cols && r < rows).then_some(r * cols + c)
    }

    /// The cluster's own cells (a mask over the maps' cells), which are no
    /// obstacle to its grasp (every point of it lies, along the closing
    /// direction, between the pads or beside them): those its points fall
    /// in; those whose centre lies within the points' convex hull on the
    /// table plane (the maps fill the surface between the image's sparser
    /// far rows, and a face seen between samples is the cluster's); and
    /// those next to either that are seen no higher than the cluster's top
    /// (its silhouette's scattered points: every other object is taller
    /// than the target, which is what is grasped here).
    fn own_cells(&self) -> Vec<bool> {
        let (rows, cols) = (self.maps.height.rows(), self.maps.height.cols());
        let mut own = vec![false; rows * cols];
        // The cells of the points and of the hull, each once.
        let mut first = Vec::new();
        let mut mark = |i: usize| {
            if !own[i] {
                own[i] = true;
                first.push(i);
            }
        };
        self.points.iter().filter_map(|q| self.cell_of(q.p.x, q.p.z)).for_each(&mut mark);
        let hull = convex_hull(self.points.iter().map(|q| (q.p.x, q.p.z)).collect());
        let (lo, hi) = hull.iter().fold(((f32::MAX, f32::MAX), (f32::MIN, f32::MIN)), |(lo, hi), p| {
            ((lo.0.min(p.0), lo.1.min(p.1)), (hi.0.max(p.0), hi.1.max(p.1)))
        });
        if hull.len() >= 3 {
            let (c0, r0) =
                ((lo.0 / self.cell).floor().max(0.0) as usize, (lo.1 / self.cell).floor().max(0.0) as usize);
            let (c1, r1) = ((hi.0 / self.cell) as usize, (hi.1 / self.cell) as usize);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let centre = ((c as f32 + 0.5) * self.cell, (r as f32 + 0.5) * self.cell);
                    if inside_hull(&hull, centre) {
                        self.cell_of(centre.0, centre.1).into_iter().for_each(&mut mark);
                    }
                }
            }
        }
        let top = self.points.iter().map(|q| q.height).fold(0.0, f32::max) + COLLISION_MARGIN;
        let (occ, height) = (self.maps.occupancy.as_slice(), self.maps.height.as_slice());
        for &i in &first {
            let (r, c) = ((i / cols) as i64, (i % cols) as i64);
            for (dr, dc) in [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)] {
                let (r, c) = (r + dr, c + dc);
                if r >= 0 && c >= 0 && (r as usize) < rows && (c as usize) < cols {
                    let j = r as usize * cols + c as usize;
                    if occ[j] == 1.0 && height[j] as f32 <= top {
                        own[j] = true;
                    }
                }
            }
        }
        own
    }

    /// Highest surface seen over the rectangle centred at (x, z) with half
    /// sides `hu` along `u` and `hv` across it (0 where nothing is seen; the
    /// walls' height past the table's edge), leaving out the cells `own`
    /// marks (those of the cluster being grasped, which the pads stand
    /// clear of by less than a cell): the highest of its columns, samples
    /// half a cell apart along `u` ([`GraspView::column`]).
    fn highest(&self, x: f32, z: f32, u: (f32, f32), hu: f32, hv: f32, own: &[bool]) -> f32 {
        let step = self.cell / 2.0;
        let nu = (hu / step).ceil() as i32;
        (-nu..=nu)
            .map(|i| self.column(x, z, u, (i as f32 * step).clamp(-hu, hu), hv, own))
            .fold(0.0, f32::max)
    }

    /// [`GraspView::highest`]'s column `a` along `u` from (x, z): the samples
    /// half a cell apart across `u`, out to `hv` each side.
    fn column(&self, x: f32, z: f32, u: (f32, f32), a: f32, hv: f32, own: &[bool]) -> f32 {
        let step = self.cell / 2.0;
        let nv = (hv / step).ceil() as i32;
        let mut top = 0.0f32;
        for j in -nv..=nv {
            let b = (j as f32 * step).clamp(-hv, hv);
            let (px, pz) = (x + a * u.0 - b * u.1, z + a * u.1 + b * u.0);
            if !self.workspace.inside(px, pz, 0.0) {
                top = top.max(self.workspace.walls);
                continue;
            }
            let Some(i) = self.cell_of(px, pz) else { continue };
            if self.maps.occupancy.as_slice()[i] == 1.0 && !own[i] {
                top = top.max(self.maps.height.as_slice()[i] as f32);
            }
        }
        top
    }
}

/// [`GraspView::highest`] over the rectangles of one centre, axis and half
/// width `hv` and any half length: the columns a whole number of samples
/// from the centre are the same from one half length to the next, and each
/// is read once (the highest is a maximum, so the order does not matter).
struct Sweep<'a> {
    view: &'a GraspView<'a>,
    at: (f32, f32),
    u: (f32, f32),
    hv: f32,
    own: &'a [bool],
    /// Column i's highest, by i + `offset`; NaN until read.
    columns: Vec<f32>,
    offset: i32,
}

impl<'a> Sweep<'a> {
    fn new(
        view: &'a GraspView<'a>,
        at: (f32, f32),
        u: (f32, f32),
        hv: f32,
        own: &'a [bool],
        hu: f32,
    ) -> Self {
        let offset = (hu / (view.cell / 2.0)).ceil() as i32 + 1;
        Sweep { view, at, u, hv, own, columns: vec![f32::NAN; 2 * offset as usize + 1], offset }
    }

    /// [`GraspView::highest`] with half length `hu` (at most the `hu` it was made for).
    fn highest(&mut self, hu: f32) -> f32 {
        let step = self.view.cell / 2.0;
        let nu = (hu / step).ceil() as i32;
        let mut top = 0.0f32;
        for i in -nu..=nu {
            let a = (i as f32 * step).clamp(-hu, hu);
            let k = (i + self.offset) as usize;
            let v = if a != i as f32 * step {
                self.view.column(self.at.0, self.at.1, self.u, a, self.hv, self.own)
            } else if self.columns[k].is_nan() {
                let v = self.view.column(self.at.0, self.at.1, self.u, a, self.hv, self.own);
                self.columns[k] = v;
                v
            } else {
                self.columns[k]
            };
            top = top.max(v);
        }
        top
    }
}

/// A planned top grasp.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspPlan {
    /// Centre between the fingers on the table plane, metres.
    pub x: f32,
    pub z: f32,
    /// Closing direction, radians from +x towards +z.
    pub closing: f32,
    /// Distance between the finger pads when open, metres.
    pub opening: f32,
    /// Fingertips' height above the table when they close, metres.
    pub tip: f32,
    /// The highest point seen between the fingers, metres.
    pub top: f32,
    /// Antipodal quality in [0, 1] (see the module docs).
    pub quality: f32,
}

/// The convex hull of `pts` (Andrew's monotone chain), anticlockwise in
/// (x, z), without collinear points; fewer than 3 points come back as they are.
fn convex_hull(mut pts: Vec<(f32, f32)>) -> Vec<(f32, f32)> {
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross =
        |o: (f32, f32), a: (f32, f32), b: (f32, f32)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut hull: Vec<(f32, f32)> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let it: Box<dyn Iterator<Item = &(f32, f32)>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in it {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Whether `p` lies within (or on) the anticlockwise convex polygon `hull`.
fn inside_hull(hull: &[(f32, f32)], p: (f32, f32)) -> bool {
    (0..hull.len()).all(|i| {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0) >= 0.0
    })
}

/// The points' principal axis on the table plane, radians from their first
/// coordinate's axis towards the second, and the ratio of their spread across
/// it to their spread along it (0: a line, 1: no axis); `None` for fewer than 2 points.
fn moments(pts: &[(f32, f32)]) -> Option<(f32, f32)> {
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f32;
    let (mu, mv) = (pts.iter().map(|p| p.0).sum::<f32>() / n, pts.iter().map(|p| p.1).sum::<f32>() / n);
    let (mut cuu, mut cuv, mut cvv) = (0.0, 0.0, 0.0);
    for &(a, b) in pts {
        cuu += (a - mu) * (a - mu);
        cuv += (a - mu) * (b - mv);
        cvv += (b - mv) * (b - mv);
    }
    let angle = 0.5 * (2.0 * cuv).atan2(cuu - cvv);
    let (mean, half) = ((cuu + cvv) / 2.0, ((cuu - cvv).powi(2) / 4.0 + cuv * cuv).sqrt());
    let ratio = if mean + half > 0.0 { ((mean - half) / (mean + half)).clamp(0.0, 1.0) } else { 1.0 };
    Some((angle, ratio))
}

/// The direction (unit, on the table plane) of the points' principal axis,
/// as (along u, across u); `None` for fewer than 2 points.
fn principal(pts: &[(f32, f32)]) -> Option<(f32, f32)> {
    moments(pts).map(|(angle, _)| (angle.cos(), angle.sin()))
}

/// How well closing at `delta` radians from an elongated cluster's minor
/// axis holds it: fully across it (the fingers on its long sides), three
/// quarters along it (on its ends), nothing at 45 degrees (on two corners,
/// which turn it out between the pads as they close); for a cluster whose
/// spread across its axis is `ratio` of that along it, towards 1 as it is
/// round.
fn axis_fit(delta: f32, ratio: f32) -> f32 {
    let fit = (1.0 + (4.0 * delta).cos()) / 2.0 * (1.0 - 0.25 * delta.sin().powi(2));
    1.0 - (1.0 - ratio) * (1.0 - fit)
}

/// Plan a top grasp on the cluster of `view` for the gripper of `robot`;
/// `Err` says why there is none.
pub fn plan(view: &GraspView, robot: &RobotConfig) -> Result<GraspPlan, String> {
    if view.points.is_empty() {
        return Err("the cluster has no points".into());
    }
    let n = view.points.len() as f32;
    let (cx, cz) = (
        view.points.iter().map(|p| p.p.x).sum::<f32>() / n,
        view.points.iter().map(|p| p.p.z).sum::<f32>() / n,
    );
    let [t, fw, fl] = robot.finger_size;
    let own = view.own_cells();
    // The cluster's axes: closings across or along them, not between.
    let (major, ratio) = view.axes.unwrap_or_else(|| {
        moments(&view.points.iter().map(|q| (q.p.x, q.p.z)).collect::<Vec<_>>()).unwrap_or((0.0, 1.0))
    });
    let mut best: Option<GraspPlan> = None;
    let mut why = "no candidate saw enough of the cluster";
    for k in 0..ANGLES {
        let closing = k as f32 * std::f32::consts::PI / ANGLES as f32;
        let u = (closing.cos(), closing.sin());
        // (along u, across u) of every point, from the centroid.
        let uv: Vec<(f32, f32, f32)> = view
            .points
            .iter()
            .map(|p| {
                let (dx, dz) = (p.p.x - cx, p.p.z - cz);
                (dx * u.0 + dz * u.1, -dx * u.1 + dz * u.0, p.height)
            })
            .collect();
        for line in [-fw / 2.0, 0.0, fw / 2.0] {
            let band: Vec<(f32, f32, f32)> =
                uv.iter().copied().filter(|q| (q.1 - line).abs() <= fw / 2.0).collect();
            if band.len() < 5 {
                continue;
            }
            // The ends, trimmed of the outermost 2.5% (depth noise scatters points
            // at an object's silhouette along the ray: the clearance covers them).
            let mut along: Vec<f32> = band.iter().map(|q| q.0).collect();
            along.sort_by(f32::total_cmp);
            let trim = along.len() / 40;
            let (lo, hi) = (along[trim], along[along.len() - 1 - trim]);
            let least = hi - lo + 2.0 * CLEARANCE;
            if least > robot.gripper_width {
                why = "the cluster is wider than the gripper opens across every direction tried";
                continue;
            }
            // The fingertips go `grasp_depth` below the lower of the two sides'
            // tops (on a leaning object, below the higher one would close on air
            // at the lower end), but not so far that the palm meets the top.
            let top = band.iter().map(|q| q.2).fold(0.0, f32::max);
            let side_top =
                |end: f32| band.iter().filter(|q| (q.0 - end).abs() <= FACE).map(|q| q.2).fold(0.0, f32::max);
            let low_side = side_top(lo).min(side_top(hi));
            let deepest = (low_side - robot.grasp_depth).max(top - fl + COLLISION_MARGIN).max(0.004);
            let mid = (lo + hi) / 2.0;
            let (x, z) = (cx + mid * u.0 - line * u.1, cz + mid * u.1 + line * u.0);
            // As wide open as the maps allow (what is not seen of the object may
            // stand out further than what is): the pads come down on either side,
            // as deep as the surfaces seen under them allow, the palm above them.
            let mut sweep = Sweep::new(view, (x, z), u, fw / 2.0, &own, robot.gripper_width / 2.0);
            let mut tip_at = |opening: f32| -> Option<f32> {
                let pad = opening / 2.0 + t / 2.0;
                let pads = [-pad, pad]
                    .iter()
                    .map(|&s| view.highest(x + s * u.0, z + s * u.1, u, t / 2.0, fw / 2.0, &own))
                    .fold(0.0, f32::max);
                let tip = deepest.max(pads + PAD_CLEARANCE);
                // Between the pads the fingers sweep in as they close (and the
                // palm comes down above them): anything but the cluster seen
                // higher than the tips there is closed on or stops them.
                let sweep = sweep.highest(opening / 2.0);
                (tip <= low_side - MIN_CONTACT && sweep <= tip + COLLISION_MARGIN).then_some(tip)
            };
            let steps = ((robot.gripper_width - least) / OPENING_STEP).floor() as usize;
            let Some((opening, tip)) = (0..=steps)
                .map(|k| robot.gripper_width - k as f32 * OPENING_STEP)
                .chain(std::iter::once(least))
                .find_map(|o| tip_at(o).map(|tip| (o, tip)))
            else {
                why = "every candidate's fingers would come down on, or close on, a surface seen higher";
                continue;
            };
            // Antipodal: the contact faces run across the closing direction.
            let face = |end: f32| {
                let pts: Vec<(f32, f32)> =
                    band.iter().filter(|q| (q.0 - end).abs() <= FACE).map(|q| (q.0, q.1)).collect();
                principal(&pts).map_or(0.5, |d| d.1.abs())
            };
            // And the room the pads leave on each side, up to 2 cm.
            let room = ((opening - (hi - lo)) / 2.0 / FULL_ROOM).min(1.0);
            // And the line through the cluster's centre: a grasp off it turns
            // the object between the pads as they close (half at a pad's width off).
            let centred = (1.0 - 0.5 * line.abs() / (fw / 2.0)).max(0.0);
            // And the closing across (or along) the cluster's axes.
            let off_minor = (closing - major - std::f32::consts::FRAC_PI_2).rem_euclid(std::f32::consts::PI);
            let aligned = axis_fit(off_minor.min(std::f32::consts::PI - off_minor), ratio);
            let quality = (face(lo) * face(hi)).sqrt()
                * (band.len() as f32 / FULL_BAND).min(1.0)
                * room
                * centred
                * aligned;
            if best.is_none_or(|b| quality > b.quality) {
                best = Some(GraspPlan { x, z, closing, opening, tip, top, quality });
            }
        }
    }
    best.ok_or_else(|| why.to_string())
}

/// Of `pushes` (each a direction on the table plane, unit, and what it
/// stands for), the one that best singulates the cluster of `view` (centred
/// at `centre`, `half` its half extent) for a grasp: the one whose path
/// ahead — the cluster's width, from its centre to its leading side pushed
/// `push_distance` on — the maps show freest (free cells count 1, unknown
/// ones half, the cluster's own cells are left out, and past the table's
/// edge nothing is free), of those whose finger's start, 4 cm behind the
/// cluster, is not seen occupied by something else. `None`: no such push.
pub fn singulation<T: Copy>(
    view: &GraspView,
    centre: (f32, f32),
    half: f32,
    push_distance: f32,
    pushes: &[((f32, f32), T)],
) -> Option<T> {
    let own = view.own_cells();
    let occ = view.maps.occupancy.as_slice();
    let other = |x: f32, z: f32| view.cell_of(x, z).filter(|&i| !own[i]);
    let step = view.cell / 2.0;
    let mut best: Option<(f32, T)> = None;
    for &((dx, dz), what) in pushes {
        let back = half + 0.04;
        if other(centre.0 - dx * back, centre.1 - dz * back).is_some_and(|i| occ[i] == 1.0) {
            continue;
        }
        let (mut free, mut n) = (0.0, 0usize);
        let ahead = half + push_distance;
        for i in 0..=(ahead / step) as usize {
            for j in -((half / step) as i32)..=(half / step) as i32 {
                let (a, b) = (i as f32 * step, j as f32 * step);
                let (x, z) = (centre.0 + a * dx - b * dz, centre.1 + a * dz + b * dx);
                if !view.workspace.inside(x, z, 0.0) {
                    n += 1;
                } else if let Some(c) = other(x, z) {
                    free += 1.0 - occ[c] as f32;
                    n += 1;
                }
            }
        }
        let score = if n == 0 { 1.0 } else { free / n as f32 };
        if best.is_none_or(|(s, _)| score > s) {
            best = Some((score, what));
        }
    }
    best.map(|(_, what)| what)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clutter::scene::V3;
    use hypodagger::grid::Grid;

    fn point(x: f32, z: f32, h: f32) -> Point {
        Point { p: V3::new(x, h, z), height: h, pixel: 0, colour: [0.5; 3] }
    }

    fn maps(points: &[Point], cell: f32) -> PlaneMaps {
        let (rows, cols) = (60, 80);
        let mut occupancy = Grid::filled(rows, cols, 0.0);
        let mut height = Grid::filled(rows, cols, 0.0);
        for q in points {
            let (c, r) = ((q.p.x / cell) as usize, (q.p.z / cell) as usize);
            occupancy.as_mut_slice()[r * cols + c] = 1.0;
            let h = &mut height.as_mut_slice()[r * cols + c];
            *h = f64::max(*h, f64::from(q.height));
        }
        PlaneMaps { occupancy, height }
    }

    /// The planner's view of `points` with maps `m` (1 cm cells) on the
    /// 80 x 60 cm table, in a bin of `walls` (0: a bare table).
    fn seen<'a>(points: &'a [Point], m: &'a PlaneMaps, walls: f32) -> GraspView<'a> {
        GraspView {
            points: points.iter().collect(),
            maps: m,
            cell: 0.01,
            workspace: Workspace { table: [0.8, 0.6], walls },
            axes: None,
        }
    }

    /// The top face of a box of `size` (x, z) at (x, z), `h` high, sampled every 5 mm.
    fn top_face(x: f32, z: f32, size: (f32, f32), h: f32) -> Vec<Point> {
        let mut v = Vec::new();
        let (nx, nz) = ((size.0 / 0.005) as i32, (size.1 / 0.005) as i32);
        for i in 0..=nx {
            for j in 0..=nz {
                v.push(point(x - size.0 / 2.0 + i as f32 * 0.005, z - size.1 / 2.0 + j as f32 * 0.005, h));
            }
        }
        v
    }

    /// A box 8 x 4 cm (either way within the 10 cm gripper) is closed across
    /// its short side (more room beside it), at its centre, the gripper wide
    /// open, the tips `grasp_depth` below its top.
    #[test]
    fn a_box_is_closed_across_its_short_side() {
        let pts = top_face(0.4, 0.3, (0.08, 0.04), 0.05);
        let m = maps(&pts, 0.01);
        let view = seen(&pts, &m, 0.0);
        let r = RobotConfig::default();
        let g = plan(&view, &r).unwrap();
        let across = (g.closing - std::f32::consts::FRAC_PI_2).abs();
        assert!(across < 1e-4, "closes along {} rad", g.closing);
        assert!((g.opening - r.gripper_width).abs() < 1e-6, "opens {}", g.opening);
        assert!((g.tip - (0.05 - r.grasp_depth)).abs() < 1e-6);
        assert!((g.x - 0.4).abs() < 0.011 && (g.z - 0.3).abs() < 1e-4, "at ({}, {})", g.x, g.z);
        // Two flat faces across the closing direction, fully seen, 3 cm of room each side.
        assert!((g.quality - 1.0).abs() < 1e-3, "quality {}", g.quality);
    }

    /// Wider than the gripper every way: refused. A taller neighbour where
    /// the pads would come down: that direction is refused, the other taken.
    #[test]
    fn too_wide_or_blocked_grasps_are_refused() {
        let r = RobotConfig::default();
        let wide = top_face(0.4, 0.3, (0.2, 0.15), 0.03);
        let m = maps(&wide, 0.01);
        let view = seen(&wide, &m, 0.0);
        assert!(plan(&view, &r).unwrap_err().contains("wider than the gripper"));
        // A 10 cm tall wall of points 9 mm beyond either long side (z) of a 2 cm tall box,
        // where the pads closing across z come down (at 2.5 to 3.5 cm from its centre).
        let boxed = top_face(0.4, 0.3, (0.08, 0.04), 0.02);
        let mut all = boxed.clone();
        all.extend(top_face(0.4, 0.3 + 0.032, (0.14, 0.006), 0.10));
        all.extend(top_face(0.4, 0.3 - 0.032, (0.14, 0.006), 0.10));
        let m = maps(&all, 0.01);
        let view = seen(&boxed, &m, 0.0);
        // Closing across z would put the pads on the walls; along x the box is 8 cm, which fits.
        let g = plan(&view, &r).unwrap();
        assert!(g.closing.cos().abs() > 0.99, "closes along x, not into the walls: {}", g.closing);
        // Walls where the pads closing along x come down too: no way down.
        all.extend(top_face(0.4 + 0.05, 0.3, (0.01, 0.06), 0.10));
        all.extend(top_face(0.4 - 0.05, 0.3, (0.01, 0.06), 0.10));
        let m = maps(&all, 0.01);
        let view = seen(&boxed, &m, 0.0);
        assert!(plan(&view, &r).unwrap_err().contains("come down on, or close on, a surface"));
    }

    /// Keys (6 x 3 cm, 2 cm tall) lying on a box top 10 cm up: the pads come
    /// down just above the box's top, not `grasp_depth` below the keys' top
    /// (which would be into the box), and still overlap the keys' sides.
    #[test]
    fn keys_on_a_box_are_grasped_above_its_top() {
        let r = RobotConfig::default();
        let keys = top_face(0.4, 0.3, (0.06, 0.03), 0.12);
        let mut all = keys.clone();
        all.extend(top_face(0.4, 0.3, (0.22, 0.15), 0.10));
        let m = maps(&all, 0.01);
        // The keys' cells show their own top; the box shows around them.
        let view = seen(&keys, &m, 0.0);
        let g = plan(&view, &r).unwrap();
        assert!(r.grasp_depth > 0.02, "the keys are less deep than a grasp goes");
        assert!((g.tip - (0.10 + PAD_CLEARANCE)).abs() < 1e-4, "tip at {}", g.tip);
        assert!(g.tip <= 0.12 - MIN_CONTACT);
        // A box top only 5 mm under the keys' top leaves the pads no contact: refused.
        let mut high = keys.clone();
        high.extend(top_face(0.4, 0.3, (0.22, 0.15), 0.115));
        let m = maps(&high, 0.01);
        let view = seen(&keys, &m, 0.0);
        assert!(plan(&view, &r).is_err());
    }

    /// Keys 1 cm from the bin's wall at x = 0, long side along it. On a
    /// bare table the gripper closes across them, wide open, a pad past the
    /// edge; in the bin that pad would come down on the wall's top, so the
    /// plan closes along the wall, both pads on the table.
    #[test]
    fn keys_beside_the_bins_wall_are_closed_along_it() {
        let r = RobotConfig::default();
        let keys = top_face(0.025, 0.3, (0.03, 0.06), 0.02);
        let m = maps(&keys, 0.01);
        let bare = plan(&seen(&keys, &m, 0.0), &r).unwrap();
        assert!(bare.closing.cos().abs() > 0.99, "a bare table: across the keys, {} rad", bare.closing);
        let g = plan(&seen(&keys, &m, 0.06), &r).unwrap();
        assert!(
            g.closing.sin().abs() > 20f32.to_radians().cos(),
            "in the bin: along the wall, {} rad",
            g.closing
        );
        let (pad, fw) = (g.opening / 2.0 + r.finger_size[0], r.finger_size[1]);
        let reach = pad * g.closing.cos().abs() + fw / 2.0 * g.closing.sin().abs();
        assert!(g.x - reach >= 0.0, "a pad past the wall's inside: {g:?}");
    }

    /// A low slab (3 cm: a lying book is 3.5 cm, and the palm passes above
    /// it) lies 1 cm beside the keys' long side, between them and where a
    /// pad closing across them, wide open, comes down. The pads miss it, but
    /// the finger would close on it: the plan closes along the keys instead,
    /// with nothing but the keys between the pads.
    #[test]
    fn the_fingers_do_not_close_over_a_low_neighbour() {
        let r = RobotConfig::default();
        let keys = top_face(0.4, 0.3, (0.06, 0.03), 0.02);
        let free = plan(&seen(&keys, &maps(&keys, 0.01), 0.0), &r).unwrap();
        assert!(free.closing.sin().abs() > 0.99, "alone: across the keys, {} rad", free.closing);
        let mut all = keys.clone();
        all.extend(top_face(0.4, 0.33, (0.08, 0.01), 0.03));
        let m = maps(&all, 0.01);
        let g = plan(&seen(&keys, &m, 0.0), &r).unwrap();
        assert!(g.closing.cos().abs() > 0.99, "beside the slab: along the keys, {} rad", g.closing);
        // Between the pads, across the finger's width: no slab point.
        let u = (g.closing.cos(), g.closing.sin());
        let hw = r.finger_size[1] / 2.0;
        for q in &all[keys.len()..] {
            let (dx, dz) = (q.p.x - g.x, q.p.z - g.z);
            let (a, b) = (dx * u.0 + dz * u.1, -dx * u.1 + dz * u.0);
            assert!(
                !(a.abs() < g.opening / 2.0 && b.abs() < hw),
                "slab point ({}, {}) between the pads",
                q.p.x,
                q.p.z
            );
        }
    }

    /// A round cluster has no axis of its own: given the axes of a pose
    /// perception fitted (long side at 30 degrees, a keys' proportions), the
    /// plan closes across that long side; an elongated one, without a pose,
    /// across its own.
    #[test]
    fn the_gripper_closes_across_the_long_axis() {
        let r = RobotConfig::default();
        let mut disc = Vec::new();
        for i in -8..=8 {
            for j in -8..=8 {
                let (a, b) = (i as f32 * 0.0025, j as f32 * 0.0025);
                if a.hypot(b) <= 0.02 {
                    disc.push(point(0.4 + a, 0.3 + b, 0.02));
                }
            }
        }
        let m = maps(&disc, 0.01);
        let mut view = seen(&disc, &m, 0.0);
        view.axes = Some((30f32.to_radians(), 0.25));
        let g = plan(&view, &r).unwrap();
        assert!(
            (g.closing - 120f32.to_radians()).abs() < 1e-3,
            "across the fitted long side: {} rad",
            g.closing
        );
        // A bar 6 x 2 cm with its long side at 60 degrees: closed across it, at 150.
        let bar: Vec<Point> = (0..=24)
            .flat_map(|i| (0..=8).map(move |j| (i as f32 * 0.0025 - 0.03, j as f32 * 0.0025 - 0.01)))
            .map(|(a, b)| {
                let (c, s) = (60f32.to_radians().cos(), 60f32.to_radians().sin());
                point(0.4 + a * c - b * s, 0.3 + a * s + b * c, 0.02)
            })
            .collect();
        let m = maps(&bar, 0.01);
        let g = plan(&seen(&bar, &m, 0.0), &r).unwrap();
        assert!(
            (g.closing - 150f32.to_radians()).abs() < 1e-3,
            "across its own long side: {} rad",
            g.closing
        );
    }

    /// Keys boxed in on three sides (+x, -x and +z, by boxes 1 cm off), the
    /// table free towards -z: the singulating push goes -z. The pushes along
    /// x would start with the finger on a box, so without -z (no arm makes
    /// it) the push goes +z, into the box, the one left.
    #[test]
    fn a_boxed_in_cluster_is_pushed_the_free_way() {
        let keys = top_face(0.4, 0.3, (0.06, 0.03), 0.02);
        let mut all = keys.clone();
        all.extend(top_face(0.4 + 0.06, 0.3, (0.04, 0.12), 0.10)); // +x
        all.extend(top_face(0.4 - 0.06, 0.3, (0.04, 0.12), 0.10)); // -x
        all.extend(top_face(0.4, 0.3 + 0.045, (0.08, 0.04), 0.10)); // +z
        let m = maps(&all, 0.01);
        let view = seen(&keys, &m, 0.06);
        let push = RobotConfig::default().push_distance;
        let pushes = [((1.0, 0.0), 0), ((0.0, 1.0), 1), ((-1.0, 0.0), 2), ((0.0, -1.0), 3)];
        assert_eq!(singulation(&view, (0.4, 0.3), 0.03, push, &pushes), Some(3));
        assert_eq!(singulation(&view, (0.4, 0.3), 0.03, push, &pushes[..3]), Some(1));
        assert_eq!(singulation(&view, (0.4, 0.3), 0.03, push, &[pushes[0], pushes[2]]), None);
    }

    /// The sweep's kept columns give what `highest` reads afresh, to the
    /// bit, for every half length from the widest it was made for down,
    /// over a cluttered view (the walls, a neighbour, the cluster's own
    /// cells left out) at many centres and closing directions.
    #[test]
    fn a_sweep_reads_what_highest_reads() {
        let keys = top_face(0.1, 0.3, (0.06, 0.03), 0.02);
        let mut all = keys.clone();
        all.extend(top_face(0.12, 0.33, (0.08, 0.01), 0.03));
        all.extend(top_face(0.05, 0.26, (0.02, 0.05), 0.07));
        let m = maps(&all, 0.01);
        let view = seen(&keys, &m, 0.06);
        let own = view.own_cells();
        let (widest, hv) = (0.06, 0.01);
        let mut compared = 0;
        for k in 0..12 {
            let u = ((k as f32 * 0.27).cos(), (k as f32 * 0.27).sin());
            for (x, z) in [(0.1, 0.3), (0.04, 0.31), (0.13, 0.28)] {
                let mut sweep = Sweep::new(&view, (x, z), u, hv, &own, widest);
                for o in 0..=40 {
                    let hu = widest - o as f32 * 0.0013;
                    let want = view.highest(x, z, u, hu, hv, &own);
                    assert_eq!(sweep.highest(hu).to_bits(), want.to_bits(), "k {k} at ({x}, {z}), hu {hu}");
                    compared += usize::from(want > 0.0);
                }
            }
        }
        assert!(compared > 100, "{compared} of the rectangles see something");
    }
}
