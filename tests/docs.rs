//! The documentation against the code: the CLI reference and the console's
//! keys cannot drift from their definitions, the man page and completions
//! come out of the binary, and the README stays a front door.

use crate::support::bs;
use ballstriker::tui::action::PaneId;
use ballstriker::tui::keymap::Keymap;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn stdout_of(args: &[&str]) -> String {
    let out = bs().args(args).output().expect("run ballstriker");
    assert!(
        out.status.success(),
        "ballstriker {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

/// `docs/cli.md` is exactly what `ballstriker docs cli` prints. With
/// `BALLSTRIKER_BLESS=1` the test writes it instead.
#[test]
fn cli_md_matches_the_cli() {
    let generated = stdout_of(&["docs", "cli"]);
    let path = root().join("docs/cli.md");
    if std::env::var_os("BALLSTRIKER_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("write docs/cli.md");
    }
    let on_disk = read("docs/cli.md");
    if on_disk == generated {
        return;
    }
    let (mut line, mut want, mut have) = (0, "", "");
    for (i, pair) in generated
        .lines()
        .map(Some)
        .chain(std::iter::repeat(None))
        .zip(on_disk.lines().map(Some).chain(std::iter::repeat(None)))
        .enumerate()
    {
        match pair {
            (None, None) => break,
            (g, d) if g != d => {
                line = i + 1;
                want = g.unwrap_or("(end of file)");
                have = d.unwrap_or("(end of file)");
                break;
            }
            _ => {}
        }
    }
    panic!(
        "docs/cli.md differs from the CLI's definition from line {line}:\n  the CLI: {want}\n  the file: {have}\n\
         regenerate it: cargo run --locked -- docs cli > docs/cli.md (or BALLSTRIKER_BLESS=1 on this test)"
    );
}

/// The rows of a `## heading` section's table: the first cell, without its backticks.
fn section_rows(doc: &str, heading: &str) -> Option<Vec<String>> {
    let mut lines = doc.lines().skip_while(|l| l.trim() != heading);
    lines.next()?;
    let rows = lines
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| `"))
        .filter_map(|l| {
            let cell = l.trim_start_matches('|').split(" | ").next()?.trim();
            Some(cell.trim_matches('`').to_string())
        })
        .collect();
    Some(rows)
}

fn check_table(doc: &str, heading: &str, keys: &[(String, &str)], errors: &mut Vec<String>) {
    let Some(rows) = section_rows(doc, heading) else {
        errors.push(format!("docs/console.md has no section `{heading}`"));
        return;
    };
    for (key, help) in keys {
        if !rows.iter().any(|r| r == key) {
            errors.push(format!(
                "docs/console.md, `{heading}`: key `{key}` ({help}) is bound in src/tui/keymap.rs \
                 but has no row `| `{key}` | … |`"
            ));
        }
    }
    for r in &rows {
        if !keys.iter().any(|(k, _)| k == r) {
            errors.push(format!(
                "docs/console.md, `{heading}`: row `{r}` is no key of it in src/tui/keymap.rs"
            ));
        }
    }
}

/// Every key of every pane, the global keys and the replay's, in
/// docs/console.md's table for it, and no row for a key that is not bound.
#[test]
fn console_md_lists_every_key() {
    let doc = read("docs/console.md");
    let live = Keymap::default();
    let mut errors = Vec::new();
    let label = |keys: &[ballstriker::tui::keymap::Key]| {
        keys.iter()
            .map(|k| k.label())
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let global: Vec<(String, &str)> = live
        .global
        .iter()
        .map(|b| (label(&b.keys), b.help))
        .collect();
    check_table(&doc, "## Everywhere", &global, &mut errors);
    for pane in PaneId::ALL {
        let heading = format!("## {}", pane.title());
        check_table(&doc, &heading, &live.pane_help(pane), &mut errors);
    }
    // The replay's own keys: those its global table has beyond the live one's.
    let replay: Vec<(String, &str)> = Keymap::replay()
        .global
        .iter()
        .filter(|b| !live.global.iter().any(|g| g.action == b.action))
        .map(|b| (label(&b.keys), b.help))
        .collect();
    assert!(!replay.is_empty(), "the replay has keys of its own");
    check_table(&doc, "## Replay", &replay, &mut errors);
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

#[test]
fn man_page_is_roff_with_every_command() {
    let page = stdout_of(&["man"]);
    assert!(
        page.contains(".TH ballstriker 1"),
        "{}",
        &page[..page.len().min(400)]
    );
    for needle in [
        ".SH SYNOPSIS",
        ".SH COMMANDS",
        ".SS \"ballstriker strike\"",
        "docs/guide.md",
    ] {
        assert!(page.contains(needle), "the man page lacks {needle}");
    }
    assert!(
        page.contains("\\fB\\-\\-target\\-m <TARGET_M>\\fR"),
        "strike's --target-m"
    );
}

#[test]
fn completions_for_each_shell() {
    for (shell, mark) in [
        ("bash", "complete -F _ballstriker"),
        ("zsh", "#compdef ballstriker"),
        ("fish", "complete -c ballstriker"),
    ] {
        let script = stdout_of(&["completions", shell]);
        assert!(script.contains(mark), "{shell}: no {mark}");
        assert!(
            script.contains("target-m"),
            "{shell}: strike's --target-m missing"
        );
        assert!(
            script.contains("launch-point"),
            "{shell}: calibrate launch-point missing"
        );
    }
    bs().args(["completions", "tcsh"]).assert().code(2);
}

/// A heading's anchor as GitHub makes it: lower case, spaces to hyphens,
/// punctuation dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn anchors(text: &str) -> Vec<String> {
    text.lines()
        .filter(|l| l.starts_with('#'))
        .map(|l| slug(l.trim_start_matches('#')))
        .collect()
}

/// Relative links of a Markdown file that name a file which is not there, or
/// a heading that its file does not have.
fn dead_links(rel: &str, text: &str) -> Vec<String> {
    let dir = root().join(rel);
    let dir = dir.parent().unwrap_or(Path::new("."));
    let mut dead = Vec::new();
    for part in text.split("](").skip(1) {
        let Some(target) = part.split(')').next() else {
            continue;
        };
        if target.contains("://") || target.starts_with("mailto:") {
            continue;
        }
        let (file, fragment) = target.split_once('#').unwrap_or((target, ""));
        let path = if file.is_empty() {
            root().join(rel)
        } else {
            dir.join(file)
        };
        if !path.exists() {
            dead.push(format!("{rel}: link to {target}: no file {file}"));
            continue;
        }
        if !fragment.is_empty() && path.extension().is_some_and(|e| e == "md") {
            let body = std::fs::read_to_string(&path).unwrap_or_default();
            if !anchors(&body).iter().any(|a| a == fragment) {
                dead.push(format!(
                    "{rel}: link to {target}: {file} has no heading #{fragment}"
                ));
            }
        }
    }
    dead
}

#[test]
fn readme_is_a_front_door_and_the_docs_links_hold() {
    let readme = read("README.md");
    let n = readme.lines().count();
    assert!(n <= 200, "README.md has {n} lines (at most 200)");
    for (i, l) in readme.lines().enumerate() {
        let w = l.chars().count();
        assert!(
            w <= 120,
            "README.md:{}: {w} characters (at most 120)",
            i + 1
        );
    }
    for needle in ["make run", "make test", "docs/guide.md", "E-STOP"] {
        assert!(
            readme.contains(needle),
            "README.md does not mention {needle}"
        );
    }
    let mut dead = dead_links("README.md", &readme);
    for doc in [
        "guide",
        "console",
        "cli",
        "design",
        "measurements",
        "protocol",
    ] {
        let rel = format!("docs/{doc}.md");
        dead.extend(dead_links(&rel, &read(&rel)));
    }
    assert!(dead.is_empty(), "{}", dead.join("\n"));
}
