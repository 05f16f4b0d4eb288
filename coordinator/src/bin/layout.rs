//! `coordinator layout`: the stores' aisles, bays and boards, which jobs
//! are checked against.

use std::path::PathBuf;

use anyhow::Context;
use clap::Subcommand;
use protocol::{StoreId, StoreLayout, Validate};

use crate::operator::Connection;

/// Largest layout file read (a store of 20,000 boards is about 2 MB).
const MAX_LAYOUT_FILE: u64 = 8 << 20;

#[derive(Subcommand, Debug)]
pub enum LayoutCmd {
    /// Set a store's layout from a JSON file (see protocol/src/store_layout.rs).
    Import { file: PathBuf },
    /// One store's aisles, bays and boards.
    Show { store: String },
    /// Every store with a layout.
    List,
}

pub async fn layout(conn: Connection, command: LayoutCmd) -> anyhow::Result<()> {
    // The file is checked before connecting: a bad file needs no coordinator.
    let import = match &command {
        LayoutCmd::Import { file } => Some(read_layout(file)?),
        _ => None,
    };
    let client = conn.client().await?;
    match command {
        LayoutCmd::Import { .. } => {
            let layout = import.expect("read above");
            let stored = client.put_layout(layout).await?;
            if conn.json {
                println!("{}", serde_json::to_string(&stored)?);
            } else {
                println!("store {}: {} aisle(s), {} board(s)", stored.store, stored.aisles, stored.boards);
            }
        }
        LayoutCmd::Show { store } => {
            let layout = client.layout(StoreId::new(store).context("store id")?).await?;
            if conn.json {
                println!("{}", serde_json::to_string(&layout)?);
            } else {
                println!("{:<6} {:<5} {:<6} {:>8} {:>8} {:>10}", "AISLE", "BAY", "BOARD", "WIDTH", "DEPTH", "CLEARANCE");
                for (aisle, bay, board, g) in layout.boards() {
                    println!("{aisle:<6} {bay:<5} {board:<6} {:>7.2}m {:>7.2}m {:>9.2}m", g.width_m, g.depth_m, g.clearance_m);
                }
                println!("{} board(s) in store {}", layout.board_count(), layout.store);
            }
        }
        LayoutCmd::List => {
            let stores = client.layouts().await?;
            if conn.json {
                println!("{}", serde_json::to_string(&stores)?);
            } else {
                println!("{:<16} {:>6} {:>7}  SHELVES (restock, restocking, check, ok)", "STORE", "AISLES", "BOARDS");
                for s in &stores {
                    let n = s.shelves;
                    println!(
                        "{:<16} {:>6} {:>7}  {} to restock, {} restocking, {} to check, {} ok",
                        s.store.as_str(),
                        s.aisles,
                        s.boards,
                        n.restock,
                        n.restocking,
                        n.check,
                        n.ok
                    );
                }
                println!("{} store(s)", stores.len());
            }
        }
    }
    client.close().await;
    Ok(())
}

fn read_layout(file: &PathBuf) -> anyhow::Result<StoreLayout> {
    let size = std::fs::metadata(file).with_context(|| format!("reading {}", file.display()))?.len();
    anyhow::ensure!(size <= MAX_LAYOUT_FILE, "{} is {size} bytes; a layout file is at most {MAX_LAYOUT_FILE}", file.display());
    let text = std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let layout: StoreLayout = serde_json::from_str(&text).with_context(|| format!("{} is not a store layout", file.display()))?;
    layout.validate().with_context(|| format!("{} is not a valid store layout", file.display()))?;
    Ok(layout)
}
