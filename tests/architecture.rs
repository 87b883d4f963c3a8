//! The tree's architecture, checked on the source itself:
//!
//! * the core (`can`, `vehicle`, `control`, `safety`, `gateway`) imports nothing from the
//!   shells (`daemon`, `rt`, `sim`, `cli`, `config`) and nothing that does I/O or reads a
//!   clock (clap, sockets, system calls, threads, files, processes, the environment,
//!   `Instant`, `SystemTime`, logging, printing). Every path is resolved first: `use` trees
//!   with groups (`use crate::{a, b::{c}}`), `super::super`, `self::`, renames and aliases
//!   (`use std::time as t; t::Instant`), inline modules, paths in expressions, types and
//!   attributes, and the tokens of macro calls;
//! * no function is longer than [`FN_LINES_MAX`] lines and no file longer than
//!   [`FILE_LINES_MAX`] lines unless its doc comment says why, in a line beginning
//!   `Why this is long:`.
//!
//! The source is read by a small Rust lexer of its own (comments, strings, raw strings, char
//! literals and lifetimes), so the check needs no parser crate.
//!
//! `cargo test --test architecture -- --nocapture` prints the longest functions, the files
//! over the limit and what each core module imports.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Modules of the pure core.
const CORE: [&str; 5] = ["can", "vehicle", "control", "safety", "gateway"];
/// Modules of the shells and the edge: the core never imports them.
const SHELLS: [&str; 5] = ["daemon", "rt", "sim", "cli", "config"];
/// Crates the core does not use: the command line, sockets, system calls, service manager,
/// threads, logging, plotting, async I/O.
const FORBIDDEN_CRATES: [&str; 10] = [
    "clap",
    "socketcan",
    "libc",
    "signal_hook",
    "sd_notify",
    "tracing",
    "tracing_subscriber",
    "rayon",
    "plotters",
    "tokio",
];
/// Parts of the standard library the core does not use (the path itself or below it).
const FORBIDDEN_STD: [&str; 14] = [
    "std::fs",
    "std::net",
    "std::thread",
    "std::process",
    "std::env",
    "std::os",
    "std::time::Instant",
    "std::time::SystemTime",
    "std::time::UNIX_EPOCH",
    "std::io::stdin",
    "std::io::stdout",
    "std::io::stderr",
    "std::sync::mpsc",
    "std::sync::Mutex",
];
/// Macros that write to the terminal.
const FORBIDDEN_MACROS: [&str; 5] = ["println", "eprintln", "print", "eprint", "dbg"];

/// [lines] longest function without a reason.
const FN_LINES_MAX: usize = 80;
/// [lines] longest file without a reason.
const FILE_LINES_MAX: usize = 600;
/// Begins the doc line that says why a file or a function is longer than the limit.
const LONG_REASON: &str = "Why this is long:";

// --- lexer ------------------------------------------------------------------------------

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    /// Punctuation; `::`, `!=`, `->` and `=>` as one token.
    Punct(String),
    /// A literal (string, char, number): its text does not matter here.
    Lit,
}

#[derive(Clone, Debug)]
struct Token {
    tok: Tok,
    line: usize,
}

impl Token {
    fn is(&self, p: &str) -> bool {
        matches!(&self.tok, Tok::Punct(s) | Tok::Ident(s) if s == p)
    }
    fn ident(&self) -> Option<&str> {
        match &self.tok {
            Tok::Ident(s) => Some(s),
            _ => None,
        }
    }
}

/// The tokens of Rust source, comments dropped, each with its 1-based line.
fn lex(src: &str) -> Vec<Token> {
    let c: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let (mut i, mut line) = (0, 1);
    let ident_start = |ch: char| ch.is_alphabetic() || ch == '_';
    let ident_char = |ch: char| ch.is_alphanumeric() || ch == '_';
    while i < c.len() {
        let ch = c[i];
        let next = c.get(i + 1).copied().unwrap_or('\0');
        let start_line = line;
        if ch == '\n' {
            line += 1;
            i += 1;
        } else if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && next == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && next == '*' {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    line += usize::from(c[i] == '\n');
                    i += 1;
                }
            }
        } else if let Some(len) = raw_string_prefix(&c[i..]) {
            // r"..", r#".."#, br"..", cr"..": no escapes; ends at a quote and as many #.
            let hashes = c[i..i + len].iter().filter(|&&h| h == '#').count();
            i += len;
            while i < c.len() {
                if c[i] == '"' && (1..=hashes).all(|k| c.get(i + k) == Some(&'#')) {
                    i += 1 + hashes;
                    break;
                }
                line += usize::from(c[i] == '\n');
                i += 1;
            }
            out.push(Token {
                tok: Tok::Lit,
                line: start_line,
            });
        } else if ch == '"' || ((ch == 'b' || ch == 'c') && next == '"') {
            i += if ch == '"' { 1 } else { 2 };
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    i += 1;
                }
                line += usize::from(c.get(i) == Some(&'\n'));
                i += 1;
            }
            i += 1;
            out.push(Token {
                tok: Tok::Lit,
                line: start_line,
            });
        } else if ch == '\'' || (ch == 'b' && next == '\'') {
            // A char literal ('a', '\n', '\u{..}', b'x') or a lifetime / label ('a).
            let q = if ch == '\'' { i } else { i + 1 };
            let after = c.get(q + 1).copied().unwrap_or('\0');
            let closes = c.get(q + 2) == Some(&'\'');
            if after == '\\' || closes || ch == 'b' {
                i = q + 1;
                while i < c.len() && c[i] != '\'' {
                    if c[i] == '\\' {
                        i += 1;
                    }
                    i += 1;
                }
                i += 1;
                out.push(Token {
                    tok: Tok::Lit,
                    line: start_line,
                });
            } else {
                i = q + 1;
                while i < c.len() && ident_char(c[i]) {
                    i += 1;
                }
                out.push(Token {
                    tok: Tok::Lit,
                    line: start_line,
                });
            }
        } else if ch == 'r' && next == '#' && c.get(i + 2).is_some_and(|&n| ident_start(n)) {
            let s = i + 2;
            i = s;
            while i < c.len() && ident_char(c[i]) {
                i += 1;
            }
            out.push(Token {
                tok: Tok::Ident(c[s..i].iter().collect()),
                line,
            });
        } else if ident_start(ch) {
            let s = i;
            while i < c.len() && ident_char(c[i]) {
                i += 1;
            }
            out.push(Token {
                tok: Tok::Ident(c[s..i].iter().collect()),
                line,
            });
        } else if ch.is_ascii_digit() {
            while i < c.len()
                && (ident_char(c[i])
                    || (c[i] == '.' && c.get(i + 1).is_some_and(|d| d.is_ascii_digit())))
            {
                i += 1;
            }
            out.push(Token {
                tok: Tok::Lit,
                line,
            });
        } else {
            let two: String = [ch, next].iter().collect();
            let p = if ["::", "!=", "->", "=>"].contains(&two.as_str()) {
                i += 2;
                two
            } else {
                i += 1;
                ch.to_string()
            };
            out.push(Token {
                tok: Tok::Punct(p),
                line,
            });
        }
    }
    out
}

/// Length of a raw string's opening (`r#"`, `br"`, ...) at the start of `c`, if there is one.
fn raw_string_prefix(c: &[char]) -> Option<usize> {
    let mut k = 0;
    if matches!(c.first(), Some('b' | 'c')) {
        k = 1;
    }
    if c.get(k) != Some(&'r') {
        return None;
    }
    k += 1;
    while c.get(k) == Some(&'#') {
        k += 1;
    }
    (c.get(k) == Some(&'"')).then_some(k + 1)
}

// --- sources ----------------------------------------------------------------------------

/// One source file of the library or the binary, with its module path.
struct Source {
    /// Relative to the crate root, for messages.
    rel: String,
    /// Module path from the crate root: `["safety", "rx"]`.
    module: Vec<String>,
    text: String,
    tokens: Vec<Token>,
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

fn sources() -> Vec<Source> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let src = root.join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files
        .into_iter()
        .map(|p| {
            let mut module: Vec<String> = p
                .strip_prefix(&src)
                .unwrap()
                .with_extension("")
                .iter()
                .map(|c| c.to_string_lossy().into_owned())
                .collect();
            if module.last().is_some_and(|m| m == "mod") {
                module.pop();
            }
            if module == ["lib"] || module == ["main"] {
                module.clear();
            }
            let text = std::fs::read_to_string(&p).unwrap();
            let tokens = lex(&text);
            Source {
                rel: p.strip_prefix(root).unwrap().display().to_string(),
                module,
                text,
                tokens,
            }
        })
        .collect()
}

// --- paths ------------------------------------------------------------------------------

/// A path as written (`super`, `crate`, `self` and a leading `::` kept; `*` for a glob), the
/// module it is written in, and its line.
#[derive(Clone, Debug)]
struct UsePath {
    module: Vec<String>,
    segments: Vec<String>,
    line: usize,
}

/// What a file names: every path, the aliases its `use` items introduce, its macro calls.
#[derive(Default)]
struct Names {
    paths: Vec<UsePath>,
    /// (module, alias) -> the path the alias stands for.
    aliases: BTreeMap<(Vec<String>, String), Vec<String>>,
    /// (macro name, line).
    macros: Vec<(String, usize)>,
}

/// One `use` tree from `t[*i]`, flattened into (full path, alias) pairs; stops after the
/// tree (at `,`, `}` or `;`).
fn use_tree(
    t: &[Token],
    i: &mut usize,
    prefix: &mut Vec<String>,
    out: &mut Vec<(Vec<String>, String)>,
) {
    let depth = prefix.len();
    while let Some(tok) = t.get(*i) {
        if tok.is("::") {
            if prefix.is_empty() {
                prefix.push("::".into());
            }
            *i += 1;
        } else if tok.is("{") {
            *i += 1;
            while *i < t.len() && !t[*i].is("}") {
                use_tree(t, i, prefix, out);
                if t.get(*i).is_some_and(|x| x.is(",")) {
                    *i += 1;
                }
            }
            *i += 1;
            break;
        } else if tok.is("*") {
            let mut full = prefix.clone();
            full.push("*".into());
            out.push((full, String::new()));
            *i += 1;
            break;
        } else if let Some(name) = tok.ident() {
            let name = name.to_string();
            *i += 1;
            if t.get(*i).is_some_and(|x| x.is("::")) {
                prefix.push(name);
                continue;
            }
            let mut full = prefix.clone();
            if name != "self" {
                full.push(name.clone());
            }
            let mut alias = full.last().cloned().unwrap_or_default();
            if t.get(*i).is_some_and(|x| x.is("as")) {
                alias = t
                    .get(*i + 1)
                    .and_then(|x| x.ident())
                    .unwrap_or("_")
                    .to_string();
                *i += 2;
            }
            out.push((full, alias));
            break;
        } else {
            break;
        }
    }
    prefix.truncate(depth);
}

/// Every path, alias and macro call of a file whose module is `module`.
fn names(module: &[String], t: &[Token]) -> Names {
    let mut n = Names::default();
    let mut modules: Vec<(Vec<String>, usize)> = vec![(module.to_vec(), 0)];
    let mut depth = 0usize;
    let mut i = 0;
    while i < t.len() {
        let here = modules.last().map(|m| m.0.clone()).unwrap_or_default();
        let tok = &t[i];
        if tok.is("mod") && t.get(i + 2).is_some_and(|x| x.is("{")) {
            if let Some(name) = t.get(i + 1).and_then(|x| x.ident()) {
                let mut m = here.clone();
                m.push(name.to_string());
                depth += 1;
                modules.push((m, depth));
                i += 3;
                continue;
            }
        }
        if tok.is("{") {
            depth += 1;
        } else if tok.is("}") {
            if modules.last().is_some_and(|m| m.1 == depth) && modules.len() > 1 {
                modules.pop();
            }
            depth = depth.saturating_sub(1);
        } else if tok.is("use")
            && t.get(i + 1)
                .is_some_and(|x| x.ident().is_some() || x.is("::"))
        {
            let line = tok.line;
            i += 1;
            let mut flat = Vec::new();
            use_tree(t, &mut i, &mut Vec::new(), &mut flat);
            for (segments, alias) in flat {
                if !alias.is_empty() && alias != "_" {
                    n.aliases.insert((here.clone(), alias), segments.clone());
                }
                n.paths.push(UsePath {
                    module: here.clone(),
                    segments,
                    line,
                });
            }
            continue;
        } else if let Some(name) = tok.ident() {
            if t.get(i + 1).is_some_and(|x| x.is("!"))
                && t.get(i + 2)
                    .is_some_and(|x| x.is("(") || x.is("[") || x.is("{"))
            {
                n.macros.push((name.to_string(), tok.line));
            }
            // A path: ident (:: ident)*, or ::ident...
            let mut segments = vec![name.to_string()];
            if i > 0 && t[i - 1].is("::") && (i < 2 || t[i - 2].ident().is_none()) {
                segments.insert(0, "::".into());
            }
            let mut j = i + 1;
            while t.get(j).is_some_and(|x| x.is("::")) {
                match t.get(j + 1).and_then(|x| x.ident()) {
                    Some(s) => segments.push(s.to_string()),
                    None => break,
                }
                j += 2;
            }
            if segments.len() > 1 {
                n.paths.push(UsePath {
                    module: here,
                    segments,
                    line: tok.line,
                });
                i = j;
                continue;
            }
        }
        i += 1;
    }
    n
}

/// The path `u`, written in `module`, from the crate root (`["crate", ...]`) or from an
/// external crate (`["std", ...]`), aliases from `use` items expanded.
fn resolve(
    module: &[String],
    u: &[String],
    aliases: &BTreeMap<(Vec<String>, String), Vec<String>>,
    hops: usize,
) -> Vec<String> {
    let Some(first) = u.first() else {
        return Vec::new();
    };
    match first.as_str() {
        "::" => u[1..].to_vec(),
        "crate" => u.to_vec(),
        "self" | "super" => {
            let mut base = module.to_vec();
            let mut rest = u;
            while let Some(s) = rest.first() {
                match s.as_str() {
                    "self" => {}
                    "super" => {
                        base.pop();
                    }
                    _ => break,
                }
                rest = &rest[1..];
            }
            let mut v = vec!["crate".to_string()];
            v.extend(base);
            v.extend(rest.iter().cloned());
            v
        }
        name if hops < 8 => {
            for k in (0..=module.len()).rev() {
                if let Some(full) = aliases.get(&(module[..k].to_vec(), name.to_string())) {
                    if full.as_slice() != u {
                        let mut v = resolve(&module[..k], full, aliases, hops + 1);
                        v.extend(u[1..].iter().cloned());
                        return v;
                    }
                }
            }
            u.to_vec()
        }
        _ => u.to_vec(),
    }
}

/// Why the resolved `path` may not be used in the core, if it may not.
fn forbidden(path: &[String]) -> Option<String> {
    let joined = path.join("::");
    let first = path.first()?;
    if first == "crate" {
        let top = path.get(1)?;
        return SHELLS
            .contains(&top.as_str())
            .then(|| format!("`{joined}`: the core imports no shell module"));
    }
    if FORBIDDEN_CRATES.contains(&first.as_str()) {
        return Some(format!("`{joined}`: crate {first} stays at the edge"));
    }
    // `std` and `core` alike; a glob stands for everything below its base.
    let std_form: Vec<&str> = path
        .iter()
        .map(|s| if s == "core" { "std" } else { s.as_str() })
        .collect();
    let glob = std_form.last() == Some(&"*");
    let base = std_form[..std_form.len() - usize::from(glob)].join("::");
    FORBIDDEN_STD
        .iter()
        .any(|f| {
            base == *f
                || base.starts_with(&format!("{f}::"))
                || (glob && f.starts_with(&format!("{base}::")))
        })
        .then(|| format!("`{joined}`: no I/O, threads or clocks in the core"))
}

/// The crate names of `[dependencies]` in Cargo.toml, as paths spell them.
fn dependencies() -> BTreeSet<String> {
    let toml = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml")).unwrap();
    let mut in_deps = false;
    let mut deps = BTreeSet::new();
    for line in toml.lines().map(str::trim) {
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
        } else if let (true, Some((name, _))) = (in_deps, line.split_once('=')) {
            deps.insert(name.trim().replace('-', "_"));
        }
    }
    deps
}

fn is_core(module: &[String]) -> bool {
    module.first().is_some_and(|m| CORE.contains(&m.as_str()))
}

/// Per top-level module, the other modules of the crate it uses (the arrows of the README's
/// architecture section).
fn module_graph(sources: &[Source]) -> BTreeMap<String, BTreeSet<String>> {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for s in sources {
        let from = s
            .module
            .first()
            .cloned()
            .unwrap_or_else(|| "main, lib".into());
        let n = names(&s.module, &s.tokens);
        for p in &n.paths {
            let path = resolve(&p.module, &p.segments, &n.aliases, 0);
            if let (Some("crate"), Some(top)) = (path.first().map(String::as_str), path.get(1)) {
                if *top != from {
                    graph.entry(from.clone()).or_default().insert(top.clone());
                }
            }
            // The binary's modules reach the library as `tvgw::`.
            if let (Some("tvgw"), Some(top)) = (path.first().map(String::as_str), path.get(1)) {
                graph.entry(from.clone()).or_default().insert(top.clone());
            }
        }
    }
    graph
}

/// Every forbidden use in the core's files ("file:line: why"), and per core module what it
/// uses of other modules, crates and `std`.
fn check_core(sources: &[Source]) -> (Vec<String>, BTreeMap<String, BTreeSet<String>>) {
    let deps = dependencies();
    let mut bad = Vec::new();
    let mut uses: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for s in sources.iter().filter(|s| is_core(&s.module)) {
        let n = names(&s.module, &s.tokens);
        for p in &n.paths {
            let path = resolve(&p.module, &p.segments, &n.aliases, 0);
            if let Some(why) = forbidden(&path) {
                bad.push(format!("{}:{}: {why}", s.rel, p.line));
            }
            let used = match path.first().map(String::as_str) {
                Some("crate") => path.get(1).cloned(),
                Some(std @ ("std" | "core" | "alloc")) if path.len() > 2 => {
                    Some(format!("{std}::{}", path[1]))
                }
                Some(dep) if deps.contains(dep) => Some(dep.to_string()),
                _ => None,
            };
            if let Some(used) = used.filter(|u| *u != s.module[0]) {
                uses.entry(s.module[0].clone()).or_default().insert(used);
            }
        }
        for (name, line) in &n.macros {
            if FORBIDDEN_MACROS.contains(&name.as_str()) {
                bad.push(format!(
                    "{}:{line}: `{name}!`: the core prints nothing",
                    s.rel
                ));
            }
        }
    }
    (bad, uses)
}

#[test]
fn the_core_imports_nothing_from_the_shells_and_does_no_io() {
    let sources = sources();
    assert!(
        sources.iter().filter(|s| is_core(&s.module)).count() > 20,
        "the core's files were not found"
    );
    let (bad, uses) = check_core(&sources);
    for (module, used) in &uses {
        let v: Vec<&str> = used.iter().map(String::as_str).collect();
        println!("core module {module} uses: {}", v.join(", "));
    }
    for (module, used) in module_graph(&sources) {
        let v: Vec<&str> = used.iter().map(String::as_str).collect();
        println!("{module} -> {}", v.join(", "));
    }
    assert!(
        bad.is_empty(),
        "forbidden imports in the core:\n{}",
        bad.join("\n")
    );
}

/// The checker itself, on every form a shell import or a clock could hide in.
#[test]
fn the_import_check_sees_through_groups_super_aliases_and_macros() {
    let cases = [
        ("use crate::{can, config};", true),
        ("use crate::{can::{frame, map}, sim::bus};", true),
        ("use crate::{can::{frame, map}, safety};", false),
        ("use super::super::daemon::Stats;", true),
        ("use super::super::can::Network;", false),
        ("use self::super::super::cli;", true),
        (
            "use crate::can as c; fn f() { let _ = c::Network::embedded(); }",
            false,
        ),
        (
            "use crate as root; fn f() { let _ = root::rt::now(); }",
            true,
        ),
        (
            "use std::time as t; fn f() { let _ = t::Instant::now(); }",
            true,
        ),
        ("use std::{io, time::{Duration, Instant}};", true),
        ("use std::time::Duration;", false),
        ("use std::time::*;", true),
        ("use core::time::Duration;", false),
        ("use ::std::fs::File;", true),
        ("fn f() { let _ = std::fs::read(\"x\"); }", true),
        ("fn f() { let _ = ::std::thread::sleep(d); }", true),
        ("fn f() -> crate::config::Config { todo!() }", true),
        ("fn f() { let _ = format!(\"{}\", crate::sim::X); }", true),
        ("fn f() { let _ = \"crate::sim::X\"; } // crate::cli", false),
        ("fn f() { println!(\"x\"); }", true),
        ("fn f() { if a != b {} }", false),
        ("#[derive(clap::ValueEnum)] enum E { A }", true),
        ("use socketcan::CanSocket;", true),
        ("mod inner { use super::super::super::rt; }", true),
        (
            "mod inner { use super::super::safety; } use super::super::rt as r;",
            true,
        ),
        ("use super::rt;", false),
        ("mod inner { fn f() {} } use super::can;", false),
        ("use std::io::BufRead;", false),
        ("use std::sync::OnceLock;", false),
        ("use std::thread;", true),
        (
            "fn f<'a>(x: &'a str) -> char { 'x' } use crate::daemon;",
            true,
        ),
        ("const S: &str = r#\"use crate::cli;\"#;", false),
    ];
    for (code, expect_bad) in cases {
        let s = Source {
            rel: "src/gateway/x.rs".into(),
            module: vec!["gateway".into(), "x".into()],
            text: code.into(),
            tokens: lex(code),
        };
        let (bad, _) = check_core(std::slice::from_ref(&s));
        assert_eq!(!bad.is_empty(), expect_bad, "{code}: {bad:?}");
    }
}

// --- lengths ----------------------------------------------------------------------------

/// A function and its length, from the `fn` line to its closing brace.
struct FnLen {
    file: String,
    name: String,
    line: usize,
    lines: usize,
}

/// Every function with a body in `t`.
fn functions(rel: &str, t: &[Token]) -> Vec<FnLen> {
    let mut out = Vec::new();
    for (i, tok) in t.iter().enumerate() {
        let Some(name) = t.get(i + 1).and_then(|x| x.ident()) else {
            continue;
        };
        if !tok.is("fn") {
            continue;
        }
        // The body: the first `{` outside parentheses and brackets; `;` means none.
        let mut nest = 0i32;
        let mut j = i + 2;
        let open = loop {
            match t.get(j) {
                None => break None,
                Some(x) if x.is("(") || x.is("[") => nest += 1,
                Some(x) if x.is(")") || x.is("]") => nest -= 1,
                Some(x) if nest == 0 && x.is(";") => break None,
                Some(x) if nest == 0 && x.is("{") => break Some(j),
                _ => {}
            }
            j += 1;
        };
        let Some(open) = open else { continue };
        let mut depth = 0;
        let close = t[open..].iter().position(|x| {
            depth += i32::from(x.is("{")) - i32::from(x.is("}"));
            depth == 0
        });
        if let Some(k) = close {
            out.push(FnLen {
                file: rel.to_string(),
                name: name.to_string(),
                line: tok.line,
                lines: t[open + k].line + 1 - tok.line,
            });
        }
    }
    out
}

/// The doc comment and attributes right above line `line` (1-based) say why it is long.
fn reason_above(text: &str, line: usize) -> bool {
    let lines: Vec<&str> = text.lines().collect();
    lines[..line.saturating_sub(1)]
        .iter()
        .rev()
        .map(|l| l.trim())
        .take_while(|l| l.starts_with("///") || l.starts_with("#[") || l.starts_with("//"))
        .any(|l| l.trim_start_matches('/').trim().starts_with(LONG_REASON))
}

/// The file's own doc (`//!`) says why it is long.
fn file_reason(text: &str) -> bool {
    text.lines()
        .filter_map(|l| l.trim().strip_prefix("//!"))
        .any(|l| l.trim().starts_with(LONG_REASON))
}

#[test]
fn no_function_or_file_is_long_without_a_reason() {
    let sources = sources();
    let mut fns: Vec<(FnLen, bool)> = sources
        .iter()
        .flat_map(|s| {
            functions(&s.rel, &s.tokens).into_iter().map(|f| {
                let r = reason_above(&s.text, f.line);
                (f, r)
            })
        })
        .collect();
    fns.sort_by(|a, b| b.0.lines.cmp(&a.0.lines).then(a.0.file.cmp(&b.0.file)));
    println!("longest functions (lines from `fn` to the closing brace):");
    for (f, r) in fns.iter().take(25) {
        println!(
            "{:5}  {}:{}  {}{}",
            f.lines,
            f.file,
            f.line,
            f.name,
            if *r { " (reason given)" } else { "" }
        );
    }
    let over = fns.iter().filter(|(f, _)| f.lines > FN_LINES_MAX).count();
    println!(
        "{over} functions over {FN_LINES_MAX} lines; {} functions in all",
        fns.len()
    );
    let mut bad: Vec<String> = fns
        .iter()
        .filter(|(f, r)| f.lines > FN_LINES_MAX && !r)
        .map(|(f, _)| format!("{}:{}: fn {} has {} lines", f.file, f.line, f.name, f.lines))
        .collect();
    for s in &sources {
        let lines = s.text.lines().count();
        if lines > FILE_LINES_MAX {
            let r = file_reason(&s.text);
            println!(
                "{lines:5}  {} (file{})",
                s.rel,
                if r { ", reason given" } else { "" }
            );
            if !r {
                bad.push(format!("{}: {lines} lines", s.rel));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "longer than {FN_LINES_MAX} lines (a function) or {FILE_LINES_MAX} (a file) without a \
         doc line beginning `{LONG_REASON}`:\n{}",
        bad.join("\n")
    );
}

#[test]
fn the_length_check_counts_from_fn_to_the_closing_brace() {
    let code = "impl X {\n    /// doc\n    fn a(&self, f: fn(u8) -> u8) -> [u8; 2] {\n        let s = \"}\";\n        '}'; // }\n    }\n    fn b();\n}\nfn c<'a>() where T: Fn() {}\n";
    let f = functions("x.rs", &lex(code));
    let got: Vec<(&str, usize, usize)> = f
        .iter()
        .map(|f| (f.name.as_str(), f.line, f.lines))
        .collect();
    assert_eq!(got, [("a", 3, 4), ("c", 9, 1)]);
    assert!(!reason_above(code, 3));
    assert!(reason_above(
        "/// Why this is long: a table.\n#[inline]\nfn x() {}\n",
        3
    ));
}
