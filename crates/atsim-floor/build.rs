//! Compiles the reference C loop as `gcc -O2` would (the figure issue 11 quotes).

fn main() {
    println!("cargo:rerun-if-changed=c/floor_sldemo.c");
    println!("cargo:rerun-if-changed=c/shim.c");
    cc::Build::new()
        .file("c/shim.c")
        .opt_level(2)
        .debug(false)
        .warnings(false)
        .compile("floor_sldemo");
    println!("cargo:rustc-link-lib=m");
}
