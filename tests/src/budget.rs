//! The MCU budgets of `firmware/mcu/README.md`, and the readers of the files
//! that measure them: `llvm-size -A`, `llvm-nm`, `llvm-objdump -d -C`, the
//! image's semihosting log and the `insn_probe` QEMU plugin's log.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// Flash: `.vector_table + .text + .rodata + .data`, bytes.
pub const FLASH_MAX_BYTES: u64 = 64 * 1024;
/// Static RAM: `.data + .bss + .uninit`, bytes.
pub const STATIC_RAM_MAX_BYTES: u64 = 16 * 1024;
/// Stack high-water mark, bytes.
pub const STACK_MAX_BYTES: u64 = 8 * 1024;
/// Instructions of one control step with 47 neighbours in the avoidance region.
pub const STEP47_MAX_INSNS: u64 = 10_000;

/// Section sizes from `llvm-size -A`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sections {
    /// Name → bytes.
    pub sizes: BTreeMap<String, u64>,
}

impl Sections {
    /// Parses `llvm-size -A` output.
    pub fn parse(text: &str) -> Self {
        let mut sizes = BTreeMap::new();
        for line in text.lines() {
            let mut f = line.split_whitespace();
            if let (Some(name), Some(size), Some(_addr)) = (f.next(), f.next(), f.next())
                && name.starts_with('.')
                && let Ok(size) = size.parse::<u64>()
            {
                sizes.insert(name.to_string(), size);
            }
        }
        Sections { sizes }
    }

    fn get(&self, name: &str) -> u64 {
        self.sizes.get(name).copied().unwrap_or(0)
    }

    /// What the product occupies in flash: vector table, code, constants and
    /// the initial values of `.data`. The `.tape` test data is not included.
    pub fn flash_bytes(&self) -> u64 {
        self.get(".vector_table") + self.get(".text") + self.get(".rodata") + self.get(".data")
    }

    /// Statically allocated RAM.
    pub fn static_ram_bytes(&self) -> u64 {
        self.get(".data") + self.get(".bss") + self.get(".uninit")
    }

    /// The recorded tape (test data in its own region).
    pub fn tape_bytes(&self) -> u64 {
        self.get(".tape")
    }
}

/// Symbols that exist only when something allocates on a heap.
pub const ALLOCATOR_SYMBOLS: [&str; 5] = [
    "__rust_alloc",
    "__rust_dealloc",
    "__rust_realloc",
    "__rg_alloc",
    "__rust_alloc_error_handler",
];

/// The allocator symbols present in an `llvm-nm` listing.
pub fn allocator_symbols(nm: &str) -> Vec<String> {
    nm.lines()
        .filter_map(|l| l.split_whitespace().last())
        .filter(|s| ALLOCATOR_SYMBOLS.iter().any(|a| s.starts_with(a)))
        .map(str::to_string)
        .collect()
}

/// The `K stack_used=… stack_region=…` line of the image's log.
pub fn stack_used(log: &str) -> Option<(u64, u64)> {
    let line = log.lines().find(|l| l.starts_with("K "))?;
    let field = |key: &str| {
        line.split_whitespace()
            .find_map(|f| f.strip_prefix(key))
            .and_then(|v| v.parse::<u64>().ok())
    };
    Some((field("stack_used=")?, field("stack_region=")?))
}

/// Instruction counts of one probe label.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Counts {
    /// Samples, in order.
    pub samples: Vec<u64>,
}

impl Counts {
    /// Smallest sample.
    pub fn min(&self) -> u64 {
        self.samples.iter().copied().min().unwrap_or(0)
    }
    /// Largest sample.
    pub fn max(&self) -> u64 {
        self.samples.iter().copied().max().unwrap_or(0)
    }
    /// Mean.
    pub fn mean(&self) -> f64 {
        self.samples.iter().sum::<u64>() as f64 / self.samples.len().max(1) as f64
    }
    /// The p-th percentile (nearest rank), 0 < p ≤ 100.
    pub fn percentile(&self, p: f64) -> u64 {
        let mut s = self.samples.clone();
        s.sort_unstable();
        let rank = ((p / 100.0) * s.len() as f64).ceil() as usize;
        s.get(rank.saturating_sub(1)).copied().unwrap_or(0)
    }
}

/// The plugin's `probe LABEL N` lines, by label, with the probes' own
/// overhead (the smallest `empty` sample) subtracted.
pub fn probe_counts(plugin_log: &str) -> (BTreeMap<String, Counts>, u64) {
    let mut raw: BTreeMap<String, Counts> = BTreeMap::new();
    for line in plugin_log.lines() {
        let mut f = line.split_whitespace();
        if let (Some("probe"), Some(label), Some(n)) = (f.next(), f.next(), f.next())
            && let Ok(n) = n.parse::<u64>()
        {
            raw.entry(label.to_string()).or_default().samples.push(n);
        }
    }
    let overhead = raw.get("empty").map_or(0, Counts::min);
    for c in raw.values_mut() {
        for s in &mut c.samples {
            *s = s.saturating_sub(overhead);
        }
    }
    (raw, overhead)
}

/// One function of a disassembly and the symbols its branches reach.
#[derive(Debug, Clone, Default)]
struct Function {
    /// Branch targets outside the function, one entry per branch instruction.
    calls: Vec<String>,
}

/// Is this demangled symbol one of core's panic entry points?
pub fn is_panic_entry(name: &str) -> bool {
    name.ends_with("rust_begin_unwind")
        || name.starts_with("core::panicking::")
        || name.starts_with("core::option::unwrap_failed")
        || name.starts_with("core::option::expect_failed")
        || name.starts_with("core::result::unwrap_failed")
        || name.starts_with("core::slice::index::slice_")
        || name.starts_with("core::str::slice_error_fail")
        || name.starts_with("core::cell::panic_already")
        || name.contains("::len_mismatch_fail")
        || name.contains("::slice_index_fail")
}

/// Strips the `::h0123456789abcdef` hash and `+0x…` offset of a symbol.
fn base_symbol(s: &str) -> &str {
    let s = s.split('+').next().unwrap_or(s);
    match s.rfind("::h") {
        Some(i) if s.len() - i == 19 => &s[..i],
        _ => s,
    }
}

fn parse_functions(objdump: &str) -> BTreeMap<String, Function> {
    let mut funcs: BTreeMap<String, Function> = BTreeMap::new();
    let mut current: Option<String> = None;
    for line in objdump.lines() {
        // `00001234 <name>:` opens a function.
        if let Some(rest) = line.split_once(" <").map(|(_, r)| r)
            && line.ends_with(">:")
            && !line.starts_with(' ')
        {
            let name = base_symbol(rest.trim_end_matches(">:")).to_string();
            funcs.entry(name.clone()).or_default();
            current = Some(name);
            continue;
        }
        let Some(cur) = current.clone() else { continue };
        // `    1234: f000 f8a1    \tbl\t0x5678 <target+0x4> @ imm = #0x142`
        let mut cols = line.split('\t').map(str::trim);
        let (Some(addr_bytes), Some(mnemonic)) = (cols.next(), cols.next()) else {
            continue;
        };
        if !addr_bytes.contains(':') {
            continue;
        }
        let is_branch = (mnemonic.starts_with('b')
            && !matches!(mnemonic, "bic" | "bics" | "bfi" | "bfc" | "bkpt" | "bx")
            && !mnemonic.starts_with("bic")
            && !mnemonic.starts_with("bx"))
            || mnemonic.starts_with("cbz")
            || mnemonic.starts_with("cbnz");
        if !is_branch {
            continue;
        }
        let operands = cols.collect::<Vec<_>>().join(" ");
        if let Some(target) = operands
            .split_once('<')
            .and_then(|(_, t)| t.split_once('>'))
            .map(|(t, _)| t)
        {
            let target = base_symbol(target);
            if target != cur
                && let Some(f) = funcs.get_mut(&cur)
            {
                f.calls.push(target.to_string());
            }
        }
    }
    funcs
}

/// Panic call sites of a disassembly (`llvm-objdump -d -C`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PanicSites {
    /// Branches to a panic entry point anywhere in the image (from functions
    /// that are not themselves panic machinery).
    pub total: usize,
    /// Functions reachable from the root, the root included.
    pub reachable_functions: usize,
    /// Their names (hash stripped), sorted.
    pub reachable_names: Vec<String>,
    /// Branches to a panic entry point in functions reachable from the root:
    /// (function, panic entry).
    pub reachable: Vec<(String, String)>,
    /// Whether the root symbol was found.
    pub root_found: bool,
}

/// Counts panic call sites, and those reachable from `root` through direct
/// branches (indirect calls cannot be followed; the control step has none).
pub fn panic_sites(objdump: &str, root: &str) -> PanicSites {
    let funcs = parse_functions(objdump);
    let mut out = PanicSites {
        root_found: funcs.contains_key(root),
        ..PanicSites::default()
    };
    for (name, f) in &funcs {
        if !is_panic_entry(name) {
            out.total += f.calls.iter().filter(|c| is_panic_entry(c)).count();
        }
    }
    let mut seen = BTreeSet::new();
    let mut queue = VecDeque::from([root.to_string()]);
    while let Some(name) = queue.pop_front() {
        if is_panic_entry(&name) || !seen.insert(name.clone()) {
            continue;
        }
        let Some(f) = funcs.get(&name) else { continue };
        for c in &f.calls {
            if is_panic_entry(c) {
                out.reachable.push((name.clone(), c.clone()));
            } else {
                queue.push_back(c.clone());
            }
        }
    }
    out.reachable_functions = seen.len();
    out.reachable_names = seen.into_iter().collect();
    out
}

/// The first function of `names` whose name starts with `prefix`: how the
/// report shows that a tracking law's code is in the step's call graph.
pub fn first_with_prefix<'a>(names: &'a [String], prefix: &str) -> Option<&'a str> {
    names.iter().map(String::as_str).find(|n| n.starts_with(prefix))
}

/// Largest relative error of `f` against `reference` over `xs`, skipping
/// points where the reference is zero or subnormal in f32.
pub fn max_relative_error(
    xs: impl Iterator<Item = f32>,
    f: impl Fn(f32) -> f32,
    reference: impl Fn(f64) -> f64,
) -> (f64, f32) {
    let mut worst = (0.0f64, 0.0f32);
    for x in xs {
        let exact = reference(x as f64);
        if exact.abs() < f32::MIN_POSITIVE as f64 {
            continue;
        }
        let rel = ((f(x) as f64 - exact) / exact).abs();
        if rel > worst.0 || rel.is_nan() {
            worst = (rel, x);
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    // The shape of `llvm-objdump -d -C` output for Thumb code.
    const OBJDUMP: &str = "\
00000100 <mcu_control_step>:
     100: f000 f8a1    \tbl\t0x200 <firmware::controller::Controller::step::h0123456789abcdef> @ imm = #0x142
     104: 4770         \tbx\tlr

00000200 <firmware::controller::Controller::step::h0123456789abcdef>:
     200: f000 f8a1    \tbl\t0x300 <libm::math::expf::expf::h0123456789abcdef> @ imm = #0x100
     204: f200 8000    \tbhi.w\t0x400 <core::panicking::panic_bounds_check::h0123456789abcdef> @ imm = #0x1f8
     208: f000 b800    \tb.w\t0x200 <firmware::controller::Controller::step::h0123456789abcdef+0x8> @ imm = #-0x8
     20c: ea20 0001    \tbic.w\tr0, r0, r1

00000300 <libm::math::expf::expf::h0123456789abcdef>:
     300: 4770         \tbx\tlr

00000380 <protocol::swap::Swap::handle::h0123456789abcdef>:
     380: f000 f8a1    \tbl\t0x400 <core::panicking::panic_bounds_check::h0123456789abcdef> @ imm = #0x7c
     384: f000 f8a1    \tbl\t0x500 <core::option::unwrap_failed::h0123456789abcdef> @ imm = #0xf8

00000400 <core::panicking::panic_bounds_check::h0123456789abcdef>:
     400: f000 f8a1    \tbl\t0x600 <core::panicking::panic_fmt::h0123456789abcdef> @ imm = #0x1fc
";

    #[test]
    fn test_panic_sites_counts_all_and_reachable() {
        let p = panic_sites(OBJDUMP, "mcu_control_step");
        assert!(p.root_found);
        assert_eq!(p.total, 3);
        assert_eq!(p.reachable_functions, 3);
        assert_eq!(
            p.reachable_names,
            [
                "firmware::controller::Controller::step",
                "libm::math::expf::expf",
                "mcu_control_step"
            ]
        );
        assert_eq!(
            first_with_prefix(&p.reachable_names, "libm::"),
            Some("libm::math::expf::expf")
        );
        // Swap::handle has panic sites but is not reachable from the step.
        assert_eq!(first_with_prefix(&p.reachable_names, "protocol::"), None);
        assert_eq!(
            p.reachable,
            vec![(
                "firmware::controller::Controller::step".to_string(),
                "core::panicking::panic_bounds_check".to_string()
            )]
        );
        assert!(!panic_sites(OBJDUMP, "nope").root_found);
    }

    #[test]
    fn test_sections_and_logs_parse() {
        let s = Sections::parse(
            "x  :\nsection size addr\n.vector_table 1024 0\n.text 50000 1024\n.rodata 2000 51024\n.tape 9 1048576\n.data 4 536870912\n.bss 8 536870916\n.debug_info 99 0\nTotal 1\n",
        );
        assert_eq!((s.flash_bytes(), s.static_ram_bytes(), s.tape_bytes()), (53028, 12, 9));
        assert_eq!(
            stack_used("I x\nK stack_used=6344 stack_region=65532\n"),
            Some((6344, 65532))
        );
        let (c, overhead) = probe_counts("probe empty 8\nprobe step 108\nprobe step 208\ntotal 9 samples 3\n");
        assert_eq!(overhead, 8);
        assert_eq!((c["step"].min(), c["step"].max(), c["step"].mean()), (100, 200, 150.0));
        assert_eq!(c["step"].percentile(50.0), 100);
        assert_eq!(
            allocator_symbols("00000001 T __rust_alloc\n00000002 T main\n"),
            ["__rust_alloc"]
        );
    }
}
