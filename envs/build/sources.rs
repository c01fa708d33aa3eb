//! The stamp of a set of source files, shared by two build scripts: `runs`'
//! (the binary's build, `HYPODAGGER_SOURCES`) and `envs`' (the key of the
//! env's on-disk caches, `HYPODAGGER_ENV_SOURCES`). An FNV-1a hash over every
//! file's path relative to the workspace root, its length and its bytes, in
//! path order, so that it does not depend on where the checkout lies.

use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`, appended to `out`.
pub fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn fnv1a(h: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *h ^= u64::from(*b);
        *h = h.wrapping_mul(0x0100_0000_01b3);
    }
}

/// The stamp of `files` (duplicates counted once), their paths taken
/// relative to the workspace `root`.
pub fn stamp(root: &Path, files: Vec<PathBuf>) -> u64 {
    let canonical_root = std::fs::canonicalize(root).unwrap_or_else(|_| root.to_path_buf());
    let mut named: Vec<(String, PathBuf)> = files
        .into_iter()
        .map(|p| {
            let p = std::fs::canonicalize(&p).unwrap_or(p);
            let rel = p.strip_prefix(&canonical_root).unwrap_or(&p).to_string_lossy().replace('\\', "/");
            (rel, p)
        })
        .collect();
    named.sort();
    named.dedup_by(|a, b| a.0 == b.0);
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for (rel, p) in &named {
        let bytes = std::fs::read(p).unwrap_or_default();
        fnv1a(&mut h, rel.as_bytes());
        fnv1a(&mut h, &[0]);
        fnv1a(&mut h, &(bytes.len() as u64).to_le_bytes());
        fnv1a(&mut h, &bytes);
    }
    h
}
