//! Writes camera frame N of a log as a PNG, with the extracted stripe centres marked
//! (`cargo run --release --example dump_frame -- LOG N out.png`).
use uwsld::log::{decode_gray, LogReader};
use uwsld::scan::{extract_stripe, StripeConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: dump_frame LOG N out.png");
        std::process::exit(2);
    }
    let reader = LogReader::open(&args[1])?;
    let topic = reader.camera_topic(None)?;
    let n: usize = args[2].parse()?;
    let item = reader
        .messages(&[topic.as_str()])
        .nth(n)
        .ok_or("no such frame")??;
    let frame = decode_gray(&item.msg)?;
    let (stripe, rejects) = extract_stripe(&frame, &StripeConfig::default());
    let mut img = image::RgbImage::new(frame.width, frame.height);
    for (i, p) in img.pixels_mut().enumerate() {
        let v = frame.pixels[i].clamp(0.0, 255.0) as u8;
        *p = image::Rgb([v, v, v]);
    }
    for s in &stripe {
        let r = s.v.round() as u32;
        if r < frame.height {
            img.put_pixel(s.u as u32, r, image::Rgb([255, 0, 0]));
        }
    }
    img.save(&args[3])?;
    println!("{} stripe columns, rejects {:?}", stripe.len(), rejects);
    // Isolated jumps: a centre far from both neighbours is suspect.
    for w in stripe.windows(3) {
        if (w[1].v - w[0].v).abs() > 3.0 && (w[1].v - w[2].v).abs() > 3.0 {
            println!(
                "isolated: u {:6.1} v {:8.3} peak {:6.1} (neighbours {:.1}, {:.1})",
                w[1].u, w[1].v, w[1].peak, w[0].v, w[2].v
            );
        }
    }
    Ok(())
}
