//! The exact moves: charge moved between pairs of groups, costed on the rainflow count
//! (docs/model.md §5.3), the step that sees the cycles a chain of charges cannot.

use super::{Exact, Stop, MIN_GAIN};
use crate::model::degradation::Physics;
use crate::model::simulate::{GroupDecision, NO_CHARGE_SOC};
use crate::model::types::PlanRequest;

/// Steps δ of the pattern search of [`pair_moves`], in SOC, largest first: every one for
/// plans of at most [`SHORT_PLAN`] groups, the last [`LONG_PLAN_STEPS`] for longer ones.
const MOVE_STEPS: [f64; 8] = [0.16, 0.08, 0.04, 0.02, 0.01, 0.005, 0.0025, 0.001];
/// Steps of a plan longer than [`SHORT_PLAN`] groups, where every sweep costs O(N²).
const LONG_PLAN_STEPS: [f64; 3] = [0.04, 0.01, 0.0025];
/// Plans of at most this many groups try a move over every pair of groups, at every step
/// of [`MOVE_STEPS`], in every escape round.
pub const SHORT_PLAN: usize = 8;
/// Most groups a move of a longer plan spans (j − i). On the bench's N = 50 and 200
/// plans of both calendar forms, 4 finds the same plans as 8 in half the time (2 does
/// not; docs/performance.md).
const LONG_PLAN_SPAN: usize = 4;
/// Most sweeps over the pairs at one step δ.
const MOVE_SWEEPS: usize = 2;

/// The exact step: a pattern search over moves of charge between two groups i < j. A
/// move raises (or lowers) S̄_i … S̄_{j−1} by δ: group i charges δ more, group j δ less
/// (j = N: the plan ends δ higher), and the levels between shift. Speeds are kept, and the
/// C-rates of groups i and j either kept or set to keep their charge times (the times step
/// re-fits them all after). Every candidate within the SOC bounds is costed
/// on the exact objective, and the first that lowers it is taken; δ shrinks when a sweep
/// over every pair finds nothing. Returns the improved plan, or, when no move helped at
/// the old times, the closest moves ([`NearMisses`]), for the times step to refit.
pub(super) fn pair_moves(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
    current: &[GroupDecision],
    stop: Stop,
) -> Option<Vec<Vec<GroupDecision>>> {
    let n = current.len();
    let v = &req.vehicle;
    let s_max = v.max_soc;
    let span = if n > SHORT_PLAN { LONG_PLAN_SPAN } else { n };
    let mut exact = Exact::new(req, phys);
    let mut best = current.to_vec();
    let mut best_obj = exact.cost(&best);
    let mut improved = false;
    let mut near_misses = NearMisses::default();
    let mut candidate = best.clone();
    // S̄_{k−1}, with S̄_{−1} = S_0, and the least S̄_k that charges nothing at k.
    let before = |d: &[GroupDecision], k: usize| {
        if k == 0 {
            req.vehicle.initial_soc
        } else {
            d[k - 1].target_soc
        }
    };
    let steps: &[f64] = if n > SHORT_PLAN {
        &LONG_PLAN_STEPS
    } else {
        &MOVE_STEPS
    };
    for &delta in steps {
        let mut found = true;
        for _ in 0..MOVE_SWEEPS {
            if !found {
                break;
            }
            found = false;
            for i in 0..n {
                if stop.reached() {
                    return improved.then_some(vec![best]);
                }
                for j in i + 1..=(i + span).min(n) {
                    for step in [delta, -delta] {
                        candidate.copy_from_slice(&best);
                        let mut ok = true;
                        for (k, d) in candidate.iter_mut().enumerate().take(j).skip(i) {
                            d.target_soc += step;
                            ok &=
                                d.target_soc >= soc_lo[k] - 1e-12 && d.target_soc <= s_max + 1e-12;
                        }
                        // No group may charge less than nothing.
                        ok &= candidate[i].target_soc
                            >= before(&candidate, i) - phys.delta_soc[i] - 1e-12;
                        if j < n {
                            ok &= candidate[j].target_soc
                                >= before(&candidate, j) - phys.delta_soc[j] - 1e-12;
                        }
                        if !ok {
                            continue;
                        }
                        // Two variants: the C-rates kept (the charge times change), and the
                        // charge times kept where the C-rate bounds allow (the C-rates change),
                        // so that a move in a full window need not make the next group late.
                        for keep_times in [false, true] {
                            if keep_times {
                                let mut changed = false;
                                for k in [i, j] {
                                    let Some(old) = best.get(k) else { continue };
                                    let q_old =
                                        old.target_soc - before(&best, k) + phys.delta_soc[k];
                                    let q_new = candidate[k].target_soc - before(&candidate, k)
                                        + phys.delta_soc[k];
                                    if q_old > NO_CHARGE_SOC && q_new > NO_CHARGE_SOC {
                                        let c = (old.c_rate * q_new / q_old)
                                            .clamp(v.c_rate.min, v.c_rate.max);
                                        changed |= c != candidate[k].c_rate;
                                        candidate[k].c_rate = c;
                                    }
                                }
                                if !changed {
                                    // The same candidate as with the C-rates kept.
                                    continue;
                                }
                            }
                            let obj = exact.cost(&candidate);
                            if obj < best_obj - MIN_GAIN * best_obj.abs() {
                                best.copy_from_slice(&candidate);
                                best_obj = obj;
                                improved = true;
                                found = true;
                                break;
                            }
                            if !improved {
                                let first = if n > SHORT_PLAN { 0 } else { i };
                                near_misses.offer((step, first), obj, &candidate);
                            }
                        }
                    }
                }
            }
        }
    }
    if improved {
        Some(vec![best])
    } else {
        Some(near_misses.into_candidates()).filter(|c| !c.is_empty())
    }
}

/// The move of each step ±δ (and, on a short plan, each first group i) that came closest
/// to the current plan without beating it at its old times: at its best times (the times
/// step) it may (a move in a full window, or into another basin of the rainflow count), so
/// the large steps get their refit too. Kept in the order first offered: largest δ first.
/// (Keyed by ±δ alone, a brute-force instance of N = 3 ended 11.7 % above the optimum,
/// where the move it needed was the near miss of its first group.)
#[derive(Default)]
struct NearMisses(Vec<((u64, usize), f64, Vec<GroupDecision>)>);

impl NearMisses {
    fn offer(&mut self, key: (f64, usize), obj: f64, candidate: &[GroupDecision]) {
        let key = (key.0.to_bits(), key.1);
        match self.0.iter_mut().find(|m| m.0 == key) {
            Some(m) if obj < m.1 => {
                m.1 = obj;
                m.2 = candidate.to_vec();
            }
            Some(_) => {}
            None => self.0.push((key, obj, candidate.to_vec())),
        }
    }

    fn into_candidates(self) -> Vec<Vec<GroupDecision>> {
        self.0.into_iter().map(|(_, _, c)| c).collect()
    }
}
