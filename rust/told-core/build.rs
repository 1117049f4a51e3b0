// Link libtorch so that test binaries run without LD_LIBRARY_PATH and keep libtorch_cuda.
// Also record the git revision the crate is built from (`TOLD_BUILD_REVISION`), so that a run
// names the code that made it wherever the binary runs.
use std::process::Command;

fn git(dir: &str, args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).current_dir(dir).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
    println!("cargo:rustc-link-arg=-ltorch");

    let here = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
    let rev = match git(&here, &["rev-parse", "HEAD"]) {
        Some(rev) if !rev.is_empty() => {
            let dirty = git(&here, &["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            if dirty { format!("{rev}-dirty") } else { rev }
        }
        _ => "unknown".into(),
    };
    println!("cargo:rustc-env=TOLD_BUILD_REVISION={rev}");
    // Again when HEAD moves, the index changes, or a source of the workspace changes (dirty).
    if let (Some(git_dir), Some(common)) = (git(&here, &["rev-parse", "--absolute-git-dir"]), git(&here, &["rev-parse", "--path-format=absolute", "--git-common-dir"])) {
        for p in [format!("{git_dir}/HEAD"), format!("{git_dir}/index"), format!("{common}/refs/heads"), format!("{common}/packed-refs")] {
            println!("cargo:rerun-if-changed={p}");
        }
    }
    for p in ["src", "../told-cli/src", "../told-envs/src", "../told-py/src", "build.rs"] {
        println!("cargo:rerun-if-changed={p}");
    }
}
