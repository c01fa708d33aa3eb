use super::camera::{Camera, CameraConfig};
use super::env::{Clutter, ClutterConfig};
use super::objects::ObjectDb;
use super::scene::*;
use hypodagger::{Env, HypothesisSet};
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

#[test]
fn heaps_start_apart_and_settle_leaning_lying_and_stacked() {
    let db = ObjectDb::default_db();
    let cfg = SceneConfig::default();
    let cam = Camera::new(CameraConfig::default()).unwrap();
    let target = db.index_of("keys").unwrap();
    let clutter: Vec<usize> = (0..db.models.len()).filter(|&i| i != target).collect();
    let (mut tilted, mut stacked, mut objects, mut hidden) = (0, 0, 0, 0);
    for seed in 0..12 {
        let (mut trng, mut rng) = (StdRng::seed_from_u64(seed + 1000), StdRng::seed_from_u64(seed));
        let snap =
            draw_layout(&db, &cfg, target, &clutter, &mut trng, &mut rng).expect("a heap always draws");
        let n = snap.objects.len() - 1;
        assert!((cfg.objects.lo()..=cfg.objects.hi()).contains(&n), "{n} clutter objects");
        assert_eq!(snap.objects[snap.target].model, target);
        // Dropped touching, not interpenetrating: shapes apart (where parry can measure the
        // pair) and above the table.
        use rapier3d::math::Pose;
        let pose = |o: &ObjState| Pose::from_parts(o.pos(), o.rot());
        for (i, a) in snap.objects.iter().enumerate() {
            let sa = db.models[a.model].shape();
            assert!(sa.compute_aabb(&pose(a)).mins.y >= 0.0, "seed {seed}: object {i} starts in the table");
            for b in &snap.objects[..i] {
                let sb = db.models[b.model].shape();
                if let Ok(d) = rapier3d::parry::query::distance(&pose(a), sa.as_ref(), &pose(b), sb.as_ref())
                {
                    assert!(d.distance > 0.0, "seed {seed}: objects interpenetrate ({})", d.distance);
                }
            }
        }
        let mut w = World::build(&db, &snap, cfg.table, &PhysicsConfig::default());
        w.settle(480);
        let s = w.snapshot(&snap);
        for (o, h) in s.objects.iter().zip(&w.bodies) {
            let up = o.rot() * V3::Y;
            tilted += usize::from(up.y.abs() < 0.87); // more than 30 degrees off upright (or upside down)
            let c = w.physics.bodies[h.unwrap()].colliders()[0];
            let aabb = w.physics.colliders[c].compute_aabb();
            stacked += usize::from(aabb.mins.y > 0.015); // resting on something, not on the table
            objects += 1;
        }
        hidden += usize::from(cam.render(&w, seed).hit.iter().all(|&h| h != s.target as i32));
    }
    // A heap of objects dropped at uniform orientations: many end lying or leaning, some on top of others.
    assert!(tilted * 4 >= objects, "{tilted} of {objects} tilted");
    assert!(stacked * 20 >= objects, "{stacked} of {objects} stacked");
    assert!(hidden >= 1, "no heap hid the target in 12 draws");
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

/// A test database: the default one plus a heavy slab.
fn db_with_slab() -> ObjectDb {
    let text = format!(
        "{}\n[[objects]]\nname = \"slab\"\nshape = \"box\"\nsize = [0.30, 0.20, 0.02]\nmass = 5.0\n",
        super::objects::DEFAULT_OBJECTS
    );
    ObjectDb::parse(&text).unwrap()
}

/// A tea box standing alone at (0.4, 0.3), and (if `pinned`) a 5 kg slab
/// lying across its top and a second box, covering its top from x = 0.37 on.
fn grasp_scene(db: &ObjectDb, pinned: bool) -> (World, Snapshot) {
    let tea = db.index_of("tea-box").unwrap();
    let up = |model: usize, x: f32, y: f32| ObjState {
        model,
        translation: [x, y, 0.3],
        rotation: Quat::IDENTITY.to_array(),
        discarded: false,
    };
    let mut objects = vec![up(tea, 0.4, 0.05)];
    if pinned {
        objects.push(up(tea, 0.64, 0.05));
        objects.push(up(db.index_of("slab").unwrap(), 0.52, 0.111));
    }
    let snap = Snapshot { objects, target: 0 };
    let mut w = World::build(db, &snap, [0.8, 0.6], &PhysicsConfig::default());
    w.settle(300);
    let snap = w.snapshot(&snap);
    (w, snap)
}

#[test]
fn a_grasp_lifts_a_free_box_and_fails_on_a_pinned_one() {
    use super::robot::*;
    let db = db_with_slab();
    let cfg = RobotConfig::default();
    // Free: the gripper closes across the box's long (x) axis and it comes away.
    let (mut w, _) = grasp_scene(&db, false);
    let e = pick(&mut w, 0.35, 0.3, 0.0, &cfg);
    assert_eq!((e.object, e.grasp), (Some(0), Some(Grasp::Held)), "{e:?}");
    assert!(w.bodies[0].is_none(), "a held object is discarded");
    // Pinned: the same grasp at the uncovered end, but the slab presses on the box with
    // about half its 49 N, more than two fingers at 10 N with friction below 1 can lift.
    let (mut w, snap) = grasp_scene(&db, true);
    let e = pick(&mut w, 0.35, 0.3, 0.0, &cfg);
    assert_eq!((e.object, e.grasp), (Some(0), Some(Grasp::Failed)), "{e:?}");
    w.settle(300);
    let after = w.snapshot(&snap);
    assert!(w.bodies[0].is_some() && after.objects[0].translation[1] < 0.06, "the box stays on the table");
    // A box too heavy for the grip slips out whole.
    let mut heavy = cfg.clone();
    heavy.grip_force = 0.3;
    let (mut w, _) = grasp_scene(&db, false);
    let e = pick(&mut w, 0.35, 0.3, 0.0, &heavy);
    assert_eq!(e.grasp, Some(Grasp::Failed), "0.3 N cannot hold 0.2 kg: {e:?}");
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
    assert!(err(|c| {
        c.scene.layout = Layout::Spread;
        c.scene.objects = Count::Exactly(60);
    })
    .contains("do not fit"));
    assert!(err(|c| c.scene.objects = Count::Range([9, 8])).contains("clutter.scene.objects = [9, 8]"));
    assert!(err(|c| c.scene.heap_radius = 0.0).contains("clutter.scene.heap_radius = 0"));
    assert!(err(|c| c.camera.look_at = [0.4, 2.0, -5.0]).contains("does not see"));
    assert!(err(|c| c.objects = Some(super::objects::DEFAULT_OBJECTS.replace("mass = 0.05", "mass = 0.0")))
        .contains("mass 0 must be positive"));
    assert!(err(|c| {
        c.scene.placement_tries = 1;
        c.scene.objects = Count::Exactly(14);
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

/// Whether the snapped true pose `p` was dropped only because a pixel is
/// coarser than the sample points: every sample point the camera sees past
/// (the belief's own test) projects to a pixel whose ray crosses the box's
/// top plane outside the real target (so it rightly saw past the target). The sample points lie inside the real
/// box for any pose `p` stands for (`PoseGrid::samples`), but a pixel (about
/// 1 cm at the table) need not pass through the point that projects into it,
/// so at a partly exposed edge it can see the table beside the target. Any
/// other drop — a seen-past ray that crosses the real box — is a bug.
/// Whether a body with rotation `q` (x, y, z, w) has its model's up axis
/// within 5 degrees of vertical. The hypotheses model the target lying flat
/// at some elevation and yaw; one standing on its side or leaning has no
/// pose in the grid (and its yaw is ill-defined), so the test does not ask
/// for it.
fn lies_flat(q: [f32; 4]) -> bool {
    1.0 - 2.0 * (q[0] * q[0] + q[2] * q[2]) > 5f32.to_radians().cos()
}

fn dropped_by_a_pixel(env: &Clutter, p: super::belief::TargetPose) -> bool {
    let g = &env.state().hypotheses.grid;
    let o = &env.truth().snapshot.objects[env.truth().snapshot.target];
    let on_table = (o.translation[1] - g.size[2] / 2.0).abs() < 0.005;
    let (cx, cz, yaw) = (o.translation[0], o.translation[2], o.yaw());
    let (c, s) = (yaw.cos(), yaw.sin());
    let (hw, hd) = (g.size[0] / 2.0, g.size[1] / 2.0);
    let mut seen = 0;
    for q in g.samples(p).1 {
        let Some((pix, _)) = env.camera.project(q) else { continue };
        let d = env.state().depth[pix];
        let r = env.camera.ray(pix);
        let t = (q.y - env.camera.origin.y) / r.y;
        // The belief's own test (`ClutterHypotheses::consistent`).
        if !(d.is_finite() && r.y < 0.0 && d > t + g.cfg.visibility_margin) {
            continue;
        }
        seen += 1;
        let at = env.camera.origin + r * t;
        let (dx, dz) = (at.x - cx, at.z - cz);
        // World to the target's model frame: the inverse of `PoseGrid::samples`' map.
        let (u, v) = (dx * c - dz * s, dx * s + dz * c);
        // Within 3 mm of the real edge counts as the edge: the target may
        // rest tilted by a few degrees, which lowers its top's edge.
        if u.abs() <= hw - 0.003 && v.abs() <= hd - 0.003 {
            return false;
        }
    }
    // Only for a target on the table (the test's points are at its top).
    on_table && seen > 0
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10))]

    /// Over random scenes and random feasible actions: the true target pose
    /// (snapped to the grid) of a target lying flat ([`lies_flat`]) is in the
    /// set until an action moves the target (or a pixel coarser than the
    /// sample points saw past its real edge, [`dropped_by_a_pixel`]);
    /// no pose the camera sees as free is in the set (its pixel shows the
    /// table beyond it, by the ground-truth segmentation); every object is
    /// on the table, discarded, or reported as fallen; nothing is NaN; the
    /// hypothesis mass is a distribution over the covered cells.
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
            let mut off = 0;
            for (i, o) in t.snapshot.objects.iter().enumerate() {
                let on = o.translation[1] > -0.01 && o.translation[0] >= 0.0 && o.translation[2] >= 0.0
                    && o.translation[0] <= 0.8 && o.translation[2] <= 0.6;
                prop_assert!(on || o.discarded || t.fallen.contains(&i), "object {i} left the table unreported");
                off += usize::from(!on && !o.discarded);
            }
            // Every object off the table (not picked) is counted in the tables' events.
            let events = env.events();
            prop_assert_eq!(events.iter().find(|e| e.0 == "off-table").map(|e| e.1), Some(off));
            let target = &t.snapshot.objects[t.snapshot.target];
            if !target_moved && !s.hypotheses.recognised && lies_flat(target.rotation) {
                let p = env.true_pose().expect("the target is on the table");
                prop_assert!(s.hypotheses.contains(p) || dropped_by_a_pixel(&env, p), "true pose {p:?} dropped");
            }
            // The mass is a distribution over the covered cells.
            let mass = s.hypotheses.mass().as_slice();
            let cov = s.hypotheses.coverage().as_slice();
            prop_assert!(mass.iter().zip(cov).all(|(&m, &c)| m >= 0.0 && (m == 0.0 || c > 0)));
            let total: f64 = mass.iter().sum();
            prop_assert!(s.hypotheses.is_empty() || (total - 1.0).abs() < 1e-6, "mass sums to {total}");
            if !s.hypotheses.recognised {
                // A pose with nothing over it or within 2 cm of it (by the true scene from above;
                // the margin covers depth noise scattering side points into nearby cells) and
                // the table seen beyond its top is in plain sight, on the table and raised alike.
                let g = &s.hypotheses.grid;
                let w = World::build(&env.db, &t.snapshot, env.cfg.scene.table, &env.cfg.physics);
                let candidate = |id: u32| s.hypotheses.candidates.iter().any(|c| c.0 == id);
                for &id in s.hypotheses.alive().iter().filter(|&&id| !candidate(id)) {
                    let (x, z, _) = g.centre(g.pose(id as usize));
                    let top = V3::new(x, g.size[2], z);
                    let bare = (-2..=2).all(|i| {
                        (-2..=2).all(|j| w.look_down(x + i as f32 * 0.01, z + j as f32 * 0.01).is_none())
                    });
                    prop_assert!(!(bare && camera_sees_free(&env, top)), "pose {:?} is in plain sight", g.pose(id as usize));
                }
            }
            // No feasible action left: an agent would decline (`no-action`).
            if env.outcome().is_some() || k >= picks.len() || s.feasible.is_empty() {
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

/// A can lying on its side, set rolling at 10 cm/s on the bare table, slows
/// down and comes to rest (by the settle criterion) within two seconds, as a
/// real one does by rolling resistance. Rapier's exact cylinder fails this:
/// it speeds up (see `objects::cylinder_shape`).
#[test]
fn a_rolling_can_comes_to_rest() {
    let db = ObjectDb::default_db();
    let m = db.index_of("can").expect("the default db has a can");
    let r = db.models[m].radius();
    let lying = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
    let snap = Snapshot::single(m, V3::new(0.4, r + 0.001, 0.2), lying);
    let mut w = World::build(&db, &snap, [0.8, 0.6], &PhysicsConfig::default());
    let h = w.bodies[0].expect("the can is in the world");
    w.physics.bodies[h].set_linvel(V3::new(0.0, 0.0, 0.1), true);
    let mut fastest_late = 0.0f32;
    for k in 0..240 {
        w.physics.step();
        if k >= 30 {
            fastest_late = fastest_late.max(w.physics.bodies[h].linvel().length());
        }
    }
    assert!(fastest_late < 0.1, "the can sped up: {fastest_late} m/s");
    let b = &w.physics.bodies[h];
    assert!(
        b.linvel().length() < 0.003 && b.angvel().length() < 0.03,
        "still rolling at {}",
        b.linvel().length()
    );
    assert!(w.settle(20) < 20, "settle waits for a can at rest");
}
