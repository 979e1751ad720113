//! Deliberately broken robots, to show that every checker fires ("test the
//! tester"). A checker that has never been seen to fail is not yet a checker:
//! each [`Planted`] fault breaks one thing a checker exists to catch, and a
//! test (`host-sim/tests/checkers.rs`) asserts that the DST then fails with
//! that checker's exit code. The faults break the *robots* (their flash,
//! their sensing, their RAM), never a checker, and only the in-process fleet
//! plants them. Never used outside those tests and `host-sim dst --plant`.

use serde::Serialize;
use std::fmt;
use std::str::FromStr;

/// One deliberately broken behaviour, and the checker it must trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Planted {
    /// Robot 0's flash stores the goal of robot 1 whenever it writes its swap
    /// record (a corrupted write): ownership (exit 10).
    CorruptRecord,
    /// Every robot's protocol is told its own position mirrored through the
    /// origin (a localisation bug the controller does not share), so it
    /// decides swaps on false positions: the proposition checker (exit 11).
    MirroredPosition,
    /// No robot senses its neighbours (the APF sees nobody): collisions (exit 12).
    Blind,
    /// A robot hears nothing once its flash says it is prepared: it stays in
    /// doubt after the heal (exit 13).
    DeafWhenPrepared,
    /// Robot 0 boots believing it owns robot 1's goal, while its flash holds
    /// its own: two live robots track one goal (exit 14).
    WrongGoal,
    /// Robot 0's motors never turn: it never converges (exit 15).
    StuckWheels,
    /// Robot 0's RAM rolls back after every frame it accepts, and the frame
    /// is handed to it again: its link accepts a frame twice (exit 16).
    LinkRollback,
    /// Robot 0's RNG gives the same bits at every boot, and its link flash is
    /// wiped after every 20 frames (re-flashed): it seals different frames
    /// under nonces it used before, which the nonce checker catches (exit 18).
    ConstantEntropy,
    /// Robot 0 reboots from a swap record no firmware writes: prepared, as a
    /// participant, in an exchange that it decides itself (as if its flash
    /// region had been overwritten with a crafted image). No checker of the
    /// swarm sees anything wrong (it owns its own goal, nobody else is
    /// involved); its own state machine's invariants do (exit 17).
    ImpossibleRecord,
}

impl Planted {
    /// Every planted fault, in the order of the exit codes they must give.
    pub const ALL: [Planted; 9] = [
        Planted::CorruptRecord,
        Planted::MirroredPosition,
        Planted::Blind,
        Planted::DeafWhenPrepared,
        Planted::WrongGoal,
        Planted::StuckWheels,
        Planted::LinkRollback,
        Planted::ConstantEntropy,
        Planted::ImpossibleRecord,
    ];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Planted::CorruptRecord => "corrupt-record",
            Planted::MirroredPosition => "mirrored-position",
            Planted::Blind => "blind",
            Planted::DeafWhenPrepared => "deaf-when-prepared",
            Planted::WrongGoal => "wrong-goal",
            Planted::StuckWheels => "stuck-wheels",
            Planted::LinkRollback => "link-rollback",
            Planted::ConstantEntropy => "constant-entropy",
            Planted::ImpossibleRecord => "impossible-record",
        }
    }
}

impl fmt::Display for Planted {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A `--plant` name that is not one of [`Planted::ALL`]; holds the name as given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownPlanted(pub String);

impl fmt::Display for UnknownPlanted {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = Planted::ALL.iter().map(|p| p.name()).collect();
        write!(f, "unknown planted fault `{}`; one of: {}", self.0, names.join(", "))
    }
}

impl std::error::Error for UnknownPlanted {}

impl FromStr for Planted {
    type Err = UnknownPlanted;

    fn from_str(s: &str) -> Result<Self, UnknownPlanted> {
        Planted::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownPlanted(s.to_string()))
    }
}
