//! The minesweeper pieces the commands share: the env of a config, its
//! protocol trials, demonstrations and fits as the table makes them, and
//! one trial played with a trace (the table's side of the env is
//! [`super::task::MineTable`]).

use super::config::RunConfig;
use crate::engine::agents;
use crate::engine::config::Split;
use hypodagger::grid::Cell;
use hypodagger::rollout::EpisodeResult;
use hypodagger::seed::derive;

use hypodagger::{Env, HypothesisSet};
use hypodagger_envs::minesweeper::{Minesweeper, Reveal};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;

/// Build the env of a config with the test protocol's (pose, start) pairs
/// reserved ([`Minesweeper::reserve`]), and with `protocol.split =
/// "validation"` the validation trials too: demonstrations never start on a
/// protocol trial. Fails (bad input) when the protocol would take over half
/// the pairs.
pub fn env(cfg: &RunConfig) -> Result<Minesweeper, hypodagger::EnvError> {
    env_of(cfg, cfg.board.clone())
}

/// [`env`] on another board (a `demos.boards` entry): the trials the
/// protocol would play there are reserved the same way, so a mixture's
/// demonstrations never start on a trial of a test board of that size.
pub fn env_of(
    cfg: &RunConfig,
    board: hypodagger_envs::minesweeper::MinesweeperConfig,
) -> Result<Minesweeper, hypodagger::EnvError> {
    let mut env = Minesweeper::new(board)?;
    env.keep_pyramid(cfg.features.pyramid > 0);
    let mut keep = test_trials(cfg, &env);
    if cfg.protocol.split == Split::Validation {
        keep.extend(protocol(cfg, &env));
    }
    env.reserve(keep.iter().map(|t| (t.pose_id, t.start)))?;
    Ok(env)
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
/// from the `eval` streams of the base seed; with `protocol.exhaustive`,
/// every pair of [`exhaustive_half`].
///
/// With `protocol.split = "validation"` these are the validation trials
/// instead: as many from the `validation` streams, never a test trial (the
/// streams and the exclusion of a DAgger run's validation protocol).
pub fn protocol(cfg: &RunConfig, env: &Minesweeper) -> Vec<TrialSpec> {
    let test = test_trials(cfg, env);
    match cfg.protocol.split {
        Split::Test => test,
        Split::Validation => {
            let taken = test.iter().map(|t| (t.pose_id, t.start)).collect();
            trials(env, cfg.seed, cfg.protocol.poses, cfg.protocol.starts, "validation", &taken)
        }
    }
}

/// The test protocol's trials, whichever split the table plays.
fn test_trials(cfg: &RunConfig, env: &Minesweeper) -> Vec<TrialSpec> {
    if cfg.protocol.exhaustive {
        return exhaustive_half(env, cfg.seed);
    }
    trials(env, cfg.seed, cfg.protocol.poses, cfg.protocol.starts, "eval", &Default::default())
}

/// Half of every (pose, safe start) pair of the board (the floor of half),
/// chosen by a shuffle from the `eval-half` stream of `seed`, in pose and
/// then start-cell order. The other half is what demonstrations start from
/// (the env reserves this one), so an agent is scored on every pair it was
/// not trained on, and the optimum over the same pairs is exact. Columns are
/// the poses that have a test pair, in pose order.
pub fn exhaustive_half(env: &Minesweeper, seed: u64) -> Vec<TrialSpec> {
    let t = env.table();
    let cols = t.cols();
    let mut all: Vec<(usize, u32)> = (0..t.len())
        .flat_map(|p| (0..(t.rows() * cols) as u32).filter(move |&i| !t.covers(p, i)).map(move |i| (p, i)))
        .collect();
    let mut rng = StdRng::seed_from_u64(derive(seed, "eval-half", 0));
    rand::seq::SliceRandom::shuffle(all.as_mut_slice(), &mut rng);
    all.truncate(all.len() / 2);
    all.sort_unstable();
    let mut out: Vec<TrialSpec> = Vec::with_capacity(all.len());
    for (pose_id, i) in all {
        let (pose_index, start_index) = match out.last() {
            Some(l) if l.pose_id == pose_id => (l.pose_index, l.start_index + 1),
            Some(l) => (l.pose_index + 1, 0),
            None => (0, 0),
        };
        let start = Cell::new(i as usize / cols, i as usize % cols);
        out.push(TrialSpec { pose_index, start_index, pose_id, start });
    }
    out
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

/// Action `step`, `a`, just taken in `env`, as a trace line records it.
pub fn trace_step(env: &Minesweeper, step: usize, a: Cell) -> TraceStep {
    let (revealed, number) = match env.last_opened().map(|o| o.reveal) {
        None => ("already-open", None),
        Some(Reveal::Mine) => ("mine", None),
        Some(Reveal::Number(n)) => ("number", Some(n)),
    };
    TraceStep { step, row: a.row, col: a.col, revealed, number, hypotheses: env.state().hypotheses().len() }
}

/// Play one protocol trial with `agent`; `trace` receives every action.
pub fn play(
    env: &mut Minesweeper,
    agent: &mut agents::Agent<Minesweeper>,
    trial: &TrialSpec,
    episode_seed: u64,
    mut trace: Option<&mut Vec<TraceStep>>,
) -> anyhow::Result<EpisodeResult> {
    env.reset_to(trial.pose_id, trial.start)?;
    let mut step = 0;
    agent.play(env, episode_seed, |e, a, _| {
        step += 1;
        if let Some(t) = trace.as_deref_mut() {
            t.push(trace_step(e, step, a));
        }
    })
}

/// Every name `--agent` accepts.
pub const ALL_AGENT_NAMES: [&str; 7] = ["MC", "BE", "B8", "HP", "info-gain", "oracle", "heuristic"];
