//! Serving orders as a decision (docs/fleet.md §2: a robot serves its groups in any
//! order it likes). A robot's groups are a list in serving order; the searches insert a
//! group at one of a few places around its place by release, and move a group within
//! its robot's list, instead of always sorting the list by release.

use super::request::FleetRequest;

/// How many places before and after its place by release a group may be inserted at:
/// a short group released just after a long one can go first, and a long group can wait
/// behind a few short ones, without trying every place of a long list.
pub const ORDER_WINDOW: usize = 2;

/// Whether group `a` comes before group `b` by release (ties: by index).
pub fn by_release(req: &FleetRequest, a: usize, b: usize) -> bool {
    let (ra, rb) = (req.task_groups[a].release_s, req.task_groups[b].release_s);
    ra < rb || (ra == rb && a < b)
}

/// The place `g` takes in `list` by release: after every group of the list released
/// before it (the list need not be sorted; then it is the count of such groups).
pub fn release_place(req: &FleetRequest, list: &[usize], g: usize) -> usize {
    list.iter().filter(|&&x| by_release(req, x, g)).count()
}

/// The places `g` may be inserted at in `list`: [`ORDER_WINDOW`] either side of its
/// place by release, within the list, the place by release first.
pub fn places(req: &FleetRequest, list: &[usize], g: usize) -> Vec<usize> {
    let p0 = release_place(req, list, g);
    let lo = p0.saturating_sub(ORDER_WINDOW);
    let hi = (p0 + ORDER_WINDOW).min(list.len());
    std::iter::once(p0)
        .chain((lo..=hi).filter(|&p| p != p0))
        .collect()
}

/// `list` with `g` inserted at `at`.
pub fn inserted(list: &[usize], g: usize, at: usize) -> Vec<usize> {
    let mut l = Vec::with_capacity(list.len() + 1);
    l.extend_from_slice(&list[..at]);
    l.push(g);
    l.extend_from_slice(&list[at..]);
    l
}

/// `list` without `g`.
pub fn without(list: &[usize], g: usize) -> Vec<usize> {
    list.iter().copied().filter(|&x| x != g).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inserted_and_without_are_inverse() {
        let l = vec![4, 1, 7];
        for at in 0..=3 {
            let w = inserted(&l, 9, at);
            assert_eq!(w.len(), 4);
            assert_eq!(w[at], 9);
            assert_eq!(without(&w, 9), l);
        }
    }
}
