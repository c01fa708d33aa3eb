use super::camera::{Camera, CameraConfig};
use super::objects::ObjectDb;
use super::scene::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

#[test]
fn layouts_settle_on_the_table_and_hide_the_target() {
    let db = ObjectDb::default_db();
    let cfg = SceneConfig::default();
    let cam = Camera::new(CameraConfig::default()).unwrap();
    let target = db.index_of("keys").unwrap();
    let clutter: Vec<usize> = (0..db.models.len()).filter(|&i| i != target).collect();
    let mut hidden = 0;
    for seed in 0..10 {
        let mut rng = StdRng::seed_from_u64(seed);
        let Some(snap) = draw_layout(&db, &cfg, target, &clutter, Some((0.4, -0.3)), &mut rng) else {
            continue;
        };
        let mut w = World::build(&db, &snap, cfg.table, &PhysicsConfig::default());
        let steps = w.settle(480);
        let s = w.snapshot(&snap);
        for o in &s.objects {
            assert!(o.translation[1] > 0.0, "{o:?}");
        }
        let img = cam.render(&w);
        let t = img.hit.iter().filter(|&&h| h == 0).count();
        let finite = img.depth.iter().filter(|d| d.is_finite()).count();
        eprintln!("seed {seed}: settled in {steps}, target px {t}, finite {finite}");
        hidden += usize::from(t == 0);
    }
    assert!(hidden >= 3, "{hidden}");
}

#[test]
fn smoke_episode() {
    use super::env::*;
    use hypodagger::{Env, HypothesisSet};
    let t = std::time::Instant::now();
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    eprintln!("new: {:?}", t.elapsed());
    for seed in 0..3 {
        let t = std::time::Instant::now();
        env.try_reset(seed).unwrap();
        let s = env.state();
        eprintln!(
            "seed {seed}: reset {:?}, {} detections {:?}, |H| = {}, true pose in H: {:?}, feasible {}",
            t.elapsed(),
            s.percept.detections.len(),
            s.percept.detections.iter().map(|d| d.class_name.clone()).collect::<Vec<_>>(),
            s.hypotheses.len(),
            env.true_pose().map(|p| s.hypotheses.contains(p)),
            s.feasible.len()
        );
        let mut k = 0;
        while env.outcome().is_none() {
            let a = env.state().feasible[(k * 7) % env.state().feasible.len()];
            let t = std::time::Instant::now();
            env.step(a).unwrap();
            k += 1;
            eprintln!(
                "  {} {:?} -> |H| {} target px {} took {:?} outcome {:?}",
                a.primitive.name(),
                a.detection,
                env.state().hypotheses.len(),
                env.truth().target_pixels,
                t.elapsed(),
                env.outcome()
            );
        }
    }
}

#[test]
fn a_push_moves_a_box() {
    use super::robot::*;
    let db = ObjectDb::default_db();
    let m = db.index_of("tea-box").unwrap();
    let h = db.models[m].height();
    let snap = Snapshot {
        objects: vec![ObjState {
            model: m,
            translation: [0.4, h / 2.0, 0.3],
            rotation: Quat::IDENTITY.to_array(),
            discarded: false,
        }],
        target: 0,
    };
    let mut w = World::build(&db, &snap, [0.8, 0.6], &PhysicsConfig::default());
    w.settle(200);
    let before = w.snapshot(&snap).objects[0].translation;
    let e = push(
        &mut w,
        Stroke { x: 0.4, z: 0.3, y: 0.04, dir: (1.0, 0.0), start_back: 0.1, length: 0.26 },
        &RobotConfig::default(),
    );
    w.settle(300);
    let after = w.snapshot(&snap).objects[0].translation;
    eprintln!("{before:?} -> {after:?} {e:?}");
    assert!(after[0] - before[0] > 0.05, "{before:?} -> {after:?}");
}
