//! The collector every part of the MILP writes into ([`Builder`]): columns with their
//! bounds and warm-start values, rows, and the bilinear products with their form. The
//! parts (`variables.rs`, `rectangle.rs`, `charge.rs`, `calendar.rs`) each import it,
//! and it imports none of them.

use good_lp::{variable, Constraint, Expression, ProblemVariables, Variable};

/// How the choice of rectangle (cell) is written (docs/model.md §4, correction 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RectangleForm {
    /// Disaggregated (convex-hull) form: one copy of S̄ and X per cell, bounded by the
    /// cell's binary times the cell's bounds. Membership is built in.
    #[default]
    ConvexHull,
    /// Big-M per cell with the smallest valid M. `membership: false` drops the
    /// cell-membership constraints, as the paper does; only tests use that, to show
    /// why they are needed.
    BigM {
        /// Whether S̄ and X are forced into the chosen cell.
        membership: bool,
    },
}

/// One bilinear product w ≈ s·x, kept to measure its error after the solve.
pub(super) struct Product {
    pub(super) w: Expression,
    pub(super) s: Expression,
    pub(super) x: Expression,
    /// Largest |w − s·x| over the box: (ΔS/2)(Δτ/2) of a cell, 0 when exact.
    pub(super) max_error: f64,
}

/// Collects columns (with bounds and warm-start values), rows and products.
pub(super) struct Builder {
    pub(super) vars: ProblemVariables,
    pub(super) start: Vec<f64>,
    pub(super) binaries: u64,
    pub(super) rows: Vec<Constraint>,
    pub(super) products: Vec<Product>,
    pub(super) form: RectangleForm,
    pub(super) zero_edge: bool,
    pub(super) soc_intervals: usize,
    pub(super) time_intervals: usize,
}

impl Builder {
    /// A continuous column in [lo, hi] with its warm-start value.
    pub(super) fn var(&mut self, lo: f64, hi: f64, start: f64) -> Variable {
        let hi = hi.max(lo);
        self.start.push(start.clamp(lo, hi));
        self.vars.add(variable().min(lo).max(hi))
    }

    /// A binary column with its warm-start value.
    pub(super) fn binary(&mut self, on: bool) -> Variable {
        self.binaries += 1;
        self.start.push(if on { 1.0 } else { 0.0 });
        self.vars.add(variable().binary())
    }

    /// A row.
    pub(super) fn row(&mut self, c: Constraint) {
        self.rows.push(c);
    }
}
