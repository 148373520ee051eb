//! The shape of the code, checked on the sources: no import circle between the top-level
//! modules of any crate (a module that needs another's type takes it from a module both can
//! use: the controller's `Observation` has one of its own, the schemes' shared pieces are in
//! `scheme::shared`). A new `use crate::…` that closes a circle fails here, not in a review.
//! Test modules (`#[cfg(test)] mod tests`, at the end of a file) are left out: a test may use
//! anything. And no function outside the tests is over 120 lines: a longer one is steps that
//! want names.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const CRATES: [&str; 9] = [
    "protocol",
    "transport",
    "rt",
    "dynamics",
    "scenario",
    "plant",
    "controller",
    "monitor",
    "apps",
];

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n != "bin") {
                sources(&p, out);
            }
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module a file under `src/` belongs to (`scheme/mf.rs` → `scheme`).
fn module_of(rel: &Path) -> String {
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

/// The top-level modules `text` names through `crate::` paths, grouped ones included
/// (`use crate::{a::X, b};`), comments and the trailing test module aside.
fn used_modules(text: &str) -> BTreeSet<String> {
    let text = without_test_modules(text);
    let code: String = text
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        if i > 0 && code[..i].ends_with(ident) {
            continue; // `my_crate::`
        }
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // the group's top-level items, up to its matching brace
            let mut depth = 1;
            let mut item = String::new();
            let mut items = Vec::new();
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    ',' if depth == 1 => items.push(std::mem::take(&mut item)),
                    _ if depth == 1 => item.push(c),
                    _ => {}
                }
            }
            items.push(item);
            for it in items {
                let name: String = it.trim().chars().take_while(|c| ident(*c)).collect();
                if !name.is_empty() {
                    out.insert(name);
                }
            }
        } else {
            let name: String = rest.chars().take_while(|c| ident(*c)).collect();
            if !name.is_empty() {
                out.insert(name);
            }
        }
    }
    out
}

/// `text` without its `#[cfg(test)] mod …{…}` blocks (any visibility, anywhere in the file).
fn without_test_modules(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find("#[cfg(test)]") {
        let after = &rest[i + "#[cfg(test)]".len()..];
        let head = after.trim_start();
        let is_mod = ["mod ", "pub mod ", "pub(crate) mod ", "pub(super) mod "]
            .iter()
            .any(|p| head.starts_with(p));
        let open = after.find('{');
        match (is_mod, open) {
            (true, Some(o)) if !after[..o].contains(';') => {
                out.push_str(&rest[..i]);
                let body = &after[o + 1..];
                let mut depth = 1;
                let mut end = body.len();
                for (j, c) in body.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = j + 1;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                rest = &body[end..];
            }
            _ => {
                out.push_str(&rest[..i + "#[cfg(test)]".len()]);
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// One circle of `graph` through `start`, if there is one.
fn circle(graph: &BTreeMap<String, BTreeSet<String>>, start: &str) -> Option<Vec<String>> {
    fn walk(
        g: &BTreeMap<String, BTreeSet<String>>,
        at: &str,
        start: &str,
        path: &mut Vec<String>,
        seen: &mut BTreeSet<String>,
    ) -> bool {
        for next in g.get(at).into_iter().flatten() {
            if next == start {
                path.push(next.clone());
                return true;
            }
            if seen.insert(next.clone()) {
                path.push(next.clone());
                if walk(g, next, start, path, seen) {
                    return true;
                }
                path.pop();
            }
        }
        false
    }
    let mut path = vec![start.to_string()];
    let mut seen = BTreeSet::new();
    walk(graph, start, start, &mut path, &mut seen).then_some(path)
}

/// The import graph of a crate's top-level modules: module → modules it names.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    sources(src, &mut files);
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let modules: BTreeSet<String> = files
        .iter()
        .map(|f| module_of(f.strip_prefix(src).unwrap()))
        .collect();
    for f in &files {
        let me = module_of(f.strip_prefix(src).unwrap());
        if me == "lib" || me == "main" {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        for used in used_modules(&text) {
            if used != me && modules.contains(&used) {
                g.entry(me.clone()).or_default().insert(used);
            }
        }
    }
    g
}

#[test]
fn no_crate_has_an_import_circle_between_its_modules() {
    let root = e2e::repo_root();
    let mut circles = Vec::new();
    let mut edges = 0;
    for c in CRATES {
        let g = graph(&root.join(c).join("src"));
        edges += g.values().map(BTreeSet::len).sum::<usize>();
        let mut reported = BTreeSet::new();
        for m in g.keys() {
            if reported.contains(m) {
                continue;
            }
            if let Some(path) = circle(&g, m) {
                reported.extend(path.iter().cloned());
                circles.push(format!("{c}: {}", path.join(" → ")));
            }
        }
    }
    assert!(
        edges > 50,
        "the check saw {edges} imports: it reads nothing"
    );
    assert!(circles.is_empty(), "{circles:#?}");
}

#[test]
fn the_check_sees_a_circle_and_grouped_imports() {
    assert_eq!(
        used_modules("use crate::{cycle::Observation, scheme::{Part, Step}};\nuse crate::law;"),
        ["cycle", "law", "scheme"].map(String::from).into()
    );
    assert!(used_modules("// crate::x in a comment\nuse my_crate::y;").is_empty());
    assert!(
        used_modules("use crate::a;\n#[cfg(test)]\nmod tests {\n    use crate::b;\n}")
            .contains("a")
    );
    assert!(
        !used_modules("use crate::a;\n#[cfg(test)]\nmod tests {\n    use crate::b;\n}")
            .contains("b")
    );
    // a test module in the middle of a file, of any visibility, with nested braces
    let t = "#[cfg(test)]\npub(crate) mod t {\n fn f() { use crate::b; }\n}\nuse crate::c;\n#[cfg(test)]\nmod m;";
    assert_eq!(used_modules(t), ["c"].map(String::from).into());
    let g: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec!["b"]),
        ("b", vec!["c"]),
        ("c", vec!["a"]),
        ("d", vec!["a"]),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.into_iter().map(String::from).collect()))
    .collect();
    assert_eq!(circle(&g, "a").unwrap(), ["a", "b", "c", "a"]);
    assert!(circle(&g, "d").is_none());
}

/// The functions of `text` longer than `max` lines, as (line, name, lines): from the line of
/// `fn` to the closing brace at its indentation (rustfmt's layout), test modules left out.
fn long_functions(text: &str, max: usize) -> Vec<(usize, String, usize)> {
    let text = without_test_modules(text);
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let sig = [
            "pub ",
            "pub(crate) ",
            "pub(super) ",
            "const ",
            "unsafe ",
            "async ",
        ]
        .iter()
        .fold(t, |s, p| s.strip_prefix(p).unwrap_or(s));
        let Some(name) = sig.strip_prefix("fn ") else {
            continue;
        };
        let name: String = name
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let indent = &l[..l.len() - t.len()];
        // a declaration without a body (a trait's) ends in `;` before any `{`
        let head_end = lines[i..]
            .iter()
            .position(|h| h.contains('{') || h.trim_end().ends_with(';'));
        if head_end.is_some_and(|e| !lines[i + e].contains('{')) {
            continue;
        }
        if lines[i].trim_end().ends_with('}') {
            continue; // a one-line body
        }
        let close = format!("{indent}}}");
        if let Some(e) = lines[i + 1..].iter().position(|c| c.trim_end() == close) {
            let n = e + 2;
            if n > max {
                out.push((i + 1, name, n));
            }
        }
    }
    out
}

#[test]
fn no_function_outside_the_tests_is_over_120_lines() {
    let root = e2e::repo_root();
    let mut long = Vec::new();
    let mut files = 0;
    for c in CRATES {
        let mut fs = Vec::new();
        sources(&root.join(c).join("src"), &mut fs);
        // a bin/ directory too: the process shells are code like any other
        let bin = root.join(c).join("src/bin");
        if bin.is_dir() {
            sources(&bin, &mut fs);
        }
        for f in fs {
            // a module file that is a test module of its parent (`estimator/tests.rs`)
            if f.file_stem().is_some_and(|s| s == "tests") {
                continue;
            }
            files += 1;
            let text = std::fs::read_to_string(&f).unwrap();
            for (line, name, n) in long_functions(&text, 120) {
                long.push(format!("{}:{line}: fn {name}: {n} lines", f.display()));
            }
        }
    }
    assert!(files > 100, "the check read {files} files");
    assert!(long.is_empty(), "{long:#?}");
}

#[test]
fn the_length_check_counts_a_body_and_skips_declarations_and_tests() {
    let body = |n: usize| "    let x = 1;\n".repeat(n);
    let f = format!("pub fn big(a: u8) -> u8 {{\n{}}}\n", body(119));
    assert_eq!(long_functions(&f, 120), vec![(1, "big".to_string(), 121)]);
    let ok = format!("fn fits() {{\n{}}}\n", body(118));
    assert!(long_functions(&ok, 120).is_empty());
    let nested = format!(
        "impl A {{\n    fn m(&self) {{\n    {}    }}\n}}\n",
        body(130)
    );
    assert_eq!(long_functions(&nested, 120)[0].1, "m");
    let decl = format!("trait T {{\n    fn d(&self);\n{}}}\n", body(130));
    assert!(long_functions(&decl, 120).is_empty());
    let test = format!(
        "#[cfg(test)]\nmod tests {{\n    fn t() {{\n{}    }}\n}}\n",
        body(130)
    );
    assert!(long_functions(&test, 120).is_empty());
}
