// Keep libtorch (and so libtorch_cuda on GPU machines) among the extension's needed libraries.
// No rpath: `lightzero_adapter/__init__.py` imports torch before `_native`, which loads the
// torch wheel's libtorch into the process, so one build serves every environment that has
// the same torch (the main one and the LightZero one).
fn main() {
    println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
    println!("cargo:rustc-link-arg=-ltorch");
}
