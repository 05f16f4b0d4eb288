//! The fleet's configuration files: JSON5 with comments, every key
//! optional (the type's `Default` fills the rest), read the same way by
//! the coordinator and the agent. A type error names its key; a file's
//! errors name the file.

use std::path::Path;

use serde::de::DeserializeOwned;

/// Parses a JSON5 text into `T`.
pub fn parse_json5<T: DeserializeOwned>(text: &str) -> Result<T, String> {
    // Through a JSON value so that a type error names its key.
    let value: serde_json::Value = json5::from_str(text).map_err(|e| format!("not JSON5: {e}"))?;
    serde_path_to_error::deserialize(value).map_err(|e| format!("{}: {}", e.path(), e.inner()))
}

/// Reads `path` and parses it with `parse` (which also checks the values);
/// an error is prefixed with the file's path.
pub fn read_with<T>(path: &Path, parse: impl FnOnce(&str) -> Result<T, String>) -> Result<T, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    parse(&text).map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Deserialize, Default)]
    #[serde(default, deny_unknown_fields)]
    struct Sample {
        period_ms: u64,
        name: String,
    }

    #[test]
    fn keys_are_optional_and_errors_name_the_key_or_the_file() {
        assert_eq!(parse_json5::<Sample>("{ // a comment\n period_ms: 5 }").unwrap(), Sample { period_ms: 5, name: String::new() });
        let err = parse_json5::<Sample>("{ period_ms: \"soon\" }").unwrap_err();
        assert!(err.starts_with("period_ms:"), "{err}");
        assert!(parse_json5::<Sample>("{ other: 1 }").unwrap_err().contains("other"));
        let err = read_with(Path::new("/nonexistent/agent.json5"), parse_json5::<Sample>).unwrap_err();
        assert!(err.starts_with("/nonexistent/agent.json5:"), "{err}");
    }
}
