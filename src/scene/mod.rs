//! Scenes: what to simulate, in RON.
//!
//! A scene describes the geometry (walls as polylines, fluid regions as polygons), the
//! materials, the numerical parameters (each with its unit in its name), the outputs,
//! the probes and the `effects` to simulate. The reference of every field is
//! `scenes/README.md`. Loading is strict: unknown fields, wrong types and values that
//! cannot be simulated are errors that name the file, the line and the field path.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use scour_systems::real::{Real, Vector};

/// A point or vector in a scene file: `(x, y)` in metres (or m/s, m/s²).
pub type Point = (Real, Real);

/// Converts a scene point to a vector.
pub fn vector(p: Point) -> Vector {
    Vector::new(p.0, p.1)
}

/// A whole scene.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name of the scene, used in outputs.
    pub name: String,
    /// Free text for the reader.
    #[serde(default)]
    pub description: String,
    /// Region in which particles live.
    pub domain: Domain,
    /// Material properties.
    #[serde(default)]
    pub materials: Materials,
    /// Numerical parameters.
    pub numerics: Numerics,
    /// Gravitational acceleration (m/s²).
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: Point,
    /// Walls: polylines with the solid on their right-hand side.
    #[serde(default)]
    pub walls: Vec<Wall>,
    /// Regions filled with water at the start.
    #[serde(default)]
    pub fluids: Vec<FluidRegion>,
    /// Regions filled with a hexagonal packing of bed-bound sand grains.
    #[serde(default)]
    pub sand_beds: Vec<SandBed>,
    /// Single grains placed one by one.
    #[serde(default)]
    pub grains: Vec<Grain>,
    /// Optional settling of the sand (gravity and DEM only) before the run starts.
    #[serde(default)]
    pub settling: Option<Settling>,
    /// Simulated time at which the run ends (s).
    pub end_time_s: Real,
    /// What is written, how often.
    pub output: Output,
    /// Point measurements written as metrics columns.
    #[serde(default)]
    pub probes: Vec<Probe>,
    /// The effects to simulate; only their systems are scheduled.
    pub effects: Vec<String>,
    /// Constants of the fluid forces on the sand (effects `drag`, `lift`).
    #[serde(default)]
    pub coupling: Coupling,
    /// The inlet (effect `inflow`).
    #[serde(default)]
    pub inflow: Option<InflowBoundary>,
    /// The free outfall (effect `outflow`).
    #[serde(default)]
    pub outflow: Option<OutflowBoundary>,
    /// A tail gate upstream of the outfall (effect `tailgate`).
    #[serde(default)]
    pub tailgate: Option<Tailgate>,
    /// Parameters of the effects that declare a section (see
    /// [`crate::plugin::Plugin::parameters`]), keyed by effect name, e.g.
    /// `parameters: {"redeposition": (dwell_time_s: 0.05)}`. Each section is checked
    /// against its plug-in's type when the scene is validated.
    #[serde(default)]
    pub parameters: BTreeMap<String, ron::Value>,
}

impl Scene {
    /// The walls that the engine lays: the scene's own, then the tail gate's block
    /// ([`gate::gate_wall`]).
    pub fn all_walls(&self) -> Vec<Wall> {
        let mut walls = self.walls.clone();
        walls.extend(gate::gate_wall(self));
        walls
    }

    /// [`Self::all_walls`] as polylines.
    pub fn wall_polylines(&self) -> Vec<Vec<Vector>> {
        self.all_walls()
            .iter()
            .map(|w| w.points.iter().map(|&p| vector(p)).collect())
            .collect()
    }
}

/// An inlet that emits water at a unit-width discharge.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct InflowBoundary {
    /// Inlet abscissa (m): columns of particles are emitted here.
    pub x_m: Real,
    /// Channel bottom at the inlet (m): the lowest row sits half a spacing above.
    pub bottom_m: Real,
    /// Inflow depth (m), rounded to whole particle rows; left out (or `None`), the
    /// critical depth of the discharge, `h_c = (q²/g)^{1/3}` with `g = |gravity|`
    /// ([`InflowBoundary::depth`]), so that a study varies `q` with one override.
    #[serde(default)]
    pub depth_m: Option<Real>,
    /// Unit-width discharge `q` (m²/s); the velocity is `q / depth` at the rounded
    /// depth, so the discrete discharge is exactly `q`.
    pub unit_discharge_m2_s: Real,
    /// Length of the strip behind the inlet where the velocity is prescribed, in
    /// particle spacings.
    #[serde(default = "default_buffer")]
    pub buffer_length_factor: Real,
}

fn default_buffer() -> Real {
    4.0
}

impl InflowBoundary {
    /// The inflow depth (m) before rounding to rows: `depth_m`, or the critical depth
    /// of `q` under gravity `g` (m/s²).
    pub fn depth(&self, g: Real) -> Real {
        self.depth_m
            .unwrap_or_else(|| critical_depth(self.unit_discharge_m2_s, g))
    }
}

/// Critical depth (m) of a unit-width discharge `q` (m²/s) under gravity `g` (m/s²):
/// `h_c = (q²/g)^{1/3}`, where the Froude number `q / √(g h³)` is 1.
pub fn critical_depth(q: Real, g: Real) -> Real {
    (q * q / g).cbrt()
}

/// A sharp-crested tail gate (effect `tailgate`), as the experiment's flume has: a
/// plate across the channel whose crest sets the downstream water level, with the
/// free outfall behind it. It is laid as a wall block from the floor up to the crest,
/// `(wall_layers + dummy_layers) l0` thick ([`Scene::all_walls`]).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Tailgate {
    /// Abscissa of the gate's upstream face (m): downstream of every sand bed, and
    /// upstream of the outfall by the gate's thickness and a spacing.
    pub x_m: Real,
    /// Height of the crest above the floor at `x_m` (the highest wall line there) (m).
    pub crest_height_m: Real,
    /// Where `tailwater_depth_m` is measured (m); left out, halfway between the
    /// downstream end of the sand and the gate.
    #[serde(default)]
    pub probe_x_m: Option<Real>,
    /// Whether the run starts with still water behind the gate up to its crest (the
    /// flume filled to the tail gate before the flow starts), from the gate upstream
    /// as far as the bed lies below the crest ([`crate::channel_ends::pool_extent`]).
    /// Without it the tailwater builds up from the inflow, which takes seconds.
    #[serde(default)]
    pub pool: bool,
}

/// A free outfall.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OutflowBoundary {
    /// Particles downstream of this abscissa (m) leave; so do particles outside the
    /// domain anywhere.
    pub x_m: Real,
}

/// Constants of the fluid–sand coupling.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Coupling {
    /// Lift coefficient `C_L` of eq. 18.
    #[serde(default = "default_lift_coefficient")]
    pub lift_coefficient: Real,
    /// Radius of the fluid-velocity average of eqs. 19–20, in particle spacings.
    #[serde(default = "default_re_small")]
    pub fluid_velocity_radius_factor: Real,
    /// Effect `bed_release`: when a bed-bound grain leaves the bed.
    #[serde(default)]
    pub release: Release,
    /// The drag on bed-bound grains: `Paper` (default; eqs. 16–21 on every grain) or
    /// `WallReaction` (the reaction of their wall forces on the water along the bed,
    /// which adds up to the bed shear).
    #[serde(default)]
    pub bed_forcing: scour_systems::coupling::BedForcing,
    /// Time constant (s) of the filter on the `WallReaction` forcing: the per-step
    /// reaction carries the pressure's acoustic noise.
    #[serde(default = "default_bed_forcing_filter")]
    pub bed_forcing_filter_s: Real,
    /// Radius, in grain diameters, over which the `WallReaction` forcing is spread
    /// among the bed-bound grains, conserving its sum (0, the default: each grain keeps
    /// its own reaction). At most the Laplacian radius.
    #[serde(default)]
    pub bed_forcing_smoothing_d: Real,
    /// Whether that spreading shares the forcing in proportion to each grain's
    /// exposure to the water (its water number density, eq. 5) rather than evenly
    /// among the bed-bound grains, buried ones included (false, the default).
    #[serde(default)]
    pub bed_forcing_exposure_weighted: bool,
}

fn default_bed_forcing_filter() -> Real {
    0.02
}

/// Criterion of effect `bed_release`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub enum Release {
    /// The grain touches neither a bed-bound grain nor a wall any more (default).
    #[default]
    ContactLoss,
    /// The grain has moved more than `fraction` of its diameter from its rest position.
    Displacement {
        /// Fraction of the diameter.
        fraction: Real,
    },
}

fn default_lift_coefficient() -> Real {
    0.2
}

impl Default for Coupling {
    fn default() -> Self {
        Self {
            lift_coefficient: default_lift_coefficient(),
            fluid_velocity_radius_factor: default_re_small(),
            release: Release::default(),
            bed_forcing: Default::default(),
            bed_forcing_filter_s: default_bed_forcing_filter(),
            bed_forcing_smoothing_d: 0.0,
            bed_forcing_exposure_weighted: false,
        }
    }
}

fn default_gravity() -> Point {
    (0.0, -9.81)
}

/// The simulated region.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Lower-left corner (m).
    pub min_m: Point,
    /// Upper-right corner (m).
    pub max_m: Point,
    /// A corner of the particle lattice (m): particles sit at
    /// `origin + l0 (i + ½, j + ½)`. Put it on the walls so that they lie half a
    /// spacing from the particles on both sides.
    #[serde(default)]
    pub lattice_origin_m: Point,
}

/// Material properties.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Materials {
    /// The fluid.
    #[serde(default)]
    pub water: Water,
    /// The sand grains (needed when the scene has grains or sand beds).
    #[serde(default)]
    pub sand: Option<Sand>,
}

/// Sand grains: spheres of one diameter.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Sand {
    /// Grain diameter `d` (m).
    pub diameter_m: Real,
    /// Grain density (kg/m³), as the model sees it (eq. 3: `m = ρ π d³/6`). Give
    /// either this or `specific_gravity_in_water`.
    #[serde(default)]
    pub density_kg_m3: Option<Real>,
    /// The paper's convention for buoyancy (`F_P` of eq. 3): the grain density is its
    /// specific gravity in water, `ρ_s = R ρ_w`, so that `m g` is the submerged weight
    /// (the paper: `R = 0.25` for 5 mm grains, scaled from sand's 1.65 by 0.76/5).
    #[serde(default)]
    pub specific_gravity_in_water: Option<Real>,
    /// Coulomb friction coefficient `μ` of eq. 14, grain–grain and grain–wall.
    pub friction_coefficient: Real,
    /// Spring and dashpot constants.
    pub contact: ContactLaw,
    /// DEM steps per contact duration, at least 20: sets the DEM sub-steps per step.
    #[serde(default = "default_steps_per_contact")]
    pub steps_per_contact: u32,
}

fn default_steps_per_contact() -> u32 {
    20
}

/// How the constants of eqs. 13–14 are given.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub enum ContactLaw {
    /// From a nominal restitution coefficient and the contact duration of two grains.
    Restitution {
        /// Nominal restitution coefficient `e` (0, 1].
        restitution_coefficient: Real,
        /// Duration of a grain–grain contact, first touch to zero force (s).
        contact_duration_s: Real,
        /// Poisson's ratio `ν`: `k_s = k_n / (2 (1 + ν))`.
        poisson_ratio: Real,
    },
    /// From a nominal restitution coefficient and the normal stiffness.
    Stiffness {
        /// Nominal restitution coefficient `e` (0, 1].
        restitution_coefficient: Real,
        /// Normal stiffness `k_n` (N/m).
        normal_stiffness_n_m: Real,
        /// Poisson's ratio `ν`.
        poisson_ratio: Real,
    },
    /// All four constants, for grain–grain and grain–wall contacts alike.
    Direct {
        /// `k_n` (N/m).
        normal_stiffness_n_m: Real,
        /// `k_s` (N/m).
        tangential_stiffness_n_m: Real,
        /// `η_n` (N·s/m).
        normal_damping_n_s_m: Real,
        /// `η_s` (N·s/m).
        tangential_damping_n_s_m: Real,
    },
}

/// A region filled with bed-bound grains.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SandBed {
    /// Name, for messages.
    pub name: String,
    /// Closed polygon (m); grains whose whole disc lies inside are kept.
    pub polygon: Vec<Point>,
    /// How the grains are placed (default `Hexagonal`).
    #[serde(default)]
    pub packing: Packing,
}

/// How a sand bed's grains are placed.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub enum Packing {
    /// Hexagonal close packing, rows `d √3/2` apart (solid fraction 0.91 in 2D): a
    /// settled bed.
    #[default]
    Hexagonal,
    /// Random sequential addition: uniformly random centres, each kept if it overlaps
    /// no grain placed before, until `attempts_per_grain` candidates per grain of the
    /// hexagonal packing have been tried (a loose, disordered heap, solid fraction
    /// about 0.5 in 2D). The same `seed` gives the same grains.
    Random {
        /// Seed of the deterministic generator.
        seed: u64,
        /// Candidates tried per grain of the hexagonal packing of the same polygon.
        attempts_per_grain: u32,
    },
}

/// One grain.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Grain {
    /// Centre (m).
    pub at: Point,
    /// Velocity (m/s).
    #[serde(default)]
    pub velocity_m_s: Point,
    /// Angular velocity, counter-clockwise (rad/s).
    #[serde(default)]
    pub angular_velocity_rad_s: Real,
    /// Whether it starts as part of the bed.
    #[serde(default)]
    pub bed_bound: bool,
}

/// Settling of the sand before the run: gravity and DEM only, until the grains are
/// at rest or the time is up.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Settling {
    /// Longest settling (s of simulated settling time).
    pub max_time_s: Real,
    /// The bed is at rest when no grain moves faster (m/s).
    pub rest_speed_m_s: Real,
}

/// Water.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Water {
    /// Rest density `ρ0` (kg/m³).
    #[serde(default = "default_density")]
    pub density_kg_m3: Real,
    /// Kinematic viscosity `ν` (m²/s).
    #[serde(default = "default_viscosity")]
    pub kinematic_viscosity_m2_s: Real,
}

fn default_density() -> Real {
    1000.0
}
fn default_viscosity() -> Real {
    1.0e-6
}

impl Default for Water {
    fn default() -> Self {
        Self {
            density_kg_m3: default_density(),
            kinematic_viscosity_m2_s: default_viscosity(),
        }
    }
}

/// Numerical parameters.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Numerics {
    /// Particle spacing `l0` (m).
    pub particle_spacing_m: Real,
    /// Time step `Δt` (s).
    pub time_step_s: Real,
    /// Numerical sound speed `c` of eq. 9 (m/s).
    pub sound_speed_m_s: Real,
    /// Effective radius of the number density, in units of `l0`.
    #[serde(default = "default_re_small")]
    pub number_density_radius_factor: Real,
    /// Effective radius of the pressure gradient, in units of `l0`.
    #[serde(default = "default_re_small")]
    pub gradient_radius_factor: Real,
    /// Effective radius of the Laplacian (viscosity), in units of `l0`.
    #[serde(default = "default_re_large")]
    pub laplacian_radius_factor: Real,
    /// Upper bound of the Courant number `c Δt / l0`.
    #[serde(default = "default_courant")]
    pub max_courant_number: Real,
    /// Upper bound of the viscous diffusion number `ν Δt / l0²`.
    #[serde(default = "default_diffusion")]
    pub max_diffusion_number: Real,
    /// Layers of pressure-carrying wall particles.
    #[serde(default = "default_wall_layers")]
    pub wall_layers: u32,
    /// Layers of dummy particles behind them.
    #[serde(default = "default_dummy_layers")]
    pub dummy_layers: u32,
    /// Largest neighbour-grid skin, in units of `l0`, which the grid's cells fit: each
    /// build chooses a skin up to it from the particles' speed (from rest, a sixth of
    /// it), and the grid is rebuilt once a particle has moved half of that.
    #[serde(default = "default_skin")]
    pub neighbor_skin_factor: Real,
    /// Whether each grid build also records every particle's Verlet lists (the
    /// neighbours within the largest radius plus the skin, and within the density
    /// and gradient radius plus the skin), which particle queries then read instead
    /// of scanning cells: about twice as fast a pair pass, for about 4 bytes per
    /// listed neighbour (some 230 bytes per particle). Results are the same either
    /// way.
    #[serde(default = "default_neighbor_lists")]
    pub neighbor_lists: bool,
    /// Effect `stability_monitor`: the run stops when a particle's Courant number
    /// `|u| Δt / l0` exceeds this.
    #[serde(default = "default_particle_courant")]
    pub max_particle_courant_number: Real,
    /// Effect `stability_monitor`: the run stops when a particle moves faster than this
    /// fraction of the sound speed.
    #[serde(default = "default_runaway")]
    pub max_speed_over_sound_speed: Real,
    /// Effect `stability_monitor`: the run stops when a water particle or a grain
    /// centre lies deeper than this many `l0` behind a wall line.
    #[serde(default = "default_wall_penetration")]
    pub max_wall_penetration_factor: Real,
    /// Effect `stability_monitor`: the run stops when two particles seen by the water
    /// come closer than this many `l0`.
    #[serde(default = "default_pair_distance")]
    pub min_pair_distance_factor: Real,
    /// Most particles and neighbour-grid cells the scene may take: a spacing typo
    /// (`5e-5` for `5e-3`) is refused before it exhausts the memory (default 2e7,
    /// about 9 GB).
    #[serde(default = "default_max_particles")]
    pub max_particles: Real,
}

impl Numerics {
    /// Depth (m) of the wall and dummy layers behind a wall line: the band the walls'
    /// particles fill, and the thinnest a wall block can be.
    pub fn wall_band_m(&self) -> Real {
        (self.wall_layers + self.dummy_layers) as Real * self.particle_spacing_m
    }
}

fn default_max_particles() -> Real {
    2.0e7
}

fn default_wall_penetration() -> Real {
    0.5
}
fn default_pair_distance() -> Real {
    0.05
}

fn default_particle_courant() -> Real {
    0.5
}
fn default_runaway() -> Real {
    1.0
}

fn default_re_small() -> Real {
    2.1
}
fn default_re_large() -> Real {
    3.1
}
fn default_courant() -> Real {
    0.2
}
fn default_diffusion() -> Real {
    0.2
}
fn default_wall_layers() -> u32 {
    2
}
fn default_dummy_layers() -> u32 {
    2
}
fn default_skin() -> Real {
    0.3
}

fn default_neighbor_lists() -> bool {
    true
}

/// A wall: a polyline with the solid on its right-hand side.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    /// Name, for messages.
    pub name: String,
    /// Vertices (m), at least two.
    pub points: Vec<Point>,
}

/// A region filled with water at the start.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FluidRegion {
    /// Name, for messages.
    pub name: String,
    /// Closed polygon (m), at least three vertices.
    pub polygon: Vec<Point>,
    /// Initial velocity (m/s).
    #[serde(default)]
    pub velocity_m_s: Point,
    /// Random displacement of each lattice point, up to this fraction of `l0` in x
    /// and in y (0 to 0.5; default 0): a disordered start. The same scene gives the
    /// same displacements.
    #[serde(default)]
    pub position_jitter_factor: Real,
}

/// Output settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Simulated time between two rows of `metrics.csv` (s).
    pub interval_s: Real,
    /// Settings of `recording.mcap` (effect `recorder`).
    #[serde(default)]
    pub recording: Recording,
    /// Simulated time between two checkpoints (`DIR/checkpoint.bin`, for
    /// `scour resume DIR`), a multiple of `interval_s`; none by default (a run still
    /// writes one when interrupted by Ctrl-C).
    #[serde(default)]
    pub checkpoint_interval_s: Option<Real>,
}

/// Settings of the MCAP recording.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Recording {
    /// Simulated time between two `/particles` frames (s), a multiple of
    /// `output.interval_s` (`/metrics` follows every metrics row).
    #[serde(default = "default_particles_interval")]
    pub particles_interval_s: Real,
}

fn default_particles_interval() -> Real {
    0.05
}

impl Default for Recording {
    fn default() -> Self {
        Self {
            particles_interval_s: default_particles_interval(),
        }
    }
}

/// A point measurement, written as a `metrics.csv` column named by `name`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub enum Probe {
    /// Fluid pressure (Pa) at a point, averaged over the fluid particles within the
    /// number-density radius with the smooth weight of eq. 20.
    Pressure {
        /// Column name.
        name: String,
        /// Where (m).
        at: Point,
    },
    /// Largest x (m) of the connected water body (the largest cluster of fluid
    /// particles linked closer than 1.5 `l0`), ignoring lone droplets.
    SurgeFront {
        /// Column name.
        name: String,
    },
    /// Downward slip velocity (m/s) of a grain, `−(u_s − u_f)·ŷ`, with `u_f` the water
    /// velocity at the grain (eq. 19; zero without the `drag` effect's samples).
    GrainSlip {
        /// Column name.
        name: String,
        /// The grain, by index in particle-id order (0: the first grain).
        grain: usize,
    },
    /// Angle of repose (degrees) of the grains present, as a pile: the mean of its two
    /// flanks' least-squares slopes, fitted to the surface grains between 20 % and
    /// 80 % of the pile's height ([`scour_systems::repose`]); NaN while there is no
    /// pile (lower than two diameters, or flanks of fewer than three points).
    ReposeAngle {
        /// Column name.
        name: String,
    },
}

impl Probe {
    /// The column name.
    pub fn name(&self) -> &str {
        match self {
            Probe::Pressure { name, .. }
            | Probe::SurgeFront { name }
            | Probe::GrainSlip { name, .. }
            | Probe::ReposeAngle { name } => name,
        }
    }
}

pub mod gate;
mod source;

pub use source::{SceneSource, locate_field};
