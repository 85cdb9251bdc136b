//! The images a calibration runs on: a folder of photographs or the camera topic of a log.
//! Unreadable images are skipped and named; images of different sizes are refused, because
//! one set of intrinsics cannot describe them all.
use crate::error::{Error, Result};
use crate::log::{decode_gray, LogReader, MessageKind};
use image::GrayImage;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// File extensions read as images (case-insensitive).
pub const IMAGE_EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff"];

/// Files whose name starts with this prefix hold the laser stripe on the board (laser-plane
/// views); they are kept out of the intrinsics, whose corner detection the stripe would spoil.
pub const LASER_VIEW_PREFIX: &str = "laser_";

/// One calibration image, decoded to 8-bit gray.
#[derive(Debug, Clone)]
pub struct View {
    /// File name, or `topic#index` for a frame of a log.
    pub name: String,
    pub image: GrayImage,
    /// Header stamp of a log's frame, ns (camera clock); None for an image file.
    pub stamp_ns: Option<i64>,
}

/// A log's servo angle stream: `position[0]` of every JointState message, with its stamp.
#[derive(Debug, Clone, Default)]
pub struct ServoStream {
    pub topic: String,
    /// (header stamp ns, reading rad), finite readings only, in log order.
    pub samples: Vec<(i64, f64)>,
    /// Messages whose `position[0]` was missing or not finite, skipped.
    pub skipped: usize,
}

/// What a log held besides its camera frames.
#[derive(Debug, Clone, Default)]
pub struct LogContents {
    /// Its JointState stream, when it has one.
    pub servo: Option<ServoStream>,
    /// "topics in the log: ...", for messages that must say what was there.
    pub topic_list: String,
}

/// An input that was passed over, and why.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Skipped {
    pub name: String,
    pub reason: String,
}

/// What a calibration input held.
#[derive(Debug, Clone, Default)]
pub struct ViewSet {
    /// Board views for the intrinsics, in name order.
    pub views: Vec<View>,
    /// Laser-stripe views (`laser_NN.png`), each with its laser-off twin `laser_NN_board.png`
    /// when the folder has one.
    pub laser: Vec<LaserView>,
    pub skipped: Vec<Skipped>,
    /// Where the images came from: the folder, or the log.
    pub source: PathBuf,
    /// The folder holding `board.json` / `port.json` / `mounting.json`: the input folder, or
    /// the folder the log lies in.
    pub folder: Option<PathBuf>,
    /// For a log: the frame step used (every N-th camera frame; frames that may be laser
    /// views, and the frame before each, are kept whatever the step).
    pub every: usize,
    /// For a log: its servo stream and topics (None for a folder of images).
    pub log: Option<LogContents>,
}

#[derive(Debug, Clone)]
pub struct LaserView {
    pub stripe: View,
    /// The same pose with the laser off, for finding the board without the stripe across it.
    pub board: Option<View>,
    /// Servo reading the view was taken at, rad (`angles.csv`, or the log's JointState);
    /// None for a fixed laser.
    pub reading_rad: Option<f64>,
}

/// Per-view servo readings of a folder: `file,angle_rad`, one row per `laser_NN.png`.
pub const ANGLES_FILE: &str = "angles.csv";

/// Parse `angles.csv`: a `file,angle_rad` header, then one `name,reading` row per laser view.
/// Every fault names the file and the line.
pub fn parse_angles(path: &Path, text: &str) -> Result<BTreeMap<String, f64>> {
    let mut rows = BTreeMap::new();
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let bad = |line: usize, why: String| Error::input(path, format!("line {}: {why}", line + 1));
    match lines.next() {
        Some((_, h)) if h.split(',').map(str::trim).eq(["file", "angle_rad"]) => {}
        Some((i, h)) => {
            return Err(bad(
                i,
                format!("header \"{}\", expected \"file,angle_rad\"", h.trim()),
            ))
        }
        None => {
            return Err(Error::input(
                path,
                "empty (expected a file,angle_rad header)",
            ))
        }
    }
    for (i, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let [name, value] = fields[..] else {
            return Err(bad(
                i,
                format!("\"{}\" is not two fields file,angle_rad", line.trim()),
            ));
        };
        let reading: f64 = value
            .parse()
            .map_err(|_| bad(i, format!("angle \"{value}\" is not a number")))?;
        if !reading.is_finite() {
            return Err(bad(i, format!("angle {value} for {name} is not finite")));
        }
        if rows.insert(name.to_string(), reading).is_some() {
            return Err(bad(i, format!("{name} has a second row")));
        }
    }
    Ok(rows)
}

/// Give each laser view its reading from the folder's `angles.csv`, when there is one.
fn attach_angles(dir: &Path, laser: &mut [LaserView]) -> Result<()> {
    let path = dir.join(ANGLES_FILE);
    if !path.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let rows = parse_angles(&path, &text)?;
    let missing: Vec<&str> = laser
        .iter()
        .filter(|l| !rows.contains_key(&l.stripe.name))
        .map(|l| l.stripe.name.as_str())
        .collect();
    if !missing.is_empty() {
        return Err(Error::input(
            &path,
            format!(
                "no row for laser view(s) {}: every laser_NN.png needs its servo reading",
                missing.join(", ")
            ),
        ));
    }
    for l in laser.iter_mut() {
        l.reading_rad = rows.get(&l.stripe.name).copied();
    }
    Ok(())
}

fn is_image(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        .unwrap_or(false)
}

fn image_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && is_image(p))
        .collect();
    files.sort();
    Ok(files)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

/// Options for reading views out of a log.
#[derive(Debug, Clone)]
pub struct LogViewOptions {
    /// Camera topic when the log has several image topics.
    pub topic_camera: Option<String>,
    /// Keep every N-th camera frame. None: every frame, or as few as keep at most
    /// `max_views` of them. Consecutive frames of a slow sweep are nearly the same view and add
    /// cost (and memory: each view is held decoded), not information.
    pub every: Option<usize>,
    /// With `every` unset, at most this many frames are used. Default 200.
    pub max_views: usize,
}

impl Default for LogViewOptions {
    fn default() -> Self {
        LogViewOptions {
            topic_camera: None,
            every: None,
            max_views: 200,
        }
    }
}

/// Read the views of `input`: a folder of images, or an MCAP log / rosbag2 directory.
pub fn load_views(input: &Path, log_opts: &LogViewOptions) -> Result<ViewSet> {
    if !input.exists() {
        return Err(Error::input(
            input,
            "no such file or folder (give a folder of checkerboard images or an MCAP log)",
        ));
    }
    if input.is_dir() {
        let files = image_files(input)?;
        if !files.is_empty() {
            return load_folder(input, &files);
        }
        let holds_log = std::fs::read_dir(input)
            .map_err(|e| Error::io(input, e))?
            .filter_map(|e| e.ok())
            .any(|e| {
                let p = e.path();
                p.extension().is_some_and(|x| x == "mcap")
                    || p.file_name().is_some_and(|n| n == "metadata.yaml")
            });
        if !holds_log {
            return Err(Error::input(
                input,
                format!(
                    "the folder holds no images ({}) and no log",
                    IMAGE_EXTENSIONS.join(", ")
                ),
            ));
        }
    }
    load_log(input, log_opts)
}

fn decode_file(path: &Path) -> std::result::Result<GrayImage, String> {
    let reader = image::ImageReader::open(path).map_err(|e| e.to_string())?;
    let reader = reader.with_guessed_format().map_err(|e| e.to_string())?;
    let img = reader.decode().map_err(|e| e.to_string())?;
    Ok(img.to_luma8())
}

fn load_folder(dir: &Path, files: &[PathBuf]) -> Result<ViewSet> {
    let decoded: Vec<(String, std::result::Result<GrayImage, String>)> = files
        .par_iter()
        .map(|p| (file_name(p), decode_file(p)))
        .collect();
    let mut set = ViewSet {
        source: dir.to_path_buf(),
        folder: Some(dir.to_path_buf()),
        ..ViewSet::default()
    };
    let mut stripes = Vec::new();
    let mut boards: BTreeMap<String, View> = BTreeMap::new();
    for (name, result) in decoded {
        let image = match result {
            Ok(img) => img,
            Err(reason) => {
                set.skipped.push(Skipped {
                    name,
                    reason: format!("unreadable image: {reason}"),
                });
                continue;
            }
        };
        let view = View {
            name,
            image,
            stamp_ns: None,
        };
        if !view.name.starts_with(LASER_VIEW_PREFIX) {
            set.views.push(view);
        } else if let Some(stem) = laser_board_stem(&view.name) {
            boards.insert(stem, view);
        } else {
            stripes.push(view);
        }
    }
    for stripe in stripes {
        let board = boards.remove(&stem_of(&stripe.name));
        set.laser.push(LaserView {
            stripe,
            board,
            reading_rad: None,
        });
    }
    attach_angles(dir, &mut set.laser)?;
    check_sizes(&set)?;
    Ok(set)
}

fn stem_of(name: &str) -> String {
    Path::new(name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// `laser_03_board.png` → `laser_03`.
fn laser_board_stem(name: &str) -> Option<String> {
    stem_of(name).strip_suffix("_board").map(str::to_string)
}

fn check_sizes(set: &ViewSet) -> Result<()> {
    let all = set.views.iter().chain(
        set.laser
            .iter()
            .flat_map(|l| std::iter::once(&l.stripe).chain(&l.board)),
    );
    let mut sizes: BTreeMap<(u32, u32), Vec<&str>> = BTreeMap::new();
    for v in all {
        sizes
            .entry(v.image.dimensions())
            .or_default()
            .push(v.name.as_str());
    }
    if sizes.len() <= 1 {
        return Ok(());
    }
    let list: Vec<String> = sizes
        .iter()
        .map(|((w, h), names)| {
            let shown: Vec<&str> = names.iter().take(3).copied().collect();
            let more = if names.len() > 3 { ", ..." } else { "" };
            format!(
                "{w}x{h}: {} image(s) ({}{more})",
                names.len(),
                shown.join(", ")
            )
        })
        .collect();
    Err(Error::input(
        &set.source,
        format!(
            "the images have different sizes, and one calibration describes one camera at one \
             resolution; calibrate each size separately: {}",
            list.join("; ")
        ),
    ))
}

fn load_log(path: &Path, opts: &LogViewOptions) -> Result<ViewSet> {
    if opts.every == Some(0) {
        return Err(Error::Usage("--every must be at least 1".into()));
    }
    let reader = LogReader::open(path)?;
    let topic = reader.camera_topic(opts.topic_camera.as_deref())?;
    let servo_topic = reader
        .find_topic(MessageKind::JointState, None)?
        .map(|t| t.topic.clone());
    let frames = reader
        .topics()
        .iter()
        .find(|t| t.topic == topic)
        .map_or(0, |t| t.message_count as usize);
    let every = opts
        .every
        .unwrap_or_else(|| frames.div_ceil(opts.max_views.max(1)).max(1));
    let folder = if path.is_dir() {
        Some(path.to_path_buf())
    } else {
        path.parent()
            .map(|p| {
                if p.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    p
                }
            })
            .map(Path::to_path_buf)
    };
    let mut set = ViewSet {
        source: path.to_path_buf(),
        folder,
        every,
        ..ViewSet::default()
    };
    let mut servo = servo_topic.as_ref().map(|t| ServoStream {
        topic: t.clone(),
        ..ServoStream::default()
    });
    let mut wanted = vec![topic.as_str()];
    if let Some(t) = &servo_topic {
        wanted.push(t.as_str());
    }
    // The frame before the current one when it was not kept, and whether the frame before
    // the current one is the last kept one: a laser view's twin is the frame before it.
    let mut previous: Option<View> = None;
    let mut last_kept = false;
    let mut index = 0usize;
    for item in reader.messages(&wanted) {
        let item = match item {
            Ok(item) => item,
            Err(e) => {
                // A damaged tail ends the readable part of the log; the frames before it count.
                set.skipped.push(Skipped {
                    name: format!("{topic}#{index}"),
                    reason: e.to_string(),
                });
                break;
            }
        };
        if item.topic != topic {
            if let (Some(s), crate::log::Message::JointState(js)) = (servo.as_mut(), &item.msg) {
                match js.position.first() {
                    Some(r) if r.is_finite() => s.samples.push((item.stamp_ns, *r)),
                    _ => s.skipped += 1,
                }
            }
            continue;
        }
        let name = format!("{topic}#{index}");
        index += 1;
        let image = match decode_gray(&item.msg).and_then(|f| to_gray_image(&f)) {
            Ok(image) => image,
            Err(e) => {
                set.skipped.push(Skipped {
                    name,
                    reason: e.to_string(),
                });
                previous = None;
                last_kept = false;
                continue;
            }
        };
        let view = View {
            name,
            image,
            stamp_ns: Some(item.stamp_ns),
        };
        let laser_like = every > 1
            && match (&previous, set.views.last()) {
                (Some(p), _) => brighter_along_a_stripe(&p.image, &view.image),
                (None, Some(last)) if last_kept => {
                    brighter_along_a_stripe(&last.image, &view.image)
                }
                _ => false,
            };
        if (index - 1) % every == 0 || laser_like {
            // The frame before a possible laser view goes with it: it may be its twin.
            if let Some(p) = previous.take().filter(|_| laser_like) {
                set.views.push(p);
            }
            set.views.push(view);
            last_kept = true;
        } else {
            previous = Some(view);
            last_kept = false;
        }
    }
    if set.views.is_empty() && set.skipped.is_empty() {
        return Err(Error::input(
            path,
            format!("camera topic {topic} has no messages"),
        ));
    }
    set.log = Some(LogContents {
        servo,
        topic_list: reader.topic_list(),
    });
    check_sizes(&set)?;
    Ok(set)
}

/// Whether `on` could be `off` with a laser stripe added: more than a few hundred pixels much
/// brighter than `off` scaled to `on`'s ambient level, but under 5 % of the image (a change of
/// lighting brightens the whole frame), and few much darker (a moved board darkens about as
/// many pixels as it brightens). Only decides which
/// frames of a thinned log are kept; the laser views are found among them later, on the board.
fn brighter_along_a_stripe(off: &GrayImage, on: &GrayImage) -> bool {
    if off.dimensions() != on.dimensions() {
        return false;
    }
    let pairs = || on.as_raw().iter().zip(off.as_raw()).step_by(3);
    let mut ratios: Vec<f32> = pairs()
        .filter(|(_, &b)| b > 30)
        .map(|(&a, &b)| a as f32 / b as f32)
        .collect();
    if ratios.is_empty() {
        return false;
    }
    let mid = ratios.len() / 2;
    let scale = *ratios.select_nth_unstable_by(mid, f32::total_cmp).1;
    let sampled = pairs().count().max(1);
    let (mut bright, mut dark) = (0usize, 0usize);
    for (&a, &b) in pairs() {
        let d = a as f32 - scale * b as f32;
        bright += usize::from(d > 40.0);
        dark += usize::from(d < -40.0);
    }
    // A stripe only adds light; a moved board darkens as many pixels as it brightens.
    bright >= 100 && (bright as f64) < 0.05 * sampled as f64 && 4 * dark < bright
}

fn to_gray_image(f: &crate::log::GrayFrame) -> Result<GrayImage> {
    let bytes: Vec<u8> = f
        .pixels
        .iter()
        .map(|&v| v.round().clamp(0.0, 255.0) as u8)
        .collect();
    GrayImage::from_raw(f.width, f.height, bytes)
        .ok_or_else(|| Error::input("camera image", "pixel count does not match width x height"))
}
