//! The dual-arm robot: two arms at the robot's side of the table with reach
//! limits, and two action primitives executed in the physics engine — a top
//! grasp that lifts an object and drops it in a discard area off the table,
//! and a push with a kinematic finger.

use super::scene::{World, V3};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Robot settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Arm bases on the table plane (x, z), left then right.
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

/// What an action did, for traces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Executed {
    /// The object the gripper closed on or the finger first met (`None`: nothing).
    pub object: Option<usize>,
    pub steps: usize,
}

fn step_kinematic(w: &mut World, h: RigidBodyHandle, to: V3) {
    w.physics.bodies[h].set_next_kinematic_translation(to);
    w.physics.step();
}

/// Which object a vertical ray down at (x, z) meets first.
pub fn object_at(w: &World, x: f32, z: f32) -> Option<usize> {
    let ray = Ray::new(V3::new(x, 1.0, z), V3::new(0.0, -1.0, 0.0));
    let (h, _) = w.physics.query_pipeline().cast_ray(&ray, 2.0, true)?;
    let ud = w.physics.colliders[h].user_data;
    (ud > 0).then(|| (ud - 1) as usize)
}

/// Grasp whatever is under (x, z) from the top, lift it clear and carry it to
/// the discard area; the rest of the scene reacts as the physics says.
pub fn pick(w: &mut World, x: f32, z: f32, discard: V3) -> Executed {
    let Some(k) = object_at(w, x, z) else { return Executed { object: None, steps: 0 } };
    let Some(h) = w.bodies[k] else { return Executed { object: None, steps: 0 } };
    w.physics.bodies[h].set_body_type(RigidBodyType::KinematicPositionBased, true);
    let start = w.physics.bodies[h].translation();
    let lift = V3::new(start.x, 0.45, start.z);
    let mut steps = 0;
    for (from, to, n) in [(start, lift, 60), (lift, V3::new(discard.x, 0.45, discard.z), 60)] {
        for i in 1..=n {
            step_kinematic(w, h, from.lerp(to, i as f32 / n as f32));
            steps += 1;
        }
    }
    w.physics.remove_body(h);
    w.bodies[k] = None;
    Executed { object: Some(k), steps }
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
        w.physics.query_pipeline().cast_ray(&ray, length, true).and_then(|(h, _)| {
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
    Executed { object: first, steps: n }
}
