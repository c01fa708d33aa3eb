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
//! Exit codes: 0 success, 2 bad input (config, argument, file), 130 a person
//! quit or a stop was requested ([`engine::interrupt`]), 1 anything else.

use std::ffi::OsString;

pub mod bench;
pub mod cli;
pub mod engine;
pub mod envs;
pub mod report;
pub mod sweep;

/// Bad input: reported with exit code 2.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// A person ended an unfinished run: what they did is kept, and the
/// message (where it is, how to continue) was printed; exit code 130, as
/// for an interrupt.
#[derive(Debug)]
pub struct PersonQuit;

impl std::fmt::Display for PersonQuit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the person quit")
    }
}

impl std::error::Error for PersonQuit {}

/// Run the command line `args` (the first is the program name); returns the
/// exit code. Everything the binary does goes through here.
pub fn run<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    match run_command(args) {
        Ok(()) => 0,
        Err(e) if e.is::<PersonQuit>() || e.chain().any(|c| c.is::<engine::interrupt::Interrupted>()) => {
            if !e.is::<PersonQuit>() {
                eprintln!("{}", one_message(&e));
            }
            130
        }
        Err(e) => {
            eprintln!("error: {}", one_message(&e));
            if is_bad_input(&e) {
                2
            } else {
                1
            }
        }
    }
}

/// Run the command line `args` in this process (the Python package's way
/// in): `--help` and `--version` print and succeed; a bad argument is a
/// [`UsageError`] with clap's message on one line.
pub fn run_command<I, T>(args: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match cli::parse(args) {
        Ok(c) => c,
        Err(e) if e.use_stderr() => {
            let line = clap_one_line(&e.render().to_string());
            return Err(UsageError(line.strip_prefix("error: ").unwrap_or(&line).to_string()).into());
        }
        Err(e) => {
            // --help and --version.
            let _ = e.print();
            return Ok(());
        }
    };
    cli::dispatch(cli)
}

/// Whether an error is bad input (exit code 2): ours, and an env's setting
/// that fails when used (a protocol scene no layout can be drawn for, say).
pub fn is_bad_input(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<UsageError>()
            || matches!(c.downcast_ref::<hypodagger::EnvError>(), Some(hypodagger::EnvError::Config(_)))
    })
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

/// A clap error as one line: its message without the usage and the hint.
fn clap_one_line(rendered: &str) -> String {
    rendered
        .lines()
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}
