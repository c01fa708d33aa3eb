//! The clutter search environment.

use super::belief::{
    BeliefConfig, ClutterHypotheses, ClutterObservation, Disturbed, PlaneMaps, PoseGrid, TargetPose,
};
use super::calibration::Calibration;
use super::camera::{Camera, CameraConfig, Render};
use super::grasp::{self, GraspPlan, GraspView};
use super::objects::ObjectDb;
use super::perception::{Classify, Detection, Perceiver, Percept, PerceptionConfig, ShapeMatch};
use super::robot::{self, Executed, Primitive, RobotConfig};
use super::scene::{draw_layout, Layout, PhysicsConfig, SceneConfig, Snapshot, Workspace, World, V3};
use super::vision::{CacheEvent, VisionConfig, Vpt};
use hypodagger::seed::derive;
use hypodagger::{Env, EnvError, FailureReason, Observe, Outcome, Step};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The belief's `memory`: an action may move the target this much further
/// than the acted-on object's path and the two objects' sizes, metres (a
/// push's object meets others; the heap settles).
pub const DISTURBED_MARGIN: f32 = 0.03;

/// Everything about the clutter env (the `[clutter]` table of a config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterConfig {
    pub scene: SceneConfig,
    pub camera: CameraConfig,
    pub perception: PerceptionConfig,
    pub vision: VisionConfig,
    pub belief: BeliefConfig,
    pub robot: RobotConfig,
    pub physics: PhysicsConfig,
    /// Actions before the episode is truncated (retrievals count).
    pub max_actions: usize,
    /// When an episode succeeds.
    pub success: Success,
    /// The object database (TOML text); default: the embedded one.
    #[serde(skip)]
    pub objects: Option<String>,
}

impl Default for ClutterConfig {
    fn default() -> Self {
        ClutterConfig {
            scene: SceneConfig::default(),
            camera: CameraConfig::default(),
            perception: PerceptionConfig::default(),
            vision: VisionConfig::default(),
            belief: BeliefConfig::default(),
            robot: RobotConfig::default(),
            physics: PhysicsConfig::default(),
            max_actions: 10,
            success: Success::default(),
            objects: None,
        }
    }
}

impl ClutterConfig {
    /// The object database: [`ClutterConfig::objects`] or the embedded one.
    pub fn object_db(&self) -> Result<ObjectDb, String> {
        match &self.objects {
            Some(t) => ObjectDb::parse(t),
            None => Ok(ObjectDb::default_db()),
        }
    }

    /// The models clutter is drawn from.
    fn clutter_models(&self, db: &ObjectDb) -> Result<Vec<usize>, String> {
        let s = &self.scene;
        if s.clutter.is_empty() {
            let t = db.index_of(&s.target);
            return Ok((0..db.models.len()).filter(|&i| Some(i) != t).collect());
        }
        s.clutter
            .iter()
            .map(|n| {
                db.index_of(n)
                    .ok_or_else(|| format!("clutter.scene.clutter: {n:?} is not in the object database"))
            })
            .collect()
    }

    /// Check every setting against itself and the object database; the
    /// message names the field (`clutter.SECTION.FIELD`) and its value.
    /// Counts that size memory or time (objects, pixels, hypothesis poses,
    /// physics steps) have upper bounds.
    pub fn validate_with(&self, db: &ObjectDb) -> Result<(), String> {
        use hypodagger::check::{self, limits};
        let s = &self.scene;
        for (i, v) in s.table.iter().enumerate() {
            check::within(&format!("clutter.scene.table[{i}]"), *v, 0.05, 10.0)
                .map_err(|e| format!("{e} (metres)"))?;
        }
        check::count("clutter.scene.objects", s.objects.hi(), 0, 200)?;
        if s.objects.lo() > s.objects.hi() {
            return Err(format!("clutter.scene.objects = {}: the range is empty (lo > hi)", s.objects));
        }
        check::within("clutter.scene.walls", s.walls, 0.0, 1.0).map_err(|e| format!("{e} (metres)"))?;
        check::within("clutter.scene.heap_radius", s.heap_radius, 0.01, 10.0)
            .map_err(|e| format!("{e} (metres)"))?;
        check::count("clutter.scene.placement_tries", s.placement_tries, 1, 100_000)?;
        check::non_negative("clutter.scene.margin", s.margin)?;
        let target = db
            .index_of(&s.target)
            .ok_or_else(|| format!("clutter.scene.target = {:?} is not in the object database", s.target))?;
        let clutter = self.clutter_models(db)?;
        if clutter.is_empty() && s.objects.hi() > 0 {
            return Err("clutter.scene.clutter: no clutter models to draw from".into());
        }
        // Every model is placed as a circle at least `margin` from the edges.
        let side = s.table[0].min(s.table[1]);
        for &m in std::iter::once(&target).chain(&clutter) {
            let r = db.models[m].radius();
            if 2.0 * (r + s.margin) >= side {
                return Err(format!(
                    "clutter.scene.margin = {}: {:?} (radius {r} m) with that margin on each side does not fit on the {} x {} m table",
                    s.margin, db.models[m].name, s.table[0], s.table[1]
                ));
            }
        }
        let area: f32 =
            clutter.iter().map(|&m| std::f32::consts::PI * db.models[m].radius().powi(2)).sum::<f32>()
                / clutter.len().max(1) as f32;
        // Spread objects stand apart; a heap may stack them (and rejects layouts that spill off).
        if s.layout == Layout::Spread && area * s.objects.hi() as f32 > 0.6 * s.table[0] * s.table[1] {
            return Err(format!(
                "clutter.scene.objects = {}: that many objects do not fit on a {} x {} table",
                s.objects, s.table[0], s.table[1]
            ));
        }
        check::count("clutter.max_actions", self.max_actions, 1, 1000)?;
        let c = &self.camera;
        for (i, v) in c.position.iter().chain(&c.look_at).enumerate() {
            let name = if i < 3 {
                format!("clutter.camera.position[{i}]")
            } else {
                format!("clutter.camera.look_at[{}]", i - 3)
            };
            check::within(&name, *v, -100.0, 100.0)?;
        }
        check::count("clutter.camera.width", c.width, 1, 4096)?;
        check::count("clutter.camera.height", c.height, 1, 4096)?;
        check::product("clutter.camera.width x clutter.camera.height", &[c.width, c.height], limits::PIXELS)?;
        check::within("clutter.camera.max_range", c.max_range, 0.01, 100.0)?;
        check::within("clutter.camera.colour_noise", c.colour_noise, 0.0, 1.0)?;
        let camera = Camera::new(c.clone()).map_err(|e| format!("clutter.{e}"))?;
        if camera.project(V3::new(s.table[0] / 2.0, 0.0, s.table[1] / 2.0)).is_none() {
            return Err("clutter.camera does not see the centre of the table".into());
        }
        let p = &self.perception;
        check::within("clutter.perception.plane_threshold", p.plane_threshold, 1e-5, 0.1)?;
        check::count("clutter.perception.ransac_iterations", p.ransac_iterations, 1, 100_000)?;
        check::within("clutter.perception.table_band", p.table_band, 1e-3, 10.0)?;
        check::within("clutter.perception.cluster_radius", p.cluster_radius, 1e-4, 1.0)?;
        check::count("clutter.perception.min_cluster_points", p.min_cluster_points, 1, limits::PIXELS)?;
        check::count("clutter.perception.min_target_points", p.min_target_points, 1, limits::PIXELS)?;
        check::within("clutter.perception.declare_tolerance", p.declare_tolerance, 1e-3, 1.0)?;
        check::within("clutter.perception.declare_yaw_tolerance", p.declare_yaw_tolerance, 0.0, 90.0)
            .map_err(|e| format!("{e} (degrees)"))?;
        check::within("clutter.perception.size_margin", p.size_margin, 0.0, 1.0)?;
        check::within("clutter.perception.crop_margin", p.crop_margin, 0.0, (side / 4.0).into())
            .map_err(|e| format!("{e} (metres)"))?;
        if !["convex", "euclidean"].contains(&p.segmentation.as_str()) {
            return Err(format!(
                "clutter.perception.segmentation = {:?}: known: convex, euclidean",
                p.segmentation
            ));
        }
        check::within("clutter.perception.neighbour_gap", p.neighbour_gap, 1e-4, 1.0)?;
        check::within("clutter.perception.colour_gap", p.colour_gap, 0.0, 2.0)?;
        check::within("clutter.perception.smooth_angle", p.smooth_angle, 0.0, 90.0)
            .map_err(|e| format!("{e} (degrees)"))?;
        check::count("clutter.perception.normal_window", p.normal_window, 1, 10)?;
        if !["table", "cluster", "box"].contains(&p.size_rule.as_str()) {
            return Err(format!(
                "clutter.perception.size_rule = {:?}: known: table, cluster, box",
                p.size_rule
            ));
        }
        check::within("clutter.perception.appearance_tolerance", p.appearance_tolerance, 0.0, 1.0)?;
        check::count("clutter.perception.icp.iterations", p.icp.iterations, 1, 1000)?;
        for (name, v) in [("reject", p.icp.reject), ("free_space", p.icp.free_space)] {
            check::within(&format!("clutter.perception.icp.{name}"), v, 1e-4, 0.1)
                .map_err(|e| format!("{e} (metres)"))?;
        }
        if !["vpt", "shape"].contains(&p.classifier.as_str()) {
            return Err(format!("clutter.perception.classifier = {:?}: known: vpt, shape", p.classifier));
        }
        self.camera.noise.validate()?;
        self.vision.validate()?;
        let b = &self.belief;
        check::within("clutter.belief.cell", b.cell, 1e-3, side.into())?;
        check::count("clutter.belief.yaw_bins", b.yaw_bins, 1, 360)?;
        check::within("clutter.belief.visibility_margin", b.visibility_margin, 0.0, 1.0)?;
        check::within("clutter.belief.confidence", b.confidence, 0.0, 1.0)?;
        check::within("clutter.belief.drift", b.drift, 0.0, 1.0).map_err(|e| format!("{e} (metres)"))?;
        check::count("clutter.belief.calibration_scenes", b.calibration_scenes, 0, 100_000)?;
        check::count("clutter.belief.calibration_candidates", b.calibration_candidates, 0, 100_000)?;
        let cells = |len: f32| (len / b.cell).round() as usize;
        check::product(
            "hypothesis poses (table / clutter.belief.cell, twice, x clutter.belief.yaw_bins)",
            &[cells(s.table[0]), cells(s.table[1]), b.yaw_bins],
            limits::POSES,
        )?;
        let r = &self.robot;
        for (i, v) in r.bases.iter().flatten().enumerate() {
            check::within(&format!("clutter.robot.bases[{}][{}]", i / 2, i % 2), *v, -10.0, 10.0)?;
        }
        for (i, l) in r.links.iter().enumerate() {
            check::within(&format!("clutter.robot.links[{i}]"), *l, 0.01, 10.0)
                .map_err(|e| format!("{e} (metres)"))?;
        }
        for (name, range) in [("shoulder_deg", r.shoulder_deg), ("elbow_deg", r.elbow_deg)] {
            for (i, a) in range.iter().enumerate() {
                check::within(&format!("clutter.robot.{name}[{i}]"), *a, -180.0, 180.0)
                    .map_err(|e| format!("{e} (degrees)"))?;
            }
            if range[0] >= range[1] {
                return Err(format!("clutter.robot.{name} = {range:?}: the range is empty (lo >= hi)"));
            }
        }
        check::within("clutter.robot.gripper_width", r.gripper_width, 0.001, 1.0)?;
        check::within("clutter.robot.push_distance", r.push_distance, 0.001, 1.0)?;
        check::within("clutter.robot.finger_radius", r.finger_radius, 0.001, 0.1)?;
        check::within("clutter.robot.push_speed", r.push_speed, 0.01, 10.0)?;
        check::within("clutter.robot.grip_force", r.grip_force, 0.01, 1000.0)
            .map_err(|e| format!("{e} (newtons)"))?;
        for (i, v) in r.finger_size.iter().enumerate() {
            check::within(&format!("clutter.robot.finger_size[{i}]"), *v, 0.001, 0.5)?;
        }
        check::within("clutter.robot.finger_friction", r.finger_friction, 0.0, 10.0)?;
        check::within("clutter.robot.grasp_depth", r.grasp_depth, 0.0, 0.5)?;
        check::within("clutter.robot.lift_height", r.lift_height, 0.01, 1.0)?;
        let ph = &self.physics;
        check::within("clutter.physics.dt", ph.dt, 1e-4, 0.1)?;
        check::count("clutter.physics.settle_steps", ph.settle_steps, 1, 100_000)?;
        check::within("clutter.physics.friction", ph.friction, 0.0, 10.0)?;
        Ok(())
    }
}

/// When a clutter episode succeeds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Success {
    /// The target in hand: once perception is confident it sees the target,
    /// the robot grasps the declared cluster (the planned grasp, by the first
    /// arm that reaches it; a retrieval, counted as an action) and carries
    /// it out of the workspace. Success when the target is carried out, by
    /// a retrieval or by any pick; another object carried out by a retrieval
    /// is a wrong target; a retrieval that holds nothing leaves the episode
    /// going (the next confident step tries again).
    #[default]
    Retrieve,
    /// The weaker option: declaring is enough, when most of the declared
    /// cluster's pixels are the target (by the simulator's segmentation), its
    /// centre is within `perception.declare_tolerance` of the target's and its
    /// yaw within `perception.declare_yaw_tolerance` (modulo a half turn).
    /// A picked target is lost.
    Declare,
}

/// An action: a primitive on a detected object, by one arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ClutterAction {
    /// Index of the detection in the current state.
    pub detection: usize,
    pub primitive: Primitive,
    /// 0 left, 1 right.
    pub arm: u8,
}

/// What the agent sees.
#[derive(Clone, Debug)]
pub struct ClutterState {
    /// The depth image (distances only; no ground truth).
    pub depth: Vec<f32>,
    pub width: usize,
    pub height: usize,
    pub percept: Percept,
    pub hypotheses: ClutterHypotheses,
    /// Where the last action acted (x, z).
    pub last: Option<(f32, f32)>,
    /// The last action's push, if it was one: where it should have left the
    /// object it pushed (its detection's centre moved `push_distance` on;
    /// the robot's own plan, nothing observed) and its direction (0..4).
    pub last_push: Option<(f32, f32, u8)>,
    /// Every feasible action now.
    pub feasible: Vec<ClutterAction>,
    /// Per detection, the top grasp planned on its cluster from perception
    /// ([`super::grasp::plan`]), or why there is none.
    pub grasps: Vec<Result<GraspPlan, String>>,
}

/// The hidden part.
#[derive(Clone, Debug)]
pub struct ClutterTruth {
    pub snapshot: Snapshot,
    /// The object each pixel sees (-1: table, floor or nothing).
    pub hit: Vec<i32>,
    /// Pixels of the target the camera sees.
    pub target_pixels: usize,
    /// Objects (not discarded) below the table top or off it.
    pub fallen: Vec<usize>,
    /// Layouts drawn (and settled) for this episode's scene, the kept one included.
    pub draws: usize,
}

/// The clutter env.
pub struct Clutter {
    pub cfg: ClutterConfig,
    pub db: ObjectDb,
    pub camera: Camera,
    pub target_model: usize,
    /// Names the clusters perception finds.
    pub classifier: Arc<dyn Classify>,
    /// How far its target answers can be trusted (the belief's observation model).
    pub calibration: Arc<Calibration>,
    clutter_models: Vec<usize>,
    grid: PoseGrid,
    state: ClutterState,
    truth: ClutterTruth,
    episode_seed: u64,
    actions: usize,
    outcome: Option<Outcome>,
    last_exec: Option<Executed>,
    /// The retrieval after the last action (or at the reset), if there was one.
    last_retrieval: Option<Executed>,
    /// Picks tried and failed in this episode (retrievals included).
    grasps: (usize, usize),
    /// Retrievals in this episode: tried; refused (a confident declaration
    /// with no feasible pick: no plan, or out of reach); tried and nothing
    /// carried out.
    retrievals: usize,
    retrievals_refused: usize,
    retrievals_empty: usize,
    /// Steps whose belief memory ruled out every pose still hidden, and fell back (`belief.memory`).
    forgot: usize,
    /// Pushes a retrieval made to singulate a target it had no grasp on.
    singulations: usize,
    /// The singulating push after the last action (or at the reset), if there was one.
    last_singulation: Option<ClutterAction>,
}

impl Clutter {
    /// Build (validating every setting, [`ClutterConfig::validate_with`]),
    /// with the classifier and its calibration from their caches (built or
    /// measured on a miss), and reset to seed 0.
    pub fn new(cfg: ClutterConfig) -> Result<Clutter, EnvError> {
        let db = cfg.object_db().map_err(EnvError::Config)?;
        cfg.validate_with(&db).map_err(EnvError::Config)?;
        let classifier = classifier(&cfg, &db);
        let dir = super::vision::cache_dir();
        let (calibration, event) = Calibration::cached(&dir, &cfg, classifier.clone())?;
        if let CacheEvent::Rebuilt(path, why) = event {
            eprintln!("warning: calibration cache {}: {why}; measured it again", path.display());
        }
        Clutter::with_parts(cfg, classifier, calibration)
    }

    /// Check `cfg` as [`Clutter::new`] would, without building its
    /// classifier or measuring its calibration (minutes for settings not yet
    /// cached, and neither can fail on settings that pass): every setting,
    /// and that its first scene can be drawn (with the shape classifier).
    pub fn check(cfg: &ClutterConfig) -> Result<(), EnvError> {
        // `with_parts` validates every setting.
        let shape: Arc<dyn Classify> = Arc::new(ShapeMatch(cfg.object_db().map_err(EnvError::Config)?));
        Clutter::with_parts(cfg.clone(), shape, Arc::new(Calibration::uninformed())).map(|_| ())
    }

    /// Build with a given classifier and calibration, and reset to seed 0.
    pub fn with_parts(
        cfg: ClutterConfig,
        classifier: Arc<dyn Classify>,
        calibration: Arc<Calibration>,
    ) -> Result<Clutter, EnvError> {
        let bad = |m: String| EnvError::Config(m);
        let db = cfg.object_db().map_err(bad)?;
        cfg.validate_with(&db).map_err(bad)?;
        let s = &cfg.scene;
        let target_model = db.index_of(&s.target).expect("validated target");
        let size = db.models[target_model].box_size();
        let clutter_models = cfg.clutter_models(&db).expect("validated clutter models");
        let camera = Camera::new(cfg.camera.clone()).map_err(|e| bad(format!("clutter.{e}")))?;
        let grid =
            PoseGrid::new(cfg.belief.clone(), s.table, size).map_err(|e| bad(format!("clutter.{e}")))?;
        let empty = Snapshot { objects: Vec::new(), target: 0 };
        let mut env = Clutter {
            state: ClutterState {
                depth: Vec::new(),
                width: camera.cfg.width,
                height: camera.cfg.height,
                percept: Percept::default(),
                hypotheses: ClutterHypotheses::new(grid.clone()),
                last: None,
                last_push: None,
                feasible: Vec::new(),
                grasps: Vec::new(),
            },
            truth: ClutterTruth {
                snapshot: empty,
                hit: Vec::new(),
                target_pixels: 0,
                fallen: Vec::new(),
                draws: 0,
            },
            cfg,
            db,
            camera,
            target_model,
            classifier,
            calibration,
            clutter_models,
            grid,
            episode_seed: 0,
            actions: 0,
            outcome: None,
            last_exec: None,
            last_retrieval: None,
            grasps: (0, 0),
            retrievals: 0,
            retrievals_refused: 0,
            retrievals_empty: 0,
            singulations: 0,
            last_singulation: None,
            forgot: 0,
        };
        env.try_reset(0)?;
        Ok(env)
    }

    /// Draw a scene from `seed`: [`Clutter::try_reset_with`] with the same seed for both.
    pub fn try_reset(&mut self, seed: u64) -> Result<(), EnvError> {
        self.try_reset_with(seed, seed)
    }

    /// Draw the target's placement from `placement` and the clutter layout
    /// from `layout`, settle it and observe it. Objects the physics threw
    /// off the table are cleared away. Whole layouts are redrawn (rejection
    /// sampling) while the target ends off the table, fewer than the least
    /// clutter count stays on it, or, if the config asks, the camera sees any
    /// of the target; after half the tries the placement is redrawn too.
    /// [`ClutterTruth::draws`] counts the layouts drawn.
    pub fn try_reset_with(&mut self, placement: u64, layout: u64) -> Result<(), EnvError> {
        let seed = derive(placement, "episode", layout);
        let s = self.cfg.scene.clone();
        let tries = s.placement_tries.max(1);
        for attempt in 0..tries {
            let t_attempt = if attempt < tries / 2 { 0 } else { attempt as u64 };
            let mut trng = StdRng::seed_from_u64(derive(placement, "target", t_attempt));
            let mut rng = StdRng::seed_from_u64(derive(layout, "layout", attempt as u64));
            let clutter = &self.clutter_models;
            let Some(snap) = draw_layout(&self.db, &s, self.target_model, clutter, &mut trng, &mut rng)
            else {
                continue;
            };
            let mut w = World::build(&self.db, &snap, s.workspace(), &self.cfg.physics);
            w.settle(self.cfg.physics.settle_steps);
            let snap = w.snapshot(&snap);
            // Objects that fell off the table are cleared away; a layout whose target fell, or
            // that kept fewer clutter objects than the config's least, is redrawn.
            let on = snap.objects.iter().filter(|o| self.on_table(o.translation)).count();
            if !self.on_table(snap.objects[snap.target].translation) || on < s.objects.lo() + 1 {
                continue;
            }
            let (snap, w) = if snap.objects.iter().all(|o| self.on_table(o.translation)) {
                (snap, w)
            } else {
                let target = snap.target;
                let keep: Vec<usize> =
                    (0..snap.objects.len()).filter(|&i| self.on_table(snap.objects[i].translation)).collect();
                let kept = Snapshot {
                    target: keep.iter().position(|&i| i == target).expect("the target is kept"),
                    objects: keep.iter().map(|&i| snap.objects[i]).collect(),
                };
                let w = World::build(&self.db, &kept, s.workspace(), &self.cfg.physics);
                (kept, w)
            };
            let img = self.camera.render(&w, derive(seed, "depth", 0));
            let tp = img.hit.iter().filter(|&&h| h == snap.target as i32).count();
            if s.require_hidden && tp > 0 {
                continue;
            }
            self.truth.draws = attempt + 1;
            self.episode_seed = seed;
            self.actions = 0;
            self.outcome = None;
            self.last_exec = None;
            self.last_retrieval = None;
            self.grasps = (0, 0);
            self.retrievals = 0;
            self.retrievals_refused = 0;
            self.retrievals_empty = 0;
            self.singulations = 0;
            self.last_singulation = None;
            self.state.last = None;
            self.state.last_push = None;
            self.forgot = 0;
            self.state.hypotheses.forget();
            self.observe(snap, img);
            // Confident from the start (with `require_hidden`, wrongly): declared or retrieved.
            self.outcome = self.judge();
            return Ok(());
        }
        Err(EnvError::Config(format!(
            "clutter.scene: no layout of {} objects{} found in {} tries; use fewer objects, a larger table or more tries",
            s.objects,
            if s.require_hidden { " hiding the target" } else { "" },
            s.placement_tries
        )))
    }

    /// Whether declaring detection `i` names the target, as
    /// [`Success::Declare`] judges it: most of its cluster's pixels are the
    /// target's, its centre within `declare_tolerance` and its yaw within
    /// `declare_yaw_tolerance` of the target's.
    pub fn names_target(&self, i: usize) -> bool {
        names_target(&self.cfg, &self.state.percept, i, &self.truth.hit, &self.truth.snapshot)
    }

    /// The outcome after an observation (of a reset or an agent's action):
    /// the target carried out or lost,
    /// a declaration judged, or — under [`Success::Retrieve`] — once
    /// perception is confident, a retrieval (which may end the episode);
    /// `None` while the episode goes on (the budget is the caller's).
    fn judge(&mut self) -> Option<Outcome> {
        self.judge_singulating(self.cfg.robot.singulate)
    }

    /// [`Clutter::judge`]; `singulate`: a confident declaration with no
    /// grasp on it may push the target once ([`Clutter::singulation`], an
    /// action) and be judged again.
    fn judge_singulating(&mut self, singulate: bool) -> Option<Outcome> {
        let target = self.truth.snapshot.objects[self.truth.snapshot.target];
        let retrieve = self.cfg.success == Success::Retrieve;
        if target.discarded {
            // Picked and carried out: in hand (retrieve), or lost (declare).
            return Some(if retrieve {
                Outcome::Success
            } else {
                Outcome::Failure(FailureReason::TargetLost)
            });
        }
        if !self.on_table(target.translation) {
            return Some(Outcome::Failure(FailureReason::TargetLost));
        }
        if !self.state.hypotheses.recognised {
            return None;
        }
        let declared = self.calibration.declared(&self.state.percept, self.cfg.belief.confidence)?;
        if !retrieve {
            return Some(if self.names_target(declared) {
                Outcome::Success
            } else {
                Outcome::Failure(FailureReason::WrongTarget)
            });
        }
        if self.actions >= self.cfg.max_actions {
            return None;
        }
        let Some(arm) = (0..2u8).find(|&arm| {
            self.infeasible(&ClutterAction { detection: declared, primitive: Primitive::Pick, arm }).is_none()
        }) else {
            if let Some(push) = singulate.then(|| self.singulation(declared)).flatten() {
                self.singulations += 1;
                self.last_singulation = Some(push);
                self.act(&push);
                return self.judge_singulating(false);
            }
            self.retrievals_refused += 1;
            return None;
        };
        let a = ClutterAction { detection: declared, primitive: Primitive::Pick, arm };
        let exec = self.act(&a);
        self.retrievals += 1;
        let carried_out = exec.grasp == Some(robot::Grasp::Held);
        self.retrievals_empty += usize::from(!carried_out);
        self.last_retrieval = Some(exec);
        let target = self.truth.snapshot.objects[self.truth.snapshot.target];
        if target.discarded {
            Some(Outcome::Success)
        } else if !self.on_table(target.translation) {
            Some(Outcome::Failure(FailureReason::TargetLost))
        } else if carried_out {
            Some(Outcome::Failure(FailureReason::WrongTarget))
        } else {
            None
        }
    }

    /// The push that singulates detection `d` (a target declared with no
    /// grasp on it), by an arm that can make it ([`grasp::singulation`] on
    /// the agent's own maps; no push past the workspace's edge).
    fn singulation(&self, d: usize) -> Option<ClutterAction> {
        let p = &self.state.percept;
        let det = &p.detections[d];
        let pushes: Vec<((f32, f32), ClutterAction)> = Primitive::ALL
            .into_iter()
            .filter_map(|primitive| {
                let dir = primitive.direction()?;
                let arm = (0..2u8).find(|&arm| self.infeasible_on(det, primitive, arm).is_none())?;
                Some((dir, ClutterAction { detection: d, primitive, arm }))
            })
            .collect();
        let footprint = self.db.models[self.target_model].footprint();
        let view =
            GraspView::of(p, d, &self.state.hypotheses.maps, self.grid.cfg.cell, self.workspace(), footprint);
        grasp::singulation(&view, (det.x, det.z), det.extent.0 / 2.0, self.cfg.robot.push_distance, &pushes)
    }

    /// What this env's perception is given besides the image.
    pub fn perceiver(&self) -> Perceiver<'_> {
        Perceiver {
            camera: &self.camera,
            db: &self.db,
            classifier: self.classifier.as_ref(),
            target_model: self.target_model,
            cfg: &self.cfg.perception,
            workspace: self.workspace(),
        }
    }

    /// Perception on a depth image of this env's camera (seeded RANSAC).
    pub fn perceive(&self, img: &super::camera::RgbdImage, seed: u64) -> Percept {
        self.perceiver().perceive(img, seed)
    }

    /// The class of detection `d` of `percept` (seen by this env's camera),
    /// named on demand where perception left it unnamed ([`Percept::name`]):
    /// for traces, renders and evaluation.
    pub fn class_of(&self, percept: &Percept, d: usize) -> usize {
        percept.name(d, self.classifier.as_ref(), self.camera.origin)
    }

    /// [`Clutter::class_of`]'s model name.
    pub fn class_name(&self, percept: &Percept, d: usize) -> &str {
        &self.db.models[self.class_of(percept, d)].name
    }

    /// Execute `a` (feasible) in the physics, count it (an action; a grasp,
    /// and a failed one unless it carried something out), and observe the
    /// scene after it. The agents' steps and the retrievals both act so.
    fn act(&mut self, a: &ClutterAction) -> Executed {
        let d = &self.state.percept.detections[a.detection];
        let at = (d.x, d.z);
        let disturbed = self.disturbed(a);
        let (snap, w, exec) = self.simulate(a);
        self.actions += 1;
        if let Some(g) = exec.grasp {
            self.grasps.0 += 1;
            self.grasps.1 += usize::from(g != robot::Grasp::Held);
        }
        let img = self.camera.render(&w, derive(self.episode_seed, "depth", self.actions as u64));
        self.state.hypotheses.carry(&[disturbed]);
        self.observe(snap, img);
        self.forgot += usize::from(self.state.hypotheses.forgot);
        self.state.last = Some(at);
        self.state.last_push = match a.primitive {
            Primitive::Push(k) => {
                let (dx, dz) = a.primitive.direction().expect("a push has a direction");
                let on = self.cfg.robot.push_distance;
                Some((at.0 + dx * on, at.1 + dz * on, k))
            }
            Primitive::Pick => None,
        };
        exec
    }

    /// Where action `a` may move the target, from the robot's own plan
    /// (the belief's `memory`): within [`DISTURBED_MARGIN`] plus the
    /// target's and the object's half diagonals of the object's path — its
    /// place for a pick, from there to `push_distance` on for a push (what a
    /// push meets is pushed ahead of it).
    pub fn disturbed(&self, a: &ClutterAction) -> Disturbed {
        let d = &self.state.percept.detections[a.detection];
        let size = self.grid.size;
        let r = d.extent.0.hypot(d.extent.1) / 2.0 + size[0].hypot(size[1]) / 2.0 + DISTURBED_MARGIN;
        let b = match a.primitive.direction() {
            Some((dx, dz)) => {
                (d.x + dx * self.cfg.robot.push_distance, d.z + dz * self.cfg.robot.push_distance)
            }
            None => (d.x, d.z),
        };
        Disturbed { a: (d.x, d.z), b, r }
    }

    /// The workspace (the table and the bin's walls).
    pub fn workspace(&self) -> Workspace {
        self.cfg.scene.workspace()
    }

    fn observe(&mut self, snap: Snapshot, r: Render) {
        let step_seed = derive(self.episode_seed, "perceive", self.actions as u64);
        let Render { image: img, hit } = r;
        let percept = self.perceive(&img, step_seed);
        let declare = self.calibration.declared(&percept, self.cfg.belief.confidence);
        let candidates = self.calibration.weighted(&percept);
        let obs =
            ClutterObservation { image: &img, camera: &self.camera, percept: &percept, declare, candidates };
        self.state.hypotheses.observe(&obs);
        let fallen = snap
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| !o.discarded && !self.on_table(o.translation))
            .map(|(i, _)| i)
            .collect();
        self.truth.target_pixels = hit.iter().filter(|&&h| h == snap.target as i32).count();
        self.truth.hit = hit;
        self.truth.fallen = fallen;
        self.truth.snapshot = snap;
        self.state.depth = img.depth;
        self.state.grasps = self.plan_grasps(&percept, &self.state.hypotheses.maps);
        self.state.percept = percept;
        self.state.feasible = self.feasible_actions();
    }

    /// A top grasp planned on every detection of `percept` with the agent's
    /// `maps` ([`grasp::plan`]), or why there is none: what each step does.
    pub fn plan_grasps(&self, percept: &Percept, maps: &PlaneMaps) -> Vec<Result<GraspPlan, String>> {
        let (cell, footprint) = (self.grid.cfg.cell, self.db.models[self.target_model].footprint());
        (0..percept.detections.len())
            .map(|i| {
                grasp::plan(
                    &GraspView::of(percept, i, maps, cell, self.workspace(), footprint),
                    &self.cfg.robot,
                )
            })
            .collect()
    }

    fn on_table(&self, p: [f32; 3]) -> bool {
        self.workspace().contains(p)
    }

    /// Why `a` cannot be executed now, if it cannot: [`Clutter::infeasible_on`],
    /// and for a pick, no grasp planned on the cluster.
    pub fn infeasible(&self, a: &ClutterAction) -> Option<String> {
        let d = self.state.percept.detections.get(a.detection)?;
        if a.primitive == Primitive::Pick {
            match self.state.grasps.get(a.detection) {
                Some(Ok(g)) => return self.out_of_reach(a.arm, g.x, g.z, "the grasp at"),
                Some(Err(why)) => return Some(format!("no grasp: {why}")),
                None => return Some("no grasp planned".into()),
            }
        }
        self.infeasible_on(d, a.primitive, a.arm)
    }

    /// Why `primitive` by `arm` on an object seen at `d` cannot be executed,
    /// if it cannot: out of the arm's reach, or a push that would drive the
    /// object past the workspace's edge. From the detection and the robot's
    /// own geometry only.
    pub fn infeasible_on(&self, d: &Detection, primitive: Primitive, arm: u8) -> Option<String> {
        match primitive {
            Primitive::Pick => self.out_of_reach(arm, d.x, d.z, "object at"),
            Primitive::Push(_) => {
                let (dx, dz) = primitive.direction().expect("a push has a direction");
                let back = d.extent.0 / 2.0 + 0.04;
                if let Some(why) = self.out_of_reach(arm, d.x - dx * back, d.z - dz * back, "push start") {
                    return Some(why);
                }
                // The object's leading side, pushed `push_distance` on: past the
                // table's edge it would fall off (or, in a bin, be crushed into its wall).
                let lead = d.extent.0 / 2.0 + self.cfg.robot.push_distance;
                let (ex, ez) = (d.x + dx * lead, d.z + dz * lead);
                if !self.workspace().inside(ex, ez, 0.0) {
                    return Some(format!(
                        "the push would drive the object to ({ex:.2}, {ez:.2}), past the table's edge"
                    ));
                }
                None
            }
        }
    }

    /// Why arm `arm` cannot reach table point (x, z) (`what` names it), if it cannot.
    fn out_of_reach(&self, arm: u8, x: f32, z: f32, what: &str) -> Option<String> {
        self.cfg.robot.out_of_reach(arm, x, z, what)
    }

    fn feasible_actions(&self) -> Vec<ClutterAction> {
        let mut v = Vec::new();
        for detection in 0..self.state.percept.detections.len() {
            for primitive in Primitive::ALL {
                for arm in 0..2u8 {
                    let a = ClutterAction { detection, primitive, arm };
                    if self.infeasible(&a).is_none() {
                        v.push(a);
                    }
                }
            }
        }
        v
    }

    /// Run `a` on a world built from the current snapshot; the settled
    /// snapshot after it (for the env's step and the oracle's look-ahead).
    pub fn simulate(&self, a: &ClutterAction) -> (Snapshot, World, Executed) {
        simulate(&self.cfg, &self.db, &self.truth.snapshot, &self.state, a)
    }

    /// The target pose snapped to the hypothesis grid (where it is on the table).
    pub fn true_pose(&self) -> Option<TargetPose> {
        let o = &self.truth.snapshot.objects[self.truth.snapshot.target];
        self.grid.snap(o.translation[0], o.translation[2], o.yaw())
    }

    pub fn last_executed(&self) -> Option<&Executed> {
        self.last_exec.as_ref()
    }
    /// The retrieval after the last action (or at the reset), if there was one.
    pub fn last_retrieval(&self) -> Option<&Executed> {
        self.last_retrieval.as_ref()
    }

    /// The push a retrieval made after the last action (or at the reset) to
    /// singulate a target it had no grasp on, if it made one.
    pub fn last_singulation(&self) -> Option<ClutterAction> {
        self.last_singulation
    }
    pub fn grid(&self) -> &PoseGrid {
        &self.grid
    }
}

impl Env for Clutter {
    type Action = ClutterAction;
    type State = ClutterState;
    type Truth = ClutterTruth;

    /// Reset from `seed`; should no hidden layout be found for it, the next
    /// derived seeds are tried (a config that works at all works for some).
    fn reset(&mut self, seed: u64) {
        if self.try_reset(seed).is_ok() || (1..16).any(|k| self.try_reset(derive(seed, "retry", k)).is_ok()) {
            return;
        }
        panic!("no scene could be drawn for seed {seed}: the clutter config is (nearly) infeasible");
    }

    fn state(&self) -> &ClutterState {
        &self.state
    }
    fn truth(&self) -> &ClutterTruth {
        &self.truth
    }
    fn legal_actions(&self, out: &mut Vec<ClutterAction>) {
        out.clear();
        out.extend_from_slice(&self.state.feasible);
    }

    fn step(&mut self, a: ClutterAction) -> Result<Step, EnvError> {
        if self.outcome.is_some() {
            return Err(EnvError::EpisodeOver);
        }
        if a.detection >= self.state.percept.detections.len() {
            return Err(EnvError::IllegalAction {
                action: format!("{a:?}"),
                why: "no such detection".into(),
            });
        }
        if let Some(why) = self.infeasible(&a) {
            return Err(EnvError::IllegalAction {
                action: format!("{} on detection {} by arm {}", a.primitive.name(), a.detection, a.arm),
                why,
            });
        }
        let exec = self.act(&a);
        self.last_retrieval = None;
        self.last_singulation = None;
        self.outcome = self.judge();
        self.last_exec = Some(exec);
        if self.outcome.is_none() && self.actions >= self.cfg.max_actions {
            self.outcome = Some(Outcome::Failure(FailureReason::Budget));
        }
        let truncated = self.outcome == Some(Outcome::Failure(FailureReason::Budget));
        Ok(Step { terminated: self.outcome.is_some() && !truncated, truncated, outcome: self.outcome })
    }

    fn actions_taken(&self) -> usize {
        self.actions
    }
    fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }
    /// Grasps tried, grasps that failed (the object stayed), retrievals
    /// (tried, refused, tried and nothing carried out), singulating pushes, and objects
    /// the episode's actions put off the table (none is off it at a reset:
    /// those that fell while the heap settled were cleared away; a picked
    /// object is discarded, not off the table).
    fn events(&self) -> Vec<(&'static str, usize)> {
        vec![
            ("grasps", self.grasps.0),
            ("grasps-failed", self.grasps.1),
            ("retrievals", self.retrievals),
            ("retrievals-refused", self.retrievals_refused),
            ("retrievals-empty", self.retrievals_empty),
            ("singulations", self.singulations),
            ("off-table", self.truth.fallen.len()),
            ("belief-forgot", self.forgot),
        ]
    }
}

/// Whether declaring detection `i` of `p` names the target (see
/// [`Success::Declare`]); `hit` is the simulator's segmentation of the image
/// `p` was perceived on, `snap` the scene.
pub fn names_target(cfg: &ClutterConfig, p: &Percept, i: usize, hit: &[i32], snap: &Snapshot) -> bool {
    let Some(d) = p.detections.get(i) else { return false };
    let target = &snap.objects[snap.target];
    let (mut on, mut all) = (0, 0);
    for (q, _) in p.points.iter().zip(&p.cluster_of).filter(|(_, &c)| c == i) {
        all += 1;
        on += usize::from(hit.get(q.pixel) == Some(&(snap.target as i32)));
    }
    let t = target.translation;
    let half = std::f32::consts::PI;
    let dyaw = (d.yaw - target.yaw()).rem_euclid(half);
    let dyaw = dyaw.min(half - dyaw);
    2 * on > all
        && (d.x - t[0]).hypot(d.z - t[2]) <= cfg.perception.declare_tolerance
        && dyaw <= cfg.perception.declare_yaw_tolerance.to_radians()
}

/// Execute action `a` of state `s` (the agent's: its detections and grasp
/// plans) in a world built from `snap`, and settle it. The env steps with
/// this; the clairvoyant oracle looks ahead with it, so its predictions are
/// exactly the env's physics. A pick needs a plan in `s.grasps`.
pub fn simulate(
    cfg: &ClutterConfig,
    db: &ObjectDb,
    snap: &Snapshot,
    s: &ClutterState,
    a: &ClutterAction,
) -> (Snapshot, World, Executed) {
    let grasp = s.grasps.get(a.detection).and_then(|g| g.as_ref().ok());
    execute(cfg, db, snap, &s.percept.detections[a.detection], grasp, a.primitive, a.arm)
}

/// Where arm `arm` lets go of what it carries: off the table on the robot's
/// side, in front of its base (x, z).
pub fn discard_area(cfg: &ClutterConfig, arm: u8) -> (f32, f32) {
    let b = cfg.robot.bases[arm as usize % 2];
    (b[0], -0.06)
}

/// Execute `primitive` by `arm` on the object seen as `d` (a pick by the
/// plan `grasp`; without one it does nothing), in a world built from `snap`,
/// and settle it.
pub fn execute(
    cfg: &ClutterConfig,
    db: &ObjectDb,
    snap: &Snapshot,
    d: &Detection,
    grasp: Option<&GraspPlan>,
    primitive: Primitive,
    arm: u8,
) -> (Snapshot, World, Executed) {
    let mut w = World::build(db, snap, cfg.scene.workspace(), &cfg.physics);
    let exec = match primitive {
        Primitive::Pick => match grasp {
            Some(g) => robot::pick(&mut w, snap, g, discard_area(cfg, arm), &cfg.robot),
            None => Executed { object: None, steps: 0, grasp: None, lifted: None },
        },
        Primitive::Push(_) => {
            let dir = primitive.direction().expect("push");
            let back = d.extent.0 / 2.0 + 0.04;
            let y = (d.top / 2.0).clamp(0.008, 0.04);
            robot::push(
                &mut w,
                robot::Stroke {
                    x: d.x,
                    z: d.z,
                    y,
                    dir,
                    start_back: back,
                    length: back + d.extent.0 / 2.0 + cfg.robot.push_distance,
                },
                &cfg.robot,
            )
        }
    };
    w.settle(cfg.physics.settle_steps);
    let mut snap = w.snapshot(snap);
    for (i, b) in w.bodies.iter().enumerate() {
        if b.is_none() {
            snap.objects[i].discarded = true;
        }
    }
    (snap, w, exec)
}

/// The classifier `cfg` names: the Viewpoint Pose Tree (from the cache in
/// [`super::vision::cache_dir`], built on a miss; a corrupt file is rebuilt
/// with a warning) or the shape matcher.
pub fn classifier(cfg: &ClutterConfig, db: &ObjectDb) -> Arc<dyn Classify> {
    match cfg.perception.classifier.as_str() {
        "shape" => Arc::new(ShapeMatch(db.clone())),
        _ => {
            let min_height = cfg.perception.plane_threshold * 1.5;
            let dir = super::vision::cache_dir();
            let (vpt, event) = Vpt::cached(&dir, db, &cfg.camera, &cfg.vision, min_height);
            if let CacheEvent::Rebuilt(path, why) = event {
                eprintln!("warning: classifier cache {}: {why}; rebuilt it", path.display());
            }
            vpt
        }
    }
}
