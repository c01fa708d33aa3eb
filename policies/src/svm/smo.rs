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

/// Least-recently-used cache of rows of `Q`. A row is *complete* (every
/// column) or filled on the active set of the generation it was computed in;
/// shrinking only removes variables, so such a row stays valid until the
/// active set grows again (a new generation).
struct RowCache {
    rows: Vec<Option<Box<[f64]>>>,
    complete: Vec<bool>,
    gen: Vec<u32>,
    /// The active set's generation.
    current: u32,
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
            complete: vec![false; n],
            gen: vec![0; n],
            current: 0,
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

    /// Row `i`, just fetched by [`RowCache::get`].
    fn cached(&self, i: usize) -> &[f64] {
        self.rows[i].as_deref().expect("fetched rows are cached")
    }

    /// Row `i`, valid at least on the active set (every column when
    /// `full`), computing it with `fill(row, full)` on a miss; `fill` fills
    /// every column when `full` or when the active set is everything
    /// (`all_active`), else the active columns.
    fn get(&mut self, i: usize, full: bool, all_active: bool, fill: impl FnOnce(&mut [f64], bool)) -> &[f64] {
        let n = self.rows.len();
        let valid = self.complete[i] || (!full && self.gen[i] == self.current);
        if self.rows[i].is_some() && valid {
            self.unlink(i);
            self.push_front(i);
        } else {
            let mut buf = if let Some(b) = self.rows[i].take() {
                self.unlink(i);
                b
            } else if self.used >= self.capacity {
                let victim = self.prev[n];
                self.unlink(victim);
                self.rows[victim].take().expect("listed rows are cached")
            } else {
                self.used += 1;
                vec![0.0; n].into_boxed_slice()
            };
            let whole = full || all_active;
            fill(&mut buf, whole);
            self.complete[i] = whole;
            self.gen[i] = self.current;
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
/// (`m(a) − M(a)` < eps, libsvm's stopping rule).
///
/// With `shrinking` (libsvm's `-h 1`, Fan, Chen & Lin 2005 §4 and the libsvm
/// guide): every `min(n, 1000)` iterations the variables at a bound whose
/// gradient says they will stay there are set aside, so selection, gradient
/// updates and kernel rows run on the active set only; the gradient of the
/// set-aside ones is rebuilt from `Ḡ` (the upper-bound variables' part,
/// kept up to date) when the active set meets the tolerance (once early, at
/// 10 x the tolerance, as libsvm does), and the stopping rule is checked on
/// every variable before the solver stops. The solution meets the same
/// tolerance; the path, and so the digits below it, differ. Without
/// shrinking the iterates are exactly the plain solver's.
#[allow(clippy::needless_range_loop)] // i, j, t index several arrays in step
pub fn solve(
    p: &Problem,
    kernel: Kernel,
    eps: f64,
    cache_mb: usize,
    max_iter: usize,
    shrinking: bool,
) -> Solution {
    let n = p.y.len();
    solve_with_cache(p, kernel, eps, RowCache::new(n, cache_mb), max_iter, shrinking)
}

/// [`solve`] with a cache of `rows` rows (at least 2): tests reach eviction
/// and partial rows on small problems.
#[cfg(test)]
pub(crate) fn solve_rows(
    p: &Problem,
    kernel: Kernel,
    eps: f64,
    rows: usize,
    max_iter: usize,
    shrinking: bool,
) -> Solution {
    let mut cache = RowCache::new(p.y.len(), 1);
    cache.capacity = rows.clamp(2, p.y.len().max(2));
    solve_with_cache(p, kernel, eps, cache, max_iter, shrinking)
}

#[allow(clippy::needless_range_loop)]
fn solve_with_cache(
    p: &Problem,
    kernel: Kernel,
    eps: f64,
    mut cache: RowCache,
    max_iter: usize,
    shrinking: bool,
) -> Solution {
    let n = p.y.len();
    let row = |i: usize| &p.x[i * p.dim..(i + 1) * p.dim];
    let qd: Vec<f64> = (0..n).map(|i| kernel.eval(row(i), row(i))).collect();
    let mut alpha = vec![0.0; n];
    let mut g = vec![-1.0; n];
    let mut g_bar = vec![0.0; n];
    let mut iter = 0;
    let upper = |a: &[f64], t: usize| a[t] >= p.c[t];
    let lower = |a: &[f64], t: usize| a[t] <= 0.0;
    // Membership of I_up (may move up in the y-direction) and I_low, kept
    // per variable and updated with its alpha.
    let in_up_of = |a: &[f64], t: usize| if p.y[t] > 0.0 { !upper(a, t) } else { !lower(a, t) };
    let in_low_of = |a: &[f64], t: usize| if p.y[t] > 0.0 { !lower(a, t) } else { !upper(a, t) };
    let mut in_up: Vec<bool> = (0..n).map(|t| in_up_of(&alpha, t)).collect();
    let mut in_low: Vec<bool> = (0..n).map(|t| in_low_of(&alpha, t)).collect();
    let mut active: Vec<usize> = (0..n).collect();
    let mut is_active = vec![true; n];
    let mut unshrink = false;
    let mut counter = n.min(1000) + 1;
    // Fill row `i` of Q: every column, or the active ones.
    let fill = |i: usize, out: &mut [f64], whole: bool, active: &[usize]| {
        let xi = row(i);
        if whole {
            for (j, o) in out.iter_mut().enumerate() {
                *o = p.y[i] * p.y[j] * kernel.eval(xi, row(j));
            }
        } else {
            for &j in active {
                out[j] = p.y[i] * p.y[j] * kernel.eval(xi, row(j));
            }
        }
    };
    // The gradient of the set-aside variables from Ḡ and the free variables:
    // by the free variables' full rows, or by the set-aside variables' rows
    // over the active set, whichever reads fewer kernel values (libsvm's
    // choice in reconstruct_gradient).
    let reconstruct =
        |g: &mut [f64], alpha: &[f64], g_bar: &[f64], is_active: &[bool], cache: &mut RowCache| {
            let inactive: Vec<usize> = (0..n).filter(|&t| !is_active[t]).collect();
            if inactive.is_empty() {
                return;
            }
            for &t in &inactive {
                g[t] = g_bar[t] - 1.0;
            }
            let free: Vec<usize> = (0..n).filter(|&i| alpha[i] > 0.0 && alpha[i] < p.c[i]).collect();
            let active: Vec<usize> = (0..n).filter(|&t| is_active[t]).collect();
            if free.len() * n <= 2 * active.len() * inactive.len() {
                for &i in &free {
                    let qi = cache.get(i, true, false, |o, w| fill(i, o, w, &[]));
                    for &t in &inactive {
                        g[t] += alpha[i] * qi[t];
                    }
                }
            } else {
                let free_active: Vec<usize> =
                    active.iter().copied().filter(|&j| alpha[j] > 0.0 && alpha[j] < p.c[j]).collect();
                for &t in &inactive {
                    let xt = row(t);
                    let mut sum = 0.0;
                    for &j in &free_active {
                        sum += alpha[j] * p.y[t] * p.y[j] * kernel.eval(xt, row(j));
                    }
                    g[t] += sum;
                }
            }
        };
    // After a reconstruction the next selection runs on every variable before
    // any shrinking (libsvm re-selects at once, then shrinks on the next step).
    let mut check_all = false;
    loop {
        if iter >= max_iter {
            break;
        }
        if shrinking && !std::mem::take(&mut check_all) {
            counter -= 1;
            if counter == 0 {
                counter = n.min(1000);
                // libsvm's do_shrinking: the violation bounds on the active set.
                let (mut gmax1, mut gmax2) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
                for &t in &active {
                    if p.y[t] > 0.0 {
                        if !upper(&alpha, t) {
                            gmax1 = gmax1.max(-g[t]);
                        }
                        if !lower(&alpha, t) {
                            gmax2 = gmax2.max(g[t]);
                        }
                    } else {
                        if !upper(&alpha, t) {
                            gmax2 = gmax2.max(-g[t]);
                        }
                        if !lower(&alpha, t) {
                            gmax1 = gmax1.max(g[t]);
                        }
                    }
                }
                if !unshrink && gmax1 + gmax2 <= eps * 10.0 {
                    // Close to the end: every variable back, once.
                    unshrink = true;
                    reconstruct(&mut g, &alpha, &g_bar, &is_active, &mut cache);
                    active = (0..n).collect();
                    is_active.fill(true);
                    cache.current += 1;
                }
                let shrunk = |t: usize| {
                    if upper(&alpha, t) {
                        if p.y[t] > 0.0 {
                            -g[t] > gmax1
                        } else {
                            -g[t] > gmax2
                        }
                    } else if lower(&alpha, t) {
                        if p.y[t] > 0.0 {
                            g[t] > gmax2
                        } else {
                            g[t] > gmax1
                        }
                    } else {
                        false
                    }
                };
                active.retain(|&t| {
                    let keep = !shrunk(t);
                    is_active[t] = keep;
                    keep
                });
            }
        }
        let all_active = active.len() == n;
        // Select i: maximal -y_t G_t over I_up.
        let mut gmax = f64::NEG_INFINITY;
        let mut i = usize::MAX;
        for &t in &active {
            let v = -(p.y[t] * g[t]);
            if in_up[t] && v >= gmax {
                gmax = v;
                i = t;
            }
        }
        let mut j = usize::MAX;
        let mut gmax2 = f64::NEG_INFINITY;
        if i != usize::MAX {
            let qi = cache.get(i, false, all_active, |o, w| fill(i, o, w, &active));
            // Select j by the second-order gain over I_low (y_t G_t, +-1
            // products: the same bits as the two signed cases written out).
            let mut best = f64::INFINITY;
            let two_yi = 2.0 * p.y[i];
            for &t in &active {
                if in_low[t] {
                    let v = p.y[t] * g[t];
                    gmax2 = gmax2.max(v);
                    let diff = gmax + v;
                    if diff > 0.0 {
                        let quad = qd[i] + qd[t] - two_yi * p.y[t] * qi[t];
                        let obj = -(diff * diff) / if quad > 0.0 { quad } else { TAU };
                        if obj <= best {
                            best = obj;
                            j = t;
                        }
                    }
                }
            }
        }
        if i == usize::MAX || gmax + gmax2 < eps || j == usize::MAX {
            if all_active {
                break;
            }
            // Optimal on the active set: rebuild every gradient, check them all.
            reconstruct(&mut g, &alpha, &g_bar, &is_active, &mut cache);
            active = (0..n).collect();
            is_active.fill(true);
            cache.current += 1;
            counter = 1;
            check_all = true;
            continue;
        }
        iter += 1;
        // Row i is the most recent, so fetching row j (capacity >= 2) keeps it.
        cache.get(j, false, all_active, |o, w| fill(j, o, w, &active));
        let (qi, qj) = (cache.cached(i), cache.cached(j));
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
        for k in [i, j] {
            in_up[k] = in_up_of(&alpha, k);
            in_low[k] = in_low_of(&alpha, k);
        }
        if all_active {
            for t in 0..n {
                g[t] += qi[t] * di + qj[t] * dj;
            }
        } else {
            for &t in &active {
                g[t] += qi[t] * di + qj[t] * dj;
            }
        }
        if shrinking {
            // Ḡ: the upper-bound variables' part of the gradient, on every variable.
            for (k, old) in [(i, old_i), (j, old_j)] {
                let (was, is) = (old >= p.c[k], upper(&alpha, k));
                if was != is {
                    let sign = if is { p.c[k] } else { -p.c[k] };
                    let qk = cache.get(k, true, all_active, |o, w| fill(k, o, w, &active));
                    for t in 0..n {
                        g_bar[t] += sign * qk[t];
                    }
                }
            }
        }
    }
    if active.len() < n {
        // Stopped at max_iter while shrunk: every gradient for rho and the objective.
        reconstruct(&mut g, &alpha, &g_bar, &is_active, &mut cache);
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
