//! Checkpoints: one file per learner, seed and method, rewritten atomically
//! after every round (aggregated dataset, current and selected model, curve
//! so far), with a checksum; a corrupt or truncated one is bad input.

use super::Method;
use crate::UsageError;
use hypodagger::dagger::{DaggerState, RoundMetrics};
use hypodagger::io::write_atomic;
use hypodagger::{Dataset, Model};
use hypodagger_policies::load_model;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const MAGIC: &[u8] = b"HYPODAGGER-CHECKPOINT 1\n";

#[derive(Serialize, Deserialize)]
struct CkptHeader {
    config_digest: u64,
    learner: String,
    method: Method,
    seed: u64,
    next_round: usize,
    labels_total: usize,
    exhausted: bool,
    curve: Vec<RoundMetrics>,
    fit_seconds: Vec<f64>,
    best_round: Option<usize>,
    data_len: usize,
    model_len: usize,
    best_len: usize,
    checksum: u64,
}

pub(super) use hypodagger::io::fnv1a as fnv;

pub(super) fn ckpt_path(dir: &Path, learner: &str, seed: u64, method: Method) -> PathBuf {
    dir.join("checkpoints").join(learner).join(format!("seed{seed}-{}.ckpt", method.as_str()))
}

pub(super) fn save_ckpt(
    path: &Path,
    digest: u64,
    learner: &str,
    method: Method,
    seed: u64,
    st: &DaggerState,
    fits: &[f64],
) -> anyhow::Result<()> {
    let data = st.data.to_bytes();
    let model = st.model.as_ref().map(|m| m.to_bytes()).transpose()?.unwrap_or_default();
    let best = st.best.as_ref().map(|(_, m)| m.to_bytes()).transpose()?.unwrap_or_default();
    let mut body = Vec::with_capacity(data.len() + model.len() + best.len());
    body.extend_from_slice(&data);
    body.extend_from_slice(&model);
    body.extend_from_slice(&best);
    let h = CkptHeader {
        config_digest: digest,
        learner: learner.into(),
        method,
        seed,
        next_round: st.next_round,
        labels_total: st.labels_total,
        exhausted: st.exhausted,
        curve: st.curve.clone(),
        fit_seconds: fits.to_vec(),
        best_round: st.best.as_ref().map(|b| b.0),
        data_len: data.len(),
        model_len: model.len(),
        best_len: best.len(),
        checksum: fnv(&body),
    };
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(serde_json::to_string(&h)?.as_bytes());
    out.push(b'\n');
    out.extend_from_slice(&body);
    write_atomic(path, &out)?;
    Ok(())
}

pub(super) fn load_ckpt(path: &Path, digest: u64) -> Result<Option<(DaggerState, Vec<f64>)>, UsageError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(UsageError(format!("cannot read checkpoint {}: {e}", path.display()))),
    };
    let bad = |why: &str| {
        UsageError(format!(
            "checkpoint {} is corrupt or truncated ({why}); delete it to redo that run",
            path.display()
        ))
    };
    let rest = bytes.strip_prefix(MAGIC).ok_or_else(|| bad("not a hypodagger checkpoint"))?;
    let nl = rest.iter().position(|&b| b == b'\n').ok_or_else(|| bad("no header"))?;
    let h: CkptHeader = serde_json::from_slice(&rest[..nl]).map_err(|e| bad(&format!("header: {e}")))?;
    let body = &rest[nl + 1..];
    if body.len() != h.data_len + h.model_len + h.best_len || fnv(body) != h.checksum {
        return Err(bad("length or checksum mismatch"));
    }
    if h.config_digest != digest {
        return Err(UsageError(format!("checkpoint {} was written by a different config", path.display())));
    }
    let data = Dataset::from_bytes(&body[..h.data_len]).ok_or_else(|| bad("dataset"))?;
    let load = |b: &[u8]| -> Result<Option<Box<dyn Model>>, UsageError> {
        if b.is_empty() {
            Ok(None)
        } else {
            load_model(b)
                .map(|m| Some(hypodagger_policies::memo::Memoised::wrap(m)))
                .map_err(|e| bad(&format!("model: {e}")))
        }
    };
    let model = load(&body[h.data_len..h.data_len + h.model_len])?;
    let best = load(&body[h.data_len + h.model_len..])?;
    let best = match (h.best_round, best) {
        (Some(r), Some(m)) => Some((r, m)),
        (None, None) => None,
        _ => return Err(bad("selected model")),
    };
    if h.curve.len() != h.next_round || h.fit_seconds.len() != h.next_round {
        return Err(bad("curve length"));
    }
    let st = DaggerState {
        next_round: h.next_round,
        data,
        model,
        best,
        curve: h.curve,
        labels_total: h.labels_total,
        exhausted: h.exhausted,
    };
    Ok(Some((st, h.fit_seconds)))
}

/// The checkpoints in a run folder: for each, the learner, seed, method
/// and the rounds it holds (its header only is read; unreadable ones are
/// left out), sorted.
pub fn checkpointed(dir: &Path) -> Vec<(String, u64, Method, usize)> {
    let mut out = Vec::new();
    let Ok(learners) = std::fs::read_dir(dir.join("checkpoints")) else { return out };
    for l in learners.flatten() {
        let Ok(files) = std::fs::read_dir(l.path()) else { continue };
        for f in files.flatten() {
            let Ok(bytes) = std::fs::read(f.path()) else { continue };
            let Some(rest) = bytes.strip_prefix(MAGIC) else { continue };
            let Some(nl) = rest.iter().position(|&b| b == b'\n') else { continue };
            if let Ok(h) = serde_json::from_slice::<CkptHeader>(&rest[..nl]) {
                out.push((h.learner, h.seed, h.method, h.next_round));
            }
        }
    }
    out.sort_by(|a, b| (&a.0, a.1, a.2.as_str()).cmp(&(&b.0, b.1, b.2.as_str())));
    out
}
