//! The string-valued keys, typed: `mission.kind`, `sonar.producer`,
//! `guidance.sway_mode`. Each (de)serialises as the string of the TOML file,
//! so `config.resolved.toml` reads and writes the same text as before; an
//! unknown string is reported by [`crate::Loader::build`] as out of range with
//! the dotted key and the allowed values.

use serde::{de, Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// A string that is none of a key's choices.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("\"{value}\" is not allowed: {allowed}")]
pub struct ChoiceError {
    /// The string given.
    pub value: String,
    /// The allowed values, in words (as the out-of-range message shows them).
    pub allowed: String,
}

impl ChoiceError {
    fn one_of(value: &str, names: &[&str]) -> Self {
        ChoiceError {
            value: value.to_string(),
            allowed: format!("one of {names:?}"),
        }
    }
}

/// An enum of unit variants, each named by one string.
macro_rules! string_enum {
    ($(#[$meta:meta])* pub enum $name:ident { $($(#[$vmeta:meta])* $variant:ident = $text:literal,)+ }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vmeta])* $variant,)+
        }

        impl $name {
            /// Every value, in the order the allowed values are listed.
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];

            /// The string of the TOML file.
            pub fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)+
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl FromStr for $name {
            type Err = ChoiceError;
            fn from_str(s: &str) -> Result<Self, ChoiceError> {
                match s {
                    $($text => Ok($name::$variant),)+
                    _ => Err(ChoiceError::one_of(s, &[$($text),+])),
                }
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                String::deserialize(d)?.parse().map_err(de::Error::custom)
            }
        }
    };
}

string_enum! {
    /// `autopilot.vehicle`: what stands behind the stack (issue 32).
    pub enum VehicleKind {
        /// The embedded simulator (`netinspect-plant`), no MAVLink.
        Plant = "plant",
        /// The ArduSub-like simulator (`netinspect-sitl`) behind a loopback
        /// MAVLink link, flown through the vehicle bridge.
        Sitl = "sitl",
        /// A real ArduSub autopilot at `autopilot.endpoint`, flown through
        /// the vehicle bridge.
        Mavlink = "mavlink",
    }
}

string_enum! {
    /// `mission.kind`: what guidance does.
    pub enum MissionKind {
        /// Detect → align → approach → encircle (→ change depth) → done.
        Inspection = "inspection",
        /// The step-reference schedule of Section 6.2.1.
        Steps = "steps",
    }
}

string_enum! {
    /// `guidance.sway_mode`: how the sway reference is generated.
    pub enum SwayMode {
        /// T1–T5: v_n once at the desired condition, then stays on.
        OnCondition = "on_condition",
        /// T6: v_d = v_n W(e_t) (Eq. 5.32–5.34).
        Bump = "bump",
    }
}

string_enum! {
    /// `clutter.level`: a preset of the clutter densities (ARCHITECTURE.md §13).
    pub enum ClutterLevel {
        /// Nothing but the structure (T1–T9).
        None = "none",
        /// Fish in about a quarter of the frames, light particles, the tether.
        Typical = "typical",
        /// Fish in most frames, dense particles and bubbles.
        Heavy = "heavy",
    }
}

string_enum! {
    /// `detector.acquisition`: where a detection's initial condition comes
    /// from when the detector is not tracking (no valid estimate yet, or
    /// `detector.reacquire_after_invalid` invalid pings in a row).
    pub enum Acquisition {
        /// The thesis (Section 4.4.1): the configured cage position through
        /// the vehicle pose (Eq. 4.16–4.18), else behind the nearest blob.
        Prior = "prior",
        /// A Hough search for the known-radius circle over the whole image
        /// (`acquire.rs`); the configured position is one more hypothesis.
        Search = "search",
    }
}

string_enum! {
    /// `detector.fit_estimator`: how the known-radius circle is fitted to
    /// the gated points (issue 16 item 3).
    pub enum FitEstimator {
        /// The thesis (Eq. 4.11–4.20, Fig. 4.8): least squares by LM, then
        /// the inner-point filter while the MSE exceeds ε.
        InnerFilter = "inner_filter",
        /// An M-estimator (Tukey's biweight, iteratively reweighted LM;
        /// fit.rs `fit_tukey`).
        Tukey = "tukey",
    }
}

string_enum! {
    /// `detector.model`: what the detector fits (issue 17).
    pub enum NetModel {
        /// The configured pen decides: `posts` when it has posts
        /// (`scene.post_count` > 0), else `wall`.
        Auto = "auto",
        /// The thesis: a circle of the post circle's radius through the
        /// posts (Sections 4.4.1–4.4.3).
        Posts = "posts",
        /// Net following: the net band in front of the vehicle, as an arc of
        /// the pen's net radius or a line (`detector.wall_shape`; wall.rs).
        Wall = "wall",
    }
}

string_enum! {
    /// `detector.wall_shape`: the model of the net band in `wall` mode.
    pub enum WallShape {
        /// An arc of radius `scene.net_equator_radius_m`, centre beyond it.
        Arc = "arc",
        /// A straight line (a pen of unknown radius, or a flat net).
        Line = "line",
    }
}

string_enum! {
    /// `pen.net_shape`: the net's surface.
    pub enum NetShape {
        /// The thesis's spheroid (`scene.net_*`).
        Spheroid = "spheroid",
        /// A commercial pen: vertical wall to `pen.wall_depth_m`, then a cone
        /// to `pen.cone_depth_m` below it.
        CylinderCone = "cylinder_cone",
    }
}

string_enum! {
    /// `faults.sensor[i].kind` and `--fault KIND:frames@Ts+Ds`: what a sonar
    /// sensor fault does to the rendered frame (`netinspect_sonar::sensor_faults`).
    pub enum SensorFaultKind {
        /// Gain spike: every grey value raised by `faults.saturate_gain_db`
        /// through the log law, so most of the frame is white.
        Saturate = "saturate",
        /// No returns (the sonar out of the water): every cell 0.
        Blank = "blank",
        /// Missing beams: seeded blocks of `faults.beams_block_width`
        /// contiguous beams read 0.
        Beams = "beams",
        /// Another acoustic source: bright constant-range arcs across all
        /// beams and diagonal streaks.
        Interference = "interference",
    }
}

string_enum! {
    /// `sonar.oculus_emu_fault`: what the Oculus emulator does to every
    /// `sonar.oculus_emu_fault_every`-th ping, as a real link does
    /// (`netinspect_sonar::oculus_emu`).
    pub enum OculusEmuFault {
        /// Nothing.
        None = "none",
        /// The ping arrives in 8 pieces over `sonar.oculus_emu_slow_s`.
        Slow = "slow",
        /// Only the first half of the ping is sent; the rest never comes.
        Truncated = "truncated",
        /// A header that claims a payload larger than any message (past the
        /// reassembler's cap), 64 bytes after it, then the ping.
        Oversized = "oversized",
        /// A message of an unknown id before the ping.
        WrongId = "wrong_id",
        /// The ping under message version 9 (neither 1 nor 2).
        WrongVersion = "wrong_version",
        /// 300 bytes of noise before the ping.
        Garbage = "garbage",
    }
}

/// `sonar.producer`: who publishes the sonar frames. In the TOML file
/// `"sim"`, `"external"` or `"replay:FILE"`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum SonarProducer {
    /// The simulator renders frames from the ground truth.
    Sim,
    /// No producer is started: another process publishes the frames.
    External,
    /// The frames of a recording (`recording.mcap`), at their instants.
    Replay(PathBuf),
    /// A Blueprint Subsea Oculus M-series sonar over its network protocol
    /// (`oculus:HOST[:PORT]`, port 52100 by default; `oculus:auto`: the first
    /// sonar heard on its status broadcast), or `oculus:emu`: the
    /// project's device emulator, started by the launcher on a free port.
    Oculus(String),
}

impl NetModel {
    /// True when the detector fits the net wall for a pen with
    /// `post_count` posts (`auto`: a pen without posts).
    pub fn fits_wall(self, post_count: u32) -> bool {
        match self {
            NetModel::Posts => false,
            NetModel::Wall => true,
            NetModel::Auto => post_count == 0,
        }
    }
}

impl SonarProducer {
    const ALLOWED: &'static str =
        "\"sim\", \"external\", \"replay:FILE\", \"oculus:HOST[:PORT]\", \"oculus:auto\" or \"oculus:emu\"";
    const REPLAY_PREFIX: &'static str = "replay:";
    const OCULUS_PREFIX: &'static str = "oculus:";

    /// The device of an Oculus producer (`HOST[:PORT]` or `emu`).
    pub fn oculus_target(&self) -> Option<&str> {
        match self {
            SonarProducer::Oculus(t) => Some(t),
            _ => None,
        }
    }

    /// The recording of a replay producer.
    pub fn replay_path(&self) -> Option<&Path> {
        match self {
            SonarProducer::Replay(p) => Some(p),
            _ => None,
        }
    }
}

impl fmt::Display for SonarProducer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SonarProducer::Sim => f.write_str("sim"),
            SonarProducer::External => f.write_str("external"),
            SonarProducer::Replay(p) => write!(f, "{}{}", Self::REPLAY_PREFIX, p.display()),
            SonarProducer::Oculus(t) => write!(f, "{}{t}", Self::OCULUS_PREFIX),
        }
    }
}

impl FromStr for SonarProducer {
    type Err = ChoiceError;
    fn from_str(s: &str) -> Result<Self, ChoiceError> {
        match s {
            "sim" => Ok(SonarProducer::Sim),
            "external" => Ok(SonarProducer::External),
            _ => {
                if let Some(file) = s.strip_prefix(Self::REPLAY_PREFIX) {
                    return Ok(SonarProducer::Replay(PathBuf::from(file)));
                }
                match s.strip_prefix(Self::OCULUS_PREFIX) {
                    Some(t) if !t.trim().is_empty() => {
                        Ok(SonarProducer::Oculus(t.trim().to_string()))
                    }
                    _ => Err(ChoiceError {
                        value: s.to_string(),
                        allowed: Self::ALLOWED.to_string(),
                    }),
                }
            }
        }
    }
}

impl Serialize for SonarProducer {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            SonarProducer::Replay(p) => {
                let file = p.to_str().ok_or_else(|| {
                    serde::ser::Error::custom(format!(
                        "sonar.producer: the replay path {} is not valid UTF-8",
                        p.display()
                    ))
                })?;
                s.collect_str(&format_args!("{}{file}", Self::REPLAY_PREFIX))
            }
            other => s.collect_str(other),
        }
    }
}

impl<'de> Deserialize<'de> for SonarProducer {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        String::deserialize(d)?.parse().map_err(de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strings_round_trip() {
        for k in MissionKind::ALL {
            assert_eq!(k.as_str().parse::<MissionKind>(), Ok(*k));
        }
        for m in SwayMode::ALL {
            assert_eq!(m.to_string().parse::<SwayMode>(), Ok(*m));
        }
        for k in SensorFaultKind::ALL {
            assert_eq!(k.as_str().parse::<SensorFaultKind>(), Ok(*k));
        }
        for p in ["sim", "external", "replay:/a/b.mcap", "replay:"] {
            assert_eq!(p.parse::<SonarProducer>().unwrap().to_string(), p);
        }
        assert_eq!(
            "replay:/a/b.mcap"
                .parse::<SonarProducer>()
                .unwrap()
                .replay_path(),
            Some(Path::new("/a/b.mcap"))
        );
        assert_eq!(SonarProducer::Sim.replay_path(), None);
    }

    #[test]
    fn unknown_strings_name_the_choices() {
        let e = "zigzag".parse::<SwayMode>().unwrap_err();
        assert_eq!(e.allowed, "one of [\"on_condition\", \"bump\"]");
        let e = "camera".parse::<SonarProducer>().unwrap_err();
        assert_eq!(
            e.allowed,
            "\"sim\", \"external\", \"replay:FILE\", \"oculus:HOST[:PORT]\", \"oculus:auto\" or \"oculus:emu\""
        );
        assert_eq!(
            e.to_string(),
            "\"camera\" is not allowed: \"sim\", \"external\", \"replay:FILE\", \"oculus:HOST[:PORT]\", \"oculus:auto\" or \"oculus:emu\""
        );
    }
}
