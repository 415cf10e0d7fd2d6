//! The crate's layering, read from its sources: no import cycle between files, and none between
//! folders. A file imports another when it names a path into it (`crate::a::b`, `super::x`,
//! `self::x`, in `use` or inline, `use` groups expanded); a path names the deepest module file
//! it reaches. A module and its own submodules (a `mod.rs` re-exporting its children, a child
//! using `super::`) are one unit and are not counted; neither is the crate root folder, which
//! holds every other. Comments, strings and `#[cfg(test)] mod tests` are left out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::common::root;

/// Module path (`["engine", "cpu", "deliver"]`) → its file, for every file under `src/`.
fn modules(src: &Path) -> BTreeMap<Vec<String>, PathBuf> {
    fn walk(dir: &Path, src: &Path, out: &mut BTreeMap<Vec<String>, PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, src, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let rel = p.strip_prefix(src).unwrap().with_extension("");
                let mut segs: Vec<String> = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                if segs.last().is_some_and(|s| s == "mod") {
                    segs.pop();
                }
                if segs == ["lib"] || segs == ["main"] {
                    segs.clear();
                }
                out.insert(segs, p);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(src, src, &mut out);
    out
}

/// The source without comments, string contents and its `tests` module.
fn code(text: &str) -> String {
    let text = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => text,
    };
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '/' if chars.peek() == Some(&'/') => {
                for c in chars.by_ref() {
                    if c == '\n' {
                        out.push('\n');
                        break;
                    }
                }
            }
            '"' => {
                out.push('"');
                while let Some(c) = chars.next() {
                    match c {
                        '\\' => {
                            chars.next();
                        }
                        '"' => break,
                        _ => {}
                    }
                }
                out.push('"');
            }
            // A char literal holding a quote would start a string.
            '\'' if chars.peek() == Some(&'"') => {
                chars.next();
                out.push_str("'\"");
            }
            c => out.push(c),
        }
    }
    out
}

/// Every path a file names, as module segments from the crate root: `crate::a::b::C`,
/// `super::x`, `self::x`, and each entry of a `use …::{…}` group.
fn paths(module: &[String], is_mod_file: bool, text: &str) -> Vec<Vec<String>> {
    let base = |head: &str| -> Vec<String> {
        let here = module.to_vec();
        match head {
            "crate" => Vec::new(),
            "self" => here,
            // `super` of a `mod.rs` (or of any file: its module is the file) is the parent.
            _ => {
                let _ = is_mod_file;
                here[..here.len().saturating_sub(1)].to_vec()
            }
        }
    };
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let mut out = Vec::new();
    let bytes: Vec<char> = text.chars().collect();
    let mut i = 0;
    while i < bytes.len() {
        // A path starts at `crate`, `self` or `super` not preceded by an identifier character.
        let start_ok = i == 0 || !(ident(bytes[i - 1]) || bytes[i - 1] == ':');
        let head = ["crate", "super", "self"]
            .into_iter()
            .find(|h| start_ok && text_at(&bytes, i, h) && text_at(&bytes, i + h.len(), "::"));
        let Some(head) = head else {
            i += 1;
            continue;
        };
        i += head.len();
        let mut segs = base(head);
        let mut grouped = false;
        while text_at(&bytes, i, "::") {
            i += 2;
            if bytes.get(i) == Some(&'{') {
                // A group: each entry is a path below what is read so far.
                let close = (i..bytes.len())
                    .find(|&j| bytes[j] == '}')
                    .unwrap_or(bytes.len());
                let group: String = bytes[i + 1..close].iter().collect();
                for entry in group.split([',', '{', '}']) {
                    let entry = entry.split(" as ").next().unwrap_or("").trim();
                    if entry.is_empty() {
                        continue;
                    }
                    let mut p = segs.clone();
                    p.extend(entry.split("::").map(|s| s.trim().to_string()));
                    out.push(p);
                }
                i = close;
                grouped = true;
                break;
            }
            let seg: String = bytes[i..].iter().take_while(|&&c| ident(c)).collect();
            if seg.is_empty() {
                break;
            }
            i += seg.len();
            if seg == "super" {
                segs.pop();
            } else {
                segs.push(seg);
            }
        }
        if !grouped {
            out.push(segs);
        }
    }
    out
}

fn text_at(chars: &[char], i: usize, s: &str) -> bool {
    s.chars()
        .enumerate()
        .all(|(k, c)| chars.get(i + k) == Some(&c))
}

/// The deepest module file a path reaches.
fn resolve<'m>(
    mods: &'m BTreeMap<Vec<String>, PathBuf>,
    path: &[String],
) -> Option<&'m Vec<String>> {
    (1..=path.len())
        .rev()
        .find_map(|n| mods.get_key_value(&path[..n]).map(|(k, _)| k))
}

/// `a` is `b` or one of its ancestors or descendants.
fn related<T: PartialEq>(a: &[T], b: &[T]) -> bool {
    a.starts_with(b) || b.starts_with(a)
}

/// The cycles (strongly connected components of more than one node) of a graph.
fn cycles<N: Ord + Clone>(graph: &BTreeMap<N, BTreeSet<N>>) -> Vec<Vec<N>> {
    // Kosaraju: order by finish time, then collect on the reversed graph.
    fn visit<N: Ord + Clone>(
        n: &N,
        g: &BTreeMap<N, BTreeSet<N>>,
        seen: &mut BTreeSet<N>,
        out: &mut Vec<N>,
    ) {
        if !seen.insert(n.clone()) {
            return;
        }
        for m in g.get(n).into_iter().flatten() {
            visit(m, g, seen, out);
        }
        out.push(n.clone());
    }
    let mut order = Vec::new();
    let mut seen = BTreeSet::new();
    for n in graph.keys() {
        visit(n, graph, &mut seen, &mut order);
    }
    let mut reversed: BTreeMap<N, BTreeSet<N>> = BTreeMap::new();
    for (a, bs) in graph {
        for b in bs {
            reversed.entry(b.clone()).or_default().insert(a.clone());
        }
    }
    let mut seen = BTreeSet::new();
    let mut found = Vec::new();
    for n in order.iter().rev() {
        let mut comp = Vec::new();
        visit(n, &reversed, &mut seen, &mut comp);
        if comp.len() > 1 {
            comp.sort();
            found.push(comp);
        }
    }
    found
}

#[test]
fn no_import_cycle_between_files_or_folders() {
    let src = root().join("src");
    let mods = modules(&src);
    let mut files: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (m, p) in &mods {
        let text = code(&std::fs::read_to_string(p).unwrap());
        let is_mod = p
            .file_name()
            .is_some_and(|n| n == "mod.rs" || n == "lib.rs");
        for path in paths(m, is_mod, &text) {
            if let Some(t) = resolve(&mods, &path)
                && !related(m, t)
            {
                files.entry(m.clone()).or_default().insert(t.clone());
            }
        }
    }
    let name = |m: &Vec<String>| mods[m].strip_prefix(&src).unwrap().display().to_string();
    let file_cycles: Vec<Vec<String>> = cycles(&files)
        .iter()
        .map(|c| c.iter().map(name).collect())
        .collect();
    assert!(
        file_cycles.is_empty(),
        "files that import each other: {file_cycles:?}"
    );

    // Folders: the directory of each file, relative to src/.
    let folder = |m: &Vec<String>| -> Vec<String> {
        let dir = mods[m].parent().unwrap().strip_prefix(&src).unwrap();
        dir.components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect()
    };
    let mut folders: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    let mut why: BTreeMap<(Vec<String>, Vec<String>), String> = BTreeMap::new();
    for (a, bs) in &files {
        for b in bs {
            let (fa, fb) = (folder(a), folder(b));
            if !related(&fa, &fb) {
                why.entry((fa.clone(), fb.clone()))
                    .or_insert_with(|| format!("{} → {}", name(a), name(b)));
                folders.entry(fa).or_default().insert(fb);
            }
        }
    }
    let folder_cycles: Vec<(Vec<Vec<String>>, Vec<&String>)> = cycles(&folders)
        .into_iter()
        .map(|c| {
            let edges = why
                .iter()
                .filter(|((a, b), _)| c.contains(a) && c.contains(b))
                .map(|(_, w)| w)
                .collect();
            (c, edges)
        })
        .collect();
    assert!(
        folder_cycles.is_empty(),
        "folders that import each other (and through which files): {folder_cycles:?}"
    );
    // The test reads what it should: hundreds of imports between files.
    let edges: usize = files.values().map(BTreeSet::len).sum();
    assert!(edges > 200, "only {edges} imports found");
}

#[test]
fn the_reader_finds_cycles() {
    let mut g: BTreeMap<u8, BTreeSet<u8>> = BTreeMap::new();
    g.entry(1).or_default().insert(2);
    g.entry(2).or_default().insert(3);
    g.entry(3).or_default().insert(1);
    g.entry(3).or_default().insert(4);
    assert_eq!(cycles(&g), vec![vec![1, 2, 3]]);
    let text = code("use crate::a::{b::C, d};\nlet x = super::e::f(); // crate::z\n\"crate::s\"");
    let p = paths(&["m".to_string(), "n".to_string()], false, &text);
    assert_eq!(
        p,
        vec![
            vec!["a".to_string(), "b".into(), "C".into()],
            vec!["a".to_string(), "d".into()],
            vec!["m".to_string(), "e".into(), "f".into()],
        ]
    );
}
