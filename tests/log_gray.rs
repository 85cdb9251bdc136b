use uwsld::log::*;

fn image(encoding: &str, width: u32, height: u32, step: u32, data: Vec<u8>, be: bool) -> Message {
    Message::Image(ImageMsg {
        header: Header {
            stamp_ns: 99,
            frame_id: "cam".into(),
        },
        height,
        width,
        encoding: encoding.into(),
        is_bigendian: be,
        step,
        data,
    })
}

fn compressed(format: &str, data: Vec<u8>) -> Message {
    Message::CompressedImage(CompressedImageMsg {
        header: Header {
            stamp_ns: 5,
            frame_id: "cam".into(),
        },
        format: format.into(),
        data,
    })
}

#[test]
fn raw_encodings_become_gray() {
    // Row padding (step > width) must be skipped.
    let g = decode_gray(&image("mono8", 2, 2, 3, vec![0, 255, 9, 10, 20, 9], false)).unwrap();
    assert_eq!(g.pixels, vec![0.0, 255.0, 10.0, 20.0]);
    assert_eq!(
        (g.width, g.height, g.stamp_ns, g.saturation),
        (2, 2, 99, 255.0)
    );

    let le = decode_gray(&image(
        "mono16",
        2,
        1,
        4,
        vec![0xff, 0xff, 0x01, 0x01],
        false,
    ))
    .unwrap();
    assert_eq!(le.pixels, vec![255.0, 1.0]);
    let be = decode_gray(&image(
        "mono16",
        2,
        1,
        4,
        vec![0x01, 0x01, 0x00, 0xff],
        true,
    ))
    .unwrap();
    assert_eq!(be.pixels, vec![1.0, 255.0 / 257.0]);
    assert_eq!(be.saturation, 65535.0 / 257.0);

    let rgb = decode_gray(&image("rgb8", 1, 1, 3, vec![255, 0, 0], false)).unwrap();
    assert!((rgb.pixels[0] - 0.299 * 255.0).abs() < 1e-3);
    let bgr = decode_gray(&image("bgr8", 1, 1, 3, vec![255, 0, 0], false)).unwrap();
    assert!((bgr.pixels[0] - 0.114 * 255.0).abs() < 1e-3);
}

#[test]
fn bad_images_are_errors() {
    let e = decode_gray(&image("yuv422", 2, 2, 4, vec![0; 8], false))
        .unwrap_err()
        .to_string();
    assert!(e.contains("yuv422"), "{e}");
    // step x height larger than the data.
    assert!(decode_gray(&image("mono8", 4, 4, 4, vec![0; 15], false)).is_err());
    // step smaller than a row.
    assert!(decode_gray(&image("rgb8", 4, 1, 4, vec![0; 12], false)).is_err());
    assert!(decode_gray(&image("mono8", u32::MAX, u32::MAX, u32::MAX, vec![], false)).is_err());
    let e = decode_gray(&compressed("tiff", vec![1, 2]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("tiff"), "{e}");
    assert!(decode_gray(&compressed("png", vec![1, 2, 3])).is_err());
    let imu = Message::Pose(PoseStampedMsg {
        header: Header {
            stamp_ns: 1,
            frame_id: String::new(),
        },
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    });
    assert!(decode_gray(&imu).is_err());
}

fn encode(img: image::DynamicImage, fmt: image::ImageFormat) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, fmt).unwrap();
    out.into_inner()
}

#[test]
fn compressed_png_and_jpeg() {
    let gray = image::GrayImage::from_fn(4, 3, |x, y| image::Luma([(x * 60 + y) as u8]));
    let png = encode(gray.clone().into(), image::ImageFormat::Png);
    for format in ["png", "mono8; png compressed", "PNG"] {
        let g = decode_gray(&compressed(format, png.clone())).unwrap();
        assert_eq!((g.width, g.height), (4, 3));
        assert_eq!(g.pixels[5], (60 + 1) as f32);
    }
    let g16 = image::ImageBuffer::<image::Luma<u16>, _>::from_fn(2, 1, |x, _| {
        image::Luma([x as u16 * 65535])
    });
    let png16 = encode(
        image::DynamicImage::ImageLuma16(g16),
        image::ImageFormat::Png,
    );
    let g = decode_gray(&compressed("mono16; png compressed", png16)).unwrap();
    assert_eq!(g.pixels, vec![0.0, 255.0]);

    let rgb = image::RgbImage::from_pixel(16, 8, image::Rgb([200, 100, 50]));
    let jpg = encode(rgb.into(), image::ImageFormat::Jpeg);
    for format in [
        "jpeg",
        "bgr8; jpeg compressed bgr8",
        "rgb8; jpeg compressed rgb8",
    ] {
        let g = decode_gray(&compressed(format, jpg.clone())).unwrap();
        assert_eq!((g.width, g.height), (16, 8));
        let want = 0.299 * 200.0 + 0.587 * 100.0 + 0.114 * 50.0;
        assert!((g.pixels[0] - want).abs() < 4.0, "{}", g.pixels[0]);
    }
}

#[test]
fn large_images_decode_quickly() {
    // 2448 x 2048 mono8 (5 MB), the size of a machine-vision camera frame.
    let (w, h) = (2448u32, 2048u32);
    let data: Vec<u8> = (0..w * h).map(|i| (i % 251) as u8).collect();
    let msg = image("mono8", w, h, w, data, false);
    let bytes = uwsld::log::cdr::encode(&msg, false).unwrap();
    let t = std::time::Instant::now();
    let n = 20;
    for _ in 0..n {
        let m = uwsld::log::cdr::decode(MessageKind::Image, &bytes).unwrap();
        assert_eq!(m, msg);
    }
    let per = t.elapsed().as_secs_f64() / n as f64;
    // A per-byte decoder takes tens of ms per frame; a copy takes well under one.
    assert!(per < 0.02, "decoding a 5 MB image took {per:.4} s");
}
