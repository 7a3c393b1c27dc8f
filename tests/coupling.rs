//! Fluid–sand coupling (eqs. 16–21).
//!
//! Settling (scenes/settling.ron): one 5 mm grain released in still water reaches the
//! terminal velocity of the Schiller–Naumann drag, `(4/3) R g d = C_D(Re) v²` with
//! `Re = v d / ν` (the paper's buoyancy convention, `m = R ρ_w V`), within 5 %. The
//! grain's slip velocity `u_s − u_f` is measured (u_f by eq. 19 at the grain, time
//! averaged), since the water of a freshly started tank still sloshes at a few cm/s.
//! Without `drag` the grain falls freely.

mod common;

use common::{scene, with_threads};
use scour::prelude::*;
use scour_systems::coupling::LocalFluidSamples;
use scour_systems::dem::DemState;
use scour_systems::particles::ParticleBuffers;

const D: f64 = 0.005;
const NU: f64 = 1e-6;
const G: f64 = 9.81;

/// Terminal velocity (m/s) of the Schiller–Naumann balance, by bisection.
fn terminal_velocity(r: f64) -> f64 {
    let cd = |re: f64| {
        if re <= 1000.0 {
            24.0 / re * (1.0 + 0.15 * re.powf(0.687))
        } else {
            0.44
        }
    };
    let excess = |v: f64| 4.0 / 3.0 * r * G * D - cd(v * D / NU) * v * v;
    let (mut lo, mut hi) = (1e-6, 10.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if excess(mid) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// Mean vertical slip velocity (m/s, downward positive) of the grain over
/// `[from, to]` s, and its largest downward speed.
fn settle(r: f64, effects: &[&str], from: f64, to: f64) -> (f64, f64) {
    let mut source = scene("scenes/settling.ron");
    source
        .apply_overrides(&[format!("materials.sand.specific_gravity_in_water={r}")])
        .unwrap();
    source.scene.effects = effects.iter().map(|e| e.to_string()).collect();
    with_threads(2, || {
        let mut simulation = Simulation::new(source, &Registry::default()).unwrap();
        let dt = simulation.source().scene.numerics.time_step_s;
        let (mut sum, mut count, mut fastest) = (0.0, 0, 0.0f64);
        while simulation.time_s() < to {
            simulation.step();
            let world = simulation.world();
            let slot = world.resource::<DemState>().slot_of_grain[0] as usize;
            let grain = world.resource::<ParticleBuffers>().velocity[slot];
            let fluid = world
                .get_resource::<LocalFluidSamples>()
                .and_then(|s| s.0.first().map(|f| f.velocity));
            fastest = fastest.max(-grain.y);
            if simulation.time_s() >= from - 0.5 * dt {
                sum += -(grain.y - fluid.map_or(0.0, |u| u.y));
                count += 1;
            }
        }
        (sum / count as f64, fastest)
    })
}

const WITH_DRAG: [&str; 5] = [
    "gravity",
    "viscosity",
    "emps_pressure",
    "dem_contacts",
    "drag",
];

#[test]
fn grain_settles_at_the_schiller_naumann_terminal_velocity_for_r_0_25() {
    let expected = terminal_velocity(0.25);
    let (slip, _) = settle(0.25, &WITH_DRAG, 0.6, 1.4);
    println!(
        "R = 0.25: slip velocity {slip:.4} m/s, Schiller-Naumann terminal velocity {expected:.4} m/s"
    );
    assert!((slip / expected - 1.0).abs() < 0.05, "{slip} vs {expected}");
}

#[test]
fn grain_settles_at_the_schiller_naumann_terminal_velocity_for_r_1_65() {
    let expected = terminal_velocity(1.65);
    let (slip, _) = settle(1.65, &WITH_DRAG, 0.3, 0.55);
    println!(
        "R = 1.65: slip velocity {slip:.4} m/s, Schiller-Naumann terminal velocity {expected:.4} m/s"
    );
    assert!((slip / expected - 1.0).abs() < 0.05, "{slip} vs {expected}");
}

#[test]
fn without_drag_the_grain_falls_freely() {
    let (_, fastest) = settle(
        0.25,
        &["gravity", "viscosity", "emps_pressure", "dem_contacts"],
        0.1,
        0.2,
    );
    // Free fall for 0.2 s: g t = 1.96 m/s, ten times the terminal velocity.
    println!("without drag: {fastest:.3} m/s after 0.2 s");
    assert!(fastest > 5.0 * terminal_velocity(0.25));
}
