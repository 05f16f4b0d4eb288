//! The secured benchmark's members: every robot enrolled on the link as
//! itself, and the load process's control session as an operator, each
//! with a bundle under one folder, exactly as `coordinator robot enroll`
//! would write them (the key made here, the coordinator signing the
//! request).

use std::path::{Path, PathBuf};

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::{AccessName, Member};

use super::load::bench_robot;
use super::{PING, PONG, STOP};
use coordinator::error::CoordinatorError;
use coordinator::security::ExtraRule;
use coordinator::server::CoordinatorHandle;

const LOAD_OPERATOR: &str = "bench-load";

pub(super) fn load_dir(dir: &Path) -> PathBuf {
    dir.join(LOAD_OPERATOR)
}

pub(super) fn robot_dir(dir: &Path, robot: &protocol::RobotId) -> PathBuf {
    dir.join("robots").join(robot.as_str())
}

/// What operator credentials may do besides the API: the round trip and
/// the stop signal between the benchmark and its load process.
pub(super) fn round_trip_rules() -> Vec<ExtraRule> {
    vec![ExtraRule {
        flows: vec!["ingress", "egress"],
        messages: vec!["put", "delete", "declare_subscriber"],
        key_exprs: [PING, PONG, STOP].into_iter().map(String::from).collect(),
    }]
}

async fn enroll(coordinator: &CoordinatorHandle, member: Member, dir: &Path) -> Result<(), CoordinatorError> {
    let (csr_pem, key) = coordinator::security::pki::new_request()?;
    match coordinator.call(Request::Enroll { member, csr_pem }).await? {
        Reply::Enrolled(enrolment) => coordinator::security::write_bundle(dir, &enrolment, &key).map(|_| ()),
        other => Err(CoordinatorError::Config(format!("bench enrolment refused: {other:?}"))),
    }
}

/// Enrols `robots` robots and the load operator, bundles under `dir`.
pub(super) async fn enroll_members(coordinator: &CoordinatorHandle, robots: usize, stores: usize, dir: &Path) -> Result<(), CoordinatorError> {
    enroll(coordinator, Member::Operator(AccessName::new(LOAD_OPERATOR).expect("valid name")), &load_dir(dir)).await?;
    for i in 0..robots {
        let robot = bench_robot(i);
        let into = robot_dir(dir, &robot);
        enroll(coordinator, Member::Robot { robot, store: super::bench_store(i, stores) }, &into).await?;
    }
    Ok(())
}
