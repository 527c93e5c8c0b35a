//! Where a fitted cell's simulation windows close (docs/model.md §3.4), as BLAST-Lite
//! 1.1.1's `simulate_battery_life` finds them: at the ends of the rainflow cycles of the
//! block's samples once more than one equivalent full cycle has passed, and after every
//! day that passes without; and at the block's last sample.

/// The sample indices at which the ranges of ASTM E1049-85 §5.4.4's rainflow count end
/// (BLAST-Lite's `extract_cycles`: whole cycles and the half cycles left over), sorted
/// and without repeats.
pub fn cycle_ends(series: &[f64]) -> Vec<usize> {
    let mut points: Vec<(usize, f64)> = Vec::new();
    let mut ends = Vec::new();
    for point in reversals(series) {
        points.push(point);
        while points.len() >= 3 {
            let n = points.len();
            let (x1, x2, x3) = (points[n - 3].1, points[n - 2].1, points[n - 1].1);
            if (x3 - x2).abs() < (x2 - x1).abs() {
                break;
            }
            if n == 3 {
                // The range holds the starting point: a half cycle, drop the first point.
                ends.push(points[1].0);
                points.remove(0);
            } else {
                ends.push(points[n - 2].0);
                let last = points[n - 1];
                points.truncate(n - 3);
                points.push(last);
            }
        }
    }
    for pair in points.windows(2) {
        ends.push(pair[1].0);
    }
    ends.sort_unstable();
    ends.dedup();
    ends
}

/// The reversal points of a series (BLAST-Lite's `reversals`): the first point, each
/// point where the slope changes sign (a plateau counts at its last sample) and the
/// last point. A series of fewer than three samples yields its first point only.
fn reversals(series: &[f64]) -> Vec<(usize, f64)> {
    let mut out = Vec::new();
    if series.len() < 2 {
        return out;
    }
    let (mut x, x_first) = (series[1], series[0]);
    let mut d_last = x - x_first;
    out.push((0, x_first));
    if series.len() == 2 {
        return out;
    }
    for (index, &x_next) in series.iter().enumerate().skip(2).map(|(i, v)| (i - 1, v)) {
        if x_next == x {
            continue;
        }
        let d_next = x_next - x;
        if d_last * d_next < 0.0 {
            out.push((index, x));
        }
        x = x_next;
        d_last = d_next;
    }
    out.push((series.len() - 1, series[series.len() - 1]));
    out
}

/// The last sample index of each window of a block (BLAST-Lite's `_find_breakpoints`
/// with a day and one equivalent full cycle, then the block's last sample).
pub fn breakpoints(t: &[f64], soc: &[f64]) -> Vec<usize> {
    const DAY_S: f64 = 86_400.0;
    const EFC: f64 = 1.0;
    let mut efc = Vec::with_capacity(soc.len());
    let mut sum = 0.0;
    for (i, s) in soc.iter().enumerate() {
        if i > 0 {
            sum += (s - soc[i - 1]).abs();
        }
        efc.push(sum / 2.0);
    }
    let mut out = Vec::new();
    let mut last = 0usize;
    for i in cycle_ends(soc) {
        if t[i] - t[last] > DAY_S {
            let from = last;
            for j in from..i {
                if t[j] - t[last] > DAY_S {
                    out.push(j);
                    last = j;
                }
            }
            continue;
        }
        if efc[i] - efc[last] > EFC {
            out.push(i);
            last = i;
        }
    }
    if let Some(end) = soc.len().checked_sub(1) {
        if out.last() != Some(&end) {
            out.push(end);
        }
    }
    out
}
