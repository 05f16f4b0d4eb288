//! Example values of the protocol's types, shared by the load benchmarks,
//! the tests of every crate and the docs, so that none keeps a copy.

use nalgebra::Isometry3;

use crate::*;

/// The store the samples' provenance names.
pub const SAMPLE_STORE: &str = "store-a";

/// A one-row program of three cereal boxes 1 cm apart, with one
/// pick-and-place-from-the-front action. A shortcut robot (the load
/// benchmarks', the fleet tests') never reads the action; the real
/// executor's programs come from teaching.
pub fn cereal_boxes_program() -> ShelfProgram {
    let step = |landmark, gripper| ActionStep { landmark, pose: Isometry3::identity(), gripper };
    ShelfProgram {
        id: ProgramId::new("cereal-boxes").expect("a valid id"),
        version: 1,
        product: Product::new("cereal box", Shape::Box, 0.19, 0.07, 0.28).expect("a valid product"),
        goal: Arrangement { rows: Rows::Count(1), columns: 3, column_gap: Gap(0.01), label: LabelOrientation::Front, ..Arrangement::default() },
        actions: vec![Action {
            name: "place from the front".into(),
            primitives: vec![Primitive::Pick, Primitive::PlaceFront],
            steps: vec![step(Landmark::PickStation, GripperState::Closed), step(Landmark::Shelf, GripperState::Open)],
        }],
        provenance: Provenance {
            robot: RobotId::new("bench").expect("a valid id"),
            store: StoreId::new(SAMPLE_STORE).expect("a valid id"),
            taught_at_ms: 0,
            parent_version: None,
        },
    }
}

/// A store of the samples' size for tests and benchmarks: 500 aisles (the
/// most a layout has) of 2 bays of 2 standard boards.
pub fn sample_layout(store: &str) -> crate::StoreLayout {
    crate::StoreLayout::uniform(StoreId::new(store).expect("a valid store id"), crate::store_layout::MAX_AISLES as u16, 2, 2, ShelfGeometry::default())
}

/// Fill the default shelf at `aisle`, bay 1, board 1 of `store` with
/// `program`'s latest version, at priority 1.
pub fn fill_spec(store: &str, program: &ShelfProgram, aisle: u16) -> JobSpec {
    JobSpec {
        store: StoreId::new(store).expect("a valid store id"),
        shelf: ShelfLocation { aisle, bay: 1, board: 1, geometry: ShelfGeometry::default() },
        program: program.id.clone(),
        program_version: None,
        quantity: Quantity::Fill,
        priority: 1,
        not_before_ms: None,
        deadline_ms: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_samples_are_valid() {
        cereal_boxes_program().validate().unwrap();
        fill_spec(SAMPLE_STORE, &cereal_boxes_program(), 3).validate().unwrap();
    }
}
