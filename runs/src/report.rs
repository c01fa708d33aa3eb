//! `hypodagger report DIR`: the statistics of a sweep, read from its job
//! folders alone (never from a process's memory), so a local run, a killed
//! and resumed one and a Slurm array give the same bytes.
//!
//! Seeds are the runs and tasks (grid points) the tasks of rliable's
//! statistics ([`hypodagger::stats`]): interquartile mean and mean with
//! stratified-bootstrap percentile intervals, and probabilities of
//! improvement. Writes `report.md`, `report.json` and, where there is a curve
//! to draw, `report.svg` and `report.png`.
//!
//! * **table sweeps**: per agent, the success rate (IQM and mean over jobs),
//!   the mean actions of successful trials, failures by reason, and P(X > Y)
//!   on success for every pair of learned and heuristic agents;
//! * **dagger sweeps**: per learner, DAgger and BC at equal expert labels —
//!   the final round's success, the area under success-versus-labels (the
//!   mean success over the label range, trapezoids), the selected round's
//!   success with its own label count — P(DAgger > BC) on the final round
//!   and on the area, and IQM learning curves with their bands.

use crate::engine::plot::{self, Figure, Panel, Series};
use crate::sweep::{finished, JobInfo, ReportSpec};
use crate::UsageError;
use hypodagger::io::write_atomic;
use hypodagger::seed::derive;
use hypodagger::stats::{self, Interval};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// What `jobs.json` holds.
#[derive(Deserialize)]
struct JobsFile {
    name: String,
    command: String,
    env: String,
    seeds: Vec<u64>,
    tasks: usize,
    jobs: Vec<JobInfo>,
    report: ReportSpec,
    /// The builds that finished the jobs, each with its jobs (read from the
    /// job folders, not from jobs.json).
    #[serde(skip)]
    builds: BTreeMap<String, Vec<usize>>,
}

/// Job indices as short ranges: "0-3, 7, 9-10".
fn job_ranges(v: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut k = i;
        while k + 1 < v.len() && v[k + 1] == v[k] + 1 {
            k += 1;
        }
        out.push(if k > i { format!("{}-{}", v[i], v[k]) } else { v[i].to_string() });
        i = k + 1;
    }
    out.join(", ")
}

/// The builds of a sweep, for its report: "0.1.0+ab… (jobs 0-9)".
fn builds_text(b: &BTreeMap<String, Vec<usize>>) -> String {
    b.iter().map(|(k, v)| format!("{k} (jobs {})", job_ranges(v))).collect::<Vec<_>>().join("; ")
}

/// An IQM and a mean, each with its interval.
#[derive(Clone, Debug, Serialize)]
pub struct Aggregate {
    pub iqm: Interval,
    pub mean: Interval,
}

fn aggregate(s: &[Vec<f64>], r: &ReportSpec, seed: u64) -> Aggregate {
    Aggregate {
        iqm: stats::stratified_bootstrap(s, stats::iqm, r.reps, r.confidence, derive(seed, "iqm", 0)),
        mean: stats::stratified_bootstrap(s, stats::mean, r.reps, r.confidence, derive(seed, "mean", 0)),
    }
}

fn read_json(p: &Path) -> Result<Value, UsageError> {
    let b = std::fs::read(p).map_err(|e| UsageError(format!("cannot read {}: {e}", p.display())))?;
    serde_json::from_slice(&b).map_err(|e| UsageError(format!("{}: not valid JSON: {e}", p.display())))
}

/// An interval of counts (labels), without decimals.
fn fmt_n(i: &Interval) -> String {
    format!("{:.0} ({:.0}–{:.0})", i.point, i.low, i.high)
}

fn fmt_i(i: &Interval) -> String {
    format!("{:.3} ({:.3}–{:.3})", i.point, i.low, i.high)
}

/// What the report wrote.
pub struct ReportOutcome {
    pub files: Vec<String>,
    pub jobs: usize,
}

/// Aggregate the sweep in `dir`; `reps` overrides the spec's repetitions.
pub fn run(dir: &Path, reps: Option<usize>, mixed_builds: bool) -> anyhow::Result<ReportOutcome> {
    let jf = dir.join("jobs.json");
    if !jf.is_file() {
        return Err(UsageError(format!("{}: no sweep here (no jobs.json)", dir.display())).into());
    }
    let mut jobs: JobsFile = serde_json::from_value(read_json(&jf)?)
        .map_err(|e| UsageError(format!("{}: not a sweep's jobs.json: {e}", jf.display())))?;
    if let Some(r) = reps {
        hypodagger::check::count("--reps", r, 100, 10_000_000).map_err(UsageError)?;
        jobs.report.reps = r;
    }
    let missing: Vec<usize> = jobs.jobs.iter().filter(|j| !finished(dir, j)).map(|j| j.index).collect();
    if !missing.is_empty() {
        return Err(UsageError(format!(
            "{}: {} of {} jobs are not finished (e.g. job {}); run the sweep again (or its missing shards) to finish them",
            dir.display(),
            missing.len(),
            jobs.jobs.len(),
            missing[0]
        ))
        .into());
    }
    for j in &jobs.jobs {
        let b = crate::sweep::job_build(dir, j).expect("every job is finished");
        jobs.builds.entry(b).or_default().push(j.index);
    }
    if jobs.builds.len() > 1 && !mixed_builds {
        return Err(UsageError(format!(
            "{}: its jobs were finished by {} builds: {}; run the sweep again with one build (it runs the other builds' jobs again) or pass --mixed-builds to report them together",
            dir.display(),
            jobs.builds.len(),
            builds_text(&jobs.builds)
        ))
        .into());
    }
    let (mut json, md, fig) = match jobs.command.as_str() {
        "table" => table_report(dir, &jobs)?,
        _ => dagger_report(dir, &jobs)?,
    };
    json["builds"] = json!(jobs.builds);
    let mut files = vec!["report.md".to_string(), "report.json".to_string()];
    write_atomic(&dir.join("report.json"), serde_json::to_string_pretty(&json)?.as_bytes())?;
    write_atomic(&dir.join("report.md"), md.as_bytes())?;
    if let Some(f) = fig {
        write_atomic(&dir.join("report.svg"), plot::svg(&f).as_bytes())?;
        plot::png(&f).save_png(&dir.join("report.png"))?;
        files.extend(["report.svg".to_string(), "report.png".to_string()]);
    }
    Ok(ReportOutcome { files, jobs: jobs.jobs.len() })
}

/// Scores `[task][run]`.
type RunScores = Vec<Vec<f64>>;

/// `[task][seed]` from one value per job, in the jobs' order.
fn by_task<T: Clone>(jobs: &JobsFile, values: impl IntoIterator<Item = T>) -> Vec<Vec<T>> {
    let mut v: Vec<Vec<T>> = (0..jobs.tasks).map(|_| Vec::new()).collect();
    for (j, x) in jobs.jobs.iter().zip(values) {
        v[j.task].push(x);
    }
    v
}

fn header(jobs: &JobsFile) -> String {
    let mut s = format!("# Sweep `{}`\n\n", jobs.name);
    let _ = writeln!(
        s,
        "`hypodagger {}` ({}), {} task(s) x {} base seeds ({}) = {} jobs. Statistics over seeds (the runs) \
         and tasks: interquartile mean (IQM) and mean with {:.0}% stratified-bootstrap percentile intervals \
         ({} repetitions); P(X > Y) is the probability of improvement (ties count one half).\n",
        jobs.command,
        jobs.env,
        jobs.tasks,
        jobs.seeds.len(),
        seed_list(&jobs.seeds),
        jobs.jobs.len(),
        jobs.report.confidence * 100.0,
        jobs.report.reps
    );
    let _ = writeln!(
        s,
        "{}: {}.\n",
        if jobs.builds.len() > 1 {
            "Built by several builds of hypodagger (--mixed-builds)"
        } else {
            "Built by hypodagger"
        },
        builds_text(&jobs.builds)
    );
    if jobs.tasks > 1 {
        s.push_str("| task | overrides |\n|---|---|\n");
        for t in 0..jobs.tasks {
            let j = jobs.jobs.iter().find(|j| j.task == t).expect("every task has jobs");
            let o: Vec<String> = j.overrides.iter().map(|(k, v)| format!("`{k} = {v}`")).collect();
            let _ = writeln!(s, "| {t} | {} |", o.join(", "));
        }
        s.push('\n');
    }
    s
}

/// With several tasks: one row per `(name, scores)`, one column per task,
/// each cell the task's mean over seeds with its bootstrap interval.
fn per_task(md: &mut String, jobs: &JobsFile, what: &str, rows: &[(String, &RunScores)]) {
    if jobs.tasks < 2 {
        return;
    }
    let r = &jobs.report;
    let _ = writeln!(md, "\n{what} per task (mean over seeds, {:.0}% interval):\n", r.confidence * 100.0);
    md.push_str("| |");
    for t in 0..jobs.tasks {
        let _ = write!(md, " task {t} |");
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(jobs.tasks));
    md.push('\n');
    for (name, s) in rows {
        let _ = write!(md, "| {name} |");
        for (t, runs) in s.iter().enumerate() {
            let ci = stats::stratified_bootstrap(
                std::slice::from_ref(runs),
                stats::mean,
                r.reps,
                r.confidence,
                derive(0x7a5c, name, t as u64),
            );
            let _ = write!(md, " {} |", fmt_i(&ci));
        }
        md.push('\n');
    }
}

/// Counts read from every job's file at JSON pointers: per count its
/// minimum and maximum over jobs (JSON), and a line such as
/// `100 test trials, 200 distinct demonstration pairs (198–200)`.
fn splits(files: &[Value], what: &[(&str, &str)]) -> (Value, String) {
    let mut json = serde_json::Map::new();
    let mut text = Vec::new();
    for (name, ptr) in what {
        let v: Vec<u64> = files.iter().filter_map(|f| f.pointer(ptr).and_then(Value::as_u64)).collect();
        let (Some(lo), Some(hi)) = (v.iter().min(), v.iter().max()) else { continue };
        json.insert(name.replace(' ', "_"), json!({ "min": lo, "max": hi }));
        text.push(if lo == hi { format!("{lo} {name}") } else { format!("{lo}–{hi} {name}") });
    }
    (Value::Object(json), if text.is_empty() { "not recorded".into() } else { text.join(", ") })
}

fn seed_list(s: &[u64]) -> String {
    let contiguous = s.windows(2).all(|w| w[1] == w[0] + 1);
    if contiguous && s.len() > 2 {
        format!("{}..{}", s[0], s[s.len() - 1])
    } else {
        s.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(", ")
    }
}

// ---- table sweeps ---------------------------------------------------------

type Report = (Value, String, Option<Figure>);

fn table_report(dir: &Path, jobs: &JobsFile) -> Result<Report, UsageError> {
    let tables: Vec<Value> = jobs
        .jobs
        .iter()
        .map(|j| read_json(&dir.join(&j.dir).join("table.json")))
        .collect::<Result<_, _>>()?;
    let rows = |t: &Value| t["rows"].as_array().cloned().unwrap_or_default();
    let agents: Vec<(String, String)> = rows(&tables[0])
        .iter()
        .map(|r| {
            (r["agent"].as_str().unwrap_or("").to_string(), r["role"].as_str().unwrap_or("").to_string())
        })
        .collect();
    let row_of = |t: &Value, a: &str| -> Result<Value, UsageError> {
        rows(t)
            .into_iter()
            .find(|r| r["agent"] == a)
            .ok_or_else(|| UsageError(format!("a job's table.json has no row {a:?}")))
    };
    let mut out = Vec::new();
    let mut success: BTreeMap<String, RunScores> = BTreeMap::new();
    // Per agent: [task][seed] expected cost, P(failure), E[actions] (tables with a cost column).
    let mut costs: Vec<(String, bool, [RunScores; 3])> = Vec::new();
    let r = &jobs.report;
    let mut md = header(jobs);
    let splits = splits(
        &tables,
        &[
            ("test trials", "/rows/0/trials"),
            ("demonstration episodes", "/demonstrations/episodes"),
            ("distinct demonstration pairs", "/demonstrations/distinct_pairs"),
        ],
    );
    let _ = writeln!(
        md,
        "Splits per job: {}. Test pairs are distinct, and no demonstration starts on one (runs/tests/it/splits.rs).\n",
        splits.1
    );
    md.push_str("| agent | success IQM | success mean | mean actions (successes) | trials | failures |\n");
    md.push_str("|---|---|---|---|---|---|\n");
    for (ai, (a, role)) in agents.iter().enumerate() {
        let mut rs = Vec::new();
        for t in &tables {
            rs.push(row_of(t, a)?);
        }
        let s = by_task(jobs, rs.iter().map(|row| row["success_rate"].as_f64().unwrap_or(f64::NAN)));
        let acts: Vec<Vec<f64>> = by_task(jobs, rs.iter().map(|row| row["mean_actions"].as_f64()))
            .into_iter()
            .map(|t| t.into_iter().flatten().collect::<Vec<f64>>())
            .collect();
        let seed = derive(0x5eed, a, ai as u64);
        let agg = aggregate(&s, r, seed);
        let actions = if acts.iter().all(|t| !t.is_empty()) {
            Some(stats::stratified_bootstrap(
                &acts,
                stats::mean,
                r.reps,
                r.confidence,
                derive(seed, "actions", 0),
            ))
        } else {
            None
        };
        let (mut failures, mut events): (BTreeMap<String, u64>, BTreeMap<String, u64>) = Default::default();
        for row in &rs {
            for (key, sum) in [("failures_by_reason", &mut failures), ("events", &mut events)] {
                if let Some(m) = row[key].as_object() {
                    for (why, n) in m {
                        *sum.entry(why.clone()).or_insert(0) += n.as_u64().unwrap_or(0);
                    }
                }
            }
        }
        let trials: u64 = rs.iter().map(|row| row["trials"].as_u64().unwrap_or(0)).sum();
        let join = |m: &BTreeMap<String, u64>| {
            m.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")
        };
        let mut fails = if failures.is_empty() { "–".to_string() } else { join(&failures) };
        if !events.is_empty() {
            // Events within episodes that did not end them (the clutter env's grasps).
            fails = format!("{fails} [{}]", join(&events));
        }
        let name = if role == "expert" { format!("*{a}* (expert)") } else { a.clone() };
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {} | {trials} | {fails} |",
            fmt_i(&agg.iqm),
            fmt_i(&agg.mean),
            actions.as_ref().map_or("–".into(), |i| format!("{:.2} ({:.2}–{:.2})", i.point, i.low, i.high))
        );
        out.push(json!({
            "agent": a, "role": role, "success": agg, "mean_actions": actions,
            "trials": trials, "failures": failures, "events": events,
            "per_run_success": s,
        }));
        if role == "agent" {
            success.insert(a.clone(), s);
        }
        if rs.iter().all(|row| row["expected_cost"].is_f64()) {
            let col = |k: &str| by_task(jobs, rs.iter().map(|row| row[k].as_f64().unwrap_or(f64::NAN)));
            let global = rs[0]["action_set"] == "global";
            costs.push((
                a.clone(),
                global,
                [col("expected_cost"), col("failure_rate"), col("expected_actions")],
            ));
        }
    }
    let cost_json = cost_section(&mut md, jobs, &costs, tables[0]["failure_cost"].as_f64());
    let (transfer_json, transfer_fig) = transfer_section(&mut md, jobs, &tables, &agents);
    let mut poi = Vec::new();
    let names: Vec<&String> = agents.iter().filter(|(_, r)| r == "agent").map(|(a, _)| a).collect();
    if names.len() > 1 {
        md.push_str("\nP(row > column) on success rate, with its interval:\n\n| | ");
        md.push_str(&names.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(" | "));
        md.push_str(" |\n|---|");
        md.push_str(&"---|".repeat(names.len()));
        md.push('\n');
        for (xi, x) in names.iter().enumerate() {
            let _ = write!(md, "| {x} |");
            for (yi, y) in names.iter().enumerate() {
                if xi == yi {
                    md.push_str(" – |");
                    continue;
                }
                let p = stats::poi_interval(
                    &success[*x],
                    &success[*y],
                    r.reps,
                    r.confidence,
                    derive(0x901, x, yi as u64),
                );
                let _ = write!(md, " {} |", fmt_i(&p));
                poi.push(json!({ "x": x, "y": y, "p": p }));
            }
            md.push('\n');
        }
    }
    let rows: Vec<(String, &RunScores)> = names.iter().map(|n| ((*n).clone(), &success[*n])).collect();
    per_task(&mut md, jobs, "Success", &rows);
    let fig = transfer_fig.or_else(|| {
        (jobs.tasks > 1).then(|| Figure {
            title: format!(
                "{}: success by task (IQM, {:.0}% CI over seeds)",
                jobs.name,
                r.confidence * 100.0
            ),
            columns: 1,
            panels: vec![Panel {
                title: "success rate by task".into(),
                x_label: "task".into(),
                y_label: "success rate".into(),
                series: agents
                    .iter()
                    .enumerate()
                    .map(|(i, (a, _))| {
                        let s = &out[i]["per_run_success"];
                        let points = (0..jobs.tasks)
                            .map(|t| {
                                let runs: Vec<f64> = s[t]
                                    .as_array()
                                    .map_or(Vec::new(), |v| v.iter().filter_map(Value::as_f64).collect());
                                let ci = stats::stratified_bootstrap(
                                    &[runs],
                                    stats::iqm,
                                    r.reps,
                                    r.confidence,
                                    derive(0x7a5c, a, t as u64),
                                );
                                (t as f64, ci.point, ci.low, ci.high)
                            })
                            .collect();
                        Series { name: a.clone(), color: plot::palette(i), dashed: false, points }
                    })
                    .collect(),
            }],
        })
    });
    let json = json!({
        "name": jobs.name, "command": jobs.command, "env": jobs.env, "seeds": jobs.seeds,
        "tasks": jobs.tasks, "jobs": jobs.jobs.len(), "reps": r.reps, "confidence": r.confidence,
        "splits": splits.0, "agents": out, "probability_of_improvement": poi,
        "expected_cost": cost_json,
        "transfer": transfer_json,
    });
    Ok((json, md, fig))
}

/// Tables with a transfer protocol (`[protocol] boards`): per evaluation
/// board and row, the success rate and the actions ratio to the reference
/// row (over the trials both solved), each a mean over the jobs with its
/// bootstrap interval; and a figure of success against the board's side.
/// The first task's boards are the columns (every task of a sweep lists the
/// same boards, or the section names the task that does not).
fn transfer_section(
    md: &mut String,
    jobs: &JobsFile,
    tables: &[Value],
    agents: &[(String, String)],
) -> (Value, Option<Figure>) {
    let boards: Vec<String> = tables[0]["transfer"]
        .as_array()
        .map_or(Vec::new(), |b| b.iter().filter_map(|x| x["board"].as_str().map(String::from)).collect());
    if boards.is_empty() {
        return (Value::Null, None);
    }
    let r = &jobs.report;
    let reference = tables[0]["transfer_reference"].as_str().unwrap_or("–").to_string();
    // The value of `key` for row `agent` on board `bi` of table `t` (NaN where absent).
    let value = |t: &Value, bi: usize, agent: &str, key: &str| -> Option<f64> {
        let b = &t["transfer"][bi];
        if b["board"].as_str() != Some(boards[bi].as_str()) {
            return None;
        }
        b["rows"].as_array()?.iter().find(|row| row["agent"] == agent)?[key].as_f64()
    };
    let grouped = jobs.tasks > 1;
    let last = boards.last().expect("boards is not empty").clone();
    let _ = writeln!(
        md,
        "\n## Transfer: trained on the training board, played on larger ones\n\n\
         Per board: success rate and actions × {reference} (the row's actions over the trials it and \
         {reference} both solved, divided by {reference}'s), each the mean over the {} with its \
         {:.0}% bootstrap interval; a job where the row solved no trial {reference} solved has no ratio.{}\n",
        if grouped {
            format!("{} jobs of a task", jobs.seeds.len())
        } else {
            format!("{} jobs", jobs.jobs.len())
        },
        r.confidence * 100.0,
        if grouped {
            format!(
                " One row per agent and task (the tasks' overrides are listed above); the last column: \
                 the row's failures on {last} by reason, summed over the task's jobs."
            )
        } else {
            String::new()
        }
    );
    let mut head = if grouped { "| agent | task |" } else { "| agent |" }.to_string();
    let mut rule = if grouped { "|---|---|" } else { "|---|" }.to_string();
    for b in &boards {
        let _ = write!(head, " {b}: success | × {reference} |");
        rule.push_str("---|---|");
    }
    if grouped {
        let _ = write!(head, " failures on {last} |");
        rule.push_str("---|");
    }
    let _ = writeln!(md, "{head}\n{rule}");
    let mut out = Vec::new();
    let mut series = Vec::new();
    let side = |b: &str| b.split(" x ").next().and_then(|x| x.trim().parse::<f64>().ok()).unwrap_or(0.0);
    let groups: Vec<Option<usize>> = if grouped { (0..jobs.tasks).map(Some).collect() } else { vec![None] };
    for (ai, (a, role)) in agents.iter().enumerate() {
        let name = if role == "expert" { format!("*{a}* (expert)") } else { a.clone() };
        // (task, success per board, points) per row; a row every task repeats is drawn once.
        type Drawn = (Option<usize>, Vec<RunScores>, Vec<(f64, f64, f64, f64)>);
        let mut drawn: Vec<Drawn> = Vec::new();
        for &g in &groups {
            match g {
                Some(t) => {
                    let _ = write!(md, "| {name} | {t} |");
                }
                None => {
                    let _ = write!(md, "| {name} |");
                }
            }
            let mut points = Vec::new();
            let mut per_board = Vec::new();
            let mut successes = Vec::new();
            for (bi, b) in boards.iter().enumerate() {
                let seed = match g {
                    None => derive(0x7f4, a, bi as u64),
                    Some(t) => derive(derive(0x7f4, a, bi as u64), "task", t as u64),
                };
                let col = |key: &str| -> RunScores {
                    let all: RunScores = by_task(jobs, tables.iter().map(|t| value(t, bi, a, key)))
                        .into_iter()
                        .map(|t| t.into_iter().flatten().collect())
                        .collect();
                    match g {
                        None => all,
                        Some(t) => vec![all[t].clone()],
                    }
                };
                let interval = |v: &RunScores, stream: &str| {
                    v.iter().all(|t| !t.is_empty()).then(|| {
                        stats::stratified_bootstrap(
                            v,
                            stats::mean,
                            r.reps,
                            r.confidence,
                            derive(seed, stream, 0),
                        )
                    })
                };
                let (success, ratio) = (col("success_rate"), col("actions_ratio"));
                let (si, ri) = (interval(&success, "success"), interval(&ratio, "ratio"));
                let cell = |i: &Option<Interval>, pct: bool| match i {
                    Some(i) if pct => format!("{:.2} ({:.2}–{:.2})", i.point, i.low, i.high),
                    Some(i) => format!("{:.2}× ({:.2}–{:.2})", i.point, i.low, i.high),
                    None => "–".into(),
                };
                let _ = write!(md, " {} | {} |", cell(&si, true), cell(&ri, false));
                if let Some(i) = &si {
                    points.push((side(b), i.point, i.low, i.high));
                }
                successes.push(success.clone());
                per_board.push(json!({ "board": b, "success": si, "actions_ratio": ri,
                    "per_run_success": success, "per_run_ratio": ratio }));
            }
            let mut row = json!({ "agent": a, "role": role, "boards": per_board });
            if let Some(t) = g {
                let mut failures: BTreeMap<String, u64> = BTreeMap::new();
                let bi = boards.len() - 1;
                for (tab, _) in tables.iter().zip(&jobs.jobs).filter(|(_, j)| j.task == t) {
                    let found = tab["transfer"][bi]["rows"]
                        .as_array()
                        .and_then(|rows| rows.iter().find(|row| row["agent"] == a.as_str()));
                    if let Some(m) = found.and_then(|row| row["failures_by_reason"].as_object()) {
                        for (why, n) in m {
                            *failures.entry(why.clone()).or_insert(0) += n.as_u64().unwrap_or(0);
                        }
                    }
                }
                let text = if failures.is_empty() {
                    "–".to_string()
                } else {
                    failures.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")
                };
                let _ = write!(md, " {text} |");
                row["task"] = json!(t);
                row["failures_on_largest"] = json!(failures);
            }
            md.push('\n');
            drawn.push((g, successes, points));
            out.push(row);
        }
        let same = drawn.windows(2).all(|w| w[0].1 == w[1].1);
        if same {
            drawn.truncate(1);
        }
        for (g, _, points) in drawn {
            let label = match g {
                Some(t) if !same => format!("{a} (task {t})"),
                _ => a.clone(),
            };
            series.push(Series {
                name: label,
                color: plot::palette(if grouped { series.len() } else { ai }),
                dashed: role == "expert",
                points,
            });
        }
    }
    let fig = Figure {
        title: format!(
            "{}: success on larger boards (mean, {:.0}% CI over {})",
            jobs.name,
            r.confidence * 100.0,
            if grouped {
                format!("{} jobs per task", jobs.seeds.len())
            } else {
                format!("{} jobs", jobs.jobs.len())
            }
        ),
        columns: 1,
        panels: vec![Panel {
            title: "success rate by board side (trained on the training board)".into(),
            x_label: "board side".into(),
            y_label: "success rate".into(),
            series,
        }],
    };
    (json!({ "reference": reference, "boards": boards, "rows": out }), Some(fig))
}

/// Tables with a cost column (`E[actions] + F · P(failure)`): per task, each
/// agent's expected cost, P(failure) and E[actions] (means over seeds with
/// bootstrap intervals) and, with an `optimal` row, its distance to the
/// optimum on the same trials, paired per job.
/// An agent that opens any cell (`global`) is not bounded by the optimum
/// with local moves: its gap can be negative, and is marked.
fn cost_section(
    md: &mut String,
    jobs: &JobsFile,
    costs: &[(String, bool, [RunScores; 3])],
    f: Option<f64>,
) -> Value {
    if costs.is_empty() {
        return Value::Null;
    }
    let r = &jobs.report;
    let optimal = costs.iter().find(|(a, _, _)| a == "optimal").map(|(_, _, c)| &c[0]);
    let ci = |runs: &[f64], name: &str, t: usize, what: &str| {
        stats::stratified_bootstrap(
            &[runs.to_vec()],
            stats::mean,
            r.reps,
            r.confidence,
            derive(derive(0xc057, name, t as u64), what, 0),
        )
    };
    let _ = writeln!(
        md,
        "\nExpected cost E[actions] + F x P(failure) (F = {}; every failure counts, whatever its reason), per task: mean over seeds ({:.0}% interval){}.\n",
        f.map_or("?".into(), |f| f.to_string()),
        r.confidence * 100.0,
        if optimal.is_some() {
            "; *gap*: the agent's cost minus the `optimal` expert's on the same trials, paired per seed (the optimum moves locally, so it bounds only agents that do, and it reads no truth, so it does not bound `oracle`)"
        } else {
            ""
        }
    );
    md.push_str(
        "| agent | task | E[cost] | gap to optimal | P(failure) | E[actions] |\n|---|---|---|---|---|---|\n",
    );
    let mut out = Vec::new();
    for (a, global, [cost, pfail, acts]) in costs {
        let name = if *global { format!("{a} (opens any cell)") } else { a.clone() };
        for t in 0..jobs.tasks {
            let c = ci(&cost[t], a, t, "cost");
            let p = ci(&pfail[t], a, t, "p-failure");
            let e = ci(&acts[t], a, t, "actions");
            let gap = optimal.filter(|_| a != "optimal").map(|o| {
                let d: Vec<f64> = cost[t].iter().zip(&o[t]).map(|(x, y)| x - y).collect();
                ci(&d, a, t, "gap")
            });
            let _ = writeln!(
                md,
                "| {name} | {t} | {} | {} | {} | {} |",
                fmt_i(&c),
                gap.as_ref().map_or("–".into(), fmt_i),
                fmt_i(&p),
                fmt_i(&e)
            );
            out.push(json!({
                "agent": a, "global_moves": global, "task": t, "expected_cost": c, "gap_to_optimal": gap,
                "p_failure": p, "expected_actions": e,
            }));
        }
    }
    Value::Array(out)
}

// ---- dagger sweeps --------------------------------------------------------

/// One run's curve, read from curve.json.
struct Curve {
    /// (labels_total, success_rate) per round.
    points: Vec<(f64, f64)>,
    selected: usize,
}

impl Curve {
    fn final_success(&self) -> f64 {
        self.points.last().map_or(f64::NAN, |p| p.1)
    }
    /// Mean success over the label range (trapezoids); a one-round curve: its success.
    fn auc(&self) -> f64 {
        let p = &self.points;
        if p.len() < 2 || p[p.len() - 1].0 <= p[0].0 {
            return self.final_success();
        }
        let area: f64 = p.windows(2).map(|w| (w[1].0 - w[0].0) * (w[0].1 + w[1].1) / 2.0).sum();
        area / (p[p.len() - 1].0 - p[0].0)
    }
}

fn dagger_report(dir: &Path, jobs: &JobsFile) -> Result<Report, UsageError> {
    // curves[learner][method][job]
    let mut curves: BTreeMap<(usize, String), BTreeMap<String, Vec<Curve>>> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    // learner -> (its DAgger run's query, "decoder model")
    let mut queries: BTreeMap<String, (hypodagger::dagger::Query, String)> = BTreeMap::new();
    let files: Vec<Value> = jobs
        .jobs
        .iter()
        .map(|j| read_json(&dir.join(&j.dir).join("curve.json")))
        .collect::<Result<_, _>>()?;
    let splits = splits(
        &files,
        &[
            ("test trials", "/splits/test_trials"),
            ("validation trials", "/splits/validation_trials"),
            ("held-out episodes", "/splits/heldout_episodes"),
        ],
    );
    for v in &files {
        for run in v["runs"].as_array().cloned().unwrap_or_default() {
            let learner = run["learner"].as_str().unwrap_or("").to_string();
            if !order.contains(&learner) {
                order.push(learner.clone());
            }
            let li = order.iter().position(|l| *l == learner).expect("just added");
            let method = run["method"].as_str().unwrap_or("").to_string();
            if method == "dagger" {
                let q: Option<hypodagger::dagger::Query> = serde_json::from_value(run["query"].clone()).ok();
                let kind = format!(
                    "{} {}",
                    run["decoder"].as_str().unwrap_or(""),
                    run["model"].as_str().unwrap_or("")
                );
                queries.entry(learner.clone()).or_insert((q.unwrap_or_default(), kind));
            }
            let points = run["curve"]
                .as_array()
                .map(|c| {
                    c.iter()
                        .map(|m| {
                            (
                                m["labels_total"].as_f64().unwrap_or(f64::NAN),
                                m["eval"]["success_rate"].as_f64().unwrap_or(f64::NAN),
                            )
                        })
                        .collect()
                })
                .unwrap_or_default();
            let selected = run["selected_round"].as_u64().unwrap_or(0) as usize;
            curves
                .entry((li, learner))
                .or_default()
                .entry(method)
                .or_default()
                .push(Curve { points, selected });
        }
    }
    let r = &jobs.report;
    let n_jobs = jobs.jobs.len();
    let mut md = header(jobs);
    let _ = writeln!(
        md,
        "Splits per job: {}. Test and validation trials are distinct and disjoint, and no roll-in or held-out \
         episode starts on one (runs/tests/it/splits.rs).\n",
        splits.1
    );
    if curves.values().any(|m| m.contains_key("bc")) {
        md.push_str(
            "Each DAgger run is paired with behaviour cloning on the same seed, trained on exactly as many \
             expert labels as DAgger had asked for by each round. ",
        );
    }
    md.push_str(
        "*final*: the last round's success on the test \
         protocol; *area*: the mean success over the label range (area under success versus labels, divided \
         by its width); *selected*: the round picked on the validation protocol, with its own label count.\n\n",
    );
    md.push_str("| learner | method | final IQM | final mean | area IQM | selected mean (labels) |\n");
    md.push_str("|---|---|---|---|---|---|\n");
    let mut learners = Vec::new();
    let mut entries = Vec::new();
    let mut finals: Vec<(String, RunScores)> = Vec::new();
    let mut series = (Vec::new(), Vec::new());
    for ((li, learner), methods) in &curves {
        let mut entry = json!({ "learner": learner });
        let mut scores: BTreeMap<String, (RunScores, RunScores)> = BTreeMap::new();
        let mut methods: Vec<(&String, &Vec<Curve>)> = methods.iter().collect();
        methods.sort_by_key(|(m, _)| *m != "dagger");
        for (method, cs) in methods {
            if cs.len() != n_jobs {
                return Err(UsageError(format!(
                    "{learner} {method}: {} runs for {n_jobs} jobs; is every job a one-seed run?",
                    cs.len()
                )));
            }
            let fin = by_task(jobs, cs.iter().map(Curve::final_success));
            let auc = by_task(jobs, cs.iter().map(Curve::auc));
            let sel = by_task(jobs, cs.iter().map(|c| c.points.get(c.selected).map_or(f64::NAN, |p| p.1)));
            let sel_labels: Vec<f64> =
                cs.iter().map(|c| c.points.get(c.selected).map_or(f64::NAN, |p| p.0)).collect();
            let seed = derive(0xda66, learner, method.len() as u64);
            let fa = aggregate(&fin, r, derive(seed, "final", 0));
            let aa = aggregate(&auc, r, derive(seed, "auc", 0));
            let sa = stats::stratified_bootstrap(
                &sel,
                stats::mean,
                r.reps,
                r.confidence,
                derive(seed, "selected", 0),
            );
            let mean_labels = sel_labels.iter().sum::<f64>() / sel_labels.len() as f64;
            let _ = writeln!(
                md,
                "| {learner} | {method} | {} | {} | {} | {} ({mean_labels:.0}) |",
                fmt_i(&fa.iqm),
                fmt_i(&fa.mean),
                fmt_i(&aa.iqm),
                fmt_i(&sa)
            );
            entry[method.as_str()] = json!({
                "final": fa, "area": aa, "selected": sa, "selected_labels_mean": mean_labels,
                "per_run_final": fin, "per_run_area": auc,
            });
            // IQM learning curves: per round, against the round and the mean labels.
            let rounds = cs.iter().map(|c| c.points.len()).min().unwrap_or(0);
            let (mut by_round, mut by_labels) = (Vec::new(), Vec::new());
            for i in 0..rounds {
                let s = by_task(jobs, cs.iter().map(|c| c.points[i].1));
                let ci = stats::stratified_bootstrap(
                    &s,
                    stats::iqm,
                    r.reps,
                    r.confidence,
                    derive(seed, "round", i as u64),
                );
                let labels = cs.iter().map(|c| c.points[i].0).sum::<f64>() / cs.len() as f64;
                by_round.push((i as f64, ci.point, ci.low, ci.high));
                by_labels.push((labels, ci.point, ci.low, ci.high));
            }
            let name =
                format!("{learner} {}", if method == "dagger" { "DAgger" } else { "BC (same labels)" });
            let dashed = method != "dagger";
            series.0.push(Series { name: name.clone(), color: plot::palette(*li), dashed, points: by_round });
            series.1.push(Series { name, color: plot::palette(*li), dashed, points: by_labels });
            finals.push((format!("{learner} {method}"), fin.clone()));
            scores.insert(method.clone(), (fin, auc));
        }
        if let (Some(d), Some(b)) = (scores.get("dagger"), scores.get("bc")) {
            let seed = derive(0x901, learner, 0);
            let pf = stats::poi_interval(&d.0, &b.0, r.reps, r.confidence, derive(seed, "final", 0));
            let pa = stats::poi_interval(&d.1, &b.1, r.reps, r.confidence, derive(seed, "area", 0));
            // Paired: each DAgger run against the BC run of its own seed.
            let wins = |x: &RunScores, y: &RunScores, what: &str| {
                let w = stats::paired_wins(x, y);
                stats::stratified_bootstrap(&w, stats::mean, r.reps, r.confidence, derive(seed, what, 0))
            };
            let (wf, wa) = (wins(&d.0, &b.0, "wins-final"), wins(&d.1, &b.1, "wins-area"));
            entry["p_dagger_beats_bc"] = json!({ "final": pf, "area": pa });
            entry["paired_wins"] = json!({ "final": wf, "area": wa });
            learners.push((learner.clone(), pf, pa, wf, wa));
        }
        entries.push(entry);
    }
    let rows: Vec<(String, &RunScores)> = finals.iter().map(|(n, s)| (n.clone(), s)).collect();
    per_task(&mut md, jobs, "Final-round success", &rows);
    if !learners.is_empty() {
        md.push_str(
            "\nDAgger against BC at equal labels. P(DAgger > BC) is rliable's probability of improvement \
             (every DAgger run against every BC run of a task); *wins* pairs each DAgger run with the BC run of \
             its own seed (share of seeds where DAgger is better, ties one half):\n\n\
             | learner | P(DAgger > BC), final | P(DAgger > BC), area | wins, final | wins, area |\n\
             |---|---|---|---|---|\n",
        );
        for (l, pf, pa, wf, wa) in &learners {
            let _ = writeln!(md, "| {l} | {} | {} | {} | {} |", fmt_i(pf), fmt_i(pa), fmt_i(wf), fmt_i(wa));
        }
        md.push_str(
            "\nAn interval that contains 0.5 says no difference at this number of seeds; above 0.5, DAgger \
             is better more often than not.\n",
        );
    }
    // Learners against each other at the same label budget (their DAgger runs;
    // a cost-sensitive learner's DAgger run is AggreVaTe).
    let dagger_finals: Vec<(&str, &RunScores)> =
        finals.iter().filter_map(|(n, s)| n.strip_suffix(" dagger").map(|l| (l, s))).collect();
    let mut between = Vec::new();
    if dagger_finals.len() > 1 {
        md.push_str(
            "\nLearners against each other, final-round success of their DAgger runs (AggreVaTe for a \
             cost-sensitive learner) after the same rounds (the same labels unless a learner's queries are \
             gated; see the gated section then): P(row > column) with its interval.\n\n| |",
        );
        for (n, _) in &dagger_finals {
            let _ = write!(md, " {n} |");
        }
        md.push_str(
            "
|---|",
        );
        md.push_str(&"---|".repeat(dagger_finals.len()));
        md.push('\n');
        for (xi, (x, xs)) in dagger_finals.iter().enumerate() {
            let _ = write!(md, "| {x} |");
            for (yi, (y, ys)) in dagger_finals.iter().enumerate() {
                if xi == yi {
                    md.push_str(" – |");
                    continue;
                }
                let p = stats::poi_interval(xs, ys, r.reps, r.confidence, derive(0xbe7, x, yi as u64));
                let _ = write!(md, " {} |", fmt_i(&p));
                between.push(json!({ "x": x, "y": y, "p": p }));
            }
            md.push('\n');
        }
    }
    let gated = gated_section(&mut md, jobs, &curves, &queries);
    let fig = Figure {
        title: format!(
            "{}: IQM success over {} seeds ({:.0}% CI)",
            jobs.name,
            jobs.seeds.len(),
            r.confidence * 100.0
        ),
        columns: 2,
        panels: vec![
            Panel {
                title: "success vs round".into(),
                x_label: "round".into(),
                y_label: "success rate".into(),
                series: series.0,
            },
            Panel {
                title: "success vs expert labels".into(),
                x_label: "expert labels".into(),
                y_label: "success rate".into(),
                series: series.1,
            },
        ],
    };
    let json = json!({
        "name": jobs.name, "command": jobs.command, "env": jobs.env, "seeds": jobs.seeds,
        "tasks": jobs.tasks, "jobs": n_jobs, "reps": r.reps, "confidence": r.confidence,
        "splits": splits.0, "learners": entries, "between_learners": between, "gated": gated,
    });
    Ok((json, md, Some(fig)))
}

/// The labels a run needed to first reach test success `level`, linearly
/// interpolated between rounds (`NaN`: never reached).
fn labels_to_reach(c: &Curve, level: f64) -> f64 {
    let p = &c.points;
    match p.first() {
        None => f64::NAN,
        Some(&(l, s)) if s >= level => l,
        _ => p
            .windows(2)
            .find(|w| w[0].1 < level && w[1].1 >= level)
            .map_or(f64::NAN, |w| w[0].0 + (level - w[0].1) / (w[1].1 - w[0].1) * (w[1].0 - w[0].0)),
    }
}

/// A run's test success at `labels`, linearly interpolated between rounds
/// (held at the ends).
fn success_at(c: &Curve, labels: f64) -> f64 {
    let p = &c.points;
    if p.is_empty() {
        return f64::NAN;
    }
    if labels <= p[0].0 {
        return p[0].1;
    }
    for w in p.windows(2) {
        if labels <= w[1].0 {
            let span = w[1].0 - w[0].0;
            return if span > 0.0 { w[0].1 + (labels - w[0].0) / span * (w[1].1 - w[0].1) } else { w[1].1 };
        }
    }
    p[p.len() - 1].1
}

/// Success levels the gated section reads labels at.
const GATED_LEVELS: [f64; 2] = [0.8, 0.9];

/// Gated (or takeover) learners against the plain-DAgger learner of the
/// same decoder and model: paired by seed, the difference in final success
/// at the gated run's own label count, and at each level the labels both
/// needed and the share saved. Empty without such a pair.
fn gated_section(
    md: &mut String,
    jobs: &JobsFile,
    curves: &BTreeMap<(usize, String), BTreeMap<String, Vec<Curve>>>,
    queries: &BTreeMap<String, (hypodagger::dagger::Query, String)>,
) -> Value {
    use hypodagger::dagger::Query;
    let r = &jobs.report;
    // Learners in config order, with their DAgger runs.
    let learners: Vec<(&String, &Query, &String, &Vec<Curve>)> = curves
        .iter()
        .filter_map(|((_, l), m)| {
            let (q, kind) = queries.get(l)?;
            Some((l, q, kind, m.get("dagger")?))
        })
        .collect();
    let groups: Vec<_> = learners
        .iter()
        .filter(|(_, q, _, _)| **q == Query::All)
        .map(|p| {
            let gated: Vec<_> = learners
                .iter()
                .filter(|g| *g.1 != Query::All && g.2 == p.2 && g.3.len() == p.3.len())
                .collect();
            (p, gated)
        })
        .filter(|(_, g)| !g.is_empty())
        .collect();
    if groups.is_empty() {
        return json!([]);
    }
    // Drop the runs a statistic has no value for (and tasks left empty).
    let finite = |v: Vec<Vec<f64>>| -> RunScores {
        v.into_iter()
            .map(|t| t.into_iter().filter(|x| x.is_finite()).collect::<Vec<_>>())
            .filter(|t| !t.is_empty())
            .collect()
    };
    let ci = |v: &RunScores, what: &str, k: u64| -> Option<Interval> {
        (!v.is_empty()).then(|| {
            stats::stratified_bootstrap(v, stats::mean, r.reps, r.confidence, derive(0x6a7e, what, k))
        })
    };
    let show = |i: &Option<Interval>| i.as_ref().map_or("–".to_string(), fmt_i);
    let show_n = |i: &Option<Interval>| i.as_ref().map_or("–".to_string(), fmt_n);
    let mean_final_labels = |cs: &[Curve]| {
        cs.iter().map(|c| c.points.last().map_or(f64::NAN, |p| p.0)).sum::<f64>() / cs.len().max(1) as f64
    };
    let _ = writeln!(
        md,
        "\n## Gated queries against plain DAgger\n\nEach gated (or takeover) learner's run is paired with the run \
         of the same seed of the plain-DAgger learner with its decoder and model. *Δ success at equal labels*: the \
         gated run's final test success minus the plain run's success at the same number of labels (its curve \
         interpolated between rounds). *Labels to reach s*: the labels a run needed to first reach test success s \
         (interpolated between rounds), mean over the runs that reached it (how many did, of {n}); *saved*: per \
         seed where both reached it, 1 − gated labels / plain labels, mean. Intervals: {conf:.0}% stratified \
         bootstrap over seeds.\n",
        n = jobs.jobs.len(),
        conf = r.confidence * 100.0
    );
    let mut head = String::from("| learner | query | labels (final) | Δ success at equal labels |");
    let mut rule = String::from("|---|---|---|---|");
    for l in GATED_LEVELS {
        let _ = write!(head, " labels to {l} | saved at {l} |");
        rule.push_str("---|---|");
    }
    let mut out = Vec::new();
    for ((plain, _, _, pc), gated) in groups {
        let _ = writeln!(md, "{head}\n{rule}");
        let mut plain_row = format!("| {plain} | all states | {:.0} | – |", mean_final_labels(pc));
        for l in GATED_LEVELS {
            let v = finite(by_task(jobs, pc.iter().map(|c| labels_to_reach(c, l))));
            let reached: usize = v.iter().map(Vec::len).sum();
            let _ = write!(plain_row, " {} ({reached}) | – |", show_n(&ci(&v, plain, (l * 100.0) as u64)));
        }
        let _ = writeln!(md, "{plain_row}");
        for (name, q, _, gc) in gated {
            let delta = finite(by_task(
                jobs,
                gc.iter().zip(pc.iter()).map(|(g, p)| {
                    g.final_success() - success_at(p, g.points.last().map_or(f64::NAN, |x| x.0))
                }),
            ));
            let d = ci(&delta, name, 0);
            let mut row =
                format!("| {name} | {} | {:.0} | {} |", q.describe(), mean_final_labels(gc), show(&d));
            let mut levels = Vec::new();
            for l in GATED_LEVELS {
                let k = (l * 100.0) as u64;
                let v = finite(by_task(jobs, gc.iter().map(|c| labels_to_reach(c, l))));
                let reached: usize = v.iter().map(Vec::len).sum();
                let saved = finite(by_task(
                    jobs,
                    gc.iter()
                        .zip(pc.iter())
                        .map(|(g, p)| 1.0 - labels_to_reach(g, l) / labels_to_reach(p, l)),
                ));
                let (li, si) = (ci(&v, name, k), ci(&saved, name, k + 1000));
                let _ = write!(row, " {} ({reached}) | {} |", show_n(&li), show(&si));
                levels.push(json!({ "level": l, "labels": li, "reached": reached, "saved": si,
                    "paired": saved.iter().map(Vec::len).sum::<usize>() }));
            }
            let _ = writeln!(md, "{row}");
            out.push(json!({ "learner": name, "query": q, "against": plain,
                "delta_success_at_equal_labels": d, "mean_final_labels": mean_final_labels(gc), "levels": levels }));
        }
        md.push('\n');
    }
    md.push_str(
        "A Δ interval that contains 0 says no difference in success at equal labels; *saved* counts only the \
         seeds where both runs reached the level (a run that never did is in neither mean).\n",
    );
    json!(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_are_read_between_rounds() {
        let c = Curve { points: vec![(10.0, 0.5), (20.0, 0.7), (40.0, 0.9)], selected: 0 };
        assert!((labels_to_reach(&c, 0.8) - 30.0).abs() < 1e-9);
        assert_eq!(labels_to_reach(&c, 0.4), 10.0, "reached in round 0");
        assert!(labels_to_reach(&c, 0.95).is_nan(), "never reached");
        assert!((success_at(&c, 15.0) - 0.6).abs() < 1e-9);
        assert_eq!((success_at(&c, 5.0), success_at(&c, 100.0)), (0.5, 0.9), "held at the ends");
        // A dip and a recovery: the first crossing counts.
        let d = Curve { points: vec![(0.0, 0.5), (10.0, 0.9), (20.0, 0.6), (30.0, 0.95)], selected: 0 };
        assert!((labels_to_reach(&d, 0.7) - 5.0).abs() < 1e-9);
    }
}
