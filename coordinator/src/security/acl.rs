//! The fleet link's access control, as Zenoh's own `access_control` block:
//! everything is denied unless a rule allows it, and each member is a
//! subject by its certificate's common name. A robot may publish its state,
//! declare its liveliness token and teaching queryable, and query the
//! coordinator, each only on its own keys; it may receive only its own
//! commands and the fleet prior. Operator credentials may query the
//! coordinator's API. Only the coordinator (the router's own session,
//! which access control does not filter) publishes commands, programs and
//! the prior. A credential not listed (a revoked one) can do nothing.
//!
//! Zenoh reads this block when the router session opens; the coordinator
//! reopens its router session with a new block when a member is enrolled
//! or revoked (see the server).

use protocol::keys::{ChainChannel, ChainKey, Channel, RobotKey, COORDINATOR_API, FLEET_PRIOR};
use protocol::{CredentialRecord, Member};
use serde_json::{json, Value};

/// A rule the caller adds for every operator credential (the fleet
/// benchmark's round-trip keys).
#[derive(Debug, Clone)]
pub struct ExtraRule {
    pub flows: Vec<&'static str>,
    pub messages: Vec<&'static str>,
    pub key_exprs: Vec<String>,
}

struct Rules {
    rules: Vec<Value>,
    policies: Vec<Value>,
}

impl Rules {
    /// A rule allowing `messages` in `flows` on `keys`, named after `subject`.
    fn allow(&mut self, subject: &str, flows: &[&str], messages: &[&str], keys: &[String]) -> String {
        let id = format!("{subject}-rule-{}", self.rules.len());
        self.rules.push(json!({ "id": id, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": keys }));
        id
    }
}

fn robot_rules(r: &mut Rules, subject: &str, robot: &protocol::RobotId, store: &protocol::StoreId) -> Vec<String> {
    let own = |c| RobotKey::new(store, robot, c).to_string();
    let to_coordinator: Vec<String> = [Channel::State, Channel::Event, Channel::Api].into_iter().map(Channel::all_robots).collect();
    vec![
        r.allow(subject, &["ingress"], &["put", "delete"], &[own(Channel::State)]),
        r.allow(subject, &["ingress"], &["query"], &[own(Channel::Event), own(Channel::Api)]),
        r.allow(subject, &["egress"], &["reply"], &[own(Channel::Event), own(Channel::Api)]),
        r.allow(subject, &["ingress"], &["declare_subscriber"], &[own(Channel::Command), FLEET_PRIOR.into()]),
        r.allow(subject, &["egress"], &["put", "delete"], &[own(Channel::Command), FLEET_PRIOR.into()]),
        r.allow(subject, &["ingress"], &["liveliness_token"], &[own(Channel::Alive)]),
        r.allow(subject, &["ingress"], &["declare_queryable", "reply"], &[own(Channel::Teach)]),
        r.allow(subject, &["egress"], &["query"], &[own(Channel::Teach)]),
        // The coordinator's own declarations, so the robot's session knows
        // where its publications and queries go.
        r.allow(subject, &["egress"], &["declare_subscriber", "declare_queryable"], &to_coordinator),
    ]
}

fn operator_rules(r: &mut Rules, subject: &str, extra: &[ExtraRule]) -> Vec<String> {
    let api = vec![COORDINATOR_API.to_string()];
    let mut ids = vec![r.allow(subject, &["ingress"], &["query"], &api), r.allow(subject, &["egress"], &["reply", "declare_queryable"], &api)];
    for e in extra {
        ids.push(r.allow(subject, &e.flows, &e.messages, &e.key_exprs));
    }
    ids
}

/// The `access_control` block admitting exactly the credentials in
/// `active` (not revoked).
pub fn access_control(active: &[CredentialRecord], extra: &[ExtraRule]) -> Value {
    let mut r = Rules { rules: Vec::new(), policies: Vec::new() };
    let mut subjects = Vec::new();
    for (i, credential) in active.iter().filter(|c| c.revoked_ms.is_none()).enumerate() {
        let subject = format!("member-{i}");
        let rules = match &credential.member {
            Member::Robot { robot, store } => robot_rules(&mut r, &subject, robot, store),
            Member::Operator(_) => operator_rules(&mut r, &subject, extra),
            // A site credential is for the chain router only.
            Member::Site(_) => continue,
        };
        subjects.push(json!({ "id": subject, "cert_common_names": [credential.common_name] }));
        r.policies.push(json!({ "id": format!("policy-{i}"), "rules": rules, "subjects": [subject] }));
    }
    json!({ "enabled": true, "default_permission": "deny", "rules": r.rules, "subjects": subjects, "policies": r.policies })
}

/// A site on headquarters' chain router (the store's own chain router
/// links to it): it may announce and publish versions only under its own
/// name, answer queries on its own library key, ask any site's library
/// and hear the hubs' announcements and every site's versions. Nothing
/// else: no robot key, no other site's name.
fn site_rules(r: &mut Rules, subject: &str, site: &protocol::StoreId) -> Vec<String> {
    let own = |c| ChainKey::new(site, c).to_string();
    let every = |c: ChainChannel| c.all_sites();
    vec![
        r.allow(subject, &["ingress"], &["put"], &[own(ChainChannel::Announce), own(ChainChannel::Version)]),
        r.allow(subject, &["egress"], &["put"], &[every(ChainChannel::Hub), every(ChainChannel::Version)]),
        r.allow(subject, &["ingress"], &["declare_subscriber"], &[every(ChainChannel::Hub), every(ChainChannel::Version)]),
        r.allow(subject, &["egress"], &["declare_subscriber"], &[every(ChainChannel::Announce), every(ChainChannel::Version)]),
        r.allow(subject, &["ingress"], &["declare_queryable", "reply"], &[own(ChainChannel::Library)]),
        r.allow(subject, &["egress"], &["query"], &[own(ChainChannel::Library)]),
        r.allow(subject, &["ingress"], &["query"], &[every(ChainChannel::Library)]),
        r.allow(subject, &["egress"], &["reply", "declare_queryable"], &[every(ChainChannel::Library)]),
    ]
}

/// The chain router's `access_control` block: exactly the site
/// credentials in `active` (not revoked), each to its own name.
pub fn chain_access_control(active: &[CredentialRecord]) -> Value {
    let mut r = Rules { rules: Vec::new(), policies: Vec::new() };
    let mut subjects = Vec::new();
    for (i, credential) in active.iter().filter(|c| c.revoked_ms.is_none()).enumerate() {
        let Member::Site(site) = &credential.member else { continue };
        let subject = format!("site-{i}");
        subjects.push(json!({ "id": subject, "cert_common_names": [credential.common_name] }));
        let rules = site_rules(&mut r, &subject, site);
        r.policies.push(json!({ "id": format!("policy-{i}"), "rules": rules, "subjects": [subject] }));
    }
    json!({ "enabled": true, "default_permission": "deny", "rules": r.rules, "subjects": subjects, "policies": r.policies })
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::*;

    fn robot(name: &str, generation: u32, revoked: bool) -> CredentialRecord {
        CredentialRecord {
            member: Member::Robot { robot: RobotId::new(name).unwrap(), store: StoreId::new("store-a").unwrap() },
            generation,
            common_name: format!("robot.store-a.{name}.g{generation}"),
            issued_ms: 1,
            revoked_ms: revoked.then_some(2),
        }
    }

    /// The block is one Zenoh accepts, and it names exactly the members
    /// not revoked.
    #[test]
    fn the_block_parses_as_zenoh_config_and_leaves_revoked_members_out() {
        let block = access_control(&[robot("fetch-1", 1, true), robot("fetch-1", 2, false), robot("fetch-2", 1, false)], &[]);
        let mut config = zenoh::Config::default();
        config.insert_json5("access_control", &block.to_string()).expect("zenoh accepts the block");
        let names: Vec<&str> = block["subjects"].as_array().unwrap().iter().map(|s| s["cert_common_names"][0].as_str().unwrap()).collect();
        assert_eq!(names, ["robot.store-a.fetch-1.g2", "robot.store-a.fetch-2.g1"]);
        let text = block.to_string();
        assert!(text.contains("shelf/store-a/robot/fetch-2/state") && !text.contains("fetch-1/state\",\"shelf/store-a/robot/fetch-2"));
    }

    /// Sites are admitted on the chain router only, each to its own name;
    /// robots there, and sites on the fleet link, get nothing.
    #[test]
    fn a_site_is_on_the_chain_router_only_and_speaks_for_itself() {
        let site = CredentialRecord {
            member: Member::Site(StoreId::new("store-b").unwrap()),
            generation: 1,
            common_name: "site.store-b.g1".into(),
            issued_ms: 1,
            revoked_ms: None,
        };
        let chain = chain_access_control(&[robot("fetch-1", 1, false), site.clone()]);
        let mut config = zenoh::Config::default();
        config.insert_json5("access_control", &chain.to_string()).expect("zenoh accepts the block");
        let names: Vec<&str> = chain["subjects"].as_array().unwrap().iter().map(|s| s["cert_common_names"][0].as_str().unwrap()).collect();
        assert_eq!(names, ["site.store-b.g1"]);
        let puts: Vec<&Value> = chain["rules"].as_array().unwrap().iter().filter(|r| r["flows"][0] == "ingress" && r["messages"][0] == "put").collect();
        assert_eq!(puts.len(), 1);
        assert_eq!(puts[0]["key_exprs"], json!(["shelf/chain/store-b/announce", "shelf/chain/store-b/version"]));
        let fleet = access_control(&[site], &[]);
        assert!(fleet["subjects"].as_array().unwrap().is_empty(), "{fleet}");
    }
}
