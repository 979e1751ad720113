//! Host side of `firmware/mcu/check.sh`: compares the image's outputs with the
//! host's, and measures and enforces the MCU budgets.
//!
//! ```text
//! mcu compare QEMU_LOG [--approx]      host replay vs target outputs, every tape of mcu::TAPES
//! mcu budgets --size F --nm F --objdump F --log F --plugin F
//! mcu panics OBJDUMP ROOT              panic call sites, all and reachable from ROOT
//! mcu maths LIBM_PLUGIN MICROMATH_PLUGIN
//! ```
//!
//! Exit status: 0 pass, 1 a budget is exceeded, 2 bad usage or unreadable
//! input, 3 the target's outputs differ from the host's.

use firmware::Law;
use firmware::replay::Tape;
use std::collections::BTreeMap;
use std::process::ExitCode;
use swarm_tests::budget::{self, Counts, Sections};
use swarm_tests::mcu;

const EXIT_BUDGET: u8 = 1;
const EXIT_USAGE: u8 = 2;
const EXIT_MISMATCH: u8 = 3;

/// A function of each tracking law, by name prefix, that the panic analysis
/// must find reachable from `mcu_control_step`.
const LAW_CODE: [(&str, &str); 2] = [("eq. (16)", "firmware::tracking::control"), ("VFO", "firmware::vfo::")];

/// The probe labels the 10 000-instruction budget applies to: 47 neighbours
/// spread over the regular APF branch, and all inside r + margin, each with
/// eq. (16) and with the VFO law.
const STEP47_BUDGETED: [&str; 4] = ["step47_spread", "step47_inner", "step47_spread_vfo", "step47_inner_vfo"];

fn read(path: &str) -> Result<String, ExitCode> {
    std::fs::read_to_string(path).map_err(|e| {
        eprintln!("mcu: cannot read {path}: {e}");
        ExitCode::from(EXIT_USAGE)
    })
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("compare") => compare(&args[1..]),
        Some("budgets") => budgets(&args[1..]),
        Some("panics") => panics(&args[1..]),
        Some("maths") => maths(&args[1..]),
        _ => {
            eprintln!("usage: mcu compare|budgets|panics|maths ... (see the source's doc comment)");
            Err(ExitCode::from(EXIT_USAGE))
        }
    };
    result.unwrap_or_else(|code| code)
}

fn compare(args: &[String]) -> Result<ExitCode, ExitCode> {
    let Some(log_path) = args.first() else {
        eprintln!("usage: mcu compare QEMU_LOG [--approx]");
        return Err(ExitCode::from(EXIT_USAGE));
    };
    let approx = args.iter().any(|a| a == "--approx");
    let log = read(log_path)?;
    let mut targets = mcu::parse_target_log(&log).map_err(|e| {
        eprintln!("mcu: {log_path}: {e}");
        ExitCode::from(EXIT_USAGE)
    })?;
    let mut all_identical = true;
    for spec in &mcu::TAPES {
        let tape_path = spec.path();
        let tape = std::fs::read(&tape_path).map_err(|e| {
            eprintln!("mcu: cannot read {}: {e}", tape_path.display());
            ExitCode::from(EXIT_USAGE)
        })?;
        let (host, summary) = mcu::host_replay(&tape).map_err(|e| {
            eprintln!("mcu: host replay of {} failed: {e}", tape_path.display());
            ExitCode::from(EXIT_USAGE)
        })?;
        let name = spec.scenario;
        let facts = mcu::tape_facts(&tape).unwrap_or_default();
        let law = Tape::parse(&tape)
            .map(|t| law_name(&t.header.params.law))
            .unwrap_or("?");
        println!(
            "tape {name}: robot {} of {name} ({law} law), {:.2} s, {} events, {} control steps, \
             {} frames received, {:.2} neighbours in the avoidance region per step on average (max {})",
            spec.robot,
            facts.seconds,
            facts.events,
            facts.control_steps,
            facts.frames_in,
            facts.mean_in_region,
            facts.max_in_region
        );
        let Some(target) = targets.remove(name) else {
            all_identical = false;
            println!("{name}: host vs target: the target log has no `R tape={name}` replay: MISSING");
            continue;
        };
        let c = mcu::compare(&host, &target);
        println!(
            "{name}: host vs target: {} vs {} output records, {} differ ({} of them protocol records); \
             {} control steps compared",
            c.host_records, c.target_records, c.differing_records, c.differing_protocol_records, c.control_steps
        );
        println!(
            "{name}: host vs target: largest wheel-speed difference {:e} rad/s ({} ulp); host digest {:#018x}",
            c.max_abs_diff_radps, c.max_ulps, summary.digest
        );
        if let Some(d) = &c.first_difference {
            println!("{name}: host vs target: first difference: {d}");
        }
        if c.identical() {
            println!("{name}: host vs target: bit-identical");
        } else {
            all_identical = false;
            println!("{name}: host vs target: differ");
        }
    }
    for name in targets.keys() {
        all_identical = false;
        println!("{name}: the target replayed a tape the host does not know: UNEXPECTED");
    }
    if all_identical {
        println!("host vs target: all {} tapes bit-identical", mcu::TAPES.len());
        Ok(ExitCode::SUCCESS)
    } else if approx {
        println!("host vs target: differ (expected for this build: --approx)");
        Ok(ExitCode::SUCCESS)
    } else {
        println!("host vs target: MISMATCH");
        Ok(ExitCode::from(EXIT_MISMATCH))
    }
}

fn law_name(law: &Law) -> &'static str {
    match law {
        Law::Paper => "eq. (16)",
        Law::Vfo(_) => "VFO",
    }
}

/// `--key value` pairs.
fn options(args: &[String]) -> BTreeMap<String, String> {
    args.chunks(2)
        .filter_map(|p| match p {
            [k, v] => Some((k.trim_start_matches("--").to_string(), v.clone())),
            _ => None,
        })
        .collect()
}

fn need<'a>(opts: &'a BTreeMap<String, String>, key: &str) -> Result<&'a str, ExitCode> {
    opts.get(key).map(String::as_str).ok_or_else(|| {
        eprintln!("mcu budgets: missing --{key}");
        ExitCode::from(EXIT_USAGE)
    })
}

fn verdict(ok: bool) -> &'static str {
    if ok { "ok" } else { "OVER BUDGET" }
}

/// The verdict on `used` against the budget `max`; clears `ok` if over it.
fn within(ok: &mut bool, used: u64, max: u64) -> &'static str {
    let fits = used <= max;
    *ok &= fits;
    verdict(fits)
}

fn kib(bytes: u64) -> f64 {
    bytes as f64 / 1024.0
}

fn print_counts(label: &str, c: &Counts) {
    println!(
        "  {label:<22} n={:<4} min={:<6} mean={:<8.1} p99={:<6} max={}",
        c.samples.len(),
        c.min(),
        c.mean(),
        c.percentile(99.0),
        c.max()
    );
}

fn budgets(args: &[String]) -> Result<ExitCode, ExitCode> {
    let opts = options(args);
    let sections = Sections::parse(&read(need(&opts, "size")?)?);
    let nm = read(need(&opts, "nm")?)?;
    let objdump = read(need(&opts, "objdump")?)?;
    let log = read(need(&opts, "log")?)?;
    let plugin = read(need(&opts, "plugin")?)?;
    let mut ok = true;

    let flash = sections.flash_bytes();
    println!(
        "flash (.vector_table+.text+.rodata+.data): {flash} B = {:.1} KiB of {} KiB: {}",
        kib(flash),
        budget::FLASH_MAX_BYTES / 1024,
        within(&mut ok, flash, budget::FLASH_MAX_BYTES)
    );
    println!(
        "  (.text {} B, .rodata {} B; the recorded tape, test data in its own region: {} B)",
        sections.sizes.get(".text").unwrap_or(&0),
        sections.sizes.get(".rodata").unwrap_or(&0),
        sections.tape_bytes()
    );
    let ram = sections.static_ram_bytes();
    println!(
        "static RAM (.data+.bss+.uninit): {ram} B of {} KiB: {}",
        budget::STATIC_RAM_MAX_BYTES / 1024,
        within(&mut ok, ram, budget::STATIC_RAM_MAX_BYTES)
    );
    let alloc = budget::allocator_symbols(&nm);
    ok &= alloc.is_empty();
    println!(
        "heap: {} (allocator symbols in the ELF: {:?})",
        if alloc.is_empty() { "none" } else { "PRESENT" },
        alloc
    );
    match budget::stack_used(&log) {
        Some((used, region)) => {
            println!(
                "stack high-water (painted {region} B, scanned after the run): {used} B of {} KiB: {}",
                budget::STACK_MAX_BYTES / 1024,
                within(&mut ok, used, budget::STACK_MAX_BYTES)
            );
        }
        None => {
            ok = false;
            println!("stack high-water: no `K stack_used=` line in the log: FAIL");
        }
    }

    let (counts, overhead) = budget::probe_counts(&plugin);
    println!("instructions per probe region (QEMU TCG plugin, exact; probe overhead of {overhead} subtracted):");
    for (label, c) in &counts {
        if label != "empty" {
            print_counts(label, c);
        }
    }
    // The budget holds for both tracking laws: the image benchmarks each
    // layout once with each tape's parameters (`_vfo`: the VFO tape's).
    for label in STEP47_BUDGETED {
        match counts.get(label) {
            Some(c) if !c.samples.is_empty() => {
                println!(
                    "control step, 47 neighbours in the avoidance region ({label}): max {} instructions of {}: {}",
                    c.max(),
                    budget::STEP47_MAX_INSNS,
                    within(&mut ok, c.max(), budget::STEP47_MAX_INSNS)
                );
            }
            _ => {
                ok = false;
                println!("control step ({label}): no samples in the plugin log: FAIL");
            }
        }
    }
    for label in ["step47_coincident", "step47_coincident_vfo"] {
        if let Some(c) = counts.get(label) {
            println!(
                "control step, 47 neighbours on top of the robot ({label}, degenerate, not budgeted): max {} instructions",
                c.max()
            );
        }
    }
    for (label, tapes) in [
        ("replay_step", "paper-sim2 and grid-10k"),
        ("replay_step_vfo", "fast-sim3"),
    ] {
        if let Some(c) = counts.get(label) {
            println!(
                "control step, {tapes} scenario mix ({label}, the tapes' {} steps): mean {:.1}, p99 {}, max {} instructions",
                c.samples.len(),
                c.mean(),
                c.percentile(99.0),
                c.max()
            );
        }
    }

    let p = budget::panic_sites(&objdump, "mcu_control_step");
    let panics_ok = p.root_found && p.reachable.is_empty();
    ok &= panics_ok;
    println!(
        "panic call sites: {} in the image; {} reachable from the step function \
         (mcu_control_step, {} functions reachable{}): {}",
        p.total,
        p.reachable.len(),
        p.reachable_functions,
        if p.root_found { "" } else { ", ROOT NOT FOUND" },
        if panics_ok { "ok" } else { "FAIL" }
    );
    for (f, target) in &p.reachable {
        println!("  {f} -> {target}");
    }
    // The law is chosen at run time (`ControlParams::law`), so both laws'
    // code must be in the step's call graph, or the panic check above would
    // not cover it. If a change of inlining folds a law's functions into
    // their caller, this fails and LAW_CODE needs another of its functions.
    for (law, prefix) in LAW_CODE {
        let found = budget::first_with_prefix(&p.reachable_names, prefix);
        ok &= found.is_some();
        println!(
            "  the {law} law in the step's call graph: {}",
            found.map_or_else(|| format!("no {prefix}* function: FAIL"), |f| format!("{f}: ok"))
        );
    }
    println!("budgets: {}", if ok { "all met" } else { "EXCEEDED" });
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_BUDGET)
    })
}

fn panics(args: &[String]) -> Result<ExitCode, ExitCode> {
    let (Some(path), Some(root)) = (args.first(), args.get(1)) else {
        eprintln!("usage: mcu panics OBJDUMP ROOT");
        return Err(ExitCode::from(EXIT_USAGE));
    };
    let p = budget::panic_sites(&read(path)?, root);
    println!(
        "panic call sites: {} in the image; {} reachable from {root} ({} functions reachable, root {})",
        p.total,
        p.reachable.len(),
        p.reachable_functions,
        if p.root_found { "found" } else { "NOT FOUND" }
    );
    for (f, target) in &p.reachable {
        println!("  {f} -> {target}");
    }
    Ok(ExitCode::SUCCESS)
}

/// libm against micromath: accuracy here on the host (the functions are the
/// same Rust code on both sides), instruction counts from the two images.
fn maths(args: &[String]) -> Result<ExitCode, ExitCode> {
    let (Some(libm_log), Some(micro_log)) = (args.first(), args.get(1)) else {
        eprintln!("usage: mcu maths LIBM_PLUGIN_LOG MICROMATH_PLUGIN_LOG");
        return Err(ExitCode::from(EXIT_USAGE));
    };
    // eq. (3)'s exponent z = (l − r)/(l − R) over l ∈ [r + margin, R): from
    // −0.0112 down to −∞; below −87.3, e^z is subnormal in f32 and the
    // relative error is meaningless, so the range is [−87.3, −0.0112].
    let n = 2_000_000;
    let zs = || (0..=n).map(move |k| -0.011_235_955 - (87.3 - 0.011_235_955) * k as f32 / n as f32);
    let (libm_exp, libm_at) = budget::max_relative_error(zs(), libm::expf, f64::exp);
    let (micro_exp, micro_at) = budget::max_relative_error(zs(), micromath::F32Ext::exp, f64::exp);
    // eq. (8)'s distances l = sqrt(l²) for l ∈ (0, R).
    let ls = || (1..=n).map(move |k| 1.44f32 * k as f32 / n as f32);
    let (libm_sqrt, _) = budget::max_relative_error(ls(), libm::sqrtf, f64::sqrt);
    let (micro_sqrt, micro_sqrt_at) = budget::max_relative_error(ls(), micromath::F32Ext::sqrt, f64::sqrt);
    println!("maths: largest relative error over the range used ({n} points each):");
    println!(
        "  exp,  z in [-87.3, -0.0112]: libm {libm_exp:.3e} (at z = {libm_at}), micromath {micro_exp:.3e} (at z = {micro_at})"
    );
    println!(
        "  sqrt, l^2 in (0, 1.44]:     libm {libm_sqrt:.3e} (correctly rounded; VSQRT on the MCU), micromath {micro_sqrt:.3e} (at {micro_sqrt_at})"
    );
    let (a, _) = budget::probe_counts(&read(libm_log)?);
    let (b, _) = budget::probe_counts(&read(micro_log)?);
    println!("maths: instructions on the Cortex-M4F (QEMU plugin), libm build vs micromath build:");
    for label in [
        "exp",
        "sqrt",
        "step47_spread",
        "step47_inner",
        "step47_spread_vfo",
        "step47_inner_vfo",
        "replay_step",
        "replay_step_vfo",
    ] {
        if let (Some(x), Some(y)) = (a.get(label), b.get(label)) {
            println!(
                "  {label:<18} libm mean {:>8.1} max {:>6}   micromath mean {:>8.1} max {:>6}",
                x.mean(),
                x.max(),
                y.mean(),
                y.max()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
