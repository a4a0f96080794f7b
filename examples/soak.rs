//! The soak (#29), not in CI: the node on config/hil.yaml (its realistic
//! rig), recording, with a PI speed controller through DDS, for an hour;
//! then a `replay` of the whole bag. Run it inside a private network
//! namespace:
//!
//! ```text
//! cargo build --release --bins --examples
//! ../shared/tools/isolated-net target/release/examples/soak [MINUTES] [OUT_DIR]
//! ```
//!
//! MINUTES defaults to 60 and OUT_DIR to target/soak. The controller is a
//! ros2-client participant in this process: it answers every joint_states
//! (the encoder's speed) with a torque command, K_p = 0.1 N·m·s/rad and
//! K_i = 2 N·m/rad toward 20 rad/s: a crossover near 40 rad/s, far below
//! the rig's 50-Hz velocity filter and the rod's 238-Hz mode, so that the
//! DDS round trip on top of the rig's delay leaves it a wide margin.
//!
//! Every minute it writes a row of OUT_DIR/soak.csv: the node's RSS, the
//! largest and the median of the minute's /diagnostics tick-lateness p99s,
//! the overruns, the bag's size, the band of the measured speed, and the
//! publications the node's writers refused. At the end it stops the node
//! with SIGINT, replays the bag (exit 0: every joint_states and
//! strain_gauge reading reproduced bit for bit), prints the replay's wall
//! time and peak RSS, and draws OUT_DIR/soak.png.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use flexcrank::ros::msgs::{DiagnosticArray, Float64, JointState};
use flexcrank::ros::node::make_context;
use flexcrank::ros::peer;
use futures::StreamExt;
use plotters::prelude::*;

const DOMAIN: u16 = 91;
const SETPOINT: f64 = 20.0;
const KP: f64 = 0.1;
const KI: f64 = 2.0;

fn exe(name: &str) -> PathBuf {
    let me = std::env::current_exe().expect("own path");
    me.parent()
        .and_then(|p| p.parent())
        .expect("target/release")
        .join(name)
}

/// VmRSS of a process, kB.
fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// The bytes of the files in a directory.
fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

/// One minute of the soak.
#[derive(Debug, Clone, Copy)]
struct Minute {
    minute: usize,
    rss_kb: u64,
    p99_max_us: f64,
    p99_median_us: f64,
    overruns: f64,
    bag_mb: f64,
    speed_min: f64,
    speed_max: f64,
    refused: f64,
    errors: usize,
}

/// What the minute's reports and states give.
#[derive(Default)]
struct Window {
    p99: Vec<f64>,
    overruns: f64,
    refused: f64,
    errors: usize,
    speed: (f64, f64),
}

impl Window {
    fn new() -> Self {
        Window {
            speed: (f64::INFINITY, f64::NEG_INFINITY),
            ..Default::default()
        }
    }
}

/// Runs `flexcrank replay BAG` and returns its exit code, wall time and
/// peak RSS (kB, from the kernel's rusage of that child alone).
// The child is reaped by wait4, which std does not offer (it returns the
// child's own rusage).
#[allow(clippy::zombie_processes)]
fn replay(bag: &Path) -> (i32, f64, i64) {
    let t0 = Instant::now();
    let child = Command::new(exe("flexcrank"))
        .arg("replay")
        .arg(bag)
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start replay");
    let mut status = 0;
    // SAFETY: a zeroed rusage is valid; wait4 on our own child fills it.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: wait4 on our own child's pid, with valid pointers.
    unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    let code = if libc::WIFEXITED(status) {
        libc::WEXITSTATUS(status)
    } else {
        -1
    };
    (code, t0.elapsed().as_secs_f64(), usage.ru_maxrss)
}

fn start_node(bag: &Path, log: &Path) -> Child {
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hil.yaml");
    Command::new(exe("flexcrank"))
        .arg("node")
        .arg("--config")
        .arg(config)
        .arg("--record")
        .arg(bag)
        .arg("--overwrite")
        .env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("the node's log"))
        .spawn()
        .expect("start the node (build it first: cargo build --release)")
}

fn draw(rows: &[Minute], path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        dejavu::sans::regular(),
    )
    .map_err(|_| "font")?;
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(280);
    let n = rows.len().max(1) as f64;
    let rss_max = rows
        .iter()
        .map(|r| r.rss_kb as f64 / 1024.0)
        .fold(1.0, f64::max)
        * 1.2;
    let mut c = ChartBuilder::on(&top)
        .caption("node RSS", ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n, 0.0..rss_max)?;
    c.configure_mesh()
        .x_desc("minute")
        .y_desc("RSS, MiB")
        .draw()?;
    c.draw_series(LineSeries::new(
        rows.iter()
            .map(|r| (r.minute as f64, r.rss_kb as f64 / 1024.0)),
        &BLUE,
    ))?;
    let p_max = rows.iter().map(|r| r.p99_max_us).fold(1.0, f64::max) * 1.2;
    let mut c = ChartBuilder::on(&bottom)
        .caption(
            "tick lateness p99 per 1-s report: median and largest of each minute",
            ("sans-serif", 18),
        )
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n, 0.0..p_max)?;
    c.configure_mesh()
        .x_desc("minute")
        .y_desc("lateness, µs")
        .draw()?;
    c.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.minute as f64, r.p99_median_us)),
        &BLUE,
    ))?
    .label("median")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    c.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.minute as f64, r.p99_max_us)),
        &RED,
    ))?
    .label("largest")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    c.configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;
    root.present()?;
    Ok(())
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let mut args = std::env::args().skip(1);
    let minutes: usize = args.next().map_or(60, |m| m.parse().expect("MINUTES"));
    let out = PathBuf::from(args.next().unwrap_or_else(|| "target/soak".into()));
    std::fs::create_dir_all(&out).expect("OUT_DIR");
    let bag = out.join("bag");
    let log = out.join("node.log");
    let mut child = start_node(&bag, &log);

    let ctx = make_context(DOMAIN, false).expect("DDS context");
    let mut node = peer::node(&ctx, "soak_controller").expect("the controller's node");
    let tc = peer::topic(&node, "/torque_command", "std_msgs", "Float64").unwrap();
    let tj = peer::topic(&node, "/joint_states", "sensor_msgs", "JointState").unwrap();
    let td = peer::topic(&node, "/diagnostics", "diagnostic_msgs", "DiagnosticArray").unwrap();
    let cmd: ros2_client::Publisher<Float64> = node.create_publisher(&tc, None).unwrap();
    let js: ros2_client::Subscription<JointState> = node.create_subscription(&tj, None).unwrap();
    let diag: ros2_client::Subscription<DiagnosticArray> =
        node.create_subscription(&td, None).unwrap();
    let spinner = node.spinner().unwrap();
    tokio::spawn(async move {
        let _ = spinner.spin().await;
    });
    let wait = Duration::from_secs(20);
    if tokio::time::timeout(wait, cmd.wait_for_subscription(&node))
        .await
        .is_err()
        || tokio::time::timeout(wait, js.wait_for_publisher(&node))
            .await
            .is_err()
    {
        let _ = child.kill();
        eprintln!(
            "soak: the node was not discovered (its log: {})",
            log.display()
        );
        std::process::exit(1);
    }

    let states = js.async_stream();
    let reports = diag.async_stream();
    futures::pin_mut!(states, reports);
    let (mut integral, mut t_prev) = (0.0, None::<f64>);
    let mut rows = Vec::new();
    let mut window = Window::new();
    let t0 = Instant::now();
    let mut next_minute = t0 + Duration::from_secs(60);
    let mut overruns0 = 0.0;
    let mut refused0 = 0.0;
    eprintln!(
        "soak: {minutes} min, the node's pid {}, out {}",
        child.id(),
        out.display()
    );
    while rows.len() < minutes {
        tokio::select! {
            Some(Ok((m, _))) = states.next() => {
                let t = m.header.stamp.seconds();
                let w = m.velocity.first().copied().unwrap_or(f64::NAN);
                let e = SETPOINT - w;
                if let Some(tp) = t_prev {
                    integral += e * (t - tp);
                }
                t_prev = Some(t);
                let _ = cmd.publish(Float64 { data: KP * e + KI * integral });
                // The band after the first minute's step response.
                if !rows.is_empty() {
                    window.speed = (window.speed.0.min(w), window.speed.1.max(w));
                }
            }
            Some(Ok((d, _))) = reports.next() => {
                window.p99.push(flexcrank::ros::peer::diag_number(&d, "tick_lateness_p99_us"));
                window.overruns = flexcrank::ros::peer::diag_number(&d, "overruns");
                window.refused = flexcrank::ros::peer::diag_number(&d, "publications_refused");
                if d.status[0].level >= 2 {
                    window.errors += 1;
                    eprintln!("soak: /diagnostics ERROR: {}", d.status[0].message);
                }
            }
            () = tokio::time::sleep_until(next_minute.into()) => {
                next_minute += Duration::from_secs(60);
                let mut p = std::mem::take(&mut window.p99);
                p.retain(|v| v.is_finite());
                p.sort_by(f64::total_cmp);
                let row = Minute {
                    minute: rows.len() + 1,
                    rss_kb: rss_kb(child.id()),
                    p99_max_us: p.last().copied().unwrap_or(f64::NAN),
                    p99_median_us: if p.is_empty() { f64::NAN } else { p[p.len() / 2] },
                    overruns: window.overruns - overruns0,
                    bag_mb: dir_bytes(&bag) as f64 / 1e6,
                    speed_min: window.speed.0,
                    speed_max: window.speed.1,
                    refused: window.refused - refused0,
                    errors: window.errors,
                };
                overruns0 = window.overruns;
                refused0 = window.refused;
                eprintln!("soak: {row:?}");
                rows.push(row);
                window = Window { overruns: overruns0, refused: refused0, ..Window::new() };
            }
        }
    }
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = child.wait().expect("the node's exit");
    eprintln!("soak: the node exited: {status}");
    let bag_mb = dir_bytes(&bag) as f64 / 1e6;

    let mut csv = String::from(
        "minute,rss_kb,p99_max_us,p99_median_us,overruns,bag_mb,speed_min,speed_max,refused,errors\n",
    );
    for r in &rows {
        csv.push_str(&format!(
            "{},{},{:.1},{:.1},{},{:.1},{:.4},{:.4},{},{}\n",
            r.minute,
            r.rss_kb,
            r.p99_max_us,
            r.p99_median_us,
            r.overruns,
            r.bag_mb,
            r.speed_min,
            r.speed_max,
            r.refused,
            r.errors
        ));
    }
    std::fs::write(out.join("soak.csv"), csv).expect("soak.csv");
    if let Err(e) = draw(&rows, &out.join("soak.png")) {
        eprintln!("soak: the figure failed: {e}");
    }
    let (code, wall, peak) = replay(&bag);
    let first = rows.first().map_or(0, |r| r.rss_kb);
    let last = rows.last().map_or(0, |r| r.rss_kb);
    println!(
        "soak: {} min; node RSS {first} kB after the first minute, {last} kB at the end; \
         lateness p99 largest {:.1} µs, median of minutes {:.1} µs; overruns {}; \
         refused publications {}; ERROR reports {}; speed band after the first minute \
         {:.3}..{:.3} rad/s (setpoint {SETPOINT}); bag {bag_mb:.0} MB; \
         replay exit {code} in {wall:.0} s, peak RSS {peak} kB",
        rows.len(),
        rows.iter().map(|r| r.p99_max_us).fold(f64::NAN, f64::max),
        {
            let mut m: Vec<f64> = rows.iter().map(|r| r.p99_median_us).collect();
            m.sort_by(f64::total_cmp);
            m.get(m.len() / 2).copied().unwrap_or(f64::NAN)
        },
        rows.iter().map(|r| r.overruns).sum::<f64>(),
        rows.iter().map(|r| r.refused).sum::<f64>(),
        rows.iter().map(|r| r.errors).sum::<usize>(),
        rows.iter()
            .skip(1)
            .map(|r| r.speed_min)
            .fold(f64::NAN, f64::min),
        rows.iter()
            .skip(1)
            .map(|r| r.speed_max)
            .fold(f64::NAN, f64::max),
    );
    std::process::exit(if code == 0 && status.success() { 0 } else { 1 });
}
