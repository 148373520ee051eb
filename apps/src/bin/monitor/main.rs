//! The monitor process: the operator's tool. It observes and never controls.
//!
//! - `sim`: a scenario in lockstep (one process, deterministic);
//! - `attach`: join a running loop, live view, report;
//! - `run`: launch plant, controller and monitor as three processes for a scenario.

use apps::monitoring::attach::{attach_cmd, AttachCli};
use apps::monitoring::{bench, launch, offline};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use transport::deployment;

#[derive(Parser)]
#[command(
    name = "monitor",
    about = "Observe, simulate and launch the adaptive control loop (plant, controller, monitor over iceoryx2)"
)]
struct Cli {
    #[command(flatten)]
    domain: apps::DomainArgs,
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
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
        /// Also write recording.mcap (the four streams of every cycle and the settings
        /// changes, as a live run records them, timing fields 0), which `monitor replay`
        /// replays.
        #[arg(long)]
        record: bool,
        /// Also run the scenario from N starts 1 nrad away (q0 ± 1e-9 rad on one joint each)
        /// and print the spread of the worst joint's max |e|: how far the run's figure holds.
        #[arg(long, default_value_t = 0, value_name = "N")]
        starts: usize,
        /// Follow a live run of this scenario (its folder or recording.mcap): the controller
        /// sees and answers the samples it saw and answered, the plant misses the commands it
        /// missed, and the parameter and settings changes hold from the k they held from, so
        /// signals.csv is the live run's, misses included.
        #[arg(long, value_name = "RUN")]
        as_run: Option<PathBuf>,
    },
    /// Attach to a running plant and controller: live view, then a report.
    Attach(AttachCli),
    /// Replays a report folder's recording.mcap through the controller library and compares
    /// every recorded command bit for bit; exits 1 on any difference or an incomplete recording.
    Replay {
        /// A report folder (with recording.mcap) or the .mcap file itself.
        dir: PathBuf,
        /// Use this scenario instead of the one stored in the recording.
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
    /// Lockstep study: the paper's three scenarios × noise (none, hp30, w30) × controllers × seeds,
    /// written as a markdown table with figures (RESULTS.md).
    Results {
        /// Seeds per case.
        #[arg(long, default_value_t = 10)]
        seeds: u64,
        /// Where the table goes.
        #[arg(long, default_value = "RESULTS.md")]
        out: PathBuf,
        /// Where the figures go (linked from the table relative to it).
        #[arg(long, default_value = "docs/results")]
        figures: PathBuf,
        /// Folder with paper-{nominal,payload,initial-condition}-noisefree.toml.
        #[arg(long, default_value = "scenarios")]
        scenarios: PathBuf,
        /// Shorten every run to this many seconds (for quick checks).
        #[arg(long)]
        duration: Option<f64>,
    },
    /// The loop against the machine's floor, side by side in one run: transport ping-pong
    /// (iceoryx2 poll and event, Unix datagram), timer floor, and the full loop per wait mode.
    Bench {
        /// Cycles per measurement.
        #[arg(long, default_value_t = 5000)]
        cycles: u64,
        /// The scenario whose plant and controller the loop measurement runs.
        #[arg(long, default_value = "scenarios/paper-payload-hp30.toml")]
        scenario: PathBuf,
        /// Also write the tables to this markdown file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also write the figures as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Where a deployment's files live: its private root directory and shared-memory prefix.
    Paths {
        /// The deployment whose paths are printed.
        #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
        deployment: String,
        /// Also write the deployment's iceoryx2 config file now (its processes write it when
        /// they start), so a tunnel or the iox2 CLI can be pointed at it before the loop runs.
        #[arg(long)]
        write_config: bool,
        /// Instead: remove every deployment of this user whose nodes are all dead and whose
        /// directory has not changed for --idle-s (its files, shared memory, token and
        /// directory); live ones keep everything. `monitor run` does this for an hour's idleness
        /// when it starts.
        #[arg(long)]
        prune: bool,
        /// With --prune: how long a deployment must have been untouched, s.
        #[arg(long, default_value_t = 3600, requires = "prune")]
        idle_s: u64,
    },
    /// (internal) the echoing peer of `monitor bench`.
    #[command(hide = true)]
    BenchPeer {
        #[arg(long)]
        mode: String,
        #[arg(long, default_value = "bench")]
        deployment: String,
        #[arg(long)]
        sock: Option<PathBuf>,
        #[arg(long)]
        cycles: u64,
    },
    /// Write a ready scenario for a URDF arm: a multi-via reference inside its joint limits
    /// around a mid-range posture, starting where the reference starts, with its effort limits;
    /// `monitor run` on it then just works.
    Scenario(apps::monitoring::new_arm::ScenarioArgs),
    /// Launch plant, controller and monitor as three processes for a scenario, apply its
    /// timeline, and leave the report in DIR.
    Run {
        scenario: PathBuf,
        /// Output folder (default: runs/<scenario>-<time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write no PNG plots (the report, signals.csv and the recording are written).
        #[arg(long)]
        no_plots: bool,
        /// Also serve the streams live over the Foxglove WebSocket protocol on HOST:PORT
        /// (Foxglove, Lichtblick, PlotJuggler); the usual port is 127.0.0.1:8765. Default: off.
        #[arg(long, value_name = "HOST:PORT")]
        foxglove: Option<String>,
    },
}

fn main() {
    let cli = Cli::parse();
    apps::exit_with("monitor", cli.domain.apply().map(|_| 0).map_err(Into::into));
    let r = match cli.cmd {
        Cmd::Sim {
            scenario,
            out,
            no_plots,
            record,
            starts,
            as_run,
        } => offline::sim(&scenario, out, no_plots, record, starts, as_run.as_deref()).map(|_| 0),
        Cmd::Attach(a) => attach_cmd(a),
        Cmd::Scenario(a) => apps::monitoring::new_arm::scenario_cmd(&a).map(|_| 0),
        Cmd::Run {
            scenario,
            out,
            no_plots,
            foxglove,
        } => launch::launch(&scenario, out, no_plots, foxglove).map(|_| 0),
        Cmd::Paths {
            prune: true,
            idle_s,
            ..
        } => deployment::prune(std::time::Duration::from_secs(idle_s))
            .map(|p| {
                for n in &p.removed {
                    println!("removed {n}");
                }
                for n in &p.left {
                    println!("emptied {n} (something not ours is left in it)");
                }
                println!(
                    "pruned {} deployment(s) of {}; kept {} live, {} touched within {idle_s} s",
                    p.removed.len(),
                    deployment::home_path().display(),
                    p.live.len(),
                    p.recent.len()
                );
                0
            })
            .map_err(Into::into),
        Cmd::Paths {
            deployment,
            write_config,
            ..
        } => (if write_config {
            deployment::config(&deployment).map(|_| ())
        } else {
            Ok(())
        })
        .and_then(|_| deployment::prefix(&deployment))
        .map(|prefix| {
            println!("home {}", deployment::home_path().display());
            println!("root {}", deployment::root_path(&deployment));
            println!("prefix {prefix}");
            println!(
                "config {}",
                deployment::config_file_path(&deployment).display()
            );
            0
        })
        .map_err(Into::into),
        Cmd::Replay { dir, scenario } => offline::replay_cmd(&dir, scenario.as_deref()),
        Cmd::Results {
            seeds,
            out,
            figures,
            scenarios,
            duration,
        } => offline::results(seeds, &out, &figures, &scenarios, duration).map(|_| 0),
        Cmd::Bench {
            cycles,
            scenario,
            out,
            json,
        } => bench::bench_cmd(cycles, &scenario, out.as_deref(), json.as_deref()).map(|_| 0),
        Cmd::BenchPeer {
            mode,
            deployment,
            sock,
            cycles,
        } => bench::peer(&mode, &deployment, sock, cycles).map(|_| 0),
    };
    apps::exit_with("monitor", r);
}
