//! Experts for object search in clutter.

use hypodagger::policy::Priced;
use hypodagger::{Decision, Expert, HypothesisSet};
use hypodagger_envs::clutter::belief::{plane_maps, ClutterObservation};
use hypodagger_envs::clutter::calibration::Calibration;
use hypodagger_envs::clutter::camera::Camera;
use hypodagger_envs::clutter::env::{
    names_target, simulate, Clutter, ClutterAction, ClutterConfig, ClutterState, ClutterTruth, Success,
};
use hypodagger_envs::clutter::grasp::{plan, GraspView};
pub use hypodagger_envs::clutter::lookahead::PICK_HOLDS;
use hypodagger_envs::clutter::lookahead::{one_arm, poses_seen_past, weighted, HeapModel};
use hypodagger_envs::clutter::objects::ObjectDb;
use hypodagger_envs::clutter::perception::{Classify, Perceiver};
use hypodagger_envs::clutter::robot::Primitive;
use std::collections::HashMap;
use std::sync::Arc;

/// The expert names a clutter config may use.
pub const EXPERT_NAMES: [&str; 5] = ["oracle", "info-gain", "heuristic", "target-blind", "lookahead"];

/// Build a clutter expert by name for the env `cfg` describes.
pub fn by_name(name: &str, env: &Clutter) -> Option<Box<dyn Expert<Clutter> + Send>> {
    match name {
        "oracle" => Some(Box::new(Oracle::new(env))),
        "target-blind" => Some(Box::new(TargetBlind::new(env))),
        "lookahead" => Some(Box::new(Lookahead::new(env))),
        "info-gain" => Some(Box::new(InfoGain::new(env))),
        "heuristic" => Some(Box::new(Heuristic)),
        _ => None,
    }
}

/// Which detections stand in front of pose samples: per alive hypothesis,
/// the clusters whose points occlude at least one of its sample points.
fn occluders(
    env_cam: &Camera,
    s: &ClutterState,
    samples: impl Fn(usize) -> Vec<hypodagger_envs::clutter::scene::V3>,
    ids: &[u32],
) -> HashMap<usize, usize> {
    let mut pixel_cluster: HashMap<usize, usize> = HashMap::new();
    for (i, q) in s.percept.points.iter().enumerate() {
        let c = s.percept.cluster_of[i];
        if c != usize::MAX {
            pixel_cluster.insert(q.pixel, c);
        }
    }
    let mut behind: HashMap<usize, usize> = HashMap::new();
    for &id in ids {
        let mut seen = Vec::new();
        for p in samples(id as usize) {
            if let Some((pix, _)) = env_cam.project(p) {
                if let Some(&c) = pixel_cluster.get(&pix) {
                    if !seen.contains(&c) {
                        seen.push(c);
                    }
                }
            }
        }
        for c in seen {
            *behind.entry(c).or_insert(0) += 1;
        }
    }
    behind
}

/// The clairvoyant oracle: knows where the target is, tries every reachable
/// action on the objects in front of it in the env's own physics, and takes
/// the first of: one that carries the target out; one after which the
/// target is declared as itself and (when success is the target in hand) a
/// grasp the agent would plan on it is reachable; one after which it is
/// declared; then the one that uncovers most of the target (pixels the
/// camera then sees, checked by ray casting); ties to cheaper actions
/// (pushes over picks).
pub struct Oracle {
    cfg: ClutterConfig,
    db: ObjectDb,
    camera: Camera,
    target_size: [f32; 3],
    target_model: usize,
    classifier: Arc<dyn Classify>,
    calibration: Arc<Calibration>,
}

impl Oracle {
    pub fn new(env: &Clutter) -> Self {
        Oracle {
            cfg: env.cfg.clone(),
            db: env.db.clone(),
            camera: env.camera.clone(),
            target_size: env.grid().size,
            target_model: env.target_model,
            classifier: env.classifier.clone(),
            calibration: env.calibration.clone(),
        }
    }

    pub fn choose(&self, s: &ClutterState, truth: &ClutterTruth) -> Option<ClutterAction> {
        best_of(self.scores(s, truth), s)
    }

    /// The actions the oracle tries, each with its score: the target's
    /// pixels the camera sees after it, plus 1,000,000 when the target is then
    /// declared as itself, 2,000,000 when (retrieving) a grasp on it is also
    /// reachable, 3,000,000 when it is carried out. Actions that lose the
    /// target are left out, and so is the other arm's twin of the best
    /// action so far.
    pub fn scores(&self, s: &ClutterState, truth: &ClutterTruth) -> Vec<(ClutterAction, usize)> {
        // The detections in front of the true target.
        let t = truth.snapshot.objects[truth.snapshot.target];
        let (x, z, yaw) = (t.translation[0], t.translation[2], t.yaw());
        let (c, sn) = (yaw.cos(), yaw.sin());
        let (hw, hd, h) = (self.target_size[0] / 2.0, self.target_size[1] / 2.0, self.target_size[2]);
        let pts: Vec<_> = [(-hw, -hd), (hw, -hd), (hw, hd), (-hw, hd), (0.0, 0.0)]
            .iter()
            .map(|&(u, v)| {
                hypodagger_envs::clutter::scene::V3::new(x + u * c + v * sn, h, z - u * sn + v * c)
            })
            .collect();
        // Candidates: actions on what stands in front of the target or next to it.
        let front = occluders(&self.camera, s, |_| pts.clone(), &[0]);
        let near = |d: usize| {
            let det = &s.percept.detections[d];
            ((det.x - x).powi(2) + (det.z - z).powi(2)).sqrt() < 0.12
        };
        let candidates: Vec<&ClutterAction> =
            s.feasible.iter().filter(|a| front.contains_key(&a.detection) || near(a.detection)).collect();
        let candidates = if candidates.is_empty() { s.feasible.iter().collect() } else { candidates };
        // Score: recognised after the action first, then target pixels seen.
        let mut scored: Vec<(ClutterAction, usize)> = Vec::with_capacity(candidates.len());
        // The best so far (score, cost): the other arm is not tried on it.
        let mut best: Option<(usize, f32, ClutterAction)> = None;
        for &a in candidates {
            if best.is_some_and(|b| b.2.detection == a.detection && b.2.primitive == a.primitive) {
                continue; // the other arm does the same
            }
            let (snap, w, _) = simulate(&self.cfg, &self.db, &truth.snapshot, s, &a);
            let tt = snap.objects[snap.target];
            // Carried out: in hand, unless only declaring counts (then lost).
            let in_hand = tt.discarded && self.cfg.success == Success::Retrieve;
            if !in_hand && (tt.discarded || !self.cfg.scene.workspace().contains(tt.translation)) {
                continue;
            }
            let r = self.camera.render(&w, 0);
            let seen = r.hit.iter().filter(|&&hh| hh == snap.target as i32).count();
            // Still hidden: nothing to recognise, no perception to run.
            let (found, graspable) = if in_hand || seen == 0 {
                (false, false)
            } else {
                let p = Perceiver {
                    camera: &self.camera,
                    db: &self.db,
                    classifier: self.classifier.as_ref(),
                    target_model: self.target_model,
                    cfg: &self.cfg.perception,
                    workspace: self.cfg.scene.workspace(),
                }
                .perceive(&r.image, 0);
                // Recognised as itself: what the env declares (or retrieves).
                let declared = self
                    .calibration
                    .declared(&p, self.cfg.belief.confidence)
                    .filter(|&i| names_target(&self.cfg, &p, i, &r.hit, &snap));
                // And, to retrieve it, a grasp planned on it (on the maps the
                // agent would have after the action) that an arm reaches.
                let graspable = declared.is_some_and(|i| {
                    let obs = ClutterObservation {
                        image: &r.image,
                        camera: &self.camera,
                        percept: &p,
                        declare: Some(i),
                        candidates: Vec::new(),
                    };
                    let grid = &s.hypotheses.grid;
                    let maps = plane_maps(grid, &obs);
                    plan(
                        &GraspView::of(
                            &p,
                            i,
                            &maps,
                            grid.cfg.cell,
                            self.cfg.scene.workspace(),
                            self.db.models[self.target_model].footprint(),
                        ),
                        &self.cfg.robot,
                    )
                    .is_ok_and(|g| {
                        (0..self.cfg.robot.bases.len() as u8)
                            .any(|arm| self.cfg.robot.ik(arm, g.x, g.z).is_some())
                    })
                });
                (declared.is_some(), graspable)
            };
            let retrieve = self.cfg.success == Success::Retrieve;
            let px = seen
                + if in_hand {
                    3_000_000
                } else if graspable && retrieve {
                    2_000_000
                } else if found {
                    1_000_000
                } else {
                    0
                };
            let cost = a.primitive.cost();
            if best.is_none_or(|(bp, bc, _)| px > bp || (px == bp && cost < bc)) {
                best = Some((px, cost, a));
            }
            scored.push((a, px));
        }
        scored
    }
}

impl Expert<Clutter> for Oracle {
    fn name(&self) -> String {
        "oracle".into()
    }
    fn reads_truth(&self) -> bool {
        true
    }
    fn label(&mut self, s: &ClutterState, truth: Option<&ClutterTruth>) -> Decision<ClutterAction> {
        let truth = truth.expect("the oracle declares reads_truth");
        self.choose(s, truth).map_or(Decision::NoAction, Decision::Act)
    }
    /// A one-step price, not a cost-to-go: each tried action's score
    /// ([`Oracle::scores`]) less the target pixels seen now, negated (below
    /// zero: the action uncovers more of the target), plus a millionth of the
    /// primitive's cost, so that the cheapest is the oracle's own choice.
    fn cost_to_go(
        &mut self,
        s: &ClutterState,
        truth: Option<&ClutterTruth>,
    ) -> Option<Vec<(ClutterAction, f64)>> {
        let truth = truth?;
        Some(prices(truth, self.scores(s, truth)))
    }
    /// The label and the prices from one search: the label is the best of
    /// the scores the prices are made of ([`Oracle::choose`]), so the
    /// answer is [`Expert::label`]'s and [`Expert::cost_to_go`]'s.
    fn label_priced(
        &mut self,
        s: &ClutterState,
        truth: Option<&ClutterTruth>,
        priced: bool,
    ) -> Priced<ClutterAction> {
        let truth = truth.expect("the oracle declares reads_truth");
        let scores = self.scores(s, truth);
        match best_of(scores.iter().copied(), s) {
            Some(a) => (Decision::Act(a), priced.then(|| prices(truth, scores))),
            None => (Decision::NoAction, None),
        }
    }
    /// The takeover (the default's: its label where it differs from the
    /// learner's) and the prices from the same one search.
    fn intervene_priced(
        &mut self,
        s: &ClutterState,
        truth: Option<&ClutterTruth>,
        proposed: &Decision<ClutterAction>,
        priced: bool,
    ) -> Option<Priced<ClutterAction>> {
        let (own, costs) = self.label_priced(s, truth, priced);
        (own != *proposed).then_some((own, costs))
    }
}

/// The oracle's one-step prices from its scores ([`Oracle::scores`]): see
/// its [`Expert::cost_to_go`].
fn prices(truth: &ClutterTruth, scores: Vec<(ClutterAction, usize)>) -> Vec<(ClutterAction, f64)> {
    let now = truth.target_pixels as f64;
    scores.into_iter().map(|(a, px)| (a, now - px as f64 + 1e-6 * f64::from(a.primitive.cost()))).collect()
}

/// The best-scored action, ties to cheaper primitives and then to the
/// first; the first feasible one when none was scored.
fn best_of<T: PartialOrd + Copy>(
    scores: impl IntoIterator<Item = (ClutterAction, T)>,
    s: &ClutterState,
) -> Option<ClutterAction> {
    let mut best: Option<(T, f32, ClutterAction)> = None;
    for (a, n) in scores {
        let cost = a.primitive.cost();
        if best.is_none_or(|(bn, bc, _)| n > bn || (n == bn && cost < bc)) {
            best = Some((n, cost, a));
        }
    }
    best.map(|b| b.2).or_else(|| s.feasible.first().copied())
}

/// The target-blind reference: the oracle's look-ahead in the env's own
/// physics, but with the target taken out of the world it simulates, so
/// that it knows the clutter exactly and where the target is only as the
/// agent does (the hypothesis set). It tries one arm's version of every
/// reachable action, renders the camera's view after it, and takes the
/// action after which the camera would see past the most poses the
/// hypothesis set still holds: with every consistent pose equally likely,
/// the action most likely to uncover the target. Ties go to cheaper
/// primitives, then to the first. It reads the truth (the clutter's
/// poses), so it is a reference row and an expert, not an agent: it
/// measures what not knowing the target's pose costs an agent whose model
/// of the heap were perfect.
pub struct TargetBlind {
    cfg: ClutterConfig,
    db: ObjectDb,
    camera: Camera,
}

impl TargetBlind {
    pub fn new(env: &Clutter) -> Self {
        TargetBlind { cfg: env.cfg.clone(), db: env.db.clone(), camera: env.camera.clone() }
    }

    /// Each action it tries with the hypotheses of `s` the camera would
    /// see past after it.
    pub fn scores(&self, s: &ClutterState, truth: &ClutterTruth) -> Vec<(ClutterAction, usize)> {
        let mut without = truth.snapshot.clone();
        without.objects[without.target].discarded = true;
        one_arm(&s.feasible)
            .map(|a| {
                let (_, w, _) = simulate(&self.cfg, &self.db, &without, s, &a);
                (a, poses_seen_past(s, &self.camera, &self.camera.render(&w, 0).image))
            })
            .collect()
    }

    pub fn choose(&self, s: &ClutterState, truth: &ClutterTruth) -> Option<ClutterAction> {
        best_of(self.scores(s, truth), s)
    }
}

impl Expert<Clutter> for TargetBlind {
    fn name(&self) -> String {
        "target-blind".into()
    }
    /// It reads the clutter's true poses (never the target's).
    fn reads_truth(&self) -> bool {
        true
    }
    fn label(&mut self, s: &ClutterState, truth: Option<&ClutterTruth>) -> Decision<ClutterAction> {
        let truth = truth.expect("the target-blind reference declares reads_truth");
        self.choose(s, truth).map_or(Decision::NoAction, Decision::Act)
    }
}

/// The belief-only look-ahead: [`TargetBlind`]'s rule on the agent's own
/// model of the heap ([`HeapModel`]) instead of the simulator. It predicts
/// the depth image after each action from the image and the clusters it
/// sees now, and takes the action after which the most poses of the
/// hypothesis set would be seen past, a pick's count weighted by
/// [`PICK_HOLDS`] (the share of grasps on clutter that hold); ties go to
/// cheaper primitives, then to the first. Nothing hidden is read.
pub struct Lookahead {
    model: HeapModel,
}

impl Lookahead {
    pub fn new(env: &Clutter) -> Self {
        Lookahead { model: HeapModel::new(&env.cfg).expect("the env's camera was built from this config") }
    }

    /// The depth image predicted after `a` ([`HeapModel::predict`]).
    pub fn predict(&self, s: &ClutterState, a: &ClutterAction) -> Vec<f32> {
        self.model.predict(s, a)
    }

    /// Each action it tries (one arm's of each) with its score: the poses
    /// seen past after it ([`HeapModel::seen_past`]), a pick's weighted by
    /// [`PICK_HOLDS`].
    pub fn scores(&self, s: &ClutterState) -> Vec<(ClutterAction, f64)> {
        self.model.seen_past(s, &s.feasible).into_iter().map(|(a, n)| (a, weighted(&a, n))).collect()
    }

    pub fn choose(&self, s: &ClutterState) -> Option<ClutterAction> {
        best_of(self.scores(s), s)
    }
}

impl Expert<Clutter> for Lookahead {
    fn name(&self) -> String {
        "lookahead".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    fn label(&mut self, s: &ClutterState, _truth: Option<&ClutterTruth>) -> Decision<ClutterAction> {
        self.choose(s).map_or(Decision::NoAction, Decision::Act)
    }
}

/// The belief-only information-gain expert: for each reachable action, the
/// hypothesis mass it is expected to reveal — the hypotheses behind the
/// object it acts on (a pick reveals them all, a push about half) — per unit
/// of action cost; ties go to the first action.
pub struct InfoGain {
    camera: Camera,
}

/// Share of the hypotheses behind an object that a push is expected to reveal.
pub const PUSH_REVEALS: f32 = 0.5;

impl InfoGain {
    pub fn new(env: &Clutter) -> Self {
        InfoGain { camera: env.camera.clone() }
    }

    /// Hypotheses behind each detection.
    pub fn mass_behind(&self, s: &ClutterState) -> HashMap<usize, usize> {
        let g = &s.hypotheses.grid;
        occluders(&self.camera, s, |id| g.samples(g.pose(id)).1, s.hypotheses.alive())
    }

    pub fn choose(&self, s: &ClutterState) -> Option<ClutterAction> {
        let behind = self.mass_behind(s);
        let score = |a: &ClutterAction| {
            let m = *behind.get(&a.detection).unwrap_or(&0) as f32;
            let share = if a.primitive == Primitive::Pick { 1.0 } else { PUSH_REVEALS };
            m * share / a.primitive.cost()
        };
        let mut best: Option<(f32, ClutterAction)> = None;
        for a in &s.feasible {
            let v = score(a);
            if best.is_none_or(|(b, _)| v > b) {
                best = Some((v, *a));
            }
        }
        let _ = s.hypotheses.len();
        best.map(|b| b.1)
    }
}

impl Expert<Clutter> for InfoGain {
    fn name(&self) -> String {
        "info-gain".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    fn label(&mut self, s: &ClutterState, _truth: Option<&ClutterTruth>) -> Decision<ClutterAction> {
        self.choose(s).map_or(Decision::NoAction, Decision::Act)
    }
}

/// The mechanical-search baseline: pick the largest reachable object (by
/// visible volume); if nothing can be picked, push the largest away from the robot.
pub struct Heuristic;

impl Heuristic {
    pub fn choose(s: &ClutterState) -> Option<ClutterAction> {
        let vol = |a: &ClutterAction| {
            let d = &s.percept.detections[a.detection];
            d.extent.0 * d.extent.1 * d.top
        };
        let largest = |p: &dyn Fn(&ClutterAction) -> bool| {
            s.feasible
                .iter()
                .filter(|a| p(a))
                .max_by(|a, b| vol(a).total_cmp(&vol(b)).then(b.detection.cmp(&a.detection)))
                .copied()
        };
        largest(&|a| a.primitive == Primitive::Pick)
            .or_else(|| largest(&|a| a.primitive == Primitive::Push(1)))
            .or_else(|| s.feasible.first().copied())
    }
}

impl Expert<Clutter> for Heuristic {
    fn name(&self) -> String {
        "heuristic".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    fn label(&mut self, s: &ClutterState, _truth: Option<&ClutterTruth>) -> Decision<ClutterAction> {
        Heuristic::choose(s).map_or(Decision::NoAction, Decision::Act)
    }
}
