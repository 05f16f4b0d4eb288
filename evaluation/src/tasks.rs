//! The eight benchmark tasks of the paper's Table II: product, grid and the
//! manipulation actions each needs. "Not touching" is a 2 cm gap, "close
//! distance" 1 cm, interleaving a 3 cm overlap of neighbouring bags.

use protocol::product::table_ii_products;
use protocol::{Arrangement, Gap, Layout, Primitive, Product, Rows, ShelfGeometry};

/// One row of Table II.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchmarkTask {
    pub id: u8,
    pub product: Product,
    pub goal: Arrangement,
    pub primitives: Vec<Primitive>,
}

impl BenchmarkTask {
    /// Items in the finished arrangement on `shelf`.
    pub fn items(&self, shelf: &ShelfGeometry) -> usize {
        self.goal.slots(&self.product, shelf).map_or(0, |s| s.len())
    }
}

fn product(name: &str) -> Product {
    table_ii_products().into_iter().find(|p| p.name == name).expect("a Table II product")
}

/// The shelf the tasks are set on: a standard board section.
pub fn task_shelf() -> ShelfGeometry {
    ShelfGeometry::default()
}

/// Table II, in order.
pub fn table_ii() -> Vec<BenchmarkTask> {
    use Primitive::*;
    let grid = |rows: u8, columns: u8, stacks: u8, row_gap: f32, column_gap: f32| Arrangement {
        rows: Rows::Count(rows),
        columns,
        stacks,
        row_gap: Gap(row_gap),
        column_gap: Gap(column_gap),
        ..Arrangement::default()
    };
    let task = |id, name: &str, goal, primitives: Vec<Primitive>| BenchmarkTask { id, product: product(name), goal, primitives };
    vec![
        task(1, "tin can", grid(4, 1, 1, 0.02, 0.0), vec![Pick, PlaceFront]),
        task(2, "tin can", grid(2, 2, 2, 0.02, 0.02), vec![Pick, PlaceFront]),
        task(3, "tin can", grid(1, 4, 1, 0.0, 0.0), vec![Pick, PlaceFront, PushLeft]),
        task(4, "cereal box", grid(1, 3, 1, 0.0, 0.01), vec![Pick, PlaceFront, PushLeft]),
        task(5, "toothpaste", grid(1, 3, 1, 0.0, 0.01), vec![Pick, PlaceFront, PushLeft]),
        task(6, "tin can", Arrangement { layout: Layout::OffGrid, ..grid(3, 3, 1, 0.0, 0.0) }, vec![Pick, PlaceFront, PushLeftFront]),
        task(7, "soda can", Arrangement { layout: Layout::OffGrid, ..grid(3, 3, 1, 0.0, 0.0) }, vec![Pick, PlaceFront, PushLeftFront]),
        task(8, "candy bag", Arrangement { layout: Layout::Interleaved, ..grid(2, 3, 1, 0.0, -0.03) }, vec![Pick, PlaceTop]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_fits_the_task_shelf() {
        let shelf = task_shelf();
        let counts: Vec<usize> = table_ii().iter().map(|t| t.items(&shelf)).collect();
        assert_eq!(counts, [4, 8, 4, 3, 3, 9, 9, 6]);
    }
}
