//! How a Table II run ended: the checks of the finished shelf (what
//! perception sees, and under physics what the world holds) and the kinds
//! of failure the bench counts, so that its report says why runs failed
//! and not only how many.

use protocol::{Product, Slot};
use serde::Serialize;

use robot_agent::executor::ExecError;
use robot_agent::motion::execute::{seen_at, Seen};
use robot_sim::scene::Scene;

/// Why a run failed, as the report counts it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureKind {
    /// The teaching session did not give the task's goal, or no action
    /// could be demonstrated.
    Teaching,
    /// No demonstrated action reached a slot from any stance.
    Unreachable,
    /// The arm or the held item hit something.
    Collision,
    /// The fingers closed on nothing, or the item slipped out of them.
    EmptyGrasp,
    /// The camera or the perception of a frame failed.
    Perception,
    /// A controller refused, timed out or went away.
    Device,
    /// An item fell off the board (physics).
    Dropped,
    /// An item rests tilted by 5° or more (physics).
    Tipped,
    /// A release or a push moved a neighbour by more than 1 cm (physics).
    PushedNeighbour,
    /// An item rests more than 1 cm from its slot (physics: the truth).
    OffSlot,
    /// A box rests turned by more than 10° (physics).
    Turned,
    /// Perception sees an item more than 1 cm off its slot.
    PerceivedOffSlot,
    /// Perception sees a slot empty at the end.
    Empty,
    /// Perception sees more objects than slots.
    Extra,
}

/// A failed run: its kind, what happened, and how many placements it had
/// retried by then.
#[derive(Debug, Clone)]
pub struct RunFailure {
    pub kind: FailureKind,
    pub reason: String,
    pub retries: usize,
}

impl std::fmt::Display for RunFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (after {} retries)", self.reason, self.retries)
    }
}

impl RunFailure {
    pub fn new(kind: FailureKind, reason: impl Into<String>) -> Self {
        RunFailure { kind, reason: reason.into(), retries: 0 }
    }

    /// The failure of an execution step.
    pub fn of_exec(error: &ExecError) -> Self {
        let kind = match error {
            ExecError::Unreachable { reason, .. } if reason.contains("the arm hit something") => FailureKind::Collision,
            ExecError::Unreachable { reason, .. } if reason.contains("nothing between the fingers") => FailureKind::EmptyGrasp,
            ExecError::Unreachable { .. } | ExecError::Layout(_) => FailureKind::Unreachable,
            ExecError::Perception(_) => FailureKind::Perception,
            ExecError::NoStock | ExecError::Device(_) | ExecError::Fault(_) => FailureKind::Device,
        };
        RunFailure::new(kind, error.to_string())
    }

    pub fn with_retries(self, retries: usize) -> Self {
        RunFailure { retries, ..self }
    }
}

/// What the final look saw: the largest distance of an item from its
/// slot, and when that is over 1 cm, the failure it makes.
pub struct FinalLook {
    pub worst_m: f64,
    pub off_slot: Option<RunFailure>,
}

/// The final look, or why the shelf does not show the goal at all: a slot
/// empty or an extra object. An item more than 1 cm off is reported with
/// the simulator's own error beside it.
pub fn check_final(seen: &[Seen], slots: &[Slot], product: &Product, scene: &Scene) -> Result<FinalLook, RunFailure> {
    let mut worst: f64 = 0.0;
    let mut worst_offset = (0.0, 0.0);
    for s in slots {
        let Some(o) = seen_at(seen, s, product) else {
            return Err(RunFailure::new(FailureKind::Empty, format!("slot (row {}, column {}, stack {}) empty at the end", s.row, s.column, s.stack)));
        };
        if (o.x - s.x).hypot(o.y - s.y) > worst {
            worst = (o.x - s.x).hypot(o.y - s.y);
            worst_offset = (o.x - s.x, o.y - s.y);
        }
    }
    if seen.len() != slots.len() {
        return Err(RunFailure::new(FailureKind::Extra, format!("{} objects on the board for {} slots", seen.len(), slots.len())));
    }
    let off_slot = (worst > 0.01).then(|| {
        // What the simulator knows, for the report: is it the item or the
        // perception of it that is off?
        let truth = slots
            .iter()
            .map(|s| scene.objects.iter().filter(|o| o.stack == s.stack).map(|o| (o.x - s.x).hypot(o.y - s.y)).fold(f64::INFINITY, f64::min))
            .fold(0.0, f64::max);
        RunFailure::new(
            FailureKind::PerceivedOffSlot,
            format!(
                "an item {:.1} mm off its slot as perceived ({:+.1} mm along the board, {:+.1} mm in; {:.1} mm in the simulator)",
                worst * 1000.0,
                worst_offset.0 * 1000.0,
                worst_offset.1 * 1000.0,
                truth * 1000.0
            ),
        )
    });
    Ok(FinalLook { worst_m: worst, off_slot })
}

/// The truth after physics: nothing fell off the board, no operation moved
/// a neighbour by more than 1 cm, and every slot holds an item within 1 cm
/// and 10° of it, upright (under 5° of tilt); or which of these failed
/// first.
pub fn check_settled(scene: &Scene, slots: &[Slot], product: &Product, dropped: usize, disturbed: (usize, Option<&str>)) -> Result<(), RunFailure> {
    if dropped > 0 {
        return Err(RunFailure::new(FailureKind::Dropped, format!("dropped: {dropped} item(s) fell off the board")));
    }
    if let (count @ 1.., first) = disturbed {
        return Err(RunFailure::new(FailureKind::PushedNeighbour, format!("pushed a neighbour: {} ({count} in all)", first.unwrap_or("?"))));
    }
    let round = matches!(product.shape, protocol::Shape::Cylinder | protocol::Shape::Cone);
    for s in slots {
        let at = |o: &&robot_sim::scene::SceneObject| o.board == 0 && o.stack == s.stack;
        let nearest = scene.objects.iter().filter(at).min_by(|a, b| (a.x - s.x).hypot(a.y - s.y).total_cmp(&(b.x - s.x).hypot(b.y - s.y)));
        let slot = format!("slot (row {}, column {}, stack {})", s.row, s.column, s.stack);
        let Some(o) = nearest else { return Err(RunFailure::new(FailureKind::Empty, format!("{slot}: empty"))) };
        let off = (o.x - s.x).hypot(o.y - s.y);
        let tilt = o.tilt_rad().to_degrees();
        if tilt >= 5.0 {
            return Err(RunFailure::new(FailureKind::Tipped, format!("tipped: {slot}: its item leans {tilt:.0}°")));
        }
        if off > 0.01 {
            return Err(RunFailure::new(FailureKind::OffSlot, format!("off its slot: {slot}: its item is {:.1} mm away", off * 1000.0)));
        }
        let turned = (o.theta - s.theta).rem_euclid(std::f64::consts::PI);
        let turned = turned.min(std::f64::consts::PI - turned).to_degrees();
        if !round && turned > 10.0 {
            return Err(RunFailure::new(FailureKind::Turned, format!("turned: {slot}: its item is turned {turned:.0}°")));
        }
    }
    Ok(())
}
