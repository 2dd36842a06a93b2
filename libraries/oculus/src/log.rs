//! `.oculus` log files, as the Oculus ViewPoint viewer records them.
//!
//! Sources:
//! - Blueprint Subsea's Oculus Viewer `RmLogger.cpp` (GPL, in the search
//!   index; repository not identified): `s_fileHeader = 0x11223344`,
//!   `s_itemHeader = 0xaabbccdd`, `s_source = "Oculus"`, file `version` 1,
//!   `time = msecsSinceEpoch / 1000.0`, one `RmLogItem` then the payload per
//!   record, `compression` 1 = `qCompress` (payload then compressed).
//! - `ENSTABretagneRobotics/oculus_driver`, `include/oculus_driver/Recorder.h`
//!   (`RmLogHeader` / `RmLogItem` "taken as-is from Blueprint SDK", the
//!   `RecordTypes` enum, *not* packed) and `src/Recorder.cpp` (an
//!   `rt_oculusSonar` record holds the whole network message, header
//!   included; reader refuses `encryption` != 0).
//! - The `bps_oculus` Python package (in the search index; repository not
//!   identified): `struct` formats `'<2I16s2H4xqd'` (48 bytes) and
//!   `'<2I2H4xdH2x2I4x'` (40 bytes, "need the byte padding"), which confirm
//!   the structs are naturally aligned (x86-64 C layout), not packed.
//!
//! `RmLogHeader`, 48 bytes, little-endian, natural alignment:
//!
//! | offset | type | field |
//! |---:|---|---|
//! | 0 | u32 | `fileHeader` (0x11223344) |
//! | 4 | u32 | `sizeHeader` (48) |
//! | 8 | char\[16\] | `source` ("Oculus") |
//! | 24 | u16 | `version` (1) |
//! | 26 | u16 | `encryption` (0 = none) |
//! | 28 | 4 pad | |
//! | 32 | i64 | `key` |
//! | 40 | f64 | `time` (s since the Unix epoch) |
//!
//! `RmLogItem`, 40 bytes:
//!
//! | offset | type | field |
//! |---:|---|---|
//! | 0 | u32 | `itemHeader` (0xaabbccdd) |
//! | 4 | u32 | `sizeHeader` (40) |
//! | 8 | u16 | `type` ([`record_type`]) |
//! | 10 | u16 | `version` |
//! | 12 | 4 pad | |
//! | 16 | f64 | `time` (s since the Unix epoch, ms resolution) |
//! | 24 | u16 | `compression` (0 none, 1 qCompress) |
//! | 26 | 2 pad | |
//! | 28 | u32 | `originalSize` |
//! | 32 | u32 | `payloadSize` (bytes that follow) |
//! | 36 | 4 pad | |
//!
//! The reader honours a `sizeHeader` larger than 48 / 40 by skipping the
//! extra bytes. A record with `compression` 1 is inflated as Qt's
//! `qUncompress` reads `qCompress`: a 4-byte big-endian length of the
//! data, then a zlib stream; the inflated size is capped by the reader's
//! record cap (a bomb is an error, not an allocation).

use std::io::{Read, Write};

use crate::wire::{put_f64, put_i64, put_u16, put_u32, Reader};
use crate::{MessageHeader, OculusError};

/// `RmLogHeader.fileHeader`.
pub const LOG_FILE_MAGIC: u32 = 0x1122_3344;
/// `RmLogItem.itemHeader`.
pub const LOG_ITEM_MAGIC: u32 = 0xaabb_ccdd;
/// Default cap on one record's `payloadSize`: 64 MiB.
pub const DEFAULT_MAX_RECORD: u32 = 64 * 1024 * 1024;

/// `RecordTypes` (oculus_driver `Recorder.h`, same values in `bps_oculus`).
pub mod record_type {
    /// RmSettingsLogger packet.
    pub const SETTINGS: u16 = 1;
    /// Raw serial string; `version` holds the port number.
    pub const SERIAL_PORT: u16 = 2;
    /// Raw Oculus sonar data: one network message, header included.
    pub const OCULUS_SONAR: u16 = 10;
    pub const BLUEVIEW_SONAR: u16 = 11;
    pub const RAW_VIDEO: u16 = 12;
    pub const H264_VIDEO: u16 = 13;
    pub const AP_BATTERY: u16 = 14;
    pub const AP_MISSION_PROGRESS: u16 = 15;
    pub const NORTEK_DVL: u16 = 16;
    pub const AP_NAV_DATA: u16 = 17;
    pub const AP_DVL_DATA: u16 = 18;
    pub const AP_AHRS_DATA: u16 = 19;
    pub const AP_SONAR_HEADER: u16 = 20;
    pub const RAW_SONAR_IMAGE: u16 = 21;
    pub const AHRS_MT_DATA2: u16 = 22;
    pub const AP_VEHICLE_INFO: u16 = 23;
    pub const AP_MARKER: u16 = 24;
    pub const AP_GEO_IMAGE_HEADER: u16 = 25;
    pub const AP_GEO_IMAGE_DATA: u16 = 26;
    pub const SBG_DATA: u16 = 30;
    /// Oculus view information.
    pub const OC_VIEW_INFO: u16 = 500;
    /// oculus_driver's own timestamp record (not a Blueprint type).
    pub const OCULUS_SONAR_STAMP: u16 = 1010;
}

/// Reads a header's first `u32`, which must be `expected`.
fn magic(r: &mut Reader<'_>, expected: u32, what: &'static str) -> Result<u32, OculusError> {
    let found = r.u32()?;
    if found != expected {
        return Err(OculusError::BadLogMagic {
            what,
            found,
            expected,
        });
    }
    Ok(found)
}

/// `RmLogHeader`, the file header.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogFileHeader {
    pub file_header: u32,
    pub size_header: u32,
    pub source: [u8; 16],
    pub version: u16,
    pub encryption: u16,
    pub key: i64,
    /// File creation, seconds since the Unix epoch.
    pub time_s: f64,
}

impl LogFileHeader {
    /// `sizeof(RmLogHeader)`.
    pub const SIZE: usize = 48;

    /// The header ViewPoint writes: source "Oculus", version 1, unencrypted.
    pub fn new(time_s: f64) -> Self {
        let mut source = [0u8; 16];
        source[..6].copy_from_slice(b"Oculus");
        Self {
            file_header: LOG_FILE_MAGIC,
            size_header: Self::SIZE as u32,
            source,
            version: 1,
            encryption: 0,
            key: 0,
            time_s,
        }
    }

    /// Parses the 48 bytes (magic checked).
    pub fn parse(buf: &[u8]) -> Result<Self, OculusError> {
        let mut r = Reader::new(buf, "RmLogHeader");
        let file_header = magic(&mut r, LOG_FILE_MAGIC, "log file header")?;
        let size_header = r.u32()?;
        let source = r.bytes::<16>()?;
        let version = r.u16()?;
        let encryption = r.u16()?;
        r.skip(4)?;
        let key = r.i64()?;
        let time_s = r.f64()?;
        Ok(Self {
            file_header,
            size_header,
            source,
            version,
            encryption,
            key,
            time_s,
        })
    }

    /// The 48 bytes.
    pub fn write_to(&self, out: &mut Vec<u8>) {
        put_u32(out, self.file_header);
        put_u32(out, self.size_header);
        out.extend_from_slice(&self.source);
        put_u16(out, self.version);
        put_u16(out, self.encryption);
        out.extend_from_slice(&[0; 4]);
        put_i64(out, self.key);
        put_f64(out, self.time_s);
    }

    /// `source` up to its first NUL.
    pub fn source_str(&self) -> String {
        let end = self.source.iter().position(|b| *b == 0).unwrap_or(16);
        String::from_utf8_lossy(&self.source[..end]).into_owned()
    }
}

/// `RmLogItem`, the header of one record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogItemHeader {
    pub item_header: u32,
    pub size_header: u32,
    /// [`record_type`].
    pub record_type: u16,
    pub version: u16,
    /// Seconds since the Unix epoch.
    pub time_s: f64,
    pub compression: u16,
    pub original_size: u32,
    pub payload_size: u32,
}

impl LogItemHeader {
    /// `sizeof(RmLogItem)`.
    pub const SIZE: usize = 40;

    /// An uncompressed item header for `payload_size` bytes.
    pub fn new(record_type: u16, version: u16, time_s: f64, payload_size: u32) -> Self {
        Self {
            item_header: LOG_ITEM_MAGIC,
            size_header: Self::SIZE as u32,
            record_type,
            version,
            time_s,
            compression: 0,
            original_size: payload_size,
            payload_size,
        }
    }

    /// Parses the 40 bytes (magic checked).
    pub fn parse(buf: &[u8]) -> Result<Self, OculusError> {
        let mut r = Reader::new(buf, "RmLogItem");
        let item_header = magic(&mut r, LOG_ITEM_MAGIC, "log item header")?;
        let size_header = r.u32()?;
        let record_type = r.u16()?;
        let version = r.u16()?;
        r.skip(4)?;
        let time_s = r.f64()?;
        let compression = r.u16()?;
        r.skip(2)?;
        let original_size = r.u32()?;
        let payload_size = r.u32()?;
        Ok(Self {
            item_header,
            size_header,
            record_type,
            version,
            time_s,
            compression,
            original_size,
            payload_size,
        })
    }

    /// The 40 bytes.
    pub fn write_to(&self, out: &mut Vec<u8>) {
        put_u32(out, self.item_header);
        put_u32(out, self.size_header);
        put_u16(out, self.record_type);
        put_u16(out, self.version);
        out.extend_from_slice(&[0; 4]);
        put_f64(out, self.time_s);
        put_u16(out, self.compression);
        out.extend_from_slice(&[0; 2]);
        put_u32(out, self.original_size);
        put_u32(out, self.payload_size);
        out.extend_from_slice(&[0; 4]);
    }
}

/// One record of the file.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRecord {
    pub item: LogItemHeader,
    /// The record's data: the `item.payload_size` bytes of the file, or,
    /// for a qCompress'ed sonar record (`item.compression` 1, type
    /// `OCULUS_SONAR`), those bytes inflated (other records stay as
    /// stored).
    pub payload: Vec<u8>,
}

/// `compression` of a qCompress'ed record.
pub const QCOMPRESS: u16 = 1;

/// Qt's `qUncompress`: `data` = 4-byte big-endian length, then a zlib
/// stream; at most `cap` bytes come out.
pub fn q_uncompress(data: &[u8], cap: usize) -> Result<Vec<u8>, OculusError> {
    let bad = |reason: String| OculusError::LogInflate { reason };
    let Some((len, z)) = data.split_first_chunk::<4>() else {
        return Err(bad(format!("{} bytes, no 4-byte length", data.len())));
    };
    let len = u32::from_be_bytes(*len) as usize;
    // qCompress of nothing: the length 0 and no stream.
    if len == 0 && z.is_empty() {
        return Ok(Vec::new());
    }
    if len > cap {
        return Err(bad(format!("says {len} bytes, over the cap of {cap}")));
    }
    let out = miniz_oxide::inflate::decompress_to_vec_zlib_with_limit(z, len.max(1))
        .map_err(|e| bad(format!("zlib: {:?}", e.status)))?;
    if out.len() != len {
        return Err(bad(format!("inflates to {} bytes, says {len}", out.len())));
    }
    Ok(out)
}

impl LogRecord {
    /// For an `rt_oculusSonar` record: the network message it holds;
    /// `None` for other record types.
    pub fn oculus_message(&self) -> Option<Result<(MessageHeader, &[u8]), OculusError>> {
        if self.item.record_type != record_type::OCULUS_SONAR {
            return None;
        }
        if self.item.compression > QCOMPRESS {
            return Some(Err(OculusError::LogCompressed {
                found: self.item.compression,
            }));
        }
        Some(MessageHeader::parse(&self.payload).and_then(|h| {
            let end = MessageHeader::SIZE as u64 + u64::from(h.payload_size);
            let end = usize::try_from(end).unwrap_or(usize::MAX);
            self.payload
                .get(MessageHeader::SIZE..end)
                .map(|p| (h, p))
                .ok_or(OculusError::Truncated {
                    what: "oculus message in log record",
                    needed: end,
                    found: self.payload.len(),
                })
        }))
    }
}

/// A recorded Oculus message with its log timestamp.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedMessage {
    /// `RmLogItem.time`, seconds since the Unix epoch.
    pub time_s: f64,
    pub header: MessageHeader,
    pub payload: Vec<u8>,
}

/// Reads `n` bytes or up to EOF; returns how many were read.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> Result<usize, OculusError> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(n)
}

fn skip_bytes<R: Read>(r: &mut R, n: u64, what: &'static str) -> Result<(), OculusError> {
    let got = std::io::copy(&mut r.take(n), &mut std::io::sink())?;
    if got < n {
        return Err(OculusError::Truncated {
            what,
            needed: usize::try_from(n).unwrap_or(usize::MAX),
            found: usize::try_from(got).unwrap_or(usize::MAX),
        });
    }
    Ok(())
}

/// Records out of a `.oculus` file. As an iterator it yields
/// `Result<LogRecord>` and stops after the first error.
pub struct LogReader<R: Read> {
    inner: R,
    header: LogFileHeader,
    max_record: u32,
    done: bool,
}

impl<R: Read> LogReader<R> {
    /// Reads and checks the file header (magic, `sizeHeader` >= 48,
    /// `encryption` 0).
    pub fn new(mut inner: R) -> Result<Self, OculusError> {
        let mut b = [0u8; LogFileHeader::SIZE];
        let n = read_full(&mut inner, &mut b)?;
        if n < b.len() {
            return Err(OculusError::Truncated {
                what: "RmLogHeader",
                needed: b.len(),
                found: n,
            });
        }
        let header = LogFileHeader::parse(&b)?;
        if (header.size_header as usize) < LogFileHeader::SIZE {
            return Err(OculusError::InvalidField {
                field: "RmLogHeader.sizeHeader",
                found: u64::from(header.size_header),
                expected: ">= 48",
            });
        }
        if header.encryption != 0 {
            return Err(OculusError::LogEncrypted {
                found: header.encryption,
            });
        }
        skip_bytes(
            &mut inner,
            u64::from(header.size_header) - LogFileHeader::SIZE as u64,
            "RmLogHeader (sizeHeader)",
        )?;
        Ok(Self {
            inner,
            header,
            max_record: DEFAULT_MAX_RECORD,
            done: false,
        })
    }

    /// Sets the cap on one record's `payloadSize` (default 64 MiB).
    pub fn with_max_record(mut self, max_record: u32) -> Self {
        self.max_record = max_record;
        self
    }

    /// The file header.
    pub fn file_header(&self) -> &LogFileHeader {
        &self.header
    }

    /// The next record; `None` at a clean end of file.
    pub fn next_record(&mut self) -> Option<Result<LogRecord, OculusError>> {
        if self.done {
            return None;
        }
        let r = self.read_record();
        if !matches!(r, Some(Ok(_))) {
            self.done = true;
        }
        r
    }

    fn read_record(&mut self) -> Option<Result<LogRecord, OculusError>> {
        let mut b = [0u8; LogItemHeader::SIZE];
        let n = match read_full(&mut self.inner, &mut b) {
            Ok(n) => n,
            Err(e) => return Some(Err(e)),
        };
        if n == 0 {
            return None;
        }
        Some(self.finish_record(&b, n))
    }

    fn finish_record(
        &mut self,
        b: &[u8; LogItemHeader::SIZE],
        n: usize,
    ) -> Result<LogRecord, OculusError> {
        if n < b.len() {
            return Err(OculusError::Truncated {
                what: "RmLogItem",
                needed: b.len(),
                found: n,
            });
        }
        let item = LogItemHeader::parse(b)?;
        if (item.size_header as usize) < LogItemHeader::SIZE {
            return Err(OculusError::InvalidField {
                field: "RmLogItem.sizeHeader",
                found: u64::from(item.size_header),
                expected: ">= 40",
            });
        }
        if item.payload_size > self.max_record {
            return Err(OculusError::PayloadTooLarge {
                found: u64::from(item.payload_size),
                cap: u64::from(self.max_record),
            });
        }
        skip_bytes(
            &mut self.inner,
            u64::from(item.size_header) - LogItemHeader::SIZE as u64,
            "RmLogItem (sizeHeader)",
        )?;
        let mut payload = vec![0u8; item.payload_size as usize];
        let got = read_full(&mut self.inner, &mut payload)?;
        if got < payload.len() {
            return Err(OculusError::Truncated {
                what: "log record payload",
                needed: payload.len(),
                found: got,
            });
        }
        // Only the sonar's records are inflated: another record type that
        // does not inflate is still skipped, not the end of the log.
        if item.compression == QCOMPRESS && item.record_type == record_type::OCULUS_SONAR {
            payload = q_uncompress(&payload, self.max_record as usize)?;
        }
        Ok(LogRecord { item, payload })
    }

    /// The next recorded Oculus message (records of other types are
    /// skipped); `None` at a clean end of file.
    pub fn next_message(&mut self) -> Option<Result<LoggedMessage, OculusError>> {
        loop {
            let rec = match self.next_record()? {
                Ok(r) => r,
                Err(e) => return Some(Err(e)),
            };
            let time_s = rec.item.time_s;
            match rec.oculus_message() {
                None => continue,
                Some(Ok((header, payload))) => {
                    return Some(Ok(LoggedMessage {
                        time_s,
                        header,
                        payload: payload.to_vec(),
                    }))
                }
                Some(Err(e)) => return Some(Err(e)),
            }
        }
    }
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = Result<LogRecord, OculusError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_record()
    }
}

/// Writes a `.oculus` file (uncompressed records), e.g. for an emulator or
/// tests.
pub struct LogWriter<W: Write> {
    inner: W,
}

impl<W: Write> LogWriter<W> {
    /// Writes the file header (`LogFileHeader::new(time_s)`).
    pub fn new(mut inner: W, time_s: f64) -> Result<Self, OculusError> {
        let mut b = Vec::with_capacity(LogFileHeader::SIZE);
        LogFileHeader::new(time_s).write_to(&mut b);
        inner.write_all(&b)?;
        Ok(Self { inner })
    }

    /// Writes one record of any type.
    pub fn write_record(
        &mut self,
        record_type: u16,
        version: u16,
        time_s: f64,
        payload: &[u8],
    ) -> Result<(), OculusError> {
        let size = u32::try_from(payload.len()).map_err(|_| OculusError::PayloadTooLarge {
            found: payload.len() as u64,
            cap: u64::from(u32::MAX),
        })?;
        let mut b = Vec::with_capacity(LogItemHeader::SIZE);
        LogItemHeader::new(record_type, version, time_s, size).write_to(&mut b);
        self.inner.write_all(&b)?;
        self.inner.write_all(payload)?;
        Ok(())
    }

    /// Writes one `rt_oculusSonar` record: `message` is a whole network
    /// message, header included.
    pub fn write_message(&mut self, time_s: f64, message: &[u8]) -> Result<(), OculusError> {
        self.write_record(record_type::OCULUS_SONAR, 0, time_s, message)
    }

    /// Flushes what was written to the underlying writer.
    pub fn flush(&mut self) -> Result<(), OculusError> {
        self.inner.flush()?;
        Ok(())
    }

    /// Flushes and returns the writer.
    pub fn into_inner(mut self) -> Result<W, OculusError> {
        self.inner.flush()?;
        Ok(self.inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fire::SimpleFire2;
    use crate::ping::SimplePingResult;

    #[test]
    fn struct_sizes_and_offsets() {
        let mut b = Vec::new();
        LogFileHeader::new(1.5).write_to(&mut b);
        assert_eq!(b.len(), 48);
        assert_eq!(&b[0..4], &[0x44, 0x33, 0x22, 0x11]);
        assert_eq!(u32::from_le_bytes(b[4..8].try_into().unwrap()), 48);
        assert_eq!(&b[8..14], b"Oculus");
        assert_eq!(u16::from_le_bytes(b[24..26].try_into().unwrap()), 1);
        assert_eq!(f64::from_le_bytes(b[40..48].try_into().unwrap()), 1.5);
        let mut i = Vec::new();
        let mut it = LogItemHeader::new(10, 3, 2.5, 77);
        it.original_size = 99;
        it.write_to(&mut i);
        assert_eq!(i.len(), 40);
        assert_eq!(&i[0..4], &[0xdd, 0xcc, 0xbb, 0xaa]);
        assert_eq!(u16::from_le_bytes(i[8..10].try_into().unwrap()), 10);
        assert_eq!(u16::from_le_bytes(i[10..12].try_into().unwrap()), 3);
        assert_eq!(f64::from_le_bytes(i[16..24].try_into().unwrap()), 2.5);
        assert_eq!(u32::from_le_bytes(i[28..32].try_into().unwrap()), 99);
        assert_eq!(u32::from_le_bytes(i[32..36].try_into().unwrap()), 77);
        assert_eq!(LogItemHeader::parse(&i).unwrap(), it);
        assert_eq!(LogFileHeader::parse(&b).unwrap().source_str(), "Oculus");
    }

    #[test]
    fn write_then_read() {
        let fire = SimpleFire2::default().encode(1, 2);
        let image = [7u8; 6];
        let ping = SimplePingResult {
            n_ranges: 2,
            n_beams: 3,
            bearings_centideg: vec![-100, 0, 100],
            image: &image,
            ..Default::default()
        }
        .encode_v2(3, 4);
        let mut w = LogWriter::new(Vec::new(), 100.0).unwrap();
        w.write_message(100.25, &fire).unwrap();
        w.write_record(record_type::SETTINGS, 0, 100.3, b"x=1")
            .unwrap();
        w.write_message(100.5, &ping).unwrap();
        let bytes = w.into_inner().unwrap();

        let mut r = LogReader::new(&bytes[..]).unwrap();
        assert_eq!(r.file_header().time_s, 100.0);
        let m1 = r.next_message().unwrap().unwrap();
        assert_eq!(m1.time_s, 100.25);
        assert_eq!(m1.header.msg_id, crate::msg_id::SIMPLE_FIRE);
        let m2 = r.next_message().unwrap().unwrap();
        assert_eq!(m2.time_s, 100.5);
        let p = SimplePingResult::parse(&m2.header, &m2.payload).unwrap();
        assert_eq!(p.image, &image);
        assert!(r.next_message().is_none());

        let recs: Vec<_> = LogReader::new(&bytes[..])
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(recs.len(), 3);
        assert_eq!(recs[1].payload, b"x=1");
        assert!(recs[1].oculus_message().is_none());

        // Truncated at every length: never a panic, an error or a clean end.
        for cut in 0..bytes.len() {
            match LogReader::new(&bytes[..cut]) {
                Err(_) => assert!(cut < 48),
                Ok(r) => {
                    let v: Vec<_> = r.collect();
                    let full = [48, 48 + 40 + fire.len(), 48 + 80 + fire.len() + 3];
                    if full.contains(&cut) {
                        assert!(v.iter().all(|x| x.is_ok()));
                    } else {
                        assert!(v.last().unwrap().is_err(), "cut {cut}");
                    }
                }
            }
        }
    }

    #[test]
    fn bad_magic_encrypted_compressed() {
        let mut b = Vec::new();
        LogFileHeader::new(0.0).write_to(&mut b);
        let mut bad = b.clone();
        bad[0] = 0;
        assert!(matches!(
            LogReader::new(&bad[..]),
            Err(OculusError::BadLogMagic { .. })
        ));
        let mut enc = b.clone();
        enc[26] = 1;
        assert!(matches!(
            LogReader::new(&enc[..]),
            Err(OculusError::LogEncrypted { found: 1 })
        ));

        // A qCompress'ed record that does not inflate, and a compression
        // that is not qCompress.
        let mut f = b.clone();
        let mut it = LogItemHeader::new(record_type::OCULUS_SONAR, 0, 1.0, 2);
        it.compression = 1;
        it.write_to(&mut f);
        f.extend_from_slice(&[1, 2]);
        let mut r = LogReader::new(&f[..]).unwrap();
        assert!(matches!(
            r.next_message(),
            Some(Err(OculusError::LogInflate { .. }))
        ));
        assert!(r.next_message().is_none());
        let mut f = b.clone();
        let mut it = LogItemHeader::new(record_type::OCULUS_SONAR, 0, 1.0, 0);
        it.compression = 7;
        it.write_to(&mut f);
        let mut r = LogReader::new(&f[..]).unwrap();
        assert!(matches!(
            r.next_message(),
            Some(Err(OculusError::LogCompressed { found: 7 }))
        ));

        let mut g = b.clone();
        LogItemHeader::new(record_type::OCULUS_SONAR, 0, 1.0, 100).write_to(&mut g);
        let mut r = LogReader::new(&g[..]).unwrap().with_max_record(99);
        assert!(matches!(
            r.next_record(),
            Some(Err(OculusError::PayloadTooLarge {
                found: 100,
                cap: 99
            }))
        ));
    }

    /// A record written as the viewer's qCompress writes it (4-byte
    /// big-endian length, then zlib) reads back as the message; a length
    /// over the record cap is refused before inflating.
    #[test]
    fn qcompressed_records_are_inflated() {
        let msg = {
            let mut m = MessageHeader::new(0, 0, 0x23, 2, 300).to_bytes().to_vec();
            m.extend((0..300u32).map(|i| (i % 7) as u8));
            m
        };
        let mut z = (msg.len() as u32).to_be_bytes().to_vec();
        z.extend(miniz_oxide::deflate::compress_to_vec_zlib(&msg, 6));
        let mut f = Vec::new();
        LogFileHeader::new(1.7e9).write_to(&mut f);
        let mut it = LogItemHeader::new(record_type::OCULUS_SONAR, 0, 1.7e9 + 1.0, z.len() as u32);
        it.compression = QCOMPRESS;
        it.write_to(&mut f);
        f.extend_from_slice(&z);
        let m = LogReader::new(&f[..])
            .unwrap()
            .next_message()
            .unwrap()
            .unwrap();
        assert_eq!((m.header.msg_id, m.payload.len()), (0x23, 300));
        assert_eq!(m.payload[..], msg[MessageHeader::SIZE..]);
        let e = q_uncompress(&z, 100).unwrap_err();
        assert!(e.to_string().contains("over the cap"), "{e}");
        // qCompress of nothing is 4 zero bytes.
        assert_eq!(q_uncompress(&[0, 0, 0, 0], 100).unwrap(), Vec::<u8>::new());
    }
}
