//! The house's rules, read from the source: imports point down the floors, and no source file
//! reaches 700 lines.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// Each top-level module and its floor: a module may use its own floor and the ones below.
const FLOORS: &[(&str, u32)] = &[
    ("mujoco", 0),
    ("rng", 0),
    ("store", 1),
    ("env", 2),
    ("buffer", 3),
    ("agent", 4),
    ("system", 5),
    ("bench", 6),
    ("experiment", 6),
    ("cli", 7),
];

const MAX_LINES: usize = 700;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The top-level module a file under src/ belongs to (src/lib.rs and src/main.rs: none).
fn module_of(file: &Path) -> Option<String> {
    let rel = file.strip_prefix(root().join("src")).unwrap();
    let first = rel.components().next()?.as_os_str().to_str()?.to_string();
    let name = first.trim_end_matches(".rs").to_string();
    (name != "lib" && name != "main").then_some(name)
}

/// Every `crate::<module>` a source text names.
fn crate_uses(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("crate::") {
        let after = &rest[at + "crate::".len()..];
        let name: String = after
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if !name.is_empty() {
            found.push(name);
        }
        rest = after;
    }
    found
}

#[test]
fn every_top_level_module_has_a_floor() {
    let floors: BTreeMap<_, _> = FLOORS.iter().copied().collect();
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    for file in &files {
        if let Some(module) = module_of(file) {
            assert!(
                floors.contains_key(module.as_str()),
                "{}: module `{module}` has no floor in tests/house/layers.rs",
                file.display()
            );
        }
    }
}

#[test]
fn imports_point_down() {
    let floors: BTreeMap<_, _> = FLOORS.iter().copied().collect();
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    let mut wrong = Vec::new();
    for file in &files {
        let Some(module) = module_of(file) else {
            continue;
        };
        let Some(&own) = floors.get(module.as_str()) else {
            continue;
        };
        let text = fs::read_to_string(file).unwrap();
        for used in crate_uses(&text) {
            if let Some(&floor) = floors.get(used.as_str()) {
                if floor > own {
                    wrong.push(format!(
                        "{} (floor {own}) uses crate::{used} (floor {floor})",
                        file.display()
                    ));
                }
            }
        }
    }
    wrong.sort();
    wrong.dedup();
    assert!(
        wrong.is_empty(),
        "imports pointing up:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_checker_sees_an_upward_import() {
    assert_eq!(
        crate_uses("use crate::experiment::run::Status;\nlet x = crate::rng::Stream::new();"),
        ["experiment", "rng"]
    );
}

#[test]
fn source_files_stay_under_the_limit() {
    let mut files = Vec::new();
    for dir in ["src", "tests", "python/src"] {
        let dir = root().join(dir);
        if dir.exists() {
            rust_files(&dir, &mut files);
        }
    }
    let mut long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let lines = fs::read_to_string(f).unwrap().lines().count();
            (lines >= MAX_LINES).then(|| format!("{}: {lines} lines", f.display()))
        })
        .collect();
    long.sort();
    assert!(
        long.is_empty(),
        "files of {MAX_LINES} lines or more:\n{}",
        long.join("\n")
    );
}

/// The numerics under the learners know none of them: a file under src/agent/nn/ or
/// src/agent/simd/ names no `crate::agent::` path outside those two folders (and no
/// `super::super`, which would reach past them).
#[test]
fn agent_numerics_import_no_learner() {
    let mut files = Vec::new();
    for dir in ["nn", "simd"] {
        rust_files(&root().join("src/agent").join(dir), &mut files);
    }
    assert!(
        !files.is_empty(),
        "no files under src/agent/nn and src/agent/simd"
    );
    let mut wrong = Vec::new();
    for file in &files {
        let text = fs::read_to_string(file).unwrap();
        let mut rest = text.as_str();
        while let Some(at) = rest.find("crate::agent::") {
            let after = &rest[at + "crate::agent::".len()..];
            let name: String = after
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if name != "nn" && name != "simd" {
                wrong.push(format!("{} uses crate::agent::{name}", file.display()));
            }
            rest = after;
        }
        if text.contains("super::super") {
            wrong.push(format!("{} uses super::super", file.display()));
        }
    }
    wrong.sort();
    wrong.dedup();
    assert!(
        wrong.is_empty(),
        "agent/nn and agent/simd reaching outside themselves:\n{}",
        wrong.join("\n")
    );
}

/// The module path of a file under src/ (`crate`, `crate::env`, `crate::env::oracle`).
fn module_path(file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(root().join("src")).unwrap();
    let mut path = vec!["crate".to_string()];
    for part in rel.iter() {
        let part = part.to_str().unwrap().trim_end_matches(".rs");
        if !["mod", "lib", "main"].contains(&part) {
            path.push(part.to_string());
        }
    }
    path
}

/// The leading identifier of `s` (after white space).
fn ident(s: &str) -> String {
    s.trim_start()
        .chars()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
        .collect()
}

/// Every module path a source text names through `crate::`, `super::` or `self::`, resolved
/// against the file's own path `own`; a `{...}` group adds each of its items' first name.
fn named_paths(text: &str, own: &[String]) -> Vec<Vec<String>> {
    let mut found = Vec::new();
    for (at, _) in text.match_indices("::") {
        let before = &text[..at];
        let word = before
            .rfind(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .map_or(0, |i| i + 1);
        let start = match before[word..].as_ref() {
            "crate" => vec!["crate".to_string()],
            "super" | "self" if before[..word].ends_with("::") => continue,
            "super" => own[..own.len().saturating_sub(1)].to_vec(),
            "self" => own.to_vec(),
            _ => continue,
        };
        let mut path = start;
        let mut rest = &text[at + 2..];
        while rest.starts_with("super::") {
            path.pop();
            rest = &rest["super::".len()..];
        }
        loop {
            let name = ident(rest);
            if name.is_empty() {
                break;
            }
            path.push(name.clone());
            rest = &rest[name.len()..];
            match rest.strip_prefix("::") {
                Some(r) => rest = r,
                None => break,
            }
        }
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut item_start = true;
            for (i, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    _ if item_start && !c.is_whitespace() => {
                        item_start = false;
                        let name = ident(&group[i..]);
                        if !name.is_empty() && name != "self" {
                            found.push([path.clone(), vec![name]].concat());
                        }
                    }
                    _ => {}
                }
            }
        }
        found.push(path);
    }
    found
}

/// Who names whom among the modules directly inside `dir` (its files and subfolders, each
/// subfolder with everything under it): the `crate::`, `super::` and `self::` paths their files
/// name.
fn edges_in(dir: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    rust_files(dir, &mut files);
    let base = module_path(&dir.join("mod.rs"));
    let node_of = |name: &str| {
        let file = dir.join(format!("{name}.rs"));
        (dir.join(name).is_dir() || (file.exists() && !["mod", "lib", "main"].contains(&name)))
            .then(|| name.to_string())
    };
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in &files {
        let own = module_path(file);
        let Some(from) = own.get(base.len()).and_then(|n| node_of(n)) else {
            continue;
        };
        let text = fs::read_to_string(file).unwrap();
        for path in named_paths(&text, &own) {
            if path.len() > base.len() && path[..base.len()] == base[..] {
                if let Some(to) = node_of(&path[base.len()]).filter(|to| *to != from) {
                    edges.entry(from.clone()).or_default().insert(to);
                }
            }
        }
    }
    edges
}

/// The first cycle of a graph, as `a -> b -> a`.
fn first_cycle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<String> {
    fn visit(
        node: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        stack: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<String> {
        if let Some(at) = stack.iter().position(|n| n == node) {
            return Some([&stack[at..], &[node.to_string()]].concat().join(" -> "));
        }
        if !done.insert(node.to_string()) {
            return None;
        }
        stack.push(node.to_string());
        for next in edges.get(node).into_iter().flatten() {
            if let Some(cycle) = visit(next, edges, stack, done) {
                return Some(cycle);
            }
        }
        stack.pop();
        None
    }
    let mut done = BTreeSet::new();
    edges
        .keys()
        .find_map(|n| visit(n, edges, &mut Vec::new(), &mut done))
}

#[test]
fn no_import_cycle_between_the_files_of_a_folder() {
    let src = root().join("src");
    let mut dirs = vec![src.clone()];
    let mut i = 0;
    while i < dirs.len() {
        for entry in fs::read_dir(&dirs[i]).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                dirs.push(path);
            }
        }
        i += 1;
    }
    let mut wrong = Vec::new();
    for dir in &dirs {
        let edges = edges_in(dir);
        let folder = dir
            .strip_prefix(&src)
            .unwrap()
            .to_string_lossy()
            .into_owned();
        if let Some(cycle) = first_cycle(&edges) {
            wrong.push(format!("src/{folder}: {cycle}"));
        }
    }
    wrong.sort();
    assert!(
        wrong.is_empty(),
        "import cycles inside a folder:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_checker_sees_a_cycle() {
    let graph = |pairs: &[(&str, &str)]| {
        let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in pairs {
            g.entry(a.to_string()).or_default().insert(b.to_string());
        }
        g
    };
    let cycle = graph(&[("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")]);
    assert_eq!(first_cycle(&cycle).as_deref(), Some("a -> b -> c -> a"));
    assert_eq!(
        first_cycle(&graph(&[("a", "b"), ("a", "c"), ("b", "c")])),
        None
    );
}

#[test]
fn the_checker_resolves_crate_super_and_groups() {
    let own: Vec<String> = ["crate", "env", "tasks", "push_button"]
        .map(String::from)
        .to_vec();
    let text = "use super::Registered;\nuse super::super::oracle::{self, Script};\n\
                use crate::env::{panda::Panda, Env};\nlet p = my_super::x;";
    let paths: Vec<String> = named_paths(text, &own)
        .iter()
        .map(|p| p.join("::"))
        .collect();
    assert_eq!(
        paths,
        [
            "crate::env::tasks::Registered",
            "crate::env::oracle::Script",
            "crate::env::oracle",
            "crate::env::panda",
            "crate::env::Env",
            "crate::env",
        ]
    );
}

/// Longest function body a source file under src/ may hold, in lines (signature to closing brace).
const MAX_FUNCTION_LINES: usize = 100;

/// `text` with comments, strings and character literals blanked (newlines kept), so that the
/// braces left are the code's.
fn code_only(text: &str) -> String {
    let chars: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let blank = |c: char| if c == '\n' { '\n' } else { ' ' };
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                out.push(' ');
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            while i < chars.len() && !(chars[i] == '*' && chars.get(i + 1) == Some(&'/')) {
                out.push(blank(chars[i]));
                i += 1;
            }
            out.push_str("  ");
            i += 2;
        } else if c == 'r' && (next == Some('"') || next == Some('#')) {
            // A raw string: r"..." or r#"..."#.
            let hashes = chars[i + 1..].iter().take_while(|&&h| h == '#').count();
            if chars.get(i + 1 + hashes) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            let close: Vec<char> = std::iter::once('"')
                .chain("#".repeat(hashes).chars())
                .collect();
            i += 2 + hashes;
            out.push_str(&" ".repeat(2 + hashes));
            while i < chars.len() && !chars[i..].starts_with(&close) {
                out.push(blank(chars[i]));
                i += 1;
            }
            out.push_str(&" ".repeat(close.len()));
            i += close.len();
        } else if c == '"' {
            out.push(' ');
            i += 1;
            while i < chars.len() && chars[i] != '"' {
                if chars[i] == '\\' {
                    out.push(' ');
                    i += 1;
                }
                if i < chars.len() {
                    out.push(blank(chars[i]));
                    i += 1;
                }
            }
            out.push(' ');
            i += 1;
        } else if c == '\'' && (chars.get(i + 2) == Some(&'\'') || next == Some('\\')) {
            // A character literal ('{', '\n', '\''); a lifetime ('a) has no closing quote.
            let len = if next == Some('\\') {
                chars[i + 2..]
                    .iter()
                    .position(|&q| q == '\'')
                    .map_or(1, |p| p + 3)
            } else {
                3
            };
            out.push_str(&" ".repeat(len));
            i += len;
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

/// Every function with a body in `text`: (first line, name, lines from `fn` to its closing brace).
fn function_lengths(text: &str) -> Vec<(usize, String, usize)> {
    let code = code_only(text);
    let bytes = code.as_bytes();
    let mut found = Vec::new();
    let mut at = 0;
    while let Some(pos) = code[at..].find("fn ") {
        let start = at + pos;
        at = start + 3;
        let before = start.checked_sub(1).map(|b| bytes[b]);
        if before.is_some_and(|b| b.is_ascii_alphanumeric() || b == b'_') {
            continue;
        }
        let name: String = code[at..]
            .trim_start()
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() {
            continue;
        }
        let Some(open) = code[at..].find(['{', ';']).map(|p| at + p) else {
            break;
        };
        if bytes[open] == b';' {
            continue;
        }
        let mut depth = 0usize;
        let mut close = open;
        for (i, b) in bytes.iter().enumerate().skip(open) {
            match b {
                b'{' => depth += 1,
                b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        close = i;
                        break;
                    }
                }
                _ => {}
            }
        }
        let line = code[..start].matches('\n').count() + 1;
        let lines = code[start..=close].matches('\n').count() + 1;
        found.push((line, name, lines));
    }
    found
}

#[test]
fn functions_stay_under_the_limit() {
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    files.sort();
    let mut long = Vec::new();
    for file in &files {
        let text = fs::read_to_string(file).unwrap();
        let rel = file.strip_prefix(root()).unwrap().display().to_string();
        for (line, name, lines) in function_lengths(&text) {
            if lines > MAX_FUNCTION_LINES {
                long.push(format!("{rel}:{line} {name}, {lines} lines"));
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions of more than {MAX_FUNCTION_LINES} lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn the_checker_sees_a_long_function() {
    let body = "    let x = 1;\n".repeat(MAX_FUNCTION_LINES);
    let text = format!(
        "/// fn fake() {{\nfn short() -> char {{ '{{' }}\nconst S: &str = \"}}\";\n\
         pub(crate) fn long<'a>(s: &'a str) {{\n    let t = r#\"{{\"#;\n{body}}}\n\
         trait T {{\n    fn declared(&self);\n}}\n"
    );
    assert_eq!(
        function_lengths(&text),
        [
            (2, "short".to_string(), 1),
            (4, "long".to_string(), MAX_FUNCTION_LINES + 3)
        ]
    );
}
