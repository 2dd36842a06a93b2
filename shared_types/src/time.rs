//! Conversions between the wire's nanoseconds and the laws' seconds.
//!
//! Every time on the wire is a `u64` of nanoseconds on the run clock
//! (`Header::stamp_ns`, `Tick::sim_time_ns`); configuration and the control
//! laws work in `f64` seconds. These two functions are the one place the
//! arithmetic is written, so that every process converts the same way (the
//! lockstep ground truth is compared byte for byte).

/// Nanoseconds to seconds: `ns as f64 * 1e-9` (a multiplication by the
/// rounded constant, which is not always the same `f64` as `/ 1e9`).
#[inline]
pub fn ns_to_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Seconds to nanoseconds, rounded to the nearest (`(s * 1e9).round()`);
/// negative or NaN gives 0, beyond `u64::MAX` saturates (`as u64`).
#[inline]
pub fn s_to_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

/// Nanoseconds in a second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// Nanoseconds as whole seconds and the nanoseconds beyond them (the
/// `{sec, nsec}` of Foxglove's and ROS's time).
#[inline]
pub fn sec_nsec(ns: u64) -> (u64, u64) {
    (ns / NS_PER_S, ns % NS_PER_S)
}

/// `{sec, nsec}` back to nanoseconds; None beyond `u64::MAX`.
#[inline]
pub fn from_sec_nsec(sec: u64, nsec: u64) -> Option<u64> {
    sec.checked_mul(NS_PER_S)?.checked_add(nsec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions() {
        assert_eq!(s_to_ns(0.1), 100_000_000);
        assert_eq!(s_to_ns(0.8), 800_000_000);
        assert_eq!(s_to_ns(1e-10), 0);
        assert_eq!(s_to_ns(-1.0), 0);
        assert_eq!(s_to_ns(f64::NAN), 0);
        assert_eq!(ns_to_s(1_500_000_000), 1.5);
        assert_eq!(ns_to_s(0), 0.0);
        // the multiplication is the arithmetic of record, not the division
        let n = 123_456_789_u64;
        assert_eq!(ns_to_s(n).to_bits(), (n as f64 * 1e-9).to_bits());
        assert_eq!(sec_nsec(12_000_000_007), (12, 7));
        assert_eq!(from_sec_nsec(12, 7), Some(12_000_000_007));
        assert_eq!(from_sec_nsec(u64::MAX, 0), None);
        for k in 0..1000_u64 {
            assert_eq!(s_to_ns(ns_to_s(k * 100_000_000)), k * 100_000_000);
        }
    }
}
