//! Stamps the binary with its build (`HYPODAGGER_SOURCES`): an FNV-1a hash
//! of every source the binary is built from — the `src/` trees and
//! manifests of the workspace's crates, `Cargo.lock`, and each file a
//! source embeds with `include_str!` / `include_bytes!` (configs, assets).
//! Every run folder names it (`crate::engine::outdir::BUILD`), so a sweep
//! continued after the code changed knows which jobs an older build made.
//! Tests, docs and examples are not part of it.

use std::path::{Path, PathBuf};

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The files `text` (the source at `at`) embeds, resolved against its folder.
fn embedded(text: &str, at: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for mac in ["include_str!(\"", "include_bytes!(\""] {
        for part in text.split(mac).skip(1) {
            if let Some(end) = part.find('"') {
                v.push(at.parent().expect("a file has a folder").join(&part[..end]));
            }
        }
    }
    v
}

fn fnv1a(h: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *h ^= u64::from(*b);
        *h = h.wrapping_mul(0x0100_0000_01b3);
    }
}

fn main() {
    let runs = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let root = runs.parent().expect("runs/ is inside the workspace").to_path_buf();
    // Paths are hashed relative to the (canonical) workspace root, so the
    // stamp does not depend on where the checkout lies.
    let canonical_root = std::fs::canonicalize(&root).unwrap_or_else(|_| root.clone());
    let crates = [root.clone(), root.join("envs"), root.join("experts"), root.join("policies"), runs.clone()];
    let mut all = vec![root.join("Cargo.lock")];
    for c in &crates {
        all.push(c.join("Cargo.toml"));
        println!("cargo:rerun-if-changed={}", c.join("src").display());
        println!("cargo:rerun-if-changed={}", c.join("Cargo.toml").display());
        files(&c.join("src"), &mut all);
    }
    println!("cargo:rerun-if-changed={}", root.join("Cargo.lock").display());
    let mut extra = Vec::new();
    for f in &all {
        if f.extension().is_some_and(|x| x == "rs") {
            let text = std::fs::read_to_string(f).unwrap_or_default();
            extra.extend(embedded(&text, f));
        }
    }
    for f in &extra {
        println!("cargo:rerun-if-changed={}", f.display());
    }
    all.extend(extra);
    let mut named: Vec<(String, PathBuf)> = all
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
    println!("cargo:rustc-env=HYPODAGGER_SOURCES={h:016x}");
}
