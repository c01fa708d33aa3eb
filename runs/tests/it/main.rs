//! The integration tests of `hypodagger-runs`, one binary (as ripgrep's):
//! the command line through the built binary (`*_cli`, `bad_input`,
//! `play_pty`, `slurm`) and whole jobs through `hypodagger_runs::run` in
//! this process. `util` holds what they share.

mod agents;
mod bad_input;
mod cli;
mod clutter;
mod clutter_cli;
mod dagger;
mod dagger_cli;
mod human;
mod optimal_cli;
mod play_pty;
mod python;
mod shape;
mod slurm;
mod splits;
mod sweep_cli;
mod table;
mod transfer;
mod util;
