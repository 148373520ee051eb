//! The switch sweep of RESULTS.md on its own: every arm × ordered pair of schemes in lockstep.
//!
//! cargo run --release -p monitor --example switches [-- SCENARIO_DIR]
fn main() {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "scenarios".to_string());
    let t = std::time::Instant::now();
    match monitor::study::results::switch_section(std::path::Path::new(&dir)) {
        Ok(md) => print!("{md}"),
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
    eprintln!("{:.1} s", t.elapsed().as_secs_f64());
}
