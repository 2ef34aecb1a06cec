//! Outflow diagnostics of a collapse snapshot (paper §5; tests.md P2, P3): which gas leaves
//! the protostar, how much, how fast, along which axis and how collimated, against the disc
//! normal, the rotation axis and the field.

use crate::params::Domain;
use crate::particles::Particles;
use crate::sinks::{cross, dot, sub, Separation};

/// What counts as outflow, and where the disc is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutflowOptions {
    /// gas moving away from the centre faster than this [code units] is outflow
    pub v_threshold: f64,
    /// the disc normal is the angular momentum of the gas within this radius [code units]
    pub disc_radius: f64,
    /// only gas within this distance of the centre counts (the cloud's surface, where the
    /// warm medium meets it, has flows of its own) [code units]
    pub max_radius: f64,
}

/// One snapshot's outflow, relative to the centre (the most massive sink, or the densest
/// gas before one forms), over the gas within the maximum radius. Angles are between axes, in degrees in [0, 90].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outflow {
    pub centre: [f64; 3],
    /// gas moving away from the centre faster than the threshold
    pub mass: f64,
    /// its radial momentum Σ m (v − v_c)·r̂
    pub momentum: f64,
    /// the largest radial speed of any gas
    pub v_max: f64,
    /// mass moving away from the disc plane faster than the threshold along its normal n
    /// (v_n x_n > 0 and |v_n| > v_threshold; tests.md P2's bipolar balance), on either side
    pub mass_above: f64,
    pub mass_below: f64,
    /// the largest speed along the disc normal, away from the plane, on either side
    pub v_above: f64,
    pub v_below: f64,
    /// the 99th percentile of |v − v_c| (tests.md P2: an explosion shows here)
    pub v_p99: f64,
    /// principal axis of the outflow directions: the eigenvector of the largest eigenvalue
    /// of the mass-weighted second-moment tensor of r̂ (zero when there is no outflow)
    pub axis: [f64; 3],
    /// rms angle of the outflow directions about that axis, atan sqrt((λ2 + λ3)/λ1)
    pub opening_angle: f64,
    /// the angular momentum direction of the gas within the disc radius
    pub disc_normal: [f64; 3],
    /// the direction of the total angular momentum of the gas (the rotation axis)
    pub rotation_axis: [f64; 3],
    /// the direction of the mass-weighted mean field within the disc radius
    pub field_axis: [f64; 3],
    pub angle_jet_disc: f64,
    pub angle_jet_rotation: f64,
    pub angle_jet_field: f64,
    pub angle_disc_field: f64,
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    if n > 0.0 {
        a.map(|c| c / n)
    } else {
        [0.0; 3]
    }
}

/// Angle between two axes (undirected), degrees in [0, 90]; 0 if either is zero.
pub fn axis_angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    dot(unit(a), unit(b)).abs().min(1.0).acos().to_degrees()
}

/// The eigenvalues (descending) and the leading eigenvector of a symmetric 3×3 matrix.
fn principal_axis(t: [[f64; 3]; 3]) -> ([f64; 3], [f64; 3]) {
    let m = faer::Mat::<f64>::from_fn(3, 3, |i, j| t[i][j]);
    match m.self_adjoint_eigen(faer::Side::Lower) {
        Ok(evd) => {
            // faer sorts the eigenvalues in nondecreasing order
            let s = evd.S().column_vector();
            let u = evd.U();
            ([s[2], s[1], s[0]], [u[(0, 2)], u[(1, 2)], u[(2, 2)]])
        }
        Err(_) => ([0.0; 3], [0.0; 3]),
    }
}

/// The centre of the analysis: the most massive sink, or the densest gas particle.
pub fn centre(p: &Particles) -> ([f64; 3], [f64; 3]) {
    let s = &p.sinks;
    if let Some(k) = (0..s.len()).max_by(|&a, &b| s.mass[a].total_cmp(&s.mass[b])) {
        return (s.position(k), [s.vel[0][k], s.vel[1][k], s.vel[2][k]]);
    }
    let i = (0..p.len())
        .max_by(|&a, &b| p.rho[a].total_cmp(&p.rho[b]))
        .unwrap_or(0);
    if p.is_empty() {
        return ([0.0; 3], [0.0; 3]);
    }
    (
        [p.pos[0][i], p.pos[1][i], p.pos[2][i]],
        [p.vel[0][i], p.vel[1][i], p.vel[2][i]],
    )
}

/// The outflow diagnostics of `p`, with positions relative to the centre taken to the
/// nearest periodic image where `domain` is periodic, as the hydrodynamics takes them.
pub fn outflow(p: &Particles, domain: &Domain, o: &OutflowOptions) -> Outflow {
    let (xc, vc) = centre(p);
    let sep = Separation::hydro(domain);
    let mut l_disc = [0.0; 3];
    let mut l_total = [0.0; 3];
    let mut b_disc = [0.0; 3];
    for i in 0..p.len() {
        let d = sep.of([p.pos[0][i], p.pos[1][i], p.pos[2][i]], xc);
        let v = sub([p.vel[0][i], p.vel[1][i], p.vel[2][i]], vc);
        let l = cross(d, v).map(|c| c * p.mass[i]);
        for k in 0..3 {
            l_total[k] += l[k];
        }
        if dot(d, d) < o.disc_radius * o.disc_radius {
            for k in 0..3 {
                l_disc[k] += l[k];
                if p.mhd {
                    b_disc[k] += p.mass[i] * p.bfield[k][i];
                }
            }
        }
    }
    let disc_normal = unit(l_disc);
    let mut f = Outflow {
        centre: xc,
        mass: 0.0,
        momentum: 0.0,
        v_max: 0.0,
        mass_above: 0.0,
        mass_below: 0.0,
        v_above: 0.0,
        v_below: 0.0,
        v_p99: 0.0,
        axis: [0.0; 3],
        opening_angle: 0.0,
        disc_normal,
        rotation_axis: unit(l_total),
        field_axis: unit(b_disc),
        angle_jet_disc: 0.0,
        angle_jet_rotation: 0.0,
        angle_jet_field: 0.0,
        angle_disc_field: axis_angle(disc_normal, unit(b_disc)),
    };
    let mut moment = [[0.0; 3]; 3];
    let mut speeds = Vec::with_capacity(p.len());
    for i in 0..p.len() {
        let d = sep.of([p.pos[0][i], p.pos[1][i], p.pos[2][i]], xc);
        let r = dot(d, d).sqrt();
        if r == 0.0 || r > o.max_radius {
            continue;
        }
        let rhat = d.map(|c| c / r);
        let v = sub([p.vel[0][i], p.vel[1][i], p.vel[2][i]], vc);
        let m = p.mass[i];
        speeds.push(dot(v, v).sqrt());
        let height = dot(d, disc_normal);
        let v_normal = dot(v, disc_normal);
        let away = v_normal * height > 0.0 && v_normal.abs() > o.v_threshold;
        if height >= 0.0 {
            f.v_above = f.v_above.max(v_normal);
            f.mass_above += if away { m } else { 0.0 };
        } else {
            f.v_below = f.v_below.max(-v_normal);
            f.mass_below += if away { m } else { 0.0 };
        }
        let v_rad = dot(v, rhat);
        f.v_max = f.v_max.max(v_rad);
        if v_rad <= o.v_threshold {
            continue;
        }
        f.mass += m;
        f.momentum += m * v_rad;
        for a in 0..3 {
            for b in 0..3 {
                moment[a][b] += m * rhat[a] * rhat[b];
            }
        }
    }
    if !speeds.is_empty() {
        let k = ((speeds.len() - 1) as f64 * 0.99).round() as usize;
        f.v_p99 = *speeds.select_nth_unstable_by(k, f64::total_cmp).1;
    }
    if f.mass > 0.0 {
        let (lambda, axis) = principal_axis(moment);
        f.axis = axis;
        f.opening_angle = ((lambda[1] + lambda[2]).max(0.0) / lambda[0])
            .sqrt()
            .atan()
            .to_degrees();
        f.angle_jet_disc = axis_angle(axis, f.disc_normal);
        f.angle_jet_rotation = axis_angle(axis, f.rotation_axis);
        f.angle_jet_field = axis_angle(axis, f.field_axis);
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPEN: Domain = Domain {
        periodic: false,
        min: [-10.0; 3],
        max: [10.0; 3],
    };

    const OPTIONS: OutflowOptions = OutflowOptions {
        v_threshold: 0.5,
        disc_radius: 1.0,
        max_radius: 10.0,
    };

    /// Gas on two cones of half-angle `alpha` about `axis`, moving outwards at speed 1,
    /// plus a disc rotating about ẑ with B along ẑ.
    fn bipolar(axis: [f64; 3], alpha_deg: f64) -> Particles {
        let mut p = Particles::default();
        let axis = unit(axis);
        // two vectors perpendicular to the axis
        let e1 = unit(cross(
            axis,
            if axis[0].abs() < 0.9 {
                [1.0, 0.0, 0.0]
            } else {
                [0.0, 1.0, 0.0]
            },
        ));
        let e2 = cross(axis, e1);
        let alpha = alpha_deg.to_radians();
        for side in [1.0, -1.0] {
            for k in 0..64 {
                let phi = 2.0 * std::f64::consts::PI * k as f64 / 64.0;
                let dir: [f64; 3] = std::array::from_fn(|c| {
                    side * axis[c] * alpha.cos()
                        + alpha.sin() * (phi.cos() * e1[c] + phi.sin() * e2[c])
                });
                let id = p.len() as u64;
                p.push(id, 1.0, dir.map(|c| 2.0 * c), dir, 0.0, 0.1);
            }
        }
        for k in 0..32 {
            let phi = 2.0 * std::f64::consts::PI * k as f64 / 32.0;
            let x = [0.5 * phi.cos(), 0.5 * phi.sin(), 0.0];
            let id = p.len() as u64;
            p.push(id, 1.0, x, [-phi.sin(), phi.cos(), 0.0], 0.0, 0.1);
        }
        p.enable_mhd();
        p.bfield[2].fill(1.0);
        p.sinks.push(0, 1.0, [0.0; 3], [0.0; 3], 0.1, 0.0, 0.0);
        p
    }

    #[test]
    fn finds_the_jet_axis_and_its_opening_angle() {
        let axis = [0.0, 0.34, 0.94];
        let p = bipolar(axis, 10.0);
        let f = outflow(&p, &OPEN, &OPTIONS);
        assert_eq!(f.mass, 128.0);
        assert!((f.momentum - 128.0).abs() < 1e-9);
        assert!((f.v_max - 1.0).abs() < 1e-12);
        // a ring at angle α: the rms angle is α exactly
        assert!((f.opening_angle - 10.0).abs() < 1e-6, "{}", f.opening_angle);
        assert!(axis_angle(f.axis, axis) < 1e-6);
        // both cones move away from the disc plane at |v_z| > 0.5
        assert_eq!((f.mass_above, f.mass_below), (64.0, 64.0));
        assert!((f.v_above - f.v_below).abs() < 1e-12 && f.v_above > 0.9);
        assert!((f.v_p99 - 1.0).abs() < 1e-12);
        // the disc rotates about ẑ, the field is ẑ; the jet is tilted by atan(0.34/0.94)
        let tilt = (0.34f64).atan2(0.94).to_degrees();
        assert!((f.angle_jet_disc - tilt).abs() < 1e-6);
        assert!((f.angle_jet_field - tilt).abs() < 1e-6);
        assert!(f.angle_disc_field < 1e-6);
    }

    /// The same gas with the sink in a corner of a periodic box, the cones and the disc
    /// split over its images, gives the same diagnostics.
    #[test]
    fn sees_through_the_periodic_boundary() {
        let axis = [0.0, 0.34, 0.94];
        let centred = outflow(&bipolar(axis, 10.0), &OPEN, &OPTIONS);
        let domain = Domain {
            periodic: true,
            min: [-3.0; 3],
            max: [3.0; 3],
        };
        let mut p = bipolar(axis, 10.0);
        let corner = |x: f64, d: usize| {
            let x = x + 2.9 - 0.3 * d as f64;
            if x >= 3.0 {
                x - 6.0
            } else {
                x
            }
        };
        for d in 0..3 {
            for x in p.pos[d].iter_mut() {
                *x = corner(*x, d);
            }
        }
        let sink = p.sinks.position(0);
        for d in 0..3 {
            p.sinks.pos[d][0] = corner(sink[d], d);
        }
        let wrapped = outflow(&p, &domain, &OPTIONS);
        assert!(p.pos[0].iter().any(|&x| x < 0.0) && p.pos[0].iter().any(|&x| x > 2.0));
        assert_eq!(wrapped.mass, centred.mass);
        assert_eq!((wrapped.mass_above, wrapped.mass_below), (64.0, 64.0));
        for (a, b) in [
            (wrapped.momentum, centred.momentum),
            (wrapped.opening_angle, centred.opening_angle),
            (wrapped.angle_jet_disc, centred.angle_jet_disc),
            (wrapped.angle_disc_field, centred.angle_disc_field),
        ] {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        assert!(axis_angle(wrapped.axis, centred.axis) < 1e-6);
        assert!(axis_angle(wrapped.disc_normal, centred.disc_normal) < 1e-6);
    }

    #[test]
    fn no_outflow_gives_zeros() {
        let mut p = bipolar([0.0, 0.0, 1.0], 30.0);
        for d in 0..3 {
            for v in p.vel[d].iter_mut().take(128) {
                *v = -*v;
            }
        }
        let f = outflow(&p, &OPEN, &OPTIONS);
        assert_eq!(f.mass, 0.0);
        assert_eq!(f.opening_angle, 0.0);
    }
}
