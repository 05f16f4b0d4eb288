//! The objects on one surface, in two modes. Every connected segment of the
//! height map is one object standing on the surface; with a known product,
//! a segment is split into products only when a whole number of them
//! explains it (its cells lie in their footprints, its tops at whole
//! multiples of the product's height). Any other segment is an unknown
//! object, reported as its oriented box, never forced into product-sized
//! pieces.

use protocol::Product;

use super::appendages::attach_appendages;
use super::height_map::{centres_in, covered_fraction, footprint_of, Footprint, HeightMap, EXPLAINED_FRACTION};
use super::labels::read_labels;
use super::looks::look_of;
use super::segments::{oriented_box, segments, Segment};
use super::{ObjectKind, PerceptionConfig, PlacedObject, Surface, WorkPoint};

/// What one surface holds.
#[derive(Debug, Default)]
pub(super) struct Found {
    pub objects: Vec<PlacedObject>,
    /// Points in segments too small, or too thin and high, to be objects.
    pub noise_points: usize,
}

/// The product stacks split out of one level cluster.
#[derive(Clone)]
struct Split {
    level: u8,
    cells: Vec<usize>,
    centres: Vec<(f64, f64)>,
}

/// The objects standing on `surface` (and below the next surface up,
/// `upper`). The points the surface and its objects use are marked in
/// `claimed`.
pub(super) fn objects_on(
    points: &[WorkPoint],
    claimed: &mut [bool],
    index: usize,
    surface: &Surface,
    upper: f64,
    product: Option<&Product>,
    config: &PerceptionConfig,
) -> Found {
    let mut map = HeightMap::build(points, surface, upper, config);
    let (mut segments, mut label) = segments(&map, claimed);
    attach_appendages(&mut map, &mut segments, &mut label);
    // With a product: its stacks, cluster by cluster, grouped by segment.
    let mut splits: Vec<Vec<Split>> = (0..segments.len()).map(|_| Vec::new()).collect();
    let footprint = product.map(|p| {
        let (width, depth, round) = footprint_of(p);
        let cells = if round { std::f64::consts::PI * width * depth / 4.0 } else { width * depth } / (map.cell * map.cell);
        Footprint { width, depth, round, cells }
    });
    if let (Some(p), Some(f)) = (product, &footprint) {
        for (level, cells) in map.clusters(p.height_m) {
            let Some(segment) = cells.iter().map(|&c| label[c]).find(|&l| l != u32::MAX) else { continue };
            let centres = centres_in(&map, level, &cells, p.height_m, f);
            tracing::debug!(level, cells = cells.len(), objects = centres.len(), "cluster split");
            splits[segment as usize].push(Split { level, cells, centres });
        }
    }
    let mut found = Found::default();
    for (segment, splits) in segments.iter().zip(&splits) {
        if segment.points.len() < config.min_object_points {
            found.noise_points += segment.points.len();
            continue;
        }
        if let (Some(p), Some(f)) = (product, &footprint) {
            if let Some((splits, theta)) = explanation(&map, segment, splits, p, f) {
                found.objects.extend(products(&map, index, segment, &splits, p, theta));
                continue;
            }
        }
        let b = oriented_box(segment, &map);
        // A thin sliver high above the surface stands on nothing: the front
        // edge of the board above, a hanging label.
        if b.bottom > 0.03 && b.height - b.bottom < 0.02 {
            found.noise_points += segment.points.len();
            continue;
        }
        let ((x, y), position) = map.to_shelf(b.centre.0, b.centre.1);
        found.objects.push(PlacedObject {
            kind: ObjectKind::Unknown,
            surface: index,
            x,
            y,
            theta: b.yaw,
            stack: 0,
            footprint: [b.width, b.depth],
            height_m: b.height,
            position,
            camera_xyz: None,
            points: segment.points.len(),
            truncated: segment.truncated,
            label: None,
        });
    }
    if let Some(look) = product.and_then(look_of) {
        read_labels(&map, points, &mut found.objects, &look);
    }
    found
}

/// The product stacks that explain `segment`, and their yaw: as split
/// square to the board, or a quarter turn round (a box put back sideways
/// by a shopper). When both explain it, the turned one must have fewer
/// items and footprints adding up nearer the area seen: a box turned round
/// is one object, not three thin ones standing inside each other, while
/// five touching toothpaste boxes are five, not four lying across them,
/// and three spaced ones (their gaps blurred by the sensor) not four.
fn explanation(map: &HeightMap, segment: &Segment, splits: &[Split], product: &Product, f: &Footprint) -> Option<(Vec<Split>, f64)> {
    // How far the items' footprints are from the clusters' cells, as a
    // ratio either way.
    let misfit = |splits: &[Split]| {
        let covered: f64 = splits.iter().map(|s| s.centres.len() as f64 * f.cells).sum();
        let seen = splits.iter().map(|s| s.cells.len()).sum::<usize>().max(1) as f64;
        (covered / seen).ln().abs()
    };
    let items = |splits: &[Split]| splits.iter().map(|s| s.centres.len()).sum::<usize>();
    let square = explained(map, segment, splits, product, f).then(|| splits.to_vec());
    // One item square to the board explains it as well as any.
    let single = square.as_deref().is_some_and(|s| items(s) <= 1);
    let turned = (!single && !f.round && (f.width - f.depth).abs() > 2.0 * map.cell)
        .then(|| {
            let turned = Footprint { width: f.depth, depth: f.width, ..*f };
            let splits: Vec<Split> = splits
                .iter()
                .map(|s| Split { level: s.level, cells: s.cells.clone(), centres: centres_in(map, s.level, &s.cells, product.height_m, &turned) })
                .collect();
            explained(map, segment, &splits, product, &turned).then_some(splits)
        })
        .flatten();
    match (square, turned) {
        (Some(square), Some(turned)) if items(&turned) < items(&square) && misfit(&turned) < misfit(&square) => Some((turned, std::f64::consts::FRAC_PI_2)),
        (Some(square), _) => Some((square, 0.0)),
        (None, Some(turned)) => Some((turned, std::f64::consts::FRAC_PI_2)),
        (None, None) => None,
    }
}

/// Whether the product stacks found in a segment explain it: some were
/// found, every cluster's tops stand at its level's height, and the
/// stacks' footprints (give or take 1.5 cells) cover the segment's cells.
fn explained(map: &HeightMap, segment: &Segment, splits: &[Split], product: &Product, f: &Footprint) -> bool {
    if splits.iter().all(|s| s.centres.is_empty()) {
        return false;
    }
    let h = product.height_m;
    let tolerance = (0.15 * h).max(0.01);
    for split in splits.iter().filter(|s| !s.centres.is_empty()) {
        let top = f64::from(split.level) * h;
        let at_level = split.cells.iter().filter(|&&c| (f64::from(map.height[c]) - top).abs() <= tolerance).count();
        if (at_level as f64) < 0.3 * split.cells.len() as f64 {
            tracing::debug!(level = split.level, cells = split.cells.len(), at_level, "segment unexplained: tops off the level");
            return false;
        }
    }
    let centres: Vec<(f64, f64)> = splits.iter().flat_map(|s| s.centres.iter().copied()).collect();
    // A handle or grip lies outside the footprint by nature.
    let body: Vec<usize> = segment.cells.iter().copied().filter(|&c| !map.appendage[c]).collect();
    let share = covered_fraction(map, &body, &centres, f);
    let explained = share >= EXPLAINED_FRACTION;
    if !explained {
        tracing::debug!(cells = segment.cells.len(), covered = share, stacks = centres.len(), "segment unexplained: cells outside the footprints");
    }
    explained
}

/// The products of an explained segment: a stack of level L at each centre
/// gives L objects, levels 0 to L − 1, at yaw `theta` (0, or a quarter
/// turn when the turned footprint explained it).
fn products(map: &HeightMap, index: usize, segment: &Segment, splits: &[Split], product: &Product, theta: f64) -> Vec<PlacedObject> {
    let mut objects = Vec::new();
    let centres = splits.iter().map(|s| s.centres.len() * usize::from(s.level)).sum::<usize>().max(1);
    for split in splits {
        for &(u, w) in &split.centres {
            let ((x, y), position) = map.to_shelf(u, w);
            for s in 0..split.level {
                objects.push(PlacedObject {
                    kind: ObjectKind::Product,
                    surface: index,
                    x,
                    y,
                    theta,
                    stack: s,
                    footprint: [product.width_m, product.depth_m],
                    height_m: product.height_m,
                    position: [position[0], position[1], position[2] + f64::from(s) * product.height_m],
                    camera_xyz: None,
                    points: segment.points.len() / centres,
                    truncated: segment.truncated,
                    label: None,
                });
            }
        }
    }
    objects
}
