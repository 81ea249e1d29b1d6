//! The observation contract in the module tree: what the simulated world
//! knows (`src/sim`: the world, its cameras, its truth, its scorer) is
//! imported only by the binary's edge (`src/cli`, which wires a simulated
//! rig to its cameras and scorer) and by the world's own floor. No strike,
//! ident, control, model, vision, export, profile, rig or console module
//! may name it, so nothing they plan, calibrate or learn can read truth.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_module_outside_the_simulated_world_and_the_cli_names_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    let mut offenders = Vec::new();
    let mut checked = 0;
    for f in &files {
        let rel = f
            .strip_prefix(root)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        if rel.starts_with("src/sim/")
            || rel.starts_with("src/cli/")
            || rel == "src/main.rs"
            || rel == "src/lib.rs"
            // A module's tests may build a world to check against.
            || rel.ends_with("/tests.rs")
        {
            continue;
        }
        checked += 1;
        let text = std::fs::read_to_string(f).unwrap();
        // A file's own tests may build a world to check against.
        let body = text.split("#[cfg(test)]").next().unwrap_or("");
        for (n, line) in body.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if code.contains("crate::sim::")
                || code.contains("crate::sim;")
                || code.contains("ballstriker::sim")
            {
                offenders.push(format!("{rel}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(checked > 100, "only {checked} files checked");
    assert!(
        offenders.is_empty(),
        "the simulated world named outside its floor:\n{}",
        offenders.join("\n")
    );
}
