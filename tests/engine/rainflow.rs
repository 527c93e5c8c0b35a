//! An independent rainflow count for the tests (docs/model.md §3.1), by the four-point rule
//! rather than the engine's three-point stack (`model::rainflow`), so that a test that
//! compares the two checks the engine's count and not a copy of it.

/// The rainflow cycles (lo, hi) of a path that repeats (docs/model.md §3.1), by the
/// four-point rule rather than the engine's three-point stack: the path is closed by its
/// first point, rotated to start and end at its highest point and reduced to its turning
/// points; while some four consecutive points s1, s2, s3, s4 have an inner range |s2 − s3|
/// no larger than both outer ones, (s2, s3) is a cycle and both points go. What is left is
/// max, min, max: one last cycle.
pub fn closed_rainflow(path: &[f64]) -> Vec<(f64, f64)> {
    let mut lap = path.to_vec();
    if lap.len() < 2 {
        return Vec::new();
    }
    if lap.first() == lap.last() {
        lap.pop();
    }
    let top = (0..lap.len())
        .max_by(|&a, &b| lap[a].total_cmp(&lap[b]))
        .expect("non-empty");
    lap.rotate_left(top);
    lap.push(lap[0]);
    let mut p: Vec<f64> = Vec::new();
    for x in lap {
        if p.last() == Some(&x) {
            continue;
        }
        let n = p.len();
        if n >= 2 && (p[n - 1] - p[n - 2]) * (x - p[n - 1]) > 0.0 {
            p[n - 1] = x;
        } else {
            p.push(x);
        }
    }
    let mut cycles = Vec::new();
    'extract: loop {
        for k in 0..p.len().saturating_sub(3) {
            let inner = (p[k + 1] - p[k + 2]).abs();
            if inner <= (p[k] - p[k + 1]).abs() && inner <= (p[k + 2] - p[k + 3]).abs() {
                cycles.push((p[k + 1].min(p[k + 2]), p[k + 1].max(p[k + 2])));
                p.drain(k + 1..k + 3);
                continue 'extract;
            }
        }
        break;
    }
    match p[..] {
        [_] => {}
        [a, b, c] if a == c => cycles.push((b.min(a), b.max(a))),
        _ => panic!("rainflow residue {p:?} of a loop rotated to its top"),
    }
    cycles
}
