//! The layout the project holds to, checked on its sources: no file of any
//! crate imports a file that imports it back (directly or round a longer
//! circle), and every public module of the core is named in
//! ARCHITECTURE.md (so the map of the code stays the code's).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every `.rs` file under `dir`.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The module path of a file of the crate whose sources are in `src`
/// (`lib.rs` and `main.rs` are the root; `a/mod.rs` is `a`).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let relative = file.strip_prefix(src).expect("a file of the crate");
    let mut parts: Vec<String> = relative
        .iter()
        .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The file that holds module `path` of the crate, or the deepest module
/// of it that has a file (an item inside it).
fn file_of(src: &Path, path: &[String], root: &Path) -> Option<PathBuf> {
    let mut dir = src.to_path_buf();
    let mut found = root.to_path_buf();
    for segment in path {
        let file = dir.join(format!("{segment}.rs"));
        let folder = dir.join(segment).join("mod.rs");
        if file.is_file() {
            found = file;
        } else if folder.is_file() {
            found = folder;
        } else {
            break;
        }
        dir = dir.join(segment);
    }
    Some(found)
}

/// The code of a file without its comments and string literals (a doc
/// comment naming `crate::x` is not an import).
fn code_of(text: &str) -> String {
    // A file's own unit tests sit in a `mod tests` at its end, where
    // `super` is the file itself.
    let text = match text.find("#[cfg(test)]\nmod tests") {
        Some(at) => &text[..at],
        None => text,
    };
    let text = text.replace("'\"'", "' '");
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let code = match line.find("//") {
            Some(i) => &line[..i],
            None => line,
        };
        let mut in_string = false;
        let mut previous = ' ';
        for c in code.chars() {
            if c == '"' && previous != '\\' {
                in_string = !in_string;
            } else if !in_string {
                out.push(c);
            }
            previous = c;
        }
        out.push('\n');
    }
    out
}

/// The module paths a file's code names: `crate::…`, `super::…`,
/// `self::…`, a child module's `name::…` (`children`), and the brace
/// groups expanded one level (`a::{b, c::d}`).
fn referenced_paths(code: &str, module: &[String], children: &[String]) -> Vec<Vec<String>> {
    let tokens: Vec<char> = code.chars().collect();
    let mut paths = Vec::new();
    let is_ident = |c: char| c.is_alphanumeric() || c == '_';
    let mut i = 0;
    while i < tokens.len() {
        let starts_word = i == 0 || !(is_ident(tokens[i - 1]) || tokens[i - 1] == ':');
        if !starts_word || !is_ident(tokens[i]) {
            i += 1;
            continue;
        }
        // Read a path a::b::c, then an optional {…} group.
        let mut segments: Vec<String> = Vec::new();
        let mut j = i;
        loop {
            let begin = j;
            while j < tokens.len() && is_ident(tokens[j]) {
                j += 1;
            }
            segments.push(tokens[begin..j].iter().collect());
            if j + 2 < tokens.len() && tokens[j] == ':' && tokens[j + 1] == ':' {
                j += 2;
                if j < tokens.len() && is_ident(tokens[j]) {
                    continue;
                }
            }
            break;
        }
        let mut group: Vec<Vec<String>> = vec![vec![]];
        if j < tokens.len() && tokens[j] == '{' {
            let mut depth = 0;
            let mut k = j;
            let mut item = String::new();
            let mut items = Vec::new();
            while k < tokens.len() {
                match tokens[k] {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    ',' if depth == 1 => items.push(std::mem::take(&mut item)),
                    c if depth >= 1 && !c.is_whitespace() => item.push(c),
                    _ => {}
                }
                k += 1;
            }
            items.push(item);
            group = items
                .into_iter()
                .filter(|s| !s.is_empty())
                .map(|s| {
                    s.split("::")
                        .take_while(|p| !p.starts_with('{'))
                        .map(str::to_string)
                        .collect()
                })
                .collect();
        }
        let absolute = match segments.first().map(String::as_str) {
            // (`pub(crate)` names no module.)
            Some("crate") if segments.len() > 1 || group != vec![Vec::<String>::new()] => {
                Some(segments[1..].to_vec())
            }
            Some("super") => {
                let mut base = module.to_vec();
                let mut rest = &segments[..];
                while rest.first().is_some_and(|s| s == "super") {
                    base.pop();
                    rest = &rest[1..];
                }
                base.extend(rest.iter().cloned());
                Some(base)
            }
            Some("self") if segments.len() > 1 => {
                let mut base = module.to_vec();
                base.extend(segments[1..].iter().cloned());
                Some(base)
            }
            Some(first) if segments.len() > 1 && children.iter().any(|c| c == first) => {
                let mut base = module.to_vec();
                base.extend(segments.iter().cloned());
                Some(base)
            }
            _ => None,
        };
        if let Some(base) = absolute {
            for tail in &group {
                let mut path = base.clone();
                path.extend(tail.iter().filter(|s| *s != "self").cloned());
                paths.push(path);
            }
        }
        i = j.max(i + 1);
    }
    paths
}

/// The modules with a file of their own below `module`.
fn child_modules(src: &Path, module: &[String]) -> Vec<String> {
    let dir = module.iter().fold(src.to_path_buf(), |d, m| d.join(m));
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|entry| {
            let path = entry.path();
            let name = path.file_stem()?.to_string_lossy().to_string();
            let is_module = (path.is_file() && path.extension().is_some_and(|e| e == "rs"))
                || path.join("mod.rs").is_file();
            (is_module && !matches!(name.as_str(), "mod" | "lib" | "main")).then_some(name)
        })
        .collect()
}

/// The file-level import graph of the crate whose sources are in `src`.
fn import_graph(src: &Path) -> BTreeMap<PathBuf, BTreeSet<PathBuf>> {
    let root = if src.join("lib.rs").is_file() {
        src.join("lib.rs")
    } else {
        src.join("main.rs")
    };
    let mut graph = BTreeMap::new();
    for file in rust_files(src) {
        if file.components().any(|c| c.as_os_str() == "bin") {
            continue;
        }
        let text = std::fs::read_to_string(&file).expect("readable source");
        let module = module_of(src, &file);
        let children = child_modules(src, &module);
        let mut edges = BTreeSet::new();
        for path in referenced_paths(&code_of(&text), &module, &children) {
            if let Some(target) = file_of(src, &path, &root) {
                if target != file {
                    edges.insert(target);
                }
            }
        }
        graph.insert(file, edges);
    }
    graph
}

/// A circle of the graph, if there is one.
fn find_circle(graph: &BTreeMap<PathBuf, BTreeSet<PathBuf>>) -> Option<Vec<PathBuf>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Open,
        Done,
    }
    fn visit(
        node: &PathBuf,
        graph: &BTreeMap<PathBuf, BTreeSet<PathBuf>>,
        marks: &mut BTreeMap<PathBuf, Mark>,
        stack: &mut Vec<PathBuf>,
    ) -> Option<Vec<PathBuf>> {
        marks.insert(node.clone(), Mark::Open);
        stack.push(node.clone());
        for next in graph.get(node).into_iter().flatten() {
            match marks.get(next).copied().unwrap_or(Mark::New) {
                Mark::Open => {
                    let start = stack.iter().position(|n| n == next).unwrap_or(0);
                    let mut circle = stack[start..].to_vec();
                    circle.push(next.clone());
                    return Some(circle);
                }
                Mark::New => {
                    if let Some(circle) = visit(next, graph, marks, stack) {
                        return Some(circle);
                    }
                }
                Mark::Done => {}
            }
        }
        stack.pop();
        marks.insert(node.clone(), Mark::Done);
        None
    }
    let mut marks = BTreeMap::new();
    for node in graph.keys() {
        if marks.get(node).copied().unwrap_or(Mark::New) == Mark::New {
            let mut stack = Vec::new();
            if let Some(circle) = visit(node, graph, &mut marks, &mut stack) {
                return Some(circle);
            }
        }
    }
    None
}

#[test]
fn no_file_imports_a_file_that_imports_it_back() {
    let root = workspace();
    for src in [
        "crates/core/src",
        "crates/session/src",
        "crates/cli/src",
        "src",
    ] {
        let src = root.join(src);
        let graph = import_graph(&src);
        assert!(graph.len() > 5, "{} has its sources", src.display());
        if let Some(circle) = find_circle(&graph) {
            let names: Vec<String> = circle
                .iter()
                .map(|p| p.strip_prefix(&root).unwrap_or(p).display().to_string())
                .collect();
            panic!("an import circle: {}", names.join(" → "));
        }
    }
}

/// The checker itself finds a circle where there is one, and follows
/// `super` and brace groups (else the test above could not fail).
#[test]
fn the_circle_finder_sees_circles() {
    let module = vec!["a".to_string(), "b".to_string()];
    let paths = referenced_paths(
        "use super::c::{D, e::F};\nlet x = crate::g::h();\nuse k::L;\nuse m::N;\npub(crate) fn f() {}\n",
        &module,
        &["k".to_string()],
    );
    let expected: Vec<Vec<String>> = [
        vec!["a", "c", "D"],
        vec!["a", "c", "e", "F"],
        vec!["g", "h"],
        vec!["a", "b", "k", "L"],
    ]
    .iter()
    .map(|p| p.iter().map(|s| s.to_string()).collect())
    .collect();
    assert_eq!(paths, expected, "paths read from code");
    let (x, y, z) = (PathBuf::from("x"), PathBuf::from("y"), PathBuf::from("z"));
    let mut graph = BTreeMap::new();
    graph.insert(x.clone(), BTreeSet::from([y.clone()]));
    graph.insert(y.clone(), BTreeSet::from([z.clone()]));
    graph.insert(z.clone(), BTreeSet::from([x.clone()]));
    assert!(find_circle(&graph).is_some(), "x → y → z → x is a circle");
    graph.insert(z, BTreeSet::new());
    assert!(find_circle(&graph).is_none(), "a chain is not a circle");
}

#[test]
fn every_public_module_of_the_core_is_in_the_architecture() {
    let root = workspace();
    let src = root.join("crates/core/src");
    let architecture =
        std::fs::read_to_string(root.join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let mut missing = Vec::new();
    let mut seen = 0;
    for file in rust_files(&src) {
        let text = std::fs::read_to_string(&file).expect("readable source");
        let module = module_of(&src, &file);
        for line in code_of(&text).lines() {
            let Some(name) = line
                .trim()
                .strip_prefix("pub mod ")
                .and_then(|rest| rest.strip_suffix(';'))
            else {
                continue;
            };
            seen += 1;
            let mut path = module.clone();
            path.push(name.to_string());
            let as_file = format!("{}.rs", path.join("/"));
            let as_folder = format!("{}/", path.join("/"));
            if !architecture.contains(&as_file) && !architecture.contains(&as_folder) {
                missing.push(as_file);
            }
        }
    }
    assert!(seen > 10, "the core's modules were read ({seen})");
    assert!(
        missing.is_empty(),
        "public modules of the core missing from ARCHITECTURE.md: {missing:?}"
    );
}
