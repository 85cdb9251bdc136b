//! Stripe centres and raw column profiles of frame N in a column range
//! (`cargo run --release --example stripe_cols -- LOG N U0 U1`).
use uwsld::log::{decode_gray, LogReader};
use uwsld::scan::{extract_stripe, StripeConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let reader = LogReader::open(&args[1])?;
    let topic = reader.camera_topic(None)?;
    let n: usize = args[2].parse()?;
    let (u0, u1): (usize, usize) = (args[3].parse()?, args[4].parse()?);
    let item = reader
        .messages(&[topic.as_str()])
        .nth(n)
        .ok_or("no such frame")??;
    let frame = decode_gray(&item.msg)?;
    let (stripe, _) = extract_stripe(&frame, &StripeConfig::default());
    let w = frame.width as usize;
    for u in u0..=u1 {
        let s = stripe.iter().find(|s| s.u as usize == u);
        let r0 = s.map(|s| s.v.round() as usize).unwrap_or(0);
        let prof: Vec<String> = (r0.saturating_sub(6)..(r0 + 7).min(frame.height as usize))
            .map(|r| format!("{:3.0}", frame.pixels[r * w + u]))
            .collect();
        match s {
            Some(s) => println!(
                "u {u:4} v {:8.3} peak {:6.1} | {}",
                s.v,
                s.peak,
                prof.join(" ")
            ),
            None => println!("u {u:4} -"),
        }
    }
    if let Ok(c) = std::env::var("UWSLD_COL") {
        let c: usize = c.parse()?;
        let col: Vec<String> = (200..300)
            .map(|r| format!("{r}:{:.0}", frame.pixels[r * w + c]))
            .collect();
        println!("{}", col.join(" "));
    }
    Ok(())
}
// (column dumps: set UWSLD_COL=u to print rows 200..300 of that column)
