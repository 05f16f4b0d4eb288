//! The agent's settings, in a file of their own: the commented default
//! file (`config/agent.json5`) is what [`AgentSettings::default`] returns,
//! and the rule that spans processes (the fence period below the link
//! lease) is checked when settings load.

use std::path::Path;
use std::time::Duration;

use serde::Deserialize;

use crate::error::AgentError;

/// The default settings file, with a comment on every key.
pub const DEFAULT_SETTINGS_FILE: &str = include_str!("../../config/agent.json5");

/// What an agent's operator may set; see `config/agent.json5`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentSettings {
    pub state_period_ms: u64,
    pub request_timeout_ms: u64,
    pub give_up_after_ms: u64,
    pub fence_period_ms: u64,
    pub home_aisle: u16,
}

impl Default for AgentSettings {
    fn default() -> Self {
        AgentSettings {
            state_period_ms: 500,
            request_timeout_ms: 5_000,
            give_up_after_ms: 30_000,
            fence_period_ms: fleet_link::DEFAULT_FENCE_PERIOD_MS,
            home_aisle: 1,
        }
    }
}

impl AgentSettings {
    /// Parses a JSON5 settings text and checks its values.
    pub fn from_json5(text: &str) -> Result<Self, AgentError> {
        Self::parse(text).map_err(AgentError::Config)
    }

    pub fn from_file(path: &Path) -> Result<Self, AgentError> {
        fleet_link::config_file::read_with(path, Self::parse).map_err(AgentError::Config)
    }

    fn parse(text: &str) -> Result<Self, String> {
        let settings: AgentSettings = fleet_link::config_file::parse_json5(text)?;
        settings.check().map_err(|e| match e {
            AgentError::Config(m) => m,
            other => other.to_string(),
        })?;
        Ok(settings)
    }

    /// Every value within its range, and the fence period below the lease.
    pub fn check(&self) -> Result<(), AgentError> {
        let bad = |m: String| Err(AgentError::Config(m));
        if !(10..=60_000).contains(&self.state_period_ms) {
            return bad(format!("state_period_ms: {} outside 10..=60000", self.state_period_ms));
        }
        if !(100..=120_000).contains(&self.request_timeout_ms) {
            return bad(format!("request_timeout_ms: {} outside 100..=120000", self.request_timeout_ms));
        }
        if !(1_000..=3_600_000).contains(&self.give_up_after_ms) {
            return bad(format!("give_up_after_ms: {} outside 1000..=3600000", self.give_up_after_ms));
        }
        if self.fence_period_ms == 0 || self.fence_period_ms >= fleet_link::DEFAULT_LEASE_MS {
            return bad(format!(
                "fence_period_ms: {} must be above 0 and below the link lease ({} ms), or a robot cut off could place an item for a job handed on",
                self.fence_period_ms,
                fleet_link::DEFAULT_LEASE_MS
            ));
        }
        if self.home_aisle == 0 {
            return bad("home_aisle: aisles are numbered from 1".into());
        }
        Ok(())
    }

    pub fn state_period(&self) -> Duration {
        Duration::from_millis(self.state_period_ms)
    }

    pub fn request_timeout(&self) -> Duration {
        Duration::from_millis(self.request_timeout_ms)
    }

    pub fn give_up_after(&self) -> Duration {
        Duration::from_millis(self.give_up_after_ms)
    }

    pub fn fence_period(&self) -> Duration {
        Duration::from_millis(self.fence_period_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_file_parses_to_the_built_in_defaults() {
        assert_eq!(AgentSettings::from_json5(DEFAULT_SETTINGS_FILE).unwrap(), AgentSettings::default());
    }

    #[test]
    fn bad_settings_are_clear_errors() {
        for (text, names) in [
            ("{ fence_period_ms: 3000 }", "fence_period_ms"),
            ("{ fence_period_ms: 0 }", "fence_period_ms"),
            ("{ state_period_ms: 1 }", "state_period_ms"),
            ("{ home_aisle: 0 }", "home_aisle"),
            ("{ unknown_key: 1 }", "unknown_key"),
            ("{ request_timeout_ms: \"soon\" }", "request_timeout_ms"),
            ("not json", "not JSON5"),
        ] {
            let err = AgentSettings::from_json5(text).unwrap_err().to_string();
            assert!(err.contains(names), "{text}: {err}");
        }
    }
}
