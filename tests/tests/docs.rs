//! The documents cannot drift from the code: RESULTS.md is regenerated and compared with the
//! committed one (every figure but the wall-clock ones), and the README's results table is
//! checked against RESULTS.md, and every decimal figure of the README and the guides is one
//! that RESULTS.md, BENCHMARKS.md or a scenario holds.

use e2e::{bin, tmp, OutputWithin};
use std::path::Path;
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap()
}

/// RESULTS.md without what depends on the machine's speed: the run time in the header and the
/// "µs per lockstep cycle" column of the table.
fn comparable(md: &str) -> Vec<String> {
    let head: Vec<String> = md
        .lines()
        .find(|l| l.starts_with("| scenario | noise | controller |") && l.contains("µs per"))
        // `max \|e\|` is an escaped pipe inside a cell, not a column.
        .map(|h| {
            h.replace("\\|", "¦")
                .split('|')
                .map(String::from)
                .collect::<Vec<_>>()
        })
        .unwrap_or_default();
    let us_col = head
        .iter()
        .position(|c| c.contains("µs per lockstep cycle"));
    md.lines()
        .map(|l| {
            if l.starts_with("Produced by `monitor results") {
                return l.split(" lockstep runs").next().unwrap_or(l).to_string();
            }
            match (us_col, l.starts_with("| paper-")) {
                (Some(c), true) => {
                    let mut cells: Vec<&str> = l.split('|').collect();
                    if c < cells.len() {
                        cells[c] = " (time) ";
                    }
                    cells.join("|")
                }
                _ => l.to_string(),
            }
        })
        .collect()
}

#[test]
fn results_md_is_what_monitor_results_produces_now() {
    let dir = tmp("docs");
    let out = dir.join("RESULTS.md");
    let o = Command::new(bin("monitor"))
        .args(["results", "--scenarios"])
        .arg(root().join("scenarios"))
        .arg("--out")
        .arg(&out)
        .arg("--figures")
        .arg(dir.join("figs"))
        .output_within(900);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fresh = std::fs::read_to_string(&out).unwrap();
    let committed = std::fs::read_to_string(root().join("RESULTS.md")).unwrap();
    let (a, b) = (comparable(&fresh), comparable(&committed));
    // Figure links are relative to the output file: compare the rest line by line.
    let strip = |v: &[String]| -> Vec<String> {
        v.iter()
            .filter(|l| {
                !l.contains("](") && !l.starts_with("- paper-") || l.contains("hp30: the paper")
            })
            .cloned()
            .collect()
    };
    let (a, b) = (strip(&a), strip(&b));
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(
            x, y,
            "RESULTS.md line {i} is stale: re-run `./target/release/monitor results`"
        );
    }
    assert_eq!(
        a.len(),
        b.len(),
        "RESULTS.md has a different number of lines"
    );
}

#[test]
fn the_readme_table_agrees_with_results_md() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let results = std::fs::read_to_string(root().join("RESULTS.md")).unwrap();
    let cell = |sc: &str, noise: &str, var: &str| -> String {
        let key = format!("| {sc} | {noise} | {var} |");
        // the tracking table (the error split above it has rows that start alike)
        let l = results
            .lines()
            .skip_while(|l| !l.starts_with("## Tracking and estimation"))
            .find(|l| l.starts_with(&key))
            .unwrap_or_else(|| panic!("{key} not in RESULTS.md"));
        l.split('|').nth(4).unwrap().trim().to_string()
    };
    let mut rows = 0;
    for l in readme.lines() {
        let c: Vec<&str> = l.split('|').map(str::trim).collect();
        if c.len() < 11 || !["nominal", "payload", "initial condition"].contains(&c[1]) {
            continue;
        }
        let sc = format!("paper-{}", c[1].replace(' ', "-"));
        let noise = c[2].split(' ').next().unwrap();
        let mf = cell(&sc, noise, "mf");
        let (mean, worst) = mf.split_once(" / ").unwrap();
        if noise == "none" {
            assert_eq!(c[3], mean, "README {sc} {noise} mf");
        } else {
            assert_eq!(c[3], format!("{mean} / {worst}"), "README {sc} {noise} mf");
        }
        let num = |s: &str| s.split(" / ").next().unwrap().parse::<f64>().unwrap();
        for (col, var) in [
            (4, "computed-torque"),
            (5, "pid"),
            (7, "mf-v"),
            (8, "tdc"),
            (9, "adrc"),
        ] {
            // At the precision the README prints: 0.034 stands for RESULTS.md's 0.0337, and
            // 0.0002 for 0.0002 only (not 0.0001 or 0.0004).
            let want = num(&cell(&sc, noise, var));
            let decimals = c[col].split_once('.').map_or(0, |(_, d)| d.len());
            assert_eq!(
                c[col],
                format!("{want:.decimals$}"),
                "README {sc} {noise} {var}: {} vs RESULTS.md's {want}",
                c[col]
            );
        }
        rows += 1;
    }
    assert_eq!(rows, 6, "the README's results table has six rows");
}

/// The README's speed figures are BENCHMARKS.md's, at the precision the README prints: the
/// estimator update of 2 and 7 joints at W = 200 (criterion) and the range of the lockstep
/// speeds recorded.
#[test]
fn the_readme_speed_figures_are_benchmarks_md_s() {
    // The README and its guides (docs/*.md): a figure may stand in either.
    let mut readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    for e in std::fs::read_dir(root().join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            readme.push_str(&std::fs::read_to_string(&p).unwrap());
        }
    }
    let readme = readme.replace('\n', " ");
    let bench = std::fs::read_to_string(root().join("BENCHMARKS.md")).unwrap();
    let row = |key: &str| -> f64 {
        let l = bench
            .lines()
            .find(|l| l.starts_with(key))
            .unwrap_or_else(|| panic!("{key} not in BENCHMARKS.md"));
        l.split('|')
            .nth(2)
            .unwrap()
            .trim()
            .trim_end_matches(" µs")
            .parse()
            .unwrap()
    };
    let two = row("| 2 joints, estimator update, W = 200 |");
    let seven = row("| 7 joints, estimator update, W = 200 |");
    let claim = format!("is {two:.1} µs per cycle for 2 joints and {seven:.1} µs for 7 joints");
    assert!(readme.contains(&claim), "README lacks {claim:?}");
    let claim7 = format!("7 joints: {seven:.1} µs per cycle for the whole update");
    assert!(readme.contains(&claim7), "README lacks {claim7:?}");
    let speeds: Vec<f64> = bench
        .lines()
        .filter_map(|l| l.split_once("Lockstep speed of `scenarios/paper-payload-hp30.toml`: "))
        .filter_map(|(_, r)| r.split_once("× real time")?.0.parse().ok())
        .collect();
    assert!(speeds.len() >= 2, "{speeds:?}");
    let (lo, hi) = speeds
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(*v), b.max(*v)));
    let claim = format!("at about {lo:.0}–{hi:.0} × real time");
    assert!(readme.contains(&claim), "README lacks {claim:?}");
}

/// The commands the README and the guides show: (binary, subcommand, flags), from every
/// `plant|controller|monitor SUB … --flag …` in a fenced code block or an inline code span, up
/// to a comment, a pipe or the next command.
fn shown_commands(text: &str) -> Vec<(String, String, Vec<String>)> {
    let mut code: Vec<String> = Vec::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            code.push(line.to_string());
        } else {
            // the inline spans: every other piece between backticks
            code.extend(line.split('`').skip(1).step_by(2).map(String::from));
        }
    }
    let mut out = Vec::new();
    for span in &code {
        let words: Vec<&str> = span.split_whitespace().collect();
        let is_bin = |w: &str| {
            let name = w.rsplit('/').next().unwrap_or(w);
            ["plant", "controller", "monitor"].contains(&name)
        };
        for (i, w) in words.iter().enumerate() {
            if !is_bin(w) {
                continue;
            }
            let name = w.rsplit('/').next().unwrap_or(w);
            let Some(sub) = words.get(i + 1) else {
                continue;
            };
            if !sub.chars().all(|c| c.is_ascii_lowercase() || c == '-') {
                continue;
            }
            let mut flags = Vec::new();
            for f in &words[i + 2..] {
                if f.starts_with('#') || *f == "|" || *f == "&" || *f == "&&" || is_bin(f) {
                    break;
                }
                let f = f.trim_start_matches('[');
                if let Some(flag) = f.strip_prefix("--") {
                    let flag: String = flag
                        .chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                        .collect();
                    if !flag.is_empty() {
                        flags.push(format!("--{flag}"));
                    }
                }
            }
            out.push((name.to_string(), sub.to_string(), flags));
        }
    }
    out
}

#[test]
fn every_command_and_flag_the_docs_show_is_in_its_help() {
    // A renamed subcommand or flag fails here: each `plant|controller|monitor SUB --flag` of the
    // README and docs/*.md is checked against `BIN SUB --help` of the binaries built now.
    let mut texts = vec![(
        "README.md".to_string(),
        std::fs::read_to_string(root().join("README.md")).unwrap(),
    )];
    for e in std::fs::read_dir(root().join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            texts.push((name, std::fs::read_to_string(&p).unwrap()));
        }
    }
    let mut subs: std::collections::BTreeMap<String, String> = Default::default();
    for b in ["plant", "controller", "monitor"] {
        let o = Command::new(bin(b)).arg("--help").output_within(30);
        subs.insert(
            b.to_string(),
            String::from_utf8_lossy(&o.stdout).to_string(),
        );
    }
    let mut helps: std::collections::BTreeMap<(String, String), String> = Default::default();
    let (mut checked, mut flags_checked) = (0, 0);
    let mut wrong = Vec::new();
    for (file, text) in &texts {
        for (b, sub, flags) in shown_commands(text) {
            // a word after the binary's name that is not one of its subcommands is prose
            // ("the monitor process"): skipped, unless it carries flags
            let listed = subs[&b]
                .lines()
                .any(|l| l.split_whitespace().next() == Some(sub.as_str()));
            if !listed {
                if !flags.is_empty() {
                    wrong.push(format!("{file}: `{b} {sub}` is not a subcommand of {b}"));
                }
                continue;
            }
            let help = helps.entry((b.clone(), sub.clone())).or_insert_with(|| {
                let o = Command::new(bin(&b))
                    .args([sub.as_str(), "--help"])
                    .output_within(30);
                String::from_utf8_lossy(&o.stdout).to_string()
            });
            checked += 1;
            for f in flags {
                flags_checked += 1;
                // the whole flag, not a prefix of a longer one
                let whole = help.match_indices(&f).any(|(i, _)| {
                    !help[i + f.len()..]
                        .starts_with(|c: char| c.is_ascii_alphanumeric() || c == '-')
                });
                if !whole {
                    wrong.push(format!("{file}: `{b} {sub} {f}`: no such flag"));
                }
            }
        }
    }
    assert!(
        checked > 30 && flags_checked > 40,
        "{checked} commands, {flags_checked} flags: the check read nothing"
    );
    assert!(wrong.is_empty(), "{wrong:#?}");
}

#[test]
fn the_command_check_reads_flags_and_stops_at_comments() {
    let c = shown_commands(
        "run `./target/release/monitor sim S.toml --out D --record # not --this` and",
    );
    assert_eq!(
        c,
        [(
            "monitor".into(),
            "sim".into(),
            vec!["--out".into(), "--record".into()]
        )]
    );
    let c = shown_commands("```\nmonitor attach [--deployment D] [--duration S] | x --y\n```");
    assert_eq!(c[0].2, ["--deployment", "--duration"]);
    assert_eq!(
        shown_commands("`plant set ZZ1R=8 --timeout 0.0001`")[0].2,
        ["--timeout"]
    );
    // prose is not a command, and a span ends a command
    assert!(shown_commands("when the plant died within `--wait-plant` seconds").is_empty());
    let c = shown_commands("every `monitor run`, and `monitor sim --record`");
    assert_eq!(c[0].2, Vec::<String>::new());
    assert_eq!(c[1].2, ["--record"]);
}

/// The decimal figures (`0.0056`, `13.5`) of a document's prose, with their line numbers: code
/// blocks, code spans and link targets aside (those are commands, settings and paths).
fn prose_figures(md: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut in_block = false;
    for (i, line) in md.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            in_block = !in_block;
            continue;
        }
        if in_block {
            continue;
        }
        // drop `code` spans and (link targets)
        let mut text = String::new();
        let (mut code, mut target) = (false, 0usize);
        let mut prev = ' ';
        for c in line.chars() {
            match c {
                '`' => code = !code,
                '(' if prev == ']' && !code => target += 1,
                ')' if target > 0 => target -= 1,
                _ if !code && target == 0 => text.push(c),
                _ => {}
            }
            prev = c;
        }
        let b: Vec<char> = text.chars().collect();
        let mut j = 0;
        while j < b.len() {
            let starts = b[j].is_ascii_digit()
                && (j == 0 || !(b[j - 1].is_alphanumeric() || b[j - 1] == '.'));
            if !starts {
                j += 1;
                continue;
            }
            let s = j;
            while j < b.len()
                && (b[j].is_ascii_digit()
                    || (b[j] == '.' && j + 1 < b.len() && b[j + 1].is_ascii_digit()))
            {
                j += 1;
            }
            let tok: String = b[s..j].iter().collect();
            let ends = j == b.len() || !b[j].is_alphanumeric();
            if ends && tok.contains('.') {
                out.push((i + 1, tok));
            }
        }
    }
    out
}

/// Every number of `text` (decimals and integers), for [`holds_figure`].
fn numbers(text: &str) -> Vec<f64> {
    let mut v: Vec<f64> = text
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter_map(|t| t.trim_matches('.').parse::<f64>().ok())
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Whether one of `held` is `fig` at the precision `fig` is printed: 0.019 stands for a
/// 0.0193 of RESULTS.md, not for a 0.0196.
fn holds_figure(held: &[f64], fig: &str) -> bool {
    let Ok(x) = fig.parse::<f64>() else {
        return false;
    };
    let decimals = fig.split('.').nth(1).map_or(0, str::len) as i32;
    let half = 0.5 * 10f64.powi(-decimals) * (1.0 + 1e-9);
    let i = held.partition_point(|v| *v < x - half);
    held.get(i).is_some_and(|v| *v <= x + half)
}

/// Every decimal figure the README and the guides state in prose is one that RESULTS.md (what
/// `monitor results` generates, itself checked against a fresh run above), BENCHMARKS.md (the
/// machine-dependent figures, each with its command) or a shipped scenario holds: a figure left
/// behind when the results move fails here. Integers (cycle counts, sizes) and code are not
/// read.
#[test]
fn every_figure_the_guides_state_is_one_results_benchmarks_or_a_scenario_holds() {
    let r = root();
    let mut held = std::fs::read_to_string(r.join("RESULTS.md")).unwrap();
    held.push_str(&std::fs::read_to_string(r.join("BENCHMARKS.md")).unwrap());
    for e in std::fs::read_dir(r.join("scenarios")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            held.push_str(&std::fs::read_to_string(&p).unwrap());
        }
    }
    let mut docs = vec![r.join("README.md")];
    for e in std::fs::read_dir(r.join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            docs.push(p);
        }
    }
    docs.sort();
    let held = numbers(&held);
    // Figures that are not results: what they are says why they are not generated.
    let allowed = [
        // the kernel the timer slack was read back on (a fact of the machine, with it)
        ("docs/realtime.md", "6.18"),
    ];
    let mut missing = Vec::new();
    let mut checked = 0;
    for d in &docs {
        let text = std::fs::read_to_string(d).unwrap();
        let name = d.strip_prefix(r).unwrap().display().to_string();
        for (line, fig) in prose_figures(&text) {
            checked += 1;
            if fig.matches('.').count() > 1 || allowed.contains(&(name.as_str(), fig.as_str())) {
                continue;
            }
            if !holds_figure(&held, &fig) {
                missing.push(format!(
                    "{}:{line}: {fig}",
                    d.strip_prefix(r).unwrap().display()
                ));
            }
        }
    }
    assert!(checked > 100, "only {checked} figures read");
    assert!(
        missing.is_empty(),
        "figures that RESULTS.md, BENCHMARKS.md and the scenarios do not hold (stale, or state \
         where they come from): {missing:#?}"
    );
}

#[test]
fn the_figure_check_reads_prose_only_and_whole_numbers() {
    let md = "Tracks within 0.0056 rad (`window_s = 0.05`), [see](docs/a1.5.md) v2.0\n\
              ```sh\nmonitor run --amplitude 0.3\n```\n13.5 % and 1e-14.\n";
    let figs: Vec<String> = prose_figures(md).into_iter().map(|f| f.1).collect();
    assert_eq!(figs, ["0.0056", "13.5"]);
    let held = numbers("| 0.00561 / 0.0100 | 10.0193 |, 7.5e2 and 0.0196.");
    assert!(holds_figure(&held, "0.0056"));
    assert!(holds_figure(&held, "0.010"));
    assert!(!holds_figure(&held, "0.0193"), "10.0193 is not 0.0193");
    assert!(holds_figure(&held, "0.020"), "0.0196 prints as 0.020");
    assert!(!holds_figure(&held, "0.019"), "0.0196 is not 0.019");
    assert!(!holds_figure(&held, "0.0057"));
}
