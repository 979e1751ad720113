//! Plain data passed into and out of the controller.

use crate::neighbours::Neighbours;
use nalgebra::Vector2;

/// Defines the plain-data structs below (every field a number or another of
/// them), each `carried!` with the same derives, and an `is_finite` that is
/// true when every field is finite.
macro_rules! plain_data {
    ($(
        $(#[$doc:meta])*
        pub struct $name:ident {
            $($(#[$field_doc:meta])* pub $field:ident: $ty:ty,)*
        }
    )*) => {$(
        carried! {
            $(#[$doc])*
            #[derive(Clone, Copy, Debug, Default, PartialEq)]
            pub struct $name {
                $($(#[$field_doc])* pub $field: $ty,)*
            }
        }

        impl $name {
            /// True when every component is finite.
            pub fn is_finite(&self) -> bool {
                true $(&& self.$field.is_finite())*
            }
        }
    )*};
}

plain_data! {
    /// A robot's pose in the global frame, the state q_i of eq. (1).
    pub struct Pose {
        /// x_i, metres.
        pub x_m: f32,
        /// y_i, metres.
        pub y_m: f32,
        /// θ_i, radians.
        pub theta_rad: f32,
    }

    /// A position in the global frame.
    pub struct Point {
        /// x, metres.
        pub x_m: f32,
        /// y, metres.
        pub y_m: f32,
    }

    /// The virtual leader: its position and heading and the velocities [v_l ω_l]
    /// the formation should imitate (Section 2).
    pub struct LeaderState {
        /// x_l, metres.
        pub x_m: f32,
        /// y_l, metres.
        pub y_m: f32,
        /// θ_l, radians.
        pub theta_rad: f32,
        /// v_l, metres per second.
        pub v_mps: f32,
        /// ω_l, radians per second.
        pub omega_radps: f32,
    }

    /// What the robot tracks: the shared leader and the displacement of the goal
    /// it owns, [d_ix d_iy] of eq. (2).
    pub struct Reference {
        /// The virtual leader, as of this control step.
        pub leader: LeaderState,
        /// Displacement of this robot's goal from the leader, metres.
        pub displacement: Point,
    }

    /// Unicycle controls u_i = [v_i ω_i] of eq. (1).
    pub struct Unicycle {
        /// Linear velocity v, metres per second.
        pub v_mps: f32,
        /// Angular velocity ω, radians per second.
        pub omega_radps: f32,
    }

    /// Right and left wheel angular velocities ω_R, ω_L (Section 11).
    pub struct Wheels {
        /// ω_R, radians per second.
        pub right_radps: f32,
        /// ω_L, radians per second.
        pub left_radps: f32,
    }
}

/// What a robot senses in one control period: its own pose (for example from
/// motion capture) and the positions of the robots within sensing range.
#[derive(Clone, Debug)]
pub struct Sensors {
    /// Own pose in the global frame.
    pub pose: Pose,
    /// Positions of sensed neighbours; orientations are not needed (Section 3).
    pub neighbours: Neighbours,
}

impl Pose {
    /// The position part of the pose.
    pub fn position(&self) -> Point {
        Point {
            x_m: self.x_m,
            y_m: self.y_m,
        }
    }
}

impl Point {
    /// As a nalgebra vector.
    pub fn vector(&self) -> Vector2<f32> {
        Vector2::new(self.x_m, self.y_m)
    }
}

impl Reference {
    /// A leader standing still at the origin with heading 0 and a goal at
    /// (x, y): point stabilisation, handy for tests and examples.
    pub fn fixed_goal(x_m: f32, y_m: f32) -> Self {
        Reference {
            leader: LeaderState::default(),
            displacement: Point { x_m, y_m },
        }
    }

    /// Eq. (2): the goal position x_id = x_l + d_ix, y_id = y_l + d_iy.
    pub fn goal_position(&self) -> Point {
        Point {
            x_m: self.leader.x_m + self.displacement.x_m,
            y_m: self.leader.y_m + self.displacement.y_m,
        }
    }
}

impl Sensors {
    /// Sensors with the given pose and no neighbours.
    pub fn new(pose: Pose) -> Self {
        Sensors {
            pose,
            neighbours: Neighbours::new(),
        }
    }
}

impl Wheels {
    /// max(|ω_R|, |ω_L|), eq. (43).
    pub fn max_abs_radps(&self) -> f32 {
        let r = libm::fabsf(self.right_radps);
        let l = libm::fabsf(self.left_radps);
        if r > l { r } else { l }
    }
}

/// `Vector2<f32>` as postcard carries it: `[x, y]`, two `f32`s (nalgebra's own
/// serde support is not enabled; this keeps the layout explicit).
#[cfg(feature = "serde")]
pub(crate) mod vec2 {
    use nalgebra::Vector2;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub(crate) fn serialize<S: Serializer>(v: &Vector2<f32>, s: S) -> Result<S::Ok, S::Error> {
        [v.x, v.y].serialize(s)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vector2<f32>, D::Error> {
        let [x, y] = <[f32; 2]>::deserialize(d)?;
        Ok(Vector2::new(x, y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_max_abs_radps_is_the_larger_magnitude_of_either_wheel() {
        let w = |right_radps, left_radps| Wheels {
            right_radps,
            left_radps,
        };
        assert_eq!(w(3.0, 1.0).max_abs_radps(), 3.0);
        assert_eq!(w(1.0, 3.0).max_abs_radps(), 3.0);
        assert_eq!(w(-5.0, 2.0).max_abs_radps(), 5.0);
        assert_eq!(w(2.0, -5.0).max_abs_radps(), 5.0);
        assert_eq!(w(-2.0, -2.0).max_abs_radps(), 2.0);
    }
}
