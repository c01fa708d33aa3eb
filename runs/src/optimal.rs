//! `hypodagger optimal`: the exact optimum of a minesweeper config, averaged
//! over every (pose, safe start) pair (see [`hypodagger_experts::optimal`]).

use crate::config::RunConfig;
use crate::outdir;
use crate::progress::Progress;
use crate::UsageError;
use hypodagger_envs::minesweeper::{PoseTable, Shape};
use hypodagger_experts::optimal::{Solver, Value};
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// What `optimal` writes (`DIR/optimal.json`).
#[derive(Clone, Debug, Serialize)]
pub struct OptimalReport {
    pub rows: usize,
    pub cols: usize,
    pub shape: Vec<String>,
    pub rotations: Vec<u32>,
    pub poses: usize,
    /// (pose, safe start) pairs averaged over.
    pub pairs: u64,
    pub mine_cost: f64,
    /// `E[actions] + F · P(failure)`, averaged over the pairs.
    pub expected_cost: f64,
    pub p_failure: f64,
    pub expected_actions: f64,
    pub states: usize,
    pub seconds: f64,
}

/// Solve `cfg`'s board exactly.
pub fn solve(cfg: &RunConfig) -> anyhow::Result<OptimalReport> {
    let b = &cfg.board;
    let shape = Shape::parse(&b.shape).map_err(UsageError)?;
    let table = Arc::new(PoseTable::new(b.rows, b.cols, &shape, &b.rotations));
    let pairs: u64 = (0..table.len()).map(|p| (b.rows * b.cols - table.footprint(p).len()) as u64).sum();
    let clock = Instant::now();
    let solver = Solver::shared(&table, &cfg.optimal);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let v: Value =
        solver.solve_all(threads).map_err(|e| UsageError(format!("{} x {} board: {e}", b.rows, b.cols)))?;
    Ok(OptimalReport {
        rows: b.rows,
        cols: b.cols,
        shape: b.shape.clone(),
        rotations: b.rotations.clone(),
        poses: table.len(),
        pairs,
        mine_cost: cfg.optimal.mine_cost,
        expected_cost: v.cost,
        p_failure: v.p_mine,
        expected_actions: v.actions,
        states: solver.states(),
        seconds: clock.elapsed().as_secs_f64(),
    })
}

/// Solve, print and write `DIR/optimal.json` (the folder replaced as a whole).
pub fn run(cfg: &RunConfig, out: &Path, progress: &Progress) -> anyhow::Result<OptimalReport> {
    progress.line(&format!(
        "solving {} x {} exactly (F = {})",
        cfg.board.rows, cfg.board.cols, cfg.optimal.mine_cost
    ));
    let r = solve(cfg)?;
    println!(
        "optimal on {} x {} ({} poses, {} (pose, start) pairs, F = {}): expected cost {:.4}, P(failure) {:.4}, E[actions] {:.4}; {} states solved in {:.2} s",
        r.rows,
        r.cols,
        r.poses,
        r.pairs,
        r.mine_cost,
        r.expected_cost,
        r.p_failure,
        r.expected_actions,
        r.states,
        r.seconds
    );
    let text = serde_json::to_vec_pretty(&r)?;
    outdir::write_run(out, "optimal", |dir| {
        hypodagger::io::write_atomic(&dir.join("optimal.json"), &text)?;
        Ok(())
    })?;
    println!("wrote {}", out.join("optimal.json").display());
    Ok(r)
}
