use super::camera::{Camera, CameraConfig};
use super::env::{Clutter, ClutterConfig};
use super::objects::ObjectDb;
use super::scene::*;
use hypodagger::{Env, HypothesisSet};
use proptest::prelude::*;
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
        let (mut trng, mut rng) = (StdRng::seed_from_u64(seed + 1000), StdRng::seed_from_u64(seed));
        let Some(snap) = draw_layout(&db, &cfg, target, &clutter, Some((0.4, -0.3)), &mut trng, &mut rng)
        else {
            continue;
        };
        let mut w = World::build(&db, &snap, cfg.table, &PhysicsConfig::default());
        w.settle(480);
        let s = w.snapshot(&snap);
        assert!(s.objects.iter().all(|o| o.translation[1] > 0.0), "{s:?}");
        let r = cam.render(&w, seed);
        hidden += usize::from(r.hit.iter().all(|&h| h != 0));
        let finite = r.image.depth.iter().filter(|d| d.is_finite()).count();
        assert!(finite > r.image.depth.len() / 2, "the camera sees the table");
    }
    assert!(hidden >= 1, "the occluder hides the target in some layouts: {hidden}");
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
    push(
        &mut w,
        Stroke { x: 0.4, z: 0.3, y: 0.04, dir: (1.0, 0.0), start_back: 0.1, length: 0.26 },
        &RobotConfig::default(),
    );
    w.settle(300);
    let after = w.snapshot(&snap).objects[0].translation;
    assert!(after[0] - before[0] > 0.05, "{before:?} -> {after:?}");
    assert!((after[2] - before[2]).abs() < 0.02 && after[1] > 0.0);
}

#[test]
fn bad_configs_are_named() {
    let err = |f: fn(&mut ClutterConfig)| {
        let mut c = ClutterConfig::default();
        f(&mut c);
        Clutter::new(c).err().expect("rejected").to_string()
    };
    assert!(err(|c| c.scene.table = [0.0, 0.6]).contains("clutter.scene.table"));
    assert!(err(|c| c.scene.table = [0.05, 0.05]).contains("does not fit on the 0.05 x 0.05 m table"));
    assert!(err(|c| c.scene.margin = 0.5).contains("clutter.scene.margin = 0.5"));
    assert!(err(|c| c.camera.position[1] = f32::NAN).contains("clutter.camera.position[1] = NaN"));
    assert!(err(|c| c.camera.width = 5000).contains("clutter.camera.width = 5000"));
    assert!(err(|c| c.belief.yaw_bins = 0).contains("clutter.belief.yaw_bins = 0"));
    assert!(err(|c| c.physics.settle_steps = 0).contains("clutter.physics.settle_steps = 0"));
    assert!(err(|c| c.scene.objects = 60).contains("do not fit"));
    assert!(err(|c| c.camera.look_at = [0.4, 2.0, -5.0]).contains("does not see"));
    assert!(err(|c| c.objects = Some(super::objects::DEFAULT_OBJECTS.replace("mass = 0.05", "mass = 0.0")))
        .contains("mass 0 must be positive"));
    assert!(err(|c| {
        c.scene.placement_tries = 1;
        c.scene.objects = 14;
    })
    .contains("no layout"));
}

/// Does the camera see the table beyond `p` (so the space at `p` is free)?
/// Judged from the ground-truth segmentation: the pixel of `p` shows the
/// table or floor, further away than `p`.
fn camera_sees_free(env: &Clutter, p: V3) -> bool {
    match env.camera.project(p) {
        None => false,
        Some((pix, dist)) => {
            let d = env.state().depth[pix];
            env.truth().hit[pix] == -1 && d.is_finite() && d > dist + 0.02
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10))]

    /// Over random scenes and random feasible actions: the true target pose
    /// (snapped to the grid) is in the set until an action moves the target;
    /// no pose the camera sees as free is in the set (its pixel shows the
    /// table beyond it, by the ground-truth segmentation); every object is
    /// on the table, discarded, or reported as fallen; nothing is NaN.
    #[test]
    fn belief_and_physics_invariants(seed in 0u64..1000, picks in proptest::collection::vec(any::<u16>(), 1..5)) {
        let mut env = Clutter::new(ClutterConfig::default()).unwrap();
        env.try_reset(seed).unwrap();
        let mut target_moved = false;
        let mut k = 0;
        loop {
            let s = env.state();
            let t = env.truth();
            for o in &t.snapshot.objects {
                prop_assert!(o.translation.iter().chain(&o.rotation).all(|v| v.is_finite()), "NaN in {o:?}");
            }
            prop_assert!(s.depth.iter().all(|d| !d.is_nan()));
            for (i, o) in t.snapshot.objects.iter().enumerate() {
                let on = o.translation[1] > -0.01 && o.translation[0] >= 0.0 && o.translation[2] >= 0.0
                    && o.translation[0] <= 0.8 && o.translation[2] <= 0.6;
                prop_assert!(on || o.discarded || t.fallen.contains(&i), "object {i} left the table unreported");
            }
            if !target_moved && !s.hypotheses.recognised {
                let p = env.true_pose().expect("the target is on the table");
                prop_assert!(s.hypotheses.contains(p), "true pose {p:?} dropped");
            }
            if !s.hypotheses.recognised {
                let g = &s.hypotheses.grid;
                for &id in s.hypotheses.alive() {
                    let (x, z, _) = g.centre(g.pose(id as usize));
                    let top = V3::new(x, g.size[2], z);
                    prop_assert!(!camera_sees_free(&env, top), "pose {:?} is in plain sight", g.pose(id as usize));
                }
            }
            if env.outcome().is_some() || k >= picks.len() {
                break;
            }
            let a = s.feasible[picks[k] as usize % s.feasible.len()];
            let before = t.snapshot.objects[t.snapshot.target].translation;
            env.step(a).unwrap();
            let after = env.truth().snapshot.objects[env.truth().snapshot.target].translation;
            let moved = (0..3).map(|i| (after[i] - before[i]).abs()).fold(0.0f32, f32::max) > 0.005;
            target_moved |= moved || env.truth().snapshot.objects[env.truth().snapshot.target].discarded;
            k += 1;
        }
    }
}

#[test]
fn same_seed_same_episode() {
    let run = || {
        let mut env = Clutter::new(ClutterConfig::default()).unwrap();
        env.try_reset(7).unwrap();
        let mut log = Vec::new();
        for i in 0..3 {
            if env.outcome().is_some() {
                break;
            }
            let a = env.state().feasible[i * 5 % env.state().feasible.len()];
            env.step(a).unwrap();
            log.push((env.truth().snapshot.clone(), env.state().hypotheses.len()));
        }
        log
    };
    assert_eq!(run(), run());
}
