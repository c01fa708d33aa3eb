//! The integration tests of the core crate, one binary: the DAgger loop
//! driven with real envs, experts and learners (no command line), and the
//! documentation's links.

mod dagger_core;
mod docs;
