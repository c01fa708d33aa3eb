//! The run's outputs: `curve.csv`, `curve.json`, the learning-curve figure,
//! `timing.csv`, the selected models, and the summary printed on stdout.

use super::{DaggerConfig, Method, Outcome, RunResult, TestBoard};
use crate::engine::plot::{self, Figure, Panel, Series};
use hypodagger::dagger::RoundMetrics;
use hypodagger::io::write_atomic;
use hypodagger::stats::mean_ci;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:.6}"))
}

/// `curve.csv`: one row per learner, method, seed and round.
pub fn curve_csv(runs: &[RunResult]) -> String {
    let mut s = String::from(
        "learner,decoder,model,method,seed,round,beta,labels,labels_total,episodes,dataset_size,success_rate,successes,trials,mean_actions,fail_mine,fail_budget,fail_no_action,agreement,val_success_rate,selected,steps,person_seconds_per_label\n",
    );
    for r in runs {
        for m in &r.curve {
            let f = |k: &str| m.eval.failures.get(k).copied().unwrap_or(0);
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{:.6},{},{},{},{},{:.6},{},{},{},{},{},{},{:.6},{:.6},{},{},{}",
                r.learner,
                r.decoder,
                r.model,
                r.method.as_str(),
                r.seed,
                m.round,
                m.beta,
                m.labels,
                m.labels_total,
                m.episodes,
                m.dataset_size,
                m.eval.success_rate,
                m.eval.successes,
                m.eval.trials,
                opt(m.eval.mean_actions),
                f("mine"),
                f("budget"),
                f("no-action"),
                m.agreement,
                m.validation.success_rate,
                m.round == r.selected_round,
                m.steps,
                opt(m.person_seconds.map(|t| t / m.labels.max(1) as f64))
            );
        }
    }
    s
}

/// The learner names of `runs`, in order of first appearance.
pub fn learner_names(runs: &[RunResult]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for r in runs {
        if !v.contains(&r.learner) {
            v.push(r.learner.clone());
        }
    }
    v
}

/// Mean and 95% interval over seeds, per round, of `value`.
fn band(
    runs: &[&RunResult],
    x: impl Fn(&RoundMetrics) -> f64,
    value: impl Fn(&RoundMetrics) -> Option<f64>,
) -> Vec<(f64, f64, f64, f64)> {
    let rounds = runs.iter().map(|r| r.curve.len()).min().unwrap_or(0);
    (0..rounds)
        .map(|i| {
            let xs: Vec<f64> = runs.iter().map(|r| x(&r.curve[i])).collect();
            let vs: Vec<f64> = runs.iter().filter_map(|r| value(&r.curve[i])).collect();
            let m = mean_ci(&vs);
            let xm = xs.iter().sum::<f64>() / xs.len() as f64;
            (xm, m.mean, m.mean - m.half_width, m.mean + m.half_width)
        })
        .collect()
}

/// The learning-curve figure.
pub fn figure(cfg: &DaggerConfig, runs: &[RunResult], test_board: Option<&TestBoard>) -> Figure {
    let mut panels = Vec::new();
    type Metric = fn(&RoundMetrics) -> Option<f64>;
    let metrics: [(&str, &str, Metric); 2] = [
        ("success rate", "success rate", |m| Some(m.eval.success_rate)),
        ("mean actions (successes)", "actions", |m| m.eval.mean_actions),
    ];
    type Axis = fn(&RoundMetrics) -> f64;
    let axes: [(&str, Axis); 2] =
        [("round", |m| m.round as f64), ("expert labels", |m| m.labels_total as f64)];
    for (title, ylab, metric) in metrics {
        for (xlab, axis) in axes {
            let mut series = Vec::new();
            for (li, name) in learner_names(runs).iter().enumerate() {
                for method in [Method::Dagger, Method::Bc] {
                    let rs: Vec<&RunResult> =
                        runs.iter().filter(|r| &r.learner == name && r.method == method).collect();
                    if rs.is_empty() {
                        continue;
                    }
                    series.push(Series {
                        name: format!(
                            "{} {}",
                            name,
                            if method == Method::Dagger { "DAgger" } else { "BC (same labels)" }
                        ),
                        color: plot::palette(li),
                        dashed: method == Method::Bc,
                        points: band(&rs, axis, metric),
                    });
                }
            }
            panels.push(Panel {
                title: format!("{title} vs {xlab}"),
                x_label: xlab.into(),
                y_label: ylab.into(),
                series,
            });
        }
    }
    let board = test_board.map_or(String::new(), |b| format!(", tested on {}", b.size));
    Figure {
        title: format!("{}: {}{board} on {} seeds (mean, 95% CI)", cfg.name, cfg.env, cfg.seeds.len()),
        columns: 2,
        panels,
    }
}

/// Per learner and method: the selected rounds' evaluation over seeds.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub learner: String,
    pub method: Method,
    pub seeds: usize,
    pub success_rate: f64,
    pub success_ci95: f64,
    pub mean_actions: Option<f64>,
    /// Mean expert labels of the selected rounds.
    pub labels_total: f64,
}

pub fn summaries(runs: &[RunResult]) -> Vec<Summary> {
    let mut v = Vec::new();
    for name in learner_names(runs) {
        for method in [Method::Dagger, Method::Bc] {
            let rs: Vec<&RunResult> =
                runs.iter().filter(|r| r.learner == name && r.method == method).collect();
            if rs.is_empty() {
                continue;
            }
            let sel: Vec<&RoundMetrics> = rs.iter().map(|r| &r.curve[r.selected_round]).collect();
            let sr = mean_ci(&sel.iter().map(|m| m.eval.success_rate).collect::<Vec<_>>());
            let acts: Vec<f64> = sel.iter().filter_map(|m| m.eval.mean_actions).collect();
            v.push(Summary {
                learner: name.clone(),
                method,
                seeds: rs.len(),
                success_rate: sr.mean,
                success_ci95: sr.half_width,
                mean_actions: (!acts.is_empty()).then(|| acts.iter().sum::<f64>() / acts.len() as f64),
                labels_total: sel.iter().map(|m| m.labels_total as f64).sum::<f64>() / sel.len() as f64,
            });
        }
    }
    v
}

pub(super) fn write_outputs(
    cfg: &DaggerConfig,
    runs: &[RunResult],
    test_board: Option<&TestBoard>,
    dir: &Path,
) -> anyhow::Result<()> {
    write_atomic(&dir.join("curve.csv"), curve_csv(runs).as_bytes())?;
    let json = serde_json::json!({
        "name": cfg.name,
        "env": cfg.env,
        "expert": cfg.expert,
        "seeds": cfg.seeds,
        // Test and validation trials are distinct and disjoint, and no
        // roll-in or held-out episode starts on one (runs/tests/it/splits.rs).
        "splits": {
            "test_trials": runs.first().and_then(|r| r.curve.first()).map(|m| m.eval.trials),
            "validation_trials": runs.first().and_then(|r| r.curve.first()).map(|m| m.validation.trials),
            "heldout_episodes": cfg.heldout_episodes,
        },
        "runs": runs,
        "summary": summaries(runs),
    });
    let mut json = json;
    if let Some(b) = test_board {
        // The transfer protocol: the test trials are on another board.
        json["splits"]["test_board"] = b.label.clone().into();
    }
    write_atomic(&dir.join("curve.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    let fig = figure(cfg, runs, test_board);
    write_atomic(&dir.join("curve.svg"), plot::svg(&fig).as_bytes())?;
    plot::png(&fig).save_png(&dir.join("curve.png"))?;
    let mut t = String::from("learner,method,seed,round,fit_seconds\n");
    for r in runs {
        for (i, s) in r.fit_seconds.iter().enumerate() {
            let _ = writeln!(t, "{},{},{},{},{:.4}", r.learner, r.method.as_str(), r.seed, i, s);
        }
    }
    write_atomic(&dir.join("timing.csv"), t.as_bytes())?;
    for r in runs.iter().filter(|r| r.method == Method::Dagger) {
        if let Some(m) = &r.selected_model {
            let p = dir.join("models").join(format!("{}-seed{}.{}", r.learner, r.seed, m.file_extension()));
            write_atomic(&p, &m.to_bytes()?)?;
        }
    }
    Ok(())
}

/// A short table of the summaries, for stdout.
pub fn summary_text(o: &Outcome) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<12} {:<7} {:>6} {:>22} {:>13} {:>18}",
        "learner", "method", "seeds", "success (selected round)", "mean actions", "labels (selected)"
    );
    for x in &o.summaries {
        let _ = writeln!(
            s,
            "{:<12} {:<7} {:>6} {:>15.3} ± {:<5.3} {:>13} {:>18.0}",
            x.learner,
            x.method.as_str(),
            x.seeds,
            x.success_rate,
            x.success_ci95,
            x.mean_actions.map_or("–".into(), |v| format!("{v:.2}")),
            x.labels_total
        );
    }
    let d = o.dir.display();
    let _ =
        writeln!(s, "curves: {d}/curve.csv, {d}/curve.json (timing: {d}/timing.csv, models: {d}/models/)");
    let _ = writeln!(s, "plots:  {d}/curve.png, {d}/curve.svg");
    s
}
