//! `hypodagger render`: pictures like the paper's Figure 1, for the start and
//! after every action of one episode: (a) the board as the agent sees it,
//! (b) the hidden structure, (c) the inverse distance transform of the
//! hypothesis set (cells any hypothesis covers are 1). PNG and SVG.

use super::config::RunConfig;
use crate::engine::canvas::{hex, viridis, Canvas, Rgb};
use crate::engine::progress::Progress;
use hypodagger::features::FeatureMaps;
use hypodagger::grid::{Cell, Grid};
use hypodagger::io::write_atomic;
use hypodagger::{Env, HypothesisSet};
use hypodagger_envs::minesweeper::Minesweeper;
use std::fmt::Write as _;
use std::path::Path;

const CELL: usize = 28;
const GAP: usize = 20;
const UNOPENED: Rgb = [150, 150, 150];
const OPENED: Rgb = [238, 238, 238];
const MINE: Rgb = [20, 20, 20];
const BOOM: Rgb = [220, 40, 40];
const CURRENT: Rgb = [230, 60, 30];
const GRIDLINE: Rgb = [90, 90, 90];

/// What one picture shows.
pub struct Frame {
    pub step: usize,
    pub opened: Grid<Option<u8>>,
    pub current: Cell,
    pub mines: Grid<bool>,
    pub idt: Grid<f64>,
    pub hypotheses: usize,
    /// The mine the agent opened, if it did.
    pub exploded: Option<Cell>,
}

/// Snapshot the env.
pub fn frame(env: &Minesweeper, step: usize, maps: &mut FeatureMaps) -> Frame {
    let s = env.state();
    maps.update(s.hypotheses(), false);
    let exploded =
        env.last_opened().filter(|o| o.reveal == hypodagger_envs::minesweeper::Reveal::Mine).map(|o| o.cell);
    Frame {
        step,
        opened: s.opened().clone(),
        current: s.current(),
        mines: env.truth().mines.clone(),
        idt: maps.idt.clone(),
        hypotheses: s.hypotheses().len(),
        exploded,
    }
}

fn panel_colour(f: &Frame, panel: usize, c: Cell) -> Rgb {
    match panel {
        0 => {
            if f.exploded == Some(c) {
                BOOM
            } else if f.opened[c].is_some() {
                OPENED
            } else {
                UNOPENED
            }
        }
        1 => {
            if f.mines[c] {
                MINE
            } else {
                [250, 250, 250]
            }
        }
        _ => viridis(f.idt[c]),
    }
}

/// The three panels as a PNG canvas.
pub fn png(f: &Frame) -> Canvas {
    panels(f, &[0, 1, 2])
}

/// The panels `which` (0: the board as the agent sees it, 1: the hidden
/// structure, 2: the inverse distance transform), left to right.
pub fn panels(f: &Frame, which: &[usize]) -> Canvas {
    let (rows, cols) = (f.opened.rows(), f.opened.cols());
    let pw = cols * CELL;
    let n = which.len();
    let mut cv = Canvas::new(n * pw + (n + 1) * GAP, rows * CELL + 2 * GAP, [255, 255, 255]);
    for (k, &panel) in which.iter().enumerate() {
        let x0 = GAP + k * (pw + GAP);
        for r in 0..rows {
            for c in 0..cols {
                let cell = Cell::new(r, c);
                let (x, y) = (x0 + c * CELL, GAP + r * CELL);
                cv.rect(x, y, CELL, CELL, panel_colour(f, panel, cell));
                cv.frame(x, y, CELL + 1, CELL + 1, 1, GRIDLINE);
                if panel == 0 {
                    if let Some(n) = f.opened[cell].filter(|&n| n > 0) {
                        cv.digit(x + CELL / 2 - 5, y + CELL / 2 - 8, n, 3, [20, 20, 160]);
                    }
                }
            }
        }
        if panel == 0 {
            let (x, y) = (x0 + f.current.col * CELL, GAP + f.current.row * CELL);
            cv.frame(x, y, CELL + 1, CELL + 1, 3, CURRENT);
        }
    }
    cv
}

/// The three panels as SVG, with titles.
pub fn svg(f: &Frame) -> String {
    let (rows, cols) = (f.opened.rows(), f.opened.cols());
    let pw = cols * CELL;
    let (w, h) = (3 * pw + 4 * GAP, rows * CELL + 3 * GAP);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif">"#
    );
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let titles = [
        format!("(a) board, step {}", f.step),
        "(b) hidden structure".to_string(),
        format!("(c) inverse distance, |H| = {}", f.hypotheses),
    ];
    for (panel, title) in titles.iter().enumerate() {
        let x0 = GAP + panel * (pw + GAP);
        let y0 = 2 * GAP;
        let _ = writeln!(s, r#"<text x="{x0}" y="{}" font-size="13">{title}</text>"#, GAP + 4);
        for r in 0..rows {
            for c in 0..cols {
                let cell = Cell::new(r, c);
                let (x, y) = (x0 + c * CELL, y0 + r * CELL);
                let _ = writeln!(
                    s,
                    r##"<rect x="{x}" y="{y}" width="{CELL}" height="{CELL}" fill="{}" stroke="{}" stroke-width="1"/>"##,
                    hex(panel_colour(f, panel, cell)),
                    hex(GRIDLINE)
                );
                if panel == 0 {
                    if let Some(n) = f.opened[cell].filter(|&n| n > 0) {
                        let _ = writeln!(
                            s,
                            r##"<text x="{}" y="{}" font-size="16" text-anchor="middle" fill="#1414a0">{n}</text>"##,
                            x + CELL / 2,
                            y + CELL / 2 + 6
                        );
                    }
                }
            }
        }
        if panel == 0 {
            let (x, y) = (x0 + f.current.col * CELL, y0 + f.current.row * CELL);
            let _ = writeln!(
                s,
                r##"<rect x="{x}" y="{y}" width="{CELL}" height="{CELL}" fill="none" stroke="{}" stroke-width="3"/>"##,
                hex(CURRENT)
            );
        }
    }
    s.push_str("</svg>\n");
    s
}

/// Play one episode and draw every frame; returns the frames drawn.
pub fn frames(cfg: &RunConfig, agent: &str, seed: u64) -> anyhow::Result<Vec<Frame>> {
    let mut a = super::task::agent_by_name(cfg, agent)?;
    let mut env = super::board::env(cfg)?;
    let (pose_id, start) = env.draw(seed);
    env.reset_to(pose_id, start).expect("drawn starts are safe");
    let mut maps = FeatureMaps::new(cfg.board.rows, cfg.board.cols);
    let mut out = vec![frame(&env, 0, &mut maps)];
    a.reset(seed);
    hypodagger::rollout::run_episode(
        &mut env,
        |e| a.act(e),
        |e, _, _| {
            let n = out.len();
            out.push(frame(e, n, &mut maps));
        },
    )?;
    Ok(out)
}

pub fn run(cfg: &RunConfig, agent: &str, seed: u64, dir: &Path, progress: Progress) -> anyhow::Result<()> {
    crate::engine::outdir::check_replaceable(dir)?;
    let fs = frames(cfg, agent, seed)?;
    let last = fs.last().expect("at least the start frame");
    crate::engine::outdir::write_run(dir, "render", |dir| {
        for f in &fs {
            png(f).save_png(&dir.join(format!("step_{:03}.png", f.step)))?;
            write_atomic(&dir.join(format!("step_{:03}.svg", f.step)), svg(f).as_bytes())?;
        }
        png(last).save_png(&dir.join("figure1.png"))?;
        write_atomic(&dir.join("figure1.svg"), svg(last).as_bytes())?;
        Ok(())
    })?;
    progress.line(&format!("{} frames", fs.len()));
    println!(
        "wrote {}/step_000..{:03}.png/.svg and figure1.png/.svg (the last frame)",
        dir.display(),
        last.step
    );
    Ok(())
}
