//! Learners from outside the crates, registered by name and named in a
//! config as `model = { type = "external", name = "…" }` — the Python
//! package registers learners written in Python this way
//! (`hypodagger.register_learner`). The DAgger loop treats them as any
//! other learner: the same rounds, checkpoints, curves and statistics. A
//! registered learner's models save with a header naming it, so a run's
//! checkpoints reload through the same registration ([`crate::load_model`]).

use hypodagger::{LearnError, Learner, Model};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};

/// A learner registered from outside, and how to load its saved models.
pub trait ExternalLearner: Send + Sync {
    /// A fresh learner (the loop asks once per run).
    fn learner(&self) -> Box<dyn Learner>;
    /// A model one of its models saved (the payload of [`frame`]).
    fn load(&self, payload: &[u8]) -> Result<Box<dyn Model>, LearnError>;
}

type Registry = Mutex<Vec<(String, Arc<dyn ExternalLearner>)>>;
static REGISTRY: Registry = Mutex::new(Vec::new());

/// Register `learner` as `name` (a later registration of the name replaces it).
pub fn register(name: &str, learner: Arc<dyn ExternalLearner>) {
    let mut r = REGISTRY.lock().unwrap_or_else(|e| e.into_inner());
    r.retain(|(n, _)| n != name);
    r.push((name.to_string(), learner));
}

/// The learner registered as `name`.
pub fn get(name: &str) -> Option<Arc<dyn ExternalLearner>> {
    let r = REGISTRY.lock().unwrap_or_else(|e| e.into_inner());
    r.iter().find(|(n, _)| n == name).map(|(_, l)| l.clone())
}

/// The registered names.
pub fn names() -> Vec<String> {
    REGISTRY.lock().unwrap_or_else(|e| e.into_inner()).iter().map(|(n, _)| n.clone()).collect()
}

const MAGIC: &[u8] = b"HYPODAGGER-EXTERNAL-MODEL 1\n";

/// A saved model of external learner `name`: a header naming it, then `payload`.
pub fn frame(name: &str, payload: &[u8]) -> Vec<u8> {
    let mut v = MAGIC.to_vec();
    v.extend_from_slice(name.as_bytes());
    v.push(b'\n');
    v.extend_from_slice(payload);
    v
}

/// Load `bytes` if [`frame`] wrote them (`None` otherwise).
pub(crate) fn load(bytes: &[u8]) -> Option<Result<Box<dyn Model>, LearnError>> {
    let rest = bytes.strip_prefix(MAGIC)?;
    let nl = rest.iter().position(|&b| b == b'\n')?;
    let name = String::from_utf8_lossy(&rest[..nl]).to_string();
    Some(match get(&name) {
        Some(l) => l.load(&rest[nl + 1..]),
        None => Err(LearnError::Format(format!(
            "a model of external learner {name:?}, which is not registered in this process"
        ))),
    })
}

/// `model = { type = "external", name = "…" }`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalSpec {
    pub name: String,
}

impl ExternalSpec {
    /// The registered learner, or one whose check says it is not registered.
    pub fn build(&self) -> Box<dyn Learner> {
        match get(&self.name) {
            Some(l) => l.learner(),
            None => Box::new(Unregistered(self.name.clone())),
        }
    }
}

/// A config names an external learner nobody registered: refused by
/// [`Learner::validate`], before any work.
struct Unregistered(String);

impl Learner for Unregistered {
    fn describe(&self) -> String {
        format!("external({})", self.0)
    }
    fn validate(&self) -> Result<(), LearnError> {
        let known = names();
        Err(LearnError::HyperParameter(format!(
            "model.name = {:?}: no external learner of that name is registered ({}); from Python, hypodagger.register_learner",
            self.0,
            if known.is_empty() { "none is".to_string() } else { format!("registered: {}", known.join(", ")) }
        )))
    }
    fn fit(&self, _data: &hypodagger::Dataset, _seed: u64) -> Result<Box<dyn Model>, LearnError> {
        Err(self.validate().expect_err("never registered"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unregistered_name_is_refused_by_validate() {
        let e = ExternalSpec { name: "nobody-here".into() }.build().validate().unwrap_err().to_string();
        assert!(e.contains("model.name = \"nobody-here\"") && e.contains("register_learner"), "{e}");
        assert!(load(&frame("nobody-here", b"x")).unwrap().is_err());
        assert!(load(b"{}").is_none());
    }
}
