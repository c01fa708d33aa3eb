//! The env's on-disk caches ([`cache_dir`]): classifiers (`vpt-KEY.bin`)
//! and calibrations (`calibration-KEY.json`), each stamped with the code
//! that wrote it ([`CODE`]). Every build of the env's code writes its own
//! beside the others' (their keys name the code, so no build reads
//! another's), so the folder grows by about 3 MB a build.
//! `hypodagger vision --cache` lists it; `--prune-cache` removes what this
//! build cannot read: other builds' files, older formats, and writes left
//! unfinished over an hour ago. A process of another build that finds its
//! file gone builds it again; nothing else in the folder is touched.
//!
//! [`cache_dir`]: super::vision::cache_dir

use super::vision::{CODE, MAGIC};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Who wrote a cache file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Writer {
    /// This build's code: the file is read by this build.
    ThisBuild,
    /// Another build's code (its stamp).
    Another(String),
    /// No stamp could be read: an older format, a damaged file, or a write
    /// left unfinished.
    Unknown,
}

/// What a cache file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `vpt-KEY.bin`.
    Classifier,
    /// `calibration-KEY.json`.
    Calibration,
    /// `.NAME.tmpPID`: the temporary file of a write of either
    /// (`hypodagger::io::write_atomic`).
    Unfinished,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Classifier => "classifier",
            Kind::Calibration => "calibration",
            Kind::Unfinished => "unfinished write",
        }
    }
}

/// One cache file.
#[derive(Clone, Debug)]
pub struct CacheFile {
    pub path: PathBuf,
    pub kind: Kind,
    pub bytes: u64,
    /// Since it was last written (zero if the clock says the future).
    pub age: Duration,
    pub writer: Writer,
}

impl CacheFile {
    /// Whether [`prune`] removes it: it is not this build's, and not a
    /// write that may still be going on (unfinished for under an hour).
    pub fn prunable(&self) -> bool {
        match self.kind {
            Kind::Unfinished => self.age >= UNFINISHED,
            _ => self.writer != Writer::ThisBuild,
        }
    }
}

/// A temporary file this old is no write still going on.
pub const UNFINISHED: Duration = Duration::from_secs(3600);

/// The kind of cache file `name` is, if it is one.
fn kind_of(name: &str) -> Option<Kind> {
    let ours = |n: &str| {
        if n.starts_with("vpt-") && n.ends_with(".bin") {
            Some(Kind::Classifier)
        } else if n.starts_with("calibration-") && n.ends_with(".json") {
            Some(Kind::Calibration)
        } else {
            None
        }
    };
    if let Some(rest) = name.strip_prefix('.') {
        let (n, pid) = rest.rsplit_once(".tmp")?;
        return (ours(n).is_some() && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
            .then_some(Kind::Unfinished);
    }
    ours(name)
}

/// The stamp of a classifier file's first bytes, or of a calibration file.
fn writer_of(path: &Path, kind: Kind) -> Writer {
    let stamp = match kind {
        Kind::Classifier => {
            let mut head = vec![0u8; MAGIC.len() + CODE.len()];
            std::fs::File::open(path)
                .and_then(|mut f| f.read_exact(&mut head))
                .ok()
                .filter(|_| &head[..MAGIC.len()] == MAGIC)
                .and_then(|_| String::from_utf8(head[MAGIC.len()..].to_vec()).ok())
        }
        Kind::Calibration => std::fs::read(path)
            .ok()
            .and_then(|b| serde_json::from_slice::<super::calibration::Stamped>(&b).ok())
            .map(|s| s.code),
        Kind::Unfinished => None,
    };
    match stamp {
        Some(c) if c == CODE => Writer::ThisBuild,
        Some(c) => Writer::Another(c),
        None => Writer::Unknown,
    }
}

/// The cache files in `dir`, by name (none if it does not exist).
pub fn list(dir: &Path) -> std::io::Result<Vec<CacheFile>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e),
    };
    let now = SystemTime::now();
    let mut out = Vec::new();
    for e in entries {
        let e = e?;
        let name = e.file_name();
        let Some(kind) = name.to_str().and_then(kind_of) else { continue };
        let meta = e.metadata()?;
        if !meta.is_file() {
            continue;
        }
        let path = e.path();
        let age = meta.modified().ok().and_then(|m| now.duration_since(m).ok()).unwrap_or_default();
        let writer = writer_of(&path, kind);
        out.push(CacheFile { path, kind, bytes: meta.len(), age, writer });
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(out)
}

/// Remove the [`CacheFile::prunable`] files of `dir`; the files removed.
/// A file already gone (another prune) is not an error.
pub fn prune(dir: &Path) -> std::io::Result<Vec<CacheFile>> {
    let mut removed = Vec::new();
    for f in list(dir)?.into_iter().filter(CacheFile::prunable) {
        match std::fs::remove_file(&f.path) {
            Ok(()) => removed.push(f),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn classifier_bytes(code: &str) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        b.extend_from_slice(code.as_bytes());
        b.extend_from_slice(&[7; 40]);
        b
    }

    /// This build's files are kept; other builds', older formats', damaged
    /// ones and writes unfinished for over an hour go; a write begun just
    /// now, and every file that is not a cache file, stay.
    #[test]
    fn pruning_keeps_this_builds_files_and_everything_not_a_cache() {
        let dir = std::env::temp_dir().join(format!("hd-cache-prune-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let other = "0123456789abcdef";
        assert_ne!(other, CODE);
        let calibration = |code: &str| {
            let c = super::super::calibration::Calibration::uninformed();
            serde_json::to_vec(&super::super::calibration::Stamped { code: code.into(), calibration: c })
                .unwrap()
        };
        let mut old_format = b"HDVPT\x00\x00\x03".to_vec();
        old_format.extend_from_slice(&[1; 40]);
        let files: Vec<(&str, Vec<u8>)> = vec![
            ("vpt-0000000000000001.bin", classifier_bytes(CODE)),
            ("vpt-0000000000000002.bin", classifier_bytes(other)),
            ("vpt-0000000000000003.bin", old_format),
            ("vpt-0000000000000004.bin", b"HDV".to_vec()),
            ("calibration-0000000000000001.json", calibration(CODE)),
            ("calibration-0000000000000002.json", calibration(other)),
            ("calibration-0000000000000003.json", br#"{"bins": []}"#.to_vec()),
            (".vpt-0000000000000005.bin.tmp123", vec![0; 10]),
            (".calibration-0000000000000006.json.tmp77", vec![0; 10]),
            ("notes.txt", b"mine".to_vec()),
            ("vpt-notes.txt", b"mine".to_vec()),
            (".notes.tmp1", b"mine".to_vec()),
        ];
        for (n, b) in &files {
            std::fs::write(dir.join(n), b).unwrap();
        }
        // One unfinished write is two hours old.
        let stale =
            std::fs::File::options().write(true).open(dir.join(".vpt-0000000000000005.bin.tmp123")).unwrap();
        stale.set_modified(SystemTime::now() - 2 * UNFINISHED).unwrap();
        drop(stale);
        let listed = list(&dir).unwrap();
        let names = |v: &[CacheFile]| -> Vec<String> {
            v.iter().map(|f| f.path.file_name().unwrap().to_string_lossy().into_owned()).collect()
        };
        assert_eq!(listed.len(), 9, "{:?}", names(&listed));
        let by = |n: &str| listed.iter().find(|f| f.path.ends_with(n)).unwrap();
        assert_eq!(by("vpt-0000000000000001.bin").writer, Writer::ThisBuild);
        assert_eq!(by("vpt-0000000000000002.bin").writer, Writer::Another(other.into()));
        assert_eq!(by("vpt-0000000000000003.bin").writer, Writer::Unknown);
        assert_eq!(by("calibration-0000000000000001.json").writer, Writer::ThisBuild);
        assert_eq!(by("calibration-0000000000000002.json").writer, Writer::Another(other.into()));
        assert_eq!(by("vpt-0000000000000001.bin").bytes, classifier_bytes(CODE).len() as u64);
        let removed = prune(&dir).unwrap();
        assert_eq!(
            names(&removed),
            [
                ".vpt-0000000000000005.bin.tmp123",
                "calibration-0000000000000002.json",
                "calibration-0000000000000003.json",
                "vpt-0000000000000002.bin",
                "vpt-0000000000000003.bin",
                "vpt-0000000000000004.bin",
            ]
        );
        let mut left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                ".calibration-0000000000000006.json.tmp77",
                ".notes.tmp1",
                "calibration-0000000000000001.json",
                "notes.txt",
                "vpt-0000000000000001.bin",
                "vpt-notes.txt",
            ]
        );
        // Pruning again removes nothing; a folder that is not there lists nothing.
        assert!(prune(&dir).unwrap().is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(list(&dir).unwrap().is_empty());
    }
}
