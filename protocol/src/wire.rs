//! The wire format: a 3-byte header (`b"SF"` and [`PROTOCOL_VERSION`]) then
//! the postcard encoding of one message enum. Decoding is strict: wrong
//! magic, an unknown version, an oversized payload or trailing bytes are all
//! typed errors, never a panic and never a partial value.

use serde::de::DeserializeOwned;
use serde::Serialize;
use thiserror::Error;

use crate::validate::{Validate, ValidationError};

/// Bumped on every incompatible change of any message (2: robot state
/// carries aisle and capabilities; 3: job queries with filters, typed
/// import counts, confirmed teaching replies with the robot's actions;
/// 4: audits report items whose label is turned away).
pub const PROTOCOL_VERSION: u8 = 4;
/// Largest payload accepted (a full program is ~60 KiB; a page of 500 job
/// records is well under this).
pub const MAX_MESSAGE_BYTES: usize = 4 * 1024 * 1024;
const MAGIC: [u8; 2] = *b"SF";
const HEADER_LEN: usize = MAGIC.len() + 1;

#[derive(Debug, Error)]
pub enum WireError {
    #[error("payload of {len} bytes exceeds the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
    #[error("payload too short for the header ({len} bytes)")]
    Truncated { len: usize },
    #[error("not a shelf-fleet message (bad magic bytes)")]
    BadMagic,
    #[error("protocol version {found} not supported (this build speaks {PROTOCOL_VERSION})")]
    UnsupportedVersion { found: u8 },
    #[error("malformed payload: {0}")]
    Malformed(#[from] postcard::Error),
    #[error("{count} trailing bytes after the message")]
    TrailingBytes { count: usize },
    #[error("invalid message: {0}")]
    Invalid(#[from] ValidationError),
}

/// Encodes one message with the header.
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&MAGIC);
    out.push(PROTOCOL_VERSION);
    // Serializing our own types into a Vec cannot fail: they have no maps
    // with non-string keys or unsupported serde features.
    postcard::to_extend(message, out).expect("protocol types always serialize")
}

/// Decodes one message, rejecting anything but exactly one valid encoding.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, WireError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(WireError::TooLarge { len: bytes.len(), max: MAX_MESSAGE_BYTES });
    }
    if bytes.len() < HEADER_LEN {
        return Err(WireError::Truncated { len: bytes.len() });
    }
    if bytes[..2] != MAGIC {
        return Err(WireError::BadMagic);
    }
    if bytes[2] != PROTOCOL_VERSION {
        return Err(WireError::UnsupportedVersion { found: bytes[2] });
    }
    let (value, rest) = postcard::take_from_bytes(&bytes[HEADER_LEN..])?;
    if !rest.is_empty() {
        return Err(WireError::TrailingBytes { count: rest.len() });
    }
    Ok(value)
}

/// [`decode`] followed by [`Validate::validate`]: what every receiver uses.
pub fn decode_valid<T: DeserializeOwned + Validate>(bytes: &[u8]) -> Result<T, WireError> {
    let value: T = decode(bytes)?;
    value.validate()?;
    Ok(value)
}
