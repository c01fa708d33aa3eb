//! What every config shares: one-line TOML errors, the config error, and
//! the evaluation protocol (`[protocol]`, `[validation]`; its further
//! `boards` are the minesweeper's, checked in its folder).

use serde::{Deserialize, Serialize};

/// A config problem: one message naming what was wrong.
#[derive(Debug)]
pub struct ConfigError(pub String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

/// Deserialize TOML, with one-line errors naming the line, column and text.
pub fn from_toml<T: serde::de::DeserializeOwned>(text: &str, origin: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let at = e.span().map_or(String::new(), |s| {
            let before = &text[..s.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            let src = text.lines().nth(line - 1).unwrap_or("").trim();
            format!(" at line {line}, column {col} (`{src}`)")
        });
        ConfigError(format!("{origin}: TOML error{at}: {}", e.message().trim_end().replace('\n', " ")))
    })
}

/// The evaluation protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolConfig {
    pub poses: usize,
    pub starts: usize,
    /// Play every (pose, safe start) pair of a seeded half of them instead of
    /// `poses` x `starts` random ones; demonstrations start only in the
    /// other half (tables only; see [`crate::envs::minesweeper::board::protocol`]).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub exhaustive: bool,
    /// The transfer protocol: boards `[rows, cols]` the table's rows are
    /// also played on after training on `[board]` (`poses x starts` trials
    /// drawn on each, with the same seed streams), e.g. `[[10, 10], [20, 20],
    /// [40, 40], [80, 80]]`. Empty (the default): the training board only.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub boards: Vec<[usize; 2]>,
    /// The budget on an evaluation board of `boards`: this many actions per
    /// cell, rounded up (`board.max_actions / cells` keeps the training
    /// board's ratio). Give this or `budget_per_side`, not both.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub budget_per_cell: Option<f64>,
    /// The budget on an evaluation board: this many actions per cell of its
    /// longer side, rounded up (a walk across the board costs a side).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub budget_per_side: Option<f64>,
    /// Which trials a table plays (tables only): `"test"` (the default), or
    /// `"validation"`: as many trials again from the `validation` streams,
    /// never a test trial, on every board — for choosing settings (features,
    /// a learner) without reading the test protocol. Demonstrations then
    /// start on neither split's trials.
    #[serde(skip_serializing_if = "Split::is_test")]
    pub split: Split,
}

/// The table's split of trials: see [`ProtocolConfig::split`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    #[default]
    Test,
    Validation,
}

/// For `skip_serializing_if` on switches that default to on.
pub fn is_true(b: &bool) -> bool {
    *b
}

impl Split {
    pub fn is_test(&self) -> bool {
        *self == Split::Test
    }
}

impl ProtocolConfig {
    /// The action budget on a `rows x cols` evaluation board of `boards`.
    pub fn budget(&self, rows: usize, cols: usize) -> usize {
        let b = match (self.budget_per_cell, self.budget_per_side) {
            (Some(k), _) => k * (rows * cols) as f64,
            (None, Some(k)) => k * rows.max(cols) as f64,
            (None, None) => 0.0,
        };
        (b.ceil() as usize).max(1)
    }
}

impl Default for ProtocolConfig {
    fn default() -> Self {
        ProtocolConfig {
            poses: 10,
            starts: 10,
            exhaustive: false,
            boards: Vec::new(),
            budget_per_cell: None,
            budget_per_side: None,
            split: Split::Test,
        }
    }
}
