//! `hypodagger table`: train the paper's agents, play the protocol and print
//! the paper's Table 1 (one column per pose: mean actions over successful
//! trials and failures; best per pose highlighted), with success rates and
//! mean actions with 95% confidence intervals.

use crate::engine::agents::{self, play_threads, Agent};
pub use crate::engine::agents::{FitInfo, PLAY_THREADS};
use crate::engine::progress::{plural, Progress};
use hypodagger::io::write_atomic;
use hypodagger::seed::derive;
use hypodagger::stats::{mean_ci, wilson, MeanCi};
use hypodagger::task::TableTask;
use hypodagger::{Model, Outcome};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// One trial's result, as in `table.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Trial {
    pub agent: String,
    pub pose_index: usize,
    pub start_index: usize,
    /// What defines the trial in the env: the structure pose and start cell
    /// (minesweeper), the placement and layout seeds (clutter).
    #[serde(flatten)]
    pub detail: serde_json::Map<String, serde_json::Value>,
    pub success: bool,
    pub actions: usize,
    pub failure_reason: Option<String>,
    /// The env's event counts for the episode ([`hypodagger::Env::events`]).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub events: std::collections::BTreeMap<String, usize>,
}

/// Per pose: mean actions over successes and failures.
#[derive(Clone, Debug, Serialize)]
pub struct PoseCell {
    pub pose_index: usize,
    pub successes: usize,
    pub failures: usize,
    pub mean_actions: Option<f64>,
    pub best: bool,
}

/// One row of the table.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub agent: String,
    /// `agent` or `expert` (reference row).
    pub role: &'static str,
    pub action_set: &'static str,
    pub per_pose: Vec<PoseCell>,
    pub trials: usize,
    pub successes: usize,
    pub success_rate: f64,
    pub success_ci95: (f64, f64),
    pub mean_actions: Option<f64>,
    pub mean_actions_ci95: Option<f64>,
    /// Standard deviation of the actions over the successful trials.
    pub actions_sd: Option<f64>,
    pub failures_by_reason: std::collections::BTreeMap<String, usize>,
    /// Share of trials that did not succeed (any reason).
    pub failure_rate: f64,
    /// Mean actions over every trial, failed ones included.
    pub expected_actions: f64,
    /// `expected_actions + F · failure_rate`, where the task prices a
    /// failure at `F` ([`TableTask::failure_cost`]): the `optimal` expert's
    /// objective, so on the same trials no policy's cost is below its.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expected_cost: Option<f64>,
    /// The env's event counts summed over the agent's trials.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub events: std::collections::BTreeMap<String, usize>,
    /// Transfer boards only: the agent's actions over the trials it and the
    /// reference row both solved, divided by the reference's on them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actions_ratio: Option<f64>,
    /// Transfer boards only: how many trials that ratio is over.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub paired_trials: Option<usize>,
}

/// The rows played on one board of the transfer protocol.
#[derive(Clone, Debug, Serialize)]
pub struct TransferBoard {
    /// The board and its budget (`20 x 20 (budget 400)`).
    pub board: String,
    pub columns: Vec<String>,
    pub rows: Vec<Row>,
    pub trials: Vec<Trial>,
}

/// The whole result.
#[derive(Serialize)]
pub struct TableResult {
    pub name: String,
    pub seed: u64,
    /// What the table calls each trial column, and each column's label.
    pub env: String,
    pub column_name: String,
    pub row_name: String,
    pub columns: Vec<String>,
    /// What a failed trial costs in `expected_cost` (`None`: no cost column).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure_cost: Option<f64>,
    pub demonstrations: serde_json::Value,
    pub fits: Vec<FitInfo>,
    pub rows: Vec<Row>,
    pub trials: Vec<Trial>,
    /// The row the transfer boards' `actions_ratio` divides by.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transfer_reference: Option<String>,
    /// The transfer protocol: the same rows on further boards.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub transfer: Vec<TransferBoard>,
    /// The fitted models, written to `models/<agent>.<ext>`.
    #[serde(skip)]
    pub models: Vec<(String, Box<dyn Model>)>,
}

/// Train the task's agents on its demonstrations and play them and its
/// reference experts on its test protocol: the whole table, any env.
pub fn run<K>(task: &K, name: &str, progress: &Progress) -> anyhow::Result<TableResult>
where
    K: TableTask + Sync,
    K::E: Sync,
{
    let mut env = task.make_env()?;
    // Every board of a demonstration mixture, made once here so a bad one
    // is refused before any work.
    for k in 0..task.demo_boards() {
        task.make_demo_env(k)?;
    }
    let (agent_rows, expert_rows) = task.rows();
    let learned = agent_rows
        .iter()
        .any(|a| matches!(task.player(&env, a), Some(hypodagger::task::Player::Learned { .. })));
    let demos = if learned {
        let bar = progress.bar(task.demo_episodes() as u64, "demonstrations", "episode");
        let d = agents::demonstrations(task, &mut env, |i| bar.set(i as u64))?;
        bar.finish();
        Some(d)
    } else {
        None
    };
    let mut demo_info = match &demos {
        Some(d) => d.info(),
        None => serde_json::json!({ "expert": task.demonstrator(&env).0, "episodes": 0 }),
    };
    let warnings = if learned { task.demo_warnings() } else { Vec::new() };
    for w in &warnings {
        crate::engine::progress::warn(w);
    }
    if !warnings.is_empty() {
        demo_info["warnings"] = serde_json::json!(warnings);
    }
    // The agents are fitted on parallel threads (each fit is seeded on its
    // own), and kept in row order.
    let named: Vec<(&String, &'static str)> =
        agent_rows.iter().map(|n| (n, "agent")).chain(expert_rows.iter().map(|n| (n, "expert"))).collect();
    for (n, _) in &named {
        if let (Some(d), Some(hypodagger::task::Player::Learned { decoder, .. })) =
            (&demos, task.player(&env, n))
        {
            let samples = d.get(&decoder).map_or(0, |s| s.len());
            progress.line(&format!("fitting {n} on {samples} samples"));
        }
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    type Built<E> = anyhow::Result<(Agent<E>, Vec<FitInfo>)>;
    let slots: Vec<std::sync::Mutex<Option<Built<K::E>>>> =
        named.iter().map(|_| Default::default()).collect();
    std::thread::scope(|sc| {
        for _ in 0..play_threads(named.len()) {
            sc.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some((n, _)) = named.get(i) else { return };
                let mut f = Vec::new();
                let built = agents::build(task, &env, n, demos.as_ref(), &mut f).map(|a| (a, f));
                *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(built);
            });
        }
    });
    let mut fits = Vec::new();
    let mut players: Vec<(Agent<K::E>, &'static str)> = Vec::new();
    for (slot, (_, role)) in slots.into_iter().zip(&named) {
        let (agent, f) =
            slot.into_inner().unwrap_or_else(|e| e.into_inner()).expect("every agent was built")?;
        fits.extend(f);
        players.push((agent, role));
    }
    let hypodagger::task::TableProtocol { protocol, trials: keys, layout } = task.test_protocol(&mut env)?;
    let trials =
        play_all(task, &|| task.make_env(), &players, protocol.as_ref(), &keys, "protocol", progress)?;
    let mut transfer = Vec::new();
    for (i, label) in task.transfer_boards().into_iter().enumerate() {
        let p = task.test_protocol(&mut task.transfer_env(i)?)?;
        let make = || task.transfer_env(i);
        let t = play_all(task, &make, &players, p.protocol.as_ref(), &p.trials, &label, progress)?;
        transfer.push((label, p.layout.columns, t));
    }
    let roles: Vec<(String, &'static str, &'static str)> =
        players.iter().map(|(a, role)| (a.name(), *role, a.action_set())).collect();
    let models = players
        .into_iter()
        .filter_map(|(a, _)| match a {
            Agent::Learned { name, model, .. } => Some((name, model)),
            Agent::Expert { .. } => None,
        })
        .collect();
    let mut result = assemble(
        Header {
            name: name.into(),
            seed: task.seed(),
            env: layout.env,
            column_name: layout.column_name,
            row_name: layout.row_name,
            columns: layout.columns,
            failure_cost: task.failure_cost(),
        },
        demo_info,
        fits,
        &roles,
        trials,
        models,
    );
    if !transfer.is_empty() {
        let reference = task.transfer_reference();
        result.transfer = transfer
            .into_iter()
            .map(|(board, columns, trials)| {
                let rows = roles
                    .iter()
                    .map(|(name, role, set)| {
                        let mut r = row(name, role, set, &trials, columns.len(), result.failure_cost);
                        if let Some(reference) = &reference {
                            let (ratio, paired) = actions_ratio(&trials, name, reference);
                            (r.actions_ratio, r.paired_trials) = (ratio, Some(paired));
                        }
                        r
                    })
                    .collect();
                TransferBoard { board, columns, rows, trials }
            })
            .collect();
        result.transfer_reference = reference;
    }
    Ok(result)
}

/// One worker's copy of a player: its own decoder and model copy (their
/// scratch and score memo are per thread, and a memo hit returns the very
/// bits the model computes) or its own expert (reseeded every trial).
enum Replica<E: hypodagger::Env> {
    Learned(hypodagger::task::DynDecode<E>, Box<dyn Model>),
    Expert(Box<dyn hypodagger::Expert<E> + Send>),
}

/// Play every trial of `protocol` with every player, on
/// [`PLAY_THREADS`] threads, each with its own env from `make_env` and its
/// own copy of the player. Every trial starts from `protocol.start` and
/// reseeds the player, so the trials (kept in player, then trial order) are
/// the same whatever the thread count.
fn play_all<K: TableTask + Sync>(
    task: &K,
    make_env: &(dyn Fn() -> Result<K::E, hypodagger::EnvError> + Sync),
    players: &[(Agent<K::E>, &'static str)],
    protocol: &(dyn hypodagger::dagger::Protocol<K::E> + Sync),
    keys: &[hypodagger::task::TrialKey],
    what: &str,
    progress: &Progress,
) -> anyhow::Result<Vec<Trial>> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let bar = progress.bar((keys.len() * players.len()) as u64, what, "episode");
    let threads = play_threads(keys.len());
    let mut trials = Vec::with_capacity(keys.len() * players.len());
    for (agent, _) in players {
        let name = agent.name();
        // Only the fitted model crosses threads (an expert is rebuilt per worker).
        let fitted: Option<&dyn Model> = agent.model();
        let next = AtomicUsize::new(0);
        let done: Vec<std::sync::Mutex<Option<Trial>>> = keys.iter().map(|_| Default::default()).collect();
        let worker = || -> anyhow::Result<()> {
            let mut env = make_env()?;
            let mut replica = match fitted {
                Some(model) => {
                    let Some(hypodagger::task::Player::Learned { decoder, .. }) = task.player(&env, &name)
                    else {
                        anyhow::bail!("{name}: the task no longer names it a learned agent");
                    };
                    let mut decs = task.decoders();
                    let at = decs
                        .iter()
                        .position(|(n, _)| *n == decoder)
                        .expect("a task's players use its decoders");
                    Replica::Learned(
                        decs.swap_remove(at).1,
                        hypodagger_policies::memo::Memoised::wrap(model_inner(model).clone_box()),
                    )
                }
                None => match task.player(&env, &name) {
                    Some(hypodagger::task::Player::Expert(e)) => Replica::Expert(e),
                    _ => anyhow::bail!("{name}: the task no longer names it an expert"),
                },
            };
            loop {
                let ti = next.fetch_add(1, Ordering::Relaxed);
                let Some(key) = keys.get(ti) else { return Ok(()) };
                protocol.start(&mut env, ti);
                let seed = derive(task.seed(), "trial", ti as u64);
                let act = |r: &mut Replica<K::E>, e: &K::E| match r {
                    Replica::Learned(decode, model) => {
                        decode.decide(model.as_ref(), hypodagger::Env::state(e))
                    }
                    Replica::Expert(x) => hypodagger::policy::query(x.as_mut(), e),
                };
                if let Replica::Expert(x) = &mut replica {
                    x.reset(seed);
                }
                let r = hypodagger::rollout::run_episode(&mut env, |e| act(&mut replica, e), |_, _, _| {})
                    .map_err(|e| anyhow::anyhow!("agent {name} took an illegal action: {e}"))?;
                let trial = Trial {
                    agent: name.clone(),
                    pose_index: key.column,
                    start_index: key.row,
                    detail: key.detail.clone(),
                    success: r.outcome.is_success(),
                    actions: r.actions,
                    failure_reason: match r.outcome {
                        Outcome::Success => None,
                        Outcome::Failure(f) => Some(f.as_str().into()),
                    },
                    events: hypodagger::Env::events(&env)
                        .into_iter()
                        .filter(|e| e.1 > 0)
                        .map(|(k, v)| (k.to_string(), v))
                        .collect(),
                };
                *done[ti].lock().unwrap_or_else(|e| e.into_inner()) = Some(trial);
                bar.inc();
            }
        };
        let results: Vec<anyhow::Result<()>> = std::thread::scope(|sc| {
            let hs: Vec<_> = (0..threads).map(|_| sc.spawn(worker)).collect();
            hs.into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err(anyhow::anyhow!("a player thread panicked"))))
                .collect()
        });
        results.into_iter().collect::<anyhow::Result<()>>()?;
        trials.extend(
            done.into_iter()
                .map(|t| t.into_inner().unwrap_or_else(|e| e.into_inner()).expect("every trial was played")),
        );
    }
    bar.finish();
    Ok(trials)
}

/// The model under a score memo (the table wraps its learned agents).
fn model_inner(m: &dyn Model) -> &dyn Model {
    m.as_any().downcast_ref::<hypodagger_policies::memo::Memoised>().map_or(m, |x| x.inner())
}

/// `agent`'s actions over the trials it and `reference` both solved,
/// divided by `reference`'s on those trials (`None` when they share no
/// solved trial), and how many trials that is. Trials pair by their place
/// (pose and start index): every row plays the same trials.
pub fn actions_ratio(trials: &[Trial], agent: &str, reference: &str) -> (Option<f64>, usize) {
    let solved = |name: &str| -> std::collections::BTreeMap<(usize, usize), usize> {
        trials
            .iter()
            .filter(|t| t.agent == name && t.success)
            .map(|t| ((t.pose_index, t.start_index), t.actions))
            .collect()
    };
    let (a, r) = (solved(agent), solved(reference));
    let (mut sa, mut sr, mut n) = (0usize, 0usize, 0usize);
    for (k, &x) in &a {
        if let Some(&y) = r.get(k) {
            sa += x;
            sr += y;
            n += 1;
        }
    }
    ((n > 0 && sr > 0).then(|| sa as f64 / sr as f64), n)
}

/// Names and labels of a table.
pub struct Header {
    pub name: String,
    pub seed: u64,
    pub env: String,
    pub column_name: String,
    pub row_name: String,
    pub columns: Vec<String>,
    pub failure_cost: Option<f64>,
}

/// Rows (per agent: per-column means and failures, success rate, mean
/// actions with intervals) and the best agent per column, from the trials.
pub fn assemble(
    h: Header,
    demonstrations: serde_json::Value,
    fits: Vec<FitInfo>,
    agents: &[(String, &'static str, &'static str)],
    trials: Vec<Trial>,
    models: Vec<(String, Box<dyn Model>)>,
) -> TableResult {
    let n_poses = h.columns.len();
    let mut rows: Vec<Row> = agents
        .iter()
        .map(|(name, role, set)| row(name, role, set, &trials, n_poses, h.failure_cost))
        .collect();
    // Best per column among the agents (not the reference rows): fewest
    // failures first, then the lowest mean actions of the successes.
    for p in 0..n_poses {
        let key = |c: &PoseCell| c.mean_actions.map(|m| (c.failures, m));
        let best = rows
            .iter()
            .filter(|r| r.role == "agent")
            .filter_map(|r| key(&r.per_pose[p]))
            .min_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        for r in rows.iter_mut().filter(|r| r.role == "agent") {
            let c = &mut r.per_pose[p];
            c.best = match (key(c), best) {
                (Some((f, m)), Some((bf, bm))) => f == bf && (m - bm).abs() < 1e-9,
                _ => false,
            };
        }
    }
    TableResult {
        name: h.name,
        seed: h.seed,
        env: h.env,
        column_name: h.column_name,
        row_name: h.row_name,
        columns: h.columns,
        failure_cost: h.failure_cost,
        demonstrations,
        fits,
        rows,
        trials,
        transfer_reference: None,
        transfer: Vec::new(),
        models,
    }
}

fn row(
    agent: &str,
    role: &'static str,
    action_set: &'static str,
    trials: &[Trial],
    n_poses: usize,
    failure_cost: Option<f64>,
) -> Row {
    let mine: Vec<&Trial> = trials.iter().filter(|t| t.agent == agent).collect();
    let per_pose = (0..n_poses)
        .map(|p| {
            let ts: Vec<&&Trial> = mine.iter().filter(|t| t.pose_index == p).collect();
            let wins: Vec<f64> = ts.iter().filter(|t| t.success).map(|t| t.actions as f64).collect();
            PoseCell {
                pose_index: p,
                successes: wins.len(),
                failures: ts.len() - wins.len(),
                mean_actions: (!wins.is_empty()).then(|| wins.iter().sum::<f64>() / wins.len() as f64),
                best: false,
            }
        })
        .collect();
    let wins: Vec<f64> = mine.iter().filter(|t| t.success).map(|t| t.actions as f64).collect();
    let m: MeanCi = mean_ci(&wins);
    let mut reasons = std::collections::BTreeMap::new();
    let mut events = std::collections::BTreeMap::new();
    for t in &mine {
        if let Some(r) = &t.failure_reason {
            *reasons.entry(r.clone()).or_insert(0) += 1;
        }
        for (k, v) in &t.events {
            *events.entry(k.clone()).or_insert(0) += v;
        }
    }
    let n = mine.len().max(1) as f64;
    let failure_rate = (mine.len() - wins.len()) as f64 / n;
    let expected_actions = mine.iter().map(|t| t.actions as f64).sum::<f64>() / n;
    Row {
        agent: agent.into(),
        role,
        action_set,
        per_pose,
        trials: mine.len(),
        successes: wins.len(),
        success_rate: wins.len() as f64 / mine.len().max(1) as f64,
        success_ci95: wilson(wins.len(), mine.len()),
        mean_actions: (!wins.is_empty()).then_some(m.mean),
        mean_actions_ci95: (!wins.is_empty()).then_some(m.half_width),
        actions_sd: (wins.len() > 1).then(|| {
            (wins.iter().map(|x| (x - m.mean).powi(2)).sum::<f64>() / (wins.len() - 1) as f64).sqrt()
        }),
        failures_by_reason: reasons,
        failure_rate,
        expected_actions,
        expected_cost: failure_cost.map(|f| expected_actions + f * failure_rate),
        events,
        actions_ratio: None,
        paired_trials: None,
    }
}

fn cell_text(c: &PoseCell) -> String {
    let mean = c.mean_actions.map_or("–".to_string(), |m| format!("{m:.1}"));
    if c.failures > 0 {
        format!("{mean};{}", c.failures)
    } else {
        mean
    }
}

fn summary(r: &Row) -> (String, String) {
    let sr = format!(
        "{}/{} ({:.0}–{:.0}%)",
        r.successes,
        r.trials,
        100.0 * r.success_ci95.0,
        100.0 * r.success_ci95.1
    );
    let ma = match (r.mean_actions, r.mean_actions_ci95) {
        (Some(m), Some(h)) => format!("{m:.2} ± {h:.2}"),
        _ => "–".into(),
    };
    (sr, ma)
}

fn failures_text(r: &Row) -> String {
    let join = |m: &std::collections::BTreeMap<String, usize>| {
        m.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")
    };
    let f = if r.failures_by_reason.is_empty() { "–".into() } else { join(&r.failures_by_reason) };
    if r.events.is_empty() {
        f
    } else {
        // Events do not end an episode: kept apart from the failures.
        format!("{f} [{}]", join(&r.events))
    }
}

/// Whether the table is narrow enough for one column per pose (an
/// exhaustive protocol has one per pose of the board).
fn per_column(t: &TableResult) -> bool {
    t.columns.len() <= MAX_COLUMNS
}

/// The most per-pose columns the Markdown and terminal tables draw.
pub const MAX_COLUMNS: usize = 16;

/// The table as Markdown: best per pose in bold, failures after `;`.
/// What the agents learned from, in one line (`None` when nothing was
/// learned), and the warnings about it.
fn demo_lines(t: &TableResult) -> Vec<String> {
    let d = &t.demonstrations;
    let episodes = d["episodes"].as_u64().unwrap_or(0) as usize;
    if episodes == 0 {
        return Vec::new();
    }
    let mut v = vec![format!(
        "The agents learned from {}: {}, {}, {} distinct starts.",
        d["expert"].as_str().unwrap_or("?"),
        plural(episodes, "episode"),
        plural(d["states"].as_u64().unwrap_or(0) as usize, "state"),
        d["distinct_pairs"].as_u64().unwrap_or(0)
    )];
    for w in d["warnings"].as_array().into_iter().flatten() {
        v.push(format!("Warning: {}.", w.as_str().unwrap_or("")));
    }
    v
}

pub fn markdown(t: &TableResult) -> String {
    let n = t.columns.len();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# {}: {}, {} {}s x {} {}s\n",
        t.name,
        t.env,
        n,
        t.column_name,
        t.rows.first().map_or(0, |r| r.trials / n.max(1)),
        t.row_name
    );
    for l in demo_lines(t) {
        let _ = writeln!(s, "{l}\n");
    }
    let _ = writeln!(
        s,
        "Each cell: mean actions over the successful trials of that {0}; `;k` = k failures. **Bold**: best agent per {0} — fewest failures, then fewest actions (reference rows excluded).{1}\n",
        t.column_name,
        if t.rows.iter().any(|r| !r.events.is_empty()) {
            " Failures by reason; `[...]`: events within the episodes that did not end them (totals over the trials)."
        } else {
            ""
        }
    );
    let wide = per_column(t);
    if !wide {
        let _ = writeln!(
            s,
            "{n} {}s: too many for columns here; table.csv has one line per agent and {}.\n",
            t.column_name, t.column_name
        );
    }
    let mut head = "| Agent |".to_string();
    let mut rule = "|---|".to_string();
    for c in t.columns.iter().filter(|_| wide) {
        let _ = write!(head, " {c} |");
        rule.push_str("---|");
    }
    head.push_str(" Success (95% CI) | Mean actions (95% CI) | Failures |");
    rule.push_str("---|---|---|");
    if let Some(f) = t.failure_cost {
        let _ = write!(head, " E[actions] (all trials) | E[cost] (F = {f}) |");
        rule.push_str("---|---|");
    }
    let _ = writeln!(s, "{head}\n{rule}");
    for r in &t.rows {
        let name =
            if r.role == "expert" { format!("*{}* (expert)", r.agent) } else { format!("**{}**", r.agent) };
        let _ = write!(s, "| {name} |");
        for c in r.per_pose.iter().filter(|_| wide) {
            let txt = cell_text(c);
            let _ = write!(s, " {} |", if c.best { format!("**{txt}**") } else { txt });
        }
        let (sr, ma) = summary(r);
        let _ = write!(s, " {sr} | {ma} | {} |", failures_text(r));
        if let Some(c) = r.expected_cost {
            let _ = write!(s, " {:.3} | {c:.3} |", r.expected_actions);
        }
        s.push('\n');
    }
    if t.failure_cost.is_some() {
        s.push_str("\nE[cost] = mean actions over every trial + F x the share of trials that failed (any reason): the `optimal` expert's objective.\n");
    }
    s.push_str(&transfer_markdown(t));
    if !t.fits.is_empty() {
        let _ = writeln!(s, "\n| Agent | Model | Samples | Support vectors |\n|---|---|---|---|");
        for f in &t.fits {
            let _ = writeln!(s, "| {} | {} | {} | {} |", f.agent, f.model, f.samples, f.support_vectors);
        }
    }
    s
}

/// One transfer cell: success (95% CI) · mean actions · ratio to the reference.
fn transfer_cell(r: &Row) -> String {
    let (sr, _) = summary(r);
    let ma = r.mean_actions.map_or("–".into(), |m| format!("{m:.1}"));
    match r.actions_ratio {
        Some(x) => format!("{sr} · {ma} · {x:.2}×"),
        None => format!("{sr} · {ma} · –"),
    }
}

/// The transfer table (empty without transfer boards): one line per row,
/// one column per board.
fn transfer_markdown(t: &TableResult) -> String {
    let mut s = String::new();
    if t.transfer.is_empty() {
        return s;
    }
    let reference = t.transfer_reference.as_deref().unwrap_or("–");
    let _ = writeln!(
        s,
        "\n## Transfer: trained on the board above, played on each board below\n\n\
         Each cell: successes (95% CI) · mean actions over the successes · × {reference} = the row's \
         actions over the trials it and {reference} both solved, divided by {reference}'s on them.\n"
    );
    let mut head = "| Agent |".to_string();
    let mut rule = "|---|".to_string();
    for b in &t.transfer {
        let _ = write!(head, " {} |", b.board);
        rule.push_str("---|");
    }
    let _ = writeln!(s, "{head}\n{rule}");
    for (i, r) in t.rows.iter().enumerate() {
        let name =
            if r.role == "expert" { format!("*{}* (expert)", r.agent) } else { format!("**{}**", r.agent) };
        let _ = write!(s, "| {name} |");
        for b in &t.transfer {
            let _ = write!(s, " {} |", transfer_cell(&b.rows[i]));
        }
        s.push('\n');
    }
    s
}

/// The transfer table as CSV: one line per row and board.
pub fn transfer_csv(t: &TableResult) -> String {
    let mut s = String::from("agent,role,action_set,board,trials,successes,success_rate,success_ci_low,success_ci_high,mean_actions,mean_actions_ci95,expected_actions,actions_ratio,paired_trials\n");
    let f = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.4}"));
    for b in &t.transfer {
        for r in &b.rows {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{:.4},{:.4},{:.4},{},{},{:.4},{},{}",
                r.agent,
                r.role,
                r.action_set,
                b.board,
                r.trials,
                r.successes,
                r.success_rate,
                r.success_ci95.0,
                r.success_ci95.1,
                f(r.mean_actions),
                f(r.mean_actions_ci95),
                r.expected_actions,
                f(r.actions_ratio),
                r.paired_trials.map_or(String::new(), |n| n.to_string())
            );
        }
    }
    s
}

/// The table for a terminal: fixed-width columns, best per pose in green
/// (or marked `*` when `color` is off).
pub fn terminal(t: &TableResult, color: bool) -> String {
    let mut s = String::new();
    for l in demo_lines(t) {
        let _ = writeln!(s, "{l}");
    }
    let wide = per_column(t);
    let _ = write!(s, "{:<12}", "agent");
    if t.failure_cost.is_some() {
        let _ = write!(s, " {:>10}", "E[cost]");
    }
    for i in (0..t.columns.len()).filter(|_| wide) {
        let _ = write!(s, "{:>9}", format!("{}{}", &t.column_name[..t.column_name.len().min(4)], i + 1));
    }
    let _ = writeln!(s, "  {:<20} {:<16} failures", "success (95% CI)", "mean actions");
    for r in &t.rows {
        let name = if r.role == "expert" { format!("({})", r.agent) } else { r.agent.clone() };
        let _ = write!(s, "{name:<12}");
        if let Some(c) = r.expected_cost {
            let _ = write!(s, " {c:>10.3}");
        }
        for c in r.per_pose.iter().filter(|_| wide) {
            let txt = cell_text(c);
            if c.best && color {
                let _ = write!(
                    s,
                    "{}\x1b[42;30m{txt}\x1b[0m",
                    " ".repeat(9usize.saturating_sub(txt.chars().count()))
                );
            } else if c.best {
                let _ = write!(s, "{:>9}", format!("{txt}*"));
            } else {
                let _ = write!(s, "{txt:>9}");
            }
        }
        let (sr, ma) = summary(r);
        let _ = writeln!(s, "  {sr:<20} {ma:<16} {}", failures_text(r));
    }
    for b in &t.transfer {
        let _ = writeln!(
            s,
            "\ntransfer to {}: success (95% CI) · mean actions · × {}",
            b.board,
            t.transfer_reference.as_deref().unwrap_or("–")
        );
        for r in &b.rows {
            let name = if r.role == "expert" { format!("({})", r.agent) } else { r.agent.clone() };
            let _ = writeln!(s, "{name:<12} {}", transfer_cell(r));
        }
    }
    s
}

/// One CSV row per agent and pose, plus an `all` row per agent.
pub fn csv(t: &TableResult) -> String {
    let mut s = String::from("agent,role,action_set,pose,successes,failures,mean_actions,best,success_rate,success_ci_low,success_ci_high,mean_actions_ci95,expected_actions,expected_cost\n");
    let f = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.4}"));
    for r in &t.rows {
        for c in &r.per_pose {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},,,,,,",
                r.agent,
                r.role,
                r.action_set,
                c.pose_index + 1,
                c.successes,
                c.failures,
                f(c.mean_actions),
                c.best
            );
        }
        let _ = writeln!(
            s,
            "{},{},{},all,{},{},{},,{:.4},{:.4},{:.4},{},{:.4},{}",
            r.agent,
            r.role,
            r.action_set,
            r.successes,
            r.trials - r.successes,
            f(r.mean_actions),
            r.success_rate,
            r.success_ci95.0,
            r.success_ci95.1,
            f(r.mean_actions_ci95),
            r.expected_actions,
            f(r.expected_cost)
        );
    }
    s
}

/// Write `table.md`, `table.csv`, `table.json` and `models/<agent>.json`
/// (loadable with `SvmModel::from_json`) into `dir`, each atomically.
pub fn write(t: &TableResult, dir: &Path) -> std::io::Result<()> {
    for (name, m) in &t.models {
        let bytes = m.to_bytes().map_err(std::io::Error::other)?;
        write_atomic(&dir.join("models").join(format!("{name}.{}", m.file_extension())), &bytes)?;
    }
    write_atomic(&dir.join("table.json"), serde_json::to_string_pretty(t).expect("serialisable").as_bytes())?;
    write_atomic(&dir.join("table.csv"), csv(t).as_bytes())?;
    if !t.transfer.is_empty() {
        write_atomic(&dir.join("transfer.csv"), transfer_csv(t).as_bytes())?;
    }
    write_atomic(&dir.join("table.md"), markdown(t).as_bytes())
}
