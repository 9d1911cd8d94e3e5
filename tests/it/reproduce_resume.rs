//! `cargo xtask reproduce-paper` on the tiny study (`tests/fixtures/tiny/`, as in
//! `reproduce`), interrupted, sharded and with units of other code:
//!
//! - a run killed (SIGKILL) in the middle of the grid and then resumed gives the same results
//!   as an uninterrupted run: every number except wall times, and the same weight bytes;
//! - the shards `--shard 0/2` and `1/2` compute every training unit of the plan exactly once
//!   between them; `merge` refuses a shard whose unit summary is truncated, naming the file,
//!   and combines the valid ones so that the run after it trains nothing; a unit whose recorded
//!   code fingerprint is not this build's (or that records none) is stale: refused, flagged
//!   in the manifest and the document, or recomputed, as `--stale` says.
//!
//! Nothing here asserts a timing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use super::reproduce::{json, read, run_tiny, run_tiny_with, scratch, units};

/// The env var that makes [`killed_child`] run the study into its directory.
const CHILD_ENV: &str = "DHS_REPRODUCE_CHILD_DIR";

/// Child process of [`killed_run_resumes_to_the_same_results`]: runs the tiny study into
/// `$DHS_REPRODUCE_CHILD_DIR` and is killed by its parent in the middle of the grid. Without
/// the variable (an ordinary test run) it does nothing.
#[test]
fn killed_child() {
    if let Some(dir) = std::env::var_os(CHILD_ENV) {
        run_tiny(Path::new(&dir));
    }
}

/// Wall-clock fields, which differ between any two runs.
const WALL_FIELDS: [&str; 7] =
    ["seconds", "time_to_best_s", "train_s", "wall_s", "mean_solve_s", "max_solve_s", "elapsed_s"];

/// A JSON value without its wall-clock fields, with the results directory's path replaced.
fn comparable(v: &Value, results: &Path) -> Value {
    match v {
        Value::Object(m) => Value::Object(
            m.iter()
                .filter(|(k, _)| !WALL_FIELDS.contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), comparable(v, results)))
                .collect(),
        ),
        Value::Array(a) => Value::Array(a.iter().map(|v| comparable(v, results)).collect()),
        Value::String(s) => Value::String(s.replace(&results.display().to_string(), "<OUT>")),
        v => v.clone(),
    }
}

/// A CSV without its wall-clock columns (selected by header name), header first.
fn comparable_csv(text: &str) -> Vec<Vec<String>> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header = reader.headers().unwrap().clone();
    let keep: Vec<bool> =
        header.iter().map(|h| !WALL_FIELDS.contains(&h) && h != "solve_s").collect();
    let row = |r: &csv::StringRecord| -> Vec<String> {
        r.iter().zip(&keep).filter(|(_, k)| **k).map(|(v, _)| v.to_string()).collect()
    };
    let mut out = vec![row(&header)];
    out.extend(reader.records().map(|r| row(&r.unwrap())));
    out
}

#[test]
fn killed_run_resumes_to_the_same_results() {
    let tmp = scratch("reproduce-kill");
    let dir = tmp.path();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let a_results = a.join("results");
    // The child: this test binary, only `killed_child`, one rayon thread so the grid units
    // run one after the other and a kill after the first lands inside the second.
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["reproduce_resume::killed_child", "--exact", "--nocapture", "--test-threads", "1"])
        .env(CHILD_ENV, &a)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the test binary re-executes itself");
    let grid_done =
        |results: &Path| units(results).keys().filter(|k| k.starts_with("grid-")).count();
    let partial_grid_unit = |results: &Path| {
        std::fs::read_dir(results).into_iter().flatten().flatten().any(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with(".grid-") && n.ends_with(".partial")
        })
    };
    // Kill once a grid unit is done and the next one is being computed (its `.partial`
    // directory exists): an interrupt in the middle of a unit.
    let started = Instant::now();
    loop {
        if a_results.is_dir() && grid_done(&a_results) >= 1 && partial_grid_unit(&a_results) {
            child.kill().unwrap(); // SIGKILL
            break;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the child ended ({status}) before it was seen inside a grid unit");
        }
        assert!(started.elapsed() < Duration::from_secs(600), "child made no progress");
        std::thread::sleep(Duration::from_millis(1));
    }
    let status = child.wait().unwrap();
    assert!(!status.success(), "the child was killed, not finished");
    // Killed in the middle: one or two of the three grid units done, no manifest.
    let done = grid_done(&a_results);
    assert!((1..3).contains(&done), "{done} grid units done at the kill");
    assert!(!a_results.join("manifest.json").exists());
    assert!(partial_grid_unit(&a_results), "the kill left a unit half done");

    // Resume, and an uninterrupted run elsewhere.
    run_tiny(&a);
    run_tiny(&b);
    let b_results = b.join("results");
    let manifest = json(&a_results.join("manifest.json"));
    let cached: Vec<&str> = manifest["units"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|u| u["cached"] == true)
        .map(|u| u["stage"].as_str().unwrap())
        .collect();
    assert!(
        cached.iter().filter(|s| **s == "grid").count() >= done,
        "the resumed run reuses the units finished before the kill: {cached:?}"
    );
    let leftovers: Vec<String> = std::fs::read_dir(&a_results)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "no partial unit survives the resume: {leftovers:?}");

    let (ua, ub) = (units(&a_results), units(&b_results));
    assert_eq!(ua.keys().collect::<Vec<_>>(), ub.keys().collect::<Vec<_>>());
    for (name, da) in &ua {
        compare_unit(name, da, &ub[name], &a_results, &b_results);
    }
}

/// Every file of unit `name` in run a against run b (and of its model sub-directories, as the
/// linear stage writes them), by kind: JSON and CSV without wall times, the rest byte for byte.
fn compare_unit(name: &str, da: &Path, db: &Path, a_results: &Path, b_results: &Path) {
    let mut files: Vec<String> = std::fs::read_dir(da)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    for f in &files {
        let (pa, pb) = (da.join(f), db.join(f));
        if pa.is_dir() {
            compare_unit(&format!("{name}/{f}"), &pa, &pb, a_results, b_results);
        } else if f.ends_with(".json") {
            let (mut ja, mut jb) =
                (comparable(&json(&pa), a_results), comparable(&json(&pb), b_results));
            // A control unit's key covers its model's directory path (so it differs
            // between results directories); everything it computed must not.
            if name.starts_with("control-") {
                for j in [&mut ja, &mut jb] {
                    j.as_object_mut().map(|o| o.remove("key"));
                }
            }
            assert_eq!(ja, jb, "{name}/{f}");
        } else if f.ends_with(".csv") {
            assert_eq!(comparable_csv(&read(&pa)), comparable_csv(&read(&pb)), "{name}/{f}");
        } else if f == "scenario.toml"
            || f.ends_with(".svg")
            || f.ends_with(".safetensors")
            || f.ends_with(".txt")
            || f.ends_with(".dot")
        {
            assert!(
                std::fs::read(&pa).unwrap() == std::fs::read(&pb).unwrap(),
                "{name}/{f}: bytes differ"
            );
        } else {
            panic!("{name}/{f}: a file kind this test does not compare");
        }
    }
}

/// The units a run trains whatever the shard: every training of the grid, of the selection
/// (the GRU with Adam is the grid's) and of the plant-fidelity stage.
const SHARDED: [&str; 8] = [
    "fidelity-gru-seed1",
    "fidelity-pi_gru-seed1",
    "grid-gru-seed1",
    "grid-pi_gru-seed1",
    "grid-pi_gru_half-seed1",
    "selection-gru-rmsprop-seed1",
    "selection-lstm-adam-seed1",
    "selection-lstm-rmsprop-seed1",
];

#[test]
fn shards_cover_the_plan_once_merge_checks_summaries_and_stale_units_are_handled() {
    let tmp = scratch("reproduce-shards");
    let dir = tmp.path();
    let docs = dir.join("docs");
    let shard_dirs = [dir.join("s0"), dir.join("s1")];
    for (i, out) in shard_dirs.iter().enumerate() {
        let shard = xtask::Shard { index: i, count: 2 };
        run_tiny_with(out, &docs, Some(shard), xtask::StalePolicy::Redo).expect("a shard runs");
        assert!(out.join(format!("manifest-shard{i}of2.json")).is_file());
        assert!(!out.join("manifest.json").exists(), "a shard writes no run manifest");
    }
    // Every training unit in exactly one shard; the shared inputs in both; nothing else.
    let (u0, u1) = (units(&shard_dirs[0]), units(&shard_dirs[1]));
    for shared in ["network", "data", "fidelity-data"] {
        assert!(u0.contains_key(shared) && u1.contains_key(shared), "{shared} in both shards");
    }
    let trained = |u: &BTreeMap<String, PathBuf>| -> Vec<String> {
        u.keys()
            .filter(|k| !["network", "data", "fidelity-data"].contains(&k.as_str()))
            .cloned()
            .collect()
    };
    let (t0, t1) = (trained(&u0), trained(&u1));
    assert!(!t0.is_empty() && !t1.is_empty(), "both shards train: {t0:?} {t1:?}");
    assert!(t0.iter().all(|k| !t1.contains(k)), "disjoint: {t0:?} {t1:?}");
    let mut all: Vec<String> = t0.iter().chain(&t1).cloned().collect();
    all.sort();
    assert_eq!(all, SHARDED, "the shards together train the plan's training units");

    // A truncated summary in a shard: merge names the file and copies nothing.
    let bad = dir.join("bad");
    let victim = &u1[&t1[0]];
    let copy = bad.join(victim.file_name().unwrap());
    std::fs::create_dir_all(&copy).unwrap();
    let text = read(&victim.join("summary.json"));
    std::fs::write(copy.join("summary.json"), &text[..text.len() / 2]).unwrap();
    let refused = dir.join("refused");
    let err = xtask::merge_results(&refused, &[shard_dirs[0].clone(), bad.clone()])
        .expect_err("a truncated summary is refused");
    let err = format!("{err:#}");
    assert!(err.contains(&copy.join("summary.json").display().to_string()), "{err}");
    assert!(!refused.exists() || units(&refused).is_empty(), "nothing copied");
    // A summary that parses as JSON but not as its stage's summary is refused too.
    let mut record: Value = serde_json::from_str(&text).unwrap();
    record["summary"].as_object_mut().unwrap().remove("fit");
    std::fs::write(copy.join("summary.json"), record.to_string()).unwrap();
    let err = xtask::merge_results(&refused, &[bad]).expect_err("a summary without `fit`");
    assert!(format!("{err:#}").contains("missing field `fit`"), "{err:#}");

    // The valid shards merge; the run after the merge trains nothing.
    let merged = dir.join("merged");
    xtask::merge_results(&merged, &shard_dirs).expect("the shards merge");
    run_tiny_with(&merged, &docs, None, xtask::StalePolicy::Redo).expect("the run after merge");
    let manifest = json(&merged.join("manifest.json"));
    let listed = manifest["units"].as_array().unwrap();
    for name in SHARDED {
        let u = listed
            .iter()
            .find(|u| u["unit"].as_str().unwrap().starts_with(&format!("{name}-")))
            .unwrap_or_else(|| panic!("{name} in the manifest"));
        assert_eq!(u["cached"], true, "{name} comes from a shard");
        assert_eq!(u["stale"], false, "{name}");
        let p = &u["provenance"];
        assert_eq!(p["git_revision"], manifest["git_revision"], "{name}");
        let stage = name.split('-').next().unwrap();
        assert_eq!(p["fingerprint"], manifest["fingerprints"][stage], "{name}");
    }
    let doc = read(&docs.join("results.md"));
    let rev = manifest["git_revision"].as_str().unwrap();
    let short = &rev[..rev.len().min(12)];
    assert!(doc.contains(&format!("*Computed at git `{short}")), "per-section revisions");

    // Another code fingerprint on the network unit, no provenance on the data unit: both
    // stale. `refuse` stops naming the unit; `flag` keeps them, marked; `redo` recomputes.
    let u = units(&merged);
    let network_summary = u["network"].join("summary.json");
    let mut record = json(&network_summary);
    record["provenance"]["fingerprint"]["sources"] = Value::String("0".repeat(64));
    std::fs::write(&network_summary, record.to_string()).unwrap();
    let data_summary = u["data"].join("summary.json");
    let mut record = json(&data_summary);
    record.as_object_mut().unwrap().remove("provenance");
    std::fs::write(&data_summary, record.to_string()).unwrap();
    let err = run_tiny_with(&merged, &docs, None, xtask::StalePolicy::Refuse)
        .expect_err("stale units are refused");
    let err = format!("{err:#}");
    assert!(err.contains("computed by code other than this build"), "{err}");
    assert!(err.contains(&network_summary.display().to_string()), "{err}");
    run_tiny_with(&merged, &docs, None, xtask::StalePolicy::Flag).expect("flagged");
    let manifest = json(&merged.join("manifest.json"));
    let stale: Vec<&str> = manifest["units"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|u| u["stale"] == true)
        .map(|u| u["stage"].as_str().unwrap())
        .collect();
    assert_eq!(stale, ["network", "data"]);
    let doc = read(&docs.join("results.md"));
    let flagged = doc.matches("computed by code other than this build").count();
    assert!(flagged >= 2, "sections 1 and 2 flag their units:\n{doc}");
    run_tiny_with(&merged, &docs, None, xtask::StalePolicy::Redo).expect("redone");
    let manifest = json(&merged.join("manifest.json"));
    for u in manifest["units"].as_array().unwrap() {
        let recomputed = ["network", "data"].contains(&u["stage"].as_str().unwrap());
        assert_eq!(u["cached"], !recomputed, "{}", u["unit"]);
        assert_eq!(u["stale"], false, "{}", u["unit"]);
    }
    assert!(!read(&docs.join("results.md")).contains("computed by code other than this build"));
}
