//! What a product looks like to a colour camera: where its label is and
//! its colours. A product stands "with its label front" (`Product`'s
//! frame): at yaw θ = 0 the label faces the aisle (−y of the shelf frame).
//! Perception tells which way a label faces from where its colour is seen
//! (`labels`); the simulator's camera renders the same looks.
//!
//! The catalogue holds the products a store starts with (Table II's); a
//! product without a look gets no label reading, which perception says
//! (`PlacedObject::label` is `None`) rather than guess.

use protocol::Product;
use serde::Serialize;

/// Where the label is on the package.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelFace {
    /// On the front face only (boxes, bags): it has a yaw.
    Front,
    /// Around the whole side (cans): every yaw shows it, there is no yaw
    /// to read (the goal's `LabelOrientation::Any`).
    WrapAround,
}

/// A product's label and the rest of its package.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Look {
    pub face: LabelFace,
    /// Red, green, blue of the label.
    pub label: [u8; 3],
    /// Red, green, blue of every other face (back, sides, top).
    pub body: [u8; 3],
}

impl Look {
    /// Whether a colour is the label's rather than the body's: nearer the
    /// label's hue than the body's, by chromaticity (colour over
    /// brightness), so the shading of a face does not move it.
    pub fn is_label(&self, colour: [u8; 3]) -> bool {
        let d = |a: [u8; 3]| distance(chromaticity(a), chromaticity(colour));
        d(self.label) < d(self.body)
    }
}

/// A colour without its brightness: r, g over r + g + b, and how grey it
/// is not.
fn chromaticity(c: [u8; 3]) -> [f32; 3] {
    let [r, g, b] = c.map(f32::from);
    let sum = (r + g + b).max(1.0);
    let saturation = (r.max(g).max(b) - r.min(g).min(b)) / r.max(g).max(b).max(1.0);
    [r / sum, g / sum, saturation * 0.5]
}

fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|i| (a[i] - b[i]) * (a[i] - b[i])).sum()
}

/// The catalogue's look of `product`, by name.
pub fn look_of(product: &Product) -> Option<Look> {
    let front = |label, body| Some(Look { face: LabelFace::Front, label, body });
    let wrap = |label, body| Some(Look { face: LabelFace::WrapAround, label, body });
    match product.name.as_str() {
        "tin can" => wrap([200, 40, 40], [185, 185, 190]),
        "soda can" => wrap([30, 90, 200], [190, 190, 195]),
        "cereal box" => front([235, 190, 40], [40, 80, 170]),
        "toothpaste" => front([220, 30, 40], [235, 235, 235]),
        "candy bag" => front([240, 120, 20], [130, 40, 150]),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_table_ii_product_has_a_look_whose_colours_tell_apart() {
        for product in protocol::product::table_ii_products() {
            let look = look_of(&product).unwrap_or_else(|| panic!("{} has no look", product.name));
            assert_eq!(look.face == LabelFace::WrapAround, product.shape.round(), "{}", product.name);
            // Shaded to half its brightness, each colour is still itself.
            let half = |c: [u8; 3]| c.map(|v| v / 2);
            assert!(look.is_label(look.label) && look.is_label(half(look.label)), "{}", product.name);
            assert!(!look.is_label(look.body) && !look.is_label(half(look.body)), "{}", product.name);
        }
    }
}
