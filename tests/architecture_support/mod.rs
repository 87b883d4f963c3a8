//! Reading Rust source for `tests/architecture.rs`: a small lexer of its own (comments,
//! strings, raw strings, char literals and lifetimes), the crate's files with their module
//! paths, and every path a file names (`use` trees flattened, aliases, macro arguments),
//! resolved from the crate root. No parser crate needed.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

// --- lexer ------------------------------------------------------------------------------

#[derive(Clone, Debug, PartialEq)]
pub enum Tok {
    Ident(String),
    /// Punctuation; `::`, `!=`, `->` and `=>` as one token.
    Punct(String),
    /// A literal (string, char, number): its text does not matter here.
    Lit,
}

#[derive(Clone, Debug)]
pub struct Token {
    pub tok: Tok,
    pub line: usize,
}

impl Token {
    pub fn is(&self, p: &str) -> bool {
        matches!(&self.tok, Tok::Punct(s) | Tok::Ident(s) if s == p)
    }
    pub fn ident(&self) -> Option<&str> {
        match &self.tok {
            Tok::Ident(s) => Some(s),
            _ => None,
        }
    }
}

/// The tokens of Rust source, comments dropped, each with its 1-based line.
pub fn lex(src: &str) -> Vec<Token> {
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
pub struct Source {
    /// Relative to the crate root, for messages.
    pub rel: String,
    /// Module path from the crate root: `["safety", "rx"]`.
    pub module: Vec<String>,
    pub text: String,
    pub tokens: Vec<Token>,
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

pub fn sources() -> Vec<Source> {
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
pub struct UsePath {
    pub module: Vec<String>,
    pub segments: Vec<String>,
    pub line: usize,
}

/// What a file names: every path, the aliases its `use` items introduce, its macro calls.
#[derive(Default)]
pub struct Names {
    pub paths: Vec<UsePath>,
    /// (module, alias) -> the path the alias stands for.
    pub aliases: BTreeMap<(Vec<String>, String), Vec<String>>,
    /// (macro name, line).
    pub macros: Vec<(String, usize)>,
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
pub fn names(module: &[String], t: &[Token]) -> Names {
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
pub fn resolve(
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
