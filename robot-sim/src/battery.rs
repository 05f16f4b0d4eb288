//! The simulated Fetch's battery: it drains by the fleet's energy model for
//! every metre the base drives and every item the arm handles, and charges
//! only on the dock (aisle 0), where a robot sent to charge stays until
//! full. The runtime reads it as the robot's [`PowerSystem`]; a real Fetch
//! reports its own charge instead.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use protocol::EnergyModel;
use robot_agent::devices::PowerSystem;

/// Charge at which a charging robot leaves the dock.
pub const FULL: f32 = 0.98;
/// The lowest charge reported: a Fetch shuts down before it is empty.
pub const FLOOR: f32 = 0.02;

#[derive(Debug)]
struct State {
    model: EnergyModel,
    /// The charge when last drained, or when the robot docked.
    charge: f32,
    /// The aisle the base stands in (the dock is aisle 0).
    aisle: u16,
    /// Since when the robot charges on the dock.
    docked_since: Option<Instant>,
}

impl State {
    /// Brings the charge up to `now` on the dock; the robot leaves the
    /// dock when full.
    fn settle(&mut self, now: Instant) {
        if let Some(since) = self.docked_since {
            let charged = (self.charge + self.model.charge_per_s * now.duration_since(since).as_secs_f32()).min(1.0);
            if charged >= FULL {
                self.charge = charged;
                self.docked_since = None;
                tracing::info!(charge = charged, "charged; the robot leaves the dock");
            }
        }
    }

    fn charge_at(&self, now: Instant) -> f32 {
        match self.docked_since {
            Some(since) => (self.charge + self.model.charge_per_s * now.duration_since(since).as_secs_f32()).min(1.0),
            None => self.charge,
        }
    }

    fn drain(&mut self, amount: f32) {
        self.charge = (self.charge - amount).max(FLOOR);
    }
}

/// State of charge, the aisle the base stands in and whether it charges;
/// cloned handles share one battery (the executor's and the runtime's).
#[derive(Debug, Clone)]
pub struct SimBattery {
    state: Arc<Mutex<State>>,
}

impl SimBattery {
    pub fn new(model: EnergyModel, charge: f32, aisle: u16) -> Self {
        SimBattery { state: Arc::new(Mutex::new(State { model, charge: charge.clamp(FLOOR, 1.0), aisle, docked_since: None })) }
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
        state.settle(Instant::now());
        state
    }

    /// The base drove to `aisle` (leaving the dock if it was there).
    pub fn drive_to(&self, aisle: u16) {
        let mut state = self.state();
        state.charge = state.charge_at(Instant::now());
        state.docked_since = None;
        let cost = EnergyModel::metres_between(state.aisle, aisle) * state.model.per_metre;
        state.drain(cost);
        state.aisle = aisle;
    }

    /// The arm picked and placed one item.
    pub fn item(&self) {
        let mut state = self.state();
        let cost = state.model.per_item;
        state.drain(cost);
    }
}

impl PowerSystem for SimBattery {
    fn charge(&self) -> f32 {
        self.state().charge_at(Instant::now())
    }

    fn charging(&self) -> bool {
        self.state().docked_since.is_some()
    }

    fn dock(&self) {
        self.drive_to(0);
        self.state().docked_since = Some(Instant::now());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn driving_and_items_drain_and_only_the_dock_charges() {
        let model = EnergyModel { charge_per_s: 0.5, ..EnergyModel::default() };
        let battery = SimBattery::new(model, 0.5, 0);
        battery.drive_to(10); // 30 m
        battery.item();
        let expected = 0.5 - 30.0 * model.per_metre - model.per_item;
        assert!((battery.charge() - expected).abs() < 1e-6);
        // Off the dock, time does not charge it.
        std::thread::sleep(std::time::Duration::from_millis(30));
        assert!((battery.charge() - expected).abs() < 1e-6 && !battery.charging());
        battery.dock();
        assert!(battery.charging());
        let docked = battery.charge();
        assert!(docked < expected, "driving to the dock costs charge");
        // Charged up (0.5 a second), it leaves the dock by itself.
        std::thread::sleep(std::time::Duration::from_millis(1200));
        assert!(!battery.charging() && battery.charge() >= FULL, "{}", battery.charge());
        // Never below the floor.
        let flat = SimBattery::new(model, 0.03, 0);
        for _ in 0..100 {
            flat.item();
        }
        assert_eq!(flat.charge(), FLOOR);
    }
}
