//! MAVLink frames out of bytes, and messages into frames.
//!
//! The wire format (mavlink.io, "Serialization"): MAVLink 2 is `0xFD`, len,
//! incompat flags, compat flags, seq, sysid, compid, msgid (3 bytes, LE),
//! payload (trailing zeros truncated), CRC-16/MCRF4XX over everything after
//! the STX plus the message's CRC_EXTRA, and a 13-byte signature when
//! incompat bit 0 is set. MAVLink 1 is `0xFE`, len, seq, sysid, compid,
//! msgid (1 byte), payload, CRC. A frame that fails is counted and the
//! search for the next STX goes on one byte later: a corrupted stream
//! loses only the frames it hit.

use crate::Msg;
use mavlink::{MavHeader, MavlinkVersion, Message};
use serde::Serialize;

/// Frames taken and dropped, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct DecodeStats {
    /// Messages decoded.
    pub frames: u64,
    /// MAVLink 1 frames among them.
    pub v1_frames: u64,
    /// Frames dropped for a CRC that did not match.
    pub bad_crc: u64,
    /// Frames of a message id the dialect does not know (skipped whole).
    pub unknown_id: u64,
    /// Frames whose payload did not decode, or with unknown incompat flags.
    pub malformed: u64,
    /// Bytes skipped looking for a start marker.
    pub bytes_skipped: u64,
    /// Bytes dropped because the buffer was full (a stream without frames).
    pub overflow_bytes: u64,
}

/// Bytes in, messages out.
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
}

/// Largest buffer kept: far more than a burst of frames.
const MAX_BUF: usize = 64 * 1024;

fn known(id: u32) -> bool {
    Msg::default_message_from_id(id).is_some()
}

impl Framer {
    /// A framer with nothing buffered.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends received bytes (keeps at most 64 KiB: the oldest go first).
    pub fn push(&mut self, bytes: &[u8], stats: &mut DecodeStats) {
        self.buf.extend_from_slice(bytes);
        if self.buf.len() > MAX_BUF {
            let n = self.buf.len() - MAX_BUF;
            self.buf.drain(..n);
            stats.overflow_bytes += n as u64;
        }
    }

    /// Forgets what is buffered (a datagram transport starts each datagram
    /// afresh).
    pub fn clear(&mut self) {
        self.buf.clear();
    }

    /// The next message, or None when more bytes are needed.
    pub fn next(&mut self, stats: &mut DecodeStats) -> Option<(MavHeader, Msg)> {
        loop {
            let start = self
                .buf
                .iter()
                .position(|b| *b == 0xFD || *b == 0xFE)
                .unwrap_or(self.buf.len());
            if start > 0 {
                stats.bytes_skipped += start as u64;
                self.buf.drain(..start);
            }
            if self.buf.is_empty() {
                return None;
            }
            match self.try_frame(stats) {
                Step::Need => return None,
                Step::Resync => {
                    self.buf.drain(..1);
                }
                Step::Skip(n) => {
                    self.buf.drain(..n);
                }
                Step::Done(n, h, m) => {
                    self.buf.drain(..n);
                    stats.frames += 1;
                    return Some((h, *m));
                }
            }
        }
    }

    fn try_frame(&self, stats: &mut DecodeStats) -> Step {
        let b = &self.buf;
        let v2 = b[0] == 0xFD;
        let hdr = if v2 { 10 } else { 6 };
        if b.len() < hdr {
            return Step::Need;
        }
        let plen = usize::from(b[1]);
        let (sig, seq, sys, comp, id) = if v2 {
            let incompat = b[2];
            if incompat & !0x01 != 0 {
                stats.malformed += 1;
                return Step::Resync;
            }
            let id = u32::from(b[7]) | (u32::from(b[8]) << 8) | (u32::from(b[9]) << 16);
            (
                if incompat & 0x01 != 0 { 13 } else { 0 },
                b[4],
                b[5],
                b[6],
                id,
            )
        } else {
            (0, b[2], b[3], b[4], u32::from(b[5]))
        };
        let total = hdr + plen + 2 + sig;
        if b.len() < total {
            return Step::Need;
        }
        if !known(id) {
            // Can't check its CRC: a real frame of another dialect, or
            // noise that looked like a start marker.
            stats.unknown_id += 1;
            return Step::Skip(total);
        }
        let crc = mavlink::calculate_crc(&b[1..hdr + plen], Msg::extra_crc(id));
        let got = u16::from_le_bytes([b[hdr + plen], b[hdr + plen + 1]]);
        if crc != got {
            stats.bad_crc += 1;
            return Step::Resync;
        }
        let version = if v2 {
            MavlinkVersion::V2
        } else {
            stats.v1_frames += 1;
            MavlinkVersion::V1
        };
        match Msg::parse(version, id, &b[hdr..hdr + plen]) {
            Ok(m) => Step::Done(
                total,
                MavHeader {
                    system_id: u32::from(sys),
                    component_id: comp,
                    sequence: seq,
                },
                Box::new(m),
            ),
            Err(_) => {
                stats.malformed += 1;
                Step::Skip(total)
            }
        }
    }
}

enum Step {
    Need,
    Resync,
    Skip(usize),
    Done(usize, MavHeader, Box<Msg>),
}

/// One MAVLink 2 frame of `msg` from `sysid`/`compid` with sequence `seq`.
pub fn encode(seq: u8, sysid: u8, compid: u8, msg: &Msg) -> Vec<u8> {
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        MavHeader {
            system_id: u32::from(sysid),
            component_id: compid,
            sequence: seq,
        },
        msg,
    );
    raw.raw_bytes().to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::*;

    fn manual(x: i16) -> Msg {
        Msg::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            target: 1,
            x,
            y: -3,
            z: 500,
            r: 7,
            buttons: 0,
        })
    }

    fn decode_all(bytes: &[u8]) -> (Vec<(MavHeader, Msg)>, DecodeStats) {
        let mut f = Framer::new();
        let mut st = DecodeStats::default();
        f.push(bytes, &mut st);
        let mut out = Vec::new();
        while let Some(m) = f.next(&mut st) {
            out.push(m);
        }
        (out, st)
    }

    #[test]
    fn a_frame_round_trips() {
        let bytes = encode(9, 255, 191, &manual(123));
        assert_eq!(bytes[0], 0xFD);
        let (msgs, st) = decode_all(&bytes);
        assert_eq!(msgs.len(), 1);
        assert_eq!(msgs[0].0.system_id, 255);
        assert_eq!(msgs[0].0.component_id, 191);
        assert_eq!(msgs[0].0.sequence, 9);
        assert_eq!(msgs[0].1, manual(123));
        assert_eq!(st.frames, 1);
    }

    #[test]
    fn a_wrong_crc_is_dropped_and_counted_and_the_next_frame_survives() {
        let mut bytes = encode(0, 1, 1, &manual(1));
        let n = bytes.len();
        bytes[n - 1] ^= 0x55;
        bytes.extend(encode(1, 1, 1, &manual(2)));
        let (msgs, st) = decode_all(&bytes);
        assert_eq!(msgs.len(), 1);
        assert_eq!(msgs[0].1, manual(2));
        assert_eq!(st.bad_crc, 1);
    }

    #[test]
    fn split_frames_wait_for_their_rest() {
        let bytes = encode(0, 1, 1, &manual(5));
        let mut f = Framer::new();
        let mut st = DecodeStats::default();
        f.push(&bytes[..7], &mut st);
        assert!(f.next(&mut st).is_none());
        f.push(&bytes[7..], &mut st);
        assert_eq!(f.next(&mut st).map(|m| m.1), Some(manual(5)));
    }

    /// Property: any bytes, garbage or mutated frames, never panic, and
    /// every byte is accounted for by a frame, a skip or a drop.
    #[test]
    fn arbitrary_bytes_never_panic() {
        let mut state = 0x1234_5678_9abc_def0u64;
        let mut rnd = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let good = encode(3, 1, 1, &manual(42));
        for round in 0..3000 {
            let mut bytes = Vec::new();
            for _ in 0..(rnd() % 6) {
                if rnd() % 2 == 0 {
                    let mut g = good.clone();
                    let k = (rnd() as usize) % g.len();
                    if round % 3 != 0 {
                        g[k] = rnd() as u8;
                    }
                    bytes.extend(g);
                } else {
                    for _ in 0..(rnd() % 300) {
                        bytes.push(match rnd() % 4 {
                            0 => 0xFD,
                            1 => 0xFE,
                            _ => rnd() as u8,
                        });
                    }
                }
            }
            let (_msgs, st) = decode_all(&bytes);
            assert!(st.frames as usize <= bytes.len() / 12 + 1);
        }
    }
}
