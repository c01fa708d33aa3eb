//! Stamps the binary with its build (`HYPODAGGER_SOURCES`): an FNV-1a hash
//! of every source the binary is built from — the `src/` trees and
//! manifests of the workspace's crates, `Cargo.lock`, and each file a
//! source embeds with `include_str!` / `include_bytes!` (configs, assets).
//! Every run folder names it (`crate::engine::outdir::BUILD`), so a sweep
//! continued after the code changed knows which jobs an older build made.
//! Tests, docs and examples are not part of it.

#[path = "../envs/build/sources.rs"]
mod sources;

use std::path::{Path, PathBuf};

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

fn main() {
    let runs = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let root = runs.parent().expect("runs/ is inside the workspace").to_path_buf();
    // Paths are hashed relative to the (canonical) workspace root, so the
    // stamp does not depend on where the checkout lies.
    let crates = [root.clone(), root.join("envs"), root.join("experts"), root.join("policies"), runs.clone()];
    let mut all = vec![root.join("Cargo.lock")];
    for c in &crates {
        all.push(c.join("Cargo.toml"));
        println!("cargo:rerun-if-changed={}", c.join("src").display());
        println!("cargo:rerun-if-changed={}", c.join("Cargo.toml").display());
        sources::rust_files(&c.join("src"), &mut all);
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
    println!("cargo:rerun-if-changed={}", root.join("envs/build").display());
    println!("cargo:rustc-env=HYPODAGGER_SOURCES={:016x}", sources::stamp(&root, all));
}
