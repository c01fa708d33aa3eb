//! A model of what an action does to the heap, from what the camera sees:
//! the depth image predicted after a pick or a push, and how many poses of
//! the hypothesis set that view would see past. The `lookahead` expert
//! ranks actions by it, and the `lookahead` feature gives its count to a
//! learner. It reads the agent's state only (its image, its clusters, its
//! hypotheses) and the robot's own settings, so nothing hidden.

use super::belief::ClutterObservation;
use super::camera::{Camera, RgbdImage};
use super::env::{ClutterAction, ClutterConfig, ClutterState};
use super::robot::Primitive;
use super::scene::{Workspace, V3};

/// Share of grasps on clutter that hold, as the look-ahead weighs a pick's
/// poses: info-gain's grasps on the default config's development scenes
/// (base seed 101, 100 scenes; its retrievals included) held 119 of 243.
pub const PICK_HOLDS: f64 = 0.5;

/// A push is taken to have been held back ([`HeapModel::held`]) when it
/// moved its object less than this share of `push_distance`.
pub const HELD: f32 = 0.25;

/// The belief-only heap model: a pick takes the object's points away; a
/// push carries them `push_distance` on (each point moved and drawn again,
/// nearest wins), and every cluster with points in the band its leading
/// side sweeps is carried along the rest of the way, or off the table where
/// that ends past its edge. Where a moved object was, the camera is taken
/// to see the table (what lies beneath is unseen: the optimistic guess).
/// A push the last action made the same way on an object it left where it
/// was is predicted to change nothing ([`HeapModel::held`]).
#[derive(Clone, Debug)]
pub struct HeapModel {
    camera: Camera,
    push_distance: f32,
    workspace: Workspace,
}

impl HeapModel {
    /// The model of the robot and camera of `cfg`.
    pub fn new(cfg: &ClutterConfig) -> Result<HeapModel, String> {
        Ok(HeapModel {
            camera: Camera::new(cfg.camera.clone()).map_err(|e| format!("clutter.{e}"))?,
            push_distance: cfg.robot.push_distance,
            workspace: cfg.scene.workspace(),
        })
    }

    /// The depth image predicted after `a` (see the type's docs).
    pub fn predict(&self, s: &ClutterState, a: &ClutterAction) -> Vec<f32> {
        let mut depth = Vec::new();
        self.predict_into(s, a, &mut depth);
        depth
    }

    /// Whether `a` repeats a push that did not move its object: the last
    /// action pushed the same way, and `a`'s object lies within
    /// [`HELD`] of `push_distance` of where that push acted (the robot's
    /// own record, [`ClutterState::last`] and [`ClutterState::last_push`],
    /// against what perception sees now). The heap held it back: a wall,
    /// or what it rests on or against.
    pub fn held(&self, s: &ClutterState, a: &ClutterAction) -> bool {
        let (Primitive::Push(k), Some((x, z)), Some((_, _, last))) = (a.primitive, s.last, s.last_push)
        else {
            return false;
        };
        let d = &s.percept.detections[a.detection];
        k == last && (d.x - x).hypot(d.z - z) <= HELD * self.push_distance
    }

    /// [`HeapModel::predict`] into `depth` (its old contents dropped).
    fn predict_into(&self, s: &ClutterState, a: &ClutterAction, depth: &mut Vec<f32>) {
        let p = &s.percept;
        if self.held(s, a) {
            depth.clear();
            depth.extend_from_slice(&s.depth);
            return;
        }
        // Each cluster the action moves, and by how much (`None`: gone).
        let mut moved: Vec<(usize, Option<(f32, f32)>)> = vec![(a.detection, None)];
        if let Some((ux, uz)) = a.primitive.direction() {
            let l = self.push_distance;
            moved[0].1 = Some((ux * l, uz * l));
            let along = |q: V3| q.x * ux + q.z * uz;
            let across = |q: V3| q.z * ux - q.x * uz;
            let own = &p.clusters[a.detection];
            let lead = own.iter().map(|&i| along(p.points[i].p)).fold(f32::NEG_INFINITY, f32::max);
            let (lo, hi) = own
                .iter()
                .map(|&i| across(p.points[i].p))
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), t| (lo.min(t), hi.max(t)));
            for (e, pts) in p.clusters.iter().enumerate().filter(|&(e, _)| e != a.detection) {
                // The nearest of its points in the band the leading side sweeps.
                let gap = pts
                    .iter()
                    .map(|&i| p.points[i].p)
                    .filter(|&q| (lo..=hi).contains(&across(q)))
                    .map(|q| along(q) - lead)
                    .filter(|g| (0.0..l).contains(g))
                    .fold(f32::INFINITY, f32::min);
                if gap.is_finite() {
                    let (k, d) = (l - gap, &p.detections[e]);
                    let stays = self.workspace.inside(d.x + ux * k, d.z + uz * k, 0.0);
                    moved.push((e, stays.then_some((ux * k, uz * k))));
                }
            }
        }
        depth.clear();
        depth.extend_from_slice(&s.depth);
        let o = self.camera.origin;
        for &(e, _) in &moved {
            for &i in &p.clusters[e] {
                let pix = p.points[i].pixel;
                let r = self.camera.ray(pix);
                depth[pix] = if r.y < 0.0 { -o.y / r.y } else { f32::INFINITY };
            }
        }
        for &(e, shift) in &moved {
            let Some((dx, dz)) = shift else { continue };
            for &i in &p.clusters[e] {
                if let Some((pix, dist)) = self.camera.project(p.points[i].p + V3::new(dx, 0.0, dz)) {
                    depth[pix] = depth[pix].min(dist);
                }
            }
        }
    }

    /// One arm's version of each of `actions` ([`one_arm`]), each with how
    /// many poses of the hypothesis set of `s` the view predicted after it
    /// sees past (unweighted: a pick's as if it held). One image is reused
    /// for every prediction.
    pub fn seen_past(&self, s: &ClutterState, actions: &[ClutterAction]) -> Vec<(ClutterAction, usize)> {
        // Depth only: the poses' test reads no colour (grey stands in).
        let mut image = RgbdImage {
            width: s.width,
            height: s.height,
            depth: Vec::new(),
            colour: vec![[0.5; 3]; s.depth.len()],
        };
        one_arm(actions)
            .map(|a| {
                self.predict_into(s, &a, &mut image.depth);
                (a, poses_seen_past(s, &self.camera, &image))
            })
            .collect()
    }
}

/// The actions of `actions`, one arm's of each (the first of each object
/// and primitive): the other arm's twin does the same to the heap.
pub fn one_arm(actions: &[ClutterAction]) -> impl Iterator<Item = ClutterAction> + '_ {
    let mut tried: Vec<(usize, Primitive)> = Vec::new();
    actions.iter().copied().filter(move |a| {
        let new = !tried.contains(&(a.detection, a.primitive));
        tried.push((a.detection, a.primitive));
        new
    })
}

/// The look-ahead's score of `a` after which `seen` poses are seen past: a
/// pick's weighted by [`PICK_HOLDS`].
pub fn weighted(a: &ClutterAction, seen: usize) -> f64 {
    let holds = if a.primitive == Primitive::Pick { PICK_HOLDS } else { 1.0 };
    seen as f64 * holds
}

/// How many poses the hypothesis set of `s` holds that `image` (a view
/// predicted after an action) sees past.
pub fn poses_seen_past(s: &ClutterState, camera: &Camera, image: &RgbdImage) -> usize {
    s.hypotheses.seen_past(&ClutterObservation {
        image,
        camera,
        percept: &s.percept,
        declare: None,
        candidates: Vec::new(),
    })
}
