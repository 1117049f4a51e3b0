//! With the `python` feature: lets binaries that embed Python find libpython and its
//! standard library.
//!
//! - the test binaries of this crate get an rpath to libpython's directory;
//! - dependents' build scripts get that directory as `DEP_TOLD_ENVS_PYTHON_LIB_DIR`
//!   (told-cli's build.rs adds it to the `told` binary's rpath);
//! - the crate gets, for the embedded interpreter (src/python.rs): the build-time
//!   interpreter as `TOLD_ENVS_BUILD_PYTHON` (the last place it looks for the told
//!   virtual environment), its `sys.base_prefix` as `TOLD_ENVS_PYTHON_HOME` and its
//!   version as `TOLD_ENVS_PYTHON_VERSION` (the home of the libpython it links).
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "python")]
    python();
}

#[cfg(feature = "python")]
fn python() {
    let config = pyo3_build_config::get();
    if let Some(dir) = config.lib_dir() {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
        println!("cargo:PYTHON_LIB_DIR={dir}");
    }
    println!("cargo:rustc-env=TOLD_ENVS_PYTHON_VERSION={}", config.version());
    if let Some(exe) = config.executable() {
        println!("cargo:rustc-env=TOLD_ENVS_BUILD_PYTHON={exe}");
        if let Ok(home) = config.run_python_script("import sys; print(sys.base_prefix)") {
            println!("cargo:rustc-env=TOLD_ENVS_PYTHON_HOME={}", home.trim());
        }
    }
}
