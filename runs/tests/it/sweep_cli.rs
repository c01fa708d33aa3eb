//! `sweep` and `report` through the binary: the report does not depend on
//! the number of workers, on how the jobs were split into shards, or on a
//! sweep being killed and continued; finished jobs never run twice; bad
//! specs are refused before anything is written.

use crate::util::{self, bin};
use std::path::{Path, PathBuf};
use std::process::Output;

fn tmp(name: &str) -> PathBuf {
    util::tmp(&format!("sweep-{name}"))
}

fn ok(o: &Output) {
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
}

/// A table sweep: 2 tasks x 3 seeds of a small table.
const TABLE_SPEC: &str = r#"
name = "small-table"
command = "table"
config = "base.toml"
seeds = "1..3"
[grid]
"demos.episodes" = [20, 40]
[report]
reps = 1000
"#;

const BASE: &str =
    "name = \"b\"\n[protocol]\nposes = 3\nstarts = 2\n[table]\nagents = [\"MC\", \"HP\"]\nexperts = []\n";

/// A DAgger sweep: one learner, 3 seeds, 3 rounds.
const DAGGER_SPEC: &str = r#"
name = "small-dagger"
command = "dagger"
seeds = [4, 5, 6]
[grid]
"dagger.rounds" = [3]
"dagger.episodes_per_round" = [3]
"protocol.poses" = [3]
"protocol.starts" = [2]
"validation.poses" = [2]
"validation.starts" = [2]
"heldout_episodes" = [5]
"learners" = [[{ name = "MC-LR", decoder = "MC", model = { type = "logistic" } }]]
[report]
reps = 1000
"#;

fn sweep(dir: &Path, spec: &str, out: &str, extra: &[&str]) -> Output {
    let s = dir.join("spec.toml");
    std::fs::write(&s, spec).unwrap();
    std::fs::write(dir.join("base.toml"), BASE).unwrap();
    bin().args(["sweep", "--quiet"]).arg(&s).arg("--out").arg(dir.join(out)).args(extra).output().unwrap()
}

fn report(dir: &Path) -> Output {
    bin().arg("report").arg(dir).output().unwrap()
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn reports_do_not_depend_on_workers_shards_or_interruptions() {
    for (name, spec) in [("table", TABLE_SPEC), ("dagger", DAGGER_SPEC)] {
        let d = tmp(name);
        ok(&sweep(&d, spec, "one", &["--workers", "1"]));
        ok(&sweep(&d, spec, "two", &["--workers", "2"]));
        // Three shards in three processes, the last one first.
        for i in [2, 0, 1] {
            ok(&sweep(&d, spec, "shards", &["--shard", &i.to_string(), "--shards", "3"]));
        }
        // A partial sweep has no report yet; the rest of it runs only the missing jobs.
        ok(&sweep(&d, spec, "partial", &["--shard", "1", "--shards", "2"]));
        let o = report(&d.join("partial"));
        assert_eq!(o.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&o.stderr).contains("jobs are not finished"));
        let o = sweep(&d, spec, "partial", &[]);
        ok(&o);
        let said = String::from_utf8_lossy(&o.stdout);
        assert!(said.contains("already finished"), "{said}");
        for out in ["one", "two", "shards", "partial"] {
            ok(&report(&d.join(out)));
        }
        for f in ["report.md", "report.json", "jobs.json"] {
            let one = read(&d.join("one").join(f));
            for out in ["two", "shards", "partial"] {
                assert_eq!(one, read(&d.join(out).join(f)), "{name} {f}: one worker vs {out}");
            }
        }
        let md = String::from_utf8(read(&d.join("one/report.md"))).unwrap();
        if name == "dagger" {
            assert!(md.contains("P(DAgger > BC)") && md.contains("MC-LR"), "{md}");
            assert!(d.join("one/report.png").is_file());
            // The splits the spec asks for: 3 x 2 test, 2 x 2 validation.
            let splits = "Splits per job: 6 test trials, 4 validation trials, 5 held-out episodes.";
            assert!(md.contains(splits), "{md}");
        } else {
            assert!(md.contains("| MC |") && md.contains("P(row > column)"), "{md}");
            assert!(md.contains("Success per task") && md.contains("| task 1 |"), "{md}");
            assert!(md.contains("Splits per job: 6 test trials, 20–40 demonstration episodes, "), "{md}");
        }
        // A finished sweep runs nothing again.
        let o = sweep(&d, spec, "one", &[]);
        ok(&o);
        assert!(String::from_utf8_lossy(&o.stdout).contains("ran 0 jobs"));
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// Plain DAgger and takeover for one learner, 3 seeds.
const GATED_SPEC: &str = r#"
name = "small-gated"
command = "dagger"
seeds = [4, 5, 6]
[grid]
"dagger.rounds" = [3]
"dagger.episodes_per_round" = [3]
"dagger.baseline" = [false]
"protocol.poses" = [3]
"protocol.starts" = [2]
"validation.poses" = [2]
"validation.starts" = [2]
"heldout_episodes" = [0]
"learners" = [[{ name = "MC-plain", decoder = "MC", model = { type = "logistic" } }, { name = "MC-take", decoder = "MC", model = { type = "logistic" }, query = { kind = "takeover" } }]]
[report]
reps = 1000
"#;

#[test]
fn the_report_pairs_a_gated_learner_with_its_plain_one() {
    let d = tmp("gated");
    ok(&sweep(&d, GATED_SPEC, "s", &[]));
    ok(&report(&d.join("s")));
    let md = std::fs::read_to_string(d.join("s/report.md")).unwrap();
    assert!(md.contains("## Gated queries against plain DAgger"), "{md}");
    let json: serde_json::Value = serde_json::from_slice(&read(&d.join("s/report.json"))).unwrap();
    let g = &json["gated"][0];
    assert_eq!((g["learner"].as_str(), g["against"].as_str()), (Some("MC-take"), Some("MC-plain")));
    // Its mean final label count, recomputed from the jobs' curves.
    let mut finals = Vec::new();
    for e in std::fs::read_dir(d.join("s/jobs")).unwrap() {
        let c: serde_json::Value =
            serde_json::from_slice(&read(&e.unwrap().path().join("curve.json"))).unwrap();
        let run = c["runs"].as_array().unwrap().iter().find(|r| r["learner"] == "MC-take").unwrap().clone();
        assert_eq!(run["query"]["kind"], "takeover");
        finals.push(run["curve"].as_array().unwrap().last().unwrap()["labels_total"].as_f64().unwrap());
    }
    let mean = finals.iter().sum::<f64>() / finals.len() as f64;
    assert!((g["mean_final_labels"].as_f64().unwrap() - mean).abs() < 1e-9);
}

#[test]
fn bad_specs_are_refused_before_anything_is_written() {
    let d = tmp("bad");
    for (spec, needle) in [
        (TABLE_SPEC.replace("\"1..3\"", "\"3..1\""), "the range is empty"),
        (TABLE_SPEC.replace("[20, 40]", "[20, 0]"), "demos.episodes = 0"),
        (TABLE_SPEC.replace("command = \"table\"", "command = \"plot\""), "command = \"plot\""),
        (TABLE_SPEC.replace("config = \"base.toml\"", "config = \"missing.toml\""), "cannot read"),
        (TABLE_SPEC.replace("reps = 1000", "reps = 0"), "report.reps = 0"),
        (TABLE_SPEC.replace("[grid]", "bogus = 1\n[grid]"), "unknown field `bogus`"),
    ] {
        let o = sweep(&d, &spec, "out", &[]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{needle}: {err}");
        assert!(err.contains(needle), "{needle}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(!d.join("out").exists(), "{needle}: wrote the sweep folder");
    }
    // Another sweep's folder is refused.
    ok(&sweep(&d, TABLE_SPEC, "out", &["--shard", "0", "--shards", "6"]));
    let o = sweep(&d, &TABLE_SPEC.replace("[20, 40]", "[20, 30]"), "out", &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("holds another sweep"));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn slurm_script_without_sbatch_on_path() {
    let d = tmp("sbatch");
    let s = d.join("spec.toml");
    std::fs::write(&s, format!("{TABLE_SPEC}\n[slurm]\ntasks = 4\nmax_parallel = 2\ncpus = 2\n")).unwrap();
    std::fs::write(d.join("base.toml"), BASE).unwrap();
    let o = bin()
        .args(["sweep", "--slurm"])
        .arg(&s)
        .arg("--out")
        .arg(d.join("out"))
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("submit it with: sbatch"));
    let script = String::from_utf8(read(&d.join("out/sweep.sbatch"))).unwrap();
    for line in
        ["#SBATCH --array=0-3%2", "#SBATCH --cpus-per-task=2", "--shard \"$SLURM_ARRAY_TASK_ID\" --shards 4"]
    {
        assert!(script.contains(line), "{line}: {script}");
    }
    std::fs::remove_dir_all(d).unwrap();
}

/// The build stamp of a finished job folder, rewritten.
fn stamp(job: &Path, content: &str) {
    let marker = job.join(".hypodagger-run");
    assert!(std::fs::read_to_string(&marker).unwrap().contains("build "), "jobs are stamped");
    std::fs::write(marker, content).unwrap();
}

#[test]
fn jobs_of_another_build_are_run_again_and_a_mixed_report_is_refused() {
    let d = tmp("builds");
    ok(&sweep(&d, TABLE_SPEC, "clean", &[]));
    ok(&report(&d.join("clean")));
    ok(&sweep(&d, TABLE_SPEC, "mixed", &[]));
    let mixed = d.join("mixed");
    let jobs: serde_json::Value = serde_json::from_slice(&read(&mixed.join("jobs.json"))).unwrap();
    let dir_of = |j: usize| mixed.join(jobs["jobs"][j]["dir"].as_str().unwrap());
    // Job 0 from another build, job 4 from before builds were stamped.
    stamp(&dir_of(0), "table\nbuild 0.0.0+00000000deadbeef\n");
    stamp(&dir_of(4), "table\n");
    let before: Vec<Vec<u8>> = (0..6).map(|j| read(&dir_of(j).join("table.json"))).collect();

    // The report refuses the mixture, naming the builds and their jobs.
    let o = report(&mixed);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("3 builds") && err.contains("0.0.0+00000000deadbeef (jobs 0)"), "{err}");
    assert!(err.contains("unstamped (jobs 4)") && err.contains("--mixed-builds"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!mixed.join("report.md").exists(), "nothing written");
    // Told to, it reports them together and says so.
    let o = bin().arg("report").arg(&mixed).arg("--mixed-builds").output().unwrap();
    ok(&o);
    let md = String::from_utf8(read(&mixed.join("report.md"))).unwrap();
    assert!(md.contains("several builds") && md.contains("deadbeef (jobs 0)"), "{md}");

    // Continued with --accept-other-builds, nothing runs again.
    let o = sweep(&d, TABLE_SPEC, "mixed", &["--accept-other-builds"]);
    ok(&o);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("ran 0 jobs") && said.contains("2 jobs of another build kept"), "{said}");
    assert!(std::fs::read_to_string(dir_of(0).join(".hypodagger-run")).unwrap().contains("deadbeef"));

    // Continued plainly, the two jobs run again, their old folders kept aside.
    let o = sweep(&d, TABLE_SPEC, "mixed", &[]);
    ok(&o);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("ran 2 jobs") && said.contains("2 jobs of another build run again"), "{said}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("job 0") && err.contains("finished by build 0.0.0+00000000deadbeef"), "{err}");
    let old = mixed.join("superseded/0.0.0+00000000deadbeef").join(dir_of(0).file_name().unwrap());
    assert!(std::fs::read_to_string(old.join(".hypodagger-run")).unwrap().contains("deadbeef"));
    assert!(mixed.join("superseded/unstamped").join(dir_of(4).file_name().unwrap()).is_dir());
    for (j, b) in before.iter().enumerate() {
        assert_eq!(&read(&dir_of(j).join("table.json")), b, "job {j}: deterministic, re-run or not");
    }
    // One build again: the report is the clean sweep's, byte for byte.
    ok(&report(&mixed));
    for f in ["report.md", "report.json"] {
        assert_eq!(read(&mixed.join(f)), read(&d.join("clean").join(f)), "{f}");
    }
}
