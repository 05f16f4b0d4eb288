//! The teaching-strategy evaluation of the paper (Sec. IV-A/B, Fig. 5, 6).
//!
//! A data set of arrangements is drawn from the prior with a fixed seed. For
//! each ground truth τ* a simulated teacher follows each of the five
//! strategies, with and without the final "select from the top 4" step, and
//! we count the actions until τ* ranks first (or, with select, until it is
//! in the top 4, plus one for the selection). Demonstrations are real object
//! placements (from the goal's slot geometry) passed through the estimator;
//! specifications are hard constraints.
//!
//! Counting, two ways ([`Counting`]): from the prior (step 0 is the prior
//! alone, so a ground truth that the prior already ranks first costs 0
//! actions), and from the first action (every teaching takes at least one
//! of the paper's three actions, demonstrate, specify or select, before the
//! user may confirm). The final confirmation is never counted. When a demonstration strategy has shown everything a
//! demonstration can show and τ* still is not first (e.g. "one row" versus
//! "fill the depth", or 4 stacks versus the more common >4), the teacher
//! corrects the top suggestion one parameter at a time by specification,
//! which is what a user of the interface would do.

use std::collections::HashMap;

use protocol::{Layout, Product, Shape, ShelfGeometry};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use goal_inference::estimate::{estimate, Placement};
use goal_inference::posterior::{Constraints, Ranking};
use goal_inference::prior::Prior;
use goal_inference::session::SUGGESTIONS;
use goal_inference::space::{GapClass, Hypothesis, HypothesisSpace, RowClass};

/// The five strategies of Sec. IV-A.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Strategy {
    /// Naive demonstration: fill rows, columns and stacks in progression.
    Nd,
    /// Optimal demonstration: one row, one column, one stack.
    Od,
    /// Demonstrate the gaps, specify n, m, s.
    Ds,
    /// Naive specification: n, m, s, dⁿ, dᵐ in order.
    Ns,
    /// Prior-aware specification: only what differs from the prior's mode.
    Pas,
}

impl Strategy {
    pub const ALL: [Strategy; 5] = [Strategy::Nd, Strategy::Od, Strategy::Ds, Strategy::Ns, Strategy::Pas];

    pub fn name(self) -> &'static str {
        match self {
            Strategy::Nd => "ND",
            Strategy::Od => "OD",
            Strategy::Ds => "D&S",
            Strategy::Ns => "NS",
            Strategy::Pas => "PaS",
        }
    }

    /// The ten strategy names of Fig. 6, in order.
    pub fn all_names() -> Vec<String> {
        Strategy::ALL.iter().flat_map(|s| [s.name().to_string(), format!("{}+select", s.name())]).collect()
    }
}

/// A teacher's action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TeachAction {
    Place(Placement),
    Specify(SpecParam),
}

/// A specification of one parameter to the ground truth's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpecParam {
    Rows,
    Columns,
    Stacks,
    RowGap,
    ColumnGap,
}

const SPEC_ORDER: [SpecParam; 5] = [SpecParam::Rows, SpecParam::Columns, SpecParam::Stacks, SpecParam::RowGap, SpecParam::ColumnGap];

/// Where the count of actions starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Counting {
    /// The prior alone may already rank the ground truth first: 0 actions.
    FromPrior,
    /// The user acts at least once (demonstrate, specify or select) before
    /// confirming; the minimum is 1.
    FromFirstAction,
}

/// Evaluation settings.
#[derive(Debug, Clone)]
pub struct EvalConfig {
    pub samples: usize,
    pub seed: u64,
    /// Rows a "fill the depth" ground truth has on the evaluation shelf.
    pub fill_rows: u8,
    /// Gap of a "spaced" ground truth, metres.
    pub spaced_gap_m: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig { samples: 3949, seed: 2019, fill_rows: 3, spaced_gap_m: 0.03 }
    }
}

/// What one teacher run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Actions counted (including the select step where used).
    pub steps: u32,
    /// Of those, placements.
    pub placements: u32,
    /// Rank of τ* after each action, starting with the prior (index 0).
    pub ranks: Vec<usize>,
}

/// Mean and standard deviation of steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    pub mean: f64,
    pub sd: f64,
}

impl Stats {
    pub fn of(values: &[u32]) -> Stats {
        let n = values.len().max(1) as f64;
        let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = values.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n;
        Stats { mean, sd: var.sqrt() }
    }
}

/// The simulated teacher's world: product, goal geometry, space and prior.
pub struct Teacher<'a> {
    space: &'a HypothesisSpace,
    prior: &'a Prior,
    product: Product,
    config: EvalConfig,
    /// The prior's most likely value of each parameter (for PaS).
    mode: Hypothesis,
}

impl<'a> Teacher<'a> {
    pub fn new(space: &'a HypothesisSpace, prior: &'a Prior, config: EvalConfig) -> Self {
        let product = Product::new("evaluation box", Shape::Box, 0.08, 0.08, 0.10).expect("valid product");
        let mode = marginal_modes(space, prior);
        Teacher { space, prior, product, config, mode }
    }

    /// Draws the data set: `samples` ground truths from the prior.
    pub fn data_set(&self) -> Vec<usize> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed);
        let cumulative: Vec<f64> = self
            .prior
            .probabilities()
            .iter()
            .scan(0.0, |acc, p| {
                *acc += p;
                Some(*acc)
            })
            .collect();
        (0..self.config.samples)
            .map(|_| {
                let u: f64 = rng.random::<f64>() * cumulative.last().copied().unwrap_or(1.0);
                // The first entry whose cumulative mass exceeds u: never one the
                // prior gives probability 0.
                cumulative.partition_point(|&c| c <= u).min(cumulative.len() - 1)
            })
            .collect()
    }

    /// The ground truth's goal slots as placements, keyed by grid index.
    fn slots(&self, truth: &Hypothesis) -> HashMap<(u8, u8, u8), Placement> {
        let goal = truth.example(self.config.fill_rows, self.config.spaced_gap_m);
        let shelf = ShelfGeometry { width_m: 2.0, depth_m: 1.0, clearance_m: 1.0 };
        goal.slots(&self.product, &shelf)
            .expect("evaluation shelf holds every arrangement")
            .into_iter()
            .map(|s| ((s.row, s.column, s.stack), Placement { x: s.x, y: s.y, theta: 0.0, stack: s.stack }))
            .collect()
    }

    /// The strategy's planned actions for `truth` (before any fallback).
    pub fn plan(&self, strategy: Strategy, truth: &Hypothesis) -> Vec<TeachAction> {
        let slots = self.slots(truth);
        let place = |r: u8, c: u8, s: u8| TeachAction::Place(slots[&(r, c, s)]);
        let rows = if truth.rows == RowClass::Fill { self.config.fill_rows } else { 1 };
        let (m, s) = (truth.columns, truth.stacks);
        let mut plan = Vec::new();
        match strategy {
            Strategy::Nd => {
                for k in 0..s {
                    for r in 0..rows {
                        for c in 0..m {
                            plan.push(place(r, c, k));
                        }
                    }
                }
            }
            Strategy::Od => {
                plan.extend((0..m).map(|c| place(0, c, 0)));
                if rows > 1 {
                    plan.push(place(1, 0, 0)); // two rows already mean "fill"
                }
                plan.extend((1..s).map(|k| place(0, 0, k)));
            }
            Strategy::Ds => {
                if m > 1 || rows > 1 {
                    plan.push(place(0, 0, 0));
                }
                if m > 1 {
                    plan.push(place(0, 1, 0));
                }
                if rows > 1 {
                    plan.push(place(1, 0, 0));
                }
                plan.extend([SpecParam::Rows, SpecParam::Columns, SpecParam::Stacks].map(TeachAction::Specify));
            }
            Strategy::Ns => {
                plan.extend([SpecParam::Rows, SpecParam::Columns, SpecParam::Stacks].map(TeachAction::Specify));
                if truth.row_gap.is_some() {
                    plan.push(TeachAction::Specify(SpecParam::RowGap));
                }
                if truth.column_gap.is_some() {
                    plan.push(TeachAction::Specify(SpecParam::ColumnGap));
                }
            }
            Strategy::Pas => {
                let mode = &self.mode;
                let gap_differs = |g: Option<GapClass>, mode_gap: Option<GapClass>| g.is_some() && g != mode_gap.or(Some(GapClass::Touching));
                if truth.rows != mode.rows {
                    plan.push(TeachAction::Specify(SpecParam::Rows));
                }
                if truth.columns != mode.columns {
                    plan.push(TeachAction::Specify(SpecParam::Columns));
                }
                if truth.stacks != mode.stacks {
                    plan.push(TeachAction::Specify(SpecParam::Stacks));
                }
                if gap_differs(truth.row_gap, mode.row_gap) {
                    plan.push(TeachAction::Specify(SpecParam::RowGap));
                }
                if gap_differs(truth.column_gap, mode.column_gap) {
                    plan.push(TeachAction::Specify(SpecParam::ColumnGap));
                }
            }
        }
        plan
    }

    /// Runs one strategy on ground truth `truth_index`, counted from the
    /// prior. The ground truth must be possible under the prior (every
    /// member of [`Teacher::data_set`] is); see [`Teacher::run_counted`].
    pub fn run(&self, strategy: Strategy, select: bool, truth_index: usize) -> Outcome {
        self.run_counted(strategy, select, truth_index, Counting::FromPrior).expect("the ground truth is possible under the prior")
    }

    /// Runs one strategy on ground truth `truth_index` with the given
    /// counting; `None` when the prior gives the ground truth probability 0
    /// (no teacher can reach it, e.g. one-row arrangements with
    /// `fill_rows = 1.0`).
    pub fn run_counted(&self, strategy: Strategy, select: bool, truth_index: usize, counting: Counting) -> Option<Outcome> {
        let truth = self.space.get(truth_index);
        let mut placements: Vec<Placement> = Vec::new();
        let mut constraints = Constraints::default();
        let mut ranking = Ranking::default();
        let mut ranks = Vec::new();
        let mut steps = 0u32;
        let mut placed = 0u32;
        let mut plan = self.plan(strategy, &truth).into_iter();
        loop {
            let obs = estimate(&self.product, &placements);
            let ok = ranking.update(self.space, self.prior, &obs, &constraints);
            debug_assert!(ok, "a consistent teacher never empties the space");
            // True specifications and consistent placements never rule the
            // ground truth out, so only a zero prior gets here.
            let rank = ranking.rank_of(truth_index)?;
            ranks.push(rank);
            let may_confirm = counting == Counting::FromPrior || steps > 0;
            if rank == 1 && may_confirm {
                break;
            }
            if select && rank <= SUGGESTIONS {
                steps += 1;
                ranks.push(1);
                break;
            }
            let action = match plan.next() {
                Some(a) => a,
                None => {
                    // Fallback: correct the top suggestion by specification.
                    let top = ranking.top(self.space, 1)[0].hypothesis;
                    let param = SPEC_ORDER
                        .into_iter()
                        .find(|p| differs(p, &top, &truth) && !specified(p, &constraints))
                        .or_else(|| SPEC_ORDER.into_iter().find(|p| !specified(p, &constraints) && applies(p, &truth)))
                        .expect("five specifications determine any arrangement");
                    TeachAction::Specify(param)
                }
            };
            match action {
                TeachAction::Place(p) => {
                    placements.push(p);
                    placed += 1;
                }
                TeachAction::Specify(param) => apply_spec(&mut constraints, param, &truth),
            }
            steps += 1;
        }
        Some(Outcome { steps, placements: placed, ranks })
    }

    /// Every strategy over the data set: name → steps per sample (members
    /// the prior rules out, which [`Teacher::data_set`] never draws, are
    /// left out).
    pub fn evaluate(&self, data: &[usize], counting: Counting) -> Vec<(String, Vec<u32>)> {
        let mut out = Vec::new();
        for strategy in Strategy::ALL {
            for select in [false, true] {
                let name = if select { format!("{}+select", strategy.name()) } else { strategy.name().to_string() };
                out.push((name, data.iter().filter_map(|&t| self.run_counted(strategy, select, t, counting)).map(|o| o.steps).collect()));
            }
        }
        out
    }
}

fn applies(p: &SpecParam, truth: &Hypothesis) -> bool {
    match p {
        SpecParam::RowGap => truth.row_gap.is_some(),
        SpecParam::ColumnGap => truth.column_gap.is_some(),
        _ => true,
    }
}

fn differs(p: &SpecParam, a: &Hypothesis, b: &Hypothesis) -> bool {
    match p {
        SpecParam::Rows => a.rows != b.rows,
        SpecParam::Columns => a.columns != b.columns,
        SpecParam::Stacks => a.stacks != b.stacks,
        SpecParam::RowGap => b.row_gap.is_some() && a.row_gap != b.row_gap,
        SpecParam::ColumnGap => b.column_gap.is_some() && a.column_gap != b.column_gap,
    }
}

fn specified(p: &SpecParam, c: &Constraints) -> bool {
    match p {
        SpecParam::Rows => c.rows.is_some(),
        SpecParam::Columns => c.columns.is_some(),
        SpecParam::Stacks => c.stacks.is_some(),
        SpecParam::RowGap => c.row_gap.is_some(),
        SpecParam::ColumnGap => c.column_gap.is_some(),
    }
}

fn apply_spec(c: &mut Constraints, p: SpecParam, truth: &Hypothesis) {
    match p {
        SpecParam::Rows => c.rows = Some(truth.rows),
        SpecParam::Columns => c.columns = Some(truth.columns),
        SpecParam::Stacks => c.stacks = Some(truth.stacks),
        SpecParam::RowGap => c.row_gap = truth.row_gap,
        SpecParam::ColumnGap => c.column_gap = truth.column_gap,
    }
}

/// The most likely value of each parameter under the prior (marginals).
fn marginal_modes(space: &HypothesisSpace, prior: &Prior) -> Hypothesis {
    fn mode<K: std::hash::Hash + Eq + Copy + Ord>(pairs: impl Iterator<Item = (K, f64)>) -> K {
        let mut mass: HashMap<K, f64> = HashMap::new();
        for (k, p) in pairs {
            *mass.entry(k).or_default() += p;
        }
        let mut v: Vec<(K, f64)> = mass.into_iter().collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        v[0].0
    }
    let hp = || space.hypotheses().iter().zip(prior.probabilities().iter().copied());
    Hypothesis {
        rows: mode(hp().map(|(h, p)| (h.rows, p))),
        columns: mode(hp().map(|(h, p)| (h.columns, p))),
        stacks: mode(hp().map(|(h, p)| (h.stacks, p))),
        row_gap: Some(mode(hp().filter_map(|(h, p)| h.row_gap.map(|g| (g, p))))),
        column_gap: Some(mode(hp().filter_map(|(h, p)| h.column_gap.map(|g| (g, p))))),
        layout: None,
    }
}

/// The four example arrangements of the learning curves (Fig. 5): the
/// second commonest, two mid-sized ones and a large one. (The commonest,
/// (fill, 1, 1), ranks first before any action: a flat line.)
pub fn example_truths(space: &HypothesisSpace) -> Vec<(String, usize)> {
    let find = |rows, columns, stacks, row_gap, column_gap| {
        space
            .index_of(&Hypothesis { rows, columns, stacks, row_gap, column_gap, layout: if rows == RowClass::Fill { Some(Layout::Grid) } else { None } })
            .expect("example in space")
    };
    use GapClass::*;
    vec![
        ("(fill, 2, 1) touching".into(), find(RowClass::Fill, 2, 1, Some(Touching), Some(Touching))),
        ("(fill, 2, 2) touching".into(), find(RowClass::Fill, 2, 2, Some(Touching), Some(Touching))),
        ("(1, 3, 1) spaced columns".into(), find(RowClass::One, 3, 1, None, Some(Spaced))),
        ("(fill, 7, 5) touching".into(), find(RowClass::Fill, 7, 5, Some(Touching), Some(Touching))),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use goal_inference::prior::PriorParams;

    fn setup() -> (HypothesisSpace, Prior) {
        let space = HypothesisSpace::new(false);
        let prior = Prior::table_i(&space, PriorParams::default());
        (space, prior)
    }

    #[test]
    fn commonest_arrangement_costs_nothing() {
        let (space, prior) = setup();
        let teacher = Teacher::new(&space, &prior, EvalConfig::default());
        let truth = space
            .index_of(&Hypothesis {
                rows: RowClass::Fill,
                columns: 1,
                stacks: 1,
                row_gap: Some(GapClass::Touching),
                column_gap: None,
                layout: Some(Layout::Grid),
            })
            .unwrap();
        for s in Strategy::ALL {
            assert_eq!(teacher.run(s, false, truth).steps, 0);
        }
    }

    #[test]
    fn large_arrangement_needs_many_naive_demonstrations() {
        let (space, prior) = setup();
        let teacher = Teacher::new(&space, &prior, EvalConfig::default());
        let (_, truth) = example_truths(&space)[3];
        let nd = teacher.run(Strategy::Nd, false, truth);
        assert!(nd.steps > 50, "{nd:?}");
        assert!(teacher.run(Strategy::Ns, false, truth).steps <= 5);
    }

    #[test]
    fn counting_from_the_first_action_costs_at_least_one() {
        let (space, prior) = setup();
        let teacher = Teacher::new(&space, &prior, EvalConfig { samples: 300, ..EvalConfig::default() });
        for truth in teacher.data_set() {
            for s in Strategy::ALL {
                for select in [false, true] {
                    let from_prior = teacher.run_counted(s, select, truth, Counting::FromPrior).unwrap().steps;
                    let from_first = teacher.run_counted(s, select, truth, Counting::FromFirstAction).unwrap().steps;
                    assert_eq!(from_first, from_prior.max(1), "{s:?} select {select} on {:?}", space.get(truth));
                }
            }
        }
    }

    #[test]
    fn a_prior_that_rules_out_a_row_class_still_evaluates() {
        // The paper's coding (every image "as many rows as possible") is
        // fill_rows = 1.0; 0.0 is the opposite extreme.
        for (fill_rows, ruled_out) in [(1.0, RowClass::One), (0.0, RowClass::Fill)] {
            let report = evaluate_strategies(&EvalConfig { samples: 200, ..EvalConfig::default() }, PriorParams { fill_rows, ..PriorParams::default() });
            assert_eq!(report.stats.len(), 10);
            assert!(report.stats.iter().chain(&report.stats_from_first_action).all(|(_, s)| s.mean.is_finite() && s.mean >= 0.0));
            assert!(report.stats_from_first_action.iter().all(|(_, s)| s.mean >= 1.0), "{:?}", report.stats_from_first_action);
            let (space, _) = setup();
            let ruled_out_examples: Vec<String> =
                example_truths(&space).into_iter().filter(|&(_, i)| space.get(i).rows == ruled_out).map(|(title, _)| title).collect();
            assert_eq!(report.impossible_examples, ruled_out_examples);
            assert_eq!(report.curves.len() + report.impossible_examples.len(), 4);
            assert_eq!(report.to_json()["fill_rows"], fill_rows);
        }
    }

    #[test]
    fn data_set_is_reproducible_and_follows_the_prior() {
        let (space, prior) = setup();
        let teacher = Teacher::new(&space, &prior, EvalConfig::default());
        let a = teacher.data_set();
        assert_eq!(a, teacher.data_set());
        assert_eq!(a.len(), 3949);
        let one_column = a.iter().filter(|&&i| space.get(i).columns == 1).count() as f64 / a.len() as f64;
        assert!((one_column - 0.57).abs() < 0.03, "{one_column}");
        // The README's "44% of the data set is the prior's top guess".
        let top =
            a.iter().filter(|&&i| (space.get(i).rows, space.get(i).columns, space.get(i).stacks) == (RowClass::Fill, 1, 1)).count() as f64 / a.len() as f64;
        assert!((0.42..0.47).contains(&top), "{top}");
    }
}

/// One strategy's rank of the ground truth after each action.
pub type RankCurve = (String, Vec<usize>);
/// The curves of one example arrangement, with its title.
pub type ExampleCurves = (String, Vec<RankCurve>);

/// The result of [`evaluate_strategies`].
#[derive(Debug, Clone)]
pub struct EvaluationReport {
    pub samples: usize,
    /// P(fill the depth) of the prior used.
    pub fill_rows: f64,
    /// Counted from the prior, in Fig. 6 order: ND, ND+select, OD, …,
    /// PaS+select.
    pub stats: Vec<(String, Stats)>,
    /// The same, counted from the first action (at least one each).
    pub stats_from_first_action: Vec<(String, Stats)>,
    /// Rank curves of the Fig. 5 examples: (title, [(strategy, ranks)]).
    pub curves: Vec<ExampleCurves>,
    /// Fig. 5 examples the prior rules out (no curve to draw).
    pub impossible_examples: Vec<String>,
}

impl EvaluationReport {
    /// `{"samples":N,"fill_rows":p,"strategies":{"ND":{"mean":…,"sd":…},…},
    /// "strategies_from_first_action":{…},"impossible_examples":[…]}`
    pub fn to_json(&self) -> serde_json::Value {
        let table = |stats: &[(String, Stats)]| -> serde_json::Map<String, serde_json::Value> {
            stats.iter().map(|(name, s)| (name.clone(), serde_json::json!({ "mean": s.mean, "sd": s.sd }))).collect()
        };
        serde_json::json!({
            "samples": self.samples,
            "fill_rows": self.fill_rows,
            "strategies": table(&self.stats),
            "strategies_from_first_action": table(&self.stats_from_first_action),
            "impossible_examples": self.impossible_examples,
        })
    }
}

/// Runs the whole evaluation over the paper's space with the Table I prior.
pub fn evaluate_strategies(config: &EvalConfig, prior_params: goal_inference::prior::PriorParams) -> EvaluationReport {
    let space = HypothesisSpace::new(false);
    let prior = Prior::table_i(&space, prior_params);
    let teacher = Teacher::new(&space, &prior, config.clone());
    let data = teacher.data_set();
    let stats_of = |counting| teacher.evaluate(&data, counting).into_iter().map(|(name, steps)| (name, Stats::of(&steps))).collect();
    let stats = stats_of(Counting::FromPrior);
    let stats_from_first_action = stats_of(Counting::FromFirstAction);
    let (possible, impossible): (Vec<_>, Vec<_>) = example_truths(&space).into_iter().partition(|&(_, truth)| prior.probabilities()[truth] > 0.0);
    let curves = possible
        .into_iter()
        .map(|(title, truth)| {
            let lines = Strategy::ALL
                .iter()
                .flat_map(|&s| [false, true].map(|select| (s, select)))
                .map(|(s, select)| {
                    let name = if select { format!("{}+select", s.name()) } else { s.name().to_string() };
                    (name, teacher.run(s, select, truth).ranks)
                })
                .collect();
            (title, lines)
        })
        .collect();
    let impossible_examples = impossible.into_iter().map(|(title, _)| title).collect();
    EvaluationReport { samples: data.len(), fill_rows: prior_params.fill_rows, stats, stats_from_first_action, curves, impossible_examples }
}
