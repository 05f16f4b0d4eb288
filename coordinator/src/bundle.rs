//! Program bundles: a self-contained JSON file of shelf programs (every
//! version with its provenance), so a chain can move programs between
//! separate installations. Reading a bundle checks everything before any
//! of it is used: a malformed or invalid bundle is rejected whole.

use protocol::{ShelfProgram, Validate};
use serde::{Deserialize, Serialize};

use crate::error::CoordinatorError;

/// The format marker of version 1 bundles.
pub const BUNDLE_FORMAT: &str = "shelf-fleet-bundle/1";
/// Largest bundle file accepted.
pub const MAX_BUNDLE_BYTES: usize = 32 * 1024 * 1024;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProgramBundle {
    pub format: String,
    pub exported_at_ms: u64,
    pub programs: Vec<ShelfProgram>,
}

impl ProgramBundle {
    pub fn new(programs: Vec<ShelfProgram>) -> Self {
        ProgramBundle { format: BUNDLE_FORMAT.into(), exported_at_ms: protocol::now_ms(), programs }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("bundles serialize")
    }

    /// Parses and checks a bundle: format, size, every program valid, no
    /// version twice.
    pub fn from_json(text: &str) -> Result<Self, CoordinatorError> {
        let bad = |m: String| CoordinatorError::Bundle(m);
        if text.len() > MAX_BUNDLE_BYTES {
            return Err(bad(format!("{} bytes, at most {MAX_BUNDLE_BYTES}", text.len())));
        }
        let bundle: ProgramBundle = serde_json::from_str(text).map_err(|e| bad(format!("not a program bundle: {e}")))?;
        if bundle.format != BUNDLE_FORMAT {
            return Err(bad(format!("format {:?}, expected {BUNDLE_FORMAT:?}", bundle.format)));
        }
        if bundle.programs.is_empty() {
            return Err(bad("no programs in the bundle".into()));
        }
        let mut seen = std::collections::BTreeSet::new();
        for program in &bundle.programs {
            program.validate().map_err(|e| bad(format!("{}: {e}", program.reference())))?;
            if !seen.insert(program.reference()) {
                return Err(bad(format!("{} appears twice", program.reference())));
            }
        }
        Ok(bundle)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundles_round_trip_and_bad_ones_are_rejected() {
        let bundle = ProgramBundle::new(vec![protocol::samples::cereal_boxes_program()]);
        let text = bundle.to_json();
        assert_eq!(ProgramBundle::from_json(&text).unwrap(), bundle);
        assert!(ProgramBundle::from_json("{").is_err());
        assert!(ProgramBundle::from_json(&text.replace(BUNDLE_FORMAT, "other/9")).is_err());
        let mut twice = bundle.clone();
        twice.programs.push(twice.programs[0].clone());
        assert!(ProgramBundle::from_json(&twice.to_json()).is_err());
        let mut invalid = bundle.clone();
        invalid.programs[0].goal.columns = 0;
        let err = ProgramBundle::from_json(&invalid.to_json()).unwrap_err();
        assert!(err.to_string().contains("columns"), "{err}");
    }
}
