//! The robot's authenticated radio link: Section 9 assumes the robots'
//! links are encrypted; this is where that assumption is made true.
//!
//! Every frame the goal exchange sends is sealed by [`protocol::auth::Sealer`]
//! (ChaCha20-Poly1305 under the swarm's key, a per-sender counter that never
//! repeats) and every frame received is opened by [`protocol::auth::Opener`]
//! (tag under this robot's current epoch, swarm, receiver, known sender,
//! per-peer replay window; a reboot starts a new epoch) before [`protocol::swap::Swap`] sees a byte of it. `Swap` itself
//! is unchanged: it only ever handles plaintext a swarm member sent, at most
//! once.
//!
//! The key comes from the robot's configuration ([`SwarmKey::new`]); no key is
//! compiled into the firmware, and `Debug` never prints it.

/// The swarm's identity and shared 256-bit key, from configuration.
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize, postcard::experimental::max_size::MaxSize)
)]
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
