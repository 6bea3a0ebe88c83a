//! Decoders of the three message types read, written from their definitions, for the two serializations:
//!
//! - ROS 1: little endian, no padding; strings and arrays are a `u32` count then the bytes or elements (a string's
//!   count excludes any terminator); `time` is `u32 sec, u32 nsec`; `std_msgs/Header` is `u32 seq, time stamp,
//!   string frame_id`.
//! - CDR (ROS 2): a 4-byte encapsulation header (`00 00` big endian or `00 01` little endian, then two option
//!   bytes); every primitive is aligned to its size relative to the first byte after the header; strings are a
//!   `u32` count that includes the terminating NUL, then the bytes; `builtin_interfaces/Time` is `i32 sec, u32
//!   nanosec`; `std_msgs/Header` is `Time stamp, string frame_id` (no `seq`).
//!
//! Every read is checked against the bytes left, and an array's or string's declared length is checked against
//! them before anything is allocated, so a truncated or hostile message is a [`BagErrorKind`], never a panic or a
//! huge allocation.

use crate::error::BagErrorKind;

/// How a message's bytes are serialized.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Encoding {
    /// ROS 1 serialization.
    Ros1,
    /// OMG CDR with the 4-byte encapsulation header (ROS 2).
    Cdr,
}

/// A bounds-checked reader over one message.
pub(crate) struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
    /// Where alignment is counted from (the byte after a CDR encapsulation header).
    origin: usize,
    little_endian: bool,
    aligned: bool,
    encoding: Encoding,
}

type Result<T> = std::result::Result<T, BagErrorKind>;

impl<'a> Cursor<'a> {
    /// A reader of a message in `encoding`; for CDR the encapsulation header is read and checked.
    pub fn new(data: &'a [u8], encoding: Encoding) -> Result<Self> {
        match encoding {
            Encoding::Ros1 => {
                Ok(Self { data, pos: 0, origin: 0, little_endian: true, aligned: false, encoding: Encoding::Ros1 })
            }
            Encoding::Cdr => {
                if data.len() < 4 {
                    return Err(BagErrorKind::Truncated {
                        field: "CDR encapsulation header",
                        offset: 0,
                        needed: 4,
                        remaining: data.len(),
                    });
                }
                let little_endian = match (data[0], data[1]) {
                    (0, 0) => false,
                    (0, 1) => true,
                    (a, b) => {
                        return Err(BagErrorKind::Unsupported(format!(
                            "CDR encapsulation {a:02x} {b:02x} (only plain CDR, 00 00 big endian or 00 01 little \
                             endian, is read)"
                        )));
                    }
                };
                Ok(Self { data, pos: 4, origin: 4, little_endian, aligned: true, encoding: Encoding::Cdr })
            }
        }
    }

    fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    fn truncated(&self, field: &'static str, needed: u64) -> BagErrorKind {
        BagErrorKind::Truncated { field, offset: self.pos, needed, remaining: self.remaining() }
    }

    /// Skips the padding before a primitive of `size` bytes (CDR only).
    fn align(&mut self, size: usize, field: &'static str) -> Result<()> {
        if self.aligned {
            let rel = self.pos - self.origin;
            let pad = (size - rel % size) % size;
            if pad > self.remaining() {
                return Err(self.truncated(field, pad as u64));
            }
            self.pos += pad;
        }
        Ok(())
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8]> {
        if n > self.remaining() {
            return Err(self.truncated(field, n as u64));
        }
        let bytes = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N]> {
        self.align(N, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, field)?);
        Ok(out)
    }

    pub fn u32(&mut self, field: &'static str) -> Result<u32> {
        let b = self.array::<4>(field)?;
        Ok(if self.little_endian { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) })
    }

    pub fn i32(&mut self, field: &'static str) -> Result<i32> {
        let b = self.array::<4>(field)?;
        Ok(if self.little_endian { i32::from_le_bytes(b) } else { i32::from_be_bytes(b) })
    }

    pub fn f32(&mut self, field: &'static str) -> Result<f32> {
        let b = self.array::<4>(field)?;
        Ok(if self.little_endian { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) })
    }

    pub fn f64(&mut self, field: &'static str) -> Result<f64> {
        let b = self.array::<8>(field)?;
        Ok(if self.little_endian { f64::from_le_bytes(b) } else { f64::from_be_bytes(b) })
    }

    fn f64s<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    /// Skips `n` consecutive `float64` (a fixed-size array such as a covariance).
    fn skip_f64s(&mut self, n: usize, field: &'static str) -> Result<()> {
        self.align(8, field)?;
        self.take(n * 8, field)?;
        Ok(())
    }

    /// A sequence's element count, checked against the bytes left: each element takes at least `min_size` bytes.
    /// Errors report the offset of the count.
    fn count(&mut self, field: &'static str, min_size: u64) -> Result<usize> {
        self.align(4, field)?;
        let offset = self.pos;
        let n = self.u32(field)?;
        let needed = u64::from(n) * min_size;
        let too_long = |c: &Self| BagErrorKind::Truncated { field, offset, needed, remaining: c.remaining() };
        if needed > self.remaining() as u64 {
            return Err(too_long(self));
        }
        usize::try_from(n).map_err(|_| too_long(self))
    }

    pub fn string(&mut self, field: &'static str) -> Result<String> {
        let n = self.count(field, 1)?;
        let mut bytes = self.take(n, field)?;
        if self.encoding == Encoding::Cdr
            && let Some((0, rest)) = bytes.split_last()
        {
            bytes = rest;
        }
        String::from_utf8(bytes.to_vec()).map_err(|_| BagErrorKind::Invalid(format!("field `{field}` is not UTF-8")))
    }

    pub fn f32_sequence(&mut self, field: &'static str) -> Result<Vec<f32>> {
        let n = self.count(field, 4)?;
        let bytes = self.take(n * 4, field)?;
        let le = self.little_endian;
        Ok(bytes
            .chunks_exact(4)
            .map(|c| {
                let b = [c[0], c[1], c[2], c[3]];
                if le { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) }
            })
            .collect())
    }
}

/// `std_msgs/Header` without the ROS 1 `seq`: the stamp in seconds and the frame.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Header {
    /// `sec + nanosec · 10⁻⁹`.
    pub stamp: f64,
    pub frame_id: String,
}

fn header(c: &mut Cursor) -> Result<Header> {
    let stamp = match c.encoding {
        Encoding::Ros1 => {
            c.u32("header.seq")?;
            let sec = c.u32("header.stamp.sec")?;
            let nsec = c.u32("header.stamp.nsec")?;
            f64::from(sec) + f64::from(nsec) * 1e-9
        }
        Encoding::Cdr => {
            let sec = c.i32("header.stamp.sec")?;
            let nsec = c.u32("header.stamp.nanosec")?;
            f64::from(sec) + f64::from(nsec) * 1e-9
        }
    };
    Ok(Header { stamp, frame_id: c.string("header.frame_id")? })
}

/// `sensor_msgs/LaserScan`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct ScanMsg {
    pub header: Header,
    pub angle_min: f32,
    pub angle_max: f32,
    pub angle_increment: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: Vec<f32>,
}

/// Decodes a `sensor_msgs/LaserScan` (the intensities are checked for length and dropped).
pub(crate) fn laser_scan(data: &[u8], encoding: Encoding) -> Result<ScanMsg> {
    let mut c = Cursor::new(data, encoding)?;
    let header = header(&mut c)?;
    let angle_min = c.f32("angle_min")?;
    let angle_max = c.f32("angle_max")?;
    let angle_increment = c.f32("angle_increment")?;
    c.f32("time_increment")?;
    c.f32("scan_time")?;
    let range_min = c.f32("range_min")?;
    let range_max = c.f32("range_max")?;
    let ranges = c.f32_sequence("ranges")?;
    let n = c.count("intensities", 4)?;
    c.take(n * 4, "intensities")?;
    Ok(ScanMsg { header, angle_min, angle_max, angle_increment, range_min, range_max, ranges })
}

/// `nav_msgs/Odometry` without the covariances.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct OdomMsg {
    pub header: Header,
    pub child_frame_id: String,
    pub position: [f64; 3],
    /// `x, y, z, w`.
    pub orientation: [f64; 4],
    pub linear: [f64; 3],
    pub angular: [f64; 3],
}

/// Decodes a `nav_msgs/Odometry`: header, child frame, pose (position, orientation, 36 covariances), twist
/// (linear, angular, 36 covariances).
pub(crate) fn odometry(data: &[u8], encoding: Encoding) -> Result<OdomMsg> {
    let mut c = Cursor::new(data, encoding)?;
    let header = header(&mut c)?;
    let child_frame_id = c.string("child_frame_id")?;
    let position = c.f64s::<3>("pose.pose.position")?;
    let orientation = c.f64s::<4>("pose.pose.orientation")?;
    c.skip_f64s(36, "pose.covariance")?;
    let linear = c.f64s::<3>("twist.twist.linear")?;
    let angular = c.f64s::<3>("twist.twist.angular")?;
    c.skip_f64s(36, "twist.covariance")?;
    Ok(OdomMsg { header, child_frame_id, position, orientation, linear, angular })
}

/// `geometry_msgs/TransformStamped`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct TransformMsg {
    pub header: Header,
    pub child_frame_id: String,
    pub translation: [f64; 3],
    /// `x, y, z, w`.
    pub rotation: [f64; 4],
}

/// The fewest bytes one serialized `TransformStamped` takes (empty frame names, no padding, no ROS 1 `seq`).
const MIN_TRANSFORM_BYTES: u64 = 8 + 4 + 4 + 7 * 8;

/// Decodes a `tf2_msgs/TFMessage` (a sequence of `TransformStamped`).
pub(crate) fn tf_message(data: &[u8], encoding: Encoding) -> Result<Vec<TransformMsg>> {
    let mut c = Cursor::new(data, encoding)?;
    let n = c.count("transforms", MIN_TRANSFORM_BYTES)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let header = header(&mut c)?;
        let child_frame_id = c.string("transforms[].child_frame_id")?;
        let translation = c.f64s::<3>("transforms[].transform.translation")?;
        let rotation = c.f64s::<4>("transforms[].transform.rotation")?;
        out.push(TransformMsg { header, child_frame_id, translation, rotation });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Builds messages field by field in either serialization, aligning as CDR does.
    struct Writer {
        buf: Vec<u8>,
        origin: usize,
        little: bool,
        cdr: bool,
    }

    impl Writer {
        fn ros1() -> Self {
            Self { buf: Vec::new(), origin: 0, little: true, cdr: false }
        }
        fn cdr(little: bool) -> Self {
            Self { buf: vec![0, u8::from(little), 0, 0], origin: 4, little, cdr: true }
        }
        fn pad(&mut self, n: usize) {
            if self.cdr {
                while !(self.buf.len() - self.origin).is_multiple_of(n) {
                    self.buf.push(0xAA);
                }
            }
        }
        fn u32(&mut self, v: u32) -> &mut Self {
            self.pad(4);
            self.buf.extend(if self.little { v.to_le_bytes() } else { v.to_be_bytes() });
            self
        }
        fn i32(&mut self, v: i32) -> &mut Self {
            self.u32(v as u32)
        }
        fn f32(&mut self, v: f32) -> &mut Self {
            self.u32(v.to_bits())
        }
        fn f64(&mut self, v: f64) -> &mut Self {
            self.pad(8);
            self.buf.extend(if self.little { v.to_le_bytes() } else { v.to_be_bytes() });
            self
        }
        fn string(&mut self, s: &str) -> &mut Self {
            if self.cdr {
                self.u32(s.len() as u32 + 1);
                self.buf.extend(s.as_bytes());
                self.buf.push(0);
            } else {
                self.u32(s.len() as u32);
                self.buf.extend(s.as_bytes());
            }
            self
        }
        fn header(&mut self, sec: u32, nsec: u32, frame: &str) -> &mut Self {
            if self.cdr {
                self.i32(sec as i32).u32(nsec).string(frame)
            } else {
                self.u32(7).u32(sec).u32(nsec).string(frame)
            }
        }
    }

    fn scan_bytes(w: &mut Writer, frame: &str) -> Vec<u8> {
        w.header(100, 250_000_000, frame);
        w.f32(-1.5).f32(1.5).f32(1.5).f32(0.01).f32(0.1).f32(0.2).f32(30.0);
        w.u32(3).f32(1.0).f32(f32::NAN).f32(2.5);
        w.u32(1).f32(77.0);
        w.buf.clone()
    }

    fn check_scan(s: &ScanMsg, frame: &str) {
        assert_eq!(s.header, Header { stamp: 100.25, frame_id: frame.into() });
        assert_eq!((s.angle_min, s.angle_max, s.angle_increment), (-1.5, 1.5, 1.5));
        assert_eq!((s.range_min, s.range_max), (0.2, 30.0));
        assert_eq!(s.ranges.len(), 3);
        assert_eq!((s.ranges[0], s.ranges[2]), (1.0, 2.5));
        assert!(s.ranges[1].is_nan());
    }

    #[test]
    fn laser_scan_in_every_serialization() {
        // Frame names of odd and even lengths move every later field off its alignment.
        for frame in ["laser", "base_scan", "ab", ""] {
            let b = scan_bytes(&mut Writer::ros1(), frame);
            check_scan(&laser_scan(&b, Encoding::Ros1).unwrap(), frame);
            for little in [true, false] {
                let b = scan_bytes(&mut Writer::cdr(little), frame);
                check_scan(&laser_scan(&b, Encoding::Cdr).unwrap(), frame);
            }
        }
    }

    #[test]
    fn ros1_scan_layout_is_exact() {
        let b = scan_bytes(&mut Writer::ros1(), "l");
        // seq 4 + stamp 8 + "l" 5 + 7 floats 28 + ranges 4+12 + intensities 4+4.
        assert_eq!(b.len(), 4 + 8 + 5 + 28 + 16 + 8);
        let s = laser_scan(&b, Encoding::Ros1).unwrap();
        assert_eq!(s.header.frame_id, "l");
    }

    fn odom_bytes(w: &mut Writer, frame: &str, child: &str) -> Vec<u8> {
        w.header(5, 500, frame).string(child);
        w.f64(1.0).f64(2.0).f64(3.0);
        w.f64(0.0).f64(0.0).f64(0.5f64.sin()).f64(0.5f64.cos());
        for i in 0..36 {
            w.f64(1000.0 + f64::from(i));
        }
        w.f64(0.7).f64(0.0).f64(0.0).f64(0.0).f64(0.0).f64(-0.3);
        for i in 0..36 {
            w.f64(2000.0 + f64::from(i));
        }
        w.buf.clone()
    }

    #[test]
    fn odometry_skips_both_covariances() {
        for (frame, child) in [("odom", "base_link"), ("o", "base_footprint"), ("odom_x", "b")] {
            let check = |o: OdomMsg| {
                assert_eq!(o.header, Header { stamp: 5.0 + 500e-9, frame_id: frame.into() });
                assert_eq!(o.child_frame_id, child);
                assert_eq!(o.position, [1.0, 2.0, 3.0]);
                assert_eq!(o.orientation, [0.0, 0.0, 0.5f64.sin(), 0.5f64.cos()]);
                assert_eq!(o.linear, [0.7, 0.0, 0.0]);
                assert_eq!(o.angular, [0.0, 0.0, -0.3]);
            };
            check(odometry(&odom_bytes(&mut Writer::ros1(), frame, child), Encoding::Ros1).unwrap());
            for little in [true, false] {
                check(odometry(&odom_bytes(&mut Writer::cdr(little), frame, child), Encoding::Cdr).unwrap());
            }
        }
    }

    #[test]
    fn odometry_cut_before_the_twist_covariance_is_an_error() {
        let b = odom_bytes(&mut Writer::cdr(true), "odom", "base_link");
        let err = odometry(&b[..b.len() - 8], Encoding::Cdr).unwrap_err();
        assert!(matches!(err, BagErrorKind::Truncated { field: "twist.covariance", .. }), "{err}");
    }

    fn tf_bytes(w: &mut Writer) -> Vec<u8> {
        w.u32(2);
        w.header(1, 0, "odom").string("base_footprint");
        w.f64(1.0).f64(2.0).f64(0.0).f64(0.0).f64(0.0).f64(0.0).f64(1.0);
        w.header(2, 1, "base_footprint").string("laser");
        w.f64(0.1).f64(0.0).f64(0.3).f64(1.0).f64(0.0).f64(0.0).f64(0.0);
        w.buf.clone()
    }

    #[test]
    fn tf_message_in_every_serialization() {
        let check = |t: Vec<TransformMsg>| {
            assert_eq!(t.len(), 2);
            assert_eq!(t[0].header, Header { stamp: 1.0, frame_id: "odom".into() });
            assert_eq!(t[0].child_frame_id, "base_footprint");
            assert_eq!(t[0].translation, [1.0, 2.0, 0.0]);
            assert_eq!(t[1].header.frame_id, "base_footprint");
            assert_eq!(t[1].header.stamp, 2.0 + 1e-9);
            assert_eq!(t[1].child_frame_id, "laser");
            assert_eq!(t[1].rotation, [1.0, 0.0, 0.0, 0.0]);
        };
        check(tf_message(&tf_bytes(&mut Writer::ros1()), Encoding::Ros1).unwrap());
        check(tf_message(&tf_bytes(&mut Writer::cdr(true)), Encoding::Cdr).unwrap());
        check(tf_message(&tf_bytes(&mut Writer::cdr(false)), Encoding::Cdr).unwrap());
    }

    #[test]
    fn big_endian_bytes_are_read_as_big_endian() {
        // A CDR big-endian u32 count of 1 followed by a header: the count must not read as 2^24.
        let b = tf_bytes(&mut Writer::cdr(false));
        assert_eq!(&b[..8], &[0, 0, 0, 0, 0, 0, 0, 2]);
        assert_eq!(tf_message(&b, Encoding::Cdr).unwrap().len(), 2);
    }

    #[test]
    fn huge_declared_lengths_are_refused_before_allocating() {
        for enc in [Encoding::Ros1, Encoding::Cdr] {
            let mut w = if enc == Encoding::Cdr { Writer::cdr(true) } else { Writer::ros1() };
            w.header(1, 2, "laser");
            for _ in 0..7 {
                w.f32(1.0);
            }
            w.u32(1 << 31).f32(1.0);
            let err = laser_scan(&w.buf, enc).unwrap_err();
            assert!(
                matches!(err, BagErrorKind::Truncated { field: "ranges", needed, .. } if needed == 1u64 << 33),
                "{err}"
            );
            let mut w = if enc == Encoding::Cdr { Writer::cdr(true) } else { Writer::ros1() };
            w.u32(u32::MAX);
            assert!(matches!(tf_message(&w.buf, enc), Err(BagErrorKind::Truncated { field: "transforms", .. })));
            let mut w = if enc == Encoding::Cdr { Writer::cdr(true) } else { Writer::ros1() };
            w.header(1, 2, "");
            w.u32(u32::MAX);
            assert!(matches!(odometry(&w.buf, enc), Err(BagErrorKind::Truncated { field: "child_frame_id", .. })));
        }
    }

    #[test]
    fn every_prefix_of_a_message_is_an_error_not_a_panic() {
        let b = odom_bytes(&mut Writer::cdr(true), "odom", "base");
        for cut in 0..b.len() {
            assert!(odometry(&b[..cut], Encoding::Cdr).is_err(), "cut {cut}");
        }
        let b = scan_bytes(&mut Writer::ros1(), "laser");
        for cut in 0..b.len() {
            assert!(laser_scan(&b[..cut], Encoding::Ros1).is_err(), "cut {cut}");
        }
        let b = tf_bytes(&mut Writer::cdr(false));
        for cut in 0..b.len() {
            assert!(tf_message(&b[..cut], Encoding::Cdr).is_err(), "cut {cut}");
        }
    }

    #[test]
    fn bad_encapsulation_and_bad_utf8() {
        let err = laser_scan(&[0, 3, 0, 0, 1, 2, 3, 4], Encoding::Cdr).unwrap_err();
        assert!(matches!(err, BagErrorKind::Unsupported(_)), "{err}");
        let mut w = Writer::ros1();
        w.u32(0).u32(1).u32(2).u32(2);
        w.buf.extend([0xff, 0xfe]);
        let err = odometry(&w.buf, Encoding::Ros1).unwrap_err();
        assert!(err.to_string().contains("header.frame_id"), "{err}");
    }

    #[test]
    fn cdr_empty_string_with_zero_length_is_accepted() {
        let mut w = Writer::cdr(true);
        w.i32(3).u32(0).u32(0);
        w.u32(0);
        let mut c = Cursor::new(&w.buf, Encoding::Cdr).unwrap();
        let h = header(&mut c).unwrap();
        assert_eq!(h, Header { stamp: 3.0, frame_id: String::new() });
        assert_eq!(c.string("child").unwrap(), "");
    }
}
