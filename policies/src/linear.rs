//! Linear multiclass models: multinomial logistic regression (L-BFGS) and the
//! Crammer–Singer multiclass SVM (the sequential dual method of Keerthi,
//! Sundararajan, Chang, Hsieh & Lin, KDD 2008 — liblinear's `-s 4`).
//!
//! Both merge identical samples into weighted ones first (exact, as for the
//! SVMs) and learn a bias as the weight of a constant feature.

use crate::svm::Compressed;
use hypodagger::{Dataset, LearnError, Learner, Model};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

/// `scores = W [x; 1]`, `W` of `n_classes x (dim + 1)` row-major.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinearModel {
    pub describe: String,
    pub dim: usize,
    pub n_classes: usize,
    pub w: Vec<f64>,
    /// Scores are log-probabilities up to a constant (logistic) or margins (SVM).
    pub probabilistic: bool,
    /// Set when the solver stopped at its iteration cap before meeting its
    /// tolerance: what it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capped: Option<String>,
}

impl LinearModel {
    pub fn from_json(s: &str) -> Result<LinearModel, LearnError> {
        let m: LinearModel = serde_json::from_str(s).map_err(|e| LearnError::Format(e.to_string()))?;
        if m.w.len() != m.n_classes * (m.dim + 1) {
            return Err(LearnError::Format(format!(
                "{} weights for {} classes x {} features",
                m.w.len(),
                m.n_classes,
                m.dim + 1
            )));
        }
        Ok(m)
    }
}

/// `s` replaced by its softmax, in place.
pub fn softmax(s: &mut [f64]) {
    let m = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut z = 0.0;
    for v in s.iter_mut() {
        *v = (*v - m).exp();
        z += *v;
    }
    for v in s.iter_mut() {
        *v /= z;
    }
}

impl Model for LinearModel {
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
        let d1 = self.dim + 1;
        for (k, o) in out.iter_mut().enumerate() {
            let w = &self.w[k * d1..(k + 1) * d1];
            *o = w[..self.dim].iter().zip(x).map(|(a, b)| a * b).sum::<f64>() + w[self.dim];
        }
    }
    fn probabilities(&self, x: &[f64], out: &mut [f64]) {
        self.scores(x, out);
        softmax(out);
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
    fn unconverged(&self) -> Vec<String> {
        self.capped.iter().cloned().collect()
    }
}

/// Merge identical (x, class) samples.
fn merged(data: &Dataset) -> Compressed {
    Compressed::new(data.dim(), (0..data.len()).map(|i| (data.row(i), data.label(i) as f64, 1.0)))
}

/// Multinomial logistic regression hyper-parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogisticConfig {
    /// L2 penalty on the weights (not the bias), per sample: the objective is
    /// the mean cross-entropy plus `l2 / 2 |W|²`.
    pub l2: f64,
    pub max_iter: usize,
    /// Stop when the gradient's largest entry is below this.
    pub tolerance: f64,
}

impl Default for LogisticConfig {
    fn default() -> Self {
        LogisticConfig { l2: 1e-4, max_iter: 500, tolerance: 1e-6 }
    }
}

/// Multinomial logistic regression by L-BFGS (memory 10, Armijo backtracking).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogisticLearner {
    pub config: LogisticConfig,
}

impl LogisticConfig {
    /// Check the values; the message names the field (`logistic.FIELD`).
    pub fn validate(&self) -> Result<(), LearnError> {
        use hypodagger::check::{self, limits};
        check::non_negative("logistic.l2", self.l2)?;
        check::count("logistic.max_iter", self.max_iter, 1, limits::ITERATIONS)?;
        check::positive("logistic.tolerance", self.tolerance)?;
        Ok(())
    }
}

impl LogisticLearner {
    /// Objective and gradient at `w`.
    fn objective(&self, c: &Compressed, k: usize, w: &[f64], grad: &mut [f64]) -> f64 {
        let d = c.dim;
        let d1 = d + 1;
        let total: f64 = c.weight.iter().sum();
        grad.iter_mut().for_each(|g| *g = 0.0);
        let mut f = 0.0;
        let mut s = vec![0.0; k];
        for i in 0..c.len() {
            let x = &c.x[i * d..(i + 1) * d];
            for (m, sm) in s.iter_mut().enumerate() {
                let wm = &w[m * d1..(m + 1) * d1];
                *sm = wm[..d].iter().zip(x).map(|(a, b)| a * b).sum::<f64>() + wm[d];
            }
            let y = c.y[i] as usize;
            let mx = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lse = mx + s.iter().map(|v| (v - mx).exp()).sum::<f64>().ln();
            let wi = c.weight[i] / total;
            f += wi * (lse - s[y]);
            for (m, &sm) in s.iter().enumerate() {
                let p = (sm - lse).exp() - f64::from(u8::from(m == y));
                let g = &mut grad[m * d1..(m + 1) * d1];
                for (gj, xj) in g[..d].iter_mut().zip(x) {
                    *gj += wi * p * xj;
                }
                g[d] += wi * p;
            }
        }
        let l2 = self.config.l2;
        for m in 0..k {
            for j in 0..d {
                let v = w[m * d1 + j];
                f += 0.5 * l2 * v * v;
                grad[m * d1 + j] += l2 * v;
            }
        }
        f
    }

    pub fn fit_linear(&self, data: &Dataset, init: Option<&LinearModel>) -> Result<LinearModel, LearnError> {
        let cfg = &self.config;
        cfg.validate()?;
        if data.is_empty() {
            return Err(LearnError::Empty);
        }
        let c = merged(data);
        let k = data.n_classes();
        let n = k * (c.dim + 1);
        let mut w = match init {
            Some(m) if m.w.len() == n => m.w.clone(),
            _ => vec![0.0; n],
        };
        let mut g = vec![0.0; n];
        let mut f = self.objective(&c, k, &w, &mut g);
        let (mut ss, mut ys): (Vec<Vec<f64>>, Vec<Vec<f64>>) = (Vec::new(), Vec::new());
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let mut g_new = vec![0.0; n];
        let mut converged = false;
        let mut iterations = 0;
        while iterations < cfg.max_iter {
            if g.iter().fold(0.0f64, |m, v| m.max(v.abs())) < cfg.tolerance {
                converged = true;
                break;
            }
            iterations += 1;
            // Two-loop recursion for the direction -H g.
            let mut q = g.clone();
            let mut alphas = Vec::with_capacity(ss.len());
            for (s, y) in ss.iter().zip(&ys).rev() {
                let a = dot(s, &q) / dot(y, s);
                for (qi, yi) in q.iter_mut().zip(y) {
                    *qi -= a * yi;
                }
                alphas.push(a);
            }
            if let (Some(s), Some(y)) = (ss.last(), ys.last()) {
                let gamma = dot(s, y) / dot(y, y);
                q.iter_mut().for_each(|v| *v *= gamma);
            }
            for ((s, y), a) in ss.iter().zip(&ys).zip(alphas.iter().rev()) {
                let b = dot(y, &q) / dot(y, s);
                for (qi, si) in q.iter_mut().zip(s) {
                    *qi += (a - b) * si;
                }
            }
            let dir: Vec<f64> = q.iter().map(|v| -v).collect();
            let slope = dot(&g, &dir);
            if slope >= 0.0 {
                ss.clear();
                ys.clear();
                continue;
            }
            let mut step = 1.0;
            let mut w_new = vec![0.0; n];
            let f_new = loop {
                for j in 0..n {
                    w_new[j] = w[j] + step * dir[j];
                }
                let fv = self.objective(&c, k, &w_new, &mut g_new);
                if fv <= f + 1e-4 * step * slope || step < 1e-10 {
                    break fv;
                }
                step *= 0.5;
            };
            let s: Vec<f64> = w_new.iter().zip(&w).map(|(a, b)| a - b).collect();
            let y: Vec<f64> = g_new.iter().zip(&g).map(|(a, b)| a - b).collect();
            let improved = f - f_new;
            w = w_new;
            std::mem::swap(&mut g, &mut g_new);
            f = f_new;
            if dot(&s, &y) > 1e-12 {
                ss.push(s);
                ys.push(y);
                if ss.len() > 10 {
                    ss.remove(0);
                    ys.remove(0);
                }
            }
            if improved.abs() < 1e-12 * f.abs().max(1.0) {
                // No progress at machine precision: as converged as it gets.
                converged = true;
                break;
            }
        }
        Ok(LinearModel {
            describe: format!("logistic(l2={})", cfg.l2),
            dim: c.dim,
            n_classes: k,
            w,
            probabilistic: true,
            capped: (!converged).then(|| format!("l-bfgs: {iterations} iterations (max_iter)")),
        })
    }
}

impl Learner for LogisticLearner {
    fn describe(&self) -> String {
        format!("logistic(l2={})", self.config.l2)
    }
    fn validate(&self) -> Result<(), LearnError> {
        self.config.validate()
    }
    fn fit(&self, data: &Dataset, _seed: u64) -> Result<Box<dyn Model>, LearnError> {
        Ok(Box::new(self.fit_linear(data, None)?))
    }
    fn fit_from(
        &self,
        data: &Dataset,
        _seed: u64,
        previous: Option<&dyn Model>,
    ) -> Result<Box<dyn Model>, LearnError> {
        let init = previous.and_then(|m| m.as_any().downcast_ref::<LinearModel>());
        Ok(Box::new(self.fit_linear(data, init)?))
    }
    fn supports_warm_start(&self) -> bool {
        true
    }
}

/// Crammer–Singer multiclass SVM hyper-parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CrammerSingerConfig {
    pub c: f64,
    /// Stop when the largest per-sample violation is below this (liblinear: 0.1).
    pub tolerance: f64,
    pub max_epochs: usize,
}

impl Default for CrammerSingerConfig {
    fn default() -> Self {
        CrammerSingerConfig { c: 1.0, tolerance: 0.1, max_epochs: 1000 }
    }
}

impl CrammerSingerConfig {
    /// Check the values; the message names the field (`crammer_singer.FIELD`).
    pub fn validate(&self) -> Result<(), LearnError> {
        use hypodagger::check::{self, limits};
        check::positive("crammer_singer.c", self.c)?;
        check::positive("crammer_singer.tolerance", self.tolerance)?;
        check::count("crammer_singer.max_epochs", self.max_epochs, 1, limits::ITERATIONS)?;
        Ok(())
    }
}

/// The Crammer–Singer multiclass SVM, linear, by the sequential dual method.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CrammerSingerLearner {
    pub config: CrammerSingerConfig,
}

/// Solve `min ½ A Σ a_m² + Σ B_m a_m` s.t. `a_m ≤ C δ(m, y)`, `Σ a_m = 0`.
fn cs_subproblem(a: f64, b: &[f64], y: usize, c: f64, out: &mut [f64]) {
    let k = b.len();
    let mut d: Vec<f64> = b.to_vec();
    d[y] += a * c;
    d.sort_by(|p, q| q.total_cmp(p));
    let mut beta = d[0] - a * c;
    let mut r = 1;
    while r < k && beta < r as f64 * d[r] {
        beta += d[r];
        r += 1;
    }
    beta /= r as f64;
    for m in 0..k {
        let v = (beta - b[m]) / a;
        out[m] = if m == y { v.min(c) } else { v.min(0.0) };
    }
}

impl CrammerSingerLearner {
    pub fn fit_linear(&self, data: &Dataset, seed: u64) -> Result<LinearModel, LearnError> {
        let cfg = &self.config;
        cfg.validate()?;
        if data.is_empty() {
            return Err(LearnError::Empty);
        }
        let cz = merged(data);
        let (d, k) = (cz.dim, data.n_classes());
        let d1 = d + 1;
        let n = cz.len();
        let mut w = vec![0.0; k * d1];
        let mut alpha = vec![0.0; n * k];
        let norms: Vec<f64> =
            (0..n).map(|i| cz.x[i * d..(i + 1) * d].iter().map(|v| v * v).sum::<f64>() + 1.0).collect();
        let mut order: Vec<usize> = (0..n).collect();
        let mut rng = StdRng::seed_from_u64(seed);
        let (mut g, mut b, mut new) = (vec![0.0; k], vec![0.0; k], vec![0.0; k]);
        let mut converged = false;
        let mut epochs = 0;
        while epochs < cfg.max_epochs {
            epochs += 1;
            order.shuffle(&mut rng);
            let mut worst = 0.0f64;
            for &i in &order {
                let x = &cz.x[i * d..(i + 1) * d];
                let y = cz.y[i] as usize;
                let ci = cfg.c * cz.weight[i];
                for m in 0..k {
                    let wm = &w[m * d1..(m + 1) * d1];
                    g[m] = wm[..d].iter().zip(x).map(|(p, q)| p * q).sum::<f64>()
                        + wm[d]
                        + f64::from(u8::from(m != y));
                }
                let ai = &mut alpha[i * k..(i + 1) * k];
                let max_g = g.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let min_g = (0..k)
                    .filter(|&m| if m == y { ai[m] < ci } else { ai[m] < 0.0 })
                    .map(|m| g[m])
                    .fold(f64::INFINITY, f64::min);
                worst = worst.max(max_g - min_g);
                if max_g - min_g <= 1e-12 {
                    continue;
                }
                for m in 0..k {
                    b[m] = g[m] - norms[i] * ai[m];
                }
                cs_subproblem(norms[i], &b, y, ci, &mut new);
                for m in 0..k {
                    let delta = new[m] - ai[m];
                    ai[m] = new[m];
                    if delta.abs() > 1e-12 {
                        let wm = &mut w[m * d1..(m + 1) * d1];
                        for (wj, xj) in wm[..d].iter_mut().zip(x) {
                            *wj += delta * xj;
                        }
                        wm[d] += delta;
                    }
                }
            }
            if worst < cfg.tolerance {
                converged = true;
                break;
            }
        }
        Ok(LinearModel {
            describe: format!("crammer-singer(C={})", cfg.c),
            dim: d,
            n_classes: k,
            w,
            probabilistic: false,
            capped: (!converged).then(|| format!("crammer-singer: {epochs} epochs (max_epochs)")),
        })
    }
}

impl Learner for CrammerSingerLearner {
    fn describe(&self) -> String {
        format!("crammer-singer(C={})", self.config.c)
    }
    fn validate(&self) -> Result<(), LearnError> {
        self.config.validate()
    }
    fn fit(&self, data: &Dataset, seed: u64) -> Result<Box<dyn Model>, LearnError> {
        Ok(Box::new(self.fit_linear(data, seed)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three well-separated clusters on a line, with some repeats.
    fn blobs() -> Dataset {
        let mut d = Dataset::new(2, 3);
        for i in 0..60 {
            let c = i % 3;
            let t = (i as f64 * 0.37).sin() * 0.3;
            d.push(&[c as f64 * 2.0 + t, 1.0 - c as f64 + t * 0.5], c);
        }
        d
    }

    #[test]
    fn logistic_fits_and_has_a_zero_gradient() {
        let d = blobs();
        let l = LogisticLearner { config: LogisticConfig { l2: 1e-2, max_iter: 1000, tolerance: 1e-9 } };
        let m = l.fit_linear(&d, None).unwrap();
        assert!((0..d.len()).all(|i| m.predict(d.row(i)) == d.label(i)));
        let c = merged(&d);
        let mut g = vec![0.0; m.w.len()];
        l.objective(&c, 3, &m.w, &mut g);
        let gmax = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(gmax < 1e-6, "gradient {gmax}");
        let mut p = [0.0; 3];
        m.probabilities(d.row(0), &mut p);
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12 && p[0] > 0.5);
        let back = LinearModel::from_json(std::str::from_utf8(&m.to_bytes().unwrap()).unwrap()).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn cs_subproblem_is_feasible_and_optimal() {
        // Brute-force check on a 3-class subproblem over a grid.
        let (a, b, y, c) = (2.0, [0.3, -0.5, 0.8], 1usize, 1.0);
        let mut out = [0.0; 3];
        cs_subproblem(a, &b, y, c, &mut out);
        assert!(out.iter().sum::<f64>().abs() < 1e-12);
        assert!(out[y] <= c + 1e-12 && out[0] <= 1e-12 && out[2] <= 1e-12);
        let obj = |v: &[f64]| {
            0.5 * a * v.iter().map(|x| x * x).sum::<f64>() + v.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>()
        };
        let best = obj(&out);
        for i in 0..=100 {
            for j in 0..=100 {
                let v0 = -(i as f64) / 100.0;
                let v2 = -(j as f64) / 100.0;
                let v1 = -v0 - v2;
                if v1 <= c {
                    assert!(obj(&[v0, v1, v2]) >= best - 1e-9);
                }
            }
        }
    }

    #[test]
    fn crammer_singer_separates_blobs() {
        let d = blobs();
        let m = CrammerSingerLearner {
            config: CrammerSingerConfig { c: 10.0, tolerance: 1e-3, max_epochs: 10_000 },
        }
        .fit_linear(&d, 3)
        .unwrap();
        assert!((0..d.len()).all(|i| m.predict(d.row(i)) == d.label(i)));
    }
}
