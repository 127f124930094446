//! store::container: the one binary container of the SFA model and the agent checkpoint.
//!
//! ```text
//! offset   size  content (integers little-endian)
//! 0        8     magic (one per kind of file)
//! 8        4     format version (u32)
//! 12       8     H = header length (u64)
//! 20       8     P = payload length (u64)
//! 28       H     header (JSON)
//! 28+H     P     payload (binary)
//! 28+H+P   32    SHA-256 of bytes [0, 28+H+P)
//! ```
//! Reading checks the magic, the version, the lengths against the file size and the checksum
//! before anything is parsed, so a damaged file is an error, never a panic or a huge allocation.

use sha2::{Digest, Sha256};

/// The fixed part before the header.
const PREFIX: usize = 8 + 4 + 8 + 8;
/// The checksum after the payload.
const SUM: usize = 32;

/// What kind of container a file is.
#[derive(Clone, Copy, Debug)]
pub struct Kind {
    /// Its first eight bytes.
    pub magic: &'static [u8; 8],
    /// The format version this build writes and reads.
    pub version: u32,
    /// What it is, for messages ("an sfa-icac SFA model").
    pub what: &'static str,
}

/// Why bytes are not a valid container of a kind.
#[derive(Debug, thiserror::Error)]
pub enum ContainerError {
    /// Another kind of file.
    #[error("bad magic: not {what} (it does not start with {expected:?})")]
    NotThisKind {
        /// What was expected.
        what: &'static str,
        /// The magic, as text.
        expected: String,
    },
    /// Cut short.
    #[error("{0}")]
    Truncated(String),
    /// Written by another format version.
    #[error("format version {found}, this build reads version {expected}")]
    Version {
        /// The file's version.
        found: u32,
        /// This build's.
        expected: u32,
    },
    /// The right size but damaged.
    #[error("{0}")]
    Corrupt(String),
}

/// The two parts of a container.
#[derive(Debug)]
pub struct Parts<'a> {
    /// The header (JSON).
    pub header: &'a [u8],
    /// The payload.
    pub payload: &'a [u8],
}

/// A container of `kind` holding `header` and `payload`.
pub fn encode(kind: &Kind, header: &[u8], payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(PREFIX + header.len() + payload.len() + SUM);
    out.extend_from_slice(kind.magic);
    out.extend_from_slice(&kind.version.to_le_bytes());
    out.extend_from_slice(&(header.len() as u64).to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(header);
    out.extend_from_slice(payload);
    let sum = Sha256::digest(&out);
    out.extend_from_slice(&sum);
    out
}

/// The parts of `bytes`, checked to be a whole, undamaged container of `kind`.
pub fn decode<'a>(kind: &Kind, bytes: &'a [u8]) -> Result<Parts<'a>, ContainerError> {
    let len = bytes.len();
    let magic = kind.magic.as_slice();
    if len < magic.len() || &bytes[..magic.len()] != magic {
        if len < magic.len() && bytes == &magic[..len] {
            return Err(ContainerError::Truncated(format!(
                "{len} bytes, shorter than the magic bytes"
            )));
        }
        return Err(ContainerError::NotThisKind {
            what: kind.what,
            expected: String::from_utf8_lossy(magic).into_owned(),
        });
    }
    if len < PREFIX {
        return Err(ContainerError::Truncated(format!(
            "{len} bytes, shorter than the {PREFIX}-byte header"
        )));
    }
    let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().expect("8 bytes"));
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != kind.version {
        return Err(ContainerError::Version {
            found: version,
            expected: kind.version,
        });
    }
    let (h, p) = (u64_at(12), u64_at(20));
    let total = (PREFIX as u64 + SUM as u64)
        .checked_add(h)
        .and_then(|v| v.checked_add(p));
    match total {
        Some(t) if t == len as u64 => {}
        Some(t) if t > len as u64 => {
            return Err(ContainerError::Truncated(format!(
                "length mismatch: the header announces {h} + {p} bytes, which need a \
                 {t}-byte file; it has {len}"
            )))
        }
        Some(t) => {
            return Err(ContainerError::Corrupt(format!(
                "length mismatch: {} bytes after the checksum",
                len as u64 - t
            )))
        }
        None => {
            return Err(ContainerError::Corrupt(format!(
                "length mismatch: the header announces {h} + {p} bytes"
            )))
        }
    }
    let body = len - SUM;
    if Sha256::digest(&bytes[..body]).as_slice() != &bytes[body..] {
        return Err(ContainerError::Corrupt("SHA-256 checksum mismatch".into()));
    }
    let h_end = PREFIX + h as usize;
    Ok(Parts {
        header: &bytes[PREFIX..h_end],
        payload: &bytes[h_end..body],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: Kind = Kind {
        magic: b"TESTKIND",
        version: 3,
        what: "a test container",
    };

    #[test]
    fn parts_round_trip_and_every_damage_is_an_error() {
        let good = encode(&K, b"{\"a\":1}", &[1, 2, 3, 4, 5]);
        let p = decode(&K, &good).unwrap();
        assert_eq!(
            (p.header, p.payload),
            (&b"{\"a\":1}"[..], &[1u8, 2, 3, 4, 5][..])
        );
        assert_eq!(good.len(), PREFIX + 7 + 5 + SUM);
        // Every single-byte change and every cut is refused.
        for at in 0..good.len() {
            let mut bad = good.clone();
            bad[at] ^= 0x01;
            assert!(decode(&K, &bad).is_err(), "byte {at}");
        }
        for cut in 0..good.len() {
            let e = decode(&K, &good[..cut]).unwrap_err();
            assert!(matches!(e, ContainerError::Truncated(_)), "cut {cut}: {e}");
        }
        // Once the lengths are there, the message says what they announce.
        let e = decode(&K, &good[..PREFIX]).unwrap_err().to_string();
        assert!(e.contains("announces 7 + 5 bytes"), "{e}");
        let mut longer = good.clone();
        longer.push(0);
        assert!(matches!(
            decode(&K, &longer),
            Err(ContainerError::Corrupt(_))
        ));
        let other = Kind {
            magic: b"OTHERKND",
            ..K
        };
        assert!(matches!(
            decode(&other, &good),
            Err(ContainerError::NotThisKind { .. })
        ));
        let newer = Kind { version: 4, ..K };
        let e = decode(&newer, &good).unwrap_err().to_string();
        assert!(e.contains("version 3") && e.contains("version 4"), "{e}");
    }

    #[test]
    fn announced_lengths_that_overflow_are_errors() {
        let mut bad = encode(&K, b"{}", b"");
        bad[12..20].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(decode(&K, &bad).is_err());
        bad[12..20].copy_from_slice(&(u64::MAX - 40).to_le_bytes());
        assert!(decode(&K, &bad).is_err());
    }
}
