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
//! The source is read by a small Rust lexer of its own (`tests/architecture_support`), so the
//! check needs no parser crate.
//!
//! `cargo test --test architecture -- --nocapture` prints the longest functions, the files
//! over the limit and what each core module imports.

mod architecture_support;

use std::collections::{BTreeMap, BTreeSet};

use architecture_support::{lex, names, resolve, sources, Source, Token};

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
