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
        let mut w = World::build(&db, &snap, cfg.workspace(), &PhysicsConfig::default());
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
    let mut w = World::build(&db, &snap, Workspace::table([0.8, 0.6]), &PhysicsConfig::default());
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
    let mut w = World::build(db, &snap, Workspace::table([0.8, 0.6]), &PhysicsConfig::default());
    w.settle(300);
    let snap = w.snapshot(&snap);
    (w, snap)
}

/// A top grasp closing across z at `x` on a box of `width` (z) and `height`.
fn grasp_at(x: f32, width: f32, height: f32) -> super::grasp::GraspPlan {
    super::grasp::GraspPlan {
        x,
        z: 0.3,
        closing: std::f32::consts::FRAC_PI_2,
        opening: width + 2.0 * super::grasp::CLEARANCE,
        tip: height - super::robot::RobotConfig::default().grasp_depth,
        top: height,
        quality: 1.0,
    }
}

#[test]
fn a_grasp_lifts_a_free_box_and_fails_on_a_pinned_one() {
    use super::robot::*;
    let db = db_with_slab();
    let cfg = RobotConfig::default();
    let g = grasp_at(0.35, 0.08, 0.10);
    let discard = (0.22, -0.06);
    // Free: the gripper closes across the box and it comes away, carried out of the workspace.
    let (mut w, snap0) = grasp_scene(&db, false);
    let e = pick(&mut w, &snap0, &g, discard, &cfg);
    assert_eq!((e.object, e.grasp), (Some(0), Some(Grasp::Held)), "{e:?}");
    assert!(w.bodies[0].is_none(), "a held object is carried out and out of play");
    // Pinned: the same grasp at the uncovered end, but the slab presses on the box with
    // about half its 49 N, more than two fingers at 10 N with friction below 1 can lift.
    let (mut w, snap) = grasp_scene(&db, true);
    let e = pick(&mut w, &snap, &g, discard, &cfg);
    assert_eq!((e.object, e.grasp), (Some(0), Some(Grasp::Failed)), "{e:?}");
    w.settle(300);
    let after = w.snapshot(&snap);
    assert!(w.bodies[0].is_some() && after.objects[0].translation[1] < 0.06, "the box stays on the table");
    // A box too heavy for the grip slips out whole.
    let mut heavy = cfg.clone();
    heavy.grip_force = 0.3;
    let (mut w, snap0) = grasp_scene(&db, false);
    let e = pick(&mut w, &snap0, &g, discard, &heavy);
    assert_eq!(e.grasp, Some(Grasp::Failed), "0.3 N cannot hold 0.2 kg: {e:?}");
    // The palm collides: a plan whose fingertips would go below the top of what is
    // under the palm (a plan made as if the box were 4 cm lower) cannot push the box
    // into the table; the palm stops on it and nothing is held.
    let (mut w, snap) = grasp_scene(&db, false);
    let snap0 = snap.clone();
    let low = super::grasp::GraspPlan { tip: 0.0, top: 0.03, ..grasp_at(0.4, 0.08, 0.10) };
    let e = pick(&mut w, &snap0, &low, discard, &cfg);
    assert_ne!(e.grasp, Some(Grasp::Held), "{e:?}");
    w.settle(300);
    let after = w.snapshot(&snap);
    assert!(w.bodies[0].is_some() && after.objects[0].translation[1] > 0.03, "the box is not in the table");
}

/// What perception and the planner make of a rendered world: the
/// detections, each with its planned grasp (from the depth image and the
/// maps the belief builds on it, nothing else).
fn plans_seen(
    w: &World,
    db: &ObjectDb,
) -> Vec<(super::perception::Detection, Result<super::grasp::GraspPlan, String>)> {
    use super::belief::{BeliefConfig, ClutterHypotheses, ClutterObservation, PoseGrid};
    use super::grasp::{plan, GraspView};
    use super::perception::{Perceiver, PerceptionConfig, ShapeMatch};
    use hypodagger::Observe;
    let cam = Camera::new(CameraConfig::default()).unwrap();
    let image = cam.render(w, 1).image;
    let shape = ShapeMatch(db.clone());
    let pcfg = PerceptionConfig::default();
    let p = Perceiver {
        camera: &cam,
        db,
        classifier: &shape,
        target_model: 0,
        cfg: &pcfg,
        workspace: Workspace::table([0.8, 0.6]),
    }
    .perceive(&image, 0);
    let grid = PoseGrid::new(BeliefConfig::default(), [0.8, 0.6], [0.06, 0.03, 0.02]).unwrap();
    let cell = grid.cfg.cell;
    let mut h = ClutterHypotheses::new(grid);
    h.observe(&ClutterObservation {
        image: &image,
        camera: &cam,
        percept: &p,
        declare: None,
        candidates: vec![],
    });
    let r = super::robot::RobotConfig::default();
    (0..p.detections.len())
        .map(|i| {
            (
                p.detections[i].clone(),
                plan(
                    &GraspView::of(
                        &p,
                        i,
                        &h.maps,
                        cell,
                        Workspace::table([0.8, 0.6]),
                        db.models[0].footprint(),
                    ),
                    &r,
                ),
            )
        })
        .collect()
}

/// Must-show (issue 25): grasps are planned from perception only (the
/// planner's input, [`super::grasp::GraspView`], holds a cluster's points
/// and the agent's maps: nothing of the simulator), and they fail honestly.
/// The free box is planned on and carried out. Under the slab its top is
/// hidden: the plan, made on what the camera sees of it, either refuses or
/// comes down where the physics then holds nothing.
#[test]
fn grasps_planned_from_perception_lift_a_free_box_and_fail_honestly_under_a_slab() {
    use super::robot::{pick, Grasp, RobotConfig};
    let db = db_with_slab();
    let near_box = |v: &[(super::perception::Detection, Result<super::grasp::GraspPlan, String>)]| {
        v.iter()
            .filter(|(d, _)| (d.x - 0.4).hypot(d.z - 0.3) < 0.06 && d.top < 0.105)
            .min_by(|a, b| (a.0.x - 0.4).hypot(a.0.z - 0.3).total_cmp(&(b.0.x - 0.4).hypot(b.0.z - 0.3)))
            .cloned()
    };
    let (mut w, snap0) = grasp_scene(&db, false);
    let seen = plans_seen(&w, &db);
    let (d, g) = near_box(&seen).expect("the free box is seen");
    let g = g.unwrap_or_else(|why| panic!("no grasp on the free box ({d:?}): {why}"));
    assert!((g.top - 0.10).abs() < 0.01, "the perceived top is the box's: {g:?}");
    let e = pick(&mut w, &snap0, &g, (0.22, -0.06), &RobotConfig::default());
    assert_eq!((e.object, e.grasp), (Some(0), Some(Grasp::Held)), "{g:?}: {e:?}");
    // Under the slab: whatever the planner makes of the box's visible part, it is not held.
    let (mut w, snap0) = grasp_scene(&db, true);
    let seen = plans_seen(&w, &db);
    match near_box(&seen) {
        None => {} // not even seen as a cluster of its own: nothing to plan on
        Some((_, Err(why))) => assert!(!why.is_empty()),
        Some((d, Ok(g))) => {
            let e = pick(&mut w, &snap0, &g, (0.22, -0.06), &RobotConfig::default());
            assert_ne!(e.grasp, Some(Grasp::Held), "a pinned box was lifted from {d:?} by {g:?}");
        }
    }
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
    assert!(err(|c| c.scene.walls = -0.1).contains("clutter.scene.walls = -0.1"));
    assert!(err(|c| c.perception.crop_margin = f32::NAN).contains("clutter.perception.crop_margin = NaN"));
    assert!(err(|c| c.perception.declare_yaw_tolerance = 100.0)
        .contains("clutter.perception.declare_yaw_tolerance = 100"));
    assert!(err(|c| {
        c.scene.layout = Layout::Spread;
        c.scene.objects = Count::Exactly(60);
    })
    .contains("do not fit"));
    assert!(err(|c| c.scene.objects = Count::Range([9, 8])).contains("clutter.scene.objects = [9, 8]"));
    assert!(err(|c| c.scene.heap_radius = 0.0).contains("clutter.scene.heap_radius = 0"));
    assert!(err(|c| c.camera.colour_noise = -0.1).contains("clutter.camera.colour_noise = -0.1"));
    assert!(err(|c| c.perception.colour_gap = 3.0).contains("clutter.perception.colour_gap = 3"));
    assert!(err(|c| c.vision.colour = f32::NAN).contains("clutter.vision.colour = NaN"));
    assert!(err(|c| c.perception.size_rule = "top".into())
        .contains("clutter.perception.size_rule = \"top\": known: table, cluster, box"));
    assert!(err(|c| c.perception.appearance_tolerance = -0.1)
        .contains("clutter.perception.appearance_tolerance = -0.1"));
    assert!(err(|c| c.perception.icp.iterations = 0).contains("clutter.perception.icp.iterations = 0"));
    assert!(
        err(|c| c.perception.icp.free_space = f32::NAN).contains("clutter.perception.icp.free_space = NaN")
    );
    assert!(err(|c| c.robot.links = [0.4, 0.0]).contains("clutter.robot.links[1] = 0"));
    assert!(err(|c| c.robot.elbow_deg = [10.0, -10.0]).contains("clutter.robot.elbow_deg = [10.0, -10.0]"));
    assert!(err(|c| c.robot.shoulder_deg = [-200.0, 10.0]).contains("clutter.robot.shoulder_deg[0] = -200"));
    assert!(err(|c| c.belief.calibration_candidates = 1_000_000)
        .contains("clutter.belief.calibration_candidates = 1000000"));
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
                let w = World::build(&env.db, &t.snapshot, env.workspace(), &env.cfg.physics);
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
            // Occupancy reads free only where a ray saw free space: never a cell whose
            // 1 cm neighbourhood is solid from the table up (by the simulator: an object
            // within 5 mm of the table top, and the point 2 cm up inside an object; an
            // object leaning over a cell may leave the space under it free and seen so,
            // and one lower than perception's least object height is table to it — as
            // the thin edge of the cheese wedge under a leaning box was, seed 508, which
            // the test's earlier "something 2 cm high looking down" took for solid).
            let w = World::build(&env.db, &t.snapshot, env.workspace(), &env.cfg.physics);
            let occ = &s.hypotheses.maps.occupancy;
            let q = w.sensing();
            // Solid: an object reaches within 5 mm of the table there, and the
            // point 2 cm up is inside one (a solid ray cast from it meets it at once).
            let tall = |x: f32, z: f32| {
                let up = rapier3d::prelude::Ray::new(V3::new(x, 0.0005, z), V3::Y);
                let inside = rapier3d::prelude::Ray::new(V3::new(x, 0.02, z), V3::Y);
                let object = |h: rapier3d::prelude::ColliderHandle| w.physics.colliders[h].user_data > 0;
                q.cast_ray(&up, 0.005, true).is_some_and(|(h, _)| object(h))
                    && q.cast_ray(&inside, 0.001, true).is_some_and(|(h, t)| object(h) && t == 0.0)
            };
            for r in 0..occ.rows() {
                for c in 0..occ.cols() {
                    let (x, z) = ((c as f32 + 0.5) * 0.01, (r as f32 + 0.5) * 0.01);
                    let covered = (-1..=1).all(|i| (-1..=1).all(|j| tall(x + i as f32 * 0.01, z + j as f32 * 0.01)));
                    prop_assert!(!(covered && occ.as_slice()[r * occ.cols() + c] == 0.0), "cell ({r}, {c}) under an object reads free");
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
    let mut w = World::build(&db, &snap, Workspace::table([0.8, 0.6]), &PhysicsConfig::default());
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

/// The keys 4 cm from the table's right edge (+x), seen exactly (a detection
/// made from their true pose, so only the action and the physics are tested).
fn keys_at_the_edge(env: &Clutter) -> (Snapshot, super::perception::Detection) {
    let keys = env.db.index_of("keys").unwrap();
    let m = &env.db.models[keys];
    let [w, _] = env.cfg.scene.table;
    let (x, z) = (w - 0.04, 0.35);
    let snap = Snapshot::single(keys, V3::new(x, m.height() / 2.0 + 0.001, z), Quat::IDENTITY);
    let (long, short) = m.footprint();
    let d = super::perception::Detection {
        class: Some(keys),
        x,
        z,
        yaw: 0.0,
        axis: 0.0,
        top: m.height(),
        extent: (long, short),
        points: 50,
        score: 1.0,
    };
    (snap, d)
}

/// Must-show (issue 25): a push that would drive the keys over the table's
/// edge is masked, and were it executed the bin's wall would stop them; on
/// a bare table the same push puts them on the floor (so the wall, not the
/// push's length, keeps them).
#[test]
fn a_push_over_the_edge_is_masked_and_the_wall_stops_the_keys() {
    use super::env::execute;
    use super::robot::Primitive;
    let env = Clutter::new(ClutterConfig::default()).unwrap();
    assert!(env.cfg.scene.walls > 0.0, "the default workspace is a bin");
    let (snap, d) = keys_at_the_edge(&env);
    let towards_edge = Primitive::Push(0); // +x
                                           // Arm 1 (the robot's left, on the +x side) reaches the push; only the edge rules it out.
    let why = env.infeasible_on(&d, towards_edge, 1);
    assert!(why.as_deref().is_some_and(|w| w.contains("past the table's edge")), "{why:?}");
    assert_eq!(env.infeasible_on(&d, Primitive::Push(2), 1), None, "pushing it away from the edge");
    // Executed all the same, in the bin: the keys stay in the workspace.
    let ws = env.workspace();
    let (after, _, _) = execute(&env.cfg, &env.db, &snap, &d, None, towards_edge, 1);
    let k = after.objects[0].translation;
    assert!(ws.contains(k), "the wall let the keys through: {k:?}");
    // On a bare table the same push drives them off.
    let mut bare = env.cfg.clone();
    bare.scene.walls = 0.0;
    let (after, _, _) = execute(&bare, &env.db, &snap, &d, None, towards_edge, 1);
    let k = after.objects[0].translation;
    assert!(!bare.scene.workspace().contains(k), "the keys stayed on a bare table: {k:?}");
}

/// The table plane RANSAC fits is the true one (y = 0) within the depth
/// noise, on heaps in the bin whose clutter hides most of the table: a tilt
/// under 0.3 degrees (0.005 of slope; 3 mm over the table's 0.6 m depth,
/// below `plane_threshold`) and an offset under 3 mm.
#[test]
fn the_table_plane_is_found_under_a_heap() {
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    for seed in 0..12 {
        env.try_reset(seed).unwrap();
        let [a, b, c] = env.state().percept.plane;
        assert!(a.abs() < 0.005 && b.abs() < 0.005 && c.abs() < 0.003, "seed {seed}: plane {:?}", [a, b, c]);
    }
}

/// Two boxes of one size in two colours, side by side with their faces
/// touching, as in a packed bin: their tops are one flat surface.
fn two_boxes() -> (ObjectDb, World) {
    let text = "[[objects]]\nname = \"red\"\nshape = \"box\"\nsize = [0.10, 0.08, 0.06]\nmass = 0.3\ncolour = [0.75, 0.12, 0.12]\n\
                [[objects]]\nname = \"blue\"\nshape = \"box\"\nsize = [0.10, 0.08, 0.06]\nmass = 0.3\ncolour = [0.15, 0.25, 0.60]\n";
    let db = ObjectDb::parse(text).unwrap();
    let at = |model: usize, x: f32| ObjState {
        model,
        translation: [x, 0.03, 0.3],
        rotation: Quat::IDENTITY.to_array(),
        discarded: false,
    };
    let snap = Snapshot { objects: vec![at(0, 0.35), at(1, 0.45)], target: 0 };
    let w = World::build(&db, &snap, Workspace::table([0.8, 0.6]), &PhysicsConfig::default());
    (db, w)
}

/// The camera shows each surface in its albedo, shaded: the red box's
/// pixels are red, the blue's blue, the table's its tan; and the colour's
/// noise comes from its own stream, so the depth image does not change
/// with it.
#[test]
fn the_camera_sees_each_surface_in_its_colour() {
    use super::camera::{shade, TABLE_COLOUR};
    let (_, w) = two_boxes();
    let cam = Camera::new(CameraConfig::default()).unwrap();
    let r = cam.render(&w, 4);
    // Pixels of object `who`, or (-1) of the table top (not the floor beyond it).
    let on_table = |i: usize| {
        let p = cam.origin + cam.ray(i) * r.image.depth[i];
        p.y.abs() < 0.01 && Workspace::table([0.8, 0.6]).inside(p.x, p.z, 0.01)
    };
    let mean = |who: i32| {
        let px: Vec<[f32; 3]> = (0..r.hit.len())
            .filter(|&i| r.hit[i] == who && r.image.depth[i].is_finite() && (who >= 0 || on_table(i)))
            .map(|i| r.image.colour[i])
            .collect();
        assert!(px.len() > 20, "{who}: {} pixels", px.len());
        px.iter().fold(V3::ZERO, |a, c| a + V3::from_array(*c)) / px.len() as f32
    };
    let (red, blue) = (mean(0), mean(1));
    assert!(red.x > 2.0 * red.y && red.x > 2.0 * red.z, "{red:?}");
    assert!(blue.z > 1.5 * blue.x && blue.z > 1.5 * blue.y, "{blue:?}");
    // The table, lit from above: its albedo shaded by the light on a level surface.
    let table = mean(-1);
    let want = V3::from_array(shade(TABLE_COLOUR, V3::Y));
    assert!((table - want).length() < 0.05, "{table:?} against {want:?}");
    let quiet = Camera::new(CameraConfig { colour_noise: 0.0, ..CameraConfig::default() }).unwrap();
    let q = quiet.render(&w, 4);
    assert_eq!(q.image.depth, r.image.depth, "the depth noise does not depend on the colour's");
    assert_ne!(q.image.colour, r.image.colour);
}

/// Colour cuts what depth cannot: the two boxes' tops are one smooth flat
/// surface, so region growing on depth alone joins them into one cluster;
/// with the colour edge, each box is its own cluster.
#[test]
fn a_colour_edge_splits_two_flush_boxes() {
    use super::perception::{Perceiver, PerceptionConfig, ShapeMatch};
    let (db, w) = two_boxes();
    let cam = Camera::new(CameraConfig::default()).unwrap();
    let r = cam.render(&w, 4);
    let shape = ShapeMatch(db.clone());
    let clusters = |colour_gap: f32| {
        let cfg = PerceptionConfig { colour_gap, ..PerceptionConfig::default() };
        let p = Perceiver {
            camera: &cam,
            db: &db,
            classifier: &shape,
            target_model: 0,
            cfg: &cfg,
            workspace: Workspace::table([0.8, 0.6]),
        }
        .perceive(&r.image, 0);
        // Each kept cluster's points by the box they are.
        let mut owners = vec![[0usize; 2]; p.detections.len()];
        for (q, &c) in p.points.iter().zip(&p.cluster_of) {
            if c != usize::MAX && r.hit[q.pixel] >= 0 {
                owners[c][r.hit[q.pixel] as usize] += 1;
            }
        }
        owners
    };
    let depth_only = clusters(0.0);
    assert!(
        depth_only.iter().any(|o| o[0] > 20 && o[1] > 20),
        "on depth alone the flush tops join: {depth_only:?}"
    );
    let coloured = clusters(PerceptionConfig::default().colour_gap);
    assert!(coloured.iter().all(|o| o[0].min(o[1]) * 20 <= o[0] + o[1]), "mixed: {coloured:?}");
    for b in 0..2 {
        assert!(coloured.iter().any(|o| o[b] > 20), "box {b} has its own cluster: {coloured:?}");
    }
}

/// The keys lying flat in the open, at 12 yaws: the grasp planned on what
/// the camera sees of them lifts and carries them out. (Before the grasp's
/// solver iterations, the slow close and the centred finger line, 0 of 4
/// held: the keys were knocked or squeezed out.)
#[test]
fn keys_in_the_open_are_planned_on_and_carried_out() {
    use super::robot::{pick, Grasp, RobotConfig};
    let db = ObjectDb::default_db();
    let keys = db.index_of("keys").unwrap();
    let mut held = 0;
    let yaws: Vec<f32> = (0..12).map(|k| k as f32 * 0.26 + 0.05).collect();
    for &yaw in &yaws {
        let snap = Snapshot::single(keys, V3::new(0.4, 0.01, 0.3), Quat::from_axis_angle(V3::Y, yaw));
        let mut w = World::build(&db, &snap, Workspace::table([0.8, 0.6]), &PhysicsConfig::default());
        w.settle(200);
        let snap = w.snapshot(&snap);
        let seen = plans_seen(&w, &db);
        let (d, g) = seen.into_iter().max_by_key(|(d, _)| d.points).expect("the keys are seen");
        let g = g.unwrap_or_else(|why| panic!("yaw {yaw}: no grasp on the keys ({d:?}): {why}"));
        let e = pick(&mut w, &snap, &g, (0.22, -0.06), &RobotConfig::default());
        held += usize::from(e.grasp == Some(Grasp::Held));
    }
    assert_eq!(held, yaws.len(), "every free keys grasp holds");
}

/// The camera's trace is the query pipeline's, bit for bit: the same
/// collider and the same intersection at every pixel, on settled heaps and
/// on the worlds actions leave (the gripper in view, objects moving), with
/// the fixed colliders' hits kept from world to world; and a world of
/// other fixed colliders (a bare table after the bin) is traced anew. The
/// one exception (`Camera::trace`): a pixel where the pipeline's hit lies
/// more than a millimetre off the shape it names, in front of ours, and
/// ours on its shape; such pixels are rare (under one in 10 000: the
/// renders would be another's otherwise).
#[test]
fn the_camera_traces_what_the_query_pipeline_casts() {
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    let bits = |h: &super::camera::Hit| {
        h.map(|(ud, x)| (ud, x.time_of_impact.to_bits(), x.normal.to_array().map(f32::to_bits)))
    };
    // How far a hit's point lies from the shape of the sensed collider it names (0 inside).
    let off = |w: &World, ray: &parry3d::query::Ray, h: &super::camera::Hit| {
        h.map_or(0.0, |(ud, x)| {
            let at = ray.point_at(x.time_of_impact);
            w.physics
                .colliders
                .iter()
                .filter(|&(h, c)| super::scene::sensed(h, c) && c.user_data == ud)
                .map(|(_, c)| c.shape().distance_to_point(c.position(), at, true))
                .fold(f32::INFINITY, f32::min)
        })
    };
    // Every pixel the pipeline's bits, except where the pipeline's hit lies
    // off its shape (GJK's false hit, see `Camera::trace`) and ours on it.
    let mut spared = 0;
    let mut same = |cam: &Camera, w: &World, what: &str| {
        let q = w.sensing();
        for (i, got) in cam.trace(w).iter().enumerate() {
            let ray = parry3d::query::Ray::new(cam.origin, cam.ray(i));
            let want = q
                .cast_ray_and_get_normal(&ray, cam.cfg.max_range, true)
                .map(|(h, x)| (w.physics.colliders[h].user_data, x));
            if bits(got) != bits(&want) {
                let (theirs, ours) = (off(w, &ray, &want), off(w, &ray, got));
                assert!(theirs > 1e-3 && ours < 1e-4, "{what}, pixel {i}: {got:?} against {want:?}");
                let nearer = want.zip(*got).is_some_and(|(a, b)| a.1.time_of_impact < b.1.time_of_impact);
                assert!(nearer, "{what}, pixel {i}: the false hit lies in front of the true one");
                spared += 1;
            }
        }
    };
    let mut worlds = 0;
    for seed in 0..6 {
        env.reset(seed);
        let acts = env.state().feasible.clone();
        for a in acts.iter().step_by(acts.len().div_ceil(6).max(1)) {
            let (_, w, _) = env.simulate(a);
            same(&env.camera, &w, &format!("seed {seed}, {a:?}"));
            worlds += 1;
        }
    }
    assert!(worlds >= 20, "{worlds} worlds");
    // No walls: the bin's kept hits would show walls that are not there.
    let (_, bare) = two_boxes();
    same(&env.camera, &bare, "the bare table");
    let pixels = (worlds + 1) * env.camera.cfg.width * env.camera.cfg.height;
    assert!(spared * 10_000 < pixels, "{spared} of {pixels} pixels differ");
    let cam = &env.camera;
    let above = |w: &World| {
        let hits = cam.trace(w);
        (0..hits.len())
            .filter(|&i| {
                hits[i]
                    .is_some_and(|(ud, x)| ud == 0 && (cam.origin + cam.ray(i) * x.time_of_impact).y > 0.005)
            })
            .count()
    };
    let (_, w, _) = env.simulate(&env.state().feasible[0]);
    assert!(above(&w) > 1000, "the bin's walls are in view");
    assert_eq!(above(&bare), 0, "a bare table has no fixed surface above its top");
}

/// An aligned template reads every push in its own frame: a cell one step
/// ahead of the object in the push's direction lands at the same place of
/// the template (the middle row, one column right of the centre), and one a
/// quarter turn from it (the side) at another, whichever of the four
/// directions it is, in every channel: turned, never mirrored.
#[test]
fn aligned_templates_put_what_is_ahead_of_a_push_in_one_place() {
    use super::actions::{ClutterActions, ClutterFeatures, CoarseMaps};
    use hypodagger::grid::{Cell, Grid};
    let f = ClutterFeatures { aligned: true, grasp_channel: true, ..ClutterFeatures::default() };
    let model = super::lookahead::HeapModel::new(&ClutterConfig::default()).unwrap();
    let space = ClutterActions::new(f.clone(), model);
    let (k, rows, cols) = (f.size, 12, 16);
    let at = Cell::new(5, 7);
    let (x, z) = ((at.col as f32 + 0.5) * f.cell, (at.row as f32 + 0.5) * f.cell);
    for (facing, (dc, dr)) in [(1isize, 0isize), (0, 1), (-1, 0), (0, -1)].into_iter().enumerate() {
        let mut hot = Grid::filled(rows, cols, 0.0);
        hot[Cell::new((at.row as isize + dr) as usize, (at.col as isize + dc) as usize)] = 1.0;
        // The direction turned a quarter towards +z from +x: (x, z) -> (-z, x).
        hot[Cell::new((at.row as isize + dc) as usize, (at.col as isize - dr) as usize)] = 2.0;
        let m = CoarseMaps {
            hypotheses: hot.clone(),
            idt: hot.clone(),
            occupancy: hot.clone(),
            height: hot.clone(),
            edge: hot.clone(),
            graspable: Some(hot),
            centroid: None,
        };
        let mut out = Vec::new();
        space.template_facing(&m, x, z, facing as u8, &mut out);
        assert_eq!(out.len(), f.channels() * k * k);
        for (c, t) in out.chunks(k * k).enumerate() {
            let (ahead, side) = ((k / 2) * k + k / 2 + 1, (k / 2 + 1) * k + k / 2);
            let want: Vec<f64> = (0..k * k)
                .map(|i| {
                    if i == ahead {
                        1.0
                    } else if i == side {
                        2.0
                    } else {
                        0.0
                    }
                })
                .collect();
            assert_eq!(t, &want[..], "facing {facing}, channel {c}");
        }
    }
    // Facing +x is the table's frame: the plain template.
    let m = CoarseMaps {
        hypotheses: Grid::from_vec(rows, cols, (0..rows * cols).map(|i| i as f64).collect()).unwrap(),
        idt: Grid::filled(rows, cols, 0.5),
        occupancy: Grid::filled(rows, cols, 0.25),
        height: Grid::filled(rows, cols, 0.125),
        edge: Grid::filled(rows, cols, 1.0),
        graspable: None,
        centroid: None,
    };
    let (mut a, mut b) = (Vec::new(), Vec::new());
    space.template(&m, x, z, &mut a);
    space.template_facing(&m, x, z, 0, &mut b);
    assert_eq!(a, b);
    // Row-major over z then x: cell (5, 7) of a 16-column map is value 87.
    assert_eq!(a[..k * k], [70.0, 71.0, 72.0, 86.0, 87.0, 88.0, 102.0, 103.0, 104.0]);
}

/// `memory`: a candidate on the detection nearest where the last push
/// should have left its object is "again", and pushing it the opposite way
/// is "back"; a detection further than the radius is neither, and without
/// a last push nothing is.
#[test]
fn memory_features_name_the_pushed_object_and_the_push_back() {
    use super::actions::{ClutterActions, MEMORY_RADIUS};
    use super::env::ClutterAction;
    use super::robot::Primitive;
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    env.reset(3);
    let mut s = env.state().clone();
    let d = &s.percept.detections;
    assert!(d.len() >= 2);
    let act = |detection: usize, primitive: Primitive| ClutterAction { detection, primitive, arm: 0 };
    assert_eq!(
        ClutterActions::after_push(ClutterActions::pushed(&s), &act(0, Primitive::Push(2))),
        (false, false),
        "no last push"
    );
    // The last push (+z) left object 0 just short of where its detection is now.
    s.last_push = Some((d[0].x, d[0].z - 0.01, 1));
    assert_eq!(
        ClutterActions::after_push(ClutterActions::pushed(&s), &act(0, Primitive::Push(3))),
        (true, true)
    );
    assert_eq!(
        ClutterActions::after_push(ClutterActions::pushed(&s), &act(0, Primitive::Push(1))),
        (true, false)
    );
    assert_eq!(
        ClutterActions::after_push(ClutterActions::pushed(&s), &act(0, Primitive::Pick)),
        (true, false)
    );
    let far = (1..d.len()).find(|&i| ((d[i].x - d[0].x).powi(2) + (d[i].z - d[0].z).powi(2)).sqrt() > 0.02);
    if let Some(i) = far {
        assert_eq!(
            ClutterActions::after_push(ClutterActions::pushed(&s), &act(i, Primitive::Push(3))),
            (false, false)
        );
    }
    // Nothing within the radius of where the object should be: no object is "again".
    s.last_push = Some((d[0].x + 10.0 * MEMORY_RADIUS, -1.0, 1));
    assert_eq!(
        ClutterActions::after_push(ClutterActions::pushed(&s), &act(0, Primitive::Push(3))),
        (false, false)
    );
    // The env keeps the push it made: the detection's centre moved on by push_distance.
    let push = *env.state().feasible.iter().find(|a| matches!(a.primitive, Primitive::Push(_))).unwrap();
    let (from, k) = (&env.state().percept.detections[push.detection], push.primitive.index() as u8 - 1);
    let (dx, dz) = push.primitive.direction().unwrap();
    let want = (from.x + dx * env.cfg.robot.push_distance, from.z + dz * env.cfg.robot.push_distance, k);
    env.step(push).unwrap();
    assert_eq!(env.state().last_push, Some(want));
}

/// `centre`: every candidate's last feature is its object's nearness to the
/// centroid of the fine cells seen occupied, `1 / (1 + d / cell)`: with two
/// occupied cells the centroid is their midpoint, an object there reads 1,
/// and with none occupied every candidate reads 0. Off, the feature is not
/// there.
#[test]
fn the_centre_feature_is_the_nearness_to_what_is_seen_occupied() {
    use super::actions::{ClutterActions, ClutterFeatures};
    use hypodagger::grid::Cell;
    use hypodagger::{LocalActionSpace, Scope};
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    env.reset(3);
    let mut s = env.state().clone();
    let model = super::lookahead::HeapModel::new(&env.cfg).unwrap();
    let on =
        ClutterActions::new(ClutterFeatures { centre: true, ..ClutterFeatures::default() }, model.clone());
    let off = ClutterActions::new(ClutterFeatures { centre: false, ..ClutterFeatures::default() }, model);
    assert_eq!(on.candidate_dim(), off.candidate_dim() + 1);
    let fine = s.hypotheses.grid.cfg.cell;
    // Everything free but two cells, (row 10, col 20) and (row 30, col 40): centroid at their midpoint.
    let occ = &mut s.hypotheses.maps.occupancy;
    occ.as_mut_slice().iter_mut().for_each(|v| *v = 0.0);
    occ[Cell::new(10, 20)] = 1.0;
    occ[Cell::new(30, 40)] = 1.0;
    let (cx, cz) = (30.5 * fine, 20.5 * fine);
    let (mut acts, mut feats, mut plain) = (Vec::new(), Vec::new(), Vec::new());
    on.candidates(&s, Scope::Global, &mut acts, &mut feats);
    assert!(!acts.is_empty());
    let mut acts_off = Vec::new();
    off.candidates(&s, Scope::Global, &mut acts_off, &mut plain);
    assert_eq!(acts, acts_off);
    let (n, cell) = (on.candidate_dim(), on.features.cell);
    for (i, a) in acts.iter().enumerate() {
        let d = &s.percept.detections[a.detection];
        let row = &feats[i * n..(i + 1) * n];
        let want = 1.0 / (1.0 + f64::from((d.x - cx).hypot(d.z - cz)) / f64::from(cell));
        assert!((row[n - 1] - want).abs() < 1e-5, "candidate {i}: {} against {want}", row[n - 1]);
        assert_eq!(&row[..n - 1], &plain[i * (n - 1)..(i + 1) * (n - 1)], "the other features are unchanged");
    }
    // An object at the centroid reads 1.
    s.percept.detections[acts[0].detection].x = cx;
    s.percept.detections[acts[0].detection].z = cz;
    on.candidates(&s, Scope::Global, &mut acts, &mut feats);
    assert!((feats[n - 1] - 1.0).abs() < 1e-5, "{}", feats[n - 1]);
    // Nothing seen occupied: 0.
    s.hypotheses.maps.occupancy.as_mut_slice().iter_mut().for_each(|v| *v = 0.0);
    on.candidates(&s, Scope::Global, &mut acts, &mut feats);
    assert!(acts.iter().enumerate().all(|(i, _)| feats[i * n + n - 1] == 0.0));
}

/// Perception names only the clusters that could be the target (a target
/// matcher): on heaps with the keys allowed in view, the candidates are
/// exactly those the rule "named the target by the classifier, enough
/// points, no larger than its model" picks when every cluster is named, in
/// the same order, and no cluster left unnamed passes the size rule.
#[test]
fn only_clusters_that_could_be_the_target_are_named() {
    let mut cfg = ClutterConfig::default();
    // The size rule of the model lying flat, written out below; the box
    // rule and the appearance check have tests of their own.
    (cfg.perception.size_rule, cfg.perception.appearance_tolerance) = ("table".into(), 0.0);
    cfg.scene.require_hidden = false;
    cfg.success = super::env::Success::Declare;
    let mut env = Clutter::new(cfg).unwrap();
    let keys = env.target_model;
    let (long, short) = env.db.models[keys].footprint();
    let p = &env.cfg.perception;
    let (margin, min_points, height) = (p.size_margin, p.min_target_points, env.db.models[keys].height());
    let (mut named, mut unnamed, mut with_candidates) = (0, 0, 0);
    for seed in 0..16u64 {
        env.try_reset_with(1000 + seed, 2000 + seed).unwrap();
        let pc = &env.state().percept;
        let sized = |d: &super::perception::Detection| {
            d.points >= min_points
                && d.extent.0 <= long + margin
                && d.extent.1 <= short + margin
                && d.top <= height + margin
        };
        let mut eager: Vec<usize> = (0..pc.detections.len())
            .filter(|&d| env.class_of(pc, d) == keys && sized(&pc.detections[d]))
            .collect();
        eager.sort_by(|&a, &b| pc.detections[b].score.total_cmp(&pc.detections[a].score).then(a.cmp(&b)));
        assert_eq!(pc.candidates, eager, "seed {seed}");
        assert_eq!(pc.target, eager.first().copied());
        for (d, det) in pc.detections.iter().enumerate() {
            assert_eq!(det.class.is_some(), sized(det), "seed {seed}, detection {d}");
            assert_eq!(pc.clusters[d].len(), det.points);
            assert!(pc.clusters[d].iter().all(|&i| pc.cluster_of[i] == d));
            if let Some(c) = det.class {
                assert_eq!(env.class_of(pc, d), c, "a named detection keeps its class");
                named += 1;
            } else {
                assert_eq!(det.score, 0.0);
                unnamed += 1;
            }
        }
        with_candidates += usize::from(!pc.candidates.is_empty());
    }
    // The test means something only if both kinds occur and the keys are found.
    assert!(named > 0 && unnamed > named, "named {named}, unnamed {unnamed}");
    assert!(with_candidates >= 3, "{with_candidates} of 16 heaps with a candidate");
}

#[test]
fn icp_moves_only_the_candidates_poses() {
    let mut cfg = ClutterConfig::default();
    cfg.scene.require_hidden = false;
    cfg.success = super::env::Success::Declare;
    cfg.perception.icp.enabled = false;
    let mut refined = cfg.clone();
    refined.perception.icp.enabled = true;
    let (mut env, mut with_icp) = (Clutter::new(cfg).unwrap(), Clutter::new(refined).unwrap());
    let mut moved = 0;
    for seed in 0..24u64 {
        env.try_reset_with(1000 + seed, 2000 + seed).unwrap();
        with_icp.try_reset_with(1000 + seed, 2000 + seed).unwrap();
        let (a, b) = (&env.state().percept, &with_icp.state().percept);
        assert_eq!(
            (&a.candidates, &a.clusters, &a.target),
            (&b.candidates, &b.clusters, &b.target),
            "seed {seed}"
        );
        for (d, (x, y)) in a.detections.iter().zip(&b.detections).enumerate() {
            if a.candidates.contains(&d) {
                // What the option does is `Percept::refine` from perception's pose.
                let r = a.refine(
                    d,
                    &env.db.models[env.target_model],
                    &env.state().depth,
                    &env.camera,
                    &with_icp.cfg.perception.icp,
                );
                assert_eq!((y.x, y.z, y.yaw), (r.pose.x, r.pose.z, r.pose.yaw), "seed {seed}");
                assert_eq!((x.class, x.score, x.points, x.top), (y.class, y.score, y.points, y.top));
                moved += usize::from((x.x, x.z) != (y.x, y.z));
            } else {
                assert_eq!(x, y, "seed {seed}: detection {d} is no candidate");
            }
        }
    }
    // The test means something only if some candidates were refined.
    assert!(moved >= 3, "{moved} candidates moved on 24 heaps");
}

#[test]
fn keys_on_a_book_are_a_candidate_by_their_own_height_or_box() {
    let env = Clutter::new(ClutterConfig::default()).unwrap();
    let (keys, book) = (env.target_model, env.db.index_of("book").unwrap());
    let (kh, bh) = (env.db.models[keys].height(), env.db.models[book].height());
    let at = |model: usize, y: f32, yaw: f32| ObjState {
        model,
        translation: [0.4, y, 0.3],
        rotation: Quat::from_rotation_y(yaw).to_array(),
        discarded: false,
    };
    // The keys lie on a book, in plain view: their top is 5.5 cm above the
    // table, 2 cm above what they lie on.
    let snap = Snapshot { objects: vec![at(book, bh / 2.0, 0.0), at(keys, bh + kh / 2.0, 0.4)], target: 1 };
    let world = World::build(&env.db, &snap, env.workspace(), &env.cfg.physics);
    let img = env.camera.render(&world, 0).image;
    let near_keys = |p: &super::perception::Percept| {
        p.candidates.iter().any(|&d| (p.detections[d].x - 0.4).hypot(p.detections[d].z - 0.3) < 0.02)
    };
    let flat =
        super::perception::PerceptionConfig { size_rule: "table".into(), ..env.cfg.perception.clone() };
    let by_table = super::perception::Perceiver { cfg: &flat, ..env.perceiver() }.perceive(&img, 0);
    assert!(by_table.candidates.is_empty(), "size_rule = table: the height is above the table");
    for rule in ["cluster", "box"] {
        let mut cfg = env.cfg.perception.clone();
        cfg.size_rule = rule.into();
        let p = super::perception::Perceiver { cfg: &cfg, ..env.perceiver() }.perceive(&img, 0);
        assert!(near_keys(&p), "size_rule = {rule}: {:?}", p.detections);
    }
}

/// A classifier that names every cluster the same class.
struct Names(usize);

impl super::perception::Classify for Names {
    fn classify(&self, _: &super::perception::Cluster) -> super::perception::Guess {
        super::perception::Guess { class: self.0, yaw: None, score: 1.0 }
    }
}

/// The keys, and a bar of the keys' shape in the mug's albedo (as grey as the
/// keys to the eye, brighter: 0.88 against 0.60), each alone in plain view,
/// flat and tilted by 20 degrees, named the keys by a classifier that names
/// everything so: only the appearance check tells them apart.
#[test]
fn a_bar_of_the_keys_shape_in_the_mugs_grey_is_no_candidate_by_its_appearance() {
    let text = format!(
        "{}\n[[objects]]\nname = \"bar\"\nshape = \"box\"\nsize = [0.06, 0.03, 0.02]\nmass = 0.05\ncolour = [0.88, 0.88, 0.85]\n",
        super::objects::DEFAULT_OBJECTS
    );
    let with_bar = ObjectDb::parse(&text).unwrap();
    let env = Clutter::new(ClutterConfig::default()).unwrap();
    let (keys, bar) = (env.target_model, with_bar.index_of("bar").unwrap());
    let albedo = env.db.models[keys].colour;
    let tolerance = 0.1;
    let mut cfg = env.cfg.perception.clone();
    cfg.size_rule = "box".into();
    for (k, tilt) in [0.0f32, 0.35].into_iter().enumerate() {
        for model in [keys, bar] {
            let h = with_bar.models[model].height();
            let at = ObjState {
                model,
                translation: [0.4, h / 2.0 + 0.02 * tilt, 0.3],
                rotation: (Quat::from_rotation_y(0.4) * Quat::from_rotation_x(tilt)).to_array(),
                discarded: false,
            };
            let snap = Snapshot { objects: vec![at], target: 0 };
            let world = World::build(&with_bar, &snap, env.workspace(), &env.cfg.physics);
            let img = env.camera.render(&world, 0).image;
            let name = &with_bar.models[model].name;
            let mut seen = |tol: f32| {
                cfg.appearance_tolerance = tol;
                let p =
                    super::perception::Perceiver { cfg: &cfg, classifier: &Names(keys), ..env.perceiver() }
                        .perceive(&img, 0);
                assert_eq!(p.detections.len(), 1, "case {k}, {name}: {:?}", p.detections);
                (p.appearance(0, albedo, &env.camera, cfg.normal_window).unwrap(), p.candidates.len())
            };
            let (r, without) = seen(0.0);
            let (_, with) = seen(tolerance);
            // The keys against their own albedo differ by the colour noise
            // (0.02 a channel: the largest of three has its median at 0.025)
            // and the normals' error; the bar by 0.28 times the light: 0.27
            // on a face turned up, and at least its ambient share (0.35 of
            // it, 0.098) on any face.
            assert_eq!(without, 1, "case {k}: {name} is a candidate without the check");
            if model == keys {
                assert!(r < tolerance, "case {k}: the keys' residual {r}");
                assert_eq!(with, 1, "case {k}: the keys are a candidate with the check");
            } else {
                assert!(r > tolerance, "case {k}: the bar's residual {r}");
                assert_eq!(with, 0, "case {k}: the bar is no candidate by its appearance");
            }
        }
    }
}

/// A confident declaration with no grasp on it: without `robot.singulate`
/// the retrieval is refused and nothing is done; with it, on the same
/// scene, the retrieval pushes the target (one action, a push) instead of
/// being refused, and judges the scene after it once more, without a
/// second push.
#[test]
fn a_declared_target_with_no_grasp_is_pushed_instead_of_refused() {
    use super::robot::Primitive;
    let event = |env: &Clutter, name: &str| env.events().iter().find(|e| e.0 == name).map_or(0, |e| e.1);
    let mut cfg = ClutterConfig::default();
    cfg.scene.require_hidden = false;
    cfg.robot.singulate = false;
    let mut plain = Clutter::new(cfg.clone()).unwrap();
    cfg.robot.singulate = true;
    let mut pushing = Clutter::new(cfg).unwrap();
    let seed = (0..60u64)
        .find(|&s| {
            plain.reset(s);
            event(&plain, "retrievals-refused") == 1
        })
        .expect("in 60 heaps with the keys in view, one where they are declared with no grasp on them");
    assert_eq!(
        (plain.actions_taken(), plain.last_singulation()),
        (0, None),
        "seed {seed}: refused, nothing done"
    );
    pushing.reset(seed);
    let push = pushing.last_singulation().expect("a singulating push");
    assert!(matches!(push.primitive, Primitive::Push(_)), "{push:?}");
    assert_eq!(event(&pushing, "singulations"), 1);
    // Then, seen anew, the keys are grasped, refused or (no longer confident) left: once at most.
    assert!(event(&pushing, "retrievals-refused") + event(&pushing, "retrievals") <= 1);
    assert_eq!(pushing.actions_taken(), 1 + event(&pushing, "retrievals"), "the push is an action");
}

/// A push the heap held back is predicted to change nothing: after a push
/// that left its object within [`HELD`](super::lookahead::HELD) of
/// `push_distance` of where it acted, the same push on that object predicts
/// the image as it is, so it sees past no pose of the hypothesis set; a push
/// the other way, a pick, or a last push that moved the object further is
/// predicted as with no last push.
#[test]
fn a_push_the_heap_held_back_is_predicted_to_change_nothing() {
    use super::env::{ClutterAction, ClutterState};
    use super::lookahead::{HeapModel, HELD};
    use super::robot::Primitive;
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    env.reset(3);
    let model = HeapModel::new(&env.cfg).unwrap();
    let mut s = env.state().clone();
    let a = *s.feasible.iter().find(|a| matches!(a.primitive, Primitive::Push(_))).unwrap();
    let Primitive::Push(k) = a.primitive else { unreachable!("a push") };
    let (ux, uz) = a.primitive.direction().unwrap();
    let (x, z) = (s.percept.detections[a.detection].x, s.percept.detections[a.detection].z);
    let l = env.cfg.robot.push_distance;
    let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
    let other = ClutterAction { primitive: Primitive::Push((k + 2) % 4), ..a };
    let pick = ClutterAction { primitive: Primitive::Pick, ..a };
    let free: Vec<_> = [a, other, pick].iter().map(|b| bits(&model.predict(&s, b))).collect();
    assert_ne!(free[0], bits(&s.depth), "a push moves what it pushes");
    // The last push, the same way, acted `moved` behind where the object is now.
    let pushed = |s: &mut ClutterState, moved: f32| {
        let (ax, az) = (x - ux * moved, z - uz * moved);
        s.last = Some((ax, az));
        s.last_push = Some((ax + ux * l, az + uz * l, k));
    };
    pushed(&mut s, 0.9 * HELD * l);
    assert!(model.held(&s, &a));
    assert_eq!(bits(&model.predict(&s, &a)), bits(&s.depth), "held back: the image as it is");
    assert_eq!(model.seen_past(&s, &[a])[0].1, 0, "the image as it is sees past no pose of the set");
    assert!(!model.held(&s, &other) && !model.held(&s, &pick));
    assert_eq!(bits(&model.predict(&s, &other)), free[1]);
    assert_eq!(bits(&model.predict(&s, &pick)), free[2]);
    pushed(&mut s, 1.1 * HELD * l);
    assert!(!model.held(&s, &a));
    assert_eq!(bits(&model.predict(&s, &a)), free[0], "moved further: predicted as before");
}

/// `candidate_names` names every candidate feature once, as many as
/// `candidate_dim` under every combination of the optional features, and
/// the names sit where the features are: "pick" and "arm" read what the
/// candidate is, and a pick's template cells are the object's template in
/// the table's frame, cell by cell.
#[test]
fn every_candidate_feature_has_one_name_where_it_sits() {
    use super::actions::{ClutterActions, ClutterFeatures};
    use super::robot::Primitive;
    use hypodagger::{LocalActionSpace, Scope};
    let mut env = Clutter::new(ClutterConfig::default()).unwrap();
    env.reset(3);
    let s = env.state().clone();
    let model = super::lookahead::HeapModel::new(&env.cfg).unwrap();
    for bits in 0..32u8 {
        let on = |k: u8| bits & (1 << k) != 0;
        let features = ClutterFeatures {
            aligned: on(0),
            grasp_channel: on(1),
            memory: on(2),
            centre: on(3),
            lookahead: on(4),
            ..ClutterFeatures::default()
        };
        let space = ClutterActions::new(features, model.clone());
        let names = space.candidate_names();
        assert_eq!(names.len(), space.candidate_dim(), "features {bits:05b}");
        let unique: std::collections::HashSet<&String> = names.iter().collect();
        assert_eq!(unique.len(), names.len(), "features {bits:05b}: a name twice");
        let (mut acts, mut feats) = (Vec::new(), Vec::new());
        space.candidates(&s, Scope::Global, &mut acts, &mut feats);
        assert!(!acts.is_empty());
        assert_eq!(feats.len(), acts.len() * names.len());
        let at = |n: &str| names.iter().position(|x| x == n).unwrap_or_else(|| panic!("no feature {n}"));
        let pick = if on(0) { at("pick") } else { at(&Primitive::Pick.name()) };
        let maps = super::actions::coarse_maps(&s, &space.features);
        for (i, a) in acts.iter().enumerate() {
            let row = &feats[i * names.len()..(i + 1) * names.len()];
            assert_eq!(row[pick], f64::from(u8::from(a.primitive == Primitive::Pick)));
            assert_eq!(row[at("arm")], f64::from(a.arm));
            if a.primitive == Primitive::Pick {
                let d = &s.percept.detections[a.detection];
                let mut t = Vec::new();
                space.template(&maps, d.x, d.z, &mut t);
                assert_eq!(&row[..t.len()], &t[..]);
                assert!(names[t.len() - 1].starts_with(if on(1) { "graspable[" } else { "edge[" }));
            }
        }
    }
}
