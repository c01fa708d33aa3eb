//! Recorded episodes as demonstrations (`[demos] file`): recordings of
//! `play` or `episode` traces read, replayed against the config's board and
//! checked, and played back as a demonstrator ([`Replay`]).

use super::config::{Recorded, RunConfig};
use crate::engine::config::ConfigError;
use hypodagger::grid::Cell;
use hypodagger::{Decision, Env, Expert};
use hypodagger_envs::minesweeper::{MineState, MineTruth, Minesweeper, Pose};
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Read recorded episodes from `files` (JSON lines, the trace schema) and
/// check each against `cfg`'s board: the same size, shape and rotations,
/// every action a legal move, every revealed number the one the board gives.
/// A file that ends inside an episode, or holds none, is refused.
pub fn load(cfg: &RunConfig, files: &[PathBuf]) -> Result<Vec<Recorded>, String> {
    let mut env = Minesweeper::new(cfg.board.clone()).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(f)
            .map_err(|e| format!("demos.file {}: cannot read: {e}", f.display()))?;
        let before = out.len();
        let mut open: Option<(usize, Recorded, Value)> = None;
        for (ln, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let at = format!("demos.file {} line {}", f.display(), ln + 1);
            let v: Value = serde_json::from_str(line).map_err(|e| format!("{at}: not JSON: {e}"))?;
            match v["type"].as_str() {
                Some("header") => {
                    if open.is_some() {
                        return Err(format!("{at}: a header inside an unfinished episode"));
                    }
                    let r = check_header(cfg, &env, &v).map_err(|e| format!("{at}: {e}"))?;
                    env.reset_to(r.pose_id, r.start).map_err(|e| format!("{at}: {e}"))?;
                    open = Some((ln + 1, Recorded { origin: at.clone(), ..r }, v));
                }
                Some("action") => {
                    let Some((_, rec, _)) = open.as_mut() else {
                        return Err(format!("{at}: an action outside an episode"));
                    };
                    let cell = match (v["row"].as_u64(), v["col"].as_u64()) {
                        (Some(r), Some(c)) => Cell::new(r as usize, c as usize),
                        _ => return Err(format!("{at}: an action without row and col")),
                    };
                    if env.outcome().is_some() || !env.state().is_local(cell) {
                        return Err(format!(
                            "{at}: ({}, {}) is not a move from the replayed state",
                            cell.row, cell.col
                        ));
                    }
                    env.step(cell).map_err(|e| format!("{at}: {e}"))?;
                    let got = super::board::trace_step(&env, 0, cell);
                    if v["revealed"].as_str() != Some(got.revealed)
                        || v["number"].as_u64() != got.number.map(u64::from)
                    {
                        return Err(format!(
                            "{at}: the recording says ({}, {}) revealed {} {}, the board gives {} {}: \
                             the file is from another board or shape",
                            cell.row,
                            cell.col,
                            v["revealed"],
                            v["number"],
                            got.revealed,
                            got.number.map_or("-".into(), |n| n.to_string())
                        ));
                    }
                    rec.actions.push(cell);
                }
                Some("outcome") => {
                    let Some((_, rec, _)) = open.take() else {
                        return Err(format!("{at}: an outcome outside an episode"));
                    };
                    out.push(rec);
                }
                other => {
                    return Err(format!("{at}: line type {other:?}: expected header, action or outcome"))
                }
            }
        }
        if let Some((ln, _, _)) = open {
            return Err(format!(
                "demos.file {} line {ln}: the last episode has no outcome line",
                f.display()
            ));
        }
        if out.len() == before {
            return Err(format!("demos.file {}: no recorded episode", f.display()));
        }
    }
    Ok(out)
}

fn check_header(cfg: &RunConfig, env: &Minesweeper, v: &Value) -> Result<Recorded, String> {
    let b = &cfg.board;
    let rows = v["rows"].as_u64().unwrap_or(0) as usize;
    let cols = v["cols"].as_u64().unwrap_or(0) as usize;
    let shape: Option<Vec<(usize, usize)>> = serde_json::from_value(v["shape"].clone()).ok();
    let rotations: Option<Vec<u32>> = serde_json::from_value(v["rotations"].clone()).ok();
    if (rows, cols) != (b.rows, b.cols) {
        return Err(format!(
            "recorded on a {rows} x {cols} board; the config's board is {} x {}",
            b.rows, b.cols
        ));
    }
    if shape.as_deref() != Some(env.shape().cells()) || rotations.as_ref() != Some(&b.rotations) {
        return Err(format!(
            "recorded with shape {} and rotations {}; the config has {:?} at {:?}",
            v["shape"], v["rotations"], b.shape, b.rotations
        ));
    }
    let pose: Pose = serde_json::from_value(v["pose"].clone()).map_err(|e| format!("header pose: {e}"))?;
    let pose_id =
        env.table().id_of(pose, env.shape()).ok_or_else(|| format!("pose {pose:?} is not on the board"))?;
    let start = match (v["start"]["row"].as_u64(), v["start"]["col"].as_u64()) {
        (Some(r), Some(c)) => Cell::new(r as usize, c as usize),
        _ => return Err("header without start row and col".into()),
    };
    Ok(Recorded { origin: String::new(), pose_id, start, actions: Vec::new() })
}

/// The recorded episodes as a demonstrator: in the episode started from
/// `seed`, it makes the recorded moves in order (`NoAction` after the last).
/// It reads nothing but its recording.
pub struct Replay {
    by_seed: HashMap<u64, Vec<Cell>>,
    current: Vec<Cell>,
    next: usize,
}

impl Replay {
    /// `seeds[i]` is the seed episode `i` is started with.
    pub fn new(recorded: &[Recorded], seeds: impl Iterator<Item = u64>) -> Replay {
        let by_seed = seeds.zip(recorded).map(|(s, r)| (s, r.actions.clone())).collect();
        Replay { by_seed, current: Vec::new(), next: 0 }
    }
}

impl Expert<Minesweeper> for Replay {
    fn name(&self) -> String {
        "recorded".into()
    }
    fn reads_truth(&self) -> bool {
        false
    }
    fn reset(&mut self, episode_seed: u64) {
        self.current = self.by_seed.get(&episode_seed).cloned().unwrap_or_default();
        self.next = 0;
    }
    fn label(&mut self, _s: &MineState, _truth: Option<&MineTruth>) -> Decision<Cell> {
        match self.current.get(self.next) {
            Some(&a) => {
                self.next += 1;
                Decision::Act(a)
            }
            None => Decision::NoAction,
        }
    }
}

/// `cfg` with the recorded demonstrations of `demos.file` (relative to
/// `dir`) read, replayed against its board and checked; episodes that start
/// on one of its test trials are left out.
pub fn with_recorded(mut cfg: RunConfig, dir: &Path, origin: &str) -> Result<RunConfig, ConfigError> {
    if cfg.demos.file.is_empty() {
        return Ok(cfg);
    }
    let files: Vec<std::path::PathBuf> = cfg.demos.file.iter().map(|f| dir.join(f)).collect();
    let rec = load(&cfg, &files).map_err(|e| ConfigError(format!("{origin}: {e}")))?;
    // Train and test stay disjoint: an episode recorded elsewhere (another
    // seed) that starts on one of this config's test trials is left out.
    let env = super::board::env(&cfg).map_err(|e| ConfigError(format!("{origin}: {e}")))?;
    let (kept, dropped): (Vec<_>, Vec<_>) =
        rec.into_iter().partition(|r| !env.reserved().contains(&(r.pose_id, r.start)));
    if kept.is_empty() {
        return Err(ConfigError(format!(
            "{origin}: demos.file: every recorded episode starts on a test trial of this config"
        )));
    }
    cfg.demos.left_out = dropped.len();
    let mut seen = std::collections::HashSet::new();
    cfg.demos.repeated = kept.iter().filter(|r| !seen.insert((r.pose_id, r.start))).count();
    cfg.demos.recorded = std::sync::Arc::new(kept);
    Ok(cfg)
}
