//! Rainflow cycle counting (ASTM E1049-85 §5.4.4) of a SOC path: the cycles a cell sees,
//! as opposed to the charge events a schedule lists (docs/model.md §3.1).
//!
//! Two counts:
//!
//! - [`closed_cycles`]: the path of a horizon that repeats back to back. The path is closed
//!   (its first point appended when it ends elsewhere), rotated to start and end at its
//!   highest point, and counted with the rule for repeating histories: every cycle is
//!   whole. The count is continuous in the points: a target that moves by a hair moves a
//!   cycle's end by a hair, or adds a cycle of a hair's range.
//! - [`open_cycles`]: one pass of a history that does not repeat. What the stack rule
//!   leaves over (the residue) counts as half cycles.
//!
//! The cost of a cycle is the caller's (the Lam & Bauer bracket for the paper's physics,
//! a fitted cell's depth-of-discharge stress for the published cell models).

/// One cycle of a rainflow count: a range [`low`, `high`] of SOC, and how many times it
/// was lived (1 for a whole cycle, 0.5 for a half cycle of an open history's residue).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// The cycle's lowest SOC.
    pub low: f64,
    /// The cycle's highest SOC.
    pub high: f64,
    /// 1 for a whole cycle, 0.5 for a half cycle.
    pub count: f64,
}

impl Cycle {
    fn between(a: f64, b: f64, count: f64) -> Self {
        Self {
            low: a.min(b),
            high: a.max(b),
            count,
        }
    }

    /// The cycle's range, high − low.
    pub fn range(&self) -> f64 {
        self.high - self.low
    }

    /// The cycle's mean SOC μ = (high + low)/2.
    pub fn mean(&self) -> f64 {
        0.5 * (self.high + self.low)
    }

    /// The cycle's swing σ = (high − low)/2, half its range.
    pub fn half_swing(&self) -> f64 {
        0.5 * self.range()
    }
}

/// The turning points of a path: the points where it reverses, with the first and the
/// last point kept. Repeated values (plateaus) count once; a point on a monotone run is
/// dropped. Non-finite values are not expected (the path of a simulated schedule).
pub fn turning_points(path: &[f64]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::with_capacity(path.len());
    push_turning_points(path.iter().copied(), &mut out);
    out
}

/// [`turning_points`] of `path`, appended to `out` (which the caller clears).
fn push_turning_points(path: impl IntoIterator<Item = f64>, out: &mut Vec<f64>) {
    for x in path {
        match out.as_slice() {
            [] => out.push(x),
            [.., last] if x == *last => {}
            [.., prev, last] if (last - prev) * (x - last) > 0.0 => {
                // Still going the same way: the run's end moves on.
                if let Some(end) = out.last_mut() {
                    *end = x;
                }
            }
            _ => out.push(x),
        }
    }
}

/// The stack rule of ASTM E1049-85 §5.4.4 on turning points. While the latest range X
/// is at least the one before it, Y, Y is counted and its two points are discarded; a Y
/// that holds the history's starting point is a half cycle, and only its first point is
/// discarded (`half_at_start`; a repeating history rotated to its highest point never
/// meets that case with a strictly smaller X, so it counts it whole). Each counted cycle
/// goes to `counted`; what is left on the stack stays in `stack` (cleared first).
fn stack_rule(
    points: &[f64],
    half_at_start: bool,
    stack: &mut Vec<f64>,
    mut counted: impl FnMut(Cycle),
) {
    stack.clear();
    for &p in points {
        stack.push(p);
        while let [.., a, b, c] = stack[..] {
            let (x, y) = ((c - b).abs(), (b - a).abs());
            if x < y {
                break;
            }
            if half_at_start && stack.len() == 3 {
                counted(Cycle::between(a, b, 0.5));
                stack.remove(0);
            } else {
                counted(Cycle::between(a, b, 1.0));
                let n = stack.len();
                stack.drain(n - 3..n - 1);
            }
        }
    }
}

/// Reusable memory for [`closed_cycles_with`], so that a loop that counts thousands of
/// paths (polishing's moves) allocates nothing per path.
#[derive(Debug, Default, Clone)]
pub struct Scratch {
    points: Vec<f64>,
    stack: Vec<f64>,
}

/// Whole cycles of a path that repeats (docs/model.md §3.1): `path` is one repeat
/// (S_0, L_1, S̄_1, …, L_N, S̄_N for a horizon). If it does not end where it started, its
/// first point is appended, since the next repeat starts there. The closed sequence is
/// rotated to start and end at its highest point (any occurrence gives the same count)
/// and counted by the rule for repeating histories: every cycle is whole.
pub fn closed_cycles(path: &[f64]) -> Vec<Cycle> {
    let mut cycles = Vec::new();
    closed_cycles_with(path, &mut Scratch::default(), |c| cycles.push(c));
    cycles
}

/// [`closed_cycles`], each cycle handed to `counted` as it is counted, in `scratch`'s memory.
pub fn closed_cycles_with(path: &[f64], scratch: &mut Scratch, counted: impl FnMut(Cycle)) {
    let (Some(&first), Some(&last)) = (path.first(), path.last()) else {
        return;
    };
    // One lap of the loop, without its closing point.
    let lap: &[f64] = if last == first {
        &path[..path.len() - 1]
    } else {
        path
    };
    let Some(top) = lap
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
    else {
        return;
    };
    let (head, tail) = lap.split_at(top);
    let rotated = tail
        .iter()
        .chain(head)
        .copied()
        .chain(std::iter::once(lap[top]));
    scratch.points.clear();
    push_turning_points(rotated, &mut scratch.points);
    stack_rule(&scratch.points, false, &mut scratch.stack, counted);
}

/// Cycles of one pass of a history that does not repeat (ASTM E1049-85 §5.4.4): whole
/// cycles where the stack rule closes them, and half cycles for the ranges that hold the
/// starting point and for every range of the residue.
pub fn open_cycles(path: &[f64]) -> Vec<Cycle> {
    let mut cycles = Vec::new();
    let mut residue = Vec::new();
    stack_rule(&turning_points(path), true, &mut residue, |c| {
        cycles.push(c)
    });
    cycles.extend(residue.windows(2).map(|w| Cycle::between(w[0], w[1], 0.5)));
    cycles
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ranges(cycles: &[Cycle]) -> Vec<(f64, f64, f64)> {
        let mut v: Vec<_> = cycles.iter().map(|c| (c.low, c.high, c.count)).collect();
        v.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        v
    }

    #[test]
    fn turning_points_drop_monotone_runs_and_plateaus() {
        assert_eq!(
            turning_points(&[0.8, 0.5, 0.3, 0.3, 0.6, 0.6, 0.7, 0.4, 0.8]),
            vec![0.8, 0.3, 0.7, 0.4, 0.8]
        );
        assert_eq!(turning_points(&[0.5, 0.5, 0.5]), vec![0.5]);
        assert_eq!(turning_points(&[]), Vec::<f64>::new());
        // The first and the last point stay even inside a run.
        assert_eq!(turning_points(&[0.2, 0.4, 0.6]), vec![0.2, 0.6]);
    }

    #[test]
    fn the_model_example_is_one_deep_and_one_small_cycle() {
        // docs/model.md §3.1: 0.8 → 0.3 → 0.6 → 0.4 → 0.8 lives 0.3↔0.8 and 0.4↔0.6, where
        // the charge events are 0.3→0.6 and 0.4→0.8.
        let c = closed_cycles(&[0.8, 0.3, 0.6, 0.4, 0.8]);
        assert_eq!(ranges(&c), vec![(0.3, 0.8, 1.0), (0.4, 0.6, 1.0)]);
    }

    #[test]
    fn refills_are_one_cycle_each() {
        // Each charge refills what its group used: the per-event count.
        let c = closed_cycles(&[0.8, 0.5, 0.8, 0.6, 0.8, 0.41, 0.8]);
        assert_eq!(
            ranges(&c),
            vec![(0.41, 0.8, 1.0), (0.5, 0.8, 1.0), (0.6, 0.8, 1.0)]
        );
    }

    #[test]
    fn an_open_path_is_closed_by_its_first_point() {
        // Ends at 0.6, so the next repeat rises back to 0.8: 0.3↔0.8 whole, and the small
        // cycle 0.5↔0.7 inside it.
        let c = closed_cycles(&[0.8, 0.3, 0.7, 0.5, 0.6]);
        assert_eq!(ranges(&c), vec![(0.3, 0.8, 1.0), (0.5, 0.7, 1.0)]);
        // Ending above the start: the closing segment falls.
        let c = closed_cycles(&[0.5, 0.3, 0.9]);
        assert_eq!(ranges(&c), vec![(0.3, 0.9, 1.0)]);
    }

    #[test]
    fn a_rotation_of_the_loop_gives_the_same_count() {
        let lap = [0.8, 0.3, 0.6, 0.45, 0.7, 0.2, 0.5, 0.35, 0.9, 0.6];
        let reference = ranges(&closed_cycles(&lap));
        for k in 0..lap.len() {
            let mut rotated: Vec<f64> = lap[k..].iter().chain(&lap[..k]).copied().collect();
            rotated.push(rotated[0]);
            assert_eq!(ranges(&closed_cycles(&rotated)), reference, "rotation {k}");
        }
    }

    #[test]
    fn every_fall_is_matched_by_a_rise() {
        // In a closed count every cycle is whole and the ranges add up to the total rise
        // (= the total fall) of the loop: Σ 2·range = Σ |ΔS| around the loop.
        let lap = [
            0.8, 0.3, 0.6, 0.45, 0.7, 0.2, 0.5, 0.35, 0.9, 0.6, 0.65, 0.25,
        ];
        let cycles = closed_cycles(&lap);
        let mut closed = lap.to_vec();
        closed.push(lap[0]);
        let travel: f64 = closed.windows(2).map(|w| (w[1] - w[0]).abs()).sum();
        let counted: f64 = cycles.iter().map(|c| 2.0 * c.range() * c.count).sum();
        assert!((travel - counted).abs() < 1e-12, "{travel} vs {counted}");
        assert!(cycles.iter().all(|c| c.count == 1.0));
    }

    #[test]
    fn the_count_has_no_jump_when_the_last_point_moves() {
        let cost =
            |path: &[f64]| -> f64 { closed_cycles(path).iter().map(|c| c.range().powi(2)).sum() };
        let at = cost(&[0.8, 0.3, 0.6, 0.4, 0.8]);
        for eps in [1e-3, 1e-6, 1e-9] {
            for end in [0.8 - eps, 0.8 + eps] {
                let moved = cost(&[0.8, 0.3, 0.6, 0.4, end]);
                assert!((moved - at).abs() < 4.0 * eps, "{eps}: {moved} vs {at}");
            }
        }
    }

    #[test]
    fn a_constant_or_tiny_path_has_no_cycle() {
        assert!(closed_cycles(&[]).is_empty());
        assert!(closed_cycles(&[0.5]).is_empty());
        assert!(closed_cycles(&[0.5, 0.5, 0.5]).is_empty());
        assert_eq!(ranges(&closed_cycles(&[0.5, 0.2])), vec![(0.2, 0.5, 1.0)]);
    }

    #[test]
    fn the_astm_example_counts_as_the_standard_says() {
        // ASTM E1049-85 Fig. 6 (the rainflow example): -2, 1, -3, 5, -1, 3, -4, 4, -2.
        // Its table: half cycles of range 3, 4, 8, 9, 8, 6; one whole cycle of range 4.
        let c = open_cycles(&[-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0]);
        let mut got: Vec<(f64, f64)> = c.iter().map(|c| (c.range(), c.count)).collect();
        got.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        assert_eq!(
            got,
            vec![
                (3.0, 0.5),
                (4.0, 0.5),
                (4.0, 1.0),
                (6.0, 0.5),
                (8.0, 0.5),
                (8.0, 0.5),
                (9.0, 0.5)
            ]
        );
    }

    #[test]
    fn the_repeating_count_of_the_astm_example() {
        // The same history repeated. Rotated to its peak and closed, the loop is
        // 5, −1, 3, −4, 4, −2, 1, −3, 5, and by hand the stack rule counts −1↔3 (4),
        // −2↔1 (3), −3↔4 (7) and −4↔5 (9), all whole; their ranges add up to half the
        // loop's travel, 46 / 2.
        let c = closed_cycles(&[-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0]);
        let mut got: Vec<f64> = c.iter().map(Cycle::range).collect();
        got.sort_by(f64::total_cmp);
        assert!(c.iter().all(|c| c.count == 1.0));
        assert_eq!(got, vec![3.0, 4.0, 7.0, 9.0]);
    }
}
