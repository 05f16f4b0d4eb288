//! The posterior over the hypothesis space and its ranking (paper Sec.
//! III-C, III-D).
//!
//! P(τᵢ | τ_M, S) ∝ P(τ_M | τᵢ) · P(τᵢ) · [τᵢ consistent with S], with the
//! paper's likelihood: zero for a hypothesis whose rows, columns or stacks
//! are exceeded by τ_M or whose gaps (or layout) τ_M contradicts, and equal
//! for all others. Ties rank toward smaller parameter values, which is the
//! space's enumeration order.

use protocol::Layout;
use serde::{Deserialize, Serialize};

use super::estimate::Observation;
use super::prior::Prior;
use super::space::{Hypothesis, HypothesisSpace, RowClass};

pub use protocol::teach::Constraints;

/// Whether `h` survives the observation and the specifications.
pub fn consistent(h: &Hypothesis, obs: &Observation, c: &Constraints, space_has_layout: bool) -> bool {
    if h.columns < obs.columns || h.stacks < obs.stacks {
        return false;
    }
    if obs.rows >= 2 && h.rows != RowClass::Fill {
        return false;
    }
    if let Some(g) = obs.column_gap {
        if h.column_gap != Some(g.class) {
            return false;
        }
    }
    if let Some(g) = obs.row_gap {
        if h.row_gap != Some(g.class) {
            return false;
        }
    }
    if space_has_layout {
        match obs.layout {
            Some(Layout::OffGrid) if h.layout != Some(Layout::OffGrid) => return false,
            Some(Layout::Grid) if h.layout != Some(Layout::Grid) => return false,
            // Interleaving counts as a grid (see `HypothesisSpace::classify`);
            // an off-grid twin would be the same goal twice.
            Some(Layout::Interleaved) if h.layout == Some(Layout::OffGrid) => return false,
            _ => {}
        }
    }
    if !c.stackable && h.stacks > 1 {
        return false;
    }
    c.rows.is_none_or(|v| h.rows == v)
        && c.columns.is_none_or(|v| h.columns == v)
        && c.stacks.is_none_or(|v| h.stacks == v)
        && c.row_gap.is_none_or(|v| h.row_gap == Some(v))
        && c.column_gap.is_none_or(|v| h.column_gap == Some(v))
        && c.layout.is_none_or(|v| h.layout == Some(v))
}

/// One ranked suggestion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Suggestion {
    pub index: usize,
    pub hypothesis: Hypothesis,
    pub probability: f64,
}

/// The normalized posterior over a space.
#[derive(Debug, Clone, Default)]
pub struct Ranking {
    posterior: Vec<f64>,
    remaining: usize,
}

impl Ranking {
    /// Recomputes the posterior in place (no allocation after the first
    /// call). Returns false, leaving the posterior all zero, when no
    /// hypothesis is consistent.
    pub fn update(&mut self, space: &HypothesisSpace, prior: &Prior, obs: &Observation, constraints: &Constraints) -> bool {
        let with_layout = space.with_layout();
        self.posterior.clear();
        let mut total = 0.0;
        let mut remaining = 0;
        for (h, p) in space.hypotheses().iter().zip(prior.probabilities()) {
            let w = if consistent(h, obs, constraints, with_layout) { *p } else { 0.0 };
            if w > 0.0 {
                remaining += 1;
            }
            total += w;
            self.posterior.push(w);
        }
        self.remaining = remaining;
        if total <= 0.0 {
            return false;
        }
        let inv = 1.0 / total;
        self.posterior.iter_mut().for_each(|w| *w *= inv);
        true
    }

    /// A fresh ranking, or `None` if nothing is consistent.
    pub fn new(space: &HypothesisSpace, prior: &Prior, obs: &Observation, constraints: &Constraints) -> Option<Self> {
        let mut ranking = Ranking::default();
        ranking.update(space, prior, obs, constraints).then_some(ranking)
    }

    pub fn posterior(&self) -> &[f64] {
        &self.posterior
    }

    /// Hypotheses with non-zero posterior.
    pub fn remaining(&self) -> usize {
        self.remaining
    }

    /// The `k` most probable hypotheses, ties to the smaller index. One
    /// linear pass with a small sorted buffer: no full sort.
    pub fn top(&self, space: &HypothesisSpace, k: usize) -> Vec<Suggestion> {
        let mut best: Vec<(usize, f64)> = Vec::with_capacity(k + 1);
        for (i, &p) in self.posterior.iter().enumerate() {
            if p <= 0.0 || (best.len() == k && p <= best[k - 1].1) {
                continue;
            }
            // Strictly greater moves ahead, so earlier indices win ties.
            let at = best.iter().position(|&(_, q)| p > q).unwrap_or(best.len());
            best.insert(at, (i, p));
            best.truncate(k);
        }
        best.into_iter().map(|(index, probability)| Suggestion { index, hypothesis: space.get(index), probability }).collect()
    }

    /// 1-based rank of hypothesis `index`, or `None` if it has probability 0.
    pub fn rank_of(&self, index: usize) -> Option<usize> {
        let p = *self.posterior.get(index)?;
        if p <= 0.0 {
            return None;
        }
        let ahead = self.posterior.iter().enumerate().filter(|&(j, &q)| q > p || (q == p && j < index)).count();
        Some(ahead + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prior::PriorParams;
    use crate::space::GapClass;

    #[test]
    fn empty_observation_ranks_the_prior() {
        let space = HypothesisSpace::new(false);
        let prior = Prior::table_i(&space, PriorParams::default());
        let ranking = Ranking::new(&space, &prior, &Observation::default(), &Constraints::default()).unwrap();
        let top = ranking.top(&space, 4);
        assert_eq!(top.len(), 4);
        assert!(top.windows(2).all(|w| w[0].probability >= w[1].probability));
        assert_eq!((top[0].hypothesis.rows, top[0].hypothesis.columns, top[0].hypothesis.stacks), (RowClass::Fill, 1, 1));
        assert_eq!(ranking.rank_of(top[2].index), Some(3));
        assert_eq!(ranking.remaining(), space.len());
    }

    #[test]
    fn ties_rank_toward_smaller_values() {
        // Columns 6 and 7 have equal prior (both 0.0% in Table I).
        let space = HypothesisSpace::new(false);
        let prior = Prior::table_i(&space, PriorParams::default());
        let c = Constraints { rows: Some(RowClass::One), stacks: Some(1), column_gap: Some(GapClass::Touching), ..Constraints::default() };
        let obs = Observation { columns: 6, rows: 1, stacks: 1, objects: 6, ..Observation::default() };
        let ranking = Ranking::new(&space, &prior, &obs, &c).unwrap();
        let top = ranking.top(&space, 2);
        assert_eq!((top[0].hypothesis.columns, top[1].hypothesis.columns), (6, 7));
        assert_eq!(top[0].probability, top[1].probability);
    }

    #[test]
    fn contradicting_everything_leaves_nothing() {
        let space = HypothesisSpace::new(false);
        let prior = Prior::table_i(&space, PriorParams::default());
        let obs = Observation { columns: 3, rows: 1, stacks: 1, objects: 3, ..Observation::default() };
        let c = Constraints { columns: Some(2), ..Constraints::default() };
        assert!(Ranking::new(&space, &prior, &obs, &c).is_none());
    }
}
