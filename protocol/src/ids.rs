//! Identifiers. They appear inside Zenoh key expressions and sled keys, so
//! their alphabet excludes every character with meaning there ('/', '*', '$',
//! '?', '#', '@'), and their length is bounded.

use serde::{Deserialize, Serialize};
use std::fmt;

use crate::validate::{Validate, ValidationError};

/// Longest identifier accepted anywhere.
pub const MAX_ID_LEN: usize = 64;

/// Checks the identifier alphabet: ASCII letters, digits, '-', '_' and '.'
/// (not leading, so that "." and ".." never appear as key chunks).
pub fn check_id(field: &'static str, value: &str) -> Result<(), ValidationError> {
    if value.is_empty() {
        return Err(ValidationError::Empty { field });
    }
    if value.len() > MAX_ID_LEN {
        return Err(ValidationError::TooLong { field, len: value.len(), max: MAX_ID_LEN });
    }
    if let Some(ch) = value.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))) {
        return Err(ValidationError::BadChar { field, ch });
    }
    if value.starts_with('.') {
        return Err(ValidationError::BadChar { field, ch: '.' });
    }
    Ok(())
}

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident, $field:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
        #[serde(transparent)]
        pub struct $name(String);

        impl $name {
            /// Builds a validated identifier.
            pub fn new(value: impl Into<String>) -> Result<Self, ValidationError> {
                let value = value.into();
                check_id($field, &value)?;
                Ok(Self(value))
            }

            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl Validate for $name {
            fn validate(&self) -> Result<(), ValidationError> {
                check_id($field, &self.0)
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl std::str::FromStr for $name {
            type Err = ValidationError;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                Self::new(s)
            }
        }
    };
}

id_type!(
    /// A robot, unique across the fleet (e.g. "fetch-17").
    RobotId,
    "robot id"
);
id_type!(
    /// A store of the chain (e.g. "store-berlin-3").
    StoreId,
    "store id"
);
id_type!(
    /// A restocking job, assigned by the coordinator.
    JobId,
    "job id"
);
id_type!(
    /// A shelf program; its versions share the id.
    ProgramId,
    "program id"
);
id_type!(
    /// The name of an API token or an operator credential (e.g. "night-shift").
    AccessName,
    "access name"
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_reject_key_expression_characters() {
        for bad in ["", "a/b", "a*", "$x", "a?b", "a#", "@a", ".hidden", "a b"] {
            assert!(RobotId::new(bad).is_err(), "{bad:?} accepted");
        }
        assert!(RobotId::new("x".repeat(MAX_ID_LEN + 1)).is_err());
        assert!(RobotId::new("fetch-1.a_b").is_ok());
    }
}
