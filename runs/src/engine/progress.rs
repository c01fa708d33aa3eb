//! Progress reporting: indicatif bars on a terminal, plain lines otherwise,
//! nothing with `--quiet`. All of it goes to stderr, so stdout stays the result.

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::io::IsTerminal;

/// A warning on stderr: always printed, also with `--quiet`.
pub fn warn(msg: &str) {
    eprintln!("warning: {msg}");
}

/// How to report progress.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    quiet: bool,
    tty: bool,
}

impl Progress {
    pub fn new(quiet: bool) -> Self {
        Progress { quiet, tty: std::io::stderr().is_terminal() }
    }

    /// A status line.
    pub fn line(&self, msg: &str) {
        if !self.quiet {
            if self.tty {
                eprintln!("{msg}");
            } else {
                eprintln!("[hypodagger] {msg}");
            }
        }
    }

    /// A bar of `len` steps, each one `unit` (a noun for [`plural`]).
    pub fn bar(&self, len: u64, what: &str, unit: &'static str) -> Bar {
        if self.quiet {
            return Bar { pb: None, what: String::new(), plain: false, len, unit };
        }
        if !self.tty {
            eprintln!("[hypodagger] {what}: {}", plural(len as usize, unit));
            return Bar { pb: None, what: what.into(), plain: true, len, unit };
        }
        let pb = ProgressBar::new(len);
        pb.set_style(
            ProgressStyle::with_template("[{bar:30}] {pos}/{len} {elapsed_precise} eta {eta} {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        pb.set_message(what.to_string());
        Bar { pb: Some(pb), what: what.into(), plain: false, len, unit }
    }
}

/// Several bars drawn together (one per learner, say).
pub struct Bars {
    _multi: Option<MultiProgress>,
    pub bars: Vec<Bar>,
}

impl Progress {
    /// One bar per `(len, label)`; on a terminal they are drawn together.
    pub fn bars(&self, items: &[(u64, String)]) -> Bars {
        if self.quiet || !self.tty {
            return Bars {
                _multi: None,
                bars: items.iter().map(|(n, w)| self.bar(*n, w, "round")).collect(),
            };
        }
        let multi = MultiProgress::new();
        let style =
            ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos}/{len} {elapsed_precise} {msg}")
                .expect("valid template")
                .progress_chars("=> ");
        let bars = items
            .iter()
            .map(|(n, w)| {
                let pb = multi.add(ProgressBar::new(*n));
                pb.set_style(style.clone());
                pb.set_prefix(w.clone());
                Bar { pb: Some(pb), what: w.clone(), plain: false, len: *n, unit: "round" }
            })
            .collect();
        Bars { _multi: Some(multi), bars }
    }
}

/// A progress bar (or its plain or silent stand-in).
pub struct Bar {
    pb: Option<ProgressBar>,
    what: String,
    plain: bool,
    len: u64,
    unit: &'static str,
}

impl Bar {
    /// Advance by one step.
    pub fn inc(&self) {
        if let Some(pb) = &self.pb {
            pb.inc(1);
        }
    }

    pub fn set(&self, pos: u64) {
        if let Some(pb) = &self.pb {
            pb.set_position(pos);
        }
    }
    /// A status message: the bar's text on a terminal, a line otherwise.
    pub fn message(&self, msg: &str) {
        if let Some(pb) = &self.pb {
            pb.set_message(msg.to_string());
        } else if self.plain {
            eprintln!("[hypodagger] {msg}");
        }
    }

    /// A warning: always printed (also with `--quiet`), above the bars on a terminal.
    pub fn warn(&self, msg: &str) {
        match &self.pb {
            Some(pb) => pb.println(format!("warning: {msg}")),
            None => warn(msg),
        }
    }

    pub fn finish(&self) {
        if let Some(pb) = &self.pb {
            pb.finish_and_clear();
        } else if self.plain {
            eprintln!("[hypodagger] {}: done ({})", self.what, plural(self.len as usize, self.unit));
        }
    }
}

/// `n` and the noun, singular for one: "1 episode", "3 episodes" (`noun`
/// takes an `s`; give the plural after a `|` otherwise: "axis|axes").
pub fn plural(n: usize, noun: &str) -> String {
    let (one, many) = match noun.split_once('|') {
        Some((a, b)) => (a.to_string(), b.to_string()),
        None => (noun.to_string(), format!("{noun}s")),
    };
    format!("{n} {}", if n == 1 { one } else { many })
}

#[cfg(test)]
mod plural_tests {
    #[test]
    fn one_is_singular() {
        assert_eq!(super::plural(1, "episode"), "1 episode");
        assert_eq!(super::plural(0, "episode"), "0 episodes");
        assert_eq!(super::plural(3, "label"), "3 labels");
        assert_eq!(super::plural(2, "axis|axes"), "2 axes");
    }
}
