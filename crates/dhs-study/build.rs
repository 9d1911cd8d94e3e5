//! Build script of dhs-study: the table of source files the study's code fingerprints hash.
//!
//! Writes `$OUT_DIR/sources.rs`, a constant `SOURCES: &[(&str, &str)]` of (path relative to
//! the workspace, SHA-256 of the file's bytes) for every `.rs` and `Cargo.toml` file under
//! `crates/*/src`, `crates/*/Cargo.toml`, `xtask/src` and for `Cargo.lock`, sorted by path.
//! Cargo re-runs it when any of them changes, so the table is that of the code compiled.

// A build script talks to cargo on stdout.
#![allow(clippy::print_stdout)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            walk(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn main() {
    let manifest_dir = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let root =
        manifest_dir.ancestors().nth(2).expect("the crate is inside the workspace").to_path_buf();
    let xtask = root.join("xtask");
    let mut files = Vec::new();
    let crates = root.join("crates");
    println!("cargo::rerun-if-changed={}", crates.display());
    println!("cargo::rerun-if-changed={}", xtask.join("src").display());
    println!("cargo::rerun-if-changed={}", root.join("Cargo.lock").display());
    if let Ok(entries) = std::fs::read_dir(&crates) {
        for entry in entries.flatten() {
            let dir = entry.path();
            if dir.join("Cargo.toml").is_file() {
                files.push(dir.join("Cargo.toml"));
                walk(&dir.join("src"), &mut files);
            }
        }
    }
    files.push(xtask.join("Cargo.toml"));
    walk(&xtask.join("src"), &mut files);
    files.push(root.join("Cargo.lock"));
    let mut table: Vec<(String, String)> = files
        .iter()
        .filter_map(|path| {
            let bytes = std::fs::read(path).ok()?;
            let rel = path.strip_prefix(&root).ok()?.to_string_lossy().replace('\\', "/");
            let hash: String = Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect();
            Some((rel, hash))
        })
        .collect();
    table.sort();
    let mut code = String::from(
        "/// (path relative to the workspace, SHA-256 of its bytes) of every source file.\n\
         pub(crate) const SOURCES: &[(&str, &str)] = &[\n",
    );
    for (path, hash) in &table {
        let _ = writeln!(code, "    ({path:?}, {hash:?}),");
    }
    code.push_str("];\n");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("set by cargo")).join("sources.rs");
    std::fs::write(&out, code).expect("OUT_DIR is writable");
}
