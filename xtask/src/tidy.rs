//! Tidy tests: the architecture invariants of `ARCHITECTURE.md`, enforced by code.
//!
//! - the layer dependencies, read from `cargo metadata` (like rust-analyzer's salsa check);
//! - library crates do no file I/O: each has the same `clippy.toml` (disallowed `std::fs`
//!   functions and types) and the workspace denies the two clippy lints;
//! - every `.rs` file starts with a `//!` doc comment;
//! - no `#[should_panic]` and no `#[ignore]` without a FIXME on the line above;
//! - the crates under `crates/` include no file from outside their directory (so each packages
//!   on its own), the crates' copies of workspace files equal them, and the committed configs
//!   read (the training configs) or equal the crates' presets (the AROMA MPRBS experiment);
//! - `cargo package --list` of every crate under `crates/` lists what its sources include.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

const INTERNAL: [&str; 8] = [
    "dhs-signals",
    "dhs-graph",
    "dhs-sim",
    "rnn-core",
    "pi-rnn",
    "nmpc",
    "dhs-control",
    "dhs-runtime",
];

/// The runner: a library too (for the end-to-end tests of `tests/`), but no library crate
/// may depend on it, in any kind of dependency: it sits above every layer.
const RUNNER: &str = "xtask";

/// The runner-level crates under `crates/`: they read and write files (no `clippy.toml`), and
/// only the runner and the crates of [`runner_crate_users`] depend on them.
const RUNNER_CRATES: [&str; 3] = ["study-runner", "dhs-cli", "dhs-study"];

/// The crates that may depend on a runner-level crate (besides the runner itself): the study
/// engine serves the studies and the user commands' crate too (its content hash), the studies
/// run the user commands, and the end-to-end tests may call the user commands.
fn runner_crate_users(krate: &str) -> &'static [&'static str] {
    match krate {
        "study-runner" => &["dhs-cli", "dhs-study"],
        "dhs-cli" => &["tests", "dhs-study"],
        "dhs-study" => &[],
        _ => unreachable!("not a runner-level crate: {krate}"),
    }
}

/// The internal crates a runner-level crate may depend on: the study engine is generic (none);
/// the user commands sit on the library crates and the study engine, the studies on those and
/// the user commands; none on the runner, the runtime or the Python bindings.
fn runner_crate_deps(krate: &str) -> Vec<&'static str> {
    let libraries = INTERNAL.iter().copied().filter(|c| *c != "dhs-runtime");
    match krate {
        "study-runner" => Vec::new(),
        "dhs-cli" => libraries.chain(["study-runner"]).collect(),
        "dhs-study" => libraries.chain(["study-runner", "dhs-cli"]).collect(),
        _ => unreachable!("not a runner-level crate: {krate}"),
    }
}
/// The Python bindings: runner level too, beside the runner; no library crate may depend on
/// them, and they do not depend on the runner.
const PYTHON: &str = "dhs-py";

/// The allowed internal normal dependencies of each library crate (the layer diagram).
fn allowed_deps(krate: &str) -> &'static [&'static str] {
    match krate {
        "dhs-signals" => &[],
        "dhs-graph" => &[],
        "dhs-sim" => &["dhs-signals", "dhs-graph"],
        "rnn-core" => &[],
        "pi-rnn" => &["dhs-signals", "dhs-graph", "rnn-core"],
        "nmpc" => &["dhs-signals", "rnn-core"],
        "dhs-control" => &["dhs-signals", "dhs-graph", "dhs-sim", "rnn-core", "pi-rnn", "nmpc"],
        "dhs-runtime" => &["dhs-signals", "dhs-graph", "dhs-sim", "dhs-control"],
        _ => unreachable!("not a library crate: {krate}"),
    }
}

/// Internal crates a library crate must never reach, even as a dev-dependency.
fn forbidden_dev_deps(krate: &str) -> &'static [&'static str] {
    match krate {
        "dhs-signals" => {
            &["dhs-graph", "dhs-sim", "rnn-core", "pi-rnn", "nmpc", "dhs-control", "dhs-runtime"]
        }
        "dhs-graph" => {
            &["dhs-signals", "dhs-sim", "rnn-core", "pi-rnn", "nmpc", "dhs-control", "dhs-runtime"]
        }
        "dhs-sim" => &["rnn-core", "pi-rnn", "nmpc", "dhs-control", "dhs-runtime"],
        "rnn-core" => {
            &["dhs-signals", "dhs-graph", "dhs-sim", "pi-rnn", "nmpc", "dhs-control", "dhs-runtime"]
        }
        "pi-rnn" => &["dhs-sim", "nmpc", "dhs-control", "dhs-runtime"],
        "nmpc" => &["dhs-sim", "dhs-control", "dhs-runtime"],
        "dhs-control" => &["dhs-runtime"],
        "dhs-runtime" => &[],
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
            if !INTERNAL.contains(&dep_name)
                && dep_name != RUNNER
                && !RUNNER_CRATES.contains(&dep_name)
                && dep_name != PYTHON
            {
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
        for kind in ["normal", "build", "dev"] {
            let got = deps.get(&(krate.to_string(), kind.to_string())).cloned().unwrap_or_default();
            assert!(
                !got.contains(PYTHON),
                "Architecture invariant broken: `{krate}` has a {kind} dependency on `{PYTHON}`"
            );
        }
        let dev = deps.get(&(krate.to_string(), "dev".to_string())).cloned().unwrap_or_default();
        for runner in RUNNER_CRATES.iter().chain([&RUNNER]) {
            assert!(
                !dev.contains(*runner),
                "Architecture invariant broken: `{krate}` has a dev-dependency on the runner-level \
                 `{runner}`"
            );
        }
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

#[test]
fn the_python_bindings_do_not_depend_on_the_runner() {
    let deps = internal_deps();
    for kind in ["normal", "build", "dev"] {
        let got = deps.get(&(PYTHON.to_string(), kind.to_string())).cloned().unwrap_or_default();
        assert!(
            !got.contains(RUNNER),
            "Architecture invariant broken: `{PYTHON}` has a {kind} dependency on `{RUNNER}`"
        );
    }
    assert!(
        deps.contains_key(&(PYTHON.to_string(), "normal".to_string())),
        "`{PYTHON}` is a workspace member wrapping the library crates"
    );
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

/// Only xtask (and the crates of [`runner_crate_users`]) depends on the runner-level crates,
/// and they depend only on the crates of [`runner_crate_deps`]: the study engine is generic,
/// the user commands sit on the library crates.
#[test]
fn runner_crates_sit_beside_the_runner() {
    let deps = internal_deps();
    for ((krate, kind), names) in &deps {
        for runner in RUNNER_CRATES {
            assert!(
                !names.contains(runner)
                    || krate == RUNNER
                    || runner_crate_users(runner).contains(&krate.as_str()),
                "Architecture invariant broken: `{krate}` has a {kind} dependency on the \
                 runner-level `{runner}`; only `{RUNNER}` and {:?} may",
                runner_crate_users(runner)
            );
        }
        if RUNNER_CRATES.contains(&krate.as_str()) {
            let allowed = runner_crate_deps(krate);
            for dep in names {
                assert!(
                    allowed.contains(&dep.as_str()),
                    "Architecture invariant broken: `{krate}` has a {kind} dependency on `{dep}`; \
                     allowed: {allowed:?}"
                );
            }
        }
    }
    assert!(
        deps.get(&("dhs-cli".to_string(), "normal".to_string()))
            .is_some_and(|d| d.contains("dhs-graph")),
        "`dhs-cli` is a workspace member on the library crates"
    );
}

/// Every directory under `crates/` with a `Cargo.toml` (so a new crate is covered without
/// being listed here): the library crates and the runner-level ones.
fn crate_dirs() -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(workspace_root().join("crates"))
        .expect("crates/ is readable")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("Cargo.toml").is_file())
        .collect();
    dirs.sort();
    dirs
}

/// The library crates: the crates of [`crate_dirs`] except the runner-level ones.
fn library_crate_dirs() -> Vec<PathBuf> {
    crate_dirs()
        .into_iter()
        .filter(|p| !p.file_name().is_some_and(|n| RUNNER_CRATES.iter().any(|r| n == *r)))
        .collect()
}

/// Library crates do no file I/O, enforced by clippy: every library crate directory holds the
/// same `clippy.toml` (disallowed `std::fs` functions and types), and the workspace's lints
/// deny `clippy::disallowed_methods` and `clippy::disallowed_types`.
#[test]
fn library_crates_deny_file_io_through_clippy() {
    let root = workspace_root();
    let manifest: toml::Table =
        toml::from_str(&std::fs::read_to_string(root.join("Cargo.toml")).expect("readable"))
            .expect("Cargo.toml is TOML");
    let clippy = &manifest["workspace"]["lints"]["clippy"];
    for lint in ["disallowed_methods", "disallowed_types"] {
        assert_eq!(
            clippy.get(lint).and_then(|v| v.as_str()),
            Some("deny"),
            "[workspace.lints.clippy] must set `{lint} = \"deny\"`"
        );
    }
    let canonical_path = root.join("crates").join(INTERNAL[0]).join("clippy.toml");
    let canonical =
        std::fs::read_to_string(&canonical_path).expect("the first library crate has clippy.toml");
    for needle in ["\"std::fs::read\"", "\"std::fs::write\"", "\"std::fs::File\""] {
        assert!(canonical.contains(needle), "{}: no {needle}", canonical_path.display());
    }
    let dirs = library_crate_dirs();
    assert!(dirs.len() >= INTERNAL.len(), "library crates found: {dirs:?}");
    for dir in dirs {
        let name = dir.file_name().expect("a name").to_string_lossy().into_owned();
        let path = dir.join("clippy.toml");
        let text = std::fs::read_to_string(&path).unwrap_or_else(|_| {
            panic!(
                "Architecture invariant broken: crates/{name} has no clippy.toml; copy \
                 crates/{}/clippy.toml (library crates do no file I/O)",
                INTERNAL[0]
            )
        });
        assert_eq!(
            text, canonical,
            "crates/{name}/clippy.toml differs from crates/{}/clippy.toml",
            INTERNAL[0]
        );
    }
}

#[test]
fn ci_script_runs_the_steps_of_cargo_xtask_ci() {
    let path = workspace_root().join(".ci/run");
    let script = std::fs::read_to_string(&path).expect(".ci/run is readable");
    assert_eq!(
        crate::ci::script_steps(&script),
        crate::ci::STEPS,
        ".ci/run and `cargo xtask ci` (xtask/src/ci.rs STEPS) must run the same command lines"
    );
}

/// The library crates' own copies of workspace files, each byte-identical to the workspace
/// file (the crate copy, the workspace file). `dhs-graph` bundles the AROMA description that
/// users pass as `configs/aroma.toml`; `dhs-control`'s tests parse the committed control day
/// and the tiny study's network.
const CRATE_COPIES: [(&str, &str); 6] = [
    ("crates/dhs-graph/src/aroma.toml", "configs/aroma.toml"),
    ("crates/dhs-control/tests/fixtures/aroma_day.toml", "configs/control/aroma_day.toml"),
    ("crates/dhs-control/tests/fixtures/day.csv", "configs/control/day.csv"),
    ("crates/dhs-control/tests/fixtures/tiny_network.toml", "tests/fixtures/tiny/network.toml"),
    ("crates/dhs-runtime/tests/fixtures/aroma_day.toml", "configs/control/aroma_day.toml"),
    ("crates/dhs-runtime/tests/fixtures/tiny_network.toml", "tests/fixtures/tiny/network.toml"),
];

#[test]
fn crate_copies_of_workspace_files_are_identical() {
    let root = workspace_root();
    let read = |p: &str| std::fs::read(root.join(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
    for (copy, original) in CRATE_COPIES {
        assert!(
            read(copy) == read(original),
            "{copy} differs from {original}: copy the workspace file into the crate (they are \
             kept byte-identical)"
        );
    }
    assert_eq!(dhs_graph::AROMA_TOML, String::from_utf8(read("configs/aroma.toml")).unwrap());
}

/// The files a library crate's sources include (`include_str!`/`include_bytes!`): the
/// including file (relative to the workspace root), the path as written and the file it names.
fn crate_includes(dir: &Path) -> Vec<(String, String, PathBuf)> {
    let root = workspace_root();
    let macros = [concat!("include_str", "!(\""), concat!("include_bytes", "!(\"")];
    let mut files = Vec::new();
    rust_files(dir, &mut files);
    let mut out = Vec::new();
    for file in files {
        let text = std::fs::read_to_string(&file).expect("readable");
        let shown = file.strip_prefix(&root).unwrap_or(&file).display().to_string();
        for mac in macros {
            for (at, _) in text.match_indices(mac) {
                let rest = &text[at + mac.len()..];
                let rel = &rest[..rest.find('"').expect("a closing quote")];
                let target = file.parent().expect("a directory").join(rel);
                let target =
                    target.canonicalize().unwrap_or_else(|e| panic!("{shown}: {rel}: {e}"));
                out.push((shown.clone(), rel.to_string(), target));
            }
        }
    }
    out
}

/// A crate under `crates/` (library or runner-level) packages on its own (`cargo package`): no
/// `include_str!`/`include_bytes!` of a file outside its directory. Benches and tests that
/// use the workspace's data read it at run time instead.
#[test]
fn crates_include_no_file_outside_their_directory() {
    for dir in crate_dirs() {
        let crate_dir = dir.canonicalize().expect("crate directory");
        for (file, rel, target) in crate_includes(&dir) {
            assert!(
                target.starts_with(&crate_dir),
                "{file} includes {rel}, outside its crate: keep a copy in the crate (listed in \
                 CRATE_COPIES) or build the value in code"
            );
        }
    }
}

/// `cargo package --list` of every crate under `crates/` (library or runner-level) succeeds
/// and lists its `src/lib.rs` and every file its sources include (a file the package leaves
/// out would break its build from the `.crate`). A full `cargo package` also needs the
/// internal dependencies on a registry.
#[test]
fn crates_package() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    for dir in crate_dirs() {
        let name = dir.file_name().expect("a name").to_string_lossy().into_owned();
        let out = Command::new(&cargo)
            .args(["package", "--list", "--no-verify", "--allow-dirty", "--offline", "-p", &name])
            .current_dir(workspace_root())
            .output()
            .expect("cargo package runs");
        assert!(
            out.status.success(),
            "cargo package --list -p {name} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let listed: BTreeSet<String> =
            String::from_utf8_lossy(&out.stdout).lines().map(str::to_string).collect();
        assert!(listed.contains("src/lib.rs"), "{name}: package without src/lib.rs: {listed:?}");
        let crate_dir = dir.canonicalize().expect("crate directory");
        for (file, rel, target) in crate_includes(&dir) {
            let Ok(inside) = target.strip_prefix(&crate_dir) else { continue };
            let inside = inside.to_string_lossy().replace('\\', "/");
            assert!(listed.contains(&inside), "{file} includes {rel}, not in the {name} package");
        }
    }
}

/// The committed configs the crates' presets stand for: `MprbsConfig::aroma()` is
/// `configs/data/aroma_mprbs.toml`, and every training config under `configs/train/` reads
/// and validates as `cargo xtask train` reads it.
#[test]
fn committed_configs_read_and_equal_the_presets() {
    let root = workspace_root();
    let mprbs =
        crate::generate_data::read_mprbs_config(&root.join("configs/data/aroma_mprbs.toml"))
            .expect("the AROMA MPRBS config reads");
    assert_eq!(dhs_sim::MprbsConfig::aroma(), mprbs);
    dhs_sim::MprbsConfig::aroma().validate().expect("the preset validates");
    let mut configs = Vec::new();
    let mut dirs = vec![root.join("configs/train")];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).expect("readable").flatten() {
            let path = entry.path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "toml") {
                configs.push(path);
            }
        }
    }
    assert!(configs.len() >= 12, "training configs found: {configs:?}");
    for path in configs {
        crate::train::read_config(&path).unwrap_or_else(|e| panic!("{e:#}"));
    }
}
