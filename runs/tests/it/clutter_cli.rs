//! The clutter commands through the binary: the table, traces, pictures and
//! bad input.

use crate::util::{self, bin};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    util::tmp(&format!("clutter-{name}"))
}

const SMALL: &str = r#"
name = "small-clutter"
[demos]
episodes = 4
[protocol]
placements = 2
layouts = 2
"#;

fn table(dir: &Path, cfg: &str) -> std::process::Output {
    let c = dir.join("cfg.toml");
    std::fs::write(&c, cfg).unwrap();
    bin()
        .args(["table", "--env", "clutter", "--quiet", "--config"])
        .arg(&c)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap()
}

#[test]
fn small_table_writes_its_files() {
    let d = tmp("table");
    let o = table(&d, SMALL);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/table.json")).unwrap()).unwrap();
    for agent in ["BE", "B8", "HP", "oracle", "info-gain"] {
        let n = v["trials"].as_array().unwrap().iter().filter(|t| t["agent"] == agent).count();
        assert_eq!(n, 4, "{agent}");
    }
    assert!(
        d.join("out/table.md").is_file()
            && d.join("out/table.csv").is_file()
            && d.join("out/models/BE.json").is_file()
    );
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn traces_are_byte_identical_for_a_seed() {
    let d = tmp("trace");
    let run = |f: &str| {
        let p = d.join(f);
        let o = bin()
            .args(["episode", "--env", "clutter", "--quiet", "--agent", "HP", "--seed", "5", "--trace"])
            .arg(&p)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read(p).unwrap()
    };
    let (a, b) = (run("a.jsonl"), run("b.jsonl"));
    assert_eq!(a, b);
    let text = String::from_utf8(a).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines[0]["type"], "header");
    for l in &lines[1..lines.len() - 1] {
        for k in ["primitive", "arm", "object_class", "feasible", "hypotheses", "target_visible_points"] {
            assert!(l.get(k).is_some(), "action line lacks {k}: {l}");
        }
    }
    assert_eq!(lines.last().unwrap()["type"], "outcome");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn render_shows_a_real_depth_image() {
    let d = tmp("render");
    let o = bin()
        .args(["render", "--env", "clutter", "--quiet", "--agent", "oracle", "--seed", "2", "--out"])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let png = std::fs::read(d.join("clutter_step_000.png")).unwrap();
    let dec = png::Decoder::new(std::io::Cursor::new(png));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (3 * 330 + 10, 2 * 272 + 10));
    // The depth panel (second, top row) is not constant.
    let (ox, oy) = (340usize, 32usize);
    let mut values = std::collections::BTreeSet::new();
    for y in (oy..oy + 240).step_by(7) {
        for x in (ox..ox + 320).step_by(7) {
            values.insert(buf[(y * info.width as usize + x) * 3]);
        }
    }
    assert!(values.len() > 10, "depth image has {} grey levels", values.len());
    std::fs::remove_dir_all(d).unwrap();
}

fn rejects(name: &str, cfg: &str, files: &[(&str, String)], needle: &str) {
    let d = tmp(name);
    for (f, text) in files {
        std::fs::write(d.join(f), text).unwrap();
    }
    let o = table(&d, cfg);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{name}: {err}");
    assert!(err.contains(needle), "{name}: stderr lacks {needle:?}: {err}");
    assert!(!d.join("out").exists(), "{name}: wrote output");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn bad_clutter_input() {
    let db = hypodagger_envs::clutter::objects::DEFAULT_OBJECTS;
    rejects(
        "size",
        "objects_file = \"db.toml\"",
        &[("db.toml", db.replace("radius = 0.04,", "radius = -0.04,"))],
        "(mug): size -0.04 must be positive",
    );
    rejects(
        "mass",
        "objects_file = \"db.toml\"",
        &[("db.toml", db.replace("mass = 0.45", "mass = 0.0"))],
        "(cereal-box): mass 0 must be positive",
    );
    rejects(
        "target",
        "[clutter.scene]\ntable = [0.05, 0.05]",
        &[],
        "does not fit on the 0.05 x 0.05 m table",
    );
    rejects("count", "[clutter.scene]\nlayout = \"spread\"\nobjects = 40", &[], "do not fit");
    rejects("range", "[clutter.scene]\nobjects = [9, 3]", &[], "clutter.scene.objects = [9, 3]");
    rejects("layout", "[clutter.scene]\nlayout = \"pile\"", &[], "pile");
    // Twenty objects dropped on a 2 cm disc topple off the table: no heap keeps them all.
    rejects(
        "tries",
        "[clutter.scene]\nobjects = 20\nheap_radius = 0.02\nplacement_tries = 3",
        &[],
        "no layout of 20 objects",
    );
    rejects(
        "camera",
        "[clutter.camera]\nlook_at = [0.4, 1.5, -3.0]",
        &[],
        "does not see the centre of the table",
    );
    rejects(
        "nonpositive",
        "[clutter.scene]\ntable = [0.8, -0.6]",
        &[],
        "clutter.scene.table[1] = -0.6: must lie in",
    );
    rejects("slack", "[demos]\ngraded = 2.0", &[], "demos.graded = 2");
    rejects(
        "unpriced",
        "[demos]\nexpert = \"info-gain\"\ngraded = 0.5",
        &[],
        "demos.graded = 0.5: only the oracle prices actions",
    );
}

#[test]
fn dagger_runs_on_clutter_and_writes_its_curves() {
    let d = tmp("dagger");
    let cfg = r#"
name = "tiny-clutter"
env = "clutter"
seeds = [1]
expert = "oracle"
heldout_episodes = 2
[dagger]
rounds = 2
episodes_per_round = 3
[protocol]
poses = 2
starts = 2
[validation]
poses = 1
starts = 2
[[learners]]
name = "BE-SVM"
decoder = "BE"
model = { type = "svm", gamma = 0.5, class_weight = "balanced" }
"#;
    let c = d.join("cfg.toml");
    std::fs::write(&c, cfg).unwrap();
    let o = util::dagger(&c, &d.join("run"));
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(d.join("run/curve.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 2, "1 learner x 1 seed x 2 methods x 2 rounds");
    assert!(csv.lines().skip(1).all(|l| l.starts_with("BE-SVM,BE,svm,")));
    for f in ["curve.json", "curve.svg", "curve.png", "timing.csv", "models/BE-SVM-seed1.json"] {
        assert!(d.join("run").join(f).is_file(), "{f}");
    }
    // Graded labels: the same expert states in round 0 (the expert rolls in
    // alone), each one label, but every candidate labelled from the oracle's
    // prices instead of the local ones and a few sampled others.
    std::fs::write(&c, cfg.replace("episodes_per_round = 3", "episodes_per_round = 3\ngraded = 1.0"))
        .unwrap();
    let o = util::dagger(&c, &d.join("graded"));
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let round0 = |run: &str| {
        let csv = std::fs::read_to_string(d.join(run).join("curve.csv")).unwrap();
        let head: Vec<String> = csv.lines().next().unwrap().split(',').map(String::from).collect();
        let col = |n: &str| head.iter().position(|h| h == n).unwrap();
        let row: Vec<String> = csv.lines().nth(1).unwrap().split(',').map(String::from).collect();
        assert_eq!(row[col("round")], "0");
        (
            row[col("labels_total")].parse::<usize>().unwrap(),
            row[col("dataset_size")].parse::<usize>().unwrap(),
        )
    };
    let ((l0, n0), (l1, n1)) = (round0("run"), round0("graded"));
    assert_eq!(l0, l1, "one label a state either way");
    assert!(n1 > n0, "graded BE labels every candidate: {n1} samples against {n0}");
    // A clutter config refuses minesweeper-only pieces.
    std::fs::write(
        &c,
        cfg.replace(r#"{ type = "svm", gamma = 0.5, class_weight = "balanced" }"#, r#"{ type = "cnn" }"#),
    )
    .unwrap();
    let o = util::dagger(&c, &d.join("run2"));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("the cnn reads minesweeper windows"));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn vision_measures_the_classifier_and_refuses_zero_scenes() {
    let d = tmp("vision");
    let o =
        bin().args(["vision", "--quiet", "--confusion", "12", "--out"]).arg(d.join("v")).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("classifier: 10 models x ") && said.contains("named correctly"), "{said}");
    for f in [
        "confusion.csv",
        "confusion.json",
        "confusion.png",
        "recognition.csv",
        "recognition.svg",
        "recognition.png",
    ] {
        assert!(d.join("v").join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(d.join("v/confusion.csv")).unwrap();
    // 10 true classes x 11 columns (10 classes and `missed`), after the header.
    let n = hypodagger_envs::clutter::objects::ObjectDb::default_db().models.len();
    assert_eq!((n, csv.lines().count()), (10, 1 + n * (n + 1)));
    let o = bin().args(["vision", "--confusion", "0", "--out"]).arg(d.join("w")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("'0' for '--confusion"));
    assert!(!d.join("w").exists());
}

/// `vision --cache` lists the cache folder and builds nothing;
/// `--prune-cache` removes what this build cannot read (another build's
/// classifier, a calibration of an older format) and keeps this build's
/// file and what is not a cache file; neither goes with `--confusion`.
#[test]
fn the_cache_folder_is_listed_and_pruned_to_this_builds_files() {
    use hypodagger_envs::clutter::vision::{CODE, MAGIC};
    let d = tmp("vision-cache");
    let stamped = |code: &str| [&MAGIC[..], code.as_bytes(), &[9u8; 32][..]].concat();
    std::fs::write(d.join("vpt-00000000000000aa.bin"), stamped(CODE)).unwrap();
    std::fs::write(d.join("vpt-00000000000000bb.bin"), stamped("ffffffffffffffff")).unwrap();
    std::fs::write(d.join("calibration-00000000000000cc.json"), br#"{"bins": []}"#).unwrap();
    std::fs::write(d.join("notes.txt"), b"mine").unwrap();
    let o = bin().args(["vision", "--cache"]).env("HYPODAGGER_CACHE", &d).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("3 cache files") && said.contains(CODE), "{said}");
    assert!(said.contains("| vpt-00000000000000aa.bin | classifier | 0.1 kB |"), "{said}");
    assert!(
        said.contains("another build (ffffffffffffffff)") && said.contains("would remove 2 of them"),
        "{said}"
    );
    assert!(!said.contains("classifier: "), "nothing built: {said}");
    let o = bin().args(["vision", "--prune-cache"]).env("HYPODAGGER_CACHE", &d).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("removed 2 files"));
    let mut left: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["notes.txt", "vpt-00000000000000aa.bin"]);
    let o =
        bin().args(["vision", "--cache", "--confusion", "3"]).env("HYPODAGGER_CACHE", &d).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(d).unwrap();
}
