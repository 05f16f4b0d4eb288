//! Zenoh key expressions: spelled here and nowhere else.
//!
//! ```text
//! shelf/<store>/robot/<robot>/state     robot → coordinator, periodic state
//! shelf/<store>/robot/<robot>/event     robot → coordinator, job reports
//! shelf/<store>/robot/<robot>/command   coordinator → robot
//! shelf/<store>/robot/<robot>/alive     the robot's liveliness token
//! shelf/<store>/robot/<robot>/teach     the robot's teaching-session queryable
//! shelf/<store>/robot/<robot>/api       the coordinator's queryable for that robot's requests
//! shelf/coordinator/api                 the coordinator's request queryable (operators)
//! shelf/fleet/prior                     coordinator → agents, the learned prior
//! shelf/chain/<site>/announce           a store → the hubs, its library's fingerprint, prior revision, summary
//! shelf/chain/<site>/hub                a hub (headquarters) → every site, the same
//! shelf/chain/<site>/version            site → chain, a program version it just stored
//! shelf/chain/<site>/library            the site's queryable: its index, versions, counts
//! ```
//!
//! The `chain` keys travel on the chain's own session (a router per site,
//! linked over the WAN), never on a store's robot link.
//!
//! Like zenoh's `kedefine!` formats, each key is a typed value with one
//! `Display` (to build it) and one `parse` (to read it back), so a key is
//! never assembled by hand. Ids cannot contain '/', '*', '$', '?' or '#'
//! (see [`crate::ids`]), so every formatted key is a valid, wildcard-free
//! key expression. (Zenoh's own `kedefine!` is behind its unstable feature;
//! this keeps protocol/ free of zenoh.)

use std::fmt;

use crate::ids::{RobotId, StoreId};
use crate::validate::ValidationError;

/// The root of every key.
pub const ROOT: &str = "shelf";
/// The coordinator's API queryable.
pub const COORDINATOR_API: &str = "shelf/coordinator/api";
/// Where the coordinator publishes the fleet prior (a `Reply::Prior`).
pub const FLEET_PRIOR: &str = "shelf/fleet/prior";

/// What a site publishes or answers to the rest of the chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ChainChannel {
    /// A store's announcement, heard by the hubs only.
    Announce,
    /// A hub's (headquarters') announcement, heard by every site: a store
    /// keeps in step with the hub, not with every other store, so what a
    /// store's WAN link carries does not grow with the chain.
    Hub,
    Version,
    Library,
}

impl ChainChannel {
    pub const ALL: [ChainChannel; 4] = [ChainChannel::Announce, ChainChannel::Hub, ChainChannel::Version, ChainChannel::Library];

    pub fn as_str(self) -> &'static str {
        match self {
            ChainChannel::Announce => "announce",
            ChainChannel::Hub => "hub",
            ChainChannel::Version => "version",
            ChainChannel::Library => "library",
        }
    }

    /// The key expression matching this channel of every site.
    pub fn all_sites(self) -> String {
        format!("{ROOT}/chain/*/{}", self.as_str())
    }
}

/// `shelf/chain/<site>/<channel>`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ChainKey {
    pub site: StoreId,
    pub channel: ChainChannel,
}

impl ChainKey {
    pub fn new(site: &StoreId, channel: ChainChannel) -> Self {
        ChainKey { site: site.clone(), channel }
    }

    /// Reads a concrete key back; anything else is an error naming the key.
    pub fn parse(key: &str) -> Result<Self, ValidationError> {
        let bad = |reason: &str| ValidationError::Invalid { field: "key", reason: format!("{key:?}: {reason}") };
        let parts: Vec<&str> = key.split('/').collect();
        let [root, chain_word, site, channel] = parts.as_slice() else {
            return Err(bad("expected shelf/chain/<site>/<channel>"));
        };
        if *root != ROOT || *chain_word != "chain" {
            return Err(bad("expected shelf/chain/<site>/<channel>"));
        }
        let channel = ChainChannel::ALL.into_iter().find(|c| c.as_str() == *channel).ok_or_else(|| bad("unknown channel"))?;
        Ok(ChainKey { site: StoreId::new(*site)?, channel })
    }
}

impl fmt::Display for ChainKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{ROOT}/chain/{}/{}", self.site, self.channel.as_str())
    }
}

/// The per-robot channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    State,
    Event,
    Command,
    Alive,
    Teach,
    /// The robot's own requests (programs, the prior): on a key of its own,
    /// so the link's access control knows who asks.
    Api,
}

impl Channel {
    pub const ALL: [Channel; 6] = [Channel::State, Channel::Event, Channel::Command, Channel::Alive, Channel::Teach, Channel::Api];

    pub fn as_str(self) -> &'static str {
        match self {
            Channel::State => "state",
            Channel::Event => "event",
            Channel::Command => "command",
            Channel::Alive => "alive",
            Channel::Teach => "teach",
            Channel::Api => "api",
        }
    }

    /// The key expression matching this channel of every robot in every store.
    pub fn all_robots(self) -> String {
        format!("{ROOT}/*/robot/*/{}", self.as_str())
    }
}

/// `shelf/<store>/robot/<robot>/<channel>`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct RobotKey {
    pub store: StoreId,
    pub robot: RobotId,
    pub channel: Channel,
}

impl RobotKey {
    pub fn new(store: &StoreId, robot: &RobotId, channel: Channel) -> Self {
        RobotKey { store: store.clone(), robot: robot.clone(), channel }
    }

    /// Reads a concrete key back; anything that is not exactly this format
    /// is an error naming the key.
    pub fn parse(key: &str) -> Result<Self, ValidationError> {
        let bad = |reason: &str| ValidationError::Invalid { field: "key", reason: format!("{key:?}: {reason}") };
        let parts: Vec<&str> = key.split('/').collect();
        let [root, store, robot_word, robot, channel] = parts.as_slice() else {
            return Err(bad("expected shelf/<store>/robot/<robot>/<channel>"));
        };
        if *root != ROOT || *robot_word != "robot" {
            return Err(bad("expected shelf/<store>/robot/<robot>/<channel>"));
        }
        let channel = Channel::ALL.into_iter().find(|c| c.as_str() == *channel).ok_or_else(|| bad("unknown channel"))?;
        Ok(RobotKey { store: StoreId::new(*store)?, robot: RobotId::new(*robot)?, channel })
    }
}

impl fmt::Display for RobotKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{ROOT}/{}/robot/{}/{}", self.store, self.robot, self.channel.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_keys_round_trip() {
        let store = StoreId::new("store-a").unwrap();
        let robot = RobotId::new("fetch-1").unwrap();
        for channel in Channel::ALL {
            let key = RobotKey::new(&store, &robot, channel);
            let text = key.to_string();
            assert_eq!(RobotKey::parse(&text).unwrap(), key);
        }
        assert_eq!(RobotKey::new(&store, &robot, Channel::State).to_string(), "shelf/store-a/robot/fetch-1/state");
    }

    #[test]
    fn chain_keys_round_trip_and_reject_the_rest() {
        let site = StoreId::new("store-a").unwrap();
        for channel in ChainChannel::ALL {
            let key = ChainKey::new(&site, channel);
            assert_eq!(ChainKey::parse(&key.to_string()).unwrap(), key);
        }
        assert_eq!(ChainKey::new(&site, ChainChannel::Announce).to_string(), "shelf/chain/store-a/announce");
        for bad in ["shelf/chain/store-a", "shelf/chain/*/announce", "shelf/store-a/robot/x/state", "shelf/chain/a/b/announce", "shelf/chain/a/prior"] {
            assert!(ChainKey::parse(bad).is_err(), "{bad:?} accepted");
        }
        // A robot's key never matches a chain channel, nor the reverse.
        assert!(RobotKey::parse("shelf/chain/store-a/announce").is_err());
    }

    #[test]
    fn malformed_keys_are_rejected() {
        for bad in [
            "",
            "shelf",
            "shelf/a/robot/b",
            "shelf/a/robot/b/c",
            "x/a/robot/b/state",
            "shelf/a/bot/b/state",
            "shelf/a/robot/b/state/x",
            "shelf/*/robot/b/state",
        ] {
            assert!(RobotKey::parse(bad).is_err(), "{bad:?} accepted");
        }
    }
}
