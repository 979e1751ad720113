//! Flash wear of a run, for `summary.json`'s `flash` key: the durable
//! writes by kind, the erases per page, and how long a part rated for
//! [`RATED_ERASES`] cycles would last if this run's write rate went on
//! around the clock (issue 11: internal MCU flash is rated for about
//! 10 000 erases per page, and a robot that writes at every proposal wears
//! it out in days).
//!
//! Erases are counted on the simulated NOR flash (`crate::flash`), but a
//! run of minutes rarely fills a page, so the projection is made from the
//! bytes each robot programs: the map erases a page once per filling of
//! every page, so a page sees one erase per `PAGES × PAGE_BYTES` bytes
//! programmed (the live records a migration copies are programmed bytes
//! too, and counted as such when they happen).

use crate::flash::{FlashWear, PAGE_BYTES, PAGES, RATED_ERASES, WORD_BYTES};
use firmware::agent::RecordKind;
use serde::{Deserialize, Serialize};

const SECONDS_PER_YEAR: f64 = 365.25 * 86_400.0;

/// Every durable write of a run, in time order (the world logs them).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WriteLog {
    /// (time in seconds, robot, kind) of each write, torn ones included.
    pub writes: Vec<(f64, usize, RecordKind)>,
}

impl WriteLog {
    /// Logs one write.
    pub fn push(&mut self, t_s: f64, robot: usize, kind: RecordKind) {
        self.writes.push((t_s, robot, kind));
    }
}

/// The layout a projection assumes.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FlashLayout {
    /// Bytes per erasable page.
    pub page_bytes: usize,
    /// Pages per robot holding the durable records.
    pub pages_per_robot: usize,
    /// Bytes per program word.
    pub word_bytes: usize,
    /// Erase cycles per page the part is rated for.
    pub rated_erases_per_page: u64,
    /// The store in those pages.
    pub store: String,
}

/// Durable writes by kind, over every robot.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WritesByKind {
    /// Swap records (`protocol::record::DurableRecord`).
    pub swap_record: u64,
    /// The link's sealer records (`protocol::auth::SealerRecord`).
    pub sealer_record: u64,
}

/// `summary.json`'s `flash` key (`docs/outputs.md`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FlashReport {
    /// What the projections assume.
    pub layout: FlashLayout,
    /// Durable writes by kind (torn ones included).
    pub writes: WritesByKind,
    /// Mean durable writes (every kind) per robot per hour of this run.
    pub writes_per_robot_hour: f64,
    /// Swap-record writes per robot taking part in a committed swap (two per
    /// swap), over the whole run (boots and aborted preparations included);
    /// null without a swap.
    pub swap_record_writes_per_swap_party: Option<f64>,
    /// Writes (every kind) after `convergence_time_s`; null if the run
    /// never converged.
    pub writes_after_convergence: Option<u64>,
    /// Time of the last durable write; null if none.
    pub last_write_s: Option<f64>,
    /// Erases counted on the simulated flash, every page of every robot;
    /// null when the robots' flash is not in this process (`--transport udp`).
    pub erases: Option<u64>,
    /// Most erases of one page; null as `erases`.
    pub max_page_erases: Option<u64>,
    /// Bytes the most-writing robot programmed (items, page states and
    /// migrations); null as `erases`.
    pub max_robot_bytes_programmed: Option<u64>,
    /// Erases per page per robot-hour at this run's rate, projected from the
    /// bytes programmed (module doc): the mean over robots and the worst
    /// robot; null as `erases`.
    pub erases_per_page_per_robot_hour_mean: Option<f64>,
    /// The same, for the robot that programmed the most.
    pub erases_per_page_per_robot_hour_max: Option<f64>,
    /// Years until the worst robot's pages reach `rated_erases_per_page`
    /// at this run's write rate sustained around the clock; null as
    /// `erases`, or if nothing was written past the first records.
    pub projected_lifetime_years: Option<f64>,
    /// Flash per robot (pages × page bytes) at which the worst robot's
    /// projection reaches [`TARGET_YEARS`]; null as `erases`.
    pub bytes_per_robot_for_10_years: Option<u64>,
}

/// The lifetime `bytes_per_robot_for_10_years` aims at.
pub const TARGET_YEARS: f64 = 10.0;

impl FlashReport {
    /// The report of a run of `duration_s` with `robots`, from its write
    /// log, the robots' flash wear (if in this process), its committed swaps
    /// and its convergence time.
    pub fn new(
        duration_s: f64,
        robots: usize,
        log: &WriteLog,
        wear: Option<&[FlashWear]>,
        goal_swaps: u64,
        convergence_time_s: Option<f64>,
    ) -> Self {
        let count = |k: RecordKind| log.writes.iter().filter(|w| w.2 == k).count() as u64;
        let writes = WritesByKind {
            swap_record: count(RecordKind::Swap),
            sealer_record: count(RecordKind::Sealer),
        };
        let hours = duration_s / 3600.0;
        let robot_hours = hours * robots.max(1) as f64;
        let total = writes.swap_record + writes.sealer_record;
        let per_page_hour = |bytes: u64| bytes as f64 / (PAGES * PAGE_BYTES) as f64 / hours;
        let bytes: Option<Vec<u64>> = wear.map(|w| w.iter().map(|f| f.bytes_programmed).collect());
        let max_bytes = bytes.as_ref().map(|b| b.iter().copied().max().unwrap_or(0));
        let mean_bytes = bytes
            .as_ref()
            .map(|b| b.iter().sum::<u64>() as f64 / b.len().max(1) as f64);
        let max_rate = max_bytes.map(per_page_hour);
        FlashReport {
            layout: FlashLayout {
                page_bytes: PAGE_BYTES,
                pages_per_robot: PAGES,
                word_bytes: WORD_BYTES,
                rated_erases_per_page: RATED_ERASES,
                store: "sequential-storage 8 map: key 0 swap record, key 1 sealer record".into(),
            },
            writes_per_robot_hour: if robot_hours > 0.0 {
                total as f64 / robot_hours
            } else {
                0.0
            },
            swap_record_writes_per_swap_party: (goal_swaps > 0)
                .then(|| writes.swap_record as f64 / (2 * goal_swaps) as f64),
            writes,
            writes_after_convergence: convergence_time_s.map(|t| log.writes.iter().filter(|w| w.0 > t).count() as u64),
            last_write_s: log.writes.last().map(|w| w.0),
            erases: wear.map(|w| w.iter().map(|f| f.erases.iter().sum::<u64>()).sum()),
            max_page_erases: wear.map(|w| w.iter().map(FlashWear::max_page_erases).max().unwrap_or(0)),
            max_robot_bytes_programmed: max_bytes,
            erases_per_page_per_robot_hour_mean: mean_bytes.map(|b| b / (PAGES * PAGE_BYTES) as f64 / hours),
            erases_per_page_per_robot_hour_max: max_rate,
            bytes_per_robot_for_10_years: max_bytes.map(|b| {
                let per_hour = b as f64 / hours;
                (per_hour * TARGET_YEARS * SECONDS_PER_YEAR / 3600.0 / RATED_ERASES as f64).ceil() as u64
            }),
            projected_lifetime_years: max_rate
                .filter(|&r| r > 0.0)
                .map(|r| RATED_ERASES as f64 / r / (SECONDS_PER_YEAR / 3600.0)),
        }
    }
}
