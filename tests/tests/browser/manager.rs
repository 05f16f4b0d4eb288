//! A store manager's journey in Chromium: sign in; the shelves page puts
//! the lowest shelf first, marked "restock" with its reason; its detail
//! shows its fill over time and the jobs that ran there; the alert
//! area (on every page) offers to schedule its fill; the job's detail
//! shows its timeline to completion; the alert clears. Then the charts,
//! the store map
//! (the layout's aisles, the robot where it is) and, as an admin, the
//! admin page (a scan, a token issued, the audit log). Screenshots of
//! each are saved beside the other pages'.

use std::time::Duration;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::{Quantity, Role};
use robot_sim::SimWorld;

use super::{browser_tools, dashboard_coordinator, find, open_browser, screenshot, sign_in, start_driver, until};
use crate::support::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_store_manager_finds_the_lowest_shelf_restocks_it_and_the_alert_clears() {
    let Some((chromium, chromedriver)) = browser_tools() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (coordinator, base) = dashboard_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let agent = Agent::spawn("fetch-1", "store-manager", &coordinator.endpoints, Duration::from_millis(150), &world);
    let op = operator(&coordinator.endpoints).await;
    let boxes = boxes_program();
    assert!(matches!(call(&op, Request::UploadProgram(boxes.clone())).await.unwrap(), Reply::ProgramStored(_)));
    // The store as its admin set it up: six aisles of four bays.
    let layout = protocol::StoreLayout::uniform(protocol::StoreId::new("store-manager").unwrap(), 6, 4, 2, protocol::ShelfGeometry::default());
    assert!(matches!(call(&op, Request::PutLayout(layout)).await.unwrap(), Reply::LayoutStored(_)));
    // The morning's state: one shelf full, one restocked by a single box
    // (a third of its goal, below the store's 70 %, no job open).
    let mut full = spec("store-manager", &boxes, Quantity::Fill, 5);
    full.shelf.aisle = 2;
    let full = submit(&op, full).await;
    let mut low = spec("store-manager", &boxes, Quantity::Items(1), 5);
    low.shelf.aisle = 3;
    let low_shelf = format!("store-manager/{}/1/1", low.shelf.aisle);
    let partly = submit(&op, low).await;
    wait_all_ended(&op, &[full, partly.clone()], 60).await;
    // The job's final look is the shelf's record: what stands there now
    // (the simulated store had a box there already).
    let shelf = match call(&op, Request::GetShelf(protocol::ShelfId { store: protocol::StoreId::new("store-manager").unwrap(), aisle: 3, bay: 1, board: 1 }))
        .await
        .unwrap()
    {
        Reply::Shelf(s) => s,
        other => panic!("{other:?}"),
    };
    assert!(shelf.fill_ratio < 0.7 && shelf.active_job.is_none(), "{shelf:?}");
    let percent = (shelf.fill_ratio * 100.0).round();

    let driver = start_driver(&chromedriver).await;
    let profile = tempfile::tempdir().unwrap();
    let client = open_browser(&driver, &chromium, profile.path()).await;
    let token = issue_token(&coordinator, "store-manager", Role::Operator).await;
    within(20, "shelves page", client.goto(&format!("{base}/#shelves"))).await.unwrap();
    sign_in(&client, &token).await;

    // Shelves: needs-attention order, the low shelf first.
    until(&client, 20, "two shelf cards", "document.querySelectorAll('#shelves .card[data-urgency]').length === 2").await;
    let first = until(&client, 10, "the lowest shelf first", "document.querySelector('#shelves .card[data-urgency]').dataset.shelf").await;
    assert_eq!(first, low_shelf.as_str());
    let urgency = client.execute("return document.querySelector('#shelves .card').dataset.urgency", vec![]).await.unwrap();
    assert_eq!(urgency, "restock");
    let reason = client.execute("return document.querySelector('#shelves .card .meta.urgency').textContent", vec![]).await.unwrap();
    assert_eq!(reason, format!("{percent} % full, below the store's 70 %, and no job is open").as_str());
    screenshot(&client, "shelves-triage").await;

    // Open it: its fill over time (made, the box placed, the final look),
    // the jobs that ran there, and a picture drawn from the record's own
    // slots (each cell seen from above full when the record says so).
    client.execute(&format!("document.querySelector('#shelves [data-open-shelf=\"{low_shelf}\"]').click()"), vec![]).await.unwrap();
    until(&client, 15, "the shelf's history", "document.querySelectorAll('#shelf-history tr').length >= 3").await;
    until(&client, 10, "the job that ran there", &format!("document.querySelector('#shelf-jobs tr[data-job=\"{partly}\"]')")).await;
    let rows = client.execute("return document.querySelectorAll('#shelf-history tr').length", vec![]).await.unwrap();
    let dots = client.execute("return document.querySelectorAll('#shelf-chart svg .series .dot').length", vec![]).await.unwrap();
    assert_eq!(rows, dots, "a point on the chart per entry of the history");
    let cells: std::collections::BTreeSet<(u8, u8)> = shelf.filled.iter().map(|s| (s.row, s.column)).collect();
    let drawn = client.execute("return document.querySelectorAll('#shelf-detail .picture-top .slot.full').length", vec![]).await.unwrap();
    assert_eq!(drawn, cells.len(), "the picture shows the record's filled slots");
    screenshot(&client, "shelf-detail").await;
    // The front view counts the rows behind: on a shelf two rows deep, a
    // column with only its back item is drawn "behind" (1 of 2), and one
    // the last look could not see is drawn out of view.
    let front = client
        .execute(
            "const slot = (row, column) => ({ row, column, stack: 0, x: 0.1 + 0.2 * column, y: 0.3 - 0.2 * row, z: 0 });
             const svg = shelfFleet.shelfPicture({ width_m: 0.4, depth_m: 0.4, clearance_m: 0.35 }, { shape: 'Box', width_m: 0.18, depth_m: 0.18, height_m: 0.3 },
               [slot(1, 0), slot(1, 1), slot(0, 0), slot(0, 1)], { filled: [{ row: 1, column: 0, stack: 0 }], hidden: [{ row: 0, column: 1, stack: 0 }, { row: 1, column: 1, stack: 0 }] }, 'front');
             const box = document.createElement('div'); box.innerHTML = svg;
             return [...box.querySelectorAll('rect.slot')].map(r => r.getAttribute('class') + ' ' + (r.nextElementSibling ? r.nextElementSibling.textContent : ''));",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(front, serde_json::json!(["slot full behind 1/2", "slot unseen 0/2"]), "{front}");

    // The alert names it, on every page; schedule its fill from there.
    within(10, "jobs page", client.goto(&format!("{base}/#jobs"))).await.unwrap();
    until(
        &client,
        15,
        "the shelf's alert",
        &format!("[...document.querySelectorAll('#alerts .alert[data-alert=\"shelf\"]')].some(a => a.textContent.includes('{low_shelf}'))"),
    )
    .await;
    screenshot(&client, "alerts").await;
    client.execute("document.querySelector('#alerts [data-alert-fill]').click()", vec![]).await.unwrap();
    let job =
        until(&client, 15, "the fill is queued", "document.getElementById('alert-fill-job') && document.getElementById('alert-fill-job').dataset.job").await;
    let job = job.as_str().unwrap().to_string();

    // Its detail: the timeline, to completion.
    until(&client, 15, "the new job listed first", &format!("document.querySelector('#jobs tr').dataset.job === '{job}'")).await;
    // Clicked in the page's own script: the live table may be redrawn
    // between a WebDriver lookup and its click.
    client.execute(&format!("document.querySelector('#jobs a[data-open-job=\"{job}\"]').click()"), vec![]).await.unwrap();
    until(&client, 60, "completed in the timeline", "document.querySelector('#job-timeline li[data-state=\"completed\"]')").await;
    let steps = client.execute("return [...document.querySelectorAll('#job-timeline li')].map(l => l.dataset.state)", vec![]).await.unwrap();
    assert_eq!(steps, serde_json::json!(["queued", "assigned", "running", "completed"]));
    screenshot(&client, "job-detail").await;

    // Restocked: the alert clears and the shelf is ok.
    until(&client, 30, "the alert cleared", &format!("![...document.querySelectorAll('#alerts .alert')].some(a => a.textContent.includes('{low_shelf}'))"))
        .await;
    within(10, "shelves page", client.goto(&format!("{base}/#shelves"))).await.unwrap();
    until(&client, 20, "every shelf ok", "[...document.querySelectorAll('#shelves .card[data-urgency]')].every(c => c.dataset.urgency === 'ok')").await;
    // The summary per store, and the store's filter.
    until(&client, 10, "the store's summary", "(document.querySelector('[data-store-summary=\"store-manager\"]') || {}).textContent === 'store-manager: 0 to restock, 0 restocking, 0 to check, 2 ok'").await;
    find(&client, "#shelf-store").await.select_by_value("store-a").await.unwrap();
    until(&client, 10, "no shelf in store-a", "document.querySelectorAll('#shelves .card[data-urgency]').length === 0").await;
    find(&client, "#shelf-store").await.select_by_value("store-manager").await.unwrap();
    until(&client, 10, "the store's two shelves", "document.querySelectorAll('#shelves .card[data-urgency]').length === 2").await;

    // Charts: the store's mean fill and the robot's charge over time.
    within(10, "charts page", client.goto(&format!("{base}/#charts"))).await.unwrap();
    until(
        &client,
        15,
        "the store's fill",
        "(document.querySelector('#chart-fill g[data-series=\"store-manager\"] path') || { getAttribute: () => '' }).getAttribute('d').includes('L')",
    )
    .await;
    until(&client, 10, "the robot's charge", "document.querySelector('#chart-battery g[data-series=\"fetch-1\"] path')").await;
    screenshot(&client, "charts").await;

    // The store map: the layout's aisles, the robot where it is.
    within(10, "map page", client.goto(&format!("{base}/#map"))).await.unwrap();
    until(&client, 10, "stores on the map", "document.querySelector('#map-store option[value=\"store-manager\"]')").await;
    find(&client, "#map-store").await.select_by_value("store-manager").await.unwrap();
    until(&client, 20, "six aisles", "document.querySelectorAll('#map svg .aisle').length === 6").await;
    until(&client, 10, "the robot on the map", "document.querySelector('#map svg .robot[data-robot=\"fetch-1\"]')").await;
    screenshot(&client, "store-map").await;

    // Admin (signed in again as an admin): a scan, a token issued, and
    // the audit log, which records changes only.
    let admin = issue_token(&coordinator, "store-admin", Role::Admin).await;
    find(&client, "#logout").await.click().await.unwrap();
    until(&client, 10, "signed out", "!document.getElementById('login').classList.contains('hidden')").await;
    within(10, "admin page", client.goto(&format!("{base}/#admin"))).await.unwrap();
    sign_in(&client, &admin).await;
    until(&client, 10, "stores to scan", "document.querySelectorAll('#scan-store option').length >= 1").await;
    find(&client, "#scan-store").await.select_by_value("store-manager").await.unwrap();
    find(&client, "#scan-submit").await.click().await.unwrap();
    until(&client, 15, "audits queued", "document.getElementById('scan-msg').textContent.startsWith('queued 2 audit')").await;
    find(&client, "#token-name").await.send_keys("night-shift").await.unwrap();
    find(&client, "#token-issue").await.click().await.unwrap();
    until(&client, 15, "the new token listed", "document.querySelector('#token-list tr[data-token=\"night-shift\"]')").await;
    let secret = client.execute("return document.getElementById('token-msg').textContent", vec![]).await.unwrap();
    assert!(secret.as_str().unwrap().contains("shown once: sft_"), "{secret}");
    until(&client, 15, "the audit log", "document.querySelector('#audit-log table')").await;
    let actions = client.execute("return [...document.querySelectorAll('#audit-log tbody tr td:nth-child(4)')].map(t => t.textContent)", vec![]).await.unwrap();
    let actions: Vec<String> = serde_json::from_value(actions).unwrap();
    assert!(actions.iter().any(|a| a == "POST /api/tokens"), "{actions:?}");
    assert!(actions.iter().any(|a| a == "POST /api/scans"), "{actions:?}");
    assert!(!actions.iter().any(|a| a.contains("/api/layout")), "the pictures' route changes nothing: {actions:?}");
    screenshot(&client, "admin").await;

    // The pages ran under the Content-Security-Policy without a violation.
    let violations = client.execute("return shelfFleet.cspViolations", vec![]).await.unwrap();
    assert_eq!(violations, serde_json::json!([]), "the Content-Security-Policy blocked something");

    let _ = client.close().await;
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
