//! The monitor process: the operator's tool. `sim` runs a scenario in lockstep.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use monitor::{lockstep, metrics, scenario, signals};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "monitor",
    about = "Observe, simulate and launch the adaptive control loop"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario in lockstep (plant + controller libraries in one process, deterministic).
    Sim {
        scenario: PathBuf,
        /// Output folder (default: runs/<scenario>-sim).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Sim { scenario, out } => sim(&scenario, out),
    };
    if let Err(e) = r {
        eprintln!("monitor: error: {e:#}");
        std::process::exit(1);
    }
}

fn sim(path: &PathBuf, out: Option<PathBuf>) -> Result<()> {
    let p = scenario::prepare(path)?;
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-sim", p.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let t0 = std::time::Instant::now();
    let run = lockstep::run(&p);
    let wall = t0.elapsed().as_secs_f64();
    let f = std::fs::File::create(out.join("signals.csv")).context("signals.csv")?;
    let mut w = std::io::BufWriter::new(f);
    signals::write_csv(&mut w, &run.rows)?;
    let ks: Vec<u64> = run.changes.iter().map(|c| c.0).collect();
    let s = metrics::tracking(&run.rows, p.file.judge_after_s, &ks, 0.004);
    println!(
        "scenario {} ({} cycles, {:.0}x real time)",
        p.name,
        run.cycles,
        run.cycles as f64 * 1e-3 / wall
    );
    println!(
        "tracking after t = {} s: max |e| = {:.5} / {:.5} rad, RMS = {:.6} / {:.6} rad (joint 1 / 2){}",
        s.judge_after_s,
        s.overall.max[0],
        s.overall.max[1],
        s.overall.rms[0],
        s.overall.rms[1],
        if s.diverged { "  DIVERGED" } else { "" }
    );
    println!(
        "M̄ relative error: RMS {:.3}, max {:.3}; N̄ error RMS {:.3} / {:.3} Nm",
        s.m_rel_err_rms, s.m_rel_err_max, s.n_err_rms[0], s.n_err_rms[1]
    );
    for c in &s.changes {
        println!(
            "change at t = {:.3} s: M11 jump {:+.2}, M̄11 50 % in {}, 90 % in {}, settled (|e| < {} rad) after {}",
            c.t_s,
            c.m11_jump,
            fmt_opt(c.m11_t50_s),
            fmt_opt(c.m11_t90_s),
            s.settle_tol_rad,
            fmt_opt(c.settle_s)
        );
    }
    println!("wrote {}", out.join("signals.csv").display());
    Ok(())
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3} s"))
        .unwrap_or_else(|| "never".into())
}
