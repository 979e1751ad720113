//! The fixed-capacity set of sensed neighbours.
//!
//! A robot may sense more neighbours than it has room for. Only those inside
//! the avoidance radius R affect the control (eqs. 3, 8), and those are the
//! nearest, so when the set is full a new neighbour replaces the farthest one
//! if it is nearer. Non-finite positions are never stored; the set remembers
//! that it saw one so that the controller can stop the wheels.

use crate::types::Point;
use heapless::Vec;

/// Compile-time capacity of the neighbour set used by the controller.
pub const MAX_NEIGHBOURS: usize = 64;

/// The neighbour set used by [`crate::Controller`].
pub type Neighbours = NeighbourSet<MAX_NEIGHBOURS>;

/// Positions of sensed neighbours, at most `CAP`, keeping the nearest.
#[derive(Clone, Debug, Default)]
pub struct NeighbourSet<const CAP: usize> {
    /// Each entry: the position and its squared distance to the owner.
    entries: Vec<(Point, f32), CAP>,
    /// Neighbours dropped because the set was full and they were farther.
    dropped: u16,
    /// A non-finite position was offered since the last [`clear`](Self::clear).
    saw_non_finite: bool,
}

/// What [`NeighbourSet::insert`] did with a position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Insert {
    /// Stored in a free slot.
    Stored,
    /// Stored in place of a farther neighbour.
    ReplacedFarther,
    /// Not stored: the set is full of nearer neighbours.
    DroppedFar,
    /// Not stored: a coordinate was NaN or infinite.
    RejectedNonFinite,
}

impl<const CAP: usize> NeighbourSet<CAP> {
    /// An empty set.
    pub const fn new() -> Self {
        NeighbourSet {
            entries: Vec::new(),
            dropped: 0,
            saw_non_finite: false,
        }
    }

    /// Forgets every neighbour and flag, ready for the next control period.
    pub fn clear(&mut self) {
        self.entries.clear();
        self.dropped = 0;
        self.saw_non_finite = false;
    }

    /// Offers the position of a neighbour seen by a robot standing at `own`.
    pub fn insert(&mut self, own: Point, neighbour: Point) -> Insert {
        if !neighbour.is_finite() {
            self.saw_non_finite = true;
            return Insert::RejectedNonFinite;
        }
        let dx = neighbour.x_m - own.x_m;
        let dy = neighbour.y_m - own.y_m;
        let dist2 = dx * dx + dy * dy;
        if !dist2.is_finite() {
            // Finite but so far apart that the square overflows: too far to matter.
            self.dropped = self.dropped.saturating_add(1);
            return Insert::DroppedFar;
        }
        match self.entries.push((neighbour, dist2)) {
            Ok(()) => Insert::Stored,
            Err(entry) => self.replace_farthest(entry),
        }
    }

    fn replace_farthest(&mut self, entry: (Point, f32)) -> Insert {
        self.dropped = self.dropped.saturating_add(1);
        let mut farthest: Option<(usize, f32)> = None;
        for (i, (_, d2)) in self.entries.iter().enumerate() {
            if farthest.is_none_or(|(_, f)| *d2 > f) {
                farthest = Some((i, *d2));
            }
        }
        match farthest {
            Some((i, d2)) if entry.1 < d2 => {
                if let Some(slot) = self.entries.get_mut(i) {
                    *slot = entry;
                }
                Insert::ReplacedFarther
            }
            _ => Insert::DroppedFar,
        }
    }

    /// The stored neighbour positions, in no particular order.
    pub fn iter(&self) -> impl Iterator<Item = Point> + '_ {
        self.entries.iter().map(|(p, _)| *p)
    }

    /// How many neighbours are stored.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when no neighbour is stored.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// How many offered neighbours did not fit (the farthest ones).
    pub fn dropped(&self) -> u16 {
        self.dropped
    }

    /// True if a non-finite position was offered since the last clear.
    pub fn saw_non_finite(&self) -> bool {
        self.saw_non_finite
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f32, y: f32) -> Point {
        Point { x_m: x, y_m: y }
    }

    #[test]
    fn test_full_set_keeps_the_nearest() {
        let mut set: NeighbourSet<3> = NeighbourSet::new();
        let own = p(0.0, 0.0);
        for d in [5.0, 1.0, 4.0, 2.0, 3.0, 9.0] {
            set.insert(own, p(d, 0.0));
        }
        let mut xs: std::vec::Vec<f32> = set.iter().map(|q| q.x_m).collect();
        xs.sort_by(f32::total_cmp);
        assert_eq!(xs, [1.0, 2.0, 3.0]);
        assert_eq!(set.dropped(), 3);
    }

    #[test]
    fn test_more_than_capacity_never_panics() {
        let mut set = Neighbours::new();
        for i in 0..1000 {
            set.insert(p(0.0, 0.0), p(i as f32 * 0.01, 1.0));
        }
        assert_eq!(set.len(), MAX_NEIGHBOURS);
        assert!(set.iter().all(|q| q.x_m < MAX_NEIGHBOURS as f32 * 0.01));
    }

    #[test]
    fn test_non_finite_is_rejected_and_flagged() {
        let mut set = Neighbours::new();
        assert_eq!(set.insert(p(0.0, 0.0), p(f32::NAN, 0.0)), Insert::RejectedNonFinite);
        assert_eq!(
            set.insert(p(0.0, 0.0), p(0.0, f32::INFINITY)),
            Insert::RejectedNonFinite
        );
        assert!(set.is_empty());
        assert!(set.saw_non_finite());
        set.clear();
        assert!(!set.saw_non_finite());
    }

    #[test]
    fn test_huge_but_finite_distance_is_dropped_not_stored() {
        let mut set = Neighbours::new();
        assert_eq!(set.insert(p(0.0, 0.0), p(3e38, 0.0)), Insert::DroppedFar);
        assert!(set.is_empty());
        assert!(!set.saw_non_finite());
    }
}
