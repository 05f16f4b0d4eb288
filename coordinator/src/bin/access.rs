//! The access commands: robot enrolment and revocation, API tokens, and
//! the audit log. They reach the coordinator's API with an operator
//! credential (admins only).

use std::path::PathBuf;

use anyhow::Context;
use clap::Subcommand;
use protocol::{AccessName, Member, RobotId, Role, StoreId};

use crate::operator::Connection;

#[derive(Subcommand, Debug)]
pub enum TokenCmd {
    /// Issue an API token; it is printed once and stored only as its hash.
    Issue {
        /// Who holds it (e.g. night-shift); the name revokes it.
        #[arg(long)]
        name: String,
        /// viewer, operator or admin.
        #[arg(long)]
        role: String,
    },
    /// Revoke a token: requests with it are refused from now on.
    Revoke {
        /// The token's name.
        name: String,
    },
    /// Every token: name, role, when issued (never the secret).
    List,
}

#[derive(Subcommand, Debug)]
pub enum SiteCmd {
    /// At headquarters: a site credential for a store of the chain (its
    /// chain router links with it; the chain's access control lets it
    /// speak only for itself). The key is made on this host.
    Enroll {
        /// The store's site id (its `--site`).
        site: String,
        /// Where to write the credential (default: credentials/site-SITE).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Revoke a site's credential: its chain router is cut off.
    Revoke { site: String },
}

/// `site enroll` and `site revoke`.
pub async fn site(conn: Connection, command: SiteCmd) -> anyhow::Result<()> {
    match command {
        SiteCmd::Enroll { site, out } => {
            let member = Member::Site(StoreId::new(site.clone()).context("site id")?);
            let (csr, key) = coordinator::security::pki::new_request()?;
            let client = conn.client().await?;
            let enrolment = client.enroll(member, csr).await?;
            client.close().await;
            let dir = out.unwrap_or_else(|| PathBuf::from("credentials").join(format!("site-{site}")));
            coordinator::security::write_bundle(&dir, &enrolment, &key)?;
            if conn.json {
                println!("{}", serde_json::json!({ "site": site, "common_name": enrolment.record.common_name, "bundle": dir }));
            } else {
                println!("enrolled site {site} as {}; credentials in {}", enrolment.record.common_name, dir.display());
                let endpoint = enrolment.endpoints.first().cloned().unwrap_or_else(|| "tls/HQ:PORT".into());
                println!("at the store: coordinator serve --site {site} --chain-connect {endpoint} --chain-credentials {}", dir.display());
            }
        }
        SiteCmd::Revoke { site } => {
            let client = conn.client().await?;
            client.revoke(Member::Site(StoreId::new(site.clone()).context("site id")?)).await?;
            client.close().await;
            if conn.json {
                println!("{}", serde_json::json!({ "revoked_site": site }));
            } else {
                println!("revoked site {site}: its chain router is cut off");
            }
        }
    }
    Ok(())
}

/// `robot enroll`: a key and request made here, signed by the coordinator;
/// the key never leaves this host.
pub async fn enroll(conn: Connection, id: String, store: String, out: Option<PathBuf>, replace: bool) -> anyhow::Result<()> {
    let (robot, store) = (RobotId::new(id.clone()).context("robot id")?, StoreId::new(store).context("--store")?);
    let member = Member::Robot { robot: robot.clone(), store: store.clone() };
    let (csr, key) = coordinator::security::pki::new_request()?;
    let client = conn.client().await?;
    if replace {
        for credential in client.credentials().await? {
            match credential.member {
                Member::Robot { robot: r, store: other } if r == robot && other != store && credential.revoked_ms.is_none() => {
                    client.revoke(Member::Robot { robot: robot.clone(), store: other.clone() }).await?;
                    eprintln!("revoked {id}'s credential in {other}");
                }
                _ => {}
            }
        }
    }
    let enrolment = client.enroll(member, csr).await?;
    client.close().await;
    let dir = out.unwrap_or_else(|| PathBuf::from("credentials").join(&id));
    coordinator::security::write_bundle(&dir, &enrolment, &key)?;
    if conn.json {
        println!(
            "{}",
            serde_json::json!({ "robot": id, "common_name": enrolment.record.common_name, "generation": enrolment.record.generation, "bundle": dir })
        );
    } else {
        println!("enrolled {id} as {} (generation {}); credentials in {}", enrolment.record.common_name, enrolment.record.generation, dir.display());
        println!("run it with: robot-agent run --credentials {} --sim", dir.display());
    }
    Ok(())
}

/// `robot revoke`: every credential of the robot, whatever its store.
pub async fn revoke(conn: Connection, id: String) -> anyhow::Result<()> {
    let robot = RobotId::new(id.clone()).context("robot id")?;
    let client = conn.client().await?;
    let stores: Vec<StoreId> = client
        .credentials()
        .await?
        .into_iter()
        .filter_map(|c| match c.member {
            Member::Robot { robot: r, store } if r == robot && c.revoked_ms.is_none() => Some(store),
            _ => None,
        })
        .collect();
    anyhow::ensure!(!stores.is_empty(), "robot {id} holds no valid credential");
    for store in stores {
        client.revoke(Member::Robot { robot: robot.clone(), store }).await?;
    }
    client.close().await;
    if conn.json {
        println!("{}", serde_json::json!({ "revoked": id }));
    } else {
        println!("revoked {id}: it is cut off the fleet link");
    }
    Ok(())
}

pub async fn token(conn: Connection, command: TokenCmd) -> anyhow::Result<()> {
    let client = conn.client().await?;
    match command {
        TokenCmd::Issue { name, role } => {
            let role = Role::parse(&role).map_err(anyhow::Error::msg)?;
            let issued = client.issue_token(AccessName::new(name).context("--name")?, role).await?;
            if conn.json {
                println!("{}", serde_json::to_string(&issued)?);
            } else {
                println!("{}", issued.token);
                eprintln!("token {} ({}): shown once; keep it secret", issued.info.name, issued.info.role.as_str());
            }
        }
        TokenCmd::Revoke { name } => {
            client.revoke_token(AccessName::new(name.clone()).context("token name")?).await?;
            if conn.json {
                println!("{}", serde_json::json!({ "revoked_token": name }));
            } else {
                println!("revoked token {name}");
            }
        }
        TokenCmd::List => {
            let tokens = client.tokens().await?;
            if conn.json {
                println!("{}", serde_json::to_string(&tokens)?);
            } else {
                println!("{:<24} {:<9} ISSUED", "TOKEN", "ROLE");
                for t in &tokens {
                    println!("{:<24} {:<9} {}", t.name.as_str(), t.role.as_str(), crate::operator::age(t.issued_ms));
                }
            }
        }
    }
    client.close().await;
    Ok(())
}

/// `audit`: the newest changes first.
pub async fn audit(conn: Connection, limit: u32) -> anyhow::Result<()> {
    let client = conn.client().await?;
    let page = client.audit(0, limit.clamp(1, protocol::MAX_AUDIT_PAGE)).await?;
    client.close().await;
    if conn.json {
        println!("{}", serde_json::to_string(&page)?);
        return Ok(());
    }
    println!("{:>7} {:<10} {:<24} {:<34} OUTCOME", "SEQ", "WHEN", "WHO", "WHAT");
    for e in &page.entries {
        println!("{:>7} {:<10} {:<24} {:<34} {}", e.seq, crate::operator::age(e.at_ms), e.who, e.action, e.outcome);
    }
    println!("{} of {} entries", page.entries.len(), page.total);
    Ok(())
}
