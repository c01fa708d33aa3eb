use hypodagger::policy::query;
use hypodagger::{Decision, Env};
use hypodagger_envs::clutter::{Clutter, ClutterConfig};

#[test]
#[ignore]
fn probe() {
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    for name in ["oracle", "heuristic", "info-gain"] {
        let mut ex = hypodagger_experts::clutter::by_name(name, &env).unwrap();
        let t = std::time::Instant::now();
        let (mut wins, mut acts, mut reasons) = (0, 0, std::collections::BTreeMap::new());
        for seed in 0..30 {
            env.try_reset(seed).unwrap();
            while env.outcome().is_none() {
                match query(ex.as_mut(), &env) {
                    Decision::Act(a) => {
                        env.step(a).unwrap();
                    }
                    Decision::NoAction => break,
                }
            }
            match env.outcome() {
                Some(hypodagger::Outcome::Success) => {
                    wins += 1;
                    acts += env.actions_taken();
                }
                o => *reasons.entry(format!("{o:?}")).or_insert(0) += 1,
            }
        }
        eprintln!(
            "{name}: {wins}/30, mean actions {:.2}, {:?}, {:?}",
            acts as f64 / wins.max(1) as f64,
            reasons,
            t.elapsed()
        );
    }
}

#[test]
#[ignore]
fn trace_heuristic() {
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    let mut ex = hypodagger_experts::clutter::by_name("heuristic", &env).unwrap();
    for seed in 0..3 {
        env.try_reset(seed).unwrap();
        let s = env.truth();
        eprintln!("seed {seed}: objects {}", s.snapshot.objects.len());
        while env.outcome().is_none() {
            let Decision::Act(a) = query(ex.as_mut(), &env) else { break };
            let d = env.state().percept.detections[a.detection].clone();
            env.step(a).unwrap();
            let t = env.truth();
            let disc = t.snapshot.objects.iter().filter(|o| o.discarded).count();
            eprintln!("  {} det {} {} at ({:.2},{:.2}) ext {:?} -> exec {:?}, discarded {disc}, target px {}, dets {} recognised {:?} fallen {:?}",
                a.primitive.name(), a.detection, d.class_name, d.x, d.z, d.extent, env.last_executed(), t.target_pixels,
                env.state().percept.detections.len(), env.state().percept.target, t.fallen);
        }
    }
}

#[test]
#[ignore]
fn trace_oracle_failures() {
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    let mut ex = hypodagger_experts::clutter::by_name("oracle", &env).unwrap();
    for seed in 0..30 {
        env.try_reset(seed).unwrap();
        let mut log = Vec::new();
        while env.outcome().is_none() {
            let Decision::Act(a) = query(ex.as_mut(), &env) else { break };
            let d = env.state().percept.detections[a.detection].clone();
            env.step(a).unwrap();
            let t = env.truth();
            let tt = t.snapshot.objects[t.snapshot.target];
            log.push(format!(
                "  {} {} at ({:.2},{:.2}) -> exec {:?}, target px {} at ({:.2},{:.2},{:.3}) dets {}",
                a.primitive.name(),
                d.class_name,
                d.x,
                d.z,
                env.last_executed().and_then(|e| e.object),
                t.target_pixels,
                tt.translation[0],
                tt.translation[2],
                tt.translation[1],
                env.state()
                    .percept
                    .detections
                    .iter()
                    .map(|d| format!("{}:{}", d.class_name, d.points))
                    .collect::<Vec<_>>()
                    .join(",")
            ));
        }
        if env.outcome() != Some(hypodagger::Outcome::Success) {
            eprintln!("seed {seed}: {:?}", env.outcome());
            for l in log.iter().take(3) {
                eprintln!("{l}");
            }
        }
    }
}
