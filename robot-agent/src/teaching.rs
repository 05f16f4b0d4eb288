//! The robot's teaching sessions, driven over its `teach` queryable.
//!
//! The robot hosts the sessions because it is the one that perceives the
//! demonstrations; the dashboard's drag and drop reaches it as the same
//! [`TeachStep`]s through the coordinator. Sessions rank over the fleet's
//! hypothesis space with the newest fleet prior held when they start (Table
//! I before any is received). A robot keeps a bounded number of sessions and
//! forgets idle ones, so an abandoned browser tab costs nothing for long.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::messages::coordinator_to_client::FleetPrior;
use protocol::messages::coordinator_to_robot::TeachRequest;
use protocol::messages::robot_to_coordinator::{TeachErrorKind, TeachReply};

use goal_inference::prior::{PriorParams, FLEET_SPACE_LEN};
use goal_inference::{HypothesisSpace, Prior, TeachingSession};
use protocol::job::MAX_REASON_LEN;
use protocol::reach::MAX_UNREACHED;
use protocol::teach::TeachStep;
use protocol::{ActionOrigin, ActionSource, LibraryAction, ReachReport, UnreachedSlot};

use crate::reach::ReachModel;

/// Sessions one robot holds at once.
pub const MAX_SESSIONS: usize = 8;
/// A session untouched this long is dropped.
pub const SESSION_IDLE: Duration = Duration::from_secs(30 * 60);

struct Held {
    session: TeachingSession,
    touched: Instant,
    /// Library actions the teacher added, in order.
    added: Vec<LibraryAction>,
}

/// What a confirmation would store, before the robot checks its slots:
/// the session's most likely goal and the actions it would be performed
/// with, each with where it comes from.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub session: u64,
    pub product: protocol::Product,
    pub shelf: protocol::ShelfGeometry,
    pub goal: protocol::Arrangement,
    pub actions: Vec<protocol::Action>,
    pub sources: Vec<ActionSource>,
}

impl Candidate {
    /// The actions by name, each with where it comes from.
    fn origins(&self) -> Vec<ActionOrigin> {
        self.actions.iter().zip(&self.sources).map(|(a, s)| ActionOrigin { name: a.name.clone(), source: *s }).collect()
    }

    /// The report of a robot that cannot check (no arm model).
    pub fn unchecked(&self) -> Result<ReachReport, String> {
        let slots = self.goal.slots(&self.product, &self.shelf).map_err(|e| e.to_string())?.len();
        Ok(ReachReport {
            shelf: self.shelf,
            slots: u16::try_from(slots).unwrap_or(u16::MAX),
            unreached: Vec::new(),
            checked: false,
            accepted_partial: false,
            actions: self.origins(),
        })
    }

    /// The report of the robot's check with `model`.
    pub fn check(&self, model: &ReachModel) -> Result<ReachReport, String> {
        let slots = self.goal.slots(&self.product, &self.shelf).map_err(|e| e.to_string())?.len();
        let unreached = model.unreached(&self.product, &self.goal, &self.actions, &self.shelf).map_err(|e| e.to_string())?;
        let unreached = unreached
            .into_iter()
            .take(MAX_UNREACHED)
            .map(|u| UnreachedSlot {
                row: u.slot.row,
                column: u.slot.column,
                stack: u.slot.stack,
                x_m: u.slot.x as f32,
                y_m: u.slot.y as f32,
                reason: clip(&u.reason, MAX_REASON_LEN),
            })
            .collect();
        Ok(ReachReport {
            shelf: self.shelf,
            slots: u16::try_from(slots).unwrap_or(u16::MAX),
            unreached,
            checked: true,
            accepted_partial: false,
            actions: self.origins(),
        })
    }
}

/// `text` cut to at most `max` bytes on a character boundary.
fn clip(text: &str, max: usize) -> String {
    if text.len() <= max {
        return text.to_string();
    }
    let mut end = max.saturating_sub(3);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}...", &text[..end])
}

/// The teaching sessions of one robot.
pub struct TeachingHost {
    space: Arc<HypothesisSpace>,
    table_i: Arc<Prior>,
    /// The fleet prior by revision, converted once.
    fleet: Option<(u64, Arc<Prior>)>,
    sessions: HashMap<u64, Held>,
}

impl Default for TeachingHost {
    fn default() -> Self {
        let space = Arc::new(HypothesisSpace::new(true));
        debug_assert_eq!(space.len(), FLEET_SPACE_LEN);
        let table_i = Arc::new(Prior::table_i(&space, PriorParams::default()));
        TeachingHost { space, table_i, fleet: None, sessions: HashMap::new() }
    }
}

impl TeachingHost {
    pub fn sessions(&self) -> usize {
        self.sessions.len()
    }

    fn prior(&mut self, fleet: Option<&FleetPrior>) -> Arc<Prior> {
        let Some(fleet) = fleet.filter(|p| p.probabilities.len() == self.space.len()) else {
            return self.table_i.clone();
        };
        if self.fleet.as_ref().is_none_or(|(rev, _)| *rev != fleet.revision) {
            match Prior::from_weights(fleet.probabilities.clone()) {
                Some(prior) => self.fleet = Some((fleet.revision, Arc::new(prior))),
                None => return self.table_i.clone(),
            }
        }
        self.fleet.as_ref().map(|(_, p)| p.clone()).unwrap_or_else(|| self.table_i.clone())
    }

    /// The product session `session` teaches, if the robot holds it.
    pub fn product_of(&self, session: u64) -> Option<protocol::Product> {
        self.sessions.get(&session).map(|held| held.session.product().clone())
    }

    /// Makes each of `seen` (the products perceived on the shelf) a
    /// demonstration of `session`; one that contradicts the others is
    /// skipped. Returns the view, or why nothing could be taught.
    pub fn demonstrate_seen(&mut self, session: u64, seen: &[protocol::teach::Placement], stocking: protocol::teach::Stocking, now: Instant) -> TeachReply {
        let Some(held) = self.sessions.get_mut(&session) else { return no_session(session) };
        held.touched = now;
        if seen.is_empty() {
            let product = &held.session.product().name;
            return TeachReply::Error { kind: TeachErrorKind::Refused, message: format!("no {product} on the shelf in front of the robot") };
        }
        // Supports before what stands on them, as a teacher places them.
        let mut ordered = seen.to_vec();
        ordered.sort_by(|a, b| (a.stack, a.y, a.x).partial_cmp(&(b.stack, b.y, b.x)).unwrap_or(std::cmp::Ordering::Equal));
        let mut taught = 0;
        for placement in ordered {
            match held.session.step(TeachStep::Demonstrate(placement)) {
                Ok(_) => taught += 1,
                Err(e) => tracing::debug!(?placement, error = %e, "a perceived object was not taken as a demonstration"),
            }
        }
        // A full shelf's counts are the arrangement's, as `infer-shelf` takes them.
        if stocking == protocol::teach::Stocking::Full && taught > 0 {
            let (product, shelf) = (held.session.product().clone(), *held.session.shelf());
            if let Err(e) = crate::shelf_inference::specify_counts(&mut held.session, &product, &shelf) {
                return TeachReply::Error { kind: TeachErrorKind::Refused, message: e.to_string() };
            }
        }
        tracing::info!(session, seen = seen.len(), taught, ?stocking, "taught from the shelf in front of the robot");
        TeachReply::View(held.session.view())
    }

    /// Answers one request; `fleet` is the newest fleet prior the robot holds.
    pub fn handle(&mut self, request: TeachRequest, fleet: Option<&FleetPrior>, now: Instant) -> TeachReply {
        self.sessions.retain(|_, held| now.duration_since(held.touched) < SESSION_IDLE);
        let refused = |message: String| TeachReply::Error { kind: TeachErrorKind::Refused, message };
        match request {
            TeachRequest::Start { session, product, shelf } => {
                if !self.sessions.contains_key(&session) && self.sessions.len() >= MAX_SESSIONS {
                    return TeachReply::Error { kind: TeachErrorKind::Busy, message: format!("this robot already holds {MAX_SESSIONS} teaching sessions") };
                }
                let prior = self.prior(fleet);
                match TeachingSession::new(self.space.clone(), prior, product, shelf) {
                    Ok(held) => {
                        let view = held.view();
                        self.sessions.insert(session, Held { session: held, touched: now, added: Vec::new() });
                        TeachReply::View(view)
                    }
                    Err(e) => refused(e.to_string()),
                }
            }
            TeachRequest::Step { session, step } => match self.sessions.get_mut(&session) {
                Some(_) if step == TeachStep::Confirm => self.confirm_unchecked(session, false, now),
                Some(held) => {
                    held.touched = now;
                    match held.session.step(step) {
                        Ok(view) => TeachReply::View(view),
                        Err(e) => refused(e.to_string()),
                    }
                }
                None => no_session(session),
            },
            TeachRequest::Confirm { session, accept_partial } => self.confirm_unchecked(session, accept_partial, now),
            TeachRequest::AddAction { session, action } => match self.sessions.get_mut(&session) {
                Some(held) => {
                    held.touched = now;
                    let product = held.session.product().clone();
                    let goal = held.session.view().suggestions.first().map(|s| s.arrangement).unwrap_or_default();
                    if crate::motion::actions::library_action(&product, &goal, action).is_none() {
                        return refused(format!("{} has no \"{}\" action in the shape library", product.name, action.describe()));
                    }
                    if !held.added.contains(&action) {
                        held.added.push(action);
                    }
                    TeachReply::View(held.session.view())
                }
                None => no_session(session),
            },
            TeachRequest::View { session } => match self.sessions.get_mut(&session) {
                Some(held) => {
                    held.touched = now;
                    TeachReply::View(held.session.view())
                }
                None => no_session(session),
            },
            TeachRequest::Close { session } => match self.sessions.remove(&session) {
                Some(_) => TeachReply::Closed,
                None => no_session(session),
            },
            // The runtime perceives first and calls `demonstrate_seen`.
            TeachRequest::Perceive { session, .. } => match self.sessions.contains_key(&session) {
                true => refused("perceiving needs the robot's camera: ask the robot's runtime".into()),
                false => no_session(session),
            },
        }
    }
}

impl TeachingHost {
    /// The goal and actions confirming `session` would store; the reply
    /// to send instead when there is nothing to confirm.
    pub fn candidate(&mut self, session: u64, now: Instant) -> Result<Candidate, Box<TeachReply>> {
        let Some(held) = self.sessions.get_mut(&session) else { return Err(Box::new(no_session(session))) };
        held.touched = now;
        let view = held.session.view();
        if view.confirmed.is_some() {
            return Err(Box::new(TeachReply::Error { kind: TeachErrorKind::Refused, message: "the session is already confirmed".into() }));
        }
        let Some(best) = view.suggestions.first() else {
            return Err(Box::new(TeachReply::Error { kind: TeachErrorKind::Refused, message: "no arrangement to confirm".into() }));
        };
        let (product, goal) = (held.session.product().clone(), best.arrangement);
        // The goal is the user's; how this robot performs it is its own:
        // the shape library's actions, and those the teacher added.
        let mut actions = crate::motion::actions::taught_goal_actions(&product, &goal);
        let mut sources = vec![ActionSource::ShapeLibrary; actions.len()];
        for which in &held.added {
            if let Some(action) = crate::motion::actions::library_action(&product, &goal, *which) {
                if actions.len() < protocol::program::MAX_ACTIONS && !actions.iter().any(|a| a.name == action.name) {
                    actions.push(action);
                    sources.push(ActionSource::AddedByTeacher);
                }
            }
        }
        Ok(Candidate { session, product, shelf: *held.session.shelf(), goal, actions, sources })
    }

    /// Confirms `candidate` after the robot's check `reach`: refused with
    /// the unreached slots unless every slot is reached or the teacher
    /// accepts a partial program.
    pub fn confirm_checked(&mut self, candidate: Candidate, mut reach: ReachReport, accept_partial: bool, now: Instant) -> TeachReply {
        let Some(held) = self.sessions.get_mut(&candidate.session) else { return no_session(candidate.session) };
        held.touched = now;
        if !reach.unreached.is_empty() && !accept_partial {
            return TeachReply::Unreachable { view: held.session.view(), reach };
        }
        reach.accepted_partial = !reach.unreached.is_empty();
        match held.session.step(TeachStep::Confirm) {
            Ok(view) if view.confirmed == Some(candidate.goal) => TeachReply::Confirmed { view, actions: candidate.actions, reach },
            Ok(_) => TeachReply::Error { kind: TeachErrorKind::Refused, message: "the session changed while its slots were checked".into() },
            Err(e) => TeachReply::Error { kind: TeachErrorKind::Refused, message: e.to_string() },
        }
    }

    /// Confirms without a kinematic check (a robot with no arm model, or
    /// a host driven directly).
    fn confirm_unchecked(&mut self, session: u64, accept_partial: bool, now: Instant) -> TeachReply {
        let candidate = match self.candidate(session, now) {
            Ok(c) => c,
            Err(reply) => return *reply,
        };
        match candidate.unchecked() {
            Ok(reach) => self.confirm_checked(candidate, reach, accept_partial, now),
            Err(why) => TeachReply::Error { kind: TeachErrorKind::Refused, message: why },
        }
    }
}

fn no_session(session: u64) -> TeachReply {
    TeachReply::Error { kind: TeachErrorKind::NoSession, message: format!("no teaching session {session} on this robot") }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::teach::{Parameter, Placement, Value};
    use protocol::{Product, Shape, ShelfGeometry};

    fn can() -> Product {
        Product::new("soda can", Shape::Cylinder, 0.066, 0.066, 0.122).unwrap()
    }

    fn view(reply: TeachReply) -> protocol::teach::TeachView {
        match reply {
            TeachReply::View(v) => v,
            other => panic!("expected a view, got {other:?}"),
        }
    }

    #[test]
    fn a_session_runs_from_start_to_confirm() {
        let mut host = TeachingHost::default();
        let now = Instant::now();
        let v = view(host.handle(TeachRequest::Start { session: 1, product: can(), shelf: ShelfGeometry::default() }, None, now));
        assert_eq!(v.suggestions.len(), 4);
        for x in [0.033, 0.099] {
            let p = Placement { x, y: 0.033, theta: 0.0, stack: 0 };
            view(host.handle(TeachRequest::Step { session: 1, step: TeachStep::Demonstrate(p) }, None, now));
        }
        let v =
            view(host.handle(TeachRequest::Step { session: 1, step: TeachStep::Specify { parameter: Parameter::Stacks, value: Value::Count(2) } }, None, now));
        assert!(v.suggestions.iter().all(|s| s.arrangement.stacks == 2));
        view(host.handle(TeachRequest::Step { session: 1, step: TeachStep::Select(0) }, None, now));
        let (v, actions, reach) = match host.handle(TeachRequest::Step { session: 1, step: TeachStep::Confirm }, None, now) {
            TeachReply::Confirmed { view, actions, reach } => (view, actions, reach),
            other => panic!("expected a confirmation, got {other:?}"),
        };
        let goal = v.confirmed.expect("confirmed");
        assert_eq!(actions, crate::motion::actions::taught_goal_actions(&can(), &goal), "the robot's own actions for the goal");
        assert!(protocol::Validate::validate(&TeachReply::Confirmed { view: v.clone(), actions, reach: reach.clone() }).is_ok());
        assert!(!reach.checked && reach.unreached.is_empty(), "a host without an arm model confirms unchecked");
        assert_eq!(goal.stacks, 2);
        assert!(goal.columns >= 2);
        assert_eq!(v.placements.len(), 2);
    }

    #[test]
    fn unknown_sessions_and_refused_steps_are_errors_that_change_nothing() {
        let mut host = TeachingHost::default();
        let now = Instant::now();
        let r = host.handle(TeachRequest::View { session: 9 }, None, now);
        assert!(matches!(r, TeachReply::Error { kind: TeachErrorKind::NoSession, .. }));
        view(host.handle(TeachRequest::Start { session: 1, product: can(), shelf: ShelfGeometry::default() }, None, now));
        let off = Placement { x: 5.0, y: 0.0, theta: 0.0, stack: 0 };
        let r = host.handle(TeachRequest::Step { session: 1, step: TeachStep::Demonstrate(off) }, None, now);
        assert!(matches!(r, TeachReply::Error { kind: TeachErrorKind::Refused, .. }), "{r:?}");
        let v = view(host.handle(TeachRequest::View { session: 1 }, None, now));
        assert!(v.placements.is_empty());
        assert_eq!(host.handle(TeachRequest::Close { session: 1 }, None, now), TeachReply::Closed);
        assert_eq!(host.sessions(), 0);
    }

    #[test]
    fn sessions_are_bounded_and_idle_ones_expire() {
        let mut host = TeachingHost::default();
        let now = Instant::now();
        for id in 0..MAX_SESSIONS as u64 {
            view(host.handle(TeachRequest::Start { session: id, product: can(), shelf: ShelfGeometry::default() }, None, now));
        }
        let r = host.handle(TeachRequest::Start { session: 99, product: can(), shelf: ShelfGeometry::default() }, None, now);
        assert!(matches!(r, TeachReply::Error { kind: TeachErrorKind::Busy, .. }));
        let later = now + SESSION_IDLE + Duration::from_secs(1);
        view(host.handle(TeachRequest::Start { session: 99, product: can(), shelf: ShelfGeometry::default() }, None, later));
        assert_eq!(host.sessions(), 1);
    }

    #[test]
    fn a_fleet_prior_reorders_the_first_suggestions() {
        let mut host = TeachingHost::default();
        let now = Instant::now();
        let table = view(host.handle(TeachRequest::Start { session: 1, product: can(), shelf: ShelfGeometry::default() }, None, now));
        // A prior that puts nearly all weight on the last hypothesis.
        let mut probabilities = vec![1e-6; FLEET_SPACE_LEN];
        probabilities[FLEET_SPACE_LEN - 1] = 1.0;
        let total: f64 = probabilities.iter().sum();
        let fleet = FleetPrior {
            revision: 3,
            space: goal_inference::prior::FLEET_SPACE.into(),
            probabilities: probabilities.iter().map(|p| p / total).collect(),
            programs_learned: 10,
        };
        let learned = view(host.handle(TeachRequest::Start { session: 2, product: can(), shelf: ShelfGeometry::default() }, Some(&fleet), now));
        assert_ne!(table.suggestions[0].arrangement, learned.suggestions[0].arrangement);
        assert!(learned.suggestions[0].probability > 0.9);
    }
}
