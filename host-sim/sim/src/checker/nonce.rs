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
    /// One log per salt this robot sealed under, ascending by salt: a salt
    /// lasts a boot, so a robot has one or a few.
    logs: Vec<SaltLog>,
    /// A second, different frame under a (counter, salt) already kept: only
    /// a reused nonce makes one.
    reused: Vec<(u32, u32, Box<[u8]>)>,
}

/// What one robot sealed under one salt. A sealer's counter only grows
/// within a boot, so nearly every nonce and kept frame comes after the last
/// one and is appended; only a rolled-back counter under an old salt lands
/// in the middle. Flat arrays, not trees: a swarm of 10 000 robots seals
/// millions of beacons, and each is kept for the whole run in 12 bytes.
#[derive(Debug, Clone, Default)]
struct SaltLog {
    salt: u32,
    /// Every counter used under this salt, ascending, and beside it a hash of
    /// the frame it last sealed.
    counters: Vec<u32>,
    digests: Vec<u64>,
    /// The data frames kept for [`Nonces::salt_of`]: counters ascending, and
    /// each frame's (start, length) in `bytes`.
    data: Vec<(u32, u32, u32)>,
    bytes: Vec<u8>,
}

impl SaltLog {
    /// Records `digest` under `counter`, returning the digest it replaces.
    fn insert_digest(&mut self, counter: u32, digest: u64) -> Option<u64> {
        if self.counters.last().is_none_or(|&last| last < counter) {
            self.counters.push(counter);
            self.digests.push(digest);
            return None;
        }
        match self.counters.binary_search(&counter) {
            Ok(k) => self.digests.get_mut(k).map(|d| std::mem::replace(d, digest)),
            Err(k) => {
                self.counters.insert(k, counter);
                self.digests.insert(k, digest);
                None
            }
        }
    }

    /// The data frame kept under `counter`, if any.
    fn frame(&self, counter: u32) -> Option<&[u8]> {
        let k = match self.data.last() {
            // The newest frame is the one most often asked for.
            Some(&(last, ..)) if last == counter => self.data.len() - 1,
            _ => self.data.binary_search_by_key(&counter, |d| d.0).ok()?,
        };
        let &(_, start, len) = self.data.get(k)?;
        self.bytes.get(start as usize..start as usize + len as usize)
    }

    /// Keeps `bytes` under `counter`; false if one is kept there already.
    fn keep(&mut self, counter: u32, bytes: &[u8]) -> bool {
        let at = match self.data.last() {
            Some(&(last, ..)) if last >= counter => match self.data.binary_search_by_key(&counter, |d| d.0) {
                Ok(_) => return false,
                Err(k) => k,
            },
            _ => self.data.len(),
        };
        let (start, len) = (self.bytes.len() as u32, bytes.len() as u32);
        self.bytes.extend_from_slice(bytes);
        self.data.insert(at, (counter, start, len));
        true
    }
}

impl Sender {
    /// The log of `salt`, made if new (kept ascending by salt).
    fn log(&mut self, salt: u32) -> &mut SaltLog {
        let k = match self.logs.binary_search_by_key(&salt, |l| l.salt) {
            Ok(k) => k,
            Err(k) => {
                self.logs.insert(
                    k,
                    SaltLog {
                        salt,
                        ..SaltLog::default()
                    },
                );
                k
            }
        };
        &mut self.logs[k]
    }

    /// Keeps `bytes`, sealed under `salt` with `counter`, for [`Nonces::salt_of`].
    fn keep(&mut self, counter: u32, salt: u32, bytes: &[u8]) {
        let log = self.log(salt);
        if log.keep(counter, bytes) {
            return;
        }
        let known = log.frame(counter) == Some(bytes)
            || self
                .reused
                .iter()
                .any(|r| (r.0, r.1) == (counter, salt) && *r.2 == *bytes);
        if !known {
            self.reused.push((counter, salt, bytes.into()));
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
        match self.log(salt).insert_digest(counter, digest) {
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
        let kept = self.logs.iter().filter_map(|l| Some((l.salt, l.frame(counter)?)));
        let reused = self.reused.iter().filter(|r| r.0 == counter).map(|r| (r.1, &*r.2));
        kept.chain(reused).find(|(_, f)| *f == bytes).map(|(salt, _)| salt)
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

    /// A sender's own record (the parallel path, [`Sender::sealed`]) finds
    /// a reused nonce, keeps data frames but not beacons or notices, keeps
    /// each second message under a nonce once, and leaves frames naming
    /// another sender to [`Nonces::sealed`].
    #[test]
    fn test_a_senders_own_record_checks_and_keeps_its_own_frames() {
        use protocol::auth::BEACON_BODY_LEN;
        let (t, me) = (Instant::ZERO, RobotId(3));
        let mut rec = Sender::default();
        let mut s = sealer(5);
        let salt = s.salt();
        let f0 = frame(&mut s, b"zero");
        assert_eq!(rec.sealed(t, me, salt, &f0), Some(Ok(())));
        assert_eq!(rec.salt_of_own(&f0), Some(salt));
        // A beacon and a notice use nonces but are never looked up.
        let mut buf = [0u8; MAX_SEALED];
        let n = s.seal_beacon(&[1; BEACON_BODY_LEN], &mut buf).unwrap();
        let beacon = buf[..n].to_vec();
        let n = s.seal_notice(RobotId(4), 9, &mut buf).unwrap();
        let notice = buf[..n].to_vec();
        for f in [&beacon, &notice] {
            assert_eq!(rec.sealed(t, me, salt, f), Some(Ok(())));
            assert_eq!(rec.salt_of_own(f), None);
        }
        assert_eq!(rec.sealed(t, me, salt, b"no envelope"), Some(Ok(())));
        let mut theirs = Sealer::new(1, RobotId(4), &[7; 32], SealerRecord::FRESH, 8);
        let (token, _) = theirs.poll_persist().unwrap();
        theirs.handle_persisted(token);
        let g = frame(&mut theirs, b"theirs");
        assert_eq!(rec.sealed(t, me, salt, &g), None);
        // Restored with the same salt: another message under counter 0.
        let again = |plain: &[u8]| frame(&mut sealer(5), plain);
        let (h0, k0) = (again(b"other"), again(b"third"));
        let breach = rec.sealed(t, me, salt, &h0).unwrap().unwrap_err();
        assert_eq!((breach.robot, breach.salt, breach.counter), (me, salt, 0));
        assert_eq!((rec.reused.len(), rec.salt_of_own(&h0)), (1, Some(salt)));
        // Reported again, neither message is kept twice.
        assert!(rec.sealed(t, me, salt, &f0).unwrap().is_err());
        assert!(rec.sealed(t, me, salt, &h0).unwrap().is_err());
        assert_eq!(rec.reused.len(), 1);
        // A third message under the same nonce is kept as well.
        assert!(rec.sealed(t, me, salt, &k0).unwrap().is_err());
        assert_eq!((rec.reused.len(), rec.salt_of_own(&k0)), (2, Some(salt)));
    }

    /// Whatever order counters come in, a salt's log keeps them ascending,
    /// each beside its own hash and frame, and finds each again.
    #[test]
    fn test_a_salt_log_keeps_its_counters_ascending_in_any_order() {
        let mut log = SaltLog::default();
        for c in [5u32, 1, 9, 3, 7] {
            assert_eq!(log.insert_digest(c, u64::from(c) * 10), None);
            assert!(log.keep(c, &[c as u8; 2]));
        }
        assert_eq!(log.counters, [1, 3, 5, 7, 9]);
        assert_eq!(log.digests, [10, 30, 50, 70, 90]);
        for c in [1u32, 3, 5, 7, 9] {
            assert_eq!(log.frame(c), Some(&[c as u8; 2][..]));
            assert!(!log.keep(c, b"again"));
        }
        assert_eq!(log.frame(4), None);
        assert_eq!(log.insert_digest(3, 31), Some(30));
        assert_eq!(log.digests, [10, 31, 50, 70, 90]);
    }

    /// A frame sealed with a counter below the newest (a restored, older
    /// counter under the same salt) is checked against what that counter
    /// sealed before, and a counter never used before is not a reuse,
    /// wherever it falls; every frame still finds its salt.
    #[test]
    fn test_a_rolled_back_counter_is_checked_against_what_it_sealed_before() {
        let mut n = Nonces::default();
        let t = Instant::ZERO;
        let mut s = sealer(5);
        let salt = s.salt();
        let frames: Vec<Vec<u8>> = (0..6).map(|k| frame(&mut s, &[k; 3])).collect();
        // Counters 0, 1, 3, 5 on the air, 2 and 4 never.
        for k in [0, 1, 3, 5] {
            assert_eq!(n.sealed(t, RobotId(3), salt, &frames[k]), Ok(()));
        }
        // Late, below the newest: a counter never used, not a reuse.
        assert_eq!(n.sealed(t, RobotId(3), salt, &frames[2]), Ok(()));
        assert_eq!(n.sealed(t, RobotId(3), salt, &frames[4]), Ok(()));
        for f in &frames {
            assert_eq!(n.salt_of(f), Some(salt));
        }
        // A retransmission of counter 3 is the same message.
        assert_eq!(n.sealed(t, RobotId(3), salt, &frames[3]), Ok(()));
        // Rolled back to counter 3 with the same salt: another message under it.
        let mut restored = sealer(5);
        let older: Vec<Vec<u8>> = (0..4).map(|_| frame(&mut restored, b"other")).collect();
        let breach = n.sealed(t, RobotId(3), salt, &older[3]).unwrap_err();
        assert_eq!((breach.salt, breach.counter, n.reuses), (salt, 3, 1));
        // Both messages under counter 3 are known to have been sealed under it.
        assert_eq!(n.salt_of(&older[3]), Some(salt));
        assert_eq!(n.salt_of(&frames[3]), Some(salt));
        // The nonce now holds the second message: the first again is a reuse.
        assert!(n.sealed(t, RobotId(3), salt, &frames[3]).is_err());
        assert_eq!(n.reuses, 2);
    }
}
