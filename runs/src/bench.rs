//! `hypodagger bench`: the speed figures of the README.
//!
//! * env steps per second on the default board, hypothesis update included
//!   (a seeded random walk over local actions, reset when an episode ends);
//! * per-step cost on square boards of 10 to 160 cells: the env step with its
//!   hypothesis update, and the features (exact EDT + a 3 x 3 template);
//! * the SVM fit time of each agent on the default demonstration set;
//! * the wall time of the whole default `table` run, and of the same table
//!   on 20 x 20 and 40 x 40 boards.
//!
//! Figures are medians over repetitions, on one thread.

use crate::config::RunConfig;
use crate::mine;
use crate::progress::Progress;
use hypodagger::features::{FeatureMaps, TemplateFeaturizer};
use hypodagger::seed::derive;
use hypodagger::Env;
use hypodagger_envs::minesweeper::{Minesweeper, MinesweeperConfig};
use hypodagger_policies::DecoderKind;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Mean seconds per env step and per feature computation over `steps`
/// random local steps on an `n x n` board.
fn per_step(n: usize, steps: usize, seed: u64) -> (f64, f64, usize) {
    let mut env = Minesweeper::new(MinesweeperConfig {
        rows: n,
        cols: n,
        max_actions: hypodagger::check::limits::ACTIONS,
        ..Default::default()
    })
    .expect("valid board");
    let mut rng = StdRng::seed_from_u64(seed);
    let feat = TemplateFeaturizer::default();
    let mut maps = FeatureMaps::new(n, n);
    let mut out = Vec::with_capacity(9);
    let (mut t_env, mut t_feat, mut done, mut episode) = (0.0, 0.0, 0usize, 0u64);
    env.reset(episode);
    let mut nbrs = Vec::with_capacity(8);
    while done < steps {
        while env.outcome().is_some() {
            episode += 1;
            env.reset(seed ^ episode);
        }
        nbrs.clear();
        nbrs.extend(env.state().local_actions().map(|(_, c)| c));
        let a = nbrs[rng.random_range(0..nbrs.len())];
        let t = Instant::now();
        black_box(env.step(a).expect("legal"));
        t_env += t.elapsed().as_secs_f64();
        let t = Instant::now();
        maps.update(env.state().hypotheses(), false);
        out.clear();
        feat.extract(&maps, env.state().current(), &mut out);
        black_box(&out);
        t_feat += t.elapsed().as_secs_f64();
        done += 1;
    }
    (t_env / steps as f64, t_feat / steps as f64, env.table().len())
}

/// One DAgger run per learner (seed 1, no baseline): mean wall time of a
/// round, and the fit time and dataset size of the last round.
fn dagger_rounds(quick: bool) -> anyhow::Result<()> {
    use crate::dagger::{run_plugged, DaggerConfig, LearnerEntry, Plugged};
    use hypodagger_policies::LearnerSpec;
    let mut cfg = DaggerConfig::default_config();
    cfg.seeds = vec![1];
    cfg.dagger.baseline = false;
    if quick {
        cfg.dagger.rounds = 3;
    }
    let spec = |t: &str| -> LearnerSpec { toml::from_str(t).expect("valid learner spec") };
    let svm = r#"type = "svm"
class_weight = "balanced""#;
    let mut entries = vec![
        ("MC-SVM", "MC", spec(svm), None),
        ("B8-SVM", "B8", spec(svm), None),
        ("BE-SVM", "BE", spec(svm), None),
        ("MC-DCD", "MC", spec("type = \"svm\"\nsolver = \"linear\""), None),
        ("MC-CS", "MC", spec("type = \"crammer-singer\""), None),
        ("MC-LR", "MC", spec("type = \"logistic\""), None),
        ("MC-MLP", "MC", cfg.learners[2].model.clone(), None),
    ];
    let cnn_feat = TemplateFeaturizer { size: 9, mine_probability: true, opened: true, ..Default::default() };
    entries.push(("MC-CNN", "MC", spec("type = \"cnn\""), Some(cnn_feat)));
    println!("\n| learner | rounds | mean round (s) | last fit (s) | last dataset |");
    println!("|---|---|---|---|---|");
    for (name, dec, model, features) in entries {
        let entry = LearnerEntry { name: name.into(), decoder: dec.into(), model, features };
        let plugged = Plugged::from_entry(&cfg, &entry)?;
        let t = Instant::now();
        let runs = run_plugged(&cfg, &[plugged], 1)?;
        let secs = t.elapsed().as_secs_f64();
        let r = &runs[0];
        let last = r.curve.last().expect("at least one round");
        println!(
            "| {name} | {} | {:.3} | {:.3} | {} |",
            r.curve.len(),
            secs / r.curve.len() as f64,
            r.fit_seconds.last().copied().unwrap_or(0.0),
            last.dataset_size
        );
    }
    let dir = std::env::temp_dir().join(format!("hypodagger-bench-{}", std::process::id()));
    let opts = crate::dagger::Options {
        out: dir.clone(),
        resume: false,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        halt: Default::default(),
    };
    let t = Instant::now();
    crate::dagger::run(&DaggerConfig::default_config(), &opts, &Progress::new(true))?;
    println!(
        "\ndefault DAgger comparison (3 learners x 5 seeds x 10 rounds, DAgger + BC, {} threads): {:.2} s",
        opts.threads,
        t.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(dir);
    Ok(())
}

/// The exact optimum's solve time per board, on every core and on one, beside
/// the brute-force Python recursion of `examples/optimal_brute.py` (the same
/// definition, plain memoised search over frozensets) where `python3` runs:
/// both values must agree.
pub fn optimal_bench(quick: bool) -> anyhow::Result<()> {
    use hypodagger_envs::minesweeper::{PoseTable, Shape};
    use hypodagger_experts::optimal::Solver;
    use std::sync::Arc;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/optimal_brute.py");
    println!(
        "\n| exact optimum, F = 100, the H at 0 and 90 degrees | poses | states | Rust, {threads} threads (s) | Rust, 1 thread (s) | Python brute force (s) | Python / Rust ({threads} threads) |\n|---|---|---|---|---|---|---|"
    );
    let sizes: &[usize] = if quick { &[6, 8] } else { &[6, 7, 8, 9, 10] };
    let python_max = if quick { 8 } else { 9 };
    for &n in sizes {
        let cfg = RunConfig::default_config();
        let table = Arc::new(PoseTable::new(
            n,
            n,
            &Shape::parse(&cfg.board.shape).map_err(anyhow::Error::msg)?,
            &cfg.board.rotations,
        ));
        let mut timed = Vec::new();
        for t in [threads, 1] {
            let solver = Solver::new(table.clone(), cfg.optimal.clone());
            let clock = Instant::now();
            let v = solver.solve_all(t).map_err(|e| anyhow::anyhow!("{n} x {n}: {e}"))?;
            timed.push((clock.elapsed().as_secs_f64(), v, solver.states()));
        }
        let (secs, v, states) = timed[0];
        let python = if n <= python_max {
            python_brute(&script, n)
        } else {
            Err("not run (about 12 min at 10 x 10)".into())
        };
        let (py, ratio) = match python {
            Ok((py_secs, py_cost)) => {
                anyhow::ensure!(
                    (py_cost - v.cost).abs() < 1e-9,
                    "{n} x {n}: the Python recursion gives {py_cost}, the solver {}",
                    v.cost
                );
                (format!("{py_secs:.2} (same value)"), format!("{:.0}x", py_secs / secs.max(1e-9)))
            }
            Err(why) => (why, "–".into()),
        };
        println!(
            "| {n} x {n} | {} | {states} | {secs:.3} | {:.3} | {py} | {ratio} |",
            table.len(),
            timed[1].0
        );
    }
    Ok(())
}

/// Run the Python brute force on an `n x n` board: its seconds and cost.
fn python_brute(script: &Path, n: usize) -> Result<(f64, f64), String> {
    if !script.is_file() {
        return Err(format!("skipped ({} not found)", script.display()));
    }
    let o = std::process::Command::new("python3")
        .arg(script)
        .args(["--rows", &n.to_string(), "--cols", &n.to_string()])
        .output()
        .map_err(|e| format!("skipped (python3: {e})"))?;
    if !o.status.success() {
        return Err(format!("failed: {}", String::from_utf8_lossy(&o.stderr).trim()));
    }
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).map_err(|e| format!("unreadable output: {e}"))?;
    match (v["seconds"].as_f64(), v["cost"].as_f64()) {
        (Some(s), Some(c)) => Ok((s, c)),
        _ => Err("output without seconds and cost".into()),
    }
}

/// The cost of one clutter action, by stage, and of the clutter table.
pub fn clutter_bench(quick: bool, with_table: bool) -> anyhow::Result<()> {
    use hypodagger::{LocalActionSpace, Observe, Scope};
    use hypodagger_envs::clutter::actions::{ClutterActions, ClutterFeatures};
    use hypodagger_envs::clutter::belief::{ClutterHypotheses, ClutterObservation};
    use hypodagger_envs::clutter::perception::{perceive, ShapeMatch};
    use hypodagger_envs::clutter::{Clutter, ClutterConfig};
    let cfg = ClutterConfig::default();
    let db = cfg.object_db().map_err(anyhow::Error::msg)?;
    let t = Instant::now();
    let vpt = hypodagger_envs::clutter::vision::Vpt::build(
        &db,
        &cfg.camera,
        &cfg.vision,
        cfg.perception.plane_threshold * 1.5,
    );
    let t_build = t.elapsed().as_secs_f64();
    let mut env = Clutter::new(cfg)?;
    // Scenes: layouts drawn and settled per hidden heap (rejection sampling), and the time per reset.
    let resets = if quick { 10 } else { 40 };
    let (mut draws, mut reset_s, mut objects) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 0..resets {
        let clock = Instant::now();
        env.try_reset(derive(99, "bench-scene", seed))?;
        reset_s.push(clock.elapsed().as_secs_f64());
        draws.push(env.truth().draws as f64);
        objects.push(env.truth().snapshot.objects.len() as f64 - 1.0);
    }
    let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "\nclutter scenes ({resets} resets): {:.1} layouts drawn per hidden heap (median {:.0}, max {:.0}), {:.1} clutter objects on the table, {:.0} ms per reset (median)",
        avg(&draws),
        median(draws.clone()),
        draws.iter().cloned().fold(0.0, f64::max),
        avg(&objects),
        median(reset_s.clone()) * 1e3
    );
    let shape = ShapeMatch(env.db.clone());
    let space = ClutterActions::new(ClutterFeatures::default());
    let n = if quick { 20 } else { 120 };
    // Per stage, one time per action.
    let mut t: [Vec<f64>; 7] = Default::default();
    let mut done = 0;
    let mut seed = 0u64;
    let mut rng = StdRng::seed_from_u64(1);
    while done < n {
        env.try_reset(seed)?;
        seed += 1;
        while env.outcome().is_none() && done < n && !env.state().feasible.is_empty() {
            let s = env.state();
            let a = s.feasible[rng.random_range(0..s.feasible.len())];
            // The stages of a step, timed one by one on the same action.
            let clock = Instant::now();
            let (_, w, _) = env.simulate(&a);
            t[0].push(clock.elapsed().as_secs_f64());
            let clock = Instant::now();
            let img = env.camera.render(&w, 0).image;
            t[1].push(clock.elapsed().as_secs_f64());
            let clock = Instant::now();
            let bare = perceive(&img, &env.camera, &env.db, &shape, env.target_model, &env.cfg.perception, 0);
            t[2].push(clock.elapsed().as_secs_f64());
            black_box(bare.detections.len());
            let clock = Instant::now();
            let p = env.perceive(&img, 0);
            t[3].push(clock.elapsed().as_secs_f64());
            let clock = Instant::now();
            let mut h = ClutterHypotheses::new(env.grid().clone());
            let declare = env.calibration.declared(&p, env.cfg.belief.confidence);
            let candidates = env.calibration.weighted(&p);
            h.observe(&ClutterObservation {
                image: &img,
                camera: &env.camera,
                percept: &p,
                declare,
                candidates,
            });
            t[4].push(clock.elapsed().as_secs_f64());
            black_box(h.alive().len());
            let clock = Instant::now();
            let (mut acts, mut feats) = (Vec::new(), Vec::new());
            space.candidates(env.state(), Scope::Global, &mut acts, &mut feats);
            black_box(&feats);
            t[5].push(clock.elapsed().as_secs_f64());
            let clock = Instant::now();
            env.step(a)?;
            t[6].push(clock.elapsed().as_secs_f64());
            done += 1;
        }
    }
    let ms = |v: &[f64]| median(v.to_vec()) * 1e3;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64 * 1e3;
    let classify: Vec<f64> = t[3].iter().zip(&t[2]).map(|(a, b)| a - b).collect();
    let c = &env.cfg;
    println!(
        "\n| clutter action, {n} random feasible actions, one core (ms) | median | mean |\n|---|---|---|"
    );
    let row = |name: &str, v: &[f64]| println!("| {name} | {:.2} | {:.2} |", ms(v), mean(v));
    row("physics: execute the primitive and settle", &t[0]);
    row(&format!("depth image ({} x {} ray casts with noise)", c.camera.width, c.camera.height), &t[1]);
    row("perception without the classifier: plane fit, clustering", &t[2]);
    row("the VPT classifier on every cluster (the rest of perception)", &classify);
    row("hypothesis set", &t[4]);
    row("features of every candidate action", &t[5]);
    row("the whole env step", &t[6]);
    println!(
        "\nbuilding the classifier ({} models x {} views): {t_build:.2} s (then cached)",
        vpt.n_models,
        vpt.views.len() / vpt.n_models.max(1)
    );

    if with_table {
        let cfg = crate::clutter::ClutterRunConfig::default_config();
        let t = Instant::now();
        crate::tasks::TableRun::run(&cfg, &Progress::new(true))?;
        println!(
            "\nclutter table (40 oracle demonstrations, 2 fits, 5 rows x 100 scenes): {:.2} s",
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

pub fn run(quick: bool, with_table: bool, with_dagger: bool, progress: Progress) -> anyhow::Result<()> {
    let reps = if quick { 1 } else { 5 };
    println!("## hypodagger bench ({} repetitions, medians, one thread)\n", reps);

    let steps = if quick { 20_000 } else { 200_000 };
    let sps = median(
        (0..reps)
            .map(|r| {
                let (e, _, _) = per_step(10, steps, r as u64);
                1.0 / e
            })
            .collect(),
    );
    println!("env steps per second, 10 x 10 board, hypothesis update included: {:.0}\n", sps);

    println!("| board | poses | env step + hypothesis update (µs) | features: EDT + 3x3 template (µs) |");
    println!("|---|---|---|---|");
    for n in [10usize, 20, 40, 80, 160] {
        let steps = ((if quick { 200_000 } else { 2_000_000 }) / (n * n)).max(50);
        let mut e = Vec::new();
        let mut f = Vec::new();
        let mut poses = 0;
        for r in 0..reps {
            let (a, b, p) = per_step(n, steps, 100 + r as u64);
            e.push(a);
            f.push(b);
            poses = p;
        }
        progress.line(&format!("board {n} x {n} done"));
        println!("| {n} x {n} | {poses} | {:.2} | {:.2} |", median(e) * 1e6, median(f) * 1e6);
    }

    let cfg = RunConfig::default_config();
    let t = Instant::now();
    let demos = mine::demonstrations(&cfg, |_| {})?;
    println!(
        "\ndemonstrations ({} info-gain episodes, {} states): {:.3} s\n",
        demos.episodes,
        demos.states,
        t.elapsed().as_secs_f64()
    );
    println!("| agent | samples | SVM fit (ms) | support vectors |");
    println!("|---|---|---|---|");
    for kind in [DecoderKind::Mc, DecoderKind::Be, DecoderKind::B8] {
        let mut times = Vec::new();
        let mut sv = 0;
        for _ in 0..reps {
            let f = mine::fit(&cfg, &demos, kind)?;
            times.push(f.seconds);
            sv = f.model.n_support();
        }
        println!("| {} | {} | {:.1} | {} |", kind.as_str(), demos.of(kind).len(), median(times) * 1e3, sv);
    }
    let mut lin = cfg.clone();
    lin.svm.solver = hypodagger_policies::svm::Solver::Linear;
    for kind in [DecoderKind::Mc, DecoderKind::Be, DecoderKind::B8] {
        let times: Vec<f64> =
            (0..reps).map(|_| mine::fit(&lin, &demos, kind).map(|f| f.seconds)).collect::<Result<_, _>>()?;
        println!(
            "| {} (linear DCD) | {} | {:.1} | – |",
            kind.as_str(),
            demos.of(kind).len(),
            median(times) * 1e3
        );
    }

    if with_table {
        let quiet = Progress::new(true);
        let times: Vec<f64> = (0..reps)
            .map(|_| {
                let t = Instant::now();
                crate::tasks::TableRun::run(&cfg, &quiet).map(|_| t.elapsed().as_secs_f64())
            })
            .collect::<Result<_, _>>()?;
        println!(
            "\nwhole default table (demonstrations, 3 fits, 6 rows x 100 trials): {:.3} s",
            median(times)
        );
        // The same table trained and played on larger boards, the budget
        // the board's side x 10 (once each: they take seconds to a minute).
        let sides: &[usize] = if quick { &[20] } else { &[20, 40] };
        for &n in sides {
            let mut big = cfg.clone();
            big.board.rows = n;
            big.board.cols = n;
            big.board.max_actions = 10 * n;
            let t = Instant::now();
            crate::tasks::TableRun::run(&big, &quiet)?;
            println!(
                "the same table on {n} x {n} (trained there, {}-action budget): {:.2} s",
                10 * n,
                t.elapsed().as_secs_f64()
            );
        }
    }
    optimal_bench(quick)?;
    clutter_bench(quick, with_table)?;
    if with_dagger {
        dagger_rounds(quick)?;
    }
    Ok(())
}
