//! `hypodagger/Clutter-v0`'s native core: the clutter table search (rapier
//! physics, the noisy depth camera, segmentation, the view-based
//! classifier, hypotheses on the table plane) as a Gymnasium env's core.
//!
//! The paper's agents act locally; here as on the minesweeper's 8
//! neighbours, the env offers the `objects` detections nearest where the
//! robot last acted (nearest the first detection before any action), each
//! with the paper's `size x size` templates of the table-plane maps
//! (hypothesis mass, inverse distance, occupancy, height, edge: the clutter
//! `[features]`), and an action is (one of those detections, a primitive:
//! pick or one of four pushes), by the first arm that can. With `obs =
//! "candidates"` each slot action is observed instead as the features the
//! table's BE scores it by (`ClutterActions::candidates`: the template, in
//! the push's own frame where `aligned`, and the primitive, arm, memory,
//! centre and look-ahead features the config turns on). Absent slots and
//! infeasible actions are zeros; `action_masks()` names the feasible actions. Everything here is the
//! robot's sensing and belief; only an expert that declares it reads the
//! simulator's truth.

use crate::episode::Episode;
use crate::{value_error, Owned};
use hypodagger::policy::query;
use hypodagger::seed::derive;
use hypodagger::{Decision, Env, Expert, HypothesisSet, LocalActionSpace, Outcome, Scope};
use hypodagger_envs::clutter::actions::{coarse_maps, ClutterActions};
use hypodagger_envs::clutter::env::{ClutterAction, ClutterState};
use hypodagger_envs::clutter::lookahead::HeapModel;
use hypodagger_envs::clutter::robot::Primitive;
use hypodagger_envs::clutter::Clutter;
use hypodagger_experts::clutter as experts;
use hypodagger_runs::envs::clutter::config::{ClutterRunConfig, DEFAULT_TOML};
use hypodagger_runs::envs::clutter::task::scenes;
use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

const PRIMITIVES: usize = Primitive::ALL.len();

#[pyclass(module = "hypodagger._hypodagger")]
pub struct ClutterCore {
    cfg: ClutterRunConfig,
    env: Clutter,
    space: ClutterActions,
    trials: Vec<(u64, u64)>,
    experts: Vec<(String, Owned<dyn Expert<Clutter> + Send>)>,
    episode_seed: u64,
    /// Detection slots offered.
    objects: usize,
    /// `obs = "candidates"`: every slot action's candidate features, not the slots' templates.
    candidates: bool,
    /// The episode's idle actions and the reward's terms.
    ep: Episode,
}

impl ClutterCore {
    /// The detections of the slots, nearest the last action's location first.
    fn slots(&self) -> Vec<usize> {
        let s = self.env.state();
        let ds = &s.percept.detections;
        if ds.is_empty() {
            return Vec::new();
        }
        let (lx, lz) = s.last.unwrap_or((ds[0].x, ds[0].z));
        let mut order: Vec<usize> = (0..ds.len()).collect();
        let d = |i: usize| (ds[i].x - lx).powi(2) + (ds[i].z - lz).powi(2);
        order.sort_by(|&a, &b| d(a).total_cmp(&d(b)).then(a.cmp(&b)));
        order.truncate(self.objects);
        order
    }

    /// The feasible action of slot action `a` (slot x primitive) among
    /// `slots` ([`ClutterCore::slots`]), if any.
    fn action(&self, slots: &[usize], a: usize) -> Option<ClutterAction> {
        let det = *slots.get(a / PRIMITIVES)?;
        let p = Primitive::ALL[a % PRIMITIVES];
        self.env.state().feasible.iter().find(|x| x.detection == det && x.primitive == p).copied()
    }

    fn dim(&self) -> usize {
        self.cfg.features.channels() * self.cfg.features.size * self.cfg.features.size
    }

    fn observation(&self) -> Vec<f32> {
        if self.candidates {
            return self.candidate_observation();
        }
        let s: &ClutterState = self.env.state();
        let maps = coarse_maps(s, &self.cfg.features);
        let mut out = Vec::with_capacity(self.objects * self.dim());
        let mut buf = Vec::with_capacity(self.dim());
        let slots = self.slots();
        for k in 0..self.objects {
            match slots.get(k) {
                Some(&i) => {
                    buf.clear();
                    let d = &s.percept.detections[i];
                    self.space.template(&maps, d.x, d.z, &mut buf);
                    out.extend(buf.iter().map(|&v| v as f32));
                }
                None => out.extend(std::iter::repeat_n(0.0f32, self.dim())),
            }
        }
        out
    }

    /// `obs = "candidates"`: row `slot x primitive` is the candidate
    /// features of the feasible action that slot action takes (its arm's),
    /// as the table's BE reads them over every feasible action (so the
    /// look-ahead's scores are over the best of all); zeros where there is none.
    fn candidate_observation(&self) -> Vec<f32> {
        let s = self.env.state();
        let dim = self.space.candidate_dim();
        let (mut acts, mut feats) = (Vec::new(), Vec::new());
        self.space.candidates(s, Scope::Global, &mut acts, &mut feats);
        let slots = self.slots();
        let mut out = vec![0.0f32; self.objects * PRIMITIVES * dim];
        for a in 0..self.objects * PRIMITIVES {
            let Some(x) = self.action(&slots, a) else { continue };
            let j = acts.iter().position(|c| *c == x).expect("a feasible action is a global candidate");
            for (o, &v) in out[a * dim..(a + 1) * dim].iter_mut().zip(&feats[j * dim..(j + 1) * dim]) {
                *o = v as f32;
            }
        }
        out
    }

    fn outcome(&self) -> Option<Outcome> {
        self.ep.outcome(self.env.outcome())
    }

    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let s = self.env.state();
        d.set_item("hypotheses", s.hypotheses.len())?;
        d.set_item("detections", s.percept.detections.len())?;
        self.ep.fill_info(&d, self.env.actions_taken(), self.env.outcome())?;
        let events = PyDict::new(py);
        for (k, v) in self.env.events() {
            events.set_item(k, v)?;
        }
        d.set_item("events", events)?;
        Ok(d)
    }

    fn expert(&mut self, name: &str) -> PyResult<usize> {
        if let Some(i) = self.experts.iter().position(|(n, _)| n == name) {
            return Ok(i);
        }
        let mut x = experts::by_name(name, &self.env).ok_or_else(|| {
            value_error(format!(
                "expert {name:?}: not a clutter expert ({})",
                experts::EXPERT_NAMES.join(", ")
            ))
        })?;
        x.reset(self.episode_seed);
        self.experts.push((name.to_string(), Owned::new(x)));
        Ok(self.experts.len() - 1)
    }

    fn max_actions(&self) -> usize {
        self.cfg.clutter.max_actions
    }
}

#[pymethods]
impl ClutterCore {
    #[new]
    #[pyo3(signature = (toml=None, overrides=None, action_cost=0.0, failure_penalty=0.0, origin="the config", objects=8, base=None, obs="templates"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        toml: Option<&str>,
        overrides: Option<&str>,
        action_cost: f64,
        failure_penalty: f64,
        origin: &str,
        objects: usize,
        base: Option<std::path::PathBuf>,
        obs: &str,
    ) -> PyResult<Self> {
        let ep = Episode::new(action_cost, failure_penalty)?;
        if !(1..=64).contains(&objects) {
            return Err(value_error(format!("objects = {objects}: the detections offered, 1 to 64")));
        }
        if obs != "templates" && obs != "candidates" {
            return Err(value_error(format!(
                "obs = {obs:?}: \"templates\" (each slot's templates) or \"candidates\" (each slot action's candidate features, as the table's BE reads them)"
            )));
        }
        let text = crate::merged(toml.unwrap_or(DEFAULT_TOML), overrides, origin)?;
        let base = base.unwrap_or_else(|| ".".into());
        let cfg = ClutterRunConfig::parse_in(&text, origin, &base).map_err(|e| value_error(e.0))?;
        let env = Clutter::new(cfg.clutter.clone()).map_err(value_error)?;
        let p = &cfg.protocol;
        let trials = scenes(cfg.seed, "eval", p.placements, p.layouts);
        Ok(ClutterCore {
            space: ClutterActions::new(
                cfg.features.clone(),
                HeapModel::new(&cfg.clutter).map_err(value_error)?,
            ),
            cfg,
            env,
            trials,
            experts: Vec::new(),
            episode_seed: 0,
            objects,
            candidates: obs == "candidates",
            ep,
        })
    }

    /// `(objects, channels, size, size)` (`features.channels()`; in the
    /// table's frame), or with `obs = "candidates"` `(objects x primitives,
    /// candidate features)`.
    #[getter]
    fn obs_shape(&self) -> Vec<usize> {
        if self.candidates {
            return vec![self.objects * PRIMITIVES, self.space.candidate_dim()];
        }
        let k = self.cfg.features.size;
        vec![self.objects, self.cfg.features.channels(), k, k]
    }

    /// The name of each candidate feature (`obs = "candidates"`' columns;
    /// `ClutterActions::candidate_names`), whichever `obs` this is.
    #[getter]
    fn candidate_names(&self) -> Vec<String> {
        self.space.candidate_names()
    }

    #[getter]
    fn n_actions(&self) -> usize {
        self.objects * PRIMITIVES
    }

    /// The primitives in an action's order within a slot.
    #[getter]
    fn primitives(&self) -> Vec<String> {
        Primitive::ALL.iter().map(|p| p.name()).collect()
    }

    #[getter]
    fn n_trials(&self) -> usize {
        self.trials.len()
    }

    #[getter]
    fn budget(&self) -> usize {
        self.max_actions()
    }

    /// Start an episode: the scene drawn from `seed` (a training scene; the
    /// protocols' scenes come from their own seed streams), or the test
    /// protocol's trial `trial` (its placement and layout, as the Rust
    /// table plays it).
    #[pyo3(signature = (seed, trial=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
        trial: Option<usize>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        match trial {
            None => {
                let mut ok = self.env.try_reset(seed).is_ok();
                let mut k = 0;
                while (!ok || self.env.outcome().is_some()) && k < 16 {
                    k += 1;
                    ok = self.env.try_reset(derive(seed, "retry", k)).is_ok();
                }
                if !ok {
                    return Err(value_error(format!(
                        "reset: no scene could be drawn for seed {seed}: the clutter config is (nearly) infeasible"
                    )));
                }
            }
            Some(i) => {
                let &(ps, ls) = self.trials.get(i).ok_or_else(|| {
                    value_error(format!(
                        "options trial = {i}: the test protocol has {} trials (0 to {})",
                        self.trials.len(),
                        self.trials.len().saturating_sub(1)
                    ))
                })?;
                self.env.try_reset_with(ps, ls).map_err(value_error)?;
            }
        }
        self.ep.start();
        // A protocol trial's experts get the seed the table gives them.
        self.episode_seed = trial.map_or(seed, |i| derive(self.cfg.seed, "trial", i as u64));
        for (_, x) in &mut self.experts {
            x.get().reset(self.episode_seed);
        }
        let info = self.info(py)?;
        if let Some(i) = trial {
            let p = &self.cfg.protocol;
            info.set_item("placement_index", i / p.layouts)?;
            info.set_item("layout_index", i % p.layouts)?;
        }
        Ok((self.observation().into_pyarray(py), info))
    }

    /// Take slot action `action` (slot x primitive). An infeasible one
    /// changes nothing but spends one action of the budget (`info["legal"]`
    /// false). Reward: 1 on success, else 0, less `action_cost` per action
    /// and `failure_penalty` on failure.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyDict>)> {
        self.ep.check_running("step", self.env.outcome())?;
        let n = self.objects * PRIMITIVES;
        let a = usize::try_from(action)
            .ok()
            .filter(|&a| a < n)
            .ok_or_else(|| value_error(format!("action {action}: must be 0 to {}", n - 1)))?;
        let budget = self.max_actions();
        let ((terminated, truncated), legal) = match self.action(&self.slots(), a) {
            Some(x) => {
                let st = self.env.step(x).map_err(value_error)?;
                (self.ep.acted(st, self.env.actions_taken(), budget), true)
            }
            None => (self.ep.idled(self.env.actions_taken(), budget), false),
        };
        let reward = self.ep.reward(self.outcome());
        let info = self.info(py)?;
        info.set_item("legal", legal)?;
        Ok((self.observation().into_pyarray(py), reward, terminated, truncated, info))
    }

    fn action_masks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        // The slots once for every action, not once per action.
        let slots = self.slots();
        (0..self.objects * PRIMITIVES)
            .map(|a| self.action(&slots, a).is_some())
            .collect::<Vec<bool>>()
            .into_pyarray(py)
    }

    /// The slot action expert `name` takes here; `None` where it declines
    /// or acts on a detection beyond the offered slots.
    fn expert_action(&mut self, name: &str) -> PyResult<Option<usize>> {
        self.ep.check_running("expert_action", self.env.outcome())?;
        let i = self.expert(name)?;
        let Decision::Act(x) = query(self.experts[i].1.get(), &self.env) else { return Ok(None) };
        let slot = self.slots().iter().position(|&d| d == x.detection);
        Ok(slot.map(|k| k * PRIMITIVES + x.primitive.index()))
    }

    /// Expert `name`'s price of each slot action ([`Expert::cost_to_go`]:
    /// lower is better): that of the action the slot action takes, else of
    /// its other arm's twin (the same push or pick); NaN where it prices
    /// neither. The oracle prices only what it tries (actions on what stands
    /// in front of or next to the target, that do not lose it), one step
    /// ahead: the target pixels seen now less its score of the action.
    fn expert_q<'py>(&mut self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.ep.check_running("expert_q", self.env.outcome())?;
        let i = self.expert(name)?;
        let costs = hypodagger::policy::query_costs(self.experts[i].1.get(), &self.env)
            .ok_or_else(|| value_error(format!("expert {name:?} prices no action (the oracle does)")))?;
        let slots = self.slots();
        let q: Vec<f64> = (0..self.objects * PRIMITIVES)
            .map(|a| {
                let x = self.action(&slots, a)?;
                let own = costs.iter().find(|c| c.0 == x);
                let twin =
                    || costs.iter().find(|c| c.0.detection == x.detection && c.0.primitive == x.primitive);
                own.or_else(twin).map(|c| c.1)
            })
            .map(|v| v.unwrap_or(f64::NAN))
            .collect();
        Ok(q.into_pyarray(py))
    }

    fn reads_truth(&mut self, name: &str) -> PyResult<bool> {
        let i = self.expert(name)?;
        Ok(self.experts[i].1.get().reads_truth())
    }

    /// The paper's Figure 3 as an RGB array: depth image, clusters and the
    /// classifier's answers, hypothesis mass, occupancy, inverse distance;
    /// the scene from above (the simulator's) and the answers marked right
    /// or wrong only with `truth`.
    fn render_rgb<'py>(&self, py: Python<'py>, truth: bool) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        let cv =
            hypodagger_runs::envs::clutter::render::frame_with(&self.env, self.env.actions_taken(), truth);
        let flat = numpy::PyArray1::from_slice(py, cv.rgb());
        flat.reshape([cv.height, cv.width, 3]).map_err(|e| value_error(format!("render: {e}")))
    }

    fn render_ansi(&self) -> String {
        let s = self.env.state();
        let mut out = format!(
            "{} detections, {} hypotheses, {} actions\n",
            s.percept.detections.len(),
            s.hypotheses.len(),
            self.ep.actions(self.env.actions_taken())
        );
        for (k, &i) in self.slots().iter().enumerate() {
            let d = &s.percept.detections[i];
            let name = self.env.class_name(&s.percept, i);
            out.push_str(&format!("slot {k}: {name} at x {:.2} z {:.2}\n", d.x, d.z));
        }
        out
    }
}
