//! The model file: versioned, checksummed, written atomically.
//!
//! Layout (all integers little-endian):
//!
//! | bytes  | content |
//! |--------|---------|
//! | 0..8   | magic `TRAVBRCH` |
//! | 8..12  | format version (`u32`, currently 1) |
//! | 12..20 | payload length in bytes (`u64`) |
//! | 20..24 | CRC-32 (IEEE) of the payload |
//! | 24..   | payload: the model (parameters, counters, whole CF-tree) in postcard encoding |
//!
//! The payload holds the whole CF-tree (not only the centres), so a model that is
//! saved, loaded and fed more samples ends exactly where one never saved would.
//! Writing goes to a temporary file in the same folder, is flushed to disk, then
//! renamed over the target: a crash leaves either the old file or the new one.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::birch::{Birch, BirchParams};
use crate::error::BirchError;
use crate::tree::CfTree;

const MAGIC: &[u8; 8] = b"TRAVBRCH";
pub const FORMAT_VERSION: u32 = 1;
const HEADER: usize = 24;

#[derive(Serialize, Deserialize)]
struct ModelFile {
    params: BirchParams,
    samples_seen: u64,
    rebuilds: u32,
    tree: CfTree,
}

fn bad(path: &Path, reason: impl Into<String>) -> BirchError {
    BirchError::BadFile {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// The file a chain of symbolic links ends at (the path itself when it is none, or
/// when a link is broken: then the link's own target is written).
fn follow_links(path: &Path) -> PathBuf {
    let mut at = path.to_path_buf();
    for _ in 0..40 {
        let is_link = std::fs::symlink_metadata(&at).is_ok_and(|m| m.file_type().is_symlink());
        let Some(target) = is_link.then(|| std::fs::read_link(&at).ok()).flatten() else {
            break;
        };
        at = match at.parent() {
            Some(dir) if target.is_relative() => dir.join(target),
            _ => target,
        };
    }
    at
}

/// Removes `prefix<pid>` files of processes that no longer run (a save killed between
/// create and rename). Where process ids cannot be checked (no `/proc`), none is.
fn remove_stale_temporaries(dir: &Path, prefix: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(|n| n.strip_prefix(prefix)) else {
            continue;
        };
        let gone = pid.parse::<u32>().is_ok_and(|pid| {
            pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists()
        });
        if gone {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

impl Birch {
    /// The model as file bytes (header + payload).
    pub fn to_bytes(&self) -> Vec<u8> {
        let file = ModelFile {
            params: self.params,
            samples_seen: self.samples_seen,
            rebuilds: self.rebuilds,
            tree: self.tree.clone(),
        };
        // Serialising plain numbers and vectors into a Vec cannot fail.
        let payload = postcard::to_stdvec(&file).unwrap_or_default();
        let mut out = Vec::with_capacity(HEADER + payload.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        out
    }

    /// Parses file bytes; `path` only names the source in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, BirchError> {
        if bytes.len() < HEADER {
            return Err(bad(
                path,
                format!(
                    "truncated: {} bytes, the header alone is {HEADER}",
                    bytes.len()
                ),
            ));
        }
        if &bytes[..8] != MAGIC {
            return Err(bad(path, "not a trav BIRCH model (wrong magic bytes)"));
        }
        let word =
            |r: std::ops::Range<usize>| -> [u8; 4] { bytes[r].try_into().unwrap_or_default() };
        let version = u32::from_le_bytes(word(8..12));
        if version != FORMAT_VERSION {
            return Err(bad(
                path,
                format!("format version {version}, this build reads version {FORMAT_VERSION}"),
            ));
        }
        let len = u64::from_le_bytes(bytes[12..20].try_into().unwrap_or_default());
        let payload = &bytes[HEADER..];
        if payload.len() as u64 != len {
            return Err(bad(
                path,
                format!(
                    "truncated or padded: payload is {} bytes, header says {len}",
                    payload.len()
                ),
            ));
        }
        let crc = u32::from_le_bytes(word(20..24));
        if crc32fast::hash(payload) != crc {
            return Err(bad(path, "checksum mismatch: the file is corrupted"));
        }
        let file: ModelFile = postcard::from_bytes(payload)
            .map_err(|e| bad(path, format!("cannot decode payload: {e}")))?;
        file.params
            .validate()
            .map_err(|e| bad(path, e.to_string()))?;
        file.tree.validate().map_err(|e| bad(path, e))?;
        if file.tree.branching_factor != file.params.branching_factor {
            return Err(bad(
                path,
                "tree and parameters disagree on the branching factor",
            ));
        }
        let mut tree = file.tree;
        tree.rebuild_mirrors();
        Ok(Birch::from_parts(
            tree,
            file.params,
            file.samples_seen,
            file.rebuilds,
        ))
    }

    /// Writes the model atomically (temporary file, fsync, rename). A symbolic link is
    /// written through (its target replaced, the link kept), an existing file keeps its
    /// permissions, and temporary files that killed saves left behind are removed.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), BirchError> {
        let path = &follow_links(path.as_ref());
        let io = |action: &'static str, p: &Path| {
            let p = p.to_path_buf();
            move |source| BirchError::Io {
                action,
                path: p,
                source,
            }
        };
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = path
            .file_name()
            .ok_or_else(|| bad(path, "the path names no file"))?;
        let prefix = format!(".{}.tmp-", name.to_string_lossy());
        remove_stale_temporaries(&dir, &prefix);
        let tmp = dir.join(format!("{prefix}{}", std::process::id()));
        let permissions = std::fs::metadata(path).ok().map(|m| m.permissions());
        let result = (|| {
            let mut f = std::fs::File::create(&tmp).map_err(io("create", &tmp))?;
            if let Some(p) = permissions {
                f.set_permissions(p)
                    .map_err(io("keep the permissions of", path))?;
            }
            f.write_all(&self.to_bytes()).map_err(io("write", &tmp))?;
            f.sync_all().map_err(io("sync", &tmp))?;
            std::fs::rename(&tmp, path).map_err(io("rename into place", path))?;
            if let Ok(d) = std::fs::File::open(&dir) {
                let _ = d.sync_all(); // best effort: not every filesystem syncs folders
            }
            Ok(())
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result
    }

    pub fn load(path: impl AsRef<Path>) -> Result<Self, BirchError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| BirchError::Io {
            action: "read",
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// [`load`](Self::load), refusing a model of another dimension.
    pub fn load_with_dim(path: impl AsRef<Path>, dim: usize) -> Result<Self, BirchError> {
        let model = Self::load(&path)?;
        if model.dim() != dim {
            return Err(bad(
                path.as_ref(),
                format!("model has dimension {}, expected {dim}", model.dim()),
            ));
        }
        Ok(model)
    }
}
