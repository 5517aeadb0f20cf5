//! The house: imports run one way through the layers, no two files import each other
//! (directly or round a loop), and no source file outgrows what a reader can hold.
//!
//! Read from the source text: every `crate::`, `pdr::`, `super::` and `self::` path
//! outside a file's test module, its `{...}` groups expanded, resolved to the longest
//! module that is a file. A module's own `mod.rs` re-exporting its children is not an
//! import (a parent names its rooms).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Largest source file, lines.
const MAX_LINES: usize = 600;

/// The layers, lowest first: a module imports only from layers below its own (and
/// from inside itself). `cli` is the binary's; `config` merges every section for it.
const LAYERS: &[&[&str]] = &[
    &["files", "nav"],
    &["error", "alarm"],
    &["imu"],
    &["walk"],
    &["calib", "sim", "eval", "way"],
    &["uplink"],
    &["session"],
    &["tui"],
    &["config"],
    &["cli"],
];

fn rank(top: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&top))
}

/// A source file and its module path (`src/imu/stream.rs` is `imu::stream`; the
/// binary's files are under `cli`, its root `main`).
struct Source {
    path: PathBuf,
    module: Vec<String>,
    is_mod_rs: bool,
    bin: bool,
    text: String,
}

fn sources() -> Vec<Source> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut out = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let rel = p.strip_prefix(&root).unwrap().with_extension("");
                let mut module: Vec<String> = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                let is_mod_rs = module.last().is_some_and(|m| m == "mod");
                if is_mod_rs {
                    module.pop();
                }
                let bin = module.first().is_some_and(|m| m == "cli" || m == "main");
                if module == ["lib"] || module == ["main"] {
                    module.clear();
                }
                let text = std::fs::read_to_string(&p).unwrap();
                out.push(Source {
                    path: p,
                    module,
                    is_mod_rs,
                    bin,
                    text,
                });
            }
        }
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    out
}

/// The text before the file's test module.
fn production(text: &str) -> &str {
    let mut at = text.len();
    for (i, _) in text.match_indices("#[cfg(test)]") {
        if text[i..]
            .trim_start_matches("#[cfg(test)]")
            .trim_start()
            .starts_with("mod ")
        {
            at = i;
            break;
        }
    }
    &text[..at]
}

/// Every path a file names: `crate::a::{b, c::{d}}` gives `crate::a::b`, `crate::a::c::d`.
fn paths(text: &str) -> Vec<Vec<String>> {
    let code: String = text
        .lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n");
    let b = code.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if !code.is_char_boundary(i) {
            i += 1;
            continue;
        }
        let starts = ["crate::", "pdr::", "super::", "self::"]
            .iter()
            .find(|p| code[i..].starts_with(*p));
        let boundary = i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        match starts {
            Some(_) if boundary => {
                let (mut ps, end) = path_at(&code, i);
                out.append(&mut ps);
                i = end.max(i + 1);
            }
            _ => i += 1,
        }
    }
    out
}

/// The paths of the path (or tree) starting at `i`, and where it ends.
fn path_at(code: &str, i: usize) -> (Vec<Vec<String>>, usize) {
    let b = code.as_bytes();
    let mut segs = Vec::new();
    let mut j = i;
    loop {
        let s = j;
        while j < b.len() && (b[j].is_ascii_alphanumeric() || b[j] == b'_') {
            j += 1;
        }
        if s < j {
            segs.push(code[s..j].to_string());
        }
        if code[j..].starts_with("::") {
            j += 2;
            if code[j..].starts_with('{') {
                // A group: each item is a path of its own under the prefix.
                let mut depth = 0;
                let mut k = j;
                while k < b.len() {
                    match b[k] {
                        b'{' => depth += 1,
                        b'}' => {
                            depth -= 1;
                            if depth == 0 {
                                break;
                            }
                        }
                        _ => {}
                    }
                    k += 1;
                }
                let inner = &code[j + 1..k.min(code.len())];
                let mut out = Vec::new();
                for item in split_top(inner) {
                    let item = item.trim();
                    if item.is_empty() {
                        continue;
                    }
                    let (sub, _) = path_at(item, 0);
                    for s in sub {
                        let mut p = segs.clone();
                        if s != ["self"] {
                            p.extend(s);
                        }
                        out.push(p);
                    }
                }
                return (out, k + 1);
            }
        } else {
            return (vec![segs], j);
        }
    }
}

/// Items of a `{...}` group, split at its own commas.
fn split_top(s: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (i, c) in s.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                out.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(&s[start..]);
    out
}

struct Graph {
    /// Module path -> the modules (files) it imports.
    edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
    files: BTreeMap<Vec<String>, PathBuf>,
}

fn graph(srcs: &[Source]) -> Graph {
    let mut files = BTreeMap::new();
    for s in srcs {
        let mut key = s.module.clone();
        if s.bin {
            key.insert(0, "#bin".into());
        }
        files.insert(key, s.path.clone());
    }
    let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for s in srcs {
        let mut me = s.module.clone();
        let ns = |v: &mut Vec<String>, bin: bool| {
            if bin {
                v.insert(0, "#bin".into());
            }
        };
        ns(&mut me, s.bin);
        // `super::` of a mod.rs is its parent module; of a leaf file, its folder's module.
        let here: Vec<String> = s.module.clone();
        for p in paths(production(&s.text)) {
            let (mut abs, bin) = match p.first().map(String::as_str) {
                Some("crate") => (p[1..].to_vec(), s.bin),
                Some("pdr") => (p[1..].to_vec(), false),
                Some("self") => {
                    let mut base = here.clone();
                    base.extend_from_slice(&p[1..]);
                    (base, s.bin)
                }
                Some("super") => {
                    let mut base = here.clone();
                    let mut rest = &p[..];
                    while rest.first().is_some_and(|x| x == "super") {
                        base.pop();
                        rest = &rest[1..];
                    }
                    base.extend_from_slice(rest);
                    (base, s.bin)
                }
                _ => continue,
            };
            // The `live` alias is `session`.
            if !bin && abs.first().is_some_and(|x| x == "live") {
                abs[0] = "session".into();
            }
            ns(&mut abs, bin);
            // The longest prefix that is a file.
            let target = (1..=abs.len())
                .rev()
                .map(|k| abs[..k].to_vec())
                .find(|k| files.contains_key(k));
            let Some(t) = target else { continue };
            // A module's own children, named by its mod.rs, and the module itself.
            if t == me || (s.is_mod_rs && t.starts_with(&me)) || me.starts_with(&t) {
                continue;
            }
            edges.entry(me.clone()).or_default().insert(t);
        }
    }
    Graph { edges, files }
}

fn top(m: &[String]) -> String {
    match m.first().map(String::as_str) {
        Some("#bin") => "cli".into(),
        Some(t) => t.into(),
        None => "lib".into(),
    }
}

#[test]
fn no_source_file_is_over_600_lines() {
    let long: Vec<String> = sources()
        .iter()
        .filter(|s| s.text.lines().count() > MAX_LINES)
        .map(|s| format!("{} ({} lines)", s.path.display(), s.text.lines().count()))
        .collect();
    assert!(long.is_empty(), "over {MAX_LINES} lines: {long:?}");
}

#[test]
fn imports_run_down_the_layers() {
    let srcs = sources();
    let g = graph(&srcs);
    let mut wrong = Vec::new();
    for (from, tos) in &g.edges {
        let a = top(from);
        for to in tos {
            let b = top(to);
            if a == b || a == "lib" {
                continue;
            }
            match (rank(&a), rank(&b)) {
                (Some(ra), Some(rb)) if rb < ra => {}
                (Some(_), Some(_)) => {
                    wrong.push(format!("{} -> {}", from.join("::"), to.join("::")))
                }
                _ => wrong.push(format!("{a} or {b} has no layer in tests/architecture.rs")),
            }
        }
    }
    assert!(wrong.is_empty(), "imports against the layers: {wrong:#?}");
    // The layering itself holds the rules.
    for low in ["walk", "eval", "imu", "nav", "calib", "sim"] {
        for high in ["session", "tui", "uplink", "cli"] {
            assert!(rank(low) < rank(high));
        }
    }
    assert!(rank("uplink") < rank("tui"));
}

/// The loops of the import graph (Tarjan's strongly connected components).
fn cycles(g: &Graph) -> Vec<Vec<String>> {
    struct T<'a> {
        g: &'a Graph,
        index: BTreeMap<&'a Vec<String>, usize>,
        low: BTreeMap<&'a Vec<String>, usize>,
        stack: Vec<&'a Vec<String>>,
        on: BTreeSet<&'a Vec<String>>,
        next: usize,
        cycles: Vec<Vec<String>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a Vec<String>) {
        t.index.insert(v, t.next);
        t.low.insert(v, t.next);
        t.next += 1;
        t.stack.push(v);
        t.on.insert(v);
        if let Some(ws) = t.g.edges.get(v) {
            for w in ws {
                if !t.index.contains_key(w) {
                    visit(t, w);
                    let l = t.low[v].min(t.low[w]);
                    t.low.insert(v, l);
                } else if t.on.contains(w) {
                    let l = t.low[v].min(t.index[w]);
                    t.low.insert(v, l);
                }
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                comp.push(w.join("::"));
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                t.cycles.push(comp);
            }
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        next: 0,
        cycles: Vec::new(),
    };
    for f in g.files.keys() {
        if !t.index.contains_key(f) {
            visit(&mut t, f);
        }
    }
    t.cycles
}

#[test]
fn no_two_files_import_each_other() {
    let c = cycles(&graph(&sources()));
    assert!(c.is_empty(), "files that import each other: {c:#?}");
}

#[test]
fn the_reader_sees_groups_and_test_modules() {
    let p = paths("use crate::a::{b, c::{d, e}, self};\nlet x = super::f::g(); // crate::no");
    let j: Vec<String> = p.iter().map(|v| v.join("::")).collect();
    assert_eq!(
        j,
        [
            "crate::a::b",
            "crate::a::c::d",
            "crate::a::c::e",
            "crate::a",
            "super::f::g"
        ]
    );
    assert_eq!(production("a\n#[cfg(test)]\nmod tests {}"), "a\n");
    // Files in a loop are found; a mod.rs naming its children is no loop.
    let src = |m: &[&str], is_mod_rs: bool, text: &str| Source {
        path: PathBuf::from(m.join("/")),
        module: m.iter().map(|x| x.to_string()).collect(),
        is_mod_rs,
        bin: false,
        text: text.into(),
    };
    let g = graph(&[
        src(&["a"], true, "pub use self::x::X; use crate::b::Y;"),
        src(&["a", "x"], false, "use super::y::Z;"),
        src(&["a", "y"], false, "use crate::a::x::X;"),
        src(&["b"], false, "use crate::nav::Q;"),
    ]);
    let c = cycles(&g);
    assert_eq!(c.len(), 1, "{c:?}");
    let mut one = c[0].clone();
    one.sort();
    assert_eq!(one, ["a::x", "a::y"]);
}
