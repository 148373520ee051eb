//! RESULTS.md's MuJoCo section alone: `cargo run --release --features mujoco -p monitor
//! --example menagerie`.
fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    match monitor::study::results::mujoco_section(&dir) {
        Ok(md) => print!("{md}"),
        Err(e) => {
            eprintln!("menagerie: {e}");
            std::process::exit(1);
        }
    }
}
