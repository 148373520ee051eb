//! Compiles `proto/ramp.proto` (the recording's and the live view's schema) with protox, a
//! protobuf compiler in Rust, so no `protoc` is needed: the Rust types by prost-build, and the
//! encoded `FileDescriptorSet` that MCAP and the Foxglove protocol carry as the schema.

//!
//! With the `mujoco` feature it also puts libmujoco's directory into the run path of what is
//! linked here, as dynamics/build.rs does for the other crates.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto/ramp.proto");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_some() {
        if let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR") {
            let dir = std::fs::canonicalize(&dir).unwrap_or_else(|_| dir.into());
            // $ORIGIN first: a copy of the binaries with libmujoco beside them runs anywhere.
            println!("cargo::rustc-link-arg=-Wl,-rpath,$ORIGIN:{}", dir.display());
        }
    }
    let fds = protox::Compiler::new(["proto"])?
        .include_imports(true)
        .include_source_info(false)
        .open_file("ramp.proto")?
        .file_descriptor_set();
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("ramp.fds"), prost::Message::encode_to_vec(&fds))?;
    prost_build::Config::new().compile_fds(fds)?;
    Ok(())
}
