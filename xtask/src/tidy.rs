//! Tidy tests: the architecture invariants of `ARCHITECTURE.md`, enforced by code.
//!
//! - the layer dependencies, read from `cargo metadata` (like rust-analyzer's salsa check);
//! - library crates do no file I/O (`std::fs` only in `xtask`, tests, benches and examples);
//! - every `.rs` file starts with a `//!` doc comment;
//! - no `#[should_panic]` and no `#[ignore]` without a FIXME on the line above.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

const INTERNAL: [&str; 6] = ["dhs-signals", "dhs-graph", "dhs-sim", "rnn-core", "pi-rnn", "nmpc"];

/// The runner: a library too (for the end-to-end tests of `tests/`), but no library crate
/// may depend on it, in any kind of dependency: it sits above every layer.
const RUNNER: &str = "xtask";

/// The allowed internal normal dependencies of each library crate (the layer diagram).
fn allowed_deps(krate: &str) -> &'static [&'static str] {
    match krate {
        "dhs-signals" => &[],
        "dhs-graph" => &[],
        "dhs-sim" => &["dhs-signals", "dhs-graph"],
        "rnn-core" => &[],
        "pi-rnn" => &["dhs-signals", "dhs-graph", "rnn-core"],
        "nmpc" => &["dhs-signals", "rnn-core"],
        _ => unreachable!("not a library crate: {krate}"),
    }
}

/// Internal crates a library crate must never reach, even as a dev-dependency.
fn forbidden_dev_deps(krate: &str) -> &'static [&'static str] {
    match krate {
        "dhs-signals" => &["dhs-graph", "dhs-sim", "rnn-core", "pi-rnn", "nmpc"],
        "dhs-graph" => &["dhs-signals", "dhs-sim", "rnn-core", "pi-rnn", "nmpc"],
        "dhs-sim" => &["rnn-core", "pi-rnn", "nmpc"],
        "rnn-core" => &["dhs-signals", "dhs-graph", "dhs-sim", "pi-rnn", "nmpc"],
        "pi-rnn" => &["dhs-sim", "nmpc"],
        "nmpc" => &["dhs-sim"],
        _ => unreachable!("not a library crate: {krate}"),
    }
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask is inside the workspace").into()
}

/// (crate, dependency kind) -> internal dependency names, from `cargo metadata`.
fn internal_deps() -> BTreeMap<(String, String), BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(workspace_root())
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata is JSON");
    let mut map: BTreeMap<(String, String), BTreeSet<String>> = BTreeMap::new();
    for pkg in meta["packages"].as_array().expect("packages") {
        let name = pkg["name"].as_str().expect("name").to_string();
        for dep in pkg["dependencies"].as_array().expect("dependencies") {
            let dep_name = dep["name"].as_str().expect("dep name");
            if !INTERNAL.contains(&dep_name) && dep_name != RUNNER {
                continue;
            }
            let kind = dep["kind"].as_str().unwrap_or("normal").to_string();
            map.entry((name.clone(), kind)).or_default().insert(dep_name.to_string());
        }
    }
    map
}

#[test]
fn layer_dependencies_follow_the_architecture() {
    let deps = internal_deps();
    for krate in INTERNAL {
        for kind in ["normal", "build"] {
            let got = deps.get(&(krate.to_string(), kind.to_string())).cloned().unwrap_or_default();
            for dep in &got {
                assert!(
                    allowed_deps(krate).contains(&dep.as_str()),
                    "Architecture invariant broken: `{krate}` has a {kind} dependency on `{dep}`; \
                     allowed: {:?}",
                    allowed_deps(krate)
                );
            }
        }
        let dev = deps.get(&(krate.to_string(), "dev".to_string())).cloned().unwrap_or_default();
        assert!(
            !dev.contains(RUNNER),
            "Architecture invariant broken: `{krate}` has a dev-dependency on the runner `{RUNNER}`"
        );
        for dep in &dev {
            assert!(
                !forbidden_dev_deps(krate).contains(&dep.as_str()),
                "Architecture invariant broken: `{krate}` has a dev-dependency on `{dep}`"
            );
        }
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        if path.is_dir() {
            if name != "target" && !name.to_string_lossy().starts_with('.') {
                rust_files(&path, out);
            }
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn all_rust_files() -> Vec<PathBuf> {
    let root = workspace_root();
    let mut files = Vec::new();
    for dir in ["crates", "xtask", "tests"] {
        rust_files(&root.join(dir), &mut files);
    }
    files.sort();
    files
}

#[test]
fn every_rust_file_starts_with_a_module_doc() {
    let root = workspace_root();
    for file in all_rust_files() {
        let text = std::fs::read_to_string(&file).expect("readable");
        assert!(
            text.trim_start().starts_with("//!"),
            "{} does not start with a `//!` module doc",
            file.strip_prefix(&root).unwrap_or(&file).display()
        );
    }
}

#[test]
fn no_should_panic_or_ignore_without_fixme() {
    let root = workspace_root();
    let should_panic = concat!("#[", "should_panic");
    let ignore = concat!("#[", "ignore");
    for file in all_rust_files() {
        let text = std::fs::read_to_string(&file).expect("readable");
        let lines: Vec<&str> = text.lines().collect();
        for (idx, line) in lines.iter().enumerate() {
            let t = line.trim_start();
            if t.starts_with(should_panic) || t.starts_with(ignore) {
                let prev = if idx > 0 { lines[idx - 1] } else { "" };
                assert!(
                    prev.contains("FIXME"),
                    "{}:{}: `{}` without a FIXME comment on the line above",
                    file.strip_prefix(&root).unwrap_or(&file).display(),
                    idx + 1,
                    t
                );
            }
        }
    }
}

/// Library source (not tests, benches or examples) does no file I/O: only xtask touches files.
#[test]
fn library_crates_do_no_file_io() {
    let root = workspace_root();
    let needles = [concat!("std::", "fs"), concat!("File::", "open"), concat!("File::", "create")];
    for krate in INTERNAL {
        let mut files = Vec::new();
        rust_files(&root.join("crates").join(krate).join("src"), &mut files);
        for file in files {
            let is_test = file.file_name().is_some_and(|n| n == "tests.rs")
                || file.components().any(|c| c.as_os_str() == "tests");
            if is_test {
                continue;
            }
            let text = std::fs::read_to_string(&file).expect("readable");
            for needle in needles {
                assert!(
                    !text.contains(needle),
                    "Architecture invariant broken: {} uses `{needle}`; library crates do no \
                     file I/O (move it to xtask)",
                    file.strip_prefix(&root).unwrap_or(&file).display()
                );
            }
        }
    }
}
