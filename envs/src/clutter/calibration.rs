//! How far the target detector can be trusted, measured offline.
//!
//! The classifier names clusters; some it names the target are something
//! else (a flat fragment of a box, the soap). On held-out scenes from their
//! own seed stream (`belief.calibration_seed`, the target allowed in view)
//! every target candidate perception reports ([`Percept::candidates`]) is
//! checked against the simulator's segmentation, which only this
//! measurement reads: was most of the cluster the target? Binned by the
//! classifier's score, this gives `P(the candidate is the target | score)`,
//! the observation model the env's belief uses to decide when it is
//! confident enough to declare ([`BeliefConfig::confidence`]). Heaps are
//! measured until `belief.calibration_candidates` candidates are seen (or
//! `belief.calibration_scenes` heaps), and the bins split the candidates'
//! scores at quantiles, so that each bin holds as many (at least 50 at the
//! defaults).
//!
//! Measured once per config and build of the env's code
//! ([`super::vision::CODE`]) and cached beside the classifier
//! ([`super::vision::cache_dir`], `calibration-KEY.json`, written
//! atomically; an unreadable file is remeasured with a warning).
//!
//! [`Percept::candidates`]: super::perception::Percept::candidates
//! [`BeliefConfig::confidence`]: super::belief::BeliefConfig::confidence

use super::env::{Clutter, ClutterConfig};
use super::perception::{Classify, Percept};
use super::vision::CacheEvent;
use hypodagger::seed::derive;
use hypodagger::{Env, EnvError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// Score bins of the calibration.
pub const BINS: usize = 5;

/// One score bin `[lo, hi)`: target candidates seen, and how many were the target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScoreBin {
    pub lo: f32,
    pub hi: f32,
    pub answers: usize,
    pub correct: usize,
}

/// The measured precision of target candidates by score.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub scenes: usize,
    pub bins: Vec<ScoreBin>,
}

impl Calibration {
    /// No data: every candidate is the target with probability 1/2.
    pub fn uninformed() -> Calibration {
        Calibration {
            scenes: 0,
            bins: (0..BINS)
                .map(|b| ScoreBin {
                    lo: b as f32 / BINS as f32,
                    hi: (b + 1) as f32 / BINS as f32,
                    answers: 0,
                    correct: 0,
                })
                .collect(),
        }
    }

    /// The bin `score` falls in: the last whose `lo` it reaches.
    fn bin_of(&self, score: f32) -> usize {
        self.bins.iter().rposition(|b| score >= b.lo).unwrap_or(0)
    }

    /// Bins of `seen` (score, was the target): at the quantiles of the
    /// scores, [`BINS`] bins of (nearly) equal counts, cut halfway between
    /// neighbouring scores (equal scores stay in one bin), the first from 0,
    /// the last to 1; fewer than [`BINS`] candidates keep the equal-width
    /// bins of [`Calibration::uninformed`].
    pub fn from_candidates(scenes: usize, mut seen: Vec<(f32, bool)>) -> Calibration {
        let mut c = Calibration::uninformed();
        c.scenes = scenes;
        seen.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        if seen.len() >= BINS {
            let mut edges = vec![0.0f32];
            for k in 1..BINS {
                let i = k * seen.len() / BINS;
                edges.push((seen[i - 1].0 + seen[i].0) / 2.0);
            }
            edges.push(1.0);
            edges.dedup();
            c.bins =
                edges.windows(2).map(|w| ScoreBin { lo: w[0], hi: w[1], answers: 0, correct: 0 }).collect();
        }
        for (score, right) in seen {
            let b = c.bin_of(score);
            c.bins[b].answers += 1;
            c.bins[b].correct += usize::from(right);
        }
        c
    }

    /// The precision of all candidates together, `(correct + 1) / (answers +
    /// 2)` over every bin (1/2 without data).
    pub fn pooled(&self) -> f32 {
        let (c, n) = self.bins.iter().fold((0, 0), |(c, n), b| (c + b.correct, n + b.answers));
        (c as f32 + 1.0) / (n as f32 + 2.0)
    }

    /// `P(target | a candidate with this score)`: its bin's `(correct + 2 p) /
    /// (answers + 2)`, shrunk towards the pooled precision `p` by two
    /// pseudo-candidates (a Beta prior centred on `p`): a bin with no data
    /// says `p`, not 1/2, so a rare score is not declared on no evidence.
    pub fn precision(&self, score: f32) -> f32 {
        let b = &self.bins[self.bin_of(score)];
        (b.correct as f32 + 2.0 * self.pooled()) / (b.answers as f32 + 2.0)
    }

    /// Every target candidate of `p` with its precision, surest first.
    pub fn weighted(&self, p: &Percept) -> Vec<(usize, f32)> {
        p.candidates.iter().map(|&d| (d, self.precision(p.detections[d].score))).collect()
    }

    /// The candidate perception is confident enough to declare: the surest
    /// one, if its precision reaches `threshold`.
    pub fn declared(&self, p: &Percept, threshold: f32) -> Option<usize> {
        let t = p.target?;
        (self.precision(p.detections[t].score) >= threshold).then_some(t)
    }

    /// Measure on scenes of `env` (its config should let the target show:
    /// `scene.require_hidden = false`), drawn from `seed`, until `candidates`
    /// target candidates are seen or `scenes` scenes.
    pub fn measure(
        env: &mut Clutter,
        candidates: usize,
        scenes: usize,
        seed: u64,
    ) -> Result<Calibration, EnvError> {
        let mut seen: Vec<(f32, bool)> = Vec::new();
        let mut measured = 0;
        for i in 0..scenes as u64 {
            if seen.len() >= candidates {
                break;
            }
            measured += 1;
            env.try_reset_with(
                derive(seed, "calibration-placement", i),
                derive(seed, "calibration-layout", i),
            )?;
            let (s, t) = (env.state(), env.truth());
            let mut votes: Vec<BTreeMap<i32, usize>> = vec![BTreeMap::new(); s.percept.detections.len()];
            for (p, &cl) in s.percept.points.iter().zip(&s.percept.cluster_of) {
                if cl != usize::MAX {
                    *votes[cl].entry(t.hit[p.pixel]).or_insert(0) += 1;
                }
            }
            for &d in &s.percept.candidates {
                let owner =
                    votes[d].iter().max_by_key(|&(o, n)| (*n, std::cmp::Reverse(*o))).map(|(o, _)| *o);
                seen.push((s.percept.detections[d].score, owner == Some(t.snapshot.target as i32)));
            }
        }
        Ok(Calibration::from_candidates(measured, seen))
    }

    /// The calibration of `cfg` with `classifier`: from this process's
    /// memory, else from `dir`, else measured (on an env of `cfg` whose
    /// target may show) and written there atomically.
    pub fn cached(
        dir: &Path,
        cfg: &ClutterConfig,
        classifier: Arc<dyn Classify>,
    ) -> Result<(Arc<Calibration>, CacheEvent), EnvError> {
        static MEMORY: Mutex<Vec<(u64, Arc<Calibration>)>> = Mutex::new(Vec::new());
        let mut c = cfg.clone();
        c.scene.require_hidden = false;
        // Perception on the heap as it settled: a declaration at the reset
        // retrieves nothing (a retrieval would change the scene measured).
        c.success = super::env::Success::Declare;
        // What does not change the scenes or perception does not change the key.
        c.belief.confidence = 0.0;
        // One observation per scene: the belief's memory never acts.
        c.belief.memory = false;
        c.belief.drift = 0.0;
        c.max_actions = 1;
        c.robot = Default::default();
        // ICP moves candidates' poses, never which clusters are candidates.
        c.perception.icp = Default::default();
        let key = hypodagger::io::fnv1a(
            format!("calibration v2 {} {} {c:?}", super::vision::CODE, super::objects::SHAPES).as_bytes(),
        );
        let mut mem = MEMORY.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((_, v)) = mem.iter().find(|(k, _)| *k == key) {
            return Ok((v.clone(), CacheEvent::Memory));
        }
        let path = dir.join(format!("calibration-{key:016x}.json"));
        let read = std::fs::read(&path);
        let stamped =
            |b: &Vec<u8>| serde_json::from_slice::<Stamped>(b).ok().filter(|s| s.code == super::vision::CODE);
        let (calib, event) = match read.as_ref().map(stamped) {
            Ok(Some(Stamped { calibration: v, .. })) if !v.bins.is_empty() && v.bins.len() <= BINS => {
                (v, CacheEvent::Loaded(path))
            }
            other => {
                let mut env =
                    Clutter::with_parts(c.clone(), classifier, Arc::new(Calibration::uninformed()))?;
                let b = &c.belief;
                let v = Calibration::measure(
                    &mut env,
                    b.calibration_candidates,
                    b.calibration_scenes,
                    b.calibration_seed,
                )?;
                let _ = std::fs::create_dir_all(dir);
                let file = Stamped { code: super::vision::CODE.to_string(), calibration: v };
                let text = serde_json::to_vec_pretty(&file).expect("a calibration serialises");
                let v = file.calibration;
                let event = match other {
                    Err(_) => CacheEvent::Built(path.clone()),
                    Ok(_) => CacheEvent::Rebuilt(path.clone(), "unreadable calibration".into()),
                };
                if let Err(e) = hypodagger::io::write_atomic(&path, &text) {
                    eprintln!("warning: could not write the calibration cache {}: {e}", path.display());
                }
                (v, event)
            }
        };
        let calib = Arc::new(calib);
        mem.push((key, calib.clone()));
        Ok((calib, event))
    }
}

/// A calibration cache file: the code that wrote it ([`super::vision::CODE`];
/// what `hypodagger vision --cache` reads) and the calibration.
#[derive(Serialize, Deserialize)]
pub struct Stamped {
    pub code: String,
    pub calibration: Calibration,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precision_follows_the_counts_shrunk_to_the_pooled_rate() {
        let mut c = Calibration::uninformed();
        assert_eq!(c.precision(0.3), 0.5);
        let (hi, mid) = (c.bin_of(0.9), c.bin_of(0.5));
        c.bins[hi].answers = 8;
        c.bins[hi].correct = 8;
        c.bins[mid].answers = 10;
        c.bins[mid].correct = 0;
        // Pooled: (8 + 1) / (18 + 2) = 0.45.
        assert!((c.pooled() - 0.45).abs() < 1e-6);
        assert!((c.precision(0.95) - (8.0 + 0.9) / 10.0).abs() < 1e-6);
        assert!((c.precision(0.5) - 0.9 / 12.0).abs() < 1e-6);
        assert!((c.precision(0.1) - 0.45).abs() < 1e-6, "a bin without data says the pooled rate");
        assert_eq!(c.bin_of(1.0), BINS - 1);
        assert_eq!(c.bin_of(-1.0), 0);
    }

    /// Quantile bins hold equal shares of the candidates, cover [0, 1] and
    /// put every candidate in the bin its score falls in.
    #[test]
    fn quantile_bins_split_the_candidates_evenly() {
        let seen: Vec<(f32, bool)> = (0..103).map(|i| ((i as f32 * 0.37).fract(), i % 3 == 0)).collect();
        let c = Calibration::from_candidates(40, seen.clone());
        assert_eq!(c.bins.len(), BINS);
        assert_eq!((c.bins[0].lo, c.bins[BINS - 1].hi), (0.0, 1.0));
        assert!(c.bins.windows(2).all(|w| w[0].hi == w[1].lo && w[0].lo < w[0].hi));
        let n: Vec<usize> = c.bins.iter().map(|b| b.answers).collect();
        assert_eq!(n.iter().sum::<usize>(), 103);
        assert!(n.iter().all(|&k| k == 103 / BINS || k == 103 / BINS + 1), "{n:?}");
        assert_eq!(c.bins.iter().map(|b| b.correct).sum::<usize>(), seen.iter().filter(|s| s.1).count());
        for &(s, _) in &seen {
            let b = &c.bins[c.bin_of(s)];
            assert!(s >= b.lo && (s < b.hi || b.hi == 1.0), "{s} in {b:?}");
        }
        // Too few to split: the equal-width bins.
        let few = Calibration::from_candidates(3, vec![(0.9, true), (0.1, false)]);
        assert_eq!(few.bins.len(), BINS);
        assert_eq!((few.bins[few.bin_of(0.9)].correct, few.bins[few.bin_of(0.1)].answers), (1, 1));
    }
}
