//! Platt scaling: a sigmoid `P(y = 1 | f) = 1 / (1 + exp(A f + B))` fitted to
//! decision values by Newton's method with backtracking (Lin, Lin & Weng,
//! *A Note on Platt's Probabilistic Outputs for Support Vector Machines*, 2007).

/// Fit `(A, B)` to decision values `f`, labels `y` (±1) and sample weights `w`.
pub fn fit(f: &[f64], y: &[f64], w: &[f64]) -> (f64, f64) {
    let prior1: f64 = y.iter().zip(w).filter(|(y, _)| **y > 0.0).map(|(_, w)| w).sum();
    let prior0: f64 = y.iter().zip(w).filter(|(y, _)| **y <= 0.0).map(|(_, w)| w).sum();
    let hi = (prior1 + 1.0) / (prior1 + 2.0);
    let lo = 1.0 / (prior0 + 2.0);
    let t: Vec<f64> = y.iter().map(|&yi| if yi > 0.0 { hi } else { lo }).collect();
    let (min_step, sigma, max_iter) = (1e-10, 1e-12, 100);
    let mut a = 0.0;
    let mut b = ((prior0 + 1.0) / (prior1 + 1.0)).ln();
    let nll = |a: f64, b: f64| -> f64 {
        let mut s = 0.0;
        for i in 0..f.len() {
            let fab = f[i] * a + b;
            s += w[i]
                * if fab >= 0.0 {
                    t[i] * fab + (1.0 + (-fab).exp()).ln()
                } else {
                    (t[i] - 1.0) * fab + (1.0 + fab.exp()).ln()
                };
        }
        s
    };
    let mut fval = nll(a, b);
    for _ in 0..max_iter {
        let (mut h11, mut h22, mut h21, mut g1, mut g2) = (sigma, sigma, 0.0, 0.0, 0.0);
        for i in 0..f.len() {
            let fab = f[i] * a + b;
            let (p, q) = if fab >= 0.0 {
                let e = (-fab).exp();
                (e / (1.0 + e), 1.0 / (1.0 + e))
            } else {
                let e = fab.exp();
                (1.0 / (1.0 + e), e / (1.0 + e))
            };
            let d2 = w[i] * p * q;
            h11 += f[i] * f[i] * d2;
            h22 += d2;
            h21 += f[i] * d2;
            let d1 = w[i] * (t[i] - p);
            g1 += f[i] * d1;
            g2 += d1;
        }
        if g1.abs() < 1e-5 && g2.abs() < 1e-5 {
            break;
        }
        let det = h11 * h22 - h21 * h21;
        let da = -(h22 * g1 - h21 * g2) / det;
        let db = -(-h21 * g1 + h11 * g2) / det;
        let gd = g1 * da + g2 * db;
        let mut step = 1.0;
        while step >= min_step {
            let (na, nb) = (a + step * da, b + step * db);
            let nf = nll(na, nb);
            if nf < fval + 1e-4 * step * gd {
                a = na;
                b = nb;
                fval = nf;
                break;
            }
            step /= 2.0;
        }
        if step < min_step {
            break;
        }
    }
    (a, b)
}

/// The probability of class 1 for decision value `f`.
pub fn probability(a: f64, b: f64, f: f64) -> f64 {
    let fab = f * a + b;
    if fab >= 0.0 {
        let e = (-fab).exp();
        e / (1.0 + e)
    } else {
        1.0 / (1.0 + fab.exp())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separates_and_orders() {
        let f: Vec<f64> = (-10..=10).map(|i| i as f64 / 5.0).collect();
        let y: Vec<f64> =
            f.iter().map(|&v| if v + 0.1 * (v * 7.0).sin() > 0.0 { 1.0 } else { -1.0 }).collect();
        let w = vec![1.0; f.len()];
        let (a, b) = fit(&f, &y, &w);
        assert!(a < 0.0, "higher decision value, higher probability: A = {a}");
        assert!(probability(a, b, 2.0) > 0.8 && probability(a, b, -2.0) < 0.2);
    }
}
