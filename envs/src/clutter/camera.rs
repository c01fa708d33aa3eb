//! A fixed pinhole RGB-D camera that renders by ray casting against the
//! colliders of the physics world, with the noise of a structured-light
//! depth sensor and of a colour sensor.
//!
//! **Noise model** ([`DepthNoise`]): the axial model Nguyen, Izadi & Lovell
//! measured for the Kinect (*Modeling Kinect Sensor Noise for Improved 3D
//! Reconstruction and Tracking*, 3DIMPVT 2012): along the optical axis,
//! `σ_z(z, θ) = base + quadratic (z − reference)² + incidence θ² / (√z (π/2 − θ)²)`
//! (metres; `z` the depth along the axis, `θ` the angle between the ray and
//! the surface normal), Gaussian, seeded per image; and no return at all where
//! `θ` exceeds `max_incidence_deg` (the projector's pattern is lost at
//! grazing angles). Lateral noise and quantisation are not modelled.
//!
//! **Colour** ([`shade`]): each surface's albedo (an object's model colour,
//! the table's, the walls', the floor's) lit by one fixed distant light
//! ([`LIGHT`]) with Lambert's cosine law and an ambient part, plus Gaussian
//! noise of `colour_noise` per channel, registered to the depth pixels. No
//! shadows, no specular highlights, no texture. Drawn from its own stream, so
//! the depth image is the same whether or not colour is used.
//!
//! A render gives a [`RgbdImage`] (what the sensor measures, all perception
//! ever receives) and, separately, the object each pixel sees — the
//! simulator's bookkeeping for the truth and for drawings, never handed to
//! perception.

use super::scene::{sensed, World, V3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::query::{Ray, RayIntersection};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};

/// The sensor's noise (see the module docs); all zeros and 90°: exact depth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthNoise {
    /// Axial σ at the reference depth, metres.
    pub base: f32,
    /// Growth of σ with the squared distance from the reference depth, 1/metre.
    pub quadratic: f32,
    /// Depth where σ is smallest, metres.
    pub reference: f32,
    /// Growth of σ at oblique incidence, metres x √metre.
    pub incidence: f32,
    /// Rays meeting a surface more obliquely than this return nothing, degrees.
    pub max_incidence_deg: f32,
}

impl Default for DepthNoise {
    /// Nguyen, Izadi & Lovell's fit for the Kinect.
    fn default() -> Self {
        DepthNoise {
            base: 0.0012,
            quadratic: 0.0019,
            reference: 0.4,
            incidence: 0.0001,
            max_incidence_deg: 80.0,
        }
    }
}

impl DepthNoise {
    /// No noise and no missing pixels.
    pub fn none() -> DepthNoise {
        DepthNoise { base: 0.0, quadratic: 0.0, reference: 0.0, incidence: 0.0, max_incidence_deg: 90.0 }
    }

    /// Axial σ at depth `z` (metres) and incidence `theta` (radians).
    pub fn sigma(&self, z: f32, theta: f32) -> f32 {
        let t = theta.min(std::f32::consts::FRAC_PI_2 - 1e-3);
        self.base
            + self.quadratic * (z - self.reference).powi(2)
            + self.incidence * t * t / (z.max(1e-3).sqrt() * (std::f32::consts::FRAC_PI_2 - t).powi(2))
    }

    /// Check the settings; messages name `clutter.camera.noise.FIELD`.
    pub fn validate(&self) -> Result<(), String> {
        use hypodagger::check;
        check::within("clutter.camera.noise.base", self.base, 0.0, 0.1)?;
        check::within("clutter.camera.noise.quadratic", self.quadratic, 0.0, 1.0)?;
        check::within("clutter.camera.noise.reference", self.reference, 0.0, 10.0)?;
        check::within("clutter.camera.noise.incidence", self.incidence, 0.0, 0.1)?;
        check::within("clutter.camera.noise.max_incidence_deg", self.max_incidence_deg, 1.0, 90.0)
    }
}

/// Camera settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Position (x, y up, z), metres.
    pub position: [f32; 3],
    /// The point the optical axis passes through.
    pub look_at: [f32; 3],
    /// Horizontal field of view, degrees.
    pub fov_deg: f32,
    pub width: usize,
    pub height: usize,
    /// Rays longer than this see nothing, metres.
    pub max_range: f32,
    pub noise: DepthNoise,
    /// σ of the Gaussian noise on each colour channel (in [0, 1] units).
    pub colour_noise: f32,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            position: [0.4, 0.55, -0.30],
            look_at: [0.4, 0.0, 0.33],
            fov_deg: 70.0,
            width: 192,
            height: 144,
            max_range: 3.0,
            noise: DepthNoise::default(),
            colour_noise: 0.02,
        }
    }
}

/// An RGB-D image, as the sensor gives it: per pixel the measured distance
/// along the ray (`INFINITY` where nothing returned) and the measured colour
/// (linear RGB in [0, 1]; black where the ray met nothing within range). It
/// holds nothing else, so nothing that takes one can learn what the pixels
/// belong to:
///
/// ```compile_fail
/// # use hypodagger_envs::clutter::camera::RgbdImage;
/// fn leak(img: &RgbdImage) -> &Vec<i32> { &img.hit } // no such field
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct RgbdImage {
    pub width: usize,
    pub height: usize,
    pub depth: Vec<f32>,
    pub colour: Vec<[f32; 3]>,
}

/// The direction towards the scene's one light (from above, behind the camera).
pub const LIGHT: [f32; 3] = [0.18, 0.93, -0.32];
/// The share of light that reaches every surface whatever its normal.
pub const AMBIENT: f32 = 0.35;
/// Albedos of what is not an object.
pub const TABLE_COLOUR: [f32; 3] = [0.62, 0.50, 0.36];
pub const WALL_COLOUR: [f32; 3] = [0.45, 0.45, 0.48];
pub const FLOOR_COLOUR: [f32; 3] = [0.25, 0.25, 0.25];

/// The colour a surface of `albedo` with unit `normal` shows, without noise.
pub fn shade(albedo: [f32; 3], normal: V3) -> [f32; 3] {
    shade_towards(albedo, normal, V3::from_array(LIGHT).normalize())
}

/// [`shade`] with the light's unit direction given (a render normalises it once).
fn shade_towards(albedo: [f32; 3], normal: V3, light: V3) -> [f32; 3] {
    let lit = AMBIENT + (1.0 - AMBIENT) * normal.dot(light).max(0.0);
    albedo.map(|a| a * lit)
}

/// One render: the sensor's image and the simulator's record of what each
/// pixel's ray meets (object index, or -1 for the table, floor or nothing;
/// also where the sensor returned nothing), which goes to the truth and to
/// drawings only.
#[derive(Clone, Debug, PartialEq)]
pub struct Render {
    pub image: RgbdImage,
    pub hit: Vec<i32>,
}

/// What a pixel's ray meets first: the collider's `user_data` and the
/// intersection (its normal in world space); `None`: nothing within range.
pub type Hit = Option<(u128, RayIntersection)>;

/// What every pixel's ray meets among the fixed colliders alone (the table,
/// the walls, the floor), and the colliders it was traced on.
#[derive(Debug)]
struct FixedHits {
    key: Vec<u32>,
    hits: Vec<Hit>,
}

/// Where a ray from `o` along `d` enters `aabb` (0 from inside), or
/// infinity where it misses it: the slab test, for pruning only (callers
/// loosen the box, so rounding cannot prune a ray that meets what it holds).
fn entry(aabb: &Aabb, o: V3, d: V3) -> f32 {
    let (mut lo, mut hi) = (0.0f32, f32::INFINITY);
    for k in 0..3 {
        let (min, max, o, d) = (aabb.mins[k], aabb.maxs[k], o[k], d[k]);
        if d == 0.0 {
            if o < min || o > max {
                return f32::INFINITY;
            }
            continue;
        }
        let (t1, t2) = ((min - o) / d, (max - o) / d);
        lo = lo.max(t1.min(t2));
        hi = hi.min(t1.max(t2));
        if lo > hi {
            return f32::INFINITY;
        }
    }
    lo
}

/// The camera: its pose and per-pixel ray directions.
#[derive(Clone, Debug)]
pub struct Camera {
    pub cfg: CameraConfig,
    pub origin: V3,
    /// Right, up and forward unit vectors.
    pub axes: [V3; 3],
    /// Focal length in pixels.
    pub focal: f32,
    rays: Vec<V3>,
    /// The fixed colliders' hits of the last world traced (see [`Camera::trace`]).
    fixed: Arc<Mutex<Option<Arc<FixedHits>>>>,
}

impl Camera {
    pub fn new(cfg: CameraConfig) -> Result<Camera, String> {
        if cfg.width == 0 || cfg.height == 0 {
            return Err(format!(
                "camera.width x camera.height = {} x {}: must be positive",
                cfg.width, cfg.height
            ));
        }
        if !(cfg.fov_deg > 1.0 && cfg.fov_deg < 179.0) {
            return Err(format!("camera.fov_deg = {}: must lie in (1, 179)", cfg.fov_deg));
        }
        let origin = V3::from_array(cfg.position);
        let fwd = (V3::from_array(cfg.look_at) - origin).normalize_or_zero();
        if fwd == V3::ZERO {
            return Err("camera.look_at equals camera.position".into());
        }
        let right = fwd.cross(V3::Y).normalize_or_zero();
        if right == V3::ZERO {
            return Err("camera: looking straight up or down is not supported".into());
        }
        let up = right.cross(fwd);
        let focal = (cfg.width as f32 / 2.0) / (cfg.fov_deg.to_radians() / 2.0).tan();
        let mut rays = Vec::with_capacity(cfg.width * cfg.height);
        for v in 0..cfg.height {
            for u in 0..cfg.width {
                let px = u as f32 + 0.5 - cfg.width as f32 / 2.0;
                let py = cfg.height as f32 / 2.0 - (v as f32 + 0.5);
                rays.push((fwd * focal + right * px + up * py).normalize());
            }
        }
        Ok(Camera { cfg, origin, axes: [right, up, fwd], focal, rays, fixed: Default::default() })
    }

    /// The ray direction of pixel index `i`.
    #[inline]
    pub fn ray(&self, i: usize) -> V3 {
        self.rays[i]
    }

    /// Where a world point falls on the image plane (u, v in pixels, not
    /// clamped to the image) and its depth along the axis; `None` unless the
    /// point is more than `near` in front of the camera.
    #[inline]
    fn image_plane(&self, p: V3, near: f32) -> Option<(f32, f32, f32)> {
        let d = p - self.origin;
        let z = d.dot(self.axes[2]);
        if z <= near {
            return None;
        }
        let u = d.dot(self.axes[0]) / z * self.focal + self.cfg.width as f32 / 2.0;
        let v = self.cfg.height as f32 / 2.0 - d.dot(self.axes[1]) / z * self.focal;
        Some((u, v, z))
    }

    /// The pixel a world point projects to, and its distance from the camera.
    #[inline]
    pub fn project(&self, p: V3) -> Option<(usize, f32)> {
        let (u, v, _) = self.image_plane(p, 1e-4)?;
        if u < 0.0 || v < 0.0 || u >= self.cfg.width as f32 || v >= self.cfg.height as f32 {
            return None;
        }
        Some((v as usize * self.cfg.width + u as usize, (p - self.origin).length()))
    }

    /// What each pixel's ray meets first among the colliders sensors see
    /// ([`World::sensing`]): the query pipeline's answer, without its search.
    /// The fixed colliders (the table, the walls, the floor) are traced
    /// once for every pixel and kept while they stay as they are (the same
    /// shapes, poses and data: a bin is built the same for every action).
    /// Then each moving collider is cast on the pixels its box in the
    /// pipeline's tree can show (the box's projection, loosened by a
    /// millimetre and a pixel), nearest box first, and only where its box
    /// begins nearer than the pixel's nearest hit so far. Each cast is the
    /// one the pipeline makes (the shape's, at the collider's pose), and a
    /// hit counts only when nearer than the best so far, as in its search.
    ///
    /// One difference: the pipeline bounds each cast by the best hit of
    /// *its* order of search, and a compound (the mug) cast with a looser
    /// bound can report GJK's false hit on its cylinder, millimetres below
    /// the cylinder's base, in front of the table. Bounded by the nearer
    /// hit found first here, the compound's own tree skips that part. So
    /// the images differ from the pipeline's on a few pixels in a million,
    /// each one the pipeline's false hit (a test holds every other pixel to
    /// the same bits on many heaps, and those to the truth).
    pub fn trace(&self, world: &World) -> Vec<Hit> {
        let (colliders, bodies) = (&world.physics.colliders, &world.physics.bodies);
        let fixed = |c: &rapier3d::geometry::Collider| c.parent().is_none_or(|b| bodies[b].is_fixed());
        let q = world.sensing();
        let cast = |q: &rapier3d::pipeline::QueryPipeline, i: usize| -> Hit {
            let ray = Ray::new(self.origin, self.rays[i]);
            q.cast_ray_and_get_normal(&ray, self.cfg.max_range, true)
                .map(|(h, x)| (colliders[h].user_data, x))
        };
        let mut key = Vec::new();
        for (h, c) in colliders.iter().filter(|&(h, c)| sensed(h, c) && fixed(c)) {
            let (aabb, pose) = (c.compute_aabb(), c.position());
            key.push(h.into_raw_parts().0);
            key.extend([(c.user_data as u64) as u32, (c.user_data >> 64) as u32]);
            let floats = pose.translation.to_array().into_iter().chain(pose.rotation.to_array());
            key.extend(floats.chain(aabb.mins.to_array()).chain(aabb.maxs.to_array()).map(f32::to_bits));
        }
        let kept = self.fixed.lock().expect("the lock is never held across a panic").clone();
        let statics = match kept {
            Some(f) if f.key == key => f,
            _ => {
                let only = |h: rapier3d::geometry::ColliderHandle, c: &rapier3d::geometry::Collider| {
                    sensed(h, c) && fixed(c)
                };
                let fq = world
                    .physics
                    .query_pipeline_with_filter(rapier3d::pipeline::QueryFilter::new().predicate(&only));
                let f =
                    Arc::new(FixedHits { key, hits: (0..self.rays.len()).map(|i| cast(&fq, i)).collect() });
                *self.fixed.lock().expect("the lock is never held across a panic") = Some(f.clone());
                f
            }
        };
        // Every moving collider on the pixels its box covers, nearest box
        // first: a pixel keeps the nearest hit so far (the fixed colliders'
        // to begin with), and a collider whose box the ray enters no nearer
        // than that is not cast (its shape lies in its box). The casts are
        // the pipeline's own (`Shape::cast_ray_and_get_normal` at the
        // collider's pose, bounded by the best so far: on a plain shape the
        // bound only cuts a hit off, on a compound see above), and a hit
        // replaces the best only when nearer, as in the pipeline's search.
        let w = self.cfg.width;
        let mut best = statics.hits.clone();
        let mut movers = Vec::new();
        for (h, c) in colliders.iter().filter(|&(h, c)| sensed(h, c) && !fixed(c)) {
            let Some(leaf) = q.bvh.leaf_node(h.into_raw_parts().0) else { continue };
            let aabb = leaf.aabb().loosened(1e-3);
            let Some(rect) = self.covers(&aabb) else { continue };
            let near = aabb.mins.max(self.origin.min(aabb.maxs));
            movers.push(((near - self.origin).length(), c, aabb, rect));
        }
        movers.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, c, aabb, (u0, u1, v0, v1)) in movers {
            for v in v0..=v1 {
                let row = v * w + u0..=v * w + u1;
                for (hit, &dir) in best[row.clone()].iter_mut().zip(&self.rays[row]) {
                    let bound = hit.map_or(self.cfg.max_range, |(_, x)| x.time_of_impact);
                    if entry(&aabb, self.origin, dir) >= bound {
                        continue;
                    }
                    let ray = Ray::new(self.origin, dir);
                    if let Some(x) = c.shape().cast_ray_and_get_normal(c.position(), &ray, bound, true) {
                        if x.time_of_impact < bound {
                            *hit = Some((c.user_data, x));
                        }
                    }
                }
            }
        }
        best
    }

    /// The pixel rectangle (columns u0..=u1, rows v0..=v1) holding every
    /// pixel whose ray can meet `aabb`, a pixel's margin round it; `None`
    /// when none can.
    fn covers(&self, aabb: &Aabb) -> Option<(usize, usize, usize, usize)> {
        let (w, h) = (self.cfg.width as f32, self.cfg.height as f32);
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for k in 0..8 {
            let p = V3::new(
                if k & 1 == 0 { aabb.mins.x } else { aabb.maxs.x },
                if k & 2 == 0 { aabb.mins.y } else { aabb.maxs.y },
                if k & 4 == 0 { aabb.mins.z } else { aabb.maxs.z },
            );
            // A corner behind (or at) the camera: the box may show anywhere.
            let Some((u, v, _)) = self.image_plane(p, 1e-3) else {
                return Some((0, self.cfg.width - 1, 0, self.cfg.height - 1));
            };
            // A convex box projects within the hull of its corners' projections.
            let uv = [u, v];
            for a in 0..2 {
                lo[a] = lo[a].min(uv[a]);
                hi[a] = hi[a].max(uv[a]);
            }
        }
        if hi[0] < -1.0 || hi[1] < -1.0 || lo[0] > w + 1.0 || lo[1] > h + 1.0 {
            return None;
        }
        // Pixel u's ray passes through u + 0.5: u from lo - 0.5 to hi - 0.5, and a pixel more each way.
        let first = |x: f32| (x - 1.5).floor().max(0.0) as usize;
        let last = |x: f32, n: f32| (x + 0.5).ceil().clamp(0.0, n - 1.0) as usize;
        Some((first(lo[0]), last(hi[0], w), first(lo[1]), last(hi[1], h)))
    }

    /// Render the world with the configured noise, drawn from `seed`.
    pub fn render(&self, world: &World, seed: u64) -> Render {
        let n = self.rays.len();
        let mut depth = vec![f32::INFINITY; n];
        let mut colour = vec![[0f32; 3]; n];
        let mut hit = vec![-1; n];
        let noise = &self.cfg.noise;
        let max_theta = noise.max_incidence_deg.to_radians();
        let mut rng = StdRng::seed_from_u64(seed);
        // The colour's noise from its own stream: the depth noise stays as it was without it.
        let mut crng = StdRng::seed_from_u64(hypodagger::seed::derive(seed, "colour", 0));
        let light = V3::from_array(LIGHT).normalize();
        let sigma = self.cfg.colour_noise;
        for (i, (dir, first)) in self.rays.iter().zip(self.trace(world)).enumerate() {
            let Some((ud, x)) = first else { continue };
            hit[i] = if ud == 0 { -1 } else { (ud - 1) as i32 };
            let at = self.origin + *dir * x.time_of_impact;
            let albedo = match hit[i] {
                k if k >= 0 => world.colours[k as usize],
                _ if at.y < -0.05 => FLOOR_COLOUR,
                _ if world.workspace.inside(at.x, at.z, 0.0) && at.y < 0.001 => TABLE_COLOUR,
                _ => WALL_COLOUR,
            };
            let lit = shade_towards(albedo, x.normal.normalize_or_zero(), light);
            colour[i] = lit.map(|c| {
                let (u1, u2): (f32, f32) = (crng.random(), crng.random());
                let g = (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
                (c + sigma * g).clamp(0.0, 1.0)
            });
            // Two uniforms per pixel whatever happens, so one pixel's fate
            // does not shift every later pixel's noise.
            let (u1, u2): (f32, f32) = (rng.random(), rng.random());
            let theta = x.normal.normalize_or_zero().dot(-*dir).clamp(-1.0, 1.0).acos();
            if theta > max_theta {
                continue;
            }
            let cos_axis = dir.dot(self.axes[2]);
            let z = x.time_of_impact * cos_axis;
            // Box–Muller: a standard normal from the two uniforms.
            let g = (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
            depth[i] = x.time_of_impact + g * noise.sigma(z, theta) / cos_axis;
        }
        Render { image: RgbdImage { width: self.cfg.width, height: self.cfg.height, depth, colour }, hit }
    }
}
