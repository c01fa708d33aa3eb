//! The Python package end to end: two venvs under `target/` (made by
//! `python/venv.sh` from the project's pinned requirements: the current
//! Gymnasium, and 0.29 as `imitation` pins it), the wheel built by maturin,
//! installed into both, and `python/tests` run by pytest in each. Every
//! step that cannot be done fails the test; none is skipped.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("runs/ is in the workspace").to_path_buf()
}

/// Run `cmd`; panic with its output unless it succeeds.
fn run(cmd: &mut Command, what: &str) -> String {
    let o = cmd.output().unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "{what} failed ({}):\n{out}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

/// `python/venv.sh NAME REQS`: target/NAME with REQS installed.
fn venv(root: &Path, name: &str, reqs: &str) -> PathBuf {
    run(
        Command::new("bash").arg(root.join("python/venv.sh")).args([name, reqs]),
        &format!("python/venv.sh {name}"),
    );
    root.join("target").join(name)
}

#[test]
fn the_python_package_builds_installs_and_passes_pytest() {
    let root = root();
    let target = root.join("target");
    let venv_now = venv(&root, "pyenv", "python/requirements-test.txt");
    let venv_029 = venv(&root, "pyenv-gym029", "python/requirements-gym029.txt");
    let wheels = target.join("wheels-it");
    let _ = std::fs::remove_dir_all(&wheels);
    run(
        Command::new(venv_now.join("bin/maturin"))
            .args(["build", "--release", "--quiet", "-m"])
            .arg(root.join("python/Cargo.toml"))
            .arg("-o")
            .arg(&wheels)
            .arg("-i")
            .arg(venv_now.join("bin/python")),
        "maturin build",
    );
    let wheel: Vec<PathBuf> = std::fs::read_dir(&wheels)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "whl"))
        .collect();
    assert_eq!(wheel.len(), 1, "one wheel: {wheel:?}");
    // The same abi3 wheel in both venvs: the current Gymnasium and 0.29.
    for venv in [&venv_now, &venv_029] {
        let py = venv.join("bin/python");
        run(
            Command::new(&py)
                .args(["-m", "pip", "install", "-q", "--force-reinstall", "--no-deps"])
                .arg(&wheel[0]),
            "pip install the wheel",
        );
        let said = run(
            Command::new(&py)
                .args(["-c", "import gymnasium, hypodagger; print(hypodagger.BUILD, gymnasium.__version__)"]),
            "import hypodagger",
        );
        let (build, gym) = said.trim().split_once(' ').expect("two words");
        assert_eq!(build, hypodagger_runs::engine::outdir::BUILD, "the wheel is this build's");
        // From target/, so the source folder python/hypodagger does not
        // shadow the installed package.
        let out = run(
            Command::new(venv.join("bin/pytest"))
                .args(["-q", "-p", "no:cacheprovider"])
                .arg(root.join("python/tests"))
                .current_dir(&target)
                .env("HYPODAGGER_BIN", env!("CARGO_BIN_EXE_hypodagger")),
            &format!("pytest python/tests (Gymnasium {gym})"),
        );
        assert!(out.contains(" passed"), "{out}");
        assert!(!out.contains("skipped") && !out.contains("failed"), "Gymnasium {gym}: {out}");
    }
}
