//! The crates' layering (docs/ARCHITECTURE.md, the column "never"), read from `cargo
//! tree`: the pure crates' dependency trees hold no zenoh or tokio, the planner's no
//! sim or skills, and the integer kernels' nothing of the model's (no candle), so that
//! they build for another target in seconds.

use std::collections::BTreeSet;
use std::process::Command;

/// `krate`'s normal (non-dev, non-build) dependencies by name, transitively, for this
/// host (`cargo tree`, which reads the lock file and needs no network).
fn tree(krate: &str) -> BTreeSet<String> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = Command::new(env!("CARGO"))
        .args(["tree", "-p", krate, "-e", "normal", "--prefix", "none"])
        .args(["-f", "{p}", "--locked", "--offline"])
        .current_dir(root)
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {krate}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| *n != krate)
        .map(str::to_string)
        .collect()
}

#[test]
fn the_pure_crates_depend_only_downwards() {
    let never: [(&str, &[&str]); 6] = [
        (
            "sayzen-schemas",
            &["zenoh", "tokio", "candle-core", "rapier3d"],
        ),
        ("sayzen-sim", &["zenoh", "tokio", "candle-core"]),
        ("sayzen-skills", &["zenoh", "tokio", "sayzen-planner"]),
        (
            "sayzen-planner",
            &["sayzen-sim", "sayzen-skills", "zenoh", "tokio", "rapier3d"],
        ),
        ("sayzen-recorder", &["zenoh", "tokio", "candle-core"]),
        (
            "sayzen-kernels",
            &["candle-core", "zenoh", "tokio", "sayzen-schemas"],
        ),
    ];
    for (krate, banned) in never {
        let tree = tree(krate);
        for b in banned {
            assert!(!tree.contains(*b), "{krate} depends on {b}");
        }
    }
    // The kernels stay small: what they build on, all of it.
    let kernels = tree("sayzen-kernels");
    assert!(kernels.len() <= 20, "sayzen-kernels pulls in {kernels:?}");
    // The layering itself: the planner builds on the kernels, the actors on everything.
    assert!(tree("sayzen-planner").contains("sayzen-kernels"));
    let actors = tree("sayzen");
    for k in [
        "sayzen-sim",
        "sayzen-skills",
        "sayzen-planner",
        "sayzen-recorder",
    ] {
        assert!(actors.contains(k), "sayzen on {k}");
    }
}

/// Every crate's folder.
const CRATES: [&str; 8] = [
    "schemas", "sim", "skills", "kernels", "planner", "recorder", "actors", "tests",
];

/// A crate's modules (`a::b` for `src/a/b.rs` or `src/a/b/mod.rs`) and their files.
fn modules(src: &std::path::Path) -> Vec<(Vec<String>, std::path::PathBuf)> {
    let mut out = Vec::new();
    let mut todo = vec![src.to_path_buf()];
    while let Some(dir) = todo.pop() {
        for entry in std::fs::read_dir(&dir).expect("source folder").flatten() {
            let path = entry.path();
            if path.is_dir() {
                todo.push(path);
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let rel = path.strip_prefix(src).expect("inside");
            let mut parts: Vec<String> = rel
                .with_extension("")
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            if matches!(
                parts.last().map(String::as_str),
                Some("mod" | "lib" | "main")
            ) {
                parts.pop();
            }
            out.push((parts, path));
        }
    }
    out.sort();
    out
}

/// The module paths `code` names from `crate::`, `super::` or `self::`, as segments
/// (`use super::{a, b::C}` gives `super::a` and `super::b::C`).
fn named_paths(code: &str) -> Vec<Vec<String>> {
    let ident = |s: &str| {
        s.find(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap_or(s.len())
    };
    // The segments of one path from `rest`, and each path inside a `{…}` that follows.
    fn walk(
        rest: &str,
        mut segs: Vec<String>,
        out: &mut Vec<Vec<String>>,
        ident: &dyn Fn(&str) -> usize,
    ) {
        let mut rest = rest;
        loop {
            let end = ident(rest);
            if end == 0 {
                break;
            }
            segs.push(rest[..end].to_string());
            rest = &rest[end..];
            match rest.strip_prefix("::") {
                Some(r) => rest = r,
                None => break,
            }
        }
        if let Some(group) = rest.strip_prefix('{') {
            let close = group.find('}').unwrap_or(group.len());
            for item in group[..close].split(',') {
                walk(item.trim_start(), segs.clone(), out, ident);
            }
            return;
        }
        out.push(segs);
    }
    let mut out = Vec::new();
    for kw in ["crate::", "super::", "self::"] {
        for (i, _) in code.match_indices(kw) {
            let before = code[..i].chars().next_back();
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            walk(&code[i..], Vec::new(), &mut out, &ident);
        }
    }
    out
}

/// Where each module's code (not its comments, not its `#[cfg(test)] mod tests`) names
/// another module of the crate, lifted to the two sibling modules under their common
/// parent: `(parent, from, to)`.
fn sibling_edges(src: &std::path::Path) -> BTreeSet<(Vec<String>, String, String)> {
    let mods = modules(src);
    let known: BTreeSet<&Vec<String>> = mods.iter().map(|(m, _)| m).collect();
    let mut edges = BTreeSet::new();
    for (m, file) in &mods {
        let text = std::fs::read_to_string(file).expect("source");
        let code: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        let code = code.split("#[cfg(test)]\nmod tests {").next().unwrap_or("");
        for segs in named_paths(code) {
            let (mut base, rest) = match segs.first().map(String::as_str) {
                Some("crate") => (Vec::new(), &segs[1..]),
                Some("self") => (m.clone(), &segs[1..]),
                Some("super") => {
                    let ups = segs.iter().take_while(|s| *s == "super").count();
                    (m[..m.len().saturating_sub(ups)].to_vec(), &segs[ups..])
                }
                _ => continue,
            };
            for s in rest {
                let mut next = base.clone();
                next.push(s.clone());
                if !known.contains(&next) {
                    break;
                }
                base = next;
            }
            let n = base.iter().zip(m).take_while(|(a, b)| a == b).count();
            if n < base.len() && n < m.len() {
                edges.insert((m[..n].to_vec(), m[n].clone(), base[n].clone()));
            }
        }
    }
    edges
}

/// The first circle among sibling modules, if any: the modules on it.
fn circle(edges: &BTreeSet<(Vec<String>, String, String)>) -> Option<Vec<String>> {
    let parents: BTreeSet<&Vec<String>> = edges.iter().map(|(p, _, _)| p).collect();
    for parent in parents {
        let next = |v: &str| -> Vec<String> {
            edges
                .iter()
                .filter(|(p, a, _)| p == parent && a == v)
                .map(|(_, _, b)| b.clone())
                .collect()
        };
        let nodes: BTreeSet<String> = edges
            .iter()
            .filter(|(p, _, _)| p == parent)
            .map(|(_, a, _)| a.clone())
            .collect();
        for start in &nodes {
            // Depth-first from `start`, looking for a way back to it.
            let mut stack = vec![(start.clone(), vec![start.clone()])];
            let mut seen = BTreeSet::new();
            while let Some((v, path)) = stack.pop() {
                for w in next(&v) {
                    if &w == start {
                        let names = path.iter().map(|s| [parent.join("::"), s.clone()]);
                        return Some(names.map(|p| p.join("::")).collect());
                    }
                    if seen.insert(w.clone()) {
                        let mut p = path.clone();
                        p.push(w.clone());
                        stack.push((w, p));
                    }
                }
            }
        }
    }
    None
}

#[test]
fn no_crate_has_an_import_circle_among_its_modules() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    for krate in CRATES {
        let src = root.join(krate).join("src");
        let edges = sibling_edges(&src);
        assert!(
            !edges.is_empty() || krate == "kernels" || krate == "tests",
            "{krate}: no edges read"
        );
        assert_eq!(circle(&edges), None, "{krate}: an import circle");
    }
}

#[test]
fn the_circle_finder_reads_grouped_uses_and_finds_a_circle() {
    let code = "use super::{a, b::C};\nuse crate::x::y;\nfn f() { self::z(); not_crate::q(); }";
    let paths: Vec<String> = named_paths(code).iter().map(|p| p.join("::")).collect();
    assert_eq!(
        paths,
        ["crate::x::y", "super::a", "super::b::C", "self::z"],
        "{paths:?}"
    );
    let edge = |a: &str, b: &str| (vec!["m".to_string()], a.to_string(), b.to_string());
    let mut edges: BTreeSet<_> = [edge("a", "b"), edge("b", "c")].into_iter().collect();
    assert_eq!(circle(&edges), None);
    edges.insert(edge("c", "a"));
    assert!(
        circle(&edges).is_some_and(|c| c.len() == 3),
        "{:?}",
        circle(&edges)
    );
}

/// The functions of `code` longer than `limit` lines, as `name (lines)`: each `fn` from
/// its line to the line that closes its body (braces counted; the crates' code puts no
/// brace in a char literal).
fn long_functions(code: &str, limit: usize) -> Vec<String> {
    let lines: Vec<&str> = code.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let words: Vec<&str> = lines[i].split_whitespace().collect();
        let at = words.iter().position(|w| *w == "fn");
        let prefix_ok = at.is_some_and(|k| {
            words[..k]
                .iter()
                .all(|w| w.starts_with("pub") || matches!(*w, "async" | "unsafe" | "const"))
        });
        let (Some(k), true) = (at, prefix_ok) else {
            i += 1;
            continue;
        };
        let name = words
            .get(k + 1)
            .map_or("", |w| w.split(['(', '<']).next().unwrap_or(""));
        let (mut depth, mut opened, mut j) = (0i64, false, i);
        while j < lines.len() {
            for ch in lines[j].chars() {
                match ch {
                    '{' => (depth, opened) = (depth + 1, true),
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            if (opened && depth <= 0) || (!opened && lines[j].trim_end().ends_with(';')) {
                break;
            }
            j += 1;
        }
        if opened && j + 1 - i > limit {
            out.push(format!("{name} ({} lines)", j + 1 - i));
        }
        i = if opened { j + 1 } else { i + 1 };
    }
    out
}

/// The first house's limits (docs/ARCHITECTURE.md): no source file of a crate (its
/// library, binary, examples and benches) is over 600 lines (the message definitions
/// apart) and no function in one is over 100.
#[test]
fn no_source_file_is_over_600_lines_and_no_function_over_100() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let mut over = Vec::new();
    let folders = CRATES
        .iter()
        .flat_map(|k| ["src", "examples", "benches"].map(|f| root.join(k).join(f)))
        .filter(|d| d.is_dir());
    for folder in folders {
        for (_, path) in modules(&folder) {
            let code = std::fs::read_to_string(&path).expect("read a source file");
            let rel = path
                .strip_prefix(root)
                .unwrap_or(&path)
                .display()
                .to_string();
            let n = code.lines().count();
            if n > 600 && !rel.ends_with("schemas/src/messages.rs") {
                over.push(format!("{rel}: {n} lines"));
            }
            for f in long_functions(&code, 100) {
                over.push(format!("{rel}: fn {f}"));
            }
        }
    }
    assert!(over.is_empty(), "over the limits:\n{}", over.join("\n"));
}

#[test]
fn the_function_counter_counts_a_body_to_its_closing_brace() {
    let body: String = (0..101)
        .map(|i| format!("    let x{i} = {{ {i} }};\n"))
        .collect();
    let code = format!(
        "pub fn short() -> u8 {{\n    1\n}}\n\npub(crate) async fn long() {{\n{body}}}\nfn decl();\n"
    );
    assert_eq!(
        long_functions(&code, 100),
        vec!["long (103 lines)".to_string()]
    );
    assert!(long_functions(&code, 103).is_empty());
}
