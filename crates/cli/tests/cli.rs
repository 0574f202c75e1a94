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

/// Several controller combinations run side by side: the JSON is a list of `{controllers,
/// report}`, the table has a column per combination, the plot draws them all. Two spellings
/// of the same set (the ragdoll is always added first) give the same figures.
#[test]
fn pushtest_compares_controller_combinations() {
    let dir = std::env::temp_dir().join(format!("marionette-combos-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plot = dir.join("combos.svg");
    let args = [
        "pushtest",
        "--combination",
        "balance",
        "--combination",
        "ragdoll,balance",
        "--directions",
        "1",
        "--scan-past",
        "4",
    ];
    let mut with_json = args.to_vec();
    with_json.extend(["--json", "--plot", plot.to_str().unwrap()]);
    let out = marionette(&with_json);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let list = v.as_array().unwrap();
    assert_eq!(list.len(), 2);
    let best = |k: usize| {
        list[k]["report"]["directions"][0]["max_impulse_ns"]
            .as_f64()
            .unwrap()
    };
    assert_eq!(list[0]["controllers"], "balance");
    assert!(best(0) > 10.0);
    assert_eq!(best(0), best(1));
    let first_failure = list[0]["report"]["directions"][0]["first_failure_ns"].as_f64();
    assert!(first_failure.unwrap() > best(0));
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert_eq!(svg.matches("largest survived: balance").count(), 2);

    let out = marionette(&args);
    let table = String::from_utf8_lossy(&out.stdout);
    let row = table
        .lines()
        .find(|l| l.trim_start().starts_with("0 deg"))
        .unwrap();
    assert_eq!(
        row.matches("N s").count(),
        3,
        "bound and two combinations: {row}"
    );

    let out = marionette(&["pushtest", "--combination", "balance,dance"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown controller 'dance'"));
    std::fs::remove_dir_all(&dir).ok();
}

/// `soak` runs, reports as JSON with the resident memory, and refuses bad options.
#[test]
fn soak_reports_json() {
    let out = marionette(&["soak", "--minutes", "0.25", "--characters", "2", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["report"]["frames"], 900);
    assert!(v["report"]["pushes"].as_u64().unwrap() >= 3);
    assert!(v["rss_kb_at_end"].as_u64().unwrap() > 0);
    let out = marionette(&["soak", "--characters", "0"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("soak options out of range"));
}

/// `crowdplot` reads criterion's estimates (written here by hand, in criterion's layout) into
/// a table with the per-character cost and the one-thread ratio, writes the plot, and says
/// what to run when there are none.
#[test]
fn crowdplot_tabulates_criterion_estimates() {
    let dir = std::env::temp_dir().join(format!("marionette-crowdplot-{}", std::process::id()));
    let write = |group: &str, n: usize, median_ns: f64| {
        let d = dir.join(group).join(n.to_string()).join("new");
        std::fs::create_dir_all(&d).unwrap();
        let json = format!(
            r#"{{"mean":{{"point_estimate":{median_ns}}},"median":{{"point_estimate":{median_ns}}}}}"#
        );
        std::fs::write(d.join("estimates.json"), json).unwrap();
    };
    write("crowd", 50, 10.0e6);
    write("crowd", 100, 25.0e6);
    write("crowd_serial", 100, 40.0e6);
    let plot = dir.join("crowd.svg");
    let out = marionette(&[
        "crowdplot",
        "--criterion",
        dir.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8(out.stdout).unwrap();
    let row = |n: &str| {
        table
            .lines()
            .find(|l| l.split_whitespace().next() == Some(n))
            .unwrap_or_else(|| panic!("no row {n} in\n{table}"))
            .to_owned()
    };
    // 10 ms for 50 characters: 0.2 ms each, within the 16.7 ms of a frame.
    assert!(
        row("50").contains("0.200 ms") && row("50").contains("yes"),
        "{table}"
    );
    // 25 ms: not real time; one thread 40 ms, 1.60 times as long.
    assert!(
        row("100").contains("no") && row("100").contains("(1.60x)"),
        "{table}"
    );
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains("<svg") && svg.contains("characters"));
    let empty = marionette(&[
        "crowdplot",
        "--criterion",
        dir.join("none").to_str().unwrap(),
    ]);
    assert!(!empty.status.success());
    assert!(String::from_utf8_lossy(&empty.stderr).contains("cargo bench"));
    std::fs::remove_dir_all(&dir).ok();
}

/// `simulate --export` records every frame of the character and writes a GLB that our loader
/// reads back with the clip: 61 keys for 1 s at 60 Hz, the last at 1 s, the pelvis's last
/// key where the summary's COM is (the pelvis carries the COM of a standing body to within
/// a few centimetres).
#[test]
fn simulate_exports_the_motion_as_gltf() {
    let dir = std::env::temp_dir().join(format!("marionette-export-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("stance.glb");
    let out = marionette(&[
        "simulate",
        "--model",
        "humanoid",
        "--seconds",
        "1",
        "--push",
        "0.2:pelvis:90:30:0.2",
        "--export",
        path.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    let export = &v["export"];
    assert_eq!(export["frames"], 61);
    assert_eq!(export["bones"], 19);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(export["bytes"].as_u64().unwrap(), bytes.len() as u64);

    let model = marionette_rig::gltf_loader::load_gltf(&path, &Default::default()).unwrap();
    assert_eq!(model.skeleton.bones.len(), 19);
    let clip = &model.animations[0];
    assert_eq!(clip.name, export["character"].as_str().unwrap());
    assert!((clip.duration - 1.0).abs() < 1e-4, "{} s", clip.duration);
    assert_eq!(clip.tracks.len(), 19);
    for track in &clip.tracks {
        assert_eq!(track.rotations.len(), 61);
        assert_eq!(track.translations.len(), 61);
    }
    let pose = marionette_rig::animation::pose_at(&model, 0, clip.duration);
    let pelvis = pose[model.skeleton.find("pelvis").unwrap()]
        .w_axis
        .truncate();
    let com = &v["characters"][0]["com"]["end_m"];
    let com = glam::Vec3::new(
        com[0].as_f64().unwrap() as f32,
        com[1].as_f64().unwrap() as f32,
        com[2].as_f64().unwrap() as f32,
    );
    let horizontal = glam::Vec2::new(pelvis.x - com.x, pelvis.z - com.z).length();
    assert!(horizontal < 0.05, "pelvis {pelvis}, COM {com}");

    // The text summary says what it wrote; a path that is not .glb is refused up front.
    let out = marionette(&[
        "simulate",
        "--model",
        "humanoid",
        "--seconds",
        "0.1",
        "--export",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("7 frames") && text.contains("19 bones"),
        "{text}"
    );
    let out = marionette(&["simulate", "--model", "humanoid", "--export", "x.gltf"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains(".glb"));
    std::fs::remove_dir_all(&dir).ok();
}
