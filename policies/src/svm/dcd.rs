//! Linear SVM by dual coordinate descent (Hsieh, Chang, Lin, Keerthi &
//! Sundararajan, *A Dual Coordinate Descent Method for Large-scale Linear
//! SVM*, ICML 2008 — the liblinear solver).
//!
//! The bias is learned as the weight of a constant feature 1 appended to every
//! sample (liblinear's `-B 1`), so it is regularised with `w`.
//! Hinge (L1) loss: `0 ≤ a_i ≤ C_i`; squared hinge (L2) loss: `a_i ≥ 0` with
//! `1 / (2 C_i)` added to the diagonal.

use super::Problem;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

/// The loss of the linear SVM.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Loss {
    Hinge,
    SquaredHinge,
}

/// The fitted weights: `f(x) = w·x + b`.
#[derive(Clone, Debug)]
pub struct LinearSolution {
    pub w: Vec<f64>,
    pub b: f64,
    pub alpha: Vec<f64>,
    pub epochs: usize,
    /// The projected-gradient spread fell below `eps` (else: `max_epochs` ran out).
    pub converged: bool,
}

/// Fit to projected-gradient spread `eps` (at most `max_epochs` passes in a
/// seeded random order).
///
/// With `shrinking` (liblinear's, Hsieh et al. 2008 §3.2): a variable at a
/// bound whose gradient lies beyond the last pass's projected-gradient
/// extremes is set aside for the following passes; when the active ones
/// meet the tolerance every variable comes back for a last check. The same
/// stopping rule on every variable; without shrinking the passes are exactly
/// the plain solver's.
pub fn solve(
    p: &Problem,
    loss: Loss,
    eps: f64,
    max_epochs: usize,
    seed: u64,
    shrinking: bool,
) -> LinearSolution {
    let Problem { dim, x, y, c } = *p;
    let n = y.len();
    let row = |i: usize| &x[i * dim..(i + 1) * dim];
    let (upper, diag): (Vec<f64>, Vec<f64>) = match loss {
        Loss::Hinge => (c.to_vec(), vec![0.0; n]),
        Loss::SquaredHinge => (vec![f64::INFINITY; n], c.iter().map(|ci| 0.5 / ci).collect()),
    };
    // w has dim + 1 entries: the last is the bias weight of the constant 1.
    let mut w = vec![0.0; dim + 1];
    let mut alpha = vec![0.0; n];
    let qd: Vec<f64> = (0..n).map(|i| row(i).iter().map(|v| v * v).sum::<f64>() + 1.0 + diag[i]).collect();
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut epochs = 0;
    let mut converged = false;
    let mut active = n;
    // The last pass's projected-gradient extremes (the shrinking thresholds).
    let (mut pg_max_old, mut pg_min_old) = (f64::INFINITY, f64::NEG_INFINITY);
    while epochs < max_epochs {
        epochs += 1;
        order[..active].shuffle(&mut rng);
        // Starting the spread at 0 makes it bound max |PG| (equal non-zero
        // projected gradients would otherwise read as converged).
        let (mut pg_max, mut pg_min) = (0.0f64, 0.0f64);
        let mut s = 0;
        while s < active {
            let i = order[s];
            let xi = row(i);
            let wx: f64 = xi.iter().zip(&w).map(|(a, b)| a * b).sum::<f64>() + w[dim];
            let g = y[i] * wx - 1.0 + diag[i] * alpha[i];
            let set_aside = shrinking
                && ((alpha[i] <= 0.0 && g > pg_max_old) || (alpha[i] >= upper[i] && g < pg_min_old));
            if set_aside {
                active -= 1;
                order.swap(s, active);
                continue;
            }
            let pg = if alpha[i] <= 0.0 {
                g.min(0.0)
            } else if alpha[i] >= upper[i] {
                g.max(0.0)
            } else {
                g
            };
            pg_max = pg_max.max(pg);
            pg_min = pg_min.min(pg);
            if pg.abs() > 1e-12 {
                let old = alpha[i];
                alpha[i] = (alpha[i] - g / qd[i]).clamp(0.0, upper[i]);
                let d = (alpha[i] - old) * y[i];
                for (wk, xk) in w.iter_mut().zip(xi) {
                    *wk += d * xk;
                }
                w[dim] += d;
            }
            s += 1;
        }
        if pg_max - pg_min < eps {
            if active == n {
                converged = true;
                break;
            }
            // The active ones meet the tolerance: check every variable.
            active = n;
            (pg_max_old, pg_min_old) = (f64::INFINITY, f64::NEG_INFINITY);
            continue;
        }
        pg_max_old = if pg_max <= 0.0 { f64::INFINITY } else { pg_max };
        pg_min_old = if pg_min >= 0.0 { f64::NEG_INFINITY } else { pg_min };
    }
    let b = w.pop().unwrap_or(0.0);
    LinearSolution { w, b, alpha, epochs, converged }
}

/// The primal objective `½(|w|² + b²) + Σ C_i loss_i` (for tests).
pub fn primal(dim: usize, x: &[f64], y: &[f64], c: &[f64], loss: Loss, w: &[f64], b: f64) -> f64 {
    let mut obj = 0.5 * (w.iter().map(|v| v * v).sum::<f64>() + b * b);
    for i in 0..y.len() {
        let f: f64 = x[i * dim..(i + 1) * dim].iter().zip(w).map(|(a, b)| a * b).sum::<f64>() + b;
        let m = (1.0 - y[i] * f).max(0.0);
        obj += c[i] * if loss == Loss::Hinge { m } else { m * m };
    }
    obj
}
