//! Output folders that only a successful run replaces.
//!
//! A run never writes into its output folder `DIR`. It builds everything in
//! `DIR.partial/` beside it, and when it has finished, swaps that folder into
//! place in one step (`renameat2(RENAME_EXCHANGE)` on Linux; two renames
//! elsewhere) and removes the previous run. So a run that fails — at load, in
//! round 7, or killed — leaves `DIR` exactly as it was; a killed DAgger run
//! leaves its checkpoints in `DIR.partial/`, where `--resume` continues it.
//!
//! `DIR` may be missing, empty, or hold an earlier hypodagger run (marked by
//! the file `.hypodagger-run`); a folder holding anything else is refused,
//! so a mistyped `--out` never replaces someone's files. While a run builds
//! `DIR.partial/` it holds a lock on `DIR.partial/.lock`: a second run on the
//! same folder is refused instead of interleaving with it, and the lock
//! vanishes with the process, so a killed run never blocks the next one.

use crate::UsageError;
use std::fs::File;
use std::path::{Path, PathBuf};

/// The file that marks a folder as a hypodagger run (its content: the
/// command, then `build ` and the [`BUILD`] that finished it).
pub const MARKER: &str = ".hypodagger-run";
const LOCK: &str = ".lock";
/// `DIR.partial/`'s record of the build that started it.
const STARTED_BY: &str = ".hypodagger-build";

/// This build: the crate version and a hash of every source the binary was
/// built from (`runs/build.rs`). Two binaries with the same `BUILD` run the
/// same code.
pub const BUILD: &str = concat!(env!("CARGO_PKG_VERSION"), "+", env!("HYPODAGGER_SOURCES"));

/// The build that finished the run in `dir` (`None`: no run there, or one
/// from before runs were stamped).
pub fn build_of(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join(MARKER)).ok()?;
    text.lines().find_map(|l| l.strip_prefix("build ")).map(str::to_string)
}

/// The build that started the unfinished run in `DIR.partial/`.
pub fn partial_build(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(partial_path(dir).join(STARTED_BY)).ok()?;
    Some(text.trim().to_string())
}

/// A run's output folder being built beside its final place.
pub struct Staged {
    dir: PathBuf,
    partial: PathBuf,
    /// Held until the swap; dropping it (or the process dying) releases it.
    lock: Option<File>,
}

/// `DIR.partial`, beside `dir`.
pub fn partial_path(dir: &Path) -> PathBuf {
    let mut name = dir.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".partial");
    dir.with_file_name(name)
}

fn io_err(what: &Path, e: std::io::Error) -> anyhow::Error {
    anyhow::anyhow!("{}: {e}", what.display())
}

/// Check that `dir` can be replaced by a run: missing, an empty folder, or a
/// folder holding a hypodagger run. Reads only.
pub fn check_replaceable(dir: &Path) -> Result<(), UsageError> {
    if dir.file_name().is_none() || dir.as_os_str().is_empty() {
        return Err(UsageError(format!(
            "--out {}: name a folder of its own (it is replaced as a whole when the run succeeds)",
            dir.display()
        )));
    }
    if !dir.exists() {
        return Ok(());
    }
    if !dir.is_dir() {
        return Err(UsageError(format!("--out {}: exists and is not a folder", dir.display())));
    }
    if dir.join(MARKER).is_file() || is_legacy_run(dir) {
        return Ok(());
    }
    let empty = std::fs::read_dir(dir).map(|mut r| r.next().is_none()).unwrap_or(false);
    if empty {
        return Ok(());
    }
    Err(UsageError(format!(
        "--out {}: the folder holds files but no hypodagger run ({MARKER}); a run replaces its output folder as a whole, so give a new or empty folder",
        dir.display()
    )))
}

/// Run folders written before the marker existed.
fn is_legacy_run(dir: &Path) -> bool {
    ["table.json", "curve.json"].iter().any(|f| dir.join(f).is_file())
        || (dir.join("config.toml").is_file() && dir.join("checkpoints").is_dir())
}

fn lock(partial: &Path) -> Result<File, anyhow::Error> {
    let path = partial.join(LOCK);
    let f =
        File::options().create(true).truncate(false).write(true).open(&path).map_err(|e| io_err(&path, e))?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(UsageError(format!(
            "{}: another hypodagger run is writing there; wait for it or use another --out",
            partial.display()
        ))
        .into()),
        Err(std::fs::TryLockError::Error(e)) => Err(io_err(&path, e)),
    }
}

impl Staged {
    /// Start a new run for `dir` (after its config was validated): check
    /// that `dir` may be replaced, discard an unfinished `DIR.partial/` left
    /// by a killed run (`note` says so), and create a fresh one.
    pub fn fresh(dir: &Path, note: &dyn Fn(&str)) -> anyhow::Result<Staged> {
        check_replaceable(dir)?;
        let partial = partial_path(dir);
        if partial.exists() {
            if !partial.is_dir() {
                return Err(UsageError(format!("{}: exists and is not a folder", partial.display())).into());
            }
            // Refuse while another run holds it; otherwise it is a killed run's.
            let held = lock(&partial)?;
            note(&format!(
                "discarding the unfinished run in {} (--resume would have continued it)",
                partial.display()
            ));
            std::fs::remove_dir_all(&partial).map_err(|e| io_err(&partial, e))?;
            drop(held);
        }
        std::fs::create_dir_all(&partial).map_err(|e| io_err(&partial, e))?;
        let lock = lock(&partial)?;
        hypodagger::io::write_atomic(&partial.join(STARTED_BY), format!("{BUILD}\n").as_bytes())
            .map_err(|e| io_err(&partial, e))?;
        Ok(Staged { dir: dir.to_path_buf(), partial, lock: Some(lock) })
    }

    /// Continue the unfinished run of `dir`, if `DIR.partial/` exists.
    pub fn unfinished(dir: &Path) -> anyhow::Result<Option<Staged>> {
        check_replaceable(dir)?;
        let partial = partial_path(dir);
        if !partial.is_dir() {
            return Ok(None);
        }
        let lock = lock(&partial)?;
        Ok(Some(Staged { dir: dir.to_path_buf(), partial, lock: Some(lock) }))
    }

    /// Where the run writes: `DIR.partial/`.
    pub fn path(&self) -> &Path {
        &self.partial
    }

    /// The folder the run replaces when it commits.
    pub fn final_dir(&self) -> &Path {
        &self.dir
    }

    /// The run succeeded: mark the folder as a `command` run and move it into
    /// place, replacing the previous contents of `DIR`.
    pub fn commit(mut self, command: &str) -> anyhow::Result<PathBuf> {
        hypodagger::io::write_atomic(
            &self.partial.join(MARKER),
            format!("{command}\nbuild {BUILD}\n").as_bytes(),
        )
        .map_err(|e| io_err(&self.partial, e))?;
        // The lock file goes first (on Unix a held lock survives the unlink);
        // the lock itself is released when `self.lock` drops below.
        let _ = std::fs::remove_file(self.partial.join(LOCK));
        swap_into_place(&self.partial, &self.dir)?;
        self.lock.take();
        Ok(self.dir.clone())
    }
}

impl Staged {
    /// The run failed: remove `DIR.partial/` (only for runs that cannot be
    /// resumed; a DAgger run keeps its checkpoints for `--resume`).
    pub fn abandon(mut self) {
        self.lock.take();
        let _ = std::fs::remove_dir_all(&self.partial);
    }
}

/// Print a note on stderr (also with `--quiet`: it is about the user's files).
pub fn note(msg: &str) {
    eprintln!("note: {msg}");
}

/// Write a whole run folder with `write` into `DIR.partial/` and move it into
/// place; if `write` fails, remove the partial folder and leave `DIR` as it was.
pub fn write_run(
    dir: &Path,
    command: &str,
    write: impl FnOnce(&Path) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let st = Staged::fresh(dir, &note)?;
    match write(st.path()) {
        Ok(()) => st.commit(command).map(|_| ()),
        Err(e) => {
            st.abandon();
            Err(e)
        }
    }
}

/// Move `from` to `to`; if `to` exists, exchange the two atomically where
/// the OS can, then remove what was at `to` (now at `from`).
fn swap_into_place(from: &Path, to: &Path) -> anyhow::Result<()> {
    if !to.exists() {
        return std::fs::rename(from, to).map_err(|e| io_err(to, e));
    }
    if exchange(from, to).is_err() {
        // No atomic exchange here: move the old run aside first. A crash
        // between the two renames leaves it in `DIR.old`, never deleted.
        let mut name = to.file_name().map(|n| n.to_os_string()).unwrap_or_default();
        name.push(".old");
        let old = to.with_file_name(name);
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| io_err(&old, e))?;
        }
        std::fs::rename(to, &old).map_err(|e| io_err(to, e))?;
        std::fs::rename(from, to).map_err(|e| io_err(to, e))?;
        return std::fs::remove_dir_all(&old).map_err(|e| io_err(&old, e));
    }
    std::fs::remove_dir_all(from).map_err(|e| io_err(from, e))
}

#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let ca = CString::new(a.as_os_str().as_bytes()).map_err(std::io::Error::other)?;
    let cb = CString::new(b.as_os_str().as_bytes()).map_err(std::io::Error::other)?;
    // SAFETY: both paths are valid NUL-terminated C strings that outlive the call.
    let r = unsafe {
        libc::renameat2(libc::AT_FDCWD, ca.as_ptr(), libc::AT_FDCWD, cb.as_ptr(), libc::RENAME_EXCHANGE)
    };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::Error::other("no atomic exchange on this OS"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("hd-outdir-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn only_a_commit_replaces_the_folder() {
        let t = tmp("commit");
        let dir = t.join("run");
        let s = Staged::fresh(&dir, &|_| {}).unwrap();
        std::fs::write(s.path().join("a.txt"), "one").unwrap();
        assert!(!dir.exists(), "nothing at DIR before the commit");
        s.commit("test").unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("a.txt")).unwrap(), "one");
        assert!(dir.join(MARKER).is_file() && !dir.join(LOCK).exists());
        // A second run that is dropped (fails) leaves the first untouched.
        let s = Staged::fresh(&dir, &|_| {}).unwrap();
        std::fs::write(s.path().join("a.txt"), "two").unwrap();
        drop(s);
        assert_eq!(std::fs::read_to_string(dir.join("a.txt")).unwrap(), "one");
        // The next fresh run discards that partial and replaces the first on commit.
        let noted = std::cell::Cell::new(false);
        let s = Staged::fresh(&dir, &|_| noted.set(true)).unwrap();
        assert!(noted.get(), "the discarded partial is mentioned");
        std::fs::write(s.path().join("b.txt"), "three").unwrap();
        s.commit("test").unwrap();
        assert!(!dir.join("a.txt").exists() && dir.join("b.txt").is_file());
        assert!(!partial_path(&dir).exists());
        std::fs::remove_dir_all(t).unwrap();
    }

    #[test]
    fn refuses_foreign_folders_and_concurrent_runs() {
        let t = tmp("refuse");
        let foreign = t.join("mine");
        std::fs::create_dir_all(&foreign).unwrap();
        std::fs::write(foreign.join("thesis.tex"), "x").unwrap();
        let e = Staged::fresh(&foreign, &|_| {}).err().unwrap().to_string();
        assert!(e.contains("holds files but no hypodagger run"), "{e}");
        assert!(!partial_path(&foreign).exists(), "nothing written");
        let file = t.join("file");
        std::fs::write(&file, "x").unwrap();
        assert!(Staged::fresh(&file, &|_| {}).err().unwrap().to_string().contains("not a folder"));
        let dir = t.join("run");
        let held = Staged::fresh(&dir, &|_| {}).unwrap();
        let e = Staged::fresh(&dir, &|_| {}).err().unwrap().to_string();
        assert!(e.contains("another hypodagger run is writing there"), "{e}");
        let e = Staged::unfinished(&dir).err().unwrap().to_string();
        assert!(e.contains("another hypodagger run"), "{e}");
        drop(held);
        assert!(Staged::unfinished(&dir).unwrap().is_some());
        std::fs::remove_dir_all(t).unwrap();
    }
}
