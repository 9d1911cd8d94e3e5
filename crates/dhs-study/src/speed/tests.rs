//! Tests of stage 5: criterion's files are read into the table the document shows, and the
//! bar chart is an SVG with one bar per benchmark.

use super::*;
use serde_json::json;

/// Writes `dir/<bench>/new/{estimates,benchmark}.json` as criterion 0.8 does (times in ns).
fn write_bench(dir: &Path, bench_dir: &str, id: &str, mean_ns: f64) {
    let new = dir.join(bench_dir).join("new");
    std::fs::create_dir_all(&new).unwrap();
    let ci = |c: f64| {
        json!({"confidence_interval": {"confidence_level": 0.95, "lower_bound": 0.9 * c,
               "upper_bound": 1.2 * c}, "point_estimate": c, "standard_error": 0.01 * c})
    };
    let est = json!({"mean": ci(mean_ns), "median": ci(mean_ns), "median_abs_dev": ci(1.0),
                     "slope": ci(mean_ns), "std_dev": ci(0.1 * mean_ns)});
    std::fs::write(new.join("estimates.json"), est.to_string()).unwrap();
    let meta = json!({"group_id": id.split('/').next().unwrap(), "function_id": null,
                      "value_str": null, "throughput": null, "full_id": id,
                      "directory_name": bench_dir, "title": id});
    std::fs::write(new.join("benchmark.json"), meta.to_string()).unwrap();
    // The previous run (`base/`) and the HTML report are not read.
    let base = dir.join(bench_dir).join("base");
    std::fs::create_dir_all(&base).unwrap();
    std::fs::write(base.join("estimates.json"), "not read").unwrap();
}

#[test]
fn criterion_results_become_the_table_and_the_chart() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write_bench(dir, "sim_step/aroma", "sim_step/aroma", 2.5e6);
    write_bench(dir, "epoch", "epoch", 1.2e8);
    std::fs::create_dir_all(dir.join("report")).unwrap();
    let benches = read_benches(dir).unwrap();
    assert_eq!(benches.len(), 2);
    assert_eq!(benches[0].id, "epoch");
    assert!((benches[0].mean_s - 0.12).abs() < 1e-12);
    assert!((benches[1].lower_s - 2.25e-3).abs() < 1e-12);
    assert!((benches[1].upper_s - 3.0e-3).abs() < 1e-12);
    let docs = dir.join("docs");
    let report = stage_speed(dir, Vec::new(), &docs, "t").unwrap();
    let svg = std::fs::read_to_string(docs.join("figures").join("t_benchmarks.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("sim_step/aroma") && svg.contains("epoch"));
    let v = serde_json::to_value(&report).unwrap();
    assert_eq!(v["benches"].as_array().unwrap().len(), 2);
    assert_eq!(v["figure"], "t_benchmarks.svg");
    // No results: no chart, and `read_benches` of a missing directory is empty, not an error.
    assert!(read_benches(&dir.join("missing")).unwrap().is_empty());
    let none = stage_speed(&dir.join("missing"), Vec::new(), &docs, "u").unwrap();
    assert!(none.figure.is_none());
}

#[test]
fn a_corrupt_estimate_is_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write_bench(dir, "b", "b", 10.0);
    std::fs::write(dir.join("b/new/estimates.json"), r#"{"mean": {"point_estimate": "x"}}"#)
        .unwrap();
    let err = format!("{:#}", read_benches(dir).unwrap_err());
    assert!(err.contains("estimates.json") && err.contains("mean.point_estimate"), "{err}");
}

#[test]
fn epoch_time_is_the_mean_of_the_wall_column() {
    let h = "epoch,train_loss,val_loss,val_fit,wall_s,elapsed_s\n1,0.5,0.4,10,2.0,2.0\n2,0.4,0.3,20,4.0,6.0\n";
    assert_eq!(mean_epoch_s(h), Some(3.0));
    assert_eq!(mean_epoch_s("epoch,wall_s\n"), None);
}
