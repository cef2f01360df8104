//! A total order on `f64` ([`f64::total_cmp`]) for heaps and sorted keys: the one wrapper every
//! shortest-path search of the workspace uses (grid A*, Dijkstra over nodes or cells).

use std::cmp::Ordering;

/// An `f64` ordered by [`f64::total_cmp`]; equality agrees with the order (so `-0.0 != 0.0`
/// and `NaN == NaN`, unlike `f64`'s `==`).
#[derive(Clone, Copy, Debug)]
pub struct OrdF64(pub f64);

impl PartialEq for OrdF64 {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for OrdF64 {}

impl PartialOrd for OrdF64 {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for OrdF64 {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0)
    }
}

#[cfg(test)]
mod tests {
    use super::OrdF64;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    #[test]
    fn a_min_heap_pops_in_ascending_order() {
        let mut heap: BinaryHeap<_> = [3.0, -1.0, 2.5, 0.0]
            .into_iter()
            .map(|d| Reverse(OrdF64(d)))
            .collect();
        let popped: Vec<f64> =
            std::iter::from_fn(|| heap.pop().map(|Reverse(OrdF64(d))| d)).collect();
        assert_eq!(popped, [-1.0, 0.0, 2.5, 3.0]);
        assert!(OrdF64(f64::NAN) == OrdF64(f64::NAN));
        assert!(OrdF64(-0.0) < OrdF64(0.0));
    }
}
