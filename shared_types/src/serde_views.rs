//! The JSON views of the messages' fields (feature `serde`): what the
//! recording (`recording.mcap`) and `--json` show instead of the raw ABI
//! value, each with its way back. Used as `#[serde(with = "…")]` on the
//! message fields.
//!
//! - a [`ProcessId`](crate::ProcessId), [`Phase`](crate::Phase) or code
//!   (`invalid_reason`, `miss_kind`, `event_code`) as its name; an unknown
//!   value is written `unknown` and read back as `u32::MAX`;
//! - a 0/1 flag as a boolean;
//! - a NUL-padded byte string as text;
//! - `NetMeasurement::stage_ns` as an object of the named stages;
//! - a float that is NaN by design (e.g. an invalid measurement) is `null`
//!   in JSON (serde_json writes every non-finite float so) and reads back
//!   as NaN ([`nan_null`]).

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A `u32` code shown by its name: `name` maps a code to its text, and
/// codes `0..=last` are tried to read a name back.
macro_rules! code_name {
    ($(#[$doc:meta])* $m:ident, $name:expr, $last:expr) => {
        $(#[$doc])*
        pub mod $m {
            use super::*;

            /// Writes the code's name.
            pub fn serialize<S: Serializer>(v: &u32, s: S) -> Result<S::Ok, S::Error> {
                let name: fn(u32) -> &'static str = $name;
                name(*v).serialize(s)
            }

            /// Reads a name back to its code (`u32::MAX` when unknown).
            pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
                let name: fn(u32) -> &'static str = $name;
                let text = String::deserialize(d)?;
                Ok((0..=$last)
                    .find(|c| name(*c) == text)
                    .unwrap_or(u32::MAX))
            }
        }
    };
}

code_name!(
    /// [`ProcessId`](crate::ProcessId) by name.
    process,
    |v| crate::ProcessId::from_u32(v).map_or("unknown", |p| p.name()),
    6
);
code_name!(
    /// [`Phase`](crate::Phase) by name.
    phase,
    |v| crate::Phase::from_u32(v).map_or("unknown", |p| p.name()),
    7
);
code_name!(
    /// [`invalid_reason`](crate::invalid_reason) by name.
    reason,
    crate::invalid_reason::name,
    255
);
code_name!(
    /// [`miss_kind`](crate::miss_kind) by name.
    miss_kind,
    crate::miss_kind::name,
    255
);
code_name!(
    /// [`event_code`](crate::event_code) by name.
    event_code,
    crate::event_code::name,
    255
);

/// A 0/1 flag as a boolean (`v == 1`; `true` reads back as 1).
pub mod flag {
    use super::*;

    /// Writes `v == 1`.
    pub fn serialize<S: Serializer>(v: &u32, s: S) -> Result<S::Ok, S::Error> {
        (*v == 1).serialize(s)
    }

    /// Reads a boolean back to 1 or 0.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
        Ok(u32::from(bool::deserialize(d)?))
    }
}

/// A NUL-padded byte string as its text ([`str_of`](crate::str_of);
/// read back with [`fixed_str`](crate::fixed_str), truncating).
pub mod text {
    use super::*;

    /// Writes the text up to the first NUL.
    pub fn serialize<S: Serializer, const N: usize>(v: &[u8; N], s: S) -> Result<S::Ok, S::Error> {
        crate::str_of(v).serialize(s)
    }

    /// Reads text into the NUL-padded buffer.
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[u8; N], D::Error> {
        Ok(crate::fixed_str(&String::deserialize(d)?))
    }
}

/// `NetMeasurement::stage_ns` as `{name: ns}` of the stages of
/// [`stage::NAMES`](crate::stage::NAMES) (the spare entries are not shown
/// and read back as 0).
pub mod stages {
    use super::*;
    use crate::stage;
    use std::collections::BTreeMap;

    /// Writes the named stages.
    pub fn serialize<S: Serializer>(v: &[u64; stage::COUNT], s: S) -> Result<S::Ok, S::Error> {
        let m: BTreeMap<&str, u64> = stage::NAMES
            .iter()
            .copied()
            .zip(v.iter().copied())
            .collect();
        m.serialize(s)
    }

    /// Reads the named stages back (an unknown name is an error).
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[u64; stage::COUNT], D::Error> {
        let m = BTreeMap::<String, u64>::deserialize(d)?;
        let mut out = [0; stage::COUNT];
        for (k, ns) in m {
            let i = stage::NAMES
                .iter()
                .position(|n| *n == k)
                .ok_or_else(|| D::Error::custom(format!("unknown stage `{k}`")))?;
            out[i] = ns;
        }
        Ok(out)
    }
}

/// A float, or an array of floats, that may be NaN: written as it is
/// (serde_json shows a non-finite float as `null`), a `null` read back as
/// NaN.
pub mod nan_null {
    use super::*;

    /// `f64` and `[f64; N]`.
    pub trait Floats: Sized + Serialize {
        /// Reads the value, `null` as NaN.
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
    }

    impl Floats for f64 {
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
        }
    }

    impl<const N: usize> Floats for [f64; N]
    where
        [f64; N]: Serialize,
    {
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let v = Vec::<Option<f64>>::deserialize(d)?;
            let n = v.len();
            let v: Vec<f64> = v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect();
            v.try_into()
                .map_err(|_| D::Error::invalid_length(n, &format!("{N} numbers").as_str()))
        }
    }

    /// Writes the value as it is.
    pub fn serialize<T: Floats, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        v.serialize(s)
    }

    /// Reads the value, `null` as NaN.
    pub fn deserialize<'de, T: Floats, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
        T::read(d)
    }
}

#[cfg(test)]
mod tests {
    use crate::*;

    fn roundtrip<T: serde::Serialize + serde::de::DeserializeOwned>(v: &T) -> T {
        let text = serde_json::to_string(v).unwrap();
        serde_json::from_str(&text).unwrap()
    }

    #[test]
    fn views_read_back() {
        let mut m = NetMeasurement {
            valid: 1,
            reason: invalid_reason::TENTATIVE,
            post_phase_rad: f64::NAN,
            center_m: [f64::NAN, 2.0],
            ..NetMeasurement::default()
        };
        m.stage_ns[stage::FIT] = 7;
        m.header.source = ProcessId::Detector as u32;
        let v = serde_json::to_value(m).unwrap();
        assert_eq!(v["valid"], true);
        assert_eq!(v["reason"], "tentative");
        assert_eq!(v["stage_ns"]["fit"], 7);
        assert_eq!(v["header"]["source"], "detector");
        assert!(v["post_phase_rad"].is_null());
        let back = roundtrip(&m);
        assert_eq!(back.valid, 1);
        assert_eq!(back.reason, invalid_reason::TENTATIVE);
        assert_eq!(back.stage_ns[stage::FIT], 7);
        assert_eq!(back.header.source, ProcessId::Detector as u32);
        assert!(back.post_phase_rad.is_nan());
        assert!(back.center_m[0].is_nan() && back.center_m[1] == 2.0);
        let h = Health {
            loop_name: fixed_str("control"),
            process: 99,
            ..Health::default()
        };
        assert_eq!(serde_json::to_value(h).unwrap()["process"], "unknown");
        let back = roundtrip(&h);
        assert_eq!(str_of(&back.loop_name), "control");
        assert_eq!(back.process, u32::MAX);
        let r = References {
            phase: Phase::Encircle as u32,
            ..References::default()
        };
        assert_eq!(serde_json::to_value(r).unwrap()["phase"], "encircle");
        assert_eq!(roundtrip(&r).phase, Phase::Encircle as u32);
    }
}
