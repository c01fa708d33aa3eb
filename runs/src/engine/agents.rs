//! What every table-like command does with a [`TableTask`], whatever the
//! env: roll out the demonstrator and label its states for every decoder,
//! fit the learned agents, build any agent by name and play it.

use crate::UsageError;
use hypodagger::policy::{query, query_priced};
use hypodagger::rollout::{run_episode, EpisodeResult};
use hypodagger::seed::derive;
use hypodagger::task::{DynDecode, Player, TableTask};
use hypodagger::{Dataset, Decision, Env, EnvError, Expert, Model};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;
use std::collections::HashSet;
use std::time::Instant;

/// The demonstration datasets, one per decoder of the task.
pub struct Demos {
    /// (decoder name, its samples), in the task's decoder order.
    pub sets: Vec<(String, Dataset)>,
    pub expert: String,
    pub episodes: usize,
    /// States the demonstrator acted in (each labelled for every decoder).
    pub states: usize,
    pub expert_successes: usize,
    /// Distinct initial situations (pose and start) of the episodes.
    pub distinct_pairs: usize,
}

impl Demos {
    /// The samples of decoder `name`.
    pub fn get(&self, name: &str) -> Option<&Dataset> {
        self.sets.iter().find(|(n, _)| n == name).map(|(_, d)| d)
    }

    /// The samples of decoder `kind`, which every task labels.
    pub fn of(&self, kind: hypodagger_policies::DecoderKind) -> &Dataset {
        self.get(kind.as_str()).expect("the paper's decoders are labelled by every task")
    }

    /// What `table.json` records about the demonstrations.
    pub fn info(&self) -> serde_json::Value {
        let samples: serde_json::Map<String, serde_json::Value> =
            self.sets.iter().map(|(n, d)| (n.clone(), d.len().into())).collect();
        serde_json::json!({
            "expert": self.expert,
            "episodes": self.episodes,
            "expert_successes": self.expert_successes,
            "distinct_pairs": self.distinct_pairs,
            "states": self.states,
            "samples": samples,
        })
    }
}

/// Roll out the task's demonstrator for its demonstration episodes and label
/// every state it acted in for every decoder (negatives drawn from the
/// `be-negatives` stream of each episode). `progress` gets the episodes done.
///
/// Episodes run on [`PLAY_THREADS`] threads (the first on
/// `env`, the others on envs of their own, each with its own demonstrator
/// and decoders); every episode is reset and reseeded from its index, and the
/// samples are joined in episode order, so the datasets are the same bytes
/// whatever the thread count.
pub fn demonstrations<K: TableTask + Sync>(
    task: &K,
    env: &mut K::E,
    progress: impl FnMut(usize) + Send,
) -> Result<Demos, EnvError> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;
    let n = task.demo_episodes();
    let threads = play_threads(n);
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let progress = Mutex::new(progress);
    // Per episode: its samples per decoder, the states it acted in, whether
    // it won, its board and start key.
    type Episode = (Vec<Dataset>, usize, bool, (Option<usize>, u64));
    let slots: Vec<Mutex<Option<Episode>>> = (0..n).map(|_| Mutex::new(None)).collect();
    let worker = |first: &mut K::E| -> Result<(), EnvError> {
        let decs = task.decoders();
        let (_, mut first_expert) = task.demonstrator(first);
        // The mixture's other boards, each env with its own expert, made on first use.
        type Board<E> = Option<(E, Box<dyn Expert<E> + Send>)>;
        let mut others: Vec<Board<K::E>> = (0..task.demo_boards()).map(|_| None).collect();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            if i >= n {
                return Ok(());
            }
            let board = task.demo_board(i);
            let (env, expert) = match board {
                None => (&mut *first, &mut first_expert),
                Some(k) => {
                    let slot = others.get_mut(k).ok_or_else(|| {
                        EnvError::Config(format!(
                            "demonstration {i} names board {k} of {}",
                            task.demo_boards()
                        ))
                    })?;
                    if slot.is_none() {
                        let e = task.make_demo_env(k)?;
                        let (_, x) = task.demonstrator(&e);
                        *slot = Some((e, x));
                    }
                    let (e, x) = slot.as_mut().expect("made above");
                    (e, x)
                }
            };
            let key = (board, task.start_demo(env, i)?);
            expert.reset(derive(task.seed(), "train", i as u64));
            let mut rng = StdRng::seed_from_u64(derive(task.seed(), "be-negatives", i as u64));
            let mut sets: Vec<Dataset> = decs.iter().map(|(_, d)| d.empty_dataset()).collect();
            let mut states = 0;
            // Graded decoders label from the expert's prices, asked with the
            // label (configs that grade are refused unless the demonstrator
            // prices actions).
            let priced = decs.iter().any(|(_, dec)| dec.grades());
            let result = run_episode(
                env,
                |e| {
                    let (d, costs) = query_priced(expert.as_mut(), e, priced);
                    if let Decision::Act(a) = d {
                        states += 1;
                        for ((_, dec), set) in decs.iter().zip(sets.iter_mut()) {
                            match &costs {
                                Some(c) if dec.grades() => {
                                    dec.add_cost_samples(e.state(), c, set);
                                }
                                _ => {
                                    dec.add_samples(e.state(), a, &mut rng, set);
                                }
                            }
                        }
                    }
                    d
                },
                |_, _, _| {},
            )?;
            *slots[i].lock().unwrap_or_else(|e| e.into_inner()) =
                Some((sets, states, result.outcome.is_success(), key));
            let k = finished.fetch_add(1, Ordering::Relaxed) + 1;
            (progress.lock().unwrap_or_else(|e| e.into_inner()))(k);
        }
    };
    let results: Vec<Result<(), EnvError>> = std::thread::scope(|sc| {
        let others: Vec<_> =
            (1..threads).map(|_| sc.spawn(|| task.make_env().and_then(|mut e| worker(&mut e)))).collect();
        let first = worker(env);
        std::iter::once(first)
            .chain(others.into_iter().map(|h| {
                h.join().unwrap_or_else(|_| Err(EnvError::Config("a demonstration thread panicked".into())))
            }))
            .collect()
    });
    results.into_iter().collect::<Result<(), EnvError>>()?;
    let decs = task.decoders();
    let mut sets: Vec<Dataset> = decs.iter().map(|(_, d)| d.empty_dataset()).collect();
    let (name, _) = task.demonstrator(env);
    let (mut states, mut wins) = (0, 0);
    let mut pairs = HashSet::new();
    for slot in slots {
        let (ep, st, won, key) =
            slot.into_inner().unwrap_or_else(|e| e.into_inner()).expect("every episode was played");
        for (set, part) in sets.iter_mut().zip(&ep) {
            set.extend(part);
        }
        states += st;
        wins += usize::from(won);
        pairs.insert(key);
    }
    Ok(Demos {
        sets: decs.into_iter().map(|(n, _)| n).zip(sets).collect(),
        expert: name,
        episodes: n,
        states,
        expert_successes: wins,
        distinct_pairs: pairs.len(),
    })
}

/// An agent that plays the env: a fitted model read through its decoder, or
/// a programmed player.
pub enum Agent<E: Env> {
    Learned { name: String, action_set: &'static str, decode: DynDecode<E>, model: Box<dyn Model> },
    Expert { name: String, action_set: &'static str, expert: Box<dyn Expert<E> + Send> },
}

impl<E: Env> Agent<E> {
    pub fn name(&self) -> String {
        match self {
            Agent::Learned { name, .. } | Agent::Expert { name, .. } => name.clone(),
        }
    }

    /// `local` or `global`: where the agent acts.
    pub fn action_set(&self) -> &'static str {
        match self {
            Agent::Learned { action_set, .. } | Agent::Expert { action_set, .. } => action_set,
        }
    }

    /// The fitted model of a learned agent.
    pub fn model(&self) -> Option<&dyn Model> {
        match self {
            Agent::Learned { model, .. } => Some(model.as_ref()),
            Agent::Expert { .. } => None,
        }
    }

    /// Start an episode (stochastic players reseed).
    pub fn reset(&mut self, episode_seed: u64) {
        if let Agent::Expert { expert, .. } = self {
            expert.reset(episode_seed);
        }
    }

    pub fn act(&mut self, env: &E) -> Decision<E::Action> {
        match self {
            Agent::Learned { decode, model, .. } => decode.decide(model.as_ref(), env.state()),
            Agent::Expert { expert, .. } => query(expert.as_mut(), env),
        }
    }

    /// Play the episode `env` was reset to; `seed` reseeds the agent and
    /// `on_step` sees every action after it is taken.
    pub fn play(
        &mut self,
        env: &mut E,
        seed: u64,
        on_step: impl FnMut(&E, E::Action, &hypodagger::Step),
    ) -> anyhow::Result<EpisodeResult> {
        self.reset(seed);
        let name = self.name();
        run_episode(env, |e| self.act(e), on_step)
            .map_err(|e| anyhow::anyhow!("agent {name} took an illegal action: {e}"))
    }
}

/// Build agent `name` of `task`; a learned one is fitted on `demos` and its
/// fit recorded in `fits`. Unknown names are a [`UsageError`].
pub fn build<K: TableTask>(
    task: &K,
    env: &K::E,
    name: &str,
    demos: Option<&Demos>,
    fits: &mut Vec<FitInfo>,
) -> anyhow::Result<Agent<K::E>> {
    let action_set = task.action_set(name);
    match task.player(env, name) {
        None => Err(UsageError(format!(
            "--agent {name:?} is not an agent; known: {}",
            task.agent_names().join(", ")
        ))
        .into()),
        Some(Player::Expert(expert)) => Ok(Agent::Expert { name: name.into(), action_set, expert }),
        Some(Player::Learned { decoder, learner, fit_seed }) => {
            let mut decs = task.decoders();
            let at = decs.iter().position(|(n, _)| *n == decoder).expect("a task's players use its decoders");
            let decode = decs.swap_remove(at).1;
            let d = demos.expect("learned agents are built with demonstrations");
            let data = d.get(&decoder).expect("demonstrations label every decoder");
            if data.is_empty() {
                // A config whose demonstrator never acts (perception finds
                // nothing to act on, say) is bad input, not a crash.
                return Err(UsageError(format!(
                    "{name}: no demonstration samples: the {} demonstrator acted in {} states over {} episodes; \
                     check the settings that decide what it can act on",
                    d.expert, d.states, d.episodes
                ))
                .into());
            }
            let t = Instant::now();
            let model = learner.fit(data, fit_seed)?;
            fits.push(FitInfo::new(name, model.as_ref(), data.len(), t.elapsed().as_secs_f64()));
            // Scores memoised by row (exact for the SVMs): BE re-scores the same templates every step.
            let model = hypodagger_policies::memo::Memoised::wrap(model);
            Ok(Agent::Learned { name: name.into(), action_set, decode, model })
        }
    }
}

/// Any agent by name, trained on the task's demonstrations if it is a
/// learned one.
pub fn by_name<K: TableTask + Sync>(task: &K, name: &str) -> anyhow::Result<Agent<K::E>> {
    let mut env = task.make_env()?;
    let demos = match task.player(&env, name) {
        Some(Player::Learned { .. }) => Some(demonstrations(task, &mut env, |_| {})?),
        _ => None,
    };
    build(task, &env, name, demos.as_ref(), &mut Vec::new())
}

/// Fit statistics of a learned agent.
#[derive(Clone, Debug, Serialize)]
pub struct FitInfo {
    pub agent: String,
    pub model: String,
    pub samples: usize,
    pub support_vectors: usize,
    /// Solvers that stopped at their iteration cap before converging.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub unconverged: Vec<String>,
    /// Wall time; kept out of the output files so they are byte-reproducible.
    #[serde(skip)]
    pub seconds: f64,
}

impl FitInfo {
    /// The fit of `agent`; warns on stderr about solvers that stopped at their cap.
    pub fn new(agent: &str, model: &dyn Model, samples: usize, seconds: f64) -> FitInfo {
        let unconverged = model.unconverged();
        for u in &unconverged {
            crate::engine::progress::warn(&format!(
                "{agent}: the solver stopped at its iteration cap before converging ({u}); raise svm.max_iter or loosen the tolerance"
            ));
        }
        FitInfo {
            agent: agent.into(),
            model: model.describe(),
            samples,
            support_vectors: model
                .as_any()
                .downcast_ref::<hypodagger_policies::SvmModel>()
                .map_or(0, hypodagger_policies::SvmModel::n_support),
            unconverged,
            seconds,
        }
    }
}

/// Threads a table plays its trials on (0: all the machine's cores). The
/// sweep engine sets 1 when it runs several jobs at once.
pub static PLAY_THREADS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// The threads for `jobs` independent episodes: [`PLAY_THREADS`] (0: the
/// machine's cores), at most one per job.
pub fn play_threads(jobs: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    match PLAY_THREADS.load(std::sync::atomic::Ordering::Relaxed) {
        0 => cores,
        t => t,
    }
    .clamp(1, jobs.max(1))
}
