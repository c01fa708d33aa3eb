//! The command line: the clap types, and one function per command that
//! looks the env up in the registry and calls an engine.

use crate::engine::progress::plural;
use crate::engine::progress::Progress;
use crate::engine::{dagger, outdir, table};
use crate::envs::minesweeper::config::RunConfig;
use crate::envs::{self, clutter, minesweeper};
use crate::{bench, report, sweep, UsageError};
use clap::{Parser, Subcommand};
use std::ffi::OsString;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

/// Imitation learning of search policies under partial observability.
///
/// With no command, runs `table` on the embedded default config (writing
/// runs/out/default/), then the default DAgger comparison (runs/out/dagger/).
#[derive(Parser, Debug)]
#[command(name = "hypodagger", version = crate::engine::outdir::BUILD)]
pub(crate) struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// No progress output.
    #[arg(long, global = true)]
    quiet: bool,
}

/// The `--env` argument: a name in the registry ([`envs::entries`]).
fn env_arg() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(envs::env_names())
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Train the paper's agents and print its Table 1 on the protocol
    /// (poses x starts; with `[protocol] exhaustive = true`, every pair of a
    /// seeded half of the (pose, start) pairs, and an E[cost] column).
    /// Writes DIR/table.md, table.csv, table.json and DIR/models/*.json.
    Table(TableArgs),
    /// Run DAgger (Ross et al. 2011) for every learner and seed of a config,
    /// with behaviour cloning on the same number of expert labels as the
    /// baseline. Writes curve.csv/json/svg/png, timing.csv, models/ and a
    /// checkpoint per round.
    ///
    /// `[dagger] query` (or a learner's `query`) picks the labelled states:
    /// "all" (default), "margin" / "ensemble" (gated: the learner asks where
    /// it is unsure) or "takeover" (HG-DAgger). With expert = "human" you are
    /// the expert: the terminal shows each state to label, or the learner's
    /// next move to let through (space or Enter) or take over (a move key;
    /// t switches who holds control, w lets the learner move on until any
    /// key); every answer goes to person.jsonl; q ends the run after its
    /// last finished round with exit code 130 (--resume continues; a new
    /// run on that folder needs --resume or --restart).
    Dagger(DaggerArgs),
    /// Run a sweep: a base config x base seeds x a grid of overrides, one job folder each; resumable.
    ///
    /// The base config is a table or a dagger config, of either env; jobs run in parallel.
    ///
    /// A spec (TOML):
    ///
    ///   name = "table-seeds"
    ///   command = "table"                    # or "dagger"
    ///   env = "minesweeper"                  # table only; or "clutter"
    ///   config = "../configs/default.toml"   # relative to the spec; default: embedded
    ///   seeds = "1..20"                      # inclusive range, or a list [1, 5, 9]
    ///   [grid]                               # optional: every combination is a task
    ///   "board.rows" = [10, 20]
    ///   "svm.gamma" = [0.5, 2.0]
    ///   [slurm]                              # optional, for --slurm
    ///   cpus = 2
    ///   time = "00:30:00"
    ///   [report]
    ///   reps = 50000                         # bootstrap repetitions
    ///
    /// Job j is task j / S on seed j % S (S seeds) and goes to
    /// DIR/jobs/tTTT-sSEED/, a run folder written atomically. A finished job is
    /// never run again: run the same command to continue a killed sweep.
    /// --shard I --shards N runs the jobs with j % N == I (several processes
    /// or machines share DIR). --slurm writes and submits a Slurm job array of
    /// such shards. Then: hypodagger report DIR.
    ///
    /// Example: hypodagger sweep runs/sweeps/table.toml && hypodagger report runs/out/sweeps/table
    #[command(verbatim_doc_comment)]
    Sweep(SweepArgs),
    /// Aggregate a finished sweep into DIR/report.md, report.json and
    /// report.svg/png: IQM and mean with stratified-bootstrap intervals over
    /// seeds, probabilities of improvement, IQM learning curves (rliable's
    /// statistics). Reads the job folders only, so shards and reruns merge.
    Report(ReportArgs),
    /// Play one episode and write its trace as JSON lines.
    Episode(EpisodeArgs),
    /// Play the modified minesweeper yourself in the terminal and record the
    /// finished episodes (JSON lines, the trace schema of `episode`) for
    /// `[demos] file`. Keys: arrows, h j k l, y u b n, numpad 1-9; ? rules
    /// and keys, p the belief panels, q or Ctrl-C quits, Esc asks first (the
    /// episode in progress is not recorded; the finished ones are, each
    /// appended atomically). Each episode's end shows the structure and
    /// waits for a key; a session goes on after the boards --record holds.
    Play(PlayArgs),
    /// Export the demonstration datasets the agents are trained on, one file
    /// per agent kind: OUT with .mc, .be, .b8 before its extension.
    Demos(DemosArgs),
    /// Draw the paper's Figure 1: the board as the agent sees it, the hidden
    /// structure and the inverse-distance map of the hypothesis set, after
    /// each action of one episode (PNG and SVG). With --env clutter, its
    /// Figures 3-4: scene, depth image, clusters, hypotheses, occupancy and
    /// inverse distance (PNG).
    Render(RenderArgs),
    /// Build or load the clutter classifier; --confusion measures it on held-out scenes.
    ///
    /// The classifier is the Viewpoint Pose Tree on colour-augmented FPFH
    /// descriptors; it is cached on disk ($HYPODAGGER_CACHE, else the
    /// system's temporary folder), keyed by the models, camera and settings.
    /// With --confusion, measure perception and classifier on held-out heaps:
    /// DIR/confusion.csv/json/png (true x predicted class, `missed` when no
    /// cluster is mostly the object), recognition.csv (rate against the
    /// object's visible fraction), summary.txt; when the config uses colour,
    /// DIR/depth-only/ holds the same for the config with colour off, measured
    /// on the same heaps, and recognition.svg/png draws both.
    Vision(VisionArgs),
    /// The exact optimum of a minesweeper board: the policy minimising
    /// E[actions] + F x P(opening a mine) with local moves, solved by
    /// memoised search over (cell, consistent poses), averaged over every
    /// (pose, safe start) pair. Prints and writes DIR/optimal.json (expected
    /// cost, P(failure), E[actions], states solved, seconds). F and the state
    /// bound are `[optimal] mine_cost` and `max_states` in the config; a board
    /// past the bound is refused.
    Optimal(OptimalArgs),
    /// Measure speed: env steps per second, per-step cost on 10..160 boards,
    /// SVM fit times, the wall time of the default table, one DAgger round
    /// per learner and the default DAgger comparison.
    Bench(BenchArgs),
}

/// The arguments of `hypodagger table`.
#[derive(clap::Args, Debug)]
pub(crate) struct TableArgs {
    /// The environment; clutter runs 10 target placements x 10 layouts.
    #[arg(long, value_parser = env_arg(), default_value = envs::DEFAULT_ENV)]
    pub env: String,
    /// Run config (TOML); default: the embedded runs/configs/default.toml
    /// (runs/configs/clutter.toml with --env clutter).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder; default: runs/out/<config name>/. It is replaced as
    /// a whole when the run succeeds (built in DIR.partial/ beside it), and
    /// left as it was when the run fails.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Only validate the config and --out, say what would run, and exit
    /// (0 when valid, 2 otherwise) without writing anything.
    #[arg(long)]
    pub check: bool,
}

/// The arguments of `hypodagger dagger` (the default: the embedded config).
#[derive(clap::Args, Debug, Default)]
pub(crate) struct DaggerArgs {
    /// DAgger config (TOML); default: the embedded runs/configs/dagger.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run folder; default: runs/out/<config name>/. The run is built in
    /// DIR.partial/ beside it (checkpoints included) and replaces DIR as a
    /// whole when it has finished; a failed or killed run leaves DIR as it was.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the unfinished run of --out (in DIR.partial/) from its
    /// checkpoints (same config only).
    #[arg(long)]
    pub resume: bool,
    /// With expert = "human": start over although --out holds a person's
    /// rounds (a run refuses to otherwise); they are moved aside to
    /// DIR.partial.restarted-N (and a finished DIR to DIR.restarted-N),
    /// never deleted.
    #[arg(long, conflicts_with = "resume")]
    pub restart: bool,
    /// Only validate the config and --out, say what would run, and exit
    /// (0 when valid, 2 otherwise) without writing anything.
    #[arg(long)]
    pub check: bool,
    /// Runs in parallel (learner x seed); default: the number of cores.
    /// Results do not depend on it.
    #[arg(long, value_parser = at_least_one)]
    pub threads: Option<usize>,
    /// Stop every run after this round, as if interrupted (for testing --resume).
    #[arg(long, hide = true)]
    pub stop_after: Option<usize>,
    /// Fail every run after this round, as if its next round had failed (for testing).
    #[arg(long, hide = true)]
    pub fail_after: Option<usize>,
    /// With expert = "human": read the person's keys from this string
    /// instead of the terminal (as `play --script`; `.`, `space` or
    /// `enter` lets the learner move, `t` switches who holds control, `w`
    /// watches it move on, `_` or `wait` is one tick of watching with no
    /// key).
    #[arg(long)]
    pub script: Option<String>,
}

/// The arguments of `hypodagger sweep`.
#[derive(clap::Args, Debug)]
pub(crate) struct SweepArgs {
    /// The sweep spec (TOML).
    pub spec: PathBuf,
    /// Sweep folder; default: runs/out/sweeps/<spec name>/.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Jobs in parallel; default: the number of cores. Results do not depend on it.
    #[arg(long, value_parser = at_least_one)]
    pub workers: Option<usize>,
    /// Run only shard I of --shards N (jobs j with j % N == I).
    #[arg(long, requires = "shards")]
    pub shard: Option<usize>,
    /// The number of shards the jobs are split into (with --shard).
    #[arg(long, requires = "shard", value_parser = at_least_one)]
    pub shards: Option<usize>,
    /// Write DIR/sweep.sbatch, a Slurm job array whose task I runs
    /// `hypodagger sweep SPEC --out DIR --shard I --shards N`; submit it
    /// when sbatch is on PATH, else print the command.
    #[arg(long, conflicts_with = "shard")]
    pub slurm: bool,
    /// Only validate the spec and every job's config, and list the jobs.
    #[arg(long)]
    pub check: bool,
    /// Keep jobs that another build of hypodagger finished (the folder
    /// then mixes builds, which `report` refuses without --mixed-builds).
    /// Default: run them again; their old folders move to
    /// DIR/superseded/<build>/.
    #[arg(long)]
    pub accept_other_builds: bool,
}

/// The arguments of `hypodagger report`.
#[derive(clap::Args, Debug)]
pub(crate) struct ReportArgs {
    /// The sweep folder.
    pub dir: PathBuf,
    /// Bootstrap repetitions (default: the spec's, 50000).
    #[arg(long)]
    pub reps: Option<usize>,
    /// Report jobs finished by different builds together (the report lists
    /// the builds and their jobs). Default: refuse such a sweep.
    #[arg(long)]
    pub mixed_builds: bool,
}

/// The arguments of `hypodagger episode`.
#[derive(clap::Args, Debug)]
pub(crate) struct EpisodeArgs {
    /// MC, BE, B8, HP, info-gain, oracle or heuristic.
    #[arg(long)]
    pub agent: String,
    #[arg(long, value_parser = env_arg(), default_value = envs::DEFAULT_ENV)]
    pub env: String,
    /// Episode seed: draws the pose and the start cell.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Trace file (JSON lines); default: print to stdout.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// The arguments of `hypodagger play`.
#[derive(clap::Args, Debug)]
pub(crate) struct PlayArgs {
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Recording to append each finished episode to.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Episodes to play (poses and starts from the config's seed, never a
    /// test trial).
    #[arg(long, default_value_t = 10, value_parser = at_least_one)]
    pub episodes: usize,
    /// The first board: episode index N of the config's seed. Default: go
    /// on after the boards --record already holds (so sessions never
    /// repeat a board).
    #[arg(long)]
    pub start: Option<usize>,
    /// Play this key script instead of reading the terminal (no screen):
    /// characters as the keys above, or the words up/down/left/right,
    /// space/enter and esc.
    #[arg(long)]
    pub script: Option<String>,
}

/// The arguments of `hypodagger demos`.
#[derive(clap::Args, Debug)]
pub(crate) struct DemosArgs {
    /// Output path, e.g. runs/out/demos.libsvm -> demos.mc.libsvm, …
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value_t = minesweeper::demos::Format::Libsvm)]
    pub format: minesweeper::demos::Format,
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// The arguments of `hypodagger render`.
#[derive(clap::Args, Debug)]
pub(crate) struct RenderArgs {
    #[arg(long, value_parser = env_arg(), default_value = envs::DEFAULT_ENV)]
    pub env: String,
    /// Output folder.
    #[arg(long, default_value = "runs/out/render")]
    pub out: PathBuf,
    /// The agent playing the episode (as for `episode`); default:
    /// info-gain (clutter: the oracle with the default config).
    #[arg(long)]
    pub agent: Option<String>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// The arguments of `hypodagger vision`.
#[derive(clap::Args, Debug)]
pub(crate) struct VisionArgs {
    /// Clutter config (TOML); default: the embedded runs/configs/clutter.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Measure the confusion matrix on this many held-out scenes (default 100).
    #[arg(long, num_args = 0..=1, default_missing_value = "100", value_parser = at_least_one)]
    pub confusion: Option<usize>,
    /// Which held-out heaps --confusion measures on: `validation` (choose
    /// settings there) or `test` (report those), disjoint seed streams.
    #[arg(long, value_enum, default_value = "test")]
    pub split: clutter::vision::Split,
    /// Output folder of --confusion, replaced as a whole when it is done.
    #[arg(long, default_value = "runs/out/vision")]
    pub out: PathBuf,
    /// Only list the cache folder: every classifier and calibration file,
    /// its size and age, and whether this build wrote it (each build writes
    /// its own, about 3 MB); builds nothing.
    #[arg(long, conflicts_with = "confusion")]
    pub cache: bool,
    /// Only remove what this build cannot read from the cache folder: other
    /// builds' files, older formats, writes left unfinished over an hour
    /// ago. This build's files and anything else in the folder stay; a
    /// process of another build rebuilds what it misses.
    #[arg(long, conflicts_with_all = ["confusion", "cache"])]
    pub prune_cache: bool,
}

/// The arguments of `hypodagger optimal`.
#[derive(clap::Args, Debug)]
pub(crate) struct OptimalArgs {
    /// Run config (TOML; its [board] and [optimal]); default: the embedded one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder, replaced as a whole when done.
    #[arg(long, default_value = "runs/out/optimal")]
    pub out: PathBuf,
}

/// The arguments of `hypodagger bench`.
#[derive(clap::Args, Debug)]
pub(crate) struct BenchArgs {
    /// Fewer repetitions (a quick look, noisier figures).
    #[arg(long)]
    pub quick: bool,
    /// Skip timing the whole default table.
    #[arg(long)]
    pub no_table: bool,
    /// Skip the DAgger rounds and the default DAgger comparison.
    #[arg(long)]
    pub no_dagger: bool,
    /// Only one part: `clutter` (scenes, the per-stage action cost, the
    /// clutter table) or `optimal` (the exact optimum's solve times, beside
    /// the Python brute force of examples/optimal_brute.py where python3 runs)
    /// or `scale` (the per-step cost from 10 x 10 to 160 x 160 and the tables
    /// on larger boards) or `svm` (SMO and DCD, with and without shrinking,
    /// beside scikit-learn's libsvm and liblinear on a continuous 25k x 9 set).
    #[arg(long, value_parser = ["clutter", "optimal", "scale", "svm"])]
    pub only: Option<String>,
    /// The clutter part times this clutter config (TOML, as `table --env
    /// clutter --config`) in place of the embedded one: another camera
    /// resolution, say. Its classifier and calibration are built first if
    /// not cached (minutes at 640 x 480).
    #[arg(long)]
    pub clutter_config: Option<PathBuf>,
}

fn load(config: &Option<PathBuf>) -> Result<RunConfig, UsageError> {
    minesweeper::load(config.as_deref())
}

/// A count of at least one (`--threads`, `--workers`, `--episodes`, …).
fn at_least_one(v: &str) -> Result<usize, String> {
    match v.parse::<usize>() {
        Ok(0) => Err("give at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

/// Parse the command line (the first argument is the program name).
pub(crate) fn parse<I, T>(args: I) -> Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    Cli::try_parse_from(args)
}

pub(crate) fn dispatch(cli: Cli) -> anyhow::Result<()> {
    let progress = Progress::new(cli.quiet);
    match cli.cmd {
        None => {
            table_cmd(envs::DEFAULT_ENV, &None, &None, false, progress)?;
            dagger(DaggerArgs::default(), progress)
        }
        Some(Cmd::Table(a)) => table_cmd(&a.env, &a.config, &a.out, a.check, progress),
        Some(Cmd::Dagger(a)) => dagger(a, progress),
        Some(Cmd::Sweep(a)) => sweep_cmd(a, progress),
        Some(Cmd::Report(a)) => report(a),
        Some(Cmd::Episode(a)) => {
            let t = (envs::env_entry(&a.env)?.episode)(a.config.as_deref(), &a.agent, a.seed)?;
            emit(&t, a.trace.as_deref(), progress)
        }
        Some(Cmd::Play(a)) => play(a),
        Some(Cmd::Demos(a)) => minesweeper::demos::run(&load(&a.config)?, &a.out, a.format, progress),
        Some(Cmd::Render(a)) => {
            let render = envs::env_entry(&a.env)?
                .render
                .ok_or_else(|| UsageError(format!("render --env {}: this env has no pictures", a.env)))?;
            render(a.config.as_deref(), a.agent.as_deref(), a.seed, &a.out, &progress)
        }
        Some(Cmd::Vision(a)) if a.cache || a.prune_cache => clutter::vision::cache(a.prune_cache),
        Some(Cmd::Vision(a)) => {
            let cfg = clutter::load(a.config.as_deref())?;
            clutter::vision::run(&cfg, a.confusion, a.split, &a.out, &progress)
        }
        Some(Cmd::Optimal(a)) => minesweeper::optimal::run(&load(&a.config)?, &a.out, &progress).map(|_| ()),
        Some(Cmd::Bench(a)) => match a.only.as_deref() {
            Some(part @ ("scale" | "svm" | "optimal")) if a.clutter_config.is_some() => {
                Err(UsageError(format!("--clutter-config times the clutter part: not with --only {part}"))
                    .into())
            }
            Some("clutter") => {
                bench::clutter_bench(&clutter::load(a.clutter_config.as_deref())?, a.quick, !a.no_table)
            }
            Some("scale") => bench::scale_bench(a.quick, !a.no_table, &progress),
            Some("svm") => bench::svm_bench(a.quick),
            Some(_) => bench::optimal_bench(a.quick),
            None => bench::run(
                &clutter::load(a.clutter_config.as_deref())?,
                a.quick,
                !a.no_table,
                !a.no_dagger,
                progress,
            ),
        },
    }
}

fn report(a: ReportArgs) -> anyhow::Result<()> {
    let o = report::run(&a.dir, a.reps, a.mixed_builds)?;
    println!(
        "report of {} jobs: {}",
        o.jobs,
        o.files.iter().map(|f| format!("{}/{f}", a.dir.display())).collect::<Vec<_>>().join(", ")
    );
    Ok(())
}

fn play(a: PlayArgs) -> anyhow::Result<()> {
    let cfg = load(&a.config)?;
    let r = match &a.script {
        Some(s) => {
            let mut input = minesweeper::human::Scripted::new(s).map_err(UsageError)?;
            minesweeper::human::session(&cfg, &mut input, a.episodes, a.record.as_deref(), a.start, |_| true)?
        }
        None => {
            if !std::io::stdin().is_terminal() || !std::io::stdout().is_terminal() {
                return Err(UsageError(
                    "play: stdin and stdout must be a terminal (or give --script KEYS)".into(),
                )
                .into());
            }
            minesweeper::tui::play(&cfg, a.episodes, a.record.as_deref(), a.start)?
        }
    };
    let recorded = match (&a.record, r.finished) {
        (Some(p), n) if n > 0 => format!(
            "; appended to {} (it held {} before)",
            p.display(),
            plural(r.already_recorded, "episode")
        ),
        (Some(_), _) => "; nothing recorded (no episode finished)".into(),
        (None, _) => "; not recorded (no --record)".into(),
    };
    println!(
        "played {} to their end ({} solved; boards from #{}){recorded}",
        plural(r.finished, "episode"),
        r.successes,
        r.first_index
    );
    Ok(())
}

fn table_cmd(
    env: &str,
    config: &Option<PathBuf>,
    out: &Option<PathBuf>,
    check: bool,
    progress: Progress,
) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    let out_dir = |name: &str| -> Result<PathBuf, UsageError> {
        let dir = out.clone().unwrap_or_else(|| Path::new("runs/out").join(name));
        outdir::check_replaceable(&dir)?;
        Ok(dir)
    };
    let job = envs::env_entry(env)?.load_table(config.as_deref())?;
    let dir = out_dir(job.name())?;
    if check {
        let (rows, trials) = job.size();
        let boards = job.transfer_boards();
        let more = if boards.is_empty() {
            String::new()
        } else {
            format!(", then the same rows on {} more boards ({})", boards.len(), boards.join(", "))
        };
        println!("config ok: {rows} table rows x {trials} trials{more}; would write {}", dir.display());
        return Ok(());
    }
    let result = job.run(&progress)?;
    write_table(&result, &dir, t0)
}

/// Write a played table into `dir` (replaced as a whole) and print it, as
/// `hypodagger table` does; `t0`: when the command began.
pub fn write_table(result: &table::TableResult, dir: &Path, t0: std::time::Instant) -> anyhow::Result<()> {
    outdir::write_run(dir, "table", |d| Ok(table::write(result, d)?))?;
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{}", table::terminal(result, std::io::stdout().is_terminal()))?;
    for f in &result.fits {
        writeln!(
            stdout,
            "fit {}: {} on {} samples, {} support vectors, {:.3}s",
            f.agent, f.model, f.samples, f.support_vectors, f.seconds
        )?;
    }
    writeln!(
        stdout,
        "wrote {}/table.md, table.csv, table.json, models/*.json ({:.1}s)",
        dir.display(),
        t0.elapsed().as_secs_f64()
    )?;
    Ok(())
}

fn dagger(a: DaggerArgs, progress: Progress) -> anyhow::Result<()> {
    let DaggerArgs { config, out, resume, restart, check, threads, stop_after, fail_after, script } = a;
    let config_arg = config.clone();
    let halt = dagger::Halt { stop_after, fail_after };
    let cfg = match config {
        None => envs::default_dagger(),
        Some(p) => envs::load_dagger(&p).map_err(|e| UsageError(e.0))?,
    };
    let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let dir = out.clone().unwrap_or_else(|| Path::new("runs/out").join(&cfg.name));
    outdir::check_replaceable(&dir)?;
    let human = cfg.expert == dagger::config::HUMAN;
    // A person's labels are never lost by accident: a new run on a folder
    // holding them needs --resume or --restart (checked before the screen
    // is the person's, so the message is seen).
    let set_aside = human && !resume && dagger::persons_work(&dir).is_some();
    if set_aside && !restart {
        let work = dagger::persons_work(&dir).unwrap_or_default();
        return Err(UsageError(format!(
            "--out {}: holds {work}; continue it with --resume, or start over with --restart (which moves it aside, never deletes it)",
            dir.display()
        ))
        .into());
    }
    if check {
        println!(
            "config ok: {} learners x {} seeds x {} rounds ({}); would write {}",
            cfg.learners.len(),
            cfg.seeds.len(),
            cfg.dagger.rounds,
            if cfg.dagger.baseline { "DAgger and BC" } else { "DAgger" },
            dir.display()
        );
        return Ok(());
    }
    let person = match (human, script) {
        (false, Some(_)) => {
            return Err(UsageError(format!(
                "--script: the keys of a person, but expert = {:?} is a program (set expert = \"human\")",
                cfg.expert
            ))
            .into())
        }
        (false, None) => None,
        (true, script) => {
            let entry = envs::env_entry(&cfg.env)?;
            let make = entry.person.ok_or_else(|| {
                UsageError(format!("expert = \"human\": env = {:?} cannot ask a person", cfg.env))
            })?;
            Some(make(&cfg, script.as_deref())?)
        }
    };
    // --restart moves the earlier work aside once the person is there to
    // answer (a failed start leaves it in place); the note comes when the
    // screen is no longer theirs.
    let moved = if set_aside { dagger::set_aside(&dir)? } else { Vec::new() };
    // The terminal is the person's while they answer: no progress bars on
    // it, and one job at a time.
    let progress = if human { Progress::new(true) } else { progress };
    let threads = if human { 1 } else { threads };
    let opts = dagger::Options { out: dir, resume, threads, halt, person };
    let t0 = std::time::Instant::now();
    let result = envs::run_dagger(&cfg, &opts, &progress);
    // Leave the terminal (the person's screen) before printing.
    drop(opts);
    for to in &moved {
        outdir::note(&format!("--restart: the earlier work is now in {}", to.display()));
    }
    let o = result?;
    let mut stdout = std::io::stdout().lock();
    if o.already_finished {
        writeln!(
            stdout,
            "the run in {} is finished and made by this config: nothing to resume",
            o.dir.display()
        )?;
    } else if o.stopped && human {
        let partial = outdir::partial_path(&o.dir);
        let done = dagger::checkpointed(&partial);
        let rounds: Vec<String> = done
            .iter()
            .map(|(l, seed, m, r)| format!("{l} seed {seed} {}: {}", m.as_str(), plural(*r, "round")))
            .collect();
        let kept = if rounds.is_empty() {
            "no round was finished yet".to_string()
        } else {
            format!("finished rounds kept ({})", rounds.join(", "))
        };
        let config =
            config_arg.as_ref().map(|c| format!(" --config {}", shell_word(&c.display().to_string())));
        writeln!(
            stdout,
            "the person quit before the run finished: {kept}; the run and every answer (person.jsonl) are in {}\n\
             continue with: hypodagger dagger{} --out {} --resume",
            partial.display(),
            config.unwrap_or_default(),
            shell_word(&o.dir.display().to_string())
        )?;
        stdout.flush()?;
        return Err(crate::PersonQuit.into());
    } else if o.stopped {
        writeln!(
            stdout,
            "stopped after round {}; continue with --resume --out {}",
            halt.stop_after.unwrap_or(0),
            o.dir.display()
        )?;
    } else {
        write!(stdout, "{}", dagger::summary_text(&o))?;
        writeln!(stdout, "dagger: {:.1}s on {}", t0.elapsed().as_secs_f64(), plural(threads, "thread"))?;
    }
    Ok(())
}

fn sweep_cmd(a: SweepArgs, progress: Progress) -> anyhow::Result<()> {
    let SweepArgs { spec, out, workers, shard, shards, slurm, check, accept_other_builds } = a;
    let shard = shard.zip(shards);
    let spec = spec.as_path();
    let sw = sweep::Sweep::load(spec)?;
    if let Some((i, n)) = shard {
        if i >= n {
            return Err(UsageError(format!("--shard {i} --shards {n}: need 0 <= shard < shards")).into());
        }
    }
    let dir = out.clone().unwrap_or_else(|| Path::new("runs/out/sweeps").join(&sw.spec.name));
    sweep::check_sweep_dir(&dir, &sw)?;
    if check {
        println!(
            "spec ok: {} x {} tasks x {} seeds = {} jobs; would write {}",
            sw.spec.command,
            sw.tasks,
            sw.seeds.len(),
            sw.jobs.len(),
            dir.display()
        );
        return Ok(());
    }
    if slurm {
        return sweep::slurm::submit(&sw, spec, &dir, accept_other_builds);
    }
    let workers = workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let t0 = std::time::Instant::now();
    let opts = sweep::SweepOptions { out: dir.clone(), workers, shard, accept_other_builds };
    let o = sweep::run(&sw, &opts, &progress)?;
    let mut builds = String::new();
    if !o.superseded.is_empty() {
        builds += &format!(", {} of another build run again", plural(o.superseded.len(), "job"));
    }
    if !o.accepted.is_empty() {
        builds +=
            &format!(" ({} of another build kept: --accept-other-builds)", plural(o.accepted.len(), "job"));
    }
    println!(
        "sweep {}: ran {}, {} already finished{builds} ({} of {} in this {}), {:.1}s on {}; \
         next: hypodagger report {}",
        sw.spec.name,
        plural(o.ran, "job"),
        o.skipped,
        o.mine,
        plural(o.total, "job"),
        if shard.is_some() { "shard" } else { "sweep" },
        t0.elapsed().as_secs_f64(),
        plural(workers, "worker"),
        dir.display()
    );
    Ok(())
}

/// Write a trace to `path` (atomically) or stdout.
fn emit(t: &str, path: Option<&Path>, progress: Progress) -> anyhow::Result<()> {
    match path {
        Some(p) => {
            hypodagger::io::write_atomic(p, t.as_bytes())?;
            let last = t.lines().last().unwrap_or_default();
            progress.line(&format!("wrote {} ({} actions): {last}", p.display(), t.lines().count() - 2));
        }
        None => std::io::stdout().lock().write_all(t.as_bytes())?,
    }
    Ok(())
}

/// `s` as one shell word (quoted when it holds anything but safe characters).
fn shell_word(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=+:,@".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}
