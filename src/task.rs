//! What an environment contributes to an experiment — its env, its experts
//! and its evaluation and validation protocols — behind one trait. The
//! DAgger engine of the `hypodagger` binary is generic over it; each env's
//! implementation lives above the crates it needs (`runs/src/tasks/`, one
//! file per env), so adding an env adds one implementation.

use crate::dagger::Protocol;
use crate::env::{Env, EnvError};
use crate::local::LocalActionSpace;
use crate::policy::Expert;

/// The evaluation (test) and the validation protocol of a task.
pub type Protocols<E> = (Proto<E>, Proto<E>);

/// A protocol shared by worker threads.
pub type Proto<E> = Box<dyn Protocol<E> + Sync>;

/// An env's side of an experiment.
pub trait Task: Sync {
    type E: Env;
    /// The env's action space with its features, for the decoders.
    type Space: LocalActionSpace<<Self::E as Env>::State, Action = <Self::E as Env>::Action> + Clone + Sync;
    /// A fresh env. Training episodes (`reset(seed)`) must never be a
    /// protocol's trials: the env reserves them, or they are disjoint by
    /// construction.
    fn make_env(&self) -> Result<Self::E, EnvError>;
    /// The configured expert, seeded.
    fn make_expert(&self, env: &Self::E, seed: u64) -> Box<dyn Expert<Self::E> + Send>;
    /// The test and the validation protocol, disjoint.
    fn protocols(&self, env: &mut Self::E) -> Result<Protocols<Self::E>, EnvError>;
}
