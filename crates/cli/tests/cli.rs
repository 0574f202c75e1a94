//! The `marionette` binary end to end: stdout is parseable JSON, logs go to stderr, bad
//! input exits non-zero with a clear message, the push test writes its plots.

use std::process::Command;

fn marionette(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marionette"))
        .args(args)
        .output()
        .expect("the binary runs")
}

#[test]
fn simulate_prints_json_with_switches_and_the_fall() {
    let out = marionette(&[
        "simulate",
        "--model",
        "humanoid",
        "--seconds",
        "4",
        "--push",
        "1:pelvis:0:60:0.2",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    let c = &v["characters"][0];
    assert_eq!(c["fell"], true);
    assert_eq!(c["final_controller"], "ragdoll");
    let switches = c["switches"].as_array().unwrap();
    assert_eq!(switches.len(), 2);
    assert_eq!(switches[0]["to"], "balance");
    assert_eq!(switches[1]["to"], "ragdoll");
    assert_eq!(v["non_finite"], false);
    assert!(c["max_joint_error_mm"].as_f64().unwrap() < 50.0);
    // Progress went to stderr, not stdout.
    assert!(String::from_utf8_lossy(&out.stderr).contains("t = 1.0 s"));
}

#[test]
fn simulate_quiet_stance_does_not_fall() {
    let out = marionette(&[
        "simulate",
        "--model",
        "humanoid",
        "--seconds",
        "3",
        "--json",
    ]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let c = &v["characters"][0];
    assert_eq!(c["fell"], false);
    assert_eq!(c["final_controller"], "balance");
    let drop = c["com"]["start_m"][1].as_f64().unwrap() - c["com"]["end_m"][1].as_f64().unwrap();
    assert!(drop.abs() < 0.02, "COM dropped {drop} m");
}

#[test]
fn bad_input_exits_with_a_clear_message() {
    let out = marionette(&["simulate", "--model", "humanoid", "--push", "1:pelvis:0"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("T:BODY:DEG:NS:DUR"));
    let out = marionette(&[
        "simulate",
        "--model",
        "humanoid",
        "--push",
        "1:tail:0:10:0.2",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("tail"));
    let out = marionette(&["pushtest", "--controllers", "ragdoll,dance"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown controller 'dance'"));
    let out = marionette(&["pushtest", "--plot", "/tmp/plot.jpg"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains(".svg or .png"));
}

#[test]
fn pushtest_reports_json_and_writes_plots() {
    let dir = std::env::temp_dir().join(format!("marionette-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for ext in ["svg", "png"] {
        let plot = dir.join(format!("push.{ext}"));
        let out = marionette(&[
            "pushtest",
            "--directions",
            "1",
            "--plot",
            plot.to_str().unwrap(),
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let d = &v["directions"][0];
        assert_eq!(d["direction_deg"], 0.0);
        for key in ["max_impulse_ns", "delta_v_mps", "bound_ns"] {
            assert!(d[key].as_f64().unwrap() > 0.0, "{key}");
        }
        let bytes = std::fs::read(&plot).unwrap();
        match ext {
            "svg" => assert!(String::from_utf8_lossy(&bytes).contains("<svg")),
            _ => assert_eq!(&bytes[1..4], b"PNG"),
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
