//! Cost-sensitive one-against-all (CSOAA, as Vowpal Wabbit's `--csoaa`):
//! one regressor per class predicting the class's cost from the features,
//! acting by the cheapest prediction. The learner of AggreVaTe (Ross &
//! Bagnell 2014): it fits datasets whose rows carry the expert's cost-to-go
//! of every action ([`Dataset::push_costs`]), and [`Learner::wants_costs`]
//! tells the DAgger loop to label states that way.
//!
//! Each model's score of class `k` is the *negated* predicted cost, so the
//! decoders' highest score is the cheapest action. Three regressors:
//!
//! * `kernel`: exact kernel ridge regression with an RBF kernel, per class
//!   over the rows that price it (`(K + λI) α = y - ȳ`, Cholesky);
//! * `linear`: ridge regression with an unpenalised bias;
//! * `mlp`: one net whose outputs regress every class at once (masked
//!   squared error, [`NetLearner::fit_regression`]).

use crate::linear::LinearModel;
use crate::nn::{cost_scale, Arch, NetLearner, NetModel, TrainConfig};
use hypodagger::check;
use hypodagger::{Dataset, LearnError, Learner, Model};
use serde::{Deserialize, Serialize};

/// Which regressor predicts each class's cost.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Regressor {
    Kernel,
    Linear,
    Mlp,
}

/// `model = { type = "csoaa", ... }`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CsoaaConfig {
    pub regressor: Regressor,
    /// Ridge penalty λ (kernel and linear).
    pub lambda: f64,
    /// RBF width γ of the kernel regressor, `exp(-γ |x - x'|²)`.
    pub gamma: f64,
    /// Kernel: the most rows one fit may take (exact kernel ridge costs
    /// O(n³)); a larger dataset is refused, not subsampled.
    pub max_rows: usize,
    /// Regress each row's costs relative to its cheapest action
    /// (`Q(s, a) - min_a' Q(s, a')`, the advantage) instead of the costs
    /// themselves: the same cheapest action, without the spread of `V(s)`
    /// across states in the targets. Off: plain CSOAA, as Vowpal Wabbit's.
    pub relative: bool,
    /// MLP settings.
    pub hidden: Vec<usize>,
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
}

impl Default for CsoaaConfig {
    fn default() -> Self {
        let t = TrainConfig::default();
        CsoaaConfig {
            regressor: Regressor::Kernel,
            lambda: 0.1,
            gamma: 2.0,
            max_rows: 6000,
            relative: false,
            hidden: vec![64, 64],
            epochs: t.epochs,
            batch_size: t.batch_size,
            learning_rate: t.learning_rate,
            weight_decay: t.weight_decay,
        }
    }
}

/// The CSOAA learner.
#[derive(Clone, Debug, PartialEq)]
pub struct CsoaaLearner {
    pub config: CsoaaConfig,
}

impl CsoaaLearner {
    fn net(&self) -> NetLearner {
        let c = &self.config;
        NetLearner {
            arch: Arch::Mlp { dim: 0, hidden: c.hidden.clone(), classes: 0 },
            train: TrainConfig {
                epochs: c.epochs,
                batch_size: c.batch_size,
                learning_rate: c.learning_rate,
                weight_decay: c.weight_decay,
            },
        }
    }
}

impl Learner for CsoaaLearner {
    fn describe(&self) -> String {
        let c = &self.config;
        let rel = if c.relative { ", relative" } else { "" };
        match c.regressor {
            Regressor::Kernel => format!("csoaa(kernel ridge rbf, λ={}, γ={}{rel})", c.lambda, c.gamma),
            Regressor::Linear => format!("csoaa(ridge, λ={}{rel})", c.lambda),
            Regressor::Mlp => format!("csoaa(mlp {:?}{rel})", c.hidden),
        }
    }
    fn validate(&self) -> Result<(), LearnError> {
        let c = &self.config;
        check::non_negative("csoaa.lambda", c.lambda)?;
        check::positive("csoaa.gamma", c.gamma)?;
        check::count("csoaa.max_rows", c.max_rows, 1, 100_000)?;
        if c.regressor == Regressor::Kernel && c.lambda == 0.0 {
            return Err(LearnError::HyperParameter(
                "csoaa.lambda = 0: the kernel regressor needs a positive ridge penalty".into(),
            ));
        }
        if c.regressor == Regressor::Mlp {
            self.net()
                .check()
                .map_err(|e| LearnError::HyperParameter(e.to_string().replace("mlp", "csoaa")))?;
        }
        Ok(())
    }
    fn fit(&self, data: &Dataset, seed: u64) -> Result<Box<dyn Model>, LearnError> {
        self.fit_from(data, seed, None)
    }
    fn fit_from(
        &self,
        data: &Dataset,
        seed: u64,
        previous: Option<&dyn Model>,
    ) -> Result<Box<dyn Model>, LearnError> {
        self.validate()?;
        if data.is_empty() {
            return Err(LearnError::Empty);
        }
        if !data.has_costs() {
            return Err(LearnError::HyperParameter(
                "csoaa needs a cost per class (an expert with a cost-to-go, e.g. `optimal`)".into(),
            ));
        }
        let c = &self.config;
        let relative;
        let data = if c.relative {
            relative = relative_costs(data);
            &relative
        } else {
            data
        };
        Ok(match c.regressor {
            Regressor::Mlp => {
                let init = previous.and_then(|m| m.as_any().downcast_ref::<NetModel>());
                Box::new(self.net().fit_regression(data, seed, init)?)
            }
            Regressor::Linear => Box::new(ridge(data, c.lambda, self.describe())),
            Regressor::Kernel => {
                if data.len() > c.max_rows {
                    return Err(LearnError::HyperParameter(format!(
                        "csoaa.max_rows = {}: the kernel regressor would fit {} rows (exact kernel ridge is cubic in them); raise it or use regressor = \"linear\"",
                        c.max_rows,
                        data.len()
                    )));
                }
                Box::new(KernelRidgeModel::fit(data, c.lambda, c.gamma, self.describe())?)
            }
        })
    }
    fn supports_warm_start(&self) -> bool {
        self.config.regressor == Regressor::Mlp
    }
    fn wants_costs(&self) -> bool {
        true
    }
}

/// `data` with each row's costs less the row's cheapest (finite) cost.
fn relative_costs(data: &Dataset) -> Dataset {
    let mut out = Dataset::new(data.dim(), data.n_classes());
    for i in 0..data.len() {
        let c = data.costs(i).expect("costs checked");
        let min = c.iter().copied().filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
        let rel: Vec<f64> = c.iter().map(|v| v - min).collect();
        out.push_costs(data.row(i), &rel);
    }
    out
}

/// Rows of `data` that price class `k`, with the negated cost.
fn targets(data: &Dataset, k: usize) -> (Vec<usize>, Vec<f64>) {
    (0..data.len())
        .filter_map(|i| {
            let c = data.costs(i).expect("costs checked")[k];
            c.is_finite().then_some((i, -c))
        })
        .unzip()
}

/// Solve `a x = b` for symmetric positive definite `a` (`n x n`, row-major)
/// by Cholesky; `None` if `a` is not positive definite.
fn cholesky_solve(mut a: Vec<f64>, n: usize, b: &[f64]) -> Option<Vec<f64>> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for p in 0..j {
            d -= a[j * n + p] * a[j * n + p];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let (ri, rj) = (i * n, j * n);
            let mut v = a[ri + j];
            for p in 0..j {
                v -= a[ri + p] * a[rj + p];
            }
            a[ri + j] = v / d;
        }
    }
    let mut y = b.to_vec();
    for i in 0..n {
        for p in 0..i {
            y[i] -= a[i * n + p] * y[p];
        }
        y[i] /= a[i * n + i];
    }
    for i in (0..n).rev() {
        for p in i + 1..n {
            y[i] -= a[p * n + i] * y[p];
        }
        y[i] /= a[i * n + i];
    }
    Some(y)
}

/// Ridge regression per class with an unpenalised bias: a linear model
/// whose score of class `k` is the predicted negated cost. A class no row
/// prices scores the negated mean cost.
fn ridge(data: &Dataset, lambda: f64, describe: String) -> LinearModel {
    let (d, kc) = (data.dim(), data.n_classes());
    let (mu, _) = cost_scale(data);
    let mut w = vec![0.0; kc * (d + 1)];
    for k in 0..kc {
        let (rows, y) = targets(data, k);
        let out = &mut w[k * (d + 1)..(k + 1) * (d + 1)];
        if rows.is_empty() {
            out[d] = -mu;
            continue;
        }
        let n = rows.len() as f64;
        let mut xm = vec![0.0; d];
        for &i in &rows {
            for (m, v) in xm.iter_mut().zip(data.row(i)) {
                *m += v / n;
            }
        }
        let ym = y.iter().sum::<f64>() / n;
        // (Xcᵀ Xc + λ I) w = Xcᵀ yc, with a tiny jitter so constant features stay solvable.
        let mut a = vec![0.0; d * d];
        let mut b = vec![0.0; d];
        for (&i, &yi) in rows.iter().zip(&y) {
            let x = data.row(i);
            for p in 0..d {
                let xp = x[p] - xm[p];
                b[p] += xp * (yi - ym);
                for q in 0..d {
                    a[p * d + q] += xp * (x[q] - xm[q]);
                }
            }
        }
        for p in 0..d {
            a[p * d + p] += lambda.max(1e-9);
        }
        let sol = cholesky_solve(a, d, &b).unwrap_or_else(|| vec![0.0; d]);
        out[..d].copy_from_slice(&sol);
        out[d] = ym - sol.iter().zip(&xm).map(|(a, b)| a * b).sum::<f64>();
    }
    LinearModel { describe, dim: d, n_classes: kc, w, probabilistic: false, capped: None }
}

/// Kernel ridge regression per class over the dataset's rows: the score of
/// class `k` at `x` is `b_k + Σ_i α_ki exp(-γ |x - x_i|²)`, the predicted
/// negated cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KernelRidgeModel {
    pub describe: String,
    pub dim: usize,
    pub n_classes: usize,
    pub gamma: f64,
    /// The training rows, row-major.
    pub x: Vec<f64>,
    /// `n_classes` x rows; zero where a row does not price the class.
    pub alpha: Vec<f64>,
    pub bias: Vec<f64>,
}

impl KernelRidgeModel {
    fn fit(
        data: &Dataset,
        lambda: f64,
        gamma: f64,
        describe: String,
    ) -> Result<KernelRidgeModel, LearnError> {
        let (d, kc, n) = (data.dim(), data.n_classes(), data.len());
        let x: Vec<f64> = (0..n).flat_map(|i| data.row(i).iter().copied()).collect();
        let rbf = |i: usize, j: usize| {
            let s: f64 =
                x[i * d..(i + 1) * d].iter().zip(&x[j * d..(j + 1) * d]).map(|(a, b)| (a - b).powi(2)).sum();
            (-gamma * s).exp()
        };
        let mut gram = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..=i {
                let v = rbf(i, j);
                gram[i * n + j] = v;
                gram[j * n + i] = v;
            }
        }
        let (mu, _) = cost_scale(data);
        let mut alpha = vec![0.0; kc * n];
        let mut bias = vec![-mu; kc];
        for k in 0..kc {
            let (rows, y) = targets(data, k);
            if rows.is_empty() {
                continue;
            }
            let m = rows.len();
            let ym = y.iter().sum::<f64>() / m as f64;
            let mut a = vec![0.0; m * m];
            for (p, &i) in rows.iter().enumerate() {
                for (q, &j) in rows.iter().enumerate() {
                    a[p * m + q] = gram[i * n + j];
                }
                a[p * m + p] += lambda;
            }
            let yc: Vec<f64> = y.iter().map(|v| v - ym).collect();
            let sol = cholesky_solve(a, m, &yc).ok_or_else(|| {
                LearnError::HyperParameter(format!(
                    "csoaa.lambda = {lambda}: the kernel system is not positive definite; raise it"
                ))
            })?;
            for (&i, s) in rows.iter().zip(sol) {
                alpha[k * n + i] = s;
            }
            bias[k] = ym;
        }
        Ok(KernelRidgeModel { describe, dim: d, n_classes: kc, gamma, x, alpha, bias })
    }

    /// Read a model saved by [`Model::to_bytes`].
    pub fn from_json(s: &str) -> Result<KernelRidgeModel, LearnError> {
        let m: KernelRidgeModel = serde_json::from_str(s).map_err(|e| LearnError::Format(e.to_string()))?;
        let n = m.x.len().checked_div(m.dim).unwrap_or(0);
        if m.dim == 0
            || m.x.len() != n * m.dim
            || m.alpha.len() != m.n_classes * n
            || m.bias.len() != m.n_classes
        {
            return Err(LearnError::Format("kernel ridge model: inconsistent sizes".into()));
        }
        Ok(m)
    }
}

impl Model for KernelRidgeModel {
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
        let (d, n) = (self.dim, self.x.len() / self.dim.max(1));
        out.copy_from_slice(&self.bias);
        for i in 0..n {
            let s: f64 = self.x[i * d..(i + 1) * d].iter().zip(x).map(|(a, b)| (a - b).powi(2)).sum();
            let kv = (-self.gamma * s).exp();
            for (k, o) in out.iter_mut().enumerate() {
                *o += self.alpha[k * n + i] * kv;
            }
        }
    }
    /// A softmax of the scores (negated predicted costs): an ordering, not
    /// calibrated probabilities.
    fn probabilities(&self, x: &[f64], out: &mut [f64]) {
        self.scores(x, out);
        crate::linear::softmax(out);
    }
    fn to_bytes(&self) -> Result<Vec<u8>, LearnError> {
        serde_json::to_vec(self).map_err(|e| LearnError::Format(e.to_string()))
    }
    fn clone_box(&self) -> Box<dyn Model> {
        Box::new(self.clone())
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Costs that are a known function of the features: every regressor
    /// should pick the cheapest class on the training rows.
    fn priced() -> Dataset {
        let mut d = Dataset::new(2, 3);
        for i in 0..60 {
            let (a, b) = ((i % 10) as f64 / 9.0, (i / 10) as f64 / 5.0);
            // Class 0 is cheap where a is small, class 2 where a is large; class 1 is never priced at i % 7 == 0.
            let c1 = if i % 7 == 0 { f64::NAN } else { 1.0 + 0.2 * b };
            d.push_costs(&[a, b], &[3.0 * a, c1, 3.0 * (1.0 - a)]);
        }
        d
    }

    #[test]
    fn every_regressor_recovers_the_cheapest_class() {
        let d = priced();
        for (r, relative) in [Regressor::Linear, Regressor::Kernel, Regressor::Mlp]
            .into_iter()
            .flat_map(|r| [(r, false), (r, true)])
        {
            let l = CsoaaLearner {
                config: CsoaaConfig {
                    regressor: r,
                    relative,
                    epochs: 400,
                    hidden: vec![16],
                    ..Default::default()
                },
            };
            assert!(l.wants_costs());
            let m = l.fit(&d, 3).unwrap();
            let right = (0..d.len()).filter(|&i| m.predict(d.row(i)) == d.label(i)).count();
            // Linear costs in the features: ridge and the kernel fit them closely; the
            // boundary cells (a = 1/3, 2/3, where two costs tie within 0.2) may go either way.
            assert!(right as f64 >= 0.8 * d.len() as f64, "{r:?}: {right} of {}", d.len());
            let back = crate::load_model(&m.to_bytes().unwrap()).unwrap();
            let (mut s1, mut s2) = ([0.0; 3], [0.0; 3]);
            m.scores(d.row(4), &mut s1);
            back.scores(d.row(4), &mut s2);
            assert_eq!(s1, s2, "{r:?} reloads");
        }
    }

    #[test]
    fn kernel_ridge_matches_its_normal_equations() {
        // One class, three rows: (K + λI) α = y - ȳ, checked by substitution.
        let mut d = Dataset::new(1, 1);
        for (x, c) in [(0.0, 1.0), (0.5, 2.0), (1.0, 4.0)] {
            d.push_costs(&[x], &[c]);
        }
        let m = KernelRidgeModel::fit(&d, 0.5, 1.0, "t".into()).unwrap();
        let y = [-1.0, -2.0, -4.0];
        let ym = y.iter().sum::<f64>() / 3.0;
        for (i, yi) in y.iter().enumerate() {
            let xi = d.row(i)[0];
            let ka: f64 = (0..3).map(|j| (-(xi - d.row(j)[0]).powi(2)).exp() * m.alpha[j]).sum();
            assert!((ka + 0.5 * m.alpha[i] - (yi - ym)).abs() < 1e-12);
        }
        assert!((m.bias[0] - ym).abs() < 1e-12);
    }

    #[test]
    fn plain_data_and_bad_settings_are_refused() {
        let mut plain = Dataset::new(2, 3);
        plain.push(&[0.0, 1.0], 1);
        let l = CsoaaLearner { config: CsoaaConfig::default() };
        assert!(l.fit(&plain, 1).err().unwrap().to_string().contains("cost per class"));
        let small = CsoaaLearner { config: CsoaaConfig { max_rows: 10, ..Default::default() } };
        assert!(small.fit(&priced(), 1).err().unwrap().to_string().contains("csoaa.max_rows = 10"));
        let bad = CsoaaLearner { config: CsoaaConfig { gamma: -1.0, ..Default::default() } };
        assert!(bad.validate().unwrap_err().to_string().contains("csoaa.gamma = -1"));
    }
}
