//! The bare-metal image: reset, replay, benchmark, report, exit.
//!
//! # What it prints (semihosting stdout), one fact a line
//!
//! ```text
//! I maths=libm goals=64 tapes=2 robot_bytes=… sensors_bytes=…
//! R tape=paper-sim2 law=paper tape_bytes=…     the replay of one tape begins
//! O <hex>                                       one postcard-encoded OutRecord of it, in order
//! S tape=… events=… controls=… outputs=… digest=0x… expected_outputs=… expected_digest=0x… match=1
//! B law=paper layout=spread step=0 in_region=47 frozen=1 fault=0   one benchmark step
//! F law=paper case=pose_nan fault=1 expected=1 ok        a bad input, handled as a value
//! (R, O…, S, B…, F… again for the next tape)
//! K stack_used=… stack_region=…                 stack high-water mark, bytes
//! END ok | END mismatch | END error <what> | END panic | END hardfault
//! ```
//!
//! Each tape is replayed by an agent booted from its own header, so each runs
//! with the tracking law it was recorded with (`ControlParams::law`): the
//! step benchmark then runs once per law, and its probes carry the law in
//! their name (`step47_spread` for eq. 16, `step47_spread_vfo` for VFO).
//!
//! # Instruction-count probes
//!
//! `probe_begin` and the `probe_end_*` functions do nothing but store a tag;
//! they exist so that a QEMU TCG plugin (`plugin/insn_probe.c`) can count the
//! instructions executed between the entry of `probe_begin` and the entry of
//! a `probe_end_*`. Each has its own tag so the linker cannot fold them into
//! one address. `probe_end_empty` measures the probes' own overhead.

use core::hint::black_box;
use core::panic::PanicInfo;
use core::sync::atomic::{AtomicU32, Ordering, compiler_fence};
use cortex_m_rt::{ExceptionFrame, entry, exception};
use cortex_m_semihosting::{debug, hio};
use firmware::agent::Robot;
use firmware::replay::{CallRecord, Entry, Harness, Sink, Tape, TapeError};
use firmware::{Fault, Law, LeaderState, Output, Point, Pose, Sensors, math};
use protocol::{Duration, Instant};

/// Goal capacity of the agent on the MCU: paper-sim2 has 48 goals.
const GOALS: usize = 64;

/// Neighbours placed inside the avoidance region for the step benchmark.
const BENCH_NEIGHBOURS: usize = 47;

/// Steps timed per benchmark layout (the first one enters the freeze).
const BENCH_STEPS: u64 = 4;

const PAPER_SIM2_LEN: usize = include_bytes!("../tape/paper-sim2.tape").len();
const FAST_SIM3_LEN: usize = include_bytes!("../tape/fast-sim3.tape").len();
const GRID_10K_LEN: usize = include_bytes!("../tape/grid-10k.tape").len();

/// The recorded inputs, in their own linker section (`memory.x`): test data,
/// kept apart from the product's flash budget. Robot 5 of paper-sim2 (eq. 16).
#[unsafe(link_section = ".tape")]
static PAPER_SIM2: [u8; PAPER_SIM2_LEN] = *include_bytes!("../tape/paper-sim2.tape");

/// Robot 28 of fast-sim3 (the VFO law, wheels scaled by eqs. 41-43).
#[unsafe(link_section = ".tape")]
static FAST_SIM3: [u8; FAST_SIM3_LEN] = *include_bytes!("../tape/fast-sim3.tape");

/// Robot 5000 of a 10 000-robot grid (a grid formation and a 10 m radio):
/// the same agent, whose memory does not grow with the swarm.
#[unsafe(link_section = ".tape")]
static GRID_10K: [u8; GRID_10K_LEN] = *include_bytes!("../tape/grid-10k.tape");

/// The tapes, replayed in this order, by the names the host knows them by
/// (`swarm_tests::mcu::TAPES`, which `mcu compare` matches to `R tape=` lines).
static TAPES: [(&str, &[u8]); 3] = [
    ("paper-sim2", &PAPER_SIM2),
    ("fast-sim3", &FAST_SIM3),
    ("grid-10k", &GRID_10K),
];

/// The backend of `firmware::math`, as built.
const MATHS: &str = if cfg!(feature = "micromath") {
    "micromath"
} else {
    "libm"
};

/// With libm the target must reproduce the host's outputs bit for bit. With
/// micromath it cannot (the host's reference replay uses libm), so the digest
/// is reported but not required to match.
const EXACT: bool = !cfg!(feature = "micromath");

// ---------------------------------------------------------------- probes

static PROBE_TAG: AtomicU32 = AtomicU32::new(0);

macro_rules! probe {
    ($name:ident, $tag:literal) => {
        #[doc = concat!("Instruction-count probe, tag ", stringify!($tag), " (module doc).")]
        #[unsafe(no_mangle)]
        #[inline(never)]
        pub extern "C" fn $name() {
            compiler_fence(Ordering::SeqCst);
            // A volatile store cannot be removed, and its distinct tag keeps
            // the linker from folding the probes into one address.
            // SAFETY: the pointer comes from a live static atomic.
            unsafe { PROBE_TAG.as_ptr().write_volatile($tag) };
            compiler_fence(Ordering::SeqCst);
        }
    };
}

probe!(probe_begin, 1);
probe!(probe_end_empty, 2);
probe!(probe_end_replay_step, 3);
probe!(probe_end_step47_spread, 4);
probe!(probe_end_step47_inner, 5);
probe!(probe_end_step47_coincident, 6);
probe!(probe_end_exp, 7);
probe!(probe_end_sqrt, 8);
probe!(probe_end_expm1, 9);
probe!(probe_end_sin_cos, 10);
probe!(probe_end_wrap_angle, 11);
probe!(probe_end_replay_step_vfo, 12);
probe!(probe_end_step47_spread_vfo, 13);
probe!(probe_end_step47_inner_vfo, 14);
probe!(probe_end_step47_coincident_vfo, 15);

/// The tracking law of a tape's agent, as the probes and the log name it.
#[derive(Clone, Copy)]
enum LawKind {
    /// Eq. (16).
    Paper,
    /// `firmware::vfo`.
    Vfo,
}

impl LawKind {
    fn of(law: &Law) -> Self {
        match law {
            Law::Paper => LawKind::Paper,
            Law::Vfo(_) => LawKind::Vfo,
        }
    }

    fn name(self) -> &'static str {
        match self {
            LawKind::Paper => "paper",
            LawKind::Vfo => "vfo",
        }
    }
}

/// The step function: one control step of the agent (`Robot::control`, that
/// is `Controller::step`, eqs. 3-16 and 41-43). Never inlined, so that the
/// panic-site analysis in check.sh can start its call graph here.
#[unsafe(no_mangle)]
#[inline(never)]
pub fn mcu_control_step(robot: &mut Robot<GOALS>, now: Instant, sensors: &Sensors) -> Output {
    robot.control(now, sensors)
}

// ---------------------------------------------------------------- output

/// Line-buffered text over semihosting, without `core::fmt`.
struct Out {
    stream: Option<hio::HostStream>,
    line: [u8; 160],
    len: usize,
}

impl Out {
    fn new() -> Self {
        Out {
            stream: hio::hstdout().ok(),
            line: [0; 160],
            len: 0,
        }
    }

    fn flush(&mut self) {
        if let (Some(s), Some(bytes)) = (self.stream.as_mut(), self.line.get(..self.len)) {
            let _ = s.write_all(bytes);
        }
        self.len = 0;
    }

    fn byte(&mut self, b: u8) {
        if self.len >= self.line.len() {
            self.flush();
        }
        if let Some(slot) = self.line.get_mut(self.len) {
            *slot = b;
            self.len += 1;
        }
    }

    fn str(&mut self, s: &str) -> &mut Self {
        for b in s.bytes() {
            self.byte(b);
        }
        self
    }

    fn dec(&mut self, mut v: u64) -> &mut Self {
        let mut digits = [0u8; 20];
        let mut n = 0;
        loop {
            if let Some(d) = digits.get_mut(n) {
                *d = b'0' + (v % 10) as u8;
            }
            n += 1;
            v /= 10;
            if v == 0 || n >= digits.len() {
                break;
            }
        }
        for k in (0..n).rev() {
            self.byte(digits.get(k).copied().unwrap_or(b'?'));
        }
        self
    }

    fn hex_bytes(&mut self, bytes: &[u8]) -> &mut Self {
        const HEX: &[u8; 16] = b"0123456789abcdef";
        for b in bytes {
            self.byte(HEX[(b >> 4) as usize]);
            self.byte(HEX[(b & 15) as usize]);
        }
        self
    }

    fn hex64(&mut self, v: u64) -> &mut Self {
        self.str("0x").hex_bytes(&v.to_be_bytes())
    }

    fn end(&mut self) {
        self.byte(b'\n');
        self.flush();
    }
}

// ---------------------------------------------------------------- replay

/// The image's side of the replay: outputs go out as `O <hex>` lines, and the
/// control step is bracketed by probes (`replay_step`, or `replay_step_vfo`
/// for an agent on the VFO law).
struct Mcu<'o> {
    out: &'o mut Out,
    law: LawKind,
}

impl Sink for Mcu<'_> {
    fn output(&mut self, record: &[u8]) {
        self.out.str("O ").hex_bytes(record).end();
    }
}

impl Harness<GOALS> for Mcu<'_> {
    fn control(&mut self, robot: &mut Robot<GOALS>, now: Instant, sensors: &Sensors) -> Output {
        probe_begin();
        let out = mcu_control_step(robot, now, sensors);
        match self.law {
            LawKind::Paper => probe_end_replay_step(),
            LawKind::Vfo => probe_end_replay_step_vfo(),
        }
        out
    }
}

fn error_name(e: TapeError) -> &'static str {
    match e {
        TapeError::NotATape => "not a tape",
        TapeError::Truncated { .. } => "tape truncated",
        TapeError::Malformed { .. } => "malformed record",
        TapeError::TooLong => "event too long",
        TapeError::NoEnd => "no End record",
        TapeError::Agent(_) => "agent rejects configuration",
        TapeError::DrainUnbounded => "unbounded drain",
        TapeError::Encode => "record does not fit",
    }
}

// ---------------------------------------------------------------- benchmark

/// Where the 47 benchmark neighbours sit, all inside the avoidance radius R.
#[derive(Clone, Copy)]
enum Layout {
    /// Distances spread evenly over [r + margin, R): the regular APF branch.
    Spread,
    /// Distances in (0, r + margin): the held-gradient branch (`firmware::apf`).
    Inner,
    /// On top of the robot: the fallback direction, which costs a sin/cos each.
    Coincident,
}

impl Layout {
    fn name(self) -> &'static str {
        match self {
            Layout::Spread => "spread",
            Layout::Inner => "inner",
            Layout::Coincident => "coincident",
        }
    }

    /// Distance of neighbour k of n from the robot.
    fn distance_m(self, k: usize, n: usize, floor_m: f32, big_r_m: f32) -> f32 {
        let f = (k as f32 + 0.5) / n as f32;
        match self {
            Layout::Spread => floor_m + (big_r_m - floor_m) * f,
            Layout::Inner => floor_m * f,
            Layout::Coincident => 0.0,
        }
    }

    fn end_probe(self, law: LawKind) {
        match (law, self) {
            (LawKind::Paper, Layout::Spread) => probe_end_step47_spread(),
            (LawKind::Paper, Layout::Inner) => probe_end_step47_inner(),
            (LawKind::Paper, Layout::Coincident) => probe_end_step47_coincident(),
            (LawKind::Vfo, Layout::Spread) => probe_end_step47_spread_vfo(),
            (LawKind::Vfo, Layout::Inner) => probe_end_step47_inner_vfo(),
            (LawKind::Vfo, Layout::Coincident) => probe_end_step47_coincident_vfo(),
        }
    }
}

/// The time, pose and leader of the tape's first entry if it is a
/// `begin_tick`. Not inlined: the decoded entry stays off the benchmark's stack.
#[inline(never)]
fn first_tick(tape: &Tape<'_>) -> (Instant, Pose, LeaderState) {
    match tape.events().next() {
        Some(Ok(Entry::Call(CallRecord::BeginTick { now, pose, leader }))) => (now, pose, leader),
        _ => (Instant::ZERO, Pose::default(), LeaderState::default()),
    }
}

/// The fault as the `F` lines print it: 0 none, 1 pose, 2 neighbour, 3 reference, 4 output.
fn fault_code(f: Option<Fault>) -> u8 {
    match f {
        None => 0,
        Some(Fault::NonFinitePose) => 1,
        Some(Fault::NonFiniteNeighbour) => 2,
        Some(Fault::NonFiniteReference) => 3,
        Some(Fault::NonFiniteOutput) => 4,
    }
}

/// Times one control step with 47 neighbours in the avoidance region, for
/// each layout, with the robot, leader and parameters (the law among them) of
/// the tape's first tick. Not inlined, so that its robot does not share
/// `run`'s stack frame with the replay's.
#[inline(never)]
fn bench(tape: &Tape<'_>, out: &mut Out, robot: &mut Robot<GOALS>, sensors: &mut Sensors) -> Result<(), TapeError> {
    let (t0, pose, leader) = first_tick(tape);
    let params = tape.header.params;
    let law = LawKind::of(&params.law);
    let floor_m = params.collision_radius_m + params.apf_inner_margin_m;
    let big_r = params.avoidance_radius_m;
    // The golden angle spreads the neighbours evenly around the robot.
    let golden_rad = 2.399_963_2_f32;
    for layout in [Layout::Spread, Layout::Inner, Layout::Coincident] {
        // A fresh robot per layout, so that each starts outside the freeze.
        tape.header.reboot(robot)?;
        robot.begin_tick(t0, &pose, &leader);
        for step in 0..BENCH_STEPS {
            sensors.pose = pose;
            sensors.neighbours.clear();
            for k in 0..BENCH_NEIGHBOURS {
                let l = layout.distance_m(k, BENCH_NEIGHBOURS, floor_m, big_r);
                let (s, c) = math::sin_cos(k as f32 * golden_rad + step as f32 * 0.1);
                let p = Point {
                    x_m: pose.x_m + l * c,
                    y_m: pose.y_m + l * s,
                };
                sensors.neighbours.insert(pose.position(), p);
            }
            let in_region = sensors
                .neighbours
                .iter()
                .filter(|p| {
                    let (dx, dy) = (p.x_m - pose.x_m, p.y_m - pose.y_m);
                    dx * dx + dy * dy < big_r * big_r
                })
                .count();
            let now = t0 + Duration::from_millis(10 * step);
            probe_begin();
            let o = mcu_control_step(black_box(&mut *robot), black_box(now), black_box(&*sensors));
            layout.end_probe(law);
            let o = black_box(o);
            out.str("B law=")
                .str(law.name())
                .str(" layout=")
                .str(layout.name())
                .str(" step=")
                .dec(step)
                .str(" in_region=")
                .dec(in_region as u64)
                .str(" frozen=")
                .dec(o.frozen as u64)
                .str(" fault=")
                .dec(o.fault.is_some() as u64)
                .end();
        }
    }
    if matches!(law, LawKind::Vfo) {
        // The probes and the maths below are the same for every tape.
        return Ok(());
    }
    for _ in 0..4 {
        probe_begin();
        probe_end_empty();
    }
    // exp over the exponents eq. (3) produces: (l − r)/(l − R) ≤ −0.0112 on
    // [r + margin, R); sqrt over the squared distances l² of eq. (8).
    for k in 0..16 {
        let z = -0.0112 - k as f32 * 1.5;
        let a = -3.1 + k as f32 * 0.41;
        let l2 = 0.0961 + k as f32 * 0.09;
        // black_box after probe_begin and before the end probe pins the
        // computation between them, even where the compiler could move it.
        probe_begin();
        black_box(math::exp(black_box(z)));
        probe_end_exp();
        probe_begin();
        black_box(math::expm1(black_box(z)));
        probe_end_expm1();
        probe_begin();
        black_box(math::sqrt(black_box(l2)));
        probe_end_sqrt();
        probe_begin();
        black_box(math::sin_cos(black_box(a)));
        probe_end_sin_cos();
        probe_begin();
        black_box(math::wrap_angle(black_box(a * 2.0)));
        probe_end_wrap_angle();
    }
    Ok(())
}

// ---------------------------------------------------------------- bad inputs

/// Bad inputs on the control path come back as values: each case must stop
/// the wheels with the named fault, or, where the law expects no fault, give
/// finite wheel speeds (within the wheel limit if the platform saturates),
/// and none may panic. Returns false if one does not.
///
/// The laws differ on a goal 3·10³⁸ m away: eq. (16)'s v = k1·E_x overflows
/// in the wheel conversion (a `NonFiniteOutput` fault), while the VFO field is
/// capped (V2) and the robot drives toward the goal (`firmware::vfo`).
#[inline(never)]
fn bad_inputs(
    tape: &Tape<'_>,
    out: &mut Out,
    robot: &mut Robot<GOALS>,
    sensors: &mut Sensors,
) -> Result<bool, TapeError> {
    let nan = f32::NAN;
    let good_pose = Pose {
        x_m: 1.0,
        y_m: 2.0,
        theta_rad: 0.5,
    };
    let good_leader = LeaderState {
        v_mps: 0.1,
        omega_radps: 0.01,
        ..LeaderState::default()
    };
    let bad_pose = Pose { x_m: nan, ..good_pose };
    let bad_leader = LeaderState {
        omega_radps: f32::INFINITY,
        ..good_leader
    };
    // (name, pose, leader, neighbour, expected `fault_code` with eq. (16), with VFO)
    let cases = [
        ("pose_nan", bad_pose, good_leader, None, 1u8, 1u8),
        (
            "neighbour_nan",
            good_pose,
            good_leader,
            Some(Point { x_m: nan, y_m: 0.0 }),
            2,
            2,
        ),
        ("leader_inf", good_pose, bad_leader, None, 3, 3),
        (
            "goal_3e38",
            Pose {
                x_m: -3e38,
                ..good_pose
            },
            good_leader,
            None,
            4,
            0,
        ),
        (
            "neighbour_far",
            good_pose,
            good_leader,
            Some(Point { x_m: 3e38, y_m: 3e38 }),
            0,
            0,
        ),
    ];
    let law = LawKind::of(&tape.header.params.law);
    let platform = tape.header.platform;
    let mut all_ok = true;
    for (name, pose, leader, neighbour, expected_paper, expected_vfo) in cases {
        let expected = match law {
            LawKind::Paper => expected_paper,
            LawKind::Vfo => expected_vfo,
        };
        tape.header.reboot(robot)?;
        robot.begin_tick(Instant::ZERO, &pose, &leader);
        sensors.pose = pose;
        sensors.neighbours.clear();
        if let Some(p) = neighbour {
            sensors.neighbours.insert(pose.position(), p);
        }
        let o = mcu_control_step(robot, Instant::ZERO, black_box(&*sensors));
        let code = fault_code(o.fault);
        let w = o.wheels;
        let sound = match o.fault {
            Some(_) => w.right_radps == 0.0 && w.left_radps == 0.0,
            None => {
                w.right_radps.is_finite()
                    && w.left_radps.is_finite()
                    && (!platform.saturate || w.max_abs_radps() <= platform.wheel_speed_max_radps)
            }
        };
        let ok = code == expected && sound;
        all_ok &= ok;
        out.str("F law=")
            .str(law.name())
            .str(" case=")
            .str(name)
            .str(" fault=")
            .dec(code as u64)
            .str(" expected=")
            .dec(expected as u64)
            .str(if ok { " ok" } else { " WRONG" })
            .end();
    }
    Ok(all_ok)
}

// ---------------------------------------------------------------- stack

/// Bytes of stack ever used: cortex-m-rt's `paint-stack` filled the region
/// between `_stack_end` (the end of the statics) and `_stack_start` (the top
/// of RAM) with 0xCCCC_CCCC at reset; the lowest word that no longer holds
/// the paint marks the deepest the stack went. Returns (used, region size).
fn stack_high_water() -> (usize, usize) {
    unsafe extern "C" {
        static _stack_start: u32;
        static _stack_end: u32;
    }
    let top = &raw const _stack_start as usize;
    let bottom = &raw const _stack_end as usize;
    let mut at = bottom;
    while at < top {
        // SAFETY: `at` is word aligned (both symbols are, link.x asserts it)
        // and lies in [_stack_end, _stack_start), RAM owned by the stack.
        let word = unsafe { core::ptr::read_volatile(at as *const u32) };
        if word != 0xCCCC_CCCC {
            break;
        }
        at += 4;
    }
    (top - at, top - bottom)
}

// ---------------------------------------------------------------- main

/// How a run ended, short of a tape error.
enum Verdict {
    /// Outputs as expected, every bad input handled.
    Pass,
    /// The outputs' digest is not the host's.
    Mismatch,
    /// A bad input was not turned into the expected fault.
    BadInput,
}

/// Where the replays' agent and sensors live: a static (RAM), not the stack,
/// so that the stack holds only what a control step and a frame need (the
/// 8 KiB stack budget is for those; the agent's size is reported apart).
type Slots = (Option<Robot<GOALS>>, Sensors);

fn run(out: &mut Out, slots: &mut Slots) -> Result<Verdict, TapeError> {
    out.str("I maths=")
        .str(MATHS)
        .str(" goals=")
        .dec(GOALS as u64)
        .str(" tapes=")
        .dec(TAPES.len() as u64)
        .str(" robot_bytes=")
        .dec(core::mem::size_of::<Robot<GOALS>>() as u64)
        .str(" sensors_bytes=")
        .dec(core::mem::size_of::<Sensors>() as u64)
        .end();
    // Every tape runs to the end, so that each reports its figures; the
    // verdict is the first that is not a pass.
    let mut verdict = Verdict::Pass;
    for (name, bytes) in TAPES.iter().copied() {
        let v = run_tape(name, black_box(bytes), out, slots)?;
        if matches!(verdict, Verdict::Pass) {
            verdict = v;
        }
    }
    Ok(verdict)
}

/// Replays one tape, then runs the benchmark and the bad inputs with its
/// agent. Not inlined: each tape's agent and sensors live in this frame, one
/// tape at a time.
#[inline(never)]
fn run_tape(name: &str, bytes: &[u8], out: &mut Out, slots: &mut Slots) -> Result<Verdict, TapeError> {
    let tape = Tape::parse(bytes)?;
    let law = LawKind::of(&tape.header.params.law);
    out.str("R tape=")
        .str(name)
        .str(" law=")
        .str(law.name())
        .str(" tape_bytes=")
        .dec(bytes.len() as u64)
        .end();
    let (slot, sensors) = slots;
    *sensors = Sensors::new(Pose::default());
    boot_into(&tape, slot)?;
    let Some(robot) = slot.as_mut() else {
        return Err(TapeError::NotATape);
    };
    let s = firmware::replay::replay(&tape, robot, sensors, &mut Mcu { out, law })?;
    out.str("S tape=")
        .str(name)
        .str(" events=")
        .dec(s.events as u64)
        .str(" controls=")
        .dec(s.control_steps as u64)
        .str(" outputs=")
        .dec(s.outputs as u64)
        .str(" digest=")
        .hex64(s.digest)
        .str(" expected_outputs=")
        .dec(s.expected_outputs as u64)
        .str(" expected_digest=")
        .hex64(s.expected_digest)
        .str(" match=")
        .dec(s.matches() as u64)
        .end();
    // The replay's robot and sensors are reused, so that no second agent
    // lives on the stack.
    bench(&tape, out, robot, sensors)?;
    Ok(if !bad_inputs(&tape, out, robot, sensors)? {
        Verdict::BadInput
    } else if s.matches() || !EXACT {
        Verdict::Pass
    } else {
        Verdict::Mismatch
    })
}

/// Boots the tape's agent into `slot`. Not inlined: the agent is built in
/// this frame, which is gone before the replay's deep calls begin.
#[inline(never)]
fn boot_into(tape: &Tape<'_>, slot: &mut Option<Robot<GOALS>>) -> Result<(), TapeError> {
    *slot = None;
    *slot = Some(tape.header.boot()?);
    Ok(())
}

#[entry]
fn main() -> ! {
    let mut out = Out::new();
    let Some(slots) = cortex_m::singleton!(: Slots = (None, Sensors::new(Pose::default()))) else {
        out.str("END error the agent's static slot was taken").end();
        exit(false)
    };
    let ok = match run(&mut out, slots) {
        Ok(Verdict::Pass) => {
            let (used, region) = stack_high_water();
            out.str("K stack_used=")
                .dec(used as u64)
                .str(" stack_region=")
                .dec(region as u64)
                .end();
            out.str("END ok").end();
            true
        }
        Ok(Verdict::Mismatch) => {
            out.str("END mismatch").end();
            false
        }
        Ok(Verdict::BadInput) => {
            out.str("END error a bad input was not handled as a fault").end();
            false
        }
        Err(e) => {
            out.str("END error ").str(error_name(e)).end();
            false
        }
    };
    exit(ok)
}

fn exit(ok: bool) -> ! {
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    // Only reached if the debugger lets the program continue.
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    // No formatting here: it would pull core::fmt into the image.
    Out::new().str("END panic").end();
    exit(false)
}

#[exception]
unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
    Out::new().str("END hardfault").end();
    exit(false)
}

#[exception]
unsafe fn DefaultHandler(_irq: i16) {
    Out::new().str("END unexpected exception").end();
    exit(false)
}
