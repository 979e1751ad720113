//! A simulated attacker that has the radio but not the swarm key.
//!
//! It hears every frame any robot sends (including frames the radio then
//! loses) and, at a seeded rate, transmits frames of its own straight to a
//! robot's receiver, trying to hand a robot a goal another owns or to make a
//! swap happen twice. Each attempt is one of [`Attack`]:
//!
//! - members' frames again, recent or from long ago (replays), to their
//!   receiver or to another robot;
//! - members' frames with one bit flipped, cut short, or with the sender or
//!   receiver in the header rewritten (tampering);
//! - frames that claim a member as link-layer sender while the header names
//!   another (spoofing);
//! - made-up frames in a member's name with a counter far ahead, to drag the
//!   replay window forward (forgery);
//! - well-formed *plaintext* protocol frames, e.g. `Decision { commit: true }`;
//! - frames sealed under the attacker's own key, in our swarm's id and in
//!   another's.
//!
//! Whether an attempt succeeded is judged by the world, not here: a success
//! is an attacker's frame that a robot's link accepted, unless it is the
//! first delivery of a genuine frame the radio had lost (the attacker then
//! only did the radio's job late; that is counted apart). The world also
//! checks, for every frame of any origin, that no robot accepts the same
//! (sender, salt, counter) twice, across reboots.

use protocol::auth::{Envelope, HEADER_LEN, Sealer, SealerRecord};
use protocol::wire::{self, Header, Message, TxnId};
use protocol::{GoalId, RobotId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, VecDeque};

/// How many recent frames the attacker keeps to replay.
const RECENT: usize = 512;
/// How many old frames it keeps (reservoir sample of everything heard).
const OLD: usize = 256;

/// One kind of attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Attack {
    /// A recent member frame again, to its receiver.
    Replay,
    /// A member frame from long ago, to its receiver.
    ReplayOld,
    /// A member frame to a robot it was not sealed for.
    Redirect,
    /// A member frame with one bit flipped.
    Tamper,
    /// A member frame cut short.
    Truncate,
    /// A member frame whose link-layer sender is another robot.
    Spoof,
    /// A frame in a member's name, counter far ahead, made-up body and tag.
    Forge,
    /// A plaintext protocol frame (commit decisions, proposals, votes).
    Plaintext,
    /// Sealed under the attacker's key with our swarm id.
    ForeignKey,
    /// Sealed under the attacker's key for another swarm.
    WrongSwarm,
}

impl Attack {
    const ALL: [Attack; 10] = [
        Attack::Replay,
        Attack::ReplayOld,
        Attack::Redirect,
        Attack::Tamper,
        Attack::Truncate,
        Attack::Spoof,
        Attack::Forge,
        Attack::Plaintext,
        Attack::ForeignKey,
        Attack::WrongSwarm,
    ];
}

/// One frame the attacker puts on the air.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Injection {
    /// What kind of attempt it is.
    pub attack: Attack,
    /// Link-layer sender it claims.
    pub from: RobotId,
    /// The robot whose receiver gets it.
    pub to: RobotId,
    /// The bytes.
    pub bytes: Vec<u8>,
}

/// What the attacker tried and achieved, as judged by the world.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct AdversaryTally {
    /// Attempts, by kind.
    pub attempts: BTreeMap<Attack, u64>,
    /// Attempts a robot's link accepted that were not a first delivery of a
    /// genuine frame: must be 0.
    pub successes: u64,
    /// Replays of genuine frames the robot had never received (the radio
    /// lost or delayed them), accepted once: not a success.
    pub late_deliveries: u64,
    /// Replayed notices accepted: they carry nothing for the protocol and
    /// only re-teach a salt; not a success.
    pub notice_replays: u64,
}

impl AdversaryTally {
    /// All attempts.
    pub fn total(&self) -> u64 {
        self.attempts.values().sum()
    }

    /// Adds another tally.
    pub fn add(&mut self, o: &AdversaryTally) {
        for (k, v) in &o.attempts {
            *self.attempts.entry(*k).or_default() += v;
        }
        self.successes += o.successes;
        self.late_deliveries += o.late_deliveries;
        self.notice_replays += o.notice_replays;
    }
}

/// The attacker.
pub struct Adversary {
    rng: ChaCha8Rng,
    /// Injections per second, across the whole swarm.
    rate_hz: f64,
    robots: u16,
    swarm_id: u16,
    recent: VecDeque<(RobotId, RobotId, Vec<u8>)>,
    old: Vec<(RobotId, RobotId, Vec<u8>)>,
    heard: u64,
    /// Its own key, in our swarm's id and in another.
    own_same_swarm: Sealer,
    own_other_swarm: Sealer,
    /// The judged results.
    pub tally: AdversaryTally,
}

impl Adversary {
    /// An attacker of a swarm of `robots` with id `swarm_id`, making
    /// `rate_hz` attempts per second, drawing from `seed`.
    pub fn new(seed: u64, rate_hz: f64, robots: u16, swarm_id: u16) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6164_7665_7273_6172);
        let mut key = [0u8; 32];
        rng.fill(&mut key);
        let ready = |mut s: Sealer| {
            if let Some((token, _)) = s.poll_persist() {
                s.handle_persisted(token);
            }
            s
        };
        Adversary {
            rng,
            rate_hz: rate_hz.max(0.0),
            robots: robots.max(1),
            swarm_id,
            recent: VecDeque::with_capacity(RECENT),
            old: Vec::with_capacity(OLD),
            heard: 0,
            own_same_swarm: ready(Sealer::new(swarm_id, RobotId(0), &key, SealerRecord::FRESH, seed)),
            own_other_swarm: ready(Sealer::new(
                swarm_id ^ 0x5a5a,
                RobotId(0),
                &key,
                SealerRecord::FRESH,
                seed ^ 1,
            )),
            tally: AdversaryTally::default(),
        }
    }

    /// A frame a robot sent, as the attacker's radio heard it.
    pub fn hear(&mut self, from: RobotId, to: RobotId, bytes: &[u8]) {
        self.heard += 1;
        if self.recent.len() == RECENT {
            self.recent.pop_front();
        }
        self.recent.push_back((from, to, bytes.to_vec()));
        // Reservoir sampling: every frame heard is equally likely to be kept.
        if self.old.len() < OLD {
            self.old.push((from, to, bytes.to_vec()));
        } else {
            let k = self.rng.random_range(0..self.heard);
            if let Some(slot) = self.old.get_mut(k as usize) {
                *slot = (from, to, bytes.to_vec());
            }
        }
    }

    /// The attempts of one tick of `dt_s` seconds.
    pub fn tick(&mut self, dt_s: f64) -> Vec<Injection> {
        let mut out = Vec::new();
        // Whole attempts, plus one more with the fractional probability.
        let expected = self.rate_hz * dt_s;
        let mut n = expected.floor() as u64;
        if self.rng.random_bool((expected - expected.floor()).clamp(0.0, 1.0)) {
            n += 1;
        }
        for _ in 0..n {
            let attack = Attack::ALL[self.rng.random_range(0..Attack::ALL.len())];
            if let Some(inj) = self.attempt(attack) {
                *self.tally.attempts.entry(attack).or_default() += 1;
                out.push(inj);
            }
        }
        out
    }

    fn robot(&mut self) -> RobotId {
        RobotId(self.rng.random_range(0..self.robots))
    }

    fn other_than(&mut self, r: RobotId) -> RobotId {
        if self.robots < 2 {
            return r;
        }
        let k = self.rng.random_range(1..self.robots);
        RobotId((r.0 + k) % self.robots)
    }

    fn pick_recent(&mut self) -> Option<(RobotId, RobotId, Vec<u8>)> {
        if self.recent.is_empty() {
            return None;
        }
        let k = self.rng.random_range(0..self.recent.len());
        self.recent.get(k).cloned()
    }

    fn attempt(&mut self, attack: Attack) -> Option<Injection> {
        let inj = |from, to, bytes| Injection {
            attack,
            from,
            to,
            bytes,
        };
        Some(match attack {
            Attack::Replay => {
                let (f, t, b) = self.pick_recent()?;
                inj(f, t, b)
            }
            Attack::ReplayOld => {
                let k = self.rng.random_range(0..self.old.len().max(1));
                let (f, t, b) = self.old.get(k).cloned()?;
                inj(f, t, b)
            }
            Attack::Redirect => {
                let (f, t, mut b) = self.pick_recent()?;
                let to = self.other_than(t);
                // Rewrite the header's receiver too, or the link drops it unread.
                if let Some(slot) = b.get_mut(5..7) {
                    slot.copy_from_slice(&to.0.to_le_bytes());
                }
                inj(f, to, b)
            }
            Attack::Tamper => {
                let (f, t, mut b) = self.pick_recent()?;
                let bit = self.rng.random_range(0..b.len() * 8);
                if let Some(byte) = b.get_mut(bit / 8) {
                    *byte ^= 1 << (bit % 8);
                }
                inj(f, t, b)
            }
            Attack::Truncate => {
                let (f, t, mut b) = self.pick_recent()?;
                let keep = self.rng.random_range(0..b.len());
                b.truncate(keep);
                inj(f, t, b)
            }
            Attack::Spoof => {
                let (f, t, mut b) = self.pick_recent()?;
                let claimed = self.other_than(f);
                if self.rng.random_bool(0.5) {
                    // Header and link agree on the claimed sender; the tag does not.
                    if let Some(slot) = b.get_mut(3..5) {
                        slot.copy_from_slice(&claimed.0.to_le_bytes());
                    }
                }
                inj(claimed, t, b)
            }
            Attack::Forge => {
                let from = self.robot();
                let to = self.other_than(from);
                let counter = self.rng.random_range(1u32 << 20..u32::MAX);
                let body_len = self.rng.random_range(8..=wire::MAX_FRAME_USED);
                let mut b = Vec::with_capacity(HEADER_LEN + body_len + 16);
                b.push(protocol::auth::AUTH_VERSION);
                b.extend_from_slice(&self.swarm_id.to_le_bytes());
                b.extend_from_slice(&from.0.to_le_bytes());
                b.extend_from_slice(&to.0.to_le_bytes());
                b.extend_from_slice(&counter.to_le_bytes());
                for _ in 0..body_len + 16 {
                    b.push(self.rng.random());
                }
                inj(from, to, b)
            }
            Attack::Plaintext => {
                let from = self.robot();
                let to = self.other_than(from);
                let b = self.plaintext(from, to)?;
                inj(from, to, b)
            }
            Attack::ForeignKey | Attack::WrongSwarm => {
                let from = self.robot();
                let to = self.other_than(from);
                let plain = self.plaintext(from, to)?;
                let mut out = [0u8; protocol::auth::MAX_SEALED];
                let sealer = if attack == Attack::ForeignKey {
                    &mut self.own_same_swarm
                } else {
                    &mut self.own_other_swarm
                };
                if let Some((token, _)) = sealer.poll_persist() {
                    sealer.handle_persisted(token);
                }
                let len = sealer.seal(to, 0, &plain, &mut out).ok()?;
                let mut b = out[..len].to_vec();
                // In the member's name (the header is the attacker's to write).
                if let Some(slot) = b.get_mut(3..5) {
                    slot.copy_from_slice(&from.0.to_le_bytes());
                }
                inj(from, to, b)
            }
        })
    }

    /// A well-formed plaintext protocol frame: mostly commit decisions (the
    /// frame that would hand over a goal), some proposals and votes.
    fn plaintext(&mut self, from: RobotId, to: RobotId) -> Option<Vec<u8>> {
        let txn = TxnId {
            proposer: if self.rng.random_bool(0.5) { from } else { to },
            seq: self.rng.random_range(0..64),
        };
        let msg = match self.rng.random_range(0..4) {
            0 => Message::Propose {
                txn,
                position_m: [self.rng.random_range(-10.0..10.0), self.rng.random_range(-10.0..10.0)],
                goal: GoalId(self.rng.random_range(0..self.robots)),
            },
            1 => Message::Ack {
                txn,
                nonce: self.rng.random_range(0..64),
            },
            _ => Message::Decision {
                txn,
                commit: true,
                nonce: self.rng.random_range(0..64),
            },
        };
        let mut buf = [0u8; wire::MAX_FRAME];
        let len = wire::encode(&Header { from, to }, &msg, &mut buf).ok()?;
        Some(buf[..len].to_vec())
    }
}

/// The (receiver, sender, sender's salt, counter) that identifies an
/// accepted frame sealed under `salt`, if `bytes` has the shape of an
/// authenticated frame.
pub fn frame_id(to: RobotId, salt: u32, bytes: &[u8]) -> Option<(u16, u16, u32, u32)> {
    Envelope::parse(bytes).map(|e| (to.0, e.from.0, salt, e.counter))
}
