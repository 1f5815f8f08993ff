//! Compiles the one piece of C trocar-fmi needs: the FMI 2.0 logger, which
//! is variadic (`printf`-like) and so cannot be written in stable Rust.

fn main() {
    println!("cargo::rerun-if-changed=csrc/fmi2_logger.c");
    cc::Build::new()
        .file("csrc/fmi2_logger.c")
        .warnings(true)
        .compile("trocar_fmi2_logger");
}
