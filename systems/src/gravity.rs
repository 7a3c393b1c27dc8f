//! Body force of gravity, the `g` of eqs. 2 and 3: `a += g` (m/s²).

use bevy_ecs::prelude::*;
use rayon::prelude::*;

use crate::parallel::SCAN_CHUNK;
use crate::particles::{FluidRole, ParticleBuffers};
use crate::real::Vector;

/// Gravitational acceleration (m/s²), `(0, −9.81)` in the channel frame.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct Gravity(pub Vector);

/// Adds `g` to the acceleration of every moving particle.
pub fn add_gravity(role: &[FluidRole], gravity: Vector, acceleration: &mut [Vector]) {
    acceleration
        .par_iter_mut()
        .with_min_len(SCAN_CHUNK)
        .zip(role.par_iter())
        .for_each(|(a, r)| {
            if *r == FluidRole::Fluid {
                *a += gravity;
            }
        });
}

/// System: gravity on the fluid.
pub fn apply_gravity(mut particles: ResMut<ParticleBuffers>, gravity: Res<Gravity>) {
    let p = &mut *particles;
    add_gravity(&p.role, gravity.0, &mut p.acceleration);
}
