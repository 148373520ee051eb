//! Compiles `proto/ramp.proto` (the recording's and the live view's schema) with protox, a
//! protobuf compiler in Rust, so no `protoc` is needed: the Rust types by prost-build, and the
//! encoded `FileDescriptorSet` that MCAP and the Foxglove protocol carry as the schema.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto/ramp.proto");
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
