//! The Zenoh link of shelf-fleet, used by both sides: the coordinator (a
//! router), its operator tools and the robot agents (clients).
//!
//! Layout:
//! - [`config`]: session configurations, with the link's defaults named in
//!   one place ([`config::DEFAULT_LEASE_MS`]): scouting off, so a session
//!   reaches only the endpoints it is given.
//! - [`config_file`]: the JSON5 configuration files both sides read.
//! - [`credentials`]: credential bundles (CA, certificate, key, identity,
//!   endpoints) for the mutual-TLS link.
//! - [`query`]: one query and its reply: the get, its timeout and grace,
//!   the strict decode; [`query::request`] for the coordinator's API, typed
//!   by the reply it expects.
//! - [`process`]: the shared `main` of the binaries (clean error exits).
//! - [`error`]: the link's error type, [`LinkError`].

pub mod config;
pub mod config_file;
pub mod credentials;
pub mod error;
pub mod process;
pub mod query;

pub use config::{
    chain_router_config, client_config, open_client, open_client_within, router_config, RouterSecurity, DEFAULT_FENCE_PERIOD_MS, DEFAULT_LEASE_MS,
};
pub use credentials::{BundleInfo, Credentials, Identity};
pub use error::LinkError;
pub use query::{query, request, request_on, request_reply, request_reply_on};
