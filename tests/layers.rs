//! The layers of `rust/` (docs/architecture.md, "Layers"): every file lives in one layer folder,
//! imports only its own layer and the layers below it, and no two files import each other,
//! directly or through others.
//!
//! The check reads the sources: every `use` tree and every inline `crate::`, `super::`,
//! `self::` or child-module path outside comments, each resolved to the file that defines the
//! named item (through the re-exports of the file it names first), and `mod` declarations are
//! not imports. A failure names the file and line of each offending path.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// The layer folders under `rust/`, bottom up.
const LAYERS: [&str; 7] = [
    "algebra", "models", "control", "plants", "loops", "runs", "python",
];

/// One source file: its module path, layer and the paths it names.
struct Source {
    /// Path relative to the crate root, e.g. `rust/control/paper.rs`.
    file: String,
    /// Module path, e.g. `["control", "tracker"]`.
    module: Vec<String>,
    /// Index into [`LAYERS`]; `None` for `rust/lib.rs`.
    layer: Option<usize>,
    /// `(line, absolute path)` of every path named in code.
    paths: Vec<(usize, Vec<String>)>,
    /// Names brought into the module's scope by its top-level `use` items, with their targets.
    scope: BTreeMap<String, Vec<String>>,
}

fn rust_dir() -> PathBuf {
    Path::new(option_env!("CARGO_MANIFEST_DIR").unwrap_or(".")).join("rust")
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            walk(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

fn module_of(rel: &Path) -> Vec<String> {
    let mut seg: Vec<String> = rel
        .iter()
        .map(|s| s.to_string_lossy().into_owned())
        .collect();
    let last = seg.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        seg.push(stem.to_string());
    }
    seg
}

/// Code without its `//` comment (string literals holding `//` are rare in this crate's paths).
fn code_of(line: &str) -> &str {
    match line.find("//") {
        Some(i) => &line[..i],
        None => line,
    }
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The leaf paths of a use tree such as `a::{b, c::{self, D as E}}`.
fn expand(prefix: &[String], tree: &str, out: &mut Vec<(Vec<String>, String)>) {
    let tree = tree.trim();
    if let Some(open) = tree.find('{') {
        let mut base = prefix.to_vec();
        base.extend(split_path(&tree[..open]));
        let inner = &tree[open + 1..tree.rfind('}').unwrap()];
        let (mut depth, mut start) = (0, 0);
        for (i, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    expand(&base, &inner[start..i], out);
                    start = i + 1;
                }
                _ => {}
            }
        }
        expand(&base, &inner[start..], out);
    } else if !tree.is_empty() {
        let (path, alias) = match tree.split_once(" as ") {
            Some((p, a)) => (p.trim(), Some(a.trim())),
            None => (tree, None),
        };
        let mut full = prefix.to_vec();
        for s in split_path(path) {
            if s != "self" || full.is_empty() {
                full.push(s);
            }
        }
        let name = alias
            .map(str::to_string)
            .unwrap_or_else(|| full.last().cloned().unwrap_or_default());
        out.push((full, name));
    }
}

fn split_path(p: &str) -> Vec<String> {
    p.split("::")
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(str::to_string)
        .collect()
}

/// Makes `path`, written in module `here` (of a file with child modules `children`), absolute;
/// `None` for a path outside the crate (std, nalgebra, a local name).
fn absolute(
    path: &[String],
    here: &[String],
    modules: &BTreeSet<Vec<String>>,
) -> Option<Vec<String>> {
    let first = path.first()?;
    let mut base = here.to_vec();
    let mut rest = path;
    match first.as_str() {
        "crate" | "$crate" => {
            base.clear();
            rest = &path[1..];
        }
        "self" => rest = &path[1..],
        "super" => {
            while rest.first().is_some_and(|s| s == "super") {
                base.pop()?;
                rest = &rest[1..];
            }
        }
        _ => {
            let mut child = here.to_vec();
            child.push(first.clone());
            if !modules.contains(&child) {
                return None;
            }
        }
    }
    base.extend(rest.iter().cloned());
    Some(base)
}

fn parse(root: &Path, path: &Path, modules: &BTreeSet<Vec<String>>) -> Source {
    let rel = path.strip_prefix(root).unwrap();
    let module = module_of(rel);
    let layer = match rel.components().count() {
        1 if rel == Path::new("lib.rs") => None,
        _ => {
            let top = rel.iter().next().unwrap().to_string_lossy().into_owned();
            let found = LAYERS.iter().position(|l| *l == top);
            assert!(
                found.is_some() && rel.components().count() > 1,
                "rust/{}: every file lives in a layer folder ({})",
                rel.display(),
                LAYERS.join(", ")
            );
            found
        }
    };
    let text = fs::read_to_string(path).unwrap();
    let mut src = Source {
        file: format!("rust/{}", rel.display()),
        module: module.clone(),
        layer,
        paths: Vec::new(),
        scope: BTreeMap::new(),
    };
    // Inline `mod name {` blocks: (indent, name); rustfmt closes each at its own indent.
    let mut inline: Vec<(usize, String)> = Vec::new();
    let mut pending: Option<(usize, String)> = None;
    for (i, raw) in text.lines().enumerate() {
        let no = i + 1;
        let code = code_of(raw);
        let trimmed = code.trim();
        let indent = code.len() - code.trim_start().len();
        let here: Vec<String> = module
            .iter()
            .cloned()
            .chain(inline.iter().map(|(_, n)| n.clone()))
            .collect();
        if let Some((start, mut acc)) = pending.take() {
            acc.push(' ');
            acc.push_str(trimmed);
            if acc.ends_with(';') {
                use_item(&mut src, start, &acc, &here, inline.is_empty(), modules);
            } else {
                pending = Some((start, acc));
            }
            continue;
        }
        if trimmed == "}" && inline.last().is_some_and(|(d, _)| *d == indent) {
            inline.pop();
            continue;
        }
        let item = trimmed
            .strip_prefix("pub(crate) ")
            .or_else(|| trimmed.strip_prefix("pub(super) "))
            .or_else(|| trimmed.strip_prefix("pub "))
            .unwrap_or(trimmed);
        if let Some(m) = item.strip_prefix("mod ") {
            if let Some(name) = m.strip_suffix('{') {
                inline.push((indent, name.trim().to_string()));
            }
            continue;
        }
        if item.starts_with("use ") {
            if item.ends_with(';') {
                use_item(&mut src, no, item, &here, inline.is_empty(), modules);
            } else {
                pending = Some((no, item.to_string()));
            }
            continue;
        }
        // Inline paths: `crate::a::b`, `super::x`, `self::x`, `child::x`.
        let chars: Vec<char> = code.chars().collect();
        let mut k = 0;
        while k < chars.len() {
            let starts = is_ident(chars[k])
                && (k == 0 || !(is_ident(chars[k - 1]) || chars[k - 1] == ':'))
                || chars[k] == '$';
            if !starts {
                k += 1;
                continue;
            }
            let mut j = k;
            while j < chars.len() && (is_ident(chars[j]) || chars[j] == ':' || chars[j] == '$') {
                j += 1;
            }
            let word: String = chars[k..j].iter().collect();
            if word.contains("::") {
                let segs = split_path(word.trim_end_matches(':'));
                if let Some(abs) = absolute(&segs, &here, modules) {
                    src.paths.push((no, abs));
                }
            }
            k = j.max(k + 1);
        }
    }
    src
}

fn use_item(
    src: &mut Source,
    no: usize,
    item: &str,
    here: &[String],
    top: bool,
    modules: &BTreeSet<Vec<String>>,
) {
    let item = item
        .trim_start_matches("pub(crate) ")
        .trim_start_matches("pub ");
    let tree = item.trim_start_matches("use ").trim_end_matches(';');
    let mut leaves = Vec::new();
    expand(&[], tree, &mut leaves);
    for (path, name) in leaves {
        if let Some(abs) = absolute(&path, here, modules) {
            if top && name != "*" {
                src.scope.insert(name, abs.clone());
            }
            src.paths.push((no, abs));
        }
    }
}

/// The file defining the item at `path`, following the re-exports of the files on the way.
fn resolve(
    path: &[String],
    sources: &[Source],
    by_module: &BTreeMap<Vec<String>, usize>,
    hops: usize,
) -> Option<usize> {
    let cut = (0..=path.len())
        .rev()
        .find(|&n| by_module.contains_key(&path[..n]))?;
    let file = by_module[&path[..cut]];
    if cut < path.len() && hops < 8 {
        if let Some(target) = sources[file].scope.get(&path[cut]) {
            let mut next = target.clone();
            next.extend(path[cut + 1..].iter().cloned());
            return resolve(&next, sources, by_module, hops + 1).or(Some(file));
        }
    }
    Some(file)
}

#[test]
fn layers_import_downward_and_files_form_no_cycle() {
    let root = rust_dir();
    let mut files = Vec::new();
    walk(&root, &mut files);
    files.sort();
    let modules: BTreeSet<Vec<String>> = files
        .iter()
        .map(|f| module_of(f.strip_prefix(&root).unwrap()))
        .collect();
    let sources: Vec<Source> = files.iter().map(|f| parse(&root, f, &modules)).collect();
    let by_module: BTreeMap<Vec<String>, usize> = sources
        .iter()
        .enumerate()
        .map(|(i, s)| (s.module.clone(), i))
        .collect();

    let mut problems = Vec::new();
    // edges[a][b] = first line of a naming something of b
    let mut edges: Vec<BTreeMap<usize, usize>> = vec![BTreeMap::new(); sources.len()];
    for (a, src) in sources.iter().enumerate() {
        let Some(la) = src.layer else { continue };
        for (no, path) in &src.paths {
            let Some(b) = resolve(path, &sources, &by_module, 0) else {
                continue;
            };
            if b == a {
                continue;
            }
            let Some(lb) = sources[b].layer else { continue };
            if lb > la {
                problems.push(format!(
                    "{}:{no}: `crate::{}` is in {} (layer {}), above this file's layer {} \
                     (bottom up: {})",
                    src.file,
                    path.join("::"),
                    sources[b].file,
                    LAYERS[lb],
                    LAYERS[la],
                    LAYERS.join(" < ")
                ));
            }
            edges[a].entry(b).or_insert(*no);
        }
    }

    // Cycles: a depth-first search reporting each back edge's loop once.
    let mut state = vec![0u8; sources.len()]; // 0 new, 1 on the stack, 2 done
    let mut stack: Vec<usize> = Vec::new();
    fn visit(
        a: usize,
        edges: &[BTreeMap<usize, usize>],
        state: &mut [u8],
        stack: &mut Vec<usize>,
        sources: &[Source],
        problems: &mut Vec<String>,
    ) {
        state[a] = 1;
        stack.push(a);
        for &b in edges[a].keys() {
            if state[b] == 1 {
                let from = stack.iter().position(|&x| x == b).unwrap();
                let ring: Vec<usize> = stack[from..].iter().copied().chain([b]).collect();
                let steps: Vec<String> = ring
                    .windows(2)
                    .map(|w| format!("{}:{}", sources[w[0]].file, edges[w[0]][&w[1]]))
                    .collect();
                problems.push(format!(
                    "import cycle: {} -> {}",
                    steps.join(" -> "),
                    sources[b].file
                ));
            } else if state[b] == 0 {
                visit(b, edges, state, stack, sources, problems);
            }
        }
        stack.pop();
        state[a] = 2;
    }
    for a in 0..sources.len() {
        if state[a] == 0 {
            visit(a, &edges, &mut state, &mut stack, &sources, &mut problems);
        }
    }
    assert!(
        problems.is_empty(),
        "{} layer problem(s) in rust/ (docs/architecture.md, \"Layers\"):\n{}",
        problems.len(),
        problems.join("\n")
    );
}

/// The lines of the first fenced block after the heading `heading` of docs/architecture.md.
fn doc_block(heading: &str) -> Vec<String> {
    let doc =
        Path::new(option_env!("CARGO_MANIFEST_DIR").unwrap_or(".")).join("docs/architecture.md");
    let text = fs::read_to_string(doc).unwrap();
    let at = text
        .find(&format!("\n{heading}\n"))
        .unwrap_or_else(|| panic!("docs/architecture.md has no heading {heading:?}"));
    let rest = &text[at..];
    let open = rest.find("\n```").unwrap();
    let body = &rest[open + 4..];
    let body = &body[body.find('\n').unwrap() + 1..];
    let close = body.find("\n```").unwrap();
    body[..close].lines().map(str::to_string).collect()
}

/// docs/architecture.md's picture of the layers names the folders of `rust/`, top down, and the
/// folders of `rust/` are the layers (its table "Where things live", which names every file of
/// `rust/` and `python/avservo/`, is checked by tests/test_layout.py).
#[test]
fn the_architecture_page_shows_the_tree() {
    let picture: Vec<String> = doc_block("## Layers")
        .iter()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect();
    let expected: Vec<String> = LAYERS.iter().rev().map(|l| format!("rust/{l}/")).collect();
    assert_eq!(
        picture, expected,
        "the Layers picture of docs/architecture.md"
    );

    let root = rust_dir();
    let mut dirs: Vec<String> = fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    dirs.sort();
    let mut layers: Vec<String> = LAYERS.iter().map(|l| l.to_string()).collect();
    layers.sort();
    assert_eq!(dirs, layers, "the folders of rust/ are the layers");
}
