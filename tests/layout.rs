//! The source layout the README states: no source file over 800 lines (tests excluded), and
//! no import circle between the modules of a crate (a module that reaches a sibling, or a
//! sibling's descendant, through `crate::` or `super::` paths is an edge; a circle of such
//! edges fails, with its modules named).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The workspace's crates: (name, source root).
const CRATES: [(&str, &str); 6] = [
    ("excavator", "src"),
    ("excavator-env", "env/src"),
    ("excavator-baselines", "baselines/src"),
    ("excavator-protocol", "protocol/src"),
    ("excavator-server", "server/src"),
    ("excavator-identify", "identify/src"),
];

/// The most lines a source file may have (tests excluded).
const MAX_LINES: usize = 800;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// A file that holds only tests: under a `tests/` folder or named `tests.rs`.
fn is_test_file(rel: &Path) -> bool {
    rel.components().any(|c| c.as_os_str() == "tests") || rel.ends_with("tests.rs")
}

/// The module path of a file relative to its crate's `src/`: `lib.rs` and `main.rs` are
/// the root, `a/mod.rs` and `a.rs` are `a`.
fn module_of(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if !matches!(stem, "mod" | "lib" | "main") {
        parts.push(stem.to_owned());
    }
    parts
}

/// The text with comments and string literals blanked out, so that a doc comment naming
/// `crate::x` is no edge.
fn code_only(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
                i += 1;
            }
            i += 2;
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.push(' ');
        } else if b[i] == b'\'' && b.get(i + 2) == Some(&b'\'') {
            i += 3; // a char literal such as '{'
        } else {
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
}

fn ident_at(s: &str) -> Option<(&str, &str)> {
    let end = s
        .find(|c: char| !(c.is_alphanumeric() || c == '_'))
        .unwrap_or(s.len());
    (end > 0).then(|| (&s[..end], &s[end..]))
}

/// The paths a `use` tree or an expression path names after `prefix::`: `a::b`, and for
/// `{a::x, b}` each entry.
fn paths_after(rest: &str) -> Vec<Vec<String>> {
    let rest = rest.trim_start();
    if let Some(inner) = rest.strip_prefix('{') {
        let mut depth = 1;
        let mut entries = vec![String::new()];
        for c in inner.chars() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 1 => {
                    entries.push(String::new());
                    continue;
                }
                _ => {}
            }
            if depth == 0 {
                break;
            }
            entries.last_mut().unwrap().push(c);
        }
        return entries.iter().flat_map(|e| paths_after(e.trim())).collect();
    }
    let mut path = Vec::new();
    let mut s = rest;
    while let Some((id, tail)) = ident_at(s) {
        path.push(id.to_owned());
        match tail.strip_prefix("::") {
            Some(t) if !t.starts_with('{') => s = t,
            Some(t) => {
                return paths_after(t)
                    .into_iter()
                    .map(|p| path.iter().cloned().chain(p).collect())
                    .collect()
            }
            None => break,
        }
    }
    vec![path]
}

/// Every module path a file's code names through `crate::` or `super::`.
fn references(code: &str, here: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let bytes = code.as_bytes();
    for (i, _) in code.match_indices("crate::") {
        if i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_') {
            continue;
        }
        out.extend(paths_after(&code[i + 7..]));
    }
    for (i, _) in code.match_indices("super::") {
        if i > 0
            && (bytes[i - 1].is_ascii_alphanumeric()
                || bytes[i - 1] == b'_'
                || bytes[i - 1] == b':')
        {
            continue;
        }
        // `super` of `a/b.rs` and of `a/b/mod.rs` alike is `a`.
        let mut base: Vec<String> = here.to_vec();
        base.pop();
        let mut s = &code[i + 7..];
        while let Some(t) = s.strip_prefix("super::") {
            base.pop();
            s = t;
        }
        for p in paths_after(s) {
            out.push(base.iter().cloned().chain(p).collect());
        }
    }
    out
}

#[test]
fn no_source_file_is_over_800_lines() {
    let mut long = Vec::new();
    for (_, src) in CRATES {
        let dir = root().join(src);
        let mut files = Vec::new();
        rust_files(&dir, &mut files);
        for f in files {
            let rel = f.strip_prefix(&dir).unwrap();
            if is_test_file(rel) {
                continue;
            }
            let n = std::fs::read_to_string(&f).unwrap().lines().count();
            if n > MAX_LINES {
                long.push(format!("{} ({n} lines)", f.display()));
            }
        }
    }
    assert!(long.is_empty(), "over {MAX_LINES} lines: {long:?}");
}

/// The modules of one crate and the edges between modules that are not nested in each
/// other.
fn module_graph(src: &str) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let dir = root().join(src);
    let mut files = Vec::new();
    rust_files(&dir, &mut files);
    let mut modules: BTreeMap<Vec<String>, String> = BTreeMap::new();
    for f in &files {
        let rel = f.strip_prefix(&dir).unwrap();
        if is_test_file(rel) {
            continue;
        }
        let code = code_only(&std::fs::read_to_string(f).unwrap());
        // Code under `#[cfg(test)]` at the end of a file is the file's tests.
        let code = match code.find("#[cfg(test)]") {
            Some(k) => code[..k].to_owned(),
            None => code,
        };
        modules.insert(module_of(rel), code);
    }
    let nested = |a: &[String], b: &[String]| a.starts_with(b) || b.starts_with(a);
    let mut graph: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (m, code) in &modules {
        let edges = graph.entry(m.clone()).or_default();
        for mut p in references(code, m) {
            // The longest known module that the path starts with.
            while !p.is_empty() && !modules.contains_key(&p) {
                p.pop();
            }
            if !nested(m, &p) {
                edges.insert(p);
            }
        }
    }
    graph
}

/// A circle in `graph`, if any, as its modules in order.
fn find_circle(graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Option<Vec<String>> {
    fn visit(
        m: &Vec<String>,
        graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        state: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
    ) -> Option<Vec<String>> {
        state.insert(m.clone(), 1);
        stack.push(m.clone());
        for n in graph.get(m).into_iter().flatten() {
            match state.get(n).copied().unwrap_or(0) {
                1 => {
                    let k = stack.iter().position(|x| x == n).unwrap();
                    let mut c: Vec<String> = stack[k..].iter().map(|x| x.join("::")).collect();
                    c.push(n.join("::"));
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(n, graph, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(m.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in graph.keys() {
        if state.get(m).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(m, graph, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn no_import_circle_between_modules() {
    for (name, src) in CRATES {
        let g = module_graph(src);
        assert!(g.len() > 1, "{name}: no modules found under {src}");
        if let Some(c) = find_circle(&g) {
            panic!("{name}: import circle {}", c.join(" -> "));
        }
    }
}

/// The check finds a circle where there is one (the one `src/plot.rs` and
/// `src/simulate.rs` had), and none in a chain.
#[test]
fn the_circle_check_finds_a_circle() {
    let m = |s: &str| -> Vec<String> { s.split("::").map(str::to_owned).collect() };
    let mut g: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    let refs = |code: &str, here: &str| -> BTreeSet<Vec<String>> {
        references(code, &m(here))
            .into_iter()
            .map(|mut p| {
                p.truncate(1);
                p
            })
            .collect()
    };
    g.insert(m("plot"), refs("use crate::simulate::Row;", "plot"));
    g.insert(
        m("simulate"),
        refs("fn f() { crate::plot::simulation(&rows) }", "simulate"),
    );
    assert_eq!(
        find_circle(&g),
        Some(vec!["plot".into(), "simulate".into(), "plot".into()])
    );
    g.insert(
        m("simulate"),
        refs("use super::{eval, reference::Line};", "simulate"),
    );
    g.insert(m("eval"), BTreeSet::new());
    g.insert(m("reference"), BTreeSet::new());
    assert_eq!(find_circle(&g), None);
}

/// The `mod` names a test binary's root declares (`mod x;` lines of its code).
fn declared_modules(main: &str) -> BTreeSet<String> {
    code_only(main)
        .lines()
        .filter_map(|l| l.trim().strip_prefix("mod "))
        .filter_map(|r| r.strip_suffix(';'))
        .map(|r| r.trim().to_owned())
        .collect()
}

/// Every crate with one integration-test binary (`autotests = false`, `tests/main.rs`)
/// declares each file of its `tests/` folder as a module there: cargo builds no binary of
/// its own for such a file, so an undeclared one would compile nowhere and never run.
#[test]
fn every_integration_test_file_is_in_its_crates_test_binary() {
    let mut missing = Vec::new();
    let mut binaries = 0;
    for (_, src) in CRATES {
        let tests = root().join(src).parent().unwrap().join("tests");
        let Ok(main) = std::fs::read_to_string(tests.join("main.rs")) else {
            continue;
        };
        binaries += 1;
        let declared = declared_modules(&main);
        for e in std::fs::read_dir(&tests).unwrap() {
            let p = e.unwrap().path();
            let stem = p.file_stem().unwrap().to_string_lossy().into_owned();
            if p.extension().is_some_and(|x| x == "rs")
                && stem != "main"
                && !declared.contains(&stem)
            {
                missing.push(p.display().to_string());
            }
        }
    }
    assert!(binaries >= 5, "only {binaries} crates have tests/main.rs");
    assert!(
        missing.is_empty(),
        "test files no binary declares (add `mod x;` to the folder's main.rs): {missing:?}"
    );
}

/// The tracked text files (`git ls-files`), or `None` outside a git checkout.
fn tracked_text_files() -> Option<Vec<PathBuf>> {
    let out = std::process::Command::new("git")
        .args(["ls-files", "-z"])
        .current_dir(root())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let text = [
        "rs", "py", "md", "toml", "sh", "json", "csv", "ts", "js", "html",
    ];
    Some(
        out.stdout
            .split(|b| *b == 0)
            .filter(|p| !p.is_empty())
            .map(|p| root().join(String::from_utf8_lossy(p).as_ref()))
            .filter(|p| {
                p.extension().is_some_and(|x| text.iter().any(|t| x == *t))
                    || p.file_name().is_some_and(|n| n == "Makefile")
            })
            .collect(),
    )
}

/// Where `text` names an issue of the tracker by number ("issue 18", "issues 20 and 21",
/// "item 10"): the words as found.
fn tracker_references(text: &str) -> Vec<String> {
    let lower = text.to_lowercase();
    let words: Vec<&str> = lower
        .split(|c: char| !(c.is_alphanumeric() || c == '\''))
        .filter(|w| !w.is_empty())
        .collect();
    let mut found = Vec::new();
    for w in words.windows(2) {
        let named = matches!(w[0], "issue" | "issues" | "issue's" | "item" | "items");
        let number = w[1]
            .trim_end_matches("'s")
            .chars()
            .all(|c| c.is_ascii_digit());
        if named && number {
            found.push(format!("{} {}", w[0], w[1]));
        }
    }
    found
}

/// Nothing in the repository points outside it: no file names an issue of the tracker by
/// its number (a change is named by what it was, and the tracker is not in the tree).
#[test]
fn no_file_names_an_issue_by_number() {
    let Some(files) = tracked_text_files() else {
        eprintln!("not a git checkout: skipped");
        return;
    };
    assert!(files.len() > 50, "only {} tracked text files", files.len());
    let mut hits = Vec::new();
    // This file's own examples of the forms it finds.
    let this = root().join("tests/layout.rs");
    for f in files.into_iter().filter(|f| *f != this) {
        let Ok(text) = std::fs::read_to_string(&f) else {
            continue;
        };
        for (n, line) in text.lines().enumerate() {
            for r in tracker_references(line) {
                hits.push(format!(
                    "{}:{}: {r}",
                    f.strip_prefix(root()).unwrap().display(),
                    n + 1
                ));
            }
        }
    }
    assert!(
        hits.is_empty(),
        "issue numbers in the tree:\n{}",
        hits.join("\n")
    );
}

/// The check finds the forms the tree had ("issue 18", "Issue 20's", "item 10", "issues
/// 28 and 31") and leaves other numbers alone.
#[test]
fn the_tracker_check_finds_issue_numbers() {
    assert_eq!(
        tracker_references("before issue 18's plant"),
        ["issue 18's"]
    );
    assert_eq!(tracker_references("Issue 20: the p99"), ["issue 20"]);
    assert_eq!(tracker_references("with item 10's gains"), ["item 10's"]);
    assert_eq!(tracker_references("(issues 28 and 31)"), ["issues 28"]);
    assert!(tracker_references("an issue with 18 sessions; item list; 10 items").is_empty());
}
