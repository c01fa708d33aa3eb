//! The clutter task.

use super::{Protocols, Task};
use crate::config::ProtocolConfig;
use crate::dagger::DaggerConfig;
use hypodagger::dagger::Protocol;
use hypodagger::seed::derive;
use hypodagger::{EnvError, Expert};
use hypodagger_envs::clutter::actions::ClutterActions;
use hypodagger_envs::clutter::Clutter;

/// A clutter scene: (placement seed, layout seed).
pub type Scene = (u64, u64);

/// Clutter scenes as a protocol.
pub struct ClutterProtocol(pub Vec<Scene>);

impl Protocol<Clutter> for ClutterProtocol {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn start(&self, env: &mut Clutter, i: usize) {
        let (p, l) = self.0[i];
        env.try_reset_with(p, l).expect("protocol scenes are checked when the protocol is made");
    }
}

/// The clutter task of a DAgger config.
pub struct ClutterTask<'a>(pub &'a DaggerConfig);

impl Task for ClutterTask<'_> {
    type E = Clutter;
    type Space = ClutterActions;
    fn make_env(&self) -> Result<Clutter, EnvError> {
        Clutter::new(self.0.clutter.env.clone())
    }
    fn make_expert(&self, env: &Clutter, _seed: u64) -> Box<dyn Expert<Clutter> + Send> {
        hypodagger_experts::clutter::by_name(&self.0.expert, env).expect("validated expert")
    }
    fn protocols(&self, env: &mut Clutter) -> Result<Protocols<Clutter>, EnvError> {
        let (test, validation) = self.pairs();
        for &(p, l) in test.iter().chain(&validation) {
            env.try_reset_with(p, l)?;
        }
        Ok((Box::new(ClutterProtocol(test)), Box::new(ClutterProtocol(validation))))
    }
}

impl ClutterTask<'_> {
    /// The (placement, layout) seed pairs of the test and validation
    /// protocols. Training and roll-in scenes are `reset(s)`, the pair
    /// (s, s); protocol pairs have distinct seeds from their own streams, so
    /// the splits are disjoint scenes (`tests/splits.rs` checks the pairs).
    pub fn pairs(&self) -> (Vec<Scene>, Vec<Scene>) {
        let c = self.0;
        let make = |stream: &str, p: &ProtocolConfig| -> Vec<Scene> {
            let mut v = Vec::new();
            for i in 0..p.poses {
                for j in 0..p.starts {
                    v.push((
                        derive(c.seed, &format!("{stream}-placement"), i as u64),
                        derive(c.seed, &format!("{stream}-layout"), j as u64),
                    ));
                }
            }
            v
        };
        (make("eval", &c.protocol), make("validation", &c.validation))
    }
}
