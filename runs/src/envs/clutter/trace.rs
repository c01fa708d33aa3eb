//! `hypodagger episode --env clutter`: one episode as JSON lines (a header
//! with the table, the objects and the target, one line per action, the
//! outcome).

use super::config::ClutterRunConfig;
use super::task::ClutterTable;
use crate::engine::agents;
use hypodagger::rollout::run_episode;
use hypodagger::{Decision, Env, HypothesisSet, Outcome};
use hypodagger_envs::clutter::Clutter;
use serde_json::json;

/// A clutter agent.
pub type Agent = agents::Agent<Clutter>;

/// Any clutter agent by name, trained on the config's demonstrations if learned.
pub fn agent_by_name(cfg: &ClutterRunConfig, name: &str) -> anyhow::Result<Agent> {
    agents::by_name(&ClutterTable(cfg), name)
}

/// One clutter episode as JSON lines.
pub fn trace(cfg: &ClutterRunConfig, name: &str, seed: u64) -> anyhow::Result<String> {
    let mut a = agent_by_name(cfg, name)?;
    let mut env = cfg.env();
    env.try_reset_with(seed, seed)?;
    let mut out = String::new();
    let t = env.truth();
    let target = t.snapshot.objects[t.snapshot.target];
    let header = json!({
        "type": "header", "env": "clutter", "agent": a.name(), "seed": seed,
        "table": cfg.clutter.scene.table,
        "objects": t.snapshot.objects.iter().map(|o| env.db.models[o.model].name.clone()).collect::<Vec<_>>(),
        "target": { "x": target.translation[0], "z": target.translation[2], "yaw": target.yaw() },
        "detections": env.state().percept.detections.len(),
        "hypotheses": env.state().hypotheses.len(),
        "target_visible_points": t.target_pixels,
    });
    out.push_str(&header.to_string());
    out.push('\n');
    let mut acts: Vec<serde_json::Value> = Vec::new();
    let mut after: Vec<serde_json::Value> = Vec::new();
    let r = run_episode(
        &mut env,
        |e| {
            let d = a.act(e);
            if let Decision::Act(act) = d {
                let det = &e.state().percept.detections[act.detection];
                acts.push(json!({
                    "type": "action", "step": acts.len() + 1, "primitive": act.primitive.name(),
                    "arm": if act.arm == 0 { "right" } else { "left" },
                    "detection": act.detection, "object_class": e.class_name(&e.state().percept, act.detection), "at": [det.x, det.z],
                    "feasible": e.infeasible(&act).is_none(), "feasible_actions": e.state().feasible.len(),
                }));
            }
            d
        },
        |e, _, _| {
            let t = e.truth();
            let retrieval = e.last_retrieval().map(|x| json!({ "object": x.object, "grasp": x.grasp }));
            let singulation = e.last_singulation().map(|x| x.primitive.name());
            after.push(json!({ "moved_object": e.last_executed().and_then(|x| x.object),
                               "grasp": e.last_executed().and_then(|x| x.grasp), "retrieval": retrieval, "singulation": singulation,
                               "hypotheses": e.state().hypotheses.len(),
                               "target_visible_points": t.target_pixels, "recognised": e.state().hypotheses.recognised,
                               "fell": t.fallen }));
        },
    )?;
    for (mut x, y) in acts.into_iter().zip(after) {
        let o = x.as_object_mut().expect("object");
        for (k, v) in y.as_object().expect("object") {
            o.insert(k.clone(), v.clone());
        }
        out.push_str(&x.to_string());
        out.push('\n');
    }
    let mut merged = out;
    let (result, reason) = match r.outcome {
        Outcome::Success => ("success", None),
        Outcome::Failure(f) => ("failure", Some(f.as_str())),
    };
    merged.push_str(
        &json!({ "type": "outcome", "result": result, "reason": reason, "actions": r.actions }).to_string(),
    );
    merged.push('\n');
    Ok(merged)
}
