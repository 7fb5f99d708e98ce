//! Keeps docs/interface.md true where a machine can tell: every `starfix` subcommand (from
//! the real binary's `--help`) has its section there and is named in docs/ARCHITECTURE.md;
//! every flag of every command (from its `--help`) appears in its command's section; every
//! property of every JSON Schema in docs/schema/ and every class they describe appears; every
//! configuration key the parser reads (the key literals of `pipeline/src/config/`) and every
//! protocol key (`pipeline::decoders::keys_of`) appears; the example configurations in it
//! parse; and every section the code cites as `docs/interface.md "…"` exists as a heading.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the workspace root")
        .to_path_buf()
}

fn read(rel: &str) -> String {
    let p = root().join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn interface() -> String {
    read("docs/interface.md")
}

/// Every identifier-like word inside a backtick span of `text` (`` `[publish.mqtt]` `` gives
/// `publish` and `mqtt`; `` `"always"` `` gives `always`). Fenced blocks do not count: a key
/// that only the example shows is not documented.
fn code_words(text: &str) -> BTreeSet<String> {
    let mut prose = String::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if !fenced {
            prose.push_str(line);
            prose.push('\n');
        }
    }
    let mut out = BTreeSet::new();
    for (i, span) in prose.split('`').enumerate() {
        if i % 2 == 1 {
            for w in span.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')) {
                if !w.is_empty() {
                    out.insert(w.to_string());
                }
            }
        }
    }
    out
}

/// The headings of a Markdown text (without the `#`s), with their level and line index.
fn headings(text: &str) -> Vec<(usize, String, usize)> {
    let mut out = Vec::new();
    let mut fenced = false;
    for (n, line) in text.lines().enumerate() {
        if line.starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        let level = line.chars().take_while(|c| *c == '#').count();
        if level > 0 && line[level..].starts_with(' ') {
            out.push((level, line[level..].trim().to_string(), n));
        }
    }
    out
}

/// The text of the section under the heading `title` (up to the next heading of the same or a
/// higher level).
fn section(text: &str, title: &str) -> Option<String> {
    let hs = headings(text);
    let at = hs.iter().position(|(_, t, _)| t == title)?;
    let (level, _, start) = hs[at];
    let end = hs[at + 1..]
        .iter()
        .find(|(l, _, _)| *l <= level)
        .map_or(usize::MAX, |(_, _, n)| *n);
    Some(
        text.lines()
            .enumerate()
            .filter(|(n, _)| *n > start && *n < end)
            .map(|(_, l)| l)
            .collect::<Vec<_>>()
            .join("\n"),
    )
}

/// `--help` of a binary with these arguments.
fn help(bin: &str, args: &[&str]) -> String {
    let out = Command::new(bin)
        .args(args)
        .arg("--help")
        .output()
        .expect("run the binary");
    assert!(out.status.success(), "{bin} {args:?} --help failed");
    String::from_utf8(out.stdout).expect("UTF-8 help")
}

/// The lines of a clap help section (`Commands:`, `Options:`, `Arguments:`).
fn help_section<'a>(help: &'a str, name: &str) -> Vec<&'a str> {
    help.lines()
        .skip_while(|l| l.trim() != name)
        .skip(1)
        .take_while(|l| !l.trim().is_empty() && l.starts_with(' '))
        .collect()
}

/// The subcommands `starfix --help` lists (without clap's `help`).
fn subcommands() -> Vec<String> {
    let h = help(env!("CARGO_BIN_EXE_starfix"), &[]);
    let cmds: Vec<String> = help_section(&h, "Commands:")
        .iter()
        .filter(|l| l.starts_with("  ") && !l.starts_with("   "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect();
    assert!(cmds.len() >= 8, "too few subcommands parsed from:\n{h}");
    cmds
}

/// The flags (`--long` and `-s`) a help text's `Options:` section lists, without `--help`
/// and `--version`.
fn flags(help: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in help_section(help, "Options:") {
        let t = line.trim_start();
        if !t.starts_with('-') {
            continue; // a continuation line of a description
        }
        // "-q, --quiet  No progress…", "--config <CONFIG>  Rig…", "-n, --count <COUNT>"
        let spec = t.split("  ").next().unwrap_or("");
        for w in spec.split([',', ' ', '=']) {
            if w.starts_with('-') && w.len() > 1 {
                out.push(w.to_string());
            }
        }
    }
    out.retain(|f| !matches!(f.as_str(), "--help" | "-h" | "--version" | "-V"));
    out
}

#[test]
fn every_subcommand_has_its_section_and_is_in_the_architecture_map() {
    let doc = interface();
    let arch = read("docs/ARCHITECTURE.md");
    let mut missing = Vec::new();
    for c in subcommands() {
        let title = format!("`starfix {c}`");
        if section(&doc, &title).is_none() {
            missing.push(format!("docs/interface.md: no heading {title}"));
        }
        if !arch.contains(&format!("starfix {c}")) {
            missing.push(format!("docs/ARCHITECTURE.md: does not name `starfix {c}`"));
        }
    }
    if section(&doc, "`starfixd`").is_none() {
        missing.push("docs/interface.md: no heading `starfixd`".into());
    }
    assert!(missing.is_empty(), "{}", missing.join("\n"));
}

#[test]
fn every_flag_is_documented_in_its_commands_section() {
    let doc = interface();
    let mut missing = Vec::new();
    let mut check = |bin: &str, args: &[&str], title: &str| {
        let Some(text) = section(&doc, title) else {
            missing.push(format!("no section {title}"));
            return;
        };
        for f in flags(&help(bin, args)) {
            let shown = format!("`{f}");
            let in_row = text.contains(&format!("{f} ")) || text.contains(&format!("{f}`"));
            if !(text.contains(&shown) || in_row) {
                missing.push(format!("{title}: flag {f}"));
            }
        }
    };
    check(env!("CARGO_BIN_EXE_starfixd"), &[], "`starfixd`");
    for c in subcommands() {
        let title = format!("`starfix {c}`");
        check(env!("CARGO_BIN_EXE_starfix"), &[c.as_str()], &title);
    }
    assert!(
        missing.is_empty(),
        "docs/interface.md lacks:\n{}",
        missing.join("\n")
    );
}

/// Every property name anywhere in a schema (nested objects, array items, `$defs`).
fn schema_properties(v: &serde_json::Value, out: &mut BTreeSet<String>) {
    match v {
        serde_json::Value::Object(m) => {
            if let Some(serde_json::Value::Object(props)) = m.get("properties") {
                out.extend(props.keys().cloned());
            }
            for x in m.values() {
                schema_properties(x, out);
            }
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| schema_properties(x, out)),
        _ => {}
    }
}

#[test]
fn every_schema_class_and_property_is_documented() {
    let words = code_words(&interface());
    let dir = root().join("docs/schema");
    let mut schemas: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("docs/schema")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.to_string_lossy().ends_with(".schema.json"))
        .collect();
    schemas.sort();
    assert!(schemas.len() >= 10, "too few schemas in {}", dir.display());
    let mut missing = Vec::new();
    for p in &schemas {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).expect("read")).expect("JSON");
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let class = name.trim_end_matches(".schema.json").to_uppercase();
        if !words.contains(&class) {
            missing.push(format!("class {class} ({name})"));
        }
        let mut props = BTreeSet::new();
        schema_properties(&v, &mut props);
        for prop in props {
            if !words.contains(&prop) {
                missing.push(format!("{name}: property `{prop}`"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs/interface.md lacks:\n{}",
        missing.join("\n")
    );
}

/// The string literals of Rust source that are a call's first argument or follow `r, ` (the
/// table reader's helpers): the keys `pipeline/src/config/` reads. Comments and `#[cfg(test)]`
/// modules are skipped.
fn key_literals(src: &str) -> BTreeSet<String> {
    // Drop test modules: `#[cfg(test)]` then `mod tests {` runs to the end of the file; a
    // `#[cfg(test)] mod tests;` line is just skipped.
    let mut code = String::new();
    let mut lines = src.lines().peekable();
    while let Some(l) = lines.next() {
        if l.trim() == "#[cfg(test)]" {
            match lines.peek() {
                Some(n) if n.trim_end().ends_with('{') => break,
                Some(_) => {
                    lines.next();
                    continue;
                }
                None => break,
            }
        }
        code.push_str(l);
        code.push('\n');
    }
    let b = code.as_bytes();
    let mut out = BTreeSet::new();
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'\'' if b.get(i + 2) == Some(&b'\'') => i += 3, // a char literal such as '"'
            b'\'' if b.get(i + 1) == Some(&b'\\') && b.get(i + 3) == Some(&b'\'') => i += 4,
            b'"' => {
                let start = i + 1;
                let mut j = start;
                while j < b.len() && b[j] != b'"' {
                    j += if b[j] == b'\\' { 2 } else { 1 };
                }
                let lit = &code[start..j.min(b.len())];
                let before = code[..i].trim_end();
                let ident = !lit.is_empty()
                    && lit.starts_with(|c: char| c.is_ascii_lowercase())
                    && lit
                        .chars()
                        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
                if ident && (before.ends_with('(') || before.ends_with("r,")) {
                    out.insert(lit.to_string());
                }
                i = j + 1;
            }
            _ => i += 1,
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let p = e.expect("entry").path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") && !p.ends_with("tests.rs") {
            out.push(p);
        }
    }
}

#[test]
fn every_configuration_key_the_parser_reads_is_documented() {
    let doc = interface();
    let words = code_words(&doc);
    let mut files = Vec::new();
    rust_files(&root().join("pipeline/src/config"), &mut files);
    assert!(!files.is_empty(), "no configuration parser found");
    let mut keys = BTreeSet::new();
    for f in &files {
        keys.extend(key_literals(&std::fs::read_to_string(f).expect("read")));
    }
    // The scan must see the parser (or it would pass on nothing).
    for k in [
        "eop",
        "mount",
        "frames",
        "tracker_cross_arcsec",
        "topic_prefix",
        "replay",
    ] {
        assert!(keys.contains(k), "the key scan missed `{k}`: {keys:?}");
    }
    let mut missing: Vec<String> = keys
        .iter()
        .filter(|k| !words.contains(*k))
        .map(|k| format!("configuration key `{k}`"))
        .collect();
    for (protocol, _) in pipeline::config::PROTOCOLS {
        if !doc.contains(&format!("`{protocol}`")) {
            missing.push(format!("protocol `{protocol}`"));
        }
        for k in pipeline::decoders::keys_of(protocol).expect("a known protocol") {
            if !words.contains(k) {
                missing.push(format!("protocol key `{k}` of `{protocol}`"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs/interface.md lacks:\n{}",
        missing.join("\n")
    );
}

#[test]
fn the_example_configurations_parse() {
    let doc = interface();
    let mut blocks = Vec::new();
    let mut cur: Option<String> = None;
    for line in doc.lines() {
        match (&mut cur, line.trim_end()) {
            (None, "```toml") => cur = Some(String::new()),
            (Some(b), "```") => {
                blocks.push(std::mem::take(b));
                cur = None;
            }
            (Some(b), l) => {
                b.push_str(l);
                b.push('\n');
            }
            (None, _) => {}
        }
    }
    assert!(
        !blocks.is_empty(),
        "docs/interface.md has no ```toml example"
    );
    for b in &blocks {
        if let Err(e) = pipeline::config::Config::parse(b, "docs/interface.md", Path::new("/rig")) {
            panic!("a ```toml example of docs/interface.md does not parse: {e}\n{b}");
        }
    }
}

/// Where the tree cites `docs/interface.md "Title"` (or `` docs/interface.md `[table]` ``, or
/// `docs/interface.md, Title)`), the titles cited.
fn citations(text: &str) -> Vec<String> {
    const AT: &str = "docs/interface.md";
    let mut out = Vec::new();
    for (i, _) in text.match_indices(AT) {
        let rest = &text[i + AT.len()..];
        let rest = rest.strip_prefix(" (").unwrap_or(rest);
        if let Some(r) = rest.strip_prefix(" \"") {
            if let Some(end) = r.find('"').filter(|e| *e < 80 && !r[..*e].contains('\n')) {
                out.push(r[..end].to_string());
            }
        } else if let Some(r) = rest.strip_prefix(" `[") {
            if let Some(end) = r.find("]`") {
                out.push(format!("[{}]", &r[..end]));
            }
        } else if let Some(r) = rest.strip_prefix(", ") {
            if let Some(end) = r.find(')') {
                let t = &r[..end];
                if t.chars().next().is_some_and(|c| c.is_ascii_uppercase()) && !t.contains(',') {
                    out.push(t.to_string());
                }
            }
        }
    }
    out
}

fn cited_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let p = e.expect("entry").path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if p.is_dir() {
            if !(name.starts_with('.') && name != ".ci" || name == "target") {
                cited_files(&p, out);
            }
        } else if ["rs", "json", "md", "sh", "toml", "py"]
            .iter()
            .any(|x| p.extension().is_some_and(|e| e == *x))
        {
            out.push(p);
        }
    }
}

#[test]
fn every_cited_section_exists() {
    let doc = interface();
    let titles: Vec<String> = headings(&doc).into_iter().map(|(_, t, _)| t).collect();
    let mut files = Vec::new();
    cited_files(&root(), &mut files);
    let mut found = 0;
    let mut missing = Vec::new();
    for f in &files {
        if f.ends_with("daemon/tests/interface.rs") {
            continue; // its own comments describe the citation forms
        }
        let Ok(text) = std::fs::read_to_string(f) else {
            continue;
        };
        for c in citations(&text) {
            found += 1;
            // A quoted title is a heading; a `[table]` is in a heading's code span.
            let ok = if c.starts_with('[') {
                titles.iter().any(|t| t.contains(&format!("`{c}`")))
            } else {
                titles.iter().any(|t| t.trim_matches('`') == c)
            };
            if !ok {
                let rel = f.strip_prefix(root()).unwrap_or(f);
                missing.push(format!("{}: cites docs/interface.md {c:?}", rel.display()));
            }
        }
    }
    assert!(
        found >= 3,
        "found only {found} citations of docs/interface.md"
    );
    assert!(
        missing.is_empty(),
        "no such heading in docs/interface.md:\n{}",
        missing.join("\n")
    );
}

#[test]
fn the_exit_codes_are_the_ones_the_binaries_use() {
    let doc = interface();
    let text = section(&doc, "Exit codes").expect("an Exit codes section");
    for code in [0, 1, daemon::exit::EX_CONFIG] {
        assert!(
            text.contains(&format!("| {code} |")),
            "exit code {code} is not in the Exit codes table"
        );
    }
    // A configuration error really is 78, with file and key named.
    let out = Command::new(env!("CARGO_BIN_EXE_starfix"))
        .args(["budget", "--config"])
        .arg(root().join("docs/interface.md"))
        .output()
        .expect("run starfix");
    assert_eq!(
        out.status.code(),
        Some(i32::from(daemon::exit::EX_CONFIG)),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
