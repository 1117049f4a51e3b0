// Link libtorch so that test binaries run without LD_LIBRARY_PATH and keep libtorch_cuda.
// With told-envs' Python backend, also find libpython at run time (the embedded interpreter).
fn main() {
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    // Set by told-envs' build.rs (its `links = "told_envs"` metadata) when built with `python`.
    if let Ok(dir) = std::env::var("DEP_TOLD_ENVS_PYTHON_LIB_DIR") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
    println!("cargo:rustc-link-arg=-ltorch");
}
