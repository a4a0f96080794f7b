//! `flexcrank animate`, run as a user would run it: the GIF it writes is
//! decoded and looked at.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::flexcrank;
use flexcrank::ros::params::Params;
use flexcrank::scene::Geometry;
use flexcrank::{Simulator, State};

fn preset(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `flexcrank animate --config <preset> --out <out> <extra>`.
fn animate(config: &str, out: &Path, extra: &[&str]) -> Output {
    let cfg = preset(config);
    let mut args = vec![
        "animate",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    flexcrank(&args)
}

/// A decoded GIF: its screen size and its frames.
struct Gif {
    width: u16,
    height: u16,
    frames: Vec<Frame>,
}

/// One frame, as RGBA over the whole screen.
struct Frame {
    /// Display time, centiseconds.
    delay: u16,
    rgba: Vec<u8>,
}

fn decode(path: &Path) -> Gif {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let (width, height) = (d.width(), d.height());
    let mut frames = Vec::new();
    while let Some(f) = d.read_next_frame().unwrap() {
        // plotters writes every frame whole: no partial updates to compose.
        assert_eq!((f.left, f.top, f.width, f.height), (0, 0, width, height));
        frames.push(Frame {
            delay: f.delay,
            rgba: f.buffer.to_vec(),
        });
    }
    Gif {
        width,
        height,
        frames,
    }
}

/// Pixels whose colour passes `is`, as (x, y).
fn pixels(g: &Gif, f: &Frame, is: impl Fn([u8; 3]) -> bool) -> Vec<(f64, f64)> {
    f.rgba
        .chunks_exact(4)
        .enumerate()
        .filter(|(_, c)| is([c[0], c[1], c[2]]))
        .map(|(i, _)| {
            let w = usize::from(g.width);
            ((i % w) as f64, (i / w) as f64)
        })
        .collect()
}

/// The slider's orange. The frames hold at most 256 colours (the
/// command's fixed palette), so the GIF stores them exactly.
const SLIDER: [u8; 3] = [235, 140, 35];
/// The crank pin's red.
const PIN: [u8; 3] = [205, 35, 35];

fn centre(p: &[(f64, f64)]) -> (f64, f64) {
    let n = p.len() as f64;
    (
        p.iter().map(|q| q.0).sum::<f64>() / n,
        p.iter().map(|q| q.1).sum::<f64>() / n,
    )
}

/// The states the frames show: the step nearest start + k/fps.
fn states(config: &str, start: f64, fps: f64, count: usize) -> (Vec<State>, Geometry) {
    let text = std::fs::read_to_string(preset(config)).unwrap();
    let cfg = Params::from_yaml(&text, "flexcrank").unwrap().model;
    let mut sim = Simulator::new(&cfg).unwrap();
    let mut out = Vec::new();
    for k in 0..count {
        let n = ((start + k as f64 / fps) / cfg.dt).round() as u64;
        let st = sim.advance(n - sim.state().step, 0.0).unwrap();
        out.push(st.clone());
    }
    (out, Geometry::new(&cfg))
}

/// As many frames as duration · fps, of the size asked, each shown for
/// 100/fps centiseconds (GIF's unit, rounded to the nearest: 4 cs at 25
/// fps, 3 cs at 30, which then plays at 33.3 fps and says so), and the
/// mechanism moves from frame to frame.
#[test]
fn gif_has_a_frame_per_sample_of_the_size_and_rate_asked() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.gif");
    let o = animate(
        "paper-max-stiffness.yaml",
        &out,
        &["--duration", "0.2", "--start", "0.2", "--size", "480x360"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let g = decode(&out);
    assert_eq!((g.width, g.height), (480, 360));
    assert_eq!(g.frames.len(), 5, "0.2 s at the default 25 fps");
    assert!(g.frames.iter().all(|f| f.delay == 4));
    for (k, pair) in g.frames.windows(2).enumerate() {
        let differ = pair[0]
            .rgba
            .chunks_exact(4)
            .zip(pair[1].rgba.chunks_exact(4))
            .filter(|(a, b)| a != b)
            .count();
        assert!(
            differ > 500,
            "frames {k} and {} differ in {differ} pixels",
            k + 1
        );
    }
    assert!(!dir.path().join("a.gif.partial").exists());

    let o = animate(
        "paper-max-stiffness.yaml",
        &out,
        &["--duration", "0.1", "--fps", "30", "--size", "320x240"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("33.3 fps"), "{}", stderr(&o));
    let g = decode(&out);
    assert_eq!((g.width, g.height), (320, 240));
    assert_eq!(g.frames.len(), 3);
    assert!(g.frames.iter().all(|f| f.delay == 3));
}

/// What is drawn is the mechanism, to scale: the slider's centre moves
/// with x_B along one line of pixels, linearly (so the drawing's scale and
/// the position of O follow from a fit); the slider is a square of its
/// edge at that scale (equal axis scaling); and the crank pin sits at
/// r (cos φ, sin φ) from O at the same scale, y up. The states come from
/// the library, the positions from the decoded pixels: no part of the
/// drawing code is reused.
#[test]
fn slider_and_crank_pin_are_drawn_to_scale() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.gif");
    let (start, fps, count) = (0.3, 25.0, 8);
    let o = animate(
        "paper-max-stiffness.yaml",
        &out,
        &["--duration", "0.32", "--start", "0.3", "--size", "800x600"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let g = decode(&out);
    assert_eq!(g.frames.len(), count);
    let (states, geo) = states("paper-max-stiffness.yaml", start, fps, count);
    // Per frame: the slider's box (min x, max x, min y, max y) and the pin.
    let mut boxes = Vec::new();
    let mut pins = Vec::new();
    for (k, f) in g.frames.iter().enumerate() {
        let s = pixels(&g, f, |c| c == SLIDER);
        assert!(s.len() > 1000, "frame {k}: {} slider pixels", s.len());
        let bx = s.iter().fold(
            [
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ],
            |b, p| [b[0].min(p.0), b[1].max(p.0), b[2].min(p.1), b[3].max(p.1)],
        );
        boxes.push(bx);
        let p = pixels(&g, f, |c| c == PIN);
        assert!(p.len() > 50, "frame {k}: {} pin pixels", p.len());
        pins.push(centre(&p));
    }
    // One map for everything: a point (X, Y) of the base frame drawn at
    // (a + s X, c − s Y), fitted to the slider's centres (x_B, e = 0) and
    // the pins (r cos φ, r sin φ) by least squares.
    assert_eq!(geo.offset, 0.0, "the preset's slider runs through O");
    let r = geo.crank_length;
    let mut points = Vec::new(); // (X, Y, px, py)
    for (st, (b, p)) in states.iter().zip(boxes.iter().zip(&pins)) {
        points.push((st.slider_x, 0.0, 0.5 * (b[0] + b[1]), 0.5 * (b[2] + b[3])));
        points.push((r * st.phi.cos(), r * st.phi.sin(), p.0, p.1));
    }
    let rows = 2 * points.len();
    let mut m = nalgebra::DMatrix::<f64>::zeros(rows, 3);
    let mut v = nalgebra::DVector::<f64>::zeros(rows);
    for (i, &(x, y, px, py)) in points.iter().enumerate() {
        m[(2 * i, 0)] = 1.0;
        m[(2 * i, 2)] = x;
        v[2 * i] = px;
        m[(2 * i + 1, 1)] = 1.0;
        m[(2 * i + 1, 2)] = -y;
        v[2 * i + 1] = py;
    }
    let fit = m.clone().svd(true, true).solve(&v, 1e-12).unwrap();
    let (s, residual) = (fit[2], &m * &fit - &v);
    assert!(s > 100.0, "{s} px/m: the mechanism fills the panel");
    let xs: Vec<f64> = states.iter().map(|st| st.slider_x).collect();
    let travel = xs.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
        - xs.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    assert!(travel > 0.05, "the slider travels: {xs:?}");
    // Each point is drawn at a whole pixel (±0.5 on each axis); a blob's
    // centre is then that pixel's.
    for (i, e) in residual.iter().enumerate() {
        let (what, k) = (["slider", "pin"][(i / 2) % 2], i / 4);
        assert!(e.abs() < 1.0, "frame {k}: {what} {e} px off the fitted map");
    }
    // The slider is a square of its edge at that scale: the box inside its
    // one-pixel outline is one pixel short of the rounded corners' span.
    let edge = s * geo.slider_edge;
    for (k, b) in boxes.iter().enumerate() {
        let (w, h) = (b[1] - b[0] + 1.0, b[3] - b[2] + 1.0);
        assert!(
            (w + 1.0 - edge).abs() <= 1.0,
            "frame {k}: {w} px inside, edge {edge} px"
        );
        assert_eq!(w, h, "frame {k}: {w} × {h} px, not square");
    }
}

/// Arguments the command cannot use: exit 2, one message naming the
/// argument, and no file left behind.
#[test]
fn bad_arguments_are_refused_with_the_argument_named() {
    let dir = tempfile::tempdir().unwrap();
    let gif = dir.path().join("a.gif");
    let cases: [(&[&str], &Path, &str); 11] = [
        (&["--duration", "0"], &gif, "--duration"),
        (&["--duration=-1"], &gif, "--duration"),
        (
            &["--duration", "0.05", "--fps", "30"],
            &gif,
            "whole number of frames",
        ),
        (&["--duration", "0.2", "--fps", "0"], &gif, "--fps"),
        (&["--duration", "0.2", "--fps", "60"], &gif, "--fps"),
        (&["--duration", "0.2", "--scale=-3"], &gif, "--scale"),
        (&["--duration", "0.2", "--start=-1"], &gif, "--start"),
        (
            &["--duration", "0.2", "--slow-motion", "0"],
            &gif,
            "--slow-motion",
        ),
        (&["--duration", "0.2", "--size", "100x100"], &gif, "--size"),
        (&["--duration", "0.2", "--size", "big"], &gif, "--size"),
        (
            &["--duration", "0.2"],
            &dir.path().join("a.mp4"),
            "not .mp4",
        ),
    ];
    for (i, (extra, out, named)) in cases.iter().enumerate() {
        let o = animate("paper-max-stiffness.yaml", out, extra);
        assert_eq!(o.status.code(), Some(2), "case {i}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(named), "case {i}: expected `{named}` in: {e}");
        assert!(!e.contains("panicked"), "case {i}: {e}");
    }
    // A bad config names its key, as for every command.
    let bad = dir.path().join("bad.yaml");
    let base = std::fs::read_to_string(preset("paper-max-stiffness.yaml")).unwrap();
    std::fs::write(&bad, base.replace("n_rod: 2 ", "n_rod: 3 ")).unwrap();
    let o = flexcrank(&[
        "animate",
        "--config",
        bad.to_str().unwrap(),
        "--duration",
        "0.2",
        "--out",
        gif.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("mesh.n_rod"), "{}", stderr(&o));
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("bad.yaml")]);
}

/// An output that cannot be written is a failure while running (1),
/// naming the file, as for `simulate`.
#[test]
fn unwritable_output_is_a_clear_error() {
    let o = animate(
        "paper-max-stiffness.yaml",
        Path::new("/nonexistent-dir/a.gif"),
        &["--duration", "0.04"],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("/nonexistent-dir/a.gif"),
        "{}",
        stderr(&o)
    );
}
