//! Validation of inbound data: every message decoded from the network or a
//! file is checked before it touches state.

use thiserror::Error;

/// Why a value was rejected. The `field` names the offending part so that an
/// operator reading a log can find it.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ValidationError {
    #[error("{field}: must not be empty")]
    Empty { field: &'static str },
    #[error("{field}: {len} characters, at most {max} allowed")]
    TooLong { field: &'static str, len: usize, max: usize },
    #[error("{field}: character {ch:?} not allowed (use letters, digits, '-', '_' or '.')")]
    BadChar { field: &'static str, ch: char },
    #[error("{field}: {value} is not a finite number")]
    NotFinite { field: &'static str, value: f64 },
    #[error("{field}: {value} outside {min}..={max}")]
    OutOfRange { field: &'static str, value: f64, min: f64, max: f64 },
    #[error("{field}: {count} items, at most {max} allowed")]
    TooMany { field: &'static str, count: usize, max: usize },
    #[error("{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
}

/// Implemented by every type that can arrive from outside the process.
pub trait Validate {
    fn validate(&self) -> Result<(), ValidationError>;
}

impl<T: Validate> Validate for Vec<T> {
    fn validate(&self) -> Result<(), ValidationError> {
        self.iter().try_for_each(Validate::validate)
    }
}

impl<T: Validate> Validate for Option<T> {
    fn validate(&self) -> Result<(), ValidationError> {
        self.as_ref().map_or(Ok(()), Validate::validate)
    }
}

pub(crate) fn finite(field: &'static str, value: f64) -> Result<(), ValidationError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ValidationError::NotFinite { field, value })
    }
}

pub(crate) fn in_range(field: &'static str, value: f64, min: f64, max: f64) -> Result<(), ValidationError> {
    finite(field, value)?;
    if value < min || value > max {
        return Err(ValidationError::OutOfRange { field, value, min, max });
    }
    Ok(())
}

pub(crate) fn bounded_len(field: &'static str, count: usize, max: usize) -> Result<(), ValidationError> {
    if count > max {
        return Err(ValidationError::TooMany { field, count, max });
    }
    Ok(())
}

/// A PEM document (certificate, signing request): bounded ASCII lines
/// between BEGIN and END markers.
pub(crate) fn pem(field: &'static str, value: &str, max: usize) -> Result<(), ValidationError> {
    if value.len() > max {
        return Err(ValidationError::TooLong { field, len: value.len(), max });
    }
    if let Some(ch) = value.chars().find(|c| !(c.is_ascii_graphic() || matches!(c, ' ' | '\n' | '\r'))) {
        return Err(ValidationError::BadChar { field, ch });
    }
    if !value.trim_start().starts_with("-----BEGIN ") || !value.trim_end().ends_with("-----") {
        return Err(ValidationError::Invalid { field, reason: "not a PEM document".into() });
    }
    Ok(())
}

/// A free-text field (product name, failure reason): non-empty, bounded, no
/// control characters.
pub(crate) fn text(field: &'static str, value: &str, max: usize) -> Result<(), ValidationError> {
    if value.trim().is_empty() {
        return Err(ValidationError::Empty { field });
    }
    let len = value.chars().count();
    if len > max {
        return Err(ValidationError::TooLong { field, len, max });
    }
    if let Some(ch) = value.chars().find(|c| c.is_control()) {
        return Err(ValidationError::BadChar { field, ch });
    }
    Ok(())
}
