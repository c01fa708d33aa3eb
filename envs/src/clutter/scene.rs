//! The physical scene: a table (by default the floor of a bin: low walls
//! around its edge), clutter objects and the target in a rapier3d world (y
//! up, the table top at y = 0 spanning x in [0, width] and z in [0, depth];
//! the robot and camera stand at z < 0).
//!
//! A scene's state between actions is a [`Snapshot`] of every object's pose.
//! Each action builds the physics world from the snapshot, runs it and
//! settles it, so an expert that looks ahead (the oracle) runs exactly the
//! physics the env will. Dynamic bodies never sleep (`can_sleep(false)`): a
//! slow kinematic finger would pass through sleeping bodies otherwise.

use super::objects::{ObjectDb, ObjectModel};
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

impl Snapshot {
    /// One object of model `model` at `translation` turned by `rotation`, the target.
    pub fn single(model: usize, translation: V3, rotation: Quat) -> Snapshot {
        Snapshot {
            objects: vec![ObjState {
                model,
                translation: translation.to_array(),
                rotation: rotation.to_array(),
                discarded: false,
            }],
            target: 0,
        }
    }
}

/// Thickness of the bin's walls, metres.
pub const WALL_THICKNESS: f32 = 0.01;

/// Where the objects are in play: the table top, and the height of the
/// bin's walls around its edge (0: a bare table, whose edge objects can be
/// pushed over). The robot knows its workspace: perception crops to it and
/// pushes that would drive an object past its edge are masked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Workspace {
    /// Width (x) and depth (z), metres.
    pub table: [f32; 2],
    /// Wall height above the table top, metres (0: no walls).
    pub walls: f32,
}

impl Workspace {
    /// A bare table of `table` (no walls).
    pub fn table(table: [f32; 2]) -> Workspace {
        Workspace { table, walls: 0.0 }
    }

    /// Whether a body's centre at `p` is still in the workspace (on the
    /// table top, within its edges), not fallen off it.
    pub fn contains(&self, p: [f32; 3]) -> bool {
        let t = self.table;
        p[1] > -0.01 && p[0] >= 0.0 && p[2] >= 0.0 && p[0] <= t[0] && p[2] <= t[1]
    }

    /// Whether table point (x, z) is at least `margin` inside the edges.
    pub fn inside(&self, x: f32, z: f32, margin: f32) -> bool {
        x >= margin && z >= margin && x <= self.table[0] - margin && z <= self.table[1] - margin
    }
}

/// A built physics world and the handles of its objects.
pub struct World {
    pub physics: PhysicsWorld,
    /// Body of each object (`None` once discarded).
    pub bodies: Vec<Option<RigidBodyHandle>>,
    pub models: Vec<usize>,
    /// Albedo of each object (its model's), for the camera's colour.
    pub colours: Vec<[f32; 3]>,
    pub workspace: Workspace,
}

/// The collider of a model.
pub fn collider(model: &ObjectModel, friction: f32) -> ColliderBuilder {
    ColliderBuilder::new(model.contact_shape()).mass(model.mass()).friction(friction).restitution(0.0)
}

/// Set in the `user_data` of a collider that only takes part in contacts
/// (a model's contact shape where it differs from the one sensors see).
pub const CONTACT_ONLY: u128 = 1 << 64;

/// Whether sensing queries (the camera, looking down, the push's first
/// contact) see collider `c`: everything but contact-only shapes.
pub fn sensed(_: ColliderHandle, c: &Collider) -> bool {
    c.user_data & CONTACT_ONLY == 0
}

/// Bodies whose centre is below this height (metres; the table top is at 0)
/// have fallen off the table.
pub const OFF_TABLE: f32 = -0.05;

impl World {
    /// Build the world of `snap` in workspace `ws`: its table, its walls
    /// (fixed cuboids outside the table's edges, inner faces at the edges)
    /// and a floor below.
    pub fn build(db: &ObjectDb, snap: &Snapshot, ws: Workspace, phys: &PhysicsConfig) -> World {
        let table = ws.table;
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
        if ws.walls > 0.0 {
            let (t, h) = (WALL_THICKNESS / 2.0, (ws.walls + 0.04) / 2.0);
            let y = ws.walls - h;
            let [tw, td] = table;
            for (centre, half) in [
                (V3::new(-t, y, td / 2.0), V3::new(t, h, td / 2.0 + 2.0 * t)),
                (V3::new(tw + t, y, td / 2.0), V3::new(t, h, td / 2.0 + 2.0 * t)),
                (V3::new(tw / 2.0, y, -t), V3::new(tw / 2.0, h, t)),
                (V3::new(tw / 2.0, y, td + t), V3::new(tw / 2.0, h, t)),
            ] {
                let wall = w.insert_body(RigidBodyBuilder::fixed().translation(centre));
                w.insert_collider(
                    ColliderBuilder::cuboid(half.x, half.y, half.z).friction(phys.friction).user_data(0),
                    Some(wall),
                );
            }
        }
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
            let m = &db.models[o.model];
            let ud = i as u128 + 1;
            if m.has_contact_shape() {
                // The contact shape, and the exact one for sensors: massless, in no collision pair.
                w.insert_collider(collider(m, phys.friction).user_data(ud | CONTACT_ONLY), Some(body));
                w.insert_collider(
                    ColliderBuilder::new(m.shape())
                        .density(0.0)
                        .sensor(true)
                        .collision_groups(InteractionGroups::none())
                        .user_data(ud),
                    Some(body),
                );
            } else {
                w.insert_collider(collider(m, phys.friction).user_data(ud), Some(body));
            }
            bodies.push(Some(body));
        }
        // One step fills the broad phase, so ray casts see the new colliders
        // (`detect_collisions` would, but it also keeps new bodies out of the
        // solver's islands). The objects are at rest, so nothing moves.
        w.step();
        World {
            physics: w,
            bodies,
            models: snap.objects.iter().map(|o| o.model).collect(),
            colours: snap.objects.iter().map(|o| db.models[o.model].colour).collect(),
            workspace: ws,
        }
    }

    /// Step until every dynamic body on the table (its centre above
    /// [`OFF_TABLE`]) is (nearly) at rest, or `max_steps`. Objects that fell
    /// to the floor are out of play (the env clears or reports them) and
    /// may roll there for seconds: they do not hold the settling up.
    /// Returns the steps taken.
    pub fn settle(&mut self, max_steps: usize) -> usize {
        let mut calm = 0;
        for k in 0..max_steps {
            self.physics.step();
            let moving = self.bodies.iter().flatten().any(|&h| {
                let b = &self.physics.bodies[h];
                b.is_dynamic()
                    && b.translation().y > OFF_TABLE
                    && (b.linvel().length() > 0.003 || b.angvel().length() > 0.03)
            });
            calm = if moving { 0 } else { calm + 1 };
            if calm >= 10 {
                return k + 1;
            }
        }
        max_steps
    }

    /// Queries as sensors see the world (see [`sensed`]).
    pub fn sensing(&self) -> QueryPipeline<'_> {
        self.physics.query_pipeline_with_filter(QueryFilter::new().predicate(&sensed))
    }

    /// What a vertical ray down at (x, z) meets first: the object and the
    /// height it meets it at (`None`: the table, the floor or nothing).
    pub fn look_down(&self, x: f32, z: f32) -> Option<(usize, f32)> {
        let ray = Ray::new(V3::new(x, 1.0, z), V3::new(0.0, -1.0, 0.0));
        let (h, toi) = self.sensing().cast_ray(&ray, 2.0, true)?;
        let ud = self.physics.colliders[h].user_data;
        (ud > 0).then(|| ((ud - 1) as usize, 1.0 - toi))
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

/// How a layout is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// Objects dropped at random orientations, each just above those below it, within
    /// `heap_radius` of a centre near the target, and settled by the physics: they lean,
    /// lie and stack. The default.
    Heap,
    /// Every object upright and apart (circles that do not overlap): a simpler scene.
    Spread,
}

/// How many clutter objects: a number, or a range `[lo, hi]` drawn uniformly per layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Count {
    Exactly(usize),
    Range([usize; 2]),
}

impl Count {
    pub fn lo(self) -> usize {
        match self {
            Count::Exactly(n) => n,
            Count::Range([a, _]) => a,
        }
    }
    pub fn hi(self) -> usize {
        match self {
            Count::Exactly(n) => n,
            Count::Range([_, b]) => b,
        }
    }
}

impl std::fmt::Display for Count {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Count::Exactly(n) => write!(f, "{n}"),
            Count::Range([a, b]) => write!(f, "[{a}, {b}]"),
        }
    }
}

/// Placement settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Table width (x) and depth (z), metres.
    pub table: [f32; 2],
    /// Height of the bin's walls around the table, metres (0: a bare table).
    pub walls: f32,
    /// Clutter objects besides the target.
    pub objects: Count,
    pub target: String,
    /// Clutter drawn from these models (default: every model but the target).
    pub clutter: Vec<String>,
    /// Keep only layouts where no pixel of the target is seen by the camera
    /// (whole layouts are redrawn until one is: rejection sampling).
    pub require_hidden: bool,
    /// Layouts tried before giving up.
    pub placement_tries: usize,
    /// Free margin to the table edge (and, spread, between objects), metres.
    pub margin: f32,
    pub layout: Layout,
    /// Heap: objects drop within this radius of the heap's centre, metres.
    pub heap_radius: f32,
}

impl Default for SceneConfig {
    fn default() -> Self {
        SceneConfig {
            table: [0.8, 0.6],
            walls: 0.06,
            objects: Count::Range([8, 20]),
            target: "keys".into(),
            clutter: Vec::new(),
            require_hidden: true,
            placement_tries: 200,
            margin: 0.01,
            layout: Layout::Heap,
            heap_radius: 0.22,
        }
    }
}

impl SceneConfig {
    /// The workspace these settings describe.
    pub fn workspace(&self) -> Workspace {
        Workspace { table: self.table, walls: self.walls }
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

/// A rotation drawn uniformly (Shoemake's method).
fn random_rotation(rng: &mut impl rand::RngExt) -> Quat {
    let (u1, u2, u3): (f32, f32, f32) = (rng.random(), rng.random(), rng.random());
    let tau = std::f32::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    Quat::from_xyzw(a * (tau * u2).sin(), a * (tau * u2).cos(), b * (tau * u3).sin(), b * (tau * u3).cos())
        .normalize()
}

/// The number of clutter objects of one layout.
fn count(cfg: &SceneConfig, rng: &mut impl rand::RngExt) -> usize {
    let (lo, hi) = (cfg.objects.lo(), cfg.objects.hi());
    if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

/// Draw one layout before the physics settles it: the target's place and yaw
/// from `target_rng`, everything else from `rng`. `None` if the objects did
/// not fit (spread).
pub fn draw_layout(
    db: &ObjectDb,
    cfg: &SceneConfig,
    target: usize,
    clutter: &[usize],
    target_rng: &mut impl rand::RngExt,
    rng: &mut impl rand::RngExt,
) -> Option<Snapshot> {
    match cfg.layout {
        Layout::Spread => draw_spread(db, cfg, target, clutter, target_rng, rng),
        Layout::Heap => Some(draw_heap(db, cfg, target, clutter, target_rng, rng)),
    }
}

fn draw_spread(
    db: &ObjectDb,
    cfg: &SceneConfig,
    target: usize,
    clutter: &[usize],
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
    let n = count(cfg, rng);
    for _ in 0..n {
        let m = clutter[rng.random_range(0..clutter.len())];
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

/// A heap: the target lies flat at its drawn place and yaw; the heap's centre
/// is drawn within half `heap_radius` of it; clutter objects at uniform
/// places in the heap's disc and uniform orientations, in a random order
/// with the target among them. Each is lowered onto the table and those
/// before it (an exact shape cast) and left 2 mm above first contact, so the
/// physics starts from touching, not interpenetrating, objects.
fn draw_heap(
    db: &ObjectDb,
    cfg: &SceneConfig,
    target: usize,
    clutter: &[usize],
    target_rng: &mut impl rand::RngExt,
    rng: &mut impl rand::RngExt,
) -> Snapshot {
    use rapier3d::math::Pose;
    use rapier3d::parry::query::{cast_shapes, ShapeCastOptions};
    let [w, d] = cfg.table;
    let tm = &db.models[target];
    let inset = tm.radius() + cfg.margin;
    let tx = target_rng.random_range(inset..(w - inset).max(inset + 1e-3));
    let tz = target_rng.random_range(inset..(d - inset).max(inset + 1e-3));
    let tyaw = target_rng.random_range(0.0..std::f32::consts::PI);
    let hr = cfg.heap_radius;
    let disc = |rng: &mut dyn FnMut() -> (f32, f32), r: f32| {
        let (u, a) = rng();
        let rr = r * u.sqrt();
        (rr * a.cos(), rr * a.sin())
    };
    let mut uni = || (rng.random::<f32>(), rng.random_range(0.0..std::f32::consts::TAU));
    let (ox, oz) = disc(&mut uni, hr / 2.0);
    let clamp = |v: f32, len: f32| {
        let (lo, hi) = (hr + cfg.margin, len - hr - cfg.margin);
        if lo < hi {
            v.clamp(lo, hi)
        } else {
            len / 2.0
        }
    };
    let (cx, cz) = (clamp(tx + ox, w), clamp(tz + oz, d));
    let n = count(cfg, rng);
    let slot = rng.random_range(0..=n);
    let mut placed: Vec<(Pose, rapier3d::prelude::SharedShape, f32)> = Vec::with_capacity(n + 1);
    let mut objects: Vec<ObjState> = Vec::with_capacity(n + 1);
    let mut target_index = 0;
    for i in 0..=n {
        let (model, x, z, rot) = if i == slot {
            target_index = objects.len();
            (target, tx, tz, Quat::from_rotation_y(tyaw))
        } else {
            let m = clutter[rng.random_range(0..clutter.len())];
            let mut uni = || (rng.random::<f32>(), rng.random_range(0.0..std::f32::consts::TAU));
            let (dx, dz) = disc(&mut uni, hr);
            (m, cx + dx, cz + dz, random_rotation(rng))
        };
        let s = db.models[model].sphere;
        let shape = db.models[model].shape();
        // Start above everything, lower straight down to first contact (of the sensed shapes,
        // which contain the contact shapes: apart, these are apart too).
        let y0 = placed.iter().fold(0.0f32, |t, (p, _, sj)| t.max(p.translation.y + sj)) + s + 0.01;
        let start = Pose::from_parts(V3::new(x, y0, z), rot);
        let fall = V3::new(0.0, -1.0, 0.0);
        let opts = ShapeCastOptions::with_max_time_of_impact(y0 + 1.0);
        // The table by the shape's lowest point, the objects by a cast.
        let toi = placed
            .iter()
            .filter_map(|(p, sh, sj)| {
                match cast_shapes(&start, fall, shape.as_ref(), p, V3::ZERO, sh.as_ref(), opts) {
                    Ok(hit) => hit.map(|h| h.time_of_impact),
                    // A pair the caster does not support: their bounding spheres instead.
                    Err(_) => {
                        let c = p.translation;
                        let dh = (c.x - x).hypot(c.z - z);
                        let reach = s + sj;
                        (dh < reach).then(|| y0 - (c.y + (reach * reach - dh * dh).sqrt()))
                    }
                }
            })
            .fold(shape.compute_aabb(&start).mins.y, f32::min);
        let y = y0 - toi.max(0.0) + 0.002;
        placed.push((Pose::from_parts(V3::new(x, y, z), rot), shape, s));
        objects.push(ObjState { model, translation: [x, y, z], rotation: rot.to_array(), discarded: false });
    }
    Snapshot { objects, target: target_index }
}
