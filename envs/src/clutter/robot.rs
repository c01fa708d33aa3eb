//! The dual-arm robot: two arms at the robot's side of the table with reach
//! limits, and two action primitives executed in the physics engine — a top
//! grasp planned from perception ([`super::grasp`]) by a parallel-jaw
//! gripper (a kinematic palm that collides and two finger bodies on
//! force-limited prismatic joints) that lifts an object by friction and, if
//! it holds, carries it over the wall to a discard area off the table; and
//! a push with a kinematic finger.

use super::grasp::GraspPlan;
use super::objects::ObjectDb;
use super::scene::{PhysicsConfig, Quat, Snapshot, Workspace, World, CONTACT_ONLY, V3};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Robot settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Arm bases on the table plane (x, z): the robot's right arm, then its
    /// left (it faces +z with y up, so +x is on its left: the default puts
    /// arm 0 at the smaller x).
    pub bases: [[f32; 2]; 2],
    /// Each arm is a planar two-link chain about the vertical (a SCARA: the
    /// gripper's height is its own prismatic axis): upper arm and forearm
    /// lengths, metres.
    pub links: [f32; 2],
    /// The shoulder's range, degrees from +z (straight over the table),
    /// positive towards +x.
    pub shoulder_deg: [f32; 2],
    /// The elbow's range, degrees (0: the forearm straight on).
    pub elbow_deg: [f32; 2],
    /// Widest object the gripper closes on, metres.
    pub gripper_width: f32,
    /// How far past its first contact the finger pushes, metres.
    pub push_distance: f32,
    pub finger_radius: f32,
    /// Finger speed, metres per second.
    pub push_speed: f32,
    /// Force of each gripper finger's motor when it closes, newtons.
    pub grip_force: f32,
    /// Gripper fingers: thickness (along closing), width and length, metres.
    pub finger_size: [f32; 3],
    pub finger_friction: f32,
    /// The fingertips go this far below the top seen at the grasp point, metres.
    pub grasp_depth: f32,
    /// A grasp holds if the object rises with the gripper this high, metres.
    pub lift_height: f32,
    /// A confident declaration with no grasp planned on it (the target
    /// boxed in by its neighbours): the retrieval first pushes the target
    /// once, `push_distance`, the way the agent's maps show freest
    /// ([`super::env::Clutter`]'s singulation), and plans again.
    pub singulate: bool,
}

impl RobotConfig {
    /// Inverse kinematics of arm `arm` for its wrist over table point (x, z):
    /// the (shoulder, elbow) angles in radians, within the joints' limits,
    /// of the two solutions (elbow either way) the one with the smaller
    /// elbow bend; `None` when no solution is within them.
    pub fn ik(&self, arm: u8, x: f32, z: f32) -> Option<[f32; 2]> {
        let b = self.bases.get(arm as usize)?;
        let (dx, dz) = (x - b[0], z - b[1]);
        let [l1, l2] = self.links;
        let d2 = dx * dx + dz * dz;
        let c = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(-1.0..=1.0).contains(&c) {
            return None;
        }
        let within = |a: f32, r: [f32; 2]| a >= r[0].to_radians() - 1e-6 && a <= r[1].to_radians() + 1e-6;
        let bearing = dx.atan2(dz);
        let mut best: Option<[f32; 2]> = None;
        for elbow in [c.acos(), -c.acos()] {
            let shoulder = bearing - (l2 * elbow.sin()).atan2(l1 + l2 * elbow.cos());
            let shoulder = super::vision::wrap(shoulder);
            if within(shoulder, self.shoulder_deg)
                && within(elbow, self.elbow_deg)
                && best.is_none_or(|b| elbow.abs() < b[1].abs())
            {
                best = Some([shoulder, elbow]);
            }
        }
        best
    }

    /// Where the wrist of arm `arm` is at joint angles `q` (forward kinematics).
    pub fn wrist(&self, arm: u8, q: [f32; 2]) -> Option<(f32, f32)> {
        let b = self.bases.get(arm as usize)?;
        let [l1, l2] = self.links;
        let (a1, a2) = (q[0], q[0] + q[1]);
        Some((b[0] + l1 * a1.sin() + l2 * a2.sin(), b[1] + l1 * a1.cos() + l2 * a2.cos()))
    }

    /// Why arm `arm` cannot reach table point (x, z) (`what` names it), if it cannot.
    pub fn out_of_reach(&self, arm: u8, x: f32, z: f32, what: &str) -> Option<String> {
        if self.bases.get(arm as usize).is_none() {
            return Some(format!("arm {arm} does not exist"));
        }
        self.ik(arm, x, z).is_none().then(|| {
            format!("{what} ({x:.2}, {z:.2}) is out of arm {arm}'s reach (no joint angles within its limits)")
        })
    }
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            bases: [[0.22, -0.12], [0.58, -0.12]],
            links: [0.42, 0.38],
            shoulder_deg: [-110.0, 110.0],
            elbow_deg: [-150.0, 150.0],
            gripper_width: 0.10,
            push_distance: 0.10,
            finger_radius: 0.01,
            push_speed: 0.25,
            grip_force: 10.0,
            finger_size: [0.01, 0.02, 0.06],
            finger_friction: 1.0,
            grasp_depth: 0.03,
            lift_height: 0.12,
            singulate: true,
        }
    }
}

/// An action primitive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Primitive {
    /// Top grasp, lift, drop in the discard area.
    Pick,
    /// Push along +x, +z (away from the robot), -x or -z.
    Push(u8),
}

impl Primitive {
    pub const ALL: [Primitive; 5] =
        [Primitive::Pick, Primitive::Push(0), Primitive::Push(1), Primitive::Push(2), Primitive::Push(3)];

    pub fn index(self) -> usize {
        match self {
            Primitive::Pick => 0,
            Primitive::Push(d) => 1 + d as usize,
        }
    }

    /// Unit push direction on the table plane (x, z).
    pub fn direction(self) -> Option<(f32, f32)> {
        match self {
            Primitive::Pick => None,
            Primitive::Push(d) => Some([(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][d as usize % 4]),
        }
    }

    /// Relative cost: a pick moves an arm much further than a push.
    pub fn cost(self) -> f32 {
        match self {
            Primitive::Pick => 2.0,
            Primitive::Push(_) => 1.0,
        }
    }

    pub fn name(self) -> String {
        match self {
            Primitive::Pick => "pick".into(),
            Primitive::Push(d) => format!("push-{}", ["+x", "+z", "-x", "-z"][d as usize % 4]),
        }
    }
}

/// How a grasp went.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Grasp {
    /// The object rose with the gripper and was carried out of the workspace.
    Held,
    /// The object rose with the gripper but slipped out on the way, back into the workspace.
    Dropped,
    /// The fingers closed but the object stayed (pinned, too heavy, slipped
    /// out, or the fingers met something else); the gripper let go.
    Failed,
}

/// What an action did, for traces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Executed {
    /// The object the gripper closed on or the finger first met (`None`: nothing).
    pub object: Option<usize>,
    pub steps: usize,
    /// A pick's outcome (`None`: a push, or nothing under the gripper).
    #[serde(default)]
    pub grasp: Option<Grasp>,
    /// A pick that lifted an object: the scene at the top of the lift, the object in the gripper.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lifted: Option<Lifted>,
}

/// The scene at the top of a lift, with the gripper and the object it holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lifted {
    /// Every object's pose then (the held one in the gripper).
    pub snapshot: Snapshot,
    /// The held object.
    pub object: usize,
    /// Poses (translation, quaternion x y z w) of the palm and the two fingers.
    pub palm: ([f32; 3], [f32; 4]),
    pub fingers: [([f32; 3], [f32; 4]); 2],
    /// The grasp's planned opening, metres.
    pub opening: f32,
}

impl Lifted {
    /// The gripper's boxes: (centre, rotation, half extents) of the palm and the fingers.
    pub fn boxes(&self, cfg: &RobotConfig) -> Vec<(V3, Quat, V3)> {
        let [t, fw, fl] = cfg.finger_size;
        let open = self.opening / 2.0 + t / 2.0;
        let rot = |q: [f32; 4]| rapier3d::math::Rotation::from_array(q);
        let palm_rot = rot(self.palm.1);
        let mut v = vec![(
            V3::from_array(self.palm.0) + palm_rot * V3::new(0.0, 0.01, 0.0),
            palm_rot,
            V3::new(open + t / 2.0, 0.01, fw / 2.0),
        )];
        for f in &self.fingers {
            v.push((V3::from_array(f.0), rot(f.1), V3::new(t / 2.0, fl / 2.0, fw / 2.0)));
        }
        v
    }

    /// The world at that moment: the objects as they were and the gripper's
    /// boxes as fixed bodies (which cameras see, and no object).
    pub fn world(&self, db: &ObjectDb, ws: Workspace, phys: &PhysicsConfig, cfg: &RobotConfig) -> World {
        let mut w = World::build(db, &self.snapshot, ws, phys);
        for (centre, rot, half) in self.boxes(cfg) {
            let b = w
                .physics
                .insert_body(RigidBodyBuilder::fixed().pose(rapier3d::math::Pose::from_parts(centre, rot)));
            w.physics.insert_collider(ColliderBuilder::cuboid(half.x, half.y, half.z).user_data(0), Some(b));
        }
        // Into the broad phase, for the camera's rays.
        w.physics.step();
        w
    }
}

fn step_kinematic(w: &mut World, h: RigidBodyHandle, to: V3) {
    w.physics.bodies[h].set_next_kinematic_translation(to);
    w.physics.step();
}

/// A held object is carried this much higher than it was lifted, clear of the heap, metres.
pub const CARRY_CLEARANCE: f32 = 0.2;
/// Average speed of the carry, metres per second.
pub const CARRY_SPEED: f32 = 0.6;
/// Solver iterations while the gripper holds or closes (see [`pick`]).
pub const GRASP_SOLVER_ITERATIONS: usize = 12;
/// How fast each finger's servo target closes, m/s (a gripper's closing
/// speed: released at once, the motors slam the fingers shut at metres a
/// second, and a light object between them is knocked out).
pub const CLOSE_SPEED: f32 = 0.1;

/// The object a collider belongs to (`None`: the table, a wall, the robot).
fn object_of(ud: u128) -> Option<usize> {
    let i = ud & !CONTACT_ONLY;
    (i > 0).then(|| (i - 1) as usize)
}

/// Execute a planned top grasp ([`super::grasp::plan`]) with the
/// parallel-jaw gripper: the palm (a kinematic box that collides) comes down
/// with the fingers open to `g.opening` across `g.closing`, until the
/// fingertips are at `g.tip`; the fingers close with `grip_force` each and
/// the gripper lifts by `lift_height`. Whatever the palm and fingers meet
/// on the way reacts as the physics says; nothing here looks at the scene.
/// If an object rose with the gripper it is carried, still held by
/// friction, over the wall to `discard` (x, z, off the table) and let go:
/// once it lands outside the workspace it is out of play (removed from the
/// world); should it not land there (it met something on the way) it stays
/// where it falls ([`Grasp::Dropped`]). If nothing rose the gripper opens and withdraws
/// ([`Grasp::Failed`]). `before` is the snapshot `w` was built from (for
/// [`Executed::lifted`]).
pub fn pick(
    w: &mut World,
    before: &Snapshot,
    g: &GraspPlan,
    discard: (f32, f32),
    cfg: &RobotConfig,
) -> Executed {
    use rapier3d::dynamics::{JointAxis, PrismaticJointBuilder};
    let [t, fw, fl] = cfg.finger_size;
    let close = V3::new(g.closing.cos(), 0.0, g.closing.sin());
    let rot = rapier3d::math::Rotation::from_rotation_arc(V3::X, close);
    let open = g.opening / 2.0 + t / 2.0;
    let above = V3::new(g.x, g.top.max(w.workspace.walls) + 0.05 + fl, g.z);
    let down = V3::new(g.x, g.tip + fl, g.z);
    let palm = w.physics.insert_body(
        RigidBodyBuilder::kinematic_position_based().pose(rapier3d::math::Pose::from_parts(above, rot)),
    );
    // The palm: a plate over both fingers, from the fingers' tops up 2 cm.
    w.physics.insert_collider(
        ColliderBuilder::cuboid(open + t / 2.0, 0.01, fw / 2.0)
            .translation(V3::new(0.0, 0.01, 0.0))
            .friction(0.5)
            .user_data(0),
        Some(palm),
    );
    // A stiff position servo (N/m, N s/m) whose force the motor caps at `grip_force`.
    let (stiffness, damping) = (5000.0, 50.0);
    let mut fingers = Vec::new();
    for side in [-1.0f32, 1.0] {
        let at = above + rot * V3::new(side * open, -fl / 2.0, 0.0);
        let f = w.physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(rapier3d::math::Pose::from_parts(at, rot))
                .gravity_scale(0.0)
                .can_sleep(false)
                .ccd_enabled(true),
        );
        let c = w.physics.insert_collider(
            ColliderBuilder::cuboid(t / 2.0, fl / 2.0, fw / 2.0)
                .mass(0.05)
                .friction(cfg.finger_friction)
                .user_data(0),
            Some(f),
        );
        let joint = PrismaticJointBuilder::new(V3::X)
            .local_anchor1(V3::ZERO)
            .local_anchor2(V3::new(0.0, fl / 2.0, 0.0))
            .limits([-open - 0.01, open + 0.01])
            .motor_model(rapier3d::dynamics::MotorModel::ForceBased)
            .motor_position(side * open, stiffness, damping)
            .motor_max_force(cfg.grip_force)
            .contacts_enabled(false);
        let j = w.physics.insert_impulse_joint(palm, f, joint);
        fingers.push((f, c, j, side));
    }
    let start: Vec<Option<f32>> =
        w.bodies.iter().map(|h| h.map(|h| w.physics.bodies[h].translation().y)).collect();
    let mut steps = 0;
    // A straight move at `speed` on average, easing in and out (a smoothstep
    // profile: what is held is not jerked off the fingers).
    let move_palm = |w: &mut World, to: V3, speed: f32, steps: &mut usize| {
        let from = w.physics.bodies[palm].translation();
        let dt = w.physics.integration_parameters.dt;
        let n = (((to - from).length() / (speed * dt)).ceil() as usize).max(1);
        for i in 1..=n {
            let s = i as f32 / n as f32;
            w.physics.bodies[palm].set_next_kinematic_translation(from.lerp(to, s * s * (3.0 - 2.0 * s)));
            w.physics.step();
        }
        *steps += n;
    };
    // The fingers' servo targets at `shut` of the way from open (0) to closed (1).
    let set_fingers = |w: &mut World, shut: f32| {
        for &(_, _, j, side) in &fingers {
            let target = side * open * (1.0 - shut);
            if let Some(joint) = w.physics.impulse_joints.get_mut(j, true) {
                joint.data.set_motor_position(JointAxis::LinX, target, stiffness, damping);
            }
        }
    };
    move_palm(w, down, 0.5, &mut steps);
    // A squeeze between two servoed fingers needs more of the solver than
    // resting contact: at rapier's default 4 iterations, 50 g keys gripped
    // with 10 N were squeezed out of the fingers in 8 of 12 grasps
    // (`keys_in_the_open_are_planned_on_and_carried_out`); at 12, none.
    let iterations = w.physics.integration_parameters.num_solver_iterations;
    w.physics.integration_parameters.num_solver_iterations = GRASP_SOLVER_ITERATIONS;
    let dt = w.physics.integration_parameters.dt;
    let n = ((open / (CLOSE_SPEED * dt)).ceil() as usize).max(1);
    for i in 1..=n {
        set_fingers(w, i as f32 / n as f32);
        w.physics.step();
    }
    for _ in 0..40 {
        w.physics.step();
    }
    steps += n + 40;
    // What the fingers touch once closed.
    let touched = fingers.iter().find_map(|&(_, c, _, _)| {
        w.physics.contact_pairs_with(c).filter(|p| p.has_any_active_contact()).find_map(|p| {
            let other = if p.collider1 == c { p.collider2 } else { p.collider1 };
            object_of(w.physics.colliders[other].user_data)
        })
    });
    let top = down + V3::new(0.0, cfg.lift_height, 0.0);
    move_palm(w, top, 0.3, &mut steps);
    // Held: the object that rose most with the gripper, by at least 70% of the lift.
    let rise = |w: &World, k: usize| {
        let (Some(h), Some(y0)) = (w.bodies[k], start[k]) else { return f32::MIN };
        w.physics.bodies[h].translation().y - y0
    };
    let held = (0..w.bodies.len())
        .filter(|&k| rise(w, k) > cfg.lift_height * 0.7)
        .max_by(|&a, &b| rise(w, a).total_cmp(&rise(w, b)));
    let pose = |w: &World, h: RigidBodyHandle| {
        let b = &w.physics.bodies[h];
        (b.translation().to_array(), b.rotation().normalize().to_array())
    };
    let lifted = held.map(|k| Lifted {
        snapshot: w.snapshot(before),
        object: k,
        palm: pose(w, palm),
        fingers: [pose(w, fingers[0].0), pose(w, fingers[1].0)],
        opening: g.opening,
    });
    let grasp = match held {
        Some(k) => {
            // Over the wall and out to the discard area, then let go.
            // Held by friction, it is from here on fixed to the palm (a grasp
            // constraint, as simulators attach a secured grasp: the solver's
            // friction creeps over seconds), and carried up clear of the heap,
            // over the wall and out, pushing what it meets.
            let h = w.bodies[k].expect("a held object is in the world");
            let rel = w.physics.bodies[palm].position().inverse() * *w.physics.bodies[h].position();
            let fix = w.physics.insert_impulse_joint(
                palm,
                h,
                rapier3d::dynamics::FixedJointBuilder::new()
                    .local_frame1(rel)
                    .local_frame2(rapier3d::math::Pose::IDENTITY)
                    .contacts_enabled(false),
            );
            let carry = top.y.max(w.workspace.walls + cfg.lift_height + fl) + CARRY_CLEARANCE;
            move_palm(w, V3::new(top.x, carry, top.z), CARRY_SPEED, &mut steps);
            move_palm(w, V3::new(discard.0, carry, discard.1), CARRY_SPEED, &mut steps);
            w.physics.remove_impulse_joint(fix);
            set_fingers(w, 0.0);
            for _ in 0..60 {
                w.physics.step();
            }
            steps += 60;
            let h = w.bodies[k].expect("a held object is in the world");
            let p = w.physics.bodies[h].translation();
            let [tw, td] = w.workspace.table;
            if p.x < 0.0 || p.z < 0.0 || p.x > tw || p.z > td {
                w.physics.remove_body(h);
                w.bodies[k] = None;
                Grasp::Held
            } else {
                Grasp::Dropped
            }
        }
        None => {
            set_fingers(w, 0.0);
            for _ in 0..20 {
                w.physics.step();
            }
            steps += 20;
            Grasp::Failed
        }
    };
    for (f, _, _, _) in fingers {
        w.physics.remove_body(f);
    }
    w.physics.remove_body(palm);
    w.physics.integration_parameters.num_solver_iterations = iterations;
    Executed { object: held.or(touched), steps, grasp: Some(grasp), lifted }
}

/// A straight finger stroke on the table plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stroke {
    /// The point pushed through (x, z) and the finger height.
    pub x: f32,
    pub z: f32,
    pub y: f32,
    pub dir: (f32, f32),
    /// The finger starts this far behind the point.
    pub start_back: f32,
    /// Stroke length, metres.
    pub length: f32,
}

/// Push with a kinematic finger along `s`.
pub fn push(w: &mut World, s: Stroke, cfg: &RobotConfig) -> Executed {
    let Stroke { x, z, y, dir, start_back, length } = s;
    let d = V3::new(dir.0, 0.0, dir.1);
    let start = V3::new(x, y, z) - d * start_back;
    let end = start + d * length;
    let first = {
        let ray = Ray::new(start, d);
        w.sensing().cast_ray(&ray, length, true).and_then(|(h, _)| {
            let ud = w.physics.colliders[h].user_data;
            (ud > 0).then(|| (ud - 1) as usize)
        })
    };
    let finger = w.physics.insert_body(RigidBodyBuilder::kinematic_position_based().translation(start));
    w.physics
        .insert_collider(ColliderBuilder::ball(cfg.finger_radius).friction(0.3).user_data(0), Some(finger));
    let dt = w.physics.integration_parameters.dt;
    let n = ((length / (cfg.push_speed * dt)).ceil() as usize).max(1);
    for i in 1..=n {
        step_kinematic(w, finger, start.lerp(end, i as f32 / n as f32));
    }
    w.physics.remove_body(finger);
    Executed { object: first, steps: n, grasp: None, lifted: None }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The arm's inverse kinematics solves what its forward kinematics
    /// reaches: joint angles within the limits put the wrist back on the
    /// point; points past the chain's length, or behind the shoulder's
    /// range, have no solution; and every point of the default bin is
    /// within one arm's reach.
    #[test]
    fn inverse_kinematics_inverts_the_chain_within_its_limits() {
        let r = RobotConfig::default();
        let mut solved = 0;
        for i in 0..41 {
            for j in 0..31 {
                let (x, z) = (i as f32 * 0.02, j as f32 * 0.02);
                let mut any = false;
                for arm in 0..2u8 {
                    if let Some(q) = r.ik(arm, x, z) {
                        let (wx, wz) = r.wrist(arm, q).unwrap();
                        assert!(
                            (wx - x).abs() < 1e-4 && (wz - z).abs() < 1e-4,
                            "arm {arm} at ({x}, {z}): {q:?}"
                        );
                        assert!(q[0].to_degrees() >= r.shoulder_deg[0] - 1e-3);
                        assert!(q[0].to_degrees() <= r.shoulder_deg[1] + 1e-3);
                        assert!(q[1].to_degrees().abs() <= 150.0 + 1e-3);
                        any = true;
                        solved += 1;
                    }
                }
                assert!(any, "({x}, {z}) in the bin is out of both arms' reach");
            }
        }
        assert!(solved > 41 * 31, "both arms reach much of the bin");
        let b = r.bases[0];
        let long = r.links[0] + r.links[1];
        assert!(r.ik(0, b[0], b[1] + long - 0.001).is_some());
        assert!(r.ik(0, b[0], b[1] + long + 0.001).is_none(), "past the chain's length");
        assert!(r.ik(0, b[0], b[1] - 0.3).is_none(), "behind the shoulder's range");
        assert!(r.out_of_reach(0, b[0], b[1] - 0.3, "x").unwrap().contains("out of arm 0's reach"));
        assert!(r.out_of_reach(2, 0.4, 0.3, "x").unwrap().contains("does not exist"));
    }
}
