//! The minesweeper job: demonstrations, training the paper's agents, the
//! evaluation protocol and playing one trial.

use crate::config::RunConfig;
use hypodagger::grid::Cell;
use hypodagger::policy::query;
use hypodagger::rollout::{run_episode, EpisodeResult};
use hypodagger::seed::derive;
use hypodagger::{Dataset, Decision, Env, Expert, HypothesisSet, Policy};
use hypodagger_envs::minesweeper::{MineActions, Minesweeper, Reveal};
use hypodagger_experts::minesweeper as experts;
use hypodagger_policies::{Decoder, DecoderKind, Decoding, LearnedPolicy, SvmLearner, SvmModel};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use std::time::Instant;

/// Build the env of a config with the test protocol's (pose, start) pairs
/// reserved ([`Minesweeper::reserve`]): demonstrations never start on a test
/// trial. Fails (bad input) when the protocol would take over half the pairs.
pub fn env(cfg: &RunConfig) -> Result<Minesweeper, hypodagger::EnvError> {
    let mut env = Minesweeper::new(cfg.board.clone())?;
    let test = protocol(cfg, &env);
    env.reserve(test.iter().map(|t| (t.pose_id, t.start)))?;
    Ok(env)
}

/// The decoder of a learned agent under `cfg`.
pub fn decoder(cfg: &RunConfig, kind: DecoderKind) -> Decoder {
    Decoder { kind, extra_negatives: if kind == DecoderKind::Be { cfg.demos.be_negatives } else { 0 } }
}

/// The demonstration datasets, one per decoder kind.
pub struct Demos {
    pub mc: Dataset,
    pub be: Dataset,
    pub b8: Dataset,
    pub episodes: usize,
    pub states: usize,
    pub expert_successes: usize,
    /// Distinct (pose, start) pairs of the demonstration episodes.
    pub distinct_pairs: usize,
}

impl Demos {
    pub fn get(&self, kind: DecoderKind) -> &Dataset {
        match kind {
            DecoderKind::Mc => &self.mc,
            DecoderKind::Be => &self.be,
            DecoderKind::B8 => &self.b8,
        }
    }
}

/// Roll out the demonstrator for `cfg.demos.episodes` episodes (seeds from
/// the `train` stream, disjoint from the protocol's) and label every state
/// for every decoder.
pub fn demonstrations(
    cfg: &RunConfig,
    mut progress: impl FnMut(usize),
) -> Result<Demos, hypodagger::EnvError> {
    let mut env = env(cfg)?;
    let space = MineActions::new(cfg.features.clone());
    let decs = [DecoderKind::Mc, DecoderKind::Be, DecoderKind::B8].map(|k| decoder(cfg, k));
    let mut sets = decs.map(|d| d.dataset(&space));
    let mut expert = experts::by_name(&cfg.demos.expert, derive(cfg.seed, "demo-expert", 0))
        .expect("validated expert name");
    let (mut states, mut wins) = (0, 0);
    let mut pairs = std::collections::HashSet::new();
    for i in 0..cfg.demos.episodes {
        let seed = derive(cfg.seed, "train", i as u64);
        env.reset(seed);
        pairs.insert(env.draw(seed));
        expert.reset(seed);
        let mut rng = StdRng::seed_from_u64(derive(cfg.seed, "be-negatives", i as u64));
        let result = run_episode(
            &mut env,
            |e| {
                let d = query(expert.as_mut(), e);
                if let Decision::Act(a) = d {
                    states += 1;
                    for (dec, set) in decs.iter().zip(sets.iter_mut()) {
                        dec.samples(&space, e.state(), a, &mut rng, set);
                    }
                }
                d
            },
            |_, _, _| {},
        )
        .expect("experts take legal actions");
        wins += usize::from(result.outcome.is_success());
        progress(i + 1);
    }
    let [mc, be, b8] = sets;
    Ok(Demos {
        mc,
        be,
        b8,
        episodes: cfg.demos.episodes,
        states,
        expert_successes: wins,
        distinct_pairs: pairs.len(),
    })
}

/// A fitted agent model and how long the fit took.
pub struct Fitted {
    pub kind: DecoderKind,
    pub model: SvmModel,
    pub seconds: f64,
    pub samples: usize,
}

/// Fit the SVM of one decoder kind on its demonstrations.
pub fn fit(cfg: &RunConfig, demos: &Demos, kind: DecoderKind) -> Result<Fitted, hypodagger::LearnError> {
    let data = demos.get(kind);
    let t = Instant::now();
    let model = SvmLearner::new(cfg.svm.clone()).fit_svm(data, derive(cfg.seed, "fit", kind as u64))?;
    Ok(Fitted { kind, model, seconds: t.elapsed().as_secs_f64(), samples: data.len() })
}

/// An agent that can play the env: a learned policy or an expert.
pub enum Agent {
    Learned(Box<LearnedPolicy<MineActions>>),
    Expert { name: String, expert: Box<dyn Expert<Minesweeper> + Send> },
}

impl Agent {
    /// A learned agent from a fitted model.
    pub fn learned(cfg: &RunConfig, kind: DecoderKind, model: SvmModel) -> Agent {
        Agent::Learned(Box::new(LearnedPolicy {
            name: kind.as_str().into(),
            decoding: Decoding { space: MineActions::new(cfg.features.clone()), decoder: decoder(cfg, kind) },
            model: Box::new(model),
        }))
    }

    /// An expert (or the heuristic player HP) by name.
    pub fn expert(cfg: &RunConfig, name: &str) -> Option<Agent> {
        let expert_name = if name == "HP" { "heuristic" } else { name };
        let expert = experts::by_name(expert_name, derive(cfg.seed, "heuristic", 0))?;
        Some(Agent::Expert { name: name.into(), expert })
    }

    pub fn name(&self) -> String {
        match self {
            Agent::Learned(p) => p.name.clone(),
            Agent::Expert { name, .. } => name.clone(),
        }
    }

    /// The action set the agent acts in.
    pub fn action_set(&self) -> &'static str {
        match self {
            Agent::Learned(p) if p.decoding.decoder.kind == DecoderKind::Be => "global",
            _ => "local",
        }
    }

    pub fn reset(&mut self, episode_seed: u64) {
        match self {
            Agent::Learned(p) => Policy::<Minesweeper>::reset(p.as_mut(), episode_seed),
            Agent::Expert { expert, .. } => expert.reset(episode_seed),
        }
    }

    pub fn act(&mut self, env: &Minesweeper) -> Decision<Cell> {
        match self {
            Agent::Learned(p) => Policy::<Minesweeper>::decide(p.as_mut(), env.state()),
            Agent::Expert { expert, .. } => query(expert.as_mut(), env),
        }
    }
}

/// One trial of the protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct TrialSpec {
    pub pose_index: usize,
    pub start_index: usize,
    pub pose_id: usize,
    pub start: Cell,
}

/// The protocol's trials: `poses` distinct random poses, each with `starts`
/// distinct random safe start cells (fewer if the board has fewer), all drawn
/// from the `eval` streams of the base seed.
pub fn protocol(cfg: &RunConfig, env: &Minesweeper) -> Vec<TrialSpec> {
    trials(env, cfg.seed, cfg.protocol.poses, cfg.protocol.starts, "eval", &Default::default())
}

/// `poses` distinct random poses x `starts` distinct safe starts, from the
/// streams `<stream>-poses` and `<stream>-starts` of `seed`, never a
/// (pose, start) pair of `exclude`.
pub fn trials(
    env: &Minesweeper,
    seed: u64,
    poses: usize,
    starts: usize,
    stream: &str,
    exclude: &std::collections::HashSet<(usize, Cell)>,
) -> Vec<TrialSpec> {
    let table = env.table();
    let mut rng = StdRng::seed_from_u64(derive(seed, &format!("{stream}-poses"), 0));
    let mut chosen: Vec<usize> = Vec::new();
    let n_poses = poses.min(table.len());
    while chosen.len() < n_poses {
        let p = rng.random_range(0..table.len());
        if !chosen.contains(&p) {
            chosen.push(p);
        }
    }
    let mut out = Vec::new();
    for (pi, &pose_id) in chosen.iter().enumerate() {
        let fp = table.footprint(pose_id);
        let cell = |i: u32| Cell::new(i as usize / table.cols(), i as usize % table.cols());
        let safe: Vec<u32> = (0..(table.rows() * table.cols()) as u32)
            .filter(|&i| fp.binary_search(&i).is_err() && !exclude.contains(&(pose_id, cell(i))))
            .collect();
        let mut rng = StdRng::seed_from_u64(derive(seed, &format!("{stream}-starts"), pi as u64));
        let mut picked: Vec<u32> = Vec::new();
        while picked.len() < starts.min(safe.len()) {
            let s = safe[rng.random_range(0..safe.len())];
            if !picked.contains(&s) {
                picked.push(s);
            }
        }
        for (si, &s) in picked.iter().enumerate() {
            let start = cell(s);
            out.push(TrialSpec { pose_index: pi, start_index: si, pose_id, start });
        }
    }
    out
}

/// A list of trials as a DAgger evaluation protocol.
pub struct MineProtocol(pub Vec<TrialSpec>);

impl hypodagger::dagger::Protocol<Minesweeper> for MineProtocol {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn start(&self, env: &mut Minesweeper, i: usize) {
        let t = &self.0[i];
        env.reset_to(t.pose_id, t.start).expect("protocol starts are safe");
    }
}

/// One action of a trial, as written to traces.
#[derive(Clone, Debug, Serialize)]
pub struct TraceStep {
    pub step: usize,
    pub row: usize,
    pub col: usize,
    /// `"number"`, `"mine"` or `"already-open"`.
    pub revealed: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub number: Option<u8>,
    pub hypotheses: usize,
}

/// Play one protocol trial with `agent`; `trace` receives every action.
pub fn play(
    env: &mut Minesweeper,
    agent: &mut Agent,
    trial: &TrialSpec,
    episode_seed: u64,
    mut trace: Option<&mut Vec<TraceStep>>,
) -> EpisodeResult {
    env.reset_to(trial.pose_id, trial.start).expect("protocol starts are safe");
    agent.reset(episode_seed);
    let mut step = 0;
    run_episode(
        env,
        |e| agent.act(e),
        |e, a, _| {
            step += 1;
            if let Some(t) = trace.as_deref_mut() {
                let (revealed, number) = match e.last_opened().map(|o| o.reveal) {
                    None => ("already-open", None),
                    Some(Reveal::Mine) => ("mine", None),
                    Some(Reveal::Number(n)) => ("number", Some(n)),
                };
                t.push(TraceStep {
                    step,
                    row: a.row,
                    col: a.col,
                    revealed,
                    number,
                    hypotheses: e.state().hypotheses().len(),
                });
            }
        },
    )
    .unwrap_or_else(|e| panic!("agent {} took an illegal action: {e}", agent.name()))
}

/// Every name `--agent` accepts.
pub const ALL_AGENT_NAMES: [&str; 7] = ["MC", "BE", "B8", "HP", "info-gain", "oracle", "heuristic"];

/// Build any agent by name, training it on the config's demonstrations if it
/// is a learned one. Unknown names are a [`crate::UsageError`].
pub fn agent_by_name(cfg: &RunConfig, name: &str) -> anyhow::Result<Agent> {
    if let Some(kind) = DecoderKind::parse(name) {
        let demos = demonstrations(cfg, |_| {})?;
        let f = fit(cfg, &demos, kind)?;
        return Ok(Agent::learned(cfg, kind, f.model));
    }
    Agent::expert(cfg, name).ok_or_else(|| {
        crate::UsageError(format!("--agent {name:?} is not an agent; known: {}", ALL_AGENT_NAMES.join(", ")))
            .into()
    })
}
