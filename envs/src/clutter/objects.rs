//! The object-model database: boxes and upright cylinders with sizes and masses.

use serde::{Deserialize, Serialize};

/// The embedded default database (`envs/assets/objects.toml`).
pub const DEFAULT_OBJECTS: &str = include_str!("../../assets/objects.toml");

/// The geometry of a model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Geometry {
    /// Width (x), depth (horizontal, y in the model frame) and height, in metres.
    Box { name: String, size: [f32; 3], mass: f32 },
    /// An upright cylinder.
    Cylinder { name: String, radius: f32, height: f32, mass: f32 },
}

/// One model.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectModel {
    pub name: String,
    pub geometry: Geometry,
}

impl ObjectModel {
    pub fn mass(&self) -> f32 {
        match self.geometry {
            Geometry::Box { mass, .. } | Geometry::Cylinder { mass, .. } => mass,
        }
    }
    pub fn height(&self) -> f32 {
        match self.geometry {
            Geometry::Box { size, .. } => size[2],
            Geometry::Cylinder { height, .. } => height,
        }
    }
    /// Horizontal extents (long side, short side).
    pub fn footprint(&self) -> (f32, f32) {
        match self.geometry {
            Geometry::Box { size, .. } => (size[0].max(size[1]), size[0].min(size[1])),
            Geometry::Cylinder { radius, .. } => (2.0 * radius, 2.0 * radius),
        }
    }
    /// Radius of the horizontal bounding circle.
    pub fn radius(&self) -> f32 {
        match self.geometry {
            Geometry::Box { size, .. } => 0.5 * (size[0] * size[0] + size[1] * size[1]).sqrt(),
            Geometry::Cylinder { radius, .. } => radius,
        }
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
    /// Parse TOML; every size and mass must be positive and names unique.
    pub fn parse(text: &str) -> Result<ObjectDb, String> {
        let f: DbFile = toml::from_str(text).map_err(|e| format!("object database: {}", e.message()))?;
        let mut models = Vec::new();
        for (i, g) in f.objects.into_iter().enumerate() {
            let (name, dims, mass): (String, Vec<f32>, f32) = match &g {
                Geometry::Box { name, size, mass } => (name.clone(), size.to_vec(), *mass),
                Geometry::Cylinder { name, radius, height, mass } => {
                    (name.clone(), vec![*radius, *height], *mass)
                }
            };
            if let Some(d) = dims.iter().find(|d| !(**d > 0.0 && d.is_finite())) {
                return Err(format!("objects[{i}] ({name}): size {d} must be positive"));
            }
            if !(mass > 0.0 && mass.is_finite()) {
                return Err(format!("objects[{i}] ({name}): mass {mass} must be positive"));
            }
            if models.iter().any(|m: &ObjectModel| m.name == name) {
                return Err(format!("objects[{i}]: name {name:?} is used twice"));
            }
            models.push(ObjectModel { name, geometry: g });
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
        let bad = DEFAULT_OBJECTS.replace("radius = 0.045", "radius = 0.0");
        assert!(ObjectDb::parse(&bad).unwrap_err().contains("(mug): size 0 must be positive"));
    }
}
