//! The teaching session: the state machine that both the robot (kinesthetic
//! demonstrations) and the dashboard (drag and drop, drop-downs, the four
//! suggestions, Fig. 7) drive.
//!
//! Every step returns a [`TeachView`]: the current estimate τ_M, the top 4
//! suggestions with probabilities and the parameters still ambiguous. A step
//! that would leave no consistent arrangement, or a placement off the shelf,
//! is refused with a [`TeachError`] and leaves the session unchanged.

use std::sync::Arc;

use protocol::arrangement::{MAX_COLUMNS, MAX_GAP_M, MAX_OVERLAP_M, MAX_STACKS};
use protocol::{Arrangement, Gap, LabelOrientation, Layout, Product, Rows, Shape, ShelfGeometry};
use thiserror::Error;

use super::estimate::{estimate, Observation, Placement};
use super::posterior::{Constraints, Ranking, Suggestion};
use super::prior::Prior;
use super::space::{GapClass, Hypothesis, HypothesisSpace, RowClass};

pub use protocol::teach::{Parameter, Value, MAX_PLACEMENTS, SUGGESTIONS};
use protocol::teach::{TeachStep, TeachSuggestion, TeachView};

/// The gap used for "spaced" when none was demonstrated.
pub const DEFAULT_SPACED_GAP_M: f64 = 0.03;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum TeachError {
    #[error("placement at x={x:.3} m, y={y:.3} m, stack {stack} is off the shelf ({width:.2} m × {depth:.2} m, {max_stacks} stacks)")]
    OffShelf { x: f64, y: f64, stack: u8, width: f64, depth: f64, max_stacks: u8 },
    #[error("placement has a coordinate that is not a finite number")]
    NotFinite,
    #[error("{0}")]
    BadValue(String),
    #[error("that would rule out every arrangement: {0}")]
    Contradiction(String),
    #[error("suggestion {index} does not exist (there are {available})")]
    NoSuchSuggestion { index: usize, available: usize },
    #[error("the session is already confirmed")]
    Confirmed,
    #[error("too many placements (at most {MAX_PLACEMENTS})")]
    TooManyPlacements,
}

#[derive(Debug, Clone)]
pub struct TeachingSession {
    space: Arc<HypothesisSpace>,
    prior: Arc<Prior>,
    product: Product,
    shelf: ShelfGeometry,
    placements: Vec<Placement>,
    constraints: Constraints,
    observation: Observation,
    ranking: Ranking,
    steps: u32,
    /// The goal, once confirmed.
    confirmed: Option<Arrangement>,
}

impl TeachingSession {
    /// A session for `product` on `shelf`, ranking over `space` with `prior`
    /// (one probability per hypothesis of `space`).
    pub fn new(space: Arc<HypothesisSpace>, prior: Arc<Prior>, product: Product, shelf: ShelfGeometry) -> Result<Self, TeachError> {
        use protocol::Validate;
        product.validate().map_err(|e| TeachError::BadValue(e.to_string()))?;
        shelf.validate().map_err(|e| TeachError::BadValue(e.to_string()))?;
        if prior.len() != space.len() {
            return Err(TeachError::BadValue(format!("prior has {} entries for a space of {}", prior.len(), space.len())));
        }
        if product.width_m > shelf.width_m || product.depth_m > shelf.depth_m || product.height_m > shelf.clearance_m {
            return Err(TeachError::BadValue(format!("{} does not fit on the shelf", product.name)));
        }
        let constraints = Constraints { stackable: product.shape.stackable(), ..Constraints::default() };
        let observation = Observation::default();
        let ranking = Ranking::new(&space, &prior, &observation, &constraints).ok_or_else(|| TeachError::Contradiction("empty space".into()))?;
        Ok(TeachingSession { space, prior, product, shelf, placements: Vec::new(), constraints, observation, ranking, steps: 0, confirmed: None })
    }

    pub fn product(&self) -> &Product {
        &self.product
    }

    /// The shelf the goal is taught for.
    pub fn shelf(&self) -> &ShelfGeometry {
        &self.shelf
    }

    pub fn placements(&self) -> &[Placement] {
        &self.placements
    }

    fn max_stacks(&self) -> u8 {
        ((self.shelf.clearance_m / self.product.height_m).floor() as u8).clamp(1, MAX_STACKS)
    }

    /// Tries a new state; commits it only if some arrangement survives.
    fn apply(&mut self, placements: Vec<Placement>, constraints: Constraints, why: impl FnOnce() -> String) -> Result<TeachView, TeachError> {
        if self.confirmed.is_some() {
            return Err(TeachError::Confirmed);
        }
        let observation = estimate(&self.product, &placements);
        let mut ranking = Ranking::default();
        if !ranking.update(&self.space, &self.prior, &observation, &constraints) {
            return Err(TeachError::Contradiction(why()));
        }
        self.placements = placements;
        self.constraints = constraints;
        self.observation = observation;
        self.ranking = ranking;
        self.steps += 1;
        Ok(self.view())
    }

    /// The user placed one more object (shelf frame).
    pub fn demonstrate(&mut self, placement: Placement) -> Result<TeachView, TeachError> {
        if ![placement.x, placement.y, placement.theta].iter().all(|v| v.is_finite()) {
            return Err(TeachError::NotFinite);
        }
        let (hw, hd) = (self.product.width_m / 2.0, self.product.depth_m / 2.0);
        let on_shelf = placement.x >= hw - 0.02
            && placement.x <= self.shelf.width_m - hw + 0.02
            && placement.y >= hd - 0.02
            && placement.y <= self.shelf.depth_m - hd + 0.02
            && placement.stack < self.max_stacks();
        if !on_shelf {
            return Err(TeachError::OffShelf {
                x: placement.x,
                y: placement.y,
                stack: placement.stack,
                width: self.shelf.width_m,
                depth: self.shelf.depth_m,
                max_stacks: self.max_stacks(),
            });
        }
        if self.placements.len() >= MAX_PLACEMENTS {
            return Err(TeachError::TooManyPlacements);
        }
        let mut placements = self.placements.clone();
        placements.push(placement);
        let constraints = self.constraints;
        self.apply(placements, constraints, || "the placement contradicts the specified parameters".into())
    }

    /// Removes the last placement (the user took the object back).
    pub fn undo_demonstration(&mut self) -> Result<TeachView, TeachError> {
        let mut placements = self.placements.clone();
        placements.pop();
        let constraints = self.constraints;
        self.apply(placements, constraints, || "cannot happen: fewer objects constrain less".into())
    }

    /// The user set a parameter.
    pub fn specify(&mut self, parameter: Parameter, value: Value) -> Result<TeachView, TeachError> {
        let mut c = self.constraints;
        let bad = |what: &str| Err(TeachError::BadValue(format!("{parameter:?} takes {what}, not {value:?}")));
        match (parameter, value) {
            (Parameter::Rows, Value::Rows(r)) => c.rows = Some(r),
            (Parameter::Columns, Value::Count(n)) if (1..=MAX_COLUMNS).contains(&n) => c.columns = Some(n),
            (Parameter::Columns, _) => return bad("a count 1..=7"),
            (Parameter::Stacks, Value::Count(n)) if (1..=MAX_STACKS).contains(&n) => c.stacks = Some(n),
            (Parameter::Stacks, _) => return bad("a count 1..=5"),
            (Parameter::RowGap, Value::Gap(g)) => c.row_gap = Some(g),
            (Parameter::ColumnGap, Value::Gap(g)) => c.column_gap = Some(g),
            (Parameter::Layout, Value::Layout(l)) if self.space.with_layout() && matches!(l, Layout::Grid | Layout::OffGrid) => c.layout = Some(l),
            (Parameter::Layout, _) => return bad("grid or off-grid"),
            (Parameter::Rows, _) => return bad("one or fill"),
            (Parameter::RowGap | Parameter::ColumnGap, _) => return bad("touching or spaced"),
        }
        self.apply(self.placements.clone(), c, || format!("{parameter:?} = {value:?} contradicts what was demonstrated or specified"))
    }

    /// The user cleared a parameter.
    pub fn unspecify(&mut self, parameter: Parameter) -> Result<TeachView, TeachError> {
        let mut c = self.constraints;
        match parameter {
            Parameter::Rows => c.rows = None,
            Parameter::Columns => c.columns = None,
            Parameter::Stacks => c.stacks = None,
            Parameter::RowGap => c.row_gap = None,
            Parameter::ColumnGap => c.column_gap = None,
            Parameter::Layout => c.layout = None,
        }
        self.apply(self.placements.clone(), c, || "cannot happen: fewer constraints".into())
    }

    /// The user picked suggestion `index` (0-based) of the current top 4: it
    /// becomes fully specified.
    pub fn select(&mut self, index: usize) -> Result<TeachView, TeachError> {
        let top = self.ranking.top(&self.space, SUGGESTIONS);
        let Some(choice) = top.get(index) else {
            return Err(TeachError::NoSuchSuggestion { index, available: top.len() });
        };
        let h = choice.hypothesis;
        let c = Constraints {
            rows: Some(h.rows),
            columns: Some(h.columns),
            stacks: Some(h.stacks),
            row_gap: h.row_gap,
            column_gap: h.column_gap,
            layout: h.layout,
            stackable: self.constraints.stackable,
        };
        self.apply(self.placements.clone(), c, || "cannot happen: a suggestion is consistent".into())
    }

    /// Ends teaching with the most likely arrangement as the goal.
    pub fn confirm(&mut self) -> Result<Arrangement, TeachError> {
        if self.confirmed.is_some() {
            return Err(TeachError::Confirmed);
        }
        let best = self.ranking.top(&self.space, 1);
        let best = best.first().ok_or_else(|| TeachError::Contradiction("nothing to confirm".into()))?;
        let goal = self.arrangement_of(&best.hypothesis);
        self.confirmed = Some(goal);
        self.steps += 1;
        Ok(goal)
    }

    /// The current view: what the dashboard shows and the robot sends.
    pub fn view(&self) -> TeachView {
        let suggestions = self
            .ranking
            .top(&self.space, SUGGESTIONS)
            .into_iter()
            .map(|Suggestion { hypothesis, probability, .. }| TeachSuggestion { arrangement: self.arrangement_of(&hypothesis), probability })
            .collect();
        TeachView {
            observation: self.observation,
            constraints: self.constraints,
            suggestions,
            ambiguous: self.ambiguous(),
            remaining: self.ranking.remaining().min(u32::MAX as usize) as u32,
            steps: self.steps,
            placements: self.placements.clone(),
            confirmed: self.confirmed,
        }
    }

    /// Applies one step as the dashboard or robot interface sends it.
    pub fn step(&mut self, step: TeachStep) -> Result<TeachView, TeachError> {
        match step {
            TeachStep::Demonstrate(p) => self.demonstrate(p),
            TeachStep::Undo => self.undo_demonstration(),
            TeachStep::Specify { parameter, value } => self.specify(parameter, value),
            TeachStep::Unspecify(parameter) => self.unspecify(parameter),
            TeachStep::Select(index) => self.select(index.into()),
            TeachStep::Confirm => self.confirm().map(|_| self.view()),
        }
    }

    /// The ranking, for evaluation.
    pub fn ranking(&self) -> &Ranking {
        &self.ranking
    }

    fn ambiguous(&self) -> Vec<Parameter> {
        let mut live = self.space.hypotheses().iter().zip(self.ranking.posterior()).filter(|(_, p)| **p > 0.0).map(|(h, _)| h);
        let Some(first) = live.next() else { return Vec::new() };
        let mut differs = [false; 6];
        for h in live {
            differs[0] |= h.rows != first.rows;
            differs[1] |= h.columns != first.columns;
            differs[2] |= h.stacks != first.stacks;
            differs[3] |= h.row_gap != first.row_gap;
            differs[4] |= h.column_gap != first.column_gap;
            differs[5] |= h.layout != first.layout;
        }
        let all = [Parameter::Rows, Parameter::Columns, Parameter::Stacks, Parameter::RowGap, Parameter::ColumnGap, Parameter::Layout];
        all.into_iter().zip(differs).filter(|(_, d)| *d).map(|(p, _)| p).collect()
    }

    /// Turns a hypothesis into a goal: measured gaps in metres where they
    /// were demonstrated, interleaving for overlapping soft packs, label to
    /// the front for products with a flat face.
    pub fn arrangement_of(&self, h: &Hypothesis) -> Arrangement {
        let interleaved = self.product.shape == Shape::SoftPack && self.observation.layout == Some(Layout::Interleaved);
        let gap = |class: Option<GapClass>, observed: Option<super::estimate::GapObservation>| -> Gap {
            match class {
                None | Some(GapClass::Touching) => Gap::TOUCHING,
                Some(GapClass::Spaced) => {
                    let measured = observed.filter(|o| o.class == GapClass::Spaced).map(|o| o.mean_m);
                    let metres = measured.unwrap_or(DEFAULT_SPACED_GAP_M);
                    let min = if interleaved { -f64::from(MAX_OVERLAP_M) } else { 0.0 };
                    Gap(metres.clamp(min, f64::from(MAX_GAP_M)) as f32)
                }
            }
        };
        Arrangement {
            rows: match h.rows {
                RowClass::One => Rows::Count(1),
                RowClass::Fill => Rows::FillDepth,
            },
            columns: h.columns,
            stacks: h.stacks,
            row_gap: gap(h.row_gap, self.observation.row_gap),
            column_gap: gap(h.column_gap, self.observation.column_gap),
            layout: if interleaved { Layout::Interleaved } else { h.layout.unwrap_or(Layout::Grid) },
            label: if self.product.shape.round() { LabelOrientation::Any } else { LabelOrientation::Front },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prior::PriorParams;

    fn session(product: Product) -> TeachingSession {
        let space = Arc::new(HypothesisSpace::new(true));
        let prior = Arc::new(Prior::table_i(&space, PriorParams::default()));
        TeachingSession::new(space, prior, product, ShelfGeometry::default()).unwrap()
    }

    fn can() -> Product {
        Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap()
    }

    /// The user flow of the issue: two cans side by side, three stacks,
    /// pick the second suggestion, confirm.
    #[test]
    fn user_teaches_two_cans_three_stacks_and_picks_the_second_suggestion() {
        let mut s = session(can());
        let v = s.demonstrate(Placement { x: 0.0375, y: 0.0375, theta: 0.0, stack: 0 }).unwrap();
        assert_eq!(v.observation.columns, 1);
        let v = s.demonstrate(Placement { x: 0.1125, y: 0.0375, theta: 0.0, stack: 0 }).unwrap();
        assert_eq!((v.observation.columns, v.observation.column_gap.unwrap().class), (2, GapClass::Touching));
        assert_eq!(v.suggestions.len(), 4);
        assert!(v.ambiguous.contains(&Parameter::Stacks));
        let v = s.specify(Parameter::Stacks, Value::Count(3)).unwrap();
        assert!(v.suggestions.iter().all(|x| x.arrangement.stacks == 3 && x.arrangement.columns >= 2));
        assert!(!v.ambiguous.contains(&Parameter::Stacks));
        let second = v.suggestions[1];
        let v = s.select(1).unwrap();
        assert_eq!(v.suggestions.len(), 1);
        assert_eq!(v.remaining, 1);
        assert_eq!(v.suggestions[0].arrangement, second.arrangement);
        let goal = s.confirm().unwrap();
        assert_eq!(goal, second.arrangement);
        assert_eq!(goal.stacks, 3);
        assert_eq!(goal.column_gap, Gap::TOUCHING);
        assert_eq!(s.view().steps, 5);
        assert_eq!(s.specify(Parameter::Stacks, Value::Count(2)), Err(TeachError::Confirmed));
    }

    #[test]
    fn contradictions_are_refused_and_change_nothing() {
        let mut s = session(can());
        s.demonstrate(Placement { x: 0.0375, y: 0.0375, theta: 0.0, stack: 0 }).unwrap();
        s.demonstrate(Placement { x: 0.1125, y: 0.0375, theta: 0.0, stack: 0 }).unwrap();
        let before = s.view();
        assert!(matches!(s.specify(Parameter::Columns, Value::Count(1)), Err(TeachError::Contradiction(_))));
        assert!(matches!(s.specify(Parameter::ColumnGap, Value::Gap(GapClass::Spaced)), Err(TeachError::Contradiction(_))));
        assert!(matches!(s.specify(Parameter::Columns, Value::Count(9)), Err(TeachError::BadValue(_))));
        assert!(matches!(s.demonstrate(Placement { x: 5.0, y: 0.0375, theta: 0.0, stack: 0 }), Err(TeachError::OffShelf { .. })));
        assert!(matches!(s.demonstrate(Placement { x: f64::NAN, y: 0.0, theta: 0.0, stack: 0 }), Err(TeachError::NotFinite)));
        assert!(matches!(s.select(7), Err(TeachError::NoSuchSuggestion { .. })));
        assert_eq!(s.view(), before);
        // Specifying 2 columns then placing a third column is refused too.
        s.specify(Parameter::Columns, Value::Count(2)).unwrap();
        assert!(matches!(s.demonstrate(Placement { x: 0.1875, y: 0.0375, theta: 0.0, stack: 0 }), Err(TeachError::Contradiction(_))));
        assert_eq!(s.placements().len(), 2);
        s.unspecify(Parameter::Columns).unwrap();
        s.demonstrate(Placement { x: 0.1875, y: 0.0375, theta: 0.0, stack: 0 }).unwrap();
    }

    #[test]
    fn measured_spacing_becomes_the_goal_gap() {
        let boxes = Product::new("cereal box", Shape::Box, 0.19, 0.07, 0.28).unwrap();
        let mut s = session(boxes);
        s.demonstrate(Placement { x: 0.095, y: 0.035, theta: 0.0, stack: 0 }).unwrap();
        s.demonstrate(Placement { x: 0.095 + 0.19 + 0.012, y: 0.035, theta: 0.0, stack: 0 }).unwrap();
        s.specify(Parameter::Rows, Value::Rows(RowClass::One)).unwrap();
        s.specify(Parameter::Columns, Value::Count(3)).unwrap();
        let goal = s.confirm().unwrap();
        assert_eq!((goal.rows, goal.columns, goal.stacks), (Rows::Count(1), 3, 1));
        assert!((goal.column_gap.0 - 0.012).abs() < 1e-6, "{:?}", goal.column_gap);
        assert_eq!(goal.label, LabelOrientation::Front);
    }

    #[test]
    fn non_stackable_products_never_suggest_stacks() {
        let bottle = Product::new("bottle", Shape::Cone, 0.08, 0.08, 0.3).unwrap();
        let s = session(bottle);
        assert!(s.view().suggestions.iter().all(|x| x.arrangement.stacks == 1));
    }
}
