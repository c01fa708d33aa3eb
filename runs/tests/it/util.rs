//! What the test modules share: the binary, fresh temp folders, in-process
//! runs of the command line and the table's JSON.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The `hypodagger` binary of this build.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hypodagger"))
}

/// `dagger --quiet` on the config file `config` into `out`, through the
/// binary; its output.
pub fn dagger(config: &Path, out: &Path) -> std::process::Output {
    bin().args(["dagger", "--quiet", "--config"]).arg(config).arg("--out").arg(out).output().unwrap()
}

/// An empty folder `name` of this test process (names are unique across
/// the binary: each module prefixes its own).
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hd-it-{}", std::process::id())).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The command line `args` (without the program name) run in this
/// process; its exit code.
pub fn run(args: &[&str]) -> i32 {
    hypodagger_runs::run(std::iter::once("hypodagger").chain(args.iter().copied()))
}

/// `table --quiet` on the config `text` (written to `d/c.toml`) with the
/// further `args`, into `d/out/`; the parsed `table.json`.
pub fn table_json(d: &Path, text: &str, args: &[&str]) -> Value {
    let cfg = d.join("c.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = d.join("out");
    let mut all = vec!["table", "--quiet", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
    all.extend_from_slice(args);
    assert_eq!(run(&all), 0, "table {all:?}");
    serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap()
}
