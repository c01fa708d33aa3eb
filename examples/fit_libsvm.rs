//! Fit hypodagger's SVM on a libsvm-format file (such as one written by
//! `hypodagger demos`) and report training accuracy, support vectors and fit
//! time, to compare with libsvm or scikit-learn on exactly the same data.
//!
//! ```text
//! cargo run --release --example fit_libsvm -- runs/out/demos.b8.libsvm 1.0 2.0 balanced
//! ```

use hypodagger::{Dataset, Model};
use hypodagger_policies::svm::{ClassWeight, SvmConfig, SvmLearner};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 2 {
        eprintln!("usage: fit_libsvm FILE [C] [GAMMA] [none|balanced]");
        std::process::exit(2);
    }
    let text = std::fs::read_to_string(&args[1]).unwrap_or_else(|e| {
        eprintln!("cannot read {}: {e}", args[1]);
        std::process::exit(2)
    });
    let parse = |i: usize, d: f64| {
        args.get(i).map_or(Ok(d), |s| s.parse::<f64>()).unwrap_or_else(|e| {
            eprintln!("argument {i} = {:?}: {e}", args[i]);
            std::process::exit(2)
        })
    };
    let mut rows: Vec<(i64, Vec<f64>)> = Vec::new();
    let mut dim = 0;
    for (n, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        let Some(label) = it.next() else { continue };
        let label: i64 = label.trim_start_matches('+').parse().unwrap_or_else(|e| {
            eprintln!("line {}: label {label:?}: {e}", n + 1);
            std::process::exit(2)
        });
        let mut x = Vec::new();
        for f in it {
            let (i, v) = f.split_once(':').unwrap_or(("0", "0"));
            let (i, v): (usize, f64) = (i.parse().unwrap_or(0), v.parse().unwrap_or(0.0));
            if i == 0 {
                eprintln!("line {}: bad feature {f:?}", n + 1);
                std::process::exit(2);
            }
            if x.len() < i {
                x.resize(i, 0.0);
            }
            x[i - 1] = v;
        }
        dim = dim.max(x.len());
        rows.push((label, x));
    }
    let mut labels: Vec<i64> = rows.iter().map(|r| r.0).collect();
    labels.sort_unstable();
    labels.dedup();
    let mut data = Dataset::new(dim, labels.len().max(2));
    for (l, mut x) in rows {
        x.resize(dim, 0.0);
        data.push(&x, labels.binary_search(&l).expect("label listed"));
    }
    let cfg = SvmConfig {
        c: parse(2, 1.0),
        gamma: parse(3, 2.0),
        class_weight: if args.get(4).map(String::as_str) == Some("none") {
            ClassWeight::None
        } else {
            ClassWeight::Balanced
        },
        ..Default::default()
    };
    let t = std::time::Instant::now();
    let m = SvmLearner::new(cfg).fit_svm(&data, 0).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let secs = t.elapsed().as_secs_f64();
    let correct = (0..data.len()).filter(|&i| m.predict(data.row(i)) == data.label(i)).count();
    println!(
        "{} samples x {dim}, {} classes: {} support vectors (merged), train accuracy {:.4}, fit {:.3}s",
        data.len(),
        labels.len(),
        m.n_support(),
        correct as f64 / data.len() as f64,
        secs
    );
}
