//! Solver checks: hand-checked separable cases, KKT conditions on a generated
//! dataset, and agreement with scikit-learn 1.9.1 (libsvm and liblinear) on
//! that dataset.

use super::*;
use hypodagger::Dataset;
use proptest::prop_assert;
use proptest::prop_assume;

/// The generated dataset; the same formula in Python gives the scikit-learn
/// reference values below.
///
/// ```python
/// i = np.arange(60)
/// X = np.stack([np.sin(0.7*i)*2 + 0.3*np.cos(3.1*i), np.cos(1.3*i)*2], 1)
/// y = np.where(X[:,0] + 0.5*X[:,1] + 0.4*np.sin(5.1*i) > 0.2, 1, -1)
/// ```
fn generated() -> (Vec<f64>, Vec<f64>) {
    let mut x = Vec::new();
    let mut y = Vec::new();
    for i in 0..60 {
        let t = i as f64;
        let a = (0.7 * t).sin() * 2.0 + 0.3 * (3.1 * t).cos();
        let b = (1.3 * t).cos() * 2.0;
        x.extend_from_slice(&[a, b]);
        y.push(if a + 0.5 * b + 0.4 * (5.1 * t).sin() > 0.2 { 1.0 } else { -1.0 });
    }
    (x, y)
}

fn dual_objective(x: &[f64], y: &[f64], k: Kernel, a: &[f64]) -> f64 {
    let n = y.len();
    let mut q = 0.0;
    for i in 0..n {
        for j in 0..n {
            q += a[i] * a[j] * y[i] * y[j] * k.eval(&x[2 * i..2 * i + 2], &x[2 * j..2 * j + 2]);
        }
    }
    0.5 * q - a.iter().sum::<f64>()
}

#[test]
fn smo_hand_checked_separable_pair() {
    // (0,0) -> -1, (2,0) -> +1, hard margin: w = (1, 0), b = -1, a = (0.5, 0.5).
    let x = [0.0, 0.0, 2.0, 0.0];
    let y = [-1.0, 1.0];
    let c = [1e6, 1e6];
    let p = Problem { dim: 2, x: &x, y: &y, c: &c };
    let s = smo::solve(&p, Kernel::Linear, 1e-9, 1, 1000, false);
    assert!((s.alpha[0] - 0.5).abs() < 1e-9 && (s.alpha[1] - 0.5).abs() < 1e-9, "{:?}", s.alpha);
    assert!((s.rho - 1.0).abs() < 1e-9, "b = -rho = {}", -s.rho);
}

#[test]
fn smo_rbf_solves_xor() {
    let mut d = Dataset::new(2, 2);
    for (x, l) in [([0.0, 0.0], 0), ([1.0, 1.0], 0), ([0.0, 1.0], 1), ([1.0, 0.0], 1)] {
        d.push(&x, l);
    }
    let m = SvmLearner::new(SvmConfig { gamma: 1.0, c: 100.0, ..Default::default() }).fit_svm(&d, 0).unwrap();
    for i in 0..4 {
        assert_eq!(m.predict(d.row(i)), d.label(i));
    }
}

#[test]
fn dcd_hand_checked_separable_pair() {
    // With the bias as a regularised constant feature: minimise ½(w² + b²)
    // s.t. -b ≥ 1 and 2w + b ≥ 1, so w = 1, b = -1, and a = (1.5, 0.5).
    let x = [0.0, 0.0, 2.0, 0.0];
    let y = [-1.0, 1.0];
    let c = [1e6, 1e6];
    let s = dcd::solve(&Problem { dim: 2, x: &x, y: &y, c: &c }, Loss::Hinge, 1e-10, 100_000, 7, false);
    assert!(
        (s.w[0] - 1.0).abs() < 1e-6 && s.w[1].abs() < 1e-9 && (s.b + 1.0).abs() < 1e-6,
        "{:?} {}",
        s.w,
        s.b
    );
    assert!((s.alpha[0] - 1.5).abs() < 1e-6 && (s.alpha[1] - 0.5).abs() < 1e-6);
}

#[test]
fn smo_satisfies_kkt_and_matches_libsvm() {
    let (x, y) = generated();
    let c = vec![1.0; 60];
    let k = Kernel::Rbf { gamma: 0.5 };
    let p = Problem { dim: 2, x: &x, y: &y, c: &c };
    for shrinking in [false, true] {
        libsvm_reference(&p, &x, &y, k, smo::solve(&p, k, 1e-6, 1, 1_000_000, shrinking));
    }
}

fn libsvm_reference(p: &Problem, x: &[f64], y: &[f64], k: Kernel, s: smo::Solution) {
    let v = smo::kkt_violation(p, k, &s.alpha);
    assert!(v < 1e-5, "KKT violation {v}");
    assert!(s.alpha.iter().all(|&a| (0.0..=1.0).contains(&a)));
    assert!(y.iter().zip(&s.alpha).map(|(y, a)| y * a).sum::<f64>().abs() < 1e-9);
    // scikit-learn 1.9.1 SVC(C=1, kernel='rbf', gamma=0.5, tol=1e-8):
    // dual objective -12.0634890295, intercept -0.1708083944, 20 support vectors.
    let obj = dual_objective(x, y, k, &s.alpha);
    assert!((obj - -12.063_489_029_5).abs() < 1e-5, "dual objective {obj}");
    assert!((s.objective - obj).abs() < 1e-6, "tracked objective {} vs {obj}", s.objective);
    assert!((-s.rho - -0.170_808_394_4).abs() < 1e-3, "intercept {}", -s.rho);
    assert_eq!(s.alpha.iter().filter(|&&a| a > 0.0).count(), 20);
}

#[test]
fn smo_linear_kernel_matches_libsvm() {
    let (x, y) = generated();
    let mut d = Dataset::new(2, 2);
    for i in 0..60 {
        d.push(&x[2 * i..2 * i + 2], usize::from(y[i] > 0.0));
    }
    let cfg = SvmConfig {
        kernel: KernelKind::Linear,
        c: 1.0,
        tolerance: 1e-8,
        probability: false,
        ..Default::default()
    };
    let m = SvmLearner::new(cfg).fit_svm(&d, 0).unwrap();
    // scikit-learn 1.9.1 SVC(C=1, kernel='linear'): w = (1.78352583, 0.70054486), b = -0.6741141995.
    let Decision::Linear { w, b } = &m.machines[0].decision else { panic!("linear kernel collapses to w") };
    assert!((w[0] - 1.783_525_83).abs() < 1e-4 && (w[1] - 0.700_544_86).abs() < 1e-4, "{w:?}");
    assert!((b - -0.674_114_199_5).abs() < 1e-4, "{b}");
}

fn dcd_kkt(x: &[f64], y: &[f64], c: &[f64], loss: Loss, s: &dcd::LinearSolution) -> f64 {
    let mut worst = 0.0f64;
    for i in 0..y.len() {
        let f = x[2 * i] * s.w[0] + x[2 * i + 1] * s.w[1] + s.b;
        let (u, d) = match loss {
            Loss::Hinge => (c[i], 0.0),
            Loss::SquaredHinge => (f64::INFINITY, 0.5 / c[i]),
        };
        let g = y[i] * f - 1.0 + d * s.alpha[i];
        let pg = if s.alpha[i] <= 0.0 {
            g.min(0.0)
        } else if s.alpha[i] >= u {
            g.max(0.0)
        } else {
            g
        };
        worst = worst.max(pg.abs());
    }
    worst
}

#[test]
fn dcd_satisfies_kkt_and_matches_liblinear() {
    let (x, y) = generated();
    let c = vec![1.0; 60];
    // scikit-learn 1.9.1 LinearSVC(C=1, dual=True, intercept_scaling=1, tol=1e-10):
    let reference = [
        (Loss::Hinge, [1.783_525_99, 0.700_545_04], -0.674_114_005_6, 9.316_586_706_3),
        (Loss::SquaredHinge, [1.590_996_94, 0.701_529_91], -0.471_988_375_9, 8.277_744_657_8),
    ];
    for ((loss, w, b, primal), shrinking) in reference.into_iter().flat_map(|r| [(r, false), (r, true)]) {
        let s = dcd::solve(&Problem { dim: 2, x: &x, y: &y, c: &c }, loss, 1e-9, 1_000_000, 3, shrinking);
        let v = dcd_kkt(&x, &y, &c, loss, &s);
        assert!(v < 1e-8, "{loss:?} (shrinking {shrinking}): KKT violation {v}");
        let p = dcd::primal(2, &x, &y, &c, loss, &s.w, s.b);
        assert!((p - primal).abs() < 1e-6, "{loss:?}: primal {p} vs {primal}");
        assert!((s.w[0] - w[0]).abs() < 1e-4 && (s.w[1] - w[1]).abs() < 1e-4 && (s.b - b).abs() < 1e-4);
    }
}

#[test]
fn merging_duplicates_is_exact() {
    // Duplicating every sample three times equals tripling C.
    let (x, y) = generated();
    let mut d1 = Dataset::new(2, 2);
    let mut d3 = Dataset::new(2, 2);
    for i in 0..60 {
        let l = usize::from(y[i] > 0.0);
        d1.push(&x[2 * i..2 * i + 2], l);
        for _ in 0..3 {
            d3.push(&x[2 * i..2 * i + 2], l);
        }
    }
    let base = SvmConfig { gamma: 0.5, tolerance: 1e-8, probability: false, ..Default::default() };
    let m3 = SvmLearner::new(SvmConfig { c: 1.0, ..base.clone() }).fit_svm(&d3, 0).unwrap();
    let m1 = SvmLearner::new(SvmConfig { c: 3.0, ..base }).fit_svm(&d1, 0).unwrap();
    for i in 0..60 {
        let (a, b) = (m1.machines[0].value(d1.row(i)), m3.machines[0].value(d1.row(i)));
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}

#[test]
fn ova_and_json_roundtrip() {
    let mut d = Dataset::new(1, 3);
    for i in 0..30 {
        d.push(&[i as f64 / 10.0], i / 10);
    }
    let m = SvmLearner::new(SvmConfig { gamma: 5.0, ..Default::default() }).fit_svm(&d, 1).unwrap();
    let correct = (0..30).filter(|&i| m.predict(d.row(i)) == d.label(i)).count();
    assert!(correct >= 28, "{correct}/30");
    let back = SvmModel::from_json(&m.to_json().unwrap()).unwrap();
    assert_eq!(back, m);
    let mut p = [0.0; 3];
    back.probabilities(&[0.05], &mut p);
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9 && p[0] > p[2]);
    assert!(SvmModel::from_json("{\"dim\": 1}").is_err());
}

#[test]
fn bad_hyper_parameters_are_named() {
    let e = SvmLearner::new(SvmConfig { c: -1.0, ..Default::default() }).fit_svm(&Dataset::new(1, 2), 0);
    assert!(e.unwrap_err().to_string().contains("svm.c = -1"));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(40))]
    /// Shrinking reaches the same tolerance: its solution's KKT violation,
    /// recomputed from scratch, is below `eps`, its tracked gradient and
    /// objective are the solution's, and its dual objective is within the
    /// bound an eps-violating point has, `eps * sum(C)`, of the plain solver's
    /// (each is within that of the optimum). Small caches make rows partial
    /// and evicted while variables are set aside.
    #[test]
    fn shrinking_meets_the_tolerance_of_the_plain_solver(
        seed in proptest::prelude::any::<u64>(),
        n in 30usize..260,
        c in 0.05f64..20.0,
        gamma in 0.1f64..4.0,
        cache_rows in proptest::prelude::prop_oneof![proptest::prelude::Just(0usize), 2usize..40],
    ) {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut x = Vec::new();
        let mut y = Vec::new();
        for _ in 0..n {
            let (a, b) = (rng.random_range(-2.0..2.0f64), rng.random_range(-2.0..2.0f64));
            x.extend([a, b]);
            // A noisy circle: overlapping classes, many bounded variables.
            y.push(if a * a + b * b + rng.random_range(-0.8..0.8) < 1.5 { 1.0 } else { -1.0 });
        }
        prop_assume!(y.iter().any(|&v| v > 0.0) && y.iter().any(|&v| v < 0.0));
        let cs: Vec<f64> = (0..n).map(|i| c * (1.0 + (i % 3) as f64)).collect();
        let p = Problem { dim: 2, x: &x, y: &y, c: &cs };
        let k = Kernel::Rbf { gamma };
        let eps = 1e-4;
        // cache_rows rows of n values (0: the whole matrix).
        let rows = if cache_rows == 0 { n } else { cache_rows };
        let plain = smo::solve_rows(&p, k, eps, rows, 10_000_000, false);
        let shrunk = smo::solve_rows(&p, k, eps, rows, 10_000_000, true);
        // Without shrinking the cache size changes nothing.
        let whole = smo::solve(&p, k, eps, 64, 10_000_000, false);
        prop_assert!(whole.alpha == plain.alpha && whole.iterations == plain.iterations);
        prop_assert!(plain.converged && shrunk.converged);
        let v = smo::kkt_violation(&p, k, &shrunk.alpha);
        prop_assert!(v < eps + 1e-9, "KKT violation {} with shrinking", v);
        let exact = dual_objective(&x, &y, k, &shrunk.alpha);
        prop_assert!((shrunk.objective - exact).abs() < 1e-7 * (1.0 + exact.abs()), "tracked objective");
        let bound = eps * cs.iter().sum::<f64>();
        prop_assert!((shrunk.objective - plain.objective).abs() <= 2.0 * bound,
            "objectives {} vs {}", shrunk.objective, plain.objective);
        prop_assert!(y.iter().zip(&shrunk.alpha).map(|(y, a)| y * a).sum::<f64>().abs() < 1e-9);
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(40))]
    /// DCD with shrinking stops on the plain solver's rule over every
    /// variable: the projected gradients of its solution, recomputed from its
    /// `w`, are within the bound that rule implies (below), as the plain
    /// solver's are. (The libsvm/liblinear reference tests above check both
    /// against scikit-learn to 1e-6 at a tight tolerance.)
    #[test]
    fn dcd_shrinking_meets_the_stopping_rule(
        seed in proptest::prelude::any::<u64>(),
        n in 20usize..400,
        c in 0.05f64..10.0,
        squared in proptest::prelude::any::<bool>(),
    ) {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let v: Vec<f64> = (0..3).map(|_| rng.random_range(-1.0..1.0f64)).collect();
            y.push(if v[0] + 0.5 * v[1] + rng.random_range(-0.5..0.5) > 0.0 { 1.0 } else { -1.0 });
            x.extend(v);
        }
        let cs: Vec<f64> = (0..n).map(|i| c * (1.0 + (i % 2) as f64)).collect();
        let loss = if squared { Loss::SquaredHinge } else { Loss::Hinge };
        let p = Problem { dim: 3, x: &x, y: &y, c: &cs };
        let eps = 1e-3;
        for shrinking in [false, true] {
            let s = dcd::solve(&p, loss, eps, 1_000_000, seed, shrinking);
            prop_assert!(s.converged);
            // The spread of the projected gradients at the solution.
            let (upper, diag): (Vec<f64>, Vec<f64>) = match loss {
                Loss::Hinge => (cs.clone(), vec![0.0; n]),
                Loss::SquaredHinge => (vec![f64::INFINITY; n], cs.iter().map(|ci| 0.5 / ci).collect()),
            };
            let (mut hi, mut lo) = (0.0f64, 0.0f64);
            for i in 0..n {
                let wx: f64 = x[3 * i..3 * i + 3].iter().zip(&s.w).map(|(a, b)| a * b).sum::<f64>() + s.b;
                let g = y[i] * wx - 1.0 + diag[i] * s.alpha[i];
                let pg = if s.alpha[i] <= 0.0 { g.min(0.0) } else if s.alpha[i] >= upper[i] { g.max(0.0) } else { g };
                hi = hi.max(pg);
                lo = lo.min(pg);
            }
            // The stopping pass saw every |PG_i| < eps (the spread starts at 0),
            // each before the later updates of that pass moved w. Update j moves
            // alpha_j by at most eps / Q_jj, so w by eps * |x_j| / Q_jj, and
            // variable i's gradient by |x_i| times that (x with its constant 1):
            // recomputed, |PG_i| <= eps (1 + |x_i| sum_j |x_j| / Q_jj).
            let norm = |i: usize| (x[3 * i..3 * i + 3].iter().map(|v| v * v).sum::<f64>() + 1.0).sqrt();
            let drift: f64 = (0..n).map(|j| norm(j) / (norm(j).powi(2) + diag[j])).sum();
            let bound = (0..n).map(|i| eps * (1.0 + norm(i) * drift)).fold(0.0, f64::max);
            prop_assert!(hi <= bound && -lo <= bound, "shrinking {}: PG in [{}, {}], bound {}", shrinking, lo, hi, bound);
        }
    }
}
