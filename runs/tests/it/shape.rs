//! The crate's shape, read from its sources: the modules of `runs/src` and
//! the `crate::…` (and `super::…`) paths between them form no cycle, the
//! engines (`engine/`) name no env (nor the env crates), and the sweep and
//! report engines reach envs through the registry only.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Module path (`engine::dagger::config`) of every source file.
fn modules() -> BTreeMap<String, PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    walk(&root, &mut files);
    files
        .into_iter()
        .map(|p| {
            let rel = p.strip_prefix(&root).unwrap().with_extension("");
            let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
            if parts.last().is_some_and(|l| l == "mod") {
                parts.pop();
            }
            (parts.join("::"), p)
        })
        .collect()
}

/// The code of a file without its comments (doc links are not imports) and
/// without its unit tests (the `#[cfg(test)]` module at its end).
fn code(text: &str) -> String {
    let text = text.split("\n#[cfg(test)]").next().unwrap();
    text.lines().map(|l| l.split("//").next().unwrap()).collect::<Vec<_>>().join("\n")
}

/// The modules a file names: the longest module prefix of each `crate::`
/// path (groups `crate::{a, b}` included) and of each `super::` path.
fn edges(m: &str, text: &str, mods: &BTreeMap<String, PathBuf>) -> BTreeSet<String> {
    let resolve = |segs: &[&str]| -> Option<String> {
        (1..=segs.len()).rev().map(|i| segs[..i].join("::")).find(|c| mods.contains_key(c))
    };
    let ident = |c: char| c.is_alphanumeric() || c == '_' || c == ':';
    let mut out = BTreeSet::new();
    // `super::` is the parent module of `m`, whatever file it lives in.
    let parent: Vec<&str> =
        m.split("::").collect::<Vec<_>>().split_last().map_or(Vec::new(), |(_, p)| p.to_vec());
    for (prefix, base) in [("crate::", Vec::new()), ("super::", parent)] {
        for (i, _) in text.match_indices(prefix) {
            let before = text[..i].chars().next_back();
            let rest = &text[i + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let tails: Vec<String> = if let Some(group) = rest.strip_prefix('{') {
                group[..group.find('}').unwrap_or(group.len())]
                    .split(',')
                    .map(|s| s.trim().to_string())
                    .collect()
            } else {
                vec![rest[..rest.find(|c: char| !ident(c)).unwrap_or(rest.len())].to_string()]
            };
            for t in tails {
                let mut segs: Vec<&str> = base.clone();
                let mut t = t.as_str();
                while let Some(up) = t.strip_prefix("super::") {
                    segs.pop();
                    t = up;
                }
                segs.extend(t.split("::").filter(|s| !s.is_empty() && *s != "self"));
                if let Some(to) = resolve(&segs) {
                    if to != m && !to.is_empty() {
                        out.insert(to);
                    }
                }
            }
        }
    }
    out
}

fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let mods = modules();
    mods.iter()
        .map(|(m, p)| (m.clone(), edges(m, &code(&std::fs::read_to_string(p).unwrap()), &mods)))
        .collect()
}

/// A cycle of `g`, if there is one (depth-first search).
fn cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        v: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(v.to_string(), 1);
        stack.push(v.to_string());
        for w in g.get(v).into_iter().flatten() {
            match state.get(w.as_str()).copied().unwrap_or(0) {
                1 => {
                    let i = stack.iter().position(|x| x == w).unwrap();
                    return Some(stack[i..].to_vec());
                }
                0 => {
                    if let Some(c) = visit(w, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(v.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for v in g.keys() {
        if state.get(v.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(v, g, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn the_module_graph_has_no_cycle() {
    let g = graph();
    assert!(g.len() > 20, "read {} modules", g.len());
    assert!(g["cli"].contains("envs") && g["engine::table"].contains("engine::agents"), "{g:?}");
    assert_eq!(cycle(&g), None, "an import cycle");
}

#[test]
fn engines_name_no_env_and_sweeps_reach_envs_through_the_registry() {
    let g = graph();
    let mods = modules();
    for (m, to) in &g {
        if m.starts_with("engine") {
            let out: Vec<&String> = to.iter().filter(|t| !t.starts_with("engine")).collect();
            assert!(out.is_empty(), "{m} imports {out:?}: an engine imports engines only");
            // Nor the env crates: an engine meets an env through the core traits.
            let text = code(&std::fs::read_to_string(&mods[m]).unwrap());
            for krate in ["hypodagger_envs", "hypodagger_experts"] {
                assert!(!text.contains(krate), "{m} names {krate}: an engine knows no env");
            }
        }
        if m.starts_with("sweep") || m.starts_with("report") {
            let env: Vec<&String> = to.iter().filter(|t| t.starts_with("envs::")).collect();
            assert!(env.is_empty(), "{m} imports {env:?}: sweeps look envs up in the registry");
        }
    }
}

#[test]
fn the_reader_finds_cycles() {
    let g = |pairs: &[(&str, &str)]| -> BTreeMap<String, BTreeSet<String>> {
        let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in pairs {
            g.entry(a.to_string()).or_default().insert(b.to_string());
            g.entry(b.to_string()).or_default();
        }
        g
    };
    assert_eq!(cycle(&g(&[("a", "b"), ("b", "c")])), None);
    assert_eq!(cycle(&g(&[("a", "b"), ("b", "c"), ("c", "a")])).map(|c| c.len()), Some(3));
    let mods: BTreeMap<String, PathBuf> =
        ["x", "x::y", "z"].iter().map(|m| (m.to_string(), PathBuf::from(format!("{m}.rs")))).collect();
    let e = edges("x::y", "use crate::{z, x::y::Q};\nlet a = super::super::z::f();", &mods);
    assert_eq!(e, ["z".to_string()].into_iter().collect());
}
