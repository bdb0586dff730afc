//! With no MJCF assets, making a task says to run deploy/setup.sh (own process: it sets an
//! environment variable).

use rewsac_common::env::{EnvError, make_task};

#[test]
fn missing_assets_name_the_setup_script() {
    let empty = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("no-assets-here");
    std::fs::create_dir_all(&empty).unwrap();
    // SAFETY: this test binary has this one test, so no other thread reads the environment.
    unsafe { std::env::set_var("REWSAC_MUJOCO_ASSETS", &empty) };
    let err = make_task("Hopper").err().expect("no assets, no task");
    assert!(matches!(err, EnvError::MissingAsset { .. }), "{err:?}");
    let message = err.to_string();
    assert!(message.contains("hopper.xml") && message.contains("run deploy/setup.sh"), "{message}");
}
