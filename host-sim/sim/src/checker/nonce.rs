//! The nonce checker: no (key, nonce) ever seals two different messages,
//! across every reboot, wipe and restore of a robot's flash. The swarm has
//! one key for the run, so a nonce is (sender, its salt, its counter)
//! (`protocol::auth`): the world reports every frame a robot puts on the air
//! with the salt its link sealed it under, and a second, different frame
//! under the same nonce is a breach (ChaCha20-Poly1305 would then leak the
//! XOR of the two plaintexts and the Poly1305 key).
//!
//! It also remembers which salt sealed each frame, so that the other
//! checkers can open an accepted frame with the key (the salt is never on the
//! air in a data frame).

use firmware::digest::Digest;
use protocol::auth::Envelope;
use protocol::{Instant, RobotId};
use std::collections::BTreeMap;

/// A robot sealed two different frames under one nonce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Breach {
    /// When the second frame went on the air.
    pub t: Instant,
    /// The sender.
    pub robot: RobotId,
    /// The nonce: the sender's salt and counter.
    pub salt: u32,
    /// The counter.
    pub counter: u32,
}

/// Every nonce used in a run, and the salt of every frame sealed.
#[derive(Debug, Clone, Default)]
pub struct Nonces {
    /// By robot id: a robot's nonces and frames (one small tree each, not
    /// one tree of the whole swarm's frames).
    robots: Vec<Sender>,
    /// Nonces that sealed a second, different frame.
    pub reuses: u64,
}

/// What one robot sealed.
#[derive(Debug, Clone, Default)]
pub struct Sender {
    /// (salt, counter) → a hash of the frame sealed under that nonce.
    by_nonce: BTreeMap<(u32, u32), u64>,
    /// The data frames that name this robot as their sender, by (counter,
    /// salt sealed under). A counter recurs only across boots (new salts),
    /// so a counter has a key or a few.
    salts: BTreeMap<(u32, u32), Box<[u8]>>,
    /// A second, different frame under a (counter, salt) already kept: only
    /// a reused nonce makes one.
    reused: Vec<(u32, u32, Box<[u8]>)>,
}

impl Sender {
    /// Keeps `bytes`, sealed under `salt` with `counter`, for [`Nonces::salt_of`].
    fn keep(&mut self, counter: u32, salt: u32, bytes: &[u8]) {
        match self.salts.entry((counter, salt)) {
            std::collections::btree_map::Entry::Vacant(v) => {
                v.insert(bytes.into());
            }
            std::collections::btree_map::Entry::Occupied(o) => {
                let known = **o.get() == *bytes
                    || self
                        .reused
                        .iter()
                        .any(|r| (r.0, r.1) == (counter, salt) && *r.2 == *bytes);
                if !known {
                    self.reused.push((counter, salt, bytes.into()));
                }
            }
        }
    }

    /// `bytes`, whose envelope is `env`, went on the air sealed by this
    /// robot (`from`) under `salt`: [`Nonces::sealed`] for a frame that
    /// names its sender, as every frame a robot seals does.
    fn sealed_own(&mut self, t: Instant, from: RobotId, salt: u32, env: &Envelope, bytes: &[u8]) -> Result<(), Breach> {
        if !env.notice && !env.beacon {
            self.keep(env.counter, salt, bytes);
        }
        self.nonce_used(t, from, salt, env.counter, bytes)
    }

    /// Records that `bytes` used nonce (`salt`, `counter`) of this robot.
    fn nonce_used(&mut self, t: Instant, from: RobotId, salt: u32, counter: u32, bytes: &[u8]) -> Result<(), Breach> {
        let digest = Digest::of(bytes);
        match self.by_nonce.insert((salt, counter), digest) {
            Some(before) if before != digest => Err(Breach {
                t,
                robot: from,
                salt,
                counter,
            }),
            _ => Ok(()),
        }
    }

    /// What [`Nonces::sealed`] does for a frame robot `from` put on the
    /// air, kept in `from`'s own record alone: `None` if `bytes` name
    /// another sender (then only `Nonces::sealed` may record it).
    pub fn sealed(&mut self, t: Instant, from: RobotId, salt: u32, bytes: &[u8]) -> Option<Result<(), Breach>> {
        match Envelope::parse(bytes) {
            None => Some(Ok(())),
            Some(env) if env.from == from => Some(self.sealed_own(t, from, salt, &env, bytes)),
            Some(_) => None,
        }
    }

    /// The salt this robot sealed `bytes` (counter `counter`) under, if it did.
    fn salt_of(&self, counter: u32, bytes: &[u8]) -> Option<u32> {
        let kept = self
            .salts
            .range((counter, 0)..=(counter, u32::MAX))
            .map(|(&(_, salt), f)| (salt, f));
        let reused = self.reused.iter().filter(|r| r.0 == counter).map(|r| (r.1, &r.2));
        kept.chain(reused).find(|(_, f)| ***f == *bytes).map(|(salt, _)| salt)
    }

    /// [`Nonces::salt_of`] for a frame that names this robot its sender.
    pub fn salt_of_own(&self, bytes: &[u8]) -> Option<u32> {
        self.salt_of(Envelope::parse(bytes)?.counter, bytes)
    }
}

impl Nonces {
    /// Robot `from` put `bytes` on the air, sealed under its salt `salt`.
    /// `Ok(())` unless another frame was sealed under the same nonce.
    pub fn sealed(&mut self, t: Instant, from: RobotId, salt: u32, bytes: &[u8]) -> Result<(), Breach> {
        let Some(env) = Envelope::parse(bytes) else {
            // Not an envelope: no nonce (the link never sends one).
            return Ok(());
        };
        // Only data frames are ever looked up (the monitor reads nothing
        // else), and beacons are most of what is sent in a large swarm.
        if !env.notice && !env.beacon {
            self.robot(env.from).keep(env.counter, salt, bytes);
        }
        let found = self.robot(from).nonce_used(t, from, salt, env.counter, bytes);
        self.reuses += u64::from(found.is_err());
        found
    }

    /// The salt `bytes` were sealed under, if a robot sealed them.
    /// (The first salt, should one frame's bytes ever be sealed under two.)
    pub fn salt_of(&self, bytes: &[u8]) -> Option<u32> {
        let env = Envelope::parse(bytes)?;
        self.robots.get(env.from.index())?.salt_of(env.counter, bytes)
    }

    /// Every robot's record, the first `robots` at least, so that each
    /// sender's frames may be recorded on its own thread
    /// ([`Sender::sealed`]); `reuses` counts what they find.
    pub fn senders(&mut self, robots: usize) -> (&mut [Sender], &mut u64) {
        if self.robots.len() < robots {
            self.robots.resize_with(robots, Sender::default);
        }
        (&mut self.robots, &mut self.reuses)
    }

    fn robot(&mut self, id: RobotId) -> &mut Sender {
        let i = id.index();
        if i >= self.robots.len() {
            self.robots.resize_with(i + 1, Sender::default);
        }
        &mut self.robots[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::auth::{MAX_SEALED, Sealer, SealerRecord};

    fn sealer(entropy: u64) -> Sealer {
        let mut s = Sealer::new(1, RobotId(3), &[7; 32], SealerRecord::FRESH, entropy);
        let (token, _) = s.poll_persist().unwrap();
        s.handle_persisted(token);
        s
    }

    fn frame(s: &mut Sealer, plain: &[u8]) -> Vec<u8> {
        let mut buf = [0u8; MAX_SEALED];
        let n = s.seal(RobotId(4), 9, plain, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    #[test]
    fn test_a_wiped_sealer_with_a_new_salt_passes_and_with_the_old_one_fails() {
        let mut n = Nonces::default();
        let t = Instant::ZERO;
        let mut first = sealer(1);
        let f = frame(&mut first, b"one");
        assert_eq!(n.sealed(t, RobotId(3), first.salt(), &f), Ok(()));
        assert_eq!(n.salt_of(&f), Some(first.salt()));
        // The same frame reported twice is one message.
        assert_eq!(n.sealed(t, RobotId(3), first.salt(), &f), Ok(()));
        // Wiped, new entropy: the same counter under a new nonce.
        let mut second = sealer(2);
        let g = frame(&mut second, b"two");
        assert_eq!(n.sealed(t, RobotId(3), second.salt(), &g), Ok(()));
        // Wiped, the same entropy: the same nonce seals another message.
        let mut third = sealer(1);
        let h = frame(&mut third, b"three");
        let breach = n.sealed(t, RobotId(3), third.salt(), &h).unwrap_err();
        assert_eq!(
            (breach.robot, breach.salt, breach.counter),
            (RobotId(3), first.salt(), 0)
        );
        assert_eq!(n.reuses, 1);
        assert_eq!(n.salt_of(b"not sealed"), None);
        // All three share sender and counter; each keeps its own salt, and a
        // copy with one bit flipped was never sealed.
        assert_eq!(n.salt_of(&f), Some(first.salt()));
        assert_eq!(n.salt_of(&g), Some(second.salt()));
        assert_eq!(n.salt_of(&h), Some(third.salt()));
        let mut flipped = g.clone();
        if let Some(b) = flipped.last_mut() {
            *b ^= 1;
        }
        assert_eq!(n.salt_of(&flipped), None);
    }
}
