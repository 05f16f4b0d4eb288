//! The dashboard in a real headless Chromium, driven over WebDriver
//! (chromedriver) from Rust, against a demo fleet on loopback: the fleet
//! page lists the robots, a job submitted through the form completes, and
//! a teaching flow (two demonstrations, one specification, one selection,
//! confirm) ends with the new program in the library; a goal whose back
//! rows are out of the arm's reach is refused naming them, marked on the
//! shelf, and saved after adding a place from the top (or as partial). A screenshot of each
//! page is saved under `target/tmp/browser-screenshots/`.
//!
//! Without Chromium and chromedriver the test says so loudly; with `CI`
//! set it fails, so CI never passes by skipping it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
use fantoccini::{Client, ClientBuilder, Locator};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::Role;
use protocol::{RobotId, StoreId};
use robot_agent::AgentConfig;
use robot_sim::{SimWorld, SimulatedRobot};

use crate::support::*;

mod keyboard;
mod manager;

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

fn tool(var: &str, default: &str) -> Option<PathBuf> {
    let path = std::env::var_os(var).map(PathBuf::from).unwrap_or_else(|| PathBuf::from(default));
    path.exists().then_some(path)
}

/// Chromium and chromedriver, or `None` after saying loudly why not.
fn browser_tools() -> Option<(PathBuf, PathBuf)> {
    match (tool("CHROMIUM", CHROMIUM), tool("CHROMEDRIVER", CHROMEDRIVER)) {
        (Some(chromium), Some(driver)) => Some((chromium, driver)),
        _ => {
            let message = "BROWSER TEST NOT RUN: Chromium and chromedriver are needed (apt-get install chromium chromium-driver, \
                           or set CHROMIUM and CHROMEDRIVER)";
            if std::env::var_os("CI").is_some() {
                panic!("{message}; CI is set, so this is a failure");
            }
            eprintln!("\n{}\n{message}\n{}\n", "!".repeat(100), "!".repeat(100));
            None
        }
    }
}

/// chromedriver on a fresh loopback port, killed on drop.
struct Driver {
    child: Child,
    url: String,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn start_driver(path: &Path) -> Driver {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let child = Command::new(path)
        .arg(format!("--port={port}"))
        .arg("--allowed-ips=127.0.0.1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromedriver starts");
    let driver = Driver { child, url: format!("http://127.0.0.1:{port}") };
    within(20, "chromedriver listening", async {
        while tokio::net::TcpStream::connect(("127.0.0.1", port)).await.is_err() {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    driver
}

async fn open_browser(driver: &Driver, chromium: &Path, profile: &Path) -> Client {
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        serde_json::json!({
            "binary": chromium,
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--disable-quic", "--window-size=1366,1000",
                format!("--user-data-dir={}", profile.display()),
            ],
        }),
    );
    let connector = hyper_util::client::legacy::connect::HttpConnector::new();
    within(60, "browser session", ClientBuilder::new(connector).capabilities(caps).connect(&driver.url)).await.expect("WebDriver session")
}

fn screenshots_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("browser-screenshots");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

async fn screenshot(client: &Client, name: &str) {
    let png = within(20, "screenshot", client.screenshot()).await.expect("screenshot");
    let path = screenshots_dir().join(format!("{name}.png"));
    std::fs::write(&path, png).unwrap();
    eprintln!("screenshot: {}", path.display());
}

/// Polls `script` (a JS expression) until it is truthy.
async fn until(client: &Client, secs: u64, what: &str, script: &str) -> serde_json::Value {
    let body = format!("return {script};");
    within(secs, what, async {
        loop {
            let value = client.execute(&body, vec![]).await.expect("script runs");
            if !(value.is_null() || value == false || value == 0 || value == "") {
                return value;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await
}

/// Types `token` into the sign-in page and waits for the dashboard.
async fn sign_in(client: &Client, token: &str) {
    find(client, "#login-token").await.send_keys(token).await.unwrap();
    find(client, "#login-submit").await.click().await.unwrap();
    until(client, 10, "signed in", "!document.getElementById('app').classList.contains('hidden')").await;
}

async fn find(client: &Client, css: &str) -> fantoccini::elements::Element {
    within(15, css, client.wait().at_most(Duration::from_secs(14)).for_element(Locator::Css(css))).await.unwrap_or_else(|e| panic!("{css}: {e}"))
}

/// Drags the product token onto the shelf picture and drops it at shelf
/// coordinates (`x` from the left, `y` from the front, metres) of a shelf
/// `shelf_width` metres wide.
async fn drag_to_shelf(client: &Client, shelf_width: f64, x: f64, y: f64) {
    let token = find(client, "#teach-token").await;
    let shelf = find(client, "#teach-shelf svg").await;
    let (_, _, width, height) = shelf.rectangle().await.unwrap();
    let scale = width / shelf_width;
    let (dx, dy) = (x * scale - width / 2.0, height / 2.0 - y * scale);
    let drag = MouseActions::new("mouse".into())
        .then(PointerAction::MoveToElement { element: token, duration: None, x: 0.0, y: 0.0 })
        .then(PointerAction::Down { button: MOUSE_BUTTON_LEFT })
        .then(PointerAction::MoveToElement { element: shelf.clone(), duration: Some(Duration::from_millis(150)), x: dx / 2.0, y: dy / 2.0 })
        .then(PointerAction::MoveToElement { element: shelf, duration: Some(Duration::from_millis(150)), x: dx, y: dy })
        .then(PointerAction::Up { button: MOUSE_BUTTON_LEFT });
    within(15, "drag and drop", client.perform_actions(drag)).await.expect("actions");
}

/// A coordinator serving the dashboard on a free loopback port, and the
/// page's address.
async fn dashboard_coordinator(data: &Path) -> (coordinator::CoordinatorHandle, String) {
    let mut config = test_config(data);
    config.http = Some("127.0.0.1:0".into());
    let coordinator = within(20, "coordinator", coordinator::start(config)).await.unwrap();
    let base = format!("http://{}", coordinator.http_addr.unwrap());
    (coordinator, base)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_shows_the_fleet_runs_a_job_and_teaches_a_program() {
    let Some((chromium, chromedriver)) = browser_tools() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (coordinator, base) = dashboard_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let per_item = Duration::from_millis(150);
    let mut agents: Vec<_> = [("fetch-1", "store-a"), ("fetch-2", "store-a")]
        .into_iter()
        .map(|(robot, store)| Agent::spawn(robot, store, &coordinator.endpoints, per_item, &world))
        .collect();
    // One robot with an arm model: it checks a taught goal's slots.
    let armed = AgentConfig::new(RobotId::new("fetch-3").unwrap(), StoreId::new("store-b").unwrap(), coordinator.endpoints.clone());
    agents.push(Agent::spawn_executor(armed, SimulatedRobot::new(per_item, world.clone(), 3)));
    let op = operator(&coordinator.endpoints).await;
    for program in fleet_demo::sample_programs() {
        assert!(matches!(call(&op, Request::UploadProgram(program)).await.unwrap(), Reply::ProgramStored(_)));
    }

    let driver = start_driver(&chromedriver).await;
    let profile = tempfile::tempdir().unwrap();
    let client = open_browser(&driver, &chromium, profile.path()).await;

    // Sign in once with the operator's token; it stays in the tab's
    // session storage, never in the URL.
    let operator_token = issue_token(&coordinator, "browser-operator", Role::Operator).await;
    let viewer_token = issue_token(&coordinator, "browser-viewer", Role::Viewer).await;
    within(20, "fleet page", client.goto(&format!("{base}/#fleet"))).await.unwrap();
    sign_in(&client, &operator_token).await;
    assert!(!client.current_url().await.unwrap().as_str().contains(&operator_token));

    // Fleet: a card per robot, live.
    until(&client, 20, "three robot cards, online", "document.querySelectorAll('#robots .card.idle').length === 3").await;
    screenshot(&client, "fleet").await;

    // Jobs: submit through the form and watch it complete without a reload.
    within(10, "jobs page", client.goto(&format!("{base}/#jobs"))).await.unwrap();
    until(&client, 10, "program choices", "document.querySelectorAll('#job-program option').length >= 2").await;
    find(&client, "#job-program").await.select_by_value("tin-cans").await.unwrap();
    find(&client, "#job-store").await.select_by_value("store-a").await.unwrap();
    find(&client, "#job-submit").await.click().await.unwrap();
    let job = until(&client, 10, "job accepted", "document.getElementById('job-msg').dataset.job").await;
    let job = job.as_str().unwrap().to_string();
    // Meanwhile on the fleet page, a robot is at work on it.
    within(10, "fleet page", client.goto(&format!("{base}/#fleet"))).await.unwrap();
    until(&client, 20, "a working robot", &format!("[...document.querySelectorAll('#robots .card.working')].some(c => c.textContent.includes('{job}'))")).await;
    screenshot(&client, "fleet-working").await;
    within(10, "jobs page", client.goto(&format!("{base}/#jobs"))).await.unwrap();
    until(&client, 60, "the job completes on the page", &format!("document.querySelector('#jobs tr[data-job=\"{job}\"][data-state=\"completed\"]')")).await;
    screenshot(&client, "jobs").await;

    // Shelves: the restocked shelf, every slot filled.
    within(10, "shelves page", client.goto(&format!("{base}/#shelves"))).await.unwrap();
    let filled = until(&client, 20, "the shelf picture", "document.querySelectorAll('#shelves .card svg .slot.full').length").await;
    assert!(filled.as_u64().unwrap() > 0);
    screenshot(&client, "shelves").await;

    // Teach: two drag-and-drop demonstrations, one specification, one
    // selection, confirm.
    within(10, "teach page", client.goto(&format!("{base}/#teach"))).await.unwrap();
    until(&client, 10, "robots to teach on", "document.querySelectorAll('#teach-robot option').length === 3").await;
    until(&client, 10, "products", "document.querySelectorAll('#teach-product option').length >= 5").await;
    let soda =
        client.execute("return [...document.querySelectorAll('#teach-product option')].find(o => o.textContent === 'soda can').value;", vec![]).await.unwrap();
    find(&client, "#teach-product").await.select_by_value(soda.as_str().unwrap()).await.unwrap();
    find(&client, "#teach-start").await.click().await.unwrap();
    until(&client, 15, "session open", "document.getElementById('teach-work').dataset.steps === '0'").await;
    drag_to_shelf(&client, 1.0, 0.06, 0.05).await;
    until(&client, 15, "first demonstration", "document.getElementById('teach-work').dataset.placed === '1'").await;
    drag_to_shelf(&client, 1.0, 0.13, 0.05).await;
    until(&client, 15, "second demonstration", "document.getElementById('teach-work').dataset.placed === '2'").await;
    find(&client, "#teach-specify select[data-param=Stacks]").await.select_by_value("2").await.unwrap();
    until(&client, 15, "specification", "document.getElementById('teach-work').dataset.steps === '3'").await;
    let all_two = client
        .execute("return [...document.querySelectorAll('#teach-suggestions figcaption')].every(f => f.textContent.includes('× 2 stacks'));", vec![])
        .await
        .unwrap();
    assert_eq!(all_two, true, "every suggestion honours the specification");
    assert_eq!(client.execute("return document.querySelectorAll('#teach-suggestions .suggestion').length;", vec![]).await.unwrap(), 4);
    screenshot(&client, "teach").await;
    find(&client, "#teach-suggestions .suggestion[data-index='1']").await.click().await.unwrap();
    until(&client, 15, "selection", "document.getElementById('teach-work').dataset.steps === '4'").await;
    screenshot(&client, "teach-selected").await;
    let program = find(&client, "#teach-program").await;
    program.clear().await.unwrap();
    program.send_keys("browser-soda").await.unwrap();
    find(&client, "#teach-confirm").await.click().await.unwrap();
    until(&client, 15, "program saved", "document.getElementById('teach-saved')").await;

    // Teach on the robot with an arm, on a deep shelf, an arrangement whose
    // back rows are beyond it: the confirmation is refused naming them, the
    // page marks them on the shelf, the teacher adds a place from the top
    // and, if some slots are still out of reach, saves it as partial.
    find(&client, "#teach-robot").await.select_by_value("fetch-3").await.unwrap();
    // 1.2 m deep: half a metre in is past the arm's summed reach.
    for (field, value) in [("#teach-width", "0.4"), ("#teach-depth", "1.2")] {
        let input = find(&client, field).await;
        input.clear().await.unwrap();
        input.send_keys(value).await.unwrap();
    }
    find(&client, "#teach-start").await.click().await.unwrap();
    until(&client, 15, "deep session open", "document.getElementById('teach-work').dataset.steps === '0' && !document.getElementById('teach-saved')").await;
    drag_to_shelf(&client, 0.4, 0.06, 0.05).await;
    until(&client, 15, "demonstration", "document.getElementById('teach-work').dataset.placed === '1'").await;
    find(&client, "#teach-specify select[data-param=Rows]").await.select_by_value("Fill").await.unwrap();
    until(&client, 15, "rows", "document.getElementById('teach-work').dataset.steps === '2'").await;
    find(&client, "#teach-specify select[data-param=Columns]").await.select_by_value("1").await.unwrap();
    until(&client, 15, "columns", "document.getElementById('teach-work').dataset.steps === '3'").await;
    find(&client, "#teach-specify select[data-param=Stacks]").await.select_by_value("1").await.unwrap();
    until(&client, 15, "stacks", "document.getElementById('teach-work').dataset.steps === '4'").await;
    let program = find(&client, "#teach-program").await;
    program.clear().await.unwrap();
    program.send_keys("browser-deep-soda").await.unwrap();
    find(&client, "#teach-confirm").await.click().await.unwrap();
    let marked = until(
        &client,
        90,
        "the refusal",
        "+document.getElementById('teach-work').dataset.unreached || (document.getElementById('teach-saved') ? 'saved without a refusal: ' + document.getElementById('teach-done').textContent : null) || (document.getElementById('teach-result').classList.contains('err') ? 'error: ' + document.getElementById('teach-result').textContent : null)",
    )
    .await;
    assert!(marked.is_u64(), "expected a refusal naming unreached slots, got {marked}");
    let unreached = marked.as_u64().unwrap();
    assert!(unreached > 0);
    let drawn = client.execute("return document.querySelectorAll('#teach-shelf svg .unreached').length;", vec![]).await.unwrap();
    assert_eq!(drawn.as_u64(), Some(unreached), "every unreachable slot is marked on the shelf");
    let text = client.execute("return document.getElementById('teach-reach').textContent;", vec![]).await.unwrap();
    assert!(text.as_str().unwrap().contains("out of reach"), "{text}");
    screenshot(&client, "teach-unreachable").await;
    find(&client, "#teach-add-top").await.click().await.unwrap();
    until(&client, 15, "action added", "document.getElementById('teach-actions').textContent.includes('place from the top (added by you)')").await;
    find(&client, "#teach-confirm").await.click().await.unwrap();
    let outcome = until(
        &client,
        90,
        "the second check",
        "document.getElementById('teach-saved') ? 'saved' : (+document.getElementById('teach-work').dataset.unreached ? 'refused' : (document.getElementById('teach-result').classList.contains('err') ? 'error: ' + document.getElementById('teach-result').textContent : null))",
    )
    .await;
    assert!(outcome == "saved" || outcome == "refused", "{outcome}");
    if outcome == "refused" {
        let still = client.execute("return +document.getElementById('teach-work').dataset.unreached;", vec![]).await.unwrap();
        assert!(still.as_u64().unwrap() <= unreached, "a place from the top reaches no fewer slots");
        find(&client, "#teach-partial").await.click().await.unwrap();
        until(&client, 90, "saved as partial", "document.getElementById('teach-saved')").await;
    }
    let saved = client.execute("return document.getElementById('teach-done').textContent;", vec![]).await.unwrap();
    assert!(saved.as_str().unwrap().contains("place from the top (added by you)"), "{saved}");
    screenshot(&client, "teach-saved").await;
    match call(&op, Request::GetReach(protocol::ProgramRef { id: protocol::ProgramId::new("browser-deep-soda").unwrap(), version: 1 })).await.unwrap() {
        Reply::Reach(r) => {
            assert!(r.checked);
            assert_eq!(r.accepted_partial, outcome == "refused", "{}", r.summary());
            assert!(r.actions.iter().any(|o| o.name.contains("place from the top") && o.source == protocol::ActionSource::AddedByTeacher), "{:?}", r.actions);
        }
        other => panic!("no reach report: {other:?}"),
    }

    // Programs: the new program is in the library, with its picture.
    within(10, "programs page", client.goto(&format!("{base}/#programs"))).await.unwrap();
    until(&client, 20, "the taught program", "document.querySelector('#programs [data-program=\"browser-soda\"] svg')").await;
    screenshot(&client, "programs").await;
    match call(&op, Request::GetProgram { id: protocol::ProgramId::new("browser-soda").unwrap(), version: None }).await.unwrap() {
        Reply::Program(p) => {
            assert_eq!(p.product.name, "soda can");
            assert_eq!(p.goal.stacks, 2);
            assert!(p.goal.columns >= 2, "two demonstrated columns: {}", p.goal);
        }
        other => panic!("program not stored: {other:?}"),
    }

    // A viewer sees the fleet but not the controls an operator has.
    find(&client, "#logout").await.click().await.unwrap();
    until(&client, 10, "signed out", "!document.getElementById('login').classList.contains('hidden')").await;
    within(10, "jobs page", client.goto(&format!("{base}/#jobs"))).await.unwrap();
    sign_in(&client, &viewer_token).await;
    until(&client, 20, "the job list", &format!("document.querySelector('#jobs tr[data-job=\"{job}\"]')")).await;
    let hidden =
        "[...document.querySelectorAll('#job-form, #nav a[data-page=teach], #jobs button, #robots button')].every(e => getComputedStyle(e).display === 'none')";
    assert_eq!(client.execute(&format!("return {hidden};"), vec![]).await.unwrap(), true, "a viewer is offered no changes");
    screenshot(&client, "viewer").await;
    let violations = client.execute("return shelfFleet.cspViolations", vec![]).await.unwrap();
    assert_eq!(violations, serde_json::json!([]), "the Content-Security-Policy blocked something");

    within(10, "browser close", client.close()).await.unwrap();
    drop(driver);
    for agent in agents {
        agent.stop().await;
    }
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
