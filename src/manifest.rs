//! A checkpoint's manifest: every file's size and CRC-32, written last, so a resume can tell a
//! complete checkpoint from one that a power loss, a full disk or a stray edit left damaged.
//!
//! Why (issue 21): nothing was fsynced before the rename, so after a power loss `latest` could
//! name a directory of zero-filled files, which then panicked or resumed a different run.
//! Files and directories are now fsynced before and after the rename, and resume checks the
//! manifest and falls back to the previous checkpoint, naming what was wrong. CRC-32 (the
//! `crc32fast` crate, already in the build through zip/png) detects damage; it is no defence
//! against deliberate tampering, which is not the threat here.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{IieError, Result};

pub const MANIFEST_FILE: &str = "manifest.json";

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Entry {
    /// Path relative to the checkpoint directory, `/`-separated.
    pub path: String,
    pub bytes: u64,
    pub crc32: u32,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    pub files: Vec<Entry>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> IieError + '_ {
    move |source| IieError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Every regular file under `dir` (recursively), sorted, without the manifest itself.
fn files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(io(&d))? {
            let path = entry.map_err(io(&d))?.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.file_name().is_some_and(|n| n != MANIFEST_FILE) {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

fn checksum(path: &Path) -> Result<(u64, u32)> {
    let mut file = std::fs::File::open(path).map_err(io(path))?;
    let mut hasher = crc32fast::Hasher::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut bytes = 0u64;
    loop {
        let n = file.read(&mut buf).map_err(io(path))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
        bytes += n as u64;
    }
    Ok((bytes, hasher.finalize()))
}

fn relative(dir: &Path, path: &Path) -> String {
    path.strip_prefix(dir)
        .unwrap_or(path)
        .components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

/// Flushes a file or directory to disk.
pub fn sync(path: &Path) -> Result<()> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(io(path))
}

/// Fsyncs every file under `dir`, then writes and fsyncs the manifest and `dir` itself.
pub fn seal(dir: &Path) -> Result<Manifest> {
    let mut entries = Vec::new();
    for path in files(dir)? {
        sync(&path)?;
        let (bytes, crc32) = checksum(&path)?;
        entries.push(Entry {
            path: relative(dir, &path),
            bytes,
            crc32,
        });
    }
    let manifest = Manifest { files: entries };
    let path = dir.join(MANIFEST_FILE);
    let json = serde_json::to_vec_pretty(&manifest)
        .map_err(|e| IieError::Run(format!("{}: {e}", path.display())))?;
    std::fs::write(&path, json).map_err(io(&path))?;
    sync(&path)?;
    sync(dir)?;
    Ok(manifest)
}

/// What is wrong with the checkpoint in `dir`, if anything: a missing or unreadable manifest,
/// a missing file, or a size or checksum that differs.
pub fn verify(dir: &Path) -> Option<String> {
    let path = dir.join(MANIFEST_FILE);
    let text = match std::fs::read(&path) {
        Ok(t) => t,
        Err(e) => return Some(format!("{}: {e}", path.display())),
    };
    let manifest: Manifest = match serde_json::from_slice(&text) {
        Ok(m) => m,
        Err(e) => return Some(format!("{}: {e}", path.display())),
    };
    for entry in &manifest.files {
        let file = dir.join(&entry.path);
        match checksum(&file) {
            Err(e) => return Some(e.to_string()),
            Ok((bytes, _)) if bytes != entry.bytes => {
                return Some(format!(
                    "{}: {bytes} bytes, the manifest says {}",
                    file.display(),
                    entry.bytes
                ))
            }
            Ok((_, crc)) if crc != entry.crc32 => {
                return Some(format!(
                    "{}: checksum {crc:08x}, the manifest says {:08x}",
                    file.display(),
                    entry.crc32
                ))
            }
            Ok(_) => {}
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_directory_verifies_until_a_byte_changes_or_a_file_goes() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path();
        std::fs::create_dir(d.join("sub")).unwrap();
        std::fs::write(d.join("a.bin"), [1u8, 2, 3]).unwrap();
        std::fs::write(d.join("sub/b.json"), "{}").unwrap();
        let m = seal(d).unwrap();
        let paths: Vec<&str> = m.files.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(paths, ["a.bin", "sub/b.json"]);
        assert_eq!(verify(d), None);
        std::fs::write(d.join("a.bin"), [1u8, 2, 4]).unwrap();
        assert!(verify(d).is_some_and(|w| w.contains("checksum")));
        std::fs::write(d.join("a.bin"), [0u8; 3]).unwrap();
        assert!(verify(d).is_some_and(|w| w.contains("a.bin")));
        std::fs::write(d.join("a.bin"), [1u8, 2, 3]).unwrap();
        assert_eq!(verify(d), None);
        std::fs::remove_file(d.join("sub/b.json")).unwrap();
        assert!(verify(d).is_some_and(|w| w.contains("b.json")));
        std::fs::remove_file(d.join(MANIFEST_FILE)).unwrap();
        assert!(verify(d).is_some_and(|w| w.contains(MANIFEST_FILE)));
    }
}
