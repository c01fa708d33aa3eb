//! Stamps the env crate with the code its on-disk caches are computed by
//! (`HYPODAGGER_ENV_SOURCES`): the `src/` trees of this crate and the core
//! crate, the object models it embeds (`assets/`) and `Cargo.lock` (the
//! physics' version). The classifier's and the calibration's cache keys name
//! it, so a cache that another build of this code wrote is never read as
//! this one's: it is built again beside it.

#[path = "build/sources.rs"]
mod sources;

use std::path::PathBuf;

fn main() {
    let envs = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let root = envs.parent().expect("envs/ is inside the workspace").to_path_buf();
    let mut all = vec![root.join("Cargo.lock"), envs.join("assets/objects.toml")];
    for c in [&root, &envs] {
        println!("cargo:rerun-if-changed={}", c.join("src").display());
        sources::rust_files(&c.join("src"), &mut all);
    }
    println!("cargo:rerun-if-changed={}", root.join("Cargo.lock").display());
    println!("cargo:rerun-if-changed={}", envs.join("assets").display());
    println!("cargo:rerun-if-changed={}", envs.join("build").display());
    println!("cargo:rustc-env=HYPODAGGER_ENV_SOURCES={:016x}", sources::stamp(&root, all));
}
