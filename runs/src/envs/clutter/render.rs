//! `hypodagger render --env clutter`: pictures like the paper's Figures 3-4
//! for the start and after every action of one episode: the scene from
//! above, the depth image, the point-cloud clusters, the hypotheses projected
//! onto the table, the occupancy grid and the inverse distance map.

use super::config::ClutterRunConfig;
use crate::engine::canvas::{viridis, Canvas, Rgb};
use crate::engine::plot::{palette, text};
use hypodagger::edt::DistanceTransform;
use hypodagger::grid::Grid;
use hypodagger::rollout::run_episode;
use hypodagger::{Env, HypothesisSet};
use hypodagger_envs::clutter::robot::Lifted;
use hypodagger_envs::clutter::scene::{Quat, World, V3};
use hypodagger_envs::clutter::{Clutter, ClutterState, ClutterTruth};
use std::path::Path;

const PW: usize = 320;
const PH: usize = 240;
const TITLE: usize = 22;

fn panel_origin(i: usize) -> (usize, usize) {
    ((i % 3) * (PW + 10) + 10, (i / 3) * (PH + TITLE + 10) + TITLE + 10)
}

/// Draw a grid map (rows = table depth, cols = width) into a panel as seen
/// from above by the robot: its side at the bottom, the far side at the top,
/// +x on the left (the robot faces +z with y up, so +x is its left; the
/// camera, beside it, sees +x on the left of its image too).
fn draw_map(cv: &mut Canvas, i: usize, g: &Grid<f64>, max: f64) {
    let (ox, oy) = panel_origin(i);
    for py in 0..PH {
        for px in 0..PW {
            let c = (PW - 1 - px) * g.cols() / PW;
            let r = (PH - 1 - py) * g.rows() / PH;
            let v = g.as_slice()[r * g.cols() + c] / max.max(1e-12);
            cv.rect(ox + px, oy + py, 1, 1, viridis(v));
        }
    }
}

/// One frame of the episode.
pub fn frame(env: &Clutter, step: usize) -> Canvas {
    frame_with(env, step, true)
}

/// One frame; without `truth`, only what the agent has: the scene from
/// above (the simulator's) is left blank and the classifier's answers are
/// not marked right or wrong (which needs the simulator's segmentation).
pub fn frame_with(env: &Clutter, step: usize, truth: bool) -> Canvas {
    let title =
        if truth { format!("scene from above, step {step}") } else { format!("(hidden scene), step {step}") };
    draw(env, env.state(), env.truth(), &title, truth, None)
}

/// The frame of the moment a pick has the target in the gripper, at the top
/// of its lift: the scene then, the gripper drawn in grey, as the camera
/// saw it (rendered and perceived again for this picture; the belief is the
/// step's).
pub fn in_hand_frame(env: &Clutter, lifted: &Lifted) -> Canvas {
    let world = lifted.world(&env.db, env.workspace(), &env.cfg.physics, &env.cfg.robot);
    let boxes = lifted.boxes(&env.cfg.robot);
    let r = env.camera.render(&world, 0);
    let mut s = env.state().clone();
    s.percept = env.perceive(&r.image, 0);
    s.depth = r.image.depth;
    let mut t = env.truth().clone();
    t.snapshot = lifted.snapshot.clone();
    t.hit = r.hit;
    let name = &env.db.models[lifted.snapshot.objects[lifted.object].model].name;
    draw(env, &s, &t, &format!("{name} in the gripper, lifted"), true, Some(&boxes))
}

type Boxes = [(V3, Quat, V3)];

fn draw(
    env: &Clutter,
    s: &ClutterState,
    t: &ClutterTruth,
    title: &str,
    truth: bool,
    gripper: Option<&Boxes>,
) -> Canvas {
    let rows = 2;
    let mut cv = Canvas::new(3 * (PW + 10) + 10, rows * (PH + TITLE + 10) + 10, [255, 255, 255]);
    let table = env.cfg.scene.table;
    let titles = [
        title.to_string(),
        "depth image".to_string(),
        if truth {
            format!("classifier: {} clusters (framed, ?: wrong)", s.percept.detections.len())
        } else {
            format!("classifier: {} clusters", s.percept.detections.len())
        },
        format!(
            "hypothesis mass, |H| = {}, {} candidates",
            s.hypotheses.len(),
            s.hypotheses.candidates.len()
        ),
        "occupancy grid".to_string(),
        "inverse distance transform".to_string(),
    ];
    for (i, title) in titles.iter().enumerate() {
        let (ox, oy) = panel_origin(i);
        text(&mut cv, title, ox as f64, (oy - 6) as f64, 13.0, 0.0, [30, 30, 30]);
    }
    // (a) Scene from above: a vertical ray per pixel into the physics world, each object
    // in its colour shaded by height (the target in red), the table in tan; oriented
    // as `draw_map`'s panels (+x on the left, as in the camera's image).
    let (ox, oy) = panel_origin(0);
    if !truth {
        cv.rect(ox, oy, PW, PH, [235, 235, 235]);
    }
    let world = World::build(&env.db, &t.snapshot, env.workspace(), &env.cfg.physics);
    let top = t
        .snapshot
        .objects
        .iter()
        .filter(|o| !o.discarded)
        .fold(0.05f32, |m, o| m.max(o.translation[1] * 2.0));
    for py in (0..PH).filter(|_| truth) {
        for px in 0..PW {
            let x = (1.0 - (px as f32 + 0.5) / PW as f32) * table[0];
            let z = (1.0 - (py as f32 + 0.5) / PH as f32) * table[1];
            let color: Rgb = match world.look_down(x, z) {
                Some((k, y)) => {
                    let base = if k == t.snapshot.target { [220, 30, 30] } else { palette(k) };
                    let shade = 0.55 + 0.45 * (y / top).clamp(0.0, 1.0);
                    base.map(|c| (f32::from(c) * shade) as u8)
                }
                None => [222, 204, 170],
            };
            cv.rect(ox + px, oy + py, 1, 1, color);
        }
    }
    let to_px = |x: f32, z: f32| -> (f64, f64) {
        (
            ox as f64 + (1.0 - f64::from(x / table[0])) * PW as f64,
            oy as f64 + (1.0 - f64::from(z / table[1])) * PH as f64,
        )
    };
    // The gripper's boxes over what it holds, seen from above.
    for py in (0..PH).filter(|_| gripper.is_some()) {
        for px in 0..PW {
            let x = (1.0 - (px as f32 + 0.5) / PW as f32) * table[0];
            let z = (1.0 - (py as f32 + 0.5) / PH as f32) * table[1];
            let on = gripper.into_iter().flatten().any(|&(c, rot, half)| {
                let l = rot.inverse() * (V3::new(x, c.y, z) - c);
                l.x.abs() <= half.x && l.z.abs() <= half.z
            });
            if on {
                cv.rect(ox + px, oy + py, 1, 1, [90, 90, 90]);
            }
        }
    }
    for b in env.cfg.robot.bases {
        let (x, y) = to_px(b[0], b[1].max(0.0));
        cv.rect((x as usize).saturating_sub(4), (y as usize).saturating_sub(8), 8, 8, [40, 40, 40]);
    }
    // (b) Depth and (c) clusters, in image space.
    let (w, h) = (s.width, s.height);
    let finite: Vec<f32> = s.depth.iter().copied().filter(|d| d.is_finite()).collect();
    let (lo, hi) =
        (finite.iter().copied().fold(f32::MAX, f32::min), finite.iter().copied().fold(0.0, f32::max));
    // Every cluster's class, the unnamed ones named for the drawing.
    let classes: Vec<usize> = (0..s.percept.detections.len()).map(|k| env.class_of(&s.percept, k)).collect();
    let mut cluster_px = vec![usize::MAX; w * h];
    for (i, q) in s.percept.points.iter().enumerate() {
        cluster_px[q.pixel] = s.percept.cluster_of[i];
    }
    for (pi, panel) in [(1usize, false), (2, true)] {
        let (ox, oy) = panel_origin(pi);
        for py in 0..PH {
            for px in 0..PW {
                let i = (py * h / PH) * w + px * w / PW;
                let d = s.depth[i];
                let g =
                    if d.is_finite() { (255.0 * (1.0 - (d - lo) / (hi - lo).max(1e-6))) as u8 } else { 0 };
                let c = match cluster_px[i] {
                    k if panel && k != usize::MAX => {
                        let class = classes[k];
                        if class == env.target_model {
                            [220, 30, 30]
                        } else {
                            palette(class)
                        }
                    }
                    _ => [g, g, g],
                };
                cv.rect(ox + px, oy + py, 1, 1, c);
            }
        }
    }
    // Each cluster's answer at its centre; a wrong one (by the simulator's
    // segmentation, which only this drawing reads) framed in yellow.
    let (ox, oy) = panel_origin(2);
    for (k, &class) in classes.iter().enumerate() {
        let pix: Vec<usize> = s.percept.clusters[k].iter().map(|&i| s.percept.points[i].pixel).collect();
        let mut votes = std::collections::BTreeMap::new();
        for &p in &pix {
            *votes.entry(t.hit[p]).or_insert(0usize) += 1;
        }
        let owner = votes.iter().max_by_key(|(o, n)| (**n, std::cmp::Reverse(**o))).map(|(o, _)| *o);
        let owner_model = owner.filter(|&o| o >= 0).map(|o| t.snapshot.objects[o as usize].model);
        let wrong = truth && owner_model != Some(class);
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for &p in &pix {
            let (u, v) = ((p % w) * PW / w, (p / w) * PH / h);
            (x0, y0, x1, y1) = (x0.min(u), y0.min(v), x1.max(u), y1.max(v));
        }
        if pix.is_empty() {
            continue;
        }
        if wrong {
            cv.frame(ox + x0, oy + y0, (x1 - x0).max(2) + 1, (y1 - y0).max(2) + 1, 2, [255, 190, 0]);
        }
        let name = &env.db.models[class].name;
        let label = if wrong { format!("{name}?") } else { name.clone() };
        let (cx, cy) = ((ox + (x0 + x1) / 2) as f64, (oy + (y0 + y1) / 2) as f64);
        text(&mut cv, &label, cx + 1.0, cy + 1.0, 11.0, 0.5, [255, 255, 255]);
        text(&mut cv, &label, cx, cy, 11.0, 0.5, if wrong { [200, 0, 0] } else { [0, 0, 0] });
    }
    // (d) hypotheses, (e) occupancy, (f) inverse distance, on the table grid.
    let cov = s.hypotheses.coverage();
    let mass = s.hypotheses.mass();
    let maxm = mass.as_slice().iter().copied().fold(0.0, f64::max);
    draw_map(&mut cv, 3, mass, maxm);
    draw_map(&mut cv, 4, &s.hypotheses.maps.occupancy, 1.0);
    let mut support = Grid::filled(cov.rows(), cov.cols(), false);
    s.hypotheses.support(&mut support);
    let mut idt = Grid::filled(cov.rows(), cov.cols(), 0.0);
    DistanceTransform::new().inverse(&support, &mut idt);
    draw_map(&mut cv, 5, &idt, 1.0);
    cv
}

/// Play one episode with `agent` and draw every frame into `dir`.
pub fn run(cfg: &ClutterRunConfig, agent: &str, seed: u64, dir: &Path) -> anyhow::Result<usize> {
    crate::engine::outdir::check_replaceable(dir)?;
    let mut a = super::trace::agent_by_name(cfg, agent)?;
    let mut env = cfg.env();
    env.try_reset_with(seed, seed)?;
    let mut frames = vec![frame(&env, 0)];
    let target = env.truth().snapshot.target;
    let in_hand = |e: &Clutter| {
        [e.last_retrieval(), e.last_executed()]
            .into_iter()
            .flatten()
            .find_map(|x| x.lifted.as_ref().filter(|l| l.object == target))
            .map(|l| in_hand_frame(e, l))
    };
    let r = run_episode(&mut env, |e| a.act(e), |e, _, _| frames.push(frame(e, frames.len())))?;
    // A success ends with the target carried out: its last frame is the moment it was in hand.
    if r.outcome == hypodagger::Outcome::Success {
        if let Some(f) = in_hand(&env) {
            frames.push(f);
        }
    }
    crate::engine::outdir::write_run(dir, "render", |dir| {
        for (i, f) in frames.iter().enumerate() {
            f.save_png(&dir.join(format!("clutter_step_{i:03}.png")))?;
        }
        frames.last().expect("the start frame").save_png(&dir.join("clutter.png"))?;
        Ok(())
    })?;
    Ok(frames.len())
}
