//! ROS 2 plain CDR (XCDR1) for the message types in `msg.rs`.
//!
//! Encoding goes through the `cdr` crate (serde). Decoding is hand-written: the `cdr` crate
//! allocates a string or byte buffer of whatever length the input claims before checking that
//! the bytes exist, so a single corrupt length field could abort the process on allocation. Here
//! every length is checked against the bytes that remain before anything is allocated, and byte
//! arrays (image data) are copied in one `memcpy`.
use super::msg::*;
use serde::ser::{Serialize, SerializeTuple, Serializer};
use std::fmt;

/// Why a CDR payload could not be decoded; the reader adds topic, type and time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CdrError(pub String);

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CdrError {}

type CResult<T> = std::result::Result<T, CdrError>;

fn err<T>(msg: impl Into<String>) -> CResult<T> {
    Err(CdrError(msg.into()))
}

/// A cursor over one CDR payload. Alignment is relative to the first byte after the
/// encapsulation header, as the OMG spec and Fast-CDR define it.
pub(crate) struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
    little: bool,
}

impl<'a> CdrReader<'a> {
    pub(crate) fn new(data: &'a [u8]) -> CResult<Self> {
        if data.len() < 4 {
            return err(format!(
                "payload of {} bytes is shorter than the 4-byte CDR encapsulation header",
                data.len()
            ));
        }
        let little = match (data[0], data[1]) {
            (0, 0) => false,
            (0, 1) => true,
            (a, b) => {
                return err(format!(
                    "unsupported CDR encapsulation {a:02x} {b:02x} (only plain CDR 00 00 / 00 01)"
                ))
            }
        };
        Ok(CdrReader {
            buf: &data[4..],
            pos: 0,
            little,
        })
    }

    fn align(&mut self, n: usize) -> CResult<()> {
        let aligned = (self.pos + n - 1) & !(n - 1);
        if aligned > self.buf.len() {
            return self.eof(aligned - self.pos);
        }
        self.pos = aligned;
        Ok(())
    }

    fn eof<T>(&self, want: usize) -> CResult<T> {
        err(format!(
            "payload ends early: needed {want} more bytes at offset {} of {}",
            self.pos + 4,
            self.buf.len() + 4
        ))
    }

    fn take(&mut self, n: usize) -> CResult<&'a [u8]> {
        if self.buf.len() - self.pos < n {
            return self.eof(n);
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn fixed<const N: usize>(&mut self) -> CResult<[u8; N]> {
        self.align(N)?;
        let s = self.take(N)?;
        let mut out = [0u8; N];
        out.copy_from_slice(s);
        if !self.little {
            out.reverse();
        }
        Ok(out)
    }

    pub(crate) fn u8(&mut self) -> CResult<u8> {
        Ok(self.take(1)?[0])
    }
    pub(crate) fn bool(&mut self) -> CResult<bool> {
        // Any non-zero byte is true, as rclcpp and rclpy read it.
        Ok(self.u8()? != 0)
    }
    pub(crate) fn u32(&mut self) -> CResult<u32> {
        Ok(u32::from_le_bytes(self.fixed::<4>()?))
    }
    pub(crate) fn i32(&mut self) -> CResult<i32> {
        Ok(i32::from_le_bytes(self.fixed::<4>()?))
    }
    pub(crate) fn f32(&mut self) -> CResult<f32> {
        Ok(f32::from_le_bytes(self.fixed::<4>()?))
    }
    pub(crate) fn f64(&mut self) -> CResult<f64> {
        Ok(f64::from_le_bytes(self.fixed::<8>()?))
    }

    fn seq_len(&mut self, elem_size: usize, what: &str) -> CResult<usize> {
        let n = self.u32()? as usize;
        // Reject before allocating: the elements must fit in what is left.
        let need = n.checked_mul(elem_size.max(1));
        match need {
            Some(bytes) if bytes <= self.buf.len() - self.pos => Ok(n),
            _ => err(format!(
                "{what}: sequence length {n} exceeds the {} bytes left in the payload",
                self.buf.len() - self.pos
            )),
        }
    }

    pub(crate) fn string(&mut self, what: &str) -> CResult<String> {
        let n = self.seq_len(1, what)?;
        let raw = self.take(n)?;
        // Writers differ on whether "" is length 0 or 1; both are accepted.
        let raw = raw.strip_suffix(&[0]).unwrap_or(raw);
        match std::str::from_utf8(raw) {
            Ok(s) => Ok(s.to_owned()),
            Err(e) => err(format!("{what}: string is not UTF-8 ({e})")),
        }
    }

    pub(crate) fn bytes(&mut self, what: &str) -> CResult<Vec<u8>> {
        let n = self.seq_len(1, what)?;
        Ok(self.take(n)?.to_vec())
    }

    pub(crate) fn f64_array<const N: usize>(&mut self) -> CResult<[f64; N]> {
        let mut out = [0.0; N];
        for v in out.iter_mut() {
            *v = self.f64()?;
        }
        Ok(out)
    }

    pub(crate) fn f64_seq(&mut self, what: &str) -> CResult<Vec<f64>> {
        // Alignment padding may precede the first element, so allow for it in the bound.
        let n = self.u32()? as usize;
        let left = self.buf.len() - self.pos;
        if n.checked_mul(8).is_none_or(|b| b > left) {
            return err(format!(
                "{what}: sequence length {n} exceeds the {left} bytes left in the payload"
            ));
        }
        (0..n).map(|_| self.f64()).collect()
    }

    pub(crate) fn string_seq(&mut self, what: &str) -> CResult<Vec<String>> {
        // Each string takes at least its 4-byte length.
        let n = self.seq_len(4, what)?;
        (0..n).map(|_| self.string(what)).collect()
    }

    pub(crate) fn header(&mut self) -> CResult<Header> {
        let sec = self.i32()?;
        let nanosec = self.u32()?;
        let frame_id = self.string("header.frame_id")?;
        Ok(Header {
            stamp_ns: sec as i64 * 1_000_000_000 + nanosec as i64,
            frame_id,
        })
    }
}

/// Decodes only the leading `std_msgs/Header`, which every supported type starts with.
pub fn decode_header(data: &[u8]) -> std::result::Result<Header, CdrError> {
    CdrReader::new(data)?.header()
}

/// Decodes one CDR payload of the given kind.
pub fn decode(kind: MessageKind, data: &[u8]) -> std::result::Result<Message, CdrError> {
    let mut r = CdrReader::new(data)?;
    let header = r.header()?;
    Ok(match kind {
        MessageKind::Image => Message::Image(ImageMsg {
            header,
            height: r.u32()?,
            width: r.u32()?,
            encoding: r.string("encoding")?,
            is_bigendian: r.u8()? != 0,
            step: r.u32()?,
            data: r.bytes("data")?,
        }),
        MessageKind::CompressedImage => Message::CompressedImage(CompressedImageMsg {
            header,
            format: r.string("format")?,
            data: r.bytes("data")?,
        }),
        MessageKind::Imu => Message::Imu(ImuMsg {
            header,
            orientation: r.f64_array()?,
            orientation_covariance: r.f64_array()?,
            angular_velocity: r.f64_array()?,
            angular_velocity_covariance: r.f64_array()?,
            linear_acceleration: r.f64_array()?,
            linear_acceleration_covariance: r.f64_array()?,
        }),
        MessageKind::Dvl => {
            let velocity_mode = r.u8()?;
            let dvl_type = r.u8()?;
            let velocity = r.f64_array()?;
            let velocity_covariance = r.f64_array()?;
            let altitude = r.f64()?;
            let course_gnd = r.f64()?;
            let speed_gnd = r.f64()?;
            let num_good_beams = r.u8()?;
            let sound_speed = r.f32()?;
            let beam_ranges_valid = r.bool()?;
            let beam_velocities_valid = r.bool()?;
            let mut beam_unit_vec = Vec::with_capacity(4);
            for _ in 0..4 {
                beam_unit_vec.push(r.f64_array::<3>()?);
            }
            let range = r.f64_array::<4>()?.to_vec();
            let f32x4 = |r: &mut CdrReader| -> CResult<Vec<f64>> {
                (0..4).map(|_| r.f32().map(f64::from)).collect()
            };
            let range_covariance = f32x4(&mut r)?;
            // beam_quality: DVL-specific and unused downstream; DvlMsg has no field for it.
            let _beam_quality = f32x4(&mut r)?;
            let beam_velocity = f32x4(&mut r)?;
            let beam_velocity_covariance = f32x4(&mut r)?;
            Message::Dvl(DvlMsg {
                header,
                velocity_mode,
                dvl_type,
                velocity,
                velocity_covariance,
                altitude,
                course_gnd,
                speed_gnd,
                num_good_beams,
                sound_speed,
                beam_ranges_valid,
                beam_velocities_valid,
                beam_unit_vec,
                range,
                range_covariance,
                beam_velocity,
                beam_velocity_covariance,
            })
        }
        MessageKind::TwistWithCovarianceStamped => Message::TwistCov(TwistCovMsg {
            header,
            linear: r.f64_array()?,
            angular: r.f64_array()?,
            covariance: r.f64_array()?,
        }),
        MessageKind::JointState => Message::JointState(JointStateMsg {
            header,
            name: r.string_seq("name")?,
            position: r.f64_seq("position")?,
            velocity: r.f64_seq("velocity")?,
            effort: r.f64_seq("effort")?,
        }),
        MessageKind::PoseStamped => Message::Pose(PoseStampedMsg {
            header,
            position: r.f64_array()?,
            orientation: r.f64_array()?,
        }),
        MessageKind::CameraInfo => Message::CameraInfo(CameraInfoMsg {
            header,
            height: r.u32()?,
            width: r.u32()?,
            distortion_model: r.string("distortion_model")?,
            d: r.f64_seq("d")?,
            k: r.f64_array()?,
            r: r.f64_array()?,
            p: r.f64_array()?,
            binning_x: r.u32()?,
            binning_y: r.u32()?,
            roi: (r.u32()?, r.u32()?, r.u32()?, r.u32()?, r.bool()?),
        }),
    })
}

// ---- encoding (serde mirrors of the wire layout, serialised by the `cdr` crate) ----

#[derive(serde::Serialize)]
struct WTime {
    sec: i32,
    nanosec: u32,
}

#[derive(serde::Serialize)]
struct WHeader<'a> {
    stamp: WTime,
    frame_id: &'a str,
}

/// `uint8[]`: one length and one write instead of a serde element per byte.
struct Bytes<'a>(&'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

/// A fixed-size array `T[N]` (no length prefix); serde's own arrays stop at 32 elements.
struct Fixed<'a, T>(&'a [T]);

impl<T: Serialize> Serialize for Fixed<'_, T> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(self.0.len())?;
        for v in self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

#[derive(serde::Serialize)]
struct WImage<'a> {
    header: WHeader<'a>,
    height: u32,
    width: u32,
    encoding: &'a str,
    is_bigendian: u8,
    step: u32,
    data: Bytes<'a>,
}

#[derive(serde::Serialize)]
struct WCompressed<'a> {
    header: WHeader<'a>,
    format: &'a str,
    data: Bytes<'a>,
}

#[derive(serde::Serialize)]
struct WImu<'a> {
    header: WHeader<'a>,
    orientation: [f64; 4],
    orientation_covariance: [f64; 9],
    angular_velocity: [f64; 3],
    angular_velocity_covariance: [f64; 9],
    linear_acceleration: [f64; 3],
    linear_acceleration_covariance: [f64; 9],
}

#[derive(serde::Serialize)]
struct WDvl<'a> {
    header: WHeader<'a>,
    velocity_mode: u8,
    dvl_type: u8,
    velocity: [f64; 3],
    velocity_covar: [f64; 9],
    altitude: f64,
    course_gnd: f64,
    speed_gnd: f64,
    num_good_beams: u8,
    sound_speed: f32,
    beam_ranges_valid: bool,
    beam_velocities_valid: bool,
    beam_unit_vec: [[f64; 3]; 4],
    range: [f64; 4],
    range_covar: [f32; 4],
    beam_quality: [f32; 4],
    beam_velocity: [f32; 4],
    beam_velocity_covar: [f32; 4],
}

#[derive(serde::Serialize)]
struct WTwistCov<'a> {
    header: WHeader<'a>,
    linear: [f64; 3],
    angular: [f64; 3],
    covariance: Fixed<'a, f64>,
}

#[derive(serde::Serialize)]
struct WJointState<'a> {
    header: WHeader<'a>,
    name: &'a [String],
    position: &'a [f64],
    velocity: &'a [f64],
    effort: &'a [f64],
}

#[derive(serde::Serialize)]
struct WPose<'a> {
    header: WHeader<'a>,
    position: [f64; 3],
    orientation: [f64; 4],
}

#[derive(serde::Serialize)]
struct WCameraInfo<'a> {
    header: WHeader<'a>,
    height: u32,
    width: u32,
    distortion_model: &'a str,
    d: &'a [f64],
    k: [f64; 9],
    r: [f64; 9],
    p: [f64; 12],
    binning_x: u32,
    binning_y: u32,
    roi: (u32, u32, u32, u32, bool),
}

fn wheader(h: &Header) -> CResult<WHeader<'_>> {
    let sec = h.stamp_ns.div_euclid(1_000_000_000);
    let nanosec = h.stamp_ns.rem_euclid(1_000_000_000) as u32;
    let Ok(sec) = i32::try_from(sec) else {
        return err(format!(
            "header stamp {} ns does not fit builtin_interfaces/Time (int32 seconds)",
            h.stamp_ns
        ));
    };
    Ok(WHeader {
        stamp: WTime { sec, nanosec },
        frame_id: &h.frame_id,
    })
}

fn four<T: Copy + Default>(v: &[T], field: &str) -> CResult<[T; 4]> {
    <[T; 4]>::try_from(v).or_else(|_| {
        err(format!(
            "Dvl.{field} must have exactly 4 elements (fixed-size array), got {}",
            v.len()
        ))
    })
}

fn f32x4(v: &[f64], field: &str) -> CResult<[f32; 4]> {
    Ok(four(v, field)?.map(|x| x as f32))
}

fn ser<T: Serialize>(v: &T, big_endian: bool) -> CResult<Vec<u8>> {
    let out = if big_endian {
        cdr::serialize::<_, _, cdr::CdrBe>(v, cdr::Infinite)
    } else {
        cdr::serialize::<_, _, cdr::CdrLe>(v, cdr::Infinite)
    };
    out.map_err(|e| CdrError(format!("CDR encoding failed: {e}")))
}

/// Encodes one message as plain CDR with its encapsulation header.
pub fn encode(msg: &Message, big_endian: bool) -> std::result::Result<Vec<u8>, CdrError> {
    match msg {
        Message::Image(m) => ser(
            &WImage {
                header: wheader(&m.header)?,
                height: m.height,
                width: m.width,
                encoding: &m.encoding,
                is_bigendian: m.is_bigendian as u8,
                step: m.step,
                data: Bytes(&m.data),
            },
            big_endian,
        ),
        Message::CompressedImage(m) => ser(
            &WCompressed {
                header: wheader(&m.header)?,
                format: &m.format,
                data: Bytes(&m.data),
            },
            big_endian,
        ),
        Message::Imu(m) => ser(
            &WImu {
                header: wheader(&m.header)?,
                orientation: m.orientation,
                orientation_covariance: m.orientation_covariance,
                angular_velocity: m.angular_velocity,
                angular_velocity_covariance: m.angular_velocity_covariance,
                linear_acceleration: m.linear_acceleration,
                linear_acceleration_covariance: m.linear_acceleration_covariance,
            },
            big_endian,
        ),
        Message::Dvl(m) => ser(
            &WDvl {
                header: wheader(&m.header)?,
                velocity_mode: m.velocity_mode,
                dvl_type: m.dvl_type,
                velocity: m.velocity,
                velocity_covar: m.velocity_covariance,
                altitude: m.altitude,
                course_gnd: m.course_gnd,
                speed_gnd: m.speed_gnd,
                num_good_beams: m.num_good_beams,
                sound_speed: m.sound_speed,
                beam_ranges_valid: m.beam_ranges_valid,
                beam_velocities_valid: m.beam_velocities_valid,
                beam_unit_vec: four(&m.beam_unit_vec, "beam_unit_vec")?,
                range: four(&m.range, "range")?,
                range_covar: f32x4(&m.range_covariance, "range_covariance")?,
                beam_quality: [0.0; 4],
                beam_velocity: f32x4(&m.beam_velocity, "beam_velocity")?,
                beam_velocity_covar: f32x4(
                    &m.beam_velocity_covariance,
                    "beam_velocity_covariance",
                )?,
            },
            big_endian,
        ),
        Message::TwistCov(m) => ser(
            &WTwistCov {
                header: wheader(&m.header)?,
                linear: m.linear,
                angular: m.angular,
                covariance: Fixed(&m.covariance),
            },
            big_endian,
        ),
        Message::JointState(m) => ser(
            &WJointState {
                header: wheader(&m.header)?,
                name: &m.name,
                position: &m.position,
                velocity: &m.velocity,
                effort: &m.effort,
            },
            big_endian,
        ),
        Message::Pose(m) => ser(
            &WPose {
                header: wheader(&m.header)?,
                position: m.position,
                orientation: m.orientation,
            },
            big_endian,
        ),
        Message::CameraInfo(m) => ser(
            &WCameraInfo {
                header: wheader(&m.header)?,
                height: m.height,
                width: m.width,
                distortion_model: &m.distortion_model,
                d: &m.d,
                k: m.k,
                r: m.r,
                p: m.p,
                binning_x: m.binning_x,
                binning_y: m.binning_y,
                roi: m.roi,
            },
            big_endian,
        ),
    }
}
