//! Small neural nets with candle: an MLP over a local template and a CNN over
//! a larger multi-channel window, both trained with AdamW on the
//! cross-entropy of the (merged, weighted) samples.
//!
//! Candle's CPU random number generator cannot be seeded, so every weight is
//! initialised from the project's own seeded RNG (PyTorch's default uniform
//! `±1/sqrt(fan_in)`), and mini-batches are shuffled by it too: the same seed
//! gives the same model. Small nets train faster on one thread; the
//! `hypodagger` binary runs candle single-threaded (`RAYON_NUM_THREADS=1`)
//! and parallelises over runs instead.
//!
//! Models save to safetensors, with the architecture in the metadata.

use crate::svm::Compressed;
use candle_core::{DType, Device, Tensor, Var, D};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use hypodagger::{Dataset, LearnError, Learner, Model};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

fn ce(e: candle_core::Error) -> LearnError {
    LearnError::Format(format!("candle: {e}"))
}

/// Training settings shared by both nets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig { epochs: 40, batch_size: 64, learning_rate: 3e-3, weight_decay: 1e-4 }
    }
}

/// The architecture of a net (what its safetensors metadata records).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Arch {
    /// Fully connected layers with ReLU between them.
    Mlp { dim: usize, hidden: Vec<usize>, classes: usize },
    /// 3 x 3 convolutions (padding 1, ReLU) over a `channels x size x size`
    /// window, then one hidden fully connected layer.
    Cnn { channels: usize, size: usize, conv: Vec<usize>, hidden: usize, classes: usize },
}

impl Arch {
    pub fn dim(&self) -> usize {
        match self {
            Arch::Mlp { dim, .. } => *dim,
            Arch::Cnn { channels, size, .. } => channels * size * size,
        }
    }
    pub fn classes(&self) -> usize {
        match self {
            Arch::Mlp { classes, .. } | Arch::Cnn { classes, .. } => *classes,
        }
    }

    /// A short description, e.g. `mlp[64, 64]`.
    pub fn describe(&self) -> String {
        match self {
            Arch::Mlp { hidden, .. } => format!("mlp{hidden:?}"),
            Arch::Cnn { channels, size, conv, hidden, .. } => {
                format!("cnn({channels}x{size}x{size}, conv {conv:?}, fc {hidden})")
            }
        }
    }

    /// Parameter names and shapes, in order, with their fan-in.
    fn shapes(&self) -> Vec<(String, Vec<usize>, usize)> {
        let mut v = Vec::new();
        match self {
            Arch::Mlp { dim, hidden, classes } => {
                let mut fan = *dim;
                for (i, &h) in hidden.iter().chain(std::iter::once(classes)).enumerate() {
                    v.push((format!("fc{i}.weight"), vec![h, fan], fan));
                    v.push((format!("fc{i}.bias"), vec![h], fan));
                    fan = h;
                }
            }
            Arch::Cnn { channels, size, conv, hidden, classes } => {
                let mut c_in = *channels;
                for (i, &c) in conv.iter().enumerate() {
                    v.push((format!("conv{i}.weight"), vec![c, c_in, 3, 3], c_in * 9));
                    v.push((format!("conv{i}.bias"), vec![c], c_in * 9));
                    c_in = c;
                }
                let flat = c_in * size * size;
                v.push(("fc0.weight".into(), vec![*hidden, flat], flat));
                v.push(("fc0.bias".into(), vec![*hidden], flat));
                v.push(("fc1.weight".into(), vec![*classes, *hidden], *hidden));
                v.push(("fc1.bias".into(), vec![*classes], *hidden));
            }
        }
        v
    }

    /// Logits of a `(n, dim)` batch.
    fn forward(&self, p: &[Tensor], x: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            Arch::Mlp { .. } => {
                let mut h = x.clone();
                let layers = p.len() / 2;
                for l in 0..layers {
                    h = h.matmul(&p[2 * l].t()?)?.broadcast_add(&p[2 * l + 1])?;
                    if l + 1 < layers {
                        h = h.relu()?;
                    }
                }
                Ok(h)
            }
            Arch::Cnn { channels, size, conv, .. } => {
                let n = x.dim(0)?;
                let mut h = x.reshape((n, *channels, *size, *size))?;
                for l in 0..conv.len() {
                    let b = p[2 * l + 1].reshape((1, conv[l], 1, 1))?;
                    h = h.conv2d(&p[2 * l], 1, 1, 1, 1)?.broadcast_add(&b)?.relu()?;
                }
                let k = 2 * conv.len();
                let h = h.flatten_from(1)?;
                let h = h.matmul(&p[k].t()?)?.broadcast_add(&p[k + 1])?.relu()?;
                h.matmul(&p[k + 2].t()?)?.broadcast_add(&p[k + 3])
            }
        }
    }
}

/// A fitted net.
#[derive(Debug)]
pub struct NetModel {
    pub arch: Arch,
    params: Vec<Tensor>,
    describe: String,
}

impl NetModel {
    /// Load a model saved by [`Model::to_bytes`].
    pub fn from_safetensors(bytes: &[u8]) -> Result<NetModel, LearnError> {
        let (_, meta) =
            safetensors::SafeTensors::read_metadata(bytes).map_err(|e| LearnError::Format(e.to_string()))?;
        let info = meta
            .metadata()
            .as_ref()
            .ok_or_else(|| LearnError::Format("safetensors without metadata".into()))?;
        let arch: Arch = serde_json::from_str(info.get("arch").map_or("", String::as_str))
            .map_err(|e| LearnError::Format(format!("arch metadata: {e}")))?;
        // Files from before the description was derived also carry it.
        let describe = info.get("describe").cloned().unwrap_or_else(|| arch.describe());
        let map = candle_core::safetensors::load_buffer(bytes, &Device::Cpu).map_err(ce)?;
        let mut params = Vec::new();
        for (name, shape, _) in arch.shapes() {
            let t = map.get(&name).ok_or_else(|| LearnError::Format(format!("missing tensor {name}")))?;
            if t.dims() != shape.as_slice() {
                return Err(LearnError::Format(format!(
                    "tensor {name}: shape {:?}, expected {shape:?}",
                    t.dims()
                )));
            }
            params.push(t.clone());
        }
        Ok(NetModel { arch, params, describe })
    }

    fn logits(&self, xs: &[f64], n: usize) -> candle_core::Result<Vec<f32>> {
        let x: Vec<f32> = xs.iter().map(|&v| v as f32).collect();
        let x = Tensor::from_vec(x, (n, self.arch.dim()), &Device::Cpu)?;
        self.arch.forward(&self.params, &x)?.flatten_all()?.to_vec1::<f32>()
    }

    /// The flat parameters (for tests and warm starts).
    pub fn parameters(&self) -> candle_core::Result<Vec<Vec<f32>>> {
        self.params.iter().map(|t| t.flatten_all()?.to_vec1::<f32>()).collect()
    }
}

impl Model for NetModel {
    fn describe(&self) -> String {
        self.describe.clone()
    }
    fn n_classes(&self) -> usize {
        self.arch.classes()
    }
    fn dim(&self) -> usize {
        self.arch.dim()
    }
    fn scores(&self, x: &[f64], out: &mut [f64]) {
        self.scores_batch(x, 1, out);
    }
    fn scores_batch(&self, xs: &[f64], n: usize, out: &mut [f64]) {
        let l = self.logits(xs, n).expect("a forward pass of a well-formed net");
        for (o, v) in out.iter_mut().zip(l) {
            *o = f64::from(v);
        }
    }
    fn probabilities(&self, x: &[f64], out: &mut [f64]) {
        self.scores(x, out);
        crate::linear::softmax(out);
    }
    fn to_bytes(&self) -> Result<Vec<u8>, LearnError> {
        let names: Vec<String> = self.arch.shapes().into_iter().map(|s| s.0).collect();
        // One metadata entry: safetensors writes its metadata map in hash
        // order, so a second key would make the bytes differ run to run.
        let meta =
            HashMap::from([("arch".to_string(), serde_json::to_string(&self.arch).expect("serialisable"))]);
        safetensors::serialize(names.iter().zip(self.params.iter()), Some(meta))
            .map_err(|e| LearnError::Format(e.to_string()))
    }
    fn file_extension(&self) -> &'static str {
        "safetensors"
    }
    fn clone_box(&self) -> Box<dyn Model> {
        Box::new(NetModel {
            arch: self.arch.clone(),
            params: self.params.clone(),
            describe: self.describe.clone(),
        })
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

/// A learner for either net.
#[derive(Clone, Debug, PartialEq)]
pub struct NetLearner {
    /// The architecture; `dim` and `classes` are taken from the data.
    pub arch: Arch,
    pub train: TrainConfig,
}

impl NetLearner {
    /// Check the architecture and the training settings; the message names
    /// the field (`mlp.FIELD` or `cnn.FIELD`).
    pub fn check(&self) -> Result<(), LearnError> {
        use hypodagger::check::{self, limits};
        let (p, widths): (&str, Vec<(&str, usize)>) = match &self.arch {
            Arch::Mlp { hidden, .. } => ("mlp", hidden.iter().map(|&h| ("hidden", h)).collect()),
            Arch::Cnn { conv, hidden, .. } => {
                ("cnn", conv.iter().map(|&c| ("conv", c)).chain([("hidden", *hidden)]).collect())
            }
        };
        let layers = widths.len();
        check::count(&format!("{p}: layers"), layers, 0, limits::LAYERS)?;
        for (what, w) in widths {
            check::count(&format!("{p}.{what} entry"), w, 1, limits::UNITS)?;
        }
        let t = &self.train;
        check::count(&format!("{p}.epochs"), t.epochs, 1, limits::ITERATIONS)?;
        check::count(&format!("{p}.batch_size"), t.batch_size, 1, 1 << 20)?;
        check::positive(&format!("{p}.learning_rate"), t.learning_rate)?;
        check::non_negative(&format!("{p}.weight_decay"), t.weight_decay)?;
        Ok(())
    }

    fn arch_for(&self, data: &Dataset) -> Result<Arch, LearnError> {
        let mut a = self.arch.clone();
        match &mut a {
            Arch::Mlp { dim, classes, .. } => {
                *dim = data.dim();
                *classes = data.n_classes();
            }
            Arch::Cnn { channels, size, classes, .. } => {
                if *channels * *size * *size != data.dim() {
                    return Err(LearnError::HyperParameter(format!(
                        "cnn window {} x {}² = {}: must equal the feature length {} (features.size² x channels)",
                        channels,
                        size,
                        *channels * *size * *size,
                        data.dim()
                    )));
                }
                *classes = data.n_classes();
            }
        }
        Ok(a)
    }

    pub fn fit_net(
        &self,
        data: &Dataset,
        seed: u64,
        init: Option<&NetModel>,
    ) -> Result<NetModel, LearnError> {
        self.check()?;
        if data.is_empty() {
            return Err(LearnError::Empty);
        }
        let arch = self.arch_for(data)?;
        let dev = Device::Cpu;
        let mut rng = StdRng::seed_from_u64(seed);
        let vars = init_vars(&arch, init, &mut rng)?;
        let c =
            Compressed::new(data.dim(), (0..data.len()).map(|i| (data.row(i), data.label(i) as f64, 1.0)));
        let d = data.dim();
        let total: f64 = c.weight.iter().sum();
        let scale = c.len() as f64 / total;
        self.train(&vars, c.len(), &mut rng, |params, batch| {
            let mut xb = Vec::with_capacity(batch.len() * d);
            let mut yb = Vec::with_capacity(batch.len());
            let mut wb = Vec::with_capacity(batch.len());
            for &i in batch {
                xb.extend(c.x[i * d..(i + 1) * d].iter().map(|&v| v as f32));
                yb.push(c.y[i] as u32);
                // Mean weight 1 over the dataset, so the learning rate means the same at any size.
                wb.push((c.weight[i] * scale) as f32);
            }
            let n = batch.len();
            let x = Tensor::from_vec(xb, (n, d), &dev)?;
            let y = Tensor::from_vec(yb, (n, 1), &dev)?;
            let w = Tensor::from_vec(wb, n, &dev)?;
            let logits = arch.forward(params, &x)?;
            let logp = candle_nn::ops::log_softmax(&logits, D::Minus1)?;
            let nll = logp.gather(&y, 1)?.squeeze(1)?.neg()?;
            (nll * w)?.mean_all()
        })?;
        finish(arch, &vars, None)
    }

    /// AdamW over `rows` samples in shuffled batches for the configured
    /// epochs; `loss` gives a batch's loss from the current parameters.
    fn train(
        &self,
        vars: &[Var],
        rows: usize,
        rng: &mut StdRng,
        mut loss: impl FnMut(&[Tensor], &[usize]) -> candle_core::Result<Tensor>,
    ) -> Result<(), LearnError> {
        let t = &self.train;
        let mut opt = AdamW::new(
            vars.to_vec(),
            ParamsAdamW { lr: t.learning_rate, weight_decay: t.weight_decay, ..Default::default() },
        )
        .map_err(ce)?;
        let mut order: Vec<usize> = (0..rows).collect();
        for _ in 0..t.epochs {
            order.shuffle(rng);
            for batch in order.chunks(t.batch_size) {
                let params: Vec<Tensor> = vars.iter().map(|v| v.as_tensor().clone()).collect();
                let l = loss(&params, batch).map_err(ce)?;
                opt.backward_step(&l).map_err(ce)?;
            }
        }
        Ok(())
    }
}

/// The trained variables as a model (`prefix` before the architecture in its description).
fn finish(arch: Arch, vars: &[Var], prefix: Option<&str>) -> Result<NetModel, LearnError> {
    let params: Vec<Tensor> =
        vars.iter().map(|v| v.as_tensor().to_dtype(DType::F32)).collect::<Result<_, _>>().map_err(ce)?;
    let describe = match prefix {
        Some(p) => format!("{p}-{}", arch.describe()),
        None => arch.describe(),
    };
    Ok(NetModel { arch, params, describe })
}

/// The net's variables: `init`'s weights when it has this architecture,
/// else uniform in ±1/√fan-in from `rng`.
fn init_vars(arch: &Arch, init: Option<&NetModel>, rng: &mut StdRng) -> Result<Vec<Var>, LearnError> {
    let dev = Device::Cpu;
    match init.filter(|m| &m.arch == arch) {
        Some(m) => m.params.iter().map(|p| Var::from_tensor(p).map_err(ce)).collect(),
        None => arch
            .shapes()
            .into_iter()
            .map(|(_, shape, fan)| {
                let bound = 1.0 / (fan as f64).sqrt();
                let n: usize = shape.iter().product();
                let v: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound) as f32).collect();
                Var::from_tensor(&Tensor::from_vec(v, shape, &dev).map_err(ce)?).map_err(ce)
            })
            .collect(),
    }
}

impl NetLearner {
    /// Fit the net's outputs as regressions on a cost-sensitive dataset
    /// ([`Dataset::push_costs`]): output `k` predicts `-(cost_k - μ) / σ`
    /// (μ, σ over every finite cost, the same for all classes, so the
    /// highest output is the cheapest predicted class), by masked squared
    /// error over the classes each row prices. The CSOAA reduction's MLP.
    pub fn fit_regression(
        &self,
        data: &Dataset,
        seed: u64,
        init: Option<&NetModel>,
    ) -> Result<NetModel, LearnError> {
        self.check()?;
        if data.is_empty() {
            return Err(LearnError::Empty);
        }
        if !data.has_costs() {
            return Err(LearnError::HyperParameter(
                "a cost-sensitive net needs costs per class (label states with the expert's cost-to-go)"
                    .into(),
            ));
        }
        let arch = self.arch_for(data)?;
        let dev = Device::Cpu;
        let mut rng = StdRng::seed_from_u64(seed);
        let vars = init_vars(&arch, init, &mut rng)?;
        let (d, k) = (data.dim(), data.n_classes());
        let (mu, sigma) = cost_scale(data);
        self.train(&vars, data.len(), &mut rng, |params, batch| {
            let n = batch.len();
            let mut xb = Vec::with_capacity(n * d);
            let (mut yb, mut mb) = (Vec::with_capacity(n * k), Vec::with_capacity(n * k));
            for &i in batch {
                xb.extend(data.row(i).iter().map(|&v| v as f32));
                for &c in data.costs(i).expect("costs checked") {
                    let known = c.is_finite();
                    yb.push(if known { (-(c - mu) / sigma) as f32 } else { 0.0 });
                    mb.push(f32::from(u8::from(known)));
                }
            }
            let count: f32 = mb.iter().sum();
            let x = Tensor::from_vec(xb, (n, d), &dev)?;
            let y = Tensor::from_vec(yb, (n, k), &dev)?;
            let m = Tensor::from_vec(mb, (n, k), &dev)?;
            let err = ((arch.forward(params, &x)? - y)? * m)?;
            err.sqr()?.sum_all()? / f64::from(count.max(1.0))
        })?;
        finish(arch, &vars, Some("csoaa"))
    }
}

/// The mean and standard deviation (1 if zero) of every finite cost of `data`.
pub fn cost_scale(data: &Dataset) -> (f64, f64) {
    let all: Vec<f64> = (0..data.len())
        .flat_map(|i| data.costs(i).unwrap_or(&[]).iter().copied())
        .filter(|c| c.is_finite())
        .collect();
    let n = all.len().max(1) as f64;
    let mu = all.iter().sum::<f64>() / n;
    let sd = (all.iter().map(|c| (c - mu).powi(2)).sum::<f64>() / n).sqrt();
    (mu, if sd > 0.0 { sd } else { 1.0 })
}

impl Learner for NetLearner {
    fn describe(&self) -> String {
        format!("{:?}", self.arch)
    }
    fn validate(&self) -> Result<(), LearnError> {
        self.check()
    }
    fn fit(&self, data: &Dataset, seed: u64) -> Result<Box<dyn Model>, LearnError> {
        Ok(Box::new(self.fit_net(data, seed, None)?))
    }
    fn fit_from(
        &self,
        data: &Dataset,
        seed: u64,
        previous: Option<&dyn Model>,
    ) -> Result<Box<dyn Model>, LearnError> {
        let init = previous.and_then(|m| m.as_any().downcast_ref::<NetModel>());
        Ok(Box::new(self.fit_net(data, seed, init)?))
    }
    fn supports_warm_start(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn xor() -> Dataset {
        let mut d = Dataset::new(2, 2);
        for i in 0..40 {
            let (a, b) = ((i % 2) as f64, ((i / 2) % 2) as f64);
            d.push(&[a, b], usize::from(a != b));
        }
        d
    }

    #[test]
    fn mlp_learns_xor_deterministically_and_roundtrips() {
        let l = NetLearner {
            arch: Arch::Mlp { dim: 0, hidden: vec![16], classes: 0 },
            train: TrainConfig { epochs: 300, batch_size: 4, learning_rate: 0.03, weight_decay: 0.0 },
        };
        let m = l.fit_net(&xor(), 7, None).unwrap();
        let d = xor();
        assert!((0..4).all(|i| m.predict(d.row(i)) == d.label(i)));
        let again = l.fit_net(&xor(), 7, None).unwrap();
        assert_eq!(m.parameters().unwrap(), again.parameters().unwrap(), "same seed, same weights");
        for _ in 0..8 {
            assert_eq!(m.to_bytes().unwrap(), again.to_bytes().unwrap(), "same weights, same file bytes");
        }
        let back = NetModel::from_safetensors(&m.to_bytes().unwrap()).unwrap();
        assert_eq!(back.parameters().unwrap(), m.parameters().unwrap());
        assert_eq!((&back.arch, back.describe()), (&m.arch, m.describe()));
        assert!(NetModel::from_safetensors(b"not a model").is_err());
    }

    #[test]
    fn cnn_shapes_and_batch_scores() {
        let mut d = Dataset::new(2 * 5 * 5, 3);
        for i in 0..30 {
            let x: Vec<f64> = (0..50).map(|j| ((i * 7 + j * 3) % 11) as f64 / 10.0).collect();
            d.push(&x, i % 3);
        }
        let l = NetLearner {
            arch: Arch::Cnn { channels: 2, size: 5, conv: vec![4], hidden: 8, classes: 0 },
            train: TrainConfig { epochs: 3, ..Default::default() },
        };
        let m = l.fit_net(&d, 1, None).unwrap();
        let mut one = [0.0; 3];
        m.scores(d.row(1), &mut one);
        let mut all = vec![0.0; 6];
        let xs: Vec<f64> = d.row(0).iter().chain(d.row(1)).copied().collect();
        m.scores_batch(&xs, 2, &mut all);
        for k in 0..3 {
            assert!((all[3 + k] - one[k]).abs() < 1e-5);
        }
        let bad = NetLearner {
            arch: Arch::Cnn { channels: 3, size: 5, conv: vec![4], hidden: 8, classes: 0 },
            ..l
        };
        assert!(bad
            .fit_net(&d, 1, None)
            .unwrap_err()
            .to_string()
            .contains("cnn window 3 x 5² = 75: must equal the feature length"));
    }
}
