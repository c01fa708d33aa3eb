//! Bad input never costs a finished run: through the binary, every kind of
//! bad input gets exit code 2 and one line naming the field and its value,
//! and a folder holding a finished run is byte-identical afterwards (every
//! file hashed) — whether the run was refused at load, failed in a later
//! round or was killed. A property test feeds randomly mutated copies of
//! every shipped config to `table` and `dagger`.

use crate::util::{self, bin};
use proptest::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    util::tmp(&format!("bad-{name}"))
}

/// Every file under `d` (relative path -> FNV-1a hash of its bytes).
fn hashes(d: &Path) -> BTreeMap<PathBuf, u64> {
    let mut m = BTreeMap::new();
    let mut stack = vec![d.to_path_buf()];
    while let Some(p) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&p) else { continue };
        for e in rd {
            let e = e.unwrap().path();
            if e.is_dir() {
                stack.push(e);
            } else {
                let h = std::fs::read(&e).unwrap().iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
                    (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
                });
                m.insert(e.strip_prefix(d).unwrap().to_path_buf(), h);
            }
        }
    }
    m
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let t = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), t).unwrap();
        }
    }
}

/// A small minesweeper DAgger config that finishes in about a second.
const DAGGER: &str = r#"
name = "small"
seed = 7
seeds = [1]
heldout_episodes = 5
[dagger]
rounds = 3
episodes_per_round = 3
[protocol]
poses = 3
starts = 2
[validation]
poses = 2
starts = 2
[[learners]]
name = "MC-MLP"
decoder = "MC"
model = { type = "mlp", hidden = [8], epochs = 3, learning_rate = 0.003 }
"#;

/// A small table config.
const TABLE: &str = "name = \"t\"\n[demos]\nepisodes = 20\n[protocol]\nposes = 3\nstarts = 2\n";

fn run_cmd(dir: &Path, args: &[&str], cfg: &str) -> Output {
    let c = dir.join("cfg.toml");
    std::fs::write(&c, cfg).unwrap();
    bin()
        .args(args)
        .arg("--quiet")
        .arg("--config")
        .arg(&c)
        .arg("--out")
        .arg(dir.join("run"))
        .output()
        .unwrap()
}

fn ok(o: &Output) {
    assert_eq!(o.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&o.stderr));
}

/// A folder `dir/run` holding a finished run of `args` on `cfg`.
fn finished(name: &str, args: &[&str], cfg: &str) -> PathBuf {
    let d = tmp(name);
    ok(&run_cmd(&d, args, cfg));
    assert!(d.join("run/.hypodagger-run").is_file());
    d
}

/// Run `args` on `cfg` against the finished run in `dir/run`: exit code 2,
/// one line on stderr holding every `needle` once, the run unchanged.
fn refused(dir: &Path, args: &[&str], cfg: &str, needles: &[&str]) {
    let before = hashes(&dir.join("run"));
    let o = run_cmd(dir, args, cfg);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{needles:?}: {err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
    for n in needles {
        assert_eq!(err.matches(n).count(), 1, "{n:?} once in: {err}");
    }
    assert_eq!(before, hashes(&dir.join("run")), "{needles:?}: the finished run changed");
}

#[test]
fn learner_hyper_parameters_fail_at_load_without_touching_the_run() {
    let d = finished("hyper", &["dagger"], DAGGER);
    let swap = |a: &str, b: &str| {
        assert!(DAGGER.contains(a), "{a}");
        DAGGER.replace(a, b)
    };
    refused(&d, &["dagger"], &swap("epochs = 3", "epochs = 0"), &["learners[0].model", "mlp.epochs = 0"]);
    refused(
        &d,
        &["dagger"],
        &swap("learning_rate = 0.003", "learning_rate = -0.003"),
        &["mlp.learning_rate = -0.003"],
    );
    refused(&d, &["dagger"], &swap("hidden = [8]", "hidden = [8, 0]"), &["mlp.hidden entry = 0"]);
    let other = |model: &str| {
        DAGGER.replace(r#"{ type = "mlp", hidden = [8], epochs = 3, learning_rate = 0.003 }"#, model)
    };
    refused(&d, &["dagger"], &other(r#"{ type = "svm", c = -1.0 }"#), &["svm.c = -1"]);
    refused(
        &d,
        &["dagger"],
        &other(r#"{ type = "svm", solver = "linear", linear_tolerance = 0.0 }"#),
        &["svm.linear_tolerance = 0"],
    );
    refused(
        &d,
        &["dagger"],
        &other(r#"{ type = "crammer-singer", max_epochs = 0 }"#),
        &["crammer_singer.max_epochs = 0"],
    );
    refused(
        &d,
        &["dagger"],
        &other(r#"{ type = "logistic", tolerance = nan }"#),
        &["logistic.tolerance = NaN"],
    );
    refused(
        &d,
        &["dagger"],
        &other(r#"{ type = "cnn", conv = [4], hidden = 8, batch_size = 0 }"#),
        &["cnn.batch_size = 0"],
    );
    // The same learners in the table's [svm] section.
    let t = finished("hyper-table", &["table"], TABLE);
    refused(&t, &["table"], &format!("{TABLE}[svm]\ngamma = inf\n"), &["svm.gamma = inf"]);
    for x in [d, t] {
        std::fs::remove_dir_all(x).unwrap();
    }
}

#[test]
fn a_run_that_fails_or_is_killed_later_leaves_the_run_as_it_was() {
    let d = finished("later", &["dagger"], DAGGER);
    let before = hashes(&d.join("run"));
    // A failure in round 1 (after round 0 wrote its checkpoints).
    let c = d.join("cfg.toml");
    let o = bin()
        .args(["dagger", "--quiet", "--fail-after", "0", "--config"])
        .arg(&c)
        .arg("--out")
        .arg(d.join("run"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("simulated failure after round 0") && err.lines().count() == 1, "{err}");
    assert_eq!(before, hashes(&d.join("run")), "a failed run changed the finished one");
    // Killed as soon as its first checkpoint exists.
    let mut child = bin()
        .args(["dagger", "--quiet", "--config"])
        .arg(&c)
        .arg("--out")
        .arg(d.join("run"))
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let first = d.join("run.partial/checkpoints/MC-MLP/seed1-dagger.ckpt");
    let t = Instant::now();
    while !first.exists() && t.elapsed().as_secs() < 60 && child.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(2));
    }
    let _ = child.kill();
    let status = child.wait().unwrap();
    if status.code().is_none() {
        assert_eq!(before, hashes(&d.join("run")), "a killed run changed the finished one");
        // --resume continues the killed run and then replaces the old one.
        let o = bin()
            .args(["dagger", "--quiet", "--resume", "--config"])
            .arg(&c)
            .arg("--out")
            .arg(d.join("run"))
            .output()
            .unwrap();
        ok(&o);
        assert!(!d.join("run.partial").exists());
    }
    // Running the same command twice: the second replaces the first, same bytes.
    ok(&run_cmd(&d, &["dagger"], DAGGER));
    // Wall times (timing.csv, the checkpoints' fit seconds) differ; the rest is the same.
    let timeless = |mut h: BTreeMap<PathBuf, u64>| {
        h.retain(|p, _| p != Path::new("timing.csv") && !p.starts_with("checkpoints"));
        h
    };
    assert_eq!(timeless(before), timeless(hashes(&d.join("run"))));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn clutter_fields_are_checked_at_load() {
    let t = finished("clutter", &["table"], TABLE);
    let clutter = ["table", "--env", "clutter"];
    refused(&t, &clutter, "[clutter.scene]\nmargin = 0.5\n", &["clutter.scene.margin = 0.5", "does not fit"]);
    refused(&t, &clutter, "[clutter.scene]\nmargin = -0.01\n", &["clutter.scene.margin = -0.01"]);
    refused(&t, &clutter, "[features]\nsize = 2\n", &["features.size = 2"]);
    refused(&t, &clutter, "[clutter.camera]\nwidth = 100000\n", &["clutter.camera.width = 100000"]);
    refused(
        &t,
        &clutter,
        "[clutter.camera]\nwidth = 2000\nheight = 2000\n",
        &["clutter.camera.width x clutter.camera.height = 2000 x 2000"],
    );
    refused(
        &t,
        &clutter,
        "[clutter.perception]\ndeclare_tolerance = nan\n",
        &["clutter.perception.declare_tolerance = NaN"],
    );
    refused(&t, &clutter, "[clutter.perception]\nclassifier = \"oracle\"\n", &["classifier = \"oracle\""]);
    refused(&t, &clutter, "[clutter.camera.noise]\nbase = -1.0\n", &["clutter.camera.noise.base = -1"]);
    refused(&t, &clutter, "[clutter.vision]\nazimuths = 0\n", &["clutter.vision.azimuths = 0"]);
    // Valid fields whose combination leaves the demonstrator nothing to act
    // on (no cluster is big enough): refused when the demonstrations are in.
    refused(
        &t,
        &clutter,
        "[clutter.perception]\nmin_cluster_points = 10000\n[demos]\nepisodes = 2\n",
        &["BE: no demonstration samples: the oracle demonstrator acted in 0 states over 2 episodes"],
    );
    refused(&t, &clutter, "[clutter.robot]\npush_speed = 0.0\n", &["clutter.robot.push_speed = 0"]);
    refused(&t, &clutter, "[clutter.physics]\ndt = 0.0\n", &["clutter.physics.dt = 0"]);
    refused(&t, &clutter, "[clutter.belief]\ncell = 0.0001\n", &["clutter.belief.cell = 0.0001"]);
    // Silent nonsense before: an even template in a DAgger clutter config.
    let dagger_clutter =
        "name = \"c\"\nenv = \"clutter\"\nexpert = \"oracle\"\n[clutter.features]\nsize = 2\n";
    refused(&t, &["dagger"], dagger_clutter, &["clutter.features.size = 2"]);
    refused(
        &t,
        &["dagger"],
        "name = \"c\"\n[clutter.env]\nmax_actions = 5\n",
        &["[clutter] is set but env = \"minesweeper\""],
    );
    std::fs::remove_dir_all(t).unwrap();
}

#[test]
fn resource_bounds_answer_at_once() {
    let t = finished("bounds", &["table"], TABLE);
    refused(
        &t,
        &["table"],
        "[board]\nrows = 3000000000\n",
        &["board.rows = 3000000000", "the bound this build sets"],
    );
    refused(
        &t,
        &["table"],
        "[board]\nrows = 2000\ncols = 2000\n",
        &["board.rows x board.cols = 2000 x 2000"],
    );
    refused(
        &t,
        &["table"],
        "[protocol]\nposes = 100000\nstarts = 100000\n",
        &["protocol.poses x protocol.starts = 100000 x 100000"],
    );
    refused(&t, &["table"], "[demos]\nepisodes = 9999999999\n", &["demos.episodes = 9999999999"]);
    refused(&t, &["dagger"], "[dagger]\nrounds = 1000000\n", &["dagger.rounds = 1000000"]);
    refused(&t, &["table"], "[features]\nsize = 101\n", &["features.size = 101"]);
    refused(&t, &["table"], "name = \"../escape\"\n", &["name = \"../escape\""]);
    std::fs::remove_dir_all(t).unwrap();
}

#[test]
fn out_folders_that_are_no_run_are_refused() {
    let d = tmp("foreign");
    let out = d.join("run");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let before = hashes(&out);
    for args in [&["table"][..], &["dagger"]] {
        let o = run_cmd(&d, args, if args[0] == "table" { TABLE } else { DAGGER });
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("holds files but no hypodagger run"), "{err}");
        assert_eq!(before, hashes(&out));
        assert!(!d.join("run.partial").exists(), "nothing written beside it");
    }
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn solvers_at_their_cap_say_so() {
    let d = tmp("cap");
    let o = run_cmd(
        &d,
        &["table"],
        &format!("{TABLE}[table]\nagents = [\"MC\"]\nexperts = []\n[svm]\nmax_iter = 1\n"),
    );
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("warning: MC: the solver stopped at its iteration cap")
            && err.contains("smo: 1 iterations"),
        "{err}"
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("run/table.json")).unwrap()).unwrap();
    let capped = json["fits"][0]["unconverged"].as_array().expect("fits[0].unconverged");
    assert!(!capped.is_empty());
    // DAgger: a warning per capped fit and the field in curve.json's rounds.
    let cfg = DAGGER.replace(
        r#"{ type = "mlp", hidden = [8], epochs = 3, learning_rate = 0.003 }"#,
        r#"{ type = "logistic", max_iter = 1 }"#,
    );
    let o = run_cmd(&d, &["dagger"], &cfg);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("round 0: the solver stopped at its iteration cap")
            && err.contains("l-bfgs: 1 iterations"),
        "{err}"
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("run/curve.json")).unwrap()).unwrap();
    let round0 = &json["runs"][0]["curve"][0];
    assert!(round0["unconverged"].as_array().is_some_and(|a| !a.is_empty()), "{round0}");
    std::fs::remove_dir_all(d).unwrap();
}

// ---- the property test ---------------------------------------------------

/// The shipped configs, with the command each is for.
fn shipped() -> Vec<(String, String, Vec<&'static str>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut v: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let text = std::fs::read_to_string(&p).unwrap();
            let table: toml::Table = toml::from_str(&text).unwrap();
            let args = if name.starts_with("dagger") {
                vec!["dagger"]
            } else if table.contains_key("clutter") {
                vec!["table", "--env", "clutter"]
            } else {
                vec!["table"]
            };
            (name, text, args)
        })
        .collect();
    v.sort();
    assert!(v.len() >= 8, "shipped configs: {}", v.len());
    v
}

/// Paths to every leaf of a TOML value (keys and array indices).
fn leaves(v: &toml::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                path.push(k.clone());
                leaves(x, path, out);
                path.pop();
            }
        }
        toml::Value::Array(a) if a.iter().any(|x| x.is_table() || x.is_array()) => {
            for (i, x) in a.iter().enumerate() {
                path.push(i.to_string());
                leaves(x, path, out);
                path.pop();
            }
        }
        _ => out.push(path.clone()),
    }
}

fn at<'a>(v: &'a mut toml::Value, path: &[String]) -> &'a mut toml::Value {
    path.iter().fold(v, |v, k| match v {
        toml::Value::Table(t) => t.get_mut(k).unwrap(),
        toml::Value::Array(a) => &mut a[k.parse::<usize>().unwrap()],
        _ => unreachable!("a leaf path"),
    })
}

/// Apply mutation `op` to the leaf at `path`, mostly keeping its type
/// (negated, zeroed, NaN, huge, scaled; another string; a shorter or empty
/// array), sometimes not; `r` picks values.
fn mutate(doc: &mut toml::Value, path: &[String], op: u8, r: u32) {
    use toml::Value as V;
    let leaf = at(doc, path);
    let strings = ["", "forest", "MC", "../x", "rbf", "\u{1F600}"];
    let new = match (&*leaf, op) {
        (V::Integer(i), 0) => V::Integer(-*i),
        (V::Integer(_), 1) => V::Integer(0),
        (V::Integer(_), 2 | 3) => V::Integer([i64::MAX, 1 << 40, 4_000_000_000][r as usize % 3]),
        (V::Integer(i), _) => V::Integer(i.wrapping_mul(1000)),
        (V::Float(f), 0) => V::Float(-*f),
        (V::Float(_), 1) => V::Float(0.0),
        (V::Float(_), 2) => V::Float(f64::NAN),
        (V::Float(_), 3) => V::Float([1e300, f64::INFINITY, 1e12][r as usize % 3]),
        (V::Float(f), _) => V::Float(f * 1000.0),
        (V::Boolean(b), _) => V::Boolean(!b),
        (V::Array(a), 0) if !a.is_empty() => V::Array(a[..a.len() - 1].to_vec()),
        (V::Array(_), 1) => V::Array(Vec::new()),
        (V::Array(a), 2) if !a.is_empty() => V::Array([a.clone(), a.clone()].concat()),
        (_, 5) => V::Float(f64::NAN),
        (_, _) => V::String(strings[r as usize % strings.len()].into()),
    };
    *leaf = new;
}

/// Drop the leaf at `path`.
fn drop_leaf(doc: &mut toml::Value, path: &[String]) {
    let (last, parent) = path.split_last().unwrap();
    match at(doc, parent) {
        toml::Value::Table(t) => {
            t.remove(last);
        }
        toml::Value::Array(a) => {
            a.remove(last.parse::<usize>().unwrap());
        }
        _ => {}
    }
}

/// Run with a wall-clock limit: the exit code, `None` if killed at the limit, and stderr.
fn run_limited(mut cmd: Command, limit: Duration) -> (Option<i32>, String) {
    let errf = tempfile_path("stderr");
    let mut child = cmd.stdout(Stdio::null()).stderr(std::fs::File::create(&errf).unwrap()).spawn().unwrap();
    let t = Instant::now();
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        if t.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let err = std::fs::read_to_string(&errf).unwrap_or_default();
    let _ = std::fs::remove_file(errf);
    (code, err)
}

fn tempfile_path(what: &str) -> PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static N: AtomicUsize = AtomicUsize::new(0);
    std::env::temp_dir().join(format!(
        "hd-bad-{}-{what}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ))
}

fn fixture() -> &'static Path {
    static F: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    F.get_or_init(|| finished("fixture", &["table"], TABLE).join("run"))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    /// Never a panic; exit 0 or 2 (or killed at the limit while running a
    /// valid config); `--check` answers within seconds and agrees; and a
    /// finished run in the output folder is unchanged unless the run succeeded.
    #[test]
    fn mutated_shipped_configs(
        which in 0usize..64,
        muts in prop::collection::vec((any::<u32>(), 0u8..8, any::<u32>()), 1..3),
    ) {
        let configs = shipped();
        let (name, text, args) = &configs[which % configs.len()];
        let mut doc = toml::Value::Table(toml::from_str(text).unwrap());
        let mut duplicate = false;
        for &(pick, op, r) in &muts {
            let mut paths = Vec::new();
            leaves(&doc, &mut Vec::new(), &mut paths);
            if paths.is_empty() {
                break;
            }
            let path = paths[pick as usize % paths.len()].clone();
            match op {
                6 => drop_leaf(&mut doc, &path),
                7 => duplicate = true,
                _ => mutate(&mut doc, &path, op, r),
            }
        }
        let mut cfg = toml::to_string(&doc).unwrap();
        if duplicate {
            // Repeat one `key = value` line in place.
            let lines: Vec<&str> = cfg.lines().collect();
            let kv: Vec<usize> = (0..lines.len()).filter(|&i| lines[i].contains(" = ")).collect();
            if !kv.is_empty() {
                let i = kv[muts[0].2 as usize % kv.len()];
                let mut v: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
                v.insert(i, lines[i].to_string());
                cfg = v.join("\n") + "\n";
            }
        }
        let case = tmp(&format!("prop-{}", muts[0].0));
        let run = case.join("run");
        copy_dir(fixture(), &run);
        let before = hashes(&run);
        let c = case.join("cfg.toml");
        std::fs::write(&c, &cfg).unwrap();
        let command = |extra: &[&str]| {
            let mut cmd = bin();
            cmd.args(args.iter()).args(["--quiet", "--config"]).arg(&c).arg("--out").arg(&run).args(extra);
            cmd
        };
        let (check, check_err) = run_limited(command(&["--check"]), Duration::from_secs(30));
        prop_assert!(matches!(check, Some(0) | Some(2)), "{name}: --check gave {check:?}: {check_err}\n{cfg}");
        prop_assert!(!check_err.contains("panicked"), "{name}: {check_err}\n{cfg}");
        prop_assert_eq!(&before, &hashes(&run), "--check wrote into the run");
        let (code, err) = run_limited(command(&[]), Duration::from_secs(2));
        prop_assert!(!err.contains("panicked"), "{name}: {err}\n{cfg}");
        prop_assert!(matches!(code, None | Some(0) | Some(2)), "{name}: exit {code:?}: {err}\n{cfg}");
        if check == Some(2) {
            prop_assert_eq!(code, Some(2), "{}: --check refused it but the run gave {:?}: {}", name, code, err);
            prop_assert_eq!(err.lines().count(), 1, "one line: {}", err);
        }
        if code != Some(0) {
            prop_assert_eq!(&before, &hashes(&run), "{}: the finished run changed ({:?}): {}\n{}", name, code, err, cfg);
        }
        std::fs::remove_dir_all(case).unwrap();
    }
}
