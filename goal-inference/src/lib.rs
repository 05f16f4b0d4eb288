//! Goal inference (paper Sec. III-B to III-D): from the objects placed so
//! far and the parameters the user specified, rank every shelf arrangement
//! the robot could be asked for.
//!
//! Both sides of the fleet use it: the robot hosts teaching sessions, the
//! coordinator learns the fleet's prior over the same hypothesis space. It
//! depends on nothing but the protocol's types.
//!
//! Layout:
//! - [`space`]: the hypothesis space τ = (n, m, s, dⁿ, dᵐ[, layout]) within
//!   the paper's bounds, enumerated once in tie-break order.
//! - [`prior`]: the prior over that space, from Table I (replaceable), and
//!   the fleet prior's layout ([`prior::FLEET_SPACE`]).
//! - [`estimate`]: τ_M from placed objects (alignment groups, stacks, gaps,
//!   off-grid and interleaved recognition).
//! - [`posterior`]: Bayes with zero likelihood for contradicted hypotheses,
//!   direct specification as hard constraints, top-k ranking.
//! - [`session`]: the teaching session state machine (demonstrate, specify,
//!   unspecify, select, confirm).
//!
//! The teaching-strategy evaluation of Sec. IV (Fig. 5, Fig. 6) is an
//! application of this library and lives in the `evaluation` crate.

pub mod estimate;
pub mod posterior;
pub mod prior;
pub mod session;
pub mod space;

pub use estimate::{estimate, GapObservation, Observation, Placement};
pub use posterior::{Constraints, Ranking, Suggestion};
pub use prior::{Prior, PriorParams};
pub use session::{Parameter, TeachError, TeachingSession, Value};
pub use space::{GapClass, Hypothesis, HypothesisSpace, RowClass};
