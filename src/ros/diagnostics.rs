//! The /diagnostics message: one DiagnosticStatus for the simulation per
//! period of the tick loop, with its timing, the command counters, the
//! watchdog, and the recording.

use std::sync::atomic::Ordering;

use super::msgs::{DiagnosticArray, DiagnosticStatus, Header, KeyValue, Time};
use super::outputs::RefusedReport;
use super::recorder::RecordStatus;
use super::ticker::{Commands, Diag, Status};
use crate::model::TorqueSource;

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.into(),
        value: value.to_string(),
    }
}

/// The /diagnostics message of a period.
pub fn diagnostics(
    d: &Diag,
    c: &Commands,
    refused: &RefusedReport,
    hw: &str,
    source: TorqueSource,
    bag: Option<&RecordStatus>,
) -> DiagnosticArray {
    let bag_failure = bag.and_then(|b| b.failed.lock().ok().and_then(|f| f.clone()));
    let rtf = if d.wall > 0.0 { d.sim / d.wall } else { 0.0 };
    let rate = if d.wall > 0.0 {
        d.ticks as f64 / d.wall
    } else {
        0.0
    };
    let hil = source == TorqueSource::Command;
    let (level, message) = match d.status {
        _ if bag_failure.is_some() => (
            DiagnosticStatus::ERROR,
            format!(
                "recording stopped: {}",
                bag_failure.clone().unwrap_or_default()
            ),
        ),
        Status::Tripped => (DiagnosticStatus::ERROR, format!("tripped: {}", d.message)),
        Status::Paused => (DiagnosticStatus::OK, "paused".to_string()),
        Status::Running if d.watchdog && (hil || d.commanded) => (
            DiagnosticStatus::WARN,
            "watchdog: no torque command within command_timeout, command torque is 0".to_string(),
        ),
        Status::Running if !refused.period.is_empty() => (
            DiagnosticStatus::WARN,
            format!(
                "publishing stalled on {}: a subscriber has left node.ack_window of samples unacknowledged (a crashed peer, until its DDS lease ends), and those samples are lost for every reader",
                refused
                    .period
                    .iter()
                    .map(|(t, n)| format!("{t} ({n} lost)"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ),
        Status::Running if !d.fault_events.is_empty() || !d.faults_active.is_empty() => (
            DiagnosticStatus::WARN,
            if d.faults_active.is_empty() {
                format!("rig faults ended: {}", d.fault_events.join("; "))
            } else {
                format!("rig faults active: {}", d.faults_active.join(", "))
            },
        ),
        Status::Running if d.large_deflection => (
            DiagnosticStatus::WARN,
            "rod deflection beyond the small-strain range (1 % of the rod length)".to_string(),
        ),
        Status::Running => (DiagnosticStatus::OK, "running".to_string()),
    };
    let watchdog = if !source.uses_command() {
        "off (torque source law)"
    } else if d.watchdog && !d.commanded {
        "waiting for the first command"
    } else if d.watchdog {
        "tripped"
    } else {
        "ok"
    };
    let mut bag_values = Vec::new();
    if let Some(b) = bag {
        bag_values.push(kv("bag_recorded", b.queued.load(Ordering::Relaxed)));
        bag_values.push(kv("bag_dropped", b.dropped.load(Ordering::Relaxed)));
        bag_values.push(kv(
            "bag_status",
            bag_failure.as_deref().unwrap_or("recording"),
        ));
    }
    // The period's peak outer-fibre strain against its link's yield
    // strain (none in a period without ticks).
    let strength = d.strain_peak.map(|p| {
        let link = match p.link {
            crate::fem::mesh::Link::Crank => "crank",
            crate::fem::mesh::Link::Rod => "rod",
        };
        [
            kv("strain_peak_ue", format!("{:.1}", p.strain * 1e6)),
            kv("strain_peak_link", link),
            kv("yield_strain_ue", format!("{:.1}", p.yield_strain * 1e6)),
            kv("yield_margin", format!("{:.4}", p.margin())),
        ]
    });
    let strength = strength.into_iter().flatten();
    let faults = [
        kv(
            "rig_faults_active",
            if d.faults_active.is_empty() {
                "none".to_string()
            } else {
                d.faults_active.join(", ")
            },
        ),
        kv(
            "rig_fault_events",
            if d.fault_events.is_empty() {
                "none".to_string()
            } else {
                d.fault_events.join("; ")
            },
        ),
    ];
    DiagnosticArray {
        header: Header {
            stamp: Time::from_seconds(d.sim_time),
            frame_id: String::new(),
        },
        status: vec![DiagnosticStatus {
            level,
            name: format!("{hw}: simulation"),
            message,
            hardware_id: hw.to_string(),
            values: vec![
                kv("tick_rate_hz", format!("{rate:.2}")),
                kv("real_time_factor", format!("{rtf:.4}")),
                kv("tick_lateness_p50_us", format!("{:.1}", d.lateness_us.0)),
                kv("tick_lateness_p99_us", format!("{:.1}", d.lateness_us.1)),
                kv("tick_lateness_max_us", format!("{:.1}", d.lateness_us.2)),
                kv("overruns", d.overruns),
                kv(
                    "solver_time_per_tick_mean_us",
                    format!("{:.2}", d.solve_us.0),
                ),
                kv(
                    "solver_time_per_tick_max_us",
                    format!("{:.2}", d.solve_us.1),
                ),
                kv("commands_received", c.received.load(Ordering::Relaxed)),
                kv("commands_rejected", c.rejected.load(Ordering::Relaxed)),
                kv("commands_saturated", c.saturated.load(Ordering::Relaxed)),
                kv("commands_dropped", c.dropped.load(Ordering::Relaxed)),
                kv(
                    "joint_commands_received",
                    c.joint_received.load(Ordering::Relaxed),
                ),
                kv(
                    "joint_commands_refused",
                    c.joint_refused.load(Ordering::Relaxed),
                ),
                kv("commands_malformed", c.malformed.load(Ordering::Relaxed)),
                kv("outputs_dropped", d.dropped_outputs),
                kv("publications_refused", refused.total),
                kv(
                    "subscribers",
                    refused
                        .subscribers
                        .iter()
                        .map(|(t, n)| format!("{t} {n}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                ),
                kv("watchdog", watchdog),
                kv("sim_time_s", format!("{:.6}", d.sim_time)),
                kv("crank_speed_rad_s", format!("{:.4}", d.omega)),
                kv("mid_defl_m", format!("{:e}", d.mid_defl)),
                kv(
                    "small_strain",
                    if d.large_deflection { "exceeded" } else { "ok" },
                ),
            ]
            .into_iter()
            .chain(strength)
            .chain(faults)
            .chain(bag_values)
            .collect(),
        }],
    }
}
