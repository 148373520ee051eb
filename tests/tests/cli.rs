//! What a user meets at the command line before any loop runs: every command's help, and the
//! clear error (or exit status) of a request that cannot be served: an unwritable `--out`, a
//! missing or corrupt recording, a plant that is not there, an attach that finds no plant.

use e2e::*;
use std::process::Command;
use std::time::Duration;

const SECS: fn(u64) -> Duration = Duration::from_secs;

/// The subcommands a `--help` lists under "Commands:" (clap's own `help` left out).
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(String::from)
        .collect()
}

fn help(args: &[&str]) -> String {
    let o = run(
        "--help",
        Command::new(bin(args[0])).args(&args[1..]).arg("--help"),
        SECS(20),
    );
    assert!(o.status.success(), "{args:?} --help: {:?}", o.status);
    String::from_utf8(o.stdout).unwrap()
}

/// Every command of the three binaries has help, and every option in it says what it does.
#[test]
fn every_command_has_help_and_every_option_a_description() {
    let mut seen = 0;
    for exe in ["plant", "controller", "monitor"] {
        let top = help(&[exe]);
        let subs = subcommands(&top);
        assert!(subs.len() >= 2, "{exe}: {subs:?}\n{top}");
        for sub in subs {
            let text = help(&[exe, &sub]);
            assert!(text.contains("Usage:"), "{exe} {sub}: {text}");
            // An option line is "  -x, --name <V>  what it does", or the flags alone with the
            // description on the next, more indented line (clap's layout for long texts); one
            // with neither has no description.
            let opts: Vec<&str> = text
                .lines()
                .skip_while(|l| !l.starts_with("Options:"))
                .skip(1)
                .take_while(|l| l.is_empty() || l.starts_with(' '))
                .filter(|l| !l.trim().is_empty())
                .collect();
            for (i, l) in opts.iter().enumerate() {
                let t = l.trim_start();
                if !t.starts_with('-') {
                    continue; // a description line
                }
                // clap's own "[default: …]" and "[possible values: …]" describe nothing.
                let t = t.split(" [").next().unwrap_or(t);
                let inline = t.split_whitespace().any(|w| {
                    !w.starts_with('-')
                        && !w.starts_with('<')
                        && !w.starts_with('[')
                        && !w.ends_with(',')
                        && w.chars().any(|c| c.is_alphabetic())
                });
                let indent = |x: &str| x.len() - x.trim_start().len();
                let below = opts
                    .get(i + 1)
                    .is_some_and(|n| !n.trim_start().starts_with('-') && indent(n) > indent(l));
                assert!(
                    inline || below,
                    "{exe} {sub}: option without a description: {l:?}"
                );
            }
            seen += 1;
        }
    }
    assert!(seen >= 14, "only {seen} commands");
}

#[test]
fn an_unwritable_out_is_refused_by_name_before_anything_runs() {
    let scen = repo_root().join("scenarios/paper-nominal-noisefree.toml");
    for cmd in ["sim", "run"] {
        let o = run(
            "monitor",
            Command::new(bin("monitor"))
                .args([cmd, "--no-plots"])
                .arg(&scen)
                .args(["--out", "/proc/ramp-nowhere/out"]),
            SECS(60),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{cmd}: {err}");
        assert!(
            err.contains("monitor: error: creating /proc/ramp-nowhere/out"),
            "{cmd}: {err}"
        );
    }
}

#[test]
fn replay_of_a_missing_or_corrupt_recording_fails_naming_it() {
    let dir = tmp("badrec");
    let missing = dir.join("missing");
    let o = run(
        "monitor replay",
        Command::new(bin("monitor")).arg("replay").arg(&missing),
        SECS(20),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(&missing.display().to_string()), "{err}");
    let bad = dir.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("recording.mcap"), b"not an mcap file").unwrap();
    let o = run(
        "monitor replay",
        Command::new(bin("monitor")).arg("replay").arg(&bad),
        SECS(20),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("monitor: error:") && err.contains("mcap"),
        "{err}"
    );
    // A recording of the JSON format of earlier versions: refused, saying so.
    let old = dir.join("old.mcap");
    let f = std::io::BufWriter::new(std::fs::File::create(&old).unwrap());
    let mut w = mcap::Writer::new(f).unwrap();
    let sid = w.add_schema("ramp.Sample", "jsonschema", b"{}").unwrap();
    let ch = w
        .add_channel(sid, "/ramp/samples", "json", &Default::default())
        .unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: ch,
        sequence: 1,
        log_time: 0,
        publish_time: 0,
    };
    w.write_to_known_channel(&header, br#"{"k":0}"#).unwrap();
    w.finish().unwrap();
    drop(w);
    let o = run(
        "monitor replay (old format)",
        Command::new(bin("monitor")).arg("replay").arg(&old),
        SECS(20),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("earlier version") && err.contains("old.mcap"),
        "{err}"
    );
}

#[test]
fn plant_set_without_a_plant_and_attach_without_one_say_so() {
    let dep = deployment("noplant");
    let o = run(
        "plant set",
        Command::new(bin("plant")).args([
            "set",
            "--deployment",
            &dep,
            "--timeout",
            "0.5",
            "ZZ1R=5",
        ]),
        SECS(20),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("no running plant in deployment {dep:?}")),
        "{err}"
    );
    // attach gives up after --wait-plant, says where it looked, writes its report, exits 2.
    let dir = tmp("noplant");
    let out = dir.join("att");
    let o = run(
        "monitor attach",
        Command::new(bin("monitor"))
            .args([
                "attach",
                "--no-plots",
                "--wait-plant",
                "1",
                "--deployment",
                &dep,
            ])
            .arg("--out")
            .arg(&out),
        SECS(30),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("no plant in deployment {dep:?} within 1 s")),
        "{err}"
    );
    assert!(out.join("report.txt").exists());
    assert!(leftovers(&dep).is_empty(), "{:?}", leftovers(&dep));
}

#[test]
fn plant_describe_names_each_refusal() {
    let model = repo_root().join("models/published/ur5.urdf");
    for (args, want) in [
        (
            vec!["--tip", "nowhere"],
            "tip \"nowhere\" is not a link of the file",
        ),
        (
            vec!["--lock", "j9=0"],
            "lock \"j9\": no joint of that name in the file",
        ),
        (
            vec!["--lock", "elbow_joint=9"],
            "lock \"elbow_joint\" = 9: outside the joint's range",
        ),
        (
            vec!["--armature", "0.1,0.1"],
            "armature: 2 values for a chain of 6 joints",
        ),
    ] {
        let o = run(
            "plant describe",
            Command::new(bin("plant"))
                .args(["describe", "--model"])
                .arg(&model)
                .args(&args),
            SECS(20),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

/// A new arm in two commands: `monitor scenario` writes a scenario (model path relative to it)
/// that `monitor sim` runs as is; it refuses to overwrite, and says when no armature is given.
#[test]
fn monitor_scenario_writes_a_scenario_that_runs_as_is() {
    let dir = tmp("newarm");
    let out = dir.join("sub").join("ur5.toml");
    let model = repo_root().join("models/published/ur5.urdf");
    let gen = |extra: &[&str]| {
        run(
            "monitor scenario",
            Command::new(bin("monitor"))
                .args(["scenario", "--model"])
                .arg(&model)
                .args(["--duration", "3"])
                .args(extra)
                .arg("--out")
                .arg(&out),
            SECS(30),
        )
    };
    let o = gen(&["--armature", "0.1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("no --armature"), "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    // The model path is relative to the scenario and leads to the file.
    let rel = text
        .lines()
        .find_map(|l| l.strip_prefix("model = \""))
        .and_then(|r| r.strip_suffix('"'))
        .unwrap_or_else(|| panic!("no model line: {text}"));
    assert!(!rel.starts_with('/'), "{rel}");
    assert_eq!(
        std::fs::canonicalize(out.parent().unwrap().join(rel)).unwrap(),
        std::fs::canonicalize(&model).unwrap()
    );
    assert!(text.contains("armature = 0.1"), "{text}");
    // Not overwritten.
    let o = gen(&[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists; not overwritten"));
    let run_dir = dir.join("sim");
    let o = run(
        "monitor sim",
        Command::new(bin("monitor"))
            .args(["sim", "--no-plots"])
            .arg(&out)
            .arg("--out")
            .arg(&run_dir),
        SECS(60),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&run_dir);
    assert_eq!(s["tracking"]["diverged"], false, "{}", s["tracking"]);
    // Without an armature it still writes, and says what it leaves out.
    std::fs::remove_file(&out).unwrap();
    let o = gen(&[]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no --armature"));
}

/// The three figures of `monitor sim --starts N`'s line (min / median / max) and its run count.
fn starts_spread(stdout: &str, n: usize) -> ([f64; 3], usize) {
    let line = stdout
        .lines()
        .find(|l| l.contains(&format!("from {n} starts 1e-9 rad away")))
        .unwrap_or_else(|| panic!("no --starts line: {stdout}"));
    let figs = line.split("max |e| ").nth(1).unwrap();
    let v: Vec<f64> = figs
        .split(" rad")
        .next()
        .unwrap()
        .split(" / ")
        .map(|x| x.parse().unwrap())
        .collect();
    let runs = line.split(" of ").nth(1).unwrap();
    let runs: usize = runs.split(' ').next().unwrap().parse().unwrap();
    ([v[0], v[1], v[2]], runs)
}

/// The worst joint's max |e| of `monitor sim`'s overall line.
fn overall_worst(stdout: &str) -> f64 {
    let line = stdout
        .lines()
        .find(|l| l.contains("overall  max |e|"))
        .unwrap();
    let figs = line
        .split("max |e| ")
        .nth(1)
        .unwrap()
        .split(" rad")
        .next()
        .unwrap();
    figs.split(" / ")
        .map(|x| x.parse::<f64>().unwrap())
        .fold(0.0, f64::max)
}

/// `monitor sim --starts N` runs the scenario from N starts 1 nrad away and prints the spread
/// with the run as written inside it; computed torque, which estimates nothing, gives one
/// figure from every start; with `--as-run` it is refused, not ignored.
#[test]
fn sim_starts_prints_the_spread_of_nudged_starts() {
    let dir = tmp("cli-starts");
    let sim = |scen: &std::path::Path, extra: &[&str]| {
        run(
            "monitor sim --starts",
            Command::new(bin("monitor"))
                .args(["sim", "--no-plots", "--out"])
                .arg(dir.join("out"))
                .args(extra)
                .arg(scen),
            SECS(120),
        )
    };
    let text = std::fs::read_to_string(repo_root().join("scenarios/published-ur5.toml"))
        .unwrap()
        .replace(
            "../models",
            &repo_root().join("models").display().to_string(),
        );
    for (scheme, same) in [("mf", false), ("computed-torque", true)] {
        let scen = scenario(
            &dir,
            &format!("starts-{scheme}"),
            &text.replace("scheme = \"mf\"", &format!("scheme = \"{scheme}\"")),
        );
        let o = sim(&scen, &["--starts", "4"]);
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{scheme}: {out}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let ([min, median, max], runs) = starts_spread(&out, 4);
        let written = overall_worst(&out);
        assert_eq!(runs, 5, "{scheme}: {out}");
        assert!(min <= median && median <= max, "{scheme}: {out}");
        assert!(min <= written && written <= max, "{scheme}: {out}");
        assert!(max.is_finite() && min > 0.0, "{scheme}: {out}");
        if same {
            assert_eq!((min, max), (written, written), "{scheme}: {out}");
        } else {
            // mf on the UR5: 0.00014 to 0.00017 rad over these starts; a nudge that moved
            // nothing would print one figure
            assert!(max > min, "{scheme}: {out}");
        }
        // without --starts, no such line
        let o = sim(&scen, &[]);
        assert!(!String::from_utf8_lossy(&o.stdout).contains("starts 1e-9"));
    }
    let scen = repo_root().join("scenarios/paper-nominal-noisefree.toml");
    let o = sim(
        &scen,
        &["--starts", "2", "--as-run", "/nonexistent/recording.mcap"],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--starts runs the scenario's own timeline"),
        "{err}"
    );
}
