//! Robot and goal identifiers.
//!
//! Newtypes rather than bare integers, so a goal index can never be passed
//! where a robot id is expected.

use core::fmt;
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

/// Identifier of one robot in the swarm (its radio address).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, MaxSize)]
pub struct RobotId(pub u16);

/// Index of one goal of the formation: the row of the paper's permutation matrix
/// P (eq. 30). Goal `m` sits at the leader position plus displacement `d_m` (eq. 29).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, MaxSize)]
pub struct GoalId(pub u16);

impl RobotId {
    /// The radio's broadcast address: a beacon (`auth::Sealer::seal_beacon`)
    /// is sent to it, and no robot may have it as its id, so a roster holds
    /// at most 65 535 robots (ids 0 to 65 534).
    pub const BROADCAST: RobotId = RobotId(u16::MAX);

    /// The id as an index into per-robot tables.
    pub const fn index(self) -> usize {
        self.0 as usize
    }
}

impl GoalId {
    /// The goal as an index into the displacement table.
    pub const fn index(self) -> usize {
        self.0 as usize
    }
}

impl fmt::Display for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "robot {}", self.0)
    }
}

impl fmt::Display for GoalId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "goal {}", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_ids_display_name_their_kind() {
        assert_eq!(RobotId(7).to_string(), "robot 7");
        assert_eq!(GoalId(3).to_string(), "goal 3");
    }

    #[test]
    fn test_ids_index_their_tables_by_value() {
        assert_eq!(RobotId(7).index(), 7);
        assert_eq!(RobotId(u16::MAX).index(), 65_535);
        assert_eq!(GoalId(3).index(), 3);
        assert_eq!(GoalId(u16::MAX).index(), 65_535);
    }
}
