//! The fill loop's bookkeeping, shared by every path that fills a shelf: a
//! fleet job (the runtime drives it between its pause, cancel and fencing
//! checks), Table II (the evaluation drives it directly) and the tests.
//! Each step is one [`JobExecutor::place_next`](crate::executor::JobExecutor::place_next);
//! [`FillLoop::on_step`] decides what the step means for the slots left:
//! done, placed again within [`MAX_PLACEMENTS_PER_SLOT`], or skipped with a
//! reason (filled by someone else, no action reaches it). Only a fault of
//! the robot itself ends the loop early.

use std::collections::{BTreeMap, HashMap};

use protocol::messages::robot_to_coordinator::{AuditFindings, SlotIndex};
use protocol::Slot;

use crate::executor::{Check, ExecError, Step};

/// Placements at one slot before it is skipped as "still empty": the
/// first, and two more when the look after it still saw the slot empty.
pub const MAX_PLACEMENTS_PER_SLOT: u8 = 3;

/// Why a slot was left unfilled.
#[derive(Debug, Clone, PartialEq)]
pub enum SkipReason {
    /// Seen filled before the robot got to it.
    FilledMeanwhile,
    /// No demonstrated action reaches it (or the motion there failed).
    Unreachable(String),
    /// Still seen empty after [`MAX_PLACEMENTS_PER_SLOT`] placements.
    StillEmpty,
}

impl std::fmt::Display for SkipReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SkipReason::FilledMeanwhile => write!(f, "filled by someone else before the robot got to it"),
            SkipReason::Unreachable(why) => write!(f, "unreachable: {why}"),
            SkipReason::StillEmpty => write!(f, "still seen empty after {MAX_PLACEMENTS_PER_SLOT} placements"),
        }
    }
}

/// What a step tells the job's report.
#[derive(Debug, Clone, PartialEq)]
pub enum FillEvent {
    /// An item placed at `slot`; `placed` counts the slots placed at so
    /// far (a retry at the same slot does not count again).
    Placed { slot: Slot, placed: u16 },
    /// `slot` is left unfilled.
    Skipped { slot: Slot, reason: SkipReason },
}

/// The loop's state: the slots left, in the goal's filling order, and
/// what was done.
#[derive(Debug, Clone, Default)]
pub struct FillLoop {
    todo: Vec<Slot>,
    tries: HashMap<(u8, u8, u8), u8>,
    /// Placements made (a retry counts again).
    pub placed: u16,
    /// Placements at a slot already worked on.
    pub retries: u16,
    /// Slots placed whose look after saw the item on its slot.
    pub on_slot: Vec<Slot>,
    pub skipped: Vec<(Slot, SkipReason)>,
    /// How often each action was chosen.
    pub actions_used: BTreeMap<String, usize>,
}

fn index(slot: &Slot) -> (u8, u8, u8) {
    (slot.row, slot.column, slot.stack)
}

impl FillLoop {
    pub fn new(todo: Vec<Slot>) -> Self {
        FillLoop { todo, ..FillLoop::default() }
    }

    /// The slots left, the next first.
    pub fn todo(&self) -> &[Slot] {
        &self.todo
    }

    pub fn is_done(&self) -> bool {
        self.todo.is_empty()
    }

    fn remove(&mut self, slot: &Slot) {
        self.todo.retain(|s| index(s) != index(slot));
    }

    fn skip(&mut self, slot: Slot, reason: SkipReason, events: &mut Vec<FillEvent>) {
        self.remove(&slot);
        self.skipped.push((slot, reason.clone()));
        events.push(FillEvent::Skipped { slot, reason });
    }

    /// Takes one step's result. `Err` is a fault that ends the job (the
    /// robot's devices, perception, the layout); a slot's own failure is a
    /// skip.
    pub fn on_step(&mut self, step: Result<Step, ExecError>) -> Result<Vec<FillEvent>, ExecError> {
        let mut events = Vec::new();
        match step {
            Ok(Step::Placed { slot, action, check }) => {
                self.placed = self.placed.saturating_add(1);
                *self.actions_used.entry(action).or_insert(0) += 1;
                let tries = self.tries.entry(index(&slot)).or_insert(0);
                *tries += 1;
                if *tries > 1 {
                    self.retries = self.retries.saturating_add(1);
                }
                let tries = *tries;
                events.push(FillEvent::Placed { slot, placed: self.slots_placed() });
                match check {
                    Check::OnSlot => {
                        self.on_slot.push(slot);
                        self.remove(&slot);
                    }
                    Check::Off | Check::Hidden => self.remove(&slot),
                    Check::Empty if tries >= MAX_PLACEMENTS_PER_SLOT => self.skip(slot, SkipReason::StillEmpty, &mut events),
                    Check::Empty => {}
                }
            }
            Ok(Step::FilledMeanwhile { slot }) => self.skip(slot, SkipReason::FilledMeanwhile, &mut events),
            Err(ExecError::Unreachable { row, column, stack, reason }) => {
                let Some(slot) = self.todo.iter().find(|s| index(s) == (row, column, stack)).copied() else {
                    return Err(ExecError::Unreachable { row, column, stack, reason });
                };
                self.skip(slot, SkipReason::Unreachable(reason), &mut events);
            }
            Err(other) => return Err(other),
        }
        Ok(events)
    }

    /// The distinct slots an item was placed at.
    pub fn slots_placed(&self) -> u16 {
        u16::try_from(self.tries.len()).unwrap_or(u16::MAX)
    }

    /// Whether nothing was placed and every slot was skipped as
    /// unreachable: the program cannot fill this shelf at all.
    pub fn nothing_reachable(&self) -> bool {
        self.placed == 0 && !self.skipped.is_empty() && self.skipped.iter().all(|(_, r)| matches!(r, SkipReason::Unreachable(_)))
    }

    /// The slots placed that the final look saw filled on their slot (the
    /// label facing as the program placed it, where it could be read).
    pub fn verified(&self, final_look: &AuditFindings) -> u16 {
        let seen_wrong = |&(row, column, stack): &(u8, u8, u8)| {
            let i = SlotIndex { row, column, stack };
            final_look.empty.contains(&i) || final_look.off_slot.contains(&i) || final_look.hidden.contains(&i) || final_look.label_turned.contains(&i)
        };
        let skipped = |i: &(u8, u8, u8)| self.skipped.iter().any(|(s, _)| index(s) == *i);
        let count = self.tries.keys().filter(|i| !skipped(i) && !seen_wrong(i)).count();
        u16::try_from(count).unwrap_or(u16::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slot(column: u8) -> Slot {
        Slot { row: 0, column, stack: 0, x: f64::from(column) * 0.1, y: 0.05, z: 0.0, theta: 0.0 }
    }

    fn placed(column: u8, check: Check) -> Result<Step, ExecError> {
        Ok(Step::Placed { slot: slot(column), action: "place".into(), check })
    }

    #[test]
    fn a_slot_filled_meanwhile_is_skipped_and_the_rest_filled() {
        let mut fill = FillLoop::new(vec![slot(0), slot(1), slot(2)]);
        fill.on_step(placed(0, Check::OnSlot)).unwrap();
        let events = fill.on_step(Ok(Step::FilledMeanwhile { slot: slot(1) })).unwrap();
        assert_eq!(events, vec![FillEvent::Skipped { slot: slot(1), reason: SkipReason::FilledMeanwhile }]);
        fill.on_step(placed(2, Check::OnSlot)).unwrap();
        assert!(fill.is_done());
        assert_eq!((fill.placed, fill.retries, fill.skipped.len()), (2, 0, 1));
        assert_eq!(fill.verified(&AuditFindings::default()), 2);
        assert!(!fill.nothing_reachable());
    }

    #[test]
    fn an_item_seen_gone_is_placed_again_within_the_bound() {
        let mut fill = FillLoop::new(vec![slot(0)]);
        for _ in 0..MAX_PLACEMENTS_PER_SLOT - 1 {
            fill.on_step(placed(0, Check::Empty)).unwrap();
            assert_eq!(fill.todo().len(), 1);
        }
        let events = fill.on_step(placed(0, Check::Empty)).unwrap();
        assert!(matches!(events.last(), Some(FillEvent::Skipped { reason: SkipReason::StillEmpty, .. })), "{events:?}");
        assert!(fill.is_done());
        assert_eq!((fill.placed, fill.retries), (3, 2));
        assert_eq!(fill.verified(&AuditFindings::default()), 0);
    }

    #[test]
    fn an_unreachable_slot_is_skipped_and_a_device_fault_ends_the_loop() {
        let mut fill = FillLoop::new(vec![slot(0), slot(1)]);
        let unreachable = ExecError::Unreachable { row: 0, column: 0, stack: 0, reason: "no demonstrated action is reachable there".into() };
        fill.on_step(Err(unreachable)).unwrap();
        assert_eq!(fill.todo(), &[slot(1)]);
        assert!(fill.on_step(Err(ExecError::Device("arm controller aborted".into()))).is_err());
        assert!(fill.nothing_reachable());
    }

    #[test]
    fn the_final_look_decides_what_is_verified() {
        let mut fill = FillLoop::new(vec![slot(0), slot(1)]);
        fill.on_step(placed(0, Check::OnSlot)).unwrap();
        fill.on_step(placed(1, Check::Hidden)).unwrap();
        let look = AuditFindings { off_slot: vec![SlotIndex { row: 0, column: 0, stack: 0 }], ..AuditFindings::default() };
        assert_eq!(fill.verified(&look), 1);
    }
}
