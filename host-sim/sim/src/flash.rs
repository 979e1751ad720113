//! A robot's simulated flash: the durable records the agent keeps (the swap
//! record and the authenticated link's sealer record) in a
//! [`sequential-storage`](sequential_storage) map, over a simulated NOR
//! flash ([`NorFlash`]) that counts erases per page and into which the DST
//! injects its torn writes and crashes.
//!
//! # Why this store
//!
//! Internal MCU flash is rated for about 10 000 erase cycles per page. A
//! map appends each new version of a record to the open page, and erases a
//! page only when every page is full (after moving the live records of the
//! oldest page out of it), so one erase serves a page of writes rather than
//! one write. The crate is built for power loss at any point of a write or
//! an erase (every item carries a CRC, pages carry state words), and
//! repairs what a cut left on the next access. Every record moreover keeps
//! its own version byte and CRC-32 (`protocol::record`, `protocol::auth`),
//! so a record is only ever taken whole.
//!
//! sequential-storage is async only (`embedded-storage-async`); the
//! simulated flash never waits, so [`block_on`] polls each operation once.
//! Only the host uses it: the firmware crate hands records out
//! (`firmware::agent::Persist`) and stays free of any storage crate, so on
//! the MCU the same map would run over the HAL's flash driver.
//!
//! # Layout
//!
//! [`PAGES`] pages of [`PAGE_BYTES`] with [`WORD_BYTES`]-byte program
//! words, one map holding both records under the keys [`KEY_SWAP`] and
//! [`KEY_SEALER`]: 64 × 4 KiB = 256 KiB, a quarter of an nRF52840's 1 MiB
//! of internal flash (4 KiB pages, rated for 10 000 erase cycles). So much,
//! for two records of a few dozen bytes, because wear is what the region is
//! sized for: a map spreads its erases evenly over its pages, so a page's
//! lifetime grows with the region, and paper-sim2's busiest robots, forming
//! around the clock, need about 180 KiB for 10 years (`flash` in
//! `summary.json`, `bytes_per_robot_for_10_years`). A page is held in
//! memory only once it is programmed (an erased page reads as 0xFF without
//! one), so 10 000 simulated robots cost a page or two each, not 256 KiB.

use core::future::Future;
use core::pin::pin;
use core::task::{Context, Poll, Waker};
use embedded_storage_async::nor_flash::{self as nor, NorFlashError, NorFlashErrorKind};
use firmware::agent::{BootRecords, Persist};
use protocol::auth::{SEALER_RECORD_LEN, SealerRecord};
use protocol::record::{DurableRecord, RECORD_MAX};
use sequential_storage::cache::Cache;
use sequential_storage::cache::key_pointers::ArrayKeyPointers;
use sequential_storage::cache::page_pointers::ArrayPagePointers;
use sequential_storage::cache::page_states::ArrayPageStates;
use sequential_storage::map::{MapConfig, MapStorage};

/// Bytes per erasable page.
pub const PAGE_BYTES: usize = 4096;
/// Pages per robot given to the durable records.
pub const PAGES: usize = 64;
/// Bytes per program word: a write is of whole words, at word boundaries.
pub const WORD_BYTES: usize = 4;
/// Erase cycles per page the part is rated for.
pub const RATED_ERASES: u64 = 10_000;
/// Map key of the swap record.
pub const KEY_SWAP: u8 = 0;
/// Map key of the link's sealer record.
pub const KEY_SEALER: u8 = 1;

/// Budget units an erase costs in a torn operation: power lost with fewer
/// left cuts the erase short (see [`NorFlash`]).
const ERASE_UNITS: usize = 32;
/// The map's scratch buffer: a key and the largest record, word-aligned.
const BUF_BYTES: usize = 128;
const _: () = assert!(1 + RECORD_MAX + WORD_BYTES <= BUF_BYTES && 1 + SEALER_RECORD_LEN + WORD_BYTES <= BUF_BYTES);

/// Runs a future that never waits (every operation of [`NorFlash`] is
/// ready at once) to completion.
fn block_on<F: Future>(future: F) -> F::Output {
    let mut future = pin!(future);
    let mut cx = Context::from_waker(Waker::noop());
    loop {
        if let Poll::Ready(out) = future.as_mut().poll(&mut cx) {
            return out;
        }
    }
}

/// Why a simulated flash operation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NorError {
    /// Power failed during or before the operation.
    PowerLost,
    /// Outside the flash, or not at word/page boundaries.
    Bounds,
}

impl NorFlashError for NorError {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            NorError::PowerLost => NorFlashErrorKind::Other,
            NorError::Bounds => NorFlashErrorKind::OutOfBounds,
        }
    }
}

/// A simulated NOR flash: erase sets a page to 0xFF, programming can only
/// clear bits (the new content is `old & new`), and erases are counted per
/// page.
///
/// A torn operation is modelled by a budget ([`NorFlash::cut_after`]):
/// each programmed byte spends one unit and an erase [`ERASE_UNITS`]; the
/// byte that finds the budget spent is not programmed, an erase that finds
/// too little left is cut short (only the first part of the page is
/// erased, the rest keeps its old bits), and from then on every operation
/// fails with [`NorError::PowerLost`] until [`NorFlash::power_on`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NorFlash {
    /// Each page's bytes; `None`: erased, all 0xFF (not held in memory).
    pages: Vec<Option<Box<[u8]>>>,
    erases: Vec<u64>,
    /// Units left before power fails; `None`: no failure coming.
    budget: Option<usize>,
    /// Units spent since the last [`NorFlash::power_on`].
    spent: usize,
    /// Bytes programmed over the flash's life (cut writes: those done).
    programmed: u64,
    powered: bool,
}

impl Default for NorFlash {
    fn default() -> Self {
        NorFlash::with_pages(PAGES)
    }
}

impl NorFlash {
    /// An erased flash of `pages` pages (tests use fewer than [`PAGES`], so
    /// that a few writes fill them).
    pub fn with_pages(pages: usize) -> Self {
        NorFlash {
            pages: vec![None; pages],
            erases: vec![0; pages],
            budget: None,
            spent: 0,
            programmed: 0,
            powered: true,
        }
    }

    /// The byte at `offset` (0xFF past the end, as erased flash reads).
    pub fn byte(&self, offset: usize) -> u8 {
        match self.pages.get(offset / PAGE_BYTES) {
            Some(Some(page)) => page.get(offset % PAGE_BYTES).copied().unwrap_or(0xFF),
            _ => 0xFF,
        }
    }

    /// Pages held in memory (programmed since their last whole erase).
    pub fn pages_held(&self) -> usize {
        self.pages.iter().filter(|p| p.is_some()).count()
    }

    /// Power back on (a reboot): operations succeed again, no cut pending.
    pub fn power_on(&mut self) {
        self.budget = None;
        self.spent = 0;
        self.powered = true;
    }

    /// Power fails once `units` more have been spent.
    pub fn cut_after(&mut self, units: usize) {
        self.budget = Some(units);
    }

    /// Erases of each page so far (a cut erase counts: it wore the page).
    pub fn erases(&self) -> &[u64] {
        &self.erases
    }

    /// Bytes programmed so far.
    pub fn programmed(&self) -> u64 {
        self.programmed
    }

    /// Spends `units`; the units granted before the budget ran out.
    fn spend(&mut self, units: usize) -> usize {
        let granted = match self.budget {
            Some(left) => units.min(left),
            None => units,
        };
        if let Some(left) = self.budget.as_mut() {
            *left -= granted;
        }
        self.spent += granted;
        if granted < units {
            self.powered = false;
        }
        granted
    }

    fn range(&self, offset: u32, len: usize) -> Result<core::ops::Range<usize>, NorError> {
        let start = offset as usize;
        let end = start.checked_add(len).ok_or(NorError::Bounds)?;
        if end > self.pages.len() * PAGE_BYTES {
            return Err(NorError::Bounds);
        }
        Ok(start..end)
    }
}

impl nor::ErrorType for NorFlash {
    type Error = NorError;
}

impl nor::ReadNorFlash for NorFlash {
    const READ_SIZE: usize = 1;

    async fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), NorError> {
        if !self.powered {
            return Err(NorError::PowerLost);
        }
        let r = self.range(offset, bytes.len())?;
        for (out, at) in bytes.iter_mut().zip(r) {
            *out = self.byte(at);
        }
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.pages.len() * PAGE_BYTES
    }
}

impl nor::NorFlash for NorFlash {
    const WRITE_SIZE: usize = WORD_BYTES;
    const ERASE_SIZE: usize = PAGE_BYTES;

    async fn erase(&mut self, from: u32, to: u32) -> Result<(), NorError> {
        if !self.powered {
            return Err(NorError::PowerLost);
        }
        let r = self.range(from, (to as usize).saturating_sub(from as usize))?;
        if !r.start.is_multiple_of(PAGE_BYTES) || !r.end.is_multiple_of(PAGE_BYTES) {
            return Err(NorError::Bounds);
        }
        for page in (r.start / PAGE_BYTES)..(r.end / PAGE_BYTES) {
            let granted = self.spend(ERASE_UNITS);
            self.erases[page] += 1;
            let erased = PAGE_BYTES * granted / ERASE_UNITS;
            if granted < ERASE_UNITS {
                // Cut short: only the first part of the page is erased.
                if let Some(Some(bytes)) = self.pages.get_mut(page) {
                    bytes[..erased].fill(0xFF);
                }
                return Err(NorError::PowerLost);
            }
            self.pages[page] = None;
        }
        Ok(())
    }

    async fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), NorError> {
        if !self.powered {
            return Err(NorError::PowerLost);
        }
        let r = self.range(offset, bytes.len())?;
        if !r.start.is_multiple_of(WORD_BYTES) || !bytes.len().is_multiple_of(WORD_BYTES) {
            return Err(NorError::Bounds);
        }
        let granted = self.spend(bytes.len());
        self.programmed += granted as u64;
        for (at, new) in r.zip(bytes).take(granted) {
            let page = self.pages[at / PAGE_BYTES].get_or_insert_with(|| vec![0xFF; PAGE_BYTES].into_boxed_slice());
            page[at % PAGE_BYTES] &= *new;
        }
        if granted < bytes.len() {
            return Err(NorError::PowerLost);
        }
        Ok(())
    }
}

/// Wear of one robot's flash, for `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FlashWear {
    /// Swap records written (torn ones included).
    pub swap_writes: u64,
    /// Sealer records written (torn ones included).
    pub sealer_writes: u64,
    /// Erases of each page.
    pub erases: Vec<u64>,
    /// Bytes programmed (items, page states, migrations) since the robot
    /// was provisioned.
    pub bytes_programmed: u64,
}

impl FlashWear {
    /// Erases of the most worn page.
    pub fn max_page_erases(&self) -> u64 {
        self.erases.iter().copied().max().unwrap_or(0)
    }

    /// Years until the most worn page reaches [`RATED_ERASES`], if this
    /// wear over `duration_s` went on around the clock; `None` if no page
    /// was erased (no bound from this run).
    pub fn lifetime_years(&self, duration_s: f64) -> Option<f64> {
        let per_s = self.max_page_erases() as f64 / duration_s;
        (per_s > 0.0).then(|| RATED_ERASES as f64 / per_s / (365.25 * 86_400.0))
    }
}

/// The durable storage of one robot.
#[derive(Debug, Default)]
pub struct Flash {
    nor: NorFlash,
    /// The map's cache, as a robot keeps it in RAM between operations
    /// ([`MapCache`]); `None` until the next operation makes a fresh one.
    cache: Option<MapCache>,
    swap_writes: u64,
    sealer_writes: u64,
    /// Every sealer record this flash held whole, oldest first: the images a
    /// board can be restored from ([`Flash::restore_link`]).
    sealer_images: Vec<SealerRecord>,
    /// Bytes programmed when the robot was provisioned ([`Flash::with`]),
    /// left out of [`FlashWear::bytes_programmed`]: they are not part of
    /// any run's rate.
    provisioned_bytes: u64,
}

/// sequential-storage's cache of the map: each page's state, each page's
/// first free word and where each key's newest item is, so that a store or
/// a fetch reads the items it needs rather than every item of every page.
/// It changes no byte written, only how much is read.
///
/// A robot keeps it in RAM, so it lives exactly as long as the flash is
/// powered: a torn write (a power cut) drops it, and a [`Flash`] cloned or
/// rebooted from starts without one. The crate itself drops what it knew
/// when an operation was cut before it finished (its dirty mark).
type MapCache = Cache<ArrayPageStates<PAGES>, ArrayPagePointers<PAGES>, ArrayKeyPointers<u8, KEYS>, u8>;

/// Keys the map holds ([`KEY_SWAP`], [`KEY_SEALER`]).
const KEYS: usize = 2;

/// Sized for [`PAGES`], the most any flash here has ([`Flash::with_pages`]).
fn fresh_cache() -> MapCache {
    Cache::new(
        ArrayPageStates::new(),
        ArrayPagePointers::new(),
        ArrayKeyPointers::new(),
    )
}

/// Runs `op` on the map over the whole of `nor` with `cache` (a fresh one
/// if `None`), and puts the cache back.
fn with_map<R>(
    nor: &mut NorFlash,
    cache: &mut Option<MapCache>,
    op: impl FnOnce(&mut MapStorage<u8, &mut NorFlash, MapCache>) -> R,
) -> R {
    let end = (nor.pages.len() * PAGE_BYTES) as u32;
    let c = cache.take().unwrap_or_else(fresh_cache);
    let mut map = MapStorage::new(nor, MapConfig::new(0..end), c);
    let out = op(&mut map);
    *cache = Some(map.destroy().1);
    out
}

/// A copy of the flash as it is, with a fresh cache (as at power-on).
impl Clone for Flash {
    fn clone(&self) -> Self {
        Flash {
            nor: self.nor.clone(),
            cache: None,
            swap_writes: self.swap_writes,
            sealer_writes: self.sealer_writes,
            sealer_images: self.sealer_images.clone(),
            provisioned_bytes: self.provisioned_bytes,
        }
    }
}

impl Flash {
    /// Flash holding `records` as their first writes.
    pub fn with(records: &BootRecords) -> Self {
        Flash::with_pages(records, PAGES)
    }

    /// [`Flash::with`] on a flash of `pages` pages, at most [`PAGES`] (tests:
    /// a small flash fills, migrates and erases within a few hundred writes).
    pub fn with_pages(records: &BootRecords, pages: usize) -> Self {
        let mut f = Flash {
            nor: NorFlash::with_pages(pages.min(PAGES)),
            ..Flash::default()
        };
        f.write(&Persist::Swap(records.swap));
        f.write(&Persist::Sealer(records.sealer));
        f.provisioned_bytes = f.nor.programmed();
        f
    }

    /// The encoding of `record`, as flash would hold it.
    pub fn bytes_of(record: &Persist) -> Vec<u8> {
        match record {
            Persist::Swap(r) => {
                let mut buf = [0u8; RECORD_MAX];
                let len = r.encode(&mut buf).unwrap_or(0);
                buf[..len].to_vec()
            }
            Persist::Sealer(r) => {
                let mut buf = [0u8; SEALER_RECORD_LEN];
                let len = r.encode(&mut buf).unwrap_or(0);
                buf[..len].to_vec()
            }
        }
    }

    /// Writes `record` whole.
    pub fn write(&mut self, record: &Persist) {
        self.write_torn(record, usize::MAX);
    }

    /// Writes `record`, but power fails after `keep` of its `n` encoded
    /// bytes (`keep >= n`: none, the write completes): the map's store is
    /// cut after the same fraction `keep / n` of the flash work it does
    /// (the bytes it programs, and any erase of a page it frees), measured
    /// on a copy first, so every torn write really is cut, in the item or
    /// in a page's migration or erase. Flash is powered back on after.
    pub fn write_torn(&mut self, record: &Persist, keep: usize) {
        let bytes = Self::bytes_of(record);
        let key = match record {
            Persist::Swap(_) => {
                self.swap_writes += 1;
                KEY_SWAP
            }
            Persist::Sealer(r) => {
                self.sealer_writes += 1;
                if keep >= bytes.len() {
                    self.sealer_images.push(*r);
                }
                KEY_SEALER
            }
        };
        let torn = keep < bytes.len();
        if torn {
            let mut dry = self.nor.clone();
            dry.power_on();
            let _ = store(&mut dry, &mut None, key, &bytes);
            self.nor.cut_after(dry.spent * keep / bytes.len().max(1));
        }
        // A store that fails leaves what the cut left; the next access
        // repairs it (sequential-storage's auto-repair).
        let _ = store(&mut self.nor, &mut self.cache, key, &bytes);
        if torn {
            // The power cut cleared the robot's RAM, and the cache with it.
            self.cache = None;
        }
        self.nor.power_on();
    }

    /// The newest swap record that decodes.
    pub fn read(&mut self) -> Option<DurableRecord> {
        fetch(&mut self.nor, &mut self.cache, KEY_SWAP).and_then(|b| DurableRecord::decode(&b).ok())
    }

    /// Everything a rebooting robot reads back, with `entropy`, the boot's
    /// fresh randomness (never from flash); `None` if a record does not
    /// read back (which the map's power-loss safety and whole first writes
    /// rule out).
    pub fn boot_records(&mut self, entropy: u64) -> Option<BootRecords> {
        Some(BootRecords {
            swap: self.read()?,
            sealer: fetch(&mut self.nor, &mut self.cache, KEY_SEALER).and_then(|b| SealerRecord::decode(&b).ok())?,
            entropy,
        })
    }

    /// The link's record erased, as a full chip erase at re-flashing leaves
    /// it: the firmware then boots its sealer from [`SealerRecord::FRESH`]
    /// (modelled as that record written whole). Only the link's record: a
    /// wiped swap record would double-assign goals, which no part of this
    /// design recovers from (`protocol::auth`, "What this does not give").
    pub fn wipe_link(&mut self) {
        self.write(&Persist::Sealer(SealerRecord::FRESH));
    }

    /// The link's record restored from image `k` (modulo their number) of
    /// those it held, as a board restored from an old backup; the swap
    /// record is kept, as in [`wipe_link`](Self::wipe_link). Returns the
    /// record restored.
    pub fn restore_link(&mut self, k: usize) -> SealerRecord {
        let image = match self.sealer_images.len() {
            0 => SealerRecord::FRESH,
            n => self.sealer_images[k % n],
        };
        self.write(&Persist::Sealer(image));
        image
    }

    /// Records written so far, of every kind.
    pub fn writes(&self) -> u64 {
        self.swap_writes + self.sealer_writes
    }

    /// Writes by kind and erases per page so far.
    pub fn wear(&self) -> FlashWear {
        FlashWear {
            swap_writes: self.swap_writes,
            sealer_writes: self.sealer_writes,
            erases: self.nor.erases().to_vec(),
            bytes_programmed: self.nor.programmed() - self.provisioned_bytes,
        }
    }

    /// The simulated NOR flash underneath.
    pub fn nor(&self) -> &NorFlash {
        &self.nor
    }
}

/// Stores `bytes` under `key` in the map over `nor`.
fn store(
    nor: &mut NorFlash,
    cache: &mut Option<MapCache>,
    key: u8,
    bytes: &[u8],
) -> Result<(), sequential_storage::Error<NorError>> {
    let mut buf = [0u8; BUF_BYTES];
    with_map(nor, cache, |m| block_on(m.store_item(&mut buf, &key, &bytes)))
}

/// The bytes stored under `key`, if any read back.
fn fetch(nor: &mut NorFlash, cache: &mut Option<MapCache>, key: u8) -> Option<Vec<u8>> {
    let mut buf = [0u8; BUF_BYTES];
    with_map(nor, cache, |m| {
        let item = block_on(m.fetch_item::<&[u8]>(&mut buf, &key)).ok()??;
        Some(item.to_vec())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_storage_async::nor_flash::NorFlash as _;
    use protocol::GoalId;

    type F = Flash;

    /// Pages of the tests' flash: few, so that a few hundred writes fill,
    /// migrate and erase them.
    const TEST_PAGES: usize = 2;

    fn fresh(goal: u16) -> F {
        F::with_pages(&BootRecords::fresh(GoalId(goal), 0), TEST_PAGES)
    }

    fn swap(goal: u16) -> Persist {
        Persist::Swap(DurableRecord::new(GoalId(goal)))
    }

    #[test]
    fn test_newest_record_wins() {
        let mut f = fresh(1);
        f.write(&swap(2));
        f.write(&swap(3));
        assert_eq!(f.read().map(|r| r.goal), Some(GoalId(3)));
    }

    #[test]
    fn test_erase_counter_hand_case() {
        let mut nor = NorFlash::with_pages(2);
        assert_eq!(nor.pages_held(), 0, "erased pages are not held");
        block_on(nor.write(0, &[0x0F; 8])).unwrap();
        block_on(nor.write(0, &[0xF1; 4])).unwrap();
        assert_eq!(
            (0..5).map(|i| nor.byte(i)).collect::<Vec<_>>(),
            [0x01, 0x01, 0x01, 0x01, 0x0F],
            "programming only clears bits"
        );
        assert_eq!(nor.pages_held(), 1);
        block_on(nor.erase(0, PAGE_BYTES as u32)).unwrap();
        block_on(nor.erase(0, 2 * PAGE_BYTES as u32)).unwrap();
        assert_eq!(nor.erases(), [2, 1]);
        assert!((0..2 * PAGE_BYTES).all(|i| nor.byte(i) == 0xFF));
        assert_eq!(nor.pages_held(), 0, "a whole erase lets the page go");
        assert_eq!(
            block_on(nor.write(2, &[0; 4])),
            Err(NorError::Bounds),
            "not word-aligned"
        );
        assert_eq!(
            block_on(nor.erase(1, PAGE_BYTES as u32)),
            Err(NorError::Bounds),
            "not a page"
        );
        // A cut erase wears the page too, and erases only its first part.
        block_on(nor.write(PAGE_BYTES as u32 - 4, &[0; 4])).unwrap();
        nor.cut_after(ERASE_UNITS / 2);
        assert_eq!(block_on(nor.erase(0, PAGE_BYTES as u32)), Err(NorError::PowerLost));
        assert_eq!(nor.erases(), [3, 1]);
        assert_eq!(nor.byte(0), 0xFF);
        assert_eq!(nor.byte(PAGE_BYTES - 1), 0, "the second half kept its bits");
        assert_eq!(
            block_on(nor.write(0, &[0; 4])),
            Err(NorError::PowerLost),
            "until power on"
        );
        nor.power_on();
        block_on(nor.write(0, &[0; 4])).unwrap();
    }

    #[test]
    fn test_map_erases_once_per_page_of_writes() {
        let mut f = fresh(0);
        let n = 1000u64;
        for k in 0..n {
            f.write(&swap((k % 7) as u16));
        }
        let wear = f.wear();
        assert_eq!((wear.swap_writes, wear.sealer_writes), (n + 1, 1));
        // A fresh record is 9 bytes: with its key, the item header and word
        // padding about 20 bytes, so a 4 KiB page takes about 200 writes.
        let erases: u64 = wear.erases.iter().sum();
        assert!((n / 300..=n / 120).contains(&erases), "{erases} erases for {n} writes");
        assert!(
            wear.erases.iter().all(|&e| e.abs_diff(erases / 2) <= 1),
            "{wear:?} wears evenly"
        );
        assert_eq!(f.read().map(|r| r.goal), Some(GoalId(((n - 1) % 7) as u16)));
        let years = wear.lifetime_years(1.0).unwrap();
        let expect = RATED_ERASES as f64 / wear.max_page_erases() as f64 / (365.25 * 86_400.0);
        assert!((years - expect).abs() < 1e-12);
        assert_eq!(FlashWear::default().lifetime_years(1.0), None);
    }

    #[test]
    fn test_repeated_torn_writes_never_lose_the_last_good_record() {
        let mut f = fresh(1);
        // Every cut short of the whole record (9 bytes for a fresh one).
        let len = F::bytes_of(&swap(9)).len();
        for k in 0..len {
            f.write_torn(&swap(9), k);
            assert_eq!(f.read().map(|r| r.goal), Some(GoalId(1)), "after {} torn writes", k + 1);
        }
        f.write(&swap(4));
        assert_eq!(f.read().map(|r| r.goal), Some(GoalId(4)));
    }

    #[test]
    fn test_torn_write_leaves_the_previous_record_readable() {
        // Torn at every fraction, at every fill level of the pages, so that
        // cuts fall in items, in page migrations and in erases.
        let mut f = fresh(1);
        let len = F::bytes_of(&swap(0)).len();
        for k in 0..600u16 {
            let goal = 2 + k % 50;
            let mut g = f.clone();
            g.write_torn(&swap(goal), usize::from(k) % len);
            let got = g.boot_records(0).map(|b| (b.swap.goal, b.sealer));
            assert_eq!(got, Some((f.read().unwrap().goal, SealerRecord::FRESH)), "write {k}");
            // And the torn flash takes the next write.
            g.write(&swap(goal));
            assert_eq!(g.read().map(|r| r.goal), Some(GoalId(goal)));
            f.write(&swap(goal));
        }
        assert!(f.wear().max_page_erases() > 0, "the loop crossed pages");
    }

    #[test]
    fn test_sealer_record_recovers_independently_of_the_swap_record() {
        let mut f = fresh(1);
        let first = f.boot_records(0).unwrap();
        f.write(&Persist::Sealer(SealerRecord { reserved: 1 << 16 }));
        // A torn write of the sealer record keeps the previous one, and the
        // swap record is untouched by it.
        for keep in 0..SEALER_RECORD_LEN {
            let mut g = f.clone();
            g.write_torn(&Persist::Sealer(SealerRecord { reserved: 2 << 16 }), keep);
            let b = g.boot_records(0).unwrap();
            assert_eq!(b.sealer, SealerRecord { reserved: 1 << 16 }, "keep {keep}");
            assert_eq!(b.swap, first.swap);
        }
        assert_eq!(f.writes(), 3);
    }

    #[test]
    fn test_wipe_and_restore_set_only_the_link_back() {
        let mut f = fresh(1);
        f.write(&swap(2));
        for k in 1..4 {
            f.write(&Persist::Sealer(SealerRecord { reserved: k << 16 }));
        }
        // A torn write is no image to restore from.
        f.write_torn(&Persist::Sealer(SealerRecord { reserved: 9 << 16 }), 3);
        f.wipe_link();
        let b = f.boot_records(7).unwrap();
        assert_eq!((b.sealer, b.swap.goal, b.entropy), (SealerRecord::FRESH, GoalId(2), 7));
        // Images: FRESH (first write), 1, 2, 3, then FRESH again (the wipe).
        assert_eq!(f.restore_link(2), SealerRecord { reserved: 2 << 16 });
        assert_eq!(f.boot_records(0).unwrap().sealer, SealerRecord { reserved: 2 << 16 });
        assert_eq!(f.read().map(|r| r.goal), Some(GoalId(2)));
    }
}
