//! A sweep through a real Slurm cluster: `hypodagger sweep --slurm` submits a
//! job array to the single-node cluster that `runs/slurm/local-cluster.sh`
//! stands up on this machine (started here if `.ci/run` has not), and the
//! report of the array's job folders is byte-identical to the same sweep run
//! locally. The test fails, never skips, when no cluster can be had; with
//! `HD_SLURM_MARKER` set it writes that file once it has passed, and
//! `.ci/run` fails without it.

use crate::util::bin;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("slurm/local-cluster.sh")
}

fn node_idle() -> bool {
    Command::new("sinfo").args(["-h", "-o", "%T"]).output().is_ok_and(|o| {
        o.status.success()
            && String::from_utf8_lossy(&o.stdout)
                .lines()
                .any(|l| l == "idle" || l == "mixed" || l == "allocated")
    })
}

const SPEC: &str = r#"
name = "slurm-check"
command = "dagger"
seeds = [1, 2, 3]
[grid]
"dagger.rounds" = [2]
"dagger.episodes_per_round" = [3]
"protocol.poses" = [3]
"protocol.starts" = [2]
"validation.poses" = [2]
"validation.starts" = [2]
"heldout_episodes" = [5]
"learners" = [[{ name = "MC-SVM", decoder = "MC", model = { type = "svm" } }]]
[slurm]
cpus = 1
mem = "1G"
time = "00:10:00"
[report]
reps = 1000
"#;

#[test]
fn a_slurm_job_array_gives_the_same_report_as_a_local_run() {
    let mut started_here = false;
    if !node_idle() {
        let o = Command::new("bash").arg(script()).arg("start").output().expect("run local-cluster.sh");
        assert!(
            o.status.success() && node_idle(),
            "no Slurm cluster: runs/slurm/local-cluster.sh start failed (it needs root and apt): {}",
            String::from_utf8_lossy(&o.stderr)
        );
        started_here = true;
    }
    let d = std::env::temp_dir().join(format!("hd-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let spec = d.join("spec.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let local = d.join("local");
    let o = bin().args(["sweep", "--quiet"]).arg(&spec).arg("--out").arg(&local).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(bin().arg("report").arg(&local).status().unwrap().success());

    let array = d.join("array");
    let o = bin().args(["sweep", "--slurm"]).arg(&spec).arg("--out").arg(&array).output().unwrap();
    let said = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{said}{}", String::from_utf8_lossy(&o.stderr));
    let id = said
        .split_whitespace()
        .skip_while(|w| *w != "array")
        .nth(1)
        .unwrap_or_else(|| panic!("no job id in: {said}"))
        .to_string();
    // Wait until the array has left the queue.
    let t = Instant::now();
    loop {
        let q = Command::new("squeue").args(["-h", "-j", &id]).output().unwrap();
        if String::from_utf8_lossy(&q.stdout).trim().is_empty() {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(600), "job array {id} still queued after 10 minutes");
        std::thread::sleep(Duration::from_millis(500));
    }
    let o = bin().arg("report").arg(&array).output().unwrap();
    let logs: String = std::fs::read_dir(array.join("slurm"))
        .map(|r| r.flatten().map(|e| std::fs::read_to_string(e.path()).unwrap_or_default()).collect())
        .unwrap_or_default();
    assert!(o.status.success(), "report: {}\narray logs:\n{logs}", String::from_utf8_lossy(&o.stderr));
    for f in ["report.md", "report.json", "jobs.json"] {
        assert_eq!(std::fs::read(local.join(f)).unwrap(), std::fs::read(array.join(f)).unwrap(), "{f}");
    }
    std::fs::remove_dir_all(&d).unwrap();
    if started_here {
        let _ = Command::new("bash").arg(script()).arg("stop").status();
    }
    if let Some(m) = std::env::var_os("HD_SLURM_MARKER") {
        std::fs::write(m, "the Slurm test ran and passed\n").unwrap();
    }
}
