//! Parameter files on disk: atomic, layout-keeping persistence and ground-station
//! (QGC `.params`, MAVProxy, ArduPilot `.parm`) export and import.

use std::fs;
use std::path::{Path, PathBuf};

use cfbs::control::aircraft::AircraftSettings;
use cfbs::params::{self, gcs_files, ParamError};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Every table value of `a` and `b` agrees as an f32 (the wire type).
fn assert_same_f32(a: &AircraftSettings, b: &AircraftSettings, what: &str) {
    for d in params::table() {
        let (x, y) = (d.get(a) as f32, d.get(b) as f32);
        assert_eq!(x, y, "{what}: {} differs: {x} vs {y}", d.name);
        if d.integer {
            assert_eq!(d.get(a), d.get(b), "{what}: {}", d.name);
        }
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    fs::write(&p, text).expect("write test file");
    p
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        fs::read_dir(dir).expect("list").map(|e| e.expect("entry").file_name().to_string_lossy().into()).collect();
    v.sort();
    v
}

// ---------------------------------------------------------------- export / import

#[test]
fn qgc_round_trip_through_a_file_for_defaults_and_paper() {
    let dir = tempfile::tempdir().unwrap();
    for (what, s) in [("default", AircraftSettings::default()), ("paper", AircraftSettings::paper())] {
        let path = write(dir.path(), &format!("{what}.params"), &params::export_qgc(&s, 1, 1));
        let text = fs::read_to_string(&path).unwrap();
        assert_eq!(gcs_files::detect(&text), gcs_files::GcsFormat::Qgc);
        // Import onto the other preset: every value comes from the file.
        let base = if what == "paper" { AircraftSettings::default() } else { AircraftSettings::paper() };
        let back = params::import(&text, &path.display().to_string(), &base).unwrap();
        assert_same_f32(&back, &s, what);
    }
}

#[test]
fn parm_round_trip_through_a_file_for_defaults_and_paper() {
    let dir = tempfile::tempdir().unwrap();
    for (what, s) in [("default", AircraftSettings::default()), ("paper", AircraftSettings::paper())] {
        let path = write(dir.path(), &format!("{what}.parm"), &params::export_parm(&s));
        let text = fs::read_to_string(&path).unwrap();
        assert_eq!(gcs_files::detect(&text), gcs_files::GcsFormat::MavProxy);
        let back = params::import(&text, "x.parm", &AircraftSettings::paper()).unwrap();
        assert_same_f32(&back, &s, what);
    }
}

#[test]
fn qgc_export_layout() {
    let text = params::export_qgc(&AircraftSettings::default(), 7, 1);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("# Onboard parameters for Vehicle 7"));
    assert!(text.contains("\n# Stack: cfbs\n"));
    let header: Vec<&str> = text.lines().filter(|l| l.starts_with('#')).collect();
    assert_eq!(header.last(), Some(&"# Vehicle-Id Component-Id Name Value Type"));
    let data: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(data.len(), params::table().len());
    for (line, d) in data.iter().zip(params::table()) {
        let cols: Vec<&str> = line.split('\t').collect();
        assert_eq!(cols.len(), 5, "{line}");
        assert_eq!((cols[0], cols[1], cols[2], cols[4]), ("7", "1", d.name, "9"));
        let v: f32 = cols[3].parse().unwrap();
        assert_eq!(v, d.default_value() as f32, "{line}");
    }
    assert!(text.contains("\tCFBS_XI2_0\t0.01\t9\n"), "shortest f32 text:\n{text}");
}

#[test]
fn mavproxy_export_layout_pads_names_to_16() {
    let text = params::export_parm(&AircraftSettings::default());
    assert!(text.starts_with('#'));
    assert!(text.contains("\nCFBS_K1_A        1.25\n"), "{text}");
    assert!(text.contains("\nCFBS_CF_RATE_LIM "), "a 16-character name is followed by one space");
}

#[test]
fn shipped_default_toml_through_export_import_equals_load() {
    let dir = tempfile::tempdir().unwrap();
    for file in ["params/default.toml", "params/paper.toml"] {
        let loaded = params::load(&repo(file)).unwrap();
        for (name, text) in [("q.params", params::export_qgc(&loaded, 1, 1)), ("m.parm", params::export_parm(&loaded))]
        {
            let path = write(dir.path(), name, &text);
            let back = params::import(&fs::read_to_string(&path).unwrap(), name, &AircraftSettings::paper()).unwrap();
            assert_same_f32(&back, &loaded, file);
        }
    }
}

#[test]
fn ardupilot_parm_with_mixed_separators_parses() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(
        dir.path(),
        "mixed.parm",
        "# Mission Planner style\r\n\
         CFBS_K1_A,12.5\r\n\
         CFBS_K1_B=7\r\n\
         CFBS_K2_P\t30   # inline comment\r\n\
         \r\n\
         CFBS_SAT_COMP , 1\r\n\
         ENV_ALPHA_MAX = 20\r\n\
         SPD_KP    0.100000\r\n",
    );
    let text = fs::read_to_string(&path).unwrap();
    assert_eq!(gcs_files::detect(&text), gcs_files::GcsFormat::Parm);
    let base = AircraftSettings::default();
    let s = params::import(&text, "mixed.parm", &base).unwrap();
    let get = |n: &str| params::find(n).unwrap().1.get(&s);
    assert_eq!(get("CFBS_K1_A"), 12.5);
    assert_eq!(get("CFBS_K1_B"), 7.0);
    assert_eq!(get("CFBS_K2_P"), 30.0);
    assert!(s.saturation_compensation);
    assert!((get("ENV_ALPHA_MAX") - 20.0).abs() < 1e-12);
    assert_eq!(get("SPD_KP"), 0.1);
    // Untouched parameters keep the base's value.
    assert_eq!(s.k1[2], base.k1[2]);
}

fn import_err(text: &str) -> ParamError {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = write(dir.path(), "bad.params", text);
    let shown = path.display().to_string();
    let base = AircraftSettings::default();
    let err = params::import(&fs::read_to_string(&path).expect("read"), &shown, &base).expect_err("refused");
    assert!(err.to_string().starts_with(&shown), "{err}");
    err
}

const QGC_HEAD: &str = "# Onboard parameters for Vehicle 1\n#\n# Vehicle-Id Component-Id Name Value Type\n";

#[test]
fn qgc_import_refuses_a_typo_with_its_line_and_a_suggestion() {
    let err = import_err(&format!("{QGC_HEAD}1\t1\tCFBS_K1_A\t12\t9\n1\t1\tCFBS_K1_Z\t12\t9\n"));
    assert_eq!(err.line(), Some(5), "{err}");
    assert!(err.to_string().contains("unknown parameter CFBS_K1_Z (did you mean CFBS_K1_"), "{err}");
    let err = import_err(&format!("{QGC_HEAD}1\t1\tcfbs_k1_a\t12\t9\n"));
    assert!(err.to_string().contains("names are upper case: CFBS_K1_A"), "{err}");
}

#[test]
fn qgc_import_refuses_a_bad_number_with_its_line() {
    let err = import_err(&format!("{QGC_HEAD}1\t1\tCFBS_K1_A\t12\t9\n1\t1\tCFBS_K1_B\t1,5\t9\n"));
    assert_eq!(err.line(), Some(5), "{err}");
    assert!(err.to_string().contains("\"1,5\" is not a number"), "{err}");
}

#[test]
fn qgc_import_refuses_a_wrong_column_count_with_its_line() {
    let err = import_err(&format!("{QGC_HEAD}1\t1\tCFBS_K1_A\t12\n"));
    assert_eq!(err.line(), Some(4), "{err}");
    assert!(err.to_string().contains("expected 5 tab-separated columns"), "{err}");
    let err = import_err(&format!("{QGC_HEAD}1\t1\tCFBS_K1_A\t12\t9\t0\n"));
    assert_eq!(err.line(), Some(4), "{err}");
}

#[test]
fn qgc_import_refuses_non_finite_out_of_range_and_unknown_types() {
    for (line, want) in [
        ("1\t1\tCFBS_K1_A\tnan\t9", "finite"),
        ("1\t1\tCFBS_K1_A\tinf\t9", "finite"),
        ("1\t1\tCFBS_K1_A\t1000\t9", "outside its range"),
        ("1\t1\tCFBS_PF_ORDER\t1.5\t9", "whole number"),
        ("1\t1\tCFBS_K1_A\t12\t13", "type"),
        ("x\t1\tCFBS_K1_A\t12\t9", "vehicle id"),
    ] {
        let err = import_err(&format!("{QGC_HEAD}{line}\n"));
        assert_eq!(err.line(), Some(4), "{err}");
        assert!(err.to_string().contains(want), "{line}: {err}");
    }
}

#[test]
fn import_is_all_or_nothing_and_checks_consistency() {
    let base = AircraftSettings::default();
    // Each value is in range, together they are not (min above max).
    let text = "ENV_VEL_MIN 250\nENV_VEL_MAX 200\n";
    let err = params::import(text, "c.parm", &base).unwrap_err();
    assert!(matches!(err, ParamError::Inconsistent { .. }), "{err}");
    // A bad last line: nothing of the good first line leaks (the result is an error, base is a copy).
    let err = params::import("CFBS_K1_A 50\nCFBS_K1_B 5000\n", "c.parm", &base).unwrap_err();
    assert_eq!(err.line(), Some(2));
    assert_eq!(base.k1, AircraftSettings::default().k1);
}

// ---------------------------------------------------------------- persist

#[test]
fn persist_keeps_comments_and_unrelated_lines_and_loads_back() {
    let dir = tempfile::tempdir().unwrap();
    let original = fs::read_to_string(repo("params/default.toml")).unwrap();
    let path = write(dir.path(), "active.toml", &original);

    params::persist(&path, &[("CFBS_K1_A", 12.5), ("CFBS_SAT_COMP", 0.0), ("ENV_ALPHA_MAX", 22.25)]).unwrap();
    let after = fs::read_to_string(&path).unwrap();

    let (old_lines, new_lines): (Vec<&str>, Vec<&str>) = (original.lines().collect(), after.lines().collect());
    assert_eq!(old_lines.len(), new_lines.len(), "no line added or removed:\n{after}");
    for (o, n) in old_lines.iter().zip(&new_lines) {
        let key = o.split_whitespace().next().unwrap_or("");
        if ["CFBS_K1_A", "CFBS_SAT_COMP", "ENV_ALPHA_MAX"].contains(&key) {
            // Edited in place; the trailing comment kept at the same column.
            assert_eq!(o.find('#'), n.find('#'), "{o}\n{n}");
            assert_eq!(o[o.find('#').unwrap()..], n[n.find('#').unwrap()..]);
        } else {
            assert_eq!(o, n, "unrelated line changed");
        }
    }
    assert!(after.contains("\nCFBS_K1_A        = 12.5         # 1/s:"), "{after}");
    assert!(after.contains("\nCFBS_SAT_COMP    = 0            #"), "flag written as an integer:\n{after}");
    assert!(after.contains("\nENV_ALPHA_MAX    = 22.25        #"), "{after}");

    let loaded = params::load(&path).unwrap();
    let mut want = params::load(&repo("params/default.toml")).unwrap();
    params::assign(&mut want, "CFBS_K1_A=12.5").unwrap();
    params::assign(&mut want, "CFBS_SAT_COMP=0").unwrap();
    params::assign(&mut want, "ENV_ALPHA_MAX=22.25").unwrap();
    assert_eq!(loaded, want);
    // No temporary file left behind.
    assert_eq!(files_in(dir.path()), ["active.toml"]);
}

#[test]
fn persist_appends_missing_keys_at_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let original = "# my tuning\r\nCFBS_K1_A = 9.0 # keep me\r\n\r\n# trailing note\r\n";
    let path = write(dir.path(), "t.toml", original);
    params::persist(&path, &[("CFBS_K2_Q", 30.0), ("CFBS_NN_INPUT", 1.0)]).unwrap();
    let after = fs::read_to_string(&path).unwrap();
    assert!(after.starts_with(original), "existing bytes kept:\n{after:?}");
    let added: Vec<&str> = after[original.len()..].split_terminator("\r\n").collect();
    assert_eq!(added.len(), 2, "{after:?}");
    assert!(added[0].starts_with("CFBS_K2_Q        = 30.0         # 1/s: "), "{added:?}");
    assert!(added[1].starts_with("CFBS_NN_INPUT    = 1            # "), "{added:?}");
    let s = params::load(&path).unwrap();
    assert_eq!((s.k1[0], s.k2[1]), (9.0, 30.0));
}

#[test]
fn persist_creates_a_missing_file_with_a_header() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("new.toml");
    params::persist(&path, &[("CFBS_XI2_4", 0.2)]).unwrap();
    let text = fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("# "), "{text}");
    assert!(text.starts_with(params::persist::NEW_FILE_HEADER));
    assert_eq!(params::load(&path).unwrap().xi2[4], 0.2);
    // A second save edits the line it wrote.
    params::persist(&path, &[("CFBS_XI2_4", 0.3)]).unwrap();
    let again = fs::read_to_string(&path).unwrap();
    assert_eq!(again.lines().count(), text.lines().count());
    assert_eq!(params::load(&path).unwrap().xi2[4], 0.3);
}

#[test]
fn persist_refuses_bad_updates_leaving_the_file_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let original = fs::read(repo("params/paper.toml")).unwrap();
    let path = dir.path().join("active.toml");
    fs::write(&path, &original).unwrap();
    let before = fs::metadata(&path).unwrap().modified().unwrap();
    for (updates, want) in [
        (vec![("CFBS_K1_A", 1000.0)], "outside its range"),
        (vec![("CFBS_K1_A", 5.0), ("CFBS_K1_Z", 5.0)], "unknown parameter CFBS_K1_Z (did you mean"),
        (vec![("CFBS_K1_A", f64::NAN)], "finite"),
        (vec![("CFBS_K1_A", f64::INFINITY)], "finite"),
        (vec![("CFBS_PF_ORDER", 1.5)], "whole number"),
        // Valid one by one, inconsistent together with the file: refused as well.
        (vec![("ENV_VEL_MIN", 299.0), ("ENV_VEL_MAX", 150.0)], "ENV_VEL_MIN"),
    ] {
        let err = params::persist(&path, &updates).unwrap_err();
        assert!(err.to_string().contains(want), "{updates:?}: {err}");
        assert_eq!(fs::read(&path).unwrap(), original, "{updates:?} changed the file");
    }
    assert_eq!(fs::metadata(&path).unwrap().modified().unwrap(), before);
    assert_eq!(files_in(dir.path()), ["active.toml"]);
}

#[test]
fn persist_refuses_a_file_that_does_not_parse() {
    let dir = tempfile::tempdir().unwrap();
    let original = "CFBS_K1_A = 9.0\nCFBS_K1_B = = oops\n";
    let path = write(dir.path(), "broken.toml", original);
    let err = params::persist(&path, &[("CFBS_K1_A", 10.0)]).unwrap_err();
    assert_eq!(err.line(), Some(2), "{err}");
    assert_eq!(fs::read_to_string(&path).unwrap(), original);
    // Valid TOML that `load` would refuse (an unknown name) is not overwritten either.
    let path = write(dir.path(), "unknown.toml", "CFBS_K1_A = 9.0\nNOT_A_PARAM = 1\n");
    let err = params::persist(&path, &[("CFBS_K1_A", 10.0)]).unwrap_err();
    assert_eq!(err.line(), Some(2), "{err}");
    assert_eq!(fs::read_to_string(&path).unwrap(), "CFBS_K1_A = 9.0\nNOT_A_PARAM = 1\n");
    assert_eq!(files_in(dir.path()), ["broken.toml", "unknown.toml"]);
}

#[test]
fn persist_into_a_missing_folder_is_an_io_error() {
    let dir = tempfile::tempdir().unwrap();
    let err = params::persist(&dir.path().join("no/such/dir/p.toml"), &[("CFBS_K1_A", 10.0)]).unwrap_err();
    assert!(matches!(err, ParamError::Write { .. }), "{err}");
}

#[cfg(unix)]
#[test]
fn persist_through_a_symlink_keeps_the_link() {
    let dir = tempfile::tempdir().unwrap();
    let real = write(dir.path(), "real.toml", "CFBS_K1_A = 9.0\n");
    let link = dir.path().join("active.toml");
    std::os::unix::fs::symlink("real.toml", &link).unwrap();
    params::persist(&link, &[("CFBS_K1_A", 11.0)]).unwrap();
    assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert_eq!(fs::read_to_string(&real).unwrap(), "CFBS_K1_A = 11.0\n");
}

#[test]
fn a_persisted_ground_station_value_reads_as_its_decimal() {
    // A PARAM_SET carries 0.1 as an f32: saved as "0.1", not 0.10000000149011612.
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "p.toml", "CFBS_XI2_0 = 0.01\n");
    params::persist(&path, &[("CFBS_XI2_0", gcs_files::real32_to_f64(0.1f32))]).unwrap();
    assert_eq!(fs::read_to_string(&path).unwrap(), "CFBS_XI2_0 = 0.1\n");
}
