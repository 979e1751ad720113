//! The robot's authenticated radio link: Section 9 assumes the robots'
//! links are encrypted; this is where that assumption is made true.
//!
//! Every frame the goal exchange sends is sealed by [`protocol::auth::Sealer`]
//! (ChaCha20-Poly1305 under the swarm's key, a per-sender counter that never
//! repeats) and every frame received is opened by [`protocol::auth::Opener`]
//! (tag, swarm, receiver, known sender, per-peer replay window that survives
//! a reboot) before [`protocol::swap::Swap`] sees a byte of it. `Swap` itself
//! is unchanged: it only ever handles plaintext a swarm member sent, at most
//! once.
//!
//! The key comes from the robot's configuration ([`SwarmKey::new`]); no key is
//! compiled into the firmware, and `Debug` never prints it.

use protocol::RobotId;
use protocol::auth::{OpenerRecord, SealerRecord, TooManyPeers};

/// The swarm's identity and shared 256-bit key, from configuration.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SwarmKey {
    swarm_id: u16,
    key: [u8; 32],
}

impl SwarmKey {
    /// The key of swarm `swarm_id`. Robots of one swarm share both; a frame
    /// of another swarm is dropped before any cryptography.
    pub const fn new(swarm_id: u16, key: [u8; 32]) -> Self {
        SwarmKey { swarm_id, key }
    }

    /// The swarm id carried in every frame header.
    pub fn swarm_id(&self) -> u16 {
        self.swarm_id
    }

    /// The key bytes (for the sealer and opener; never logged).
    pub fn key(&self) -> &[u8; 32] {
        &self.key
    }
}

impl core::fmt::Debug for SwarmKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // The key is a secret: only its swarm is shown.
        f.debug_struct("SwarmKey")
            .field("swarm_id", &self.swarm_id)
            .field("key", &"<redacted>")
            .finish()
    }
}

/// The link's two durable records, as read back from flash at boot.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LinkRecords<const PEERS: usize> {
    /// The sealer's counter reservation.
    pub sealer: SealerRecord,
    /// The opener's per-peer replay marks.
    pub opener: OpenerRecord<PEERS>,
}

impl<const PEERS: usize> LinkRecords<PEERS> {
    /// The records of a robot that never used its radio: robot `me` of a
    /// swarm whose ids are `0..roster`, so its peers are every other id.
    pub fn fresh(me: RobotId, roster: u16) -> Result<Self, TooManyPeers> {
        Ok(LinkRecords {
            sealer: SealerRecord::FRESH,
            opener: OpenerRecord::new((0..roster).map(RobotId).filter(|&id| id != me))?,
        })
    }
}
