//! provenance: what every output records about how it was made (seed, config, crate version,
//! git revision, command line), and the checks on output paths (atomic writes: [`crate::store`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Version of this crate.
pub const CRATE_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Git revision the binary was built from (`-dirty` when the tree had uncommitted changes).
pub const GIT_REVISION: &str = env!("SFA_ICAC_GIT_REV");

/// How an output was made.
#[derive(Clone, Debug)]
pub struct Provenance {
    /// What kind of output ("frames", "agent", ...).
    pub kind: String,
    /// Master seed of the run.
    pub seed: u64,
    /// The full effective config as TOML.
    pub config_toml: String,
    /// Hash of the effective config (see [`crate::config::Config::hash`]).
    pub config_hash: String,
    /// The command line.
    pub command: String,
}

impl Provenance {
    /// The key/value pairs recorded in an output's metadata.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("kind".into(), self.kind.clone());
        m.insert("seed".into(), self.seed.to_string());
        m.insert("config".into(), self.config_toml.clone());
        m.insert("config_hash".into(), self.config_hash.clone());
        m.insert("crate_version".into(), CRATE_VERSION.into());
        m.insert("git_revision".into(), GIT_REVISION.into());
        m.insert("command".into(), self.command.clone());
        m
    }
}

/// The command line of this process, for the record.
pub fn command_line() -> String {
    std::env::args().collect::<Vec<_>>().join(" ")
}

/// SHA-256 of a file's contents, hex, first 16 characters (what agent logs record as
/// `sfa_model_hash`).
pub fn file_hash(path: &Path) -> anyhow::Result<String> {
    use anyhow::Context;
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(crate::config::hash_bytes(&bytes))
}

/// Whether `a` and `b` name the same file (either may not exist yet): their folders resolved
/// (symbolic links, `..`) and their file names compared.
pub fn same_file(a: &Path, b: &Path) -> bool {
    fn resolved(p: &Path) -> Option<PathBuf> {
        if let Ok(c) = p.canonicalize() {
            return Some(c);
        }
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        Some(dir.canonicalize().ok()?.join(p.file_name()?))
    }
    match (resolved(a), resolved(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// An error when an output would overwrite one of the inputs (`what` names the pair).
pub fn ensure_not_input(output: &Path, inputs: &[(&str, &Path)]) -> anyhow::Result<()> {
    for (what, input) in inputs {
        if same_file(output, input) {
            anyhow::bail!(
                "the output {} is the {what} input: choose another output path (it would be \
                 overwritten)",
                output.display()
            );
        }
    }
    Ok(())
}

/// An error unless a file can be created in `dir` (checked before long work, so that a
/// read-only or missing folder fails at once rather than after the training).
pub fn check_writable(dir: &Path) -> anyhow::Result<()> {
    let probe = dir.join(format!(".sfa-icac-write-check-{}", std::process::id()));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => anyhow::bail!("cannot write to the output folder {}: {e}", dir.display()),
    }
}
