//! Learners and models, linfa-style: a [`Learner`] is a value holding
//! hyper-parameters; [`Learner::fit`] takes a [`Dataset`] and returns a
//! separate fitted [`Model`] that scores feature vectors and saves itself.

use serde::{Deserialize, Serialize};

/// Dense classification data: `n` rows of `dim` features and a class label
/// each, and, for cost-sensitive learners (AggreVaTe), optionally a cost per
/// class and row (`NaN` where the class was not an action of that state).
/// A dataset holds costs for every row or for none.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    dim: usize,
    n_classes: usize,
    x: Vec<f64>,
    y: Vec<u32>,
    /// `n_classes` per row, or empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    costs: Vec<f64>,
}

impl Dataset {
    /// An empty dataset of `dim` features and `n_classes` classes.
    pub fn new(dim: usize, n_classes: usize) -> Self {
        Dataset { dim, n_classes, x: Vec::new(), y: Vec::new(), costs: Vec::new() }
    }

    /// Add one sample. Panics only on a programming error (wrong length or
    /// class, or a dataset that holds costs).
    pub fn push(&mut self, features: &[f64], label: usize) {
        assert_eq!(features.len(), self.dim, "feature length");
        assert!(label < self.n_classes, "label {label} >= {} classes", self.n_classes);
        assert!(self.costs.is_empty(), "a cost-sensitive dataset takes push_costs");
        self.x.extend_from_slice(features);
        self.y.push(label as u32);
    }

    /// Add one cost-sensitive sample: the cost of every class (`NaN` for a
    /// class that was no action there, at least one finite); its label is the
    /// cheapest class (the first on ties). Panics only on a programming error.
    pub fn push_costs(&mut self, features: &[f64], costs: &[f64]) {
        assert_eq!(features.len(), self.dim, "feature length");
        assert_eq!(costs.len(), self.n_classes, "one cost per class");
        assert!(self.costs.len() == self.y.len() * self.n_classes, "a plain dataset takes push");
        let best = (0..costs.len())
            .filter(|&k| costs[k].is_finite())
            .min_by(|&a, &b| costs[a].total_cmp(&costs[b]))
            .expect("at least one finite cost");
        self.x.extend_from_slice(features);
        self.y.push(best as u32);
        self.costs.extend_from_slice(costs);
    }

    /// The rows `idx` (repeats allowed: a bootstrap resample), in that order.
    pub fn subset(&self, idx: &[usize]) -> Dataset {
        let mut out = Dataset::new(self.dim, self.n_classes);
        for &i in idx {
            out.x.extend_from_slice(self.row(i));
            out.y.push(self.y[i]);
            if let Some(c) = self.costs(i) {
                out.costs.extend_from_slice(c);
            }
        }
        out
    }

    /// Whether the rows carry costs ([`Dataset::push_costs`]).
    pub fn has_costs(&self) -> bool {
        !self.costs.is_empty()
    }

    /// The class costs of row `i` (`None` for a plain dataset).
    pub fn costs(&self, i: usize) -> Option<&[f64]> {
        self.has_costs().then(|| &self.costs[i * self.n_classes..(i + 1) * self.n_classes])
    }

    /// Append every sample of `other` (same shape, and both with costs or neither).
    pub fn extend(&mut self, other: &Dataset) {
        assert_eq!((self.dim, self.n_classes), (other.dim, other.n_classes));
        assert!(
            self.is_empty() || other.is_empty() || self.has_costs() == other.has_costs(),
            "cost-sensitive and plain samples do not mix"
        );
        self.x.extend_from_slice(&other.x);
        self.y.extend_from_slice(&other.y);
        self.costs.extend_from_slice(&other.costs);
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
    /// (f64 LE, row-major), the labels (u32 LE) and, for a cost-sensitive
    /// dataset, the costs (f64 LE, `n_classes` per row). Exact, for checkpoints.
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
        for v in &self.costs {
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
        let plain = 24 + nx.checked_mul(8)? + len.checked_mul(4)?;
        let nc = len.checked_mul(n_classes)?;
        let with_costs = if b.len() == plain {
            false
        } else if nc > 0 && b.len() == plain + nc.checked_mul(8)? {
            true
        } else {
            return None;
        };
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
        let costs: Vec<f64> = if with_costs {
            (0..nc)
                .map(|i| f64::from_le_bytes(b[plain + 8 * i..plain + 8 * i + 8].try_into().expect("8 bytes")))
                .collect()
        } else {
            Vec::new()
        };
        Some(Dataset { dim, n_classes, x, y, costs })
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
    /// A learner from outside the crates failed (a Python learner's
    /// exception, say); the message is its own.
    #[error("{0}")]
    Failed(String),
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
    /// Whether the learner is cost-sensitive: it fits datasets with a cost
    /// per class ([`Dataset::push_costs`]), and the DAgger loop then labels
    /// each visited state with the expert's cost-to-go of every action
    /// (AggreVaTe) instead of one action.
    fn wants_costs(&self) -> bool {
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
        let mut c = Dataset::new(2, 3);
        c.push_costs(&[1.0, 2.0], &[3.0, f64::NAN, 1.5]);
        c.push_costs(&[0.0, 1.0], &[0.5, 0.5, 2.0]);
        assert_eq!(c.labels().collect::<Vec<_>>(), [2, 0], "the cheapest class, the first on ties");
        assert_eq!(c.costs(1), Some(&[0.5, 0.5, 2.0][..]));
        let back = Dataset::from_bytes(&c.to_bytes()).unwrap();
        assert_eq!(back.costs(0).unwrap()[2], 1.5);
        assert!(back.costs(0).unwrap()[1].is_nan() && back.len() == 2);
        assert!(d.costs(0).is_none());
    }
}
