//! What every config shares: one-line TOML errors, the config error, and
//! the evaluation protocol (`[protocol]`, `[validation]`).

use hypodagger_envs::minesweeper::MinesweeperConfig;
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

    /// The `[board]` of evaluation board `i` of `boards`: the training
    /// board's shape and rotations at that size, with its budget.
    pub fn eval_board(&self, board: &MinesweeperConfig, i: usize) -> MinesweeperConfig {
        let [rows, cols] = self.boards[i];
        MinesweeperConfig { rows, cols, max_actions: self.budget(rows, cols), ..board.clone() }
    }

    /// Check `boards` and the budgets against the training board.
    pub(crate) fn validate(&self, board: &MinesweeperConfig) -> Result<(), String> {
        use hypodagger::check::limits;
        if self.boards.is_empty() {
            if self.budget_per_cell.is_some() || self.budget_per_side.is_some() {
                return Err(
                    "protocol.budget_per_cell / budget_per_side are set but protocol.boards is empty: \
                     the budgets apply to evaluation boards only"
                        .into(),
                );
            }
            return Ok(());
        }
        if self.exhaustive {
            return Err("protocol.exhaustive = true with protocol.boards: the exhaustive protocol is \
                 the training board's (for the optimum); drop one of them"
                .into());
        }
        for (name, v) in
            [("budget_per_cell", self.budget_per_cell), ("budget_per_side", self.budget_per_side)]
        {
            if let Some(k) = v {
                if !(k.is_finite() && k > 0.0) {
                    return Err(format!("protocol.{name} = {k}: must be a positive number of actions"));
                }
            }
        }
        match (self.budget_per_cell, self.budget_per_side) {
            (None, None) => {
                return Err("protocol.boards is set without a budget: give protocol.budget_per_cell or \
                     protocol.budget_per_side (actions per cell, or per cell of the longer side)"
                    .into())
            }
            (Some(_), Some(_)) => {
                return Err(
                    "protocol.budget_per_cell and protocol.budget_per_side are both set: give one".into()
                )
            }
            _ => {}
        }
        if self.boards.len() > 16 {
            return Err(format!("protocol.boards has {} boards: at most 16", self.boards.len()));
        }
        for (i, &[rows, cols]) in self.boards.iter().enumerate() {
            if self.boards[..i].contains(&[rows, cols]) {
                return Err(format!("protocol.boards lists [{rows}, {cols}] twice"));
            }
            let b = (self.budget_per_cell.unwrap_or(0.0) * (rows * cols) as f64)
                .max(self.budget_per_side.unwrap_or(0.0) * rows.max(cols) as f64);
            if b > limits::ACTIONS as f64 {
                return Err(format!(
                    "protocol.boards [{rows}, {cols}]: the budget is {b:.0} actions, above the limit of {}",
                    limits::ACTIONS
                ));
            }
            self.eval_board(board, i)
                .validate()
                .map_err(|e| format!("protocol.boards [{rows}, {cols}]: {}", e.replace("board.", "")))?;
        }
        Ok(())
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
        }
    }
}
