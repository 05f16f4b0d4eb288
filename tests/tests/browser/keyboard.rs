//! Teaching with the keyboard alone, in a 1280 × 800 window: Tab to the
//! shelf, the arrow keys and Enter demonstrate, a drop-down specifies, a
//! suggestion is selected with Enter, Confirm is pressed with Enter; the
//! page never scrolls sideways at that size.

use std::time::Duration;

use fantoccini::key::Key;
use protocol::Role;
use robot_sim::SimWorld;

use super::{browser_tools, dashboard_coordinator, find, open_browser, screenshot, sign_in, start_driver, until};
use crate::support::*;

/// `key` pressed on the element `css` (which must take the focus).
async fn press(client: &fantoccini::Client, css: &str, key: Key) {
    find(client, css).await.send_keys(&char::from(key).to_string()).await.unwrap_or_else(|e| panic!("{css}: {e}"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_program_is_taught_with_the_keyboard_alone_at_1280_by_800() {
    let Some((chromium, chromedriver)) = browser_tools() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (coordinator, base) = dashboard_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, Duration::from_millis(50), &world);
    let driver = start_driver(&chromedriver).await;
    let profile = tempfile::tempdir().unwrap();
    let client = open_browser(&driver, &chromium, profile.path()).await;
    within(10, "window size", client.set_window_size(1280, 800)).await.unwrap();
    let token = issue_token(&coordinator, "teacher", Role::Operator).await;
    within(20, "teach page", client.goto(&format!("{base}/#teach"))).await.unwrap();
    sign_in(&client, &token).await;

    until(&client, 10, "products", "document.querySelectorAll('#teach-product option').length >= 5").await;
    let soda =
        client.execute("return [...document.querySelectorAll('#teach-product option')].find(o => o.textContent === 'soda can').value;", vec![]).await.unwrap();
    find(&client, "#teach-product").await.select_by_value(soda.as_str().unwrap()).await.unwrap();
    press(&client, "#teach-start", Key::Enter).await;
    until(&client, 15, "session open", "document.getElementById('teach-work').dataset.steps === '0'").await;

    // The shelf takes the focus and shows the cursor; Enter places an item
    // at the front-left corner, → moves one can to the right, Enter again.
    press(&client, "#teach-shelf", Key::Enter).await;
    until(&client, 15, "first demonstration", "document.getElementById('teach-work').dataset.placed === '1'").await;
    until(&client, 5, "the cursor shown", "document.getElementById('teach-cursor')").await;
    press(&client, "#teach-shelf", Key::Right).await;
    press(&client, "#teach-shelf", Key::Enter).await;
    until(&client, 15, "second demonstration", "document.getElementById('teach-work').dataset.placed === '2'").await;
    let placed = client.execute("return shelfFleet.teach.answer.view.placements.map(p => [p.x, p.y, p.stack])", vec![]).await.unwrap();
    assert_eq!(placed, serde_json::json!([[0.033, 0.033, 0], [0.099, 0.033, 0]]), "two touching cans at the front-left corner");
    // Backspace takes the second back; Enter places it again.
    press(&client, "#teach-shelf", Key::Backspace).await;
    until(&client, 15, "undone", "document.getElementById('teach-work').dataset.placed === '1'").await;
    press(&client, "#teach-shelf", Key::Enter).await;
    until(&client, 15, "placed again", "document.getElementById('teach-work').dataset.placed === '2'").await;

    // Specify with the drop-down (a native control), select the second
    // suggestion with Enter, confirm with Enter.
    find(&client, "#teach-specify select[data-param=Stacks]").await.select_by_value("2").await.unwrap();
    until(
        &client,
        15,
        "stacks specified",
        "document.querySelector('#teach-suggestions .suggestion[data-index=\"1\"]') && shelfFleet.teach.answer.view.constraints.stacks === 2",
    )
    .await;
    let steps = client.execute("return shelfFleet.teach.answer.view.steps", vec![]).await.unwrap().as_u64().unwrap();
    press(&client, "#teach-suggestions .suggestion[data-index='1']", Key::Enter).await;
    until(&client, 15, "selected", &format!("shelfFleet.teach.answer.view.steps === {}", steps + 1)).await;
    // At 1280 × 800 nothing runs off to the side, with the whole teaching
    // area open.
    let fits = client.execute("return document.documentElement.scrollWidth <= window.innerWidth", vec![]).await.unwrap();
    assert_eq!(fits, true, "the teach page scrolls sideways at 1280 × 800");
    screenshot(&client, "teach-1280x800").await;
    let program = find(&client, "#teach-program").await;
    program.clear().await.unwrap();
    program.send_keys("keyboard-soda").await.unwrap();
    press(&client, "#teach-confirm", Key::Enter).await;
    until(&client, 15, "program saved", "document.getElementById('teach-saved')").await;

    let violations = client.execute("return shelfFleet.cspViolations", vec![]).await.unwrap();
    assert_eq!(violations, serde_json::json!([]), "the Content-Security-Policy blocked something");

    let _ = client.close().await;
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
