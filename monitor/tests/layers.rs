//! The monitor's three layers use only the layers before them: the shared modules neither
//! `live` nor `study`, `live` not `study`, `study` not `live` (lib.rs). Checked on the sources,
//! so a new `use crate::study::…` in a live module fails here, not in a review.

use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The layer a source file belongs to, from its path under `src/`.
fn layer(rel: &Path) -> &'static str {
    match rel.components().next().and_then(|c| c.as_os_str().to_str()) {
        Some("live") | Some("live.rs") => "live",
        Some("study") | Some("study.rs") => "study",
        _ => "shared",
    }
}

/// What `text` names of the crate's layers (`crate::live…`, `crate::study…`, and inside a
/// group `crate::{…, study::…}`, over several lines too), comments aside.
fn uses(text: &str) -> Vec<&'static str> {
    let code: String = text
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    let names = |path: &str, l: &str| {
        path.match_indices(l).any(|(i, _)| {
            let before = path[..i].trim_end();
            let after = &path[i + l.len()..];
            (before.is_empty() || before.ends_with('{') || before.ends_with(','))
                && !after.starts_with(ident)
        })
    };
    let mut found = Vec::new();
    for l in ["live", "study"] {
        let direct = format!("crate::{l}");
        let hit = code
            .match_indices(&direct)
            .any(|(i, _)| !code[i + direct.len()..].starts_with(ident))
            || code.match_indices("crate::{").any(|(i, _)| {
                // the group's top level: up to its matching brace
                let rest = &code[i + "crate::{".len()..];
                let (mut depth, mut end) = (1, rest.len());
                for (j, c) in rest.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = j;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                let group = &rest[..end];
                let mut top = String::new();
                let mut d = 0;
                for c in group.chars() {
                    match c {
                        '{' => d += 1,
                        '}' => d -= 1,
                        _ if d == 0 => top.push(c),
                        _ => {}
                    }
                }
                top.split(',').any(|item| names(item.trim(), l))
            });
        if hit {
            found.push(l);
        }
    }
    found
}

#[test]
fn each_layer_uses_only_the_layers_before_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    assert!(files.len() > 20, "{files:?}");
    let mut wrong = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        if rel == Path::new("lib.rs") {
            continue;
        }
        let me = layer(rel);
        for used in uses(&std::fs::read_to_string(f).unwrap()) {
            let allowed = match me {
                "shared" => false,
                l => l == used,
            };
            if !allowed {
                wrong.push(format!("{} ({me}) uses crate::{used}", rel.display()));
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}

#[test]
fn the_check_sees_a_use_across_layers() {
    assert_eq!(uses("use crate::study::lockstep;"), vec!["study"]);
    assert_eq!(
        uses("    crate::live::join::CycleJoiner::new(3)"),
        vec!["live"]
    );
    assert!(uses("// crate::study in a comment").is_empty());
    assert!(uses("use crate::studying;").is_empty());
    assert_eq!(
        uses("use crate::{signals::Row, study::lockstep};"),
        vec!["study"]
    );
    assert_eq!(
        uses("use crate::{\n    live::tap,\n    report,\n};"),
        vec!["live"]
    );
    assert!(uses("use crate::{signals::{study_x, Row}, report};").is_empty());
    assert_eq!(layer(Path::new("live/tap.rs")), "live");
    assert_eq!(layer(Path::new("study/results/mod.rs")), "study");
    assert_eq!(layer(Path::new("signals.rs")), "shared");
}
