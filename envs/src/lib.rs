//! # hypodagger-envs
//!
//! Environments for hypodagger. Each implements the core [`hypodagger::Env`]
//! trait, keeps its hidden truth to itself, maintains the agent's exact
//! hypothesis set, and implements [`hypodagger::LocalActionSpace`] so the
//! paper's decoders (MC, BE, B8) run on it unchanged.
//!
//! * [`minesweeper`]: the paper's modified minesweeper, where the mines form
//!   one hidden structure (default an H) and the agent must find its pose.

pub mod clutter;
pub mod minesweeper;
