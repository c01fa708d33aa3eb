//! Support vector machines, written here: the kernel SVM by SMO ([`smo`], the
//! libsvm algorithm) and the linear SVM by dual coordinate descent ([`dcd`],
//! the liblinear algorithm). Both are L2-regularised with a bias and class
//! weights, binary or one-vs-all multiclass, with Platt-scaled probabilities
//! ([`platt`]).
//!
//! Identical samples with the same label are merged into one sample of
//! summed weight before solving: the duals are exactly equivalent (the box
//! bound of the merged variable is the sum of the bounds), and the paper's
//! quantised inverse-distance templates repeat a lot, so this is the main
//! reason the fits take milliseconds.

pub mod dcd;
pub mod platt;
pub mod smo;

use hypodagger::{Dataset, LearnError, Learner, Model};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

pub use dcd::Loss;

/// A binary problem for either solver: row-major samples, labels ±1 and the
/// upper bound `C_i` of each dual variable.
pub struct Problem<'a> {
    pub dim: usize,
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub c: &'a [f64],
}

/// A kernel function.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "type")]
pub enum Kernel {
    Linear,
    /// `exp(-gamma |x - y|²)`
    Rbf {
        gamma: f64,
    },
}

impl Kernel {
    #[inline]
    pub fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        match *self {
            Kernel::Linear => a.iter().zip(b).map(|(x, y)| x * y).sum(),
            Kernel::Rbf { gamma } => {
                let d2: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
                (-gamma * d2).exp()
            }
        }
    }
}

/// Which solver fits the SVM.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Solver {
    /// SMO on the kernel dual (RBF or linear kernel).
    Kernel,
    /// Dual coordinate descent, linear only (large data).
    Linear,
}

/// Which kernel the kernel solver uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelKind {
    Rbf,
    Linear,
}

/// Per-class weights on `C`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClassWeight {
    /// Every class weighs 1.
    None,
    /// `n / (2 n_c)` per binary problem, so both sides weigh the same.
    Balanced,
}

/// SVM hyper-parameters (the `[svm]` table of a run config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SvmConfig {
    pub solver: Solver,
    pub kernel: KernelKind,
    /// Regularisation: larger `c`, less regularisation.
    pub c: f64,
    /// RBF width.
    pub gamma: f64,
    /// Loss of the linear solver.
    pub loss: Loss,
    pub class_weight: ClassWeight,
    /// SMO stopping tolerance on the maximal KKT violation (libsvm's `-e`, 0.001).
    pub tolerance: f64,
    /// DCD stopping tolerance on the projected-gradient spread (liblinear's `-e`, 0.1).
    pub linear_tolerance: f64,
    /// Kernel row cache of the SMO solver, in MiB.
    pub cache_mb: usize,
    /// Iteration cap (SMO iterations, or DCD epochs / 10).
    pub max_iter: usize,
    /// Fit a Platt sigmoid for probability outputs.
    pub probability: bool,
    /// Shrinking, as libsvm's `-h 1` (SMO) and liblinear's DCD do it: set
    /// aside variables stuck at a bound, check them all before stopping. The
    /// same tolerance, a different path (the digits below it differ), so it
    /// is off by default: the README's figures were measured without it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub shrinking: bool,
}

impl Default for SvmConfig {
    fn default() -> Self {
        SvmConfig {
            solver: Solver::Kernel,
            kernel: KernelKind::Rbf,
            c: 1.0,
            gamma: 2.0,
            loss: Loss::Hinge,
            class_weight: ClassWeight::Balanced,
            tolerance: 1e-3,
            linear_tolerance: 0.1,
            cache_mb: 200,
            max_iter: 10_000_000,
            probability: true,
            shrinking: false,
        }
    }
}

impl SvmConfig {
    /// Check the values; the message names the field (as `svm.FIELD`).
    pub fn validate(&self) -> Result<(), LearnError> {
        self.validate_as("svm")
    }

    /// [`SvmConfig::validate`] with the fields named `PREFIX.FIELD`.
    pub fn validate_as(&self, prefix: &str) -> Result<(), LearnError> {
        use hypodagger::check::{self, limits};
        let f = |field: &str| format!("{prefix}.{field}");
        check::positive(&f("c"), self.c)?;
        check::positive(&f("gamma"), self.gamma)?;
        check::positive(&f("tolerance"), self.tolerance)?;
        check::positive(&f("linear_tolerance"), self.linear_tolerance)?;
        check::count(&f("cache_mb"), self.cache_mb, 1, 64 * 1024)?;
        check::count(&f("max_iter"), self.max_iter, 1, limits::ITERATIONS)?;
        Ok(())
    }

    fn kernel(&self) -> Kernel {
        match self.kernel {
            KernelKind::Rbf => Kernel::Rbf { gamma: self.gamma },
            KernelKind::Linear => Kernel::Linear,
        }
    }

    pub fn describe(&self) -> String {
        let shrink = if self.shrinking { ", shrinking" } else { "" };
        match self.solver {
            Solver::Kernel => match self.kernel {
                KernelKind::Rbf => format!("smo(rbf, C={}, gamma={}{shrink})", self.c, self.gamma),
                KernelKind::Linear => format!("smo(linear, C={}{shrink})", self.c),
            },
            Solver::Linear => format!("dcd({:?}, C={}{shrink})", self.loss, self.c).to_lowercase(),
        }
    }
}

/// Samples merged by identical features and label, with multiplicities.
#[derive(Clone, Debug, Default)]
pub struct Compressed {
    pub dim: usize,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub weight: Vec<f64>,
}

impl Compressed {
    /// Merge identical `(x, label)` pairs, keeping first-occurrence order.
    pub fn new<'a>(dim: usize, rows: impl Iterator<Item = (&'a [f64], f64, f64)>) -> Self {
        let mut index: HashMap<(Vec<u64>, u64), usize> = HashMap::new();
        let mut c = Compressed { dim, ..Default::default() };
        for (x, y, w) in rows {
            let key = (x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), y.to_bits());
            match index.get(&key) {
                Some(&k) => c.weight[k] += w,
                None => {
                    index.insert(key, c.y.len());
                    c.x.extend_from_slice(x);
                    c.y.push(y);
                    c.weight.push(w);
                }
            }
        }
        c
    }

    pub fn len(&self) -> usize {
        self.y.len()
    }
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }
}

/// The decision function of a fitted binary SVM.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "form")]
pub enum Decision {
    /// `f(x) = Σ coef_i K(sv_i, x) − rho`
    Kernel { kernel: Kernel, dim: usize, sv: Vec<f64>, coef: Vec<f64>, rho: f64 },
    /// `f(x) = w·x + b`
    Linear { w: Vec<f64>, b: f64 },
    /// Only one class was seen in training: a constant score.
    Constant { value: f64 },
}

impl Decision {
    pub fn value(&self, x: &[f64]) -> f64 {
        match self {
            Decision::Kernel { kernel, dim, sv, coef, rho } => {
                let mut s = -rho;
                for (k, c) in coef.iter().enumerate() {
                    s += c * kernel.eval(&sv[k * dim..(k + 1) * dim], x);
                }
                s
            }
            Decision::Linear { w, b } => w.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() + b,
            Decision::Constant { value } => *value,
        }
    }

    /// Number of support vectors (kernel form), else 0.
    pub fn n_support(&self) -> usize {
        match self {
            Decision::Kernel { coef, .. } => coef.len(),
            _ => 0,
        }
    }
}

/// A fitted binary SVM: class 1 is the positive class.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BinarySvm {
    pub decision: Decision,
    /// Platt sigmoid `(A, B)`; `None` if not fitted.
    pub platt: Option<(f64, f64)>,
    /// Set when the solver stopped at its iteration cap before meeting its
    /// tolerance: what it ran (e.g. `smo: 100 iterations`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capped: Option<String>,
}

impl BinarySvm {
    /// Fit on merged samples labelled ±1.
    pub fn fit(cfg: &SvmConfig, data: &Compressed, seed: u64) -> BinarySvm {
        let n_pos: f64 = data.y.iter().zip(&data.weight).filter(|(y, _)| **y > 0.0).map(|(_, w)| w).sum();
        let n_neg: f64 = data.weight.iter().sum::<f64>() - n_pos;
        if n_pos == 0.0 || n_neg == 0.0 {
            let value = if n_pos > 0.0 { 1.0 } else { -1.0 };
            return BinarySvm { decision: Decision::Constant { value }, platt: None, capped: None };
        }
        let (wp, wn) = match cfg.class_weight {
            ClassWeight::None => (1.0, 1.0),
            ClassWeight::Balanced => {
                let n = n_pos + n_neg;
                (n / (2.0 * n_pos), n / (2.0 * n_neg))
            }
        };
        let c: Vec<f64> = data
            .y
            .iter()
            .zip(&data.weight)
            .map(|(&y, &w)| cfg.c * w * if y > 0.0 { wp } else { wn })
            .collect();
        let mut capped = None;
        let decision = match cfg.solver {
            Solver::Kernel => {
                let kernel = cfg.kernel();
                let p = smo::Problem { dim: data.dim, x: &data.x, y: &data.y, c: &c };
                let s = smo::solve(&p, kernel, cfg.tolerance, cfg.cache_mb, cfg.max_iter, cfg.shrinking);
                if !s.converged {
                    capped = Some(format!("smo: {} iterations (max_iter)", s.iterations));
                }
                let mut sv = Vec::new();
                let mut coef = Vec::new();
                for (i, &a) in s.alpha.iter().enumerate() {
                    if a > 0.0 {
                        sv.extend_from_slice(&data.x[i * data.dim..(i + 1) * data.dim]);
                        coef.push(a * data.y[i]);
                    }
                }
                if kernel == Kernel::Linear {
                    // Collapse to w for fast prediction.
                    let mut w = vec![0.0; data.dim];
                    for (k, cf) in coef.iter().enumerate() {
                        for d in 0..data.dim {
                            w[d] += cf * sv[k * data.dim + d];
                        }
                    }
                    Decision::Linear { w, b: -s.rho }
                } else {
                    Decision::Kernel { kernel, dim: data.dim, sv, coef, rho: s.rho }
                }
            }
            Solver::Linear => {
                let p = Problem { dim: data.dim, x: &data.x, y: &data.y, c: &c };
                let s = dcd::solve(
                    &p,
                    cfg.loss,
                    cfg.linear_tolerance,
                    (cfg.max_iter / 10).clamp(1, 100_000),
                    seed,
                    cfg.shrinking,
                );
                if !s.converged {
                    capped = Some(format!("dcd: {} epochs (max_iter / 10)", s.epochs));
                }
                Decision::Linear { w: s.w, b: s.b }
            }
        };
        let platt = cfg.probability.then(|| {
            let f: Vec<f64> =
                (0..data.len()).map(|i| decision.value(&data.x[i * data.dim..(i + 1) * data.dim])).collect();
            platt::fit(&f, &data.y, &data.weight)
        });
        BinarySvm { decision, platt, capped }
    }

    pub fn value(&self, x: &[f64]) -> f64 {
        self.decision.value(x)
    }

    pub fn probability(&self, x: &[f64]) -> f64 {
        let f = self.value(x);
        match self.platt {
            Some((a, b)) => platt::probability(a, b, f),
            None => 1.0 / (1.0 + (-f).exp()),
        }
    }
}

/// A fitted SVM classifier: binary, or one-vs-all over `n` classes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SvmModel {
    pub describe: String,
    pub dim: usize,
    pub n_classes: usize,
    /// One machine for a binary model (class 1 positive), else one per class.
    pub machines: Vec<BinarySvm>,
}

impl SvmModel {
    /// Load a model saved by [`SvmModel::to_json`].
    pub fn from_json(s: &str) -> Result<SvmModel, LearnError> {
        let m: SvmModel = serde_json::from_str(s).map_err(|e| LearnError::Format(e.to_string()))?;
        let expect = if m.n_classes == 2 { 1 } else { m.n_classes };
        if m.machines.len() != expect {
            return Err(LearnError::Format(format!(
                "{} machines for {} classes (expected {expect})",
                m.machines.len(),
                m.n_classes
            )));
        }
        Ok(m)
    }

    /// The model as JSON.
    pub fn to_json(&self) -> Result<String, LearnError> {
        serde_json::to_string(self).map_err(|e| LearnError::Format(e.to_string()))
    }

    /// Total support vectors over all machines.
    pub fn n_support(&self) -> usize {
        self.machines.iter().map(|m| m.decision.n_support()).sum()
    }
}

impl Model for SvmModel {
    fn describe(&self) -> String {
        self.describe.clone()
    }
    fn n_classes(&self) -> usize {
        self.n_classes
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn scores(&self, x: &[f64], out: &mut [f64]) {
        if self.n_classes == 2 {
            let f = self.machines[0].value(x);
            out[0] = -f;
            out[1] = f;
        } else {
            for (o, m) in out.iter_mut().zip(&self.machines) {
                *o = m.value(x);
            }
        }
    }
    fn probabilities(&self, x: &[f64], out: &mut [f64]) {
        if self.n_classes == 2 {
            let p = self.machines[0].probability(x);
            out[0] = 1.0 - p;
            out[1] = p;
        } else {
            let mut s = 0.0;
            for (o, m) in out.iter_mut().zip(&self.machines) {
                *o = m.probability(x);
                s += *o;
            }
            for o in out.iter_mut() {
                *o /= s.max(1e-300);
            }
        }
    }
    fn to_bytes(&self) -> Result<Vec<u8>, LearnError> {
        self.to_json().map(String::into_bytes)
    }
    fn clone_box(&self) -> Box<dyn Model> {
        Box::new(self.clone())
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
    fn unconverged(&self) -> Vec<String> {
        let one = self.machines.len() == 1;
        self.machines
            .iter()
            .enumerate()
            .filter_map(|(k, m)| {
                let c = m.capped.as_ref()?;
                Some(if one { c.clone() } else { format!("{c}, class {k} vs rest") })
            })
            .collect()
    }
}

/// The SVM learner: binary for 2 classes, one-vs-all otherwise.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SvmLearner {
    pub config: SvmConfig,
}

impl SvmLearner {
    pub fn new(config: SvmConfig) -> Self {
        SvmLearner { config }
    }

    /// Fit, returning the concrete model type.
    pub fn fit_svm(&self, data: &Dataset, seed: u64) -> Result<SvmModel, LearnError> {
        self.config.validate()?;
        if data.is_empty() {
            return Err(LearnError::Empty);
        }
        let dim = data.dim();
        let k = data.n_classes();
        // Merge identical (x, class) first; every binary problem starts from it.
        let merged = Compressed::new(dim, (0..data.len()).map(|i| (data.row(i), data.label(i) as f64, 1.0)));
        let problem = |positive: usize| {
            Compressed::new(
                dim,
                (0..merged.len()).map(|i| {
                    let y = if merged.y[i] as usize == positive { 1.0 } else { -1.0 };
                    (&merged.x[i * dim..(i + 1) * dim], y, merged.weight[i])
                }),
            )
        };
        let machines = if k == 2 {
            vec![BinarySvm::fit(&self.config, &problem(1), seed)]
        } else {
            (0..k)
                .map(|c| {
                    BinarySvm::fit(&self.config, &problem(c), hypodagger::seed::derive(seed, "ova", c as u64))
                })
                .collect()
        };
        let form = if k == 2 { "binary" } else { "ova" };
        Ok(SvmModel {
            describe: format!("{form}-svm {}", self.config.describe()),
            dim,
            n_classes: k,
            machines,
        })
    }
}

impl Learner for SvmLearner {
    fn describe(&self) -> String {
        self.config.describe()
    }
    fn validate(&self) -> Result<(), LearnError> {
        self.config.validate()
    }
    fn fit(&self, data: &Dataset, seed: u64) -> Result<Box<dyn Model>, LearnError> {
        Ok(Box::new(self.fit_svm(data, seed)?))
    }
}

#[cfg(test)]
mod tests;
