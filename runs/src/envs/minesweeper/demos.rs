//! `hypodagger demos`: export the demonstration datasets the agents are
//! trained on, so libsvm, liblinear or scikit-learn can be run on exactly the
//! same data. One file per agent kind: `OUT` with `.mc`, `.be` or `.b8`
//! inserted before the extension.
//!
//! * libsvm: `label index:value …` with 1-based indices; MC labels are the
//!   direction class 0..7 (N, NE, E, SE, S, SW, W, NW), BE/B8 labels are +1
//!   (the expert's cell) and -1. Zero values are written too, so every line
//!   has every feature.
//! * CSV: a header `label,f0,f1,…`, then one row per sample.

use super::config::RunConfig;
use crate::engine::progress::Progress;
use hypodagger::io::write_atomic;
use hypodagger::Dataset;
use hypodagger_policies::DecoderKind;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Export format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Libsvm,
    Csv,
}

/// The path of one agent kind's file: `demos.libsvm` -> `demos.mc.libsvm`.
pub fn kind_path(out: &Path, kind: DecoderKind) -> PathBuf {
    let tag = kind.as_str().to_lowercase();
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "demos".into());
    let name = match out.extension() {
        Some(e) => format!("{stem}.{tag}.{}", e.to_string_lossy()),
        None => format!("{stem}.{tag}"),
    };
    out.with_file_name(name)
}

/// One dataset as text.
pub fn format(data: &Dataset, kind: DecoderKind, fmt: Format) -> String {
    let mut s = String::new();
    let label = |y: usize| -> String {
        match kind {
            DecoderKind::Mc => y.to_string(),
            _ => {
                if y == 1 {
                    "+1".into()
                } else {
                    "-1".into()
                }
            }
        }
    };
    if fmt == Format::Csv {
        s.push_str("label");
        for j in 0..data.dim() {
            let _ = write!(s, ",f{j}");
        }
        s.push('\n');
    }
    for i in 0..data.len() {
        s.push_str(&label(data.label(i)));
        for (j, v) in data.row(i).iter().enumerate() {
            match fmt {
                Format::Libsvm => {
                    let _ = write!(s, " {}:{v}", j + 1);
                }
                Format::Csv => {
                    let _ = write!(s, ",{v}");
                }
            }
        }
        s.push('\n');
    }
    s
}

pub fn run(cfg: &RunConfig, out: &Path, fmt: Format, progress: Progress) -> anyhow::Result<()> {
    if out.is_dir() {
        return Err(crate::UsageError(format!(
            "--out {}: is a folder; give a file path such as {}/demos.libsvm",
            out.display(),
            out.display()
        ))
        .into());
    }
    let bar = progress.bar(cfg.demos.episodes as u64, "demonstrations", "episode");
    let demos = super::task::demonstrations(cfg, |i| bar.set(i as u64))?;
    bar.finish();
    for kind in [DecoderKind::Mc, DecoderKind::Be, DecoderKind::B8] {
        let p = kind_path(out, kind);
        let d = demos.of(kind);
        write_atomic(&p, format(d, kind, fmt).as_bytes())?;
        println!("{}: {} samples x {} features -> {}", kind.as_str(), d.len(), d.dim(), p.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_and_lines() {
        assert_eq!(
            kind_path(Path::new("a/demos.libsvm"), DecoderKind::Mc),
            PathBuf::from("a/demos.mc.libsvm")
        );
        assert_eq!(kind_path(Path::new("d"), DecoderKind::B8), PathBuf::from("d.b8"));
        let mut d = Dataset::new(2, 2);
        d.push(&[0.5, 0.0], 1);
        assert_eq!(format(&d, DecoderKind::B8, Format::Libsvm), "+1 1:0.5 2:0\n");
        assert_eq!(format(&d, DecoderKind::B8, Format::Csv), "label,f0,f1\n+1,0.5,0\n");
    }
}
