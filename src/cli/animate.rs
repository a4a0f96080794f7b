//! `flexcrank animate`: the mechanism as an animated GIF.
//!
//! The run is simulated once, from t = 0 to the end of the film's window
//! [start, start + duration], every solver step; frame k shows the state
//! at the step nearest to
//!
//! ```text
//! t_k = start + k / (fps · slow_motion),    k = 0 … duration · fps · slow_motion − 1
//! ```
//!
//! (at most dt/2 off), and every step in the window feeds the time strip.
//! The frames are then drawn ([`super::frame`]) in memory, mapped onto a
//! fixed palette of at most 256 colours ([`super::palette`], so the GIF
//! holds them exactly) and encoded by plotters' GIF backend into
//! `<out>.partial`, renamed to `<out>` once whole.
//!
//! GIF delays are whole centiseconds: each frame is shown for
//! round(100 / fps) cs, so 25 fps (4 cs) and 50 fps (2 cs) play exactly at
//! their rate, 30 fps (3 cs) plays at 33.3. Browsers show delays under
//! 2 cs as 10 cs, so fps is at most 50.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context};
use flexcrank::files::FileError;
use flexcrank::scene::Geometry;
use flexcrank::{Simulator, State};
use plotters::prelude::*;

use super::frame::{palette, Film, FilmSpec, Trace};
use super::output::{partial_path, Progress};
use super::plot::fonts;
use super::{load_params, BadInput};

/// Most frames a film may have (a GIF of more is unwieldy anyway).
const MAX_FRAMES: u64 = 10_000;
/// Most solver steps a film may take to simulate (an hour of CPU or more).
const MAX_STEPS: f64 = 1e9;
/// Smallest picture, pixels: room for the text.
const MIN_SIZE: (u32, u32) = (320, 240);
/// Largest picture, pixels: 4K.
const MAX_SIZE: (u32, u32) = (3840, 2160);

/// Renders the mechanism as an animated GIF, its deflection magnified.
///
/// The mechanism is drawn to scale in the plane: guide rails, crank and
/// rod as bands of their tube diameters through the deformed shapes of the
/// beam elements, coloured by |bending strain|, joints, the slider as a
/// square of its size; the elastic deflection magnified by --scale and
/// labelled, the time and crank speed. Beneath, a strip of the rod's
/// midspan deflection over the whole window, with a cursor at the frame's
/// time. Frame k shows the solver step nearest to t = start + k / (fps ·
/// slow-motion). Each frame is shown for round(100 / fps) centiseconds
/// (GIF's unit).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mechanism config (ROS 2 parameter file), e.g. config/default.yaml.
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Simulated time the film shows, s; duration · fps · slow-motion must
    /// be a whole number of frames.
    #[arg(long, value_name = "SECONDS")]
    duration: f64,
    /// GIF file to write (written to a temporary file, renamed when complete).
    #[arg(long, value_name = "FILE.gif")]
    out: PathBuf,
    /// Frames per second of film, 1 to 50.
    #[arg(long, value_name = "N", default_value_t = 25)]
    fps: u32,
    /// Magnification of the elastic displacements; default: the config's
    /// node.deflection_scale (1000 unless set).
    #[arg(long, value_name = "X")]
    scale: Option<f64>,
    /// Picture size, pixels.
    #[arg(long, value_name = "WxH", default_value = "800x600", value_parser = parse_size)]
    size: (u32, u32),
    /// Simulated time of the first frame, s (the run starts at 0 all the same).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0)]
    start: f64,
    /// Play this many times slower than real time (0.5: twice as fast).
    #[arg(long, value_name = "FACTOR", default_value_t = 1.0)]
    slow_motion: f64,
}

/// `WxH`, each within [`MIN_SIZE`]–[`MAX_SIZE`].
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT, e.g. 800x600"))?;
    let num = |v: &str, what: &str, lo: u32, hi: u32| -> Result<u32, String> {
        let n: u32 = v
            .trim()
            .parse()
            .map_err(|e| format!("{what} `{v}` is not a whole number of pixels: {e}"))?;
        if (lo..=hi).contains(&n) {
            Ok(n)
        } else {
            Err(format!("{what} {n} is outside {lo}–{hi} pixels"))
        }
    };
    Ok((
        num(w, "width", MIN_SIZE.0, MAX_SIZE.0)?,
        num(h, "height", MIN_SIZE.1, MAX_SIZE.1)?,
    ))
}

/// Which solver steps the frames show, and the strip's window.
#[derive(Debug, Clone, PartialEq)]
struct Plan {
    /// Step number of each frame, increasing.
    frames: Vec<u64>,
    /// The window's first and last step.
    window: (u64, u64),
    /// Display time of each frame, cs.
    delay_cs: u32,
}

impl Plan {
    /// Checks the arguments against the solver step `dt`.
    fn new(a: &Args, dt: f64) -> Result<Self, BadInput> {
        if !(1..=50).contains(&a.fps) {
            return Err(BadInput(format!(
                "--fps {} must be 1 to 50: GIF delays are whole centiseconds, and browsers slow delays under 2 cs down to 10",
                a.fps
            )));
        }
        if !(a.duration.is_finite() && a.duration > 0.0) {
            return Err(BadInput(format!(
                "--duration {} must be a positive number of seconds",
                a.duration
            )));
        }
        if !(a.start.is_finite() && a.start >= 0.0) {
            return Err(BadInput(format!(
                "--start {} must be a finite, non-negative number of seconds",
                a.start
            )));
        }
        if !(a.slow_motion.is_finite() && a.slow_motion > 0.0) {
            return Err(BadInput(format!(
                "--slow-motion {} must be a positive factor",
                a.slow_motion
            )));
        }
        let rate = f64::from(a.fps) * a.slow_motion;
        let count = a.duration * rate;
        let n = count.round();
        if n < 1.0 || (n - count).abs() > 1e-9 * count.max(1.0) {
            return Err(BadInput(format!(
                "--duration {} s at --fps {} (slow motion {}) is {count} frames: give a duration of a whole number of frames of {} s",
                a.duration,
                a.fps,
                a.slow_motion,
                1.0 / rate
            )));
        }
        if n > MAX_FRAMES as f64 {
            return Err(BadInput(format!(
                "--duration {} s at --fps {} (slow motion {}) is {n} frames; at most {MAX_FRAMES}",
                a.duration, a.fps, a.slow_motion
            )));
        }
        let interval = 1.0 / rate;
        if interval < dt * (1.0 - 1e-9) {
            return Err(BadInput(format!(
                "frames {interval} s apart (--fps {}, slow motion {}) are closer than the solver step dt = {dt} s",
                a.fps, a.slow_motion
            )));
        }
        let end = (a.start + a.duration) / dt;
        if end > MAX_STEPS {
            return Err(BadInput(format!(
                "--start + --duration = {} s is {end:.3e} solver steps of {dt} s; at most {MAX_STEPS:e}",
                a.start + a.duration
            )));
        }
        let frames = (0..n as u64)
            .map(|k| ((a.start + k as f64 * interval) / dt).round() as u64)
            .collect();
        Ok(Plan {
            frames,
            window: ((a.start / dt).round() as u64, end.round() as u64),
            delay_cs: (100.0 / f64::from(a.fps)).round() as u32,
        })
    }
}

/// The output name must end in .gif.
fn check_out(path: &Path) -> Result<(), BadInput> {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("gif") => Ok(()),
        Some(e) => Err(BadInput(format!(
            "--out {}: animate writes GIF (.gif), not .{e}",
            path.display()
        ))),
        None => Err(BadInput(format!(
            "--out {}: name a .gif file",
            path.display()
        ))),
    }
}

/// Removes the temporary file unless the run got to the rename.
struct Partial {
    path: PathBuf,
    keep: bool,
}

impl Drop for Partial {
    fn drop(&mut self) {
        if !self.keep {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Simulates to the end of the window: the frames' states and the strip.
fn simulate(sim: &mut Simulator, plan: &Plan, trace: &mut Trace) -> anyhow::Result<Vec<State>> {
    let mut frames = Vec::with_capacity(plan.frames.len());
    let mut next = plan.frames.iter().peekable();
    let bar = Progress::new(plan.window.1);
    let mut record = |st: &State, frames: &mut Vec<State>| {
        if st.step >= plan.window.0 {
            trace.push(st.time, st.mid_defl * 1e6);
        }
        while next.next_if(|&&n| n == st.step).is_some() {
            frames.push(st.clone());
        }
    };
    record(sim.state(), &mut frames);
    for n in 1..=plan.window.1 {
        let st = sim.step(0.0)?;
        record(st, &mut frames);
        if n % 4096 == 0 {
            bar.set(n);
        }
    }
    bar.finish();
    Ok(frames)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let params = load_params(&a.config)?;
    check_out(&a.out)?;
    let scale = a.scale.unwrap_or(params.node.deflection_scale);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(BadInput(format!("--scale {scale} must be a positive factor")).into());
    }
    let dt = params.model.dt;
    let plan = Plan::new(&a, dt)?;
    if 100 % a.fps != 0 {
        eprintln!(
            "flexcrank: note: GIF delays are whole centiseconds: {} fps is shown at {} cs a frame, {:.1} fps",
            a.fps,
            plan.delay_cs,
            100.0 / f64::from(plan.delay_cs)
        );
    }
    // Created before the run, so that an unwritable output fails at once,
    // with the OS's own reason (plotters reports it in Debug form).
    let tmp = partial_path(&a.out);
    std::fs::File::create(&tmp).map_err(|source| FileError {
        what: "create",
        path: tmp.clone(),
        source,
    })?;
    let mut partial = Partial {
        path: tmp.clone(),
        keep: false,
    };
    let mut sim = Simulator::new(&params.model).context("cannot start the simulator")?;
    let window = (plan.window.0 as f64 * dt, plan.window.1 as f64 * dt);
    let mut trace = Trace::new(window.0, window.1, a.size.0 as usize);
    let frames = simulate(&mut sim, &plan, &mut trace)?;
    let spec = FilmSpec {
        size: a.size,
        scale,
        slow_motion: a.slow_motion,
    };
    let mut film = Film::new(
        spec,
        Geometry::new(sim.config()),
        sim.node_info(),
        &frames,
        trace,
    );

    fonts();
    let started = std::time::Instant::now();
    {
        let mut gif = BitMapBackend::gif(&tmp, a.size, 10 * plan.delay_cs)
            .map_err(|e| anyhow!("cannot start the GIF {}: {e}", tmp.display()))?;
        let mut palette = palette();
        let mut buf = vec![0u8; 3 * a.size.0 as usize * a.size.1 as usize];
        let bar = Progress::new(frames.len() as u64);
        for (k, st) in frames.iter().enumerate() {
            {
                let root = BitMapBackend::with_buffer(&mut buf, a.size).into_drawing_area();
                film.draw(&root, st)
                    .map_err(|e| anyhow!("cannot draw frame {k}: {e}"))?;
            }
            palette.apply(&mut buf);
            gif.blit_bitmap((0, 0), a.size, &buf)
                .and_then(|()| gif.present())
                .map_err(|e| anyhow!("cannot write frame {k} into {}: {e}", tmp.display()))?;
            bar.set(k as u64 + 1);
        }
        bar.finish();
        // Dropping the backend writes the GIF's trailer.
    }
    let per_frame = started.elapsed().as_secs_f64() / frames.len() as f64;
    finish(&tmp, &a.out)?;
    partial.keep = true;
    let bytes = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    eprintln!(
        "flexcrank: {} frames of {}x{}, {} cs each, {:.0} ms a frame, {:.0} kB written to {}",
        frames.len(),
        a.size.0,
        a.size.1,
        plan.delay_cs,
        per_frame * 1e3,
        bytes as f64 / 1e3,
        a.out.display()
    );
    Ok(())
}

/// Checks that the encoder's trailer reached the file (plotters drops the
/// encoder silently), syncs it and renames it into place.
fn finish(tmp: &Path, dest: &Path) -> anyhow::Result<()> {
    let io = |what: &'static str, path: &Path| {
        let path = path.to_path_buf();
        move |source| FileError { what, path, source }
    };
    let bytes = std::fs::read(tmp).map_err(io("read back", tmp))?;
    // A GIF ends with its trailer byte 0x3B.
    if bytes.last() != Some(&0x3b) {
        return Err(anyhow!(
            "cannot finish {}: the GIF encoder did not write the trailer (disk full?)",
            tmp.display()
        ));
    }
    std::fs::File::open(tmp)
        .and_then(|f| f.sync_all())
        .map_err(io("flush", tmp))?;
    std::fs::rename(tmp, dest).map_err(io("rename into place", dest))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(duration: f64, fps: u32, start: f64, slow: f64) -> Args {
        Args {
            config: PathBuf::new(),
            duration,
            out: PathBuf::from("x.gif"),
            fps,
            scale: None,
            size: (800, 600),
            start,
            slow_motion: slow,
        }
    }

    /// Frames at the nearest step to start + k/(fps·slow), the window's
    /// ends, and the delay rounded to whole centiseconds.
    #[test]
    fn plan_samples_the_nearest_step() {
        let p = Plan::new(&args(0.2, 30, 0.1, 1.0), 1e-5).unwrap();
        assert_eq!(p.frames.len(), 6);
        // 0.1 + 1/30 = 0.13333… s: step 13333.
        assert_eq!(p.frames[..2], [10_000, 13_333]);
        assert_eq!(p.window, (10_000, 30_000));
        assert_eq!(p.delay_cs, 3);
        let p = Plan::new(&args(0.5, 25, 0.0, 4.0), 1e-5).unwrap();
        assert_eq!(p.frames.len(), 50);
        assert_eq!(p.frames[1], 1_000);
        assert_eq!(p.delay_cs, 4);
    }

    #[test]
    fn plan_refuses_what_it_cannot_film() {
        for (a, named) in [
            (args(0.05, 30, 0.0, 1.0), "whole number of frames"),
            (args(0.0, 25, 0.0, 1.0), "--duration"),
            (args(f64::NAN, 25, 0.0, 1.0), "--duration"),
            (args(1.0, 0, 0.0, 1.0), "--fps"),
            (args(1.0, 60, 0.0, 1.0), "--fps"),
            (args(1.0, 25, -1.0, 1.0), "--start"),
            (args(1.0, 25, 0.0, 0.0), "--slow-motion"),
            (args(0.01, 25, 0.0, 5e3), "closer than the solver step"),
            (args(1e3, 25, 0.0, 1.0), "at most 10000"),
        ] {
            let e = Plan::new(&a, 1e-5).unwrap_err().0;
            assert!(e.contains(named), "{e}");
        }
    }

    #[test]
    fn sizes_parse_within_bounds() {
        assert_eq!(parse_size("800x600"), Ok((800, 600)));
        assert_eq!(parse_size("1280×720"), Ok((1280, 720)));
        assert!(parse_size("800").unwrap_err().contains("WIDTHxHEIGHT"));
        assert!(parse_size("100x600").unwrap_err().contains("width 100"));
        assert!(parse_size("800xabc").unwrap_err().contains("height"));
    }
}
