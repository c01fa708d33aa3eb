//! # hypodagger-policies
//!
//! Learners and the paper's action decoders.
//!
//! * [`svm`]: kernel SVM by SMO (libsvm's algorithm) and linear SVM by dual
//!   coordinate descent (liblinear's), binary and one-vs-all, Platt-scaled.
//! * [`decoders`]: MC, BE and B8 — three ways to turn one model's scores into
//!   an action over any [`hypodagger::LocalActionSpace`].

pub mod decoders;
pub mod svm;

pub use decoders::{Decoder, DecoderKind, Decoding, LearnedPolicy};
pub use svm::{SvmConfig, SvmLearner, SvmModel};
pub mod csoaa;
pub mod external;
pub mod linear;
pub mod memo;
pub mod nn;
pub mod registry;

pub use registry::{load_model, LearnerSpec};
