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
//!   cell under the palm one higher than the palm;
//! - the **quality**: how antipodal the two contacts are — the contact
//!   faces (the band's points within 8 mm of either end, trimmed of its outermost 2.5%) should run across
//!   the closing direction; a face's direction is its points' principal
//!   axis on the table plane — times how well the band is seen, times the
//!   room the open pads leave beside the seen sides (full at 2 cm), times
//!   how near the finger line passes the cluster's centre (half at a pad's
//!   width off: a grasp off the centre turns the object as the pads close).
//!
//! The best collision-free candidate is the plan. Whatever the plan, the
//! physics decides what the fingers meet: a plan made on a cluster whose top
//! is hidden (under another object) comes down short of it or is refused.

use super::belief::PlaneMaps;
use super::perception::{Percept, Point};
use super::robot::RobotConfig;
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

/// What the grasp planner is given: one cluster's points and the agent's
/// table-plane maps. Every field is perception's output.
pub struct GraspView<'a> {
    /// The cluster's points (world frame, from the depth image) with their height above the table plane.
    pub points: Vec<&'a Point>,
    /// The agent's occupancy and height maps.
    pub maps: &'a PlaneMaps,
    /// The maps' cell side, metres.
    pub cell: f32,
}

impl<'a> GraspView<'a> {
    /// The view of detection `detection` of `percept`, with the agent's `maps` (cells of `cell`).
    pub fn of(percept: &'a Percept, detection: usize, maps: &'a PlaneMaps, cell: f32) -> GraspView<'a> {
        let points = percept
            .points
            .iter()
            .zip(&percept.cluster_of)
            .filter(|(_, &c)| c == detection)
            .map(|(p, _)| p)
            .collect();
        GraspView { points, maps, cell }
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

    /// Highest surface seen over the rectangle centred at (x, z) with half
    /// sides `hu` along `u` and `hv` across it (0 where nothing is seen),
    /// leaving out the cells in `own` (sorted: those of the cluster being
    /// grasped, which the pads stand clear of by less than a cell).
    fn highest(&self, x: f32, z: f32, u: (f32, f32), hu: f32, hv: f32, own: &[usize]) -> f32 {
        let step = self.cell / 2.0;
        let (nu, nv) = ((hu / step).ceil() as i32, (hv / step).ceil() as i32);
        let mut top = 0.0f32;
        for i in -nu..=nu {
            for j in -nv..=nv {
                let (a, b) = ((i as f32 * step).clamp(-hu, hu), (j as f32 * step).clamp(-hv, hv));
                let (px, pz) = (x + a * u.0 - b * u.1, z + a * u.1 + b * u.0);
                let Some(i) = self.cell_of(px, pz) else { continue };
                if self.maps.occupancy.as_slice()[i] == 1.0 && own.binary_search(&i).is_err() {
                    top = top.max(self.maps.height.as_slice()[i] as f32);
                }
            }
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

/// The direction (unit, on the table plane) of the points' principal axis,
/// as (along u, across u); `None` for fewer than 2 points.
fn principal(pts: &[(f32, f32)]) -> Option<(f32, f32)> {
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
    Some((angle.cos(), angle.sin()))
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
    // The cluster's own cells: every point of it lies, along the closing
    // direction, between the pads (or beside them), so these are no obstacle.
    let mut own: Vec<usize> = view.points.iter().filter_map(|q| view.cell_of(q.p.x, q.p.z)).collect();
    own.sort_unstable();
    own.dedup();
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
            let tip_at = |opening: f32| -> Option<f32> {
                let pad = opening / 2.0 + t / 2.0;
                let pads = [-pad, pad]
                    .iter()
                    .map(|&s| view.highest(x + s * u.0, z + s * u.1, u, t / 2.0, fw / 2.0, &own))
                    .fold(0.0, f32::max);
                let tip = deepest.max(pads + PAD_CLEARANCE);
                let palm = view.highest(x, z, u, pad + t / 2.0, fw / 2.0, &own);
                (tip <= low_side - MIN_CONTACT && palm <= tip + fl + COLLISION_MARGIN).then_some(tip)
            };
            let steps = ((robot.gripper_width - least) / OPENING_STEP).floor() as usize;
            let Some((opening, tip)) = (0..=steps)
                .map(|k| robot.gripper_width - k as f32 * OPENING_STEP)
                .chain(std::iter::once(least))
                .find_map(|o| tip_at(o).map(|tip| (o, tip)))
            else {
                why = "every candidate's fingers or palm would come down on a surface seen higher";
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
            let quality =
                (face(lo) * face(hi)).sqrt() * (band.len() as f32 / FULL_BAND).min(1.0) * room * centred;
            if best.is_none_or(|b| quality > b.quality) {
                best = Some(GraspPlan { x, z, closing, opening, tip, top, quality });
            }
        }
    }
    best.ok_or_else(|| why.to_string())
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
        let view = GraspView { points: pts.iter().collect(), maps: &m, cell: 0.01 };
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
        let view = GraspView { points: wide.iter().collect(), maps: &m, cell: 0.01 };
        assert!(plan(&view, &r).unwrap_err().contains("wider than the gripper"));
        // A 10 cm tall wall of points 9 mm beyond either long side (z) of a 2 cm tall box,
        // where the pads closing across z come down (at 2.5 to 3.5 cm from its centre).
        let boxed = top_face(0.4, 0.3, (0.08, 0.04), 0.02);
        let mut all = boxed.clone();
        all.extend(top_face(0.4, 0.3 + 0.032, (0.14, 0.006), 0.10));
        all.extend(top_face(0.4, 0.3 - 0.032, (0.14, 0.006), 0.10));
        let m = maps(&all, 0.01);
        let view = GraspView { points: boxed.iter().collect(), maps: &m, cell: 0.01 };
        // Closing across z would put the pads on the walls; along x the box is 8 cm, which fits.
        let g = plan(&view, &r).unwrap();
        assert!(g.closing.cos().abs() > 0.99, "closes along x, not into the walls: {}", g.closing);
        // Walls where the pads closing along x come down too: no way down.
        all.extend(top_face(0.4 + 0.05, 0.3, (0.01, 0.06), 0.10));
        all.extend(top_face(0.4 - 0.05, 0.3, (0.01, 0.06), 0.10));
        let m = maps(&all, 0.01);
        let view = GraspView { points: boxed.iter().collect(), maps: &m, cell: 0.01 };
        assert!(plan(&view, &r).unwrap_err().contains("come down on a surface"));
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
        let view = GraspView { points: keys.iter().collect(), maps: &m, cell: 0.01 };
        let g = plan(&view, &r).unwrap();
        assert!(r.grasp_depth > 0.02, "the keys are less deep than a grasp goes");
        assert!((g.tip - (0.10 + PAD_CLEARANCE)).abs() < 1e-4, "tip at {}", g.tip);
        assert!(g.tip <= 0.12 - MIN_CONTACT);
        // A box top only 5 mm under the keys' top leaves the pads no contact: refused.
        let mut high = keys.clone();
        high.extend(top_face(0.4, 0.3, (0.22, 0.15), 0.115));
        let m = maps(&high, 0.01);
        let view = GraspView { points: keys.iter().collect(), maps: &m, cell: 0.01 };
        assert!(plan(&view, &r).is_err());
    }
}
