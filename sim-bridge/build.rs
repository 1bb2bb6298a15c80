//! Generates the project's MAVLink dialect (`message_definitions/cfbs.xml`, which includes
//! common.xml → standard.xml → minimal.xml) with mavlink-bindgen, message extensions on.
//!
//! The output (`$OUT_DIR/mod.rs` + `$OUT_DIR/cfbs.rs`) is included by `src/wire/dialect.rs`.
//! It is not run through rustfmt: nobody reads it, and formatting ~60k generated lines costs
//! build time.

use std::path::Path;
use std::process::ExitCode;

use mavlink_bindgen::XmlDefinitions;

fn main() -> ExitCode {
    let manifest_dir = match std::env::var("CARGO_MANIFEST_DIR") {
        Ok(d) => d,
        Err(e) => {
            eprintln!("CARGO_MANIFEST_DIR not set: {e}");
            return ExitCode::FAILURE;
        }
    };
    let out_dir = match std::env::var("OUT_DIR") {
        Ok(d) => d,
        Err(e) => {
            eprintln!("OUT_DIR not set: {e}");
            return ExitCode::FAILURE;
        }
    };
    let definitions = Path::new(&manifest_dir).join("message_definitions");
    // bindgen only reports the top-level file; the included ones matter as much.
    for xml in ["cfbs.xml", "common.xml", "standard.xml", "minimal.xml"] {
        println!("cargo:rerun-if-changed={}", definitions.join(xml).display());
    }
    println!("cargo:rerun-if-changed=build.rs");
    // The generated code has `cfg_attr(feature = ...)` for optional integrations this crate does
    // not offer; declare them so `unexpected_cfgs` stays quiet (they are never enabled).
    println!("cargo::rustc-check-cfg=cfg(feature, values(\"serde\", \"arbitrary\", \"ts-rs\"))");

    match mavlink_bindgen::generate(XmlDefinitions::Files(vec![definitions.join("cfbs.xml")]), &out_dir) {
        Ok(result) => {
            mavlink_bindgen::emit_cargo_build_messages(&result);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("generating the cfbs MAVLink dialect from {}: {e}", definitions.display());
            ExitCode::FAILURE
        }
    }
}
