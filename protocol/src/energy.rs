//! What driving and handling items cost a robot's battery, shared by the
//! coordinator (which will not send a robot on a job it cannot finish) and
//! the simulator (whose robots' batteries drain and charge by it).

use serde::{Deserialize, Serialize};

use crate::validate::{in_range, Validate, ValidationError};

/// Distance between neighbouring aisles, metres; the dock is aisle 0.
pub const AISLE_PITCH_M: f32 = 3.0;

/// State-of-charge costs, as fractions of a full battery.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct EnergyModel {
    /// Per metre driven.
    pub per_metre: f32,
    /// Per item picked and placed (arm, torso, perception).
    pub per_item: f32,
    /// Gained per second on the dock.
    pub charge_per_s: f32,
}

impl Default for EnergyModel {
    /// A Fetch in a store, sped up so a demo shows charging: 2 km or 250
    /// items on a charge, a full charge in 100 s on the dock.
    fn default() -> Self {
        EnergyModel { per_metre: 0.0005, per_item: 0.004, charge_per_s: 0.01 }
    }
}

impl EnergyModel {
    /// Metres between two aisles.
    pub fn metres_between(from_aisle: u16, to_aisle: u16) -> f32 {
        f32::from(from_aisle.abs_diff(to_aisle)) * AISLE_PITCH_M
    }

    /// What a job costs: drive from `from_aisle` to the shelf's aisle,
    /// handle `items`, and drive back to the dock to charge afterwards.
    pub fn job_cost(&self, from_aisle: u16, job_aisle: u16, items: u16) -> f32 {
        let metres = Self::metres_between(from_aisle, job_aisle) + Self::metres_between(job_aisle, 0);
        metres * self.per_metre + f32::from(items) * self.per_item
    }
}

impl Validate for EnergyModel {
    fn validate(&self) -> Result<(), ValidationError> {
        in_range("energy.per_metre", self.per_metre.into(), 0.0, 0.1)?;
        in_range("energy.per_item", self.per_item.into(), 0.0, 0.5)?;
        in_range("energy.charge_per_s", self.charge_per_s.into(), 1e-6, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_costs_the_drive_there_and_to_the_dock_and_its_items() {
        let e = EnergyModel::default();
        // From aisle 2 to aisle 5 (9 m), back to the dock (15 m), 10 items.
        let cost = e.job_cost(2, 5, 10);
        assert!((cost - (24.0 * 0.0005 + 10.0 * 0.004)).abs() < 1e-6, "{cost}");
        assert!(e.validate().is_ok());
        assert!(EnergyModel { charge_per_s: 0.0, ..e }.validate().is_err());
    }
}
