//! Messages out of the TCP byte stream of the data port (52100).
//!
//! liboculus' `lib/DataRx.cpp` (`apl-ocean-engineering/liboculus`) reads the
//! stream the same way: wait for the little-endian `oculusId` bytes 0x53,
//! 0x4f, then the rest of the 16-byte header, then `payloadSize` bytes.

use crate::{msg_id, MessageHeader, OculusError};

/// Default cap on `payloadSize`: 16 MiB.
pub const DEFAULT_MAX_PAYLOAD: u32 = 16 * 1024 * 1024;

const ID_LO: u8 = (crate::OCULUS_ID & 0xff) as u8;
const ID_HI: u8 = (crate::OCULUS_ID >> 8) as u8;

/// Counters of a [`Reassembler`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReassemblerStats {
    /// Complete messages returned.
    pub messages: u64,
    /// Bytes thrown away while looking for an `oculusId` (garbage, a wrong
    /// id, the id bytes of a refused header).
    pub bytes_skipped: u64,
    /// Headers refused for a `payloadSize` above the cap.
    pub oversized: u64,
    /// Messages returned whose `msgId` is none of [`msg_id::ALL`].
    pub unknown_ids: u64,
}

/// A stream buffer: [`push`](Self::push) bytes as they arrive,
/// [`next_message`](Self::next_message) until it returns `None`.
#[derive(Debug, Clone)]
pub struct Reassembler {
    buf: Vec<u8>,
    pos: usize,
    max_payload: u32,
    stats: ReassemblerStats,
}

impl Default for Reassembler {
    fn default() -> Self {
        Self::new()
    }
}

impl Reassembler {
    /// With the [`DEFAULT_MAX_PAYLOAD`] cap.
    pub fn new() -> Self {
        Self::with_max_payload(DEFAULT_MAX_PAYLOAD)
    }

    /// With a cap on `payloadSize` (bytes).
    pub fn with_max_payload(max_payload: u32) -> Self {
        Self {
            buf: Vec::new(),
            pos: 0,
            max_payload,
            stats: ReassemblerStats::default(),
        }
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.pos > 0 && (self.pos >= self.buf.len() / 2 || self.pos >= 1 << 20) {
            self.buf.drain(..self.pos);
            self.pos = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes held, not yet returned or skipped.
    pub fn pending(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// The counters so far.
    pub fn stats(&self) -> ReassemblerStats {
        self.stats
    }

    /// Drops every held byte (e.g. after a reconnect); counters stay.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.pos = 0;
    }

    /// The next complete message (header, payload), `None` when more bytes
    /// are needed. Bytes before an `oculusId` are skipped and counted. A
    /// header whose `payloadSize` exceeds the cap gives one
    /// `Err(PayloadTooLarge)`; only its two id bytes are skipped (so that a
    /// real header starting inside a false one is not lost), the rest is
    /// scanned again. A truncated message is held until its bytes arrive.
    pub fn next_message(&mut self) -> Option<Result<(MessageHeader, Vec<u8>), OculusError>> {
        self.sync();
        let avail = &self.buf[self.pos..];
        if avail.len() < MessageHeader::SIZE {
            return None;
        }
        let header = match MessageHeader::parse(avail) {
            Ok(h) => h,
            Err(e) => return Some(Err(e)),
        };
        if header.payload_size > self.max_payload {
            self.pos += 2;
            self.stats.bytes_skipped += 2;
            self.stats.oversized += 1;
            return Some(Err(OculusError::PayloadTooLarge {
                found: u64::from(header.payload_size),
                cap: u64::from(self.max_payload),
            }));
        }
        let total = MessageHeader::SIZE + header.payload_size as usize;
        let payload = avail.get(MessageHeader::SIZE..total)?.to_vec();
        self.pos += total;
        self.stats.messages += 1;
        if !msg_id::ALL.contains(&header.msg_id) {
            self.stats.unknown_ids += 1;
        }
        Some(Ok((header, payload)))
    }

    /// Advances `pos` to the next 0x53 0x4f (or to a trailing 0x53).
    fn sync(&mut self) {
        let avail = &self.buf[self.pos..];
        let mut i = 0;
        while i < avail.len() {
            if avail[i] == ID_LO && avail.get(i + 1).is_none_or(|b| *b == ID_HI) {
                break;
            }
            i += 1;
        }
        self.pos += i;
        self.stats.bytes_skipped += i as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fire::SimpleFire2;

    fn messages() -> Vec<Vec<u8>> {
        let a = SimpleFire2 {
            range_m: 5.0,
            ..Default::default()
        }
        .encode(1, 2);
        let mut b = Vec::new();
        MessageHeader::new(3, 4, msg_id::DUMMY, 0, 3).write_to(&mut b);
        b.extend_from_slice(&[0x53, 0x4f, 0x53]);
        let mut c = Vec::new();
        MessageHeader::new(5, 6, msg_id::USER_CONFIG, 0, 0).write_to(&mut c);
        vec![a, b, c]
    }

    fn drain(r: &mut Reassembler) -> Vec<(MessageHeader, Vec<u8>)> {
        let mut out = Vec::new();
        while let Some(m) = r.next_message() {
            out.push(m.unwrap());
        }
        out
    }

    fn expected() -> Vec<(MessageHeader, Vec<u8>)> {
        messages()
            .into_iter()
            .map(|m| (MessageHeader::parse(&m).unwrap(), m[16..].to_vec()))
            .collect()
    }

    #[test]
    fn split_at_every_byte_boundary() {
        let stream: Vec<u8> = messages().concat();
        for cut in 0..=stream.len() {
            let mut r = Reassembler::new();
            r.push(&stream[..cut]);
            let mut got = drain(&mut r);
            r.push(&stream[cut..]);
            got.extend(drain(&mut r));
            assert_eq!(got, expected(), "cut at {cut}");
            assert_eq!(r.stats().bytes_skipped, 0);
            assert_eq!(r.stats().messages, 3);
            assert_eq!(r.pending(), 0);
        }
        // And one byte at a time.
        let mut r = Reassembler::new();
        let mut got = Vec::new();
        for b in &stream {
            r.push(std::slice::from_ref(b));
            got.extend(drain(&mut r));
        }
        assert_eq!(got, expected());
    }

    #[test]
    fn garbage_and_wrong_id_between_messages() {
        let m = messages();
        let mut stream = vec![1, 2, 0x53, 3];
        stream.extend_from_slice(&m[0]);
        let mut wrong = Vec::new();
        MessageHeader::new(3, 4, msg_id::DUMMY, 0, 3).write_to(&mut wrong);
        wrong.extend_from_slice(&[1, 2, 3]);
        wrong[1] = 0x00; // oculus_id 0x0053
        stream.extend_from_slice(&wrong);
        stream.extend_from_slice(&[0xaa; 7]);
        stream.extend_from_slice(&m[2]);
        let mut r = Reassembler::new();
        r.push(&stream);
        let got = drain(&mut r);
        assert_eq!(got.len(), 2);
        assert_eq!(got[0], expected()[0]);
        assert_eq!(got[1], expected()[2]);
        // 4 garbage + the whole 19-byte wrong-id message + 7.
        assert_eq!(r.stats().bytes_skipped, 4 + wrong.len() as u64 + 7);
        assert_eq!(r.stats().messages, 2);
    }

    #[test]
    fn oversized_is_refused_and_counted() {
        let m = messages();
        let mut big = Vec::new();
        MessageHeader::new(0, 0, msg_id::SIMPLE_PING_RESULT, 2, 1000).write_to(&mut big);
        let mut stream = big.clone();
        stream.extend_from_slice(&m[0]);
        let mut r = Reassembler::with_max_payload(999);
        r.push(&stream);
        assert!(matches!(
            r.next_message(),
            Some(Err(OculusError::PayloadTooLarge {
                found: 1000,
                cap: 999
            }))
        ));
        let got = drain(&mut r);
        assert_eq!(got, vec![expected()[0].clone()]);
        assert_eq!(r.stats().oversized, 1);
        assert_eq!(r.stats().bytes_skipped, 16);
    }

    #[test]
    fn truncated_tail_is_held() {
        let m = messages();
        let mut r = Reassembler::new();
        r.push(&m[0]);
        r.push(&m[1][..10]);
        assert_eq!(drain(&mut r).len(), 1);
        assert!(r.next_message().is_none());
        assert_eq!(r.pending(), 10);
        r.push(&m[1][10..]);
        assert_eq!(drain(&mut r), vec![expected()[1].clone()]);
    }

    #[test]
    fn unknown_id_counted_but_returned() {
        let mut b = Vec::new();
        MessageHeader::new(0, 0, 0x77, 0, 1).write_to(&mut b);
        b.push(9);
        let mut r = Reassembler::new();
        r.push(&b);
        let got = drain(&mut r);
        assert_eq!(got.len(), 1);
        assert_eq!(r.stats().unknown_ids, 1);
    }
}
