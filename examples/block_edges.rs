//! Development look at the block's edges in single frames: renders a block scenario's frame
//! (noise-free expected image, or with `--noisy` the frame as the log holds it), extracts the
//! stripe, triangulates it with the TRUE calibration and pose, and prints, per tier top, the
//! extreme across-track samples against the true edges (v = ±30 mm) and the image columns
//! around them (peak, background, centre), so lost or displaced edge columns show.
//!
//! `cargo run --release --example block_edges -- SCENARIO W H FPS SEED FRAME [FRAME...]
//! [--noisy] [--columns]`
use nalgebra::{Point3, Vector3};
use uwsld::camera::CameraModel;
use uwsld::log::GrayFrame;
use uwsld::scan::{extract_stripe, triangulate, StripeConfig};
use uwsld::sim::{self, SimOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let noisy = args.iter().any(|a| a == "--noisy");
    let columns = args.iter().any(|a| a == "--columns");
    let compact = args.iter().any(|a| a == "--compact");
    let pos: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    if pos.len() < 6 {
        return Err(
            "usage: block_edges SCENARIO W H FPS SEED FRAME... [--noisy] [--columns]".into(),
        );
    }
    let opts = SimOptions {
        width: Some(pos[1].parse()?),
        height: Some(pos[2].parse()?),
        fps: Some(pos[3].parse()?),
        ..SimOptions::named(pos[0], pos[4].parse()?)
    };
    let plan = sim::plan(&opts)?;
    let block = plan.spec.block.clone().ok_or("not a block scenario")?;
    let calib = sim::true_calibration(&plan);
    let camera = CameraModel::from_calib(&calib.camera);
    let laser = calib.laser.clone().ok_or("no laser")?;
    let t_bc = sim::render::t_base_camera(&plan.cfg);
    let renderer = sim::render::Renderer::new(&plan.cfg, plan.cam.clone(), &plan.scene);
    let fps = plan.cfg.camera.fps;
    for f in &pos[5..] {
        let i: usize = f.parse()?;
        let t = plan.t_first + i as f64 / fps;
        let pose = plan.traj.pose(t);
        let phi = plan.servo.angle(t);
        let pixels: Vec<f32> = if noisy {
            renderer
                .render_at(&pose, phi, plan.seed, i as u64)
                .into_iter()
                .map(f32::from)
                .collect()
        } else {
            renderer.render_radiance_at(&pose, phi, None)
        };
        let frame = GrayFrame {
            stamp_ns: 0,
            width: camera.width,
            height: camera.height,
            pixels,
            saturation: 255.0,
        };
        for a in args.iter().filter_map(|a| a.strip_prefix("--dump=")) {
            let c: usize = a.parse()?;
            let w = camera.width as usize;
            let col: Vec<String> = (0..camera.height as usize)
                .map(|r| format!("{r}:{:.0}", frame.pixels[r * w + c]))
                .collect();
            println!("column {c}: {}", col.join(" "));
        }
        let (stripe, rejects) = extract_stripe(&frame, &StripeConfig::default());
        let plane = laser.plane_at(phi - laser.angle_offset_rad);
        let pts = triangulate(&camera, &plane, &stripe, 5.0);
        let t_wc = pose * t_bc;
        // Stripe points and triangulated points correspond one to one (no ray misses here).
        let local: Vec<(f64, Vector3<f64>)> = stripe
            .iter()
            .zip(&pts)
            .map(|(s, p)| {
                let w: Point3<f64> = t_wc * p.p;
                (s.u, block.to_block(&w) * 1e3)
            })
            .collect();
        if !compact {
            println!(
                "frame {i} t {t:.3} s φ {:.3}°: {} stripe points ({} triangulated), rejects {:?}",
                phi.to_degrees(),
                stripe.len(),
                pts.len(),
                rejects
            );
        }
        if args.iter().any(|a| a == "--walls") {
            // Points between the levels (on the tiers' vertical faces), |v| < 25 mm.
            let walls: Vec<&(f64, Vector3<f64>)> = local
                .iter()
                .filter(|(_, b)| {
                    b.y.abs() < 25.0
                        && block
                            .tiers
                            .iter()
                            .all(|t| (b.z - t.top_m * 1e3).abs() > 1.0)
                        && b.z.abs() > 1.0
                })
                .collect();
            if !walls.is_empty() {
                let n = walls.len() as f64;
                let mu = walls.iter().map(|p| p.1.x).sum::<f64>() / n;
                let mz = walls.iter().map(|p| p.1.z).sum::<f64>() / n;
                println!("{i} walls: {} pts, mean u {mu:.3} z {mz:.2}", walls.len());
            }
        }
        for (k, tier) in block.tiers.iter().enumerate() {
            let top = tier.top_m * 1e3;
            let on: Vec<&(f64, Vector3<f64>)> = local
                .iter()
                .filter(|(_, b)| (b.z - top).abs() < 1.0)
                .collect();
            // Where the true sheet centre meets this top on the block's centreline.
            let n_w = t_wc.rotation * Vector3::new(plane[0], plane[1], plane[2]);
            let d_w = plane[3] - n_w.dot(&t_wc.translation.vector);
            let p0 = block.to_sim(&Vector3::new(0.0, 0.0, tier.top_m));
            let p1 = block.to_sim(&Vector3::new(1.0, 0.0, tier.top_m));
            let s0 = n_w.dot(&p0.coords) + d_w;
            let s1 = n_w.dot(&p1.coords) + d_w;
            let u_nominal = -s0 / (s1 - s0) * 1e3;
            if compact {
                let centre: Vec<&&(f64, Vector3<f64>)> =
                    on.iter().filter(|p| p.1.y.abs() < 25.0).collect();
                let mut us: Vec<f64> = centre.iter().map(|p| p.1.x).collect();
                us.sort_by(f64::total_cmp);
                let peak = centre
                    .iter()
                    .filter_map(|p| stripe.iter().find(|s| s.u == p.0).map(|s| s.peak as f64))
                    .sum::<f64>()
                    / centre.len().max(1) as f64;
                let z = centre.iter().map(|p| p.1.z).sum::<f64>() / centre.len().max(1) as f64;
                if !us.is_empty()
                    || (u_nominal > tier.u[0] * 1e3 - 2.0 && u_nominal < tier.u[1] * 1e3 + 2.0)
                {
                    println!(
                        "{i} tier {} nominal u {u_nominal:.3} n {} median u {} z {z:.3} peak {peak:.1}",
                        k + 1,
                        us.len(),
                        us.get(us.len() / 2).map_or("-".into(), |u| format!("{u:.3} ({:+.3})", u - u_nominal))
                    );
                }
                continue;
            }
            if on.len() < 2 {
                println!("  tier {}: {} points", k + 1, on.len());
                continue;
            }
            let lo = on.iter().min_by(|a, b| a.1.y.total_cmp(&b.1.y)).ok_or("")?;
            let hi = on.iter().max_by(|a, b| a.1.y.total_cmp(&b.1.y)).ok_or("")?;
            let mut vs: Vec<f64> = on.iter().map(|p| p.1.y).collect();
            vs.sort_by(f64::total_cmp);
            let mut gaps: Vec<f64> = vs.windows(2).map(|w| w[1] - w[0]).collect();
            gaps.sort_by(f64::total_cmp);
            let spacing = gaps[gaps.len() / 2];
            let mean_z = on.iter().map(|p| p.1.z).sum::<f64>() / on.len() as f64;
            let peaks: Vec<f64> = on
                .iter()
                .filter_map(|p| stripe.iter().find(|s| s.u == p.0).map(|s| s.peak as f64))
                .collect();
            let mean_peak = peaks.iter().sum::<f64>() / peaks.len().max(1) as f64;
            let mut su: Vec<f64> = on.iter().map(|p| p.1.x).collect();
            su.sort_by(f64::total_cmp);
            println!(
                "  tier {}: median u {:.3} (min {:.3} max {:.3}), mean peak {mean_peak:.1}",
                k + 1,
                su[su.len() / 2],
                su[0],
                su[su.len() - 1]
            );
            println!(
                "  tier {}: {} pts, u {:.2}, z {:.3} (truth {top:.1}); v {:.3} (col {}) .. {:.3} (col {}), \
                 spacing {spacing:.3}; edge residual (half-spacing out) {:+.3} / {:+.3} mm",
                k + 1,
                on.len(),
                lo.1.x,
                mean_z,
                lo.1.y,
                lo.0,
                hi.1.y,
                hi.0,
                (lo.1.y - 0.5 * spacing) - tier.v[0] * 1e3,
                (hi.1.y + 0.5 * spacing) - tier.v[1] * 1e3,
            );
            if columns {
                for (edge_col, dir) in [(lo.0, -1.0), (hi.0, 1.0)] {
                    // Columns from 3 inside the edge to 4 beyond it, on the stripe's row there.
                    let row = stripe
                        .iter()
                        .find(|s| s.u == edge_col)
                        .map(|s| s.v)
                        .unwrap_or(0.0);
                    for d in -3..=4 {
                        let c = (edge_col + dir * d as f64) as i64;
                        if c < 0 || c >= camera.width as i64 {
                            continue;
                        }
                        let r0 = row.round() as i64;
                        let vals: Vec<String> = (r0 - 5..=r0 + 5)
                            .filter(|r| *r >= 0 && *r < camera.height as i64)
                            .map(|r| {
                                format!(
                                    "{:5.1}",
                                    frame.pixels[(r as usize) * camera.width as usize + c as usize]
                                )
                            })
                            .collect();
                        let found = local.iter().find(|(u, _)| *u == c as f64);
                        let s = stripe.iter().find(|s| s.u == c as f64);
                        println!(
                            "    col {c:4} rows {}..: {}  {}",
                            r0 - 5,
                            vals.join(" "),
                            match (s, found) {
                                (Some(s), Some((_, b))) => format!(
                                    "centre {:.2} peak {:.0} → v {:.2} z {:.2}",
                                    s.v, s.peak, b.y, b.z
                                ),
                                _ => "(no centre)".into(),
                            }
                        );
                    }
                }
            }
        }
    }
    Ok(())
}
