//! Checks of config values, shared by every config section and learner.
//!
//! Each check returns `Err` with one message naming the field and its value
//! (`svm.c = -1: must be a positive finite number`), so a config is refused
//! before any work starts. Counts that size memory or time have an upper
//! bound as well: a typo (a board of a billion rows) gets a message instead
//! of a hang or an abort. The bounds are generous for this machine class
//! (a 2-core, 24 GiB laptop) and named in the message.

use std::fmt::Display;

/// A checked value: the message on failure.
pub type Checked = Result<(), String>;

/// `v` is finite.
pub fn finite<T: Into<f64> + Display + Copy>(name: &str, v: T) -> Checked {
    if v.into().is_finite() {
        Ok(())
    } else {
        Err(format!("{name} = {v}: must be a finite number"))
    }
}

/// `v` is finite and `> 0`.
pub fn positive<T: Into<f64> + Display + Copy>(name: &str, v: T) -> Checked {
    let x: f64 = v.into();
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(format!("{name} = {v}: must be a positive finite number"))
    }
}

/// `v` is finite and `>= 0`.
pub fn non_negative<T: Into<f64> + Display + Copy>(name: &str, v: T) -> Checked {
    let x: f64 = v.into();
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(format!("{name} = {v}: must be a finite number >= 0"))
    }
}

/// `lo <= v <= hi` (so finite).
pub fn within<T: Into<f64> + Display + Copy>(name: &str, v: T, lo: f64, hi: f64) -> Checked {
    let x: f64 = v.into();
    if x >= lo && x <= hi {
        Ok(())
    } else {
        Err(format!("{name} = {v}: must lie in [{lo}, {hi}]"))
    }
}

/// `min <= v <= max` for a count; `max` is a resource bound.
pub fn count(name: &str, v: usize, min: usize, max: usize) -> Checked {
    if v < min {
        Err(format!("{name} = {v}: must be at least {min}"))
    } else if v > max {
        Err(format!("{name} = {v}: more than {max}, the bound this build sets on memory and time"))
    } else {
        Ok(())
    }
}

/// The product of `factors` (named `what` in the message) is at most `max`;
/// returns it. Overflow counts as over the bound.
pub fn product(what: &str, factors: &[usize], max: usize) -> Result<usize, String> {
    let p = factors.iter().try_fold(1usize, |acc, &f| acc.checked_mul(f));
    match p {
        Some(p) if p <= max => Ok(p),
        _ => Err(format!(
            "{what} = {}: more than {max}, the bound this build sets on memory and time",
            factors.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(" x ")
        )),
    }
}

/// A name used as a file or folder name: letters, digits, `-`, `_`, `.`, not
/// starting with a dot, at most 100 characters.
pub fn file_name(name: &str, v: &str) -> Checked {
    let ok = !v.is_empty()
        && v.len() <= 100
        && !v.starts_with('.')
        && v.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{name} = {v:?}: use 1 to 100 letters, digits, '-', '_' or '.' (not starting with '.'); it names files"
        ))
    }
}

/// Resource bounds shared by the configs.
pub mod limits {
    /// Cells of a grid world (a 1000 x 1000 board).
    pub const CELLS: usize = 1_000_000;
    /// Poses of a hypothesis set.
    pub const POSES: usize = 4_000_000;
    /// Trials of one protocol, demonstration episodes, roll-ins of one round.
    pub const EPISODES: usize = 1_000_000;
    /// Actions of one episode.
    pub const ACTIONS: usize = 1_000_000;
    /// DAgger rounds.
    pub const ROUNDS: usize = 10_000;
    /// Seeds and learners of one run.
    pub const RUNS: usize = 10_000;
    /// Pixels of a simulated camera image.
    pub const PIXELS: usize = 1 << 20;
    /// Iterations of any loop a config sets (solver caps, RANSAC, physics steps).
    pub const ITERATIONS: usize = 1_000_000_000;
    /// Units of one neural-net layer, and layers of one net.
    pub const UNITS: usize = 4096;
    pub const LAYERS: usize = 16;
    /// Side of a feature template.
    pub const TEMPLATE: usize = 63;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_field_and_value() {
        assert_eq!(positive("svm.c", -1.0).unwrap_err(), "svm.c = -1: must be a positive finite number");
        assert!(positive("x", f64::NAN).unwrap_err().contains("x = NaN"));
        assert!(positive("x", f64::INFINITY).is_err());
        assert!(positive("x", 0.5f32).is_ok());
        assert!(non_negative("x", 0.0).is_ok() && non_negative("x", -0.0001).is_err());
        assert!(within("p", 1.0, 0.0, 1.0).is_ok() && within("p", f64::NAN, 0.0, 1.0).is_err());
        assert!(count("rounds", 0, 1, 10).unwrap_err().contains("rounds = 0: must be at least 1"));
        assert!(count("rounds", 11, 1, 10).unwrap_err().contains("more than 10"));
        assert_eq!(product("cells", &[3, 4], 12), Ok(12));
        assert!(product("cells", &[usize::MAX, 2], usize::MAX).unwrap_err().contains("cells = "));
        assert!(file_name("name", "dagger-1.b").is_ok());
        for bad in ["", "..", "../x", "a/b", ".hidden", "a b"] {
            assert!(file_name("name", bad).is_err(), "{bad:?}");
        }
    }
}
