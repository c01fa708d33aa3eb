//! The dual-arm robot: two arms at the robot's side of the table with reach
//! limits, and two action primitives executed in the physics engine — a top
//! grasp by a parallel-jaw gripper (two finger bodies on force-limited
//! prismatic joints) that lifts an object by friction and, if it holds,
//! drops it in a discard area off the table; and a push with a kinematic
//! finger.

use super::scene::{World, V3};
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
    /// Horizontal reach of each arm from its base, metres.
    pub reach: f32,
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
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            bases: [[0.22, -0.12], [0.58, -0.12]],
            reach: 0.62,
            gripper_width: 0.10,
            push_distance: 0.10,
            finger_radius: 0.01,
            push_speed: 0.25,
            grip_force: 10.0,
            finger_size: [0.01, 0.02, 0.06],
            finger_friction: 1.0,
            grasp_depth: 0.03,
            lift_height: 0.12,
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
    /// The object rose with the gripper and was discarded.
    Held,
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
}

fn step_kinematic(w: &mut World, h: RigidBodyHandle, to: V3) {
    w.physics.bodies[h].set_next_kinematic_translation(to);
    w.physics.step();
}

/// Grasp whatever is under (x, z) from the top with the parallel-jaw
/// gripper, closing across `axis` (the long axis seen on the table plane,
/// radians from +x towards +z): the open fingers descend to `grasp_depth`
/// below the top seen there, close with `grip_force` each, and lift by
/// `lift_height`. Whatever the fingers meet on the way reacts as the
/// physics says. If the object rose with them it is taken off to the
/// discard area (removed from the world); else the gripper opens and
/// withdraws, and the grasp is reported [`Grasp::Failed`].
pub fn pick(w: &mut World, x: f32, z: f32, axis: f32, cfg: &RobotConfig) -> Executed {
    use rapier3d::dynamics::{JointAxis, PrismaticJointBuilder};
    let none = Executed { object: None, steps: 0, grasp: None };
    let Some((k, top)) = w.look_down(x, z) else { return none };
    let Some(h) = w.bodies[k] else { return none };
    let [t, fw, fl] = cfg.finger_size;
    let close = V3::new(-axis.sin(), 0.0, axis.cos());
    let rot = rapier3d::math::Rotation::from_rotation_arc(V3::X, close);
    let open = cfg.gripper_width / 2.0 + t / 2.0 + 0.002;
    let tip = (top - cfg.grasp_depth).max(0.004);
    let above = V3::new(x, top + 0.05 + fl, z);
    let down = V3::new(x, tip + fl, z);
    let palm = w.physics.insert_body(
        RigidBodyBuilder::kinematic_position_based().pose(rapier3d::math::Pose::from_parts(above, rot)),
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
        w.physics.insert_collider(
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
            .motor_max_force(cfg.grip_force);
        let j = w.physics.insert_impulse_joint(palm, f, joint);
        fingers.push((f, j, side));
    }
    let start_y = w.physics.bodies[h].translation().y;
    let mut steps = 0;
    let move_palm = |w: &mut World, to: V3, speed: f32, steps: &mut usize| {
        let from = w.physics.bodies[palm].translation();
        let dt = w.physics.integration_parameters.dt;
        let n = (((to - from).length() / (speed * dt)).ceil() as usize).max(1);
        for i in 1..=n {
            w.physics.bodies[palm].set_next_kinematic_translation(from.lerp(to, i as f32 / n as f32));
            w.physics.step();
        }
        *steps += n;
    };
    let set_fingers = |w: &mut World, closed: bool| {
        for &(_, j, side) in &fingers {
            let target = if closed { 0.0 } else { side * open };
            if let Some(joint) = w.physics.impulse_joints.get_mut(j, true) {
                joint.data.set_motor_position(JointAxis::LinX, target, stiffness, damping);
            }
        }
    };
    move_palm(w, down, 0.5, &mut steps);
    set_fingers(w, true);
    for _ in 0..40 {
        w.physics.step();
    }

    steps += 40;
    move_palm(w, down + V3::new(0.0, cfg.lift_height, 0.0), 0.3, &mut steps);
    let held = w.physics.bodies[h].translation().y > start_y + cfg.lift_height * 0.7;

    if held {
        w.physics.remove_body(h);
        w.bodies[k] = None;
    } else {
        set_fingers(w, false);
        for _ in 0..20 {
            w.physics.step();
        }
        steps += 20;
    }
    for (f, _, _) in fingers {
        w.physics.remove_body(f);
    }
    w.physics.remove_body(palm);
    Executed { object: Some(k), steps, grasp: Some(if held { Grasp::Held } else { Grasp::Failed }) }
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
    Executed { object: first, steps: n, grasp: None }
}
