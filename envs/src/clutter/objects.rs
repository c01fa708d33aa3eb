//! The object-model database: boxes, upright cylinders, compounds of them
//! (a mug: a body and a handle) and convex hulls, with masses.
//!
//! Model frame: y up; a box's `size` is (width along x, depth along z,
//! height along y), a cylinder stands along y. Compounds and hulls are
//! recentred on parse so that the centre of their bounding box is the
//! model origin, as it is for boxes and cylinders.

use rapier3d::math::{Pose, Vector};
use rapier3d::prelude::SharedShape;
use serde::{Deserialize, Serialize};

/// The embedded default database (`envs/assets/objects.toml`).
pub const DEFAULT_OBJECTS: &str = include_str!("../../assets/objects.toml");

/// Hulls are rounded by this much (metres), and their bounds grow by it.
pub const HULL_BORDER: f32 = 0.001;

/// Sides of the prism a cylinder is simulated as.
pub const CYLINDER_SIDES: usize = 24;

/// How shapes are built from the geometry, named in every cache key that
/// depends on them (the classifier's views, the calibration): change it when
/// [`ObjectModel::shape`] changes.
pub const SHAPES: &str = "cylinders seen exact, in contact rounded 24-sided prisms; hulls rounded by 1 mm";

/// The contact shape of a cylinder standing along y: a prism of
/// [`CYLINDER_SIDES`] sides within `radius`, rounded by [`HULL_BORDER`].
/// Rapier's exact cylinder self-propels when it rolls: a can rolling at
/// 9 cm/s on a flat table sped up to 12 cm/s over 3 s (angular damping only
/// sets the speed it keeps), so a heap with a can lying in it never settled.
/// A prism stops, as a real can does by rolling resistance; its facets lie
/// at most `radius (1 - cos(π/24))` = 0.3 mm inside the circle. Sensing
/// (the camera, the arm's look down) still sees the exact cylinder
/// ([`ObjectModel::shape`]): parry casts rays onto rounded polyhedra by GJK,
/// and on this prism 1.9% of rays from all round landed over 2 mm off its
/// surface (up to 26 mm), against 0.1% (up to 3.5 mm) on the cylinder.
pub fn cylinder_shape(radius: f32, height: f32) -> SharedShape {
    let b = HULL_BORDER;
    let pts: Vec<Vector> = (0..CYLINDER_SIDES)
        .flat_map(|i| {
            let a = i as f32 * std::f32::consts::TAU / CYLINDER_SIDES as f32;
            let (x, z) = ((radius - b) * a.cos(), (radius - b) * a.sin());
            [Vector::new(x, -height / 2.0 + b, z), Vector::new(x, height / 2.0 - b, z)]
        })
        .collect();
    SharedShape::round_convex_hull(&pts, b).expect("a prism has a volume")
}

/// The colour of a model that names none: a mid grey.
fn grey() -> [f32; 3] {
    [0.5, 0.5, 0.5]
}

/// The geometry of a model, and its colour: the albedo (linear RGB, each in
/// [0, 1]) the camera sees its whole surface in (one colour per model, no
/// texture).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Geometry {
    /// Width (x), depth (horizontal, z in the model frame) and height (y), in metres.
    Box {
        name: String,
        size: [f32; 3],
        mass: f32,
        #[serde(default = "grey")]
        colour: [f32; 3],
    },
    /// An upright cylinder.
    Cylinder {
        name: String,
        radius: f32,
        height: f32,
        mass: f32,
        #[serde(default = "grey")]
        colour: [f32; 3],
    },
    /// Parts fused into one rigid body.
    Compound {
        name: String,
        parts: Vec<Part>,
        mass: f32,
        #[serde(default = "grey")]
        colour: [f32; 3],
    },
    /// The convex hull of points (x, y up, z), metres.
    Hull {
        name: String,
        points: Vec<[f32; 3]>,
        mass: f32,
        #[serde(default = "grey")]
        colour: [f32; 3],
    },
}

/// One part of a compound, centred at `at` (model frame, y up).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Part {
    Box { size: [f32; 3], at: [f32; 3] },
    Cylinder { radius: f32, height: f32, at: [f32; 3] },
}

impl Part {
    fn at(&self) -> [f32; 3] {
        match self {
            Part::Box { at, .. } | Part::Cylinder { at, .. } => *at,
        }
    }
    fn shifted(&self, d: [f32; 3]) -> Part {
        let a = self.at();
        let at = [a[0] - d[0], a[1] - d[1], a[2] - d[2]];
        match *self {
            Part::Box { size, .. } => Part::Box { size, at },
            Part::Cylinder { radius, height, .. } => Part::Cylinder { radius, height, at },
        }
    }
    /// Axis-aligned bounds (min, max) in the model frame.
    fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let a = self.at();
        let h = match *self {
            Part::Box { size, .. } => [size[0] / 2.0, size[2] / 2.0, size[1] / 2.0],
            Part::Cylinder { radius, height, .. } => [radius, height / 2.0, radius],
        };
        ([a[0] - h[0], a[1] - h[1], a[2] - h[2]], [a[0] + h[0], a[1] + h[1], a[2] + h[2]])
    }
    fn shape(&self) -> SharedShape {
        match *self {
            Part::Box { size, .. } => SharedShape::cuboid(size[0] / 2.0, size[2] / 2.0, size[1] / 2.0),
            Part::Cylinder { radius, height, .. } => SharedShape::cylinder(height / 2.0, radius),
        }
    }
    fn dims(&self) -> Vec<f32> {
        match self {
            Part::Box { size, .. } => size.to_vec(),
            Part::Cylinder { radius, height, .. } => vec![*radius, *height],
        }
    }
}

/// One model and the bounds the scene and the classifier use.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectModel {
    pub name: String,
    pub geometry: Geometry,
    /// Extents of the model's bounding box (x, y up, z), metres.
    pub extent: [f32; 3],
    /// Radius of the horizontal bounding circle about the origin (standing upright).
    pub radius: f32,
    /// Radius of the bounding sphere about the origin.
    pub sphere: f32,
    /// The albedo, linear RGB in [0, 1].
    pub colour: [f32; 3],
}

impl ObjectModel {
    pub fn mass(&self) -> f32 {
        match self.geometry {
            Geometry::Box { mass, .. }
            | Geometry::Cylinder { mass, .. }
            | Geometry::Compound { mass, .. }
            | Geometry::Hull { mass, .. } => mass,
        }
    }
    /// Height standing upright.
    pub fn height(&self) -> f32 {
        self.extent[1]
    }
    /// Horizontal extents standing upright (long side, short side).
    pub fn footprint(&self) -> (f32, f32) {
        (self.extent[0].max(self.extent[2]), self.extent[0].min(self.extent[2]))
    }
    /// Radius of the horizontal bounding circle.
    pub fn radius(&self) -> f32 {
        self.radius
    }
    /// The bounding box as (width x, depth z, height y), like a box's `size`.
    pub fn box_size(&self) -> [f32; 3] {
        [self.extent[0], self.extent[2], self.extent[1]]
    }
    /// Whether the physics simulates another shape than [`ObjectModel::shape`]
    /// (cylinders are prisms in contact: see [`cylinder_shape`]).
    pub fn has_contact_shape(&self) -> bool {
        match &self.geometry {
            Geometry::Cylinder { .. } => true,
            Geometry::Compound { parts, .. } => parts.iter().any(|p| matches!(p, Part::Cylinder { .. })),
            Geometry::Box { .. } | Geometry::Hull { .. } => false,
        }
    }

    /// The shape the physics simulates contacts with: [`ObjectModel::shape`]
    /// with cylinders as prisms ([`cylinder_shape`]).
    pub fn contact_shape(&self) -> SharedShape {
        match &self.geometry {
            Geometry::Cylinder { radius, height, .. } => cylinder_shape(*radius, *height),
            Geometry::Compound { parts, .. } => SharedShape::compound(
                parts
                    .iter()
                    .map(|p| {
                        let s = match *p {
                            Part::Cylinder { radius, height, .. } => cylinder_shape(radius, height),
                            _ => p.shape(),
                        };
                        (Pose::from_translation(Vector::from_array(p.at())), s)
                    })
                    .collect(),
            ),
            _ => self.shape(),
        }
    }

    /// The shape in the model frame, as sensors see it.
    pub fn shape(&self) -> SharedShape {
        match &self.geometry {
            Geometry::Box { size, .. } => SharedShape::cuboid(size[0] / 2.0, size[2] / 2.0, size[1] / 2.0),
            Geometry::Cylinder { radius, height, .. } => SharedShape::cylinder(height / 2.0, *radius),
            Geometry::Compound { parts, .. } => SharedShape::compound(
                parts
                    .iter()
                    .map(|p| (Pose::from_translation(Vector::from_array(p.at())), p.shape()))
                    .collect(),
            ),
            Geometry::Hull { points, .. } => {
                let pts: Vec<Vector> = points.iter().map(|p| Vector::from_array(*p)).collect();
                // Rounded by a millimetre: a sharp hull tunnels through the table now and then.
                SharedShape::round_convex_hull(&pts, HULL_BORDER).expect("hull validated on parse")
            }
        }
    }

    /// Check the geometry, recentre compounds and hulls and compute the bounds.
    fn new(geometry: Geometry) -> Result<ObjectModel, String> {
        let positive = |what: &str, d: f32| -> Result<(), String> {
            if d > 0.0 && d.is_finite() {
                Ok(())
            } else {
                Err(format!("{what} {d} must be positive"))
            }
        };
        let finite = |d: f32| -> Result<(), String> {
            if d.is_finite() {
                Ok(())
            } else {
                Err(format!("coordinate {d} must be finite"))
            }
        };
        let (name, mass, colour) = match &geometry {
            Geometry::Box { name, mass, colour, .. }
            | Geometry::Cylinder { name, mass, colour, .. }
            | Geometry::Compound { name, mass, colour, .. }
            | Geometry::Hull { name, mass, colour, .. } => (name.clone(), *mass, *colour),
        };
        positive("mass", mass)?;
        if colour.iter().any(|c| !(0.0..=1.0).contains(c)) {
            return Err(format!("colour {colour:?} must have each channel in [0, 1]"));
        }
        let (lo, hi, geometry) = match geometry {
            Geometry::Box { size, .. } => {
                for d in size {
                    positive("size", d)?;
                }
                let h = [size[0] / 2.0, size[2] / 2.0, size[1] / 2.0];
                ([-h[0], -h[1], -h[2]], h, geometry)
            }
            Geometry::Cylinder { radius, height, .. } => {
                positive("size", radius)?;
                positive("size", height)?;
                ([-radius, -height / 2.0, -radius], [radius, height / 2.0, radius], geometry)
            }
            Geometry::Compound { name, parts, mass, colour } => {
                if parts.is_empty() {
                    return Err("a compound needs at least one part".into());
                }
                let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
                for p in &parts {
                    for d in p.dims() {
                        positive("size", d)?;
                    }
                    p.at().iter().try_for_each(|&a| finite(a))?;
                    let (a, b) = p.bounds();
                    for k in 0..3 {
                        lo[k] = lo[k].min(a[k]);
                        hi[k] = hi[k].max(b[k]);
                    }
                }
                let c = [0, 1, 2].map(|k| (lo[k] + hi[k]) / 2.0);
                let parts = parts.iter().map(|p| p.shifted(c)).collect();
                let h = [0, 1, 2].map(|k| (hi[k] - lo[k]) / 2.0);
                ([-h[0], -h[1], -h[2]], h, Geometry::Compound { name, parts, mass, colour })
            }
            Geometry::Hull { name, points, mass, colour } => {
                points.iter().flatten().try_for_each(|&a| finite(a))?;
                let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
                for p in &points {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                }
                let c = [0, 1, 2].map(|k| (lo[k] + hi[k]) / 2.0);
                let points: Vec<[f32; 3]> =
                    points.iter().map(|p| [p[0] - c[0], p[1] - c[1], p[2] - c[2]]).collect();
                let pts: Vec<Vector> = points.iter().map(|p| Vector::from_array(*p)).collect();
                let vol = SharedShape::convex_hull(&pts).map(|s| s.mass_properties(1.0).mass());
                if points.len() < 4 || vol.is_none_or(|v| v.is_nan() || v <= 1e-9) {
                    return Err(format!(
                        "the hull of its {} points has no volume (needs 4 or more points not in one plane)",
                        points.len()
                    ));
                }
                let h = [0, 1, 2].map(|k| (hi[k] - lo[k]) / 2.0 + HULL_BORDER);
                ([-h[0], -h[1], -h[2]], h, Geometry::Hull { name, points, mass, colour })
            }
        };
        let extent = [0, 1, 2].map(|k| hi[k] - lo[k]);
        // Bounding radii from the shape's extreme points.
        let (radius, sphere) = match &geometry {
            Geometry::Box { size, .. } => {
                let r = 0.5 * size[0].hypot(size[1]);
                (r, r.hypot(size[2] / 2.0))
            }
            Geometry::Cylinder { radius, height, .. } => (*radius, radius.hypot(height / 2.0)),
            Geometry::Compound { parts, .. } => parts.iter().fold((0f32, 0f32), |(r, s), p| {
                let a = p.at();
                let (pr, ph) = match *p {
                    Part::Box { size, .. } => (0.5 * size[0].hypot(size[1]), size[2] / 2.0),
                    Part::Cylinder { radius, height, .. } => (radius, height / 2.0),
                };
                let rr = a[0].hypot(a[2]) + pr;
                (r.max(rr), s.max(rr.hypot(a[1].abs() + ph)))
            }),
            Geometry::Hull { points, .. } => {
                let (r, s) = points.iter().fold((0f32, 0f32), |(r, s), p| {
                    let rr = p[0].hypot(p[2]);
                    (r.max(rr), s.max(rr.hypot(p[1])))
                });
                (r + HULL_BORDER, s + HULL_BORDER)
            }
        };
        Ok(ObjectModel { name, geometry, extent, radius, sphere, colour })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DbFile {
    objects: Vec<Geometry>,
}

/// The database.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectDb {
    pub models: Vec<ObjectModel>,
}

impl ObjectDb {
    /// Parse TOML; every size and mass must be positive, hulls must have a volume and names be unique.
    pub fn parse(text: &str) -> Result<ObjectDb, String> {
        let f: DbFile = toml::from_str(text).map_err(|e| format!("object database: {}", e.message()))?;
        let mut models: Vec<ObjectModel> = Vec::new();
        for (i, g) in f.objects.into_iter().enumerate() {
            let name = match &g {
                Geometry::Box { name, .. }
                | Geometry::Cylinder { name, .. }
                | Geometry::Compound { name, .. }
                | Geometry::Hull { name, .. } => name.clone(),
            };
            let m = ObjectModel::new(g).map_err(|e| format!("objects[{i}] ({name}): {e}"))?;
            if models.iter().any(|m| m.name == name) {
                return Err(format!("objects[{i}]: name {name:?} is used twice"));
            }
            models.push(m);
        }
        if models.is_empty() {
            return Err("object database: no objects".into());
        }
        Ok(ObjectDb { models })
    }

    pub fn default_db() -> ObjectDb {
        ObjectDb::parse(DEFAULT_OBJECTS).expect("the embedded object database is valid")
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.models.iter().position(|m| m.name == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn default_db_and_bad_input() {
        let db = ObjectDb::default_db();
        assert!(db.index_of("keys").is_some() && db.models.len() >= 6);
        let bad = DEFAULT_OBJECTS.replace("mass = 0.45", "mass = -1.0");
        assert!(ObjectDb::parse(&bad).unwrap_err().contains("mass -1 must be positive"));
        let bad = DEFAULT_OBJECTS.replace("radius = 0.04,", "radius = 0.0,");
        assert!(ObjectDb::parse(&bad).unwrap_err().contains("(mug): size 0 must be positive"));
        let bad = DEFAULT_OBJECTS.replacen("colour = [0.85, ", "colour = [1.5, ", 1);
        let e = ObjectDb::parse(&bad).unwrap_err();
        assert!(e.contains("(cereal-box): colour [1.5, "), "{e}");
        let flat = "[[objects]]\nname = \"flat\"\nshape = \"hull\"\nmass = 1.0\n\
                    points = [[0, 0, 0], [1, 0, 0], [0, 0, 1], [1, 0, 1]]";
        assert!(ObjectDb::parse(flat)
            .unwrap_err()
            .contains("(flat): the hull of its 4 points has no volume"));
    }

    #[test]
    fn bounds_of_compounds_and_hulls() {
        let db = ObjectDb::default_db();
        let mug = &db.models[db.index_of("mug").unwrap()];
        // Body 0.08 wide plus a 0.02 handle 0.01 off it: 0.10 along x, 0.08 along z, 0.10 high.
        for (a, b) in mug.extent.iter().zip([0.10, 0.10, 0.08]) {
            assert!((a - b).abs() < 1e-6, "{:?}", mug.extent);
        }
        let cheese = &db.models[db.index_of("cheese").unwrap()];
        let b = 2.0 * HULL_BORDER;
        assert!((cheese.height() - 0.055 - b).abs() < 1e-6);
        assert!(
            (cheese.footprint().0 - 0.11 - b).abs() < 1e-6 && (cheese.footprint().1 - 0.08 - b).abs() < 1e-6
        );
        // Every model's shape lies inside its bounds, and its bounding box is centred.
        for m in &db.models {
            let aabb = m.shape().compute_local_aabb();
            for k in 0..3 {
                let (lo, hi) = (aabb.mins.to_array()[k], aabb.maxs.to_array()[k]);
                assert!(
                    (hi - lo - m.extent[k]).abs() < 1e-4 && (hi + lo).abs() < 1e-4,
                    "{}: {aabb:?}",
                    m.name
                );
            }
            // Rays from all round onto the origin: every surface point within the radii, and the
            // farthest near them (the bounds are tight).
            let shape = m.shape();
            let (mut far, mut far_h) = (0f32, 0f32);
            for i in 0..400 {
                let y = 1.0 - 2.0 * (i as f32 + 0.5) / 400.0;
                let (r, a) = ((1.0 - y * y).sqrt(), i as f32 * 2.399_963);
                let d = Vector::new(r * a.cos(), y, r * a.sin());
                let ray = rapier3d::prelude::Ray::new(d, -d);
                let t = shape.cast_local_ray(&ray, 1.0, true).expect("a ray at the origin hits");
                let p = d * (1.0 - t);
                far = far.max(p.length());
                far_h = far_h.max(p.x.hypot(p.z));
            }
            assert!(far <= m.sphere + 1e-4 && far >= 0.85 * m.sphere, "{}: {far} vs {}", m.name, m.sphere);
            assert!(
                far_h <= m.radius + 1e-4 && far_h >= 0.85 * m.radius,
                "{}: {far_h} vs {}",
                m.name,
                m.radius
            );
        }
    }
}
