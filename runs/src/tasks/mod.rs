//! What an environment contributes to an experiment: its env, its experts
//! and its evaluation and validation protocols, behind one trait. The DAgger
//! loop ([`crate::dagger`]) is generic over it; one file per env.

mod clutter;
mod minesweeper;

pub use clutter::{ClutterProtocol, ClutterTask};
pub use minesweeper::MineTask;

use hypodagger::dagger::Protocol;
use hypodagger::{Env, Expert, LocalActionSpace};

/// What the loop needs from an environment: the env itself, experts, and
/// the evaluation and validation protocols. One implementation per env.
pub trait Task: Sync {
    type E: Env;
    type Space: LocalActionSpace<<Self::E as Env>::State, Action = <Self::E as Env>::Action> + Clone + Sync;
    fn make_env(&self) -> anyhow::Result<Self::E>;
    fn make_expert(&self, env: &Self::E, seed: u64) -> Box<dyn Expert<Self::E> + Send>;
    /// The evaluation and the validation protocol.
    fn protocols(&self, env: &mut Self::E) -> anyhow::Result<Protocols<Self::E>>;
}

/// The evaluation and the validation protocol of a task.
pub type Protocols<E> = (Proto<E>, Proto<E>);

/// A protocol shared by the worker threads.
pub type Proto<E> = Box<dyn Protocol<E> + Sync>;
