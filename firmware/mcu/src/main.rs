//! The robot agent on a Cortex-M4F: the image run under QEMU (`mps2-an386`).
//!
//! Built for `thumbv7em-none-eabihf`, this is a bare-metal image that replays
//! the tapes embedded in it (one robot of paper-sim2 on eq. (16), one of
//! fast-sim3 on the VFO law, recorded on the host, see `firmware::replay`)
//! through the real [`firmware::agent::Robot`], reports every output over
//! semihosting, checks their digests against the host's and exits 0 only if
//! they agree. With each tape's agent it then times one controller step with
//! 47 neighbours in the avoidance region, and it reports how deep the stack
//! went.
//! The README next to this file says how to run it and what each figure means.
//!
//! Built for any other target, the crate is a stub that says so: that keeps
//! `cargo build --workspace` and `cargo clippy --workspace` working on the host.
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
mod image;

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "firmware-mcu is a Cortex-M4F image: build it with \
         `cargo build -p firmware-mcu --target thumbv7em-none-eabihf --release` \
         and run firmware/mcu/check.sh (see firmware/mcu/README.md)"
    );
    std::process::exit(2);
}
