//! `hypodagger dagger`: the DAgger loop over one or more learners and seeds,
//! against behaviour cloning on the same number of expert labels, with
//! per-round checkpoints, `--resume`, learning curves (CSV, JSON, SVG, PNG)
//! and the selected models.
//!
//! Run folder:
//!
//! | file | what |
//! |---|---|
//! | `config.toml` | the resolved config (`--resume` checks it) |
//! | `curve.csv`, `curve.json` | one row per learner, method (`dagger`/`bc`), seed and round; byte-reproducible |
//! | `curve.svg`, `curve.png` | success rate and mean actions against round and against expert labels |
//! | `timing.csv` | fit seconds per round (wall time, so not reproducible) |
//! | `models/` | the selected model of each learner and seed |
//! | `checkpoints/` | one file per learner, seed and method, rewritten atomically each round |
//!
//! [`config`] holds the config, [`checkpoint`] the checkpoints, [`curves`]
//! the output writers; what an env contributes is a [`Task`], run by the
//! env's [`RunDagger`].

mod checkpoint;
pub mod config;
pub mod curves;

pub use config::{DaggerConfig, LearnerEntry, LoopConfig};
pub use curves::{curve_csv, figure, learner_names, summaries, summary_text, Summary};

use crate::engine::progress::Progress;
use crate::UsageError;
pub use checkpoint::checkpointed;
use checkpoint::{ckpt_path, fnv, load_ckpt, save_ckpt};
use curves::write_outputs;
use hypodagger::dagger::{expert_states, Dagger, DaggerSettings, DaggerState, Query, RoundMetrics, Schedule};
use hypodagger::io::write_atomic;
use hypodagger::seed::derive;
use hypodagger::task::{Proto, Task};
use hypodagger::Env;
use hypodagger::{Learner, Model};
use hypodagger_policies::{Decoder, DecoderKind, Decoding};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Dagger,
    /// Behaviour cloning on the same number of labels.
    Bc,
}

impl Method {
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Dagger => "dagger",
            Method::Bc => "bc",
        }
    }
}

/// One learner's run on one seed with one method.
#[derive(Serialize)]
pub struct RunResult {
    pub learner: String,
    pub decoder: String,
    pub model: String,
    pub method: Method,
    /// Which states the run labelled (BC: all of its expert roll-ins).
    pub query: Query,
    pub seed: u64,
    pub curve: Vec<RoundMetrics>,
    pub selected_round: usize,
    #[serde(skip)]
    pub fit_seconds: Vec<f64>,
    #[serde(skip)]
    pub selected_model: Option<Box<dyn Model>>,
}

/// A learner plugged into the loop: from a config entry, or written outside
/// the crates (see `runs/examples/custom_learner.rs`).
pub struct Plugged<Sp> {
    pub name: String,
    pub decoder: DecoderKind,
    /// What the curve files call the model (`svm`, `mlp`, `knn`, …).
    pub model_type: String,
    /// The env's action space with its features.
    pub space: Sp,
    pub learner: Box<dyn Learner>,
    /// Which states its DAgger run labels; `None`: the config's `[dagger] query`.
    pub query: Option<Query>,
}

/// Shared, precomputed pieces.
struct Shared<E: Env> {
    eval: Proto<E>,
    validation: Proto<E>,
    heldout: Vec<(E::State, E::Action)>,
}

// ---- one job -----------------------------------------------------------------

struct JobCtx<'a, K: Task> {
    task: &'a K,
    cfg: &'a DaggerConfig,
    plugged: &'a [Plugged<K::Space>],
    shared: &'a Shared<K::E>,
    /// Where checkpoints go; `None`: no checkpoints.
    dir: Option<&'a Path>,
    digest: u64,
    halt: Halt,
}

/// A job's result: its runs, `None` if stopped early, or the error.
type JobOutcome = anyhow::Result<Option<Vec<RunResult>>>;

/// Run (or resume) one learner on one seed: DAgger, then the BC baseline.
/// Returns `None` if it stopped early (`--stop-after`).
/// `on_round` gets a status line after every round, `warn` a warning.
fn run_job<K: Task>(
    ctx: &JobCtx<K>,
    li: usize,
    seed: u64,
    on_round: &dyn Fn(&str),
    warn: &dyn Fn(&str),
) -> JobOutcome {
    let cfg = ctx.cfg;
    let entry = &ctx.plugged[li];
    let kind = entry.decoder;
    let decoding = Decoding {
        space: entry.space.clone(),
        decoder: Decoder {
            kind,
            extra_negatives: if kind == DecoderKind::Be { cfg.dagger.be_negatives } else { 0 },
            declines: cfg.dagger.b8_declines,
            graded: cfg.dagger.graded.filter(|_| kind != DecoderKind::Mc),
        },
    };
    let learner = entry.learner.as_ref();
    let run_seed = derive(cfg.seed, "dagger-seed", seed);
    let mut env = ctx.task.make_env()?;
    let mut eval_env = ctx.task.make_eval_env()?;
    let mut expert = ctx.task.make_expert(&env, derive(run_seed, "expert", 0));
    let mut out = Vec::new();
    let mut targets: Vec<usize> = Vec::new();
    let methods: &[Method] =
        if cfg.dagger.baseline { &[Method::Dagger, Method::Bc] } else { &[Method::Dagger] };
    for &method in methods {
        let bc_schedule = Schedule::Constant { beta: 1.0 };
        let schedule = if method == Method::Bc { &bc_schedule } else { &cfg.dagger.schedule };
        let settings = DaggerSettings {
            rounds: if method == Method::Bc { targets.len() } else { cfg.dagger.rounds },
            episodes_per_round: cfg.dagger.episodes_per_round,
            label_budget: cfg.dagger.label_budget,
            warm_start: cfg.dagger.warm_start && learner.supports_warm_start(),
            selection: cfg.dagger.selection,
            seed: run_seed,
            // BC labels every state of its expert roll-ins; DAgger uses the learner's rule.
            query: match method {
                Method::Bc => Query::All,
                Method::Dagger => entry.query.as_ref().unwrap_or(&cfg.dagger.query).clone(),
            },
        };
        let path = ctx.dir.map(|d| ckpt_path(d, &entry.name, seed, method));
        let loaded = match &path {
            Some(p) => load_ckpt(p, ctx.digest)?,
            None => None,
        };
        let (mut state, mut fits) = loaded.unwrap_or_else(|| {
            (DaggerState::new(hypodagger::dagger::Decode::empty_dataset(&decoding)), Vec::new())
        });
        let mut dagger = Dagger {
            env: &mut env,
            expert: expert.as_mut(),
            decode: &decoding,
            learner,
            schedule,
            settings: &settings,
            eval: ctx.shared.eval.as_ref(),
            eval_env: eval_env.as_mut(),
            validation: ctx.shared.validation.as_ref(),
            heldout: &ctx.shared.heldout,
            label_targets: if method == Method::Bc { Some(&targets) } else { None },
            stream: method.as_str(),
        };
        while !dagger.done(&state) {
            if ctx.halt.stop_after.is_some_and(|k| state.next_round > k)
                || crate::engine::interrupt::requested()
            {
                return Ok(None);
            }
            if let Some(k) = ctx.halt.fail_after.filter(|&k| state.next_round > k) {
                anyhow::bail!("{} seed {seed}: simulated failure after round {k} (--fail-after)", entry.name);
            }
            let m = match dagger.round(&mut state) {
                // A person quit: the finished rounds are checkpointed; stop like an interruption.
                Err(hypodagger::dagger::DaggerError::Stopped { .. }) => return Ok(None),
                r => r,
            };
            let m = m.map_err(|e| match e {
                // Round 0 with no labels: the expert never acted, which a
                // config can cause (perception finding nothing to act on).
                hypodagger::dagger::DaggerError::Fit { round: 0, source: hypodagger::LearnError::Empty } => {
                    anyhow::Error::new(UsageError(format!(
                        "{} seed {seed}: no expert labels in round 0: the {} expert acted in no state; \
                         check the settings that decide what it can act on",
                        entry.name, ctx.cfg.expert
                    )))
                }
                e => e.into(),
            })?;
            fits.push(m.fit_seconds);
            for u in &m.unconverged {
                warn(&format!(
                    "{} seed {seed} {} round {}: the solver stopped at its iteration cap before converging ({u}); raise the cap or loosen the tolerance",
                    entry.name,
                    method.as_str(),
                    m.round
                ));
            }
            if let Some(p) = &path {
                save_ckpt(p, ctx.digest, &entry.name, method, seed, &state, &fits)?;
            }
            on_round(&format!(
                "{} seed {seed} {} round {}/{}: success {:.2}, labels {}, {} samples, fit {:.2}s",
                entry.name,
                method.as_str(),
                m.round + 1,
                settings.rounds,
                m.eval.success_rate,
                m.labels_total,
                m.dataset_size,
                m.fit_seconds
            ));
        }
        if method == Method::Dagger {
            targets = state.curve.iter().map(|m| m.labels_total).collect();
        }
        let (selected_round, selected_model) = match state.best.take() {
            Some((r, m)) => (r, Some(m)),
            None => (0, None),
        };
        out.push(RunResult {
            learner: entry.name.clone(),
            decoder: entry.decoder.as_str().into(),
            model: entry.model_type.clone(),
            method,
            query: settings.query.clone(),
            seed,
            curve: state.curve,
            selected_round,
            fit_seconds: fits,
            selected_model,
        });
    }
    Ok(Some(out))
}

// ---- the command -----------------------------------------------------------

/// Options of `hypodagger dagger`.
pub struct Options {
    pub out: PathBuf,
    pub resume: bool,
    pub threads: usize,
    /// Test hooks: end every run early.
    pub halt: Halt,
    /// The person `expert = "human"` asks (the terminal, or a script); the
    /// jobs then run one at a time.
    pub person: Option<Person>,
}

/// A person as the expert, as the env that asks them holds one (the
/// minesweeper's terminal or key script): the engine only passes it on to
/// the env's tasks and runs their jobs one at a time.
pub type Person = std::sync::Arc<dyn std::any::Any + Send + Sync>;

/// What an env's [`RunDagger`] gives back: the runs in job order, whether a
/// test hook stopped them, and the board the test protocol was played on
/// where it is not the training one.
pub struct Jobs {
    pub runs: Vec<RunResult>,
    pub stopped: bool,
    pub test_board: Option<TestBoard>,
}

/// An evaluation env other than the training one (the transfer protocol).
#[derive(Clone, Debug)]
pub struct TestBoard {
    /// For figure titles, e.g. `20 x 20`.
    pub size: String,
    /// For `curve.json`, e.g. `20 x 20 (budget 400)`.
    pub label: String,
}

/// Runs the DAgger jobs of a config on its env (an env entry's part).
pub type RunDagger = fn(&DaggerConfig, &Engine) -> anyhow::Result<Jobs>;

/// Test hooks that end every run after a round: as if interrupted
/// (`stop_after`, resumable) or as if that round had failed (`fail_after`).
#[derive(Clone, Copy, Debug, Default)]
pub struct Halt {
    pub stop_after: Option<usize>,
    pub fail_after: Option<usize>,
}

/// What a finished run wrote.
pub struct Outcome {
    pub summaries: Vec<Summary>,
    pub dir: PathBuf,
    pub stopped: bool,
    /// `--resume` found the run in `dir` finished (same config): nothing ran.
    pub already_finished: bool,
}

fn first_difference(a: &str, b: &str) -> String {
    for (i, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            return format!("line {}: `{}` there, `{}` here", i + 1, x.trim(), y.trim());
        }
    }
    "their lengths differ".into()
}

/// What a person's earlier work in `dir` is (a human run's checkpointed
/// rounds in `DIR.partial/`, or a finished run with their answers), in
/// words; `None` when there is none.
pub fn persons_work(dir: &Path) -> Option<String> {
    let partial = crate::engine::outdir::partial_path(dir);
    let mut found = Vec::new();
    if partial.join("config.toml").is_file() {
        let rounds: usize = checkpointed(&partial).iter().map(|c| c.3).sum();
        found.push(format!(
            "an unfinished run in {} ({} checkpointed)",
            partial.display(),
            crate::engine::progress::plural(rounds, "round")
        ));
    }
    if dir.join(crate::engine::outdir::MARKER).is_file() && dir.join("person.jsonl").is_file() {
        found.push(format!("a finished run with a person's answers in {}", dir.display()));
    }
    (!found.is_empty()).then(|| found.join(" and "))
}

/// Move a person's earlier work in `dir` aside for `--restart`: `DIR.partial`
/// and a finished `DIR` each to the first free `<name>.restarted-N`, never
/// over anything. Returns where they went.
pub fn set_aside(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut moved = Vec::new();
    let partial = crate::engine::outdir::partial_path(dir);
    for (from, mark) in [(partial, "config.toml"), (dir.to_path_buf(), "person.jsonl")] {
        if !from.join(mark).is_file() {
            continue;
        }
        let name = from.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        let to = (1..)
            .map(|k| from.with_file_name(format!("{name}.restarted-{k}")))
            .find(|p| !p.exists())
            .expect("a free name");
        std::fs::rename(&from, &to).map_err(|e| anyhow::anyhow!("{}: {e}", from.display()))?;
        moved.push(to);
    }
    Ok(moved)
}

/// Run (or with `opts.resume` continue) the config's DAgger runs. The run is
/// built in `DIR.partial/` and replaces `opts.out` only once it has finished
/// ([`crate::engine::outdir`]); `--resume` continues `DIR.partial/` and deletes nothing.
pub fn run(
    cfg: &DaggerConfig,
    opts: &Options,
    progress: &Progress,
    jobs: RunDagger,
) -> anyhow::Result<Outcome> {
    if cfg.expert == config::HUMAN && opts.person.is_none() {
        return Err(UsageError(
            "expert = \"human\": no person to ask (run `hypodagger dagger` in a terminal, or give --script KEYS)"
                .into(),
        )
        .into());
    }
    let dir = &opts.out;
    let toml_text = cfg.to_toml();
    let digest = fnv(toml_text.as_bytes());
    let same_config = |saved: &Path, whose: &str| -> Result<(), UsageError> {
        let old = std::fs::read_to_string(saved).map_err(|e| {
            UsageError(format!(
                "--resume {}: no run to resume there ({}: {e})",
                dir.display(),
                saved.display()
            ))
        })?;
        if old != toml_text {
            return Err(UsageError(format!(
                "--resume {}: the {whose} there was made by a different config ({}); resume with the same config or use another --out",
                dir.display(),
                first_difference(&old, &toml_text)
            )));
        }
        Ok(())
    };
    let staged = if opts.resume {
        match crate::engine::outdir::Staged::unfinished(dir)? {
            Some(st) => {
                same_config(&st.path().join("config.toml"), "unfinished run")?;
                // Check every checkpoint before any run continues, so a corrupt
                // one stops the resume before anything is written.
                for l in &cfg.learners {
                    for &seed in &cfg.seeds {
                        for m in [Method::Dagger, Method::Bc] {
                            load_ckpt(&ckpt_path(st.path(), &l.name, seed, m), digest)?;
                        }
                    }
                }
                st
            }
            None => {
                same_config(&dir.join("config.toml"), "run")?;
                return Ok(Outcome {
                    summaries: Vec::new(),
                    dir: dir.clone(),
                    stopped: false,
                    already_finished: true,
                });
            }
        }
    } else {
        let st = crate::engine::outdir::Staged::fresh(dir, &crate::engine::outdir::note)?;
        write_atomic(&st.path().join("config.toml"), toml_text.as_bytes())?;
        st
    };
    let engine = Engine {
        dir: Some(staged.path()),
        digest,
        halt: opts.halt,
        threads: if opts.person.is_some() { 1 } else { opts.threads },
        progress,
        person: opts.person.clone(),
    };
    let Jobs { runs, stopped, test_board } = jobs(cfg, &engine)?;
    if stopped {
        return Ok(Outcome {
            summaries: Vec::new(),
            dir: dir.clone(),
            stopped: true,
            already_finished: false,
        });
    }
    write_outputs(cfg, &runs, test_board.as_ref(), staged.path())?;
    staged.commit("dagger")?;
    Ok(Outcome { summaries: summaries(&runs), dir: dir.clone(), stopped: false, already_finished: false })
}

/// How the jobs of one DAgger config run: where checkpoints go, on how many
/// threads, with which test hooks.
pub struct Engine<'a> {
    /// Where checkpoints go; `None`: no checkpoints.
    pub dir: Option<&'a Path>,
    /// The config's digest, recorded in checkpoints.
    pub digest: u64,
    pub halt: Halt,
    pub threads: usize,
    pub progress: &'a Progress,
    /// The person of `expert = "human"` (see [`Options::person`]).
    pub person: Option<Person>,
}

impl Engine<'_> {
    /// The jobs (learner x seed) of `task` on `threads` worker threads; results
    /// in job order, and whether a test hook stopped them.
    pub fn run<K: Task>(
        &self,
        task: &K,
        cfg: &DaggerConfig,
        plugged: &[Plugged<K::Space>],
    ) -> anyhow::Result<(Vec<RunResult>, bool)>
    where
        <K::E as Env>::State: Clone + Sync,
        <K::E as Env>::Action: Sync,
    {
        if cfg.expert == config::HUMAN && self.person.is_none() {
            return Err(
                UsageError("expert = \"human\": no person to ask (Engine::person is None)".into()).into()
            );
        }
        // Every learner's hyper-parameters, before any work (a plugged-in
        // learner's too; config learners were checked when the config loaded).
        for p in plugged {
            p.learner.validate().map_err(|e| UsageError(format!("learner {}: {e}", p.name)))?;
        }
        let mut env = task.make_env()?;
        let mut expert = task.make_expert(&env, derive(cfg.seed, "heldout-expert", 0));
        let heldout_seeds: Vec<u64> =
            (0..cfg.heldout_episodes as u64).map(|i| derive(cfg.seed, "heldout", i)).collect();
        let (eval, validation) = task.protocols(&mut env)?;
        let heldout = expert_states(&mut env, expert.as_mut(), &heldout_seeds);
        let shared = Shared { eval, validation, heldout };
        let jobs: Vec<(usize, u64)> =
            (0..plugged.len()).flat_map(|li| cfg.seeds.iter().map(move |&s| (li, s))).collect();
        let (dir, digest, halt, threads, progress) =
            (self.dir, self.digest, self.halt, self.threads, self.progress);
        let ctx = JobCtx { task, cfg, plugged, shared: &shared, dir, digest, halt };
        let results: Mutex<Vec<Option<JobOutcome>>> = Mutex::new((0..jobs.len()).map(|_| None).collect());
        let next = AtomicUsize::new(0);
        // After a job fails, the workers start no new ones (its error is reported).
        let failed = std::sync::atomic::AtomicBool::new(false);
        let per_job = (cfg.dagger.rounds * if cfg.dagger.baseline { 2 } else { 1 }) as u64;
        let items: Vec<(u64, String)> =
            plugged.iter().map(|p| (per_job * cfg.seeds.len() as u64, p.name.clone())).collect();
        let bars = progress.bars(&items);
        std::thread::scope(|sc| {
            for _ in 0..threads.clamp(1, jobs.len().max(1)) {
                sc.spawn(|| loop {
                    let j = next.fetch_add(1, Ordering::SeqCst);
                    if j >= jobs.len() || failed.load(Ordering::SeqCst) {
                        break;
                    }
                    let (li, seed) = jobs[j];
                    let bar = &bars.bars[li];
                    let on_round = |msg: &str| {
                        bar.inc();
                        bar.message(msg);
                    };
                    let r = run_job(&ctx, li, seed, &on_round, &|msg| bar.warn(msg));
                    if r.is_err() {
                        failed.store(true, Ordering::SeqCst);
                    }
                    results.lock().expect("no poisoned lock")[j] = Some(r);
                });
            }
        });
        bars.bars.iter().for_each(|b| b.finish());
        let mut runs = Vec::new();
        let mut stopped = false;
        let results = results.into_inner().expect("no poisoned lock");
        // The first failed job's error, in job order; without one every job ran.
        for r in results.into_iter().flatten() {
            match r {
                Ok(Some(v)) => runs.extend(v),
                Ok(None) => stopped = true,
                Err(e) => return Err(e),
            }
        }
        Ok((runs, stopped))
    }
}
