//! Perception on the RGB-D image alone, as on the robot: back-projection to a
//! point cloud, a RANSAC fit of the table plane, segmentation of the points
//! above it into objects (by default region growing over the image that cuts
//! concave junctions and colour edges, so touching objects of a heap come
//! apart; or plain Euclidean clustering), and an object classifier ([`Classify`]) that names
//! the clusters that could be the target and estimates their yaw: by
//! default the Viewpoint Pose Tree ([`super::vision`]), or matching the
//! cluster's extent and height against the database ([`ShapeMatch`]). A
//! cluster with too few points for the target, larger than its model, or
//! unlike it in colour, can never be taken for it, so perception leaves it
//! unnamed (nothing the robot decides reads its class; [`Percept::name`]
//! names it on demand for traces, renders and `vision --confusion`, the
//! same answer).
//!
//! [`perceive`] takes the depth image and the camera and nothing else from
//! the scene ([`RgbdImage`] holds distances and colours only), so no ground truth can
//! reach a detection: the target can be missed, confused with a similar
//! object, or reported where it is not.

use super::camera::{shade, Camera, RgbdImage};
use super::icp::{self, IcpConfig, IcpInput, PlanarPose, Refined};
use super::objects::{ObjectDb, ObjectModel};
use super::scene::{Workspace, V3};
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
    /// The table top is within this of its nominal height (y = 0), metres:
    /// the plane is fitted to points in this band (an object's flat top
    /// above it, which in a bin may show more points than the table, is
    /// never taken for the table).
    pub table_band: f32,
    /// Points closer than this join a cluster, metres.
    pub cluster_radius: f32,
    /// How points become objects: `convex` (neighbouring pixels join when
    /// within `cluster_radius` and their surface is smooth or convex between
    /// them: the local convexity criterion of Stein et al., CVPR 2014, at
    /// pixel level) or `euclidean` (every point within `cluster_radius`).
    pub segmentation: String,
    /// `convex`: neighbouring pixels further apart than this do not join (a depth jump), metres.
    pub neighbour_gap: f32,
    /// `convex`: normals within this angle are smooth (joined even where
    /// slightly concave), degrees.
    pub smooth_angle: f32,
    /// `convex`: normals from the image gradients over this many pixels (and 2 cm).
    pub normal_window: usize,
    /// `convex`: neighbouring pixels whose chromaticities (`rgb / (r + g +
    /// b)`, each smoothed over its 3 x 3 neighbours on the same surface)
    /// differ by more than this do not join (a colour edge). `0`: segment on
    /// depth alone.
    pub colour_gap: f32,
    /// Clusters with fewer points are dropped.
    pub min_cluster_points: usize,
    /// The target is recognised only from this many visible points.
    pub min_target_points: usize,
    /// Which classifier names the clusters: `vpt` (the Viewpoint Pose
    /// Tree) or `shape` (extent and height against the database).
    pub classifier: String,
    /// `success = "declare"`: a declared target counts as found within this of the true one, metres.
    pub declare_tolerance: f32,
    /// `success = "declare"`: and with its yaw within this of the true one, degrees.
    pub declare_yaw_tolerance: f32,
    /// A cluster is taken for the target only if no larger than its model
    /// by more than this (extent and height), metres.
    pub size_margin: f32,
    /// Points within this of the workspace's edge are the bin's walls (or
    /// off the table), not objects, metres.
    pub crop_margin: f32,
    /// The size rule a target candidate meets: `table`, its extent on the
    /// table plane within the model's footprint and its highest point above
    /// the table within the model's height (the model lying flat on the
    /// table); `cluster`, the height above the cluster's own lowest point
    /// instead (it may lie on another object); `box`, its extents along its
    /// three principal axes within the model's box dimensions, both sorted
    /// (in any pose: on another object, leaning or on its side; the default).
    pub size_rule: String,
    /// A target candidate's colours must be the target's: the median over
    /// its points of the largest channel's difference between the colour
    /// measured and the target model's albedo lit by the scene's light at
    /// the normal the depth gives ([`appearance_residual`]) at most this.
    /// `0`: no such check.
    pub appearance_tolerance: f32,
    /// Pose refinement of target candidates by ICP against the target's
    /// model ([`super::icp`]).
    pub icp: IcpConfig,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        PerceptionConfig {
            plane_threshold: 0.008,
            ransac_iterations: 256,
            table_band: 0.02,
            cluster_radius: 0.035,
            segmentation: "convex".into(),
            neighbour_gap: 0.015,
            smooth_angle: 20.0,
            normal_window: 2,
            colour_gap: 0.06,
            min_cluster_points: 10,
            min_target_points: 8,
            classifier: "vpt".into(),
            declare_tolerance: 0.04,
            declare_yaw_tolerance: 20.0,
            size_margin: 0.01,
            crop_margin: 0.008,
            size_rule: "box".into(),
            appearance_tolerance: 0.1,
            icp: IcpConfig::default(),
        }
    }
}

/// A cluster whose long extent is at least this times its short one has a
/// yaw from its principal axis.
pub const ELONGATED: f32 = 1.3;

/// A point above the table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    pub p: V3,
    /// Height above the fitted plane.
    pub height: f32,
    pub pixel: usize,
    /// The pixel's measured colour (linear RGB).
    pub colour: [f32; 3],
}

/// One cluster, named when it could be the target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Index into the object database; `None` for a cluster that cannot be
    /// the target (too few points, or larger than the target's model), which
    /// perception does not name: nothing the robot decides reads its class.
    /// [`Percept::name`] names it on demand (traces and renders), the same
    /// answer the classifier would have given here.
    pub class: Option<usize>,
    /// Estimated centre on the table plane (x, z), and yaw, radians (as
    /// `ObjState::yaw`; modulo a half turn where the cluster is elongated;
    /// an unnamed cluster's is its principal axis).
    pub x: f32,
    pub z: f32,
    pub yaw: f32,
    /// The points' principal axis on the table plane, radians from +x towards +z
    /// (the gripper closes across it).
    #[serde(default)]
    pub axis: f32,
    /// Highest point above the table.
    pub top: f32,
    /// Extent along the principal axes (long, short), metres.
    pub extent: (f32, f32),
    pub points: usize,
    /// The classifier's confidence in `class`, in [0, 1] (0 when unnamed).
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

/// A cluster as the classifier sees it: its points (world frame, metres),
/// their colours and where the camera is.
pub struct Cluster<'a> {
    pub points: &'a [V3],
    pub colours: &'a [[f32; 3]],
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

/// What perception makes of one depth image (`Default`: of an image that
/// showed nothing).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Percept {
    /// The plane `y = a x + b z + c`.
    pub plane: [f32; 3],
    /// Points at least this high above the plane are objects, metres.
    pub min_height: f32,
    pub points: Vec<Point>,
    /// Cluster of each point (`usize::MAX`: in no kept cluster).
    pub cluster_of: Vec<usize>,
    /// Each detection's points (indices into `points`), in the order
    /// segmentation reached them (the order the classifier reads them in).
    pub clusters: Vec<Vec<usize>>,
    pub detections: Vec<Detection>,
    /// Index of the detection recognised as the target (see [`perceive`]):
    /// the first of `candidates`.
    pub target: Option<usize>,
    /// Every detection that may be the target (named so, enough points, no
    /// larger than its model allows), surest first.
    pub candidates: Vec<usize>,
}

impl Percept {
    /// The class of detection `d`: perception's, or for a cluster it left
    /// unnamed what `classifier` makes of the cluster's points and colours
    /// seen from `viewpoint` (the camera's origin) — the answer perception
    /// would have given. For displays and evaluation; the robot's decisions
    /// never need it.
    pub fn name(&self, d: usize, classifier: &dyn Classify, viewpoint: V3) -> usize {
        let det = &self.detections[d];
        det.class.unwrap_or_else(|| {
            classify_points(classifier, &self.points, &self.clusters[d], viewpoint, det.extent, det.top).class
        })
    }

    /// Whether detection `d` meets `cfg`'s size rule for `model` (see [`perceive`]).
    pub fn fits_size(&self, d: usize, model: &ObjectModel, cfg: &PerceptionConfig) -> bool {
        let det = &self.detections[d];
        fits_size(&self.points, &self.clusters[d], det.extent, det.top, model, cfg)
    }

    /// [`appearance_residual`] of detection `d` against `albedo`, seen by
    /// `camera`, with normals over `window` pixels (as perception's).
    pub fn appearance(&self, d: usize, albedo: [f32; 3], camera: &Camera, window: usize) -> Option<f32> {
        let of_pixel = pixel_index(&self.points, camera.cfg.width * camera.cfg.height);
        let (w, h) = (camera.cfg.width, camera.cfg.height);
        let of = self.clusters[d].iter().map(|&i| &self.points[i]);
        let n = normals(of.clone(), &self.points, &of_pixel, w, h, camera.origin, window);
        appearance_residual(of.map(|q| q.colour).zip(n), albedo)
    }

    /// Detection `d`'s pose refined by ICP against `model` (see
    /// [`super::icp`]), from the pose perception gave it; `depth` and
    /// `camera` are the image the percept came from.
    pub fn refine(
        &self,
        d: usize,
        model: &ObjectModel,
        depth: &[f32],
        camera: &Camera,
        cfg: &IcpConfig,
    ) -> Refined {
        let det = &self.detections[d];
        let points: Vec<V3> = self.clusters[d].iter().map(|&i| self.points[i].p).collect();
        let input = IcpInput { points: &points, plane: self.plane, depth, camera };
        icp::refine(&input, model, PlanarPose { x: det.x, z: det.z, yaw: det.yaw }, cfg)
    }
}

/// What `classifier` makes of the points `of` (indices into `points`, in
/// segmentation order) seen from `viewpoint`, with their extent and top.
fn classify_points(
    classifier: &dyn Classify,
    points: &[Point],
    of: &[usize],
    viewpoint: V3,
    extent: (f32, f32),
    top: f32,
) -> Guess {
    let (pts, colours): (Vec<V3>, Vec<[f32; 3]>) =
        of.iter().map(|&i| (points[i].p, points[i].colour)).unzip();
    classifier.classify(&Cluster { points: &pts, colours: &colours, viewpoint, extent, top })
}

/// Whether the points `of`, of `extent` and `top`, are no larger than
/// `model` by more than `cfg.size_margin`, by `cfg.size_rule`.
fn fits_size(
    points: &[Point],
    of: &[usize],
    extent: (f32, f32),
    top: f32,
    model: &ObjectModel,
    cfg: &PerceptionConfig,
) -> bool {
    let fits = |e: f32, m: f32| e <= m + cfg.size_margin;
    match cfg.size_rule.as_str() {
        "box" => {
            let mut dims = model.box_size();
            dims.sort_by(|a, b| b.total_cmp(a));
            principal_extents(of.iter().map(|&i| points[i].p)).iter().zip(dims).all(|(&e, m)| fits(e, m))
        }
        rule => {
            let floor = if rule == "cluster" {
                of.iter().map(|&i| points[i].height).fold(top, f32::min)
            } else {
                0.0
            };
            let (long, short) = model.footprint();
            fits(extent.0, long) && fits(extent.1, short) && fits(top - floor, model.height())
        }
    }
}

/// Each pixel's point (`usize::MAX`: none) of an image of `pixels` pixels.
fn pixel_index(points: &[Point], pixels: usize) -> Vec<usize> {
    let mut of_pixel = vec![usize::MAX; pixels];
    for (i, q) in points.iter().enumerate() {
        of_pixel[q.pixel] = i;
    }
    of_pixel
}

/// How unlike a surface of `albedo` points of these measured colours and
/// normals (from the depth, as segmentation's) look: for each with a
/// normal, the largest channel's difference between its colour and the
/// albedo lit by the scene's one light at that normal ([`shade`]: the light
/// the classifier's database was rendered under, which the robot knows as
/// it knows its camera); the median of those. `None` when fewer than half
/// of the points have a normal.
pub fn appearance_residual(
    points: impl Iterator<Item = ([f32; 3], Option<V3>)>,
    albedo: [f32; 3],
) -> Option<f32> {
    let mut all = 0;
    let mut r: Vec<f32> = points
        .filter_map(|(colour, n)| {
            all += 1;
            let want = shade(albedo, n?);
            Some((0..3).map(|c| (colour[c] - want[c]).abs()).fold(0.0, f32::max))
        })
        .collect();
    if 2 * r.len() < all || r.is_empty() {
        return None;
    }
    let mid = r.len() / 2;
    Some(*r.select_nth_unstable_by(mid, f32::total_cmp).1)
}

/// The extents of `pts` along their three principal axes, longest first.
fn principal_extents(pts: impl Iterator<Item = V3>) -> [f32; 3] {
    let pts: Vec<nalgebra::Vector3<f64>> =
        pts.map(|p| nalgebra::Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z))).collect();
    let n = pts.len().max(1) as f64;
    let mean = pts.iter().sum::<nalgebra::Vector3<f64>>() / n;
    let cov = pts.iter().map(|p| (p - mean) * (p - mean).transpose()).sum::<nalgebra::Matrix3<f64>>() / n;
    let axes = cov.symmetric_eigen().eigenvectors;
    let mut e = [0, 1, 2].map(|k| {
        let t = pts.iter().map(|p| axes.column(k).dot(&(p - mean)));
        (t.clone().fold(f64::MIN, f64::max) - t.fold(f64::MAX, f64::min)) as f32
    });
    e.sort_by(|a, b| b.total_cmp(a));
    e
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

/// Euclidean clustering on a hash grid of cell `r`: points closer than `r` share a cluster.
fn euclidean(points: &[Point], r: f32) -> Vec<Vec<usize>> {
    let key = |p: V3| ((p.x / r).floor() as i32, (p.y / r).floor() as i32, (p.z / r).floor() as i32);
    let mut grid: HashMap<(i32, i32, i32), Vec<usize>> = HashMap::new();
    for (i, q) in points.iter().enumerate() {
        grid.entry(key(q.p)).or_default().push(i);
    }
    flood(points.len(), |i, out| {
        let (a, b, c) = key(points[i].p);
        for da in -1..=1 {
            for db_ in -1..=1 {
                for dc in -1..=1 {
                    if let Some(v) = grid.get(&(a + da, b + db_, c + dc)) {
                        out.extend(v.iter().filter(|&&j| (points[j].p - points[i].p).length() <= r));
                    }
                }
            }
        }
    })
}

/// Connected components by breadth-first search: `neighbours(i, out)` puts
/// the points joined to `i` in `out`; components in order of their first
/// point, members in the order they are reached.
fn flood(n: usize, mut neighbours: impl FnMut(usize, &mut Vec<usize>)) -> Vec<Vec<usize>> {
    let mut label = vec![usize::MAX; n];
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    let mut around = Vec::new();
    for s in 0..n {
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
            around.clear();
            neighbours(i, &mut around);
            for &j in &around {
                if label[j] == usize::MAX {
                    label[j] = id;
                    members.push(j);
                }
            }
        }
        clusters.push(members);
    }
    clusters
}

/// Unit normals of `points` from averaged 3D gradients over the image
/// (Holzer et al., IROS 2012): the mean of `(p(x+k) - p(x-k)) / 2k` for k up
/// to `window` along the row (one-sided at the surface's border), the same
/// along the column, crossed; neighbours more than 2 cm away (across a depth
/// jump) are left out. Turned towards
/// the camera; `None` where a direction has no valid pair. Of the points
/// `of` (their neighbours are looked up among all `points`).
fn normals<'a>(
    of: impl Iterator<Item = &'a Point>,
    points: &[Point],
    of_pixel: &[usize],
    width: usize,
    height: usize,
    eye: V3,
    window: usize,
) -> Vec<Option<V3>> {
    let at = |x: isize, y: isize| -> Option<V3> {
        if x < 0 || y < 0 || x >= width as isize || y >= height as isize {
            return None;
        }
        let j = of_pixel[y as usize * width + x as usize];
        (j != usize::MAX).then(|| points[j].p)
    };
    of.map(|q| {
        let (px, py) = ((q.pixel % width) as isize, (q.pixel / width) as isize);
        // Central differences where both sides are on the surface, one-sided at its border.
        let grad = |dx: isize, dy: isize| -> Option<V3> {
            let near = |p: Option<V3>| p.filter(|p| (*p - q.p).length() < 0.02);
            let mut sum = V3::ZERO;
            let mut n = 0.0;
            for k in 1..=window as isize {
                let (a, b) = (near(at(px + k * dx, py + k * dy)), near(at(px - k * dx, py - k * dy)));
                let d = match (a, b) {
                    (Some(a), Some(b)) => (a - b) / (2 * k) as f32,
                    (Some(a), None) => (a - q.p) / k as f32,
                    (None, Some(b)) => (q.p - b) / k as f32,
                    (None, None) => continue,
                };
                sum += d;
                n += 1.0;
            }
            (n > 0.0).then(|| sum / n)
        };
        let n = grad(1, 0)?.cross(grad(0, 1)?).normalize_or_zero();
        if n == V3::ZERO {
            return None;
        }
        Some(if n.dot(eye - q.p) < 0.0 { -n } else { n })
    })
    .collect()
}

/// Pixels darker than this (the sum of the channels) have no chromaticity
/// worth comparing: their noise is too large a share of them.
const DARK: f32 = 0.15;

/// Each point's chromaticity `rgb / (r + g + b)`, averaged over the 3 x 3
/// pixels around it whose points are within `gap` of it (one surface), with
/// the noise a third of one pixel's; `None` where that surface is too dark.
fn chromaticities(
    points: &[Point],
    of_pixel: &[usize],
    width: usize,
    height: usize,
    gap: f32,
) -> Vec<Option<V3>> {
    points
        .iter()
        .map(|q| {
            let (px, py) = ((q.pixel % width) as isize, (q.pixel / width) as isize);
            let (mut sum, mut n) = (V3::ZERO, 0.0);
            for dy in -1..=1isize {
                for dx in -1..=1isize {
                    let (x, y) = (px + dx, py + dy);
                    if x < 0 || y < 0 || x >= width as isize || y >= height as isize {
                        continue;
                    }
                    let j = of_pixel[y as usize * width + x as usize];
                    if j == usize::MAX || (points[j].p - q.p).length() > gap {
                        continue;
                    }
                    sum += V3::from_array(points[j].colour);
                    n += 1.0;
                }
            }
            let c = sum / n;
            let total = c.x + c.y + c.z;
            (total >= DARK).then(|| c / total)
        })
        .collect()
}

/// Region growing over the image: 4-neighbour pixels join when their points
/// are within `neighbour_gap` and the surface between them is smooth
/// (normals within `smooth_angle`) or convex (`(n_i - n_j) . (p_i - p_j) > 0`),
/// and their colours alike (`colour_gap`); the concave junctions where objects
/// touch or rest on one another cut, and so do colour edges.
/// `of_pixel` is [`pixel_index`]'s, `n` every point's normal.
fn convex_segments(
    points: &[Point],
    of_pixel: &[usize],
    n: &[Option<V3>],
    width: usize,
    height: usize,
    cfg: &PerceptionConfig,
) -> Vec<Vec<usize>> {
    let chroma = if cfg.colour_gap > 0.0 {
        chromaticities(points, of_pixel, width, height, cfg.neighbour_gap)
    } else {
        Vec::new()
    };
    let smooth = cfg.smooth_angle.to_radians().cos();
    let joins = |i: usize, j: usize| -> bool {
        let d = points[i].p - points[j].p;
        if d.length() > cfg.neighbour_gap {
            return false;
        }
        if let (Some(Some(a)), Some(Some(b))) = (chroma.get(i), chroma.get(j)) {
            if (*a - *b).length() > cfg.colour_gap {
                return false;
            }
        }
        match (n[i], n[j]) {
            (Some(a), Some(b)) => a.dot(b) >= smooth || (a - b).dot(d) > 0.0,
            // A point without a normal (a speck, a ragged edge) joins no one: such
            // points are where one object's surface bridges to the next.
            _ => false,
        }
    };
    flood(points.len(), |i, out| {
        let (px, py) = (points[i].pixel % width, points[i].pixel / width);
        let around = [
            (px > 0).then(|| points[i].pixel - 1),
            (px + 1 < width).then(|| points[i].pixel + 1),
            (py > 0).then(|| points[i].pixel - width),
            (py + 1 < height).then(|| points[i].pixel + width),
        ];
        for pix in around.into_iter().flatten() {
            let j = of_pixel[pix];
            if j != usize::MAX && joins(i, j) {
                out.push(j);
            }
        }
    })
}

/// What perception is given besides the image: the camera's calibration,
/// the object database and classifier, the target's model (which the robot
/// is told to look for), its settings, and the workspace it works in (the
/// robot knows its own bin). Nothing here holds the scene's state.
pub struct Perceiver<'a> {
    pub camera: &'a Camera,
    pub db: &'a ObjectDb,
    pub classifier: &'a dyn Classify,
    pub target_model: usize,
    pub cfg: &'a PerceptionConfig,
    pub workspace: Workspace,
}

impl Perceiver<'_> {
    /// Run perception on `img` (see [`perceive`]).
    pub fn perceive(&self, img: &RgbdImage, seed: u64) -> Percept {
        perceive(img, self, seed)
    }
}

/// Every pixel of `depth` (seen by `cam`) that returned, as a world point and its pixel.
fn cloud(depth: &[f32], cam: &Camera) -> Vec<(V3, usize)> {
    (0..depth.len())
        .filter(|&i| depth[i].is_finite())
        .map(|i| (cam.origin + cam.ray(i) * depth[i], i))
        .collect()
}

/// A plane through three points of `near` drawn from `rng`, if they span
/// one within about 11 degrees of horizontal (slopes at most 0.2).
fn draw_plane(near: &[V3], rng: &mut StdRng) -> Option<[f32; 3]> {
    let s: Vec<V3> = (0..3).map(|_| near[rng.random_range(0..near.len())]).collect();
    fit_plane(&s).filter(|pl| !(pl[0].abs() > 0.2 || pl[1].abs() > 0.2))
}

/// RANSAC on `cloud`: of `ransac_iterations` planes through three points
/// drawn from `rng`, the near-horizontal one with most inliers among every
/// 4th point (the first of equals), and that count. Samples come from
/// points within `table_band` of the nominal table height (the robot knows
/// roughly how high its table is), so the floor around the table is never
/// mistaken for it. A plane's count is given up once even every point left
/// could not make it more than the best so far's (only more would take its
/// place): the same answer as counting every one.
fn ransac(cloud: &[(V3, usize)], cfg: &PerceptionConfig, rng: &mut StdRng) -> Option<([f32; 3], usize)> {
    let near: Vec<V3> = cloud.iter().map(|c| c.0).filter(|p| p.y.abs() < cfg.table_band).collect();
    if near.len() < 3 {
        return None;
    }
    // Every 4th point, coordinate by coordinate (the counts run over them many times).
    let every4th: [Vec<f32>; 3] =
        [0, 1, 2].map(|k| cloud.iter().step_by(4).map(|c| c.0.to_array()[k]).collect());
    let n = every4th[0].len();
    let mut best: Option<([f32; 3], usize)> = None;
    for _ in 0..cfg.ransac_iterations {
        let Some(pl) = draw_plane(&near, rng) else { continue };
        let (mut inliers, mut left) = (0, n);
        for k in (0..n).step_by(1024) {
            let end = (k + 1024).min(n);
            let [xs, ys, zs] = every4th.each_ref().map(|v| &v[k..end]);
            inliers += xs
                .iter()
                .zip(ys)
                .zip(zs)
                .map(|((&x, &y), &z)| usize::from(height(&pl, V3::new(x, y, z)).abs() < cfg.plane_threshold))
                .sum::<usize>();
            left -= end - k;
            if best.is_some_and(|(_, most)| inliers + left <= most) {
                break;
            }
        }
        if best.is_none_or(|(_, most)| inliers > most) {
            best = Some((pl, inliers));
        }
    }
    best
}

/// Run perception on `img` seen by `p.camera` (seeded: RANSAC's samples).
/// Points above the table plane and inside the workspace (further than
/// `crop_margin` from its edge: the walls are not objects) are segmented;
/// the target counts as recognised when a cluster of at least
/// `min_target_points` points, no larger than the target's model by more
/// than `size_margin` (by `size_rule`: in any pose by default) and like it
/// in colour (`appearance_tolerance`), is classified as it; of several, the
/// one with the highest score. With `icp.enabled` (the default),
/// each candidate's centre and yaw are then refined against the target's
/// model ([`super::icp`]).
pub fn perceive(img: &RgbdImage, p: &Perceiver, seed: u64) -> Percept {
    let Perceiver { camera: cam, db, classifier, target_model, cfg, workspace } = *p;
    let mut rng = StdRng::seed_from_u64(seed);
    let cloud = cloud(&img.depth, cam);
    let best = ransac(&cloud, cfg, &mut rng);
    // Local optimisation (Chum et al., LO-RANSAC): refit on the inliers and
    // take the inliers again, a few times, the last at half the threshold; a
    // sample of three close points fits the noise, and the refit corrects it.
    let plane = best
        .map(|(mut pl, _)| {
            for band in [1.0, 1.0, 0.5] {
                let inl: Vec<V3> = cloud
                    .iter()
                    .filter(|(p, _)| height(&pl, *p).abs() < cfg.plane_threshold * band)
                    .map(|c| c.0)
                    .collect();
                match fit_plane(&inl) {
                    Some(next) if next[0].abs() <= 0.2 && next[1].abs() <= 0.2 => pl = next,
                    _ => break,
                }
            }
            pl
        })
        .unwrap_or([0.0, 0.0, 0.0]);
    let min_height = cfg.plane_threshold * 1.5;
    let points: Vec<Point> = cloud
        .iter()
        .map(|&(p, pixel)| Point { p, height: height(&plane, p), pixel, colour: img.colour[pixel] })
        .filter(|q| q.height > min_height && workspace.inside(q.p.x, q.p.z, cfg.crop_margin))
        .collect();
    // Each point's normal, once: segmentation and the appearance check read them.
    let convex = cfg.segmentation != "euclidean";
    let (of_pixel, normal_of) = if convex || cfg.appearance_tolerance > 0.0 {
        let of_pixel = pixel_index(&points, img.depth.len());
        let n =
            normals(points.iter(), &points, &of_pixel, img.width, img.height, cam.origin, cfg.normal_window);
        (of_pixel, n)
    } else {
        (Vec::new(), Vec::new())
    };
    let clusters = if convex {
        convex_segments(&points, &of_pixel, &normal_of, img.width, img.height, cfg)
    } else {
        euclidean(&points, cfg.cluster_radius)
    };
    // Keep clusters with enough points, in order of their first pixel.
    let mut kept: Vec<Vec<usize>> =
        clusters.into_iter().filter(|c| c.len() >= cfg.min_cluster_points).collect();
    kept.sort_by_key(|c| c.iter().map(|&i| points[i].pixel).min());
    let mut cluster_of = vec![usize::MAX; points.len()];
    let mut detections: Vec<Detection> = Vec::new();
    let mut candidates: Vec<usize> = Vec::new();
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
        // Only a cluster that could be the target is named (a target
        // matcher, as in Mechanical Search): seen by enough points and no
        // larger than the target's model allows. Whatever the classifier
        // would call any other cluster, it could not be a candidate.
        let model = &db.models[target_model];
        let could_be_target =
            c.len() >= cfg.min_target_points && fits_size(&points, c, extent, top, model, cfg);
        // And look like it.
        let could_be_target = could_be_target
            && (cfg.appearance_tolerance <= 0.0
                || appearance_residual(c.iter().map(|&i| (points[i].colour, normal_of[i])), model.colour)
                    .is_some_and(|r| r <= cfg.appearance_tolerance));
        let g = could_be_target.then(|| classify_points(classifier, &points, c, cam.origin, extent, top));
        let class = g.map(|g| g.class);
        // The yaw (about +y, as `ObjState::yaw`: the model's x axis at (cos, -sin)
        // on the (x, z) plane, so the opposite sense to `angle`): of an
        // elongated cluster, its long axis as the named model's long side (good
        // to a few degrees on the keys in plain view, where the classifier's
        // best view is often far off); else the classifier's, if it has one.
        let long_side = match class.map(|k| db.models[k].box_size()) {
            Some([mw, md, _]) if mw < md => std::f32::consts::FRAC_PI_2,
            _ => 0.0,
        };
        let axis_yaw = (long_side - angle).rem_euclid(std::f32::consts::PI);
        let elongated = extent.0 >= ELONGATED * extent.1;
        let yaw = match g.and_then(|g| g.yaw) {
            Some(y) if !elongated => y,
            _ => axis_yaw,
        };
        let d = Detection {
            class,
            x: mx,
            z: mz,
            yaw,
            axis: angle,
            top,
            extent,
            points: c.len(),
            score: g.map_or(0.0, |g| g.score),
        };
        // The target: of the clusters that could be it and are named so,
        // the one the classifier is surest of.
        if class == Some(target_model) {
            candidates.push(detections.len());
        }
        detections.push(d);
    }
    // Surest first; ties by order of the first pixel.
    candidates.sort_by(|&a, &b| detections[b].score.total_cmp(&detections[a].score).then(a.cmp(&b)));
    let mut percept = Percept {
        plane,
        min_height,
        points,
        cluster_of,
        clusters: kept,
        detections,
        target: candidates.first().copied(),
        candidates,
    };
    // Pose refinement of the target candidates against the target's model.
    if cfg.icp.enabled {
        for i in 0..percept.candidates.len() {
            let d = percept.candidates[i];
            let r = percept.refine(d, &db.models[target_model], &img.depth, cam, &cfg.icp);
            let det = &mut percept.detections[d];
            (det.x, det.z, det.yaw) = (r.pose.x, r.pose.z, r.pose.yaw);
        }
    }
    percept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clutter::scene::Quat;

    /// Points on the faces of a box of `dims` turned by `rot`: its extents
    /// along its principal axes are its dimensions, longest first, whatever
    /// the turn.
    #[test]
    fn principal_extents_are_a_turned_boxs_dimensions() {
        let dims = [0.06f32, 0.03, 0.02];
        let mut pts = Vec::new();
        let steps = 12;
        for i in 0..=steps {
            for j in 0..=steps {
                let (u, v) = (i as f32 / steps as f32 - 0.5, j as f32 / steps as f32 - 0.5);
                for s in [-0.5f32, 0.5] {
                    pts.push(V3::new(s * dims[0], u * dims[1], v * dims[2]));
                    pts.push(V3::new(u * dims[0], s * dims[1], v * dims[2]));
                    pts.push(V3::new(u * dims[0], v * dims[1], s * dims[2]));
                }
            }
        }
        let turned = Quat::from_rotation_y(2.3) * Quat::from_rotation_x(0.7) * Quat::from_rotation_z(-1.1);
        for (k, rot) in [Quat::IDENTITY, turned].into_iter().enumerate() {
            let turned: Vec<V3> = pts.iter().map(|&p| rot * p + V3::new(0.4, 0.1, 0.3)).collect();
            let e = principal_extents(turned.iter().copied());
            for (got, want) in e.iter().zip(dims) {
                assert!((got - want).abs() < 1e-4, "case {k}: {e:?} against {dims:?}");
            }
        }
    }

    /// RANSAC's early give-up picks the plane and count that counting every
    /// sampled point for every plane picks, on the env's own images (heaps
    /// in the bin, settled and after actions), with the same draws.
    #[test]
    fn ransac_gives_up_only_on_planes_that_could_not_win() {
        use crate::clutter::env::{Clutter, ClutterConfig};
        use hypodagger::Env;
        let cfg = PerceptionConfig::default();
        let plain = |cloud: &[(V3, usize)], rng: &mut StdRng| {
            let near: Vec<V3> = cloud.iter().map(|c| c.0).filter(|p| p.y.abs() < cfg.table_band).collect();
            let mut best: Option<([f32; 3], usize)> = None;
            for _ in 0..cfg.ransac_iterations {
                let Some(pl) = draw_plane(&near, rng) else { continue };
                let inliers = cloud
                    .iter()
                    .step_by(4)
                    .filter(|(p, _)| height(&pl, *p).abs() < cfg.plane_threshold)
                    .count();
                if best.is_none_or(|(_, n)| inliers > n) {
                    best = Some((pl, inliers));
                }
            }
            best
        };
        let bits = |b: Option<([f32; 3], usize)>| b.map(|(p, n)| (p.map(f32::to_bits), n));
        // A noisy table alone, its noise the inlier threshold: close counts, many a later winner.
        let mut noise = StdRng::seed_from_u64(9);
        let table: Vec<(V3, usize)> = (0..20_000)
            .map(|i| {
                let (x, z) = (noise.random::<f32>() * 0.8, noise.random::<f32>() * 0.6);
                (V3::new(x, (noise.random::<f32>() - 0.5) * 2.0 * cfg.plane_threshold, z), i)
            })
            .collect();
        for draw in 0..32 {
            let fast = ransac(&table, &cfg, &mut StdRng::seed_from_u64(draw));
            assert_eq!(
                bits(fast),
                bits(plain(&table, &mut StdRng::seed_from_u64(draw))),
                "table, draw {draw}"
            );
        }
        let mut env = Clutter::new(ClutterConfig::default()).unwrap();
        let mut images = 0;
        for seed in 0..3 {
            env.reset(seed);
            for _ in 0..2 {
                let cloud = cloud(&env.state().depth, &env.camera);
                for draw in 0..4 {
                    let fast = ransac(&cloud, &cfg, &mut StdRng::seed_from_u64(draw));
                    let want = plain(&cloud, &mut StdRng::seed_from_u64(draw));
                    assert!(want.is_some());
                    assert_eq!(bits(fast), bits(want), "seed {seed}, draw {draw}");
                }
                images += 1;
                let Some(&a) = env.state().feasible.first() else { break };
                if env.step(a).unwrap().terminated {
                    break;
                }
            }
        }
        assert!(images >= 4, "{images} images");
    }
}
