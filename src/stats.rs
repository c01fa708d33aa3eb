//! Means and 95% confidence intervals for the result tables, and the
//! aggregate statistics of rliable (Agarwal, Schwarzer, Castro, Courville &
//! Bellemare, *Deep Reinforcement Learning at the Edge of the Statistical
//! Precipice*, NeurIPS 2021), written here:
//!
//! * scores are per run (a seed) and task (a config): [`Scores`];
//! * [`iqm`]: the interquartile mean (25% trimmed mean, as scipy's
//!   `trim_mean(x, 0.25)`), and [`mean`], over every run of every task;
//! * [`stratified_bootstrap`]: percentile intervals from resampling the runs
//!   of each task with replacement (rliable's `StratifiedBootstrap`,
//!   default 50 000 repetitions, [`DEFAULT_REPS`]);
//! * [`probability_of_improvement`]: P(X > Y), the Mann–Whitney U statistic
//!   over `m x n` run pairs per task (ties count one half), averaged over
//!   tasks, with [`poi_interval`] resampling X's and Y's runs independently.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// A mean with its 95% confidence half-width.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanCi {
    pub n: usize,
    pub mean: f64,
    /// Half-width of the 95% interval (Student t); 0 for `n < 2`.
    pub half_width: f64,
}

/// Two-sided 97.5% quantile of Student's t with `df` degrees of freedom.
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
        2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
        2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        // Cornish-Fisher expansion around the normal quantile; < 1e-3 off for df > 30.
        _ => {
            let z: f64 = 1.959_964;
            let d = df as f64;
            z + (z.powi(3) + z) / (4.0 * d) + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * d * d)
        }
    }
}

/// Mean and 95% t-interval of `xs`.
pub fn mean_ci(xs: &[f64]) -> MeanCi {
    let n = xs.len();
    if n == 0 {
        return MeanCi { n, mean: f64::NAN, half_width: f64::NAN };
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return MeanCi { n, mean, half_width: 0.0 };
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    MeanCi { n, mean, half_width: t975(n - 1) * (var / n as f64).sqrt() }
}

/// Wilson score 95% interval of a proportion `k / n`: `(low, high)`.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let z = 1.959_964f64;
    let nf = n as f64;
    let p = k as f64 / nf;
    let denom = 1.0 + z * z / nf;
    let centre = (p + z * z / (2.0 * nf)) / denom;
    let half = z * (p * (1.0 - p) / nf + z * z / (4.0 * nf * nf)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// rliable's default number of bootstrap repetitions.
pub const DEFAULT_REPS: usize = 50_000;

/// Scores of one method: `scores[t]` holds one score per run (seed) of task
/// `t` (a config); tasks may have different numbers of runs.
pub type Scores = [Vec<f64>];

/// The 25% trimmed mean of `xs`: sorted, `floor(n / 4)` values cut from each
/// end, the rest averaged (scipy's `trim_mean(xs, 0.25)`). NaN when empty.
pub fn trimmed_iqm(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    let mid = &v[cut..v.len() - cut];
    if mid.is_empty() {
        return f64::NAN;
    }
    mid.iter().sum::<f64>() / mid.len() as f64
}

/// Interquartile mean over every run of every task.
pub fn iqm(s: &Scores) -> f64 {
    trimmed_iqm(&s.concat())
}

/// Mean over every run of every task.
pub fn mean(s: &Scores) -> f64 {
    let all = s.concat();
    all.iter().sum::<f64>() / all.len() as f64
}

/// 1 if `a > b`, one half on a tie, 0 otherwise.
fn beats(a: f64, b: f64) -> f64 {
    if a > b {
        1.0
    } else if a == b {
        0.5
    } else {
        0.0
    }
}

/// P(X > Y) on one task: the share of run pairs where X's score is larger,
/// ties counting one half.
fn poi_task(x: &[f64], y: &[f64]) -> f64 {
    let u: f64 = x.iter().map(|&a| y.iter().map(|&b| beats(a, b)).sum::<f64>()).sum();
    u / (x.len() * y.len()) as f64
}

/// Paired runs (run `i` of X against run `i` of Y, e.g. the same seed): per
/// run 1 where X is better, one half on a tie, 0 otherwise. Its mean is the
/// share of runs X wins.
pub fn paired_wins(x: &Scores, y: &Scores) -> Vec<Vec<f64>> {
    x.iter().zip(y).map(|(a, b)| a.iter().zip(b).map(|(&p, &q)| beats(p, q)).collect()).collect()
}

/// Probability of improvement P(X > Y), averaged over tasks (the two methods
/// must have the same tasks, in the same order).
pub fn probability_of_improvement(x: &Scores, y: &Scores) -> f64 {
    assert_eq!(x.len(), y.len(), "the same tasks");
    x.iter().zip(y).map(|(a, b)| poi_task(a, b)).sum::<f64>() / x.len() as f64
}

/// A point estimate and its percentile interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    pub point: f64,
    pub low: f64,
    pub high: f64,
}

/// The `q`-quantile of sorted `v`, linearly interpolated (numpy's default).
fn quantile(v: &[f64], q: f64) -> f64 {
    let h = q * (v.len() - 1) as f64;
    let (i, f) = (h.floor() as usize, h - h.floor());
    if i + 1 < v.len() {
        v[i] + f * (v[i + 1] - v[i])
    } else {
        v[i]
    }
}

fn percentile_interval(point: f64, mut est: Vec<f64>, confidence: f64) -> Interval {
    est.sort_by(f64::total_cmp);
    let a = (1.0 - confidence) / 2.0;
    Interval { point, low: quantile(&est, a), high: quantile(&est, 1.0 - a) }
}

/// Resample the runs of each task with replacement.
fn resample(s: &Scores, rng: &mut StdRng, out: &mut [Vec<f64>]) {
    for (task, o) in s.iter().zip(out.iter_mut()) {
        o.clear();
        o.extend((0..task.len()).map(|_| task[rng.random_range(0..task.len())]));
    }
}

/// `stat` of `s` with its `confidence` percentile interval from `reps`
/// stratified bootstrap resamples (runs resampled within each task), seeded.
pub fn stratified_bootstrap(
    s: &Scores,
    stat: impl Fn(&Scores) -> f64,
    reps: usize,
    confidence: f64,
    seed: u64,
) -> Interval {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut buf: Vec<Vec<f64>> = s.iter().map(|t| Vec::with_capacity(t.len())).collect();
    let est = (0..reps.max(1))
        .map(|_| {
            resample(s, &mut rng, &mut buf);
            stat(&buf)
        })
        .collect();
    percentile_interval(stat(s), est, confidence)
}

/// P(X > Y) with its percentile interval, X's and Y's runs resampled
/// independently within each task (rliable's `StratifiedIndependentBootstrap`).
pub fn poi_interval(x: &Scores, y: &Scores, reps: usize, confidence: f64, seed: u64) -> Interval {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut bx: Vec<Vec<f64>> = x.iter().map(|t| Vec::with_capacity(t.len())).collect();
    let mut by: Vec<Vec<f64>> = y.iter().map(|t| Vec::with_capacity(t.len())).collect();
    let est = (0..reps.max(1))
        .map(|_| {
            resample(x, &mut rng, &mut bx);
            resample(y, &mut rng, &mut by);
            probability_of_improvement(&bx, &by)
        })
        .collect();
    percentile_interval(probability_of_improvement(x, y), est, confidence)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_and_mean_by_hand() {
        // n = 8: two cut from each end, mean of 3, 4, 5, 6.
        assert_eq!(trimmed_iqm(&[8.0, 1.0, 7.0, 2.0, 6.0, 3.0, 5.0, 4.0]), 4.5);
        // n = 10: floor(2.5) = 2 cut, mean of 3..=8.
        assert_eq!(trimmed_iqm(&(1..=10).map(f64::from).collect::<Vec<_>>()), 5.5);
        // An outlier does not move it: mean of 2 and 3.
        assert_eq!(trimmed_iqm(&[1.0, 2.0, 3.0, 100.0]), 2.5);
        assert_eq!(trimmed_iqm(&[7.0]), 7.0);
        assert_eq!(trimmed_iqm(&[1.0, 3.0]), 2.0);
        assert!(trimmed_iqm(&[]).is_nan());
        // Over tasks: every run of every task together.
        let s = vec![vec![1.0, 2.0, 3.0, 4.0], vec![5.0, 6.0, 7.0, 8.0]];
        assert_eq!((iqm(&s), mean(&s)), (4.5, 4.5));
    }

    #[test]
    fn probability_of_improvement_by_hand() {
        // 9 pairs: 1 < 2 three times (0), 2 = 2 three times (1.5), 3 > 2 three times (3).
        assert_eq!(probability_of_improvement(&[vec![1.0, 2.0, 3.0]], &[vec![2.0, 2.0, 2.0]]), 0.5);
        assert_eq!(probability_of_improvement(&[vec![3.0, 4.0]], &[vec![1.0, 2.0]]), 1.0);
        // Identical scores: one half.
        assert_eq!(probability_of_improvement(&[vec![0.9, 0.9]], &[vec![0.9, 0.9]]), 0.5);
        // Averaged over tasks. Task 0: 3 > 1, so 1. Task 1, x = [1, 2] against
        // y = [2, 3]: only the tie 2 = 2 counts, 0.5 of 4 pairs = 0.125.
        let x = vec![vec![3.0], vec![1.0, 2.0]];
        let y = vec![vec![1.0], vec![2.0, 3.0]];
        assert_eq!(probability_of_improvement(&x, &y), (1.0 + 0.125) / 2.0);
        assert_eq!(probability_of_improvement(&y, &x), (0.0 + 0.875) / 2.0, "P(Y > X) = 1 - P(X > Y)");
        // Paired: run by run.
        assert_eq!(paired_wins(&x, &y), vec![vec![1.0], vec![0.0, 0.0]]);
        assert_eq!(paired_wins(&[vec![2.0, 1.0]], &[vec![2.0, 3.0]]), vec![vec![0.5, 0.0]]);
    }

    #[test]
    fn bootstrap_is_seeded_and_exact_on_constants() {
        let s = vec![vec![0.8, 0.9, 1.0, 0.7, 0.85]];
        let a = stratified_bootstrap(&s, iqm, 2000, 0.95, 3);
        assert_eq!(a, stratified_bootstrap(&s, iqm, 2000, 0.95, 3));
        assert!(a.low <= a.point && a.point <= a.high && a.low >= 0.7 && a.high <= 1.0, "{a:?}");
        let c = stratified_bootstrap(&[vec![0.5; 6], vec![0.5; 3]], mean, 500, 0.95, 1);
        assert_eq!((c.point, c.low, c.high), (0.5, 0.5, 0.5));
        // Strata stay apart: task 0 always 0, task 1 always 1, each with 2 runs, so every resample's mean is 0.5.
        let c = stratified_bootstrap(&[vec![0.0, 0.0], vec![1.0, 1.0]], mean, 500, 0.95, 1);
        assert_eq!((c.low, c.high), (0.5, 0.5));
        let p = poi_interval(&[vec![3.0, 4.0]], &[vec![1.0, 2.0]], 500, 0.95, 2);
        assert_eq!((p.point, p.low, p.high), (1.0, 1.0, 1.0));
        // numpy: np.percentile([1, 2, 3, 4], [2.5, 97.5]) = [1.075, 3.925].
        let v = [1.0, 2.0, 3.0, 4.0];
        assert!((quantile(&v, 0.025) - 1.075).abs() < 1e-12 && (quantile(&v, 0.975) - 3.925).abs() < 1e-12);
    }

    #[test]
    fn bootstrap_interval_covers_the_true_mean_about_95_percent_of_the_time() {
        // 300 samples of 40 draws from U(0, 1) (true mean 0.5). The percentile
        // interval's coverage is 95% up to O(1/n); with 300 trials the
        // binomial sd is 1.3 points, so [0.89, 0.99] is a margin of 4 sd.
        let mut rng = StdRng::seed_from_u64(11);
        let trials = 300;
        let covered = (0..trials)
            .filter(|&t| {
                let xs: Vec<f64> = (0..40).map(|_| rng.random::<f64>()).collect();
                let ci = stratified_bootstrap(&[xs], mean, 2000, 0.95, t);
                ci.low <= 0.5 && 0.5 <= ci.high
            })
            .count();
        let rate = covered as f64 / trials as f64;
        assert!((0.89..=0.99).contains(&rate), "coverage {rate}");
    }

    #[test]
    fn known_values() {
        let m = mean_ci(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m.mean, 2.5);
        // sd = 1.2910, se = 0.6455, t(3) = 3.182
        assert!((m.half_width - 3.182 * 0.645_497).abs() < 1e-4);
        let (lo, hi) = wilson(90, 100);
        assert!((lo - 0.8256).abs() < 1e-3 && (hi - 0.9448).abs() < 1e-3, "{lo} {hi}");
        assert!((t975(31) - 2.0395).abs() < 2e-3);
        assert!((t975(120) - 1.9799).abs() < 1e-3);
    }
}
