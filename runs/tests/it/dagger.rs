//! End to end: the default DAgger comparison (MC-SVM, B8-SVM, MC-MLP on 5
//! seeds, each against behaviour cloning on the same number of labels): the
//! curve files are consistent, BC is matched on labels, the schedule is the
//! configured one and the returned round is chosen on validation.

use crate::util;
use std::collections::BTreeMap;

type Row = BTreeMap<String, String>;

fn rows(csv: &str) -> Vec<Row> {
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines.map(|l| head.iter().map(|h| h.to_string()).zip(l.split(',').map(String::from)).collect()).collect()
}

fn f(r: &Row, k: &str) -> f64 {
    r[k].parse().unwrap_or_else(|_| panic!("{k} = {:?}", r[k]))
}

#[test]
fn default_comparison_curves_are_consistent_matched_and_selected_on_validation() {
    // Through the binary, which runs candle single-threaded and the runs in parallel.
    let dir = util::tmp("e2e-dagger").join("out");
    let o = util::bin().args(["dagger", "--quiet", "--out", dir.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = hypodagger_runs::envs::default_dagger();
    let rs = rows(&std::fs::read_to_string(dir.join("curve.csv")).unwrap());
    let (learners, seeds, rounds) = (cfg.learners.len(), cfg.seeds.len(), cfg.dagger.rounds);
    assert_eq!(rs.len(), learners * seeds * 2 * rounds, "learner x seed x method x round rows");

    for l in &cfg.learners {
        for &seed in &cfg.seeds {
            let run = |m: &str| -> Vec<&Row> {
                rs.iter()
                    .filter(|r| r["learner"] == l.name && r["method"] == m && f(r, "seed") == seed as f64)
                    .collect()
            };
            let (dg, bc) = (run("dagger"), run("bc"));
            assert_eq!((dg.len(), bc.len()), (rounds, rounds));
            let mut total = 0.0;
            for (i, (d, b)) in dg.iter().zip(&bc).enumerate() {
                assert_eq!(f(d, "round"), i as f64);
                // Numbers come from the run: rates from counts, totals from per-round labels.
                for r in [d, b] {
                    assert!((f(r, "success_rate") - f(r, "successes") / f(r, "trials")).abs() < 1e-6);
                    assert_eq!(f(r, "trials"), (cfg.protocol.poses * cfg.protocol.starts) as f64);
                    let fails = f(r, "fail_mine") + f(r, "fail_budget") + f(r, "fail_no_action");
                    assert_eq!(fails + f(r, "successes"), f(r, "trials"));
                }
                total += f(d, "labels");
                assert_eq!(f(d, "labels_total"), total);
                assert_eq!(f(b, "labels_total"), f(d, "labels_total"), "BC is matched on labels");
                let beta = hypodagger::dagger::BetaSchedule::beta(&cfg.dagger.schedule, i);
                assert!(
                    (f(d, "beta") - if i == 0 { 1.0 } else { beta }).abs() < 1e-6,
                    "the configured schedule"
                );
                assert_eq!(f(b, "beta"), 1.0);
            }
            for run in [&dg, &bc] {
                let sel: Vec<&&Row> = run.iter().filter(|r| r["selected"] == "true").collect();
                assert_eq!(sel.len(), 1, "one selected round");
                let best = run.iter().map(|r| f(r, "val_success_rate")).fold(f64::MIN, f64::max);
                assert_eq!(f(sel[0], "val_success_rate"), best, "selected on validation");
                let first = run.iter().find(|r| f(r, "val_success_rate") == best).unwrap();
                assert_eq!(f(sel[0], "round"), f(first, "round"), "ties go to the earliest round");
            }
        }
    }

    // Whether DAgger beats BC is a question for many seeds (runs/sweeps/,
    // `hypodagger report`), not for this one config; here: the summary is
    // the mean of the selected rounds, and its labels are theirs.
    let mean_selected = |learner: &str, method: &str| -> f64 {
        let v: Vec<f64> = rs
            .iter()
            .filter(|r| r["learner"] == learner && r["method"] == method && r["selected"] == "true")
            .map(|r| f(r, "success_rate"))
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let d = mean_selected("MC-SVM", "dagger");
    // curve.json holds the same summary.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("curve.json")).unwrap()).unwrap();
    let s = json["summary"].as_array().unwrap();
    let mc = s.iter().find(|x| x["learner"] == "MC-SVM" && x["method"] == "dagger").unwrap();
    assert!((mc["success_rate"].as_f64().unwrap() - d).abs() < 1e-9);
    let labels: Vec<f64> = rs
        .iter()
        .filter(|r| r["learner"] == "MC-SVM" && r["method"] == "dagger" && r["selected"] == "true")
        .map(|r| f(r, "labels_total"))
        .collect();
    let mean_labels = labels.iter().sum::<f64>() / labels.len() as f64;
    assert!((mc["labels_total"].as_f64().unwrap() - mean_labels).abs() < 1e-9, "the selected rounds' labels");
    for f in ["curve.svg", "curve.png", "timing.csv", "config.toml", "models/MC-MLP-seed1.safetensors"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}
