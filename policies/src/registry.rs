//! Learners by name, for configs: `model = { type = "svm", c = 1.0 }`, and
//! loading any saved model back.

use crate::csoaa::{CsoaaConfig, CsoaaLearner, KernelRidgeModel};
use crate::linear::{
    CrammerSingerConfig, CrammerSingerLearner, LinearModel, LogisticConfig, LogisticLearner,
};
use crate::nn::{Arch, NetLearner, NetModel, TrainConfig};
use crate::svm::{SvmConfig, SvmLearner, SvmModel};
use hypodagger::features::TemplateFeaturizer;
use hypodagger::{LearnError, Learner, Model};
use serde::{Deserialize, Serialize};

/// The learner type names a config may use.
pub const LEARNER_TYPES: [&str; 7] = ["svm", "crammer-singer", "logistic", "mlp", "cnn", "csoaa", "external"];

/// An MLP over the template.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MlpSpec {
    pub hidden: Vec<usize>,
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
}

impl Default for MlpSpec {
    fn default() -> Self {
        let t = TrainConfig::default();
        MlpSpec {
            hidden: vec![64, 64],
            epochs: t.epochs,
            batch_size: t.batch_size,
            learning_rate: t.learning_rate,
            weight_decay: t.weight_decay,
        }
    }
}

/// A CNN over a larger multi-channel window (set `features.size`, and the
/// channels with `features.mine_probability` / `features.opened`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CnnSpec {
    pub conv: Vec<usize>,
    pub hidden: usize,
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
}

impl Default for CnnSpec {
    fn default() -> Self {
        let t = TrainConfig::default();
        CnnSpec {
            conv: vec![8, 16],
            hidden: 64,
            epochs: 20,
            batch_size: t.batch_size,
            learning_rate: t.learning_rate,
            weight_decay: t.weight_decay,
        }
    }
}

/// A learner and its hyper-parameters, as written in a config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum LearnerSpec {
    /// Kernel (SMO) or linear (DCD) SVM, binary or one-vs-all.
    Svm(SvmConfig),
    /// Crammer–Singer multiclass linear SVM.
    CrammerSinger(CrammerSingerConfig),
    /// Multinomial logistic regression.
    Logistic(LogisticConfig),
    Mlp(MlpSpec),
    Cnn(CnnSpec),
    /// Cost-sensitive one-against-all regressors (AggreVaTe's learner).
    Csoaa(CsoaaConfig),
    /// A learner registered from outside the crates ([`crate::external`]).
    External(crate::external::ExternalSpec),
}

impl LearnerSpec {
    pub fn type_name(&self) -> &'static str {
        match self {
            LearnerSpec::Svm(_) => "svm",
            LearnerSpec::CrammerSinger(_) => "crammer-singer",
            LearnerSpec::Logistic(_) => "logistic",
            LearnerSpec::Mlp(_) => "mlp",
            LearnerSpec::Cnn(_) => "cnn",
            LearnerSpec::Csoaa(_) => "csoaa",
            LearnerSpec::External(_) => "external",
        }
    }

    /// Build the learner for features of `featurizer`'s shape, checking
    /// every hyper-parameter ([`Learner::validate`]).
    pub fn build(&self, featurizer: &TemplateFeaturizer) -> Result<Box<dyn Learner>, LearnError> {
        let learner = self.build_unchecked(featurizer);
        learner.validate()?;
        Ok(learner)
    }

    fn build_unchecked(&self, featurizer: &TemplateFeaturizer) -> Box<dyn Learner> {
        match self {
            LearnerSpec::Svm(c) => Box::new(SvmLearner::new(c.clone())),
            LearnerSpec::CrammerSinger(c) => Box::new(CrammerSingerLearner { config: c.clone() }),
            LearnerSpec::Logistic(c) => Box::new(LogisticLearner { config: c.clone() }),
            LearnerSpec::Mlp(m) => Box::new(NetLearner {
                arch: Arch::Mlp { dim: 0, hidden: m.hidden.clone(), classes: 0 },
                train: TrainConfig {
                    epochs: m.epochs,
                    batch_size: m.batch_size,
                    learning_rate: m.learning_rate,
                    weight_decay: m.weight_decay,
                },
            }),
            LearnerSpec::Csoaa(c) => Box::new(CsoaaLearner { config: c.clone() }),
            LearnerSpec::External(e) => e.build(),
            LearnerSpec::Cnn(c) => Box::new(NetLearner {
                arch: Arch::Cnn {
                    channels: featurizer.channels(),
                    size: featurizer.size,
                    conv: c.conv.clone(),
                    hidden: c.hidden,
                    classes: 0,
                },
                train: TrainConfig {
                    epochs: c.epochs,
                    batch_size: c.batch_size,
                    learning_rate: c.learning_rate,
                    weight_decay: c.weight_decay,
                },
            }),
        }
    }
}

/// Load any model saved by [`Model::to_bytes`]: the JSON models (SVMs,
/// logistic, Crammer–Singer), a safetensors net, or a registered external
/// learner's ([`crate::external::frame`]).
pub fn load_model(bytes: &[u8]) -> Result<Box<dyn Model>, LearnError> {
    if let Some(m) = crate::external::load(bytes) {
        return m;
    }
    if bytes.first() == Some(&b'{') {
        let text = std::str::from_utf8(bytes).map_err(|e| LearnError::Format(e.to_string()))?;
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| LearnError::Format(e.to_string()))?;
        if v.get("machines").is_some() {
            Ok(Box::new(SvmModel::from_json(text)?))
        } else if v.get("alpha").is_some() {
            Ok(Box::new(KernelRidgeModel::from_json(text)?))
        } else {
            Ok(Box::new(LinearModel::from_json(text)?))
        }
    } else {
        Ok(Box::new(NetModel::from_safetensors(bytes)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hypodagger::Dataset;

    #[test]
    fn specs_parse_build_and_models_reload() {
        let mut d = Dataset::new(9, 8);
        for i in 0..80 {
            let x: Vec<f64> = (0..9).map(|j| ((i * 5 + j * 7) % 13) as f64 / 12.0).collect();
            d.push(&x, i % 8);
        }
        let feat = TemplateFeaturizer::default();
        for text in [
            r#"type = "svm""#,
            r#"type = "svm"
               solver = "linear""#,
            r#"type = "crammer-singer""#,
            r#"type = "logistic""#,
            r#"type = "mlp"
               hidden = [8]
               epochs = 2"#,
        ] {
            let spec: LearnerSpec = toml::from_str(text).unwrap();
            let m = spec.build(&feat).unwrap().fit(&d, 3).unwrap();
            let back = load_model(&m.to_bytes().unwrap()).unwrap();
            let (mut a, mut b) = ([0.0; 8], [0.0; 8]);
            m.scores(d.row(5), &mut a);
            back.scores(d.row(5), &mut b);
            assert_eq!(a, b, "{text}");
        }
        let e = toml::from_str::<LearnerSpec>(r#"type = "forest""#).unwrap_err().to_string();
        assert!(e.contains("forest"), "{e}");
        let e = toml::from_str::<LearnerSpec>("type = \"mlp\"\nhiden = [3]").unwrap_err().to_string();
        assert!(e.contains("hiden"), "{e}");
    }

    fn blobs() -> Dataset {
        let mut d = Dataset::new(2, 3);
        for i in 0..60 {
            let c = i % 3;
            let t = i as f64 * 0.37;
            d.push(&[c as f64 + 0.4 * t.sin(), (c * c) as f64 * 0.5 + 0.4 * t.cos()], c);
        }
        d
    }

    #[test]
    fn solvers_at_their_cap_are_reported_and_converged_ones_are_not() {
        let feat = TemplateFeaturizer::default();
        let d = blobs();
        for (capped, converged) in [
            ("type = \"svm\"\nmax_iter = 1", "type = \"svm\""),
            ("type = \"svm\"\nsolver = \"linear\"\nmax_iter = 10", "type = \"svm\"\nsolver = \"linear\""),
            ("type = \"logistic\"\nmax_iter = 1", "type = \"logistic\""),
            ("type = \"crammer-singer\"\nmax_epochs = 1", "type = \"crammer-singer\""),
        ] {
            let fit = |t: &str| {
                let spec: LearnerSpec = toml::from_str(t).unwrap();
                spec.build(&feat).unwrap().fit(&d, 1).unwrap()
            };
            let m = fit(capped);
            assert!(!m.unconverged().is_empty(), "{capped}: no report");
            // The report survives saving (it is part of the model file).
            assert_eq!(
                load_model(&m.to_bytes().unwrap()).unwrap().unconverged(),
                m.unconverged(),
                "{capped}"
            );
            assert!(
                fit(converged).unconverged().is_empty(),
                "{converged}: {:?}",
                fit(converged).unconverged()
            );
        }
    }

    #[test]
    fn every_learner_validates_its_hyper_parameters() {
        let feat = TemplateFeaturizer::default();
        for (text, needle) in [
            ("type = \"svm\"\nc = -1.0", "svm.c = -1"),
            ("type = \"svm\"\ngamma = nan", "svm.gamma = NaN"),
            ("type = \"svm\"\ncache_mb = 0", "svm.cache_mb = 0"),
            ("type = \"crammer-singer\"\ntolerance = 0.0", "crammer_singer.tolerance = 0"),
            ("type = \"logistic\"\nl2 = -1.0", "logistic.l2 = -1"),
            ("type = \"mlp\"\nepochs = 0", "mlp.epochs = 0"),
            ("type = \"mlp\"\nhidden = [0]", "mlp.hidden entry = 0"),
            ("type = \"mlp\"\nweight_decay = -1.0", "mlp.weight_decay = -1"),
            ("type = \"cnn\"\nconv = [5000]", "cnn.conv entry = 5000"),
            ("type = \"cnn\"\nlearning_rate = inf", "cnn.learning_rate = inf"),
        ] {
            let spec: LearnerSpec = toml::from_str(text).unwrap();
            let e = spec.build(&feat).err().unwrap_or_else(|| panic!("{text}: accepted")).to_string();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
}
