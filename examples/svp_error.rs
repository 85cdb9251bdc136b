//! The single-viewpoint (SVP) approximation of the flat port, measured against the exact
//! model (`cargo run --release --example svp_error`): the optimal lens-to-glass distance d0
//! against the field of view, then the SVP's 3-D and reprojection error against depth and
//! image position for the simulator's pipeline-a camera. Prints markdown tables.
use uwsld::calib::FlatPort;
use uwsld::camera::port::{
    fit_svp_pinhole, optimal_d0, optimal_d0_for_image, refraction_offset, svp_error,
    svp_worst_error, PortSpec, SpreadCriterion, SvpConfig,
};
use uwsld::camera::{CameraModel, PinholeBrown};
use uwsld::sim::ScenarioConfig;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spec = PortSpec {
        glass_thickness_m: 5e-3,
        n_glass: 1.458,
        n_water: 1.333,
    };
    let ls = SvpConfig::default();
    let range = SvpConfig {
        criterion: SpreadCriterion::Range,
        ..ls
    };

    println!("## Optimal d0 against the half field of view (5 mm quartz, n_g 1.458, n_w 1.333)\n");
    println!("| air half-FOV | d0 least squares (mm) | Δd spread (µm, min..max) | d0 range (mm) | Δd spread (µm) |");
    println!("|---|---|---|---|---|");
    for deg in [
        1.0, 10.0, 20.0, 27.5, 30.0, 35.0, 40.0, 45.0, 50.0, 60.0, 70.0,
    ] {
        let a = optimal_d0(&spec, f64::to_radians(deg), &ls)?;
        let b = optimal_d0(&spec, f64::to_radians(deg), &range)?;
        println!(
            "| {deg}° | {:.4} | {:.2} ({:.1}..{:.1}) | {:.4} | {:.2} |",
            a.d0_m * 1e3,
            (a.delta_d_max_m - a.delta_d_min_m) * 1e6,
            a.delta_d_min_m * 1e6,
            a.delta_d_max_m * 1e6,
            b.d0_m * 1e3,
            (b.delta_d_max_m - b.delta_d_min_m) * 1e6,
        );
    }
    for (name, cfg) in [("least squares", ls), ("range", range)] {
        // d0 falls monotonically with the field: bisect for the paper's 0.545 mm.
        let (mut lo, mut hi) = (1f64.to_radians(), 80f64.to_radians());
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if optimal_d0(&spec, mid, &cfg)?.d0_m > 0.545e-3 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        println!(
            "\nd0 = 0.545 mm needs an air half-FOV of {:.2}° ({name}).",
            (0.5 * (lo + hi)).to_degrees()
        );
    }

    let cfg = ScenarioConfig::pipeline_a();
    let sim = uwsld::sim::camera_model(&cfg);
    let lens = PinholeBrown {
        fx: sim.k.fx,
        fy: sim.k.fy,
        cx: sim.k.cx,
        cy: sim.k.cy,
        skew: sim.k.skew,
        k1: sim.dist.k1,
        k2: sim.dist.k2,
        p1: sim.dist.p1,
        p2: sim.dist.p2,
        k3: sim.dist.k3,
    };
    let img = optimal_d0_for_image(&spec, &lens, sim.width, sim.height, &ls)?;
    println!(
        "\nSimulator camera ({}×{}, fx {:.0}): largest air angle {:.2}°, optimal d0 over its pixels {:.4} mm \
         (least squares), Δd {:.1}..{:.1} µm.",
        sim.width,
        sim.height,
        lens.fx,
        img.max_air_angle_rad.to_degrees(),
        img.d0_m * 1e3,
        img.delta_d_min_m * 1e6,
        img.delta_d_max_m * 1e6
    );

    // The spread the simulator's own d0 (the paper's 0.545 mm) leaves over the same pixels.
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in (0..sim.height).step_by(8).chain([sim.height - 1]) {
        for u in (0..sim.width).step_by(8).chain([sim.width - 1]) {
            let alpha = lens.pixel_to_normalized(u as f64, v as f64).norm().atan();
            let dd = refraction_offset(&spec, sim.port.d0, alpha)?.delta_d_m;
            lo = lo.min(dd);
            hi = hi.max(dd);
        }
    }
    println!(
        "At the simulator's d0 = {:.3} mm the same pixels see Δd {:.1}..{:.1} µm.",
        sim.port.d0 * 1e3,
        lo * 1e6,
        hi * 1e6
    );

    let exact = CameraModel {
        lens,
        port: Some(FlatPort {
            normal: sim.port.normal.into(),
            d0_m: sim.port.d0,
            glass_thickness_m: sim.port.thickness,
            n_glass: sim.port.n_glass,
            n_water: sim.port.n_water,
        }),
        width: sim.width,
        height: sim.height,
    };
    let reference = 0.25;
    let depths = [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.75, 1.0];
    // Image positions along the diagonal from the principal point to the top-left corner.
    let fractions = [0.0, 0.25, 0.5, 0.75, 1.0];
    for (terms, what) in [
        (0usize, "effective focal length only"),
        (3, "effective focal length + 3 radial terms"),
    ] {
        let svp = fit_svp_pinhole(&exact, reference, terms, 8)?;
        println!(
            "\n## SVP at the camera centre, {what}, fitted at depth {reference} m (coefficients {:?})\n",
            svp.radial.iter().map(|c| format!("{c:.6}")).collect::<Vec<_>>()
        );
        println!("3-D error at the true depth (mm) | reprojection error (px), by position along the half-diagonal:\n");
        print!("| depth (m) |");
        for f in fractions {
            print!(" {f} |");
        }
        println!(" worst over the image |");
        println!("|---|{}---|", "---|".repeat(fractions.len()));
        for z in depths {
            print!("| {z} |");
            for f in fractions {
                let (u, v) = (lens.cx * (1.0 - f), lens.cy * (1.0 - f));
                match svp_error(&exact, &svp, u, v, z) {
                    Some(e) => print!(" {:.4} \\| {:.3} |", e.error_3d_m * 1e3, e.reprojection_px),
                    None => print!(" — |"),
                }
            }
            let w = svp_worst_error(&exact, &svp, z, 8);
            println!(" {:.4} \\| {:.3} |", w.error_3d_m * 1e3, w.reprojection_px);
        }
    }
    Ok(())
}
