//! Links the image with cortex-m-rt's `link.x` and this crate's `memory.x`,
//! but only for a bare-metal target: on the host the crate is a stub.

fn main() {
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=tape/paper-sim2.tape");
    println!("cargo:rerun-if-changed=tape/fast-sim3.tape");
    println!("cargo:rerun-if-changed=tape/grid-10k.tape");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("none") {
        let dir = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
        println!("cargo:rustc-link-search={dir}");
        println!("cargo:rustc-link-arg-bins=--nmagic");
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
    }
}
