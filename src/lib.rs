//! # hypodagger — core
//!
//! Imitation learning of search policies under partial observability, after
//! Sankaran, Bohg, Ratliff & Schaal, *Policy Learning with Hypothesis based
//! Local Action Selection*.
//!
//! The agent never models dynamics. A perception step folds observations into
//! a **hypothesis set** (every target pose consistent with what has been seen),
//! features are computed on the set projected onto a grid (an inverse distance
//! transform) and read *locally*, and a discriminative classifier maps those
//! features to the next action.
//!
//! This crate holds only the shared machinery; it knows no concrete
//! environment or learner:
//!
//! | module | what |
//! |---|---|
//! | [`env`] | the Gymnasium-shaped [`Env`] trait, [`Step`], [`Outcome`] |
//! | [`hypothesis`] | the [`HypothesisSet`] trait (counts, coverage, probabilities) |
//! | [`grid`] | a dense row-major [`Grid`] and cell arithmetic |
//! | [`check`] | checks of config values and resource bounds, with messages naming the field |
//! | [`dagger`] | the DAgger loop: β schedules, roll-in, relabelling, aggregation, refit, evaluation |
//! | [`edt`] | exact Euclidean distance transform (Felzenszwalb–Huttenlocher) and the inverse distance map |
//! | [`features`] | local k x k templates read from feature maps |
//! | [`local`] | [`LocalActionSpace`]: how an env offers actions and features to the paper's decoders |
//! | [`learn`] | [`Dataset`], [`Learner`], [`Model`] (linfa-style: hyper-parameters fit data, return a model) |
//! | [`policy`] | [`Policy`], [`Expert`] |
//! | [`rollout`] | [`rollout::run_episode`]: one episode, policy or expert in control |
//! | [`stats`] | means and confidence intervals |
//! | [`io`] | atomic file writes |
//! | [`task`] | [`task::Task`]: what an env contributes to an experiment (env, experts, protocols) |
//! | [`seed`] | deterministic derivation of seeds from one base seed |

pub mod check;
pub mod dagger;
pub mod edt;
pub mod env;
pub mod features;
pub mod grid;
pub mod hypothesis;
pub mod io;
pub mod learn;
pub mod local;
pub mod policy;
pub mod rollout;
pub mod seed;
pub mod stats;
pub mod task;

pub use env::{Env, EnvError, FailureReason, Outcome, Step};
pub use grid::Grid;
pub use hypothesis::{HypothesisSet, Observe};
pub use learn::{Dataset, LearnError, Learner, Model};
pub use local::{LocalActionSpace, Scope};
pub use policy::{Decision, Expert, Policy};
