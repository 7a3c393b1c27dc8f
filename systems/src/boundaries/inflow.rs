//! Inflow boundary: water enters at a given unit-width discharge `q` (m²/s) and depth
//! `h` (m), emitted column by column.
//!
//! A column holds `n = round(h / l0)` particles on the lattice rows above the inlet's
//! bottom and enters at `u = q / (n l0)`, so that the discrete discharge is exactly
//! `q`. Particles in a buffer strip `[x_in, x_in + L_b)` move at `(u, 0)`, which keeps
//! the inlet steady whatever happens downstream; a new column is emitted each time
//! the last one has travelled `l0`.

use bevy_ecs::prelude::*;
use rayon::prelude::*;

use crate::boundaries::ParticleIds;
use crate::clock::StepClock;
use crate::components::{ParticleBundle, Phase, Velocity};
use crate::parallel::SCAN_CHUNK;
use crate::particles::ParticleBuffers;
use crate::real::{Real, Vector};

/// The inlet and its state.
#[derive(Resource, Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Inflow {
    /// Inlet abscissa `x_in` (m): columns are emitted here.
    pub x: Real,
    /// Heights (m) of the particles of a column.
    pub rows: Vec<Real>,
    /// Inflow velocity `u = q / (n l0)` (m/s).
    pub velocity: Real,
    /// Length of the prescribed-velocity strip (m).
    pub buffer_length: Real,
    /// Particle spacing `l0` (m).
    pub spacing: Real,
    /// Distance (m) the last emitted column has travelled.
    pub travelled: Real,
    /// Particles emitted so far.
    pub emitted_total: u64,
}

impl Inflow {
    /// An inlet at `x` with the channel bottom at `bottom` (m), depth `depth` (m) and
    /// unit discharge `discharge` (m²/s), on a lattice of spacing `spacing` (m).
    pub fn new(
        x: Real,
        bottom: Real,
        depth: Real,
        discharge: Real,
        spacing: Real,
        buffer_length: Real,
    ) -> Self {
        let rows_count = (depth / spacing).round().max(1.0) as usize;
        Self {
            x,
            rows: (0..rows_count)
                .map(|k| bottom + (k as Real + 0.5) * spacing)
                .collect(),
            velocity: discharge / (rows_count as Real * spacing),
            buffer_length,
            spacing,
            // The first column enters after one spacing of travel, behind the
            // initial water.
            travelled: 0.0,
            emitted_total: 0,
        }
    }
}

/// Sets the velocity of the fluid in the buffer strip to `(u, 0)`.
pub fn drive_buffer(particles: &mut ParticleBuffers, inflow: &Inflow) {
    let (x0, x1) = (inflow.x, inflow.x + inflow.buffer_length);
    let driven = Vector::new(inflow.velocity, 0.0);
    let p = &mut *particles;
    // Every slot at every step, a compare or two each: in parallel (serial, 1 % of
    // weir Case 2's step).
    p.velocity
        .par_iter_mut()
        .with_min_len(SCAN_CHUNK)
        .zip(p.position.par_iter())
        .zip(p.phase.par_iter())
        .for_each(|((velocity, position), &phase)| {
            if phase == Phase::Fluid && position.x >= x0 && position.x < x1 {
                *velocity = driven;
            }
        });
}

/// System, integrate stage: drives the buffer strip and emits the columns that are due.
pub fn feed_inflow(
    mut particles: ResMut<ParticleBuffers>,
    mut inflow: ResMut<Inflow>,
    mut ids: ResMut<ParticleIds>,
    clock: Res<StepClock>,
) {
    drive_buffer(&mut particles, &inflow);
    let inflow = &mut *inflow;
    inflow.travelled += inflow.velocity * clock.dt_s;
    while inflow.travelled >= inflow.spacing {
        inflow.travelled -= inflow.spacing;
        let x = inflow.x + inflow.travelled;
        let first = ids.take(inflow.rows.len() as u32);
        let velocity = Velocity(Vector::new(inflow.velocity, 0.0));
        for (k, &y) in inflow.rows.iter().enumerate() {
            particles.spawn_at_step_end(ParticleBundle {
                velocity,
                ..ParticleBundle::at_rest(first + k as u32, Phase::Fluid, Vector::new(x, y))
            });
        }
        inflow.emitted_total += inflow.rows.len() as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discrete_discharge_is_exact() {
        let inflow = Inflow::new(0.0, 0.02, 0.025, 0.012, 0.005, 0.02);
        assert_eq!(inflow.rows.len(), 5);
        assert!((inflow.velocity * inflow.rows.len() as Real * 0.005 - 0.012).abs() < 1e-15);
        assert!((inflow.rows[0] - 0.0225).abs() < 1e-15);
    }
}
