//! With the `mujoco` feature, the binaries and tests built here find libmujoco where they were
//! linked against it (MUJOCO_DYNAMIC_LINK_DIR, set by .cargo/config.toml): its directory goes
//! into their run path.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    if let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR") {
        let dir = std::fs::canonicalize(&dir).unwrap_or_else(|_| dir.into());
        // $ORIGIN first: a copy of the binaries with libmujoco beside them runs anywhere.
        println!("cargo::rustc-link-arg=-Wl,-rpath,$ORIGIN:{}", dir.display());
    }
}
