//! The robot's battery as the agent simulates it: it drains by the fleet's
//! energy model for every metre driven and every item handled, and charges
//! only on the dock (aisle 0), where a robot sent to charge stays until
//! full. A real Fetch reports its own charge instead (the driver's battery
//! state); the coordinator plans with the same model either way.

use std::time::Duration;

use protocol::EnergyModel;

/// Charge at which a charging robot leaves the dock.
pub const FULL: f32 = 0.98;
/// The lowest charge reported: a Fetch shuts down before it is empty.
pub const FLOOR: f32 = 0.02;

/// State of charge and whether the robot is on the dock charging.
#[derive(Debug, Clone)]
pub struct Battery {
    model: EnergyModel,
    charge: f32,
    charging: bool,
}

impl Battery {
    pub fn new(model: EnergyModel, charge: f32) -> Self {
        Battery { model, charge: charge.clamp(FLOOR, 1.0), charging: false }
    }

    pub fn charge(&self) -> f32 {
        self.charge
    }

    pub fn charging(&self) -> bool {
        self.charging
    }

    /// Drove between two aisles.
    pub fn drive(&mut self, from_aisle: u16, to_aisle: u16) {
        self.drain(EnergyModel::metres_between(from_aisle, to_aisle) * self.model.per_metre);
    }

    /// Picked and placed one item.
    pub fn item(&mut self) {
        self.drain(self.model.per_item);
    }

    /// Docked (after driving there): charges from now on until full.
    pub fn dock(&mut self) {
        self.charging = true;
    }

    /// Time passed; on the dock the battery charges, and the robot leaves
    /// it when full. Returns `true` when charging just ended.
    pub fn tick(&mut self, elapsed: Duration) -> bool {
        if !self.charging {
            return false;
        }
        self.charge = (self.charge + self.model.charge_per_s * elapsed.as_secs_f32()).min(1.0);
        if self.charge >= FULL {
            self.charging = false;
            return true;
        }
        false
    }

    fn drain(&mut self, amount: f32) {
        self.charge = (self.charge - amount).max(FLOOR);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn driving_and_items_drain_and_only_the_dock_charges() {
        let model = EnergyModel::default();
        let mut battery = Battery::new(model, 0.5);
        battery.drive(0, 10); // 30 m
        battery.item();
        let expected = 0.5 - 30.0 * model.per_metre - model.per_item;
        assert!((battery.charge() - expected).abs() < 1e-6);
        // Off the dock, time does not charge it.
        assert!(!battery.tick(Duration::from_secs(60)));
        assert!((battery.charge() - expected).abs() < 1e-6);
        battery.dock();
        assert!(battery.charging());
        assert!(!battery.tick(Duration::from_secs(10)));
        assert!(battery.charge() > expected + 0.09);
        // Charged up, it leaves the dock.
        assert!(battery.tick(Duration::from_secs(100)));
        assert!(!battery.charging() && battery.charge() >= FULL);
        // Never below the floor.
        let mut flat = Battery::new(model, 0.03);
        for _ in 0..100 {
            flat.item();
        }
        assert_eq!(flat.charge(), FLOOR);
    }
}
