//! `LaserCalib::plane_at` against the simulator's own laser sheet, which turns the emitter and
//! the sheet about the servo axis by its own code.
use uwsld::sim::render::LaserSheet;
use uwsld::sim::{calibration_of, camera_model, ScenarioConfig};

fn angle_between_deg(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let (u, v) = (
        nalgebra::Vector3::new(a[0], a[1], a[2]),
        nalgebra::Vector3::new(b[0], b[1], b[2]),
    );
    u.cross(&v).norm().atan2(u.dot(&v)).to_degrees()
}

#[test]
fn rotated_plane_matches_the_simulated_sheet_at_every_angle() {
    let cfg = ScenarioConfig::pipeline_a();
    let laser = calibration_of(&cfg, &camera_model(&cfg))
        .laser
        .expect("the simulator's calibration has a laser");
    assert!(laser.axis.is_some());
    let mut worst_deg: f64 = 0.0;
    let mut worst_mm: f64 = 0.0;
    for k in -20..=20 {
        let angle = (k as f64 * 1.5).to_radians();
        let sheet = LaserSheet::from_config(&cfg, angle);
        let truth = sheet.plane();
        let truth = if truth[3] > 0.0 {
            truth.map(|v| -v)
        } else {
            truth
        };
        let model = laser.plane_at(angle - laser.angle_offset_rad);
        worst_deg = worst_deg.max(angle_between_deg(&truth, &model));
        worst_mm = worst_mm.max((truth[3] - model[3]).abs() * 1e3);
        // The emitter stays on the rotated sheet.
        let e = sheet.emitter;
        let on = model[0] * e.x + model[1] * e.y + model[2] * e.z + model[3];
        assert!(on.abs() < 1e-12, "emitter {on} m off the plane at {k}");
    }
    assert!(worst_deg < 1e-9, "normal off by {worst_deg}°");
    assert!(worst_mm < 1e-9, "offset off by {worst_mm} mm");
}

#[test]
fn a_fixed_laser_keeps_its_plane() {
    let cfg = ScenarioConfig::pipeline_a();
    let mut laser = calibration_of(&cfg, &camera_model(&cfg)).laser.unwrap();
    laser.axis = None;
    assert_eq!(laser.plane_at(0.3), laser.plane);
}
