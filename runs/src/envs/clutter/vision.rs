//! `hypodagger vision`: the clutter scene's classifier (the Viewpoint Pose
//! Tree): build it or load it from its cache, and with `--confusion`
//! measure it on held-out scenes — its confusion matrix and its recognition
//! rate against the visible fraction of each object.
//!
//! Held-out scenes come from their own seed streams, heaps as the env draws
//! them, with the target allowed in view: the test split (`vision-placement`,
//! `vision-layout`), which reports, and a disjoint validation split
//! (`vision-validation-*`), on which the recogniser's settings are chosen.
//! A recogniser that uses colour is measured beside the same config with
//! colour off (depth only, the classifier before colour) on the same heaps. Each object with a
//! visible pixel is scored once per scene: the cluster most of whose pixels
//! it owns (by the simulator's segmentation, which only this evaluation
//! reads) gives the predicted class; an object no cluster is mostly made of
//! is `missed`. Its visible fraction is its pixels in the scene over its
//! pixels when rendered alone at the same pose.

use super::config::ClutterRunConfig;
use crate::engine::canvas::{viridis, Canvas};
use crate::engine::plot::{self, palette, text, Figure, Panel, Series};
use hypodagger::seed::derive;
use hypodagger::Env;
use hypodagger_envs::clutter::scene::World;
use hypodagger_envs::clutter::vision::{cache_dir, Vpt};
use hypodagger_envs::clutter::Clutter;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// Visible-fraction bins of the recognition curve.
pub const BINS: usize = 5;

/// Which held-out heaps: disjoint seed streams.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Split {
    /// Where settings are chosen.
    Validation,
    /// What is reported.
    Test,
}

impl Split {
    fn streams(self) -> (&'static str, &'static str) {
        match self {
            Split::Test => ("vision-placement", "vision-layout"),
            Split::Validation => ("vision-validation-placement", "vision-validation-layout"),
        }
    }
}

/// The same config with colour off: depth-only segmentation, descriptors
/// and candidates (no appearance check); `None` when `cfg` uses no colour
/// already.
pub fn depth_only(cfg: &ClutterRunConfig) -> Option<ClutterRunConfig> {
    let (p, v) = (&cfg.clutter.perception, &cfg.clutter.vision);
    if p.colour_gap == 0.0 && v.colour == 0.0 && p.appearance_tolerance == 0.0 {
        return None;
    }
    let mut c = cfg.clone();
    c.clutter.perception.colour_gap = 0.0;
    c.clutter.perception.appearance_tolerance = 0.0;
    c.clutter.vision.colour = 0.0;
    Some(c)
}

/// What `--confusion` measured.
#[derive(Clone, Debug, Serialize)]
pub struct Confusion {
    pub scenes: usize,
    /// Class names; the columns add `missed`.
    pub classes: Vec<String>,
    /// `counts[true][predicted]`, predicted `classes.len()` = missed.
    pub counts: Vec<Vec<usize>>,
    /// Per visible-fraction bin: objects, recognised.
    pub by_visible: Vec<(f64, f64, usize, usize)>,
    /// Per true class and visible-fraction bin: objects, recognised.
    pub by_class_visible: Vec<[(usize, usize); BINS]>,
    /// Clusters most of whose pixels are the table (spurious detections).
    pub spurious: usize,
    /// Every target candidate that is mostly the target: the pose
    /// perception gave it and the pose ICP refines it to, against the truth.
    pub poses: Vec<PoseError>,
    /// Targets whose cluster the classifier names the target but that are
    /// no candidates: too few points, wider or longer than the model allows
    /// (with `size_rule = "box"`: any extent), higher than it allows
    /// (`min_target_points`, `size_rule` and `size_margin`), or unlike it
    /// in colour (`appearance_tolerance`).
    pub not_candidates: [usize; 4],
    /// Every cluster that meets the size rule, has the points and is named
    /// the target (a candidate but for `appearance_tolerance`): its
    /// appearance residual against the target's albedo
    /// (`perception::appearance_residual`; `None`: too few normals), and
    /// whether most of its pixels are the target.
    pub appearance: Vec<(Option<f32>, bool)>,
    /// Of `poses`, those within `success = "declare"`'s tolerances
    /// (`perception.declare_tolerance` and `declare_yaw_tolerance`):
    /// perception's pose, ICP's.
    pub within_declare: [usize; 2],
    /// Every target candidate by the class of the object most of its pixels
    /// are (`classes.len()`: the table), secondary fragments included.
    pub candidates_by_owner: Vec<usize>,
}

/// A target candidate's pose errors: perception's pose (`[0]`) and refined
/// by ICP against the target's model (`[1]`).
#[derive(Clone, Debug, Serialize)]
pub struct PoseError {
    /// The target's visible fraction.
    pub visible: f64,
    pub points: usize,
    /// Distance of the centre on the table plane from the true one, metres.
    pub centre: [f64; 2],
    /// Yaw error modulo a half turn, degrees.
    pub yaw_deg: [f64; 2],
}

/// Half-turn-symmetric difference of two yaws, degrees.
fn yaw_error_deg(a: f32, b: f32) -> f64 {
    let d = f64::from(a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d).to_degrees()
}

impl Confusion {
    pub fn recognised(&self) -> (usize, usize) {
        let ok = (0..self.classes.len()).map(|i| self.counts[i][i]).sum();
        (ok, self.counts.iter().flatten().sum())
    }

    /// Objects of `class` at least `from` visible (a bin edge), and how many were named right.
    pub fn recall_from(&self, class: usize, from: f64) -> (usize, usize) {
        let lo = (from * BINS as f64).round() as usize;
        self.by_class_visible[class][lo.min(BINS)..].iter().fold((0, 0), |a, b| (a.0 + b.1, a.1 + b.0))
    }
}

/// Measure the env's classifier on `scenes` held-out scenes.
pub fn confusion(
    cfg: &ClutterRunConfig,
    scenes: usize,
    split: Split,
    mut progress: impl FnMut(usize),
) -> anyhow::Result<Confusion> {
    let (placement, layout) = split.streams();
    let mut c = cfg.clutter.clone();
    // Scenes where anything, the target included, may be in view, measured
    // as they settled (a declaration at the reset retrieves nothing).
    c.scene.require_hidden = false;
    c.success = hypodagger_envs::clutter::env::Success::Declare;
    // Perception's own poses; both are measured below whatever `enabled` says.
    let icp = c.perception.icp.clone();
    c.perception.icp.enabled = false;
    let perception = c.perception.clone();
    let mut env = Clutter::new(c)?;
    let mut poses = Vec::new();
    let mut not_candidates = [0usize; 4];
    let mut appearance = Vec::new();
    let target_model = env.db.models[env.target_model].clone();
    let n = env.db.models.len();
    let mut candidates_by_owner = vec![0usize; n + 1];
    let mut counts = vec![vec![0usize; n + 1]; n];
    let mut by_class_visible = vec![[(0usize, 0usize); BINS]; n];
    let mut spurious = 0;
    for i in 0..scenes {
        env.try_reset_with(derive(cfg.seed, placement, i as u64), derive(cfg.seed, layout, i as u64))?;
        let (s, t) = (env.state(), env.truth());
        let objects = &t.snapshot.objects;
        // Each cluster's majority owner (-1: the table).
        let mut votes: Vec<BTreeMap<i32, usize>> = vec![BTreeMap::new(); s.percept.detections.len()];
        for (p, &cl) in s.percept.points.iter().zip(&s.percept.cluster_of) {
            if cl != usize::MAX {
                *votes[cl].entry(t.hit[p.pixel]).or_insert(0) += 1;
            }
        }
        let mut owner_of: BTreeMap<usize, usize> = BTreeMap::new();
        for (cl, v) in votes.iter().enumerate() {
            let (&o, _) =
                v.iter().max_by_key(|&(o, n)| (*n, std::cmp::Reverse(*o))).expect("a cluster has points");
            if s.percept.candidates.contains(&cl) {
                candidates_by_owner[if o < 0 { n } else { objects[o as usize].model }] += 1;
            }
            let d = &s.percept.detections[cl];
            if d.points >= perception.min_target_points
                && s.percept.fits_size(cl, &target_model, &perception)
                && env.class_of(&s.percept, cl) == env.target_model
            {
                let r = s.percept.appearance(cl, target_model.colour, &env.camera, perception.normal_window);
                appearance.push((r, o >= 0 && o as usize == t.snapshot.target));
            }
            if o < 0 {
                spurious += 1;
            } else {
                // Of two clusters of one object, the larger speaks for it.
                let size = |cl: usize| votes[cl].values().sum::<usize>();
                let e = owner_of.entry(o as usize).or_insert(cl);
                if size(cl) > size(*e) {
                    *e = cl;
                }
            }
        }
        for (o, obj) in objects.iter().enumerate().filter(|(_, o)| !o.discarded) {
            let seen = t.hit.iter().filter(|&&h| h == o as i32).count();
            if seen == 0 {
                continue;
            }
            let mut alone = t.snapshot.clone();
            for (j, x) in alone.objects.iter_mut().enumerate() {
                x.discarded |= j != o;
            }
            let w = World::build(&env.db, &alone, env.workspace(), &cfg.clutter.physics);
            let full = env.camera.render(&w, 0).hit.iter().filter(|&&h| h == o as i32).count().max(seen);
            let predicted = owner_of.get(&o).map_or(n, |&cl| env.class_of(&s.percept, cl));
            if let Some(&cl) = owner_of.get(&o).filter(|&&cl| {
                o == t.snapshot.target && predicted == obj.model && !s.percept.candidates.contains(&cl)
            }) {
                let (det, m, p) =
                    (&s.percept.detections[cl], &env.db.models[obj.model], &cfg.clutter.perception);
                let (long, short) = m.footprint();
                let reason = if det.points < p.min_target_points {
                    0
                } else if s.percept.fits_size(cl, m, p) {
                    3
                } else if p.size_rule == "box"
                    || det.extent.0 > long + p.size_margin
                    || det.extent.1 > short + p.size_margin
                {
                    1
                } else {
                    2
                };
                not_candidates[reason] += 1;
            }
            if let Some(&cl) =
                owner_of.get(&o).filter(|&&cl| o == t.snapshot.target && s.percept.candidates.contains(&cl))
            {
                let det = &s.percept.detections[cl];
                let r = s.percept.refine(cl, &env.db.models[obj.model], &s.depth, &env.camera, &icp);
                let truth = obj.pos();
                let off = |x: f32, z: f32| f64::from((x - truth.x).hypot(z - truth.z));
                poses.push(PoseError {
                    visible: seen as f64 / full as f64,
                    points: det.points,
                    centre: [off(det.x, det.z), off(r.pose.x, r.pose.z)],
                    yaw_deg: [yaw_error_deg(det.yaw, obj.yaw()), yaw_error_deg(r.pose.yaw, obj.yaw())],
                });
            }
            counts[obj.model][predicted] += 1;
            let bin = ((seen as f64 / full as f64) * BINS as f64).min(BINS as f64 - 1.0) as usize;
            by_class_visible[obj.model][bin].0 += 1;
            by_class_visible[obj.model][bin].1 += usize::from(predicted == obj.model);
        }
        progress(i + 1);
    }
    Ok(Confusion {
        scenes,
        classes: env.db.models.iter().map(|m| m.name.clone()).collect(),
        counts,
        // Over all classes, per bin.
        by_visible: (0..BINS)
            .map(|b| {
                let (k, r) = by_class_visible.iter().fold((0, 0), |a, c| (a.0 + c[b].0, a.1 + c[b].1));
                (b as f64 / BINS as f64, (b + 1) as f64 / BINS as f64, k, r)
            })
            .collect(),
        by_class_visible,
        spurious,
        within_declare: [0, 1].map(|k| {
            let p = &cfg.clutter.perception;
            poses
                .iter()
                .filter(|e| {
                    e.centre[k] <= f64::from(p.declare_tolerance)
                        && e.yaw_deg[k] <= f64::from(p.declare_yaw_tolerance)
                })
                .count()
        }),
        poses,
        not_candidates,
        appearance,
        candidates_by_owner,
    })
}

/// `confusion.csv`: true class, predicted class, count.
pub fn confusion_csv(c: &Confusion) -> String {
    let mut s = String::from("true,predicted,count\n");
    for (i, row) in c.counts.iter().enumerate() {
        for (j, &k) in row.iter().enumerate() {
            let p = c.classes.get(j).map_or("missed", String::as_str);
            let _ = writeln!(s, "{},{p},{k}", c.classes[i]);
        }
    }
    s
}

/// `recognition.csv`: visible-fraction bin, objects, recognised, rate.
pub fn recognition_csv(c: &Confusion) -> String {
    let mut s = String::from("visible_from,visible_to,objects,recognised,rate\n");
    for &(lo, hi, n, r) in &c.by_visible {
        let rate = if n > 0 { format!("{:.4}", r as f64 / n as f64) } else { String::new() };
        let _ = writeln!(s, "{lo:.1},{hi:.1},{n},{r},{rate}");
    }
    s
}

/// The confusion matrix as a heat map, rows normalised (true class), counts written in.
pub fn confusion_png(c: &Confusion) -> Canvas {
    let (cell, left, top) = (54usize, 110usize, 120usize);
    let cols = c.classes.len() + 1;
    let mut cv = Canvas::new(left + cols * cell + 20, top + c.classes.len() * cell + 40, [255, 255, 255]);
    text(&mut cv, "classifier confusion (rows: true class, share of row)", 10.0, 22.0, 16.0, 0.0, [0, 0, 0]);
    for j in 0..cols {
        let name = c.classes.get(j).map_or("missed", String::as_str);
        text(&mut cv, name, (left + j * cell + cell / 2) as f64, (top - 10) as f64, 11.0, 0.5, [0, 0, 0]);
    }
    text(&mut cv, "predicted", (left + cols * cell / 2) as f64, 60.0, 13.0, 0.5, [0, 0, 0]);
    for (i, row) in c.counts.iter().enumerate() {
        let y = top + i * cell;
        text(&mut cv, &c.classes[i], (left - 8) as f64, (y + cell / 2 + 4) as f64, 11.0, 1.0, [0, 0, 0]);
        let total: usize = row.iter().sum();
        for (j, &k) in row.iter().enumerate() {
            let share = if total > 0 { k as f64 / total as f64 } else { 0.0 };
            let x = left + j * cell;
            cv.rect(x, y, cell - 2, cell - 2, viridis(share));
            let ink = if share > 0.6 { [0, 0, 0] } else { [255, 255, 255] };
            text(&mut cv, &k.to_string(), (x + cell / 2) as f64, (y + cell / 2 + 5) as f64, 12.0, 0.5, ink);
        }
    }
    cv
}

/// Recognition rate against the visible fraction, one series per recogniser.
pub fn recognition_figure(measured: &[(&str, &Confusion)]) -> Figure {
    let series = measured
        .iter()
        .enumerate()
        .map(|(k, (name, c))| {
            let points = c
                .by_visible
                .iter()
                .filter(|b| b.2 > 0)
                .map(|&(lo, hi, n, r)| {
                    // Wilson 95% interval over the objects of the bin.
                    let (l, h) = hypodagger::stats::wilson(r, n);
                    ((lo + hi) / 2.0, r as f64 / n as f64, l, h)
                })
                .collect();
            Series { name: name.to_string(), color: palette(k), dashed: k > 0, points }
        })
        .collect();
    let scenes = measured.first().map_or(0, |m| m.1.scenes);
    Figure {
        title: format!("recognition against visible fraction ({scenes} held-out scenes)"),
        columns: 1,
        panels: vec![Panel {
            title: "share of objects named correctly (95% Wilson band)".into(),
            x_label: "visible fraction of the object".into(),
            y_label: "recognised".into(),
            series,
        }],
    }
}

/// The files of one measured recogniser in `d`.
fn write_measured(d: &Path, m: &Confusion) -> anyhow::Result<()> {
    std::fs::create_dir_all(d)?;
    hypodagger::io::write_atomic(&d.join("confusion.csv"), confusion_csv(m).as_bytes())?;
    hypodagger::io::write_atomic(&d.join("recognition.csv"), recognition_csv(m).as_bytes())?;
    hypodagger::io::write_atomic(&d.join("confusion.json"), serde_json::to_string_pretty(m)?.as_bytes())?;
    confusion_png(m).save_png(&d.join("confusion.png"))?;
    Ok(())
}

/// The side-by-side summary of the recognisers measured on the same heaps.
pub fn summary(measured: &[(&str, &Confusion)], target: usize) -> String {
    let mut s = format!("{:<34}", "");
    for (name, _) in measured {
        let _ = write!(s, "{name:>20}");
    }
    s.push('\n');
    let pct = |(r, n): (usize, usize)| format!("{:.1}% ({r}/{n})", 100.0 * r as f64 / n.max(1) as f64);
    let mut row = |label: &str, f: &dyn Fn(&Confusion) -> String| {
        let _ = write!(s, "{label:<34}");
        for (_, c) in measured {
            let _ = write!(s, "{:>20}", f(c));
        }
        s.push('\n');
    };
    row("named correctly, all visible", &|c| pct(c.recognised()));
    row("named correctly, >= 40% visible", &|c| {
        let (r, n) = (0..c.classes.len()).fold((0, 0), |a, k| {
            let (r, n) = c.recall_from(k, 0.4);
            (a.0 + r, a.1 + n)
        });
        pct((r, n))
    });
    if let Some((_, c)) = measured.first() {
        let keys = &c.classes[target];
        row(&format!("{keys} recall, >= 40% visible"), &|c| pct(c.recall_from(target, 0.4)));
        row(&format!("{keys} precision"), &|c| {
            let named: usize = c.counts.iter().map(|r| r[target]).sum();
            pct((c.counts[target][target], named))
        });
        row(&format!("{keys} missed (no cluster mostly it)"), &|c| {
            let n: usize = c.counts[target].iter().sum();
            pct((c.counts[target][c.classes.len()], n))
        });
        for b in 0..BINS {
            row(
                &format!("visible {:.1}-{:.1}", b as f64 / BINS as f64, (b + 1) as f64 / BINS as f64),
                &|c| {
                    let (_, _, n, r) = c.by_visible[b];
                    pct((r, n))
                },
            );
        }
        for (k, name) in c.classes.iter().enumerate() {
            row(&format!("recall {name}"), &|c| pct(c.recall_from(k, 0.0)));
        }
        row(&format!("{keys} named, no candidate: points/size/height"), &|c| {
            let [a, b, h, _] = c.not_candidates;
            format!("{a} / {b} / {h}")
        });
        row("  and by appearance", &|c| c.not_candidates[3].to_string());
        // Appearance residuals of the clusters that meet the size rule and
        // are named the target: the target's median and 90th percentile, the
        // others' 10th and median (a tolerance between the two tells them apart).
        let quantile = |c: &Confusion, of_target: bool, q: f64| {
            let mut v: Vec<f32> =
                c.appearance.iter().filter(|a| a.1 == of_target).filter_map(|a| a.0).collect();
            v.sort_by(f32::total_cmp);
            v.get(((v.len() as f64 - 1.0) * q).round() as usize).map_or("-".into(), |r| format!("{r:.3}"))
        };
        row(&format!("appearance residual, {keys}: median/90%"), &|c| {
            format!("{} / {}", quantile(c, true, 0.5), quantile(c, true, 0.9))
        });
        row("  the others: 10%/median", &|c| {
            format!("{} / {}", quantile(c, false, 0.1), quantile(c, false, 0.5))
        });
        row(&format!("{keys} candidates, mostly {keys}"), &|c| {
            let all: usize = c.candidates_by_owner.iter().sum();
            pct((c.candidates_by_owner[target], all))
        });
        row("  the others, mostly", &|c| {
            let mut by: Vec<(usize, &str)> = (0..c.candidates_by_owner.len())
                .filter(|&k| k != target && c.candidates_by_owner[k] > 0)
                .map(|k| (c.candidates_by_owner[k], c.classes.get(k).map_or("table", String::as_str)))
                .collect();
            by.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(b.1)));
            by.iter().take(2).map(|(k, name)| format!("{name} {k}")).collect::<Vec<_>>().join(", ")
        });
        // The candidates' poses, perception's -> refined by ICP.
        row(&format!("{keys} candidates, poses measured"), &|c| c.poses.len().to_string());
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
        };
        // The share of poses `ok` takes, perception's -> ICP's.
        let shares = |c: &Confusion, ok: &dyn Fn(&PoseError, usize) -> bool| {
            let share = |k: usize| {
                100.0 * c.poses.iter().filter(|p| ok(p, k)).count() as f64 / c.poses.len().max(1) as f64
            };
            format!("{:.0}% -> {:.0}%", share(0), share(1))
        };
        row("  centre error, median (mm)", &|c| {
            let m = |k: usize| median(c.poses.iter().map(|p| 1000.0 * p.centre[k]).collect());
            format!("{:.1} -> {:.1}", m(0), m(1))
        });
        row("  centre within 1 cm", &|c| shares(c, &|p, k| p.centre[k] <= 0.01));
        row("  yaw error, median (degrees)", &|c| {
            let m = |k: usize| median(c.poses.iter().map(|p| p.yaw_deg[k]).collect());
            format!("{:.1} -> {:.1}", m(0), m(1))
        });
        row("  yaw within 10 degrees", &|c| shares(c, &|p, k| p.yaw_deg[k] <= 10.0));
        row("  within the declare tolerances", &|c| {
            let [a, b] = c.within_declare;
            format!("{a} -> {b}")
        });
        row("  under 60% visible: centre (mm)", &|c| {
            let m = |k: usize| {
                median(c.poses.iter().filter(|p| p.visible < 0.6).map(|p| 1000.0 * p.centre[k]).collect())
            };
            format!("{:.1} -> {:.1}", m(0), m(1))
        });
    }
    s
}

/// `hypodagger vision --cache` (list the cache folder) or `--prune-cache`
/// (remove what this build cannot read; `hypodagger_envs::clutter::cache`).
pub fn cache(prune: bool) -> anyhow::Result<()> {
    use hypodagger_envs::clutter::cache::{self, CacheFile, Writer};
    let dir = cache_dir();
    let fail = |e: std::io::Error| anyhow::anyhow!("the cache folder {}: {e}", dir.display());
    let total = |v: &[CacheFile]| size(v.iter().map(|f| f.bytes).sum());
    if prune {
        let removed = cache::prune(&dir).map_err(fail)?;
        for f in &removed {
            println!("removed {} ({}, {})", f.path.display(), f.kind.name(), size(f.bytes));
        }
        let kept = cache::list(&dir).map_err(fail)?;
        println!(
            "{}: removed {} files, {}; {} files, {}, kept",
            dir.display(),
            removed.len(),
            total(&removed),
            kept.len(),
            total(&kept)
        );
        return Ok(());
    }
    let files = cache::list(&dir).map_err(fail)?;
    println!(
        "{} ($HYPODAGGER_CACHE, else the system's temporary folder): {} cache files, {}; this build's code is {}",
        dir.display(),
        files.len(),
        total(&files),
        hypodagger_envs::clutter::vision::CODE
    );
    if files.is_empty() {
        return Ok(());
    }
    println!("\n| file | kind | size | age | written by |\n|---|---|---|---|---|");
    for f in &files {
        let by = match &f.writer {
            Writer::ThisBuild => "this build".to_string(),
            Writer::Another(code) => format!("another build ({code})"),
            Writer::Unknown => "unknown (an older format, damaged, or unfinished)".to_string(),
        };
        let name = f.path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        println!("| {name} | {} | {} | {} | {by} |", f.kind.name(), size(f.bytes), age(f.age));
    }
    let gone: Vec<CacheFile> = files.into_iter().filter(CacheFile::prunable).collect();
    println!("\n`hypodagger vision --prune-cache` would remove {} of them, {}.", gone.len(), total(&gone));
    Ok(())
}

/// A file's size for people: kB under a megabyte, else MB.
fn size(b: u64) -> String {
    if b < 1_000_000 {
        format!("{:.1} kB", b as f64 / 1e3)
    } else {
        format!("{:.1} MB", b as f64 / 1e6)
    }
}

/// A file's age for people: seconds, minutes, hours or days.
fn age(d: std::time::Duration) -> String {
    let s = d.as_secs();
    match s {
        0..=119 => format!("{s} s"),
        120..=7199 => format!("{} min", s / 60),
        7200..=172_799 => format!("{} h", s / 3600),
        _ => format!("{} d", s / 86_400),
    }
}

/// `hypodagger vision [--confusion]`.
pub fn run(
    cfg: &ClutterRunConfig,
    confusion_scenes: Option<usize>,
    split: Split,
    out: &Path,
    progress: &crate::engine::progress::Progress,
) -> anyhow::Result<()> {
    let c = &cfg.clutter;
    let db = c.object_db().map_err(crate::UsageError)?;
    let t = Instant::now();
    let min_height = c.perception.plane_threshold * 1.5;
    // Built here, or read from the cache (or this process's memory).
    let (vpt, _) = Vpt::cached(&cache_dir(), &db, &c.camera, &c.vision, min_height);
    let key = hypodagger_envs::clutter::vision::cache_key(&db, &c.camera, &c.vision, min_height);
    println!(
        "classifier: {} models x {} views, {} descriptors, {} tree nodes ({:.2}s; cache {})",
        vpt.n_models,
        vpt.views.len() / vpt.n_models.max(1),
        vpt.descriptors.iter().sum::<u32>(),
        vpt.tree.nodes.len(),
        t.elapsed().as_secs_f64(),
        cache_dir().join(format!("vpt-{key:016x}.bin")).display()
    );
    // The calibration of the target detector (measured on a miss, then cached).
    let (calib, _) =
        hypodagger_envs::clutter::calibration::Calibration::cached(&cache_dir(), c, vpt.clone())?;
    println!(
        "target calibration on {} held-out heaps: {} candidates, {} the target; pooled precision {:.2}",
        calib.scenes,
        calib.bins.iter().map(|b| b.answers).sum::<usize>(),
        calib.bins.iter().map(|b| b.correct).sum::<usize>(),
        calib.pooled()
    );
    for b in &calib.bins {
        println!(
            "  score {:.2}-{:.2}: {} of {} the target, precision {:.2}",
            b.lo,
            b.hi,
            b.correct,
            b.answers,
            calib.precision((b.lo + b.hi) / 2.0)
        );
    }
    let Some(scenes) = confusion_scenes else { return Ok(()) };
    crate::engine::outdir::check_replaceable(out)?;
    let baseline = depth_only(cfg);
    let mut measured: Vec<(&str, Confusion)> = Vec::new();
    for (name, cfg) in std::iter::once(("RGB-D", cfg)).chain(baseline.as_ref().map(|b| ("depth only", b))) {
        let name = if baseline.is_none() { "this config" } else { name };
        let bar = progress.bar(scenes as u64, &format!("held-out scenes ({name})"), "scene");
        let m = confusion(cfg, scenes, split, |i| bar.set(i as u64))?;
        bar.finish();
        measured.push((name, m));
    }
    let refs: Vec<(&str, &Confusion)> = measured.iter().map(|(n, m)| (*n, m)).collect();
    let fig = recognition_figure(&refs);
    let target = db.index_of(&c.scene.target).expect("the config names a target in its database");
    let table = summary(&refs, target);
    crate::engine::outdir::write_run(out, "vision", |d| {
        write_measured(d, &measured[0].1)?;
        if let Some((_, m)) = measured.get(1) {
            write_measured(&d.join("depth-only"), m)?;
        }
        hypodagger::io::write_atomic(&d.join("summary.txt"), table.as_bytes())?;
        hypodagger::io::write_atomic(&d.join("recognition.svg"), plot::svg(&fig).as_bytes())?;
        plot::png(&fig).save_png(&d.join("recognition.png"))?;
        Ok(())
    })?;
    let split = format!("{split:?}").to_lowercase();
    println!("{scenes} held-out {split} scenes, {} spurious clusters:", measured[0].1.spurious);
    print!("{table}");
    let also = if measured.len() > 1 { ", depth-only/ the same for colour off" } else { "" };
    println!(
        "wrote {}/confusion.csv, confusion.json, confusion.png, recognition.csv, recognition.svg, recognition.png, summary.txt{also}",
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the same held-out heaps: under occlusion the recogniser errs (the
    /// matrix is not diagonal), objects mostly in view are named more often
    /// than objects mostly hidden, and colour names more than depth alone.
    /// Each "more" asks for disjoint 95% Wilson intervals, not a margin read
    /// off a run.
    #[test]
    fn colour_names_more_than_depth_alone_and_occlusion_costs_both() {
        let cfg = ClutterRunConfig::default_config();
        let rgbd = confusion(&cfg, 30, Split::Test, |_| {}).unwrap();
        let depth =
            confusion(&depth_only(&cfg).expect("the default uses colour"), 30, Split::Test, |_| {}).unwrap();
        let share = |(r, n): (usize, usize)| hypodagger::stats::wilson(r, n);
        for m in [&rgbd, &depth] {
            let (ok, n) = m.recognised();
            assert!(n > 100, "{n} objects seen");
            let off: usize = (0..m.classes.len())
                .map(|i| {
                    m.counts[i].iter().enumerate().filter(|(j, _)| *j != i).map(|(_, k)| k).sum::<usize>()
                })
                .sum();
            assert!(off > 0 && ok < n, "{:?}", m.counts);
            let rate = |bins: std::ops::Range<usize>| {
                share(m.by_visible[bins].iter().fold((0, 0), |a, b| (a.0 + b.3, a.1 + b.2)))
            };
            let (seen, hidden) = (rate(BINS - 1..BINS), rate(0..2));
            assert!(seen.0 > hidden.1, "mostly seen {seen:?}, mostly hidden {hidden:?}: {:?}", m.by_visible);
        }
        let (c, d) = (share(rgbd.recognised()), share(depth.recognised()));
        assert!(c.0 > d.1, "RGB-D {c:?} against depth only {d:?}");
        // The same heaps: the same objects seen.
        assert_eq!(rgbd.recognised().1, depth.recognised().1);
    }
}
