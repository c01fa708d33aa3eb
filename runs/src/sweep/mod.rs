//! `hypodagger sweep SPEC.toml`: a base config x base seeds x a grid of
//! overrides, expanded into jobs, one folder each.
//!
//! A spec:
//!
//! ```toml
//! name = "table-seeds"
//! command = "table"            # or "dagger"
//! env = "minesweeper"          # table only: "minesweeper" or "clutter"
//! config = "../configs/default.toml"   # the base config, relative to the spec; default: the embedded one
//! seeds = "1..20"              # base seeds, inclusive, or a list [1, 5, 9]
//!
//! [grid]                       # optional: every combination is one task
//! "board.rows" = [10, 20]
//! "svm.gamma" = [0.5, 2.0]
//!
//! [slurm]                      # optional: resources of `--slurm`
//! cpus = 2
//! time = "00:30:00"
//! ```
//!
//! A task is one point of the grid (the base config alone without a grid);
//! each job runs one task on one base seed (the config's `seed`; a DAgger job
//! runs one repetition, `seeds = [1]`). Job `j` is task `j / S`, seed
//! `j % S` for `S` seeds, and belongs to shard `j % shards`.
//!
//! The sweep folder holds `sweep.toml` (the spec), `jobs.json` (every job:
//! task, seed, overrides, folder and a digest of its config) and
//! `jobs/t<task>-s<seed>/`, each a run folder written atomically (see
//! [`crate::engine::outdir`]). A job whose folder is finished is never run again,
//! so a killed sweep continues where it stopped, and `--shard` splits the
//! jobs between processes or Slurm array tasks. Every job is deterministic
//! and single-threaded, so the folders (and the report made from them) do
//! not depend on the number of workers, the shard split or the order jobs
//! ran in.

pub mod slurm;

use crate::engine::config::ConfigError;
use crate::engine::dagger::{self, DaggerConfig};
use crate::engine::outdir;
use crate::engine::progress::Progress;
use crate::UsageError;
use hypodagger::io::write_atomic;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Base seeds: `"a..b"` (inclusive) or a list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Seeds {
    Range(String),
    List(Vec<u64>),
}

impl Seeds {
    fn expand(&self) -> Result<Vec<u64>, String> {
        let v = match self {
            Seeds::List(v) => v.clone(),
            Seeds::Range(r) => {
                let bad = || format!("seeds = {r:?}: write a range as \"FIRST..LAST\" (inclusive) or a list");
                let (a, b) = r.split_once("..").ok_or_else(bad)?;
                let (a, b): (u64, u64) =
                    (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
                if a > b {
                    return Err(format!("seeds = {r:?}: the range is empty"));
                }
                if b - a >= 100_000 {
                    return Err(format!("seeds = {r:?}: more than 100000 seeds"));
                }
                (a..=b).collect()
            }
        };
        if v.is_empty() {
            return Err("seeds is empty: give at least one base seed".into());
        }
        let mut s = v.clone();
        s.sort_unstable();
        s.dedup();
        if s.len() != v.len() {
            return Err(format!("seeds = {v:?}: repeated seeds"));
        }
        Ok(v)
    }
}

/// Slurm resources of `--slurm`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmSpec {
    /// Array tasks (shards); default: one per job.
    pub tasks: Option<usize>,
    /// At most this many array tasks at once (`%K`).
    pub max_parallel: usize,
    pub cpus: usize,
    /// Memory per array task, e.g. "4G".
    pub mem: String,
    /// Wall-time limit per array task, e.g. "01:00:00".
    pub time: String,
    pub partition: Option<String>,
}

impl Default for SlurmSpec {
    fn default() -> Self {
        SlurmSpec {
            tasks: None,
            max_parallel: 16,
            cpus: 1,
            mem: "4G".into(),
            time: "01:00:00".into(),
            partition: None,
        }
    }
}

/// Statistics settings of the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReportSpec {
    /// Bootstrap repetitions (rliable's default: 50 000).
    pub reps: usize,
    /// Interval coverage.
    pub confidence: f64,
}

impl Default for ReportSpec {
    fn default() -> Self {
        ReportSpec { reps: hypodagger::stats::DEFAULT_REPS, confidence: 0.95 }
    }
}

/// A sweep spec (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    pub name: String,
    pub command: String,
    #[serde(default)]
    pub env: Option<String>,
    #[serde(default)]
    pub config: Option<String>,
    pub seeds: Seeds,
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
    #[serde(default)]
    pub slurm: SlurmSpec,
    #[serde(default)]
    pub report: ReportSpec,
}

/// What a job runs.
pub enum JobConfig {
    /// A table of any env.
    Table(Box<dyn crate::engine::entry::TableRun>),
    Dagger(Box<DaggerConfig>),
}

/// One job: a task (grid point) on one base seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobInfo {
    pub index: usize,
    pub task: usize,
    pub seed: u64,
    /// The task's overrides (dotted path -> value).
    pub overrides: BTreeMap<String, toml::Value>,
    /// The job's folder, relative to the sweep folder.
    pub dir: String,
    /// FNV-1a digest of the job's resolved config (TOML).
    pub config_digest: String,
}

/// A spec, loaded and expanded: every job's config validated.
pub struct Sweep {
    pub spec: SweepSpec,
    pub spec_text: String,
    pub jobs: Vec<JobInfo>,
    pub configs: Vec<JobConfig>,
    pub seeds: Vec<u64>,
    pub tasks: usize,
    /// The env the jobs run on (a dagger sweep's from its configs; `a+b`
    /// when a grid changes it).
    pub env: String,
}

/// Set the value at dotted `path` of `doc` (creating tables on the way;
/// a numeric component indexes an array).
fn set_path(doc: &mut toml::Value, path: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("grid key {path:?}: not a dotted path such as \"svm.gamma\""));
    }
    let mut cur = doc;
    for (i, p) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        cur = match cur {
            toml::Value::Table(t) => {
                if last {
                    t.insert(p.to_string(), value);
                    return Ok(());
                }
                t.entry(p.to_string()).or_insert_with(|| toml::Value::Table(Default::default()))
            }
            toml::Value::Array(a) => {
                let k: usize = p.parse().map_err(|_| {
                    format!("grid key {path:?}: {:?} indexes an array, give a number", parts[..i].join("."))
                })?;
                let n = a.len();
                let slot = a
                    .get_mut(k)
                    .ok_or_else(|| format!("grid key {path:?}: {} has {n} entries", parts[..i].join(".")))?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => return Err(format!("grid key {path:?}: {} is not a table", parts[..i].join("."))),
        };
    }
    Ok(())
}

/// Every combination of the grid, in key order, the last key fastest.
fn grid_points(grid: &BTreeMap<String, Vec<toml::Value>>) -> Vec<BTreeMap<String, toml::Value>> {
    let mut points = vec![BTreeMap::new()];
    for (k, vs) in grid {
        points = points
            .into_iter()
            .flat_map(|p| {
                vs.iter().map(move |v| {
                    let mut q = p.clone();
                    q.insert(k.clone(), v.clone());
                    q
                })
            })
            .collect();
    }
    points
}

impl Sweep {
    /// Read, check and expand a spec; every job's config is validated, so a
    /// bad spec fails before any file is written.
    pub fn load(path: &Path) -> Result<Sweep, UsageError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| UsageError(format!("cannot read sweep spec {}: {e}", path.display())))?;
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        Sweep::parse(&text, &format!("sweep spec {}", path.display()), dir)
    }

    /// Parse a spec whose relative paths are relative to `dir`.
    pub fn parse(text: &str, origin: &str, dir: &Path) -> Result<Sweep, UsageError> {
        let e = |m: String| UsageError(format!("{origin}: {m}"));
        let spec: SweepSpec = crate::engine::config::from_toml(text, origin).map_err(|c| UsageError(c.0))?;
        hypodagger::check::file_name("name", &spec.name).map_err(e)?;
        let seeds = spec.seeds.expand().map_err(e)?;
        let env = spec.env.as_deref().unwrap_or(crate::envs::DEFAULT_ENV);
        let entry = crate::envs::env_entry(env).map_err(|m| e(m.0))?;
        match spec.command.as_str() {
            "table" => {}
            "dagger" if spec.env.is_none() => {}
            "dagger" => {
                return Err(e(format!(
                "env = {env:?}: a dagger sweep takes its env from the base config's `env`; leave `env` out"
            )))
            }
            other => return Err(e(format!("command = {other:?}: known: table, dagger"))),
        }
        if let Some((k, _)) = spec.grid.iter().find(|(_, v)| v.is_empty()) {
            return Err(e(format!("grid.{k:?} is empty: give at least one value")));
        }
        if spec.grid.contains_key("seed") {
            return Err(e("grid.\"seed\": base seeds come from `seeds`".into()));
        }
        let s = &spec.slurm;
        hypodagger::check::count("slurm.cpus", s.cpus, 1, 1024).map_err(e)?;
        hypodagger::check::count("slurm.max_parallel", s.max_parallel, 1, 100_000).map_err(e)?;
        if let Some(t) = s.tasks {
            hypodagger::check::count("slurm.tasks", t, 1, 100_000).map_err(e)?;
        }
        for (what, v) in [("slurm.mem", &s.mem), ("slurm.time", &s.time)] {
            if v.is_empty() || !v.chars().all(|c| c.is_ascii_alphanumeric() || ":-".contains(c)) {
                return Err(e(format!("{what} = {v:?}: e.g. \"4G\" or \"01:00:00\"")));
            }
        }
        if let Some(p) = &s.partition {
            hypodagger::check::file_name("slurm.partition", p).map_err(e)?;
        }
        hypodagger::check::count("report.reps", spec.report.reps, 100, 10_000_000).map_err(e)?;
        hypodagger::check::within("report.confidence", spec.report.confidence, 0.5, 0.999).map_err(e)?;
        let (base_text, base_origin, base_dir) = match &spec.config {
            Some(c) => {
                let p = dir.join(c);
                let t = std::fs::read_to_string(&p)
                    .map_err(|err| e(format!("config = {c:?}: cannot read {}: {err}", p.display())))?;
                let d = p.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
                (t, format!("config {}", p.display()), d)
            }
            None => {
                let t = if spec.command == "dagger" { entry.dagger_toml } else { entry.table_toml };
                (t.to_string(), "the embedded default config".to_string(), PathBuf::from("."))
            }
        };
        let base: toml::Table =
            toml::from_str(&base_text).map_err(|err| e(format!("{base_origin}: {err}")))?;
        let points = grid_points(&spec.grid);
        hypodagger::check::product("tasks x seeds", &[points.len(), seeds.len()], 100_000).map_err(e)?;
        let mut jobs = Vec::new();
        let mut configs = Vec::new();
        for (t, point) in points.iter().enumerate() {
            for (k, &seed) in seeds.iter().enumerate() {
                let mut doc = toml::Value::Table(base.clone());
                for (path, v) in point {
                    set_path(&mut doc, path, v.clone()).map_err(e)?;
                }
                set_path(&mut doc, "seed", toml::Value::Integer(seed as i64)).map_err(e)?;
                if spec.command == "dagger" && !point.contains_key("seeds") {
                    set_path(&mut doc, "seeds", toml::Value::Array(vec![toml::Value::Integer(1)]))
                        .map_err(e)?;
                }
                let text = toml::to_string(&doc).expect("a TOML table serialises");
                let what = format!("{origin}: job task {t} seed {seed}");
                let bad = |c: ConfigError| UsageError(c.0);
                let (cfg, resolved) = if spec.command == "dagger" {
                    let c = crate::envs::parse_dagger(&text, &what).map_err(bad)?;
                    if c.expert == dagger::config::HUMAN {
                        return Err(UsageError(format!(
                            "{what}: expert = \"human\": a sweep's jobs cannot ask a person; run `hypodagger dagger` in a terminal"
                        )));
                    }
                    let r = c.to_toml();
                    (JobConfig::Dagger(Box::new(c)), r)
                } else {
                    let c = (entry.parse_table)(&text, &what, &base_dir).map_err(bad)?;
                    let r = c.to_toml();
                    (JobConfig::Table(c), r)
                };
                jobs.push(JobInfo {
                    index: t * seeds.len() + k,
                    task: t,
                    seed,
                    overrides: point.clone(),
                    dir: format!("jobs/t{t:03}-s{seed}"),
                    config_digest: format!("{:016x}", hypodagger::io::fnv1a(resolved.as_bytes())),
                });
                configs.push(cfg);
            }
        }
        let mut envs: Vec<&str> = Vec::new();
        for c in &configs {
            let e = match c {
                JobConfig::Dagger(d) => d.env.as_str(),
                JobConfig::Table(_) => env,
            };
            if !envs.contains(&e) {
                envs.push(e);
            }
        }
        let env = envs.join("+");
        Ok(Sweep { spec, spec_text: text.to_string(), jobs, configs, seeds, tasks: points.len(), env })
    }

    /// `jobs.json`: what the folder's jobs are.
    pub fn jobs_json(&self) -> String {
        serde_json::to_string_pretty(&serde_json::json!({
            "name": self.spec.name,
            "command": self.spec.command,
            "env": self.env,
            "seeds": self.seeds,
            "tasks": self.tasks,
            "report": self.spec.report,
            "jobs": self.jobs,
        }))
        .expect("serialisable")
    }
}

/// Options of `hypodagger sweep`.
pub struct SweepOptions {
    pub out: PathBuf,
    pub workers: usize,
    /// Run only the jobs `j` with `j % shards == shard`.
    pub shard: Option<(usize, usize)>,
    /// Take jobs finished by another build as finished (default: run them
    /// again, their folders moved to `superseded/<build>/`).
    pub accept_other_builds: bool,
}

/// The sweep folder must be new, empty, or hold this very sweep.
pub fn check_sweep_dir(dir: &Path, sweep: &Sweep) -> Result<(), UsageError> {
    if dir.exists() && !dir.is_dir() {
        return Err(UsageError(format!("--out {}: exists and is not a folder", dir.display())));
    }
    let jobs = dir.join("jobs.json");
    if jobs.is_file() {
        let old = std::fs::read_to_string(&jobs).unwrap_or_default();
        if old != sweep.jobs_json() {
            return Err(UsageError(format!(
                "--out {}: holds another sweep (its jobs.json differs from this spec's jobs); use another --out",
                dir.display()
            )));
        }
        return Ok(());
    }
    let empty = !dir.exists() || std::fs::read_dir(dir).map(|mut r| r.next().is_none()).unwrap_or(false);
    if !empty {
        return Err(UsageError(format!(
            "--out {}: holds files but no sweep (jobs.json); give a new or empty folder",
            dir.display()
        )));
    }
    Ok(())
}

/// Whether job `j`'s folder holds a finished run.
pub fn finished(dir: &Path, job: &JobInfo) -> bool {
    dir.join(&job.dir).join(outdir::MARKER).is_file()
}

/// What a job folder's stamp says when no build is recorded (a run from
/// before runs were stamped).
pub const UNSTAMPED: &str = "unstamped";

/// The build that finished job `job` (`None`: not finished).
pub fn job_build(dir: &Path, job: &JobInfo) -> Option<String> {
    let d = dir.join(&job.dir);
    finished(dir, job).then(|| outdir::build_of(&d).unwrap_or_else(|| UNSTAMPED.to_string()))
}

/// What a sweep call did.
pub struct SweepOutcome {
    pub ran: usize,
    pub skipped: usize,
    pub total: usize,
    pub mine: usize,
    /// Finished jobs of another build, run again (their old folders moved
    /// to `superseded/<build>/`).
    pub superseded: Vec<usize>,
    /// Finished jobs of another build, kept (`--accept-other-builds`).
    pub accepted: Vec<usize>,
}

/// Move job `job`'s finished folder to `superseded/<build>/`, never over
/// another (a second one gets `.1`, `.2`, ...).
fn supersede(dir: &Path, job: &JobInfo, build: &str) -> anyhow::Result<PathBuf> {
    let base = dir.join("superseded").join(build);
    std::fs::create_dir_all(&base)?;
    let name = Path::new(&job.dir).file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let mut to = base.join(&name);
    let mut k = 0;
    while to.exists() {
        k += 1;
        to = base.join(format!("{name}.{k}"));
    }
    std::fs::rename(dir.join(&job.dir), &to)?;
    Ok(to)
}

/// Run the sweep's jobs (this shard's), skipping finished ones.
pub fn run(sweep: &Sweep, opts: &SweepOptions, progress: &Progress) -> anyhow::Result<SweepOutcome> {
    let dir = &opts.out;
    check_sweep_dir(dir, sweep)?;
    write_atomic(&dir.join("sweep.toml"), sweep.spec_text.as_bytes())?;
    write_atomic(&dir.join("jobs.json"), sweep.jobs_json().as_bytes())?;
    let mine: Vec<usize> =
        (0..sweep.jobs.len()).filter(|&j| opts.shard.is_none_or(|(s, n)| j % n == s)).collect();
    // Jobs another build finished: run again (the old folder kept aside),
    // or kept when asked; a sweep's folders never mix builds silently.
    let (mut superseded, mut accepted) = (Vec::new(), Vec::new());
    for &j in &mine {
        let job = &sweep.jobs[j];
        let Some(b) = job_build(dir, job).filter(|b| b != outdir::BUILD) else { continue };
        if opts.accept_other_builds {
            accepted.push(j);
        } else {
            let to = supersede(dir, job, &b)?;
            outdir::note(&format!(
                "job {j} ({}) was finished by build {b}, not this one ({}): running it again; the old folder is now {}",
                job.dir,
                outdir::BUILD,
                to.display()
            ));
            superseded.push(j);
        }
    }
    let todo: Vec<usize> = mine.iter().copied().filter(|&j| !finished(dir, &sweep.jobs[j])).collect();
    let bar = progress.bar(todo.len() as u64, &format!("{}: jobs", sweep.spec.name), "job");
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let errors: Mutex<Vec<(usize, anyhow::Error)>> = Mutex::new(Vec::new());
    let workers = opts.workers.clamp(1, todo.len().max(1));
    if workers > 1 {
        // The workers share the cores: each job's table plays on one thread
        // (its results do not depend on the thread count).
        crate::engine::table::PLAY_THREADS.store(1, Ordering::Relaxed);
    }
    std::thread::scope(|sc| {
        for _ in 0..workers {
            sc.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= todo.len() || !errors.lock().expect("no poisoned lock").is_empty() {
                    break;
                }
                if crate::engine::interrupt::requested() {
                    let e = crate::engine::interrupt::Interrupted(format!(
                        "interrupted: finished jobs are kept in {}; running the sweep again continues it",
                        dir.display()
                    ));
                    errors.lock().expect("no poisoned lock").push((todo[i], e.into()));
                    break;
                }
                let j = todo[i];
                if let Err(err) = run_job(sweep, j, &dir.join(&sweep.jobs[j].dir), opts.accept_other_builds) {
                    errors.lock().expect("no poisoned lock").push((j, err));
                    break;
                }
                bar.set(done.fetch_add(1, Ordering::SeqCst) as u64 + 1);
                bar.message(&format!("job {j} done"));
            });
        }
    });
    bar.finish();
    let mut errors = errors.into_inner().expect("no poisoned lock");
    errors.sort_by_key(|(j, _)| *j);
    if let Some((j, err)) = errors.into_iter().next() {
        let job = &sweep.jobs[j];
        return Err(err.context(format!("job {j} (task {}, seed {})", job.task, job.seed)));
    }
    Ok(SweepOutcome {
        ran: todo.len(),
        skipped: mine.len() - todo.len(),
        total: sweep.jobs.len(),
        mine: mine.len(),
        superseded,
        accepted,
    })
}

/// Run job `j` into `dir` (a run folder; an unfinished DAgger job resumes
/// if this build started it, or `any_build`).
fn run_job(sweep: &Sweep, j: usize, dir: &Path, any_build: bool) -> anyhow::Result<()> {
    let quiet = Progress::new(true);
    match &sweep.configs[j] {
        JobConfig::Table(c) => {
            let r = c.run(&quiet)?;
            let cfg = c.to_toml();
            outdir::write_run(dir, "table", |d| {
                crate::engine::table::write(&r, d)?;
                Ok(write_atomic(&d.join("config.toml"), cfg.as_bytes())?)
            })
        }
        JobConfig::Dagger(c) => {
            let resume = outdir::partial_path(dir).join("config.toml").is_file()
                && (any_build || outdir::partial_build(dir).as_deref() == Some(outdir::BUILD));
            let opts = dagger::Options {
                out: dir.to_path_buf(),
                resume,
                threads: 1,
                halt: Default::default(),
                person: None,
            };
            let o = crate::envs::run_dagger(c, &opts, &quiet)?;
            if o.stopped {
                // Stopped on request: the job's finished rounds stay in its
                // DIR.partial/, which the next run of the sweep resumes.
                return Err(crate::engine::interrupt::Interrupted(format!(
                    "interrupted: the job's finished rounds are checkpointed in {}; running the sweep again resumes it",
                    outdir::partial_path(dir).display()
                ))
                .into());
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::minesweeper::config::RunConfig;

    #[test]
    fn specs_expand_into_validated_jobs() {
        let spec = "name = \"s\"\ncommand = \"table\"\nseeds = \"3..5\"\n[grid]\n\"board.rows\" = [8, 12]\n\"features.size\" = [3]\n";
        let s = Sweep::parse(spec, "spec", Path::new(".")).unwrap();
        assert_eq!((s.tasks, s.jobs.len(), s.seeds.clone()), (2, 6, vec![3, 4, 5]));
        assert_eq!((s.jobs[4].task, s.jobs[4].seed, s.jobs[4].dir.as_str()), (1, 4, "jobs/t001-s4"));
        match &s.configs[4] {
            JobConfig::Table(c) => {
                let c = RunConfig::parse(&c.to_toml(), "job").unwrap();
                assert_eq!((c.board.rows, c.seed), (12, 4))
            }
            _ => panic!("a table job"),
        }
        let e = |t: &str| Sweep::parse(t, "spec", Path::new(".")).err().expect("refused").0;
        assert!(e("name = \"s\"\ncommand = \"table\"\nseeds = \"5..3\"").contains("the range is empty"));
        assert!(e("name = \"s\"\ncommand = \"plot\"\nseeds = [1]").contains("command = \"plot\""));
        let bad_job = "name = \"s\"\ncommand = \"table\"\nseeds = [1]\n[grid]\n\"svm.gamma\" = [1.0, -1.0]";
        assert!(e(bad_job).contains("job task 1 seed 1") && e(bad_job).contains("svm.gamma = -1"));
        assert!(e("name = \"s\"\ncommand = \"table\"\nseeds = [1, 1]").contains("repeated"));
        // A dagger job runs one repetition on its base seed.
        let s =
            Sweep::parse("name = \"d\"\ncommand = \"dagger\"\nseeds = [7]", "spec", Path::new(".")).unwrap();
        match &s.configs[0] {
            JobConfig::Dagger(c) => assert_eq!((c.seed, c.seeds.clone()), (7, vec![1])),
            _ => panic!("a dagger job"),
        }
        assert_eq!(s.env, "minesweeper");
        // A dagger sweep's env is its base config's.
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let c = "name = \"d\"\ncommand = \"dagger\"\nconfig = \"dagger-clutter.toml\"\nseeds = [1]";
        assert_eq!(Sweep::parse(c, "spec", &configs).unwrap().env, "clutter");
        // No person answers a sweep's jobs.
        let human = "name = \"h\"\ncommand = \"dagger\"\nseeds = [1]\n[grid]\nexpert = [\"human\"]\n\
                     heldout_episodes = [0]\n\"dagger.baseline\" = [false]";
        assert!(e(human).contains("cannot ask a person"), "{}", e(human));
    }

    #[test]
    fn set_path_indexes_tables_and_arrays() {
        let mut v: toml::Value =
            toml::from_str("[[learners]]\nname = \"a\"\n[learners.model]\nc = 1.0\n").unwrap();
        set_path(&mut v, "learners.0.model.c", toml::Value::Float(2.0)).unwrap();
        set_path(&mut v, "svm.gamma", toml::Value::Float(0.5)).unwrap();
        assert_eq!(v["learners"][0]["model"]["c"].as_float(), Some(2.0));
        assert_eq!(v["svm"]["gamma"].as_float(), Some(0.5));
        assert!(set_path(&mut v, "learners.3.name", toml::Value::Integer(1))
            .unwrap_err()
            .contains("1 entries"));
    }
}
