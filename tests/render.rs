//! Pictures: a column-density projection is the kernel integral of the particles, so it
//! holds the mass in the frame; a slice through a uniform medium reads its density.

use lodestar::render::{render, RenderQuantity, View};
use lodestar::setup::{gravity::freefall, Lattice};
use lodestar::simulation::Simulation;
use lodestar::snapshot::IntegratorState;

#[test]
fn projection_holds_the_mass_and_a_slice_reads_the_density() {
    let (p, params) = freefall(4000, Lattice::Cubic, None, 1.0, 1.0).unwrap();
    let mut sim = Simulation::new(p, params, IntegratorState::START);
    sim.density().unwrap();
    let p = &sim.parts;
    let mass: f64 = p.mass.iter().sum();
    for pixels in [64, 200] {
        let img = render(
            p,
            &sim.params.eos,
            RenderQuantity::Density,
            View::Project { axis: 2 },
            [-1.5, 1.5, -1.5, 1.5],
            pixels,
            pixels,
        );
        let held = img.pixels.iter().sum::<f64>() * img.pixel_area();
        println!("{pixels}² pixels: column density integrates to {held:.6} of {mass:.6}");
        assert!((held / mass - 1.0).abs() < 0.01, "{held} vs {mass}");
    }
    // the centre of a slice through the sphere: the SPH density there
    let img = render(
        p,
        &sim.params.eos,
        RenderQuantity::Density,
        View::Slice {
            axis: 2,
            value: 0.0,
        },
        [-0.2, 0.2, -0.2, 0.2],
        16,
        16,
    );
    let centre: Vec<f64> = (0..p.len())
        .filter(|&i| (0..3).map(|d| p.pos[d][i].powi(2)).sum::<f64>() < 0.04)
        .map(|i| p.rho[i])
        .collect();
    let rho = centre.iter().sum::<f64>() / centre.len() as f64;
    let mean = img.pixels.iter().sum::<f64>() / img.pixels.len() as f64;
    println!("slice density {mean:.5}, particles {rho:.5}");
    assert!((mean / rho - 1.0).abs() < 0.02, "{mean} vs {rho}");
}
