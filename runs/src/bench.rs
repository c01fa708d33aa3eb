//! `hypodagger bench`: the speed figures of the README.
//!
//! * env steps per second on the default board, hypothesis update included
//!   (a seeded random walk over local actions, reset when an episode ends);
//! * per-step cost on square boards of 10 to 160 cells along the heuristic
//!   player's episodes: the env step with its hypothesis update, the local
//!   agents' features read locally (MC's state template, B8's 8 candidate
//!   templates), their sum and its ratio to the 10 x 10 board's, HP's
//!   decision, and the whole-board maps BE reads (exact EDT + a template);
//! * the SVM fit time of each agent on the default demonstration set;
//! * the wall time of the whole default `table` run, and of the same table
//!   on 20 x 20 and 40 x 40 boards.
//!
//! Figures are medians over repetitions, on one thread, except the whole
//! tables (played on every core, as `table` plays them).

use crate::engine::progress::Progress;
use crate::envs::minesweeper::config::RunConfig;
use hypodagger::features::{FeatureMaps, TemplateFeaturizer};
use hypodagger::seed::derive;
use hypodagger::{Env, Expert, LocalActionSpace, Scope};
use hypodagger_envs::minesweeper::{MineActions, MineState, Minesweeper, MinesweeperConfig};
use hypodagger_experts::minesweeper::Heuristic;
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

/// Mean seconds per step over `steps` local steps on an `n x n` board
/// (episodes reset when they end; resets are not timed). The walker is a
/// seeded random walk or the heuristic player HP (a local agent heading for
/// the structure, as the learned local agents do).
struct PerStep {
    /// The env step with its hypothesis update.
    env: f64,
    /// The same step of an env that keeps the coverage pyramid (what the
    /// pyramid's feature sets pay).
    env_pyramid: f64,
    /// MC's state template and B8's 8 candidate templates, read locally
    /// through the decoders' action space, per feature set of
    /// [`local_feature_sets`].
    local: Vec<f64>,
    /// HP's decision (coverage and inverse distance at the 8 neighbours);
    /// 0 for the random walk.
    hp: f64,
    /// The whole-board maps (EDT of the support) and one template from them,
    /// what BE's global candidates and the renders read.
    whole: f64,
    poses: usize,
}

/// The feature sets whose local step the scale bench times: the paper's
/// template, then each size-agnostic option, then all of them.
fn local_feature_sets() -> Vec<(&'static str, TemplateFeaturizer)> {
    let paper = TemplateFeaturizer::default();
    vec![
        ("paper template", paper.clone()),
        ("+ distance delta", TemplateFeaturizer { distance_delta: true, ..paper.clone() }),
        ("+ pyramid (6 levels)", TemplateFeaturizer { pyramid: 6, ..paper.clone() }),
        ("+ visits + since shrink", TemplateFeaturizer { visits: true, since_shrink: true, ..paper.clone() }),
        (
            "all of them",
            TemplateFeaturizer {
                distance_delta: true,
                pyramid: 6,
                visits: true,
                since_shrink: true,
                ..paper
            },
        ),
    ]
}

fn per_step(n: usize, steps: usize, seed: u64, heuristic: bool) -> PerStep {
    let mut env =
        Minesweeper::new(MinesweeperConfig { rows: n, cols: n, max_actions: 10 * n, ..Default::default() })
            .expect("valid board");
    let mut rng = StdRng::seed_from_u64(seed);
    let mut hp = Heuristic::new(seed);
    let feat = TemplateFeaturizer::default();
    let spaces: Vec<MineActions> =
        local_feature_sets().into_iter().map(|(_, f)| MineActions::new(f)).collect();
    let mut maps = FeatureMaps::new(n, n);
    let (mut cands, mut out) = (Vec::with_capacity(8), Vec::with_capacity(9 * 9));
    let (mut t_env, mut t_hp, mut t_whole) = (0.0, 0.0, 0.0);
    let mut t_local = vec![0.0; spaces.len()];
    let mut episode = 0u64;
    env.reset(seed);
    hp.reset(seed);
    let mut kept = env.clone();
    kept.keep_pyramid(true);
    let mut t_kept = 0.0;
    let mut nbrs = Vec::with_capacity(8);
    for _ in 0..steps {
        while env.outcome().is_some() {
            episode += 1;
            env.reset(seed ^ episode);
            kept.reset(seed ^ episode);
            hp.reset(seed ^ episode);
        }
        let a = if heuristic {
            let t = Instant::now();
            let a = black_box(hp.choose(env.state()));
            t_hp += t.elapsed().as_secs_f64();
            a
        } else {
            nbrs.clear();
            nbrs.extend(env.state().local_actions().map(|(_, c)| c));
            nbrs[rng.random_range(0..nbrs.len())]
        };
        let t = Instant::now();
        black_box(env.step(a).expect("legal"));
        t_env += t.elapsed().as_secs_f64();
        let t = Instant::now();
        black_box(kept.step(a).expect("the same episode"));
        t_kept += t.elapsed().as_secs_f64();
        let s = env.state();
        // One local step's features (MC's state, B8's candidates) under `space`, timed.
        let mut local = |space: &MineActions, s: &MineState| {
            let t = Instant::now();
            out.clear();
            space.state_features(s, &mut out);
            space.candidates(s, Scope::Local, &mut cands, &mut out);
            black_box(&out);
            t.elapsed().as_secs_f64()
        };
        for (t, space) in t_local.iter_mut().zip(&spaces) {
            *t += local(space, if space.featurizer().pyramid > 0 { kept.state() } else { s });
        }
        let t = Instant::now();
        maps.update(s.hypotheses(), false);
        out.clear();
        feat.extract(&maps, s.current(), s.current(), &mut out);
        black_box(&out);
        t_whole += t.elapsed().as_secs_f64();
    }
    let k = steps as f64;
    PerStep {
        env: t_env / k,
        env_pyramid: t_kept / k,
        local: t_local.iter().map(|t| t / k).collect(),
        hp: t_hp / k,
        whole: t_whole / k,
        poses: env.table().len(),
    }
}

/// The per-step cost on boards of 10 x 10 to 160 x 160 (the scale claim's
/// cost side: a local agent's step must not grow with the board).
fn per_step_table(quick: bool, progress: &Progress) {
    let reps = if quick { 1 } else { 5 };
    println!(
        "Steps of the heuristic player HP, budget 10 x side; a local agent's step = the env step \
         with its hypothesis update + MC's and B8's templates (read locally).\n"
    );
    println!(
        "Each feature set's column: the local agent's step (µs) = env step + MC's and B8's 9 templates \
         with those channels, and in brackets its cost against the same set on 10 x 10.\n"
    );
    let sets = local_feature_sets();
    let names: Vec<&str> = sets.iter().map(|(name, _)| *name).collect();
    println!(
        "| board | poses | env step + hypothesis update (µs) | the same, keeping the pyramid (µs) | {} \
         | HP's decision (µs) | whole-board maps: EDT + 1 template (µs) |",
        names.join(" | ")
    );
    println!("|---|---|---|---|{}---|---|", "---|".repeat(names.len()));
    let mut base: Option<Vec<f64>> = None;
    for n in [10usize, 20, 40, 80, 160] {
        let steps = if quick { 5_000 } else { 40_000 };
        let runs: Vec<PerStep> = (0..reps).map(|r| per_step(n, steps, 100 + r as u64, true)).collect();
        let m = |f: &dyn Fn(&PerStep) -> f64| median(runs.iter().map(f).collect());
        let steps: Vec<f64> = (0..names.len())
            .map(|i| {
                let kept = sets[i].1.pyramid > 0;
                m(&|r| if kept { r.env_pyramid } else { r.env } + r.local[i])
            })
            .collect();
        let base = base.get_or_insert_with(|| steps.clone());
        progress.line(&format!("board {n} x {n} done"));
        let cells: Vec<String> =
            steps.iter().zip(base.iter()).map(|(s, b)| format!("{:.2} ({:.2} x)", s * 1e6, s / b)).collect();
        println!(
            "| {n} x {n} | {} | {:.2} | {:.2} | {} | {:.2} | {:.2} |",
            runs[0].poses,
            m(&|r| r.env) * 1e6,
            m(&|r| r.env_pyramid) * 1e6,
            cells.join(" | "),
            m(&|r| r.hp) * 1e6,
            m(&|r| r.whole) * 1e6
        );
    }
}

/// `hypodagger bench --only scale`: the per-step table and the tables on
/// larger boards.
pub fn scale_bench(quick: bool, with_table: bool, progress: &Progress) -> anyhow::Result<()> {
    println!("## hypodagger bench --only scale\n");
    per_step_table(quick, progress);
    if with_table {
        scale_tables(quick)?;
    }
    Ok(())
}

/// The default table trained and played on 20 x 20 and 40 x 40 boards, the
/// budget the board's side x 10, and the transfer table (trained on 10 x 10,
/// played on 10 x 10 to 80 x 80: `runs/configs/transfer.toml`); once each,
/// on every core (they take seconds).
fn scale_tables(quick: bool) -> anyhow::Result<()> {
    let cfg = RunConfig::default_config();
    let quiet = Progress::new(true);
    println!();
    let sides: &[usize] = if quick { &[20] } else { &[20, 40] };
    for &n in sides {
        let mut big = cfg.clone();
        big.board.rows = n;
        big.board.cols = n;
        big.board.max_actions = 10 * n;
        let t = Instant::now();
        crate::engine::entry::TableRun::run(&big, &quiet)?;
        println!(
            "the default table on {n} x {n} (trained there, {}-action budget): {:.2} s",
            10 * n,
            t.elapsed().as_secs_f64()
        );
    }
    if !quick {
        let transfer = RunConfig::parse(TRANSFER_TOML, "runs/configs/transfer.toml")?;
        let t = Instant::now();
        crate::engine::entry::TableRun::run(&transfer, &quiet)?;
        println!(
            "the transfer table (runs/configs/transfer.toml: trained on 10 x 10, played on 10 x 10 to 80 x 80, \
             budget 1 action per cell): {:.2} s",
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// A continuous two-class dataset without repeated rows: `n` points of
/// `[0, 1]^dim` (seeded), labelled by a noisy non-linear rule (about 1
/// positive in 3).
fn continuous_dataset(n: usize, dim: usize, seed: u64) -> hypodagger::Dataset {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut d = hypodagger::Dataset::new(dim, 2);
    let mut x = vec![0.0; dim];
    for _ in 0..n {
        for v in x.iter_mut() {
            *v = rng.random::<f64>();
        }
        let r =
            (x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2) + 0.3 * x[2] * x[3] + rng.random_range(-0.05..0.05);
        d.push(&x, usize::from(r < 0.12));
    }
    d
}

/// `hypodagger bench --only svm`: SMO and DCD, with and without shrinking, on
/// a continuous 25 000 x 9 dataset, beside scikit-learn's libsvm (SVC) and
/// liblinear (LinearSVC) on the same file, with the time ratios, where
/// python3 has scikit-learn (`examples/svm_sklearn.py`).
pub fn svm_bench(quick: bool) -> anyhow::Result<()> {
    use hypodagger::Model;
    use hypodagger_policies::svm::{Solver, SvmConfig, SvmLearner};
    let (n, reps) = if quick { (5_000, 1) } else { (25_000, 3) };
    // DCD fits take tens of milliseconds: more repetitions for a steady median.
    let linear_reps = 3 * reps;
    let data = continuous_dataset(n, 9, 11);
    let dir = std::env::temp_dir().join(format!("hypodagger-svm-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let file = dir.join("continuous.libsvm");
    let mut text = String::new();
    for i in 0..data.len() {
        text.push_str(if data.label(i) == 1 { "+1" } else { "-1" });
        for (k, v) in data.row(i).iter().enumerate() {
            text.push_str(&format!(" {}:{v:?}", k + 1));
        }
        text.push('\n');
    }
    hypodagger::io::write_atomic(&file, text.as_bytes())?;
    let accuracy = |m: &dyn Model| {
        (0..data.len())
            .filter(|&i| {
                hypodagger::learn::argmax(&{
                    let mut s = vec![0.0; 2];
                    m.scores(data.row(i), &mut s);
                    s
                }) == data.label(i)
            })
            .count() as f64
            / data.len() as f64
    };
    println!(
        "\n## SVM fits on a continuous {n} x 9 dataset (no repeated rows; C = 1, balanced; medians of {reps} \
         kernel and {linear_reps} linear fits)\n"
    );
    let mut ours = Vec::new();
    for (solver, shrinking) in
        [(Solver::Kernel, false), (Solver::Kernel, true), (Solver::Linear, false), (Solver::Linear, true)]
    {
        let cfg = SvmConfig { solver, shrinking, probability: false, gamma: 2.0, ..Default::default() };
        let learner = SvmLearner::new(cfg.clone());
        let mut times = Vec::new();
        let mut model = None;
        for _ in 0..if solver == Solver::Linear { linear_reps } else { reps } {
            let t = Instant::now();
            model = Some(learner.fit_svm(&data, 1)?);
            times.push(t.elapsed().as_secs_f64());
        }
        let m = model.expect("at least one repetition");
        ours.push((cfg.describe(), median(times), accuracy(&m), m.n_support()));
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/svm_sklearn.py");
    let reference = std::process::Command::new("python3")
        .arg(&script)
        .arg(&file)
        .arg(reps.to_string())
        .arg(linear_reps.to_string())
        .output()
        .map_err(|e| format!("python3: {e}"))
        .and_then(|o| {
            if o.status.success() {
                serde_json::from_slice::<serde_json::Value>(&o.stdout)
                    .map_err(|e| format!("unreadable output: {e}"))
            } else {
                Err(String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("failed").to_string())
            }
        });
    let _ = std::fs::remove_dir_all(&dir);
    println!("| solver | fit (s) | training accuracy | support vectors | reference | reference fit (s) | ours / reference |");
    println!("|---|---|---|---|---|---|---|");
    for (i, (name, secs, acc, sv)) in ours.iter().enumerate() {
        let kernel = i < 2;
        let (rname, rsecs, racc) = match &reference {
            Ok(v) if kernel => (
                format!("scikit-learn {} SVC (libsvm, shrinking)", v["sklearn"].as_str().unwrap_or("?")),
                v["svc_seconds"].as_f64(),
                v["svc_accuracy"].as_f64(),
            ),
            Ok(v) => (
                format!("scikit-learn {} LinearSVC (liblinear)", v["sklearn"].as_str().unwrap_or("?")),
                v["linear_seconds"].as_f64(),
                v["linear_accuracy"].as_f64(),
            ),
            Err(why) => (format!("skipped ({why})"), None, None),
        };
        let sv = if kernel { sv.to_string() } else { "–".into() };
        let (rs, ratio) = match rsecs {
            Some(r) => {
                (format!("{r:.3} (accuracy {:.4})", racc.unwrap_or(f64::NAN)), format!("{:.2}", secs / r))
            }
            None => ("–".into(), "–".into()),
        };
        println!("| {name} | {secs:.3} | {acc:.4} | {sv} | {rname} | {rs} | {ratio} |");
    }
    Ok(())
}

/// The transfer config, embedded for the bench.
const TRANSFER_TOML: &str = include_str!("../configs/transfer.toml");

/// One DAgger run per learner (seed 1, no baseline): mean wall time of a
/// round, and the fit time and dataset size of the last round.
fn dagger_rounds(quick: bool) -> anyhow::Result<()> {
    use crate::engine::dagger::{LearnerEntry, Plugged};
    use crate::envs::minesweeper::task::run_plugged;
    use hypodagger_policies::LearnerSpec;
    let mut cfg = crate::envs::default_dagger();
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
        let entry = LearnerEntry { name: name.into(), decoder: dec.into(), model, features, query: None };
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
    let opts = crate::engine::dagger::Options {
        out: dir.clone(),
        resume: false,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        halt: Default::default(),
        person: None,
    };
    let t = Instant::now();
    crate::envs::run_dagger(&crate::envs::default_dagger(), &opts, &Progress::new(true))?;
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

/// The cost of one clutter action under `run` (its clutter section), by
/// stage, and of its clutter table.
pub fn clutter_bench(
    run: &crate::envs::clutter::config::ClutterRunConfig,
    quick: bool,
    with_table: bool,
) -> anyhow::Result<()> {
    use hypodagger::{LocalActionSpace, Observe, Scope};
    use hypodagger_envs::clutter::actions::{ClutterActions, ClutterFeatures};
    use hypodagger_envs::clutter::belief::{ClutterHypotheses, ClutterObservation};
    use hypodagger_envs::clutter::lookahead::HeapModel;
    use hypodagger_envs::clutter::perception::{Perceiver, ShapeMatch};
    use hypodagger_envs::clutter::{Clutter, ClutterConfig};
    let cfg: ClutterConfig = run.clutter.clone();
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
    let space =
        ClutterActions::new(ClutterFeatures::default(), HeapModel::new(&env.cfg).expect("the env's config"));
    let n = if quick { 20 } else { 120 };
    // Per stage, one time per action.
    let mut t: [Vec<f64>; 10] = Default::default();
    // Perception's first stages alone: no classifier, no ICP.
    let mut no_icp = env.cfg.perception.clone();
    no_icp.icp.enabled = false;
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
            let bare = Perceiver { classifier: &shape, cfg: &no_icp, ..env.perceiver() }.perceive(&img, 0);
            t[2].push(clock.elapsed().as_secs_f64());
            black_box(bare.detections.len());
            let clock = Instant::now();
            let p = env.perceive(&img, 0);
            t[3].push(clock.elapsed().as_secs_f64());
            // What naming every cluster costs on top (only traces and renders do).
            let clock = Instant::now();
            black_box((0..p.detections.len()).map(|d| env.class_of(&p, d)).sum::<usize>());
            t[7].push(clock.elapsed().as_secs_f64());
            // What ICP costs per target candidate (`perception.icp`; inside perception's time when enabled).
            let clock = Instant::now();
            let target = &env.db.models[env.target_model];
            for &d in &p.candidates {
                black_box(p.refine(d, target, &img.depth, &env.camera, &env.cfg.perception.icp));
            }
            if !p.candidates.is_empty() {
                t[8].push(clock.elapsed().as_secs_f64() / p.candidates.len() as f64);
            }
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
            // A top grasp planned on every cluster, as each step does (`envs/src/clutter/grasp.rs`).
            let clock = Instant::now();
            black_box(env.plan_grasps(&p, &h.maps));
            t[9].push(clock.elapsed().as_secs_f64());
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
    row(
        "the VPT classifier on the clusters that could be the target, ICP on its candidates (the rest of perception)",
        &classify,
    );
    row("(naming the other clusters too, as traces and renders do)", &t[7]);
    if t[8].is_empty() {
        println!("| (ICP, per target candidate: no candidate was seen) | – | – |");
    } else {
        row(&format!("(ICP alone, per target candidate, {} seen; `perception.icp`)", t[8].len()), &t[8]);
    }
    row("hypothesis set", &t[4]);
    row("a top grasp planned on every cluster", &t[9]);
    row("features of every candidate action", &t[5]);
    row("the whole env step", &t[6]);
    println!(
        "\nbuilding the classifier ({} models x {} views): {t_build:.2} s (then cached)",
        vpt.n_models,
        vpt.views.len() / vpt.n_models.max(1)
    );

    if with_table {
        let t = Instant::now();
        crate::engine::entry::TableRun::run(run, &Progress::new(true))?;
        println!(
            "\nclutter table (40 oracle demonstrations, 2 fits, 5 rows x 100 scenes): {:.2} s",
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

pub fn run(
    clutter: &crate::envs::clutter::config::ClutterRunConfig,
    quick: bool,
    with_table: bool,
    with_dagger: bool,
    progress: Progress,
) -> anyhow::Result<()> {
    let reps = if quick { 1 } else { 5 };
    println!("## hypodagger bench ({} repetitions, medians, one thread; whole tables on every core)\n", reps);

    let steps = if quick { 20_000 } else { 200_000 };
    let sps = median((0..reps).map(|r| 1.0 / per_step(10, steps, r as u64, false).env).collect());
    println!("env steps per second, 10 x 10 board, hypothesis update included: {:.0}\n", sps);
    per_step_table(quick, &progress);

    let cfg = RunConfig::default_config();
    let t = Instant::now();
    let demos = crate::envs::minesweeper::task::demonstrations(&cfg, |_| {})?;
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
            let f = crate::envs::minesweeper::task::fit(&cfg, &demos, kind)?;
            times.push(f.seconds);
            sv = f.model.n_support();
        }
        println!("| {} | {} | {:.1} | {} |", kind.as_str(), demos.of(kind).len(), median(times) * 1e3, sv);
    }
    let mut lin = cfg.clone();
    lin.svm.solver = hypodagger_policies::svm::Solver::Linear;
    for kind in [DecoderKind::Mc, DecoderKind::Be, DecoderKind::B8] {
        let times: Vec<f64> = (0..reps)
            .map(|_| crate::envs::minesweeper::task::fit(&lin, &demos, kind).map(|f| f.seconds))
            .collect::<Result<_, _>>()?;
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
                crate::engine::entry::TableRun::run(&cfg, &quiet).map(|_| t.elapsed().as_secs_f64())
            })
            .collect::<Result<_, _>>()?;
        println!(
            "\nwhole default table (demonstrations, 3 fits, 6 rows x 100 trials): {:.3} s",
            median(times)
        );
    }
    svm_bench(quick)?;
    if with_table {
        scale_tables(quick)?;
    }
    optimal_bench(quick)?;
    clutter_bench(clutter, quick, with_table)?;
    if with_dagger {
        dagger_rounds(quick)?;
    }
    Ok(())
}
