//! The binary on bad input: one clear message naming what was wrong, exit
//! code 2, and nothing already in the output folder touched.

use crate::util::{self, bin};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    util::tmp(&format!("cli-{name}"))
}

const DEFAULT: &str = include_str!("../../configs/default.toml");

/// Run `table` on a config made by editing the default; expect exit 2 and
/// `needle` in stderr, and the output folder untouched.
fn rejects(name: &str, edit: impl Fn(&str) -> String, needle: &str) {
    let d = tmp(name);
    let cfg = d.join("bad.toml");
    std::fs::write(&cfg, edit(DEFAULT)).unwrap();
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("table.json"), "precious").unwrap();
    let o = bin().args(["table", "--quiet", "--config"]).arg(&cfg).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{name}: exit code; stderr: {err}");
    assert!(err.contains(needle), "{name}: stderr lacks {needle:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{name}: one message, got: {err}");
    assert!(!err.contains("panicked"), "{name}: {err}");
    assert_eq!(
        std::fs::read_to_string(out.join("table.json")).unwrap(),
        "precious",
        "{name}: output touched"
    );
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1, "{name}: files added");
    std::fs::remove_dir_all(d).unwrap();
}

fn replace(from: &'static str, to: &'static str) -> impl Fn(&str) -> String {
    move |s: &str| {
        assert!(s.contains(from), "default config lacks {from:?}");
        s.replace(from, to)
    }
}

#[test]
fn board_smaller_than_shape() {
    rejects(
        "small",
        replace("rows = 10\ncols = 10", "rows = 2\ncols = 10"),
        "board.rows x board.cols = 2 x 10 is smaller than the shape",
    );
}

#[test]
fn empty_shape() {
    rejects("empty", replace(r####"shape = ["#.#", "###", "#.#"]"####, "shape = []"), "board.shape is empty");
}

#[test]
fn ragged_shape() {
    rejects(
        "ragged",
        replace(r####"shape = ["#.#", "###", "#.#"]"####, r####"shape = ["#.#", "##", "#.#"]"####),
        "board.shape is ragged",
    );
}

#[test]
fn even_template() {
    rejects("even", replace("size = 3", "size = 4"), "features.size = 4");
}

#[test]
fn zero_template() {
    rejects("zero", replace("size = 3", "size = 0"), "features.size = 0");
}

#[test]
fn unknown_agent() {
    rejects(
        "agent",
        replace(r#"agents = ["MC", "BE", "B8", "HP"]"#, r#"agents = ["MC", "XX"]"#),
        "table.agents contains \"XX\"",
    );
}

#[test]
fn unknown_expert() {
    rejects(
        "expert",
        replace(r#"expert = "info-gain""#, r#"expert = "psychic""#),
        "demos.expert = \"psychic\"",
    );
    rejects(
        "expert2",
        replace(r#"experts = ["info-gain", "oracle"]"#, r#"experts = ["guru"]"#),
        "table.experts contains \"guru\"",
    );
}

#[test]
fn zero_trials() {
    rejects("trials", replace("poses = 10", "poses = 0"), "protocol.poses = 0");
    rejects("starts", replace("starts = 10", "starts = 0"), "protocol.starts = 0");
}

#[test]
fn malformed_toml() {
    rejects(
        "toml",
        replace("[board]", "[board"),
        "TOML error at line 10, column 7 (`[board`): unclosed table",
    );
    rejects(
        "type",
        replace("rows = 10", "rows = \"ten\""),
        "(`rows = \"ten\"`): invalid type: string \"ten\"",
    );
}

#[test]
fn bad_svm_value() {
    rejects("svm", replace("c = 1.0", "c = -3.0"), "svm.c = -3");
}

#[test]
fn missing_config_file() {
    let o = bin().args(["table", "--quiet", "--config", "/nonexistent/x.toml"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read config /nonexistent/x.toml"));
}

#[test]
fn unknown_episode_agent_and_bad_flag() {
    let o = bin().args(["episode", "--agent", "ZZ"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--agent \"ZZ\" is not an agent"));
    let o = bin().args(["table", "--frobnicate"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = bin().args(["episode", "--agent", "MC", "--seed", "minus-one"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn help_explains() {
    let o = bin().arg("--help").output().unwrap();
    assert_eq!(o.status.code(), Some(0));
    let s = String::from_utf8_lossy(&o.stdout);
    for cmd in ["table", "episode", "demos", "render", "bench"] {
        assert!(s.contains(cmd), "help lacks {cmd}: {s}");
    }
}

#[test]
fn traces_are_reproducible_and_well_formed() {
    let d = tmp("trace");
    let run = |p: &Path| {
        let o = bin()
            .args(["episode", "--quiet", "--agent", "MC", "--seed", "11", "--trace"])
            .arg(p)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(p).unwrap()
    };
    let a = run(&d.join("a.jsonl"));
    let b = run(&d.join("b.jsonl"));
    assert_eq!(a, b, "same seed, same trace");
    let lines: Vec<serde_json::Value> = a.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines[0]["type"], "header");
    assert_eq!(lines[0]["rows"], 10);
    assert_eq!(lines[0]["shape"].as_array().unwrap().len(), 7);
    assert!(lines[0]["start"]["number"].is_u64());
    let last = lines.last().unwrap();
    assert_eq!(last["type"], "outcome");
    assert_eq!(last["actions"].as_u64().unwrap() as usize, lines.len() - 2);
    for l in &lines[1..lines.len() - 1] {
        assert_eq!(l["type"], "action");
        assert!(l["row"].as_u64().unwrap() < 10 && l["col"].as_u64().unwrap() < 10);
        assert!(l["hypotheses"].as_u64().unwrap() >= 1);
    }
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn demos_export_both_formats() {
    let d = tmp("demos");
    for (fmt, ext) in [("libsvm", "libsvm"), ("csv", "csv")] {
        let out = d.join(format!("demos.{ext}"));
        let o = bin().args(["demos", "--quiet", "--format", fmt, "--out"]).arg(&out).output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
        for kind in ["mc", "be", "b8"] {
            let text = std::fs::read_to_string(d.join(format!("demos.{kind}.{ext}"))).unwrap();
            let first = text.lines().nth(usize::from(fmt == "csv")).unwrap();
            let fields = if fmt == "csv" { first.split(',').count() } else { first.split(' ').count() };
            assert_eq!(fields, 10, "{kind} {fmt}: label + 9 features: {first}");
        }
    }
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn render_writes_pictures() {
    let d = tmp("render");
    let o = bin()
        .args(["render", "--quiet", "--agent", "oracle", "--seed", "5", "--out"])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let png = std::fs::read(d.join("figure1.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // IHDR width and height: 3 panels of 10 cells x 28 px + 4 gaps of 20.
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!((w, h), (3 * 280 + 80, 280 + 40));
    let svg = std::fs::read_to_string(d.join("step_000.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("inverse distance"));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn no_arguments_runs_the_default_table() {
    // `cargo run --release` runs the binary with no arguments from the repository root.
    let d = tmp("noargs");
    let o = bin().current_dir(&d).env("NO_COLOR", "1").output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    for row in ["MC", "BE", "B8", "HP", "(info-gain)", "(oracle)"] {
        assert!(stdout.lines().any(|l| l.starts_with(row)), "table lacks row {row}: {stdout}");
    }
    for f in ["table.md", "table.csv", "table.json"] {
        assert!(d.join("runs/out/default").join(f).is_file(), "{f} missing");
    }
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn the_quick_bench_runs() {
    // Speed is reported, never asserted: this only checks that `bench` runs
    // its configs (every one passes the validation the commands use).
    let o = bin().args(["bench", "--quick", "--no-table", "--no-dagger", "--quiet"]).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("env step + hypothesis update"));
}

/// `bench --clutter-config` names what is wrong with its file, or that it
/// has no clutter part to time, before anything runs.
#[test]
fn the_bench_refuses_a_clutter_config_it_cannot_use() {
    let run = |args: &[&str]| {
        let o = bin().arg("bench").args(args).output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let good = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/clutter.toml");
    let (code, err) = run(&["--only", "svm", "--clutter-config", good]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("not with --only svm"), "{err}");
    let bad = std::env::temp_dir().join(format!("hd-bench-bad-{}.toml", std::process::id()));
    std::fs::write(&bad, "[features]\naligned = 3\n").unwrap();
    let (code, err) = run(&["--only", "clutter", "--clutter-config", bad.to_str().unwrap()]);
    std::fs::remove_file(&bad).unwrap();
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("aligned = 3"), "{err}");
}
