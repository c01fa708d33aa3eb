//! A fitted model whose scores are memoised by the exact input row.
//!
//! BE scores every unopened cell at every step, and the inverse-distance
//! templates take few distinct values (distances are square roots of
//! integers), so the same rows come back step after step and episode after
//! episode. [`Memoised`] keeps each row's scores the first time the model
//! computes them; a hit returns the very same `f64`s, so decisions are
//! exactly those of the bare model. Only for models whose batch scores equal
//! their row scores (the SVMs, the linear models, kernel ridge): a net's
//! batched forward pass may round differently from a single row's, so
//! [`Memoised::fits`] says which models to wrap.

use hypodagger::Model;
use std::collections::HashMap;
use std::hash::BuildHasherDefault;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Rows hashed by their bits with [`hypodagger::io::FxHasher`] (SipHash over
/// 9 words per candidate cell was most of BE's lookup).
type Cache = HashMap<Box<[u64]>, Box<[f64]>, BuildHasherDefault<RowHasher>>;
type RowHasher = hypodagger::io::FxHasher;

/// A model and the scores it computed, by row.
pub struct Memoised {
    inner: Box<dyn Model>,
    cache: Mutex<Cache>,
    /// The most rows kept; the cache is emptied when it is full.
    cap: usize,
    misses: AtomicUsize,
}

impl Memoised {
    /// The default bound on the rows kept (about 150 bytes each for a 3 x 3 template).
    pub const CAP: usize = 200_000;

    pub fn new(inner: Box<dyn Model>) -> Memoised {
        Memoised { inner, cache: Mutex::new(Cache::default()), cap: Self::CAP, misses: AtomicUsize::new(0) }
    }

    /// Whether memoising `m` keeps its scores exact (its rows are scored
    /// independently of the batch they come in).
    pub fn fits(m: &dyn Model) -> bool {
        let a = m.as_any();
        a.is::<crate::SvmModel>()
            || a.is::<crate::linear::LinearModel>()
            || a.is::<crate::csoaa::KernelRidgeModel>()
    }

    /// `m` memoised where that is exact ([`Memoised::fits`]), else `m` itself.
    pub fn wrap(m: Box<dyn Model>) -> Box<dyn Model> {
        if Self::fits(m.as_ref()) {
            Box::new(Memoised::new(m))
        } else {
            m
        }
    }

    /// The bare model.
    pub fn inner(&self) -> &dyn Model {
        self.inner.as_ref()
    }

    /// Rows the model itself has scored so far (cache misses).
    pub fn misses(&self) -> usize {
        self.misses.load(Ordering::Relaxed)
    }

    /// The row's bits, into a reused buffer (a lookup allocates nothing).
    fn key_into(x: &[f64], buf: &mut Vec<u64>) {
        buf.clear();
        buf.extend(x.iter().map(|v| v.to_bits()));
    }

    fn store(&self, cache: &mut Cache, key: Box<[u64]>, scores: &[f64]) {
        if cache.len() >= self.cap {
            cache.clear();
        }
        cache.insert(key, scores.into());
    }
}

impl Model for Memoised {
    fn describe(&self) -> String {
        self.inner.describe()
    }
    fn n_classes(&self) -> usize {
        self.inner.n_classes()
    }
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn scores(&self, x: &[f64], out: &mut [f64]) {
        let mut key = Vec::with_capacity(x.len());
        Self::key_into(x, &mut key);
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(s) = cache.get(key.as_slice()) {
            out.copy_from_slice(s);
            return;
        }
        self.inner.scores(x, out);
        self.misses.fetch_add(1, Ordering::Relaxed);
        self.store(&mut cache, key.into_boxed_slice(), out);
    }
    fn scores_batch(&self, xs: &[f64], n: usize, out: &mut [f64]) {
        let (d, k) = (self.dim(), self.n_classes());
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        // Rows not in the cache, each distinct one once: (its key, the rows it fills).
        let mut pending: HashMap<Box<[u64]>, usize, BuildHasherDefault<RowHasher>> = HashMap::default();
        let mut fills: Vec<(usize, usize)> = Vec::new();
        let mut rows: Vec<f64> = Vec::new();
        let mut key = Vec::with_capacity(d);
        for i in 0..n {
            let x = &xs[i * d..(i + 1) * d];
            Self::key_into(x, &mut key);
            if let Some(s) = cache.get(key.as_slice()) {
                out[i * k..(i + 1) * k].copy_from_slice(s);
                continue;
            }
            let j = match pending.get(key.as_slice()) {
                Some(&j) => j,
                None => {
                    let j = pending.len();
                    rows.extend_from_slice(x);
                    pending.insert(key.as_slice().into(), j);
                    j
                }
            };
            fills.push((i, j));
        }
        if pending.is_empty() {
            return;
        }
        let m = pending.len();
        let mut scores = vec![0.0; m * k];
        self.inner.scores_batch(&rows, m, &mut scores);
        self.misses.fetch_add(m, Ordering::Relaxed);
        for &(i, j) in &fills {
            out[i * k..(i + 1) * k].copy_from_slice(&scores[j * k..(j + 1) * k]);
        }
        for (key, j) in pending {
            self.store(&mut cache, key, &scores[j * k..(j + 1) * k]);
        }
    }
    fn probabilities(&self, x: &[f64], out: &mut [f64]) {
        self.inner.probabilities(x, out);
    }
    fn to_bytes(&self) -> Result<Vec<u8>, hypodagger::LearnError> {
        self.inner.to_bytes()
    }
    fn file_extension(&self) -> &'static str {
        self.inner.file_extension()
    }
    fn clone_box(&self) -> Box<dyn Model> {
        Box::new(Memoised::new(self.inner.clone_box()))
    }
    fn unconverged(&self) -> Vec<String> {
        self.inner.unconverged()
    }
    /// The inner model's: downcasts see through the memo.
    fn as_any(&self) -> &dyn std::any::Any {
        self.inner.as_any()
    }
}

/// A learner whose fitted models are [`Memoised`] where that is exact: what
/// the DAgger loop fits through, so its evaluations score each distinct row
/// once per round's model. Warm starts see the bare model (`as_any`).
pub struct MemoLearner(pub Box<dyn hypodagger::Learner>);

impl hypodagger::Learner for MemoLearner {
    fn describe(&self) -> String {
        self.0.describe()
    }
    fn validate(&self) -> Result<(), hypodagger::LearnError> {
        self.0.validate()
    }
    fn fit(&self, data: &hypodagger::Dataset, seed: u64) -> Result<Box<dyn Model>, hypodagger::LearnError> {
        self.0.fit(data, seed).map(Memoised::wrap)
    }
    fn fit_from(
        &self,
        data: &hypodagger::Dataset,
        seed: u64,
        previous: Option<&dyn Model>,
    ) -> Result<Box<dyn Model>, hypodagger::LearnError> {
        self.0.fit_from(data, seed, previous).map(Memoised::wrap)
    }
    fn supports_warm_start(&self) -> bool {
        self.0.supports_warm_start()
    }
    fn wants_costs(&self) -> bool {
        self.0.wants_costs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{SvmConfig, SvmLearner};
    use hypodagger::{Dataset, Learner};
    use proptest::prelude::*;

    fn model() -> Box<dyn Model> {
        let mut d = Dataset::new(3, 2);
        for i in 0..20 {
            let x = [(i % 4) as f64 / 3.0, (i % 3) as f64 / 2.0, (i % 5) as f64 / 4.0];
            d.push(&x, usize::from(x[0] + x[1] > 0.8));
        }
        SvmLearner::new(SvmConfig::default()).fit(&d, 1).unwrap()
    }

    proptest! {
        /// Memoised scores are the model's, bit for bit, one row or a batch
        /// at a time, however the rows repeat; repeated rows are scored once.
        #[test]
        fn memoised_scores_are_the_models(picks in proptest::collection::vec(0usize..7, 1..50)) {
            let bare = model();
            let memo = Memoised::new(bare.clone_box());
            let rows: Vec<[f64; 3]> = picks.iter().map(|&p| [p as f64 / 6.0, 0.25, (p % 3) as f64]).collect();
            let xs: Vec<f64> = rows.iter().flatten().copied().collect();
            let n = rows.len();
            let (mut a, mut b) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
            bare.scores_batch(&xs, n, &mut a);
            memo.scores_batch(&xs[..(n / 2) * 3], n / 2, &mut b[..(n / 2) * 2]);
            memo.scores_batch(&xs, n, &mut b);
            prop_assert_eq!(&a, &b);
            for (i, r) in rows.iter().enumerate() {
                let mut s = [0.0; 2];
                memo.scores(r, &mut s);
                prop_assert_eq!(&s[..], &a[2 * i..2 * i + 2]);
            }
            let mut distinct = picks.clone();
            distinct.sort_unstable();
            distinct.dedup();
            prop_assert_eq!(memo.misses(), distinct.len());
        }
    }

    #[test]
    fn it_saves_and_downcasts_as_the_bare_model() {
        let bare = model();
        let memo = Memoised::wrap(bare.clone_box());
        assert_eq!(memo.to_bytes().unwrap(), bare.to_bytes().unwrap());
        assert!(memo.as_any().is::<crate::SvmModel>());
        assert!(Memoised::fits(bare.as_ref()));
    }
}
