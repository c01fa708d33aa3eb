//! # hypodagger-runs
//!
//! The `hypodagger` command line, and the jobs it runs:
//!
//! | command | what |
//! |---|---|
//! | `table` (default) | train MC, BE, B8, play the protocol with them, HP and the experts, print the paper's Table 1 |
//! | `episode` | play one episode and write its JSON-lines trace |
//! | `demos` | export the demonstration datasets (libsvm or CSV) |
//! | `render` | draw the board, the hidden structure and the inverse-distance map (PNG + SVG) |
//! | `dagger` | the DAgger loop over learners and seeds, with behaviour cloning as the baseline; learning curves |
//! | `sweep` | a base config x seeds x a grid of overrides, one job folder each; shards, Slurm |
//! | `report` | rliable statistics of a finished sweep: IQM, bootstrap intervals, P(X > Y), curves |
//! | `vision` | build or load the clutter classifier; `--confusion` measures it on held-out scenes |
//! | `bench` | measure env steps, per-step cost by board size, SVM fits and the default table |
//!
//! Exit codes: 0 success, 2 bad input (config, argument, file), 1 anything else.

pub mod agents;
pub mod bench;
pub mod canvas;
pub mod clutter;
pub mod config;
pub mod dagger;
pub mod demos;
pub mod episode;
pub mod human;
pub mod mine;
pub mod optimal;
pub mod outdir;
pub mod plot;
pub mod progress;
pub mod render;
pub mod render_clutter;
pub mod report;
pub mod sweep;
pub mod table;
pub mod tasks;
pub mod tui;
pub mod vision;

use clap::{Parser, Subcommand};
use config::RunConfig;
use progress::Progress;
use std::ffi::OsString;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

/// Bad input: reported with exit code 2.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// Imitation learning of search policies under partial observability.
///
/// With no command, runs `table` on the embedded default config (writing
/// runs/out/default/), then the default DAgger comparison (runs/out/dagger/).
#[derive(Parser, Debug)]
#[command(name = "hypodagger", version)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// No progress output.
    #[arg(long, global = true)]
    quiet: bool,
}

/// The `--env` argument: a name in the registry ([`tasks::ENVS`]).
fn env_arg() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(tasks::env_names())
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Train the paper's agents and print its Table 1 on the protocol
    /// (poses x starts; with `[protocol] exhaustive = true`, every pair of a
    /// seeded half of the (pose, start) pairs, and an E[cost] column).
    /// Writes DIR/table.md, table.csv, table.json and DIR/models/*.json.
    Table {
        /// The environment; clutter runs 10 target placements x 10 layouts.
        #[arg(long, value_parser = env_arg(), default_value = "minesweeper")]
        env: String,
        /// Run config (TOML); default: the embedded runs/configs/default.toml
        /// (runs/configs/clutter.toml with --env clutter).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output folder; default: runs/out/<config name>/. It is replaced as
        /// a whole when the run succeeds (built in DIR.partial/ beside it), and
        /// left as it was when the run fails.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Only validate the config and --out, say what would run, and exit
        /// (0 when valid, 2 otherwise) without writing anything.
        #[arg(long)]
        check: bool,
    },
    /// Run DAgger (Ross et al. 2011) for every learner and seed of a config,
    /// with behaviour cloning on the same number of expert labels as the
    /// baseline. Writes curve.csv/json/svg/png, timing.csv, models/ and a
    /// checkpoint per round.
    ///
    /// `[dagger] query` (or a learner's `query`) picks the labelled states:
    /// "all" (default), "margin" / "ensemble" (gated: the learner asks where
    /// it is unsure) or "takeover" (HG-DAgger). With expert = "human" you are
    /// the expert: the terminal shows each state to label, or the learner's
    /// next move to let through (space) or take over (a move key; t keeps
    /// control); q ends the run after its last finished round (--resume
    /// continues).
    Dagger {
        /// DAgger config (TOML); default: the embedded runs/configs/dagger.toml.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Run folder; default: runs/out/<config name>/. The run is built in
        /// DIR.partial/ beside it (checkpoints included) and replaces DIR as a
        /// whole when it has finished; a failed or killed run leaves DIR as it was.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the unfinished run of --out (in DIR.partial/) from its
        /// checkpoints (same config only).
        #[arg(long)]
        resume: bool,
        /// Only validate the config and --out, say what would run, and exit
        /// (0 when valid, 2 otherwise) without writing anything.
        #[arg(long)]
        check: bool,
        /// Runs in parallel (learner x seed); default: the number of cores.
        /// Results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
        /// Stop every run after this round, as if interrupted (for testing --resume).
        #[arg(long, hide = true)]
        stop_after: Option<usize>,
        /// Fail every run after this round, as if its next round had failed (for testing).
        #[arg(long, hide = true)]
        fail_after: Option<usize>,
        /// With expert = "human": read the person's keys from this string
        /// instead of the terminal (as `play --script`; `.` or `space` lets
        /// the learner move, `t` takes or gives back control).
        #[arg(long)]
        script: Option<String>,
    },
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
    Sweep {
        /// The sweep spec (TOML).
        spec: PathBuf,
        /// Sweep folder; default: runs/out/sweeps/<spec name>/.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Jobs in parallel; default: the number of cores. Results do not depend on it.
        #[arg(long)]
        workers: Option<usize>,
        /// Run only shard I of --shards N (jobs j with j % N == I).
        #[arg(long, requires = "shards")]
        shard: Option<usize>,
        /// The number of shards the jobs are split into (with --shard).
        #[arg(long, requires = "shard")]
        shards: Option<usize>,
        /// Write DIR/sweep.sbatch, a Slurm job array whose task I runs
        /// `hypodagger sweep SPEC --out DIR --shard I --shards N`; submit it
        /// when sbatch is on PATH, else print the command.
        #[arg(long, conflicts_with = "shard")]
        slurm: bool,
        /// Only validate the spec and every job's config, and list the jobs.
        #[arg(long)]
        check: bool,
    },
    /// Aggregate a finished sweep into DIR/report.md, report.json and
    /// report.svg/png: IQM and mean with stratified-bootstrap intervals over
    /// seeds, probabilities of improvement, IQM learning curves (rliable's
    /// statistics). Reads the job folders only, so shards and reruns merge.
    Report {
        /// The sweep folder.
        dir: PathBuf,
        /// Bootstrap repetitions (default: the spec's, 50000).
        #[arg(long)]
        reps: Option<usize>,
    },
    /// Play one episode and write its trace as JSON lines.
    Episode {
        /// MC, BE, B8, HP, info-gain, oracle or heuristic.
        #[arg(long)]
        agent: String,
        #[arg(long, value_parser = env_arg(), default_value = "minesweeper")]
        env: String,
        /// Episode seed: draws the pose and the start cell.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Trace file (JSON lines); default: print to stdout.
        #[arg(long)]
        trace: Option<PathBuf>,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Play the modified minesweeper yourself in the terminal and record the
    /// finished episodes (JSON lines, the trace schema of `episode`) for
    /// `[demos] file`. Keys: arrows, h j k l, y u b n, numpad 1-9; ? help,
    /// p the belief panels, q or Ctrl-C quits (the episode in progress is not
    /// recorded; the finished ones are, each appended atomically).
    Play {
        #[arg(long)]
        config: Option<PathBuf>,
        /// Recording to append each finished episode to.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Episodes to play (poses and starts from the config's seed, never a
        /// test trial).
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Play this key script instead of reading the terminal (no screen):
        /// characters as the keys above, or the words up/down/left/right.
        #[arg(long)]
        script: Option<String>,
    },
    /// Export the demonstration datasets the agents are trained on, one file
    /// per agent kind: OUT with .mc, .be, .b8 before its extension.
    Demos {
        /// Output path, e.g. runs/out/demos.libsvm -> demos.mc.libsvm, …
        #[arg(long)]
        out: PathBuf,
        #[arg(long, value_enum, default_value_t = demos::Format::Libsvm)]
        format: demos::Format,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Draw the paper's Figure 1: the board as the agent sees it, the hidden
    /// structure and the inverse-distance map of the hypothesis set, after
    /// each action of one episode (PNG and SVG). With --env clutter, its
    /// Figures 3-4: scene, depth image, clusters, hypotheses, occupancy and
    /// inverse distance (PNG).
    Render {
        #[arg(long, value_parser = env_arg(), default_value = "minesweeper")]
        env: String,
        /// Output folder.
        #[arg(long, default_value = "runs/out/render")]
        out: PathBuf,
        /// The agent playing the episode (as for `episode`).
        #[arg(long, default_value = "info-gain")]
        agent: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Build or load the clutter classifier; --confusion measures it on held-out scenes.
    ///
    /// The classifier is the Viewpoint Pose Tree; it is cached on disk
    /// ($HYPODAGGER_CACHE, else the system's temporary folder), keyed by the
    /// models, camera and settings. With --confusion,
    /// measure it on held-out scenes: DIR/confusion.csv/json/png (true x
    /// predicted class, `missed` when no cluster is mostly the object) and
    /// recognition.csv/svg/png (rate against the object's visible fraction).
    Vision {
        /// Clutter config (TOML); default: the embedded runs/configs/clutter.toml.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Measure the confusion matrix on this many held-out scenes (default 100).
        #[arg(long, num_args = 0..=1, default_missing_value = "100")]
        confusion: Option<usize>,
        /// Output folder of --confusion, replaced as a whole when it is done.
        #[arg(long, default_value = "runs/out/vision")]
        out: PathBuf,
    },
    /// The exact optimum of a minesweeper board: the policy minimising
    /// E[actions] + F x P(opening a mine) with local moves, solved by
    /// memoised search over (cell, consistent poses), averaged over every
    /// (pose, safe start) pair. Prints and writes DIR/optimal.json (expected
    /// cost, P(failure), E[actions], states solved, seconds). F and the state
    /// bound are `[optimal] mine_cost` and `max_states` in the config; a board
    /// past the bound is refused.
    Optimal {
        /// Run config (TOML; its [board] and [optimal]); default: the embedded one.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output folder, replaced as a whole when done.
        #[arg(long, default_value = "runs/out/optimal")]
        out: PathBuf,
    },
    /// Measure speed: env steps per second, per-step cost on 10..160 boards,
    /// SVM fit times, the wall time of the default table, one DAgger round
    /// per learner and the default DAgger comparison.
    Bench {
        /// Fewer repetitions (a quick look, noisier figures).
        #[arg(long)]
        quick: bool,
        /// Skip timing the whole default table.
        #[arg(long)]
        no_table: bool,
        /// Skip the DAgger rounds and the default DAgger comparison.
        #[arg(long)]
        no_dagger: bool,
        /// Only one part: `clutter` (scenes, the per-stage action cost, the
        /// clutter table) or `optimal` (the exact optimum's solve times, beside
        /// the Python brute force of examples/optimal_brute.py where python3 runs)
        /// or `scale` (the per-step cost from 10 x 10 to 160 x 160 and the tables
        /// on larger boards) or `svm` (SMO and DCD, with and without shrinking,
        /// beside scikit-learn's libsvm and liblinear on a continuous 25k x 9 set).
        #[arg(long, value_parser = ["clutter", "optimal", "scale", "svm"])]
        only: Option<String>,
    },
}

fn load(config: &Option<PathBuf>) -> Result<RunConfig, UsageError> {
    match config {
        None => Ok(RunConfig::default_config()),
        Some(p) => RunConfig::load(p).map_err(|e| UsageError(e.0)),
    }
}

/// Run the command line `args` (the first is the program name); returns the
/// exit code. Everything the binary does goes through here.
pub fn run<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    match dispatch(cli) {
        Ok(()) => 0,
        Err(e) => {
            // Bad input: ours, and an env's setting that fails when used (a
            // protocol scene no layout can be drawn for, say).
            let bad_input = e.chain().any(|c| {
                c.is::<UsageError>()
                    || matches!(
                        c.downcast_ref::<hypodagger::EnvError>(),
                        Some(hypodagger::EnvError::Config(_))
                    )
            });
            eprintln!("error: {}", one_message(&e));
            if bad_input {
                2
            } else {
                1
            }
        }
    }
}

/// The error and its causes on one line, each cause once: a cause whose
/// text the message already holds (errors that print their source) is skipped.
pub fn one_message(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for c in e.chain() {
        let t = c.to_string();
        if t.is_empty() || msg.contains(&t) {
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(&t);
    }
    msg.replace('\n', " ")
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    let progress = Progress::new(cli.quiet);
    match cli.cmd {
        None => {
            table_cmd("minesweeper", &None, &None, false, progress)?;
            dagger_cmd(&None, &None, false, None, dagger::Halt::default(), false, None, progress)
        }
        Some(Cmd::Dagger { config, out, resume, threads, stop_after, fail_after, check, script }) => {
            let halt = dagger::Halt { stop_after, fail_after };
            dagger_cmd(&config, &out, resume, threads, halt, check, script, progress)
        }
        Some(Cmd::Table { env, config, out, check }) => table_cmd(&env, &config, &out, check, progress),
        Some(Cmd::Episode { agent, env, seed, trace, config }) => match env.as_str() {
            "minesweeper" => {
                let cfg = load(&config)?;
                episode::run(&cfg, &agent, seed, trace.as_deref(), progress)
            }
            "clutter" => {
                let cfg = load_clutter(&config)?;
                let t = clutter::trace(&cfg, &agent, seed)?;
                episode::emit(&t, trace.as_deref(), progress)
            }
            other => Err(UsageError(format!("episode --env {other}: no trace format for this env")).into()),
        },
        Some(Cmd::Play { config, record, episodes, script }) => {
            let cfg = load(&config)?;
            if episodes == 0 {
                return Err(UsageError("--episodes 0: play at least one episode".into()).into());
            }
            let r = match script {
                Some(s) => {
                    let mut input = human::Scripted::new(&s).map_err(UsageError)?;
                    human::session(&cfg, &mut input, episodes, record.as_deref(), |_, _| {})?
                }
                None => {
                    use std::io::IsTerminal;
                    if !std::io::stdin().is_terminal() || !std::io::stdout().is_terminal() {
                        return Err(UsageError(
                            "play: stdin and stdout must be a terminal (or give --script KEYS)".into(),
                        )
                        .into());
                    }
                    tui::play(&cfg, episodes, record.as_deref())?
                }
            };
            let recorded = match (&record, r.finished) {
                (Some(p), n) if n > 0 => format!("; appended to {}", p.display()),
                (Some(_), _) => "; nothing recorded (no episode finished)".into(),
                (None, _) => "; not recorded (no --record)".into(),
            };
            println!("played {} episodes to their end ({} solved){recorded}", r.finished, r.successes);
            Ok(())
        }
        Some(Cmd::Demos { out, format, config }) => {
            let cfg = load(&config)?;
            demos::run(&cfg, &out, format, progress)
        }
        Some(Cmd::Render { env, out, agent, seed, config }) if env == "minesweeper" => {
            let cfg = load(&config)?;
            render::run(&cfg, &agent, seed, &out, progress)
        }
        Some(Cmd::Render { env, out, agent, seed, config }) if env == "clutter" => {
            let cfg = load_clutter(&config)?;
            let agent = if agent == "info-gain" && config.is_none() { "oracle".to_string() } else { agent };
            let n = render_clutter::run(&cfg, &agent, seed, &out)?;
            println!(
                "wrote {}/clutter_step_000..{:03}.png and clutter.png (the last frame)",
                out.display(),
                n - 1
            );
            Ok(())
        }
        Some(Cmd::Render { env, .. }) => {
            Err(UsageError(format!("render --env {env}: no drawing for this env")).into())
        }
        Some(Cmd::Sweep { spec, out, workers, shard, shards, slurm, check }) => {
            sweep_cmd(&spec, &out, workers, shard.zip(shards), slurm, check, progress)
        }
        Some(Cmd::Report { dir, reps }) => {
            let o = report::run(&dir, reps)?;
            println!(
                "report of {} jobs: {}",
                o.jobs,
                o.files.iter().map(|f| format!("{}/{f}", dir.display())).collect::<Vec<_>>().join(", ")
            );
            Ok(())
        }
        Some(Cmd::Vision { config, confusion, out }) => {
            if confusion == Some(0) {
                return Err(UsageError("--confusion 0: give at least one scene".into()).into());
            }
            let cfg = load_clutter(&config)?;
            vision::run(&cfg, confusion, &out, &progress)
        }
        Some(Cmd::Optimal { config, out }) => {
            let cfg = load(&config)?;
            optimal::run(&cfg, &out, &progress).map(|_| ())
        }
        Some(Cmd::Bench { quick, no_table, no_dagger, only }) => match only.as_deref() {
            Some("clutter") => bench::clutter_bench(quick, !no_table),
            Some("scale") => bench::scale_bench(quick, !no_table, &progress),
            Some("svm") => bench::svm_bench(quick),
            Some(_) => bench::optimal_bench(quick),
            None => bench::run(quick, !no_table, !no_dagger, progress),
        },
    }
}

fn load_clutter(config: &Option<PathBuf>) -> Result<clutter::ClutterRunConfig, UsageError> {
    match config {
        None => Ok(clutter::ClutterRunConfig::default_config()),
        Some(p) => clutter::ClutterRunConfig::load(p).map_err(|e| UsageError(e.0)),
    }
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
    let job = tasks::env_entry(env)?.load_table(config.as_deref())?;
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
    outdir::write_run(&dir, "table", |d| Ok(table::write(&result, d)?))?;
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{}", table::terminal(&result, std::io::stdout().is_terminal()))?;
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

#[allow(clippy::too_many_arguments)]
fn dagger_cmd(
    config: &Option<PathBuf>,
    out: &Option<PathBuf>,
    resume: bool,
    threads: Option<usize>,
    halt: dagger::Halt,
    check: bool,
    script: Option<String>,
    progress: Progress,
) -> anyhow::Result<()> {
    let cfg = match config {
        None => dagger::DaggerConfig::default_config(),
        Some(p) => dagger::DaggerConfig::load(p).map_err(|e| UsageError(e.0))?,
    };
    if threads == Some(0) {
        return Err(UsageError("--threads 0: give at least 1".into()).into());
    }
    let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let dir = out.clone().unwrap_or_else(|| Path::new("runs/out").join(&cfg.name));
    outdir::check_replaceable(&dir)?;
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
    let human = cfg.expert == dagger::config::HUMAN;
    let person = match (human, script) {
        (false, Some(_)) => {
            return Err(UsageError(format!(
                "--script: the keys of a person, but expert = {:?} is a program (set expert = \"human\")",
                cfg.expert
            ))
            .into())
        }
        (false, None) => None,
        (true, Some(s)) => Some(human::share(human::Scripted::new(&s).map_err(UsageError)?)),
        (true, None) => {
            use std::io::IsTerminal;
            if !std::io::stdin().is_terminal() || !std::io::stdout().is_terminal() {
                return Err(UsageError(
                    "expert = \"human\": stdin and stdout must be a terminal (or give --script KEYS)".into(),
                )
                .into());
            }
            Some(human::share(tui::TerminalPerson::new(cfg.board.rows, cfg.board.cols)?))
        }
    };
    // The terminal is the person's while they answer: no progress bars on
    // it, and one job at a time.
    let progress = if human { Progress::new(true) } else { progress };
    let threads = if human { 1 } else { threads };
    let opts = dagger::Options { out: dir, resume, threads, halt, person };
    let t0 = std::time::Instant::now();
    let o = dagger::run(&cfg, &opts, &progress)?;
    // Leave the terminal (the person's screen) before printing.
    drop(opts);
    let mut stdout = std::io::stdout().lock();
    if o.already_finished {
        writeln!(
            stdout,
            "the run in {} is finished and made by this config: nothing to resume",
            o.dir.display()
        )?;
    } else if o.stopped && human {
        writeln!(
            stdout,
            "the person quit: the finished rounds are checkpointed in {}.partial; continue with --resume --out {}",
            o.dir.display(),
            o.dir.display()
        )?;
    } else if o.stopped {
        writeln!(
            stdout,
            "stopped after round {}; continue with --resume --out {}",
            halt.stop_after.unwrap_or(0),
            o.dir.display()
        )?;
    } else {
        write!(stdout, "{}", dagger::summary_text(&o))?;
        writeln!(stdout, "dagger: {:.1}s on {threads} threads", t0.elapsed().as_secs_f64())?;
    }
    Ok(())
}

fn sweep_cmd(
    spec: &Path,
    out: &Option<PathBuf>,
    workers: Option<usize>,
    shard: Option<(usize, usize)>,
    slurm: bool,
    check: bool,
    progress: Progress,
) -> anyhow::Result<()> {
    let sw = sweep::Sweep::load(spec)?;
    if let Some((i, n)) = shard {
        if n == 0 || i >= n {
            return Err(UsageError(format!("--shard {i} --shards {n}: need 0 <= shard < shards")).into());
        }
    }
    if workers == Some(0) {
        return Err(UsageError("--workers 0: give at least 1".into()).into());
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
        return slurm_submit(&sw, spec, &dir);
    }
    let workers = workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let t0 = std::time::Instant::now();
    let o = sweep::run(&sw, &sweep::SweepOptions { out: dir.clone(), workers, shard }, &progress)?;
    println!(
        "sweep {}: ran {} jobs, {} already finished ({} of {} jobs in this {}), {:.1}s on {workers} workers; \
         next: hypodagger report {}",
        sw.spec.name,
        o.ran,
        o.skipped,
        o.mine,
        o.total,
        if shard.is_some() { "shard" } else { "sweep" },
        t0.elapsed().as_secs_f64(),
        dir.display()
    );
    Ok(())
}

/// Write the sbatch script of a sweep and submit it if sbatch is on PATH.
fn slurm_submit(sw: &sweep::Sweep, spec: &Path, dir: &Path) -> anyhow::Result<()> {
    let abs = |p: &Path| std::path::absolute(p).map_err(|e| UsageError(format!("{}: {e}", p.display())));
    let (spec_abs, dir_abs) = (abs(spec)?, abs(dir)?);
    let exe = std::env::current_exe()?;
    let shards = sw.spec.slurm.tasks.unwrap_or(sw.jobs.len()).min(sw.jobs.len()).max(1);
    let script = sweep::sbatch_script(sw, &spec_abs, &dir_abs, &exe, shards);
    // The folder records the sweep before any array task starts.
    hypodagger::io::write_atomic(&dir.join("sweep.toml"), sw.spec_text.as_bytes())?;
    hypodagger::io::write_atomic(&dir.join("jobs.json"), sw.jobs_json().as_bytes())?;
    std::fs::create_dir_all(dir.join("slurm"))?;
    let path = dir.join("sweep.sbatch");
    hypodagger::io::write_atomic(&path, script.as_bytes())?;
    let has_sbatch = std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join("sbatch").is_file()));
    if !has_sbatch {
        println!(
            "wrote {} ({} array tasks); submit it with: sbatch {}",
            path.display(),
            shards,
            path.display()
        );
        return Ok(());
    }
    let o = std::process::Command::new("sbatch").arg("--parsable").arg(&path).output()?;
    if !o.status.success() {
        anyhow::bail!("sbatch {}: {}", path.display(), String::from_utf8_lossy(&o.stderr).trim());
    }
    let id = String::from_utf8_lossy(&o.stdout).trim().to_string();
    println!(
        "submitted job array {id} ({shards} tasks) from {}; when it is done: hypodagger report {}",
        path.display(),
        dir.display()
    );
    Ok(())
}
