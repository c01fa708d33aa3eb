//! `hypodagger._hypodagger`, the native module of the Python package: the
//! minesweeper as a Rust env that the Python `gymnasium.Env` in
//! `python/hypodagger/envs.py` holds (PyO3 cannot subclass a Python class),
//! and its experts, asked in the env's current state.
//!
//! Bad input is a `ValueError` carrying the CLI's one-line message, never a
//! panic across the boundary (a panic inside Rust becomes PyO3's
//! `PanicException`). Nothing here reads the hidden truth except an expert
//! that declares it ([`hypodagger::policy::query`] decides).

mod clutter;
mod episode;
mod learner;

use episode::Episode;
use hypodagger::features::FeatureMaps;
use hypodagger::grid::{Cell, DIRECTIONS};
use hypodagger::policy::query;
use hypodagger::seed::derive;
use hypodagger::{Decision, Env, Expert, HypothesisSet, Outcome};
use hypodagger_envs::minesweeper::{Minesweeper, MINE_OUTCOME};
use hypodagger_experts::minesweeper as experts;
use hypodagger_runs::engine::interrupt;
use hypodagger_runs::envs::minesweeper::board::{self, TrialSpec};
use hypodagger_runs::envs::minesweeper::config::{RunConfig, DEFAULT_TOML};
use numpy::{IntoPyArray, PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

pub(crate) fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// An expert a core owns. pyo3 asks a class to be `Sync` (Python may drop
/// or borrow it on any thread, one at a time: pyo3 checks), and an expert
/// need only be `Send`, so it sits behind a lock that only `&mut self`
/// reaches: never locked, never contended.
pub(crate) struct Owned<T: ?Sized>(std::sync::Mutex<Box<T>>);

impl<T: ?Sized> Owned<T> {
    pub(crate) fn new(x: Box<T>) -> Self {
        Owned(std::sync::Mutex::new(x))
    }

    pub(crate) fn get(&mut self) -> &mut T {
        self.0.get_mut().unwrap_or_else(|p| p.into_inner()).as_mut()
    }
}

/// Merge `over` into `base`, table by table (a value in `over` replaces).
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Config text: `text` with `json` (an object, from Python keyword
/// overrides) merged into it.
pub(crate) fn merged(text: &str, json: Option<&str>, origin: &str) -> PyResult<String> {
    let Some(json) = json else { return Ok(text.to_string()) };
    let mut base: toml::Table = toml::from_str(text).map_err(|e| value_error(format!("{origin}: {e}")))?;
    let over: toml::Table = serde_json::from_str(json)
        .map_err(|e| value_error(format!("{origin}: the overrides are not a config table: {e}")))?;
    merge(&mut base, over);
    toml::to_string(&base).map_err(value_error)
}

/// The table config: `toml` (the text of a config file; `None`: the
/// embedded default, as `cargo run` uses) with `json` merged into it,
/// validated as the CLI validates.
fn config(toml_text: Option<&str>, json: Option<&str>, origin: &str) -> PyResult<RunConfig> {
    let text = merged(toml_text.unwrap_or(DEFAULT_TOML), json, origin)?;
    RunConfig::parse(&text, origin).map_err(|e| value_error(e.0))
}

/// An engine's error as a Python exception: bad input (the CLI's exit 2)
/// a `ValueError`, anything else a `RuntimeError`; the CLI's one line.
fn engine_error(e: anyhow::Error) -> PyErr {
    let msg = hypodagger_runs::one_message(&e);
    let bad = e.chain().any(|c| {
        c.is::<hypodagger_runs::UsageError>()
            || matches!(c.downcast_ref::<hypodagger::EnvError>(), Some(hypodagger::EnvError::Config(_)))
    });
    if bad {
        PyValueError::new_err(msg)
    } else {
        pyo3::exceptions::PyRuntimeError::new_err(msg)
    }
}

/// Run `job` without the GIL on a thread of its own while this thread
/// watches for Ctrl-C (every 50 ms): a signal asks the engines to stop at
/// their next safe point ([`interrupt`]: the DAgger loop after a finished,
/// checkpointed round, a sweep before its next job) and, once they have,
/// is raised as `KeyboardInterrupt` with the engine's words on what is kept
/// where. An error of the run is the engine's exception. Returns the run's
/// value and whether a signal came.
fn interruptible<T: Send>(
    py: Python<'_>,
    job: impl FnOnce() -> anyhow::Result<T> + Send,
) -> PyResult<(T, bool)> {
    interrupt::clear();
    let mut signal: Option<PyErr> = None;
    let joined = std::thread::scope(|s| {
        let h = s.spawn(job);
        while !h.is_finished() {
            py.detach(|| std::thread::sleep(std::time::Duration::from_millis(50)));
            if signal.is_none() {
                if let Err(e) = py.check_signals() {
                    interrupt::request();
                    signal = Some(e);
                }
            }
        }
        h.join()
    });
    interrupt::clear();
    // A panic inside the engine: PyO3 raises it as PanicException.
    let r = joined.unwrap_or_else(|p| std::panic::resume_unwind(p));
    match (r, signal) {
        (Err(e), _) if e.chain().any(|c| c.is::<interrupt::Interrupted>()) => {
            Err(PyKeyboardInterrupt::new_err(hypodagger_runs::one_message(&e)))
        }
        (Err(e), _) => Err(engine_error(e)),
        // Whether a signal came (the run stopped on the request, or had
        // just finished): the caller says what it left.
        (Ok(v), signal) => Ok((v, signal.is_some())),
    }
}

/// Run the DAgger loop of a config into the run folder `out`, as
/// `hypodagger dagger --config … --out …` does (the same folder, byte for
/// byte; `resume` continues an unfinished one). `toml`: the config's text
/// (`None`: the embedded default); `overrides`: a JSON object merged into
/// it. Runs without the GIL; Ctrl-C stops it after the running rounds
/// (checkpointed: `resume` continues it) with `KeyboardInterrupt`. Returns
/// whether the run was already finished.
#[pyfunction]
#[pyo3(signature = (out, toml=None, overrides=None, resume=false, threads=None, origin="the DAgger config"))]
fn run_dagger(
    py: Python<'_>,
    out: std::path::PathBuf,
    toml: Option<&str>,
    overrides: Option<&str>,
    resume: bool,
    threads: Option<usize>,
    origin: &str,
) -> PyResult<bool> {
    let default = hypodagger_runs::envs::minesweeper::dagger::DEFAULT_TOML;
    let text = merged(toml.unwrap_or(default), overrides, origin)?;
    let cfg = hypodagger_runs::envs::parse_dagger(&text, origin).map_err(|e| value_error(e.0))?;
    if threads == Some(0) {
        return Err(value_error("threads = 0: must be at least 1"));
    }
    hypodagger_runs::engine::outdir::check_replaceable(&out).map_err(|e| value_error(e.0))?;
    let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let opts = hypodagger_runs::engine::dagger::Options {
        out: out.clone(),
        resume,
        threads,
        halt: Default::default(),
        person: None,
    };
    let progress = hypodagger_runs::engine::progress::Progress::new(false);
    match interruptible(py, || hypodagger_runs::envs::run_dagger(&cfg, &opts, &progress))? {
        (o, false) if !o.stopped => Ok(o.already_finished),
        (o, true) if !o.stopped => Err(PyKeyboardInterrupt::new_err(format!(
            "interrupted as the run finished: {} is complete",
            out.display()
        ))),
        _ => {
            let partial = hypodagger_runs::engine::outdir::partial_path(&out);
            let done = hypodagger_runs::engine::dagger::checkpointed(&partial);
            let rounds: Vec<String> =
                done.iter().map(|(l, seed, m, r)| format!("{l} seed {seed} {}: {r}", m.as_str())).collect();
            Err(PyKeyboardInterrupt::new_err(format!(
                "interrupted: finished rounds are checkpointed in {} ({}); hypodagger.dagger(..., resume=True) continues the run",
                partial.display(),
                if rounds.is_empty() { "none yet".to_string() } else { rounds.join(", ") }
            )))
        }
    }
}

/// Play a table config into the folder `out`, as `hypodagger table --env
/// ENV --config … --out …` does, and print the table. `toml`: the config's
/// text (`None`: the env's embedded default); `overrides`: a JSON object
/// merged into it; files it names are read relative to `base`. Ctrl-C is
/// raised once the table is played (it is not checkpointed: nothing is
/// written then).
#[pyfunction]
#[pyo3(signature = (out, env="minesweeper", toml=None, overrides=None, base=None, origin="the table config"))]
fn run_table(
    py: Python<'_>,
    out: Option<std::path::PathBuf>,
    env: &str,
    toml: Option<&str>,
    overrides: Option<&str>,
    base: Option<std::path::PathBuf>,
    origin: &str,
) -> PyResult<std::path::PathBuf> {
    let entry = hypodagger_runs::envs::env_entry(env).map_err(|e| value_error(e.0))?;
    let text = merged(toml.unwrap_or(entry.table_toml), overrides, origin)?;
    let base = base.unwrap_or_else(|| ".".into());
    let job = (entry.parse_table)(&text, origin, &base).map_err(|e| value_error(e.0))?;
    let dir = out.unwrap_or_else(|| std::path::Path::new("runs/out").join(job.name()));
    hypodagger_runs::engine::outdir::check_replaceable(&dir).map_err(|e| value_error(e.0))?;
    let progress = hypodagger_runs::engine::progress::Progress::new(false);
    let t0 = std::time::Instant::now();
    let (result, interrupted) = interruptible(py, || job.run(&progress))?;
    if interrupted {
        return Err(PyKeyboardInterrupt::new_err(format!(
            "interrupted: the table was not written ({} is as it was)",
            dir.display()
        )));
    }
    hypodagger_runs::cli::write_table(&result, &dir, t0).map_err(engine_error)?;
    Ok(dir)
}

/// Run a command line of the `hypodagger` binary in this process (`args`
/// without the program name), without the GIL; Ctrl-C asks it to stop at
/// its next safe point (`KeyboardInterrupt`). The Python package runs
/// `sweep` and `report` through it.
#[pyfunction]
fn run_command(py: Python<'_>, args: Vec<String>) -> PyResult<()> {
    let argv: Vec<String> = std::iter::once("hypodagger".to_string()).chain(args).collect();
    match interruptible(py, || hypodagger_runs::run_command(&argv))? {
        ((), false) => Ok(()),
        // A stop the command honoured is its Interrupted error, raised above.
        ((), true) => {
            Err(PyKeyboardInterrupt::new_err("interrupted as the command finished: its output is complete"))
        }
    }
}

/// The minesweeper of a config, as a Gymnasium env's core: observations are
/// the 8 neighbours' local templates (the paper's agents read these:
/// `[features]`), actions the 8 neighbours (N, NE, E, SE, S, SW, W, NW).
#[pyclass(module = "hypodagger._hypodagger")]
pub struct MinesweeperCore {
    cfg: RunConfig,
    env: Minesweeper,
    trials: Vec<TrialSpec>,
    experts: Vec<(String, Owned<dyn Expert<Minesweeper> + Send>)>,
    episode_seed: u64,
    /// The episode's idle actions and the reward's terms.
    ep: Episode,
    /// `obs = "maps"`: whole-board channels instead of the templates.
    maps: Option<FeatureMaps>,
}

/// The whole-board channels of `obs = "maps"`, in this order.
pub const MAP_CHANNELS: [&str; 5] = ["inverse_distance", "coverage", "probability", "opened", "agent"];

impl MinesweeperCore {
    /// `obs = "maps"`: `MAP_CHANNELS` over the whole board, row-major:
    /// the inverse distance transform of the cells any consistent pose
    /// covers, whether some pose covers the cell, the share of poses that
    /// do, 1 on opened cells, 1 on the agent's cell. The agent's own belief
    /// and what it saw: nothing of the hidden structure.
    fn map_observation(&mut self) -> Vec<f32> {
        let s = self.env.state();
        let maps = self.maps.as_mut().expect("obs = maps");
        maps.update(s.hypotheses(), true);
        let cells = s.opened().rows() * s.opened().cols();
        let mut out = Vec::with_capacity(MAP_CHANNELS.len() * cells);
        out.extend(maps.idt.as_slice().iter().map(|&v| v as f32));
        out.extend(maps.probability.as_slice().iter().map(|&p| if p > 0.0 { 1.0f32 } else { 0.0 }));
        out.extend(maps.probability.as_slice().iter().map(|&p| p as f32));
        out.extend(s.opened().as_slice().iter().map(|o| if o.is_some() { 1.0f32 } else { 0.0 }));
        let agent = 4 * cells + s.opened().index(s.current());
        out.resize(5 * cells, 0.0);
        out[agent] = 1.0;
        out
    }

    fn obs(&mut self) -> Vec<f32> {
        if self.maps.is_some() {
            self.map_observation()
        } else {
            self.observation()
        }
    }

    /// The 8 neighbour templates, row-major, each `channels x size x size`
    /// (off-board neighbours: the padding).
    fn observation(&self) -> Vec<f32> {
        let f = &self.cfg.features;
        let s = self.env.state();
        let dim = f.dim();
        let on: Vec<Option<Cell>> =
            DIRECTIONS.iter().map(|&(dr, dc)| s.opened().offset(s.current(), dr, dc)).collect();
        let centres: Vec<Cell> = on.iter().flatten().copied().collect();
        // One pass for the templates of every neighbour on the board (they
        // share a 5 x 5 window), then the padding of those off it.
        let mut patches = Vec::with_capacity(centres.len() * dim);
        f.extract_local_many(s.hypotheses(), s.current(), &centres, s, &mut patches);
        let mut out = Vec::with_capacity(8 * dim);
        let mut next = patches.chunks(dim);
        for c in &on {
            match c {
                Some(_) => out.extend(next.next().expect("one patch per centre").iter().map(|&v| v as f32)),
                None => out.extend(std::iter::repeat_n(f.padding as f32, dim)),
            }
        }
        out
    }

    /// How the episode ended (`None`: it goes on).
    fn outcome(&self) -> Option<Outcome> {
        self.ep.outcome(self.env.outcome())
    }

    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("hypotheses", self.env.state().hypotheses().len())?;
        self.ep.fill_info(&d, self.env.actions_taken(), self.env.outcome())?;
        let c = self.env.state().current();
        d.set_item("cell", (c.row, c.col))?;
        Ok(d)
    }

    /// The cell of action `a` from the current one, if on the board.
    fn target(&self, a: usize) -> Option<Cell> {
        let s = self.env.state();
        let (dr, dc) = DIRECTIONS[a];
        s.opened().offset(s.current(), dr, dc)
    }

    /// The index of expert `name` in `self.experts`, built on first use.
    fn expert(&mut self, name: &str) -> PyResult<usize> {
        if let Some(i) = self.experts.iter().position(|(n, _)| n == name) {
            return Ok(i);
        }
        // The seed the table's players get, so an expert asked here moves
        // as `hypodagger table` and `episode` play it.
        let seed = derive(self.cfg.seed, "heuristic", 0);
        let mut x = experts::by_name_with(name, seed, &self.cfg.optimal).ok_or_else(|| {
            value_error(format!(
                "expert {name:?}: not a minesweeper expert (info-gain, oracle, heuristic, optimal)"
            ))
        })?;
        if name == "optimal" {
            hypodagger_experts::optimal::preflight(&self.env, &self.cfg.optimal)
                .map_err(|e| value_error(format!("expert \"optimal\": {e}")))?;
        }
        x.reset(self.episode_seed);
        self.experts.push((name.to_string(), Owned::new(x)));
        Ok(self.experts.len() - 1)
    }
}

#[pymethods]
impl MinesweeperCore {
    #[new]
    #[pyo3(signature = (toml=None, overrides=None, action_cost=0.0, failure_penalty=0.0, origin="the config", obs="templates"))]
    fn new(
        toml: Option<&str>,
        overrides: Option<&str>,
        action_cost: f64,
        failure_penalty: f64,
        origin: &str,
        obs: &str,
    ) -> PyResult<Self> {
        if obs != "templates" && obs != "maps" {
            return Err(value_error(format!("obs = {obs:?}: \"templates\" (the paper's local templates) or \"maps\" (whole-board channels)")));
        }
        let ep = Episode::new(action_cost, failure_penalty)?;
        let cfg = config(toml, overrides, origin)?;
        let env = board::env(&cfg).map_err(value_error)?;
        let trials = board::protocol(&cfg, &env);
        let (cfg_rows, cfg_cols) = (cfg.board.rows, cfg.board.cols);
        Ok(MinesweeperCore {
            cfg,
            env,
            trials,
            experts: Vec::new(),
            episode_seed: 0,
            ep,
            maps: (obs == "maps").then(|| FeatureMaps::new(cfg_rows, cfg_cols)),
        })
    }

    /// `(8, channels, size, size)` for the templates; `(5, rows, cols)`
    /// for `obs = "maps"` (`MAP_CHANNELS`).
    #[getter]
    fn obs_shape(&self) -> Vec<usize> {
        if self.maps.is_some() {
            return vec![MAP_CHANNELS.len(), self.cfg.board.rows, self.cfg.board.cols];
        }
        let f = &self.cfg.features;
        vec![8, f.channels(), f.size, f.size]
    }

    /// The channels of `obs = "maps"` by name (empty for the templates).
    #[getter]
    fn map_channels(&self) -> Vec<&'static str> {
        if self.maps.is_some() {
            MAP_CHANNELS.to_vec()
        } else {
            Vec::new()
        }
    }

    /// The value of template cells off the board.
    #[getter]
    fn padding(&self) -> f64 {
        self.cfg.features.padding
    }

    /// The test protocol's trials (`reset(trial=i)` plays trial `i`).
    #[getter]
    fn n_trials(&self) -> usize {
        self.trials.len()
    }

    #[getter]
    fn board(&self) -> (usize, usize) {
        (self.cfg.board.rows, self.cfg.board.cols)
    }

    #[getter]
    fn max_actions(&self) -> usize {
        self.cfg.board.max_actions
    }

    /// The config's base seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.cfg.seed
    }

    /// Start an episode: drawn from `seed` (never a test trial; one the
    /// start alone solves is redrawn), or the test protocol's trial `trial`
    /// (its pose and start, as the Rust table plays it; `info["outcome"]`
    /// is already `success` for a trial the start solves). Returns the
    /// observation and the info dict.
    ///
    /// `exact`: the episode `hypodagger episode --seed SEED` plays, as it
    /// plays it (not redrawn when the start solves it).
    #[pyo3(signature = (seed, trial=None, exact=false))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
        trial: Option<usize>,
        exact: bool,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        match trial {
            None if exact => self.env.reset(seed),
            // A start whose free opening alone names the pose (about 0.5% on
            // the default board) is solved before any action: such an
            // episode has nothing to decide, and Gymnasium's reset may not
            // return a finished one, so it is redrawn (deterministically).
            None => {
                let mut k = 0;
                self.env.reset(seed);
                while self.env.outcome().is_some() && k < 1000 {
                    k += 1;
                    self.env.reset(derive(seed, "solved-at-start", k));
                }
            }
            Some(i) => {
                let t = self.trials.get(i).ok_or_else(|| {
                    value_error(format!(
                        "options trial = {i}: the test protocol has {} trials (0 to {})",
                        self.trials.len(),
                        self.trials.len().saturating_sub(1)
                    ))
                })?;
                self.env.reset_to(t.pose_id, t.start).map_err(value_error)?;
            }
        }
        // A protocol trial's experts get the seed the table gives them.
        self.episode_seed = trial.map_or(seed, |i| derive(self.cfg.seed, "trial", i as u64));
        self.ep.start();
        for (_, x) in &mut self.experts {
            x.get().reset(self.episode_seed);
        }
        let info = self.info(py)?;
        if let Some(t) = trial.map(|i| self.trials[i]) {
            info.set_item("pose_index", t.pose_index)?;
            info.set_item("start_index", t.start_index)?;
        }
        Ok((self.obs().into_pyarray(py), info))
    }

    /// Take action `action` (0-7: N, NE, E, SE, S, SW, W, NW). An action
    /// that would leave the board moves nothing but spends one action of
    /// the budget (`info["legal"]` is false; `action_masks()` avoids it).
    /// Reward: 1 on success, else 0, less `action_cost` per action and
    /// `failure_penalty` on failure.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyDict>)> {
        self.ep.check_running("step", self.env.outcome())?;
        let a = usize::try_from(action).ok().filter(|&a| a < 8).ok_or_else(|| {
            value_error(format!("action {action}: must be 0 to 7 (N, NE, E, SE, S, SW, W, NW)"))
        })?;
        let budget = self.cfg.board.max_actions;
        let ((terminated, truncated), legal) = match self.target(a) {
            Some(to) => {
                let st = self.env.step(to).map_err(value_error)?;
                (self.ep.acted(st, self.env.actions_taken(), budget), true)
            }
            None => (self.ep.idled(self.env.actions_taken(), budget), false),
        };
        let reward = self.ep.reward(self.outcome());
        let info = self.info(py)?;
        info.set_item("legal", legal)?;
        Ok((self.obs().into_pyarray(py), reward, terminated, truncated, info))
    }

    /// Which of the 8 actions stay on the board (sb3-contrib's MaskablePPO
    /// convention).
    fn action_masks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        (0..8).map(|a| self.target(a).is_some()).collect::<Vec<bool>>().into_pyarray(py)
    }

    /// The action expert `name` takes in the current state (`None`: it
    /// declines). Only an expert that declares it reads the truth.
    fn expert_action(&mut self, name: &str) -> PyResult<Option<usize>> {
        self.ep.check_running("expert_action", self.env.outcome())?;
        let i = self.expert(name)?;
        let Decision::Act(to) = query(self.experts[i].1.get(), &self.env) else { return Ok(None) };
        let s = self.env.state();
        let d = (to.row as isize - s.current().row as isize, to.col as isize - s.current().col as isize);
        Ok(DIRECTIONS.iter().position(|&x| x == d))
    }

    /// Whether expert `name` reads the hidden truth (only the oracle does;
    /// the Rust `query` hands it over, nothing else can).
    fn reads_truth(&mut self, name: &str) -> PyResult<bool> {
        let i = self.expert(name)?;
        Ok(self.experts[i].1.get().reads_truth())
    }

    /// The cost-to-go `Q(s, a)` expert `name` gives each of the 8 actions
    /// here (NaN where it prices none, as off the board); `optimal` gives
    /// the exact `Q*` (E[actions] + F x P(mine), acting optimally after).
    fn expert_q<'py>(&mut self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.ep.check_running("expert_q", self.env.outcome())?;
        let i = self.expert(name)?;
        let costs = hypodagger::policy::query_costs(self.experts[i].1.get(), &self.env)
            .ok_or_else(|| value_error(format!("expert {name:?} gives no cost-to-go (optimal does)")))?;
        let mut q = vec![f64::NAN; 8];
        for (cell, v) in costs {
            if let Some(a) = (0..8).find(|&a| self.target(a) == Some(cell)) {
                q[a] = v;
            }
        }
        Ok(q.into_pyarray(py))
    }

    /// The board as text: `.` unopened, digits opened, `X` an opened mine,
    /// `@` the agent's cell.
    /// The paper's Figure 1 as an RGB array `(height, width, 3)`: the board
    /// as the agent sees it and the inverse distance transform of its
    /// hypothesis set, and — only with `truth` — the hidden structure
    /// between them (a picture for people; no agent reads it).
    fn render_rgb<'py>(&self, py: Python<'py>, truth: bool) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        use hypodagger_runs::envs::minesweeper::render;
        let mut maps = FeatureMaps::new(self.cfg.board.rows, self.cfg.board.cols);
        let f = render::frame(&self.env, self.env.actions_taken(), &mut maps);
        let cv = render::panels(&f, if truth { &[0, 1, 2] } else { &[0, 2] });
        let flat = numpy::PyArray1::from_slice(py, cv.rgb());
        flat.reshape([cv.height, cv.width, 3]).map_err(|e| value_error(format!("render: {e}")))
    }

    fn render_ansi(&self) -> String {
        let s = self.env.state();
        let mut out = String::new();
        for r in 0..s.rows() {
            for c in 0..s.cols() {
                let cell = Cell::new(r, c);
                let ch = match s.opened()[cell] {
                    _ if cell == s.current() && self.env.outcome().is_none() => '@',
                    Some(n) if n as usize == MINE_OUTCOME => 'X',
                    Some(n) => char::from(b'0' + n),
                    None => '.',
                };
                out.push(ch);
                out.push(' ');
            }
            out.pop();
            out.push('\n');
        }
        out
    }
}

/// Register a learner written in Python as external learner `name`:
/// `factory(seed)` returns a fresh estimator with `fit(X, y)` and
/// `decision_function(X)` or `predict_proba(X)`. A DAgger config then names
/// it as `model = { type = "external", name = NAME }`.
#[pyfunction]
fn register_learner(name: String, factory: Py<PyAny>) -> PyResult<()> {
    hypodagger::check::file_name("learner name", &name).map_err(value_error)?;
    learner::register(name, factory);
    Ok(())
}

/// `stat` ("mean" or "iqm") of `scores` (tasks x runs) with its
/// `confidence` percentile interval from `reps` stratified bootstrap
/// resamples, seeded: the statistics `hypodagger report` prints
/// ([`hypodagger::stats::stratified_bootstrap`]). Returns (point, low, high).
#[pyfunction]
#[pyo3(signature = (scores, stat="mean", reps=50_000, confidence=0.95, seed=0))]
fn bootstrap(
    scores: Vec<Vec<f64>>,
    stat: &str,
    reps: usize,
    confidence: f64,
    seed: u64,
) -> PyResult<(f64, f64, f64)> {
    if scores.is_empty() || scores.iter().any(|t| t.is_empty()) {
        return Err(value_error("scores: every task needs at least one run"));
    }
    if scores.iter().flatten().any(|x| !x.is_finite()) {
        return Err(value_error("scores: a score is not a finite number"));
    }
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(value_error(format!("confidence = {confidence}: between 0 and 1")));
    }
    if reps == 0 {
        return Err(value_error("reps = 0: must be at least 1"));
    }
    let f: fn(&hypodagger::stats::Scores) -> f64 = match stat {
        "mean" => hypodagger::stats::mean,
        "iqm" => hypodagger::stats::iqm,
        _ => return Err(value_error(format!("stat = {stat:?}: \"mean\" or \"iqm\""))),
    };
    let i = hypodagger::stats::stratified_bootstrap(&scores, f, reps, confidence, seed);
    Ok((i.point, i.low, i.high))
}

/// Where `hypodagger sweep SPEC` writes without `--out`:
/// `runs/out/sweeps/<the spec's name>`.
#[pyfunction]
fn sweep_dir(spec: std::path::PathBuf) -> PyResult<std::path::PathBuf> {
    let sw = hypodagger_runs::sweep::Sweep::load(&spec).map_err(|e| value_error(e.0))?;
    Ok(std::path::Path::new("runs/out/sweeps").join(&sw.spec.name))
}

/// The embedded default config (TOML) of `env`: the table's (`kind =
/// "table"`, as `cargo run` plays it) or the DAgger loop's (`"dagger"`).
#[pyfunction]
#[pyo3(signature = (env="minesweeper", kind="table"))]
fn default_config(env: &str, kind: &str) -> PyResult<&'static str> {
    let entry = hypodagger_runs::envs::env_entry(env).map_err(|e| value_error(e.0))?;
    match kind {
        "table" => Ok(entry.table_toml),
        "dagger" => Ok(entry.dagger_toml),
        _ => Err(value_error(format!("kind = {kind:?}: \"table\" or \"dagger\""))),
    }
}

#[pymodule]
fn _hypodagger(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<MinesweeperCore>()?;
    m.add_class::<clutter::ClutterCore>()?;
    m.add_function(wrap_pyfunction!(default_config, m)?)?;
    m.add_function(wrap_pyfunction!(run_dagger, m)?)?;
    m.add_function(wrap_pyfunction!(run_table, m)?)?;
    m.add_function(wrap_pyfunction!(run_command, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_dir, m)?)?;
    m.add_function(wrap_pyfunction!(bootstrap, m)?)?;
    m.add_function(wrap_pyfunction!(register_learner, m)?)?;
    m.add("BUILD", hypodagger_runs::engine::outdir::BUILD)?;
    Ok(())
}
