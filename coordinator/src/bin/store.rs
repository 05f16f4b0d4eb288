//! The store commands: verify a data folder, back it up (online through
//! the running coordinator, or directly when it is stopped), restore a
//! backup into a new folder.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Subcommand;
use skill_store::{backup, verify, SledStorage, StorageError};

use crate::operator::Connection;

#[derive(Subcommand, Debug)]
pub enum StoreCmd {
    /// Check every record's checksum and contents and the generation
    /// against its witness; exits non-zero when anything is wrong.
    Verify {
        /// The coordinator's data folder.
        dir: PathBuf,
        /// One JSON report instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// A consistent backup of the store in DIR, written to DEST (a new
    /// file). While a coordinator serves DIR it writes the backup itself,
    /// reached with DIR's operator credential.
    Backup {
        /// The coordinator's data folder.
        dir: PathBuf,
        /// The backup file to write (must not exist).
        dest: PathBuf,
        #[command(flatten)]
        conn: Connection,
    },
    /// Restore BACKUP into DIR (new or empty); the coordinator then starts
    /// on it and says it was restored.
    Restore {
        /// The backup file.
        backup: PathBuf,
        /// The folder to restore into (new or empty).
        dir: PathBuf,
    },
}

pub async fn store(command: StoreCmd) -> anyhow::Result<()> {
    match command {
        StoreCmd::Verify { dir, json } => {
            let report = verify::verify(&dir)?;
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                print_report(&report);
            }
            anyhow::ensure!(report.is_sound(), "the store at {} is damaged: {}", dir.display(), report.problems.join("; "));
            Ok(())
        }
        StoreCmd::Backup { dir, dest, conn } => {
            let json = conn.json;
            let dest = absolute(&dest)?;
            let summary = match SledStorage::open(&dir) {
                Ok(store) => {
                    let b = store.backup_to(&dest)?;
                    (b.path, b.generation, b.records, "stopped store")
                }
                Err(StorageError::Open { reason, .. }) if reason.contains("in use") => {
                    let client = conn.with_data(dir.clone()).client().await.context("reaching the coordinator that serves the store")?;
                    let b = client.backup(dest.display().to_string()).await;
                    client.close().await;
                    let b = b?;
                    (b.path, b.generation, b.records, "running coordinator")
                }
                Err(e) => return Err(e.into()),
            };
            if json {
                let by = summary.3;
                println!("{}", serde_json::json!({ "backup": summary.0, "of": dir, "generation": summary.1, "records": summary.2, "by": by }));
            } else {
                println!("backup of {} at generation {} ({} records) in {} (by the {})", dir.display(), summary.1, summary.2, summary.0, summary.3);
            }
            Ok(())
        }
        StoreCmd::Restore { backup: file, dir } => {
            let summary = backup::restore(&file, &dir)?;
            println!(
                "restored {} records at generation {} into {}; start the coordinator with --data {}",
                summary.records,
                summary.generation,
                dir.display(),
                dir.display()
            );
            Ok(())
        }
    }
}

fn print_report(report: &verify::VerifyReport) {
    let show = |g: Option<u64>| g.map_or("none".to_string(), |g| g.to_string());
    println!("store {}: generation {}, acknowledged {}", report.path, show(report.generation), show(report.acknowledged));
    for (tree, records) in &report.records.trees {
        println!("  {tree:<12} {records:>8} records");
    }
    if report.is_sound() {
        println!("sound: every record's checksum and contents hold");
    }
    for problem in &report.problems {
        println!("DAMAGED: {problem}");
    }
}

fn absolute(path: &Path) -> anyhow::Result<PathBuf> {
    if path.is_absolute() {
        return Ok(path.to_path_buf());
    }
    Ok(std::env::current_dir().context("the current folder")?.join(path))
}
