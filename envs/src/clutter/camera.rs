//! A fixed pinhole depth camera that renders by ray casting against the
//! colliders of the physics world.

use super::scene::{World, V3};
use serde::{Deserialize, Serialize};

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
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            position: [0.4, 0.55, -0.30],
            look_at: [0.4, 0.0, 0.33],
            fov_deg: 70.0,
            width: 80,
            height: 60,
            max_range: 3.0,
        }
    }
}

/// A depth image: per pixel the distance along the ray (`INFINITY` where
/// nothing was hit within range), and the object hit (for ground truth only:
/// rendering and the clairvoyant oracle; perception never reads it).
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    pub width: usize,
    pub height: usize,
    pub depth: Vec<f32>,
    /// Object index hit, or -1 for the table, floor or nothing.
    pub hit: Vec<i32>,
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
        Ok(Camera { cfg, origin, axes: [right, up, fwd], focal, rays })
    }

    /// The ray direction of pixel index `i`.
    pub fn ray(&self, i: usize) -> V3 {
        self.rays[i]
    }

    /// The pixel a world point projects to, and its distance from the camera.
    pub fn project(&self, p: V3) -> Option<(usize, f32)> {
        let d = p - self.origin;
        let z = d.dot(self.axes[2]);
        if z <= 1e-4 {
            return None;
        }
        let u = d.dot(self.axes[0]) / z * self.focal + self.cfg.width as f32 / 2.0;
        let v = self.cfg.height as f32 / 2.0 - d.dot(self.axes[1]) / z * self.focal;
        if u < 0.0 || v < 0.0 || u >= self.cfg.width as f32 || v >= self.cfg.height as f32 {
            return None;
        }
        Some((v as usize * self.cfg.width + u as usize, d.length()))
    }

    /// Render the world.
    pub fn render(&self, world: &World) -> DepthImage {
        let n = self.rays.len();
        let mut depth = vec![f32::INFINITY; n];
        let mut hit = vec![-1; n];
        let q = world.physics.query_pipeline();
        for (i, dir) in self.rays.iter().enumerate() {
            let ray = parry3d::query::Ray::new(self.origin, *dir);
            if let Some((h, toi)) = q.cast_ray(&ray, self.cfg.max_range, true) {
                depth[i] = toi;
                let ud = world.physics.colliders[h].user_data;
                hit[i] = if ud == 0 { -1 } else { (ud - 1) as i32 };
            }
        }
        DepthImage { width: self.cfg.width, height: self.cfg.height, depth, hit }
    }
}
