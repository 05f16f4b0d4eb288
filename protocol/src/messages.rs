//! Messages, grouped by the direction they travel, one file per direction.
//! Each direction has one enum, the unit of [`crate::wire::encode`], so a
//! receiver never guesses the type of a payload.

pub mod client_to_coordinator;
pub mod coordinator_to_client;
pub mod coordinator_to_robot;
pub mod robot_to_coordinator;
pub mod site_to_site;
