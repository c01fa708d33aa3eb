//! The tasks of the envs ([`hypodagger::task::Task`]): one file per env.

mod clutter;
mod minesweeper;

pub use clutter::{ClutterProtocol, ClutterTask, Scene};
pub use hypodagger::task::{Proto, Protocols, Task};
pub use minesweeper::MineTask;
