//! The minesweeper task.

use super::{Protocols, Task};
use crate::dagger::DaggerConfig;
use crate::mine::{self, MineProtocol};
use hypodagger::{EnvError, Expert};
use hypodagger_envs::minesweeper::{MineActions, Minesweeper};
use hypodagger_experts::minesweeper as experts;

/// The minesweeper task of a DAgger config.
pub struct MineTask<'a>(pub &'a DaggerConfig);

impl Task for MineTask<'_> {
    type E = Minesweeper;
    type Space = MineActions;
    /// The env with both protocols' (pose, start) pairs reserved, so every
    /// roll-in and held-out episode is disjoint from them.
    fn make_env(&self) -> Result<Minesweeper, EnvError> {
        let mut env = Minesweeper::new(self.0.board.clone())?;
        let (test, validation) = self.trials(&env);
        env.reserve(test.iter().chain(&validation).map(|t| (t.pose_id, t.start)))?;
        Ok(env)
    }
    fn make_expert(&self, _env: &Minesweeper, seed: u64) -> Box<dyn Expert<Minesweeper> + Send> {
        experts::by_name(&self.0.expert, seed).expect("validated expert")
    }
    fn protocols(&self, env: &mut Minesweeper) -> Result<Protocols<Minesweeper>, EnvError> {
        let (test, validation) = self.trials(env);
        Ok((Box::new(MineProtocol(test)), Box::new(MineProtocol(validation))))
    }
}

impl MineTask<'_> {
    /// The test trials, and the validation trials drawn disjoint from them.
    pub fn trials(&self, env: &Minesweeper) -> (Vec<mine::TrialSpec>, Vec<mine::TrialSpec>) {
        let c = self.0;
        let test =
            mine::trials(env, c.seed, c.protocol.poses, c.protocol.starts, "eval", &Default::default());
        let taken = test.iter().map(|t| (t.pose_id, t.start)).collect();
        let validation =
            mine::trials(env, c.seed, c.validation.poses, c.validation.starts, "validation", &taken);
        (test, validation)
    }
}
