//! The camera part of a calibration in the two formats other tools read unchanged: ROS
//! `camera_info` YAML (camera_calibration_parsers) and OpenCV `FileStorage` YAML.
use super::CameraCalib;
use std::fmt::Write;

fn list(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| format!("{v:.10e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn camera_matrix(c: &CameraCalib) -> [f64; 9] {
    let [fx, fy, cx, cy, skew] = c.k;
    [fx, skew, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
}

/// A caution for tools that know only the pinhole model: behind a flat port these are the
/// in-air lens intrinsics, and refraction must still be applied.
fn port_note(c: &CameraCalib) -> Option<String> {
    c.port.as_ref().map(|p| {
        format!(
            "# In-air lens intrinsics of a camera behind a flat port (d0 {:.6} m, glass {:.6} m, \
             n_glass {}, n_water {}).\n# A pinhole-only tool applying them to underwater \
             images ignores refraction; uwsld's calib.json holds the full model.\n",
            p.d0_m, p.glass_thickness_m, p.n_glass, p.n_water
        )
    })
}

/// ROS `sensor_msgs/CameraInfo` YAML, as `camera_calibration` writes it.
pub fn camera_info_yaml(c: &CameraCalib, camera_name: &str) -> String {
    let [fx, fy, cx, cy, skew] = c.k;
    let mut s = String::new();
    if let Some(note) = port_note(c) {
        s.push_str(&note);
    }
    let _ = writeln!(s, "image_width: {}", c.width);
    let _ = writeln!(s, "image_height: {}", c.height);
    let _ = writeln!(s, "camera_name: {camera_name}");
    let _ = writeln!(
        s,
        "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]",
        list(&camera_matrix(c))
    );
    let _ = writeln!(s, "distortion_model: plumb_bob");
    let _ = writeln!(
        s,
        "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{}]",
        list(&c.dist)
    );
    let _ = writeln!(
        s,
        "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]",
        list(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    );
    let _ = writeln!(
        s,
        "projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]",
        list(&[fx, skew, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])
    );
    s
}

/// OpenCV `FileStorage` YAML (`cv::FileStorage fs(path, READ); fs["camera_matrix"] >> K;`).
pub fn opencv_yaml(c: &CameraCalib) -> String {
    let mut s = String::from("%YAML:1.0\n---\n");
    if let Some(note) = port_note(c) {
        s.push_str(&note);
    }
    let _ = writeln!(s, "image_width: {}", c.width);
    let _ = writeln!(s, "image_height: {}", c.height);
    let _ = writeln!(
        s,
        "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {} ]",
        list(&camera_matrix(c))
    );
    let _ = writeln!(
        s,
        "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ {} ]",
        list(&c.dist)
    );
    if let Some(rms) = c.rms_px {
        let _ = writeln!(s, "avg_reprojection_error: {rms:.10e}");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> CameraCalib {
        CameraCalib {
            model: "pinhole-brown".into(),
            width: 640,
            height: 512,
            k: [800.0, 801.0, 320.5, 255.5, 0.0],
            dist: [-0.1, 0.05, 0.001, -0.002, 0.0],
            port: None,
            rms_px: Some(0.15),
            per_view_rms_px: vec![],
            std_dev: None,
        }
    }

    /// Numbers after `data: [` of the block that starts at `key`.
    fn data_of(text: &str, key: &str) -> Vec<f64> {
        let at = text.find(key).unwrap();
        let rest = &text[at..];
        let open = rest.find('[').unwrap();
        let close = rest.find(']').unwrap();
        rest[open + 1..close]
            .split(',')
            .map(|v| v.trim().parse().unwrap())
            .collect()
    }

    #[test]
    fn both_formats_carry_the_same_matrix_and_coefficients() {
        let c = sample();
        for text in [camera_info_yaml(&c, "cam"), opencv_yaml(&c)] {
            let k = data_of(&text, "camera_matrix");
            assert_eq!(k, vec![800.0, 0.0, 320.5, 0.0, 801.0, 255.5, 0.0, 0.0, 1.0]);
            let d = data_of(&text, "distortion_coefficients");
            assert_eq!(d, c.dist.to_vec());
            assert!(text.contains("image_width: 640"));
        }
        assert!(opencv_yaml(&c).starts_with("%YAML:1.0\n---\n"));
        assert!(camera_info_yaml(&c, "cam").contains("distortion_model: plumb_bob"));
    }
}
