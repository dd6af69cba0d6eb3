//! The layer table of ARCHITECTURE.md held against the code: every `crate::` and
//! `ergostream::` path in `src/` names a folder of a lower layer, or its own.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Folder (or loose file's stem) → layer, from the rows `| N | `a`, `b` | ... |`.
fn layers() -> BTreeMap<String, u32> {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let (Some(layer), Some(folders)) = (cells.get(1).and_then(|c| c.parse::<u32>().ok()), cells.get(2))
        else {
            continue;
        };
        for name in folders.split('`').skip(1).step_by(2) {
            assert!(
                out.insert(name.to_string(), layer).is_none(),
                "{name} in two layers"
            );
        }
    }
    assert!(out.len() > 10, "no layer table found in ARCHITECTURE.md");
    out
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

/// `line` without string literals and without its comment.
fn code_of(line: &str) -> String {
    let mut out = String::new();
    let (mut in_str, mut prev) = (false, ' ');
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        if in_str {
            if c == '"' && prev != '\\' {
                in_str = false;
            }
            prev = if prev == '\\' && c == '\\' { ' ' } else { c };
            continue;
        }
        match c {
            '"' => in_str = true,
            '/' if chars.peek() == Some(&'/') => break,
            _ => out.push(c),
        }
        prev = c;
    }
    out
}

/// The top-level modules that `code` names through `crate::` or `ergostream::`.
fn named_modules(code: &str) -> Vec<&str> {
    let mut out = Vec::new();
    for prefix in ["crate::", "ergostream::"] {
        let mut rest = code;
        while let Some(i) = rest.find(prefix) {
            let before = rest[..i].chars().next_back();
            rest = &rest[i + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                continue;
            }
            let end = rest
                .find(|c: char| !(c.is_alphanumeric() || c == '_'))
                .unwrap_or(rest.len());
            if end > 0 {
                out.push(&rest[..end]);
            }
        }
    }
    out
}

#[test]
fn no_folder_imports_from_its_own_layer_or_above() {
    let layers = layers();
    let src = root().join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut wrong = Vec::new();
    for file in &files {
        let rel = file.strip_prefix(&src).unwrap();
        let first = rel.components().next().unwrap().as_os_str().to_str().unwrap();
        let module = first.strip_suffix(".rs").unwrap_or(first);
        let module = if module == "main" { "cli" } else { module };
        if module == "lib" {
            continue;
        }
        let Some(&layer) = layers.get(module) else {
            wrong.push(format!(
                "src/{}: `{module}` is in no layer of ARCHITECTURE.md",
                rel.display()
            ));
            continue;
        };
        let text = std::fs::read_to_string(file).unwrap();
        for (n, line) in text.lines().enumerate() {
            if line.trim_start().starts_with("//") {
                continue;
            }
            for target in named_modules(&code_of(line)) {
                if target == module {
                    continue;
                }
                match layers.get(target) {
                    Some(&t) if t < layer => {}
                    Some(&t) => wrong.push(format!(
                        "src/{}:{}: `{module}` (layer {layer}) uses `{target}` (layer {t})",
                        rel.display(),
                        n + 1
                    )),
                    None => wrong.push(format!(
                        "src/{}:{}: `{target}` is in no layer of ARCHITECTURE.md",
                        rel.display(),
                        n + 1
                    )),
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "imports against the layers:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn every_source_folder_has_a_layer() {
    let layers = layers();
    for e in std::fs::read_dir(root().join("src")).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        let module = name.strip_suffix(".rs").unwrap_or(&name);
        if matches!(module, "lib" | "main") {
            continue;
        }
        assert!(
            layers.contains_key(module),
            "src/{name} is in no layer of ARCHITECTURE.md"
        );
    }
    assert_eq!(
        layers.get("proto"),
        Some(&0),
        "the wire types are the lowest layer"
    );
}

#[test]
fn the_scanner_sees_paths_and_skips_strings_and_comments() {
    assert_eq!(
        named_modules(&code_of(
            r#"use crate::ipc::{A, B}; let s = "ergostream::alerts"; // crate::cli"#
        )),
        ["ipc"]
    );
    assert_eq!(
        named_modules(&code_of("x: ergostream::model::Model, y: my_crate::z")),
        ["model"]
    );
}
