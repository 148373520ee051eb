//! The documents cannot drift from the code: RESULTS.md is regenerated and compared with the
//! committed one (every figure but the wall-clock ones), and the README's results table is
//! checked against RESULTS.md, and every figure of the README and the guides is held where
//! `tests/figures.toml` says it comes from.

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

/// A document's prose with code blocks, code spans and link targets taken out (those are
/// commands, settings and paths), line by line.
fn prose_lines(md: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_block = false;
    // A code span may run over a line break inside its paragraph (`monitor⏎sim`).
    let mut code = false;
    for line in md.lines() {
        if line.trim_start().starts_with("```") {
            in_block = !in_block;
            code = false;
            out.push(String::new());
            continue;
        }
        if in_block || line.trim().is_empty() {
            code = false;
            out.push(String::new());
            continue;
        }
        let mut text = String::new();
        let mut target = 0usize;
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
        out.push(text);
    }
    out
}

/// The numbers of `text` as printed (`0.0056`, `13.5`, `1.9e-13`, `57`), with where each
/// ends: a run of digits with at most one decimal point and an optional exponent, not inside a
/// word, a version (`3.17.0`) or a path.
fn number_tokens(text: &str) -> Vec<(String, usize)> {
    let b: Vec<char> = text.chars().collect();
    let digit = |j: usize| j < b.len() && b[j].is_ascii_digit();
    let mut out = Vec::new();
    let mut j = 0;
    while j < b.len() {
        // not inside a word, and not after a decimal point (`..` of a range is not one)
        let decimal_point = j > 0 && b[j - 1] == '.' && j > 1 && b[j - 2].is_ascii_digit();
        if !digit(j) || decimal_point || (j > 0 && (b[j - 1].is_alphanumeric() || b[j - 1] == '_'))
        {
            j += 1;
            continue;
        }
        let s = j;
        while digit(j) {
            j += 1;
        }
        if j < b.len() && b[j] == '.' && digit(j + 1) {
            j += 1;
            while digit(j) {
                j += 1;
            }
        }
        if j < b.len() && b[j] == 'e' {
            let k = j + 1 + usize::from(j + 1 < b.len() && (b[j + 1] == '-' || b[j + 1] == '+'));
            if digit(k) {
                j = k;
                while digit(j) {
                    j += 1;
                }
            }
        }
        let ends = j == b.len()
            || !(b[j].is_alphanumeric() || b[j] == '_' || (b[j] == '.' && digit(j + 1)));
        if ends {
            out.push((b[s..j].iter().collect(), j));
        } else {
            while j < b.len() && (b[j].is_alphanumeric() || b[j] == '.' || b[j] == '_') {
                j += 1;
            }
        }
    }
    out
}

/// What a figure counts: a whole number is a figure when it is at least 10 and counts
/// something measured (`57 cycles`, `443 MB`, `24–48 cycles`, `25 of 30`); smaller whole numbers
/// and bare ones are names, orders and sizes of the setup (`2 joints`, `eq. (3)`, `§11`).
const UNITS: [&str; 22] = [
    "µs",
    "ms",
    "s",
    "ns",
    "MB",
    "GB",
    "KB",
    "%",
    "cycle",
    "cycles",
    "misses",
    "rows",
    "runs",
    "allocations",
    "passed",
    "failed",
    "cases",
    "seeds",
    "minutes",
    "samples",
    "×",
    "of",
];

/// The figures of a document's prose, with their line numbers: every decimal or exponent
/// figure, and the whole numbers of [`UNITS`].
fn prose_figures(md: &str) -> Vec<(usize, String)> {
    prose_figures_with_percent(md)
        .into_iter()
        .map(|(l, f, _)| (l, f))
        .collect()
}

/// [`prose_figures`], each with whether it is a percentage (`15 %`), which its source may hold
/// as a fraction (`0.15`).
fn prose_figures_with_percent(md: &str) -> Vec<(usize, String, bool)> {
    let mut out = Vec::new();
    for (i, text) in prose_lines(md).iter().enumerate() {
        let toks = number_tokens(text);
        let percent = |end: usize| {
            let rest: String = text.chars().skip(end).take(2).collect();
            rest.trim_start().starts_with('%')
        };
        for (k, (tok, end)) in toks.iter().enumerate() {
            if tok.contains('.') || tok.contains('e') {
                out.push((i + 1, tok.clone(), percent(*end)));
                continue;
            }
            if tok.parse::<u64>().map_or(true, |v| v < 10) {
                continue;
            }
            // the unit after this number, or after the other end of its range (`24–48 cycles`)
            let unit_after = |end: usize| {
                let rest: String = text.chars().skip(end).collect();
                let rest = rest.strip_prefix(' ').unwrap_or(&rest);
                UNITS.iter().any(|u| {
                    rest.strip_prefix(u)
                        .is_some_and(|r| !r.starts_with(|c: char| c.is_alphanumeric()))
                })
            };
            let range_end = toks.get(k + 1).filter(|(t, e)| {
                let between: String = text
                    .chars()
                    .skip(*end)
                    .take(e - t.chars().count() - end)
                    .collect();
                between == "–" || between == "-"
            });
            if unit_after(*end) || range_end.is_some_and(|(_, e)| unit_after(*e)) {
                out.push((i + 1, tok.clone(), percent(*end)));
            }
        }
    }
    out
}

/// Half a unit of the last digit `fig` is printed to: 0.0005 for `0.019`, 5e-16 for `3.2e-15`.
fn half_ulp(fig: &str) -> f64 {
    let (mant, exp) = fig.split_once('e').unwrap_or((fig, "0"));
    let decimals = mant.split('.').nth(1).map_or(0, str::len) as i32;
    0.5 * 10f64.powi(exp.parse::<i32>().unwrap_or(0) - decimals) * (1.0 + 1e-9)
}

/// Whether `line` holds `fig` at the precision `fig` is printed: 0.019 stands for a 0.0193,
/// not for a 0.0196 or a 10.0193.
fn holds_figure(line: &str, fig: &str) -> bool {
    holds_scaled(line, fig, 1.0)
}

/// [`holds_figure`] for `fig` × `scale` (a percentage as a fraction: 0.01).
fn holds_scaled(line: &str, fig: &str, scale: f64) -> bool {
    let Ok(x) = fig.parse::<f64>().map(|x| x * scale) else {
        return false;
    };
    // a thin or plain space groups thousands in prose (`11 940`)
    let line = line.replace(['\u{2009}', '\u{202f}'], " ");
    let half = half_ulp(fig) * scale;
    let mut vals: Vec<f64> = number_tokens(&line)
        .iter()
        .filter_map(|(t, _)| t.parse::<f64>().ok())
        .collect();
    let words: Vec<&str> = line.split(' ').collect();
    for w in words.windows(2) {
        if let (Ok(a), Ok(b)) = (
            w[0].parse::<u64>(),
            w[1].trim_end_matches(',').parse::<u64>(),
        ) {
            if w[1].len() == 3 {
                vals.push((a * 1000 + b) as f64);
            }
        }
    }
    vals.iter().any(|v| (v - x).abs() <= half)
}

/// The README's results table is checked cell by cell against RESULTS.md by
/// [`the_readme_table_agrees_with_results_md`]; its rows start so.
const README_TABLE_ROWS: [&str; 3] = ["| nominal |", "| payload |", "| initial condition |"];

/// Where each figure of the README and the guides comes from, as `tests/figures.toml` says: per
/// document, a figure as printed and either `[file, piece of one line]`, the line of that file
/// (or one of the two after it) that holds the figure at its printed precision, or
/// `["machine", command]` for a figure measured on this machine and printed by that command, or
/// `["paper", section]` for one quoted from the paper.
type Sources = std::collections::BTreeMap<String, std::collections::BTreeMap<String, Vec<String>>>;

fn figure_sources() -> Sources {
    let text = std::fs::read_to_string(root().join("tests/figures.toml")).unwrap();
    toml::from_str(&text).unwrap_or_else(|e| panic!("tests/figures.toml: {e}"))
}

/// The one line of `file` that `piece` picks (with the two after it in code), or why not.
fn source_line(file: &str, piece: &str) -> Result<String, String> {
    let text = std::fs::read_to_string(root().join(file)).map_err(|e| format!("{file}: {e}"))?;
    let lines: Vec<&str> = text.lines().collect();
    let hits: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].contains(piece))
        .collect();
    // a table row holds its own figures; a code line may hold them on the next lines
    let span = if file.ends_with(".md") { 1 } else { 3 };
    match hits[..] {
        [i] => Ok(lines[i..(i + span).min(lines.len())].join("\n")),
        [] => Err(format!("no line of {file} has {piece:?}")),
        _ => Err(format!("{} lines of {file} have {piece:?}", hits.len())),
    }
}

/// Every figure the README and the guides state in prose (decimals, exponents, and whole numbers
/// that count something) is held where `tests/figures.toml` says it comes from: the line of
/// RESULTS.md (generated, and checked against a fresh run above), of BENCHMARKS.md (the
/// machine's figures, each with its command), of a scenario, or of the code that sets it. A
/// figure changed in a document, or left behind when its source moves, fails here, and so
/// does an entry whose figure the document no longer states.
#[test]
fn every_figure_the_guides_state_is_held_where_tests_figures_toml_says() {
    let r = root();
    let sources = figure_sources();
    let mut docs = vec!["README.md".to_string()];
    for e in std::fs::read_dir(r.join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            docs.push(format!("docs/{}", p.file_name().unwrap().to_string_lossy()));
        }
    }
    docs.sort();
    let mut wrong = Vec::new();
    let mut checked = 0;
    for d in &docs {
        let text = std::fs::read_to_string(r.join(d)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let empty = Default::default();
        let entries = sources.get(d).unwrap_or(&empty);
        let mut stated = std::collections::BTreeSet::new();
        for (line, fig, percent) in prose_figures_with_percent(&text) {
            if d == "README.md"
                && README_TABLE_ROWS
                    .iter()
                    .any(|p| lines[line - 1].starts_with(p))
            {
                continue;
            }
            stated.insert(fig.clone());
            checked += 1;
            match entries.get(&fig).map(Vec::as_slice) {
                None => wrong.push(format!("{d}:{line}: {fig}: not in tests/figures.toml")),
                Some([m, what]) if m == "machine" || m == "paper" => {
                    if what.trim().is_empty() {
                        wrong.push(format!(
                            "{d}: {fig}: a {m} figure names its command or section"
                        ));
                    }
                }
                Some([file, piece]) => match source_line(file, piece) {
                    Ok(l)
                        if holds_figure(&l, &fig) || (percent && holds_scaled(&l, &fig, 0.01)) => {}
                    Ok(l) => wrong.push(format!("{d}:{line}: {fig}: {file} now says {l:?}")),
                    Err(e) => wrong.push(format!("{d}:{line}: {fig}: {e}")),
                },
                Some(v) => wrong.push(format!(
                    "{d}: {fig}: {v:?} is not [file, line] or [\"machine\", command]"
                )),
            }
        }
        for fig in entries.keys() {
            if !stated.contains(fig) {
                wrong.push(format!("tests/figures.toml: {d} no longer states {fig}"));
            }
        }
    }
    for d in sources.keys() {
        if !docs.contains(d) {
            wrong.push(format!("tests/figures.toml: no document {d}"));
        }
    }
    assert!(checked > 150, "only {checked} figures read");
    assert!(wrong.is_empty(), "figures without their source: {wrong:#?}");
}

#[test]
fn the_figure_check_reads_prose_only_and_counts_only_what_is_measured() {
    let md = "Tracks within 0.0056 rad (`window_s = 0.05`), [see](docs/a1.5.md) v2.0 3.17.0\n\
              ```sh\nmonitor run --amplitude 0.3\n```\n13.5 % and 1e-14, 57 of 500 cycles, \
              24–48 cycles, 2 joints, §11, 2015.\n";
    let figs: Vec<String> = prose_figures(md).into_iter().map(|f| f.1).collect();
    assert_eq!(figs, ["0.0056", "13.5", "1e-14", "57", "500", "24", "48"]);
    let line = "| 0.00561 / 0.0100 | 10.0193 |, 7.5e2, 1.9e-13, 11 940 and 0.0196.";
    assert!(holds_figure(line, "0.0056"));
    assert!(holds_figure(line, "0.010"));
    assert!(!holds_figure(line, "0.0193"), "10.0193 is not 0.0193");
    assert!(holds_figure(line, "0.020"), "0.0196 prints as 0.020");
    assert!(!holds_figure(line, "0.019"), "0.0196 is not 0.019");
    assert!(!holds_figure(line, "0.0057"));
    assert!(holds_figure(line, "750"));
    assert!(holds_figure(line, "1.9e-13"));
    assert!(!holds_figure(line, "2.0e-13"));
    assert!(holds_figure(line, "11940"));
    assert!(holds_scaled(line, "0.56", 0.01), "0.56 % is 0.0056");
    assert!(!holds_scaled(line, "0.57", 0.01));
    assert!(prose_figures_with_percent("within 15 % of 0.5 s")[0].2);
}
