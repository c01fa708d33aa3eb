//! The Viewpoint Pose Tree classifier (after Sankaran, Bohg, Ratliff &
//! Schaal, ICRA 2013 / T-RO 2014): every object model is rendered alone on
//! the table by the env's own depth camera (same intrinsics, same noise)
//! from elevations x azimuths on the hemisphere, standing as modelled and
//! (`rest_poses`) lying on each other face of its bounding box, as objects
//! end up in a heap; each view's points above the
//! table get PCA normals and FPFH descriptors at uniformly sampled keypoints
//! ([`fpfh`]), each with the colour histogram of its neighbourhood appended
//! (weighted by `colour`; 0 gives the depth-only classifier); a vocabulary tree with TF-IDF weights indexes the views
//! ([`vocab`]). A query cluster is described the same way and scored against
//! every view; the best views vote for the class, and the best view of that
//! class gives the yaw (its azimuth, turned by the bearing from the object
//! to the camera). Built once per object database and settings, and cached
//! on disk ([`Vpt::cached`]).

pub mod fpfh;
pub mod vocab;

use super::camera::{Camera, CameraConfig};
use super::objects::{ObjectDb, ObjectModel};
use super::perception::{Classify, Cluster, Guess};
use super::scene::{PhysicsConfig, Quat as V3Quat, Snapshot, Workspace, World, V3};
use fpfh::{Cloud, Descriptor, DIM};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use vocab::{TreeShape, VocabTree};

/// Settings of the view database, the descriptors and the tree.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// Camera elevations of the training views above the table, degrees.
    pub elevations_deg: Vec<f32>,
    /// Camera azimuths per elevation, evenly spaced over 360°.
    pub azimuths: usize,
    /// Camera distance of the training views, metres.
    pub distance: f32,
    /// Clouds are first reduced to one point per voxel of this side, metres.
    pub downsample: f32,
    /// Neighbour radius of the normals, metres.
    pub normal_radius: f32,
    /// Neighbour radius of the FPFH descriptors, metres.
    pub feature_radius: f32,
    /// Voxel side of the keypoint sampling, metres.
    pub keypoint_voxel: f32,
    /// Vocabulary tree: children per node and levels.
    pub branching: usize,
    pub depth: usize,
    /// Lloyd iterations of each k-means split.
    pub kmeans_iterations: usize,
    /// Views that vote for a query's class.
    pub top_views: usize,
    /// Seeds the views' sensor noise and the k-means.
    pub seed: u64,
    /// Also render each model lying on the other faces of its bounding box
    /// (turned 90° about x, and about z), where those rest poses differ.
    pub rest_poses: bool,
    /// Camera azimuths per elevation for those lying poses.
    pub rest_azimuths: usize,
    /// Weight of the colour histogram appended to each descriptor (the
    /// angular histograms weigh 1 each); 0: depth only, plain FPFH.
    pub colour: f32,
}

impl Default for VisionConfig {
    fn default() -> Self {
        VisionConfig {
            elevations_deg: vec![20.0, 35.0, 50.0, 65.0],
            azimuths: 16,
            distance: 0.75,
            downsample: 0.012,
            normal_radius: 0.03,
            feature_radius: 0.05,
            keypoint_voxel: 0.015,
            branching: 10,
            depth: 4,
            kmeans_iterations: 8,
            top_views: 3,
            seed: 7,
            rest_poses: true,
            rest_azimuths: 8,
            colour: 2.0,
        }
    }
}

impl VisionConfig {
    /// Check the settings; messages name `clutter.vision.FIELD`.
    pub fn validate(&self) -> Result<(), String> {
        use hypodagger::check;
        if self.elevations_deg.is_empty() || self.elevations_deg.len() > 32 {
            return Err(format!(
                "clutter.vision.elevations_deg has {} entries: give 1 to 32",
                self.elevations_deg.len()
            ));
        }
        for (i, e) in self.elevations_deg.iter().enumerate() {
            check::within(&format!("clutter.vision.elevations_deg[{i}]"), *e, 1.0, 89.0)?;
        }
        check::count("clutter.vision.azimuths", self.azimuths, 1, 360)?;
        check::count("clutter.vision.rest_azimuths", self.rest_azimuths, 1, 360)?;
        check::within("clutter.vision.distance", self.distance, 0.1, 5.0)?;
        check::within("clutter.vision.downsample", self.downsample, 1e-4, 0.1)?;
        check::within("clutter.vision.normal_radius", self.normal_radius, 1e-3, 0.5)?;
        check::within("clutter.vision.feature_radius", self.feature_radius, 1e-3, 0.5)?;
        check::within("clutter.vision.keypoint_voxel", self.keypoint_voxel, 1e-3, 0.5)?;
        check::count("clutter.vision.branching", self.branching, 2, 64)?;
        check::count("clutter.vision.depth", self.depth, 1, 6)?;
        check::product(
            "clutter.vision.branching ^ clutter.vision.depth",
            &vec![self.branching; self.depth],
            1 << 20,
        )?;
        check::count("clutter.vision.kmeans_iterations", self.kmeans_iterations, 1, 1000)?;
        check::count("clutter.vision.top_views", self.top_views, 1, 1000)?;
        check::within("clutter.vision.colour", self.colour, 0.0, 100.0)?;
        Ok(())
    }
}

/// One training view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub model: u32,
    /// Index into [`REST_POSES`].
    pub pose: u32,
    /// The camera's azimuth about the object, radians (0: the camera on the
    /// object's −z side, growing towards +x), and its elevation.
    pub azimuth: f32,
    pub elevation: f32,
}

/// The classifier: the views and the tree indexing them.
#[derive(Clone, Debug, PartialEq)]
pub struct Vpt {
    pub cfg: VisionConfig,
    /// Points closer than this to the table plane are table (perception's rule).
    pub min_height: f32,
    pub views: Vec<View>,
    pub tree: VocabTree,
    pub n_models: usize,
    /// Descriptors per view (for reports).
    pub descriptors: Vec<u32>,
}

/// The descriptors of a cloud and its colours seen from `viewpoint` (shared
/// by training views and queries).
pub fn describe(points: &[V3], colours: &[[f32; 3]], viewpoint: V3, cfg: &VisionConfig) -> Vec<Descriptor> {
    if points.len() < 3 {
        return Vec::new();
    }
    let raw: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    let (down, down_colours) = Cloud::downsample_coloured(&raw, colours, cfg.downsample);
    let cloud = Cloud::new(down);
    // One radius query per point serves the normals and the descriptors.
    let r = cfg.feature_radius.max(cfg.normal_radius);
    let nb: Vec<Vec<usize>> = cloud.points.iter().map(|&p| cloud.within(p, r)).collect();
    let normals = cloud.normals_from(&nb, cfg.normal_radius, viewpoint.to_array());
    let valid: Vec<bool> = normals.iter().map(Option::is_some).collect();
    let keys = cloud.keypoints(cfg.keypoint_voxel, &valid);
    let fr = cfg.feature_radius;
    // The colours of each keypoint's neighbours within the feature radius.
    let colour_of = |k: usize| -> [f32; fpfh::BINS] {
        let around = nb[k].iter().filter(|&&q| {
            let d = V3::from_array(cloud.points[q]) - V3::from_array(cloud.points[k]);
            d.length() <= fr
        });
        fpfh::colour_histogram(around.map(|&q| down_colours[q])).map(|x| x * cfg.colour)
    };
    let mut hist: Vec<Option<[f32; fpfh::BINS]>> = vec![None; cloud.points.len()];
    if cfg.colour > 0.0 {
        for &k in &keys {
            hist[k] = Some(colour_of(k));
        }
    }
    let known = if fr >= cfg.normal_radius {
        nb.into_iter().map(Some).collect()
    } else {
        vec![None; cloud.points.len()]
    };
    cloud
        .fpfh_with(&normals, &keys, fr, known)
        .into_iter()
        .map(|(k, mut d)| {
            if let Some(h) = hist[k] {
                d[fpfh::COLOUR_AT..].copy_from_slice(&h);
            }
            d
        })
        .collect()
}

/// The rest poses views are rendered in: as modelled, lying turned 90°
/// about x, standing turned 90° about z (the model's x axis vertical: no yaw).
pub fn rest_pose(i: u32) -> V3Quat {
    match i {
        0 => V3Quat::IDENTITY,
        1 => V3Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
        _ => V3Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
    }
}

/// The number of rest poses.
pub const REST_POSES: u32 = 3;

/// The rest poses of model `m` to render: those whose bounding extents
/// (height, and the horizontal pair) differ from an earlier one's by more
/// than a millimetre.
fn model_poses(model: &ObjectModel, rest: bool) -> Vec<u32> {
    let dims = |i: u32| {
        let a = model.shape().compute_aabb(&rapier3d::math::Pose::from_parts(V3::ZERO, rest_pose(i)));
        let (x, y, z) = (a.maxs.x - a.mins.x, a.maxs.y - a.mins.y, a.maxs.z - a.mins.z);
        (y, x.max(z), x.min(z))
    };
    let mut kept: Vec<u32> = vec![0];
    if rest {
        for i in 1..REST_POSES {
            let d = dims(i);
            let same = |k: &u32| {
                let e = dims(*k);
                (d.0 - e.0).abs() < 1e-3 && (d.1 - e.1).abs() < 1e-3 && (d.2 - e.2).abs() < 1e-3
            };
            if !kept.iter().any(same) {
                kept.push(i);
            }
        }
    }
    kept
}

/// The bearing from `object` to `camera` about the vertical, in the views'
/// azimuth convention.
fn bearing(object: V3, camera: V3) -> f32 {
    (camera.x - object.x).atan2(-(camera.z - object.z))
}

/// One rendered view: its points above the table, their colours, and the camera position.
pub struct ViewCloud {
    pub view: View,
    pub points: Vec<V3>,
    pub colours: Vec<[f32; 3]>,
    pub eye: V3,
}

/// Render model `m` alone on a table from every viewpoint of `cfg` (the
/// azimuths turned by `phase` of a step: 0 for the training views).
pub fn render_views(
    db: &ObjectDb,
    m: usize,
    camera: &CameraConfig,
    cfg: &VisionConfig,
    min_height: f32,
    phase: f32,
) -> Vec<ViewCloud> {
    let model: &ObjectModel = &db.models[m];
    let mut out = Vec::new();
    for pose in model_poses(model, cfg.rest_poses) {
        let rot = rest_pose(pose);
        let low = model.shape().compute_aabb(&rapier3d::math::Pose::from_parts(V3::ZERO, rot)).mins.y;
        let centre = V3::new(0.6, -low + 0.001, 0.6);
        let snap = Snapshot::single(m, centre, rot);
        let world = World::build(db, &snap, Workspace::table([1.2, 1.2]), &PhysicsConfig::default());
        let azimuths = if pose == 0 { cfg.azimuths } else { cfg.rest_azimuths };
        for (ei, &e) in cfg.elevations_deg.iter().enumerate() {
            for ai in 0..azimuths {
                let (el, az) =
                    (e.to_radians(), (ai as f32 + phase) / azimuths as f32 * std::f32::consts::TAU);
                let pos =
                    centre + V3::new(el.cos() * az.sin(), el.sin(), -el.cos() * az.cos()) * cfg.distance;
                let cam = Camera::new(CameraConfig {
                    position: pos.to_array(),
                    look_at: centre.to_array(),
                    ..camera.clone()
                })
                .expect("a training viewpoint looks at the table from above");
                let id = ((pose as usize * 100 + m) * 10_000 + ei * 1000 + ai) as u64;
                // The upright views keep the seeds they had before rest poses came.
                let id = if pose == 0 { (m * 10_000 + ei * 1000 + ai) as u64 } else { id };
                let seed = hypodagger::seed::derive(cfg.seed, "view", id);
                let img = cam.render(&world, seed).image;
                let (points, colours): (Vec<V3>, Vec<[f32; 3]>) = (0..img.depth.len())
                    .filter(|&i| img.depth[i].is_finite())
                    .map(|i| (cam.origin + cam.ray(i) * img.depth[i], img.colour[i]))
                    .filter(|(p, _)| p.y > min_height)
                    .unzip();
                let view = View { model: m as u32, pose, azimuth: az, elevation: el };
                out.push(ViewCloud { view, points, colours, eye: cam.origin });
            }
        }
    }
    out
}

impl Vpt {
    /// Build the view database of `db` seen by `camera`'s intrinsics and noise.
    pub fn build(db: &ObjectDb, camera: &CameraConfig, cfg: &VisionConfig, min_height: f32) -> Vpt {
        let mut views = Vec::new();
        let mut docs = Vec::new();
        for m in 0..db.models.len() {
            for v in render_views(db, m, camera, cfg, min_height, 0.0) {
                docs.push(describe(&v.points, &v.colours, v.eye, cfg));
                views.push(v.view);
            }
        }
        let shape =
            TreeShape { branching: cfg.branching, depth: cfg.depth, iterations: cfg.kmeans_iterations };
        let tree = VocabTree::build(&docs, shape, hypodagger::seed::derive(cfg.seed, "tree", 0));
        Vpt {
            cfg: cfg.clone(),
            min_height,
            views,
            tree,
            n_models: db.models.len(),
            descriptors: docs.iter().map(|d| d.len() as u32).collect(),
        }
    }

    /// The ranked views of a cloud's descriptors: (view, L1 distance), best first.
    pub fn rank(&self, descs: &[Descriptor]) -> Vec<(usize, f32)> {
        let s = self.tree.score(descs);
        let mut v: Vec<(usize, f32)> = s.into_iter().enumerate().collect();
        v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        v
    }

    /// Class, yaw and score of a cloud and its colours seen from
    /// `viewpoint`; `None` when it yields no descriptor.
    pub fn query(&self, points: &[V3], colours: &[[f32; 3]], viewpoint: V3) -> Option<Guess> {
        let descs = describe(points, colours, viewpoint, &self.cfg);
        if descs.is_empty() {
            return None;
        }
        let ranked = self.rank(&descs);
        let mut votes = vec![0f32; self.n_models];
        for &(v, d) in ranked.iter().take(self.cfg.top_views) {
            votes[self.views[v].model as usize] += 1.0 - d / 2.0;
        }
        let class = (0..votes.len()).max_by(|&a, &b| votes[a].total_cmp(&votes[b]).then(b.cmp(&a)))?;
        let &(best, d) = ranked.iter().find(|(v, _)| self.views[*v].model as usize == class)?;
        let n = points.len() as f32;
        let c = points.iter().fold(V3::ZERO, |a, p| a + *p) / n;
        let v = &self.views[best];
        // Standing on its x axis the model has no yaw (the x axis is vertical).
        let yaw = (v.pose != 2).then(|| wrap(v.azimuth - bearing(c, viewpoint)));
        Some(Guess { class, yaw, score: (1.0 - d / 2.0).clamp(0.0, 1.0) })
    }
}

/// An angle in (−π, π].
pub fn wrap(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    let x = (a + std::f32::consts::PI).rem_euclid(t) - std::f32::consts::PI;
    if x <= -std::f32::consts::PI {
        x + t
    } else {
        x
    }
}

impl Classify for Vpt {
    fn classify(&self, c: &Cluster) -> Guess {
        self.query(c.points, c.colours, c.viewpoint).unwrap_or(Guess { class: 0, yaw: None, score: 0.0 })
    }
}

// ---- the cache --------------------------------------------------------------

/// A classifier cache file's first bytes; [`CODE`] follows them.
pub const MAGIC: &[u8; 8] = b"HDVPT\x00\x00\x04";

/// What [`Vpt::cached`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CacheEvent {
    /// Found in this process's memory.
    Memory,
    /// Read from the file.
    Loaded(PathBuf),
    /// Built and written to the file.
    Built(PathBuf),
    /// The file was unreadable or corrupt: rebuilt and rewritten (the reason).
    Rebuilt(PathBuf, String),
}

/// The cache folder: `$HYPODAGGER_CACHE`, else `hypodagger-cache` in the
/// system's temporary folder.
pub fn cache_dir() -> PathBuf {
    std::env::var_os("HYPODAGGER_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("hypodagger-cache"))
}

/// The code the env's on-disk caches are computed by ([`cache_dir`]): a
/// hash of this crate's and the core crate's sources, the object models and
/// `Cargo.lock` (`envs/build.rs`). Every cache key names it, so a file that
/// another build wrote is never read as this build's.
pub const CODE: &str = env!("HYPODAGGER_ENV_SOURCES");

/// The key of a classifier: a hash of the code ([`CODE`]), the models, the
/// camera's intrinsics and noise, the settings and the height threshold.
pub fn cache_key(db: &ObjectDb, camera: &CameraConfig, cfg: &VisionConfig, min_height: f32) -> u64 {
    let text = format!(
        "{CODE}|{:?}|{}|{} {} {} {:?} {}|{:?}|{}",
        db.models,
        super::objects::SHAPES,
        camera.fov_deg,
        camera.width,
        camera.height,
        camera.noise,
        camera.colour_noise,
        cfg,
        min_height
    );
    hypodagger::io::fnv1a(text.as_bytes())
}

static MEMORY: Mutex<Vec<(u64, Arc<Vpt>)>> = Mutex::new(Vec::new());

impl Vpt {
    /// The classifier of these settings: from this process's memory, else
    /// from `dir/vpt-KEY.bin`, else built and written there atomically. A
    /// corrupt or unreadable file is rebuilt (the event says why); a cache
    /// that cannot be written is only a warning in the event, never an error.
    pub fn cached(
        dir: &Path,
        db: &ObjectDb,
        camera: &CameraConfig,
        cfg: &VisionConfig,
        min_height: f32,
    ) -> (Arc<Vpt>, CacheEvent) {
        let key = cache_key(db, camera, cfg, min_height);
        let mut mem = MEMORY.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((_, v)) = mem.iter().find(|(k, _)| *k == key) {
            return (v.clone(), CacheEvent::Memory);
        }
        let path = dir.join(format!("vpt-{key:016x}.bin"));
        let (vpt, event) = match std::fs::read(&path) {
            Ok(bytes) => match Vpt::from_bytes(&bytes, key, cfg) {
                Ok(v) => (v, CacheEvent::Loaded(path.clone())),
                Err(why) => (Vpt::build(db, camera, cfg, min_height), CacheEvent::Rebuilt(path.clone(), why)),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                (Vpt::build(db, camera, cfg, min_height), CacheEvent::Built(path.clone()))
            }
            Err(e) => {
                (Vpt::build(db, camera, cfg, min_height), CacheEvent::Rebuilt(path.clone(), e.to_string()))
            }
        };
        if !matches!(event, CacheEvent::Loaded(_)) {
            // A cache that cannot be written costs a rebuild next time, nothing else.
            let _ = hypodagger::io::write_atomic(&path, &vpt.to_bytes(key));
        }
        let vpt = Arc::new(vpt);
        mem.push((key, vpt.clone()));
        (vpt, event)
    }

    /// The classifier as bytes: magic, the code that wrote it ([`CODE`]:
    /// what `hypodagger vision --cache` reads), key, the views and the
    /// tree, and an FNV-1a checksum of all that.
    pub fn to_bytes(&self, key: u64) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(CODE.as_bytes());
        b.extend_from_slice(&key.to_le_bytes());
        let u = |b: &mut Vec<u8>, x: u32| b.extend_from_slice(&x.to_le_bytes());
        let f = |b: &mut Vec<u8>, x: f32| b.extend_from_slice(&x.to_le_bytes());
        f(&mut b, self.min_height);
        u(&mut b, self.n_models as u32);
        u(&mut b, self.views.len() as u32);
        for (v, &n) in self.views.iter().zip(&self.descriptors) {
            u(&mut b, v.model);
            u(&mut b, v.pose);
            f(&mut b, v.azimuth);
            f(&mut b, v.elevation);
            u(&mut b, n);
        }
        let t = &self.tree;
        u(&mut b, t.documents as u32);
        u(&mut b, t.nodes.len() as u32);
        for (i, n) in t.nodes.iter().enumerate() {
            n.centroid.iter().for_each(|&x| f(&mut b, x));
            u(&mut b, n.children.len() as u32);
            n.children.iter().for_each(|&c| u(&mut b, c));
            f(&mut b, t.weights[i]);
            u(&mut b, t.inverted[i].len() as u32);
            for &(d, w) in &t.inverted[i] {
                u(&mut b, d);
                f(&mut b, w);
            }
        }
        let sum = hypodagger::io::fnv1a(&b);
        b.extend_from_slice(&sum.to_le_bytes());
        b
    }

    /// Read [`Vpt::to_bytes`]'s output; any mismatch (magic, key, checksum,
    /// length, an index out of range) is an error saying what.
    pub fn from_bytes(bytes: &[u8], key: u64, cfg: &VisionConfig) -> Result<Vpt, String> {
        if bytes.len() < MAGIC.len() + CODE.len() + 16 || &bytes[..MAGIC.len()] != MAGIC {
            return Err("not a classifier cache file".into());
        }
        let (body, sum) = bytes.split_at(bytes.len() - 8);
        if hypodagger::io::fnv1a(body) != u64::from_le_bytes(sum.try_into().expect("8 bytes")) {
            return Err("checksum mismatch (a damaged file)".into());
        }
        if &body[MAGIC.len()..MAGIC.len() + CODE.len()] != CODE.as_bytes() {
            return Err("written by another build's code".into());
        }
        let mut r = Reader { b: body, at: MAGIC.len() + CODE.len() };
        if r.u64()? != key {
            return Err("made for other settings".into());
        }
        let min_height = r.f32()?;
        let n_models = r.u32()? as usize;
        let n_views = r.len(20)?;
        let (mut views, mut descriptors) = (Vec::with_capacity(n_views), Vec::with_capacity(n_views));
        for _ in 0..n_views {
            let model = r.u32()?;
            if model as usize >= n_models {
                return Err(format!("view of model {model}, but {n_models} models"));
            }
            let pose = r.u32()?;
            if pose >= REST_POSES {
                return Err(format!("view in rest pose {pose}, but {REST_POSES} poses"));
            }
            views.push(View { model, pose, azimuth: r.f32()?, elevation: r.f32()? });
            descriptors.push(r.u32()?);
        }
        let documents = r.u32()? as usize;
        if documents != n_views {
            return Err(format!("{documents} documents for {n_views} views"));
        }
        let n_nodes = r.len(4 * DIM + 12)?;
        let (mut nodes, mut weights, mut inverted) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..n_nodes {
            let mut centroid = [0f32; DIM];
            for x in centroid.iter_mut() {
                *x = r.f32()?;
            }
            let nc = r.len(4)?;
            let children = (0..nc).map(|_| r.u32()).collect::<Result<Vec<u32>, String>>()?;
            if children.iter().any(|&c| c as usize >= n_nodes) {
                return Err("a child index out of range".into());
            }
            nodes.push(vocab::Node { centroid, children });
            weights.push(r.f32()?);
            let ni = r.len(8)?;
            let mut inv = Vec::with_capacity(ni);
            for _ in 0..ni {
                let d = r.u32()?;
                if d as usize >= documents {
                    return Err("a document index out of range".into());
                }
                inv.push((d, r.f32()?));
            }
            inverted.push(inv);
        }
        if r.at != body.len() {
            return Err(format!("{} bytes left over", body.len() - r.at));
        }
        let tree = VocabTree { nodes, weights, inverted, documents };
        Ok(Vpt { cfg: cfg.clone(), min_height, views, tree, n_models, descriptors })
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let s = self.b.get(self.at..self.at + n).ok_or("the file ends early")?;
        self.at += n;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn f32(&mut self) -> Result<f32, String> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    /// A count of items at least `min_bytes` long each, checked against what is left.
    fn len(&mut self, min_bytes: usize) -> Result<usize, String> {
        let n = self.u32()? as usize;
        if n.saturating_mul(min_bytes) > self.b.len() - self.at {
            return Err(format!("a count of {n} does not fit in the file"));
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clutter::scene::Quat;

    fn camera() -> CameraConfig {
        CameraConfig::default()
    }

    fn classifier() -> Arc<Vpt> {
        let dir = std::env::temp_dir().join(format!("hd-vpt-test-{}", std::process::id()));
        let db = ObjectDb::default_db();
        Vpt::cached(&dir, &db, &camera(), &VisionConfig::default(), 0.0075).0
    }

    /// Every model from viewpoints the database does not hold: between its
    /// elevations and azimuths, nearer, other sensor noise. (The settings
    /// were chosen on other held-out views — elevations 27.5°, 42.5°, 57.5°
    /// at 0.85 m, half a step round — never on these.)
    #[test]
    fn recognises_held_out_unoccluded_views() {
        let db = ObjectDb::default_db();
        let vpt = classifier();
        let test = VisionConfig {
            elevations_deg: vec![22.5, 47.5, 62.5],
            distance: 0.65,
            seed: 98,
            ..vpt.cfg.clone()
        };
        let mut per = vec![(0usize, 0usize); db.models.len()];
        for (m, p) in per.iter_mut().enumerate() {
            for v in render_views(&db, m, &camera(), &test, vpt.min_height, 0.25) {
                p.1 += 1;
                p.0 += usize::from(vpt.query(&v.points, &v.colours, v.eye).map(|g| g.class) == Some(m));
            }
        }
        let (ok, n) = per.iter().fold((0, 0), |a, p| (a.0 + p.0, a.1 + p.1));
        // Measured: 888 of 888 at the defaults (192 x 144, colour histograms
        // in the descriptors, the lying poses included); on depth alone at
        // 128 x 96, 779 of 888 (88%), every model 62/96 (the juice box) or
        // better, the juice box and the tea box (two boxes of similar
        // proportions) the ones confused. The bounds leave a wide margin.
        assert!(ok * 100 >= n * 65, "recognised {ok} of {n}: {per:?}");
        assert!(per.iter().all(|p| p.0 * 100 >= p.1 * 30), "{per:?}");
    }

    #[test]
    fn estimates_the_yaw_of_a_turned_box() {
        let db = ObjectDb::default_db();
        let vpt = classifier();
        let m = db.index_of("cereal-box").unwrap();
        let (mut good, mut named) = (0, 0);
        let yaws: Vec<f32> = (0..12).map(|k| -3.0 + 0.5 * k as f32 + 0.1).collect();
        for &yaw in &yaws {
            let centre = V3::new(0.4, db.models[m].height() / 2.0, 0.35);
            let rot = Quat::from_axis_angle(V3::Y, yaw);
            let snap = Snapshot::single(m, centre, rot);
            let world = World::build(&db, &snap, Workspace::table([0.8, 0.6]), &PhysicsConfig::default());
            let cam = Camera::new(camera()).unwrap();
            let img = cam.render(&world, 5).image;
            let (pts, colours): (Vec<V3>, Vec<[f32; 3]>) = (0..img.depth.len())
                .filter(|&i| img.depth[i].is_finite())
                .map(|i| (cam.origin + cam.ray(i) * img.depth[i], img.colour[i]))
                .filter(|(p, _)| p.y > vpt.min_height)
                .unzip();
            let g = vpt.query(&pts, &colours, cam.origin).expect("a box in view has descriptors");
            assert!((snap.objects[0].yaw() - yaw).abs() < 1e-4, "the yaw convention of ObjState");
            if g.class != m {
                continue;
            }
            // A box looks the same turned by half a turn. A view of the box
            // standing on its side gives no yaw: counted as wrong.
            let err = g.yaw.map_or(f32::INFINITY, |y| wrap(2.0 * (y - yaw)).abs() / 2.0);
            good += usize::from(err < 0.35);
            named += 1;
        }
        // Measured (with the lying views in the database, depth only at
        // 128 x 96): 12 of 12 named the cereal box, 6 of them within 20° of
        // the yaw (mod 180°) and 4 matched to a view of it lying on its side
        // (no yaw), where chance would put 40/180 of the 12 (2.7) within 20°.
        // At the defaults now (192 x 144, colour): 11 named, 4 within 20°, at
        // the bound: colour does not tell a box's mirror-image views apart. Retrieval alone confuses a box's
        // mirror-image views; the paper refines the pose afterwards, which is
        // not done here. The bound asks for more than chance.
        assert!(named >= 8, "{named} of {} named the cereal box", yaws.len());
        assert!(good >= 4, "{good} of {named} yaws within 20°");
    }

    #[test]
    fn the_cache_roundtrips_and_a_damaged_file_is_rebuilt() {
        let dir = std::env::temp_dir().join(format!("hd-vpt-cache-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let db = ObjectDb::default_db();
        // Small settings so this test builds its own classifiers quickly.
        let cfg = VisionConfig { elevations_deg: vec![40.0], azimuths: 4, seed: 3, ..Default::default() };
        let built = Vpt::build(&db, &camera(), &cfg, 0.0075);
        let key = cache_key(&db, &camera(), &cfg, 0.0075);
        let bytes = built.to_bytes(key);
        assert_eq!(Vpt::from_bytes(&bytes, key, &cfg).unwrap(), built, "bytes roundtrip");
        assert_eq!(Vpt::build(&db, &camera(), &cfg, 0.0075), built, "the build is deterministic");
        assert!(Vpt::from_bytes(&bytes, key ^ 1, &cfg).unwrap_err().contains("other settings"));
        let mut bad = bytes.clone();
        bad[100] ^= 0xff;
        assert!(Vpt::from_bytes(&bad, key, &cfg).unwrap_err().contains("checksum"));
        // Stamped by another build's code (its checksum made right): refused.
        let mut other = bytes[..bytes.len() - 8].to_vec();
        other[MAGIC.len()] ^= 1;
        let sum = hypodagger::io::fnv1a(&other);
        other.extend_from_slice(&sum.to_le_bytes());
        assert!(Vpt::from_bytes(&other, key, &cfg).unwrap_err().contains("another build"));
        assert!(Vpt::from_bytes(&bytes[..50], key, &cfg).is_err());
        // On disk: a damaged file is rebuilt, then read back.
        let path = dir.join(format!("vpt-{key:016x}.bin"));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(&path, &bad).unwrap();
        let other = VisionConfig { seed: 3, ..cfg.clone() };
        let (v, e) = Vpt::cached(&dir, &db, &camera(), &other, 0.0075);
        assert!(matches!(e, CacheEvent::Rebuilt(_, ref why) if why.contains("checksum")), "{e:?}");
        assert_eq!(*v, built);
        assert_eq!(std::fs::read(&path).unwrap(), bytes, "rewritten whole");
        assert_eq!(Vpt::cached(&dir, &db, &camera(), &other, 0.0075).1, CacheEvent::Memory);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
