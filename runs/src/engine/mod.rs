//! The engines every env runs through. They know no env: an env comes in as
//! a [`hypodagger::task::Task`] (the DAgger loop's side) or a
//! [`hypodagger::task::TableTask`] (the table's), and nothing here imports
//! `crate::envs` (a test reads the imports).
//!
//! | module | what |
//! |---|---|
//! | [`table`] | train, play and tabulate a [`hypodagger::task::TableTask`]; its files |
//! | [`agents`] | demonstrations, fitted players and agents of any table task |
//! | [`dagger`] | the DAgger loop over learners and seeds against BC, checkpoints, curves |
//! | [`entry`] | what an env gives the commands ([`entry::EnvEntry`]), the paper's decoders |
//! | [`config`] | one-line TOML errors and the evaluation protocol |
//! | [`outdir`] | output folders replaced only by runs that succeed |
//! | [`plot`], [`canvas`] | figures (SVG, PNG with a bundled font) |
//! | [`progress`] | progress bars and warnings |
//! | [`interrupt`] | a request to stop (Ctrl-C from Python) at the next safe point |

pub mod agents;
pub mod canvas;
pub mod config;
pub mod dagger;
pub mod entry;
pub mod interrupt;
pub mod outdir;
pub mod plot;
pub mod progress;
pub mod table;
