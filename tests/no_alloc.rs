//! `Simulator::step` and the rig's ticks perform no heap allocation: a counting global
//! allocator (this test binary only) sees zero allocations across steps.
//! It counts on the test's own thread only: the test harness's other
//! threads may allocate at any time (reporting, timers).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use flexcrank::model::FormulationKind;
use flexcrank::rig::faults::RawFault;
use flexcrank::rig::{Channel, Fault, Kind, Rig, RigConfig};
use flexcrank::ros::params::{Params, HIL_YAML};
use flexcrank::{ModelConfig, Simulator, TorqueSource};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are counted.
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if COUNTED.with(|c| c.get()) {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// One test only in this binary, so no other test thread allocates meanwhile.
#[test]
fn step_does_not_allocate() {
    COUNTED.with(|c| c.set(true));
    for (n_rod, formulation) in [
        (2, FormulationKind::Ked),
        (32, FormulationKind::Ked),
        (2, FormulationKind::Coupled),
        (32, FormulationKind::Coupled),
    ] {
        let cfg = ModelConfig::paper_max_stiffness()
            .edited(|r| {
                r.mesh.n_rod = n_rod;
                r.torque.source = TorqueSource::LawPlusCommand;
                r.formulation = formulation;
                r.load.crank_viscous = 1e-3;
                r.load.slider_viscous = 0.1;
            })
            .unwrap();
        let mut sim = Simulator::new(&cfg).unwrap();
        sim.step(0.0).unwrap();
        let before = ALLOCS.load(Ordering::SeqCst);
        let mut acc = 0.0;
        for i in 0..10_000 {
            acc += sim.step(0.01 * (i % 7) as f64).unwrap().mid_defl;
        }
        // A tick's worth at once, and the error path, do not allocate either.
        assert!(sim.advance(100, 0.02).unwrap().mid_defl.is_finite());
        assert!(sim.step(f64::NAN).is_err());
        let after = ALLOCS.load(Ordering::SeqCst);
        assert!(acc.is_finite());
        assert_eq!(
            after - before,
            0,
            "{formulation:?}, n_rod = {n_rod}: {} allocations in 10 000 steps",
            after - before
        );
    }
    // The rig of config/hil.yaml (encoder, count velocity, motor, gauge)
    // with a scheduled fault starting and ending and one injected: its
    // ticks and readings allocate nothing either.
    let hil = Params::from_yaml(HIL_YAML, "flexcrank").unwrap();
    let mut raw = hil.rig.to_raw();
    raw.faults = vec![RawFault {
        at: 0.05,
        duration: Some(0.05),
        channel: Channel::Encoder,
        kind: Kind::Stuck,
        value: None,
    }];
    let rig_cfg = RigConfig::try_from(raw).unwrap();
    let mut sim = Simulator::new(&hil.model).unwrap();
    let mut rig = Rig::new(&rig_cfg, &sim, 1e-3);
    rig.inject(Fault::new("actuator", "derated", 0.0, Some(0.02), Some(0.5)).unwrap())
        .unwrap();
    let st = rig.advance(&mut sim, 100, 0.1).unwrap();
    rig.measure(st);
    let mut last_good = sim.state().clone();
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut events = 0;
    for i in 0..200 {
        let st = rig.advance(&mut sim, 100, 0.1 + 1e-3 * i as f64).unwrap();
        events += rig.events().len();
        // The tick loop's copy of the state it keeps as the last good one.
        last_good.clone_from(st);
        let m = rig.measure(st);
        assert!(m.encoder.is_some() && m.gauge.is_some());
    }
    assert_eq!(&last_good, sim.state());
    let after = ALLOCS.load(Ordering::SeqCst);
    assert_eq!(events, 3, "the derating's end, the fault's start and end");
    assert_eq!(
        after - before,
        0,
        "{} allocations in 200 rig ticks",
        after - before
    );
    // The counter does count: a Vec allocates.
    let before = ALLOCS.load(Ordering::SeqCst);
    let v = std::hint::black_box(vec![1u8; 100]);
    assert!(ALLOCS.load(Ordering::SeqCst) > before && v.len() == 100);
}
