//! Learners and models, linfa-style: a [`Learner`] is a value holding
//! hyper-parameters; [`Learner::fit`] takes a [`Dataset`] and returns a
//! separate fitted [`Model`] that scores feature vectors and saves itself.

use serde::{Deserialize, Serialize};

/// Dense classification data: `n` rows of `dim` features and a class label each.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    dim: usize,
    n_classes: usize,
    x: Vec<f64>,
    y: Vec<u32>,
}

impl Dataset {
    /// An empty dataset of `dim` features and `n_classes` classes.
    pub fn new(dim: usize, n_classes: usize) -> Self {
        Dataset { dim, n_classes, x: Vec::new(), y: Vec::new() }
    }

    /// Add one sample. Panics only on a programming error (wrong length or class).
    pub fn push(&mut self, features: &[f64], label: usize) {
        assert_eq!(features.len(), self.dim, "feature length");
        assert!(label < self.n_classes, "label {label} >= {} classes", self.n_classes);
        self.x.extend_from_slice(features);
        self.y.push(label as u32);
    }

    /// Append every sample of `other` (same shape).
    pub fn extend(&mut self, other: &Dataset) {
        assert_eq!((self.dim, self.n_classes), (other.dim, other.n_classes));
        self.x.extend_from_slice(&other.x);
        self.y.extend_from_slice(&other.y);
    }

    pub fn dim(&self) -> usize {
        self.dim
    }
    pub fn n_classes(&self) -> usize {
        self.n_classes
    }
    pub fn len(&self) -> usize {
        self.y.len()
    }
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }
    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.x[i * self.dim..(i + 1) * self.dim]
    }
    pub fn label(&self, i: usize) -> usize {
        self.y[i] as usize
    }
    pub fn labels(&self) -> impl Iterator<Item = usize> + '_ {
        self.y.iter().map(|&v| v as usize)
    }
    /// The dataset as bytes: `dim`, `n_classes`, `len` (u64 LE), the features
    /// (f64 LE, row-major) and the labels (u32 LE). Exact, for checkpoints.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(24 + self.x.len() * 8 + self.y.len() * 4);
        for v in [self.dim, self.n_classes, self.y.len()] {
            b.extend_from_slice(&(v as u64).to_le_bytes());
        }
        for v in &self.x {
            b.extend_from_slice(&v.to_le_bytes());
        }
        for v in &self.y {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// Read [`Dataset::to_bytes`]; `None` if the bytes are not a whole, consistent dataset.
    pub fn from_bytes(b: &[u8]) -> Option<Dataset> {
        let word = |i: usize| -> Option<usize> {
            let s = b.get(i * 8..i * 8 + 8)?;
            usize::try_from(u64::from_le_bytes(s.try_into().ok()?)).ok()
        };
        let (dim, n_classes, len) = (word(0)?, word(1)?, word(2)?);
        let nx = len.checked_mul(dim)?;
        if b.len() != 24 + nx.checked_mul(8)? + len.checked_mul(4)? {
            return None;
        }
        let x: Vec<f64> = (0..nx)
            .map(|i| f64::from_le_bytes(b[24 + 8 * i..32 + 8 * i].try_into().expect("8 bytes")))
            .collect();
        let o = 24 + 8 * nx;
        let y: Vec<u32> = (0..len)
            .map(|i| u32::from_le_bytes(b[o + 4 * i..o + 4 * i + 4].try_into().expect("4 bytes")))
            .collect();
        if y.iter().any(|&v| v as usize >= n_classes) {
            return None;
        }
        Some(Dataset { dim, n_classes, x, y })
    }

    /// Samples per class.
    pub fn class_counts(&self) -> Vec<usize> {
        let mut c = vec![0; self.n_classes];
        for &y in &self.y {
            c[y as usize] += 1;
        }
        c
    }
}

/// Errors of fitting, saving and loading models.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    #[error("cannot fit on an empty dataset")]
    Empty,
    /// A hyper-parameter out of range: the message names it and its value
    /// (as the [`crate::check`] functions write it).
    #[error("invalid hyper-parameter {0}")]
    HyperParameter(String),
    #[error("model file: {0}")]
    Format(String),
}

impl From<String> for LearnError {
    /// A [`crate::check`] message about a hyper-parameter.
    fn from(msg: String) -> Self {
        LearnError::HyperParameter(msg)
    }
}

/// A fitted classifier.
pub trait Model: Send + Sync {
    /// Short description, e.g. `ova-svm(rbf)`.
    fn describe(&self) -> String;
    fn n_classes(&self) -> usize;
    fn dim(&self) -> usize;
    /// Decision scores, one per class, into `out` (`out.len() == n_classes`).
    /// For a binary model `out = [-f(x), f(x)]` with `f(x) > 0` meaning class 1.
    fn scores(&self, x: &[f64], out: &mut [f64]);
    /// Scores of `n` row-major samples into `out` (`n * n_classes`); models
    /// with a per-call overhead (neural nets) do this in one forward pass.
    fn scores_batch(&self, xs: &[f64], n: usize, out: &mut [f64]) {
        let (d, k) = (self.dim(), self.n_classes());
        for i in 0..n {
            self.scores(&xs[i * d..(i + 1) * d], &mut out[i * k..(i + 1) * k]);
        }
    }
    /// Class probabilities into `out` (sums to 1).
    fn probabilities(&self, x: &[f64], out: &mut [f64]);
    /// The most likely class.
    fn predict(&self, x: &[f64]) -> usize {
        let mut s = vec![0.0; self.n_classes()];
        self.scores(x, &mut s);
        argmax(&s)
    }
    /// The model serialised (JSON for the SVMs and linear models, safetensors
    /// for neural nets), loadable again by its crate's `load_model`.
    fn to_bytes(&self) -> Result<Vec<u8>, LearnError>;
    /// File extension of [`Model::to_bytes`].
    fn file_extension(&self) -> &'static str {
        "json"
    }
    fn clone_box(&self) -> Box<dyn Model>;
    /// The solvers of this fit that stopped at their iteration cap before
    /// meeting their tolerance, one line each (e.g. `smo, class 3: 100
    /// iterations (max_iter)`); empty when every solver converged or the
    /// learner has no iterative solver. The loop and the table report them.
    fn unconverged(&self) -> Vec<String> {
        Vec::new()
    }
    /// For learners that warm-start from a model of their own kind.
    fn as_any(&self) -> &dyn std::any::Any;
}

/// Hyper-parameters that fit a [`Dataset`] into a [`Model`].
pub trait Learner: Send + Sync {
    fn describe(&self) -> String;
    /// Check the hyper-parameters without fitting. Configs call it when they
    /// load and the DAgger loop before round 0, so a bad value stops a run
    /// before any work or file; the error names the parameter and its value.
    fn validate(&self) -> Result<(), LearnError> {
        Ok(())
    }
    /// Fit; `seed` drives every random choice the solver makes.
    fn fit(&self, data: &Dataset, seed: u64) -> Result<Box<dyn Model>, LearnError>;
    /// Fit starting from `previous` (a model this learner fitted on a subset
    /// of `data`) where the learner supports warm starts; by default, from scratch.
    fn fit_from(
        &self,
        data: &Dataset,
        seed: u64,
        previous: Option<&dyn Model>,
    ) -> Result<Box<dyn Model>, LearnError> {
        let _ = previous;
        self.fit(data, seed)
    }
    /// Whether [`Learner::fit_from`] uses `previous`.
    fn supports_warm_start(&self) -> bool {
        false
    }
}

/// Index of the largest value (the first on ties); 0 for an empty slice.
pub fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dataset_roundtrip() {
        let mut d = Dataset::new(2, 3);
        d.push(&[1.0, 2.0], 2);
        d.push(&[3.0, 4.0], 0);
        assert_eq!(d.row(1), &[3.0, 4.0]);
        assert_eq!(d.class_counts(), vec![1, 0, 1]);
        assert_eq!(argmax(&[0.0, 2.0, 2.0]), 1);
        let b = d.to_bytes();
        assert_eq!(Dataset::from_bytes(&b).unwrap(), d);
        assert!(Dataset::from_bytes(&b[..b.len() - 1]).is_none());
    }
}
