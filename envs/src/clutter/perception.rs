//! Perception on the depth image alone, as on the robot: back-projection to a
//! point cloud, a RANSAC fit of the table plane, Euclidean clustering of the
//! points above it, and an object classifier ([`Classify`]) that names each
//! cluster and estimates its yaw: by default the Viewpoint Pose Tree
//! ([`super::vision`]), or matching the cluster's extent and height against
//! the database ([`ShapeMatch`]).
//!
//! [`perceive`] takes the depth image and the camera and nothing else from
//! the scene ([`DepthImage`] holds distances only), so no ground truth can
//! reach a detection: the target can be missed, confused with a similar
//! object, or reported where it is not.

use super::camera::{Camera, DepthImage};
use super::objects::ObjectDb;
use super::scene::V3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Perception settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// Points closer than this to the table plane are table, metres.
    pub plane_threshold: f32,
    /// RANSAC iterations of the plane fit.
    pub ransac_iterations: usize,
    /// The table top is within this of its nominal height (y = 0), metres.
    pub table_band: f32,
    /// Points closer than this join a cluster, metres.
    pub cluster_radius: f32,
    /// Clusters with fewer points are dropped.
    pub min_cluster_points: usize,
    /// The target is recognised only from this many visible points.
    pub min_target_points: usize,
    /// Which classifier names the clusters: `vpt` (the Viewpoint Pose
    /// Tree) or `shape` (extent and height against the database).
    pub classifier: String,
    /// A declared target counts as found within this of the true one, metres.
    pub declare_tolerance: f32,
    /// A cluster is taken for the target only if no larger than its model
    /// by more than this (extent and height), metres.
    pub size_margin: f32,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        PerceptionConfig {
            plane_threshold: 0.008,
            ransac_iterations: 64,
            table_band: 0.3,
            cluster_radius: 0.035,
            min_cluster_points: 10,
            min_target_points: 8,
            classifier: "vpt".into(),
            declare_tolerance: 0.04,
            size_margin: 0.02,
        }
    }
}

/// A point above the table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    pub p: V3,
    /// Height above the fitted plane.
    pub height: f32,
    pub pixel: usize,
}

/// One classified cluster.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Index into the object database.
    pub class: usize,
    pub class_name: String,
    /// Estimated centre on the table plane (x, z) and yaw, radians.
    pub x: f32,
    pub z: f32,
    pub yaw: f32,
    /// Highest point above the table.
    pub top: f32,
    /// Extent along the principal axes (long, short), metres.
    pub extent: (f32, f32),
    pub points: usize,
    /// The classifier's confidence in `class`, in [0, 1].
    pub score: f32,
}

/// What a classifier makes of one cluster.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Guess {
    pub class: usize,
    /// Yaw about the vertical, radians (`None`: the classifier has no estimate).
    pub yaw: Option<f32>,
    /// Confidence in [0, 1].
    pub score: f32,
}

/// A cluster as the classifier sees it: its points (world frame, metres)
/// and where the camera is.
pub struct Cluster<'a> {
    pub points: &'a [V3],
    pub viewpoint: V3,
    /// Extent along the principal axes (long, short) and the highest point.
    pub extent: (f32, f32),
    pub top: f32,
}

/// Names a cluster: an object class of the database and a yaw.
pub trait Classify: Send + Sync {
    fn classify(&self, c: &Cluster) -> Guess;
}

/// The baseline classifier: the model whose extent and height best match
/// the cluster's (what is seen is at most the model, so seeing more than it
/// has costs more than seeing less); the yaw is the cluster's principal axis.
pub struct ShapeMatch(pub ObjectDb);

impl Classify for ShapeMatch {
    fn classify(&self, c: &Cluster) -> Guess {
        let score = |m: usize| {
            let model = &self.0.models[m];
            let (l, s) = model.footprint();
            (c.top - model.height()).abs() * 2.0
                + (c.extent.0 - l).max(0.0)
                + (c.extent.1 - s).max(0.0)
                + 0.3 * ((l - c.extent.0).abs() + (s - c.extent.1).abs())
        };
        let class = (0..self.0.models.len())
            .min_by(|&a, &b| score(a).total_cmp(&score(b)))
            .expect("the database is not empty");
        Guess { class, yaw: None, score: (1.0 - score(class) * 5.0).clamp(0.0, 1.0) }
    }
}

/// What perception makes of one depth image.
#[derive(Clone, Debug, PartialEq)]
pub struct Percept {
    /// The plane `y = a x + b z + c`.
    pub plane: [f32; 3],
    pub points: Vec<Point>,
    /// Cluster of each point (`usize::MAX`: in no kept cluster).
    pub cluster_of: Vec<usize>,
    pub detections: Vec<Detection>,
    /// Index of the detection recognised as the target (see [`perceive`]).
    pub target: Option<usize>,
}

/// Least-squares plane `y = a x + b z + c` through `pts`.
fn fit_plane(pts: &[V3]) -> Option<[f32; 3]> {
    let (mut sxx, mut sxz, mut szz, mut sx, mut sz, mut sxy, mut szy, mut sy) =
        (0f64, 0f64, 0f64, 0f64, 0f64, 0f64, 0f64, 0f64);
    for p in pts {
        let (x, y, z) = (f64::from(p.x), f64::from(p.y), f64::from(p.z));
        sxx += x * x;
        sxz += x * z;
        szz += z * z;
        sx += x;
        sz += z;
        sxy += x * y;
        szy += z * y;
        sy += y;
    }
    let n = pts.len() as f64;
    let m = nalgebra::Matrix3::new(sxx, sxz, sx, sxz, szz, sz, sx, sz, n);
    let r = nalgebra::Vector3::new(sxy, szy, sy);
    let s = m.lu().solve(&r)?;
    Some([s[0] as f32, s[1] as f32, s[2] as f32])
}

fn height(plane: &[f32; 3], p: V3) -> f32 {
    let [a, b, c] = *plane;
    // Distance to the plane along its normal.
    (p.y - (a * p.x + b * p.z + c)) / (a * a + b * b + 1.0).sqrt()
}

/// Run perception on `img` seen by `cam` (seeded: RANSAC's samples); the
/// target (model `target_model`, which the robot is told to look for) counts
/// as recognised when a cluster of at least `min_target_points` points, no
/// larger than the target's model by more than `size_margin`, is classified
/// as it; of several, the one with the highest score.
pub fn perceive(
    img: &DepthImage,
    cam: &Camera,
    db: &ObjectDb,
    classifier: &dyn Classify,
    target_model: usize,
    cfg: &PerceptionConfig,
    seed: u64,
) -> Percept {
    let mut rng = StdRng::seed_from_u64(seed);
    let cloud: Vec<(V3, usize)> = (0..img.depth.len())
        .filter(|&i| img.depth[i].is_finite())
        .map(|i| (cam.origin + cam.ray(i) * img.depth[i], i))
        .collect();
    // RANSAC: the near-horizontal plane with most inliers, refit on them.
    // Samples come from points within `table_band` of the nominal table
    // height (the robot knows roughly how high its table is), so the floor
    // around the table is never mistaken for it.
    let near: Vec<V3> = cloud.iter().map(|c| c.0).filter(|p| p.y.abs() < cfg.table_band).collect();
    let mut best: Option<([f32; 3], usize)> = None;
    if near.len() >= 3 {
        for _ in 0..cfg.ransac_iterations {
            let s: Vec<V3> = (0..3).map(|_| near[rng.random_range(0..near.len())]).collect();
            let Some(pl) = fit_plane(&s) else { continue };
            if pl[0].abs() > 0.2 || pl[1].abs() > 0.2 {
                continue;
            }
            // Inliers counted on every 4th point (the refit below uses all).
            let inliers =
                cloud.iter().step_by(4).filter(|(p, _)| height(&pl, *p).abs() < cfg.plane_threshold).count();
            if best.is_none_or(|(_, n)| inliers > n) {
                best = Some((pl, inliers));
            }
        }
    }
    let plane = best
        .and_then(|(pl, _)| {
            let inl: Vec<V3> = cloud
                .iter()
                .filter(|(p, _)| height(&pl, *p).abs() < cfg.plane_threshold)
                .map(|c| c.0)
                .collect();
            fit_plane(&inl)
        })
        .unwrap_or([0.0, 0.0, 0.0]);
    let points: Vec<Point> = cloud
        .iter()
        .map(|&(p, pixel)| Point { p, height: height(&plane, p), pixel })
        .filter(|q| q.height > cfg.plane_threshold * 1.5)
        .collect();
    // Euclidean clustering on a hash grid of cell `r`.
    let r = cfg.cluster_radius;
    let key = |p: V3| ((p.x / r).floor() as i32, (p.y / r).floor() as i32, (p.z / r).floor() as i32);
    let mut grid: HashMap<(i32, i32, i32), Vec<usize>> = HashMap::new();
    for (i, q) in points.iter().enumerate() {
        grid.entry(key(q.p)).or_default().push(i);
    }
    let mut label = vec![usize::MAX; points.len()];
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    for s in 0..points.len() {
        if label[s] != usize::MAX {
            continue;
        }
        let id = clusters.len();
        let mut members = vec![s];
        label[s] = id;
        let mut k = 0;
        while k < members.len() {
            let i = members[k];
            k += 1;
            let (a, b, c) = key(points[i].p);
            for da in -1..=1 {
                for db_ in -1..=1 {
                    for dc in -1..=1 {
                        if let Some(v) = grid.get(&(a + da, b + db_, c + dc)) {
                            for &j in v {
                                if label[j] == usize::MAX && (points[j].p - points[i].p).length() <= r {
                                    label[j] = id;
                                    members.push(j);
                                }
                            }
                        }
                    }
                }
            }
        }
        clusters.push(members);
    }
    // Keep clusters with enough points, in order of their first pixel.
    let mut kept: Vec<Vec<usize>> =
        clusters.into_iter().filter(|c| c.len() >= cfg.min_cluster_points).collect();
    kept.sort_by_key(|c| c.iter().map(|&i| points[i].pixel).min());
    let mut cluster_of = vec![usize::MAX; points.len()];
    let mut detections: Vec<Detection> = Vec::new();
    let mut target = None;
    for (ci, c) in kept.iter().enumerate() {
        for &i in c {
            cluster_of[i] = ci;
        }
        let n = c.len() as f32;
        let (mx, mz) = (
            c.iter().map(|&i| points[i].p.x).sum::<f32>() / n,
            c.iter().map(|&i| points[i].p.z).sum::<f32>() / n,
        );
        let (mut cxx, mut cxz, mut czz) = (0.0, 0.0, 0.0);
        for &i in c {
            let (dx, dz) = (points[i].p.x - mx, points[i].p.z - mz);
            cxx += dx * dx;
            cxz += dx * dz;
            czz += dz * dz;
        }
        let angle = 0.5 * (2.0 * cxz).atan2(cxx - czz);
        let (ux, uz) = (angle.cos(), angle.sin());
        let (mut lo1, mut hi1, mut lo2, mut hi2) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        for &i in c {
            let (dx, dz) = (points[i].p.x - mx, points[i].p.z - mz);
            let (a, b) = (dx * ux + dz * uz, -dx * uz + dz * ux);
            lo1 = lo1.min(a);
            hi1 = hi1.max(a);
            lo2 = lo2.min(b);
            hi2 = hi2.max(b);
        }
        let (e1, e2) = (hi1 - lo1, hi2 - lo2);
        let extent = (e1.max(e2), e1.min(e2));
        let top = c.iter().map(|&i| points[i].height).fold(0.0, f32::max);
        let pts: Vec<V3> = c.iter().map(|&i| points[i].p).collect();
        let g = classifier.classify(&Cluster { points: &pts, viewpoint: cam.origin, extent, top });
        let class = g.class;
        let d = Detection {
            class,
            class_name: db.models[class].name.clone(),
            x: mx,
            z: mz,
            yaw: g.yaw.unwrap_or(angle),
            top,
            extent,
            points: c.len(),
            score: g.score,
        };
        // The target: named so, seen by enough points, no larger than its
        // model allows, and of all such clusters the one the classifier is
        // surest of.
        let (long, short) = db.models[target_model].footprint();
        let fits = extent.0 <= long + cfg.size_margin
            && extent.1 <= short + cfg.size_margin
            && top <= db.models[target_model].height() + cfg.size_margin;
        if class == target_model
            && c.len() >= cfg.min_target_points
            && fits
            && target.is_none_or(|t: usize| detections[t].score < d.score)
        {
            target = Some(detections.len());
        }
        detections.push(d);
    }
    Percept { plane, points, cluster_of, detections, target }
}
