//! `hypodagger optimal`: the exact optimum of a minesweeper config, averaged
//! over every (pose, safe start) pair (see [`hypodagger_experts::optimal`]),
//! beside the experts played out over the same pairs.

use super::config::RunConfig;
use crate::engine::outdir;
use crate::engine::progress::Progress;
use crate::UsageError;
use hypodagger::seed::derive;
use hypodagger_envs::minesweeper::{Minesweeper, PoseTable, Shape};
use hypodagger_experts::minesweeper as experts;
use hypodagger_experts::optimal::{check_size, play_all, Played, Solver, TooManyStates, Value};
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
    /// The experts played over the same pairs, exactly (no sampling).
    pub experts: Vec<Played>,
}

/// Solve `cfg`'s board exactly.
pub fn solve(cfg: &RunConfig) -> anyhow::Result<OptimalReport> {
    let b = &cfg.board;
    let shape = Shape::parse(&b.shape).map_err(UsageError)?;
    let table = Arc::new(PoseTable::new(b.rows, b.cols, &shape, &b.rotations));
    let pairs: u64 = (0..table.len()).map(|p| (b.rows * b.cols - table.footprint(p).len()) as u64).sum();
    let clock = Instant::now();
    let too_many = |e: TooManyStates| UsageError(format!("{} x {} board: {e}", b.rows, b.cols));
    check_size(b.rows, b.cols, &shape, &b.rotations, &cfg.optimal).map_err(too_many)?;
    let solver = Solver::shared(&table, &cfg.optimal);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let v: Value = solver.solve_all(threads).map_err(too_many)?;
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
        experts: Vec::new(),
    })
}

/// Solve, print and write `DIR/optimal.json` (the folder replaced as a whole).
pub fn run(cfg: &RunConfig, out: &Path, progress: &Progress) -> anyhow::Result<OptimalReport> {
    progress.line(&format!(
        "solving {} x {} exactly (F = {})",
        cfg.board.rows, cfg.board.cols, cfg.optimal.mine_cost
    ));
    let mut r = solve(cfg)?;
    let mut env = Minesweeper::new(cfg.board.clone())?;
    for name in ["info-gain", "heuristic", "oracle"] {
        let mut x = experts::by_name_with(name, derive(cfg.seed, "heuristic", 0), &cfg.optimal)
            .expect("a known expert");
        r.experts.push(play_all(&mut env, x.as_mut(), cfg.optimal.mine_cost, cfg.seed));
    }
    // The file first: the printout may go to a reader that stops early.
    let text = serde_json::to_vec_pretty(&r)?;
    outdir::write_run(out, "optimal", |dir| {
        hypodagger::io::write_atomic(&dir.join("optimal.json"), &text)?;
        Ok(())
    })?;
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
    println!("\n| policy, every pair | expected cost | P(failure) | E[actions] | budget cut-offs |\n|---|---|---|---|---|");
    println!("| optimal | {:.4} | {:.4} | {:.4} | 0 |", r.expected_cost, r.p_failure, r.expected_actions);
    for p in &r.experts {
        let name = if p.reads_truth { format!("*{}* (reads the truth)", p.name) } else { p.name.clone() };
        println!(
            "| {name} | {:.4} | {:.4} | {:.4} | {} |",
            p.expected_cost, p.p_failure, p.expected_actions, p.budget
        );
    }
    println!("wrote {}", out.join("optimal.json").display());
    Ok(r)
}
