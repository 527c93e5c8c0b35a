//! The rectangle method for the bilinear products w ≈ S̄·X (docs/model.md §4, the paper's
//! eqs. 15–21 with corrections 1–4): the grid, the cell planes, and the two ways of
//! writing the choice of cell.

use good_lp::Expression;

pub use super::builder::RectangleForm;
use super::builder::{Builder, Product};
use crate::model::lp::degenerate;

/// Grid points lo = g_1 < … < g_{n+1} = hi (docs/model.md §4, correction 1).
pub(crate) fn grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..=n)
        .map(|j| {
            if j == n {
                hi
            } else {
                lo + (hi - lo) * j as f64 / n as f64
            }
        })
        .collect()
}

/// The plane w = S_c·X of a cell [s_lo, s_hi] × [0, τ]: exact on the X = 0 edge, the
/// least-squares plane over the four corners among those exact there. Its error,
/// (S_c − S)·X, is at most (ΔS/2)·τ, at X = τ. Returns (A, B, C) of w = A + B·S + C·X.
pub fn zero_edge_plane(s_lo: f64, s_hi: f64) -> (f64, f64, f64) {
    (0.0, 0.0, 0.5 * (s_lo + s_hi))
}

/// Index of the interval of `g` that holds `v` (clamped to the grid).
fn cell_of(g: &[f64], v: f64) -> usize {
    let n = g.len() - 1;
    (0..n).find(|&j| v <= g[j + 1]).unwrap_or(n - 1)
}

/// The least-squares plane over a cell's four corners in closed form: the tangent plane
/// at the cell centre, w = S_c·X + X_c·S − S_c·X_c (docs/model.md §4, correction 3).
/// Returns (A, B, C) of w = A + B·S + C·X (paper eq. 16).
pub fn cell_plane(s_lo: f64, s_hi: f64, x_lo: f64, x_hi: f64) -> (f64, f64, f64) {
    let sc = 0.5 * (s_lo + s_hi);
    let xc = 0.5 * (x_lo + x_hi);
    (-sc * xc, xc, sc)
}

impl Builder {
    /// w ≈ s·x by the rectangle method over [s_lo, s_hi] × [x_lo, x_hi] (docs/model.md §4).
    /// `s0`, `x0` are the warm-start values. Returns the expression of w.
    pub(super) fn product(
        &mut self,
        s: Expression,
        (s_lo, s_hi, s0): (f64, f64, f64),
        x: Expression,
        (x_lo, x_hi, x0): (f64, f64, f64),
    ) -> Expression {
        let mut max_error = 0.0;
        let w = if degenerate(s_lo, s_hi) {
            // s is fixed: the product is linear and exact.
            x.clone() * s_hi
        } else if degenerate(x_lo, x_hi) {
            s.clone() * x_hi
        } else {
            let gs = grid(s_lo, s_hi, self.soc_intervals);
            let gx = grid(x_lo, x_hi, self.time_intervals);
            let hull = self.form == RectangleForm::ConvexHull;
            let zero_edge = hull && self.zero_edge && x_lo == 0.0;
            // Centre planes are off by (ΔS/2)(Δτ/2) at the corners; edge planes by (ΔS/2)Δτ.
            let edge_factor = if zero_edge { 0.5 } else { 0.25 };
            max_error = edge_factor * (gs[1] - gs[0]) * (gx[1] - gx[0]);
            if gs.len() == 2 && gx.len() == 2 {
                // One cell: no choice to make, the plane is the whole approximation.
                let (a, b, c) = if zero_edge {
                    zero_edge_plane(s_lo, s_hi)
                } else {
                    cell_plane(s_lo, s_hi, x_lo, x_hi)
                };
                s.clone() * b + x.clone() * c + a
            } else {
                let cells = Cells {
                    s: &s,
                    s0,
                    x: &x,
                    x0,
                    gs: &gs,
                    gx: &gx,
                    start: (cell_of(&gs, s0), cell_of(&gx, x0)),
                };
                match self.form {
                    RectangleForm::ConvexHull => self.hull_product(cells, zero_edge),
                    RectangleForm::BigM { membership } => self.big_m_product(cells, membership),
                }
            }
        };
        self.products.push(Product {
            w: w.clone(),
            s,
            x,
            max_error,
        });
        w
    }

    /// Convex-hull (disaggregated) form of the cell disjunction.
    fn hull_product(&mut self, cells: Cells, zero_edge: bool) -> Expression {
        let Cells { gs, gx, .. } = cells;
        let mut pick = Expression::from(0.0);
        let mut s_sum = Expression::from(0.0);
        let mut x_sum = Expression::from(0.0);
        let mut w = Expression::from(0.0);
        for j in 0..gs.len() - 1 {
            for k in 0..gx.len() - 1 {
                let here = (j, k) == cells.start;
                let z = self.binary(here);
                let sj = self.var(0.0, gs[j + 1], if here { cells.s0 } else { 0.0 });
                let xk = self.var(0.0, gx[k + 1], if here { cells.x0 } else { 0.0 });
                self.row((gs[j] * z).leq(sj));
                self.row((gs[j + 1] * z).geq(sj));
                self.row((gx[k] * z).leq(xk));
                self.row((gx[k + 1] * z).geq(xk));
                let (a, b, c) = if zero_edge && k == 0 {
                    zero_edge_plane(gs[j], gs[j + 1])
                } else {
                    cell_plane(gs[j], gs[j + 1], gx[k], gx[k + 1])
                };
                w += a * z + b * sj + c * xk;
                pick += z;
                s_sum += sj;
                x_sum += xk;
            }
        }
        self.row(pick.eq(1.0));
        self.row(s_sum.eq(cells.s.clone()));
        self.row(x_sum.eq(cells.x.clone()));
        w
    }

    /// Big-M form (paper eqs. 20–21) with the smallest valid M per cell.
    fn big_m_product(&mut self, cells: Cells, membership: bool) -> Expression {
        let Cells {
            s,
            s0,
            x,
            x0,
            gs,
            gx,
            start: (j0, k0),
        } = cells;
        let corners = |a: f64, b: f64, c: f64| {
            let (s_lo, s_hi) = (gs[0], gs[gs.len() - 1]);
            let (x_lo, x_hi) = (gx[0], gx[gx.len() - 1]);
            [(s_lo, x_lo), (s_lo, x_hi), (s_hi, x_lo), (s_hi, x_hi)].map(|(u, v)| a + b * u + c * v)
        };
        // Bounds of w: with membership, each plane evaluated on its own cell's corners;
        // without it (the paper's form), any plane anywhere in the box.
        let mut w_lo = f64::INFINITY;
        let mut w_hi = f64::NEG_INFINITY;
        for j in 0..gs.len() - 1 {
            for k in 0..gx.len() - 1 {
                let (a, b, c) = cell_plane(gs[j], gs[j + 1], gx[k], gx[k + 1]);
                let values = if membership {
                    [
                        (gs[j], gx[k]),
                        (gs[j], gx[k + 1]),
                        (gs[j + 1], gx[k]),
                        (gs[j + 1], gx[k + 1]),
                    ]
                    .map(|(u, v)| a + b * u + c * v)
                } else {
                    corners(a, b, c)
                };
                for value in values {
                    w_lo = w_lo.min(value);
                    w_hi = w_hi.max(value);
                }
            }
        }
        let (a0, b0, c0) = cell_plane(gs[j0], gs[j0 + 1], gx[k0], gx[k0 + 1]);
        let wv = self.var(w_lo, w_hi, a0 + b0 * s0 + c0 * x0);
        let mut pick = Expression::from(0.0);
        let mut s_lo_sel = Expression::from(0.0);
        let mut s_hi_sel = Expression::from(0.0);
        let mut x_lo_sel = Expression::from(0.0);
        let mut x_hi_sel = Expression::from(0.0);
        for j in 0..gs.len() - 1 {
            for k in 0..gx.len() - 1 {
                let z = self.binary(j == j0 && k == k0);
                let (a, b, c) = cell_plane(gs[j], gs[j + 1], gx[k], gx[k + 1]);
                let vals = corners(a, b, c);
                let p_max = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let p_min = vals.iter().cloned().fold(f64::INFINITY, f64::min);
                let m_ge = (p_max - w_lo).max(0.0);
                let m_le = (w_hi - p_min).max(0.0);
                let plane = s.clone() * b + x.clone() * c + a;
                self.row((wv + m_ge * (1.0 - z)).geq(plane.clone()));
                self.row((wv - m_le * (1.0 - z)).leq(plane));
                pick += z;
                s_lo_sel += gs[j] * z;
                s_hi_sel += gs[j + 1] * z;
                x_lo_sel += gx[k] * z;
                x_hi_sel += gx[k + 1] * z;
            }
        }
        self.row(pick.eq(1.0));
        if membership {
            self.row(s_lo_sel.leq(s.clone()));
            self.row(s_hi_sel.geq(s.clone()));
            self.row(x_lo_sel.leq(x.clone()));
            self.row(x_hi_sel.geq(x.clone()));
        }
        wv.into()
    }
}

/// One product w ≈ s·x over its grid: its factors with their warm-start values, the
/// grid, and the cell of the warm start, as both forms of the choice of cell take it.
#[derive(Clone, Copy)]
struct Cells<'a> {
    /// The factor S̄ and its warm-start value.
    s: &'a Expression,
    s0: f64,
    /// The factor X and its warm-start value.
    x: &'a Expression,
    x0: f64,
    /// The grid points of S̄ and of X.
    gs: &'a [f64],
    gx: &'a [f64],
    /// The cell (j, k) that holds (s0, x0).
    start: (usize, usize),
}
