//! The window opens, draws, survives a resize and closes cleanly: the viewer binary runs
//! for a fixed number of frames on the display in `DISPLAY` (an X server; Xvfb in CI, which
//! `.ci/run` starts). Without a display the test says why it cannot run and passes, except
//! in CI (`CI` set), where it fails.

use std::process::Command;

fn display_or_skip() -> bool {
    if std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some() {
        return true;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI is set but there is no display: .ci/run starts Xvfb and sets DISPLAY"
    );
    eprintln!("no display here: the window check did not run");
    false
}

#[test]
fn window_draws_frames_survives_a_resize_and_closes() {
    if !display_or_skip() {
        return;
    }
    let out = Command::new(env!("CARGO_BIN_EXE_marionette-viewer"))
        .args([
            "--exit-after",
            "40",
            "--exercise-resize",
            "--size",
            "800x600",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "the viewer failed: {}\nstdout: {stdout}\nstderr: {stderr}",
        out.status
    );
    assert!(stdout.contains("drew 40 frames"), "stdout: {stdout}");
    assert!(!stderr.contains("panicked"), "stderr: {stderr}");
}

#[test]
fn a_model_that_cannot_load_still_opens_the_window_with_the_humanoid() {
    if !display_or_skip() {
        return;
    }
    let out = Command::new(env!("CARGO_BIN_EXE_marionette-viewer"))
        .args([
            "no/such/model.glb",
            "--exit-after",
            "5",
            "--size",
            "640x400",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stderr: {stderr}");
    assert!(
        stderr.contains("cannot load no/such/model.glb"),
        "stderr: {stderr}"
    );
    assert!(stdout.contains("drew 5 frames"), "stdout: {stdout}");
}

#[test]
fn without_a_display_the_window_fails_with_a_clear_message() {
    let out = Command::new(env!("CARGO_BIN_EXE_marionette-viewer"))
        .args(["--exit-after", "1"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("cannot open a window"), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "stderr: {stderr}");
}
