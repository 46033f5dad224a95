//! The committed `include/mocap.h` is what cbindgen generates from `src/lib.rs` today: this
//! test fails when it is stale. `MOCAP_BLESS_HEADER=1 cargo test -p mocap-capi --test header`
//! rewrites it.

use std::path::Path;

#[test]
fn committed_header_is_fresh() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml parses");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen generates the header")
        .write(&mut generated);
    let generated = String::from_utf8(generated).expect("UTF-8 header");
    let path = dir.join("include/mocap.h");
    if std::env::var_os("MOCAP_BLESS_HEADER").is_some() {
        std::fs::write(&path, &generated).expect("header written");
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{} is stale: regenerate it with MOCAP_BLESS_HEADER=1 cargo test -p mocap-capi --test header",
        path.display()
    );
    // The names, so a rename cannot slip through a blessed header.
    for name in [
        "mocap_version",
        "mocap_last_error",
        "mocap_take_load",
        "mocap_take_from_arrays",
        "mocap_take_frame_count",
        "mocap_take_marker_count",
        "mocap_take_free",
        "mocap_solver_new",
        "mocap_solve",
        "mocap_result_joint_count",
        "mocap_result_joint_name",
        "mocap_result_joint_parent",
        "mocap_result_frame_count",
        "mocap_result_world_positions",
        "mocap_result_local_rotations",
        "mocap_result_root_translations",
        "mocap_result_clean_markers",
        "mocap_result_save",
        "mocap_result_free",
        "mocap_solver_free",
        "typedef struct MocapTake MocapTake",
        "typedef struct MocapSolver MocapSolver",
        "typedef struct MocapResult MocapResult",
        "MOCAP_STATUS_OK = 0",
    ] {
        assert!(generated.contains(name), "the header lacks {name}");
    }
}
