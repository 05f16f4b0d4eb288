//! `coordinator shelves`: the shelf locations of a running coordinator,
//! with what is known to stand on them.

use clap::Args;
use protocol::{ShelfQuery, StoreId, MAX_SHELF_PAGE};

use crate::operator::{age, Connection};

#[derive(Args, Debug)]
pub struct ShelfFilter {
    /// Only this store's shelves.
    #[arg(long)]
    store: Option<String>,
    /// Only this aisle's.
    #[arg(long)]
    aisle: Option<u16>,
    /// Only this bay's.
    #[arg(long)]
    bay: Option<u16>,
    /// Only this board's.
    #[arg(long)]
    board: Option<u8>,
    /// Only shelves filled below this ratio (0 to 1).
    #[arg(long)]
    below: Option<f32>,
    /// Most shelves to print.
    #[arg(long, default_value_t = 100)]
    limit: u32,
    /// location (store, aisle, bay, board) or urgency (what needs someone
    /// first, then the emptiest).
    #[arg(long, default_value = "location")]
    order: String,
}

pub async fn shelves(conn: Connection, filter: ShelfFilter) -> anyhow::Result<()> {
    anyhow::ensure!((1..=MAX_SHELF_PAGE).contains(&filter.limit), "--limit must be between 1 and {MAX_SHELF_PAGE}");
    anyhow::ensure!(filter.below.is_none_or(|b| (0.0..=1.0).contains(&b)), "--below must be a fill ratio between 0 and 1");
    let store = filter.store.map(StoreId::new).transpose()?;
    let order = protocol::ShelfOrder::parse(&filter.order).map_err(|e| anyhow::anyhow!("--{e}"))?;
    let query = ShelfQuery { store, aisle: filter.aisle, bay: filter.bay, board: filter.board, below: filter.below, offset: 0, limit: filter.limit, order };
    let client = conn.client().await?;
    let page = client.shelves(query).await?;
    if conn.json {
        println!("{}", serde_json::to_string(&page)?);
    } else {
        println!("{:<22} {:<11} {:<14} {:<18} {:>9} {:<14} {:>10}  NOTES", "SHELF", "URGENCY", "PRODUCT", "PROGRAM", "FILLED", "JOB", "SEEN");
        for (i, s) in page.shelves.iter().enumerate() {
            let urgency = page.attention.get(i).map_or("-", |a| a.urgency.name());
            let notes =
                [(s.hidden.len(), "out of view"), (s.off_slot.len(), "off slot"), (s.label_turned.len(), "label turned"), (usize::from(s.foreign), "foreign")]
                    .iter()
                    .filter(|(n, _)| *n > 0)
                    .map(|(n, what)| format!("{n} {what}"))
                    .collect::<Vec<_>>()
                    .join(", ");
            println!(
                "{:<22} {:<11} {:<14} {:<18} {:>9} {:<14} {:>10}  {notes}",
                s.id.to_string(),
                urgency,
                s.product,
                format!("{}@{}", s.program.id, s.program.version),
                format!("{}/{}", s.filled.len(), s.slots),
                s.active_job.as_ref().map_or("-".to_string(), |j| j.to_string()),
                age(s.seen_ms)
            );
        }
        println!("{} of {} shelf location(s)", page.shelves.len(), page.total);
    }
    client.close().await;
    Ok(())
}

/// `coordinator shelf STORE/AISLE/BAY/BOARD`: one shelf and its history.
pub async fn shelf(conn: Connection, location: &str) -> anyhow::Result<()> {
    let id = parse_location(location)?;
    let client = conn.client().await?;
    let record = client.shelf(id.clone()).await?;
    let history = client.shelf_history(id).await?;
    client.close().await;
    if conn.json {
        println!("{}", serde_json::json!({ "shelf": record, "history": history.points }));
        return Ok(());
    }
    println!("{}: {} ({}@{}), {} of {} slots filled", record.id, record.product, record.program.id, record.program.version, record.filled.len(), record.slots);
    if let Some(job) = &record.active_job {
        println!("restocking: {job}");
    }
    println!("\n{:<10} {:>9}  SEEN BY", "WHEN", "FILLED");
    for point in history.points.iter().rev() {
        let by = match &point.seen_by {
            Some(protocol::SeenBy::Job { job, robot }) => format!("{job} on {robot}"),
            // An audit, or a fill job's final look.
            Some(protocol::SeenBy::Audit { job, robot }) => format!("a look by {robot} ({job})"),
            None => "recorded, nothing seen yet".to_string(),
        };
        println!("{:<10} {:>9}  {by}", age(point.at_ms), format!("{}/{}", point.filled, point.slots));
    }
    Ok(())
}

/// STORE/AISLE/BAY/BOARD.
pub fn parse_location(text: &str) -> anyhow::Result<protocol::ShelfId> {
    let parts: Vec<&str> = text.split('/').collect();
    let [store, aisle, bay, board] = parts[..] else {
        anyhow::bail!("{text:?} is not a shelf location: write STORE/AISLE/BAY/BOARD, e.g. store-a/2/1/3");
    };
    fn number<T: std::str::FromStr>(what: &str, value: &str, max: u32) -> anyhow::Result<T> {
        value.parse().map_err(|_| anyhow::anyhow!("{what} {value:?} is not a number from 0 to {max}"))
    }
    Ok(protocol::ShelfId {
        store: StoreId::new(store)?,
        aisle: number("aisle", aisle, u16::MAX.into())?,
        bay: number("bay", bay, u16::MAX.into())?,
        board: number("board", board, u8::MAX.into())?,
    })
}

/// `coordinator scan`: audit the known shelves of a store.
#[derive(Args, Debug)]
pub struct ScanTarget {
    /// The store to scan.
    #[arg(long)]
    store: String,
    /// Only this aisle.
    #[arg(long)]
    aisle: Option<u16>,
    /// Only this bay.
    #[arg(long)]
    bay: Option<u16>,
    /// Only this board.
    #[arg(long)]
    board: Option<u8>,
}

pub async fn scan(conn: Connection, target: ScanTarget) -> anyhow::Result<()> {
    let store = StoreId::new(target.store)?;
    let query = ShelfQuery {
        store: Some(store),
        aisle: target.aisle,
        bay: target.bay,
        board: target.board,
        below: None,
        offset: 0,
        limit: MAX_SHELF_PAGE,
        order: protocol::ShelfOrder::Location,
    };
    let client = conn.client().await?;
    let jobs = client.scan(query).await?;
    if conn.json {
        println!("{}", serde_json::to_string(&jobs)?);
    } else {
        for job in &jobs {
            println!("{job}");
        }
        println!("{} audit job(s) queued", jobs.len());
    }
    client.close().await;
    Ok(())
}
