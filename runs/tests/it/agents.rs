//! Every agent, learned or not, only takes legal actions in its own action
//! set: local agents (MC, B8, HP, the experts) a neighbour of the current
//! cell, BE an unopened cell anywhere.

use hypodagger::Env;
use hypodagger_runs::envs::minesweeper::config::RunConfig;
use hypodagger_runs::envs::minesweeper::task::Agent;
use proptest::prelude::*;
use std::sync::{Mutex, OnceLock};

fn agents() -> &'static Mutex<Vec<Agent>> {
    static A: OnceLock<Mutex<Vec<Agent>>> = OnceLock::new();
    A.get_or_init(|| {
        let cfg = RunConfig::default_config();
        let v = hypodagger_runs::envs::minesweeper::board::ALL_AGENT_NAMES
            .iter()
            .map(|n| hypodagger_runs::envs::minesweeper::task::agent_by_name(&cfg, n).unwrap())
            .collect();
        Mutex::new(v)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]
    #[test]
    fn agents_take_only_legal_actions(seed in any::<u64>()) {
        let cfg = RunConfig::default_config();
        let mut env = hypodagger_runs::envs::minesweeper::board::env(&cfg).unwrap();
        let mut agents = agents().lock().unwrap();
        for agent in agents.iter_mut() {
            let (pose_id, start) = env.draw(seed);
            env.reset_to(pose_id, start).unwrap();
            agent.reset(seed);
            let global = agent.action_set() == "global";
            while env.outcome().is_none() {
                let hypodagger::Decision::Act(a) = agent.act(&env) else { break };
                let s = env.state();
                if global {
                    prop_assert!(!s.is_open(a), "{} re-opened {a:?}", agent.name());
                } else {
                    prop_assert!(s.is_local(a), "{} left the neighbourhood: {a:?} from {:?}", agent.name(), s.current());
                }
                prop_assert!(env.step(a).is_ok());
            }
        }
    }
}

/// The table's learned agents score through a memo (`policies/src/memo.rs`);
/// playing them with the bare model, reloaded from its saved bytes, takes
/// exactly the same actions.
#[test]
fn memoised_agents_act_as_their_bare_models() {
    use hypodagger::{Decision, Model};
    let cfg = RunConfig::default_config();
    let task = hypodagger_runs::envs::minesweeper::task::MineTable(&cfg);
    let mut env = hypodagger_runs::envs::minesweeper::board::env(&cfg).unwrap();
    let mut agents = agents().lock().unwrap();
    for agent in agents.iter_mut().filter(|a| a.model().is_some()) {
        let bare: Box<dyn Model> =
            hypodagger_policies::load_model(&agent.model().unwrap().to_bytes().unwrap()).unwrap();
        let kind = hypodagger_policies::DecoderKind::parse(&agent.name()).unwrap();
        let decoding = task.decoding(kind);
        for seed in 0..30u64 {
            let (pose_id, start) = env.draw(seed);
            env.reset_to(pose_id, start).unwrap();
            agent.reset(seed);
            while env.outcome().is_none() {
                let mine = agent.act(&env);
                let theirs = decoding.decoder.decide(&decoding.space, bare.as_ref(), env.state());
                assert_eq!(mine, theirs, "{} seed {seed}", agent.name());
                let Decision::Act(a) = mine else { break };
                env.step(a).unwrap();
            }
        }
    }
}
