//! The crate's layout, checked: `lib.rs`'s overview names every module, and no module
//! imports, through any chain of others, a module that imports it back (no circle,
//! not even between two files of one folder).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The module paths the overview names: every backticked path, with `a::{b, c}` read
/// as `a::b` and `a::c`, and `[`…`]` links read as their path.
fn named(doc: &str) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    for (i, span) in doc.split('`').enumerate() {
        if i % 2 == 0 {
            continue;
        }
        let span = span.trim_start_matches("crate::");
        match span.split_once("::{") {
            Some((head, rest)) => {
                for part in rest.trim_end_matches('}').split(',') {
                    names.insert(format!("{head}::{}", part.trim()));
                }
            }
            None => {
                names.insert(span.to_string());
            }
        }
    }
    names
}

/// Every module of the crate with its file: `a/b.rs` and `a/b/mod.rs` are `a::b`. A
/// file another includes with `#[path]` (`*_tests.rs`) is part of that module.
fn modules(dir: &Path, prefix: &str, out: &mut BTreeMap<String, PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let module = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}::{name}")
        };
        let rust = path.extension().is_some_and(|e| e == "rs") && !name.ends_with("_tests");
        if path.is_dir() {
            modules(&path, &module, out);
        } else if !rust {
            continue;
        } else if name == "mod" {
            out.insert(prefix.to_string(), path);
        } else if !(prefix.is_empty() && (name == "lib" || name == "main")) {
            out.insert(module, path);
        }
    }
}

/// Every module under `src` (a crate's `src/` folder).
fn modules_of(src: &Path) -> BTreeMap<String, PathBuf> {
    let mut all = BTreeMap::new();
    modules(src, "", &mut all);
    all
}

fn crate_src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn overview_names_every_module() {
    let lib = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs");
    let lib = std::fs::read_to_string(lib).unwrap();
    let doc: String = lib
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .collect::<Vec<_>>()
        .join("\n");
    let names = named(&doc);
    let all = modules_of(&crate_src());
    assert!(all.len() > 50, "found only {} modules", all.len());
    let missing: Vec<&String> = all.keys().filter(|m| !names.contains(*m)).collect();
    assert!(
        missing.is_empty(),
        "lib.rs's overview does not name {missing:?}"
    );
}

/// The paths a file's code names (`crate::…`, `super::…`, `self::…`), with each
/// `{…}` group of a `use` read as its members; comments and tests left out.
fn paths_named(source: &str) -> Vec<Vec<String>> {
    let code = source.split("#[cfg(test)]").next().unwrap_or_default();
    let code: String = code
        .lines()
        .map(|l| l.split("//").next().unwrap_or_default())
        .collect::<Vec<_>>()
        .join("\n");
    let word = |c: char| c.is_alphanumeric() || c == '_';
    let mut found = Vec::new();
    let bytes: Vec<char> = code.chars().collect();
    let mut i = 0;
    while i < bytes.len() {
        let rest: String = bytes[i..bytes.len().min(i + 6)].iter().collect();
        let starts = ["crate", "super", "self"]
            .iter()
            .any(|k| rest.starts_with(k) && (i == 0 || !word(bytes[i - 1])));
        if !starts {
            i += 1;
            continue;
        }
        // Read `a::b::c` and, after it, a `::{…}` group.
        let mut end = i;
        while end < bytes.len() && (word(bytes[end]) || bytes[end] == ':') {
            end += 1;
        }
        let head: String = bytes[i..end].iter().collect();
        let head: Vec<String> = head
            .split("::")
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect();
        if end < bytes.len() && bytes[end] == '{' {
            let close = bytes[end..]
                .iter()
                .position(|c| *c == '}')
                .map_or(bytes.len(), |p| end + p);
            let group: String = bytes[end + 1..close].iter().collect();
            for member in group.split(',') {
                let member = member.split(" as ").next().unwrap_or_default();
                let mut path = head.clone();
                path.extend(
                    member
                        .split("::")
                        .map(|s| s.trim().trim_matches(|c| c == '{' || c == '}').to_string())
                        .filter(|s| !s.is_empty()),
                );
                found.push(path);
            }
        }
        found.push(head);
        i = end.max(i + 1);
    }
    found
}

/// The module a path names from `module`, if it is one of `all` (its longest prefix
/// that is a module).
fn resolve(module: &[String], path: &[String], all: &BTreeMap<String, PathBuf>) -> Option<String> {
    let (mut base, mut rest): (Vec<String>, &[String]) = match path.first()?.as_str() {
        "crate" => (Vec::new(), &path[1..]),
        "self" => (module.to_vec(), &path[1..]),
        "super" => (module.to_vec(), path),
        _ => return None,
    };
    while rest.first().is_some_and(|s| s == "super") {
        base.pop();
        rest = &rest[1..];
    }
    let mut best = None;
    for segment in rest {
        base.push(segment.clone());
        let name = base.join("::");
        if all.contains_key(&name) {
            best = Some(name);
        } else {
            break;
        }
    }
    best
}

/// The import circles among the modules under `src`, each as `a → b → a`; and how
/// many modules import another.
fn circles_in(src: &Path) -> (Vec<String>, usize) {
    let all = modules_of(src);
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (name, file) in &all {
        let module: Vec<String> = name.split("::").map(str::to_string).collect();
        let source = std::fs::read_to_string(file).unwrap();
        for path in paths_named(&source) {
            let Some(to) = resolve(&module, &path, &all) else {
                continue;
            };
            // A module's parent declares it; naming the parent is no circle.
            let parent = name.starts_with(&format!("{to}::"));
            if to != *name && !parent {
                edges.entry(name.clone()).or_default().insert(to);
            }
        }
    }
    // Every module that reaches itself: a depth-first search from each.
    let mut circles = Vec::new();
    for start in all.keys() {
        let mut stack: Vec<(String, Vec<String>)> = vec![(start.clone(), vec![start.clone()])];
        let mut seen = BTreeSet::new();
        while let Some((at, trail)) = stack.pop() {
            for next in edges.get(&at).into_iter().flatten() {
                if next == start {
                    circles.push(trail.join(" → ") + " → " + start);
                } else if seen.insert(next.clone()) {
                    let mut longer = trail.clone();
                    longer.push(next.clone());
                    stack.push((next.clone(), longer));
                }
            }
        }
    }
    (circles, edges.len())
}

#[test]
fn no_module_imports_itself_through_others() {
    let (circles, importing) = circles_in(&crate_src());
    assert!(importing > 30, "read only {importing} modules' imports");
    assert!(circles.is_empty(), "import circles: {circles:#?}");
}

#[test]
fn a_circle_between_two_files_of_a_folder_is_found() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    std::fs::create_dir(&store).unwrap();
    std::fs::write(store.join("mod.rs"), "mod plans;\nmod kind;\n").unwrap();
    std::fs::write(store.join("plans.rs"), "use super::{kind::Kind, Result};\n").unwrap();
    std::fs::write(
        store.join("kind.rs"),
        "fn f() { crate::store::plans::g() }\n",
    )
    .unwrap();
    std::fs::write(dir.path().join("lib.rs"), "pub mod store;\n").unwrap();
    let (circles, _) = circles_in(dir.path());
    assert_eq!(
        circles,
        [
            "store::kind → store::plans → store::kind",
            "store::plans → store::kind → store::plans"
        ]
    );
}
