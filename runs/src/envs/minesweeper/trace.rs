//! `hypodagger episode`: play one episode and write its trace as JSON lines:
//! a header (board, shape, rotations, true pose, start cell and its number),
//! one line per action (the opened cell, what it revealed, the hypothesis
//! count after it) and the outcome.

use super::board::{TraceStep, TrialSpec};
use super::config::RunConfig;
use hypodagger::{Env, HypothesisSet, Outcome};
use serde_json::json;

/// The trace of the episode drawn from `seed` with agent `agent`, as JSON lines.
pub fn trace(cfg: &RunConfig, agent: &str, seed: u64) -> anyhow::Result<String> {
    let mut a = super::task::agent_by_name(cfg, agent)?;
    let mut env = super::board::env(cfg)?;
    let (pose_id, start) = env.draw(seed);
    let spec = TrialSpec { pose_index: 0, start_index: 0, pose_id, start };
    env.reset_to(pose_id, start).expect("drawn starts are safe");
    let header = header(cfg, &env, &a.name(), a.action_set(), seed);
    let mut steps: Vec<TraceStep> = Vec::new();
    let r = super::board::play(&mut env, &mut a, &spec, seed, Some(&mut steps))?;
    Ok(render(&header, &steps, r.outcome, r.actions, &env))
}

/// A trace's header for the episode `env` was just reset to: the board,
/// shape cells, rotations, the pose (for replay), the start cell and its
/// number, the hypothesis count.
pub fn header(
    cfg: &RunConfig,
    env: &hypodagger_envs::minesweeper::Minesweeper,
    agent: &str,
    action_set: &str,
    seed: u64,
) -> serde_json::Value {
    let start = env.state().current();
    json!({
        "type": "header",
        "agent": agent,
        "action_set": action_set,
        "seed": seed,
        "rows": cfg.board.rows,
        "cols": cfg.board.cols,
        "shape": env.shape().cells(),
        "rotations": cfg.board.rotations,
        "pose": env.truth().pose,
        "start": { "row": start.row, "col": start.col, "number": env.state().opened()[start] },
        "hypotheses": env.state().hypotheses().len(),
    })
}

/// A trace as JSON lines: `header`, one line per step, the outcome (with the
/// hypothesis count `env` ends with). `hypodagger play` records the same.
pub fn render(
    header: &serde_json::Value,
    steps: &[TraceStep],
    outcome: Outcome,
    actions: usize,
    env: &hypodagger_envs::minesweeper::Minesweeper,
) -> String {
    let mut out = String::new();
    out.push_str(&header.to_string());
    out.push('\n');
    for s in steps {
        let v = json!({ "type": "action", "step": s.step, "row": s.row, "col": s.col,
                        "revealed": s.revealed, "number": s.number, "hypotheses": s.hypotheses });
        out.push_str(&v.to_string());
        out.push('\n');
    }
    let (result, reason) = match outcome {
        Outcome::Success => ("success", None),
        Outcome::Failure(f) => ("failure", Some(f.as_str())),
    };
    out.push_str(
        &json!({ "type": "outcome", "result": result, "reason": reason, "actions": actions,
                 "hypotheses": env.state().hypotheses().len() })
        .to_string(),
    );
    out.push('\n');
    out
}
