//! The transfer protocol on the minesweeper: `[protocol] boards`, the
//! further boards a table's rows (or a DAgger run's rounds) are played on,
//! each with the training board's shape and a budget from
//! `budget_per_cell` / `budget_per_side`.

use crate::engine::config::ProtocolConfig;
use hypodagger_envs::minesweeper::MinesweeperConfig;

/// The evaluation boards of a protocol, against the training `[board]`.
pub trait Boards {
    /// The `[board]` of evaluation board `i` of `boards`.
    fn eval_board(&self, board: &MinesweeperConfig, i: usize) -> MinesweeperConfig;
    /// Check `boards` and the budgets against the training board.
    fn validate_boards(&self, board: &MinesweeperConfig) -> Result<(), String>;
}

impl Boards for ProtocolConfig {
    /// The `[board]` of evaluation board `i` of `boards`: the training
    /// board's shape and rotations at that size, with its budget.
    fn eval_board(&self, board: &MinesweeperConfig, i: usize) -> MinesweeperConfig {
        let [rows, cols] = self.boards[i];
        MinesweeperConfig { rows, cols, max_actions: self.budget(rows, cols), ..board.clone() }
    }

    /// Check `boards` and the budgets against the training board.
    fn validate_boards(&self, board: &MinesweeperConfig) -> Result<(), String> {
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
