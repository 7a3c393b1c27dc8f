//! Validation of a scene: every field that can be wrong is found here, with its file,
//! line and field, before a particle is generated.

use super::*;

/// Checks every value that the engine needs, naming the offending field.
pub fn validate(source: &SceneSource) -> Result<(), SceneError> {
    let scene = &source.scene;
    let bad = |field: &str, message: String| Err(source.invalid(field, message));
    let positive = |field: &str, x: Real| -> Result<(), SceneError> {
        if x.is_finite() && x > 0.0 {
            Ok(())
        } else {
            Err(source.invalid(field, format!("must be a positive number, got {x}")))
        }
    };
    if scene.name.trim().is_empty() {
        return bad("name", "must not be empty".into());
    }
    let (lo, hi) = (vector(scene.domain.min_m), vector(scene.domain.max_m));
    if !(lo.is_finite() && hi.is_finite() && lo.x < hi.x && lo.y < hi.y) {
        return bad(
            "domain.max_m",
            format!("must lie above and right of domain.min_m {lo:?}, got {hi:?}"),
        );
    }
    let n = &scene.numerics;
    positive("numerics.particle_spacing_m", n.particle_spacing_m)?;
    positive("numerics.time_step_s", n.time_step_s)?;
    positive("numerics.sound_speed_m_s", n.sound_speed_m_s)?;
    positive("numerics.max_courant_number", n.max_courant_number)?;
    positive("numerics.max_diffusion_number", n.max_diffusion_number)?;
    positive(
        "numerics.max_particle_courant_number",
        n.max_particle_courant_number,
    )?;
    positive(
        "numerics.max_speed_over_sound_speed",
        n.max_speed_over_sound_speed,
    )?;
    positive(
        "materials.water.density_kg_m3",
        scene.materials.water.density_kg_m3,
    )?;
    positive("end_time_s", scene.end_time_s)?;
    positive("output.interval_s", scene.output.interval_s)?;
    if let Some(every) = scene.output.checkpoint_interval_s {
        let ratio = every / scene.output.interval_s;
        if !(every.is_finite() && ratio >= 1.0 - 1e-9 && (ratio - ratio.round()).abs() < 1e-6) {
            return bad(
                "output.checkpoint_interval_s",
                format!(
                    "must be a whole multiple of output.interval_s = {} s, got {every}",
                    scene.output.interval_s
                ),
            );
        }
    }
    let nu = scene.materials.water.kinematic_viscosity_m2_s;
    if !(nu.is_finite() && nu >= 0.0) {
        return bad(
            "materials.water.kinematic_viscosity_m2_s",
            format!("must be ≥ 0, got {nu}"),
        );
    }
    for (field, factor) in [
        (
            "numerics.number_density_radius_factor",
            n.number_density_radius_factor,
        ),
        ("numerics.gradient_radius_factor", n.gradient_radius_factor),
        (
            "numerics.laplacian_radius_factor",
            n.laplacian_radius_factor,
        ),
    ] {
        if !(factor.is_finite() && factor > 1.0 && factor <= 6.0) {
            return bad(
                field,
                format!("must lie in (1, 6] particle spacings, got {factor}"),
            );
        }
    }
    if n.wall_layers == 0 {
        return bad(
            "numerics.wall_layers",
            "at least one wall layer is needed".into(),
        );
    }
    if !(n.neighbor_skin_factor.is_finite() && (0.0..=2.0).contains(&n.neighbor_skin_factor)) {
        return bad(
            "numerics.neighbor_skin_factor",
            format!("must lie in [0, 2], got {}", n.neighbor_skin_factor),
        );
    }
    let extent = hi - lo;
    if n.particle_spacing_m * 2.0 > extent.min_element() {
        return bad(
            "numerics.particle_spacing_m",
            format!(
                "{} m is larger than half the domain ({} m × {} m): the domain would hold no lattice",
                n.particle_spacing_m, extent.x, extent.y
            ),
        );
    }
    let courant = courant_number(source);
    if courant > n.max_courant_number {
        return bad(
            "numerics.time_step_s",
            format!(
                "Courant number c·Δt/l0 = {courant:.3} exceeds max_courant_number = {}; \
                 use time_step_s ≤ {:.3e} s or a lower sound speed",
                n.max_courant_number,
                n.max_courant_number * n.particle_spacing_m / n.sound_speed_m_s
            ),
        );
    }
    let diffusion = diffusion_number(source);
    if diffusion > n.max_diffusion_number {
        return bad(
            "numerics.time_step_s",
            format!(
                "viscous diffusion number ν·Δt/l0² = {diffusion:.3} exceeds max_diffusion_number = {}",
                n.max_diffusion_number
            ),
        );
    }
    for (k, wall) in scene.walls.iter().enumerate() {
        let field = format!("walls.{k}.points");
        if wall.points.len() < 2 {
            return bad(
                &field,
                format!("wall `{}` needs at least two points", wall.name),
            );
        }
        for (s, pair) in wall.points.windows(2).enumerate() {
            let (a, b) = (vector(pair[0]), vector(pair[1]));
            if !(a.is_finite() && b.is_finite()) {
                return bad(
                    &field,
                    format!("wall `{}` has a non-finite point", wall.name),
                );
            }
            if (b - a).length() < 1e-12 {
                return bad(
                    &field,
                    format!("wall `{}`: segment {s} has zero length at {a:?}", wall.name),
                );
            }
        }
    }
    for (k, region) in scene.fluids.iter().enumerate() {
        let polygon: Vec<Vector> = region.polygon.iter().map(|&p| vector(p)).collect();
        let what = format!("fluid region `{}`", region.name);
        validate_polygon(source, &format!("fluids.{k}.polygon"), &what, &polygon)?;
        let jitter = region.position_jitter_factor;
        if !(0.0..0.5).contains(&jitter) {
            return bad(
                &format!("fluids.{k}.position_jitter_factor"),
                format!("must lie in [0, 0.5), got {jitter}"),
            );
        }
    }
    validate_sand(source)?;
    crate::periodic::validate(source)?;
    crate::channel_ends::validate(source)?;
    let mut names: Vec<&str> = Vec::new();
    for (k, probe) in scene.probes.iter().enumerate() {
        let name = probe.name();
        let field = format!("probes.{k}.name");
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return bad(
                &field,
                format!("probe name `{name}` must be non-empty letters, digits and _"),
            );
        }
        if STANDARD_COLUMNS.contains(&name) || names.contains(&name) {
            return bad(
                &field,
                format!("probe name `{name}` is already a metrics column"),
            );
        }
        names.push(name);
        if let Probe::Pressure { at, .. } = probe {
            let p = vector(*at);
            if !(p.is_finite() && p.x >= lo.x && p.y >= lo.y && p.x <= hi.x && p.y <= hi.y) {
                return bad(
                    &format!("probes.{k}.at"),
                    format!("probe `{name}` at {p:?} lies outside the domain"),
                );
            }
        }
        if matches!(probe, Probe::ReposeAngle { .. }) && scene.materials.sand.is_none() {
            return bad(
                &field,
                format!("probe `{name}` measures a pile of grains, and the scene has no sand"),
            );
        }
        // (With sand beds the count is known only once they are packed; a grain
        // beyond it reads NaN.)
        if let Probe::GrainSlip { grain, .. } = probe
            && scene.sand_beds.is_empty()
            && *grain >= scene.grains.len()
        {
            return bad(
                &format!("probes.{k}.grain"),
                format!(
                    "probe `{name}` follows grain {grain}, but the scene has {} grains",
                    scene.grains.len()
                ),
            );
        }
    }
    Ok(())
}

/// Refuses a scene whose regions, walls and neighbour grid would take more than
/// `numerics.max_particles` lattice points and cells at its spacing (bounding boxes of the
/// regions, wall layers along the polylines, grid cells over the domain), before any
/// is generated.
pub(super) fn check_particle_budget(source: &SceneSource) -> Result<(), SceneError> {
    let scene = &source.scene;
    let n = &scene.numerics;
    let l0 = n.particle_spacing_m;
    let box_area = |points: &[crate::scene::Point]| {
        let polygon: Vec<Vector> = points.iter().map(|&p| vector(p)).collect();
        let (lo, hi) = bounding_box(&polygon);
        ((hi.x - lo.x + l0) * (hi.y - lo.y + l0)).abs()
    };
    let fluid: f64 = scene
        .fluids
        .iter()
        .map(|f| box_area(&f.polygon))
        .sum::<f64>()
        / (l0 * l0);
    let grain = scene.materials.sand.as_ref().map_or(l0, |s| s.diameter_m);
    let sand: f64 = scene
        .sand_beds
        .iter()
        .map(|b| box_area(&b.polygon))
        .sum::<f64>()
        / (0.866 * grain * grain);
    let layers = (n.wall_layers + n.dummy_layers + 2) as f64;
    let walls: f64 = scene
        .all_walls()
        .iter()
        .flat_map(|w| w.points.windows(2))
        .map(|s| (vector(s[1]) - vector(s[0])).length() / l0 + layers)
        .sum::<f64>()
        * layers;
    // The neighbour grid covers the domain in cells of a fraction of the largest radius.
    let cell = n
        .number_density_radius_factor
        .max(n.gradient_radius_factor)
        .max(n.laplacian_radius_factor)
        * l0
        / scour_systems::neighbors::CELLS_PER_REACH as f64;
    let (lo, hi) = (vector(scene.domain.min_m), vector(scene.domain.max_m));
    let cells = ((hi.x - lo.x) / cell + 3.0) * ((hi.y - lo.y) / cell + 3.0);
    let total = fluid + sand + walls + cells;
    let limit = n.max_particles;
    if total.is_nan() || total > limit {
        return Err(source.invalid(
            "numerics.particle_spacing_m",
            format!(
                "at this spacing the regions, walls and neighbour-grid cells of the domain would take about {total:.3e} particles and cells, more than numerics.max_particles = {limit:.0e}: check the spacing, the grain diameter and the region and domain sizes"
            ),
        ));
    }
    Ok(())
}

/// Checks a region polygon: three or more finite points, non-zero area, no
/// self-intersection, inside the domain. `what` names it in messages.
fn validate_polygon(
    source: &SceneSource,
    field: &str,
    what: &str,
    polygon: &[Vector],
) -> Result<(), SceneError> {
    let domain = &source.scene.domain;
    let (lo, hi) = (vector(domain.min_m), vector(domain.max_m));
    // A periodic domain's regions may reach past its ends (a bed across the seam must,
    // by a grain's radius); one period of them is laid.
    let periodic = crate::periodic::period_of(&source.scene).is_some();
    let message = if polygon.len() < 3 {
        Some(format!("{what} needs at least three points"))
    } else if !polygon.iter().all(|p| p.is_finite()) {
        Some(format!("{what} has a non-finite point"))
    } else if polygon_area(polygon).abs() < 1e-12 {
        Some(format!("{what} has zero area"))
    } else if polygon_self_intersects(polygon) {
        Some(format!("{what} intersects itself"))
    } else {
        polygon
            .iter()
            .find(|p| (!periodic && (p.x < lo.x || p.x > hi.x)) || p.y < lo.y || p.y > hi.y)
            .map(|p| format!("{what} reaches outside the domain at {p:?}"))
    };
    message.map_or(Ok(()), |m| Err(source.invalid(field, m)))
}

/// Checks the sand material, the sand beds, the grains and the settling.
fn validate_sand(source: &SceneSource) -> Result<(), SceneError> {
    use crate::scene::ContactLaw;
    let scene = &source.scene;
    let bad = |field: &str, message: String| Err(source.invalid(field, message));
    let has_grains = !scene.sand_beds.is_empty() || !scene.grains.is_empty();
    let Some(sand) = &scene.materials.sand else {
        if has_grains {
            return bad(
                "materials.sand",
                "the scene has grains but no sand material".into(),
            );
        }
        return Ok(());
    };
    let positive = |field: &str, x: Real| -> Result<(), SceneError> {
        if x.is_finite() && x > 0.0 {
            Ok(())
        } else {
            Err(source.invalid(field, format!("must be a positive number, got {x}")))
        }
    };
    positive("materials.sand.diameter_m", sand.diameter_m)?;
    // The bed is a wall for the water on the particle lattice (eq. 8): grains far
    // from the spacing make no sense there (and a hexagonal sum over (re/d)² grains
    // would not end).
    let l0 = scene.numerics.particle_spacing_m;
    let ratio = sand.diameter_m / l0;
    if !(0.05..=20.0).contains(&ratio) {
        return bad(
            "materials.sand.diameter_m",
            format!(
                "a grain of {} m is {ratio:.3e} particle spacings; the coupling needs 0.05 to 20 spacings",
                sand.diameter_m
            ),
        );
    }
    match (sand.density_kg_m3, sand.specific_gravity_in_water) {
        (Some(density), None) => positive("materials.sand.density_kg_m3", density)?,
        (None, Some(r)) => positive("materials.sand.specific_gravity_in_water", r)?,
        _ => {
            return bad(
                "materials.sand.density_kg_m3",
                "give exactly one of density_kg_m3 and specific_gravity_in_water".into(),
            );
        }
    }
    let coupling = &scene.coupling;
    if !(coupling.lift_coefficient.is_finite() && coupling.lift_coefficient >= 0.0) {
        return bad(
            "coupling.lift_coefficient",
            format!("must be ≥ 0, got {}", coupling.lift_coefficient),
        );
    }
    if let crate::scene::Release::Displacement { fraction } = coupling.release
        && !(fraction.is_finite() && fraction > 0.0)
    {
        return bad(
            "coupling.release.fraction",
            format!("must be positive, got {fraction}"),
        );
    }
    if !(coupling.bed_forcing_filter_s.is_finite() && coupling.bed_forcing_filter_s >= 0.0) {
        return bad(
            "coupling.bed_forcing_filter_s",
            format!("must be ≥ 0, got {}", coupling.bed_forcing_filter_s),
        );
    }
    let smoothing = coupling.bed_forcing_smoothing_d;
    let laplacian_m =
        source.scene.numerics.laplacian_radius_factor * source.scene.numerics.particle_spacing_m;
    let diameter_m = source
        .scene
        .materials
        .sand
        .as_ref()
        .map_or(0.0, |s| s.diameter_m);
    if !(smoothing.is_finite()
        && smoothing >= 0.0
        && smoothing * diameter_m <= laplacian_m * (1.0 + 1e-12))
    {
        return bad(
            "coupling.bed_forcing_smoothing_d",
            format!(
                "must lie in [0, {:.3}] grain diameters (up to the Laplacian radius, {laplacian_m:.4} m, which the neighbour lists cover), got {smoothing}",
                if diameter_m > 0.0 {
                    laplacian_m / diameter_m
                } else {
                    0.0
                }
            ),
        );
    }
    if coupling.bed_forcing_exposure_weighted && smoothing == 0.0 {
        return bad(
            "coupling.bed_forcing_exposure_weighted",
            "weights the spreading of the forcing, and `coupling.bed_forcing_smoothing_d` is 0 (no spreading): give it a radius".into(),
        );
    }
    if !(coupling.fluid_velocity_radius_factor > 1.0
        && coupling.fluid_velocity_radius_factor <= 6.0)
    {
        return bad(
            "coupling.fluid_velocity_radius_factor",
            format!(
                "must lie in (1, 6] particle spacings, got {}",
                coupling.fluid_velocity_radius_factor
            ),
        );
    }
    if !(sand.friction_coefficient.is_finite() && sand.friction_coefficient >= 0.0) {
        return bad(
            "materials.sand.friction_coefficient",
            format!("must be ≥ 0, got {}", sand.friction_coefficient),
        );
    }
    if sand.steps_per_contact < 20 {
        return bad(
            "materials.sand.steps_per_contact",
            format!(
                "a contact needs at least 20 DEM steps, got {}",
                sand.steps_per_contact
            ),
        );
    }
    let restitution = |e: Real| -> Result<(), SceneError> {
        if e.is_finite() && e > 0.0 && e <= 1.0 {
            Ok(())
        } else {
            Err(source.invalid(
                "materials.sand.contact.restitution_coefficient",
                format!("must lie in (0, 1], got {e}"),
            ))
        }
    };
    let poisson = |nu: Real| -> Result<(), SceneError> {
        if nu.is_finite() && nu > -1.0 && nu < 0.5 {
            Ok(())
        } else {
            Err(source.invalid(
                "materials.sand.contact.poisson_ratio",
                format!("must lie in (-1, 0.5), got {nu}"),
            ))
        }
    };
    match &sand.contact {
        ContactLaw::Restitution {
            restitution_coefficient,
            contact_duration_s,
            poisson_ratio,
        } => {
            restitution(*restitution_coefficient)?;
            positive(
                "materials.sand.contact.contact_duration_s",
                *contact_duration_s,
            )?;
            poisson(*poisson_ratio)?;
        }
        ContactLaw::Stiffness {
            restitution_coefficient,
            normal_stiffness_n_m,
            poisson_ratio,
        } => {
            restitution(*restitution_coefficient)?;
            positive(
                "materials.sand.contact.normal_stiffness_n_m",
                *normal_stiffness_n_m,
            )?;
            poisson(*poisson_ratio)?;
        }
        ContactLaw::Direct {
            normal_stiffness_n_m,
            tangential_stiffness_n_m,
            normal_damping_n_s_m,
            tangential_damping_n_s_m,
        } => {
            positive(
                "materials.sand.contact.normal_stiffness_n_m",
                *normal_stiffness_n_m,
            )?;
            for (field, x) in [
                (
                    "materials.sand.contact.tangential_stiffness_n_m",
                    *tangential_stiffness_n_m,
                ),
                (
                    "materials.sand.contact.normal_damping_n_s_m",
                    *normal_damping_n_s_m,
                ),
                (
                    "materials.sand.contact.tangential_damping_n_s_m",
                    *tangential_damping_n_s_m,
                ),
            ] {
                if !(x.is_finite() && x >= 0.0) {
                    return bad(field, format!("must be ≥ 0, got {x}"));
                }
            }
        }
    }
    let (lo, hi) = (vector(scene.domain.min_m), vector(scene.domain.max_m));
    for (k, bed) in scene.sand_beds.iter().enumerate() {
        let polygon: Vec<Vector> = bed.polygon.iter().map(|&p| vector(p)).collect();
        let what = format!("sand bed `{}`", bed.name);
        validate_polygon(source, &format!("sand_beds.{k}.polygon"), &what, &polygon)?;
        if let Packing::Random {
            attempts_per_grain, ..
        } = bed.packing
            && !(1..=MAX_ATTEMPTS_PER_GRAIN).contains(&attempts_per_grain)
        {
            return bad(
                &format!("sand_beds.{k}.packing.attempts_per_grain"),
                format!(
                    "must lie in 1..={MAX_ATTEMPTS_PER_GRAIN} (candidates per grain of the hexagonal packing), got {attempts_per_grain}"
                ),
            );
        }
    }
    // A periodic domain has no ends: what lies past one lies inside the other.
    let periodic = crate::periodic::period_of(scene).is_some();
    for (k, grain) in scene.grains.iter().enumerate() {
        let p = vector(grain.at);
        let inside_x = periodic || (p.x >= lo.x && p.x <= hi.x);
        if !(p.is_finite() && inside_x && p.y >= lo.y && p.y <= hi.y) {
            return bad(
                &format!("grains.{k}.at"),
                format!("grain at {p:?} lies outside the domain"),
            );
        }
    }
    if let Some(settling) = &scene.settling {
        positive("settling.max_time_s", settling.max_time_s)?;
        positive("settling.rest_speed_m_s", settling.rest_speed_m_s)?;
    }
    Ok(())
}
