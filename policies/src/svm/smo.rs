//! Binary C-SVC by sequential minimal optimisation with second-order
//! working-set selection (Fan, Chen & Lin, *Working Set Selection Using
//! Second Order Information for Training SVM*, JMLR 2005 — the libsvm solver),
//! with an LRU cache of kernel rows.
//!
//! Solves the dual
//! `min ½ aᵀQa − eᵀa  s.t.  0 ≤ a_i ≤ C_i,  yᵀa = 0`,  `Q_ij = y_i y_j K(x_i, x_j)`,
//! with a per-sample bound `C_i` (class weight times sample multiplicity).

use super::Kernel;
pub use super::Problem;

const TAU: f64 = 1e-12;

/// Least-recently-used cache of rows of `Q`.
struct RowCache {
    rows: Vec<Option<Box<[f64]>>>,
    prev: Vec<usize>,
    next: Vec<usize>,
    capacity: usize,
    used: usize,
}

impl RowCache {
    /// A cache for `n` rows of `n` values holding at most `mb` megabytes (at least 2 rows).
    fn new(n: usize, mb: usize) -> Self {
        let per_row = (n * 8).max(1);
        let capacity = ((mb << 20) / per_row).clamp(2, n.max(2));
        // Sentinel node `n` heads a circular list, most recent first.
        RowCache {
            rows: (0..n).map(|_| None).collect(),
            prev: vec![n; n + 1],
            next: vec![n; n + 1],
            capacity,
            used: 0,
        }
    }

    fn unlink(&mut self, i: usize) {
        let (p, q) = (self.prev[i], self.next[i]);
        self.next[p] = q;
        self.prev[q] = p;
    }

    fn push_front(&mut self, i: usize) {
        let head = self.rows.len();
        let first = self.next[head];
        self.next[head] = i;
        self.prev[i] = head;
        self.next[i] = first;
        self.prev[first] = i;
    }

    /// Row `i`, computing it with `fill` on a miss.
    fn get(&mut self, i: usize, fill: impl FnOnce(&mut [f64])) -> &[f64] {
        let n = self.rows.len();
        if self.rows[i].is_some() {
            self.unlink(i);
            self.push_front(i);
        } else {
            let mut buf = if self.used >= self.capacity {
                let victim = self.prev[n];
                self.unlink(victim);
                self.rows[victim].take().expect("listed rows are cached")
            } else {
                self.used += 1;
                vec![0.0; n].into_boxed_slice()
            };
            fill(&mut buf);
            self.rows[i] = Some(buf);
            self.push_front(i);
        }
        self.rows[i].as_deref().expect("just cached")
    }
}

/// The dual solution.
#[derive(Clone, Debug)]
pub struct Solution {
    pub alpha: Vec<f64>,
    /// Decision function `f(x) = Σ alpha_i y_i K(x_i, x) − rho`.
    pub rho: f64,
    /// Gradient of the dual objective `Qa − e` at the solution.
    pub gradient: Vec<f64>,
    pub iterations: usize,
    /// The stopping rule was met (else: `max_iter` ran out).
    pub converged: bool,
    /// Dual objective `½ aᵀQa − eᵀa`.
    pub objective: f64,
}

/// Solve the dual to tolerance `eps` on the maximal violating pair
/// (`m(a) − M(a) < eps`, libsvm's stopping rule).
#[allow(clippy::needless_range_loop)] // i, j, t index several arrays in step
pub fn solve(p: &Problem, kernel: Kernel, eps: f64, cache_mb: usize, max_iter: usize) -> Solution {
    let n = p.y.len();
    let row = |i: usize| &p.x[i * p.dim..(i + 1) * p.dim];
    let qd: Vec<f64> = (0..n).map(|i| kernel.eval(row(i), row(i))).collect();
    let mut cache = RowCache::new(n, cache_mb);
    let fill = |i: usize, out: &mut [f64]| {
        let xi = row(i);
        for (j, o) in out.iter_mut().enumerate() {
            *o = p.y[i] * p.y[j] * kernel.eval(xi, row(j));
        }
    };
    let mut alpha = vec![0.0; n];
    let mut g = vec![-1.0; n];
    let mut iter = 0;
    let upper = |a: &[f64], t: usize| a[t] >= p.c[t];
    let lower = |a: &[f64], t: usize| a[t] <= 0.0;
    let mut qi_buf = vec![0.0; n];
    while iter < max_iter {
        // Select i: maximal -y_t G_t over I_up.
        let mut gmax = f64::NEG_INFINITY;
        let mut i = usize::MAX;
        for t in 0..n {
            if p.y[t] > 0.0 {
                if !upper(&alpha, t) && -g[t] >= gmax {
                    gmax = -g[t];
                    i = t;
                }
            } else if !lower(&alpha, t) && g[t] >= gmax {
                gmax = g[t];
                i = t;
            }
        }
        if i == usize::MAX {
            break;
        }
        qi_buf.copy_from_slice(cache.get(i, |o| fill(i, o)));
        let qi = &qi_buf;
        // Select j by the second-order gain.
        let mut gmax2 = f64::NEG_INFINITY;
        let mut j = usize::MAX;
        let mut best = f64::INFINITY;
        for t in 0..n {
            if p.y[t] > 0.0 {
                if !lower(&alpha, t) {
                    let diff = gmax + g[t];
                    gmax2 = gmax2.max(g[t]);
                    if diff > 0.0 {
                        let quad = qd[i] + qd[t] - 2.0 * p.y[i] * qi[t];
                        let obj = -(diff * diff) / if quad > 0.0 { quad } else { TAU };
                        if obj <= best {
                            best = obj;
                            j = t;
                        }
                    }
                }
            } else if !upper(&alpha, t) {
                let diff = gmax - g[t];
                gmax2 = gmax2.max(-g[t]);
                if diff > 0.0 {
                    let quad = qd[i] + qd[t] + 2.0 * p.y[i] * qi[t];
                    let obj = -(diff * diff) / if quad > 0.0 { quad } else { TAU };
                    if obj <= best {
                        best = obj;
                        j = t;
                    }
                }
            }
        }
        if gmax + gmax2 < eps || j == usize::MAX {
            break;
        }
        iter += 1;
        let qj = cache.get(j, |o| fill(j, o));
        let (ci, cj) = (p.c[i], p.c[j]);
        let (old_i, old_j) = (alpha[i], alpha[j]);
        if p.y[i] != p.y[j] {
            let quad = (qd[i] + qd[j] + 2.0 * qi[j]).max(TAU);
            let delta = (-g[i] - g[j]) / quad;
            let diff = alpha[i] - alpha[j];
            alpha[i] += delta;
            alpha[j] += delta;
            if diff > 0.0 {
                if alpha[j] < 0.0 {
                    alpha[j] = 0.0;
                    alpha[i] = diff;
                }
            } else if alpha[i] < 0.0 {
                alpha[i] = 0.0;
                alpha[j] = -diff;
            }
            if diff > ci - cj {
                if alpha[i] > ci {
                    alpha[i] = ci;
                    alpha[j] = ci - diff;
                }
            } else if alpha[j] > cj {
                alpha[j] = cj;
                alpha[i] = cj + diff;
            }
        } else {
            let quad = (qd[i] + qd[j] - 2.0 * qi[j]).max(TAU);
            let delta = (g[i] - g[j]) / quad;
            let sum = alpha[i] + alpha[j];
            alpha[i] -= delta;
            alpha[j] += delta;
            if sum > ci {
                if alpha[i] > ci {
                    alpha[i] = ci;
                    alpha[j] = sum - ci;
                }
            } else if alpha[j] < 0.0 {
                alpha[j] = 0.0;
                alpha[i] = sum;
            }
            if sum > cj {
                if alpha[j] > cj {
                    alpha[j] = cj;
                    alpha[i] = sum - cj;
                }
            } else if alpha[i] < 0.0 {
                alpha[i] = 0.0;
                alpha[j] = sum;
            }
        }
        let (di, dj) = (alpha[i] - old_i, alpha[j] - old_j);
        for t in 0..n {
            g[t] += qi[t] * di + qj[t] * dj;
        }
    }
    // Bias (libsvm's calculate_rho).
    let (mut ub, mut lb, mut sum_free, mut nr_free) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
    for t in 0..n {
        let yg = p.y[t] * g[t];
        if upper(&alpha, t) {
            if p.y[t] < 0.0 {
                ub = ub.min(yg);
            } else {
                lb = lb.max(yg);
            }
        } else if lower(&alpha, t) {
            if p.y[t] > 0.0 {
                ub = ub.min(yg);
            } else {
                lb = lb.max(yg);
            }
        } else {
            nr_free += 1;
            sum_free += yg;
        }
    }
    let rho = if nr_free > 0 {
        sum_free / nr_free as f64
    } else if ub.is_finite() && lb.is_finite() {
        (ub + lb) / 2.0
    } else {
        0.0
    };
    let objective = alpha.iter().zip(&g).map(|(a, gi)| a * (gi - 1.0)).sum::<f64>() / 2.0;
    Solution { alpha, rho, gradient: g, iterations: iter, converged: iter < max_iter, objective }
}

/// The maximal KKT violation `m(a) − M(a)` of a dual point, with the gradient
/// recomputed from scratch (for tests and diagnostics).
#[allow(clippy::needless_range_loop)]
pub fn kkt_violation(p: &Problem, kernel: Kernel, alpha: &[f64]) -> f64 {
    let n = p.y.len();
    let row = |i: usize| &p.x[i * p.dim..(i + 1) * p.dim];
    let g: Vec<f64> = (0..n)
        .map(|i| (0..n).map(|j| p.y[i] * p.y[j] * kernel.eval(row(i), row(j)) * alpha[j]).sum::<f64>() - 1.0)
        .collect();
    let (mut m_up, mut m_low) = (f64::NEG_INFINITY, f64::INFINITY);
    for t in 0..n {
        let v = -p.y[t] * g[t];
        let in_up = (p.y[t] > 0.0 && alpha[t] < p.c[t]) || (p.y[t] < 0.0 && alpha[t] > 0.0);
        let in_low = (p.y[t] > 0.0 && alpha[t] > 0.0) || (p.y[t] < 0.0 && alpha[t] < p.c[t]);
        if in_up {
            m_up = m_up.max(v);
        }
        if in_low {
            m_low = m_low.min(v);
        }
    }
    m_up - m_low
}
