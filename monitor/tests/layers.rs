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

/// What `text` names of the crate's layers (`crate::live…`, `crate::study…`), comments aside.
fn uses(text: &str) -> Vec<&'static str> {
    let mut found = Vec::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        for l in ["live", "study"] {
            let pat = format!("crate::{l}");
            if code.match_indices(&pat).any(|(i, _)| {
                !code[i + pat.len()..].starts_with(|c: char| c.is_alphanumeric() || c == '_')
            }) && !found.contains(&l)
            {
                found.push(l);
            }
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
    assert_eq!(layer(Path::new("live/tap.rs")), "live");
    assert_eq!(layer(Path::new("study/results/mod.rs")), "study");
    assert_eq!(layer(Path::new("signals.rs")), "shared");
}
