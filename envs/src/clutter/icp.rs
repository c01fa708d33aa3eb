//! Pose refinement of a target candidate against the target's model: planar
//! ICP (Besl & McKay 1992, point to point, with trimmed correspondences)
//! with a free-space term.
//!
//! The model rests on the table plane, its top at the cluster's top face
//! (the median height of the points near the highest), and only its centre
//! on the plane and its yaw move (the hypotheses
//! live on the table plane too). Each iteration pairs
//!
//! - every cluster point with the closest point of the model's surface
//!   (`parry3d`'s projection; pairs further apart than `reject` are dropped,
//!   points of a neighbour that segmentation merged in), and
//! - every pixel whose ray meets the model's top face but whose depth lies
//!   beyond it by more than `free_space` (the camera saw *past* where the
//!   model would be, so it cannot be there) — the point where the ray meets
//!   the face — with the cluster point nearest it on the plane,
//!
//! and moves the model by the rigid motion of the plane that best maps the
//! pairs' model sides onto their data sides (the closed form of Kabsch in
//! two dimensions). A partial top view alone leaves the position within the
//! face unconstrained (every placement that covers the points fits them);
//! the free-space pairs are what pull a model that pokes out over the seen
//! table back under the cluster.
//!
//! The input holds the cluster's back-projected points, the depth image and
//! the camera: sensor data only, as [`super::perception::perceive`] has.

use super::camera::Camera;
use super::objects::ObjectModel;
use super::scene::V3;
use rapier3d::prelude::SharedShape;
use serde::{Deserialize, Serialize};

/// ICP settings (`[clutter.perception.icp]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IcpConfig {
    /// Refine the pose of every target candidate (its centre and yaw);
    /// `false` keeps the centroid and the principal axis or the classifier's yaw.
    pub enabled: bool,
    /// Iterations at most.
    pub iterations: usize,
    /// Pairs of a cluster point and the model further apart than this are dropped, metres.
    pub reject: f32,
    /// A pixel where the model's top face should show counts as seen past
    /// when its depth exceeds the distance along its ray to the face by more
    /// than this, metres (a few sigmas of the depth noise at the table).
    pub free_space: f32,
}

impl Default for IcpConfig {
    fn default() -> Self {
        IcpConfig { enabled: true, iterations: 50, reject: 0.015, free_space: 0.006 }
    }
}

/// A pose on the table plane: centre (x, z) and yaw about +y (as
/// `ObjState::yaw`: the model's x axis along (cos, -sin) on (x, z)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarPose {
    pub x: f32,
    pub z: f32,
    pub yaw: f32,
}

/// What the refinement sees: sensor data only.
pub struct IcpInput<'a> {
    /// The cluster's points, world frame.
    pub points: &'a [V3],
    /// The table plane `y = a x + b z + c`.
    pub plane: [f32; 3],
    /// The depth image the points came from, and its camera.
    pub depth: &'a [f32],
    pub camera: &'a Camera,
}

/// The refined pose and how it was reached.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refined {
    pub pose: PlanarPose,
    pub iterations: usize,
    /// Root mean square distance of the kept cluster points from the model's surface, metres.
    pub rms: f32,
    /// Of the pixels where the model's top face should show, the share the camera sees past.
    pub seen_past: f32,
}

/// The model's placement at `pose`: its centre in the world, and the unit
/// vectors of its x and z axes on the plane.
fn placement(pose: PlanarPose, input: &IcpInput, face: f32, height: f32) -> (V3, (f32, f32), (f32, f32)) {
    let [a, b, c] = input.plane;
    let y = a * pose.x + b * pose.z + c + face - height / 2.0;
    let (cy, sy) = (pose.yaw.cos(), pose.yaw.sin());
    (V3::new(pose.x, y, pose.z), (cy, -sy), (sy, cy))
}

fn to_local(p: V3, centre: V3, ux: (f32, f32), uz: (f32, f32)) -> V3 {
    let (dx, dz) = (p.x - centre.x, p.z - centre.z);
    V3::new(dx * ux.0 + dz * ux.1, p.y - centre.y, dx * uz.0 + dz * uz.1)
}

fn to_world(q: V3, centre: V3, ux: (f32, f32), uz: (f32, f32)) -> V3 {
    V3::new(centre.x + q.x * ux.0 + q.z * uz.0, centre.y + q.y, centre.z + q.x * ux.1 + q.z * uz.1)
}

/// A pair on the plane: a point of the model (it moves with the pose) and
/// the data point it should land on.
type Pair = ((f32, f32), (f32, f32));

/// The model's pairs at one pose.
struct Pairs {
    pairs: Vec<Pair>,
    /// Squared distances of the kept cluster points from the model's surface.
    gaps: Vec<f32>,
    /// Of the pixels where the model's top should show, the share seen past.
    seen_past: f32,
}

/// The model as the refinement uses it: its shape (built once), height and box.
struct Model {
    shape: SharedShape,
    height: f32,
    box_size: [f32; 3],
}

/// The pairs of the model at `pose`, its top face at `face` above the plane.
fn pairs(pose: PlanarPose, face: f32, input: &IcpInput, model: &Model, cfg: &IcpConfig) -> Pairs {
    let (shape, height) = (&model.shape, model.height);
    let (centre, ux, uz) = placement(pose, input, face, height);
    let mut out = Vec::with_capacity(input.points.len());
    let mut d2 = Vec::with_capacity(input.points.len());
    for &p in input.points {
        let local = to_local(p, centre, ux, uz);
        let proj = shape.project_local_point(local, false).point;
        let gap = (proj - local).length();
        if gap < cfg.reject {
            let m = to_world(proj, centre, ux, uz);
            out.push(((m.x, m.z), (p.x, p.z)));
            d2.push(gap * gap);
        }
    }
    // The top face, pixel by pixel: each pixel whose ray meets the model's
    // top face inside its footprint (its box on the plane), where the
    // camera should have seen the top; seen past when the pixel's depth
    // exceeds the distance along its ray to the face.
    let [w, _, d] = model.box_size;
    let top = centre.y + height / 2.0;
    let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(a, b): (f32, f32)| {
        input.camera.project(to_world(V3::new(a * w / 2.0, height / 2.0, b * d / 2.0), centre, ux, uz))
    });
    let width = input.camera.cfg.width;
    let (mut u0, mut u1, mut v0, mut v1) = (usize::MAX, 0, usize::MAX, 0);
    for (pixel, _) in corners.iter().flatten() {
        let (u, v) = (pixel % width, pixel / width);
        (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
    }
    let (mut inside, mut past) = (0usize, 0usize);
    if u0 <= u1 {
        let rows = input.depth.len() / width;
        for v in v0.saturating_sub(1)..(v1 + 2).min(rows) {
            for u in u0.saturating_sub(1)..(u1 + 2).min(width) {
                let i = v * width + u;
                let ray = input.camera.ray(i);
                if ray.y >= -1e-6 || !input.depth[i].is_finite() {
                    continue;
                }
                let t = (top - input.camera.origin.y) / ray.y;
                let q = input.camera.origin + ray * t;
                let l = to_local(q, centre, ux, uz);
                if l.x.abs() > w / 2.0 || l.z.abs() > d / 2.0 {
                    continue;
                }
                inside += 1;
                if input.depth[i] > t + cfg.free_space {
                    past += 1;
                    let near = input.points.iter().min_by(|a, b| {
                        let da = (a.x - q.x).powi(2) + (a.z - q.z).powi(2);
                        let db = (b.x - q.x).powi(2) + (b.z - q.z).powi(2);
                        da.total_cmp(&db)
                    });
                    if let Some(n) = near {
                        out.push(((q.x, q.z), (n.x, n.z)));
                    }
                }
            }
        }
    }
    Pairs { pairs: out, gaps: d2, seen_past: past as f32 / inside.max(1) as f32 }
}

/// The height of the cluster's top face above the plane: the median of the
/// points within `TOP_BAND` of the highest (the highest alone stands above
/// the face by the depth noise, and the camera would then see past a face
/// placed there).
fn top_face(input: &IcpInput) -> f32 {
    let [a, b, c] = input.plane;
    let mut h: Vec<f32> = input.points.iter().map(|p| p.y - (a * p.x + b * p.z + c)).collect();
    let max = h.iter().copied().fold(f32::MIN, f32::max);
    h.retain(|&x| x >= max - TOP_BAND);
    h.sort_by(f32::total_cmp);
    h.get(h.len() / 2).copied().unwrap_or(0.0)
}

/// Points this close below the highest are on the top face, metres.
const TOP_BAND: f32 = 0.006;

/// Refine `init` (perception's pose) against `model` on `input`. The yaw
/// comes back modulo a half turn, as perception gives an elongated
/// cluster's: a box looks the same turned by one.
pub fn refine(input: &IcpInput, model: &ObjectModel, init: PlanarPose, cfg: &IcpConfig) -> Refined {
    let model = Model { shape: model.shape(), height: model.height(), box_size: model.box_size() };
    let model = &model;
    let face = top_face(input);
    let mut pose = init;
    let mut iterations = 0;
    for _ in 0..cfg.iterations {
        let Pairs { pairs, .. } = pairs(pose, face, input, model, cfg);
        if pairs.len() < 3 {
            break;
        }
        iterations += 1;
        // Kabsch on the plane: the rotation and translation that best map
        // the model sides `a` onto the data sides `b`.
        let n = pairs.len() as f32;
        let (ax, az) = pairs.iter().fold((0.0, 0.0), |s, (a, _)| (s.0 + a.0 / n, s.1 + a.1 / n));
        let (bx, bz) = pairs.iter().fold((0.0, 0.0), |s, (_, b)| (s.0 + b.0 / n, s.1 + b.1 / n));
        let (mut dot, mut cross) = (0.0f32, 0.0f32);
        for ((a0, a1), (b0, b1)) in &pairs {
            let (p, q) = ((a0 - ax, a1 - az), (b0 - bx, b1 - bz));
            dot += p.0 * q.0 + p.1 * q.1;
            cross += p.0 * q.1 - p.1 * q.0;
        }
        // `phi` turns (x, z) towards +z; the yaw is about +y, the other sense.
        let phi = cross.atan2(dot);
        let (c, s) = (phi.cos(), phi.sin());
        let (dx, dz) = (pose.x - ax, pose.z - az);
        let next = PlanarPose { x: bx + c * dx - s * dz, z: bz + s * dx + c * dz, yaw: pose.yaw - phi };
        let moved = (next.x - pose.x).hypot(next.z - pose.z);
        pose = next;
        if moved < 1e-4 && phi.abs() < 1e-4 {
            break;
        }
    }
    pose.yaw = pose.yaw.rem_euclid(std::f32::consts::PI);
    let Pairs { gaps, seen_past, .. } = pairs(pose, face, input, model, cfg);
    let rms = (gaps.iter().sum::<f32>() / gaps.len().max(1) as f32).sqrt();
    Refined { pose, iterations, rms, seen_past }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clutter::camera::CameraConfig;
    use crate::clutter::objects::ObjectDb;
    use crate::clutter::scene::{ObjState, PhysicsConfig, Quat, Snapshot, Workspace, World};

    /// Half-turn-symmetric yaw difference, radians.
    fn yaw_error(a: f32, b: f32) -> f32 {
        let d = (a - b).rem_euclid(std::f32::consts::PI);
        d.min(std::f32::consts::PI - d)
    }

    fn state(model: usize, at: [f32; 3], yaw: f32) -> ObjState {
        ObjState { model, translation: at, rotation: Quat::from_rotation_y(yaw).to_array(), discarded: false }
    }

    /// The keys' pixels in `snap` rendered by `cam` (the test picks the
    /// cluster by the simulator's labels; the refinement sees points only).
    fn keys_points(db: &ObjectDb, snap: &Snapshot, cam: &Camera, seed: u64) -> (Vec<V3>, Vec<f32>) {
        let world = World::build(db, snap, Workspace::table([0.8, 0.6]), &PhysicsConfig::default());
        let r = cam.render(&world, seed);
        let pts = (0..r.hit.len())
            .filter(|&i| r.hit[i] == snap.target as i32 && r.image.depth[i].is_finite())
            .map(|i| cam.origin + cam.ray(i) * r.image.depth[i])
            .collect();
        (pts, r.image.depth)
    }

    /// One pixel's footprint on the table at `p`: the lateral size of a
    /// pixel at that range, stretched by the ray's slant to the table.
    fn footprint(cam: &Camera, p: V3) -> f32 {
        let d = p - cam.origin;
        let pixel = 2.0 * (cam.cfg.fov_deg.to_radians() / 2.0).tan() / cam.cfg.width as f32;
        d.length() * pixel / (-d.y / d.length())
    }

    fn centroid(pts: &[V3]) -> (f32, f32) {
        let n = pts.len() as f32;
        (pts.iter().map(|p| p.x).sum::<f32>() / n, pts.iter().map(|p| p.z).sum::<f32>() / n)
    }

    #[test]
    fn icp_brings_a_displaced_pose_back_onto_keys_in_view() {
        let db = ObjectDb::default_db();
        let keys = db.index_of("keys").unwrap();
        let model = &db.models[keys];
        let cam = Camera::new(CameraConfig::default()).unwrap();
        let cfg = IcpConfig::default();
        for (k, &yaw) in [0.3f32, 1.2, 2.0, 2.8].iter().enumerate() {
            let at = [0.32 + 0.05 * k as f32, model.height() / 2.0, 0.3];
            let snap = Snapshot { objects: vec![state(keys, at, yaw)], target: 0 };
            let (points, depth) = keys_points(&db, &snap, &cam, k as u64);
            let input = IcpInput { points: &points, plane: [0.0; 3], depth: &depth, camera: &cam };
            // 1.8 cm and 12 degrees off.
            let init = PlanarPose { x: at[0] + 0.015, z: at[2] - 0.01, yaw: yaw + 0.21 };
            let r = refine(&input, model, init, &cfg);
            let f = footprint(&cam, V3::from_array(at));
            let err = (r.pose.x - at[0]).hypot(r.pose.z - at[2]);
            let yerr = yaw_error(r.pose.yaw, yaw);
            // Within a pixel's footprint of the centre, and the yaw better
            // than the start and than a pixel at each end of the long side
            // would allow (atan(2 f / l)). At the right pose the points lie on
            // the surface up to the depth noise (sigma about 1.5 mm at this
            // range: 5 mm is over 3 sigma), and a pixel is seen past only
            // where the noise exceeds the 6 mm margin (4 sigma) or a pose
            // error within the footprint moves the face's edge: a fifth of
            // the face is far more than either.
            assert!(err <= f, "yaw {yaw}: centre {err} m off (a pixel is {f} m)");
            assert!(
                yerr < 0.21 && yerr <= (2.0 * f / model.box_size()[0]).atan(),
                "yaw {yaw}: {yerr} rad off"
            );
            assert!(r.rms < 0.005 && r.seen_past < 0.2, "{r:?}");
        }
    }

    #[test]
    fn free_space_puts_half_hidden_keys_where_the_table_shows_they_end() {
        let db = ObjectDb::default_db();
        let (keys, tea) = (db.index_of("keys").unwrap(), db.index_of("tea-box").unwrap());
        let model = &db.models[keys];
        let cam = Camera::new(CameraConfig::default()).unwrap();
        let half_turn = std::f32::consts::FRAC_PI_2;
        for (k, dx) in [-0.02f32, 0.0, 0.02].iter().enumerate() {
            // The keys' long side points away from the camera; a tea box in
            // front hides their near end.
            let at = [0.4 + dx, model.height() / 2.0, 0.345];
            let alone = Snapshot { objects: vec![state(keys, at, half_turn)], target: 0 };
            let tea_at = [0.4 + dx, db.models[tea].height() / 2.0, 0.207];
            let snap =
                Snapshot { objects: vec![state(tea, tea_at, 0.0), state(keys, at, half_turn)], target: 1 };
            let (all, _) = keys_points(&db, &alone, &cam, 1);
            let (points, depth) = keys_points(&db, &snap, &cam, 1);
            // The premise: a partial view.
            let seen = points.len() as f32 / all.len() as f32;
            assert!((0.2..0.8).contains(&seen), "{} of {} pixels seen", points.len(), all.len());
            let input = IcpInput { points: &points, plane: [0.0; 3], depth: &depth, camera: &cam };
            // Perception's start: the seen points' centroid, on the long axis.
            let (cx, cz) = centroid(&points);
            let init = PlanarPose { x: cx, z: cz, yaw: half_turn };
            let before = (cx - at[0]).hypot(cz - at[2]);
            let r = refine(&input, model, init, &IcpConfig::default());
            let after = (r.pose.x - at[0]).hypot(r.pose.z - at[2]);
            let f = footprint(&cam, V3::from_array(at));
            assert!(before > f, "the centroid is {before} m off: not the case this test is about");
            assert!(after <= f, "case {k}: {after} m off after ICP, {before} before (a pixel is {f} m)");
            // Without the free-space pairs, the points alone do not say where
            // the hidden end is: the model stays where the start put it.
            let blind = IcpConfig { free_space: 0.1, ..IcpConfig::default() };
            let b = refine(&input, model, init, &blind);
            assert!((b.pose.x - at[0]).hypot(b.pose.z - at[2]) > f, "case {k}: {b:?}");
        }
    }
}
