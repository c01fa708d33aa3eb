//! The physical scene: a table, clutter objects and the target in a rapier3d
//! world (y up, the table top at y = 0 spanning x in [0, width] and z in
//! [0, depth]; the robot and camera stand at z < 0).
//!
//! A scene's state between actions is a [`Snapshot`] of every object's pose.
//! Each action builds the physics world from the snapshot, runs it and
//! settles it, so an expert that looks ahead (the oracle) runs exactly the
//! physics the env will. Dynamic bodies never sleep (`can_sleep(false)`): a
//! slow kinematic finger would pass through sleeping bodies otherwise.

use super::objects::{Geometry, ObjectDb, ObjectModel};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

pub type V3 = rapier3d::math::Vector;
pub type Quat = rapier3d::math::Rotation;

/// Physics settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// Time step, seconds.
    pub dt: f32,
    /// At most this many steps to settle after a reset or an action.
    pub settle_steps: usize,
    pub friction: f32,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig { dt: 1.0 / 120.0, settle_steps: 480, friction: 0.6 }
    }
}

/// One object's state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjState {
    /// Index into the object database.
    pub model: usize,
    pub translation: [f32; 3],
    /// Quaternion (x, y, z, w).
    pub rotation: [f32; 4],
    /// Picked and dropped in the discard area (no longer in the world).
    pub discarded: bool,
}

impl ObjState {
    pub fn pos(&self) -> V3 {
        V3::from_array(self.translation)
    }
    pub fn rot(&self) -> Quat {
        Quat::from_array(self.rotation)
    }
    /// Yaw about the vertical axis, radians.
    pub fn yaw(&self) -> f32 {
        let f = self.rot() * V3::X;
        (-f.z).atan2(f.x)
    }
}

/// Every object's state; index `target` is the target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub objects: Vec<ObjState>,
    pub target: usize,
}

/// A built physics world and the handles of its objects.
pub struct World {
    pub physics: PhysicsWorld,
    /// Body of each object (`None` once discarded).
    pub bodies: Vec<Option<RigidBodyHandle>>,
    pub models: Vec<usize>,
}

/// The collider of a model (box half-extents: width along x, height along y, depth along z).
pub fn collider(model: &ObjectModel, friction: f32) -> ColliderBuilder {
    let b = match model.geometry {
        Geometry::Box { size, .. } => ColliderBuilder::cuboid(size[0] / 2.0, size[2] / 2.0, size[1] / 2.0),
        Geometry::Cylinder { radius, height, .. } => ColliderBuilder::cylinder(height / 2.0, radius),
    };
    b.mass(model.mass()).friction(friction).restitution(0.0)
}

impl World {
    /// Build the world of `snap` on a `width x depth` table.
    pub fn build(db: &ObjectDb, snap: &Snapshot, table: [f32; 2], phys: &PhysicsConfig) -> World {
        let mut w = PhysicsWorld::new();
        w.gravity = V3::new(0.0, -9.81, 0.0);
        w.integration_parameters.dt = phys.dt;
        // Objects are a few centimetres: tell the solver its length scale.
        w.integration_parameters.length_unit = 0.1;
        let table_body = w.insert_body(RigidBodyBuilder::fixed().translation(V3::new(
            table[0] / 2.0,
            -0.02,
            table[1] / 2.0,
        )));
        w.insert_collider(
            ColliderBuilder::cuboid(table[0] / 2.0, 0.02, table[1] / 2.0)
                .friction(phys.friction)
                .user_data(0),
            Some(table_body),
        );
        let floor = w.insert_body(RigidBodyBuilder::fixed().translation(V3::new(
            table[0] / 2.0,
            -0.80,
            table[1] / 2.0,
        )));
        w.insert_collider(
            ColliderBuilder::cuboid(5.0, 0.05, 5.0).friction(phys.friction).user_data(0),
            Some(floor),
        );
        let mut bodies = Vec::new();
        for (i, o) in snap.objects.iter().enumerate() {
            if o.discarded {
                bodies.push(None);
                continue;
            }
            let pose = rapier3d::math::Pose::from_parts(o.pos(), o.rot());
            let body =
                w.insert_body(RigidBodyBuilder::dynamic().pose(pose).can_sleep(false).ccd_enabled(true));
            w.insert_collider(
                collider(&db.models[o.model], phys.friction).user_data(i as u128 + 1),
                Some(body),
            );
            bodies.push(Some(body));
        }
        // One step fills the broad phase, so ray casts see the new colliders
        // (`detect_collisions` would, but it also keeps new bodies out of the
        // solver's islands). The objects are at rest, so nothing moves.
        w.step();
        World { physics: w, bodies, models: snap.objects.iter().map(|o| o.model).collect() }
    }

    /// Step until every dynamic body is (nearly) at rest, or `max_steps`.
    /// Returns the steps taken.
    pub fn settle(&mut self, max_steps: usize) -> usize {
        let mut calm = 0;
        for k in 0..max_steps {
            self.physics.step();
            let moving = self.bodies.iter().flatten().any(|&h| {
                let b = &self.physics.bodies[h];
                b.is_dynamic() && (b.linvel().length() > 0.003 || b.angvel().length() > 0.03)
            });
            calm = if moving { 0 } else { calm + 1 };
            if calm >= 10 {
                return k + 1;
            }
        }
        max_steps
    }

    /// The objects' states now (velocities dropped: states are taken at rest).
    pub fn snapshot(&self, prev: &Snapshot) -> Snapshot {
        let mut s = prev.clone();
        for (i, h) in self.bodies.iter().enumerate() {
            if let Some(h) = h {
                let b = &self.physics.bodies[*h];
                s.objects[i].translation = b.translation().to_array();
                s.objects[i].rotation = b.rotation().normalize().to_array();
            }
        }
        s
    }
}

/// Placement settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Table width (x) and depth (z), metres.
    pub table: [f32; 2],
    /// Clutter objects besides the target.
    pub objects: usize,
    pub target: String,
    /// Clutter drawn from these models (default: every model but the target).
    pub clutter: Vec<String>,
    /// Keep only layouts where no pixel of the target is seen by the camera.
    pub require_hidden: bool,
    /// Layouts tried before giving up.
    pub placement_tries: usize,
    /// Free margin kept between placed objects and to the table edge, metres.
    pub margin: f32,
    /// Place one tall object between the target and the camera (a scripted
    /// blocker, the layouts' simplification until scenes are settled heaps).
    pub occluder: bool,
}

impl Default for SceneConfig {
    fn default() -> Self {
        SceneConfig {
            table: [0.8, 0.6],
            objects: 8,
            target: "keys".into(),
            clutter: Vec::new(),
            require_hidden: true,
            placement_tries: 200,
            margin: 0.01,
            occluder: true,
        }
    }
}

/// Is the circle at (x, z) of radius r free of `placed` (x, z, r) and on the table?
fn fits(x: f32, z: f32, r: f32, placed: &[(f32, f32, f32)], table: [f32; 2], margin: f32) -> bool {
    x - r >= margin
        && z - r >= margin
        && x + r <= table[0] - margin
        && z + r <= table[1] - margin
        && placed.iter().all(|&(px, pz, pr)| ((x - px).powi(2) + (z - pz).powi(2)).sqrt() >= r + pr + margin)
}

/// Draw one layout: the target anywhere (from `target_rng`), then (if the camera is given) one
/// tall object between it and the camera, then the rest wherever they fit.
/// `None` if the objects did not fit.
pub fn draw_layout(
    db: &ObjectDb,
    cfg: &SceneConfig,
    target: usize,
    clutter: &[usize],
    camera_xz: Option<(f32, f32)>,
    target_rng: &mut impl rand::RngExt,
    rng: &mut impl rand::RngExt,
) -> Option<Snapshot> {
    let mut placed: Vec<(f32, f32, f32)> = Vec::new();
    let mut objects = Vec::new();
    let put = |model: usize, x: f32, z: f32, yaw: f32, objects: &mut Vec<ObjState>| {
        let h = db.models[model].height();
        let rot = Quat::from_rotation_y(yaw);
        objects.push(ObjState {
            model,
            translation: [x, h / 2.0 + 0.001, z],
            rotation: rot.to_array(),
            discarded: false,
        });
    };
    let tr = db.models[target].radius();
    let (tx, tz) = (0..100).find_map(|_| {
        let x = target_rng.random_range(tr + cfg.margin..cfg.table[0] - tr - cfg.margin);
        let z = target_rng.random_range(tr + cfg.margin..cfg.table[1] - tr - cfg.margin);
        fits(x, z, tr, &placed, cfg.table, cfg.margin).then_some((x, z))
    })?;
    put(target, tx, tz, target_rng.random_range(0.0..std::f32::consts::PI), &mut objects);
    placed.push((tx, tz, tr));
    let mut models: Vec<usize> =
        (0..cfg.objects).map(|_| clutter[rng.random_range(0..clutter.len())]).collect();
    if let Some((cx, cz)) = camera_xz {
        // The tallest drawn object goes in front of the target, seen from the camera.
        let k = (0..models.len())
            .max_by(|&a, &b| db.models[models[a]].height().total_cmp(&db.models[models[b]].height()))?;
        let m = models.remove(k);
        let r = db.models[m].radius();
        let (dx, dz) = (cx - tx, cz - tz);
        let n = (dx * dx + dz * dz).sqrt().max(1e-6);
        let d = tr + r + cfg.margin * 1.5;
        let (x, z) = (tx + dx / n * d, tz + dz / n * d);
        let yaw = (-dz).atan2(dx) + std::f32::consts::FRAC_PI_2;
        if !fits(x, z, r, &placed, cfg.table, cfg.margin / 2.0) {
            return None;
        }
        put(m, x, z, yaw, &mut objects);
        placed.push((x, z, r));
    }
    for m in models {
        let r = db.models[m].radius();
        let spot = (0..200).find_map(|_| {
            let x =
                rng.random_range(r + cfg.margin..(cfg.table[0] - r - cfg.margin).max(r + cfg.margin + 1e-3));
            let z =
                rng.random_range(r + cfg.margin..(cfg.table[1] - r - cfg.margin).max(r + cfg.margin + 1e-3));
            fits(x, z, r, &placed, cfg.table, cfg.margin).then_some((x, z))
        })?;
        put(m, spot.0, spot.1, rng.random_range(0.0..std::f32::consts::PI), &mut objects);
        placed.push((spot.0, spot.1, r));
    }
    Some(Snapshot { objects, target: 0 })
}
