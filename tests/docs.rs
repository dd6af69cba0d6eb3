//! The documents hold together: every relative link in README.md, ARCHITECTURE.md,
//! TESTING.md, CHANGELOG.md, docs/ and the examples' READMEs reaches a file (and a
//! heading, where it names one), and every `cargo test --test X NAME` they quote names
//! a test target and a test in it.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn markdown_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.file_name()
                .is_some_and(|n| n == "node_modules" || n == "target")
            {
                continue;
            }
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    let mut out: Vec<PathBuf> = ["README.md", "ARCHITECTURE.md", "TESTING.md", "CHANGELOG.md"]
        .iter()
        .map(|f| root().join(f))
        .collect();
    walk(&root().join("docs"), &mut out);
    walk(&root().join("examples"), &mut out);
    out
}

/// Text outside fenced code blocks and inline code spans, line by line.
fn prose(text: &str) -> Vec<(usize, String)> {
    let mut fenced = false;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced || line.starts_with("    ") {
            continue;
        }
        let kept: String = line.split('`').step_by(2).collect::<Vec<_>>().join("");
        out.push((n + 1, kept));
    }
    out
}

/// Code in a document, line by line: fenced and indented blocks whole, inline spans.
fn code_of(text: &str) -> Vec<(usize, String)> {
    let mut fenced = false;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced || line.starts_with("    ") {
            out.push((n + 1, line.to_string()));
        } else {
            out.extend(line.split('`').skip(1).step_by(2).map(|c| (n + 1, c.to_string())));
        }
    }
    out
}

/// The targets of `[text](target)` links in `line`.
fn links(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        if let Some(end) = rest.find(')') {
            out.push(rest[..end].split_whitespace().next().unwrap_or("").to_string());
            rest = &rest[end..];
        }
    }
    out
}

/// GitHub's anchors of a document's headings (`## Two commands` → `two-commands`).
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        }
        if fenced || !line.starts_with('#') {
            continue;
        }
        let title = line.trim_start_matches('#').trim();
        let slug: String = title
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let mut candidate = slug.clone();
        let mut k = 1;
        while seen.contains(&candidate) {
            candidate = format!("{slug}-{k}");
            k += 1;
        }
        seen.insert(candidate);
    }
    seen
}

#[test]
fn every_relative_link_resolves() {
    let mut broken = Vec::new();
    for file in markdown_files() {
        let Ok(text) = std::fs::read_to_string(&file) else {
            broken.push(format!("{}: missing", file.display()));
            continue;
        };
        let dir = file.parent().unwrap();
        for (n, line) in prose(&text) {
            for target in links(&line) {
                if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                    continue;
                }
                let (path, anchor) = match target.split_once('#') {
                    Some((p, a)) => (p, Some(a)),
                    None => (target.as_str(), None),
                };
                let resolved = if path.is_empty() {
                    file.clone()
                } else {
                    dir.join(path)
                };
                let where_ = format!("{}:{n}: ({target})", file.strip_prefix(root()).unwrap().display());
                if !resolved.exists() {
                    broken.push(format!("{where_}: no such file"));
                    continue;
                }
                if let Some(a) = anchor.filter(|_| resolved.extension().is_some_and(|x| x == "md")) {
                    if !anchors(&std::fs::read_to_string(&resolved).unwrap()).contains(a) {
                        broken.push(format!("{where_}: no heading #{a}"));
                    }
                }
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

/// The `#[test]` functions of the test targets whose names match `pattern` (a cargo
/// `--test` name, `*` as a wildcard), and whether any target matched.
fn tests_of(pattern: &str) -> (bool, Vec<String>) {
    let matches = |name: &str| match pattern.split_once('*') {
        Some((a, b)) => name.starts_with(a) && name.ends_with(b) && name.len() >= a.len() + b.len(),
        None => name == pattern,
    };
    let (mut found, mut names) = (false, Vec::new());
    for e in std::fs::read_dir(root().join("tests")).unwrap() {
        let p = e.unwrap().path();
        let stem = p.file_stem().unwrap().to_str().unwrap().to_string();
        let sources: Vec<PathBuf> = if p.extension().is_some_and(|x| x == "rs") {
            vec![p.clone()]
        } else if p.join("main.rs").exists() {
            std::fs::read_dir(&p)
                .unwrap()
                .map(|e| e.unwrap().path())
                .collect()
        } else {
            continue;
        };
        if !matches(&stem) {
            continue;
        }
        found = true;
        for s in sources
            .iter()
            .filter(|s| s.extension().is_some_and(|x| x == "rs"))
        {
            let text = std::fs::read_to_string(s).unwrap();
            let mut after_test = false;
            for line in text.lines().map(str::trim) {
                if line.starts_with("#[test]") {
                    after_test = true;
                } else if after_test {
                    if let Some(rest) = line
                        .strip_prefix("fn ")
                        .or_else(|| line.strip_prefix("async fn "))
                    {
                        names.push(rest.split('(').next().unwrap().to_string());
                        after_test = false;
                    }
                }
            }
        }
    }
    (found, names)
}

#[test]
fn every_quoted_test_command_names_a_test() {
    let mut wrong = Vec::new();
    let mut quoted = 0;
    for file in markdown_files() {
        let Ok(text) = std::fs::read_to_string(&file) else {
            continue;
        };
        for (n, code) in code_of(&text) {
            let mut rest = code.as_str();
            while let Some(i) = rest.find("cargo test") {
                rest = &rest[i + "cargo test".len()..];
                let words: Vec<&str> = rest
                    .split_whitespace()
                    .take_while(|w| *w != "&&" && *w != "|" && *w != ";" && *w != "cargo")
                    .collect();
                let Some(t) = words.iter().position(|w| *w == "--test") else {
                    continue;
                };
                let Some(target) = words.get(t + 1).map(|w| w.trim_matches(['\'', '"'])) else {
                    continue;
                };
                quoted += 1;
                let where_ = format!("{}:{n}", file.strip_prefix(root()).unwrap().display());
                let (found, names) = tests_of(target);
                if !found {
                    wrong.push(format!("{where_}: no test target `{target}`"));
                    continue;
                }
                let filter = words[t + 2..]
                    .iter()
                    .take_while(|w| **w != "--")
                    .find(|w| !w.starts_with('-'));
                if let Some(f) = filter.map(|w| w.trim_matches(['\'', '"'])) {
                    if !names.iter().any(|n| n.contains(f)) {
                        wrong.push(format!("{where_}: no test `{f}` in `{target}`"));
                    }
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "quoted test commands that name no test:\n{}",
        wrong.join("\n")
    );
    assert!(quoted > 0, "no `cargo test --test` quoted in the documents");
}

#[test]
fn the_readme_is_a_front_door() {
    let lines = std::fs::read_to_string(root().join("README.md"))
        .unwrap()
        .lines()
        .count();
    assert!(
        lines <= 300,
        "README.md has {lines} lines; details belong in docs/"
    );
}

#[test]
fn anchors_and_links_are_read_as_github_does() {
    let a = anchors("# ergostream\n## The two commands\n## Files, and rules\n## Files, and rules\n");
    assert!(
        a.contains("the-two-commands") && a.contains("files-and-rules") && a.contains("files-and-rules-1")
    );
    assert_eq!(
        links("see [a](docs/x.md#y) and [b](https://e.org)"),
        ["docs/x.md#y", "https://e.org"]
    );
}
