//! Learners written in Python, registered by name
//! (`hypodagger.register_learner(name, factory)`) as external learners
//! ([`hypodagger_policies::external`]), so a DAgger config names them as
//! `model = { type = "external", name = "…" }` and the Rust loop fits them
//! like its own: the same rounds, checkpoints, curves and statistics.
//!
//! `factory(seed)` returns a fresh estimator with `fit(X, y)` and
//! `decision_function(X)` or `predict_proba(X)` (scikit-learn's
//! convention; columns follow its `classes_` when it has one). Models save
//! as pickles.

use hypodagger::{Dataset, LearnError, Learner, Model};
use hypodagger_policies::external::{self, ExternalLearner};
use numpy::ndarray::Array2;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use std::sync::Arc;

/// A learner registered from Python.
pub struct Registered {
    pub name: String,
    pub factory: Py<PyAny>,
}

impl ExternalLearner for Registered {
    fn learner(&self) -> Box<dyn Learner> {
        Box::new(PyLearner {
            name: self.name.clone(),
            factory: Python::attach(|py| self.factory.clone_ref(py)),
        })
    }
    fn load(&self, payload: &[u8]) -> Result<Box<dyn Model>, LearnError> {
        let bad =
            || LearnError::Format(format!("a saved model of Python learner {:?} is truncated", self.name));
        let head: [u8; 16] = payload.get(..16).ok_or_else(bad)?.try_into().map_err(|_| bad())?;
        let n_classes = u64::from_le_bytes(head[..8].try_into().expect("8 bytes")) as usize;
        let dim = u64::from_le_bytes(head[8..].try_into().expect("8 bytes")) as usize;
        Python::attach(|py| {
            let obj = py
                .import("pickle")?
                .call_method1("loads", (pyo3::types::PyBytes::new(py, &payload[16..]),))?;
            PyModel::new(py, self.name.clone(), obj.unbind(), n_classes, dim)
        })
        .map(|m| Box::new(m) as Box<dyn Model>)
        .map_err(|e| LearnError::Failed(format!("Python learner {:?}: loading its model: {e}", self.name)))
    }
}

/// Register `factory` as external learner `name`.
pub fn register(name: String, factory: Py<PyAny>) {
    let n = name.clone();
    external::register(&n, Arc::new(Registered { name, factory }));
}

struct PyLearner {
    name: String,
    factory: Py<PyAny>,
}

impl Learner for PyLearner {
    fn describe(&self) -> String {
        format!("python({})", self.name)
    }
    fn fit(&self, data: &Dataset, seed: u64) -> Result<Box<dyn Model>, LearnError> {
        if data.is_empty() {
            return Err(LearnError::Empty);
        }
        let (n, d) = (data.len(), data.dim());
        let mut x = Vec::with_capacity(n * d);
        for i in 0..n {
            x.extend_from_slice(data.row(i));
        }
        let y: Vec<i64> = data.labels().map(|l| l as i64).collect();
        Python::attach(|py| {
            let est = self.factory.call1(py, (seed,))?;
            let xs = Array2::from_shape_vec((n, d), x).expect("n x d values").into_pyarray(py);
            est.call_method1(py, "fit", (xs, y.into_pyarray(py)))?;
            PyModel::new(py, self.name.clone(), est, data.n_classes(), d)
        })
        .map(|m| Box::new(m) as Box<dyn Model>)
        .map_err(|e| LearnError::Failed(format!("Python learner {:?}: fit: {e}", self.name)))
    }
}

/// A fitted Python estimator.
struct PyModel {
    name: String,
    obj: Py<PyAny>,
    n_classes: usize,
    dim: usize,
    /// The column of each class in its outputs (`classes_`; `None`: absent).
    columns: Vec<Option<usize>>,
    /// `decision_function` (true) or `predict_proba`.
    decision: bool,
}

impl PyModel {
    fn new(py: Python<'_>, name: String, obj: Py<PyAny>, n_classes: usize, dim: usize) -> PyResult<PyModel> {
        let o = obj.bind(py);
        let decision = o.hasattr("decision_function")?;
        if !decision && !o.hasattr("predict_proba")? {
            return Err(pyo3::exceptions::PyTypeError::new_err(
                "the estimator has neither decision_function nor predict_proba",
            ));
        }
        let columns = match o.getattr("classes_") {
            Ok(c) => {
                let classes: Vec<i64> = c.call_method0("tolist")?.extract()?;
                (0..n_classes).map(|k| classes.iter().position(|&c| c == k as i64)).collect()
            }
            Err(_) => (0..n_classes).map(Some).collect(),
        };
        Ok(PyModel { name, obj, n_classes, dim, columns, decision })
    }

    /// The estimator's outputs for `n` rows, one row of `n_classes` each.
    fn outputs(&self, xs: &[f64], n: usize, out: &mut [f64]) {
        let k = self.n_classes;
        let r: PyResult<Vec<f64>> = Python::attach(|py| {
            let x =
                Array2::from_shape_vec((n, self.dim), xs.to_vec()).expect("n x dim values").into_pyarray(py);
            let method = if self.decision { "decision_function" } else { "predict_proba" };
            let v = self.obj.call_method1(py, method, (x,))?;
            py.import("numpy")?.call_method1("ravel", (v,))?.call_method0("tolist")?.extract()
        });
        let v = r.unwrap_or_else(|e| panic!("Python learner {:?}: {e}", self.name));
        let present = self.columns.iter().filter(|c| c.is_some()).count();
        // A binary decision_function gives one column: f(x) > 0 for the second class.
        let binary = self.decision && v.len() == n && present == 2;
        let missing = if self.decision { f64::NEG_INFINITY } else { 0.0 };
        for i in 0..n {
            for (c, col) in self.columns.iter().enumerate() {
                out[i * k + c] = match (col, binary) {
                    (None, _) => missing,
                    (Some(j), true) => {
                        if *j == 1 {
                            v[i]
                        } else {
                            -v[i]
                        }
                    }
                    (Some(j), false) => v[i * present + j],
                };
            }
        }
    }
}

impl Model for PyModel {
    fn describe(&self) -> String {
        format!("python({})", self.name)
    }
    fn n_classes(&self) -> usize {
        self.n_classes
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn scores(&self, x: &[f64], out: &mut [f64]) {
        self.outputs(x, 1, out);
    }
    fn scores_batch(&self, xs: &[f64], n: usize, out: &mut [f64]) {
        self.outputs(xs, n, out);
    }
    fn probabilities(&self, x: &[f64], out: &mut [f64]) {
        self.outputs(x, 1, out);
        if self.decision {
            hypodagger_policies::linear::softmax(out);
        }
    }
    fn to_bytes(&self) -> Result<Vec<u8>, LearnError> {
        let pickled: Vec<u8> =
            Python::attach(|py| py.import("pickle")?.call_method1("dumps", (self.obj.bind(py),))?.extract())
                .map_err(|e: PyErr| {
                    LearnError::Failed(format!("Python learner {:?}: pickling its model: {e}", self.name))
                })?;
        let mut payload = (self.n_classes as u64).to_le_bytes().to_vec();
        payload.extend_from_slice(&(self.dim as u64).to_le_bytes());
        payload.extend_from_slice(&pickled);
        Ok(external::frame(&self.name, &payload))
    }
    fn file_extension(&self) -> &'static str {
        "pkl"
    }
    fn clone_box(&self) -> Box<dyn Model> {
        Box::new(PyModel {
            name: self.name.clone(),
            obj: Python::attach(|py| self.obj.clone_ref(py)),
            n_classes: self.n_classes,
            dim: self.dim,
            columns: self.columns.clone(),
            decision: self.decision,
        })
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}
