//! # hypodagger-experts
//!
//! Demonstrators that can be queried in any state the learner visits (DAgger
//! needs this). Each declares whether it reads the hidden truth
//! ([`hypodagger::Expert::reads_truth`]).
//!
//! * [`minesweeper::InfoGain`] (belief only): opens the safe neighbour whose
//!   revealed number has the highest entropy over the hypothesis set.
//! * [`minesweeper::Oracle`] (clairvoyant): never opens a mine; opens the
//!   neighbour whose true number eliminates the most hypotheses.
//! * [`minesweeper::Heuristic`]: the paper's heuristic player HP.
//! * [`optimal::Optimal`] (belief only): the exact optimum of
//!   `E[actions] + F · P(mine)` with local moves, by memoised search.

pub mod clutter;
pub mod minesweeper;
pub mod optimal;
