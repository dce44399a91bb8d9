//! `evstream render apm` / `render saliency`: the PNG is well formed, has the documented layout,
//! and the counts printed are those of the stage run directly on the same events.

mod common;

use std::path::PathBuf;

use common::evstream;
use evstream::event::SensorSize;
use evstream::filter::apm::{Apm, ApmParams};
use evstream::filter::saliency::{Saliency, SaliencyParams};
use evstream::stage::run_to_end;

fn tmp(name: &str) -> PathBuf {
    common::tmp_dir("render").join(name)
}

/// Width and height from the PNG's IHDR chunk (after checking the signature).
fn png_size(path: &PathBuf) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn render_apm_draws_three_panels_and_reports_the_stage_counts() {
    let input = common::slice_path("shapes_rotation");
    let out = tmp("apm.png");
    let o = evstream(&[
        "render",
        "apm",
        &input,
        "--sensor",
        "240x180",
        "--out",
        out.to_str().unwrap(),
        "--l",
        "9",
        "--omega",
        "0.4",
        "--scale",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Three 240×180 panels at scale 2 with two 4-pixel gaps.
    assert_eq!(png_size(&out), (3 * 480 + 2 * 4, 360));
    let events = common::slice("shapes_rotation");
    let p = ApmParams {
        l: 9,
        omega: 0.4,
        ..ApmParams::default()
    };
    let passed = run_to_end(&mut Apm::new(SensorSize::DAVIS240, p).unwrap(), &events).len();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains(&format!("after {} events", events.len()))
            && text.contains(&format!(": {passed} passed")),
        "{text}"
    );
}

#[test]
fn render_saliency_draws_two_panels_and_reports_the_stage_counts() {
    let input = common::slice_path("boxes_rotation");
    let out = tmp("saliency.png");
    let o = evstream(&[
        "render",
        "saliency",
        &input,
        "--sensor",
        "240x180",
        "--out",
        out.to_str().unwrap(),
        "--pipeline",
        "saliency(keep=0.3)",
        "--scale",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(png_size(&out), (2 * 240 + 4, 180));
    let events = common::slice("boxes_rotation");
    let mut s = Saliency::new(SensorSize::DAVIS240, SaliencyParams::adaptive(0.3)).unwrap();
    let kept = run_to_end(&mut s, &events).len();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains(&format!(": {kept} kept")), "{text}");
}

#[test]
fn render_rejects_bad_options_with_usage_errors() {
    let out = tmp("bad.png");
    let out = out.to_str().unwrap();
    for args in [
        &["render", "apm", "--out", out, "--l", "4"][..],
        &["render", "apm", "--out", "x.jpg"][..],
        &["render", "apm", "--out", out, "--scale", "9"][..],
        &["render", "saliency", "--out", out, "--pipeline", "nope"][..],
    ] {
        let o = evstream(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
    }
}
