//! docs/hil.md's worked example: the PI speed controller of
//! tests/peers/pi_speed.py (K_p = 0.35 N·m·s/rad, K_i = 10 N·m/rad) on
//! config/hil.yaml's plant, its setpoint step from 0 to 5 rad/s at t = 0,
//! once on ideal instruments and once through each part of hil.yaml's rig
//! and through all of it. As in the node's lockstep, the command of tick
//! k + 1 is computed from the reading of tick k (one tick of delay the
//! controller always has).
//!
//! `hil_step [OUT_STEM]` prints each case's rise time, overshoot and the
//! true speed's band over the last 2 of 7 s, and with OUT_STEM writes OUT_STEM.png
//! (the true and the measured speed of the ideal and the full rig) and
//! OUT_STEM.csv (every case).

use std::fmt::Write as _;

use flexcrank::rig::{RawRig, Rig, RigConfig};
use flexcrank::ros::params::{Params, HIL_YAML};
use flexcrank::sim::Envelope;
use flexcrank::Simulator;
use plotters::prelude::*;

const SETPOINT: f64 = 5.0;
const KP: f64 = 0.35;
const KI: f64 = 10.0;
const TICKS: usize = 7000;

/// One case: (t, true speed, measured speed, torque) per tick, and what
/// stopped it early, if anything (the node's envelope: max_speed, and
/// hil.yaml's `validity: trip`).
fn run(params: &Params, rig: &RigConfig) -> (Vec<[f64; 4]>, Option<String>) {
    let mut sim = Simulator::new(&params.model).expect("hil.yaml starts");
    sim.set_envelope(Envelope {
        max_speed: params.node.max_speed,
        max_deflection: params.model.deflection_limit(),
    });
    let per_tick = params.node.steps_per_tick();
    let t = per_tick as f64 * sim.dt();
    let mut rig = Rig::new(rig, &sim, t);
    let (mut integral, mut command) = (0.0, 0.0);
    let mut out = Vec::with_capacity(TICKS);
    for _ in 0..TICKS {
        let st = match rig.advance(&mut sim, per_tick, command) {
            Ok(st) => st.clone(),
            Err(e) => return (out, Some(e.to_string())),
        };
        let m = *rig.measure(&st);
        let w = m.encoder.map_or(f64::NAN, |e| e.velocity);
        let e = SETPOINT - w;
        integral += e * t;
        command = (KP * e + KI * integral).clamp(-params.node.max_torque, params.node.max_torque);
        out.push([st.time, st.omega, w, st.torque]);
    }
    (out, None)
}

/// Rise time (s, to the first tick at the setpoint), overshoot (%), and
/// the true speed's band over the last 2 s (rad/s).
fn figures(r: &[[f64; 4]]) -> (f64, f64, (f64, f64)) {
    let rise = r
        .iter()
        .find(|x| x[1] >= SETPOINT)
        .map_or(f64::NAN, |x| x[0]);
    let peak = r.iter().map(|x| x[1]).fold(f64::MIN, f64::max);
    let end = r.last().map_or(0.0, |x| x[0]);
    let late = r.iter().filter(|x| x[0] > end - 2.0).map(|x| x[1]);
    let band = late.fold((f64::MAX, f64::MIN), |(a, b), w| (a.min(w), b.max(w)));
    (rise, 100.0 * (peak / SETPOINT - 1.0), band)
}

fn main() {
    let hil = Params::from_yaml(HIL_YAML, "flexcrank").expect("hil.yaml");
    let full = hil.rig.to_raw();
    let only = |edit: fn(&RawRig, &mut RawRig)| {
        let mut r = RawRig::default();
        edit(&full, &mut r);
        RigConfig::try_from(r).expect("a part of hil.yaml's rig")
    };
    let counts = |filter_hz: f64| {
        let mut r = RawRig::default();
        r.encoder.counts_per_rev = full.encoder.counts_per_rev;
        r.encoder.offset = full.encoder.offset;
        r.velocity = full.velocity;
        r.velocity_filter_hz = filter_hz;
        RigConfig::try_from(r).expect("a part of hil.yaml's rig")
    };
    let cases: Vec<(String, RigConfig)> = vec![
        ("ideal instruments".into(), RigConfig::default()),
        (
            "encoder counts, count velocity filtered at 200 Hz".into(),
            counts(200.0),
        ),
        (
            format!(
                "encoder counts, count velocity filtered at {} Hz",
                full.velocity_filter_hz
            ),
            counts(full.velocity_filter_hz),
        ),
        (
            "one tick of encoder delay alone".into(),
            only(|f, r| r.encoder.delay_ticks = f.encoder.delay_ticks),
        ),
        (
            "the motor alone: lag, limits, friction".into(),
            only(|f, r| r.actuator = f.actuator.clone()),
        ),
        ("hil.yaml's whole rig".into(), hil.rig.clone()),
    ];
    let mut table = String::from(
        "| instruments | rise | overshoot | true speed over the last 2 s |\n|---|---|---|---|\n",
    );
    let mut runs = Vec::new();
    for (name, rig) in &cases {
        let (r, stop) = run(&hil, rig);
        let (rise, over, (lo, hi)) = figures(&r);
        let last = match stop {
            Some(why) => format!("unstable: stopped at {why}"),
            None => format!("{lo:.2} … {hi:.2} rad/s"),
        };
        let _ = writeln!(
            table,
            "| {name} | {:.0} ms | {over:.0} % | {last} |",
            rise * 1e3
        );
        runs.push(r);
    }
    print!("{table}");
    let Some(stem) = std::env::args().nth(1) else {
        return;
    };
    // t, then each case's true speed, measured speed and shaft torque.
    let mut csv = String::from("t");
    for (name, _) in &cases {
        let key = name.replace(' ', "_").replace(['\'', ','], "");
        let _ = write!(csv, ",omega:{key},measured:{key},torque:{key}");
    }
    csv.push('\n');
    for i in 0..TICKS {
        let _ = write!(csv, "{}", runs[0][i][0]);
        for r in &runs {
            match r.get(i) {
                Some(x) => {
                    let _ = write!(csv, ",{},{},{}", x[1], x[2], x[3]);
                }
                None => csv.push_str(",,,"),
            }
        }
        csv.push('\n');
    }
    let (ideal, rig) = (&runs[0], &runs[runs.len() - 1]);
    std::fs::write(format!("{stem}.csv"), csv).expect("write the CSV");
    draw(&format!("{stem}.png"), ideal, rig).expect("draw the figure");
    eprintln!("wrote {stem}.png and {stem}.csv");
}

fn draw(
    path: &str,
    ideal: &[[f64; 4]],
    rig: &[[f64; 4]],
) -> Result<(), Box<dyn std::error::Error>> {
    plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        dejavu::sans::regular(),
    )
    .map_err(|_| "font")?;
    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "PI speed step to 5 rad/s on hil.yaml: ideal instruments against hil.yaml's rig",
            ("sans-serif", 24),
        )
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..0.25, -0.5..9.5)?;
    chart
        .configure_mesh()
        .x_desc("t, s")
        .y_desc("crank speed, rad/s")
        .label_style(("sans-serif", 18))
        .draw()?;
    let series = [
        (
            ideal,
            2,
            "measured = true, ideal instruments",
            RGBColor(0, 0, 0),
        ),
        (
            rig,
            2,
            "measured (encoder counts over 1 ms, filtered), rig",
            RGBColor(230, 120, 0),
        ),
        (rig, 1, "true, rig", RGBColor(0, 90, 200)),
    ];
    for (r, col, label, color) in series {
        chart
            .draw_series(LineSeries::new(
                r.iter().filter(|x| x[0] <= 0.25).map(|x| (x[0], x[col])),
                color.stroke_width(2),
            ))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 18))
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    root.present()?;
    Ok(())
}
